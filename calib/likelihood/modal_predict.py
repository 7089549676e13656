"""Effective modes of a rig + isolator at force levels, batched over parameter sets: the
prediction side of :mod:`calib.likelihood.modal_table` (see its docstring for the physics).

* linear isolator: complex modes of the rig with k_d, c (cached state matrix);
* s.d.o.f. rig + Eq. 8 (LinearSpring + ViscousDamper + one PowerLawStiffness): compiled
  closed-form Gaussian equivalent linearisation (:func:`_sdof_power_kernel`);
* anything else: :func:`sim.linearize.core.equivalent_linearization`.
"""

from __future__ import annotations

import math

import numpy as np

from sim.effects import Isolator, LinearSpring, PowerLawStiffness, ViscousDamper
from sim.errors import ParameterError
from sim.jit import cached_njit
from sim.linearize.core import LinStatus, equivalent_linearization
from sim.linearize.spectral import modes
from sim.rigs import MdofRig, SdofRig
from sim.structure import sdof_structure

__all__ = ["ModalPredictor", "RIG_ALIASES", "power_law_names", "mdof_needs_beam_damping",
           "sdof_variance"]

#: rig parameter aliases: k_r sets both clamp rotational springs (paper §6)
RIG_ALIASES = {"k_r": ("k_r0", "k_rL")}


