"""PlanIt's science and simulation: pure functions on numpy arrays, no web, no database.

Nothing here imports :mod:`app` or :mod:`worker`.
"""

__version__ = "0.1.0"
