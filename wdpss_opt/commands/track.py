"""``wdpss-opt track <scenario>``: closed-loop tracking of a sweep, with Table 1 at the end.

``<scenario>`` is a tracking file (``problems/track_paper.toml``) or a planner scenario
(``problems/sweep_paper.toml``, tracking defaults). ``--controller all`` runs every controller the
file lists and prints the Table 1 comparison. ``--out`` writes one run's arrays (``.npz``: ``t``,
``X`` plant pose, ``X_ref``, ``tau``, ``tensions`` plant, every wire event with its time, wire
and kind, the controller's status per period; ``SimResult.load_npz`` reads it back); with
``all`` the controller name is added to the file name. A tracking file with ``[simulation]
wires = "elastic"`` runs the elastic-wire plant and adds a line per run with the tension ripple
and the nose vibration (``docs/tracking.md``, "Elastic wires"). A file with ``[fault]`` /
``[[fault]]`` injects wire faults and prints one line per fault, ``fault: wire N break at T s:
held`` (or ``safe stop`` / ``lost``), then the peak excursion, peak tension and detection delay
(``docs/tracking.md``, "A wire breaks"). Output folders are created, and checked for writing,
before any run.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    from ..control.registry import CONTROLLERS

    p = sub.add_parser("track", help="closed-loop tracking of a sweep (PD, PD+QP, CTC, MPC)")
    p.add_argument("scenario", help="tracking or sweep TOML file, e.g. problems/track_paper.toml")
    p.add_argument(
        "--controller",
        default="mpc",
        choices=[*CONTROLLERS, "all"],
        help="controller (default mpc; 'all' compares them in Table 1's format): "
        + "; ".join(f"{k}: {e.description}" for k, e in CONTROLLERS.items()),
    )
    p.add_argument("--plot", metavar="FILE", help="write a plot (.png) of the run(s)")
    p.add_argument("--out", metavar="FILE", help="write the run's arrays (.npz)")
    p.add_argument("--duration", type=float, metavar="S", help="simulate only S seconds")
    p.add_argument("--quiet", action="store_true", help="print nothing but errors")
    p.set_defaults(func=run)


def _out_path(out: str, name: str, many: bool) -> Path:
    p = Path(out)
    if p.suffix != ".npz":
        p = p.with_suffix(".npz")
    return p.with_name(f"{p.stem}_{name}{p.suffix}") if many else p


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from ..errors import InputError
    from ..sim.loop import check_run
    from ..studies import load_tracking, summarise, table1
    from ..studies import run as run_tracking
    from .common import writable_output, write_failed

    setup = load_tracking(args.scenario)
    T = args.duration or setup.duration or setup.reference.duration + 2.0 / setup.rate
    if args.duration is not None:
        try:
            check_run(setup.rate, args.duration, setup.substeps)
        except InputError as exc:
            raise InputError(f"--{exc}") from None
    names = list(setup.controllers) if args.controller == "all" else [args.controller]
    outs = {n: _out_path(args.out, n, len(names) > 1) for n in names} if args.out else {}
    for p in outs.values():  # before the runs: a bad path must not cost a run
        writable_output("--out", p)
    if args.plot:
        writable_output("--plot", args.plot, plot=True)
    show = not args.quiet and sys.stderr.isatty()
    results = {}
    for name in names:
        with tqdm(
            total=int(round(T * setup.rate)), desc=name, disable=not show, leave=False
        ) as bar:
            res = run_tracking(setup, name, duration=T, progress=bar)
        results[name] = res
        if args.out:
            try:
                res.save_npz(outs[name])
            except OSError as exc:
                raise write_failed("--out", outs[name], exc) from None
        if not args.quiet:
            _print_summary(summarise(res))
            if res.wires == "elastic":
                print(_elastic_line(res))
            for line in _fault_lines(res, setup.reference):
                print(line)
    full = args.duration is None and all(r.diverged_at is None for r in results.values())
    full = full and not setup.faults
    if not args.quiet:
        print(f"{setup.name}  ({setup.source})")
        if full and hasattr(setup.reference, "time_of") and _paper_like(setup.reference):
            print(table1(results, setup.reference).format())
    if args.plot:
        try:
            _plot(results, args.plot, setup.name)
        except OSError as exc:
            raise write_failed("--plot", args.plot, exc) from None
    return 0


def _paper_like(reference) -> bool:
    import math

    lo, hi = sorted((reference.start, reference.end))
    return lo <= math.radians(-45) + 1e-9 and hi >= math.radians(45) - 1e-9


def _status_line(s: dict) -> str:
    """``controller status ok`` or what went wrong, from when, how often, and the last state."""
    bad = {k: v for k, v in s["status_counts"].items() if k != "ok"}
    if not bad:
        return "controller status ok"
    counts = ", ".join(f"{k} {v}" for k, v in sorted(bad.items()))
    return (
        f"controller status {s['final_status'].upper()} at the end; degraded steps "
        f"{sum(bad.values())} ({counts}) from {s['first_degraded_at']:.3f} s"
    )


def _print_summary(s: dict) -> None:
    div = "" if s["diverged_at"] is None else f", DIVERGED at {s['diverged_at']:.3f} s"
    if s["diverged_at"] is not None:
        div += f" ({s['stop_reason']})"
    print(
        f"{s['controller']}: attack-angle error max {s['max_attack_error_deg']:.4g} deg, "
        f"rms {s['rms_attack_error_deg']:.3g} deg; position error max "
        f"{s['max_position_error_mm']:.3g} mm; tensions {s['min_tension']:.4f} .. "
        f"{s['max_tension']:.2f} N ({'within' if s['within_limits'] else 'OUTSIDE'} limits); "
        f"slack events {s['slack_events']}; {_status_line(s)}; "
        f"controller {s['controller_us_median']:.0f} us/step{div}"
    )
    if s.get("clearance_min_mm") is not None:
        print(f"  smallest clearance {s['clearance_min_mm']:.2f} mm")
    for c in s.get("contacts", []):
        print(
            f"  contact: {c['pair']} from {c['time']:.3f} s to {c['end']:.3f} s, "
            f"deepest {c['clearance_mm']:.2f} mm"
        )


def _fault_lines(res, reference) -> list[str]:
    """``fault: wire N break at T s: held`` per fault, and its figures."""
    from ..studies.campaigns import fault_outcomes

    lines = []
    for o in fault_outcomes(res, reference):
        lines.append(f"fault: wire {o['wire']} {o['kind']} at {o['time']:g} s: {o['outcome']}")
        delay = "not detected" if o["delay_ms"] is None else f"{o['delay_ms']:.0f} ms"
        lines.append(
            f"  peak excursion {o['peak_position_mm']:.3g} mm, {o['peak_angle_deg']:.3g} deg; "
            f"peak tension {o['peak_tension']:.4g} N; detection delay {delay}; "
            f"response {o['response']}; {o['reason']}"
        )
    return lines


def _elastic_line(res) -> str:
    """The elastic plant's vibration figures of one run (``docs/tracking.md``, "Elastic
    wires"): tension ripple and nose vibration, both high-passed at 5 Hz."""
    from ..errors import InputError
    from ..sim.result import RIPPLE_CUTOFF_HZ

    try:
        rip = res.tension_ripple()
        nose = res.nose_vibration()
    except InputError as exc:
        return f"  elastic wires: run too short for the vibration measures ({exc})"
    i = int(rip.argmax())
    return (
        f"  elastic wires (above {RIPPLE_CUTOFF_HZ:g} Hz): tension ripple rms max {rip[i]:.3g} N "
        f"(wire {i + 1}), mean {rip.mean():.3g} N; nose vibration peak "
        f"{1e3 * nose['peak']:.3g} mm, rms {1e3 * nose['rms']:.3g} mm"
    )


def _plot(results: dict, path: str, title: str) -> None:
    from ..studies.plots import plot_errors, plot_run

    if len(results) == 1:
        plot_run(next(iter(results.values())), path, title)
    else:
        plot_errors(results, path, title)
