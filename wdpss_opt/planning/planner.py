"""Planner: fills the cached NLP's bounds and parameters from a scenario, solves, checks.

``Planner(scenario)`` finds (or builds) the NLP of the scenario's shape, then ``solve()`` fills in
the numbers (durations, angles, limits, wind, weights), starts from a smooth interpolation of the
sweep (or the previous solution: a warm start) and returns a :class:`Plan`. Requests that cannot
be met raise :class:`~wdpss_opt.errors.InfeasibleError` naming the constraint and where it binds.
Every plan reports its smallest clearance and its lowest rigid-body frequency
(:mod:`.frequency`) in ``plan.stats``.
"""

from __future__ import annotations

import math
import time

import numpy as np

from ..errors import InfeasibleError, InputError, SolverError, SolveTimeout
from ..scenario import AXES, MAX_TIME_MAX, STEP_MIN, Scenario
from . import diagnose, frequency
from .guess import initial_guess
from .nlp import NLP, nlp_for
from .problem import Layout, check_steps, cruise, guess_duration, layout
from .progress import TIMEOUT_STATUSES, Hook
from .result import Plan

_OK = {"Solve_Succeeded", "Solved_To_Acceptable_Level", "success", "Success"}
H_MIN, H_MAX = STEP_MIN, 5.0  # bounds of a free step length, s (fixed ones: scenario.STEP_MAX)


