"""Which isolator elements the Gaussian equivalent linearisation handles (package doc).

One query for every caller (the spectral likelihood, the discrepancy loop's candidates)
instead of hard-coded lists: :func:`supports` and :func:`unsupported_reason` answer for an
element, an element class or a whole isolator exactly what
:func:`sim.linearize.equivalent_linearization` accepts, because it classifies the
elements with the same function (:func:`classify`).
"""

from __future__ import annotations

from ..effects import BoucWen, Element, Isolator
from ..effects.linear import LinearSpring, ViscousDamper
from ..errors import ParameterError

__all__ = ["supports", "unsupported_reason", "classify"]

_REASON = ("a non-linear element with internal states other than Bouc-Wen: Gaussian "
           "equivalent linearisation handles stateless elements, "
           "linear elements with states and Bouc-Wen (Wen's method) only -- use the time "
           "simulation (sim.integrate.simulate, frf_method='simulated' or the time-domain "
           "likelihood)")


def _element_reason(e: Element) -> str:
    if type(e) in (LinearSpring, ViscousDamper) or e.n_states == 0 or e.linear \
            or type(e) is BoucWen:
        return ""
    return f"{e.describe_name()} is {_REASON}"


def _elements(obj) -> tuple[Element, ...]:
    if isinstance(obj, Isolator):
        return tuple(obj.elements)
    if isinstance(obj, Element):
        return (obj,)
    if isinstance(obj, type) and issubclass(obj, Element):
        try:
            return (obj(),)
        except TypeError as e:  # a class that needs constructor arguments
            raise ParameterError("element", "an Element class constructible without "
                                 "arguments (or pass an instance)", obj.__name__) from e
    raise ParameterError("element", "a sim.effects Element (instance or class) or an "
                         "Isolator", type(obj).__name__)


def unsupported_reason(element) -> str:
    """Why :func:`sim.linearize.equivalent_linearization` refuses ``element`` ('' if not).

    Args:
        element: a ``sim.effects`` Element instance or class, or an Isolator (refused if
            any of its elements is).

    Raises:
        ParameterError: ``element`` is not an Element / Element class / Isolator (e.g. a
            RigEffect such as ClampCompliance, which is not part of the isolator).
    """
    for e in _elements(element):
        why = _element_reason(e)
        if why:
            return why
    return ""


def supports(element) -> bool:
    """True when :func:`sim.linearize.equivalent_linearization` accepts ``element``.

    Supported: LinearSpring, ViscousDamper, every stateless element (power law Eq. 8,
    polynomial, non-linear damping, Coulomb friction, stateless custom elements), linear
    elements with internal states (Maxwell, Prony series, fractional Kelvin-Voigt) and
    BoucWen (Wen's method); not supported: other non-linear elements with internal
    states (BergFriction, a custom element with states). An Isolator is supported when
    every element is. Argument and errors as :func:`unsupported_reason`.
    """
    return unsupported_reason(element) == ""


def classify(iso: Isolator):
    """(memoryless non-linear, linear stateful, Bouc-Wen) parts of an isolator.

    Each list holds (element, param slice) resp. (element, param slice, state slice);
    LinearSpring and ViscousDamper are in none (they are the linear coefficients).

    Raises:
        ParameterError: an unsupported element (:func:`unsupported_reason`).
    """
    nl, ve, bw = [], [], []
    for e, ps, zs in zip(iso.elements, iso.param_slices, iso.state_slices, strict=True):
        why = _element_reason(e)
        if why:
            raise ParameterError(e.describe_name(), "an element the Gaussian equivalent "
                                 "linearisation supports, not " + why)
        if type(e) in (LinearSpring, ViscousDamper):
            continue
        if e.n_states == 0:
            nl.append((e, ps))
        elif e.linear:
            ve.append((e, ps, zs))
        else:
            bw.append((e, ps, zs))
    return nl, ve, bw
