"""Run every benchmark: ``python -m benchmarks [--quick] [--json F] [--report DIR] [--only N]``.

Each ``benchmarks/bench_*.py`` exposes ``run(quick: bool) -> dict`` with the schema checked by
:func:`benchmarks.suite.validate`. The suite prints a table, writes a JSON file (machine, CPU,
Python and library versions, every figure) and a Markdown report with log-log scaling plots.
"""

from __future__ import annotations

import sys

from benchmarks.suite import main

if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
