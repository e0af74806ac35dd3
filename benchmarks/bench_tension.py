"""Per-pose tension distribution time along a pose sweep (issue 3 benchmark).

Every method solves the same QP (t_ref = middle of the limits, W = I, limits 1..200 N) on a sweep
of pitch -80..80 deg with yaw and roll varying slowly, against gravity plus the 28.8 m/s aero
load, and gets the same precomputed structure matrices and wrenches (except the row that
includes A(X)). Baseline: quadprog through ``qpsolvers.solve_qp``, one call per pose, the way a
per-pose QP toolbox works (raw qpsolvers rows have no checks and OSQP's there runs with
qpsolvers' default tolerances). ``ratio_to_baseline`` is the speed-up (baseline / row time).

OSQP rows, all through :class:`wdpss_opt.tension.TensionSolver` (checks included):

* "OSQP warm": one instance, ``Ax``/``l``/``u`` updates, warm start from the previous pose;
* "OSQP, same instance, no warm start": ``warm_start=False`` (factorisation reused, ADMM from 0);
* "OSQP cold": ``reset()`` before every pose, so OSQP is set up anew per pose (new sparse
  matrices, symbolic and numeric factorisation), as a per-pose QP toolbox does.

The issue's aim "OSQP warm at least 2x faster than OSQP cold" is judged on warm against cold
(reuse against no reuse).

Polygon rows (issue 15, aim <= 1 us per pose batched): ``distribute_many(...,
solver="polygon", A=A)`` with the precomputed pose-major A of every other row (one blocked
transposing copy inside), and with A from ``robot.structure_matrix(P)`` (the library's batched
kinematics: component-major storage, no copy). The machine is shared: absolute times vary
several-fold from run to run; read the ratios to the baseline.

One call per pose (issue 10): ``distribute(robot, X, w_ext)`` per pose (A(X) and gravity inside,
the calling thread's cached solver) against quadprog through ``qpsolvers.solve_qp`` per pose,
once with precomputed A and b (the baseline row) and once computing them per pose with the
robot's wrappers (``robot.structure_matrix``, ``robot.gravity_wrench``: the same inputs as
``distribute``). The aim's ratio is measured interleaved (the two alternate, min of the
repeats), so that load from other jobs hits both alike.

    python -m benchmarks.bench_tension [--quick]
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from benchmarks.common import machine, scaled, timeit
from benchmarks.suite import table
from wdpss_opt import loads
from wdpss_opt.model import Robot
from wdpss_opt.tension import TensionSolver, distribute, distribute_many, make_spec, pose_data

ROOT = Path(__file__).resolve().parents[1]
GEOMETRY = ROOT / "problems" / "wdpss8_paper.toml"
BASELINE = "quadprog, qpsolvers.solve_qp per pose"
WARM = "OSQP warm (one instance, matrix updates, warm start)"
SAME = "OSQP, same instance, no warm start"
COLD = "OSQP cold (new solver set up per pose, as a per-pose QP toolbox does)"
POLYGON = "polygon, batched (exact, with checks)"
POLYGON_CM = "polygon, batched, A from robot.structure_matrix (component-major)"
POLYGON_AIM = 1.0
"""Issue 15: the polygon solver batched <= 1 us per pose (1.9 us before)."""
DISTRIBUTE = "distribute(robot, X, w_ext), one call per pose (A(X), gravity inside)"
QUADPROG_X = "quadprog, qpsolvers.solve_qp per pose, A(X) and gravity per pose"


def sweep(robot: Robot, N: int) -> np.ndarray:
    """N poses: pitch -80..80 deg, yaw +/-20 deg and roll +/-10 deg oscillating, at home."""
    s = np.linspace(0.0, 1.0, N)
    P = np.tile(robot.home, (N, 1))
    P[:, 4] = np.deg2rad(-80.0 + 160.0 * s)
    P[:, 5] = np.deg2rad(20.0 * np.sin(2 * np.pi * s))
    P[:, 3] = np.deg2rad(10.0 * np.sin(6 * np.pi * s))
    return P


def _loop(solver: TensionSolver, A, w, reset: bool = False) -> np.ndarray:
    """Solve pose by pose (precomputed A, total wrench w); tensions (N, n)."""
    out = np.empty((A.shape[0], A.shape[2]))
    for k in range(A.shape[0]):
        if reset:
            solver.reset()
        out[k] = solver.solve(None, w_ext=w[k], A=A[k]).tensions
    return out


def _raw_qpsolvers(name: str, spec, A, b) -> np.ndarray:
    """``qpsolvers.solve_qp`` pose by pose (sparse matrices for the sparse solvers, built per
    pose as a caller of a per-pose toolbox would)."""
    import qpsolvers
    import scipy.sparse as sp

    q = -spec.W @ spec.t_ref
    lo, hi = spec.t_min, spec.t_max
    if name in qpsolvers.dense_solvers:
        solve = [
            qpsolvers.solve_qp(spec.W, q, A=A[k], b=b[k], lb=lo, ub=hi, solver=name)
            for k in range(A.shape[0])
        ]
    else:
        solve = [
            qpsolvers.solve_qp(
                sp.csc_matrix(spec.W), q, A=sp.csc_matrix(A[k]), b=b[k], lb=lo, ub=hi, solver=name
            )
            for k in range(A.shape[0])
        ]
    return np.array(solve)


def _distribute(robot, P, w_aero) -> np.ndarray:
    """``distribute`` once per pose (the calling thread's cached OSQP solver); tensions."""
    return np.array([distribute(robot, P[k], w_aero[k]).tensions for k in range(P.shape[0])])


def _quadprog_from_poses(robot, spec, P, w_aero) -> np.ndarray:
    """quadprog through ``qpsolvers.solve_qp`` per pose, A(X) and gravity per pose from the
    robot's wrappers (the inputs ``distribute`` gets)."""
    import qpsolvers

    q = -spec.W @ spec.t_ref
    out = []
    for k in range(P.shape[0]):
        A = robot.structure_matrix(P[k])
        b = -(robot.gravity_wrench(P[k]) + w_aero[k])
        out.append(
            qpsolvers.solve_qp(spec.W, q, A=A, b=b, lb=spec.t_min, ub=spec.t_max, solver="quadprog")
        )
    return np.array(out)


def _interleaved(fns: dict, repeats: int) -> dict:
    """Seconds per run of each function, min over repeats, the functions alternating."""
    best = {k: float("inf") for k in fns}
    for f in fns.values():
        f()
    for _ in range(repeats):
        for k, f in fns.items():
            t0 = time.perf_counter()
            f()
            best[k] = min(best[k], time.perf_counter() - t0)
    return best


def _osqp_stats(solver: TensionSolver, A, w) -> tuple[float, float]:
    """Mean ADMM iterations and OSQP's own run time (us, update + solve + polish) per pose."""
    it = rt = 0.0
    for k in range(A.shape[0]):
        it += solver.solve(None, w_ext=w[k], A=A[k]).iterations
        rt += solver.backend.last_run_time
    return it / A.shape[0], rt / A.shape[0] * 1e6


def _scaling(robot, A, w, P, repeats: int, sizes: list[int]) -> dict:
    ys: dict[str, list[float]] = {"polygon, batched": [], "OSQP warm": []}
    for k in sizes:
        args = (robot, P[:k], w[:k])
        poly = timeit(
            lambda a=args, Ak=A[:k]: distribute_many(
                *a, solver="polygon", include_gravity=False, A=Ak
            ),
            repeats,
        )
        warm = TensionSolver(robot, include_gravity=False)
        osqp = timeit(lambda s=warm, Ak=A[:k], wk=w[:k]: _loop(s, Ak, wk), repeats)
        ys["polygon, batched"].append(poly["median"])
        ys["OSQP warm"].append(osqp["median"])
    return {"x": sizes, "y": ys, "xlabel": "poses", "ylabel": "total time (s)"}


def run(quick: bool = False) -> dict:
    """Time every method; rows in us per pose (median, min, max over repeats)."""
    robot = Robot.from_file(GEOMETRY)
    N = 500 if quick else 10_000  # quick: the CI check that every row runs
    repeats = 2 if quick else 5
    sizes = [10, 100, N] if quick else [10, 100, 1000, 10_000]  # the scaling plot's batches
    P = sweep(robot, max(N, sizes[-1]))
    A_all, wg = pose_data(robot, P)
    w_all = wg + loads.aero_wrench(P, 28.8)  # total wrench to balance (include_gravity=False)
    A, w, Pn = A_all[:N], w_all[:N], P[:N]
    spec = make_spec(robot)
    ref = distribute_many(robot, Pn, w, solver="polygon", include_gravity=False, A=A)
    warm = TensionSolver(robot, include_gravity=False)
    same = TensionSolver(robot, include_gravity=False, warm_start=False)
    cold = TensionSolver(robot, include_gravity=False)
    with_A = TensionSolver(robot)
    w_aero = w - wg[:N]
    A_cm = robot.structure_matrix(Pn)  # a view of component-major storage
    assert np.abs(A_cm - A).max() < 1e-12
    tensions = {}
    cases = {
        POLYGON: lambda: distribute_many(
            robot, Pn, w, solver="polygon", include_gravity=False, A=A
        ),
        POLYGON_CM: lambda: tensions.__setitem__(
            POLYGON_CM,
            distribute_many(robot, Pn, w, solver="polygon", include_gravity=False, A=A_cm).tensions,
        ),
        WARM: lambda: tensions.__setitem__(WARM, _loop(warm, A, w)),
        SAME: lambda: tensions.__setitem__(SAME, _loop(same, A, w)),
        COLD: lambda: tensions.__setitem__(COLD, _loop(cold, A, w, reset=True)),
        "OSQP warm, solve(X, w_ext) with A(X) and gravity": lambda: [
            with_A.solve(Pn[k], w_aero[k]) for k in range(N)
        ],
        DISTRIBUTE: lambda: tensions.__setitem__(DISTRIBUTE, _distribute(robot, Pn, w_aero)),
        QUADPROG_X: lambda: tensions.__setitem__(
            QUADPROG_X, _quadprog_from_poses(robot, spec, Pn, w_aero)
        ),
        BASELINE: lambda: tensions.__setitem__(BASELINE, _raw_qpsolvers("quadprog", spec, A, -w)),
        "daqp, qpsolvers.solve_qp per pose": lambda: tensions.__setitem__(
            "daqp raw", _raw_qpsolvers("daqp", spec, A, -w)
        ),
        "osqp, qpsolvers.solve_qp per pose": lambda: _raw_qpsolvers("osqp", spec, A, -w),
        "quadprog in TensionSolver (checks included)": lambda: tensions.__setitem__(
            "quadprog TS", _loop(TensionSolver(robot, "quadprog", include_gravity=False), A, w)
        ),
        "A(X) and gravity, batched (CasADi map)": lambda: pose_data(robot, Pn),
    }
    slow = {COLD, BASELINE, QUADPROG_X, DISTRIBUTE, "quadprog in TensionSolver (checks included)"}
    slow.add("osqp, qpsolvers.solve_qp per pose")
    rows = {
        name: scaled(timeit(fn, 1 if (quick and name in slow) else repeats), N / 1e6)
        for name, fn in cases.items()
    }
    base = rows[BASELINE]["median"]
    for r in rows.values():
        r["ratio_to_baseline"] = base / r["median"]
    ok = ref.ok
    agree = {k: float(np.abs(t[ok] - ref.tensions[ok]).max()) for k, t in tensions.items()}
    if max(agree.values()) > 1e-5:
        raise AssertionError(f"methods disagree with the polygon solver: {agree}")
    it_w, rt_w = _osqp_stats(TensionSolver(robot, include_gravity=False), A, w)
    it_s, rt_s = _osqp_stats(TensionSolver(robot, include_gravity=False, warm_start=False), A, w)
    m = {k: v["median"] for k, v in rows.items()}
    n_il = min(N, 2_000)
    il = _interleaved(
        {
            "distribute": lambda: _distribute(robot, Pn[:n_il], w_aero[:n_il]),
            "quadprog": lambda: _raw_qpsolvers("quadprog", spec, A[:n_il], -w[:n_il]),
            "quadprog_from_poses": lambda: _quadprog_from_poses(
                robot, spec, Pn[:n_il], w_aero[:n_il]
            ),
        },
        3 if quick else 5,
    )
    il_us = {k: v / n_il * 1e6 for k, v in il.items()}
    r_pre = il_us["quadprog"] / il_us["distribute"]
    r_x = il_us["quadprog_from_poses"] / il_us["distribute"]
    fastest = min((k for k in m if not k.startswith("A(X)")), key=m.get)
    return {
        "name": "tension",
        "title": f"Tension distribution, {N}-pose sweep",
        "machine": machine(),
        "unit": "us per pose",
        "rows": rows,
        "baseline": BASELINE,
        "aims": {
            "OSQP warm >= 2x faster than OSQP cold (reuse against new set-up per pose)": {
                "target": 2.0,
                "value": m[COLD] / m[WARM],
                "met": bool(m[COLD] / m[WARM] >= 2.0),
            },
            f"polygon, batched <= {POLYGON_AIM:g} us per pose (exact, with checks)": {
                "target": POLYGON_AIM,
                "value": m[POLYGON],
                "met": bool(m[POLYGON] <= POLYGON_AIM),
            },
            "fastest path <= 5 us per pose": {
                "target": 5.0,
                "value": m[fastest],
                "met": bool(m[fastest] <= 5.0),
            },
            "distribute() one call per pose at least as fast as quadprog per pose "
            "(qpsolvers, precomputed A and b; interleaved)": {
                "target": 1.0,
                "value": r_pre,
                "met": bool(r_pre >= 1.0),
            },
            "distribute() one call per pose at least as fast as quadprog per pose "
            "(qpsolvers, A(X) and gravity per pose; interleaved)": {
                "target": 1.0,
                "value": r_x,
                "met": bool(r_x >= 1.0),
            },
            "TensionSolver.solve, OSQP warm, <= 40 us per pose": {
                "target": 40.0,
                "value": m[WARM],
                "met": bool(m[WARM] <= 40.0),
            },
        },
        "scaling": {"cost vs poses": _scaling(robot, A_all, w_all, P, repeats, sizes)},
        "extra": {
            "poses": N,
            "feasible_poses": int(ok.sum()),
            "fastest": fastest,
            "ratio_same_instance_no_warm_over_warm": m[SAME] / m[WARM],
            "osqp_warm_mean_iterations": it_w,
            "osqp_no_warm_mean_iterations": it_s,
            "osqp_warm_own_run_time_us": rt_w,
            "osqp_no_warm_own_run_time_us": rt_s,
            "max_abs_diff_vs_polygon_N": agree,
            "interleaved_us_per_pose": il_us,
            "interleaved_poses": n_il,
        },
    }


def main(argv: list[str]) -> None:
    res = run(quick="--quick" in argv)
    print(table({"machine": res["machine"], "benchmarks": {"tension": res}}))
    e = res["extra"]
    print(
        f"OSQP iterations warm / no warm {e['osqp_warm_mean_iterations']:.1f} / "
        f"{e['osqp_no_warm_mean_iterations']:.1f}, OSQP's own run time "
        f"{e['osqp_warm_own_run_time_us']:.1f} / {e['osqp_no_warm_own_run_time_us']:.1f} us; "
        f"max |t - t_polygon| {max(e['max_abs_diff_vs_polygon_N'].values()):.1e} N"
    )
    il = e["interleaved_us_per_pose"]
    print(
        f"interleaved ({e['interleaved_poses']} poses, min of repeats): distribute "
        f"{il['distribute']:.1f} us, quadprog (precomputed A, b) {il['quadprog']:.1f} us "
        f"(ratio {il['quadprog'] / il['distribute']:.2f}), quadprog with A(X) per pose "
        f"{il['quadprog_from_poses']:.1f} us (ratio "
        f"{il['quadprog_from_poses'] / il['distribute']:.2f})"
    )


if __name__ == "__main__":
    main(sys.argv[1:])
