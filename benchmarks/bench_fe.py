"""Speed of the FE model of the m.d.o.f. rig: batched assembly/eigen vs a loop over rigs.

Run: ``python benchmarks/bench_fe.py [n_sets] [n_elements]``. Prints wall times and the
speed-up of the vectorised path over the reference loop over scalar rigs, measured in the
same run (so the ratio, not the absolute time, is the portable number).
"""

from __future__ import annotations

import sys
import time

import numpy as np

from sim.beam import fe
from sim.rigs import MdofRig


def _rig(E, k_d, **kw):
    return MdofRig(L=0.670, width=0.100, thickness=0.00956, E=E, rho=2700.0, m1=1.3,
                   k_d=k_d, m2=6.7, I2=0.03, zeta_beam=0.01, **kw)


def _best(fn, repeat=3):
    t = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        t.append(time.perf_counter() - t0)
    return min(t)


def main(n_sets: int = 256, n_elements: int = 16) -> None:
    rng = np.random.default_rng(0)
    E = rng.uniform(66e9, 74e9, n_sets)
    k_d = rng.uniform(10e3, 150e3, n_sets)
    f = np.linspace(1.0, 128.0, 256)
    for label, kw in (("consistent", {}), ("rotations", {"reduction": "rotations"})):
        def batched(kw=kw):
            s = fe.mdof_structure(_rig(E, k_d), n_elements, **kw)
            return fe.natural_frequencies(s, k_d, 4)

        def loop(kw=kw):
            return np.array([fe.natural_frequencies(
                fe.mdof_structure(_rig(e, k), n_elements, **kw), k, 4)
                for e, k in zip(E, k_d, strict=True)])

        np.testing.assert_allclose(batched(), loop(), rtol=1e-10)
        tb, tl = _best(batched), _best(loop, 1)
        print(f"{label:10s} assembly+eigen, {n_sets} sets, N_be={n_elements}: "
              f"batched {tb * 1e3:8.1f} ms, loop {tl * 1e3:8.1f} ms, speed-up {tl / tb:5.1f}x")
    s = fe.mdof_structure(_rig(E, k_d), n_elements)
    tf = _best(lambda: fe.frf(s, k_d, 5.0, f, "m1"))
    s1 = fe.mdof_structure(_rig(E[0], k_d[0]), n_elements)
    tf1 = _best(lambda: [fe.frf(s1, k_d[0], 5.0, f, "m1") for _ in range(16)]) / 16
    print(f"frf {f.size} freqs x {n_sets} sets: batched {tf * 1e3:8.1f} ms, "
          f"{n_sets} single-set calls {tf1 * n_sets * 1e3:8.1f} ms, "
          f"ratio {tf1 * n_sets / tf:5.2f} (direct solves: one LU per frequency and set)")


if __name__ == "__main__":
    args = [int(a) for a in sys.argv[1:3]]
    main(*args)
