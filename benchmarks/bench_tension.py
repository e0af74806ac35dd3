"""Per-pose tension distribution time along a pose sweep (issue 3 benchmark).

Every method gets the same precomputed structure matrices and wrenches (A(X) evaluation is timed
separately) and solves the same QP (t_ref = middle of the limits, W = I, limits 1..200 N) on a
sweep of pitch -80..80 deg with yaw and roll varying slowly, gravity plus the 28.8 m/s aero load.

Methods: OSQP warm-started (one TensionSolver), OSQP cold (warm_starting off), quadprog and daqp
through qpsolvers pose by pose (inside TensionSolver, i.e. with the exact active-set check; and
raw ``qpsolvers.solve_qp`` for reference), the exact polygon solver batched over all poses.
Aims: OSQP warm >= 2x faster than cold; the fastest path <= 5 us per pose.
"""

from __future__ import annotations

import os
import platform
import time
from pathlib import Path

import numpy as np

from wdpss_opt import loads
from wdpss_opt import tension as T
from wdpss_opt.model import Robot

ROOT = Path(__file__).resolve().parents[1]


def _sweep(robot, N: int) -> np.ndarray:
    s = np.linspace(0.0, 1.0, N)
    P = np.tile(robot.home, (N, 1))
    P[:, 4] = np.deg2rad(-80.0 + 160.0 * s)
    P[:, 5] = np.deg2rad(20.0 * np.sin(2 * np.pi * s))
    P[:, 3] = np.deg2rad(10.0 * np.sin(6 * np.pi * s))
    return P


def _per_pose(solver: T.TensionSolver, A, w) -> tuple[float, np.ndarray, int]:
    N = A.shape[0]
    out = np.empty((N, A.shape[2]))
    iters = 0
    inner = 0.0
    backend = getattr(solver, "_backend", None)
    t0 = time.perf_counter()
    for k in range(N):
        r = solver.solve(None, w_ext=w[k], A=A[k])
        out[k] = r.tensions
        iters += r.iterations
        inner += getattr(backend, "last_run_time", 0.0)
    solver.inner_us = inner / N * 1e6  # OSQP's own run time (update excluded)
    return (time.perf_counter() - t0) / N, out, iters


def _raw_qpsolvers(name: str, spec, A, b, n_max: int) -> float:
    import qpsolvers

    n = min(n_max, A.shape[0])
    q = -spec.W @ spec.t_ref
    t0 = time.perf_counter()
    for k in range(n):
        qpsolvers.solve_qp(spec.W, q, A=A[k], b=b[k], lb=spec.t_min, ub=spec.t_max, solver=name)
    return (time.perf_counter() - t0) / n


