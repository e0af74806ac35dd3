"""Collocation planner on the paper's sweep (issue 4 benchmark).

The paper's sweep (-45 to 45 deg at 0.157 rad/s, 11.0 s), degree 3 Radau, 100 intervals (30 in
the quick run). Cold = first solve from the interpolated guess on an NLP already built; warm =
re-solve at 0.16 rad/s from the previous solution. Cases (each IPOPT + MUMPS unless named):

* baseline "MX map, CasADi AD": one interval function mapped over the grid, exact Hessian by
  CasADi's AD through the map (the straightforward formulation of the issue's "known ground");
* "whole NLP expanded to SX" (full run): the same with ``expand=True`` (one big SX graph);
* "custom sparse derivatives": per-interval Jacobian / Lagrangian Hessian / gradient as small SX
  functions, mapped and scattered into the global sparsity (what the planner uses);
* "custom + compiled C": the same interval functions compiled once and cached on disk (listed in
  the quick run only when the library is already cached: compiling takes 30-60 s);
* fatrop (full run, 30 intervals: CasADi's fatrop interface evaluates the whole NLP's Hessian
  once per stage, so its cost grows with K^2), beside IPOPT on the same 30-interval problem.

Peer baseline (full run; ``python -m benchmarks.bench_planning --rockit`` runs it alone): rockit
(``rockit-meco``, dev extra) on the same OCP (:class:`RockitSweep`: the robot's Functions through
``point_function`` as an implicit DAE, the acceleration its algebraic variable; DirectCollocation
on the same grid; the same bounds, objective and IPOPT options, ``expand=True``), cold from the
planner's guess, warm at 0.16 rad/s from its own cold solution. Solves are timed on the calls
after the first; the first call's excess over them is the nlpsol's build (cold and warm apart); rows
"rockit (DAE, collocation)" and ``extra["rockit"]``: build, ratios planner/rockit measured in the
same process, and the agreement of the two optima (objective, attitude, tensions: the same OCP).
Left out of the quick run (its build alone is 10-20 s at 10 intervals); its equivalence on a small
grid is tests/test_rockit_baseline.py. Measured (2 shared cores; planner and rockit solves
alternate, medians of 3 each): docs/planning.md, "Peer baseline: rockit". On the paper sweep
rockit reaches the planner's optimum to 2e-10 (relative objective); solve-time ratios planner /
rockit: cold 0.52 (the planner 1.9x faster), warm 1.44 (rockit 5 iterations, the planner 11);
rockit's build 112 s CPU (258 s wall) plus 70 s CPU for its warm solver.

Also: CasADi instruction counts of the model and interval functions, and (full run) the accuracy
of the plan (RK4 re-simulation error per interval) against the number of intervals and degree.
Aims: <= 2 s cold and <= 1 s warm for 100 intervals, degree 3.
"""

from __future__ import annotations

import importlib.util
import math
import statistics
import time
from pathlib import Path

import casadi as ca
import numpy as np

from benchmarks.common import machine
from wdpss_opt.errors import InputError, WdpssError
from wdpss_opt.planning import Planner
from wdpss_opt.planning.compiled import cache_dir
from wdpss_opt.planning.nlp import point_function, solver_options
from wdpss_opt.planning.problem import layout
from wdpss_opt.scenario import AXES, load_scenario

ROOT = Path(__file__).resolve().parents[1]


def _scenario(quick: bool):
    sc = load_scenario(ROOT / "problems" / "sweep_paper.toml")
    return sc.replace({"sweep.tolerance_deg": 0.2}) if quick else sc