class Planner:
    """Plans the sweeps of one problem shape; re-solves with new data and a warm start.

    ``planner = Planner(scenario); plan = planner.solve()``; then
    ``planner.solve(scenario.replace({"wind_speed": 20.0}), warm=True)`` reuses the NLP (same
    shape) and starts from the last solution (primal and dual). ``compile``: see
    :mod:`wdpss_opt.planning.compiled` (None: use a shipped or cached compiled library if there
    is one). ``lean``: the NLP with fewer variables (see :mod:`wdpss_opt.planning.nlp`): faster
    feasible solves, slower detection of an infeasible request.
    """

    def __init__(
        self,
        scenario: Scenario,
        intervals: int | None = None,
        solver: str | None = None,
        compile: bool | None = None,
        lean: bool = False,
    ) -> None:
        self.scenario = scenario
        self.intervals = intervals
        self.solver_name = solver or scenario.solver.name
        check_steps(scenario, intervals)  # before building: a grid that cannot work is named
        self.layout: Layout = layout(scenario, intervals)
        t0 = time.perf_counter()
        stages = self.solver_name == "fatrop"  # the stage form (see nlp)
        self.nlp: NLP = nlp_for(scenario.robot, self.layout, compile, stages, lean and not stages)
        self.build_time = time.perf_counter() - t0
        self.last: dict | None = None
        self.derivatives = "custom"  # see NLP.solver (the benchmark compares the others)

    def solve(
        self,
        scenario: Scenario | None = None,
        warm: bool | None = None,
        check_statics: bool = True,
        *,
        max_time: float | None = None,
        progress: Hook | None = None,
        started: float | None = None,
    ) -> Plan:
        """Plan ``scenario`` (default: the planner's own; it must have the same shape).

        ``warm`` (default: True when this planner has solved before) starts from the previous
        solution, its rates rescaled to the new durations. ``max_time`` (s, default the
        scenario's ``solver.max_time_s``) bounds the time from ``started`` (a
        ``time.perf_counter()`` value, default: now) to the end of the solve: past it the solve
        stops and :class:`~wdpss_opt.planning.progress.SolveTimeout` says where the time went.
        ``progress`` is called with an :class:`~wdpss_opt.planning.progress.Iterate` after each
        IPOPT iteration, and its ``close()``, if it has one, after the solve (see
        :mod:`wdpss_opt.planning.progress`).
        """
        started = time.perf_counter() if started is None else started
        sc = scenario or self.scenario
        limit = sc.solver.max_time if max_time is None else _max_time(max_time)
        deadline = started + limit
        lay = layout(sc, self.intervals)
        if lay.key != self.layout.key or sc.robot is not self.scenario.robot:
            raise InputError(
                "Planner.solve: the scenario has another problem shape (phases, "
                "grid, wind on/off); use a new Planner or plan()"
            )
        warm = self.last is not None if warm is None else warm
        if check_statics:
            check_steps(sc, self.intervals)
            diagnose.check_request(sc, lay)
        nlp = self.nlp
        if time.perf_counter() > deadline:
            raise SolveTimeout(sc.source, limit, time.perf_counter() - started, "build")
        T_guess = [guess_duration(p) for p in lay.phases]
        data = _bounds(sc, lay, nlp, T_guess)
        if warm and self.last is not None:
            x0 = _rescaled(nlp, self.last, data["p"])
            lam_x, lam_g = self.last["lam_x"], self.last["lam_g"]
        else:
            x0, lam_x, lam_g = initial_guess(sc, lay, nlp, T_guess), None, None
            warm = False
        so = sc.solver
        t0 = time.perf_counter()
        try:
            solver, _ = nlp.solver(
                self.solver_name,
                warm,
                so.options,
                so.max_iter,
                so.tol,
                so.verbose,
                self.derivatives,
                limit,
            )
        except RuntimeError as exc:
            lines = [ln for ln in str(exc).splitlines() if ln.strip()]
            raise SolverError(
                f"{self.solver_name} rejected its options (solver.options of {sc.source}): "
                f"{lines[-1] if lines else exc}"
            ) from None
        solver_build = time.perf_counter() - t0
        args = dict(
            x0=np.clip(x0, data["lbx"], data["ubx"]),
            p=data["p"],
            lbx=data["lbx"],
            ubx=data["ubx"],
            lbg=data["lbg"],
            ubg=data["ubg"],
        )
        if lam_x is not None:
            args.update(lam_x0=lam_x, lam_g0=lam_g)
        if time.perf_counter() > deadline:
            raise SolveTimeout(sc.source, limit, time.perf_counter() - started, "build")
        t0 = time.perf_counter()
        run = nlp.monitor.watch(deadline, limit, started, progress, data, nlp)
        try:
            res = solver(**args)
        except RuntimeError as exc:
            raise SolverError(f"{self.solver_name} failed: {str(exc).splitlines()[-1]}") from None
        finally:
            nlp.monitor.done()
            if hasattr(progress, "close"):
                progress.close()
        wall = time.perf_counter() - t0
        st = solver.stats()
        _check_time(sc, st, run, limit, started, self.solver_name)
        out = {k: np.asarray(res[k].full()).ravel() for k in ("x", "g", "lam_g", "lam_x")}
        status = st.get("return_status", "unknown")
        if status == "Invalid_Option":
            raise SolverError(
                f"{self.solver_name}: Invalid_Option: an option in solver.options of {sc.source} "
                f"is not usable here ({sorted(so.options)}; e.g. a linear solver that this build "
                "does not have)"
            )
        if not isinstance(status, str):  # fatrop: an integer flag
            status = f"{st.get('unified_return_status', 'flag')} ({status})"
        stats = {
            "solver": self.solver_name,
            "status": status,
            "success": bool(st.get("success")),
            "iterations": int(st.get("iter_count", -1)),
            "solve_time": wall,
            "build_time": self.build_time + solver_build,
            "objective": float(res["f"]),
            "warm": bool(warm),
            "compiled": nlp.local["compiled"],
            "kernels": nlp.local["kernels"].source,  # shipped | cache | compiled | sx
            "compile_time": nlp.local["compile_time"],
            "n_variables": nlp.nx,
            "n_constraints": nlp.ng,
            "intervals": nlp.K,
            "degree": lay.degree,
            "scheme": lay.scheme,
            "time_limit": limit,
        }
        self.build_time = 0.0  # paid once
        viol = diagnose.violations(nlp, out, data)
        stats["max_violation"] = viol["max"]
        if not (stats["success"] or status in _OK) or viol["max"] > 1e-5:
            diagnose.raise_failure(sc, lay, nlp, out, data, stats, viol)
        self.last = {"x": out["x"], "lam_x": out["lam_x"], "lam_g": out["lam_g"], "p": data["p"]}
        plan = _plan(sc, lay, nlp, out, data, stats)
        diagnose.check_clearance(sc, plan, nlp)
        frequency.check_plan(sc, plan, nlp, out, data)
        return plan


