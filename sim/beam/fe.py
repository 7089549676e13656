"""Lumped finite-element model of the m.d.o.f. rig: the linear part of paper Eq. 7.

The beam of :class:`sim.rigs.MdofRig` is modelled with Euler-Bernoulli Hermite cubic
elements (paper §7, ref. [33]); m1 is an extra DOF, m2 and I2 sit at the node at a2, the
end supports are springs (``inf``: the DOF is removed, finite: a spring is added, ``0``:
free). The result is a :class:`sim.structure.LinearStructure` -- M, C, K of the rig
*without the isolator* plus the isolator's DOF pair (m1, w at a) -- that the integrators,
the linearisation and the functions below share. The isolator's linear k_d and c are added
by :func:`with_linear_isolator`; the non-linear terms a_j y_j of Eq. 7 by the effects.

Mesh. Nodes are placed at 0, a, a2 and L for any 0 <= a, a2 <= L; the ``n_elements``
elements are split over the (up to three) segments so that the largest element is as short
as possible, each segment divided uniformly (see ``_hermite.build_mesh``). A batch shares
one topology (element counts from the batch-mean segment lengths); node positions follow
each parameter set.

DOFs. ``"m1"`` first, then the free beam DOFs node by node, ``"w{k}"`` (m) and ``"t{k}"``
(rad) for node k = 0..N counted from y = 0. For a clamped-clamped beam of N_be elements
the full model has N_T = 2 (N_be - 1) + 1 DOFs, as in the paper.

Mass. ``"consistent"`` (the paper's symmetric non-diagonal M_L; frequencies converge from
above at O(h^4)) or ``"lumped"`` (diagonal HRZ lumping, rotary term rhoA h^3/78 per element
end; converges at O(h^2) because of that rotary term).

Reductions.
* ``"rotations"`` -- the paper's co-ordinate reduction (M_L^cr, N_T = (N_be - 1) + 1): the
  rotations are condensed out of K statically, K_tt - K_tr K_rr^-1 K_rt (exact for loads
  on the translations, so statics stay exact), and M is the diagonal lumped translational
  mass rhoA (h_left + h_right)/2 per node plus m2. I2 needs a rotational DOF, so it is NOT
  in this model (as the paper says); ``FEStructure.includes_I2`` records it. For the
  paper's rig and isolators, N_be = 4 puts f1, f2 within 0.05 % of the converged model
  (bounded a posteriori by :func:`residual_frequency_bounds`); its third frequency, the
  I2 mode, is far too high, as the paper notes.
* ``"guyan"`` -- Guyan (static) condensation of the (consistent or lumped) model onto
  master DOFs: by default all free translations, or the names in ``masters`` (m1 and the
  isolator's beam DOF are always masters; the default adds the rotation at a2 when I2 > 0,
  so I2 stays exact). K_r = T^T K T, M_r = T^T M T with
  T = [I; -K_ss^-1 K_sm]; a Rayleigh-Ritz model, so its frequencies bound the full
  model's from above.

Damping (proportional, paper §7 "assuming proportional damping for the beam"). Computed on
the bare beam on its supports, in the model's own coordinates, *before* m1, m2 and I2 are
added (paper's order): ``"rayleigh"`` C = alpha M_b + beta K_b with
alpha = 2 zeta w1 w2/(w1 + w2), beta = 2 zeta/(w1 + w2), so the first two elastic modes of
the bare beam (w_i rad/s) have damping ratio zeta_beam exactly (higher modes more, as the
stiffness term grows); one elastic mode only: beta = 2 zeta/w1. The mass term also damps
rigid-body motion of a free beam: prefer ``"modal"`` there, C = M_b Phi diag(2 zeta w_i)
Phi^T M_b (every bare-beam mode at zeta_beam, rigid-body modes undamped).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from ..errors import ParameterError
from ..rigs import MdofRig
from ..structure import LinearStructure
from . import _hermite as hm
from ._fe_solve import frf, mode_shapes, natural_frequencies, with_linear_isolator

__all__ = [
    "FEStructure",
    "mdof_structure",
    "with_linear_isolator",
    "natural_frequencies",
    "mode_shapes",
    "frf",
    "deflection",
    "residual_frequency_bounds",
]

_MASSES = ("consistent", "lumped")
_REDUCTIONS = (None, "rotations", "guyan")
_DAMPINGS = ("rayleigh", "modal")


@dataclass(frozen=True)
class FEStructure(LinearStructure):
    """A :class:`LinearStructure` built by :func:`mdof_structure`, with its mesh.

    Extra attributes:
        nodes: node positions y_k (m), shape B + (N_be + 1,).
        full_dofs: m1 and the free beam DOFs of the unreduced model.
        transform: T, shape B + (len(full_dofs), n_dof): unreduced DOFs = T @ model DOFs
            (static recovery of the condensed DOFs); None without reduction (identity).
        mass, reduction, damping: the options used.
        includes_I2: False for ``reduction="rotations"`` (no rotational DOF for I2).
        rayleigh: (alpha 1/s, beta s), each of shape B, for ``damping="rayleigh"``.
    """

    nodes: np.ndarray | None = None
    full_dofs: tuple[str, ...] = ()
    transform: np.ndarray | None = None
    mass: str = "consistent"
    reduction: str | None = None
    damping: str = "rayleigh"
    includes_I2: bool = True
    rayleigh: tuple | None = None


def _name(g: int) -> str:
    return f"{'wt'[g % 2]}{g // 2}"


def _parse(name: str) -> tuple[int, int]:
    """'w3' -> (3, 0), 't3' -> (3, 1)."""
    return int(name[1:]), "wt".index(name[0])


def _sub(A, rows, cols):
    return A[..., rows, :][..., :, cols]


def _bare_beam_damping(Mb, Kb, zeta, kind, lam_scale):
    """Proportional damping of the bare beam (see module doc); returns (C_b, rayleigh).

    Modes with w^2 <= 1e-12 lam_scale (lam_scale = EI/(rhoA h_min^4), shape B, the
    element eigenvalue scale) are rigid-body modes and are skipped by the Rayleigh fit.
    """
    zeta = np.asarray(zeta, dtype=float)
    if Kb.shape[-1] == 0:
        return np.zeros_like(Kb), None
    if kind == "modal":
        lam, phi = scipy.linalg.eigh(Kb, Mb)
        w = np.sqrt(np.clip(lam, 0.0, None))
        Mphi = Mb @ phi
        return (Mphi * (2 * zeta[..., None] * w)[..., None, :]) @ np.swapaxes(Mphi, -1, -2), None
    if not np.any(zeta > 0):
        return np.zeros_like(Kb), (np.zeros(zeta.shape), np.zeros(zeta.shape))
    lam = scipy.linalg.eigh(Kb, Mb, eigvals_only=True)
    n_rigid = np.sum(lam <= 1e-12 * np.asarray(lam_scale)[..., None], axis=-1)
    n = lam.shape[-1]
    lam = np.clip(lam, 0.0, None)
    w1 = np.sqrt(np.take_along_axis(lam, np.minimum(n_rigid, n - 1)[..., None], -1)[..., 0])
    w2 = np.sqrt(np.take_along_axis(lam, np.minimum(n_rigid + 1, n - 1)[..., None], -1)[..., 0])
    two = n_rigid + 1 < n
    one = n_rigid + 1 == n  # a single elastic mode: stiffness-proportional only
    with np.errstate(divide="ignore", invalid="ignore"):
        alpha = np.where(two, 2 * zeta * w1 * w2 / (w1 + w2), 0.0)
        beta = np.where(two, 2 * zeta / (w1 + w2), np.where(one, 2 * zeta / w1, 0.0))
    return alpha[..., None, None] * Mb + beta[..., None, None] * Kb, (alpha, beta)


def mdof_structure(rig: MdofRig, n_elements: int, *, mass: str | None = None,
                   reduction: str | None = None, masters=None,
                   damping: str = "rayleigh") -> FEStructure:
    """FE model of the m.d.o.f. rig without its isolator (linear part of Eq. 7).

    Args:
        rig: the rig; its numeric fields may be arrays (a batch). k_d, c and eta are the
            isolator's and are not used here (see :func:`with_linear_isolator`).
        n_elements: number of beam elements N_be (>= number of segments between the
            distinct points 0, a, a2, L).
        mass: ``"consistent"`` (default) or ``"lumped"``; with ``reduction="rotations"``
            only ``"lumped"`` (the default there).
        reduction: None, ``"rotations"`` or ``"guyan"`` (module doc).
        masters: Guyan masters, DOF names such as ``("w2", "w4")`` of the unreduced mesh;
            default all free translations (+ the rotation at a2 if I2 > 0). m1 and the
            isolator's beam DOF are always added.
        damping: ``"rayleigh"`` (default) or ``"modal"`` proportional beam damping.

    Returns:
        FEStructure with M (kg, kg m^2), C, K of shape B + (n, n), B the broadcast shape of
        the rig parameters other than k_d, c, eta; ``isolator = (0, j)`` with j the beam
        DOF at a (None if that DOF is clamped); ``drive = 0`` (m1).

    Raises:
        ParameterError: naming ``rig``, ``n_elements``, ``mass``, ``reduction``,
            ``masters``, ``damping``, ``a``/``a2`` or a support spring.
    """
    if not isinstance(rig, MdofRig):
        raise ParameterError("rig", "an MdofRig", type(rig).__name__)
    if reduction not in _REDUCTIONS:
        raise ParameterError("reduction", "None, 'rotations' or 'guyan'", reduction)
    if mass is None:
        mass = "lumped" if reduction == "rotations" else "consistent"
    if mass not in _MASSES:
        raise ParameterError("mass", "'consistent' or 'lumped'", mass)
    if reduction == "rotations" and mass != "lumped":
        raise ParameterError("mass", "'lumped' (or None) with reduction='rotations': the "
                             "paper's co-ordinate reduction uses a diagonal lumped mass", mass)
    if damping not in _DAMPINGS:
        raise ParameterError("damping", "'rayleigh' or 'modal'", damping)
    if masters is not None and reduction != "guyan":
        raise ParameterError("masters", "None unless reduction='guyan'", masters)

    names = ("L", "width", "thickness", "E", "rho", "m1", "m2", "I2", "a", "a2",
             "zeta_beam", "k_t0", "k_r0", "k_tL", "k_rL")
    B = np.broadcast_shapes(*(np.shape(getattr(rig, n)) for n in names))
    P = {n: np.broadcast_to(np.asarray(getattr(rig, n), dtype=float), B) for n in names}
    EI = np.broadcast_to(np.asarray(rig.EI, dtype=float), B)
    rhoA = np.broadcast_to(np.asarray(rig.rhoA, dtype=float), B)

    mesh = hm.build_mesh(P["L"], P["a"], P["a2"], n_elements)
    N = mesh.n_elements
    h = mesh.lengths
    Kb = hm.assemble(hm.element_stiffness(EI, h))
    Me = hm.element_mass_consistent(rhoA, h) if mass == "consistent" else \
        hm.element_mass_lumped(rhoA, h)
    Mb = hm.assemble(Me)
    Ma = np.zeros_like(Mb)
    g2 = 2 * mesh.node_a2
    Ma[..., g2, g2] = P["m2"]
    Ma[..., g2 + 1, g2 + 1] = P["I2"]

    constrained = []
    for g, n in ((0, "k_t0"), (1, "k_r0"), (2 * N, "k_tL"), (2 * N + 1, "k_rL")):
        inf = np.isinf(P[n])
        if inf.all():
            constrained.append(g)
        elif inf.any():
            raise ParameterError(n, "the same support type for every parameter set of the "
                                 "batch (all inf, rigid, or all finite)")
        else:
            Kb[..., g, g] += P[n]
    free = [g for g in range(2 * N + 2) if g not in constrained]
    full_dofs = ("m1",) + tuple(_name(g) for g in free)
    Kf, Mf, Maf = (_sub(A, free, free) for A in (Kb, Mb, Ma))
    nf = len(free)
    includes_I2 = True

    if reduction is None:
        keep = list(range(nf))
        Tb = None
        Kr, Mr, Mar = Kf, Mf, Maf
    else:
        g_a = 2 * mesh.node_a
        if reduction == "rotations":
            keep = [i for i, g in enumerate(free) if g % 2 == 0]
            includes_I2 = False
        else:
            if masters is None:
                keep = [i for i, g in enumerate(free) if g % 2 == 0
                        or (g == g2 + 1 and np.any(P["I2"] > 0))]
            else:
                want = [masters] if isinstance(masters, str) else list(masters)
                bad = [m for m in want if m != "m1" and m not in full_dofs[1:]]
                if bad:
                    raise ParameterError("masters", "names of free beam DOFs of this mesh ("
                                         + ", ".join(full_dofs[1:4]) + ", ...)", bad)
                keep = sorted({full_dofs.index(m) - 1 for m in want if m != "m1"})
            if g_a in free and free.index(g_a) not in keep:
                keep = sorted(keep + [free.index(g_a)])
        slaves = [i for i in range(nf) if i not in keep]
        Tb = np.zeros(B + (nf, len(keep)))
        Tb[..., keep, np.arange(len(keep))] = 1.0
        if slaves:
            Kss = _sub(Kf, slaves, slaves)
            try:  # a free slave set (rigid-body motion with masters fixed) is singular
                ok = np.all(np.linalg.cond(Kss) < 1e13)
                S = np.linalg.solve(Kss, _sub(Kf, slaves, keep))
            except np.linalg.LinAlgError:
                ok = False
            if not ok or not np.all(np.isfinite(S)):
                raise ParameterError("masters", "a master set that leaves the slave DOFs "
                                     "restrained (K_ss non-singular)", masters)
            Tb[..., slaves, :] = -S
        Tt = np.swapaxes(Tb, -1, -2)
        Kr = Tt @ Kf @ Tb
        Kr = 0.5 * (Kr + np.swapaxes(Kr, -1, -2))
        if reduction == "rotations":
            nodal = np.zeros(B + (N + 1,))
            nodal[..., :-1] += 0.5 * rhoA[..., None] * h
            nodal[..., 1:] += 0.5 * rhoA[..., None] * h
            kn = [free[i] // 2 for i in keep]
            Mr = nodal[..., kn][..., :, None] * np.eye(len(keep))
            Mar = np.zeros_like(Mr)
            if g2 in free:
                j = keep.index(free.index(g2))
                Mar[..., j, j] = P["m2"]
        else:
            Mr = Tt @ Mf @ Tb
            Mr = 0.5 * (Mr + np.swapaxes(Mr, -1, -2))
            Mar = Tt @ Maf @ Tb
    Cr, ray = _bare_beam_damping(Mr, Kr, P["zeta_beam"], damping,
                                 EI / (rhoA * np.min(h, axis=-1) ** 4))

    nb = Kr.shape[-1]
    n = nb + 1
    M, C, K = (np.zeros(B + (n, n)) for _ in range(3))
    M[..., 0, 0] = P["m1"]
    M[..., 1:, 1:] = Mr + Mar
    C[..., 1:, 1:] = 0.5 * (Cr + np.swapaxes(Cr, -1, -2))
    K[..., 1:, 1:] = Kr
    dofs = ("m1",) + tuple(full_dofs[1 + i] for i in keep)
    T = None
    if Tb is not None:
        T = np.zeros(B + (nf + 1, n))
        T[..., 0, 0] = 1.0
        T[..., 1:, 1:] = Tb
    wa = _name(2 * mesh.node_a)
    iso = (0, dofs.index(wa) if wa in dofs else None)
    return FEStructure(M=M, C=C, K=K, dofs=dofs, isolator=iso, drive=0, nodes=mesh.nodes,
                       full_dofs=full_dofs, transform=T, mass=mass, reduction=reduction,
                       damping=damping, includes_I2=includes_I2, rayleigh=ray)


def _nodal_field(structure: FEStructure, x):
    """(w, t) at every node, shape B + (N + 1, 2), from a model DOF vector x (B + (n,))."""
    T = structure.transform
    full = x if T is None else np.einsum("...ij,...j->...i", T, x)
    nn = structure.nodes.shape[-1]
    q = np.zeros(full.shape[:-1] + (nn, 2))
    for i, name in enumerate(structure.full_dofs[1:], start=1):
        k, kind = _parse(name)
        q[..., k, kind] = full[..., i]
    return q


def deflection(structure: FEStructure, x, y, *, slope: bool = False):
    """Beam deflection w(y) (m per unit of x) -- or slope dw/dy -- from a model DOF vector.

    ``x`` has shape B + (n_dof,) (e.g. a mode shape column); reduced DOFs are first
    recovered through ``structure.transform``, then interpolated with the elements' Hermite
    shape functions at positions ``y`` (m, shape (n_y,), 0 <= y <= L). Returns B + (n_y,).
    """
    if not isinstance(structure, FEStructure) or structure.nodes is None:
        raise ParameterError("structure", "an FEStructure from mdof_structure")
    q = _nodal_field(structure, np.asarray(x, dtype=float))
    nodes = structure.nodes
    B = np.broadcast_shapes(q.shape[:-2], nodes.shape[:-1])
    q = np.broadcast_to(q, B + q.shape[-2:])
    nodes = np.broadcast_to(nodes, B + nodes.shape[-1:])
    y = np.asarray(y, dtype=float)
    if y.ndim != 1 or np.any(y < 0) or np.any(y > nodes[..., -1:] * (1 + 1e-12)):
        raise ParameterError("y", "a 1-D array of positions 0 <= y <= L in m", y)
    yb = np.broadcast_to(y, B + y.shape)
    e = np.sum(yb[..., :, None] >= nodes[..., None, 1:-1], axis=-1)
    y0 = np.take_along_axis(nodes, e, -1)
    he = np.take_along_axis(nodes, e + 1, -1) - y0
    Nf, dN = hm.hermite_shape((yb - y0) / he, he)
    qe = np.concatenate([np.take_along_axis(q, np.repeat((e + s)[..., None], 2, -1), -2)
                         for s in (0, 1)], axis=-1)
    return np.sum((dN if slope else Nf) * qe, axis=-1)


def residual_frequency_bounds(approx: FEStructure, reference: FEStructure, k_d,
                              n_modes: int = 2, inverse_iterations: int = 2):
    """A-posteriori bounds locating reference-model frequencies near an approximate model's.

    Derivation. Let (K, M) be the reference pencil (with the isolator), M symmetric
    positive definite, eigenpairs (lam_i, phi_i) with phi_i^T M phi_j = delta_ij. For any
    vector u != 0 and number mu, write u = sum c_i phi_i; the residual r = K u - mu M u =
    sum c_i (lam_i - mu) M phi_i has r^T M^-1 r = sum c_i^2 (lam_i - mu)^2 >=
    min_i (lam_i - mu)^2 u^T M u. Hence some reference eigenvalue satisfies

        |lam_i - mu| <= delta = sqrt(r^T M^-1 r / u^T M u).

    The inequality holds for *any* u, so u is chosen to make delta small: mu = (2 pi f~)^2
    is the approximate model's eigenvalue (the quantity whose error is bounded) and u its
    mode shape carried to the reference mesh -- reduced DOFs recovered by
    ``approx.transform`` (static rotations for ``"rotations"``), evaluated at the reference
    nodes with the approximate model's Hermite shape functions (``deflection``) -- then
    improved by ``inverse_iterations`` steps u <- (K + mu/2 M)^-1 M u. The raw prolongated
    shape has kinks in curvature at the coarse nodes, i.e. components c_i along high
    reference modes whose (lam_i - mu)^2 make delta pessimistic; each step scales them by
    (lam_j + mu/2)/(lam_i + mu/2). If u were the exact reference mode phi_j, delta would
    equal |lam_j - mu|: the bound is then sharp. No assumption on the approximate model is
    needed; the bound is computed from the two models alone. It bounds the distance to the
    *reference* model, whose own discretisation error (O(h^4)) adds to it.

    Returns:
        (f_approx, f_lower, f_upper) in Hz, each B + (n_modes,): an eigenfrequency of the
        reference lies in [f_lower, f_upper] = [sqrt(max(mu - delta, 0)), sqrt(mu + delta)]
        / (2 pi). When these intervals are disjoint and ordered, the i-th one holds the
        reference's i-th frequency (ascending order).
    """
    for nm, s in (("approx", approx), ("reference", reference)):
        if not isinstance(s, FEStructure) or s.nodes is None:
            raise ParameterError(nm, "an FEStructure from mdof_structure")
    if reference.reduction is not None:
        raise ParameterError("reference", "an unreduced FEStructure (reduction=None)",
                             reference.reduction)
    if not np.allclose(approx.nodes[..., -1], reference.nodes[..., -1]):
        raise ParameterError("reference", "a model of the same rig (same L)")
    f_a, phi = mode_shapes(approx, k_d, n_modes)
    mu = (2 * np.pi * f_a) ** 2
    y_ref = reference.nodes
    if y_ref.ndim > 1:
        if not np.allclose(y_ref, y_ref[(0,) * (y_ref.ndim - 1)]):
            raise ParameterError("reference", "an unbatched mesh (node positions shared)")
        y_ref = y_ref[(0,) * (y_ref.ndim - 1)]
    phi_m = np.moveaxis(phi, -1, -2)  # B + (m, n)
    T = approx.transform
    lifted = dataclasses.replace(approx, transform=None if T is None else T[..., None, :, :],
                                 nodes=approx.nodes[..., None, :])  # a mode axis
    w = deflection(lifted, phi_m, y_ref)
    t = deflection(lifted, phi_m, y_ref, slope=True)
    u = np.zeros(w.shape[:-1] + (reference.n_dof,))
    u[..., 0] = phi_m[..., 0]
    for i, name in enumerate(reference.dofs[1:], start=1):
        k, kind = _parse(name)
        u[..., i] = (w, t)[kind][..., k]
    M, _, K = with_linear_isolator(reference, k_d)
    M, K = M[..., None, :, :], K[..., None, :, :]

    def mv(A, x):
        return np.einsum("...ij,...j->...i", A, x)

    if inverse_iterations:
        A = K + 0.5 * np.maximum(mu, 0.0)[..., None, None] * M
        for _ in range(int(inverse_iterations)):
            u = np.linalg.solve(A, mv(M, u)[..., None])[..., 0]
            u = u / np.sqrt(np.sum(u * mv(M, u), axis=-1, keepdims=True))
    Mu = mv(M, u)
    r = mv(K, u) - mu[..., None] * Mu
    rMr = np.sum(r * np.linalg.solve(M, r[..., None])[..., 0], axis=-1)
    delta = np.sqrt(np.clip(rMr, 0, None) / np.sum(u * Mu, axis=-1))
    two_pi = 2 * np.pi
    return (f_a, np.sqrt(np.clip(mu - delta, 0, None)) / two_pi,
            np.sqrt(mu + delta) / two_pi)

