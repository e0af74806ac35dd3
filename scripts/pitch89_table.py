"""Every controller on the pitch sweeps, with the MPC in both attitude charts (docs/tracking.md,
"Tracking at +/-89 degrees").

    python scripts/pitch89_table.py                          # track_pitch89.toml, whole sweep
    python scripts/pitch89_table.py --files problems/track_paper.toml \\
        problems/track_large_attack.toml --controllers mpc   # Euler vs SO(3) MPC elsewhere
    python scripts/pitch89_table.py --robust                 # 1 mm joint errors, 0.05 deg noise
    python scripts/pitch89_table.py --quick                  # 0.5 s of the sweep (under 60 s)

Each tracking file's controllers run with the file's options; ``mpc`` runs twice, as
``mpc euler`` and ``mpc so3`` (the ``attitude`` option set, the file's other ``[mpc]`` options
kept). Printed per run (a Markdown table): peak and RMS attitude error on SO(3)
(``|log(R_ref^T R)|``, deg) and attack-angle error (deg), peak and RMS position error (mm),
the extreme plant tensions over every substep boundary (N), the tension-limit violations
(substep-boundary samples beyond the limits, and by how much, N), slack events and how the run
ended. ``--robust`` adds the robust file's model errors and sensor noise
(``track_paper_robust.toml``: 1 mm joint errors, 0.05 deg / 0.1 mm noise, model seed 1,
sensor seed 0).
``--json FILE`` writes the rows.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
PROBLEMS = ROOT / "problems"


def _setup(path: str, robust: bool):
    from wdpss_opt.sim import SensorModel
    from wdpss_opt.studies import load_tracking

    setup = load_tracking(path)
    if robust:
        setup = setup.replace(
            model_error={"attach_mm": 1.0, "seed": 1},
            sensor=SensorModel(
                position_noise=1e-4,
                attitude_noise=math.radians(0.05),
                rate_noise=(0.0, 0.0),
                seed=0,
            ),
        )
    return setup


def _controller(setup, label: str):
    """A controller instance for a row label ("ctc", "mpc euler", ...)."""
    from wdpss_opt.control import make_controller

    name, _, attitude = label.partition(" ")
    opts = dict(setup.options.get(name, {}))
    if attitude:
        opts["attitude"] = attitude
    return make_controller(name, opts)


def run_case(case: dict[str, Any]) -> dict[str, Any]:
    """One run: ``case`` = {file, label, duration, substeps, robust}; the row of the table."""
    from wdpss_opt.studies import run

    setup = _setup(case["file"], case["robust"])
    ctrl = _controller(setup, case["label"])
    kw = {} if case["substeps"] is None else {"substeps": case["substeps"]}
    t0 = time.perf_counter()
    res = run(setup, ctrl, duration=case["duration"], **kw)
    wall = time.perf_counter() - t0
    att = np.degrees(res.orientation_error())
    attack = np.degrees(np.abs(res.attack_error()))
    pos = 1e3 * res.position_error()
    lo, hi = res.tension_lo, res.tension_hi
    below = np.maximum(res.t_min - lo, 0.0)
    above = np.maximum(hi - res.t_max, 0.0)
    viol = np.maximum(below, above)
    tol = 1e-9  # N: a sample counts as a violation beyond round-off
    rms = lambda a: float(np.sqrt(np.mean(a**2))) if a.size else float("nan")  # noqa: E731
    mx = lambda a: float(a.max()) if a.size else float("nan")  # noqa: E731
    return {
        "file": Path(case["file"]).name,
        "controller": case["label"],
        "robust": case["robust"],
        "duration_s": float(res.t[-1]) if res.t.size else 0.0,
        "peak_attitude_deg": mx(att),
        "rms_attitude_deg": rms(att),
        "peak_attack_deg": mx(attack),
        "peak_position_mm": mx(pos),
        "rms_position_mm": rms(pos),
        "min_tension": float(lo.min()) if lo.size else float("nan"),
        "max_tension": float(hi.max()) if hi.size else float("nan"),
        "violating_samples": int(np.sum(viol > tol)),
        "max_violation_N": mx(viol),
        "slack_events": int(res.slack_events),
        "diverged_at": res.diverged_at,
        "status": {k: int(v) for k, v in res.status_counts().items()},
        "wall_s": wall,
    }


def _labels(setup, wanted: list[str] | None) -> list[str]:
    """Row labels of a file's controllers ("mpc" twice), kept when ``wanted`` names them or
    their controller ("mpc" keeps both MPC rows, "mpc so3" one)."""
    out = []
    for name in setup.controllers:
        for label in ["mpc euler", "mpc so3"] if name == "mpc" else [name]:
            if not wanted or name in wanted or label in wanted:
                out.append(label)
    return out


def _fmt(v: float) -> str:
    return f"{v:.3g}"


def table(rows: list[dict[str, Any]]) -> str:
    """The rows as a Markdown table."""
    head = (
        "| file | controller | peak attitude err (deg) | rms attitude err (deg) | peak attack "
        "err (deg) | peak pos err (mm) | rms pos err (mm) | tensions (N) | limit violations "
        "(samples, max N) | slack | run |"
    )
    lines = [head, "|" + "---|" * 11]
    for r in rows:
        run = "complete" if r["diverged_at"] is None else f"diverged at {r['diverged_at']:.3f} s"
        bad = {k: v for k, v in r["status"].items() if k != "ok"}
        if bad:
            run += " (" + ", ".join(f"{k} {v}" for k, v in sorted(bad.items())) + ")"
        lines.append(
            f"| {r['file']}{' robust' if r['robust'] else ''} | {r['controller']} | "
            f"{_fmt(r['peak_attitude_deg'])} | {_fmt(r['rms_attitude_deg'])} | "
            f"{_fmt(r['peak_attack_deg'])} | {_fmt(r['peak_position_mm'])} | "
            f"{_fmt(r['rms_position_mm'])} | {r['min_tension']:.1f} .. {r['max_tension']:.1f} | "
            f"{r['violating_samples']}, {_fmt(r['max_violation_N'])} | {r['slack_events']} | "
            f"{run} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--files", nargs="+", default=[str(PROBLEMS / "track_pitch89.toml")])
    ap.add_argument(
        "--controllers", nargs="+", help="only these rows, e.g. ctc mpc ('mpc so3': one MPC row)"
    )
    ap.add_argument("--robust", action="store_true", help="1 mm joint errors, 0.05 deg noise")
    ap.add_argument("--duration", type=float, help="simulate only S seconds")
    ap.add_argument("--substeps", type=int, help="RK4 substeps (default: the file's)")
    ap.add_argument("--quick", action="store_true", help="0.5 s, 2 substeps, ctc and mpc")
    ap.add_argument("--workers", type=int, default=1, help="processes (default 1)")
    ap.add_argument("--json", metavar="FILE", help="write the rows as JSON")
    args = ap.parse_args(argv)
    if args.quick:
        args.duration = args.duration or 0.5
        args.substeps = args.substeps or 2
        args.controllers = args.controllers or ["ctc", "mpc"]
    cases = []
    for f in args.files:
        setup = _setup(f, args.robust)
        for label in _labels(setup, args.controllers):
            cases.append(
                {
                    "file": f,
                    "label": label,
                    "duration": args.duration,
                    "substeps": args.substeps,
                    "robust": args.robust,
                }
            )
    if args.workers > 1:
        with ProcessPoolExecutor(args.workers) as ex:
            rows = list(ex.map(run_case, cases))
    else:
        rows = []
        for c in cases:
            rows.append(run_case(c))
            print(f"{rows[-1]['file']} {c['label']}: {rows[-1]['wall_s']:.1f} s", file=sys.stderr)
    print(table(rows))
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
