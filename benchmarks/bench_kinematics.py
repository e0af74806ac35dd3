"""Lengths + structure matrix for many poses: the library's batched path against numpy.

The library's batched path is ``robot.call("lengths_and_structure", poses)``: for batches of at
least ``NUMPY_BATCH_MIN`` poses the component-major numpy kernel
:func:`wdpss_opt.model.kinematics.lengths_and_structure_np` (input checks and the finiteness
check included). Same process, interleaved (the rows alternate, so load from other jobs hits
them alike; medians, min and max over the repeats):

* baseline "numpy vectorised": a plain vectorised numpy implementation, pose-major, as a user
  writes it (issue 15's yardstick: the library must beat it);
* a plain numpy loop (one pose at a time, the way a per-pose script works);
* the CasADi ``Function.map`` through its zero-copy buffers (the library's path before issue
  15) and through a DM call.

Also reports the size of the model functions (``Function.n_instructions()``), which sets the
planner's and the MPC's speed.

    python -m benchmarks.bench_kinematics [--quick]
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

import numpy as np

from benchmarks.common import machine, scaled, timeit
from wdpss_opt import Robot
from wdpss_opt.model.kinematics import NUMPY_BATCH_MIN
from wdpss_opt.rotations import rot_zyx_np

ROOT = Path(__file__).resolve().parent.parent
GEOMETRY = ROOT / "problems" / "wdpss8_paper.toml"


def _numpy_one(g, X):
    R = rot_zyx_np(X[3:])
    r = g.attach @ R.T
    d = g.base - (X[:3] + r)
    lengths = np.sqrt(np.einsum("ij,ij->i", d, d))
    u = d / lengths[:, None]
    return lengths, np.vstack([u.T, np.cross(r, u).T])


def _numpy_batch(g, poses):
    R = rot_zyx_np(poses[:, 3:])  # (N, 3, 3)
    r = np.einsum("nij,wj->nwi", R, g.attach)
    d = g.base[None] - (poses[:, None, :3] + r)
    lengths = np.linalg.norm(d, axis=2)
    u = d / lengths[..., None]
    return lengths, np.concatenate([u, np.cross(r, u)], axis=2).transpose(0, 2, 1)


def _interleaved(fns: dict, repeats: int) -> dict:
    """Wall-clock seconds of each function (median, min, max over ``repeats`` runs), the
    functions alternating so that load from other jobs hits them alike."""
    for f in fns.values():
        f()
    times: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(repeats):
        for k, f in fns.items():
            t0 = time.perf_counter()
            f()
            times[k].append(time.perf_counter() - t0)
    return {
        k: {"median": statistics.median(v), "min": min(v), "max": max(v), "repeats": repeats}
        for k, v in times.items()
    }


def _casadi_buffers(robot, name: str, poses: np.ndarray):
    """The CasADi map of ``name`` over the poses through its zero-copy buffers (the
    library's batched path before issue 15): a function that evaluates it into fresh arrays."""
    N = poses.shape[0]
    f = robot.mapped(name, N)
    buf, trigger = f.buffer()
    x = np.ascontiguousarray(poses)

    def run():
        outs = [np.empty(f.nnz_out(k)) for k in range(f.n_out())]
        buf.set_arg(0, memoryview(x))
        for k, o in enumerate(outs):
            buf.set_res(k, memoryview(o))
        trigger()
        return outs

    return run


AIM_US = 0.3
"""Issue 15: batched lengths + A <= 0.3 us per pose (numpy vectorised took 0.66 us there)."""
AIM_RATIO = 0.66 / AIM_US
"""The same aim as a ratio to numpy vectorised in the same process (load-independent)."""


def run(quick: bool = False) -> dict:
    robot = Robot.from_file(GEOMETRY)
    g = robot.geometry
    n = 2_000 if quick else 10_000
    rng = np.random.default_rng(0)
    poses = robot.home + np.hstack([rng.uniform(-0.1, 0.1, (n, 3)), rng.uniform(-0.5, 0.5, (n, 3))])
    # correctness first: every path agrees with the CasADi Function
    fmap = robot.mapped("lengths_and_structure", n)
    l_m, A_m = (np.asarray(v.full()) for v in fmap(poses.T))
    l_m, A_m = l_m.T, A_m.T.reshape(n, g.n_wires, 6).transpose(0, 2, 1)
    l_c, A_c = robot.call("lengths_and_structure", poses)
    l_b, A_b = _numpy_batch(g, poses)
    for ell, A in ((l_c, A_c), (l_b, A_b)):
        assert np.abs(ell - l_m).max() < 1e-12 and np.abs(A - A_m).max() < 1e-12
    P = poses.T.copy()
    repeats = 5 if quick else 11
    LIB = "library: robot.call (numpy kernel)"
    rows = _interleaved(
        {
            "numpy vectorised": lambda: _numpy_batch(g, poses),
            LIB: lambda: robot.call("lengths_and_structure", poses),
            "casadi map, zero-copy buffers": _casadi_buffers(robot, "lengths_and_structure", poses),
            "casadi map, DM call": lambda: fmap(P),
        },
        repeats,
    )
    rows["numpy loop"] = timeit(lambda: [_numpy_one(g, X) for X in poses], max(1, repeats // 4))
    rows = {k: scaled(v, n / 1e6) for k, v in rows.items()}
    base = rows["numpy vectorised"]["median"]
    for r in rows.values():
        r["ratio_to_baseline"] = base / r["median"]
    sizes = [10, 100, 1000, n]
    scaling = {"robot.call": [], "numpy vectorised": [], "casadi map, buffers": []}
    for k in sizes:
        sub = poses[:k]
        t = _interleaved(
            {
                "robot.call": lambda sub=sub: robot.call("lengths_and_structure", sub),
                "numpy vectorised": lambda sub=sub: _numpy_batch(g, sub),
                "casadi map, buffers": _casadi_buffers(robot, "lengths_and_structure", sub),
            },
            repeats,
        )
        for key, v in t.items():
            scaling[key].append(v["median"])
    best = rows[LIB]["median"]
    ratio = rows[LIB]["ratio_to_baseline"]
    return {
        "name": "kinematics",
        "title": f"Lengths + structure matrix, {n} poses",
        "machine": machine(),
        "unit": "us per pose",
        "rows": rows,
        "baseline": "numpy vectorised",
        "aims": {
            f"batched lengths + A <= {AIM_US} us per pose": {
                "target": AIM_US,
                "value": best,
                "met": bool(best <= AIM_US),
            },
            f"batched lengths + A >= {AIM_RATIO:.1f}x numpy vectorised (the same aim, "
            "as a ratio in the same process)": {
                "target": AIM_RATIO,
                "value": ratio,
                "met": bool(ratio >= AIM_RATIO),
            },
        },
        "scaling": {
            "cost vs poses": {
                "x": sizes,
                "y": scaling,
                "xlabel": "poses",
                "ylabel": "total time (s)",
            }
        },
        "extra": {
            "numpy_batch_min": NUMPY_BATCH_MIN,
            "n_instructions": {k: f.n_instructions() for k, f in robot.functions.items()},
        },
    }


def main(argv: list[str]) -> None:
    res = run(quick="--quick" in argv)
    print(f"{res['title']} ({res['machine']['cpu']})")
    print(f"{'method':<36}{'median us/pose':>16}{'min':>10}{'max':>10}{'vs numpy vec':>14}")
    for name, r in res["rows"].items():
        print(
            f"{name:<36}{r['median']:>16.3f}{r['min']:>10.3f}{r['max']:>10.3f}"
            f"{r['ratio_to_baseline']:>13.2f}x"
        )
    for aim, a in res["aims"].items():
        met = "met" if a["met"] else "NOT met"
        print(f"aim: {aim}: {a['value']:.3g} (target {a['target']:.3g}) {met}")
    print("n_instructions:", res["extra"]["n_instructions"])


if __name__ == "__main__":
    main(sys.argv[1:])
