"""The figure and table of the rig's amplitude-frequency envelope (docs/dynamic_testing.md): the
largest pitch amplitude about 30 deg the paper rig holds at each frequency, wind off and at
28.8 m/s, for ``problems/oscillation_pitch.toml`` (its limits, 40 intervals).

    python scripts/envelope_figure.py [--quick] [--out docs/img/dynamic_envelope.png]
                                      [--json envelope.json] [--clearance-mm 5]

``--quick``: 2 frequencies on 10 intervals, amplitudes to 25 %, 60 IPOPT iterations per probe
(a check that everything runs, well under a minute; not the documented numbers).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from wdpss_opt.planning import max_amplitude, plot_envelope
from wdpss_opt.scenario import load_scenario

ROOT = Path(__file__).resolve().parent.parent
SCENARIO = ROOT / "problems" / "oscillation_pitch.toml"
WINDS = (0.0, 28.8)  # m/s: wind off and the paper's wind speed
FULL = {"frequencies": (0.5, 1.0, 2.0, 3.0, 4.0, 6.0, 8.0), "rel_tol": 0.02, "probe_iter": 150}
QUICK = {"frequencies": (2.0, 6.0), "rel_tol": 0.25, "probe_iter": 60, "intervals": 10}


def envelopes(quick: bool, clearance_mm: float | None = None, progress: bool = True) -> list:
    """The envelope at each wind speed of WINDS (the QUICK or FULL settings); ``clearance_mm``:
    also keep every wire that far from the model (limits.clearance_min)."""
    cfg = QUICK if quick else FULL
    sc = load_scenario(SCENARIO)
    if clearance_mm is not None:
        sc = sc.replace({"limits.clearance_min": 1e-3 * clearance_mm})
    if "intervals" in cfg:
        sc = sc.replace({"collocation.intervals": cfg["intervals"], "sweep.tolerance_deg": 0.2})
    return [
        max_amplitude(
            sc.replace({"wind_speed": v}),
            cfg["frequencies"],
            rel_tol=cfg["rel_tol"],
            probe_iter=cfg["probe_iter"],
            progress=progress,
        )
        for v in WINDS
    ]


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--quick", action="store_true", help="2 frequencies, coarse: a smoke run")
    p.add_argument("--out", type=Path, default=ROOT / "docs" / "img" / "dynamic_envelope.png")
    p.add_argument("--json", type=Path, default=None, help="also write the envelopes as JSON")
    p.add_argument(
        "--clearance-mm",
        type=float,
        default=None,
        help="limit the clearance too (mm; default: not)",
    )
    args = p.parse_args(argv)
    t0 = time.perf_counter()
    envs = envelopes(args.quick, args.clearance_mm)
    wall = time.perf_counter() - t0
    for e in envs:
        print(e.table())
        print(f"probes per frequency: {list(e.probes)}\n")
    plot_envelope(envs, args.out)
    print(f"wrote {args.out}")
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps([e.to_dict() for e in envs], indent=1))
        print(f"wrote {args.json}")
    print(f"wall time {wall:.0f} s ({'quick' if args.quick else 'full'} run)")


if __name__ == "__main__":
    main()