def _case(
    sc, K: int, solver: str = "ipopt", derivatives: str = "custom", compile: bool | None = False
) -> dict:
    """Build, solve cold, then warm at another rate; seconds and iteration counts."""
    pl = Planner(sc, intervals=K, solver=solver, compile=compile)
    pl.derivatives = derivatives
    so = sc.solver
    t0 = time.perf_counter()  # the nlpsol (derivative functions, sparsity) for this case
    pl.nlp.solver(solver, False, so.options, so.max_iter, so.tol, so.verbose, derivatives)
    build = time.perf_counter() - t0
    cold = pl.solve(warm=False)
    warm = pl.solve(sc.replace({"sweep.rate": 0.16}), warm=True)
    return {
        "cold": cold.stats["solve_time"],
        "warm": warm.stats["solve_time"],
        "build": build,
        "nlp_symbolic": pl.nlp.symbolic_time,
        "it_cold": cold.stats["iterations"],
        "it_warm": warm.stats["iterations"],
        "objective": cold.stats["objective"],
        "compiled": cold.stats["compiled"],
        "plan": cold,
    }


def _row(seconds: float) -> dict:
    return {"median": seconds, "min": seconds, "max": seconds, "repeats": 1}


def _accuracy(sc, grid) -> dict:
    """Max RK4 (10 substeps) end-of-interval error per (K, degree), and the solve time."""
    out = {}
    r = sc.robot
    for K, d in grid:
        v = sc.replace({"collocation.degree": d})
        p = Planner(v, intervals=K, compile=False).solve()
        X, Xd = p.X[:-1].copy(), p.Xd[:-1].copy()
        h = np.diff(p.t)[:, None] / 10
        for _ in range(10):
            k1 = (Xd, r.forward_dynamics(X, Xd, p.tau))
            k2 = (
                Xd + h / 2 * k1[1],
                r.forward_dynamics(X + h / 2 * k1[0], Xd + h / 2 * k1[1], p.tau),
            )
            k3 = (
                Xd + h / 2 * k2[1],
                r.forward_dynamics(X + h / 2 * k2[0], Xd + h / 2 * k2[1], p.tau),
            )
            k4 = (Xd + h * k3[1], r.forward_dynamics(X + h * k3[0], Xd + h * k3[1], p.tau))
            X = X + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
            Xd = Xd + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        out[f"K={K}, degree {d}"] = {
            "pos_err_m": float(np.abs(X[:, :3] - p.X[1:, :3]).max()),
            "att_err_deg": float(np.degrees(np.abs(X[:, 3:] - p.X[1:, 3:]).max())),
            "solve_s": p.stats["solve_time"],
        }
    return out


