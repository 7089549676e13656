"""The loop's stages: candidates evaluated through a :class:`.checkpoint.Runner`.

Split from :mod:`calib.discrepancy.loop` (whose docstring, "Two-stage evaluation", says
what the screen does and why it is safe): :func:`evaluate_all` (every candidate fully),
:func:`two_stage` (screen on cut records, then full fits of the kept ones), the progress
line's detail (:func:`describe`) and the check of the loop's numeric settings.
"""

from __future__ import annotations

import math

import numpy as np

from sim.errors import ParameterError

from .screen import ScreenFit, choose, fit_screen_current

__all__ = ["describe", "evaluate_all", "two_stage", "check_numbers", "fingerprint", "Warm"]


def describe(r) -> str:
    if not isinstance(r, tuple):  # a CandidateResult
        if not r.evaluable:
            return f"not evaluable: {r.reason}"
        return (f"dELPD {r.delta_elpd:9.1f} +- {r.delta_elpd_se:6.1f}  error "
                f"{r.error_before:.3g} -> {r.error_after:.3g}{'  *' if r.significant else ''}")
    f, err = r  # a screen fit
    return f"screen error {f.error:.3g}" if f is not None else f"screen fit failed: {err}"


def evaluate_all(run, key, fn, cands, on_result):
    """``[fn(c) for c in cands]`` through the runner (unevaluable ones in place: they
    cost nothing), in the order of ``cands``."""
    ev = [c for c in cands if c.evaluable]
    got = run.map(key, fn, ev, [c.name for c in ev], describe, on_result)
    by = dict(zip([c.name for c in ev], got, strict=True))
    return [by[c.name] if c.evaluable else fn(c) for c in cands]


def two_stage(builder, short, current, cands, fn, run, st, *, key, seed, n_proposal,
               k_se, min_elpd, say, on_result):
    """Screen on the cut records, full fits of the kept candidates from their screened
    MAP (module docstring, "Two-stage evaluation"); None when the current model cannot
    be fitted on the cut records (the caller evaluates every candidate fully)."""
    from .loop import CandidateResult

    def current_s():
        try:
            return fit_screen_current(short, current, seed=seed, settings=st,
                                      n_proposal=n_proposal), ""
        except Exception as e:  # noqa: BLE001 - no screen then, never a lost candidate
            return None, f"{type(e).__name__}: {e}"

    say(f"{key}/screen: the current model on the {st.duration_s:g}-s records, then "
        f"{sum(c.evaluable for c in cands)} candidates")
    cur_s, why = run.once(f"{key}/screen-current", current_s)
    if cur_s is None:
        say(f"screen skipped (current model on the cut records: {why})")
        return None
    ev = [c for c in cands if c.evaluable]
    out = run.map(f"{key}/screen", ScreenFit(short, cur_s, seed, st, n_proposal), ev,
                  [c.name for c in ev], describe, lambda done: on_result([]))
    fits = {c.name: f for c, (f, _) in zip(ev, out, strict=True) if f is not None}
    scale = sum(builder.record_seconds()) / sum(short.record_seconds())
    dec = choose(fits, cur_s, max(scale, 1.0), st, k_se=k_se, min_elpd=min_elpd)
    full = [c for c in cands if not c.evaluable or c.name not in dec or dec[c.name].kept]
    fn.starts = {n: fits[n].theta_map for n, x in dec.items() if x.kept}
    say(f"screen ({st.duration_s:g}-s records): {len(full)} of {len(cands)} candidates "
        "to fit on the full data")
    res = evaluate_all(run, f"{key}/full", fn, full, on_result)
    for r in res:
        if r.effect in dec:
            r.screen_delta_elpd = dec[r.effect].delta_elpd
            r.screen_delta_elpd_se = dec[r.effect].delta_elpd_se
    for c in ev:
        x = dec.get(c.name)
        if x is None or x.kept:
            continue
        f = fits[c.name]
        res.append(CandidateResult(
            c.name, c.family, True, delta_elpd=x.delta_elpd, delta_elpd_se=x.delta_elpd_se,
            error_before=cur_s.error, error_after=f.error, errors_before=cur_s.errors,
            errors_after=f.errors, params=dict(f.theta_map), reason=x.why, screened=True,
            screen_delta_elpd=x.delta_elpd, screen_delta_elpd_se=x.delta_elpd_se,
            pareto_k_bad=f.loo.n_bad_k))
    return res


def check_numbers(**kw) -> None:
    """The loop's numeric settings, before any fit (ParameterError naming the option)."""
    ints = {"max_iterations": 0, "n_draws": 2, "n_proposal": 1, "n_starts": 1,
            "screen_keep": 0}
    for n, v in kw.items():
        if n in ints:
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < ints[n]:
                raise ParameterError(n, f"an integer >= {ints[n]}", v)
            continue
        ok = isinstance(v, (int, float, np.number)) and not isinstance(v, bool) \
            and math.isfinite(v) and (v >= 0 if n in ("min_elpd", "screen_margin")
                                      else v > 0)
        if not ok:
            raise ParameterError(n, "a finite number " + (
                ">= 0" if n in ("min_elpd", "screen_margin") else "> 0"), v)


def fingerprint(builder, ds, model, spec, user, extra, st, options, **kw) -> dict:
    """The settings a checkpoint's fits belong to (``--resume`` requires the same)."""
    import dataclasses
    return {"dataset": str(getattr(builder.dataset, "path", None) or ds.name),
            "model": model if isinstance(model, str) else spec.name,
            "rig_overrides": dict(spec.rig_overrides), "likelihood": builder.kind,
            "candidates": None if user is None else [c.name for c in user],
            "extra_candidates": [c.name for c in extra],
            "screen_settings": dataclasses.asdict(st),
            "options": {k: repr(v) for k, v in sorted(options.items())},
            **{k: (bool(v) if k == "screen" else v) for k, v in kw.items()}}


class Warm:
    """Picklable: one log-posterior evaluation of ``spec`` in a fresh worker process."""

    def __init__(self, builder, spec):
        self.builder, self.spec = builder, spec

    def __call__(self, _=None):
        from ..posterior import LogPosterior
        lik, space = self.builder(self.spec)
        LogPosterior(space, lik).evaluate(space.ppf(np.full((2, space.n_free), 0.5)))
