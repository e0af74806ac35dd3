"""Lengths + structure matrix for many poses: batched CasADi against numpy.

Baselines in the same process: a plain numpy loop (one pose at a time, the way a per-pose script
works) and a vectorised numpy implementation. Also reports the size of the model functions
(``Function.n_instructions()``), which sets the planner's and the MPC's speed.

    python -m benchmarks.bench_kinematics [--quick]
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from benchmarks.common import machine, scaled, timeit
from wdpss_opt import Robot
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


def run(quick: bool = False) -> dict:
    robot = Robot.from_file(GEOMETRY)
    g = robot.geometry
    n = 2_000 if quick else 10_000
    rng = np.random.default_rng(0)
    poses = robot.home + np.hstack([rng.uniform(-0.1, 0.1, (n, 3)), rng.uniform(-0.5, 0.5, (n, 3))])
    # correctness first: all three paths agree
    l_c, A_c = robot.call("lengths_and_structure", poses)
    l_b, A_b = _numpy_batch(g, poses)
    assert np.abs(l_c - l_b).max() < 1e-12 and np.abs(A_c - A_b).max() < 1e-12
    fmap = robot.mapped("lengths_and_structure", n)
    P = poses.T.copy()
    repeats = 3 if quick else 7
    t_casadi_raw = timeit(lambda: fmap(P), repeats)
    t_casadi = timeit(lambda: robot.call("lengths_and_structure", poses), repeats)
    t_loop = timeit(lambda: [_numpy_one(g, X) for X in poses], max(1, repeats // 2))
    t_vec = timeit(lambda: _numpy_batch(g, poses), repeats)
    rows = {
        "numpy loop": scaled(t_loop, n / 1e6),
        "numpy vectorised": scaled(t_vec, n / 1e6),
        "casadi map, DM call": scaled(t_casadi_raw, n / 1e6),
        "casadi map, numpy wrapper": scaled(t_casadi, n / 1e6),
    }
    base = rows["numpy loop"]["median"]
    for r in rows.values():
        r["ratio_to_baseline"] = base / r["median"]
    sizes = [10, 100, 1000, n]
    scaling = {"casadi map": [], "numpy vectorised": []}
    for k in sizes:
        sub = poses[:k]
        t_c = timeit(lambda sub=sub: robot.call("lengths_and_structure", sub), repeats)
        t_v = timeit(lambda sub=sub: _numpy_batch(g, sub), repeats)
        scaling["casadi map"].append(t_c["median"])
        scaling["numpy vectorised"].append(t_v["median"])
    best = rows["casadi map, numpy wrapper"]["median"]
    return {
        "name": "kinematics",
        "title": f"Lengths + structure matrix, {n} poses",
        "machine": machine(),
        "unit": "us per pose",
        "rows": rows,
        "baseline": "numpy loop",
        "aims": {
            "batched lengths + A <= 2 us per pose": {
                "target": 2.0,
                "value": best,
                "met": bool(best <= 2.0),
            }
        },
        "scaling": {
            "cost vs poses": {
                "x": sizes,
                "y": scaling,
                "xlabel": "poses",
                "ylabel": "total time (s)",
            }
        },
        "extra": {"n_instructions": {k: f.n_instructions() for k, f in robot.functions.items()}},
    }


def main(argv: list[str]) -> None:
    res = run(quick="--quick" in argv)
    print(f"{res['title']} ({res['machine']['cpu']})")
    print(f"{'method':<28}{'median us/pose':>16}{'min':>10}{'max':>10}{'speed-up':>10}")
    for name, r in res["rows"].items():
        print(
            f"{name:<28}{r['median']:>16.3f}{r['min']:>10.3f}{r['max']:>10.3f}"
            f"{r['ratio_to_baseline']:>9.1f}x"
        )
    print("n_instructions:", res["extra"]["n_instructions"])


if __name__ == "__main__":
    main(sys.argv[1:])