def run(quick: bool = False) -> dict:
    """Time every method; returns per-pose times (us), ratios and the agreement (N)."""
    robot = Robot.from_file(ROOT / "problems" / "wdpss8_paper.toml")
    N = 1000 if quick else 10_000
    P = _sweep(robot, N)
    t0 = time.perf_counter()
    A, wg = T.pose_data(robot, P)
    t_A = (time.perf_counter() - t0) / N
    w = wg + loads.aero_wrench(P, 28.8)  # total wrench to balance
    spec = T.make_spec(robot)
    rows: dict[str, dict] = {}

    def record(name, dt, tens, iters=None):
        rows[name] = {"us_per_pose": dt * 1e6, "tensions": tens, "iterations": iters}

    for _ in range(2):  # the second pass is timed (caches, maps, imports warm)
        batch_t0 = time.perf_counter()
        poly = T.distribute_many(robot, P, w, solver="polygon", include_gravity=False, A=A)
        dt_poly = (time.perf_counter() - batch_t0) / N
    record("polygon (batched)", dt_poly, poly.tensions)
    b = -w
    t0 = time.perf_counter()
    T.api._polygon_solve(spec, A, b)
    rows["polygon core (no checks)"] = {"us_per_pose": (time.perf_counter() - t0) / N * 1e6}
    warm = T.TensionSolver(robot, "osqp", include_gravity=False)
    dt, tens, it = _per_pose(warm, A, w)
    record("osqp warm", dt, tens, it / N)
    cold = T.TensionSolver(robot, "osqp", include_gravity=False, warm_start=False)
    dt, tens, it = _per_pose(cold, A, w)
    record("osqp cold", dt, tens, it / N)
    rows["osqp warm: OSQP run_time only"] = {"us_per_pose": warm.inner_us}
    rows["osqp cold: OSQP run_time only"] = {"us_per_pose": cold.inner_us}
    for name in ("quadprog", "daqp"):
        s = T.TensionSolver(robot, name, include_gravity=False)
        dt, tens, it = _per_pose(s, A, w)
        record(f"{name} (qpsolvers, per pose)", dt, tens)
        rows[f"{name} raw solve_qp"] = {"us_per_pose": _raw_qpsolvers(name, spec, A, b, 2000) * 1e6}
    ref = poly.tensions
    ok = poly.ok
    figures = {
        "machine": {
            "processor": platform.processor() or platform.machine(),
            "cpu_count": os.cpu_count(),
            "python": platform.python_version(),
        },
        "poses": N,
        "feasible_poses": int(ok.sum()),
        "A_eval_us_per_pose": t_A * 1e6,
        "methods": {},
    }
    for name, row in rows.items():
        entry = {"us_per_pose": round(row["us_per_pose"], 2)}
        if row.get("tensions") is not None:
            entry["max_diff_vs_polygon_N"] = float(np.abs(row["tensions"][ok] - ref[ok]).max())
        if row.get("iterations") is not None:
            entry["mean_iterations"] = round(float(row["iterations"]), 1)
        figures["methods"][name] = entry
    m = figures["methods"]
    figures["ratio_osqp_cold_over_warm"] = (
        m["osqp cold"]["us_per_pose"] / m["osqp warm"]["us_per_pose"]
    )
    full = [k for k in m if "core" not in k and "only" not in k]
    fastest = min(full, key=lambda k: m[k]["us_per_pose"])
    figures["fastest"] = fastest
    figures["fastest_us_per_pose"] = m[fastest]["us_per_pose"]
    figures["aims_met"] = {
        "osqp_warm_2x_faster_than_cold": figures["ratio_osqp_cold_over_warm"] >= 2.0,
        "fastest_le_5us": figures["fastest_us_per_pose"] <= 5.0,
    }
    return figures


def _table(fig: dict) -> str:
    lines = [
        f"machine: {fig['machine']}",
        f"{fig['poses']} poses ({fig['feasible_poses']} "
        f"feasible), A(X) evaluation {fig['A_eval_us_per_pose']:.2f} us/pose (CasADi map)",
        f"{'method':<34}{'us/pose':>10}{'x polygon':>11}{'iters':>8}{'max |dt| N':>13}",
    ]
    base = fig["methods"]["polygon (batched)"]["us_per_pose"]
    for name, e in fig["methods"].items():
        it = e.get("mean_iterations")
        d = e.get("max_diff_vs_polygon_N")
        lines.append(
            f"{name:<34}{e['us_per_pose']:>10.2f}{e['us_per_pose'] / base:>11.1f}"
            f"{'' if it is None else f'{it:.1f}':>8}"
            f"{'' if d is None else f'{d:.1e}':>13}"
        )
    lines.append(
        f"OSQP cold / warm = {fig['ratio_osqp_cold_over_warm']:.2f}; fastest: "
        f"{fig['fastest']} at {fig['fastest_us_per_pose']:.2f} us/pose; aims "
        f"{fig['aims_met']}"
    )
    return "\n".join(lines)


if __name__ == "__main__":
    import sys

    print(_table(run(quick="--quick" in sys.argv)))