def run(quick: bool = False) -> dict:
    sc = _scenario(quick)
    K = 30 if quick else 100  # quick: 30 (20 take twice the IPOPT iterations, and longer)
    failures: dict[str, str] = {}
    cases = {
        "MX map, CasADi AD": _case(sc, K, derivatives="casadi"),
        "custom sparse derivatives": _case(sc, K),
    }
    if not quick:
        cases["whole NLP expanded to SX"] = _case(sc, K, derivatives="expand")
    probe = Planner(sc, intervals=K, compile=None)  # is a compiled library already cached?
    if not quick or probe.nlp.local["compiled"]:
        cases["custom + compiled C"] = _case(sc, K, compile=True)
    compiled_case = cases.get("custom + compiled C")
    compile_time = compiled_case["plan"].stats["compile_time"] if compiled_case else 0.0
    if not quick:
        s6 = sc.replace({"solver.tol": 1e-6})  # fatrop stalls short of 1e-8 here
        cases["ipopt, 30 intervals"] = _case(s6, 30)
        try:
            cases["fatrop, 30 intervals"] = _case(s6, 30, solver="fatrop")
        except WdpssError as exc:
            failures["fatrop, 30 intervals"] = str(exc)
    peer = None  # the peer baseline (full run): the same OCP in rockit
    if not quick:
        if importlib.util.find_spec("rockit") is None:
            failures[ROCKIT] = ROCKIT_MISSING
        else:
            peer = rockit_case(sc, K)
    grid = (30, 40) if quick else (40, 80, 160)  # below 40 the 0.05 deg band is hard to meet
    # a grid point equal to K is the "custom sparse derivatives" case itself: not solved twice
    scale_cases = [cases["custom sparse derivatives"] if k == K else _case(sc, k) for k in grid]
    scaling = {
        "solve time vs intervals": {
            "x": list(grid),
            "y": {
                "cold": [c["cold"] for c in scale_cases],
                "warm": [c["warm"] for c in scale_cases],
            },
            "xlabel": "collocation intervals (degree 3)",
            "ylabel": "IPOPT solve time (s)",
        }
    }
    base = cases["MX map, CasADi AD"]["cold"]
    rows = {}
    for name, c in cases.items():
        for kind in ("cold", "warm"):
            row = _row(c[kind])
            row["ratio_to_baseline"] = base / c[kind]
            rows[f"{name}: {kind} solve"] = row
    if peer is not None:
        for kind in ("cold", "warm"):
            row = _row(peer[kind])
            row["ratio_to_baseline"] = base / peer[kind]
            rows[f"{ROCKIT}: {kind} solve"] = row
    best = min((c for n, c in cases.items() if "30 intervals" not in n), key=lambda c: c["cold"])
    objs = [c["objective"] for n, c in cases.items() if "30 intervals" not in n]
    p = cases["custom sparse derivatives"]["plan"]
    robot = sc.robot
    n_instr = {
        k: robot.functions[k].n_instructions()
        for k in ("residual", "tensions_implicit", "wire_rates", "forward_dynamics")
    }
    n_instr["collocation point (residual + tensions + wire speeds, CSE)"] = point_function(
        robot, False
    ).n_instructions()
    from wdpss_opt.planning.nlp import nlp_for

    loc = nlp_for(robot, layout(sc, K), False).local
    for k in ("F", "jac", "hess"):
        n_instr[f"interval {k}"] = loc[k].n_instructions()
    extra = {
        "machine": machine(),
        "intervals": K,
        "degree": 3,
        "scheme": "radau",
        "n_variables": p.stats["n_variables"],
        "n_constraints": p.stats["n_constraints"],
        "iterations": {n: [c["it_cold"], c["it_warm"]] for n, c in cases.items()},
        "solver_build_s": {n: c["build"] for n, c in cases.items()},
        "nlp_symbolic_s": {n: c["nlp_symbolic"] for n, c in cases.items()},
        "compile_s_this_run": compile_time,
        "compile_cache": str(cache_dir()),
        "objective_spread": float(max(objs) - min(objs)),
        "n_instructions": n_instr,
        "failures": failures,
    }
    if peer is not None:
        extra["iterations"][ROCKIT] = [peer["it_cold"], peer["it_warm"]]
        extra["rockit"] = peer
    elif quick:
        extra["rockit"] = {"left_out": ROCKIT_QUICK}
    if not quick:
        extra["accuracy"] = _accuracy(sc, [(50, 3), (100, 2), (100, 3), (150, 3), (100, 4)])
    aims = {}
    if not quick:
        aims = {
            "cold solve <= 2 s (100 intervals, degree 3)": {
                "target": 2.0,
                "value": best["cold"],
                "met": best["cold"] <= 2.0,
            },
            "warm solve <= 1 s": {"target": 1.0, "value": best["warm"], "met": best["warm"] <= 1.0},
        }
    return {
        "name": "planning",
        "title": f"Collocation planner, paper sweep, {K} intervals, degree 3 (IPOPT unless named)",
        "unit": "s",
        "rows": rows,
        "baseline": "MX map, CasADi AD: cold solve",
        "aims": aims,
        "scaling": scaling,
        "extra": extra,
        "skipped": [f"{name}: {why}" for name, why in failures.items()],
    }


# ------------------------------------------------------------------ peer baseline: rockit
ROCKIT = "rockit (DAE, collocation)"
ROCKIT_QUICK = (
    "quick run: rockit's build alone (CasADi AD of its whole expanded NLP) takes 10-20 s at 10 "
    "intervals and minutes at 100; the full run compares on 100 intervals and "
    "tests/test_rockit_baseline.py checks on a small grid that the OCP is the planner's"
)
ROCKIT_MISSING = (
    "rockit baseline: rockit-meco is not installed (pip install rockit-meco, dev extra)"
)


