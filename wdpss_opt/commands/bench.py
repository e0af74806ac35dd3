"""``wdpss-opt bench [--quick] [--json F] [--report DIR] [--only ...]``: run the benchmark suite.

The benchmarks live in the source tree (``benchmarks/``), beside the package; this command finds
them there (an editable install or a clone) and runs :func:`benchmarks.suite.main`. After a
non-editable install they are absent: the command then fails with one line ``error: bench needs
the source tree ...`` (exit code 2, through :func:`wdpss_opt.cli.main`).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..errors import WdpssError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="run the benchmark suite (python -m benchmarks)")
    p.add_argument("--quick", action="store_true", help="reduced set, under two minutes")
    p.add_argument("--json", help="write every figure to this JSON file")
    p.add_argument("--report", help="write a Markdown report with plots to this folder")
    p.add_argument("--only", nargs="*", help="run only these benchmarks (e.g. kinematics)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    root = Path(__file__).resolve().parents[2]
    if not (root / "benchmarks" / "suite.py").exists():
        raise WdpssError(
            "bench needs the source tree: the benchmark suite (benchmarks/) is not installed "
            "with the package; run it from a clone of the repository after pip install -e . "
            f"(looked for {root / 'benchmarks' / 'suite.py'})"
        )
    if str(root) not in sys.path:
        sys.path.insert(0, str(root))
    from benchmarks.suite import main

    argv = ["--quick"] if args.quick else []
    argv += ["--json", args.json] if args.json else []
    argv += ["--report", args.report] if args.report else []
    argv += ["--only", *args.only] if args.only else []
    return main(argv)
