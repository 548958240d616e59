"""The largest values the optimizer's commands accept, one definition each.

Checked on the command line (before any work; the help states them) and by the functions
behind the commands. Each bounds what a run holds in memory at once: every subject's runs
(and their optimizers) are created up front, and a bootstrap draws ``resamples x subjects``
indices in one array.
"""

from __future__ import annotations

__all__ = ["COMPARE_MAX_SUBJECTS", "MAX_BOOTSTRAP", "METHODS_MAX_BUDGET", "METHODS_MAX_GRID",
           "SWEEP_MAX_SUBJECTS"]

#: Subjects of one ``compare`` (three runs each, advanced together in one process).
COMPARE_MAX_SUBJECTS = 1000
#: Subjects per population of one sweep (``sweep``, ``methods``).
SWEEP_MAX_SUBJECTS = 10_000
#: Bootstrap resamples of a report (``sweep --report``, ``report``).
MAX_BOOTSTRAP = 100_000
#: Reference grid points per axis of ``methods`` (the grid has up to its square per subject).
METHODS_MAX_GRID = 200
#: Movements per method and subject of ``methods``.
METHODS_MAX_BUDGET = 100_000
