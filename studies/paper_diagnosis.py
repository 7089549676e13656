"""The discrepancy loop on the paper's Tables 2-3 (bundled table-level data).

Per isolator (calib/data/paper/{sdof,mdof}-isolator-{1,2,3}: effective f_n and zeta at
each r.m.s. force level, Richards & Singh Tables 2-3), the loop starts from the
quasi-linear model (``linear``: level-independent, §4-6) with the modal-table likelihood
(equivalent linearisation at each level, measurement sd = the printed rounding) and
ranks the candidate amplitude laws and effects: Eq. 8 power-law stiffness (alpha free),
Eq. 3 polynomial stiffness, cubic / quadratic damping, Coulomb friction, Maxwell (and
clamp compliance on the m.d.o.f. rig, §6). It prints which law or effect the data
favour per isolator, with delta ELPD +- se, the error before/after, the fitted
parameters and the physical reading, and writes one report per isolator.

On the m.d.o.f. rig a non-linear isolator needs beam damping for the white-noise
variance (calib.likelihood.modal_table); zeta_beam is fixed at 0.02 (the virtual rig's
value; the paper does not give it) -- stated in the output; I2 = 0 and modes 1-2 only,
as studies/paper_reproduction.py (peaks 1-2 are symmetric modes where I2 does no work;
f3 depends on the unknown I2). No model fits the published
values to their printed rounding (0.029 Hz): the normalised errors stay >> 1 and the
paired se of delta ELPD is of the order of the gain (5 levels = 10 observations), so the
significance rule rarely fires on table data; the ranking is the evidence.
``--model-error`` keeps the model-error scales sigma_f_model, sigma_zeta_model (they then
absorb most of the misfit and flatten the ranking).

    python studies/paper_diagnosis.py [--isolators sdof-isolator-1 ...] [--out DIR]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from calib.discrepancy.loop import diagnose  # noqa: E402
from calib.discrepancy.report import write_report  # noqa: E402
from calib.models import builtin_spec  # noqa: E402

ISOLATORS = [f"{k}-isolator-{i}" for k in ("sdof", "mdof") for i in (1, 2, 3)]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--isolators", nargs="+", default=ISOLATORS)
    ap.add_argument("--out", default="paper-diagnosis-out")
    ap.add_argument("--max-iterations", type=int, default=2)
    ap.add_argument("--model-error", action="store_true",
                    help="keep the model-error scales sigma_f_model, sigma_zeta_model")
    a = ap.parse_args(argv)
    summary = []
    for name in a.isolators:
        spec = builtin_spec("linear", model_error=a.model_error)
        if name.startswith("mdof"):
            spec = dataclasses.replace(spec, rig_overrides={"zeta_beam": 0.02, "I2": 0.0})
        extra = ", zeta_beam = 0.02, I2 = 0, modes 1-2" if "mdof" in name else ""
        print(f"== {name} (baseline linear{extra})", flush=True)
        try:
            opts = {"modes": [1, 2]} if name.startswith("mdof") else {}
            d = diagnose(name, spec, likelihood="modal-table", **opts,
                         max_iterations=a.max_iterations, seed=0, model_error=a.model_error,
                         progress=lambda s: print("  " + s, flush=True))
        except Exception as e:  # noqa: BLE001 - report and go on with the next isolator
            print(f"  failed: {type(e).__name__}: {e}")
            summary.append((name, "failed", str(e)[:80]))
            continue
        write_report(d, Path(a.out) / name)
        best = d.candidates[0] if d.candidates else None
        if best is not None:
            pars = ", ".join(f"{k} = {v:.4g}" for k, v in best.params.items())
            print(f"  favoured: {best.effect} (dELPD {best.delta_elpd:.1f} +- "
                  f"{best.delta_elpd_se:.1f}, error {best.error_before:.2f} -> "
                  f"{best.error_after:.2f}); {pars}")
            print(f"  reading: {best.reading}")
        summary.append((name, ", ".join(d.selected) or "nothing significant",
                        f"error {d.iterations[0]['error']:.2f} -> "
                        f"{d.iterations[-1]['error']:.2f}"))
    print("\nisolator            selected                                   error")
    for row in summary:
        print(f"{row[0]:19s} {row[1]:42s} {row[2]}")
    return summary


if __name__ == "__main__":
    main()
