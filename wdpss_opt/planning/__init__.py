"""Direct-collocation planning of attack-angle sweeps (formulation in ``docs/planning.md``).

Python use::

    from wdpss_opt.planning import plan, plot_plan
    p = plan("problems/sweep_paper.toml")          # a scenario path, dict or Scenario
    print(p.duration, p.tensions.min(), p.stats["solve_time"])
    X, Xd, Xdd, tau = p.sample([0.5, 1.0])         # the collocation polynomials
    p.save("sweep.npz"); plot_plan(p, "sweep.png")

``Planner(scenario)`` keeps the built NLP and re-solves warm; ``plan_many(problems, executor)``
runs a batch through any ``concurrent.futures.Executor`` (problems travel as paths or dicts and
each worker process builds an NLP once per shape); ``max_frequency(scenario, amplitudes)`` finds
the highest oscillation frequency the wires allow at each amplitude, ``max_amplitude(scenario,
frequencies)`` the largest amplitude at each frequency (an ``Envelope``, with the binding limits;
``plot_envelope(envelopes, path)`` draws it).
"""

from __future__ import annotations

from ..errors import SolveTimeout
from .batch import max_frequency, plan, plan_many, planner_for, to_scenario
from .envelope import Envelope, max_amplitude, plot_envelope
from .planner import Planner
from .plot import plot_plan
from .progress import Iterate
from .result import Plan

__all__ = [
    "Envelope",
    "Iterate",
    "Plan",
    "Planner",
    "max_amplitude",
    "max_frequency",
    "plan",
    "plan_many",
    "planner_for",
    "plot_envelope",
    "plot_plan",
    "SolveTimeout",
    "to_scenario",
]
