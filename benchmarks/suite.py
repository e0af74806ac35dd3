"""The benchmark suite: discovery, schema check, terminal table, JSON and Markdown report.

Result schema of ``run(quick)`` (a JSON-able dict):

* ``name`` (str), ``title`` (str), ``unit`` (str, the unit of the rows' numbers);
* ``rows``: ``{label: {"median", "min", "max", "repeats", "ratio_to_baseline"}}``, the baseline
  row among them with ratio 1 and named by ``baseline``;
* ``aims`` (optional): ``{description: {"target", "value", "met"}}``;
* ``scaling`` (optional): ``{name: {"x": [...], "y": [...], "xlabel", "ylabel"}}`` for log-log
  plots;
* ``extra`` (optional): anything else worth keeping (e.g. ``n_instructions``);
* ``skipped`` (optional): cases that could not run, each with its reason. The test suite fails
  on any skipped case, so nothing is left out silently.
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import time
from pathlib import Path

from benchmarks.common import machine

HERE = Path(__file__).resolve().parent


def discover() -> list[str]:
    """Names of the benchmark modules, e.g. ``["kinematics", "tension", ...]``."""
    return sorted(p.stem[len("bench_") :] for p in HERE.glob("bench_*.py"))


def validate(result: dict) -> list[str]:
    """Problems with one benchmark's result (empty when every field is filled)."""
    problems = []
    for key in ("name", "title", "unit", "rows", "baseline"):
        if key not in result or result[key] in (None, "", {}):
            problems.append(f"missing field {key!r}")
    rows = result.get("rows") or {}
    if result.get("baseline") not in rows:
        problems.append(f"baseline {result.get('baseline')!r} is not a row")
    for label, row in rows.items():
        for key in ("median", "min", "max", "repeats", "ratio_to_baseline"):
            v = row.get(key)
            if not isinstance(v, int | float) or not math.isfinite(v):
                problems.append(f"row {label!r}: field {key!r} is {v!r}")
    for name, aim in (result.get("aims") or {}).items():
        for key in ("target", "value", "met"):
            if aim.get(key) is None:
                problems.append(f"aim {name!r}: field {key!r} is missing")
    for name, sc in (result.get("scaling") or {}).items():
        ys = sc.get("y")
        series = ys.values() if isinstance(ys, dict) else [ys]
        if not sc.get("x") or any(not y or len(y) != len(sc["x"]) for y in series):
            problems.append(f"scaling {name!r}: x and y missing or of unequal length")
    for case in result.get("skipped") or []:
        problems.append(f"skipped case: {case}")
    return problems


def run_all(quick: bool, only: list[str] | None = None) -> dict:
    names = [n for n in discover() if not only or n in only]
    out = {"machine": machine(), "quick": quick, "benchmarks": {}}
    for name in names:
        module = importlib.import_module(f"benchmarks.bench_{name}")
        t0 = time.perf_counter()
        res = module.run(quick=quick)
        res["wall_time_s"] = time.perf_counter() - t0
        out["benchmarks"][name] = res
    return out


def table(results: dict) -> str:
    lines = []
    m = results["machine"]
    lines.append(
        f"machine: {m['cpu']}, {m['cores']} cores, Python {m['python']}, "
        f"CasADi {m['casadi']}, OSQP {m['osqp']}"
    )
    for res in results["benchmarks"].values():
        lines.append("")
        lines.append(f"{res['title']}  [{res['unit']}]")
        lines.append(f"  {'case':<44}{'median':>12}{'min':>12}{'max':>12}{'vs base':>10}")
        for label, r in res["rows"].items():
            mark = " (baseline)" if label == res["baseline"] else ""
            lines.append(
                f"  {(label + mark)[:44]:<44}{r['median']:>12.4g}{r['min']:>12.4g}"
                f"{r['max']:>12.4g}{r['ratio_to_baseline']:>9.2f}x"
            )
        for aim, a in (res.get("aims") or {}).items():
            lines.append(
                f"  aim: {aim}: {a['value']:.4g} (target {a['target']:.4g}) "
                f"{'met' if a['met'] else 'NOT met'}"
            )
    return "\n".join(lines)


def markdown(results: dict, folder: Path) -> Path:
    from wdpss_opt.plots import figure

    folder.mkdir(parents=True, exist_ok=True)
    m = results["machine"]
    md = [
        "# Benchmark report",
        "",
        f"Machine: {m['cpu']}, {m['cores']} cores, {m['platform']}; Python {m['python']}, "
        f"CasADi {m['casadi']}, numpy {m['numpy']}, OSQP {m['osqp']}. "
        f"{'Quick run.' if results['quick'] else 'Full run.'}",
        "",
    ]
    for name, res in results["benchmarks"].items():
        md += [
            f"## {res['title']}",
            "",
            f"Unit: {res['unit']}. Baseline: {res['baseline']}.",
            "",
            "| case | median | min | max | ratio to baseline |",
            "|---|---|---|---|---|",
        ]
        for label, r in res["rows"].items():
            md.append(
                f"| {label} | {r['median']:.4g} | {r['min']:.4g} | {r['max']:.4g} | "
                f"{r['ratio_to_baseline']:.2f}x |"
            )
        if res.get("aims"):
            md += ["", "| aim | value | target | met |", "|---|---|---|---|"]
            for aim, a in res["aims"].items():
                md.append(
                    f"| {aim} | {a['value']:.4g} | {a['target']:.4g} | "
                    f"{'yes' if a['met'] else 'no'} |"
                )
        for sname, sc in (res.get("scaling") or {}).items():
            fig, ax = figure(figsize=(5, 3.5))
            series = sc["y"] if isinstance(sc["y"], dict) else {sname: sc["y"]}
            for label, ys in series.items():
                ax.loglog(sc["x"], ys, "o-", label=label)
            ax.set_xlabel(sc.get("xlabel", "x"))
            ax.set_ylabel(sc.get("ylabel", "y"))
            ax.grid(True, which="both", alpha=0.3)
            ax.legend(fontsize=8)
            ax.set_title(f"{name}: {sname}", fontsize=9)
            fig.tight_layout()
            png = f"{name}_{sname}.png".replace(" ", "_")
            fig.savefig(folder / png, dpi=110)
            md += ["", f"![{sname}]({png})"]
        md.append("")
    path = folder / "report.md"
    path.write_text("\n".join(md))
    return path


def main(argv: list[str]) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__)
    p.add_argument("--quick", action="store_true", help="reduced set, under two minutes")
    p.add_argument("--json", type=Path, help="write every figure to this JSON file")
    p.add_argument("--report", type=Path, help="write a Markdown report with plots here")
    p.add_argument("--only", nargs="*", help=f"run only these: {', '.join(discover())}")
    args = p.parse_args(argv)
    results = run_all(args.quick, args.only)
    print(table(results))
    problems = {n: validate(r) for n, r in results["benchmarks"].items()}
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(results, indent=2, default=float))
    if args.report:
        print(f"report: {markdown(results, args.report)}")
    bad = {n: p for n, p in problems.items() if p}
    for n, p in bad.items():
        print(f"benchmark {n}: {'; '.join(p)}")
    return 1 if bad else 0
