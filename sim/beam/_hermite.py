"""Euler-Bernoulli Hermite cubic beam elements, the mesh and vectorised assembly.

Private helpers of :mod:`sim.beam.fe`. Every function is vectorised over a leading batch
shape ``B`` (the rig's parameter sets); the mesh *topology* (number of elements per
segment, which nodes carry a, a2) is shared by the whole batch, the node *positions* are
not.

Beam DOF numbering (before supports are applied): node k (k = 0..N, y_0 = 0, y_N = L)
carries the transverse displacement w_k (m) at global index 2k and the rotation
t_k = dw/dy (rad) at 2k + 1.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError

__all__ = [
    "Mesh",
    "build_mesh",
    "allocate_elements",
    "element_stiffness",
    "element_mass_consistent",
    "element_mass_lumped",
    "hermite_shape",
    "assemble",
]

#: Two locations closer than this fraction of L are the same node.
COINCIDENCE_TOL = 1e-9


@dataclass(frozen=True)
class Mesh:
    """Beam mesh shared by a batch.

    Attributes:
        nodes: node positions y_k (m), shape B + (N + 1,), y_0 = 0, y_N = L.
        counts: number of elements in each segment between consecutive distinct
            breakpoints of {0, a, a2, L}.
        node_a: index of the node at the isolator location a.
        node_a2: index of the node carrying m2 (and I2) at a2.
    """

    nodes: np.ndarray
    counts: tuple[int, ...]
    node_a: int
    node_a2: int

    @property
    def n_elements(self) -> int:
        return int(sum(self.counts))

    @property
    def lengths(self) -> np.ndarray:
        """Element lengths h_e (m), shape B + (N,)."""
        return np.diff(self.nodes, axis=-1)


def allocate_elements(seg_lengths, n_elements: int) -> tuple[int, ...]:
    """Split ``n_elements`` over segments of the given lengths, as uniformly as possible.

    Every segment gets one element, then each further element goes to the segment whose
    current element length L_s / n_s is largest (ties: the first). This greedy rule
    minimises the largest element length max_s L_s / n_s over all allocations with
    n_s >= 1 and sum n_s = n_elements.
    """
    seg = np.asarray(seg_lengths, dtype=float)
    counts = np.ones(seg.size, dtype=int)
    for _ in range(n_elements - seg.size):
        counts[int(np.argmax(seg / counts))] += 1
    return tuple(int(c) for c in counts)


def _all_or_none(name: str, flag: np.ndarray, what: str) -> bool:
    flag = np.asarray(flag)
    if flag.all():
        return True
    if not flag.any():
        return False
    raise ParameterError(
        name,
        f"the same mesh topology for every parameter set of the batch ({what} for all or "
        "for none); split the batch",
    )


def build_mesh(L, a, a2, n_elements: int) -> Mesh:
    """Mesh [0, L] with nodes at 0, a, a2 and L; elements as uniform as possible.

    The distinct breakpoints 0 <= a, a2 <= L (a location within 1e-9 L of another is merged
    with it) split the beam into S <= 3 segments; ``allocate_elements`` distributes the
    ``n_elements`` over them (using the batch-mean segment lengths when batched) and each
    segment is divided uniformly. Within one segment the element length is L_s / n_s; over
    the beam it varies by less than one element's worth.

    Args:
        L, a, a2: beam length and locations (m), broadcastable to B.
        n_elements: number of beam elements N_be (>= S).

    Raises:
        ParameterError: ``n_elements`` too small, or a batch whose members need different
            topologies (``a`` / ``a2`` order or coincidences differ).
    """
    L, a, a2 = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (L, a, a2)))
    tol = COINCIDENCE_TOL * L
    a_at0 = _all_or_none("a", a <= tol, "a at y = 0")
    a_atL = _all_or_none("a", a >= L - tol, "a at y = L")
    b_at0 = _all_or_none("a2", a2 <= tol, "a2 at y = 0")
    b_atL = _all_or_none("a2", a2 >= L - tol, "a2 at y = L")
    same = _all_or_none("a2", np.abs(a - a2) <= tol, "a2 = a")
    a_first = same or _all_or_none("a2", a < a2, "a < a2")
    # interior breakpoints in increasing order: list of (label set, position array)
    interior = []
    for lab, pos, at0, atL in (("a", a, a_at0, a_atL), ("a2", a2, b_at0, b_atL)):
        if not (at0 or atL):
            interior.append((lab, pos))
    if len(interior) == 2 and same:
        interior = [("a+a2", a)]
    elif len(interior) == 2 and not a_first:
        interior.reverse()
    points = [np.zeros_like(L)] + [p for _, p in interior] + [L]
    labels = ["0"] + [lab for lab, _ in interior] + ["L"]
    seg = np.stack([points[s + 1] - points[s] for s in range(len(points) - 1)], axis=-1)
    n_seg = seg.shape[-1]
    if not isinstance(n_elements, int | np.integer) or n_elements < n_seg:
        raise ParameterError(
            "n_elements", f"an integer >= {n_seg} (one element per segment between the "
            f"nodes at 0, a, a2 and L)", n_elements)
    mean_seg = seg.reshape(-1, n_seg).mean(axis=0)
    counts = allocate_elements(mean_seg, int(n_elements))
    parts = []
    for s, n_s in enumerate(counts):
        frac = np.arange(n_s) / n_s
        parts.append(points[s][..., None] + seg[..., s, None] * frac)
    parts.append(L[..., None])
    nodes = np.concatenate(parts, axis=-1)
    start = np.concatenate([[0], np.cumsum(counts)])

    def node_of(lab, at0, atL):
        if at0:
            return 0
        if atL:
            return int(start[-1])
        return int(start[[i for i, x in enumerate(labels) if lab in x.split("+")][0]])

    return Mesh(nodes=nodes, counts=counts, node_a=node_of("a", a_at0, a_atL),
                node_a2=node_of("a2", b_at0, b_atL))


def element_stiffness(EI, h) -> np.ndarray:
    """Hermite cubic bending stiffness, shape B + (N, 4, 4), DOFs (w1, t1, w2, t2).

    K_e = EI / h^3 [[12, 6h, -12, 6h], [6h, 4h^2, -6h, 2h^2], [-12, -6h, 12, -6h],
    [6h, 2h^2, -6h, 4h^2]]  (EI in N m^2, h in m).
    """
    h = np.asarray(h, dtype=float)
    s = (np.asarray(EI, dtype=float)[..., None] / h**3)[..., None, None]
    one, hh, h2 = np.ones_like(h), h, h * h
    k = np.stack([
        np.stack([12 * one, 6 * hh, -12 * one, 6 * hh], -1),
        np.stack([6 * hh, 4 * h2, -6 * hh, 2 * h2], -1),
        np.stack([-12 * one, -6 * hh, 12 * one, -6 * hh], -1),
        np.stack([6 * hh, 2 * h2, -6 * hh, 4 * h2], -1),
    ], -2)
    return s * k


def element_mass_consistent(rhoA, h) -> np.ndarray:
    """Consistent mass of the Hermite element, shape B + (N, 4, 4) (rhoA in kg/m).

    M_e = rhoA h / 420 [[156, 22h, 54, -13h], [22h, 4h^2, 13h, -3h^2],
    [54, 13h, 156, -22h], [-13h, -3h^2, -22h, 4h^2]].
    """
    h = np.asarray(h, dtype=float)
    s = (np.asarray(rhoA, dtype=float)[..., None] * h / 420.0)[..., None, None]
    one, hh, h2 = np.ones_like(h), h, h * h
    m = np.stack([
        np.stack([156 * one, 22 * hh, 54 * one, -13 * hh], -1),
        np.stack([22 * hh, 4 * h2, 13 * hh, -3 * h2], -1),
        np.stack([54 * one, 13 * hh, 156 * one, -22 * hh], -1),
        np.stack([-13 * hh, -3 * h2, -22 * hh, 4 * h2], -1),
    ], -2)
    return s * m


def element_mass_lumped(rhoA, h) -> np.ndarray:
    """HRZ diagonal lumped mass, shape B + (N, 4, 4).

    Hinton-Rock-Zienkiewicz lumping: the diagonal of the consistent matrix scaled so the
    translational terms carry the element mass: diag(m/2, m h^2/78, m/2, m h^2/78) with
    m = rhoA h. The small rotary term keeps M positive definite.
    """
    h = np.asarray(h, dtype=float)
    m = np.asarray(rhoA, dtype=float)[..., None] * h
    d = np.stack([m / 2, m * h * h / 78.0, m / 2, m * h * h / 78.0], -1)
    return d[..., :, None] * np.eye(4)


def hermite_shape(xi, h):
    """Hermite cubic shape functions on an element of length h (m) at xi = (y - y_e)/h.

    Returns (N, dN/dy), each of shape broadcast(xi, h) + (4,), for the DOFs
    (w1, t1, w2, t2): w(y) = N . q, dw/dy = dN/dy . q.
    """
    xi = np.asarray(xi, dtype=float)
    h = np.asarray(h, dtype=float)
    xi, h = np.broadcast_arrays(xi, h)
    n = np.stack([1 - 3 * xi**2 + 2 * xi**3, h * (xi - 2 * xi**2 + xi**3),
                  3 * xi**2 - 2 * xi**3, h * (-(xi**2) + xi**3)], -1)
    dn = np.stack([(-6 * xi + 6 * xi**2) / h, 1 - 4 * xi + 3 * xi**2,
                   (6 * xi - 6 * xi**2) / h, -2 * xi + 3 * xi**2], -1)
    return n, dn


def assemble(Ke: np.ndarray) -> np.ndarray:
    """Assemble a chain of element matrices B + (N, 4, 4) into B + (2N + 2, 2N + 2).

    Element e couples global DOFs 2e .. 2e + 3. The loop runs over the 16 local entries
    (never over elements or parameter sets): for one local entry the target global entries
    of different elements are distinct, so the fancy-indexed += accumulates correctly.
    """
    n_el = Ke.shape[-3]
    nd = 2 * n_el + 2
    out = np.zeros(Ke.shape[:-3] + (nd, nd))
    base = 2 * np.arange(n_el)
    for p in range(4):
        for q in range(4):
            out[..., base + p, base + q] += Ke[..., :, p, q]
    return out
