"""ASlib (the algorithm selection library's scenario format, Bischl et al. 2016) out and in.

:mod:`.scenario` parses a scenario directory into numpy arrays, :mod:`.select` turns its
features into problem classes and scores the coordinator's rule on its cross-validation folds,
:mod:`.export` writes an ``evaluate --score-all-arms`` batch as a scenario. See docs/aslib.md.
"""
