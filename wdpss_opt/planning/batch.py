"""Entry points: plan one sweep, a batch through an Executor, the oscillation frequency limit."""

from __future__ import annotations

import concurrent.futures as cf
import math
import os
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from types import MappingProxyType
from typing import Any

from ..errors import InfeasibleError, InputError, SolverError
from ..model import Robot
from ..scenario import Scenario, load_scenario, scenario_from_dict
from . import diagnose
from .planner import Planner
from .problem import check_intervals, check_steps, layout
from .progress import Hook
from .result import Plan

#: Objective of a fixed-frequency feasibility probe: no time term; effort and smoothness only
#: regularise (any feasible plan will do).
PROBE_OBJECTIVE = MappingProxyType(
    {"objective.time": 0.0, "objective.effort": 1e-7, "objective.smoothness": 1e-7}
)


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
    max_time: float | None = None,
    progress: Hook | None = None,
) -> Plan:
    """Plan one sweep (a Scenario, a scenario file or dict).

    ``intervals`` overrides the collocation grid, ``solver`` the scenario's NLP solver
    (ipopt | fatrop); ``warm=True`` starts from this process's last solution of the same shape
    (the NLP itself is always reused); ``compile``: see :mod:`wdpss_opt.planning.compiled`.
    ``max_time`` (s, default the scenario's ``solver.max_time_s``) bounds the whole call, NLP
    build included (:class:`~wdpss_opt.planning.progress.SolveTimeout` past it); ``progress``
    is called after every IPOPT iteration (:mod:`wdpss_opt.planning.progress`).
    Raises InfeasibleError naming the binding constraint when the request cannot be met.
    """
    started = time.perf_counter()
    sc = to_scenario(problem)
    lay = layout(sc, check_intervals(intervals))
    diagnose.check_request(sc, lay)  # before building anything
    check_steps(sc, intervals)
    return planner_for(sc, intervals, solver, compile).solve(
        sc, warm=warm, check_statics=False, max_time=max_time, progress=progress, started=started
    )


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
        v = min_period_scenario(sc, float(a))
        try:
            f_lo = plan(v, **kw).stats["frequency_hz"]
        except InfeasibleError:
            out.append((float(a), None))
            continue
        fixed = v.replace(
            {**PROBE_OBJECTIVE, "sweep.frequency_hz": f_lo, "solver.max_iter": probe_iter}
        )

        def feasible(f: float, fixed=fixed) -> bool:
            return probe(fixed.replace({"sweep.frequency_hz": f}), **kw) is not None

        out.append((float(a), largest_feasible(feasible, f_lo, rel_tol)[0]))
    return out


def min_period_scenario(sc: Scenario, amplitude_deg: float) -> Scenario:
    """The scenario's oscillation at ``amplitude_deg`` (deg) with its period free and minimised
    (the time objective; effort and smoothness weights only regularise)."""
    return sc.replace(
        {
            "sweep.amplitude_deg": float(amplitude_deg),
            "sweep.frequency_hz": None,
            "objective.time": max(sc.objective.time, 1.0),
            "objective.effort": 1e-7,  # a regulariser only: the pure minimum period
            "objective.smoothness": 1e-7,
        }
    )


def probe(
    problem: Scenario, warm: bool = True, errors: list | None = None, **kw: Any
) -> Plan | None:
    """One feasibility probe: the plan (``warm``: started from this thread's last feasible plan
    of the same shape), or None when no plan comes out: infeasible, or not proven within
    ``solver.max_iter`` (InfeasibleError), or stopped there on a feasible but unconverged point
    (SolverError; options the solver rejects raise already in the caller's first, unprobed
    solve). ``errors``: a list that receives the exception of a failed probe. ``kw``: see
    :func:`plan`."""
    try:
        return plan(problem, warm=warm, **kw)
    except (InfeasibleError, SolverError) as exc:
        if errors is not None:
            errors.append(exc)
        return None


def largest_feasible(
    feasible: Callable[[float], bool],
    lo: float,
    rel_tol: float,
    *,
    step: float = 1.05,
    cap: float = math.inf,
    steps: int = 20,
    first: float | None = None,
) -> tuple[float, bool]:
    """The largest x found with ``feasible(x)``, from a feasible ``lo > 0``: ``(x, capped)``.

    Steps up from ``lo`` by the factor ``step`` (at most ``steps`` times, never beyond ``cap``)
    until a probe fails, then bisects the bracket until ``hi - lo <= rel_tol * lo`` (at the
    geometric mean while ``hi > 2 lo``, else the arithmetic one). ``first``: a guess above
    ``lo``, tried first: stepping up starts from it when it is feasible, and steps down from it
    by ``step`` to a feasible value (or ``lo``) when it is not. ``capped``: ``cap`` itself was
    feasible (then ``x = cap``, no bracket). Same units as ``lo`` (Hz, deg, ...).
    """
    start = lo if first is None or first <= lo else min(first, cap)
    if start > lo and not feasible(start):
        lo, hi = _step_down(feasible, lo, start, step, rel_tol)
    elif start > lo and start >= cap:
        return float(start), True
    else:
        lo, hi, capped = _step_up(feasible, start, step, cap, steps)
        if capped:
            return float(lo), True
    while hi - lo > rel_tol * lo:
        mid = math.sqrt(lo * hi) if hi > 2.0 * lo else 0.5 * (lo + hi)
        lo, hi = (mid, hi) if feasible(mid) else (lo, mid)
    return float(lo), False


def _step_up(feasible, lo: float, step: float, cap: float, steps: int) -> tuple:
    """From a feasible lo: ``(lo, hi, capped)``, hi the first failing step (not proven when all
    ``steps`` passed), or ``(cap, cap, True)`` when the cap is feasible."""
    hi = min(step * lo, cap)
    for _ in range(steps):
        if not feasible(hi):
            break
        if hi >= cap:
            return hi, hi, True
        lo, hi = hi, min(step * hi, cap)
    return lo, hi, False


def _step_down(feasible, lo: float, hi: float, step: float, rel_tol: float) -> tuple:
    """From an infeasible hi above a feasible lo: ``(lo, hi)`` with ``hi / lo <= step (1 +
    rel_tol)``, stepping hi down by ``step`` to the first feasible value (or to ``lo``)."""
    while hi / step > lo * (1.0 + rel_tol):
        if feasible(hi / step):
            return hi / step, hi
        hi /= step
    return lo, hi