def ramp_casadi(t, a0: float, a1: float, T, ramp):
    """:func:`wdpss_opt.scenario.ramp_profile` as a CasADi expression of t (T, ramp symbolic).

    Written again from its docstring, not imported: rockit's band is a second formulation of the
    planner's reference, checked against the planner's bounds by tests/test_rockit_baseline.py.
    """
    r = ca.fmin(ramp, 0.5 * T)
    w = (a1 - a0) / (T - r)

    def up(s):  # angle gained in the first s seconds of a ramp
        return w * (s * s / (2 * r) + r / (4 * math.pi**2) * (ca.cos(2 * math.pi * s / r) - 1))

    cruise = a0 + w * r / 2 + w * (t - r)
    return ca.if_else(t < r, a0 + up(t), ca.if_else(t > T - r, a1 - up(T - t), cruise))


class RockitSweep:
    """The planner's OCP for a continuous sweep at a prescribed rate, written in rockit.

    Same dynamics (the robot's CasADi Functions through :func:`point_function`: Eq. 6 residual,
    ``tensions_implicit``, ``wire_rates``), same grid (K intervals, the scenario's degree and
    scheme, uniform), same bounds and objective, expressed the rockit way:

    * states ``X``, ``Xd`` with ``der(X) = Xd``, ``der(Xd) = a``; ``a`` an algebraic variable
      with ``add_alg(residual(X, Xd, a, tau)) = 0``: rockit collocates the DAE at the
      collocation roots;
    * ``tau`` a piecewise-constant control; a second control ``a0``, the acceleration at each
      interval's start (where tau jumps), with the residual as a ``grid="control"`` constraint:
      the planner's check point at tau = 0;
    * tension and wire-speed limits at ``grid="integrator_roots"`` and ``grid="control"``;
      position and attitude box and the band ``ref(t) +/- tolerance`` on the swept angle at the
      same points (:func:`ramp_casadi`); rest at both ends (``at_t0``, ``at_tf``);
    * objective ``time T + effort / n * integral((t - t_ref)^2) + smoothness * sum |dtau|^2``:
      rockit's ``integral`` of a DAE on a collocation grid is the Radau quadrature at the roots,
      the planner's; ``sum(next(tau) - tau)`` is its sum of squared jumps;
    * duration, ramp, tolerance, t_ref and the weights are parameters (re-solving reuses the
      transcription).
    """

    def __init__(self, sc, K: int, expand: bool = True) -> None:
        from rockit import DirectCollocation, Ocp

        t0 = time.perf_counter()
        lay = layout(sc, K)
        ph = lay.phases[0]
        if (
            len(lay.phases) != 1
            or ph.kind != "track"
            or lay.periodic
            or lay.wind
            or lay.effort_kind != "tension"
            or lay.clearance
            or lay.frequency
        ):
            raise InputError(
                "RockitSweep: only a continuous sweep at a prescribed rate, wind off, tension "
                "effort, no clearance or frequency rows"
            )
        robot = sc.robot
        n = self.n = robot.n_wires
        self.sc, self.K, self.ax, self.expand = sc, K, AXES[sc.sweep.axis], expand
        lim = sc.limits
        ocp = self.ocp = Ocp(t0=0)
        shapes = (("T", 1), ("ramp", 1), ("tol", 1), ("t_ref", n), ("w", 3))
        P = self.P = {k: ocp.parameter(s) for k, s in shapes}
        ocp.set_T(P["T"])
        X, Xd, a = ocp.state(6), ocp.state(6), ocp.algebraic(6)
        tau, a0 = ocp.control(n), ocp.control(6)
        self.X, self.Xd, self.a, self.tau, self.a0 = X, Xd, a, tau, a0
        ocp.set_der(X, Xd)
        ocp.set_der(Xd, a)
        pf = point_function(robot, False)
        r, t, ld = pf(X, Xd, a, tau, 0)  # at the collocation roots (a: the algebraic)
        r0, t0_, ld0 = pf(X, Xd, a0, tau, 0)  # at each interval's start (a0: a control)
        self.t_roots, self.t_starts = t, t0_
        ocp.add_alg(r)
        ocp.subject_to(r0 == 0, grid="control", include_last=False)
        t_lo, t_hi = lim.tension_min + lim.tension_margin, lim.tension_max - lim.tension_margin
        A0, A1 = self.angles = sc.sweep.angles
        ref = ramp_casadi(ocp.t, A0, A1, P["T"], P["ramp"])
        X_lo = np.concatenate([lim.position_min, lim.attitude_min])
        X_hi = np.concatenate([lim.position_max, lim.attitude_max])
        vmax = lim.wire_speed_max
        roots, starts = {"grid": "integrator_roots"}, {"grid": "control", "include_last": False}
        for tt, ll, where in ((t, ld, roots), (t0_, ld0, starts)):
            ocp.subject_to(t_lo <= (tt <= t_hi), **where)
            ocp.subject_to(-vmax <= (ll <= vmax), **where)
            where = {**where, "include_first": False}  # at t = 0 the rest pose below holds
            ocp.subject_to(X_lo <= (X <= X_hi), **where)
            ocp.subject_to(ref - P["tol"] <= (X[self.ax] <= ref + P["tol"]), **where)
        ocp.subject_to(lim.actuator_min <= (tau <= lim.actuator_max), **starts)
        for at, ang in ((ocp.at_t0, A0), (ocp.at_tf, A1)):
            ocp.subject_to(at(X) == self.pose(ang))
            ocp.subject_to(at(Xd) == 0)
        w = P["w"]
        ocp.add_objective(w[0] * P["T"])
        ocp.add_objective(w[1] / n * ocp.integral(ca.sumsqr(t - P["t_ref"])))
        ocp.add_objective(w[2] * ocp.sum(ca.sumsqr(ocp.next(tau) - tau)))
        ocp.method(DirectCollocation(N=K, M=1, degree=lay.degree, scheme=lay.scheme))
        self.define_time = time.perf_counter() - t0
        self.opti = None

    def pose(self, angle: float) -> np.ndarray:
        X = self.sc.robot.home.copy()
        X[self.ax] = angle
        return X

    def set_data(self, sc) -> None:
        """Parameter values of scenario ``sc`` (same shape: another rate, tolerance, weights)."""
        lim, obj, sw = sc.limits, sc.objective, sc.sweep
        t_ref = (
            np.full(self.n, obj.t_ref)
            if obj.t_ref is not None
            else 0.5 * (lim.tension_min + lim.tension_max)
        )
        values = {
            "T": sw.duration,
            "ramp": sw.ramp,
            "tol": sw.tolerance,
            "t_ref": t_ref,
            "w": [obj.time, obj.effort, obj.smoothness],
        }
        for k, v in values.items():
            self.ocp.set_value(self.P[k], v)

    def set_guess(self, planner: Planner) -> None:
        """The planner's cold start: the reference with its rates (closed form here, finite
        differences there), tau and the start accelerations from its initial guess."""
        from wdpss_opt.planning.guess import initial_guess
        from wdpss_opt.planning.problem import guess_duration

        sc, nlp, lay = planner.scenario, planner.nlp, planner.layout
        x0 = initial_guess(sc, lay, nlp, [guess_duration(p) for p in lay.phases])
        s = ca.MX.sym("t")
        ref = ramp_casadi(s, *self.angles, sc.sweep.duration, sc.sweep.ramp)
        rate = ca.jacobian(ref, s)
        motion = ca.Function("motion", [s], [ref, rate, ca.jacobian(rate, s)])
        e = np.zeros(6)
        e[self.ax] = 1.0
        th, thd, thdd = motion(self.ocp.t)
        ocp = self.ocp
        ocp.set_initial(self.X, ca.DM(self.sc.robot.home * (1 - e)) + th * ca.DM(e))
        ocp.set_initial(self.Xd, thd * ca.DM(e))
        ocp.set_initial(self.a, thdd * ca.DM(e))
        ocp.set_initial(self.tau, x0[nlp.itau].T)
        ocp.set_initial(self.a0, x0[nlp.ia[:, 0, :]].T)

    def solver(self, warm: bool) -> None:
        """IPOPT with the planner's options (:func:`solver_options`), ``expand`` as given."""
        so = self.sc.solver
        opts = solver_options("ipopt", warm, so.options, so.max_iter, so.tol, so.verbose)
        opts["expand"] = self.expand
        if self.opti is None:
            self.ocp.solver("ipopt", opts)
        else:  # after transcription: the same NLP, a new nlpsol
            self.opti.solver("ipopt", opts)

    def solve(self) -> dict:
        """Solve from the current initial values; objective, trajectories, statistics."""
        t0 = time.perf_counter()
        sol = self.ocp.solve_limited()  # returns on a failure too: the status says
        wall = time.perf_counter() - t0
        opti = self.opti = self.ocp._method.opti
        st = opti.stats()
        _, X = sol.sample(self.X, grid="control")
        _, Xr = sol.sample(self.X, grid="integrator_roots")
        _, t_starts = sol.sample(self.t_starts, grid="control")
        _, t_roots = sol.sample(self.t_roots, grid="integrator_roots")
        return {
            "wall": wall,
            "objective": float(sol.value(opti.f)),
            "iterations": int(st["iter_count"]),
            "status": st["return_status"],
            "X": X,  # (K+1, 6) at the interval starts and the end
            "X_nodes": Xr.reshape(self.K, -1, 6),  # (K, d, 6) at the collocation roots
            # the plan's layout: each interval's start, then the last root (the end)
            "tensions": np.vstack([t_starts[:-1], t_roots[-1:]]),
            "x": np.asarray(sol.value(opti.x)).ravel(),
            "lam_g": np.asarray(sol.value(opti.lam_g)).ravel(),
        }

    def restart(self, x: np.ndarray, lam_g: np.ndarray | None = None) -> None:
        """Set the NLP's initial point (and multipliers) directly (for repeated solves)."""
        self.opti.set_initial(self.opti.x, x)
        self.opti.set_initial(self.opti.lam_g, 0.0 if lam_g is None else lam_g)


