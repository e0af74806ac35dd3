"""The fault-tolerant workspace of the paper rig (docs/workspace.md, "Surviving a wire break")
and the serial-versus-Dask timing of one workspace map (docs/scale_out.md).

    python scripts/workspace_fault_tolerant.py                  # figure + ranges, grid 61
    python scripts/workspace_fault_tolerant.py --scale-out 2    # + map timing, 2 Dask workers

Prints the summaries (wind off and on) and writes docs/img/workspace_fault_tolerant.png: the
pitch x yaw and pitch x roll maps coloured by the number of single wire breaks each pose
survives, and per wire the share of the intact-feasible poses that survive its loss.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

from wdpss_opt import workspace as ws
from wdpss_opt.model import Robot

ROOT = Path(__file__).resolve().parent.parent
PAPER = ROOT / "problems" / "wdpss8_paper.toml"


def figure(robot: Robot, grid: int, wind: float, out: Path) -> None:
    results = []
    for V in (0.0, wind):
        t0 = time.perf_counter()
        res = ws.analyse(robot, V, map_points=grid, fault_tolerant=True, progress=False)
        print(res.summary())
        print(f"  ({time.perf_counter() - t0:.1f} s)")
        for m in res.maps.values():
            counts = np.bincount(m.survivable[m.intact], minlength=robot.n_wires + 1)
            print(f"  {' x '.join(m.axes)}: intact-feasible poses by breaks survived {counts}")
        results.append(res)
    ws.plot_fault_tolerant(results, out)
    print(f"wrote {out}")


def fixed_tensions(robot: Robot, wind: float) -> None:
    """At attitude 0, per lost wire: the remaining wires whose null-vector entry is zero and the
    tensions the wrench alone gives them (the reason no loss is survivable there)."""
    from wdpss_opt import loads

    X = robot.home
    A = robot.structure_matrix(X)
    for V in (0.0, wind):
        b = -(robot.gravity_wrench(X) + loads.aero_wrench(X, V))
        for i in range(robot.n_wires):
            keep = [j for j in range(robot.n_wires) if j != i]
            A7 = A[:, keep]
            v = np.linalg.svd(A7)[2][-1]
            tp = np.linalg.pinv(A7) @ b
            fixed = np.abs(v) < 1e-9
            wires = [keep[j] + 1 for j in np.nonzero(fixed)[0]]
            print(
                f"wind {V:g}: without wire {i + 1}, wires {wires} are fixed at "
                f"{np.round(tp[fixed], 3).tolist()} N"
            )


def worked_example(robot: Robot) -> None:
    """The loss of wire 2 alone, wind on, t_min lowered to 0.01 N (docs example)."""
    for ft in (False, [2]):
        res = ws.analyse(robot, 28.8, t_min=0.01, maps=False, fault_tolerant=ft, progress=False)
        print(res.summary())


def _timed(robot: Robot, executor, kw: dict):
    t0 = time.perf_counter()
    res = ws.analyse(robot, 28.8, executor=executor, **kw)
    return res, time.perf_counter() - t0


def _same(a, b) -> bool:
    return all(
        np.array_equal(a.maps[k].margin, m.margin)
        and np.array_equal(a.maps[k].feasible, m.feasible)
        for k, m in b.maps.items()
    )


def scale_out(robot: Robot, grid: int, workers: int) -> None:
    """One intact pitch x yaw + pitch x roll map pair (wind on): serial, on a Dask LocalCluster
    and on a ProcessPoolExecutor, each pool warmed up by a small map first."""
    from concurrent.futures import ProcessPoolExecutor

    from dask.distributed import Client, LocalCluster

    kw = dict(map_points=grid, sweeps=False, progress=False)
    warm = dict(map_points=21, sweeps=False, progress=False)  # 2 tasks per map: each worker
    serial, t_serial = _timed(robot, None, kw)
    with (
        LocalCluster(
            n_workers=workers, processes=True, threads_per_worker=1, dashboard_address=None
        ) as cluster,
        Client(cluster) as client,
    ):
        ex = client.get_executor()
        _timed(robot, ex, warm)
        on_dask, t_dask = _timed(robot, ex, kw)
    with ProcessPoolExecutor(workers) as ex:
        _timed(robot, ex, warm)
        pooled, t_pool = _timed(robot, ex, kw)
    n = sum(m.feasible.size for m in serial.maps.values())
    load = ", ".join(f"{x:.2f}" for x in os.getloadavg())
    print(
        f"maps of {n} poses (grid {grid}, wind 28.8 m/s, {ws.CHUNK} poses per task): serial "
        f"{t_serial:.1f} s; {workers} Dask workers {t_dask:.1f} s (ratio {t_serial / t_dask:.2f}, "
        f"identical: {_same(on_dask, serial)}); ProcessPoolExecutor({workers}) {t_pool:.1f} s "
        f"(ratio {t_serial / t_pool:.2f}, identical: {_same(pooled, serial)}); "
        f"{os.cpu_count()} CPUs, load average {load}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grid", type=int, default=61, help="points per map axis (default 61)")
    ap.add_argument("--wind", type=float, default=28.8, help="wind-on speed, m/s")
    ap.add_argument("--out", type=Path, default=ROOT / "docs/img/workspace_fault_tolerant.png")
    ap.add_argument("--scale-out", type=int, default=0, metavar="N", help="time N Dask workers")
    ap.add_argument("--no-figure", action="store_true", help="skip the figure and ranges")
    args = ap.parse_args()
    robot = Robot.from_file(PAPER)
    if not args.no_figure:
        figure(robot, args.grid, args.wind, args.out)
        fixed_tensions(robot, args.wind)
        worked_example(robot)
    if args.scale_out:
        scale_out(robot, args.grid, args.scale_out)


if __name__ == "__main__":
    main()