def _max_time(value: float) -> float:
    """A time limit passed in code (s): finite and > 0."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise InputError(f"max_time: must be a number of seconds, got {value!r}")
    if not (math.isfinite(value) and 0 < value <= MAX_TIME_MAX):
        raise InputError(f"max_time: must be > 0 and <= {MAX_TIME_MAX:g} s, got {value!r}")
    return float(value)


def _check_time(sc: Scenario, st: dict, run, limit: float, started: float, name: str) -> None:
    """SolveTimeout when the solver stopped on the time limit (IPOPT's ``max_wall_time`` or the
    monitor's deadline), with IPOPT's last primal and dual infeasibility."""
    status = st.get("return_status")
    if not (run.stopped or status in TIMEOUT_STATUSES[:2]):
        return
    its = st.get("iterations") or {}
    inf_pr, inf_du = its.get("inf_pr") or [math.nan], its.get("inf_du") or [math.nan]
    raise SolveTimeout(
        sc.source,
        limit,
        time.perf_counter() - started,
        name,
        int(st.get("iter_count", run.iterations)),
        float(inf_pr[-1]),
        float(inf_du[-1]),
    )


def _rescaled(nlp: NLP, last: dict, p_new: np.ndarray) -> np.ndarray:
    """The previous solution with rates and accelerations rescaled to the new fixed steps."""
    x = last["x"].copy()
    nf = len(nlp.fixed_phases)
    if nf == 0:
        return x
    ratio = np.ones(nlp.K)
    r_phase = last["p"][:nf] / p_new[:nf]
    for j, ph in enumerate(nlp.fixed_phases):
        ratio[nlp.phase_of == ph] = r_phase[j]
    # one factor per variable (with Radau, z_k+1 and the last node are one variable)
    f = np.ones_like(x)
    f[nlp.iz[:-1, 6:]] = ratio[:, None]
    f[nlp.iz[-1, 6:]] = ratio[-1]
    f[nlp.iZ[:, :, 6:]] = ratio[:, None, None]
    f[nlp.ia] = ratio[:, None, None] ** 2
    return x * f


def _axis_pose(sc: Scenario, angle: float) -> np.ndarray:
    X = sc.robot.home.copy()
    X[AXES[sc.sweep.axis]] = angle
    return X


def _bounds(sc: Scenario, lay: Layout, nlp: NLP, T_guess) -> dict:
    """lbx/ubx, lbg/ubg and p of one solve (see nlp.NLP for the index arrays)."""
    lim, n, K, ax = sc.limits, nlp.n, nlp.K, AXES[sc.sweep.axis]
    lbx, ubx = np.full(nlp.nx, -np.inf), np.full(nlp.nx, np.inf)
    Xlo = np.concatenate([lim.position_min, lim.attitude_min])
    Xhi = np.concatenate([lim.position_max, lim.attitude_max])
    for idx in (nlp.iz[:, :6], nlp.iZ[:, :, :6]):
        lbx[idx], ubx[idx] = Xlo, Xhi
    lbx[nlp.itau], ubx[nlp.itau] = lim.actuator_min, lim.actuator_max
    lbx[nlp.ih], ubx[nlp.ih] = H_MIN, H_MAX
    k0 = 0
    for p in lay.phases:
        ks = np.arange(k0, k0 + p.K)
        s_z = (ks - k0) / p.K  # normalised phase time of z_k
        s_Z = (ks[:, None] - k0 + nlp.check_tau[None, 1 : nlp.d + 1]) / p.K
        if p.kind == "track":
            for idx, s in ((nlp.iz[ks, ax], s_z), (nlp.iZ[ks, :, ax], s_Z)):
                ref = p.reference(s)
                lbx[idx] = np.maximum(lbx[idx], ref - p.tolerance)
                ubx[idx] = np.minimum(ubx[idx], ref + p.tolerance)
        if p.kind == "hold":
            kk = np.arange(k0, k0 + p.K + 1)
            for idx in (nlp.iz[kk, ax], nlp.iZ[ks, :, ax]):
                lbx[idx], ubx[idx] = p.start - p.tolerance, p.start + p.tolerance
            # held exactly still: Xd = 0 at every node makes the Xd polynomial zero on the whole
            # hold (node bounds alone would let it overshoot between nodes); still_tolerance is
            # then the acceptance check, reported as stats["hold_speed_max"]
            for idx in (nlp.iz[kk, 6:], nlp.iZ[ks, :, 6:]):
                lbx[idx] = ubx[idx] = 0.0
        k0 += p.K
    if not lay.periodic:
        # at rest at both ends, at home with the swept angle set: Xd = 0. tau is piecewise
        # constant, so the acceleration steps at t = 0 and T as tau does (before and after the
        # sweep tau holds the static tensions).
        for k, ang in ((0, lay.phases[0].start), (K, lay.phases[-1].end)):
            lbx[nlp.iz[k, :6]] = ubx[nlp.iz[k, :6]] = _axis_pose(sc, ang)
            lbx[nlp.iz[k, 6:]] = ubx[nlp.iz[k, 6:]] = 0.0
    else:  # the oscillation's phase: the swept angle starts at the mean, rising
        ph = lay.phases[0]
        lbx[nlp.iz[0, ax]] = ubx[nlp.iz[0, ax]] = ph.reference(np.array(0.0))
    bad = np.nonzero(lbx > ubx + 1e-12)[0]
    if bad.size:
        raise InfeasibleError(_bound_conflict(sc, nlp, int(bad[0])))
    lbg, ubg = np.zeros(nlp.ng), np.zeros(nlp.ng)
    lbg[nlp.ig_t] = lim.tension_min + lim.tension_margin
    ubg[nlp.ig_t] = lim.tension_max - lim.tension_margin
    lbg[nlp.ig_v], ubg[nlp.ig_v] = -lim.wire_speed_max, lim.wire_speed_max
    if nlp.ig_c.size:
        lbg[nlp.ig_c], ubg[nlp.ig_c] = lim.clearance_min, np.inf
    if nlp.ig_f.size:
        lbg[nlp.ig_f], ubg[nlp.ig_f] = frequency.PIVOT_MIN, np.inf
    obj = sc.objective
    t_ref = (
        np.full(n, obj.t_ref)
        if obj.t_ref is not None
        else 0.5 * (lim.tension_min + lim.tension_max)
    )
    h_fixed = [lay.phases[i].duration / lay.phases[i].K for i in nlp.fixed_phases]
    p = np.concatenate([h_fixed, [sc.wind_speed], t_ref, [obj.time, obj.effort, obj.smoothness]])
    if lay.frequency:
        p = np.concatenate([p, [frequency.omega_squared(lim.min_frequency_hz)]])
    return {"lbx": lbx, "ubx": ubx, "lbg": lbg, "ubg": ubg, "p": p, "t_ref": t_ref}


def _bound_conflict(sc: Scenario, nlp: NLP, i: int) -> str:
    where = np.argwhere(nlp.iz == i)
    comp = int(where[0, 1]) if where.size else int(np.argwhere(nlp.iZ == i)[0, 2])
    names = ["x", "y", "z", "roll", "pitch", "yaw"]
    what = names[comp % 6] + ("" if comp < 6 else " rate")
    return (
        f"attitude/position limits: the sweep asks for {what} outside the [limits] box "
        f"(attitude_min_deg/attitude_max_deg, position_min/max) of {sc.source}"
    )


def _plan(sc: Scenario, lay: Layout, nlp: NLP, out: dict, data: dict, stats: dict) -> Plan:
    x, K, d = out["x"], nlp.K, nlp.d
    h = np.empty(K)
    h_fixed = data["p"][: len(nlp.fixed_phases)]
    h_of = {ph: h_fixed[j] for j, ph in enumerate(nlp.fixed_phases)}
    h_of.update({ph: x[nlp.ih[j]] for j, ph in enumerate(nlp.free_phases)})
    for k in range(K):
        h[k] = h_of[int(nlp.phase_of[k])]
    t = np.concatenate([[0.0], np.cumsum(h)])
    Z = x[nlp.iz]
    nodes = np.concatenate([Z[:-1, None, :], x[nlp.iZ]], axis=1)
    gt = out["g"][nlp.ig_t]  # (K, m, n)
    tensions = np.concatenate([gt[:, 0, :], gt[-1:, -1, :]], axis=0)
    stats["duration"] = float(t[-1])
    stats["tension_min"] = float(gt.min())
    stats["tension_max"] = float(gt.max())
    stats["wire_speed_max"] = float(np.abs(out["g"][nlp.ig_v]).max())
    ax = AXES[sc.sweep.axis]
    stats["peak_rate"] = float(np.abs(nodes[:, :, 6 + ax]).max())  # rad/s, the swept angle's
    reached = cruise(sc.sweep)
    if reached is not None:
        stats["cruise_reached"] = reached
    if sc.sweep.kind == "oscillation":
        stats["frequency_hz"] = sc.sweep.periods / float(t[-1])
    holds = [k for k in range(K) if lay.phases[int(nlp.phase_of[k])].kind == "hold"]
    if holds:
        stats["hold_speed_max"] = float(np.abs(nodes[holds][:, :, 6:]).max())
    return Plan(
        t=t,
        X=Z[:, :6],
        Xd=Z[:, 6:],
        tau=x[nlp.itau],
        tensions=tensions,
        geometry=str(sc.geometry_path),
        nodes=nodes,
        degree=d,
        scheme=lay.scheme,
        stats=stats,
        axis=AXES[sc.sweep.axis],
        name=sc.name,
    )


def angle_deg(X: np.ndarray, axis: int) -> float:
    return math.degrees(float(X[axis]))
