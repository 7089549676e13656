"""The loop's screen: candidates fitted on shortened records, the promising ones kept.

Stage 1 of the two-stage evaluation of :func:`calib.discrepancy.loop.diagnose` (its
docstring, "Two-stage evaluation", says why it is safe): the current model and every
candidate are fitted (MAP + Laplace + PSIS-LOO, fewer importance draws, no held-out
refit) on the data with every random run cut to its first ``duration_s`` seconds
(:meth:`calib.discrepancy.builder.LikelihoodBuilder.shortened`); :func:`choose` keeps the
top ``keep`` by screened delta ELPD and every other candidate within ``margin`` paired se
of the best whose optimistic projection to the full records could pass the significance
rule; stage 2 fits the kept ones on the full data from their screened MAP.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from . import ranking
from .candidates import add_effect, as_candidate
from .fitting import ModelFit, fit_model

__all__ = ["ScreenSettings", "ScreenDecision", "fit_screen_current", "ScreenFit", "choose"]


@dataclass(frozen=True)
class ScreenSettings:
    """Screen options (:func:`calib.discrepancy.loop.diagnose` arguments ``screen_*``).

    Attributes:
        duration_s: record length of the screen (s): every random run cut to its first
            ``duration_s`` (all levels kept, so level trends stay visible).
        keep: the top ``keep`` screened candidates always get a full fit.
        margin: others get one when within ``margin`` paired se of the best screened
            candidate and ``margin`` se of reaching significance after projection.
        n_draws, n_proposal_min: posterior draws and first importance batch per screened
            fit (the full stage uses the loop's own).
    """

    duration_s: float = 8.0
    keep: int = 3
    margin: float = 2.0
    n_draws: int = 200
    n_proposal_min: int = 200


@dataclass
class ScreenDecision:
    """A candidate's screen result: screened delta ELPD +- se against the current model
    (on the cut records), whether it gets a full fit, and why (one line)."""

    delta_elpd: float
    delta_elpd_se: float
    kept: bool
    why: str


def _fit_kw(st: ScreenSettings, n_proposal: int) -> dict:
    return {"n_draws": st.n_draws, "n_proposal_min": st.n_proposal_min,
            "n_proposal": max(2 * st.n_proposal_min, int(n_proposal) // 2)}


def fit_screen_current(short, current: ModelFit, *, seed, settings: ScreenSettings,
                       n_proposal: int) -> ModelFit:
    """The current model on the cut records, from its full-data MAP (a few Newton
    steps): the reference of the screened deltas (paired: same observations)."""
    return fit_model(short, current.spec, start=current.theta_map, rng=seed,
                     **_fit_kw(settings, n_proposal))


class ScreenFit:
    """Picklable (executor-mapped): one candidate fitted on the cut records, warm-started
    from the current model's screened MAP as the full fits are from the full one.
    Returns (ModelFit, "") or (None, the error) -- a failed screen fit is retried on the
    full data by the caller, never dropped on the short records' account."""

    def __init__(self, short, current_s: ModelFit, seed, settings, n_proposal):
        self.short, self.current_s, self.seed = short, current_s, seed
        self.settings, self.n_proposal = settings, n_proposal

    def __call__(self, cand):
        cand = as_candidate(cand)
        try:
            spec = add_effect(self.current_s.spec, cand)
            return (fit_model(self.short, spec, start=self.current_s.theta_map,
                              rng=self.seed, **_fit_kw(self.settings, self.n_proposal)), "")
        except Exception as e:  # noqa: BLE001 - retried on the full data
            return None, f"{type(e).__name__}: {e}"


def choose(fits: dict, current_s: ModelFit, scale: float, settings: ScreenSettings, *,
           k_se: float = ranking.K_SE, min_elpd: float = ranking.MIN_ELPD) -> dict:
    """Which screened candidates get a full fit: ``{name: ScreenDecision}``.

    Args:
        fits: ``{name: ModelFit}`` on the cut records (failed fits left out).
        current_s: the current model on the same records.
        scale: full / cut record length (the total over the runs used): a real effect's
            delta ELPD grows ~ scale, its se ~ sqrt(scale).

    Kept: the top ``keep`` by screened delta; every other one whose screened delta is
    within ``margin`` paired se (:func:`ranking.delta_elpd` against the best screened
    fit) of the best AND whose optimistic projection ``scale (d + margin se)`` exceeds
    both ``k_se sqrt(scale) se`` and ``min_elpd`` (it could pass the significance rule
    on the full records; without this, on data with no effect every candidate sits
    within noise of a best that is itself noise and the screen would keep them all).
    """
    if not scale >= 1.0:
        raise ValueError(f"scale = full / cut record length >= 1, got {scale}")
    st = settings
    stats = {n: ranking.delta_elpd(current_s.loo, f.loo) for n, f in fits.items()}
    order = sorted(stats, key=lambda n: -stats[n][0])
    out = {}
    if not order:
        return out
    best = order[0]
    T = st.duration_s
    for i, n in enumerate(order):
        d, se = stats[n]
        if i < st.keep:
            out[n] = ScreenDecision(d, se, True, f"top {st.keep} of the {T:g}-s screen")
            continue
        gap, gse = ranking.delta_elpd(fits[n].loo, fits[best].loo)  # best - n, paired
        within = gap <= st.margin * gse
        d_opt = scale * (d + st.margin * se)
        plausible = d_opt > k_se * math.sqrt(scale) * se and d_opt > min_elpd
        if within and plausible:
            out[n] = ScreenDecision(d, se, True, f"within {st.margin:g} se of the best "
                                    f"screened ({best}: {gap:.1f} +- {gse:.1f} below)")
        elif not within:
            out[n] = ScreenDecision(d, se, False, f"screened out: on the {T:g}-s records "
                                    f"dELPD {d:.1f} +- {se:.1f}, {gap:.1f} +- {gse:.1f} "
                                    f"below the best screened ({best})")
        else:
            out[n] = ScreenDecision(d, se, False, f"screened out: on the {T:g}-s records "
                                    f"dELPD {d:.1f} +- {se:.1f}; x{scale:.2g} records "
                                    "cannot make it significant")
    return out
