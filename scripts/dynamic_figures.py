"""The forced-oscillation study behind ``docs/dynamic_testing.md``: the shipped pitch and yaw
tests, the accuracy against frequency, amplitude and noise, and the figures.

Run from the source tree: ``python scripts/dynamic_figures.py --out docs/img [--seeds 12]``
(about 20 min on 2 cores). Writes ``dynamic_hysteresis.png``, ``dynamic_derivatives.png`` and
``dynamic_yaw_derivatives.png`` (the shipped tests at their own seed) and
``dynamic_table.json`` (the numbers of the docs' table: every case over ``--seeds`` seeds and
once without noise), and prints the table as Markdown.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from wdpss_opt.identify import Rig, identify, load_test, monte_carlo, plan_oscillation
from wdpss_opt.identify.plots import plot_derivatives, plot_hysteresis

ROOT = Path(__file__).resolve().parents[1]
PITCH = ROOT / "problems" / "forced_oscillation_pitch.toml"
YAW = ROOT / "problems" / "forced_oscillation_yaw.toml"
QUIET = {"tension_noise": 0.0, "position_noise": 0.0, "attitude_noise": 0.0}


def _rows(label: str, mc: Any, quiet: Any, wall: float) -> list[dict[str, Any]]:
    """One table row per frequency: over the seeds, the mean estimate, its scatter, the mean
    reported stderr and how often the 95 % interval held the truth; the noise-off error."""
    rows = []
    n = len(mc.runs)
    for i, q in enumerate(quiet.results):
        row = {"case": label, "frequency_hz": q.frequency, "seeds": n, "wall_s": wall}
        for j, eq in enumerate((q.static, q.damping)):
            ests = [(r.results[i].static, r.results[i].damping)[j] for r in mc.runs]
            e = np.array([x.estimate for x in ests])
            row[eq.name] = {
                "mean": float(e.mean()),
                "scatter": float(e.std(ddof=1)),
                "mean_stderr": float(np.mean([x.stderr for x in ests])),
                "covered": int(sum(x.covers for x in ests)),
                "truth": eq.truth,
                "truth_local": eq.truth_local,
                "error_noise_off_rel": eq.error / eq.truth,
            }
        rows.append(row)
    return rows


def _case(test: Any, rig: Any, label: str, seeds: int, ex: Any) -> list[dict[str, Any]]:
    """The test over ``seeds`` seeds and once without noise (the same plans), timed."""
    plans = [plan_oscillation(test, f, rig) for f in test.frequencies]
    t0 = time.perf_counter()
    mc = monte_carlo(test, range(seeds), executor=ex, chunks=2, plans=plans)
    wall = time.perf_counter() - t0
    quiet = identify(test.replace(**QUIET), plans=plans, rig=rig)
    print(f"  {label}: {seeds} seeds in {wall:.0f} s", flush=True)
    return _rows(label, mc, quiet, wall)


def _markdown(rows: list[dict[str, Any]]) -> str:
    names = [k for k, v in rows[0].items() if isinstance(v, dict)]
    head = "| case | f (Hz) | " + " | ".join(
        f"{n}: mean (scatter) | mean stderr | in 95 % | noise off" for n in names
    )
    lines = [head + " |", "|" + "---|" * (2 + 4 * len(names))]
    for r in rows:
        cells = [r["case"], f"{r['frequency_hz']:g}"]
        for n in names:
            e = r[n]
            cells += [
                f"{e['mean']:.4g} ({e['scatter']:.2g})",
                f"{e['mean_stderr']:.2g}",
                f"{e['covered']}/{r['seeds']}",
                f"{e['error_noise_off_rel']:.1e}",
            ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _figures(pitch: Any, yaw: Any, rig: Any, out: Path) -> None:
    """The shipped tests at their own seed: the hysteresis loops and the derivatives."""
    result = identify(pitch, rig=rig)
    plot_hysteresis(result, out / "dynamic_hysteresis.png", rig.aero)
    plot_derivatives(result, out / "dynamic_derivatives.png")
    print(result.format())
    yres = identify(yaw, rig=Rig(yaw, robot=rig.robot))
    plot_derivatives(yres, out / "dynamic_yaw_derivatives.png")
    print(yres.format())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", default=str(ROOT / "docs" / "img"), help="folder of the figures")
    ap.add_argument("--seeds", type=int, default=12, help="seeds per row of the table")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    pitch, yaw = load_test(PITCH), load_test(YAW)
    rig = Rig(pitch)
    _figures(pitch, yaw, rig, out)
    two = pitch.replace(frequencies=(2.0,))
    three = {k: 3 * getattr(two, k) for k in QUIET}
    cases = [
        ("pitch 10 +/- 5 deg", pitch),
        ("pitch 10 +/- 2.5 deg", two.replace(amplitude=math.radians(2.5))),
        ("pitch 10 +/- 7.5 deg", two.replace(amplitude=math.radians(7.5))),
        ("pitch 10 +/- 5 deg, 3x noise", two.replace(**three)),
        ("pitch 10 +/- 5 deg, no tare", two.replace(tare=False)),
        ("yaw 0 +/- 5 deg", yaw),
    ]
    rows: list[dict[str, Any]] = []
    with ProcessPoolExecutor(2) as ex:
        for label, test in cases:
            r = Rig(test, robot=rig.robot) if test.axis != pitch.axis else rig
            rows += _case(test, r, label, args.seeds, ex)
    (out / "dynamic_table.json").write_text(json.dumps(rows, indent=1))
    print(_markdown([x for x in rows if x["case"].startswith("pitch")]))
    print()
    print(_markdown([x for x in rows if x["case"].startswith("yaw")]))


if __name__ == "__main__":
    main()
