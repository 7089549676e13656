"""Cost of the Gaussian equivalent linearisation per (parameter set, level) vs simulation.

Run: ``python benchmarks/bench_linearize.py [n_sets]``. For the s.d.o.f. rig and the
paper's 4-DOF reduced m.d.o.f. model (N_be = 4, rotations condensed) with the Eq. 8
isolator, it times ``equivalent_linearization`` on n_sets parameter sets x 5 levels
(Table 2) -- numpy engine, and for the s.d.o.f. also the compiled engine (its one-off
numba compile is printed as the first call) -- and, for the same prediction (the
effective f_n of one (set, level)), a simulated random test: 192 s at 2048 Hz (the
paper's record), anti-alias + decimation, H1, modal fit. Both are timed in the same
run, so the printed ratio is the portable number. The simulated f_n is printed next to
the predicted one as a sanity check.
"""

from __future__ import annotations

import math
import sys
import time

import numpy as np

from sim.beam import fe
from sim.effects import paper_model
from sim.excitation import random_force
from sim.integrate import simulate
from sim.linearize import equivalent_linearization
from sim.measure import fit_modes, h1, process_paper_chain
from sim.rigs import MdofRig, SdofRig
from sim.structure import sdof_structure

M1, KD = 1.3, 81.0e3
C = 2 * 0.068 * math.sqrt(KD * M1)
LEVELS = np.array([12.8, 86.2, 157.7, 293.7, 884.2]) * 1e-3
FS, RECORD_S = 2048.0, 192.0


def _best(fn, repeat=3):
    t = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        t.append(time.perf_counter() - t0)
    return min(t), out


def _simulated_test(structure, theta, level, n_modes, quantity):
    e = random_force(RECORD_S, FS, level, rng=1)
    rec = "a" if quantity == "accelerance" else "x"
    s = simulate(structure, paper_model(), theta, e.f, FS, record=(rec,))
    sig, fs_dec = process_paper_chain({"f": e.f, "y": getattr(s, rec)[:, 0]}, FS)
    H = h1(sig["f"], sig["y"], fs_dec, nperseg=2048)
    fit = fit_modes(H.f_hz, H.value, band_hz=(5.0, 95.0), n_modes=n_modes, max_order=12,
                    quantity=quantity)
    return fit.frequencies_hz


def main(n_sets: int = 2000) -> None:
    rng = np.random.default_rng(0)
    theta = np.column_stack([KD * rng.uniform(0.9, 1.1, n_sets),
                             C * rng.uniform(0.8, 1.2, n_sets), np.full(n_sets, 2.0),
                             rng.uniform(2e8, 7e8, n_sets)])
    rig = MdofRig(L=0.670, width=0.100, thickness=0.00956, E=70e9, rho=2700.0, m1=M1,
                  m2=6.7, I2=0.03, k_d=KD, zeta_beam=0.02)
    cases = (("s.d.o.f.", sdof_structure(SdofRig(m1=M1, k_d=KD)), 1, "accelerance"),
             ("4-DOF m.d.o.f.", fe.mdof_structure(rig, 4, reduction="rotations"), 2,
              "compliance"))
    for label, st, n_modes, quantity in cases:
        n = n_sets if st.n_dof == 1 else max(1, n_sets // 4)
        th = theta[:n]
        _simulated_test(st, theta[0], LEVELS[-1], n_modes, quantity)  # compile
        t_sim, f_sim = _best(lambda st=st, nm=n_modes, q=quantity: _simulated_test(
            st, theta[0], LEVELS[-1], nm, q), 2)
        print(f"{label:15s} simulated test ({RECORD_S:.0f} s record + H1 + modal fit): "
              f"{t_sim * 1e3:8.1f} ms per (set, level)")
        engines = ("numpy", "compiled") if st.n_dof == 1 else ("numpy",)
        for engine in engines:
            t0 = time.perf_counter()
            equivalent_linearization(st, paper_model(), th[:2], level_rms_n=LEVELS,
                                     engine=engine)  # warm-up (numba compile)
            t_first = time.perf_counter() - t0
            t_lin, r = _best(lambda st=st, th=th, e=engine: equivalent_linearization(
                st, paper_model(), th, level_rms_n=LEVELS, engine=e))
            per = t_lin / (n * LEVELS.size)
            ok = np.mean(r.status == 0)
            print(f"{'':15s} linearisation ({engine:8s}): {per * 1e6:8.2f} us per "
                  f"(set, level) [{n} sets x {LEVELS.size} levels, {ok:.0%} OK, max "
                  f"{int(r.iterations.max())} iterations; first call {t_first:.2f} s]; "
                  f"ratio to simulation {t_sim / per:9.0f}x")
        print(f"{'':15s} f_n set 0, top level: predicted "
              f"{np.array2string(r.f_n[0, -1, :n_modes], precision=3)} Hz, simulated "
              f"{np.array2string(f_sim, precision=3)} Hz")


if __name__ == "__main__":
    main(*(int(a) for a in sys.argv[1:2]))
