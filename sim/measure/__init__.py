"""The measurement chain and FRF processing of Richards & Singh (§4-5).

``noise``   sensor noise;
``chain``   Chebyshev I anti-alias filter and decimation (the paper's 2048 -> 256 Hz);
``spectra`` H1, H2, coherence, auto/cross spectra, |H1| random error, harmonics,
            stepped-sine FRFs, up/down sweep comparison;
``modal``   modal curve fit: LSCF poles + stabilisation diagram + LSFD residues/shapes.
"""

from .chain import anti_alias, anti_alias_response, anti_alias_sos, decimate, process_paper_chain
from .modal import ModalFit, StabilisationOrder, fit_modes, mac
from .noise import add_sensor_noise
from .spectra import (
    FRFEstimate,
    Harmonics,
    SineFRF,
    Spectrum,
    SweepDifference,
    auto_spectrum,
    coherence,
    effective_averages,
    frf_estimate,
    h1,
    h1_std,
    h2,
    harmonics,
    sine_phasors,
    stepped_sine_frf,
    sweep_difference,
)

__all__ = [
    "add_sensor_noise",
    "anti_alias",
    "anti_alias_response",
    "anti_alias_sos",
    "decimate",
    "process_paper_chain",
    "Spectrum",
    "FRFEstimate",
    "Harmonics",
    "SineFRF",
    "SweepDifference",
    "auto_spectrum",
    "frf_estimate",
    "h1",
    "h2",
    "coherence",
    "h1_std",
    "effective_averages",
    "harmonics",
    "sine_phasors",
    "stepped_sine_frf",
    "sweep_difference",
    "ModalFit",
    "StabilisationOrder",
    "fit_modes",
    "mac",
]
