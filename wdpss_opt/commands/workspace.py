"""``wdpss-opt workspace <problem>``: wrench-feasible orientation workspace at the home pose."""

from __future__ import annotations

import argparse
import contextlib
import math
import sys
from pathlib import Path

from ..errors import InputError
from ..model import Robot
from .common import writable_output, write_failed

#: Most points per axis of the 2-D maps (MAX_GRID^2 tension problems per map).
MAX_GRID = 1001
#: Most worker processes for ``--workers``.
MAX_WORKERS = 256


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
    p.add_argument(
        "--fault-tolerant",
        nargs="?",
        const="all",
        default=None,
        metavar="WIRES",
        help="require every pose to survive the loss of any single wire (alone), or of each of "
        "WIRES (comma-separated 1-based numbers, e.g. 3,7); --plot then colours the maps by "
        "the number of survivable breaks",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=1,
        metavar="N",
        help="compute the maps in N worker processes (default 1: in this process)",
    )
    p.add_argument("--no-maps", action="store_true", help="single-axis sweeps only")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def _clearance(value: str) -> float | str:
    """``--clearance`` value: metres, or "rig" (the option alone) for the geometry's own."""
    return value if value == "rig" else float(value)


def _fault_wires(value: str | None, n: int) -> bool | list[int]:
    """``--fault-tolerant`` as analyse()'s ``fault_tolerant``: False, True or wire numbers."""
    if value is None:
        return False
    if value == "all":
        return True
    try:
        wires = [int(w) for w in value.split(",") if w.strip()]
    except ValueError:
        raise InputError(
            f"--fault-tolerant: expected comma-separated wire numbers, got {value!r}"
        ) from None
    bad = [w for w in wires if not 1 <= w <= n]
    if not wires or bad:
        raise InputError(f"--fault-tolerant: wire numbers must be within 1 .. {n}, got {value!r}")
    return wires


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
    if not 1 <= args.workers <= MAX_WORKERS:
        raise InputError(f"--workers: need 1 .. {MAX_WORKERS}, got {args.workers}")
    if args.plot:  # before the analysis: a bad path must not cost it
        writable_output("--plot", args.plot, plot=True)
    robot = Robot.from_file(_problem_path(args.problem))
    clearance = args.clearance
    if clearance == "rig":
        clearance = robot.geometry.interference.clearance_min
    if clearance is not None and not (math.isfinite(clearance) and 0 <= clearance <= 1):
        raise InputError(f"--clearance: must be within 0 .. 1 m, got {clearance}")
    fault = _fault_wires(args.fault_tolerant, robot.n_wires)
    progress = (not args.quiet) and sys.stderr.isatty()
    speeds = [0.0] + ([args.wind] if args.wind > 0 else [])
    results = []
    with _executor(args.workers) as executor:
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
                fault_tolerant=fault,
                executor=executor,
            )
            results.append(res)
            print(res.summary())
    if args.plot and fault and not args.no_maps:  # one figure, a row per wind speed
        try:
            ws.plot_fault_tolerant(results, args.plot)
        except OSError as exc:
            raise write_failed("--plot", args.plot, exc) from None
        print(f"wrote {args.plot}")
    elif args.plot:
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


@contextlib.contextmanager
def _executor(workers: int):
    """A process pool of ``workers`` processes (None for 1: serial), shut down afterwards."""
    if workers == 1:
        yield None
        return
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(workers) as ex:
        yield ex
