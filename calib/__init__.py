"""isocal.calib: simulators as likelihoods, posteriors, diagnostics, reports, CLI.

``calib`` imports ``sim``; ``sim`` never imports ``calib``.
"""

__all__: list[str] = []
