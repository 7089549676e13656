"""Generic physics of every registered force element (parametrised over EFFECTS).

* compiled kernels == numpy force / state rate / tangent at random physical points;
* tangent == central finite difference of the numpy force (partials at frozen z);
* continuity of G in dx and dv (increments shrink with the grid step, no jumps);
* energy per cycle of harmonic motion, states integrated with scipy solve_ivp:
  > 0 for dissipative elements, == 0 (to integration accuracy) for elastic ones.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from sim.effects import EFFECTS, Element, Isolator, get_effect

X_AMP = 0.5e-3  # m, harmonic test amplitude (paper-size relative motion)
F_HZ = 20.0  # Hz


def _all_elements():
    out = []
    for name, cls in EFFECTS.items():
        if issubclass(cls, Element) and not issubclass(cls, Isolator):
            if getattr(cls, "registry_example", None) is not None:
                out.append(cls.registry_example())
            else:
                out.append(get_effect(name))
    return out


def _variants():
    """Configured (non-default) instances of configurable elements."""
    from sim.effects import (
        CoulombFriction,
        FractionalKelvinVoigt,
        PolynomialStiffness,
        PronySeries,
    )

    return [PolynomialStiffness((3, 4)), PronySeries(1), CoulombFriction(v_eps=1e-2),
            FractionalKelvinVoigt(band_hz=(5.0, 500.0), per_decade=1.0)]


ELEMENTS = _all_elements() + _variants()
IDS = [repr(e) for e in ELEMENTS]


def harmonic(t, x_amp=X_AMP, f_hz=F_HZ):
    w = 2 * np.pi * f_hz
    return x_amp * np.sin(w * t), x_amp * w * np.cos(w * t)


def integrate_harmonic(e, theta, t_eval, x_amp=X_AMP, f_hz=F_HZ, rtol=1e-9, atol=1e-14):
    """States z(t) and work W(t) = int G d(dx) under dx = X sin(w t), from rest.

    Integrated with scipy solve_ivp piecewise between the velocity reversals
    t_k = (2k + 1) / (4 f), where the element's events (Berg memory) are applied.
    Returns (z (n_t, n_states), W (n_t,)).
    """
    ns = e.n_states
    t_u, inv = np.unique(np.asarray(t_eval, dtype=float), return_inverse=True)
    t_end = t_u[-1]

    def rhs(t, y):
        x, v = harmonic(t, x_amp, f_hz)
        z = y[:ns]
        out = np.empty(ns + 1)
        if ns:
            out[:ns] = e.state_rate(theta, x, v, z)
        out[ns] = e.force(theta, x, v, z if ns else None) * v
        return out

    cuts = [0.0]
    k = 0
    while (2 * k + 1) / (4 * f_hz) < t_end:
        cuts.append((2 * k + 1) / (4 * f_hz))
        k += 1
    cuts.append(t_end)
    y = np.concatenate([e.initial_state(), [0.0]])
    out = np.zeros((t_u.size, ns + 1))
    for a, b in zip(cuts[:-1], cuts[1:], strict=True):
        x, v = harmonic(0.5 * (a + b), x_amp, f_hz)  # direction of this segment
        if ns:
            y[:ns] = e.apply_events(theta, x, v, y[:ns])
        sel = (t_u > a) & (t_u <= b) if a > 0 else (t_u >= a) & (t_u <= b)
        te = t_u[sel]
        if te.size == 0 or te[-1] < b:
            te = np.append(te, b)
        sol = solve_ivp(rhs, (a, b), y, method="LSODA", t_eval=te, rtol=rtol, atol=atol)
        assert sol.success, sol.message
        out[sel] = sol.y.T[: int(sel.sum())]
        y = sol.y[:, -1].copy()
    out = out[inv]
    return out[:, :ns], out[:, ns]


def cycle_states(e, theta, n_cycles=2.0, n_out=64, x_amp=X_AMP, f_hz=F_HZ):
    """Physically reachable (dx, dv, z) samples: integrate the states under harmonic motion."""
    ts = np.linspace(0.5 / f_hz, n_cycles / f_hz, n_out)
    dx, dv = harmonic(ts, x_amp, f_hz)
    if e.n_states == 0:
        return dx, dv, np.zeros((n_out, 0))
    z, _ = integrate_harmonic(e, theta, ts, x_amp, f_hz, rtol=1e-8)
    return dx, dv, z


def energy_per_cycle(e, theta, n_cycles=4, x_amp=X_AMP, f_hz=F_HZ):
    """Work done on the element over the last of n_cycles cycles (J): W = oint G d(dx)."""
    period = 1.0 / f_hz
    _, w = integrate_harmonic(e, theta, [(n_cycles - 1) * period, n_cycles * period],
                              x_amp, f_hz, rtol=1e-10)
    return w[1] - w[0]


@pytest.mark.parametrize("e", ELEMENTS, ids=IDS)
def test_compiled_kernel_equals_numpy(e):
    rng = np.random.default_rng(1)
    theta = e.default_theta()
    dx, dv, z = cycle_states(e, theta)
    dx = dx + rng.normal(0, 1e-5, dx.shape)
    dv = dv + rng.normal(0, 1e-3, dv.shape)
    kern, tan = e.kernel(), e.tangent_kernel()
    g_np = e.force(theta, dx, dv, z if e.n_states else None)
    kx_np, kv_np = e.tangent(theta, dx, dv, z if e.n_states else None)
    r_np = e.state_rate(theta, dx, dv, z) if e.n_states else np.zeros((dx.size, 0))
    for i in range(dx.size):
        zi = np.ascontiguousarray(z[i])
        zdot = np.zeros(e.n_states)
        g = kern(theta, dx[i], dv[i], zi, zdot)
        kx, kv = tan(theta, dx[i], dv[i], zi)
        np.testing.assert_allclose(g, g_np[i], rtol=1e-10, atol=1e-12 * np.abs(g_np).max())
        if e.n_states:
            np.testing.assert_allclose(zdot, r_np[i], rtol=1e-10,
                                       atol=1e-12 * np.abs(r_np).max())
        np.testing.assert_allclose([kx, kv], [kx_np[i], kv_np[i]], rtol=1e-10,
                                   atol=1e-12 * (np.abs(kx_np).max() + np.abs(kv_np).max()))


@pytest.mark.parametrize("e", ELEMENTS, ids=IDS)
def test_tangent_is_finite_difference_of_force(e):
    theta = e.default_theta()
    dx, dv, z = cycle_states(e, theta, n_out=16)
    zz = z if e.n_states else None
    hx, hv = 1e-7 * X_AMP, 1e-7 * X_AMP * 2 * np.pi * F_HZ
    kx, kv = e.tangent(theta, dx, dv, zz)
    fdx = (e.force(theta, dx + hx, dv, zz) - e.force(theta, dx - hx, dv, zz)) / (2 * hx)
    fdv = (e.force(theta, dx, dv + hv, zz) - e.force(theta, dx, dv - hv, zz)) / (2 * hv)
    sx = np.abs(fdx).max() + np.abs(kx).max() + 1e-300
    sv = np.abs(fdv).max() + np.abs(kv).max() + 1e-300
    np.testing.assert_allclose(kx, fdx, rtol=1e-5, atol=1e-6 * sx)
    np.testing.assert_allclose(kv, fdv, rtol=1e-5, atol=1e-6 * sv)


@pytest.mark.parametrize("e", ELEMENTS, ids=IDS)
def test_force_is_continuous_in_dx_and_dv(e):
    """Largest increment between grid neighbours must shrink with the step (no jumps)."""
    theta = e.default_theta()
    _, _, z = cycle_states(e, theta, n_out=4)
    zz = z[-1] if e.n_states else None
    vmax = X_AMP * 2 * np.pi * F_HZ
    for axis in ("dx", "dv"):
        jumps = []
        for n in (401, 1601):
            s = np.linspace(-1.0, 1.0, n)
            if axis == "dx":
                g = e.force(theta, s * 2 * X_AMP, 0.3 * vmax, zz)
            else:
                g = e.force(theta, 0.3 * X_AMP, s * 2 * vmax, zz)
            jumps.append(np.abs(np.diff(g)).max())
        scale = max(jumps[0], 1e-300)
        assert jumps[1] <= 0.5 * scale + 1e-12 * scale, (axis, jumps)


@pytest.mark.parametrize("e", ELEMENTS, ids=IDS)
def test_energy_per_cycle_sign(e):
    theta = e.default_theta()
    w = energy_per_cycle(e, theta, n_cycles=3)
    g_scale = np.abs(cycle_states_force(e, theta)).max()
    if e.dissipative:
        assert w > 1e-6 * g_scale * X_AMP, w
    else:
        assert abs(w) < 1e-7 * g_scale * X_AMP, w


def cycle_states_force(e, theta):
    dx, dv, z = cycle_states(e, theta, n_out=64)
    return e.force(theta, dx, dv, z if e.n_states else None)


@pytest.mark.parametrize("e", [e for e in ELEMENTS if e.dissipative],
                         ids=[repr(e) for e in ELEMENTS if e.dissipative])
def test_dissipation_nonnegative_for_prior_draws(e):
    """Passivity over the admissible region: random in-bounds parameters never generate."""
    rng = np.random.default_rng(7)
    for theta in _draws(e, rng, 2):
        assert energy_per_cycle(e, theta, n_cycles=2) >= 0.0


def _draws(e, rng, n):
    """In-bounds parameter sets: defaults scaled by log-normal factors (sign kept)."""
    out = []
    while len(out) < n:
        th = e.default_theta() * np.exp(rng.normal(0, 0.5, e.n_params))
        if e.validate_theta(th) == 0:
            out.append(th)
    return out


def test_every_element_documents_equation_units_and_priors():
    for e in ELEMENTS:
        assert e.equation, e.name
        for p in e.params:
            assert p.unit and p.doc, (e.name, p.name)
            assert p.inside(p.default), (e.name, p.name, p.default)
            assert e.validate_theta(e.default_theta()) == 0, e.name


def test_default_priors_are_proper_and_support_the_defaults():
    """Every default prior builds a calib distribution whose support holds the default."""
    from calib.priors import make_prior

    for name in EFFECTS:
        e = get_effect(name)
        for p in e.params:
            d = make_prior(p.name, p.prior, p.bounds, p.strict)
            lo, hi = d.support
            assert lo <= p.default <= hi, (name, p.name)
            assert np.isfinite(d.logpdf(p.default)), (name, p.name)