class ModalPredictor:
    """Effective modes of a rig + isolator at the table's levels, batched over theta.

    Args:
        rig: base :class:`SdofRig` / :class:`MdofRig` (fixed rig parameters applied).
        isolator: the isolator composition (``sim.effects``).
        param_names: columns of ``theta_full``: the isolator's parameters first (in
            ``isolator.param_names`` order), then free rig parameters, then any others
            (ignored here, e.g. model-error scales).
        rig_params: the free rig parameter names among ``param_names`` (``k_r`` sets
            k_r0 = k_rL).
        levels: (L,) r.m.s. force levels (N); band_hz: white-force band (Hz).
        n_modes: modes to return; n_elements: FE elements of the m.d.o.f. beam.
        tol: relative tolerance of the linearisation fixed point.
        gamma_ref_m: if given (m), every PowerLawStiffness coefficient is parametrised by
            the dimensionless eps = gamma x_ref^(alpha-1) / k_lin (name ``eps_gamma``,
            :func:`power_law_names`): the relative stiffness change of Eq. 8 at the
            deflection x_ref. gamma's unit N/m^alpha changes with alpha, so (alpha, gamma)
            form a curved ridge (gamma ~ x^-(alpha-1) at micrometres) that optimisers and
            ensemble samplers cross badly; (alpha, eps) is nearly orthogonal.

    ``__call__(theta_full (N, P)) -> (f (N, L, n_modes) Hz, zeta (N, L, n_modes), ok (N, L))``
    with finite values everywhere (0 where not ok).
    """

    def __init__(self, rig, isolator: Isolator, param_names, rig_params=(), *, levels,
                 band_hz=(0.0, 1024.0), n_modes=1, n_elements=4, tol=1e-10, max_iter=200,
                 gamma_ref_m=None):
        self.rig = rig
        self.iso = isolator if isinstance(isolator, Isolator) else Isolator(isolator)
        self.param_names = tuple(param_names)
        self.n_iso = self.iso.n_params
        self.gamma_ref_m = None if gamma_ref_m is None else float(gamma_ref_m)
        names, self._eps_cols = power_law_names(self.iso, self.gamma_ref_m)
        if self.param_names[:self.n_iso] != names:
            raise ParameterError("param_names", f"the isolator's parameters {names} first",
                                 self.param_names)
        self.rig_params = tuple(rig_params)
        self.rig_cols = [self.param_names.index(n) for n in self.rig_params]
        self.levels = np.asarray(levels, float)
        self.band = (float(band_hz[0]), float(band_hz[1]))
        self.n_modes = int(n_modes)
        self.n_elements = int(n_elements)
        self.tol, self.max_iter = float(tol), int(max_iter)
        self.kind = "sdof" if isinstance(rig, SdofRig) else "mdof"
        types = [type(e) for e in self.iso.elements]
        self.linear = all(t in (LinearSpring, ViscousDamper) for t in types)
        self.fast_power = (self.kind == "sdof" and not self.linear
                           and all(t in (LinearSpring, ViscousDamper, PowerLawStiffness)
                                   for t in types) and types.count(PowerLawStiffness) == 1)
        if self.fast_power:
            k = types.index(PowerLawStiffness)
            self._ia = self.iso.param_slices[k].start  # alpha; gamma is next
            # the fused kernel's validity test (these three elements have no joint
            # constraints: validate_theta == every parameter inside its Param bounds)
            ps = self.iso.params
            self._fp_lo = np.array([p.bounds[0] for p in ps], float)
            self._fp_hi = np.array([p.bounds[1] for p in ps], float)
            self._fp_strict = np.array([p.strict for p in ps], np.bool_)
            self._fp_inf = np.array([p.allow_inf for p in ps], np.bool_)
            ks, cs = self.iso.linear_indices()
            self._fp_k = np.array(ks, np.intp)
            self._fp_c = np.array(cs, np.intp)
        self._structure = None if self.rig_params else self._build_structure(rig)
        self._lin_cache = None
        if self.kind == "sdof" and self.n_modes != 1:
            raise ParameterError("modes", "mode 1 only for an s.d.o.f. rig", self.n_modes)

    @property
    def method(self) -> str:
        if self.linear:
            return "linear modes (level-independent)"
        if self.fast_power:
            return "equivalent linearisation, closed-form s.d.o.f. Eq. 8 path"
        return "equivalent linearisation (sim.linearize)"

    # structure -----------------------------------------------------------------------
    def _rig_batch(self, theta):
        over = {}
        for n, j in zip(self.rig_params, self.rig_cols, strict=True):
            for target in RIG_ALIASES.get(n, (n,)):
                over[target] = theta[:, j]
        return self.rig.replace(**over)

    def _build_structure(self, rig):
        if isinstance(rig, SdofRig):
            return sdof_structure(rig)
        from sim.beam.fe import mdof_structure
        return mdof_structure(rig, self.n_elements)

    def structure(self, theta):
        if self._structure is not None:
            return self._structure
        return self._build_structure(self._rig_batch(theta))

    # prediction ----------------------------------------------------------------------
    def physical(self, theta_full) -> np.ndarray:
        """theta_full with every eps_gamma column converted to gamma (N/m^alpha)."""
        t = np.array(theta_full, dtype=float)
        if self._eps_cols:
            k_lin = np.asarray(self.iso.linear_coefficients(t[:, :self.n_iso])[0], float)
            k_lin = np.broadcast_to(k_lin.reshape(-1), (t.shape[0],))
            for ja, jg in self._eps_cols:
                with np.errstate(all="ignore"):
                    t[:, jg] = t[:, jg] * k_lin / self.gamma_ref_m ** (t[:, ja] - 1.0)
        return t

    def __call__(self, theta_full):
        if self.fast_power:
            return self._fused(theta_full)
        t = self.physical(theta_full)
        N, L, M = t.shape[0], self.levels.size, self.n_modes
        f = np.zeros((N, L, M))
        z = np.zeros((N, L, M))
        ok = np.zeros((N, L), bool)
        if N == 0:
            return f, z, ok
        th = t[:, :self.n_iso]
        with np.errstate(all="ignore"):
            valid = (self.iso.validate_theta(th) == 0) & np.all(np.isfinite(t), axis=1)
        if self.rig_params:
            valid &= np.all(t[:, self.rig_cols] > 0, axis=1)
        idx = np.flatnonzero(valid)
        if idx.size == 0:
            return f, z, ok
        sub = t[idx]
        with np.errstate(all="ignore"):
            if self.linear:
                fs, zs, oks = self._linear(sub)
                fs = np.repeat(fs[:, None], L, 1)
                zs = np.repeat(zs[:, None], L, 1)
                oks = np.repeat(oks[:, None], L, 1)
            elif self.fast_power:
                fs, zs, oks = self._sdof_power(sub)
            else:
                fs, zs, oks = self._generic(sub)
        oks &= np.all(np.isfinite(fs) & np.isfinite(zs) & (fs > 0) & (zs < 1), axis=-1)
        f[idx] = np.where(oks[..., None], fs, 0.0)
        z[idx] = np.where(oks[..., None], zs, 0.0)
        ok[idx] = oks
        return f, z, ok

    def _linear(self, t):
        k, c = (np.asarray(a, float).reshape(-1) for a in
                self.iso.linear_coefficients(t[:, :self.n_iso]))
        st = self.structure(t)
        n = st.n_dof
        M = np.broadcast_to(st.M, (t.shape[0], n, n))
        if n == 1:
            m = M[:, 0, 0]
            wn = np.sqrt(np.where(k > 0, k, np.nan) / m)
            zeta = c / (2.0 * m * wn)
            ok = (k > 0) & (zeta < 1.0) & (zeta >= 0)
            return (np.nan_to_num(wn / (2 * np.pi))[:, None], np.nan_to_num(zeta)[:, None],
                    ok)
        if self._structure is not None and self._lin_cache is not None:
            MK, MC, Maa = self._lin_cache
        else:
            a = st.isolator_vector()
            Minv = np.linalg.inv(M)
            MK, MC, Maa = Minv @ st.K, Minv @ st.C, Minv @ np.outer(a, a)
            if self._structure is not None:
                self._lin_cache = (MK[:1], MC[:1], Maa[:1])
        A = np.zeros((t.shape[0], 2 * n, 2 * n))
        A[:, :n, n:] = np.eye(n)
        A[:, n:, :n] = -(MK + k[:, None, None] * Maa)
        A[:, n:, n:] = -(MC + c[:, None, None] * Maa)
        fin = np.all(np.isfinite(A), axis=(1, 2))
        A[~fin] = 0.0
        lam = np.linalg.eigvals(A)
        scale = np.max(np.abs(lam), axis=-1) + 1e-300
        stable = fin & np.all(lam.real <= 1e-9 * scale[:, None], axis=-1) & (k > 0)
        fm, zm = modes(lam, self.n_modes)
        return fm, zm, stable

    def _sdof_power(self, t):
        """Closed-form Gaussian linearisation of m1 x'' + c x' + k_d x - gamma x|x|^(a-1) = f
        (paper Eq. 8 on the s.d.o.f. rig), compiled (:func:`_sdof_power_kernel`)."""
        N, L = t.shape[0], self.levels.size
        k_lin, c_lin = (np.ascontiguousarray(np.asarray(a, float).reshape(-1)) for a in
                        self.iso.linear_coefficients(t[:, :self.n_iso]))
        alpha = np.ascontiguousarray(t[:, self._ia])
        gamma = np.ascontiguousarray(t[:, self._ia + 1])
        m = float(np.asarray(self.rig.m1, float))
        lo, hi = self.band
        G0 = self.levels ** 2 / (hi - lo)
        f = np.zeros((N, L))
        z = np.zeros((N, L))
        ok = np.zeros((N, L), np.bool_)
        _sdof_power_kernel(k_lin, c_lin, m, alpha, gamma, G0, 2 * np.pi * lo, 2 * np.pi * hi,
                           self.tol, self.max_iter, f, z, ok)
        return f[..., None], z[..., None], ok

    def _fused(self, theta_full):
        """The s.d.o.f. Eq. 8 path in one compiled call per batch (validity, eps -> gamma,
        fixed point): the same answers as the generic route through :meth:`physical`,
        ``validate_theta`` and :meth:`_sdof_power`, without its ~15 array passes."""
        t = np.ascontiguousarray(theta_full, dtype=float)
        N, L = t.shape[0], self.levels.size
        f = np.zeros((N, L))
        z = np.zeros((N, L))
        ok = np.zeros((N, L), np.bool_)
        if N == 0:
            return f[..., None], z[..., None], ok
        if self.rig_params:
            over = self._rig_batch(t)
            m = np.broadcast_to(np.asarray(over.m1, float), (N,))
            rig_ok = np.all(t[:, self.rig_cols] > 0, axis=1)
        else:
            m = np.full(N, float(np.asarray(self.rig.m1, float)))
            rig_ok = np.ones(N, np.bool_)
        lo, hi = self.band
        _fused_kernel(t, self.n_iso, self._fp_lo, self._fp_hi, self._fp_strict, self._fp_inf,
                      self._fp_k, self._fp_c, self._ia,
                      0.0 if self.gamma_ref_m is None else self.gamma_ref_m,
                      np.ascontiguousarray(m, dtype=float), np.ascontiguousarray(rig_ok),
                      self.levels ** 2 / (hi - lo), 2 * np.pi * lo, 2 * np.pi * hi,
                      self.tol, self.max_iter, f, z, ok)
        return f[..., None], z[..., None], ok

    def _generic(self, t):
        st = self.structure(t)
        r = equivalent_linearization(st, self.iso, t[:, :self.n_iso], level_rms_n=self.levels,
                                     band_hz=self.band, tol=self.tol,
                                     max_iter=self.max_iter, n_modes=self.n_modes)
        f = r.f_n.reshape(t.shape[0], self.levels.size, self.n_modes)
        z = r.zeta.reshape(t.shape[0], self.levels.size, self.n_modes)
        ok = (r.status == LinStatus.OK).reshape(t.shape[0], self.levels.size)
        return f, z, ok & (r.k_static.reshape(ok.shape) > 0)


