"""Candidate effects of the discrepancy loop: which effects to try, how to add them.

A :class:`Candidate` is one physical effect that could be missing from a model: a force
element of :mod:`sim.effects` added to the isolator (``model + CubicDamping()``), a rig
effect (``ClampCompliance``: frees the clamp stiffness ``k_r`` of the m.d.o.f. rig, §6),
or a user's own element (``sim.effects.CustomElement``: a Python callable with declared
parameters). :func:`add_effect` turns a baseline :class:`calib.models.ModelSpec` and a
candidate into the augmented spec (the new parameters free with their default priors);
:func:`library_candidates` lists the candidates the loop tries for a rig and baseline;
:func:`candidates_from_terms` maps the physically named terms of a SINDy search
(``calib.discrepancy.term_search``) to effects of the library.

Which effects are tried (:func:`library_candidates`): every force element of the library
not already in the model, plus ClampCompliance on the m.d.o.f. rig. Whether a candidate is
*evaluable* depends on the likelihood that ranks it (:func:`evaluability`):

* ``"restoring-force"`` (equation error on the reconstructed isolator force,
  :mod:`calib.likelihood.restoring_force`): every force element, state-carrying ones
  (Maxwell, Bouc-Wen, Berg friction, ...) integrated along the measured motion; rig
  effects (ClampCompliance) are not: they do not change the isolator force.
* ``"spectral"`` / ``"modal-table"`` (FRFs / modal parameters by Gaussian equivalent
  linearisation): the elements :func:`sim.linearize.supports` accepts (stateless laws,
  linear viscoelastic elements, Bouc-Wen by Wen's method; not Berg friction), and the
  rig effect ClampCompliance (a rig parameter of the modal model).

Effects that are not evaluable are reported with the reason instead of silently dropped.

Physical reading: each family has one line describing what it does to the effective
modal parameters, completed with the trend the fitted candidate predicts
(:func:`physical_reading`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

from sim.effects import (
    EFFECTS,
    BergFriction,
    BoucWen,
    ClampCompliance,
    CoulombFriction,
    CubicDamping,
    CustomElement,
    Effect,
    Element,
    FractionalKelvinVoigt,
    Isolator,
    LinearSpring,
    Maxwell,
    Param,
    PolynomialStiffness,
    PowerDamping,
    PowerLawStiffness,
    Prior,
    PronySeries,
    QuadraticDamping,
    RigEffect,
    ViscousDamper,
)
from sim.errors import ParameterError

from .._names import unknown_name
from ..likelihood.factory import LOOP_KINDS
from ..models import FreeParam, ModelSpec, resolve_model, with_prior_overrides

__all__ = ["Candidate", "FAMILY_READING", "NOT_LINEARISABLE", "TERM_EFFECTS",
           "LIKELIHOOD_KINDS", "add_effect", "as_candidate", "evaluability",
           "library_candidates", "candidates_from_terms", "physical_reading", "spec_label",
           "GAMMA_PRIOR", "sindy_order", "SINDY_PRUNE"]

#: family of each registry effect -> one-line physical reading of what it does
FAMILY_READING: dict[str, tuple[str, str]] = {
    "power_law_stiffness": ("amplitude-dependent stiffness (Eq. 8)",
                            "the dynamic stiffness changes with deflection amplitude"),
    "polynomial_stiffness": ("polynomial stiffness (Eq. 3)",
                             "quadratic/cubic elastic terms: asymmetry and hardening"),
    "quadratic_damping": ("quadratic damping", "damping grows with velocity amplitude"),
    "cubic_damping": ("cubic damping", "damping grows with velocity amplitude squared"),
    "power_damping": ("power-law damping", "damping varies as a power of velocity"),
    "coulomb_friction": ("friction-type",
                         "dry friction: equivalent damping falls with amplitude"),
    "berg_friction": ("friction-type (Berg)",
                      "stiffness falls and damping rises with amplitude"),
    "bouc_wen": ("hysteretic (Bouc-Wen)", "loop area and softening grow with amplitude"),
    "maxwell": ("viscoelastic (Maxwell)",
                "frequency-dependent stiffness and damping, level-independent"),
    "prony_series": ("viscoelastic (Prony)", "frequency-dependent stiffness and damping"),
    "fractional_kelvin_voigt": ("viscoelastic (fractional)",
                                "stiffness rising as a fractional power of frequency"),
    "clamp_compliance": ("boundary compliance (§6)",
                         "beam modes lower than the clamped model, level-independent"),
    "custom": ("user element", "user-defined force law"),
}

#: effects the equivalent linearisation cannot evaluate when ``sim.linearize`` has no
#: ``unsupported_reason`` query (older sim); otherwise that query decides
NOT_LINEARISABLE = (BoucWen, BergFriction)

#: the likelihood kinds of :class:`calib.discrepancy.builder.LikelihoodBuilder`
#: (:data:`calib.likelihood.factory.LOOP_KINDS`)
LIKELIHOOD_KINDS = LOOP_KINDS

try:  # the single source of truth of what the linearisation handles (sim.linearize)
    from sim.linearize import unsupported_reason as _lin_unsupported
except ImportError:  # pragma: no cover - older sim without the query
    _lin_unsupported = None

#: SINDy term names (``calib.discrepancy.term_search``) -> registry effect
TERM_EFFECTS: dict[str, str] = {
    "x|x|": "power_law_stiffness", "x^2": "polynomial_stiffness",
    "x^3": "polynomial_stiffness", "v|v|": "quadratic_damping", "v^3": "cubic_damping",
    "sign(v)": "coulomb_friction", "tanh(v)": "coulomb_friction", "z": "bouc_wen",
    "maxwell": "maxwell", "x dot": "maxwell",
}

_DEFAULT_LIBRARY = ("power_law_stiffness", "polynomial_stiffness", "cubic_damping",
                    "quadratic_damping", "coulomb_friction", "maxwell", "bouc_wen",
                    "berg_friction")


@dataclass(frozen=True)
class Candidate:
    """One effect to add: ``effect`` (an Element or RigEffect instance) and its name.

    Attributes:
        name: registry name (``"cubic_damping"``) or the user's label.
        effect: the :class:`sim.effects.Element` / :class:`sim.effects.RigEffect`.
        family: key of :data:`FAMILY_READING`.
        evaluable: False when the fast likelihood cannot evaluate it (``reason`` says why).
        source: "library", "sindy" or "user".
    """

    name: str
    effect: Effect
    family: str
    evaluable: bool = True
    reason: str = ""
    source: str = "library"
    meta: dict = field(default_factory=dict, compare=False)

    @property
    def params(self) -> tuple[Param, ...]:
        return tuple(self.effect.params)

    @property
    def param_names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.effect.params)


def _family(effect) -> str:
    if isinstance(effect, CustomElement):
        return "custom"
    return str(getattr(effect, "name", "custom"))


def evaluability(effect, likelihood: str = "spectral") -> tuple[bool, str]:
    """(evaluable, reason if not) of an effect for a likelihood kind (module docstring).

    Args:
        effect: a ``sim.effects`` Element or RigEffect instance.
        likelihood: one of :data:`LIKELIHOOD_KINDS`.
    """
    if likelihood not in LIKELIHOOD_KINDS:
        raise ParameterError("likelihood", " or ".join(f'"{k}"' for k in LIKELIHOOD_KINDS),
                             likelihood)
    if likelihood == "restoring-force":
        if isinstance(effect, RigEffect):
            return False, ("rig effect: it does not change the isolator's restoring force "
                           "(rank it with the spectral likelihood on m.d.o.f. data)")
        return True, ""
    if isinstance(effect, RigEffect):
        return True, ""
    if _lin_unsupported is not None:
        why = _lin_unsupported(effect)
    else:  # pragma: no cover - older sim
        why = ("hysteretic element with memory: sim.linearize cannot linearise it"
               if isinstance(effect, NOT_LINEARISABLE) else "")
    if why:
        return False, (f"not linearisable ({why}); the restoring-force likelihood "
                       "evaluates it on s.d.o.f./component data")
    return True, ""


def as_candidate(obj, *, source: str = "user", name: str | None = None,
                 likelihood: str | None = None) -> Candidate:
    """A Candidate from a registry name, an effect instance or a Candidate.

    ``likelihood``: the kind that will rank it (:func:`evaluability`); None: "spectral"
    for names and effects, a Candidate as given.
    """
    if isinstance(obj, Candidate):
        if likelihood is None:
            return obj
        ok, why = evaluability(obj.effect, likelihood)
        return dataclasses.replace(obj, evaluable=ok, reason=why)
    if isinstance(obj, str):
        cls = EFFECTS.get(obj)
        if cls is None:
            raise unknown_name("candidate", obj, EFFECTS,
                               "an effect instance or one of")
        obj = cls()
        source = "library" if source == "user" else source
    if not isinstance(obj, (Element, RigEffect)):
        raise ParameterError("candidate", "an effect name, a sim.effects Element or "
                             "RigEffect, or a Candidate", type(obj).__name__)
    fam = _family(obj)
    label = name or (getattr(obj, "name", None) if fam != "custom" else None) \
        or getattr(getattr(obj, "_force", None), "__name__", "custom")
    ok, why = evaluability(obj, likelihood or "spectral")
    return Candidate(str(label), obj, fam, ok, why, source)


def _linear_kinds(iso: Isolator) -> set[str]:
    return {_family(e) for e in iso.elements}


def library_candidates(spec: ModelSpec, rig_kind: str, *, names=None,
                       include_unevaluable: bool = True,
                       likelihood: str = "spectral") -> list[Candidate]:
    """Candidates of the library for a baseline ``spec`` on a ``rig_kind`` rig.

    Args:
        spec: the baseline model.
        rig_kind: "sdof" or "mdof" (ClampCompliance only on "mdof", and only when ``k_r``
            is not already free or fixed in the spec).
        names: registry names to consider (default: power-law and polynomial stiffness,
            cubic and quadratic damping, Coulomb friction, Maxwell, Bouc-Wen, Berg
            friction).
        include_unevaluable: list the effects the likelihood cannot evaluate with
            ``evaluable=False`` (and the reason); False: leave them out.
        likelihood: the kind that ranks them (:func:`evaluability`).

    Returns:
        list of :class:`Candidate`, effects already in the model left out.
    """
    have = _linear_kinds(spec.isolator)
    names = list(names or _DEFAULT_LIBRARY)
    out = []
    for n in names:
        if n in have or n in ("linear_spring", "viscous_damper"):
            continue
        if n == "clamp_compliance":
            continue
        c = as_candidate(n, source="library", likelihood=likelihood)
        if not c.evaluable and not include_unevaluable:
            continue
        out.append(c)
    if rig_kind == "mdof" and "k_r" not in spec.free_names and not any(
            k in spec.rig_overrides for k in ("k_r", "k_r0", "k_rL")):
        c = as_candidate(ClampCompliance(), source="library", likelihood=likelihood)
        if c.evaluable or include_unevaluable:
            out.append(c)
    return out


def candidates_from_terms(terms, *, min_probability: float = 0.5,
                          likelihood: str = "spectral") -> list[Candidate]:
    """Map SINDy terms to library candidates.

    Args:
        terms: iterable of ``(term_name, inclusion_probability)`` pairs, or of objects
            with ``name``/``term`` and ``probability``/``inclusion_probability``
            attributes (``calib.discrepancy.term_search`` results), or a mapping.
        min_probability: keep terms with at least this inclusion probability.
        likelihood: the kind that ranks them (:func:`evaluability`).

    Returns:
        one Candidate per distinct mapped effect (source "sindy"), highest probability
        first; unknown term names are ignored.
    """
    items = terms.items() if hasattr(terms, "items") else terms
    best: dict[str, float] = {}
    for t in items:
        if isinstance(t, tuple):
            name, p = t
        else:
            name = getattr(t, "name", getattr(t, "term", None))
            p = getattr(t, "probability", getattr(t, "inclusion_probability", 1.0))
        eff = TERM_EFFECTS.get(str(name).replace(" ", "").replace("*", "")) \
            or TERM_EFFECTS.get(str(name))
        if eff is None or not float(p) >= min_probability:
            continue
        best[eff] = max(best.get(eff, 0.0), float(p))
    order = sorted(best, key=lambda k: -best[k])
    return [Candidate(n, EFFECTS[n](), n, *evaluability(EFFECTS[n](), likelihood),
                      source="sindy", meta={"inclusion_probability": best[n]})
            for n in order]


#: (P_low, P_high) of :func:`sindy_order`'s pruning rule
SINDY_PRUNE = (0.3, 0.8)


def sindy_order(cands, sindy_p, *, prune: bool = True, p_low: float = SINDY_PRUNE[0],
                p_high: float = SINDY_PRUNE[1]) -> list[Candidate]:
    """Order (and prune) candidates by the term search's inclusion probabilities.

    Rule: candidates are ordered by P (``sindy_p``: {effect: P}, the loop's
    :func:`calib.discrepancy._notes.sindy_probabilities`) best first; candidates the term
    library does not cover (no P, e.g. clamp_compliance) come after those with P > p_low
    and before those with P <= p_low. With ``prune`` and a confident proposal (some
    candidate with P >= p_high), each candidate with P <= p_low is kept on its row but
    not fitted: ``evaluable=False`` with the reason (P values given). Without a confident
    proposal (the null, an effect outside the library) nothing is pruned. A failed term
    search (``{"error": ...}``) or no probabilities leave the list as it is.
    """
    cands = list(cands)
    p = {k: float(v) for k, v in (sindy_p or {}).items() if isinstance(v, float)}
    if not p:
        return cands

    def key(c):
        v = p.get(c.name)
        return (1, 0.0) if v is None else ((0, -v) if v > p_low else (2, -v))

    out = sorted(cands, key=key)
    top = max((p[c.name] for c in cands if c.name in p and c.evaluable), default=0.0)
    if not prune or top < p_high:
        return out
    best = next(c.name for c in out if p.get(c.name) == top)
    return [dataclasses.replace(c, evaluable=False, source=c.source, reason=(
        f"pruned by the term search: P = {p[c.name]:.2f} <= {p_low:g} while {best} has "
        f"P = {top:.2f} (fitted with diagnose(sindy_prune=False) or isocal diagnose "
        "--no-sindy)"))
        if c.evaluable and c.name in p and p[c.name] <= p_low else c for c in out]


def add_effect(spec, candidate) -> ModelSpec:
    """The baseline spec plus one effect (new parameters free, default priors).

    ``spec``: ModelSpec / built-in name / TOML path; ``candidate``: anything
    :func:`as_candidate` takes. A force element is appended to the isolator; the
    ClampCompliance rig effect frees the rig parameter ``k_r`` (k_r0 = k_rL).

    Raises:
        ParameterError: a parameter name of the effect is already in the model.
    """
    spec = resolve_model(spec)
    cand = as_candidate(candidate)
    have = set(spec.free_names) | set(spec.fixed_isolator) | set(spec.rig_overrides)
    clash = [n for n in cand.param_names if n in have]
    if clash:
        raise ParameterError(clash[0], f"a parameter name not already in model "
                             f"'{spec.name}' (effect {cand.name})")
    free = list(spec.free)
    if isinstance(cand.effect, RigEffect):
        if not isinstance(cand.effect, ClampCompliance):
            raise ParameterError("candidate", "ClampCompliance (the only rig effect the "
                                 "modal likelihood maps to rig parameters)", cand.name)
        p = cand.effect.params[0]
        free.append(FreeParam(Param(p.name, p.unit, p.doc, p.default, (0.0, math.inf),
                                    p.prior, (True, False)), "rig"))
        iso = spec.isolator
    else:
        iso = spec.isolator + cand.effect
        free += [FreeParam(_calibration_prior(cand, p), "isolator")
                 for p in cand.effect.params]
    err = [f for f in free if f.role == "error"]
    rest = [f for f in free if f.role != "error"]
    # data_scales=None: the builder centres the new parameters on the data as well
    out = dataclasses.replace(spec, name=f"{spec.name} + {cand.name}", isolator=iso,
                              free=tuple(rest + err), data_scales=None)
    # the user's priors for this candidate (model spec [priors], --prior effect.name)
    return with_prior_overrides(out) if spec.prior_overrides else out


#: calibration prior of raw Eq. 8 gamma (N/m^alpha) for a PowerLawStiffness candidate
GAMMA_PRIOR = Prior("normal", (0.0, 1e10))


def _calibration_prior(cand: Candidate, p: Param) -> Param:
    """The effect's Param; for Eq. 8's gamma the prior normal(0, 1e10) N/m^alpha (at
    micrometre deflections the effects default 1e8 cannot move f_n; calib.models)."""
    if cand.family == "power_law_stiffness" and p.name == "gamma":
        return Param(p.name, p.unit, p.doc, p.default, p.bounds, GAMMA_PRIOR, p.strict,
                     p.allow_inf)
    return p


def spec_label(spec: ModelSpec) -> str:
    """Compact model label, e.g. ``"linear + cubic_damping"`` (spec name)."""
    return spec.name


def physical_reading(candidate: Candidate, df_rel: float | None = None,
                     dzeta_rel: float | None = None) -> str:
    """One line of physical reading: family + the fitted trend over the levels.

    Args:
        candidate: the candidate.
        df_rel, dzeta_rel: relative change of the predicted f_n and zeta from the lowest
            to the highest level (fitted candidate), fractions; None: unknown.
    """
    fam, what = FAMILY_READING.get(candidate.family, ("effect", "changes the response"))
    if df_rel is None or dzeta_rel is None:
        return f"{fam}: {what}"

    def word(x, up, down):
        if abs(x) < 2e-3:
            return "is level-independent"
        return f"{up if x > 0 else down} {abs(x) * 100:.1f} % with amplitude"

    return (f"{fam}: stiffness (f_n) {word(df_rel, 'rises', 'falls')}, damping (zeta) "
            f"{word(dzeta_rel, 'rises', 'falls')} -- {what}")


# keep the imported classes referenced (documentation of the library's families)
_FAMILIES = (LinearSpring, ViscousDamper, PowerLawStiffness, PolynomialStiffness,
             QuadraticDamping, CubicDamping, PowerDamping, CoulombFriction, Maxwell,
             PronySeries, FractionalKelvinVoigt)
