"""The discrepancy loop: compare a calibrated model with measurements and find what is missing.

Part 1 (non-parametric): ``restoring_force`` (G, dx, dv from measured signals),
``signatures`` (signatures of missing physics with significances and readings),
``term_search`` (sparse regression of the residual force on physically named terms),
``plots`` (hysteresis loops, residual maps). Import the submodules directly.
"""
