"""``wdpss-opt plan <scenario>``: plan an attack-angle sweep, print a summary, write the plot.

Plot path: ``--plot FILE`` if given; else next to ``--out`` (same name, ``.png``); else
``<scenario name>.png`` in the current folder (``sweep_paper.png`` for
``problems/sweep_paper.toml``). ``--no-plot`` skips it. ``--out`` writes the plan as ``.npz`` (or
``.json`` by suffix). Both folders are created, and checked for writing, before the solve.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("plan", help="plan an attack-angle sweep (direct collocation, IPOPT)")
    p.add_argument("scenario", help="scenario TOML file, e.g. problems/sweep_paper.toml")
    p.add_argument("--plot", metavar="FILE", help="plot file (default: see wdpss-opt plan -h)")
    p.add_argument("--no-plot", action="store_true", help="do not write a plot")
    p.add_argument("--out", metavar="FILE", help="write the plan (.npz, or .json)")
    p.add_argument("--solver", choices=("ipopt", "fatrop"), help="NLP solver (default: scenario)")
    p.add_argument("--intervals", type=int, metavar="K", help="collocation intervals override")
    p.add_argument("--wind", type=float, metavar="V", help="wind speed override, m/s")
    p.add_argument(
        "--compile",
        action="store_true",
        help="compile the interval functions to C (30-60 s once, then cached)",
    )
    p.add_argument(
        "--animate",
        metavar="FILE",
        help="write a 3-D animation of the planned sweep (.gif, or .mp4 with ffmpeg)",
    )
    p.add_argument(
        "--max-time",
        type=float,
        metavar="S",
        help="time limit of the whole plan, s (default: the scenario's [solver] max_time_s, "
        "else 180)",
    )
    p.add_argument("--quiet", action="store_true", help="print nothing but errors")
    p.set_defaults(func=run)


def default_plot_path(scenario: str, out: str | None) -> Path:
    """Where the plot goes without --plot: beside --out, else <scenario stem>.png here."""
    if out:
        return Path(out).with_suffix(".png")
    return Path(Path(scenario).stem + ".png")


def run(args: argparse.Namespace) -> int:
    from ..errors import InputError
    from ..planning import plan, plot_plan
    from ..planning.progress import StderrProgress
    from ..scenario import INTERVALS_MAX, MAX_TIME_MAX, load_scenario
    from .common import writable_output, write_failed

    sc = load_scenario(args.scenario)
    if args.wind is not None:
        if not (math.isfinite(args.wind) and args.wind >= 0):
            raise InputError("--wind: must be a finite speed >= 0 m/s")
        sc = sc.replace({"wind_speed": args.wind})
    if args.max_time is not None and not (
        math.isfinite(args.max_time) and 0 < args.max_time <= MAX_TIME_MAX
    ):
        raise InputError(f"--max-time: must be > 0 and <= {MAX_TIME_MAX:g} s, got {args.max_time}")
    if args.intervals is not None and not 2 <= args.intervals <= INTERVALS_MAX:
        raise InputError(f"--intervals: must be 2 .. {INTERVALS_MAX}, got {args.intervals}")
    plot = None if args.no_plot else Path(args.plot or default_plot_path(args.scenario, args.out))
    if args.out:  # before the solve: a bad path must not cost the plan
        writable_output("--out", args.out)
    if plot is not None:
        writable_output("--plot", plot, plot=True)
    if args.animate:
        import shutil

        suffix = Path(args.animate).suffix.lower()
        if suffix not in (".gif", ".mp4"):
            raise InputError(f"--animate: {args.animate}: write a .gif or an .mp4")
        if suffix == ".mp4" and shutil.which("ffmpeg") is None:
            raise InputError(
                f"--animate: {args.animate}: MP4 needs ffmpeg on the PATH; write a .gif"
            )
        writable_output("--animate", args.animate)
    p = plan(
        sc,
        intervals=args.intervals,
        solver=args.solver,
        compile=True if args.compile else None,
        max_time=args.max_time,
        progress=StderrProgress() if not args.quiet and sys.stderr.isatty() else None,
    )
    saved = None
    if args.out:
        try:
            saved = p.save(args.out)  # the path written (the suffix decides the format)
        except OSError as exc:
            raise write_failed("--out", args.out, exc) from None
    if plot is not None:
        limits = (float(sc.limits.tension_min.min()), float(sc.limits.tension_max.max()))
        try:
            plot_plan(p, plot, limits)
        except OSError as exc:
            raise write_failed("--plot", plot, exc) from None
    if not args.quiet:
        _summary(sc, p, plot, saved)
    if args.animate:
        path = _animate(sc, p, args.animate, progress=not args.quiet)
        if not args.quiet:
            print(f"  animation: {path}")
    return 0


#: Frames per second of ``--animate``, and most frames (a long sweep is shown faster).
FPS, MAX_FRAMES = 10, 200


def _animate(sc, p, path: str, progress: bool) -> Path:
    from ..scene import animate
    from .common import write_failed

    n = int(min(MAX_FRAMES, max(2, round(p.duration * FPS) + 1)))
    t = np.linspace(0.0, p.duration, n)
    try:
        return animate(
            sc.robot,
            t,
            p.sample(t)[0],
            path,
            fps=FPS,
            title=sc.name,
            progress=progress and sys.stderr.isatty(),
        )
    except OSError as exc:
        raise write_failed("--animate", path, exc) from None


def _summary(sc, p, plot, out) -> None:
    st = p.stats
    ang = np.degrees(p.angle)
    i_lo, i_hi = (
        np.unravel_index(np.argmin(p.tensions), p.tensions.shape),
        np.unravel_index(np.argmax(p.tensions), p.tensions.shape),
    )
    names = sc.robot.geometry.wire_names
    print(f"{sc.name}  ({sc.source})")
    print(
        f"  sweep: {sc.sweep.kind}, {sc.sweep.axis} {ang[0]:+.1f} -> {ang[-1]:+.1f} deg "
        f"(range {ang.min():+.1f} .. {ang.max():+.1f}), wind {sc.wind_speed:g} m/s"
    )
    print(
        f"  duration: {p.duration:.3f} s"
        + (f" ({st['frequency_hz']:.3f} Hz)" if "frequency_hz" in st else "")
    )
    if st.get("cruise_reached") is False:
        sw = sc.sweep
        span = math.degrees(abs(sw.angles[1] - sw.angles[0]))
        print(
            f"  rate: cruise {sw.rate:g} rad/s never reached: {span:g} deg at that rate take "
            f"less than the {sw.ramp:g} s ramp, so the ramps meet (ramp-ramp over "
            f"{p.duration:.3g} s); peak rate {st['peak_rate']:.3f} rad/s"
        )
    print(
        f"  tension: peak {p.tensions.max():.2f} N (wire {names[i_hi[1]]}, t = "
        f"{p.t[i_hi[0]]:.2f} s), minimum {p.tensions.min():.2f} N (wire {names[i_lo[1]]}, "
        f"t = {p.t[i_lo[0]]:.2f} s); limits {sc.limits.tension_min.min():g}.."
        f"{sc.limits.tension_max.max():g} N"
    )
    print(
        f"  actuator force: {p.tau.min():.2f} .. {p.tau.max():.2f} N; peak wire speed "
        f"{st['wire_speed_max']:.3f} m/s"
    )
    if "clearance_min" in st:
        limit = sc.limits.clearance_min
        print(
            f"  clearance: smallest {1e3 * st['clearance_min']:.2f} mm ({st['clearance_pair']}, "
            f"t = {st['clearance_time']:.2f} s)"
            + (
                f"; limit {1e3 * limit:g} mm"
                if limit is not None
                else ("; CONTACT (no limit set)" if st["clearance_min"] < 0 else "; not limited")
            )
        )
    if "lowest_frequency_hz" in st:
        f_min = sc.limits.min_frequency_hz
        print(
            f"  lowest frequency: {st['lowest_frequency_hz']:.3f} Hz (t = "
            f"{st['lowest_frequency_time']:.2f} s, {sc.sweep.axis} "
            f"{st['lowest_frequency_angle_deg']:+.2f} deg; winches locked)"
            + (f"; limit {f_min:g} Hz" if f_min is not None else "; not limited")
        )
    print(
        f"  solver: {st['solver']} {st['status']}, {st['iterations']} iterations, solve "
        f"{st['solve_time']:.2f} s, build {st['build_time']:.2f} s"
        f"{_kernels(st)}; {st['intervals']} intervals, "
        f"degree {st['degree']} {st['scheme']}"
    )
    if out:
        print(f"  plan: {out}")
    if plot is not None:
        print(f"  plot: {plot}")


def _kernels(stats: dict) -> str:
    """How the interval derivatives were evaluated (see wdpss_opt.planning.compiled)."""
    what = {"shipped": "shipped compiled kernels", "cache": "cached compiled kernels"}
    what["compiled"] = f"kernels compiled now in {stats.get('compile_time', 0.0):.0f} s"
    return f" ({what[stats['kernels']]})" if stats.get("kernels") in what else ""