# ---------------------------------------------------------------------------------------
@cached_njit
def _sdof_variance(k, c, m, G0, w_lo, w_hi):
    """Exact band-limited displacement variance of m x'' + c x' + k x = f (flat one-sided
    force PSD G0 N^2/Hz on [w_lo, w_hi] rad/s); NaN if unstable or degenerate.

    With w_lo = 0 and w_hi >= 3 w_n: int_0^W |H|^2 dw = pi / (2 k c) minus the tail
    int_W^inf, |H|^2 = (m w^2)^-2 sum_j U_j(b) (w_n/w)^(2j), b = 1 - 2 zeta^2 (Chebyshev
    U: the generating function of 1 / (1 - 2 b u + u^2)), integrated term by term (real
    arithmetic, converges like (w_n/W)^2 <= 1/9 per term, to 1e-16 relative). Otherwise the
    partial-fraction formula of ``sim.linearize.spectral`` for the two poles."""
    if k > 0.0 and c > 0.0 and w_lo == 0.0:
        wn2 = k / m
        u = wn2 / (w_hi * w_hi)
        if u <= 1.0 / 9.0:
            b = 1.0 - c * c / (2.0 * m * k)
            u_prev, u_cur = 1.0, 2.0 * b
            tail = 1.0 / 3.0
            term = 1.0
            for j in range(1, 40):
                term *= u
                add = u_cur * term / (3.0 + 2.0 * j)
                tail += add
                u_prev, u_cur = u_cur, 2.0 * b * u_cur - u_prev
                if abs(add) < 1e-17 * tail:
                    break
            tail /= m * m * w_hi ** 3
            return G0 / (2.0 * np.pi) * (np.pi / (2.0 * k * c) - tail)
    disc = np.sqrt(complex(c * c - 4.0 * m * k))
    l1 = (-c + disc) / (2.0 * m)
    l2 = (-c - disc) / (2.0 * m)
    if not (l1.real < 0.0 and l2.real < 0.0) or abs(l1 - l2) < 1e-12 * abs(l1):
        return np.nan
    R = (1.0 / (m * (l1 - l2)), -1.0 / (m * (l1 - l2)))
    lam = (l1, l2)
    Iv = (-1j * (np.log(1j * w_hi - l1) - np.log(1j * w_lo - l1)),
          -1j * (np.log(1j * w_hi - l2) - np.log(1j * w_lo - l2)))
    s = 0.0
    for r in range(2):
        for q in range(2):
            D = -1.0 / (lam[r] + np.conj(lam[q]))
            s += (R[r] * np.conj(R[q]) * D * (Iv[r] + np.conj(Iv[q]))).real
    return G0 / (2.0 * np.pi) * s


