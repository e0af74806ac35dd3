"""Studies built on the simulator and the controllers (``docs/tracking.md``).

* :mod:`.tracking`: tracking files -> :class:`TrackingSetup`; :func:`run` one controller.
* :mod:`.table1`: the paper's Table 1 and the comparison at its 10 points.
* :mod:`.campaigns`: summaries, Monte Carlo, gain / attachment / noise curves.
* :mod:`.plots`: figures of runs and curves.

``scripts/tracking_figures.py`` runs the whole study behind ``docs/tracking.md``.
"""

from .campaigns import (
    attachment_curve,
    fault_outcomes,
    gain_curve,
    monte_carlo,
    noise_curve,
    run_cases,
    summarise,
)
from .table1 import Table1, paper_table1, table1
from .tracking import TrackingSetup, load_tracking, run

__all__ = [
    "Table1",
    "TrackingSetup",
    "attachment_curve",
    "fault_outcomes",
    "gain_curve",
    "load_tracking",
    "monte_carlo",
    "noise_curve",
    "paper_table1",
    "run",
    "run_cases",
    "summarise",
    "table1",
]
