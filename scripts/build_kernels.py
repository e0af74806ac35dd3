"""Build the planner's compiled interval kernels that ship as package data.

The collocation planner evaluates four small per-interval functions (value, Jacobian, effort
gradient, Lagrangian Hessian; :func:`wdpss_opt.planning.nlp.local_derivatives`) about 20 times
per solve. In CasADi's SX virtual machine they take most of a cold solve; compiled they take a
tenth of it. This script compiles them for the problem shapes of the shipped scenarios below and
copies the libraries into ``wdpss_opt/data/kernels/`` with ``kernels.json`` (hash, scenario,
CasADi version, platform, flags), so that a fresh install plans with compiled derivatives
without a compile step (:mod:`wdpss_opt.planning.compiled`). Libraries no longer listed are
removed.

Run it after any change to the model, the aero data or the NLP that changes the interval
functions (``tests/test_planning_kernels.py`` fails until you do)::

    python scripts/build_kernels.py           # about 40 s per shape with gcc -O1
    python scripts/build_kernels.py --check   # list what is shipped and whether it is current
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
from pathlib import Path

import casadi as ca

from wdpss_opt.planning.compiled import (
    CFLAGS,
    MANIFEST,
    SHIPPED_DIR,
    platform_tag,
    shipped_library,
)
from wdpss_opt.planning.nlp import NLP
from wdpss_opt.planning.problem import layout
from wdpss_opt.scenario import load_scenario

ROOT = Path(__file__).resolve().parent.parent
#: one scenario per problem shape to ship: the README's main job (no wind) and the wind-on sweep
SHAPES = ("problems/sweep_paper.toml", "problems/sweep_wind.toml")


def current_digest(scenario: str) -> str:
    """The kernel hash the planner computes today for ``scenario``'s shape (nothing compiled)."""
    sc = load_scenario(ROOT / scenario)
    return NLP(sc.robot, layout(sc), compile=False).local["kernels"].digest


def build(scenario: str, tmp: Path) -> dict:
    """Compile (or find) the kernels of ``scenario``'s shape and copy them into SHIPPED_DIR."""
    sc = load_scenario(ROOT / scenario)
    os.environ["WDPSS_OPT_CACHE"] = str(tmp)
    info = NLP(sc.robot, layout(sc), compile=True).local["kernels"]
    if not info.compiled:
        raise SystemExit(f"{scenario}: compilation failed (is a C compiler on PATH?)")
    target = shipped_library(info.digest)
    if Path(info.library) != target:
        SHIPPED_DIR.mkdir(parents=True, exist_ok=True)
        for suffix in (".npz", ".so"):  # the derivative patterns, then the library
            shutil.copyfile(Path(info.library).with_suffix(suffix), target.with_suffix(suffix))
    print(f"{scenario}: {target.name} ({info.source}, {target.stat().st_size / 1e6:.1f} MB)")
    return {
        "file": target.name,
        "digest": info.digest,
        "scenario": scenario,
        "casadi": ca.__version__,
        "platform": platform_tag(),
        "cflags": CFLAGS,
    }


def check() -> int:
    path = SHIPPED_DIR / MANIFEST
    entries = json.loads(path.read_text()) if path.exists() else []
    stale = 0
    for e in entries:
        ok = current_digest(e["scenario"]) == e["digest"]
        stale += not ok
        print(f"{e['scenario']}: {e['file']} {'current' if ok else 'STALE'}")
    return 1 if stale else 0


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="only report what is shipped")
    args = ap.parse_args(argv)
    if args.check:
        return check()
    with tempfile.TemporaryDirectory(prefix="wdpss_kernels_") as tmp:
        entries = [build(s, Path(tmp)) for s in SHAPES]
    keep = {e["file"] for e in entries}
    for old in [*SHIPPED_DIR.glob("interval_*.so"), *SHIPPED_DIR.glob("interval_*.npz")]:
        if old.with_suffix(".so").name not in keep:
            old.unlink()
            print(f"removed {old.name}")
    (SHIPPED_DIR / MANIFEST).write_text(json.dumps(entries, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