@cached_njit
def _sdof_power_kernel(k_lin, c, m, alpha, gamma, G0, w_lo, w_hi, tol, max_iter,
                       f_out, z_out, ok_out):
    """Per set n and level l: fixed point sigma = sigma_x(k_eq(sigma)) with
    k_eq = k_lin - gamma sigma^(alpha-1) 2^((alpha+1)/2) Gamma(alpha/2 + 1) / sqrt(pi)
    (E[x G_nl] / sigma^2 of the Gaussian absolute moment), iterated as
    ``equivalent_linearization`` does (relative change of sigma < tol). Valid (ok) when
    converged, k_eq > 0, zeta < 1 and the tangent k_lin - alpha gamma |x|^(alpha-1) > 0
    for |x| <= 5 sigma (not MULTIVALUED). Writes f (Hz), zeta and ok."""
    for n in range(k_lin.shape[0]):
        a = alpha[n]
        g = gamma[n]
        coef = math.exp(0.5 * (a + 1.0) * math.log(2.0) + math.lgamma(0.5 * a + 1.0)
                        - 0.5 * math.log(math.pi))
        for lv in range(G0.shape[0]):
            ok_out[n, lv] = False
            if k_lin[n] <= 0.0:
                continue
            v = _sdof_variance(k_lin[n], c[n], m, G0[lv], w_lo, w_hi)
            if not v > 0.0:
                continue
            sig = math.sqrt(v)
            conv = False
            k = k_lin[n]
            for _ in range(max_iter):
                k = k_lin[n] - g * coef * sig ** (a - 1.0)
                if not k > 0.0:
                    break
                v = _sdof_variance(k, c[n], m, G0[lv], w_lo, w_hi)
                if not v > 0.0:
                    break
                s_new = math.sqrt(v)
                ch = abs(math.log(s_new / sig))
                sig = s_new
                if ch < tol:
                    conv = True
                    break
            if not conv:
                continue
            k = k_lin[n] - g * coef * sig ** (a - 1.0)
            if not k > 0.0:
                continue
            if g > 0.0 and k_lin[n] - a * g * (5.0 * sig) ** (a - 1.0) <= 0.0:
                continue
            wn = math.sqrt(k / m)
            zeta = c[n] / (2.0 * m * wn)
            if not zeta < 1.0:
                continue
            f_out[n, lv] = wn / (2.0 * math.pi)
            z_out[n, lv] = zeta
            ok_out[n, lv] = True


