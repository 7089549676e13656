"""Start-up cost of a new process: cold numba cache against warm, measured in one run.

Each case runs in fresh interpreters sharing one temporary NUMBA_CACHE_DIR (numba's cache
of the package's kernels and isocal's generated kernel modules, ``sim.jit``): first cold
(empty: everything is compiled and written), then warm (``--repeat`` times: loaded).
Cases:

* ``isocal modes sdof-isolator-1 --json`` and ``isocal modes mdof-isolator-1 --set I2=0
  --json`` (the bundled m.d.o.f. set gives no I2), as ``python -m calib``;
* the integrator's first call: ``simulate`` of 256 samples on the bench_integrate case
  (N_be = 4 reduced FE model, Eq. 8 isolator: driver + composite kernels);
* a composite kernel's first call (force and tangent of LinearSpring + cubic stiffness +
  Maxwell + Coulomb friction, compiled nowhere else);
* ``--off``: also the warm case with ``ISOCAL_KERNEL_CACHE=0`` (numba's in-memory default).

Prints wall and CPU time (user + sys of the child) per run, the ratio warm / cold of
each, the machine load (os.getloadavg) before and after, and whether the warm
``isocal modes`` meets the target (<= 3 s). Usage:
python benchmarks/bench_startup.py [--repeat N] [--off]
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TARGET_S = 3.0

_INTEGRATE = """
import numpy as np
from sim.beam.fe import mdof_structure
from sim.effects import paper_model
from sim.integrate import simulate
from sim.rigs import MdofRig
rig = MdofRig(L=0.67, width=0.1, thickness=9.56e-3, E=70e9, rho=2700.0, m1=1.3,
              k_d=81.0e3, m2=6.7, zeta_beam=0.02)
st = mdof_structure(rig, 4, reduction="rotations")
f = np.random.default_rng(0).normal(0.0, 3.0, 256)
r = simulate(st, paper_model(), np.array([81.0e3, 7.0 * 2.0 * np.pi, 2.0, 50.0e6]), f, 2048.0)
assert r.status == 0, r.message
"""

_COMPOSITE = """
import numpy as np
from sim.effects import CoulombFriction, LinearSpring, Maxwell, PolynomialStiffness
iso = LinearSpring() + PolynomialStiffness(orders=(3,)) + Maxwell() + CoulombFriction()
th = iso.default_theta()
z = np.zeros(iso.n_states)
g = iso.kernel()(th, 1e-4, 1e-2, z, np.zeros(iso.n_states))
kx, kv = iso.tangent_kernel()(th, 1e-4, 1e-2, z)
assert np.isclose(g, float(iso.force(th, 1e-4, 1e-2, z)), rtol=1e-12)
"""

CASES = [
    ("isocal modes sdof-isolator-1", ["-m", "calib", "modes", "sdof-isolator-1", "--json"]),
    ("isocal modes mdof-isolator-1", ["-m", "calib", "modes", "mdof-isolator-1",
                                      "--set", "I2=0", "--json"]),
    ("integrator first call", ["-c", _INTEGRATE]),
    ("composite kernel first call", ["-c", _COMPOSITE]),
]


def _child(args, env) -> tuple[float, float]:
    """(wall s, CPU s of the child: user + sys) of one fresh interpreter."""
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, *args], env=env, capture_output=True, text=True,
                         check=False)
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    if out.returncode != 0:
        raise SystemExit(f"{' '.join(args[:4])} failed:\n{out.stderr[-2000:]}")
    return wall, (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)


def main(repeat: int = 2, off: bool = False) -> None:
    load0 = os.getloadavg()
    print(f"python {sys.version.split()[0]}, cpu_count = {os.cpu_count()}, "
          f"load average (1, 5, 15 min) before: {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f}")
    base = dict(os.environ)
    base["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), base.get("PYTHONPATH")) if p)
    base.pop("ISOCAL_KERNEL_CACHE", None)
    ok = True
    with tempfile.TemporaryDirectory(prefix="isocal-bench-startup-") as tmp:
        base["NUMBA_CACHE_DIR"] = tmp
        print(f"{'case':30s} {'run':>6s} {'wall s':>8s} {'CPU s':>8s}")
        for name, args in CASES:
            cw, cc = _child(args, base)
            print(f"{name:30s} {'cold':>6s} {cw:8.2f} {cc:8.2f}")
            warm = [_child(args, base) for _ in range(repeat)]
            ww = min(w for w, _ in warm)
            wc = min(c for _, c in warm)
            print(f"{name:30s} {'warm':>6s} {ww:8.2f} {wc:8.2f}   warm / cold: wall "
                  f"{ww / cw:.3f}, CPU {wc / cc:.3f}")
            if off:
                env = dict(base, ISOCAL_KERNEL_CACHE="0")
                fw, fc = _child(args, env)
                print(f"{name:30s} {'off':>6s} {fw:8.2f} {fc:8.2f}   (cache disabled)")
            if name.startswith("isocal modes"):
                met = ww <= TARGET_S
                ok &= met
                print(f"{'':30s} target warm <= {TARGET_S:.0f} s: {'met' if met else 'NOT met'}")
        size = sum(p.stat().st_size for p in Path(tmp).rglob("*") if p.is_file())
        n_gen = len(list(Path(tmp).glob("isocal-kernels/*.py")))
        print(f"cache: {size / 1e6:.1f} MB, {n_gen} generated kernel modules")
    load1 = os.getloadavg()
    print(f"load average after: {load1[0]:.2f} {load1[1]:.2f} {load1[2]:.2f} "
          f"(wall times on a loaded machine exceed the CPU times)")
    print("all targets met" if ok else "a target was NOT met")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=2, help="warm runs per case (best kept)")
    ap.add_argument("--off", action="store_true", help="also run with the cache disabled")
    a = ap.parse_args()
    main(a.repeat, a.off)
