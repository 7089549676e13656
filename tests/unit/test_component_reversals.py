"""Compiled component integration: steps split at velocity reversals, batch == single,
status codes; the likelihood's mirror transforms (DCT form) equal their 2n-FFT definitions."""

from __future__ import annotations

import numpy as np
import pytest
from _virtual import random_motion
from scipy import fft as sfft

from calib.likelihood._rf_data import _mirror, _mirror_irfft, _mirror_rfft
from sim.effects import BergFriction, BoucWen, LinearSpring, ViscousDamper
from sim.integrate import Status, simulate_component
from sim.integrate.component import _segments, component_force_batch

FS = 512.0
_random_motion = random_motion  # 512 Hz: FS


def test_segments_are_the_velocity_zeros_inside_the_interval():
    rng = np.random.default_rng(0)
    bnd = np.zeros(4)
    for t in range(20000):
        a, b, c = rng.standard_normal(3) * [10.0, 3.0, 0.3]
        if t % 7 == 0:
            c = 0.0  # a reversal exactly at the interval start is not a split
        ns = _segments(a, b, c, 1.0, bnd)
        r = np.roots([a, b, c])
        r = np.sort([x.real for x in r if abs(x.imag) < 1e-12 and 1e-12 < x.real < 1.0])
        assert ns - 1 == len(r)
        np.testing.assert_allclose(bnd[1:ns], r, atol=1e-9)
        assert bnd[0] == 0.0 and bnd[ns] == 1.0


def test_bouc_wen_matches_the_reference_at_four_substeps():
    """Against solve_ivp (DOP853, rtol 1e-10): the kink of |dv| at a reversal is not
    stepped over, so 4 substeps are within 1e-4 of the force scale (without the split:
    2.8e-4 at 4 substeps, measured 2026-12-13)."""
    dx, dv = _random_motion(256, 3)
    iso = LinearSpring() + ViscousDamper() + BoucWen()
    th = [81e3, 20.0, 4000.0, 2e4, 1e4, 1.0]
    ref = simulate_component(iso, th, dx, FS, dv=dv, method="reference")
    assert ref.ok
    sc = np.max(np.abs(ref.G))
    err = {m: np.max(np.abs(simulate_component(iso, th, dx, FS, dv=dv, substeps=m).G
                            - ref.G)) / sc for m in (2, 4)}
    assert err[4] < 1e-4
    assert err[4] < err[2] / 4  # converging


def test_berg_reversal_memory_converges_fast():
    """Berg friction: the reversal force is set at the exact reversal (event at the
    velocity zero), so the force converges at RK4-like rate in the substeps; with the
    memory set at step ends only it was 1.6e-3 at 4 substeps. (RK4 path: by default the
    compiled integrator uses Berg's closed-form path kernel, test_component_path.py.)"""
    dx, dv = _random_motion(1024, 3)
    iso = LinearSpring() + ViscousDamper() + BergFriction()
    th = [81e3, 20.0, 0.05, 2e-5]
    G = {m: simulate_component(iso, th, dx, FS, dv=dv, substeps=m, path_kernels=False).G
         for m in (2, 4, 64)}
    sc = np.max(np.abs(G[64]))
    e2, e4 = (np.max(np.abs(G[m] - G[64])) / sc for m in (2, 4))
    assert e4 < 2e-5
    assert e4 < e2 / 16


def test_batch_rows_equal_single_simulations_and_keep_status_codes():
    dx, dv = _random_motion(512, 5)
    iso = LinearSpring() + ViscousDamper() + BoucWen()
    good = [81e3, 20.0, 4000.0, 2e4, 1e4, 1.0]
    stiff = [81e3, 20.0, 4000.0, 1e12, 1e12, 1.0]  # h |dz'/dz| >> 2.5
    T = np.array([good, stiff, good])
    mdx = 0.9 * np.max(np.abs(dx))
    G, st, nv = component_force_batch(iso, T, dx, dv, FS, substeps=3)
    for j in range(3):
        s = simulate_component(iso, T[j], dx, FS, dv=dv, substeps=3)
        # same loop; the single path re-evaluates dv from its spline (rounding); a
        # diverging row (the stiff one) amplifies rounding by ~1e6 a step (FMA
        # contraction differs between compiled variants), so its values are no result
        assert st[j] == s.status and nv[j] == s.n_valid
        if st[j] == Status.OK:
            np.testing.assert_allclose(G[j], s.G, rtol=1e-12, atol=1e-12 * np.abs(s.G).max())
    assert st[0] == st[2] == Status.OK
    # from z0 = 0 the finite-difference check has no state scale: DIVERGED first
    assert st[1] in (Status.UNSTABLE_STEP, Status.DIVERGED) and 0 < nv[1] < dx.size
    assert np.all(G[1, nv[1]:] == 0.0)
    G2, st2, nv2 = component_force_batch(iso, T[:1], dx, dv, FS, max_abs_dx=mdx)
    k = int(np.argmax(np.abs(dx) > mdx))
    assert st2[0] == Status.MULTIVALUED and nv2[0] == k and np.all(G2[0, k:] == 0.0)


@pytest.mark.parametrize("m", [1, 37, 1000, 1001])
def test_mirror_transforms_equal_their_fft_definitions(m):
    rng = np.random.default_rng(m)
    n = 1000
    x = rng.standard_normal((3, n))
    Y = sfft.rfft(_mirror(x), axis=-1)
    np.testing.assert_allclose(_mirror_rfft(x, min(m, n)), Y[:, :min(m, n)],
                               rtol=0, atol=1e-10 * np.abs(Y).max())
    X = rng.standard_normal((3, m)) + 1j * rng.standard_normal((3, m))
    ref = sfft.irfft(X, 2 * n, axis=-1)[:, :n]
    np.testing.assert_allclose(_mirror_irfft(X, n), ref, rtol=0,
                               atol=1e-12 * np.abs(ref).max())


def test_band_window_in_dct_form_equals_the_mirrored_fft_definition():
    """_Prepared.band (DCT form) == irfft(W rfft(mirror x))[:n] (band_apply)."""
    import types

    from calib.likelihood._rf_data import _Prepared
    from sim.measure.restoring_force import band_apply, band_window

    n = 4096
    x = np.random.default_rng(1).standard_normal((2, n))
    _, W2n = band_window(2 * n, FS, (16.0, 200.0))
    got = _Prepared.band(types.SimpleNamespace(n=n, W2n=W2n, periodic=False), x)
    ref = band_apply(x, FS, (16.0, 200.0))
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12 * np.abs(ref).max())