@cached_njit(nogil=True)  # the convergence-check thread runs meanwhile
def _fused_kernel(t, n_iso, lo, hi, strict, allow_inf, kcols, ccols, ia, x_ref, m, rig_ok,
                  G0, w_lo, w_hi, tol, max_iter, f_out, z_out, ok_out):
    """Per set n: isolator parameters inside their bounds (``Param.inside``) and every
    column finite, k_lin / c_lin summed, gamma = eps k_lin / x_ref^(alpha-1) when
    x_ref > 0, then :func:`_sdof_power_kernel` for that set (f, zeta, ok per level)."""
    P = t.shape[1]
    one_k = np.empty(1)
    one_c = np.empty(1)
    one_a = np.empty(1)
    one_g = np.empty(1)
    one_m = 0.0
    for n in range(t.shape[0]):
        valid = rig_ok[n]
        for j in range(P):
            v = t[n, j]
            if j < n_iso:
                if np.isnan(v) or (np.isinf(v) and not allow_inf[j]):
                    valid = False
                if strict[j, 0]:
                    if not v > lo[j]:
                        valid = False
                elif not v >= lo[j]:
                    valid = False
                if strict[j, 1]:
                    if not v < hi[j]:
                        valid = False
                elif not v <= hi[j]:
                    valid = False
            elif not np.isfinite(v):
                valid = False
        if not valid:
            continue
        k = 0.0
        for j in kcols:
            k += t[n, j]
        c = 0.0
        for j in ccols:
            c += t[n, j]
        a = t[n, ia]
        g = t[n, ia + 1]
        if x_ref > 0.0:
            g = g * k / x_ref ** (a - 1.0)
            if not np.isfinite(g):
                continue
        one_k[0], one_c[0], one_a[0], one_g[0] = k, c, a, g
        one_m = m[n]
        _sdof_power_kernel(one_k, one_c, one_m, one_a, one_g, G0, w_lo, w_hi, tol,
                           max_iter, f_out[n:n + 1], z_out[n:n + 1], ok_out[n:n + 1])


def power_law_names(iso: Isolator, gamma_ref_m=None):
    """(isolator parameter names with each PowerLawStiffness gamma renamed ``eps_gamma``
    (suffix kept) when ``gamma_ref_m`` is given, [(alpha column, gamma column)])."""
    names = list(iso.param_names)
    cols = []
    if gamma_ref_m is not None:
        for e, ps in zip(iso.elements, iso.param_slices, strict=True):
            if isinstance(e, PowerLawStiffness):
                names[ps.start + 1] = "eps_" + names[ps.start + 1]
                cols.append((ps.start, ps.start + 1))
    return tuple(names), cols


def mdof_needs_beam_damping(rig) -> bool:
    """True for an m.d.o.f. rig without beam damping (undamped beam modes have infinite
    band-limited variance: the equivalent linearisation needs zeta_beam > 0)."""
    return isinstance(rig, MdofRig) and not np.all(np.asarray(rig.zeta_beam) > 0)


#: public name of the band-limited s.d.o.f. variance kernel (calib.problem's starting
#: pivots use it; the kernel keeps its private name next to its numba decorator)
sdof_variance = _sdof_variance