def rockit_case(sc, K: int, expand: bool = True, repeats: int = 3) -> dict:
    """rockit and the planner ("custom sparse derivatives", SX virtual machine) on one OCP.

    rockit: define, transcribe, build (the first call, less a solve), then cold solves from the
    planner's guess; a warm nlpsol (the planner's warm IPOPT options), then warm solves at 0.16
    rad/s from rockit's cold solution (primal and dual, rates not rescaled: the planner rescales
    them). Planner and rockit solves alternate, ``repeats`` each, so that both see the same load;
    medians (wall clock) and their ratios planner/rockit. Builds also in CPU seconds (one
    thread: less sensitive to other jobs on the machine).
    """
    pl = Planner(sc, intervals=K, compile=False)
    warm_sc = sc.replace({"sweep.rate": 0.16})
    rk = RockitSweep(sc, K, expand)
    rk.set_data(sc)
    rk.set_guess(pl)
    rk.solver(warm=False)
    c0, t0 = time.process_time(), time.perf_counter()
    rk.ocp.transcribe()
    transcribe, transcribe_cpu = time.perf_counter() - t0, time.process_time() - c0
    opti = rk.ocp._method.opti
    x_init = np.asarray(opti.debug.value(opti.x, opti.initial())).ravel()
    c0 = time.process_time()
    first = rk.solve()  # nlpsol construction + a cold solve
    first_cpu = time.process_time() - c0
    times: dict[str, list] = {k: [] for k in ("pc", "rc", "pw", "rw", "rc_cpu", "rw_cpu")}
    for _ in range(repeats):
        p_cold = pl.solve(warm=False)
        times["pc"].append(p_cold.stats["solve_time"])
        rk.restart(x_init)
        c0 = time.process_time()
        cold = rk.solve()
        times["rc_cpu"].append(time.process_time() - c0)
        times["rc"].append(cold["wall"])
    last_cold = pl.last
    rk.set_data(warm_sc)
    rk.solver(warm=True)
    rk.restart(cold["x"], cold["lam_g"])
    c0 = time.process_time()
    first_w = rk.solve()
    first_w_cpu = time.process_time() - c0
    for _ in range(repeats):
        pl.last = last_cold  # each warm solve from the same cold solution
        p_warm = pl.solve(warm_sc, warm=True)
        times["pw"].append(p_warm.stats["solve_time"])
        rk.restart(cold["x"], cold["lam_g"])
        c0 = time.process_time()
        warm = rk.solve()
        times["rw_cpu"].append(time.process_time() - c0)
        times["rw"].append(warm["wall"])
    med = {k: statistics.median(v) for k, v in times.items()}

    def agree(plan, r):
        f = plan.stats["objective"]
        return {
            "planner_objective": f,
            "rockit_objective": r["objective"],
            "objective_diff": r["objective"] - f,
            "objective_rel_diff": (r["objective"] - f) / abs(f),
            "planner_status": plan.stats["status"],
            "rockit_status": r["status"],
            "max_angle_diff_deg": float(
                np.degrees(
                    max(
                        np.abs(r["X"][:, 3:] - plan.X[:, 3:]).max(),
                        np.abs(r["X_nodes"][..., 3:] - plan.nodes[:, 1:, 3:6]).max(),
                    )
                )
            ),
            "max_position_diff_m": float(np.abs(r["X"][:, :3] - plan.X[:, :3]).max()),
            "max_tension_diff_N": float(np.abs(r["tensions"] - plan.tensions).max()),
        }

    return {
        "cold": med["rc"],
        "warm": med["rw"],
        "planner_cold": med["pc"],
        "planner_warm": med["pw"],
        "planner_over_rockit_cold": med["pc"] / med["rc"],
        "planner_over_rockit_warm": med["pw"] / med["rw"],
        "solve_times_s": times,
        "repeats": repeats,
        "define_s": rk.define_time,
        "transcribe_s": transcribe,
        "build_s": rk.define_time + transcribe + first["wall"] - med["rc"],
        "build_cpu_s": transcribe_cpu + first_cpu - med["rc_cpu"],
        "warm_build_s": first_w["wall"] - med["rw"],
        "warm_build_cpu_s": first_w_cpu - med["rw_cpu"],
        "it_cold": cold["iterations"],
        "it_warm": warm["iterations"],
        "planner_iterations": [p_cold.stats["iterations"], p_warm.stats["iterations"]],
        "expand": expand,
        "agreement_cold": agree(p_cold, cold),
        "agreement_warm": agree(p_warm, warm),
    }


