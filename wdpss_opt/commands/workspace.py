"""``wdpss-opt workspace <problem>``: wrench-feasible orientation workspace at the home pose."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from ..errors import InputError
from ..model import Robot
from .common import writable_output, write_failed

#: Most points per axis of the 2-D maps (MAX_GRID^2 tension problems per map).
MAX_GRID = 1001


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "workspace",
        help="roll/pitch/yaw ranges and feasibility maps at the home pose (wind off and on)",
    )
    p.add_argument("problem", help="geometry TOML file, e.g. problems/wdpss8_paper.toml")
    p.add_argument(
        "--wind",
        type=float,
        default=0.0,
        metavar="V",
        help="also analyse with wind at V m/s along +x (shipped F-15 aero model)",
    )
    p.add_argument("--plot", metavar="FILE", help="write sweeps and maps to FILE (png, pdf, ...)")
    p.add_argument(
        "--grid",
        type=int,
        default=61,
        metavar="N",
        help="points per axis of the 2-D maps over [-90, 90] deg (default 61)",
    )
    p.add_argument("--t-min", type=float, default=None, help="override the lower tension limit, N")
    p.add_argument("--t-max", type=float, default=None, help="override the upper tension limit, N")
    p.add_argument(
        "--clearance",
        type=_clearance,
        nargs="?",
        const="rig",
        default=None,
        metavar="M",
        help="also require every wire-wire, wire-model and model-wall clearance >= M metres "
        "(alone: the geometry's [interference] clearance_min)",
    )
    p.add_argument("--no-maps", action="store_true", help="single-axis sweeps only")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def _clearance(value: str) -> float | str:
    """``--clearance`` value: metres, or "rig" (the option alone) for the geometry's own."""
    return value if value == "rig" else float(value)


def _problem_path(name: str) -> Path:
    p = Path(name)
    if p.exists():
        return p
    alt = Path("problems") / f"{name}.toml"
    return alt if alt.exists() else p


def run(args: argparse.Namespace) -> int:
    from .. import workspace as ws
    from ..scenario import WIND_SPEED_MAX

    if not 2 <= args.grid <= MAX_GRID:
        raise InputError(f"--grid: need 2 .. {MAX_GRID} points per axis, got {args.grid}")
    if not (math.isfinite(args.wind) and 0 <= args.wind <= WIND_SPEED_MAX):
        raise InputError(
            f"--wind: wind speed must be within 0 .. {WIND_SPEED_MAX:g} m/s, got {args.wind}"
        )
    for name, v in (("--t-min", args.t_min), ("--t-max", args.t_max)):
        if v is not None and not (math.isfinite(v) and v >= 0):
            raise InputError(f"{name}: must be a finite tension >= 0 N, got {v}")
    if args.t_min is not None and args.t_max is not None and not args.t_min < args.t_max:
        raise InputError(f"--t-min {args.t_min} must be below --t-max {args.t_max}")
    if args.plot:  # before the analysis: a bad path must not cost it
        writable_output("--plot", args.plot, plot=True)
    robot = Robot.from_file(_problem_path(args.problem))
    clearance = args.clearance
    if clearance == "rig":
        clearance = robot.geometry.interference.clearance_min
    if clearance is not None and not (math.isfinite(clearance) and 0 <= clearance <= 1):
        raise InputError(f"--clearance: must be within 0 .. 1 m, got {clearance}")
    progress = (not args.quiet) and sys.stderr.isatty()
    speeds = [0.0] + ([args.wind] if args.wind > 0 else [])
    results = []
    for V in speeds:
        res = ws.analyse(
            robot,
            V,
            t_min=args.t_min,
            t_max=args.t_max,
            sweep_points=max(181, args.grid),
            map_points=args.grid,
            maps=not args.no_maps,
            progress=progress,
            clearance=clearance,
        )
        results.append(res)
        print(res.summary())
    if args.plot:
        out = Path(args.plot)
        for res in results:
            path = (
                out
                if res is results[0]
                else out.with_name(f"{out.stem}_wind{res.wind_speed:g}{out.suffix}")
            )
            try:
                ws.plot(res, path)
            except OSError as exc:
                raise write_failed("--plot", path, exc) from None
            print(f"wrote {path}")
    return 0
