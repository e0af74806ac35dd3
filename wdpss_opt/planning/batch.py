"""Entry points: plan one sweep, a batch through an Executor, the oscillation frequency limit."""

from __future__ import annotations

import concurrent.futures as cf
import math
import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from ..errors import InfeasibleError, InputError
from ..model import Robot
from ..scenario import Scenario, load_scenario, scenario_from_dict
from .planner import Planner
from .problem import layout
from .result import Plan


def to_scenario(
    problem: Scenario | str | Path | dict, robots: dict[str, Robot] | None = None
) -> Scenario:
    """A Scenario from a Scenario, a path to a scenario file, or ``{"data": ..., "base_dir":
    ...}`` / a plain scenario dict (relative paths then from the current folder). ``robots``
    (resolved geometry path -> Robot, owned by the caller) shares Robots between scenarios."""
    if isinstance(problem, Scenario):
        return problem
    if isinstance(problem, str | Path):
        return load_scenario(problem, robots)
    if isinstance(problem, dict):
        if "data" in problem:
            return scenario_from_dict(
                problem["data"],
                problem.get("source", "<memory>"),
                problem.get("base_dir", "."),
                robots,
            )
        return scenario_from_dict(problem, robots=robots)
    raise InputError(f"plan: expected a Scenario, a path or a dict, got {type(problem).__name__}")


def planner_for(
    sc: Scenario,
    intervals: int | None = None,
    solver: str | None = None,
    compile: bool | None = None,
) -> Planner:
    """The calling thread's Planner for the scenario's shape on its robot (built on first use,
    kept by the robot: its NLP is shared, its warm start is per thread)."""
    key = ("planner", layout(sc, intervals).key, solver or sc.solver.name, compile)
    return sc.robot.per_thread(key, lambda: Planner(sc, intervals, solver, compile))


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


def _plan_chunk(problems: list, kw: dict) -> list[Plan | InfeasibleError]:
    """Worker: consecutive problems sharing one Robot per geometry file (so one NLP per shape
    and worker, and warm starts chain along the chunk)."""
    robots: dict[str, Robot] = {}
    out: list[Plan | InfeasibleError] = []
    for problem in problems:
        try:
            out.append(plan(to_scenario(problem, robots), **kw))
        except InfeasibleError as exc:  # returned, not raised: one infeasible case keeps the batch
            out.append(exc)
    return out


def _recipe(problem: Scenario | str | Path | dict) -> Scenario | str | Path | dict:
    """What pickles cheaply and rebuilds without a Robot: a scenario's source dictionary."""
    if isinstance(problem, Scenario):
        return {"data": problem.data, "source": problem.source, "base_dir": problem.base_dir}
    return problem


def plan_many(
    problems: Iterable[Scenario | str | Path | dict],
    executor: cf.Executor | None = None,
    *,
    warm: bool = True,
    chunksize: int | None = None,
    **kw: Any,
) -> list[Plan | InfeasibleError]:
    """Plan a batch, in order; infeasible cases come back as their InfeasibleError.

    ``executor``: any ``concurrent.futures.Executor`` (default: serial in this process). The
    problems go in ``chunksize`` consecutive chunks (default: the batch split evenly over the
    CPUs), each sent as what pickles cheaply (a scenario's source dict); a chunk shares one Robot
    per geometry file, so a worker builds one NLP per shape and chunk. ``warm`` chains warm
    starts between consecutive problems of a chunk.
    """
    kw = dict(kw, warm=warm)
    items = list(problems)
    if executor is None:
        return _plan_chunk(items, kw)
    size = chunksize or max(1, math.ceil(len(items) / (os.cpu_count() or 1)))
    chunks = [[_recipe(p) for p in items[i : i + size]] for i in range(0, len(items), size)]
    futures = [executor.submit(_plan_chunk, ch, kw) for ch in chunks]
    return [r for f in futures for r in f.result()]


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
