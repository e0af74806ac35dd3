"""Entry points: plan one sweep, a batch through an Executor, the oscillation frequency limit."""

from __future__ import annotations

import concurrent.futures as cf
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from ..errors import InfeasibleError, InputError
from ..scenario import Scenario, load_scenario, scenario_from_dict
from .planner import Planner
from .problem import layout
from .result import Plan

_PLANNERS: dict[tuple, Planner] = {}  # per process: one planner (NLP + warm start) per shape


def to_scenario(problem: Scenario | str | Path | dict) -> Scenario:
    """A Scenario from a Scenario, a path to a scenario file, or ``{"data": ..., "base_dir":
    ...}`` / a plain scenario dict (relative paths then from the current folder)."""
    if isinstance(problem, Scenario):
        return problem
    if isinstance(problem, str | Path):
        return load_scenario(problem)
    if isinstance(problem, dict):
        if "data" in problem:
            return scenario_from_dict(
                problem["data"], problem.get("source", "<memory>"), problem.get("base_dir", ".")
            )
        return scenario_from_dict(problem)
    raise InputError(f"plan: expected a Scenario, a path or a dict, got {type(problem).__name__}")


def planner_for(
    sc: Scenario,
    intervals: int | None = None,
    solver: str | None = None,
    compile: bool | None = None,
) -> Planner:
    """This process's Planner for the scenario's shape (built on first use)."""
    key = (id(sc.robot), layout(sc, intervals).key, solver or sc.solver.name, compile)
    pl = _PLANNERS.get(key)
    if pl is None or pl.scenario.robot is not sc.robot:
        pl = _PLANNERS[key] = Planner(sc, intervals, solver, compile)
    return pl


def plan(
    problem: Scenario | str | Path | dict,
    *,
    intervals: int | None = None,
    solver: str | None = None,
    warm: bool = False,
    compile: bool | None = None,
) -> Plan:
    """Plan one sweep (a Scenario, a scenario file or dict).

    ``intervals`` overrides the collocation grid, ``solver`` the scenario's NLP solver
    (ipopt | fatrop); ``warm=True`` starts from this process's last solution of the same shape
    (the NLP itself is always reused); ``compile``: see :mod:`wdpss_opt.planning.compiled`.
    Raises InfeasibleError naming the binding constraint when the request cannot be met.
    """
    sc = to_scenario(problem)
    return planner_for(sc, intervals, solver, compile).solve(sc, warm=warm)


def _plan_worker(args: tuple) -> Plan | Exception:
    problem, kw = args
    try:
        return plan(problem, **kw)
    except InfeasibleError as exc:  # returned, not raised: one infeasible case keeps the batch
        return exc


def plan_many(
    problems: Iterable[Scenario | str | Path | dict],
    executor: cf.Executor | None = None,
    *,
    warm: bool = True,
    **kw: Any,
) -> list[Plan | InfeasibleError]:
    """Plan a batch, in order; infeasible cases come back as their InfeasibleError.

    ``executor``: any ``concurrent.futures.Executor`` (default: serial in this process). Each
    problem is sent as what pickles cheaply (a Scenario pickles as its source dict); workers cache
    one NLP per shape, so a process pool pays the build once per worker. ``warm`` chains warm
    starts between consecutive problems of a worker.
    """
    items = [(p, dict(kw, warm=warm)) for p in problems]
    if executor is None:
        return [_plan_worker(it) for it in items]
    return list(executor.map(_plan_worker, items))


def max_frequency(
    problem: Scenario | str | Path | dict,
    amplitudes_deg: Iterable[float],
    rel_tol: float = 0.01,
    probe_iter: int = 150,
    **kw: Any,
) -> list[tuple[float, float | None]]:
    """Highest frequency (Hz) of the scenario's oscillation the wires allow, per amplitude.

    For each amplitude: a minimum-period solve (``frequency_hz`` free, pure time objective) gives
    a feasible frequency; the NLP is non-convex, so that can be a local optimum, and fixed-
    frequency solves then step up by 5 % until one fails and bisect the bracket to ``rel_tol``.
    A probe that needs more than ``probe_iter`` IPOPT iterations counts as infeasible (proving
    infeasibility takes IPOPT hundreds of restoration iterations; feasible probes take 10-30).
    Returns ``[(amplitude_deg, f_max or None)]``: the highest frequency found feasible, None where
    even the minimum-period problem is infeasible.
    """
    sc = to_scenario(problem)
    if sc.sweep.kind != "oscillation":
        raise InputError("max_frequency: the scenario's sweep must be an oscillation")
    out = []
    for a in amplitudes_deg:
        v = sc.replace(
            {
                "sweep.amplitude_deg": float(a),
                "sweep.frequency_hz": None,
                "objective.time": max(sc.objective.time, 1.0),
                "objective.effort": 1e-7,  # a regulariser only: the pure minimum period
                "objective.smoothness": 1e-7,
            }
        )
        try:
            f_lo = plan(v, **kw).stats["frequency_hz"]
        except InfeasibleError:
            out.append((float(a), None))
            continue
        fixed = v.replace(
            {"objective.time": 0.0, "sweep.frequency_hz": f_lo, "solver.max_iter": probe_iter}
        )

        def feasible(f: float, fixed=fixed) -> bool:
            try:
                plan(fixed.replace({"sweep.frequency_hz": f}), warm=True, **kw)
                return True
            except InfeasibleError:
                return False

        f_hi = 1.05 * f_lo
        for _ in range(20):
            if not feasible(f_hi):
                break
            f_lo, f_hi = f_hi, 1.05 * f_hi
        while f_hi - f_lo > rel_tol * f_lo:
            mid = 0.5 * (f_lo + f_hi)
            f_lo, f_hi = (mid, f_hi) if feasible(mid) else (f_lo, mid)
        out.append((float(a), float(f_lo)))
    return out
