"""``wdpss-opt identify <test file>``: a forced-oscillation test as a virtual experiment.

Plans the oscillation at every frequency of the test file, runs it wind-on and wind-off (the
tare) with the tracking controller and noisy sensors, reduces the wire tensions to the
aerodynamic moment and prints the static slope and the damping sum beside the aero file's
values, with 95 % intervals (``docs/dynamic_testing.md``). ``--json`` writes the estimates,
``--plot PREFIX`` the hysteresis loops (``PREFIX_hysteresis.png``) and the derivatives against
frequency (``PREFIX_derivatives.png``); ``--seeds N`` repeats the test with N seeds (the file's
seed and the next ones, in parallel processes) and adds the scatter and the coverage of the
intervals. Output paths are checked before any run.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

#: Most seeds one command runs (100 seeds of the shipped pitch test take about 20 minutes).
MAX_SEEDS = 1000


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "identify",
        help="forced-oscillation test: static and damping derivatives from the wire tensions",
    )
    p.add_argument("test", help="test file, e.g. problems/forced_oscillation_pitch.toml")
    p.add_argument("--json", metavar="PATH", help="write the estimates (JSON)")
    p.add_argument(
        "--plot",
        metavar="PREFIX",
        help="write PREFIX_hysteresis.png and PREFIX_derivatives.png",
    )
    p.add_argument(
        "--seeds",
        type=int,
        default=1,
        metavar="N",
        help="repeat with N seeds (the file's and the next ones): scatter and coverage",
    )
    p.add_argument("--quiet", action="store_true", help="print nothing but errors")
    p.set_defaults(func=run)


def _plot_paths(prefix: str) -> tuple[Path, Path]:
    return Path(f"{prefix}_hysteresis.png"), Path(f"{prefix}_derivatives.png")


def run(args: argparse.Namespace) -> int:
    from ..errors import InputError
    from ..identify import identify, load_test
    from .common import writable_output, write_failed

    if not 1 <= args.seeds <= MAX_SEEDS:
        raise InputError(f"--seeds: must be within 1 .. {MAX_SEEDS}, got {args.seeds}")
    test = load_test(args.test)
    if args.json:
        writable_output("--json", args.json)
    plots = _plot_paths(args.plot) if args.plot else ()
    for p in plots:
        writable_output("--plot", p, plot=True)
    show = not args.quiet and sys.stderr.isatty()
    mc = None
    if args.seeds == 1:
        result = identify(test, progress=show)
    else:
        mc = _monte_carlo(test, args.seeds, show)
        result = mc.runs[0]
    if not args.quiet:
        print(result.format())
        if mc is not None:
            print(format_monte_carlo(mc))
    doc = result.to_dict()
    if mc is not None:
        doc["monte_carlo"] = monte_carlo_dict(mc)
    if args.json:
        import json

        try:
            Path(args.json).write_text(json.dumps(doc, indent=1))
        except OSError as exc:
            raise write_failed("--json", args.json, exc) from None
    if plots:
        from ..identify.plots import plot_derivatives, plot_hysteresis

        for plot, path in zip((plot_hysteresis, plot_derivatives), plots, strict=True):
            try:
                plot(result, path)
            except OSError as exc:  # the file that failed, under the option that named it
                raise write_failed("--plot", path, exc) from None
    if not args.quiet:
        for p in ([args.json] if args.json else []) + [str(p) for p in plots]:
            print(f"wrote {p}")
    return 0


def _monte_carlo(test, n: int, show: bool):
    """The test over ``n`` seeds from the file's, in one process per CPU (at most ``n``)."""
    from concurrent.futures import ProcessPoolExecutor

    from ..identify import monte_carlo

    seeds = range(test.seed, test.seed + n)
    workers = max(1, min(n, os.cpu_count() or 1))
    with ProcessPoolExecutor(workers) as ex:
        return monte_carlo(test, seeds, executor=ex, chunks=workers, progress=show)


def monte_carlo_dict(mc) -> dict:
    """JSON-able Monte Carlo summary: per derivative, the scatter and the coverage."""
    out = {}
    for j in range(2):
        s = mc.summary(j)
        s["estimates"] = [r.combined[j].estimate for r in mc.runs]
        s["stderrs"] = [r.combined[j].stderr for r in mc.runs]
        out[s.pop("name")] = s
    out["seeds"] = list(mc.seeds)
    return out


def format_monte_carlo(mc) -> str:
    """The printed Monte Carlo lines: mean, scatter, mean stderr, truth, coverage."""
    lines = [f"  over {len(mc.runs)} seeds {mc.seeds[0]}..{mc.seeds[-1]} (combined estimates):"]
    for j in range(2):
        s = mc.summary(j)
        lines.append(
            f"  {s['name']:<22} mean {s['mean']:.4f}, scatter {s['scatter']:.4f}, "
            f"mean stderr {s['mean_stderr']:.4f}, truth {s['truth']:.4f}; "
            f"95 % interval holds the truth in {s['covered']} of {s['seeds']}"
        )
    return "\n".join(lines)
