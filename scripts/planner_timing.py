"""Where the planner's time goes on the paper sweep: build, cold and warm solves, IPOPT's split.

One process, in this order: the NLP with CasADi's SX virtual machine (``compile=False``), the
NLP with the compiled kernels shipped in the package (the default), IPOPT's own timing
statistics of a cold solve with the kernels, and, with ``--fatrop``, fatrop against IPOPT on the
stage form at 30 intervals. Wall and process CPU seconds are both printed: on a shared machine
the CPU time is the steadier of the two. Used for docs/planning.md, "Where the time goes"::

    python scripts/planner_timing.py            # about 30 s on an idle 2-core machine
    python scripts/planner_timing.py --fatrop   # + fatrop (its build alone is about 25 s)
    python scripts/planner_timing.py --variants # only: IPOPT variants, lean form compiled (~6 min)
"""

from __future__ import annotations

import argparse
import os
import re
import sys
import tempfile
import time
from pathlib import Path

from wdpss_opt.planning import Planner
from wdpss_opt.scenario import load_scenario

ROOT = Path(__file__).resolve().parent.parent


def _timed(fn):
    w, c = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - w, time.process_time() - c


def case(sc, label: str, **kw) -> None:
    """Build, then a cold and a warm solve: the solver calls' wall time (stats) and the CPU time
    of the whole ``solve`` (checks included); build = NLP + both nlpsol objects."""
    pl, bw, _ = _timed(lambda: Planner(sc, **kw))
    cold, _, cc = _timed(lambda: pl.solve(warm=False))
    warm, _, wc = _timed(lambda: pl.solve(sc.replace({"sweep.rate": 0.16}), warm=True))
    st, sw = cold.stats, warm.stats
    build = bw + st["build_time"] + sw["build_time"]
    print(
        f"{label:34s} build {build:5.2f} s | cold {st['solve_time']:5.2f} s ({cc:5.2f} s cpu), "
        f"{st['iterations']:3d} it | warm {sw['solve_time']:5.2f} s ({wc:5.2f} s cpu), "
        f"{sw['iterations']:3d} it | {st['n_variables']} variables, "
        f"{st['n_constraints']} rows, kernels: {st['kernels']}"
    )


def ipopt_split(sc) -> None:
    """IPOPT's timing statistics (CPU seconds) of a cold solve with the default kernels."""
    pl = Planner(sc)
    pl.solve(warm=False)
    sc.solver.options.update(print_timing_statistics="yes", print_level=5)
    tmp = Path(tempfile.mkstemp(suffix=".txt")[1])
    fd = os.dup(1)
    with open(tmp, "w") as f:
        sys.stdout.flush()
        os.dup2(f.fileno(), 1)  # IPOPT prints from C, below Python's sys.stdout
        try:
            pl.solve(warm=False)
        finally:
            os.dup2(fd, 1)
    text = tmp.read_text()
    tmp.unlink()
    keys = (
        "OverallAlgorithm",
        "PDSystemSolverTotal",
        "UpdateBarrierParameter",
        "Function Evaluations",
        "Lagrangian Hessian",
        "Inequality constraint Jacobian",
        "Objective function gradient",
    )
    for k in keys:
        m = re.search(rf"^\s*{re.escape(k)}\.*:\s+([\d.]+)", text, re.M)
        print(f"  ipopt {k:32s} {float(m.group(1)) if m else float('nan'):6.3f} s cpu")


def variants(rounds: int = 3) -> None:
    """Cold-solve CPU seconds of IPOPT option variants on one planner (interleaved rounds,
    minimum and all), then the lean form with its own compiled kernels against the default
    (compiled into a temporary WDPSS_OPT_CACHE: nothing is left behind)."""
    sc = load_scenario(ROOT / "problems" / "sweep_paper.toml")
    pl = Planner(sc)
    base = dict(sc.solver.options)
    cases = {
        "default (mumps_pivot_order 0, AMD)": {},
        "mumps_pivot_order 7 (automatic)": {"mumps_pivot_order": 7},
        "mumps_pivot_order 2 (AMF)": {"mumps_pivot_order": 2},
        "mumps_pivot_order 6 (QAMD)": {"mumps_pivot_order": 6},
        "min_refinement_steps 0": {"min_refinement_steps": 0},
        "constr_mult_init_max 0": {"constr_mult_init_max": 0},
    }
    pl.solve(warm=False)
    times: dict[str, list[float]] = {k: [] for k in cases}
    for _ in range(rounds):
        for k, opts in cases.items():
            sc.solver.options.clear()
            sc.solver.options.update({**base, **opts})
            _, _, cpu = _timed(lambda: pl.solve(warm=False))
            times[k].append(cpu)
    sc.solver.options.clear()
    sc.solver.options.update(base)
    for k, v in times.items():
        print(f"  {k:36s} cold min {min(v):5.2f} s cpu ({', '.join(f'{x:.2f}' for x in v)})")
    with tempfile.TemporaryDirectory() as cache:
        old = os.environ.get("WDPSS_OPT_CACHE")
        os.environ["WDPSS_OPT_CACHE"] = cache
        try:
            for _ in range(2):
                case(sc, "default form, shipped kernels")
                case(sc, "lean form, compiled kernels", lean=True, compile=True)
        finally:
            if old is None:
                os.environ.pop("WDPSS_OPT_CACHE")
            else:
                os.environ["WDPSS_OPT_CACHE"] = old


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fatrop", action="store_true", help="also fatrop vs IPOPT, 30 intervals")
    ap.add_argument("--variants", action="store_true", help="only IPOPT variants, lean form")
    args = ap.parse_args(argv)
    if args.variants:
        variants()
        return 0
    sc = load_scenario(ROOT / "problems" / "sweep_paper.toml")
    case(sc, "SX virtual machine", compile=False)
    case(sc, "shipped compiled kernels (default)")
    case(sc, "lean form, SX (no shipped kernels)", lean=True, compile=False)
    ipopt_split(load_scenario(ROOT / "problems" / "sweep_paper.toml"))
    if args.fatrop:
        s6 = sc.replace({"solver.tol": 1e-6})
        case(s6, "ipopt, 30 intervals", intervals=30)
        case(s6, "fatrop, 30 intervals (stage form)", intervals=30, solver="fatrop")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
