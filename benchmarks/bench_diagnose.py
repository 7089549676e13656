"""``isocal diagnose`` with its defaults on the issue-19 speed case (item 1).

Simulates ``benchmarks/plans/bench_diagnose_sdof.toml`` (s.d.o.f. virtual rig, hidden
Maxwell element, 5 levels x 64 s at 2048 Hz, declared sensor noise: the restoring-force
likelihood) into a temporary folder, then runs ``diagnose`` as the command line does
(defaults; ``--workers`` processes, default the cores) and prints its wall and CPU time
(this process + its workers) and the load average, next to the cost of the same run
today's way (serial: every fit one after the other in one process), measured in this
run as the sum of the per-fit times the workers report, plus the single-stage cost
(every candidate of each round fitted on the full records: their count x the mean full
fit). Target on 2 cores: <= 5 min wall, <= 10 CPU-min. ``--profile`` runs the loop in
this process under cProfile (``--workers 1``) and prints where the time goes.

    python benchmarks/bench_diagnose.py [--workers N] [--levels 0.1 0.3 0.6 1.0 2.0]
        [--duration 64] [--fs 2048] [--max-iterations 3] [--profile] [--keep DIR]
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import tempfile
import time
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from calib.discrepancy.checkpoint import Checkpoint, format_seconds  # noqa: E402
from calib.discrepancy.loop import diagnose  # noqa: E402
from calib.executors import LazyPoolExecutor, worker_count  # noqa: E402
from sim.virtual_rig import simulate_plan  # noqa: E402
from sim.virtual_rig.plan import Plan  # noqa: E402

PLAN = ROOT / "benchmarks" / "plans" / "bench_diagnose_sdof.toml"


def _cpu() -> float:
    s, c = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(
        resource.RUSAGE_CHILDREN)
    return s.ru_utime + s.ru_stime + c.ru_utime + c.ru_stime


def _simulate(tmp: Path, a):
    doc = tomllib.loads(PLAN.read_text())
    doc["runs"][0].update(levels=list(a.levels), duration_s=a.duration,
                          sample_rate_hz=a.fs)
    t0 = time.perf_counter()
    simulate_plan(Plan.from_dict(doc), tmp / "data")
    return tmp / "data", time.perf_counter() - t0


def _sets(d) -> dict:
    """{fit key: parameter sets} of the fits whose ModelFit is at hand (the baseline and
    every fully fitted candidate: ``info["n_sets"]``; screen fits keep no ModelFit)."""
    out = {"baseline": d.baseline_fit.info.get("n_sets")}
    for i, rr in enumerate(d.rounds, 1):
        for r in rr:
            if r.fit is not None:
                n = r.fit.info.get("n_sets")
                out[f"round{i}/{r.effect}"] = out[f"round{i}/full/{r.effect}"] = n
    return out


def _report(d, wall, cpu, load0, load1, workers):
    t = d.timings
    full = {k: v for k, v in t.items() if k.count("/") == 1 and k.startswith("round")
            and not k.endswith("screen-current")}
    full.update({k: v for k, v in t.items() if "/full/" in k})
    screen = {k: v for k, v in t.items() if "/screen/" in k or k.endswith("screen-current")}
    single = {k: v for k, v in t.items() if not k.startswith("round")}
    serial = sum(w for w, _ in t.values())
    print("\nwhere the time goes (wall s of each fit, in the process that ran it):")
    for name, grp in (("baseline, held-out, SINDy", single), ("screen fits", screen),
                      ("full candidate fits", full)):
        print(f"  {name:28s} {len(grp):3d} fits  {sum(w for w, _ in grp.values()):8.0f} s"
              f"  (CPU {sum(c for _, c in grp.values()):.0f} s)")
    sets = _sets(d)
    for k, (w, c) in sorted(t.items(), key=lambda kv: -kv[1][0])[:14]:
        n = sets.get(k)
        per = "" if not n else f"  {n:6d} sets, {1e3 * c / n:6.1f} CPU-ms per set"
        print(f"    {k:40s} {w:7.1f} s  CPU {c:7.1f} s{per}")
    n_full = [len(r) for r in d.rounds]
    mean_full = (sum(w for w, _ in full.values()) / len(full)) if full else float("nan")
    unscreened = sum(w for w, _ in single.values()) + sum(
        sum(r.evaluable for r in rr) for rr in d.rounds) * mean_full
    print(f"\nselected: {d.selected or 'nothing'}; rounds {len(d.rounds)} "
          f"(candidates per round {n_full})")
    print(f"now   ({workers} workers): wall {format_seconds(wall)}, CPU "
          f"{format_seconds(cpu)}  [load average {load0:.2f} -> {load1:.2f}, "
          f"{os.cpu_count()} cores]")
    print(f"today (serial, same fits):  wall ~{format_seconds(serial)} "
          f"(sum of the per-fit times)  -> ratio {serial / wall:.2f}x")
    print(f"single stage (no screen):   ~{format_seconds(unscreened)} serial "
          f"({sum(sum(r.evaluable for r in rr) for rr in d.rounds)} candidate fits x "
          f"{mean_full:.0f} s mean full fit)  -> ratio {unscreened / wall:.2f}x")
    ok = wall <= 300 and cpu <= 600
    print(f"target <= 5 min wall and <= 10 CPU-min: {'met' if ok else 'NOT met'}")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--workers", type=int, default=None)
    p.add_argument("--levels", type=float, nargs="+", default=[0.1, 0.3, 0.6, 1.0, 2.0])
    p.add_argument("--duration", type=float, default=64.0)
    p.add_argument("--fs", type=float, default=2048.0)
    p.add_argument("--max-iterations", type=int, default=3)
    p.add_argument("--profile", action="store_true")
    p.add_argument("--keep", default=None, help="keep the data and outputs in DIR")
    a = p.parse_args(argv)
    workers = 1 if a.profile else worker_count(a.workers, "--workers")
    with tempfile.TemporaryDirectory() as tmpd:
        tmp = Path(a.keep or tmpd)
        tmp.mkdir(parents=True, exist_ok=True)
        data, sim_s = _simulate(tmp, a)
        print(f"data: {len(a.levels)} levels x {a.duration:g} s at {a.fs:g} Hz, simulated "
              f"in {sim_s:.0f} s ({data})", flush=True)
        ck = Checkpoint(tmp / "out")
        load0 = os.getloadavg()[0]
        cpu0, t0 = _cpu(), time.perf_counter()

        def say(s):
            print(f"[{time.perf_counter() - t0:6.0f} s] {s}", flush=True)

        with LazyPoolExecutor(workers) as ex:
            if a.profile:
                import cProfile
                import pstats
                prof = cProfile.Profile()
                d = prof.runcall(diagnose, data, "linear", executor=ex, checkpoint=ck,
                                 max_iterations=a.max_iterations, progress=say)
            else:
                d = diagnose(data, "linear", executor=ex, checkpoint=ck,
                             max_iterations=a.max_iterations, progress=say)
        wall, cpu = time.perf_counter() - t0, _cpu() - cpu0
        _report(d, wall, cpu, load0, os.getloadavg()[0], workers)
        if a.profile:
            st = pstats.Stats(prof)
            st.sort_stats("cumulative").print_stats(35)
            st.sort_stats("tottime").print_stats(20)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
