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

Also: CasADi instruction counts of the model and interval functions, and (full run) the accuracy
of the plan (RK4 re-simulation error per interval) against the number of intervals and degree.
Aims: <= 2 s cold and <= 1 s warm for 100 intervals, degree 3.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from benchmarks.common import machine
from wdpss_opt.errors import WdpssError
from wdpss_opt.planning import Planner
from wdpss_opt.planning.compiled import cache_dir
from wdpss_opt.planning.nlp import point_function
from wdpss_opt.scenario import load_scenario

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
    K = 30 if quick else 100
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
    grid = (20, 40) if quick else (40, 80, 160)  # below 40 the 0.05 deg band is hard to meet
    scale_cases = [_case(sc, k) for k in grid]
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
    from wdpss_opt.planning.problem import layout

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


def main() -> None:
    import json
    import sys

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


if __name__ == "__main__":
    main()