def rockit_only(K: int = 100) -> dict:
    """The planner and rockit on the paper sweep (:func:`rockit_case`), with the machine."""
    out = rockit_case(_scenario(False), K)
    out["machine"] = machine()
    return out


def main() -> None:
    import json
    import sys

    if "--rockit" in sys.argv:  # only the peer baseline: planner and rockit, 100 intervals
        print(json.dumps(rockit_only(), indent=1, default=float))
        return
    res = run(quick="--quick" in sys.argv)
    ex = res["extra"]
    m = ex["machine"]
    print(
        f"machine: {m['cpu']}, {m['cores']} cores; {ex['intervals']} intervals, "
        f"{ex['n_variables']} variables, {ex['n_constraints']} constraints"
    )
    print(f"{'case':<48}{'seconds':>10}{'speed-up':>10}{'iters':>8}")
    for name, r in res["rows"].items():
        case, kind = name.rsplit(": ", 1)
        it = ex["iterations"][case][0 if kind.startswith("cold") else 1]
        print(f"{name:<48}{r['median']:>10.3f}{r['ratio_to_baseline']:>9.2f}x{it:>8}")
    print(
        "nlpsol build (s):",
        {k: round(v, 2) for k, v in ex["solver_build_s"].items()},
        f"compile this run {ex['compile_s_this_run']:.1f} s",
    )
    print("n_instructions:", ex["n_instructions"])
    for name, why in ex["failures"].items():
        print(f"{name}: FAILED: {why}")
    for aim, a in res["aims"].items():
        print(f"aim {aim}: {a['value']:.3f} s ({'met' if a['met'] else 'NOT met'})")
    if "accuracy" in ex:
        print(json.dumps(ex["accuracy"], indent=1))
    if "rockit" in ex:
        print("rockit:", json.dumps(ex["rockit"], indent=1, default=float))


if __name__ == "__main__":
    main()
