"""The tracking study behind ``docs/tracking.md``: Table 1, the paper's two claims, large-attack
and wind-on sweeps, robustness Monte Carlo. Writes the figures and a JSON file of the numbers.

Run from the source tree: ``python scripts/tracking_figures.py --out docs/img [--workers 2]``
(about 25 min on 2 cores); ``--quick`` is the reduced form CI runs (short runs, few cases).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from concurrent.futures import Executor, ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from wdpss_opt.studies import (
    attachment_curve,
    gain_curve,
    load_tracking,
    monte_carlo,
    noise_curve,
    run,
    summarise,
    table1,
)
from wdpss_opt.studies.plots import plot_curve, plot_errors, plot_run, plot_table1, plot_tensions

ROOT = Path(__file__).resolve().parents[1]
PROBLEMS = ROOT / "problems"


#: Seconds simulated per run in the quick form (CI): every part runs, nothing is long (150
#: control periods at 1 kHz: past the MPC's 20-step horizon; an MPC run's cost is then mostly its
#: reset, which linearises along the whole reference).
QUICK_DURATION = 0.15


def _table_runs(path: Path, out: Path, tag: str, results: dict[str, Any], quick: bool) -> None:
    setup = load_tracking(path)
    runs = {}
    for name in setup.controllers:
        t0 = time.perf_counter()
        runs[name] = run(setup, name, duration=QUICK_DURATION if quick else None)
        s = summarise(runs[name], setup.reference)
        s["wall_s"] = time.perf_counter() - t0
        results.setdefault(tag, {})[name] = s
        print(
            f"  {tag} {name}: max {s['max_attack_error_deg']:.3g} deg, slack "
            f"{s['slack_events']}, limits {s['within_limits']}, {s['wall_s']:.1f} s"
        )
    if not quick:  # Table 1 needs the whole sweep
        tab = table1(runs, setup.reference)
        results[tag]["table1"] = tab.format()
        print(tab.format())
        plot_table1(tab, out / f"tracking_{tag}_table1.png", f"Table 1, {setup.name}")
    plot_errors(runs, out / f"tracking_{tag}_errors.png", setup.name)
    plot_tensions(runs, out / f"tracking_{tag}_tensions.png", f"Plant tensions, {setup.name}")
    for name in ("mpc",):
        plot_run(runs[name], out / f"tracking_{tag}_{name}_run.png", f"{name}: {setup.name}")


def _sweep_runs(path: Path, out: Path, tag: str, results: dict[str, Any], quick: bool) -> None:
    setup = load_tracking(path)
    runs = {}
    for name in setup.controllers:
        runs[name] = run(setup, name, duration=QUICK_DURATION if quick else None)
        s = summarise(runs[name])
        results.setdefault(tag, {})[name] = s
        print(
            f"  {tag} {name}: max {s['max_attack_error_deg']:.3g} deg, slack "
            f"{s['slack_events']}, tensions {s['min_tension']:.1f}..{s['max_tension']:.1f} N"
        )
    plot_errors(runs, out / f"tracking_{tag}_errors.png", setup.name)
    plot_tensions(runs, out / f"tracking_{tag}_tensions.png", f"Plant tensions, {setup.name}")


def _gain(out: Path, results: dict, ex: Executor | None, quick: bool) -> None:
    scales = [0.1, 1.0] if quick else [0.003, 0.01, 0.03, 0.1, 0.3, 1.0, 3.0, 10.0]
    series = {}
    for tag, path in [("nominal", "track_paper.toml"), ("1 mm + noise", "track_paper_robust.toml")]:
        rows = gain_curve(PROBLEMS / path, scales, executor=ex, duration=_dur(quick))
        kp = 100.0 * np.array([r["tag"] for r in rows])
        series[f"paper PD, {tag}: max"] = (
            kp,
            np.array([r["max_attack_error_deg"] for r in rows]),
            None,
        )
        series[f"paper PD, {tag}: Table 1 mean"] = (
            kp,
            np.array([r.get("table1_mean_abs_error_deg", np.nan) for r in rows]),
            None,
        )
        results.setdefault("gain_curve", {})[tag] = rows
    plot_curve(
        series,
        out / "tracking_claim_gain.png",
        "K_P on pitch (N m/rad); K_v scaled by sqrt",
        "attack-angle error (deg)",
        "Claim 1: larger gains, smaller errors (paper PD)",
        hline=2.9,
    )


def _attach(out: Path, results: dict, ex: Executor | None, quick: bool) -> None:
    errs = [0.0, 1.0] if quick else [0.0, 0.3, 1.0, 3.0, 10.0]
    ctrls = ("paper-pd", "ctc") if quick else ("paper-pd", "ctc", "mpc")
    rows = attachment_curve(
        PROBLEMS / "track_paper.toml",
        errs,
        seeds=1 if quick else 3,
        controllers=ctrls,
        executor=ex,
        duration=_dur(quick),
    )
    results["attachment_curve"] = rows
    series = {}
    for c in ctrls:
        xs, ys, sd = [], [], []
        for e in errs:
            v = [r["max_attack_error_deg"] for r in rows if r["tag"][0] == c and r["tag"][1] == e]
            xs.append(max(e, 0.03))  # 0 mm drawn at 0.03 mm on the log axis
            ys.append(float(np.mean(v)))
            sd.append(float(np.std(v)))
        series[c] = (np.array(xs), np.array(ys), np.array(sd))
    plot_curve(
        series,
        out / "tracking_claim_attachment.png",
        "attachment-point error (mm, each joint; 0 drawn at 0.03)",
        "max attack-angle error (deg)",
        "Claim 2: a better structure matrix, smaller errors",
    )


def _noise(out: Path, results: dict, ex: Executor | None, quick: bool) -> None:
    levels = [0.1, 1.0] if quick else [0.003, 0.01, 0.03, 0.1, 0.3, 1.0]
    ctrls = ("paper-pd", "ctc") if quick else ("paper-pd", "ctc", "mpc")
    rows = noise_curve(
        PROBLEMS / "track_paper.toml", levels, controllers=ctrls, executor=ex, duration=_dur(quick)
    )
    results["noise_curve"] = rows
    series = {
        c: (
            np.array(levels),
            np.array([r["max_attack_error_deg"] for r in rows if r["tag"][0] == c]),
            None,
        )
        for c in ctrls
    }
    plot_curve(
        series,
        out / "tracking_claim_noise.png",
        "attitude noise (deg, per axis; position noise 2 mm per deg)",
        "max attack-angle error (deg)",
        "Measuring accuracy: less noise, smaller errors",
    )


def _mc(out: Path, results: dict, ex: Executor | None, quick: bool) -> None:
    n = 2 if quick else 16
    allrows = {}
    for c in ("ctc", "mpc", "paper-pd"):
        rows = monte_carlo(
            PROBLEMS / "track_paper.toml",
            c,
            n,
            attach_mm=1.0,
            attitude_noise_deg=0.05,
            position_noise_mm=0.1,
            executor=ex,
            duration=_dur(quick),
        )
        allrows[c] = rows
        e = np.array([r["max_attack_error_deg"] for r in rows])
        print(
            f"  monte carlo {c}: max error mean {e.mean():.3g}, worst {e.max():.3g} deg, "
            f"slack {sum(r['slack_events'] for r in rows)}, "
            f"limits {all(r['within_limits'] for r in rows)}"
        )
    results["monte_carlo"] = allrows
    from wdpss_opt.plots import figure, save

    fig, ax = figure(figsize=(6.5, 4))
    for c, rows in allrows.items():
        e = np.sort([r["max_attack_error_deg"] for r in rows])
        ax.semilogx(e, np.arange(1, e.size + 1) / e.size, "o-", label=c)
    ax.axvline(0.5, color="k", ls=":", label="aim 0.5 deg")
    ax.set_xlabel("max attack-angle error over the sweep (deg)")
    ax.set_ylabel("fraction of runs")
    ax.set_title(f"Monte Carlo, {n} runs: 1 mm joint errors, 0.05 deg / 0.1 mm noise", fontsize=9)
    ax.legend()
    fig.tight_layout()
    save(fig, out / "tracking_monte_carlo.png")


def _dur(quick: bool) -> float | None:
    return QUICK_DURATION if quick else None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", default=str(ROOT / "docs" / "img"))
    ap.add_argument(
        "--quick",
        action="store_true",
        help=f"CI form: every part, {QUICK_DURATION} s per run, fewest cases (no Table 1)",
    )
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument(
        "--only", nargs="*", help="subset: table robust large wind windbias gain attach noise mc"
    )
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    results: dict[str, Any] = {}
    jpath = out / "tracking_results.json"
    if jpath.exists():
        results = json.loads(jpath.read_text())
    todo = set(
        args.only or ["table", "robust", "large", "wind", "windbias", "gain", "attach", "mc"]
    )
    ex = ProcessPoolExecutor(args.workers) if args.workers > 1 else None
    try:
        if "table" in todo:
            _table_runs(PROBLEMS / "track_paper.toml", out, "nominal", results, args.quick)
        if "robust" in todo:
            _table_runs(PROBLEMS / "track_paper_robust.toml", out, "robust", results, args.quick)
        if "large" in todo:
            _sweep_runs(PROBLEMS / "track_large_attack.toml", out, "large", results, args.quick)
        if "wind" in todo:
            _sweep_runs(PROBLEMS / "track_wind.toml", out, "wind", results, args.quick)
        if "windbias" in todo:
            _sweep_runs(PROBLEMS / "track_wind_bias.toml", out, "wind_bias", results, args.quick)
        if "gain" in todo:
            _gain(out, results, ex, args.quick)
        if "attach" in todo:
            _attach(out, results, ex, args.quick)
        if "noise" in todo:
            _noise(out, results, ex, args.quick)
        if "mc" in todo:
            _mc(out, results, ex, args.quick)
    finally:
        if ex is not None:
            ex.shutdown()
    jpath.write_text(json.dumps(results, indent=1, default=_json))
    return 0


def _json(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, float) and math.isnan(o):
        return None
    raise TypeError(type(o))


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
