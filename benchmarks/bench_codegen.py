"""Generated C library: nanoseconds per call, beside the Python figures.

Generates the paper rig's C library into a temporary folder, builds it with the system compiler
(``-O2``), and compiles the timing harness ``bench_codegen.c`` against it. The harness also
times two alternatives for the tension solve on the same A and b, so that the choice of the
exact polygon solver is measured, not assumed:

* OSQP's generated code (``codegen(parameters='matrices', compile=False)``, built here with the
  system compiler): matrix and bound update, then ``osqp_solve``, warm-started;
* CasADi's ``qrqp`` active-set QP generated as C.

Python rows, same process, same poses: single calls of the CasADi functions, the batched call
per pose, ``wdpss_opt.tension`` (OSQP warm-started, polygon batched) and the paper's PD step as
``wdpss_opt.control.PaperPD`` computes it. Aims (issue 6): lengths + structure matrix <= 1 us,
PD step + tension solve <= 20 us.

Baselines (issue 7: "Python for generated C"): every row's ``ratio_to_baseline`` is the speed-up
over the Python per-pose call of the *same operation* (Python time / row time), listed in
``extra["baseline_of_row"]``: lengths + A, lengths and forward dynamics against their
``FastFunction`` call, every tension row against ``TensionSolver(solver="polygon").solve`` per
pose (same algorithm as the C solver, A and gravity included), the PD rows against the Python PD
step. The headline ``baseline`` row is the Python PD step.

MPC rows (issue 15). ``MPC QP H=10``: OSQP's generated solver against Python OSQP on the
same recorded update sequence, C and Python passes interleaved (see docs/codegen.md: timed
one after the other, a change of the shared machine's load looked like a difference of code).
``MPC step H=20``: the whole generated step (``wdpss_opt.codegen.mpc_step``, timed inside the
driver around each ``mpc_step`` call) against ``MPC.step`` in this process, on the same
measured states, each pass from a fresh reset: the paper sweep, 300 periods (quick: the home
hold, 20 periods, everything built at ``-O0`` so that the smoke test builds in seconds). Two
QP methods, each in C and in Python, the four passes interleaved: OSQP (ADMM) and the exact
Riccati + active-set solver (``MPC(qp="riccati")``, ``mpc_lqp.c``); the 0.3 ms aim of issue
15 is judged on the faster C row.

PD aim of issue 15 ("<= 1 us, 2.5 us today"), full run only: besides this run's wall time, the
library of the tree the issue was written against is generated from the git history and timed
alternately with today's by one driver (:mod:`benchmarks.pd_baseline`); the aim is judged at the
issue's speed, 2.5 us x today / baseline.

    python -m benchmarks.bench_codegen [--quick]
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from benchmarks.common import machine, scaled, timeit
from wdpss_opt import Robot
from wdpss_opt.codegen import DEFAULT_KP, DEFAULT_KV, build, generate
from wdpss_opt.tension.osqp_backend import new_osqp

ROOT = Path(__file__).resolve().parent.parent
GEOMETRY = ROOT / "problems" / "wdpss8_paper.toml"
HARNESS = Path(__file__).resolve().parent / "bench_codegen.c"
CFLAGS = ["-O2", "-std=c99"]


def _records(robot: Robot, n: int) -> np.ndarray:
    """X, w_ext, Xd, tau, X_ref, Xd_ref per record (38 numbers), in the feasible workspace."""
    rng = np.random.default_rng(6)
    X = robot.home + np.hstack(
        [rng.uniform(-0.1, 0.1, (n, 3)), np.deg2rad(rng.uniform(-30, 30, (n, 3)))]
    )
    w = np.hstack([rng.normal(0, 3.0, (n, 3)), rng.normal(0, 0.5, (n, 3))])
    Xd = rng.normal(0, 0.1, (n, 6))
    tau = rng.uniform(5, 100, (n, 8))
    X_ref = X + rng.normal(0, 0.01, (n, 6))
    Xd_ref = rng.normal(0, 0.1, (n, 6))
    return np.hstack([X, w, Xd, tau, X_ref, Xd_ref])


def _osqp_sources(robot: Robot, folder: Path) -> list[str]:
    """OSQP's generated tension QP (matrices as parameters); returns compiler arguments."""

    A = robot.structure_matrix(robot.home)
    b = -robot.gravity_wrench(robot.home)
    n = robot.n_wires
    # fixed pattern, as the harness fills it: per column the 6 rows of A, then the identity
    indices = np.concatenate([np.r_[np.arange(6), 6 + j] for j in range(n)])
    values = np.concatenate([np.r_[A[:, j], 1.0] for j in range(n)])
    Aq = sp.csc_matrix((values, indices, np.arange(0, 7 * n + 1, 7)), shape=(6 + n, n))
    lo, hi = robot.tension_min, robot.tension_max
    solver = new_osqp()  # the builtin algebra, as the generated code (no probing of others)
    solver.setup(
        sp.csc_matrix(np.eye(n)),
        -0.5 * (lo + hi),
        Aq,
        np.r_[b, lo],
        np.r_[b, hi],
        verbose=False,
        eps_abs=1e-7,
        eps_rel=1e-7,
        max_iter=10000,
        warm_starting=True,
        polishing=False,
    )
    solver.codegen(
        str(folder), parameters="matrices", prefix="tqp_", compile=False, force_rewrite=True
    )
    srcs = sorted(str(p) for p in (folder / "src").glob("*.c"))
    srcs += [str(p) for p in folder.glob("*workspace.c")]
    return [
        "-DWITH_OSQP",
        f"-I{folder}",
        f"-I{folder / 'inc' / 'public'}",
        f"-I{folder / 'inc' / 'private'}",
        *srcs,
    ]


def _qrqp_sources(robot: Robot, folder: Path) -> list[str]:
    import casadi as ca

    n = robot.n_wires
    qp = {"h": ca.Sparsity.dense(n, n), "a": ca.Sparsity.dense(6, n)}
    opts = {"print_iter": False, "print_header": False, "print_info": False, "error_on_fail": False}
    solver = ca.conic("tqp_qrqp", "qrqp", qp, opts)
    folder.mkdir(parents=True, exist_ok=True)
    cg = ca.CodeGenerator("tqp_qrqp.c", {"with_header": True})
    cg.add(solver)
    cg.generate(str(folder) + "/")
    return ["-DWITH_QRQP", f"-I{folder}", str(folder / "tqp_qrqp.c")]


def _run_harness(robot: Robot, data: np.ndarray, seconds: float) -> tuple[dict, list[str]]:
    skipped = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        lib = tmp / "wdpss"
        generate(robot, lib)
        build(lib, ("libwdpss.a",), cflags="-O2")
        extra = []
        for name, fn in (("osqp", _osqp_sources), ("qrqp", _qrqp_sources)):
            try:
                extra += fn(robot, tmp / name)
            except Exception as exc:  # noqa: BLE001 - reported as a skipped case
                skipped.append(f"{name} generated QP: {exc}")
        exe = tmp / "bench"
        cmd = [
            "cc",
            *CFLAGS,
            "-o",
            str(exe),
            str(HARNESS),
            f"-I{lib}",
            *extra,
            str(lib / "libwdpss.a"),
            "-lm",
        ]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            raise RuntimeError(f"compiling the harness failed:\n{proc.stderr}")
        (tmp / "data.bin").write_bytes(np.ascontiguousarray(data).tobytes())
        out = subprocess.run(
            [str(exe), str(tmp / "data.bin"), str(seconds)],
            capture_output=True,
            text=True,
            check=True,
        ).stdout
    values = {}
    for line in out.splitlines():
        key, *nums = line.split()
        values[key] = [float(x) for x in nums]
    return values, skipped


#: A loop calling ``wdpss_pd_step`` once per record of the benchmark's data file (the layout of
#: :func:`_records`), for callgrind (``--toggle-collect=wdpss_pd_step``).
_PD_COUNT_DRIVER = r"""
#include <stdio.h>
#include "wdpss.h"
int main(int argc, char **argv)
{
    static double d[1000 * 38];
    double zero[6] = {0.0}, tau[WDPSS_N_WIRES], sum = 0.0;
    int k, n;
    FILE *f = argc > 1 ? fopen(argv[1], "rb") : NULL;
    if (f == NULL) {
        return 2;
    }
    n = (int)(fread(d, sizeof(double), 1000 * 38, f) / 38);
    fclose(f);
    for (k = 0; k < n; ++k) {
        const double *r = d + 38 * k;
        wdpss_pd_step(r, r + 12, r + 26, r + 32, zero, tau, NULL, NULL, NULL);
        sum += tau[0];
    }
    printf("%d %.17g\n", n, sum);
    return 0;
}
"""


def pd_step_instructions(
    robot: Robot, data: np.ndarray, cflags: str = "-O2", lib: Path | None = None
) -> dict | None:
    """Instructions per ``wdpss_pd_step`` call counted by callgrind over the records ``data``
    (machine-independent, unlike wall times): the library generated for ``robot`` and built with
    ``cflags``, or the one already built in ``lib`` (its ``libwdpss.a``); None when valgrind is
    not installed. The command is in the result."""
    import shutil

    if shutil.which("valgrind") is None:
        return None
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        if lib is None:
            lib = tmp / "wdpss"
            generate(robot, lib)
            build(lib, ("libwdpss.a",), cflags=cflags)
        (tmp / "drv.c").write_text(_PD_COUNT_DRIVER)
        exe, rec = tmp / "drv", tmp / "data.bin"
        rec.write_bytes(np.ascontiguousarray(data[:1000]).tobytes())
        cc = ["cc", "-std=c99", *cflags.split(), "-o", str(exe), str(tmp / "drv.c"), f"-I{lib}"]
        subprocess.run([*cc, str(lib / "libwdpss.a"), "-lm"], check=True, capture_output=True)
        out = tmp / "callgrind.out"
        cmd = ["valgrind", "--tool=callgrind", "--toggle-collect=wdpss_pd_step"]
        cmd += [f"--callgrind-out-file={out}", str(exe), str(rec)]
        proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
        if proc.returncode != 0:  # e.g. an instruction valgrind does not know (-march=native)
            return {"cflags": cflags, "error": proc.stderr.strip().splitlines()[-1:]}
        total = next(
            int(line.split()[1])
            for line in out.read_text().splitlines()
            if line.startswith("summary:")
        )
    calls = min(len(data), 1000)
    return {
        "cflags": cflags,
        "instructions_per_step": total / calls,
        "calls": calls,
        "command": " ".join(cmd[:3]) + " <loop calling wdpss_pd_step on the records>",
    }


def _python_rows(robot: Robot, data: np.ndarray, repeats: int) -> dict:
    from wdpss_opt.control import min_norm_nullspace, paper_pd_function
    from wdpss_opt.evaluators import FastFunction
    from wdpss_opt.tension import TensionSolver, distribute_many

    n = len(data)
    X, w = data[:, :6], data[:, 6:12]
    Xd, tau, X_ref, Xd_ref = data[:, 12:18], data[:, 18:26], data[:, 26:32], data[:, 32:38]
    f_ls = robot.functions["lengths_and_structure"]
    f_l = robot.functions["lengths"]
    f_fd = robot.functions["forward_dynamics"]
    fast_ls, fast_l, fast_fd = FastFunction(f_ls), FastFunction(f_l), FastFunction(f_fd)
    ts = TensionSolver(robot, solver="osqp")
    ts_poly = TensionSolver(robot, solver="polygon")
    pd = FastFunction(paper_pd_function(robot, DEFAULT_KP, DEFAULT_KV, with_load=True))
    lo, hi = robot.tension_min, robot.tension_max
    zero = np.zeros(6)

    def pd_step(k):
        tau0, t_pred, JTf = pd(X[k], Xd[k], X_ref[k], Xd_ref[k], zero)
        N = np.linalg.svd(JTf.reshape(6, 8, order="F"))[2][6:].T
        return tau0 + min_norm_nullspace(N, lo - t_pred, hi - t_pred)[0]

    cases = {
        "Python lengths + A, Function call": lambda: [f_ls(x) for x in X],
        "Python lengths + A, FastFunction": lambda: [fast_ls(x) for x in X],
        "Python lengths + A, batched map": lambda: robot.call("lengths_and_structure", X),
        "Python lengths, FastFunction": lambda: [fast_l(x) for x in X],
        "Python forward dynamics, Function call": lambda: [
            f_fd(X[k], Xd[k], tau[k], w[k]) for k in range(n)
        ],
        "Python forward dynamics, FastFunction": lambda: [
            fast_fd(X[k], Xd[k], tau[k], w[k]) for k in range(n)
        ],
        "Python tension, polygon per pose": lambda: [ts_poly.solve(X[k], w[k]) for k in range(n)],
        "Python tension, OSQP warm-started": lambda: [ts.solve(X[k], w[k]) for k in range(n)],
        "Python tension, polygon batched": lambda: distribute_many(robot, X, w, solver="polygon"),
        "Python PD step (PaperPD way)": lambda: [pd_step(k) for k in range(n)],
    }
    return {name: scaled(timeit(fn, repeats), n / 1e9) for name, fn in cases.items()}


_C_ROWS = {
    "lengths_and_structure": "C lengths + A",
    "lengths": "C lengths",
    "forward_dynamics": "C forward dynamics",
    "box_qp": "C tension, polygon (A, b given)",
    "distribute": "C tension, distribute (A, gravity, polygon)",
    "osqp": "C tension, OSQP generated (A, b given)",
    "qrqp": "C tension, CasADi qrqp generated (A, b given)",
    "pd_law": "C PD law without v (tau0, t_pred)",
    "pd_step": "C PD step (law + exact v)",
}

_MPC = "MPC QP H=10 (paper sweep)"
_C_MPC = f"C {_MPC}, OSQP generated: update + solve"
_C_MPC_SOLVE = f"C {_MPC}, OSQP generated: solve only"
_PY_MPC = f"Python {_MPC}, OSQP: update + solve"
_PY_MPC_SOLVE = f"Python {_MPC}, OSQP: solve only"


def _mpc_sequence(n: int):
    """The MPC (H = 10) on the paper sweep, its solver made by a QPRecorder, stepped for n
    periods from t = 1 s with measured states 1 mm / 0.2 deg off the reference; returns the MPC,
    the recorder and ns per MPC.step (recording included)."""
    import time

    from wdpss_opt.codegen.mpc_qp import QPRecorder
    from wdpss_opt.control.mpc import MPC
    from wdpss_opt.studies import load_tracking

    setup = load_tracking(ROOT / "problems" / "track_paper.toml")
    opts = {k: v for k, v in setup.options["mpc"].items() if k != "horizon"}
    rec = QPRecorder()
    mpc = MPC(horizon=10, **opts, solver_factory=rec)
    dt = 1.0 / setup.rate
    mpc.reset(setup.plant, setup.reference, dt, setup.loads()[1])
    rng = np.random.default_rng(10)
    t0 = time.perf_counter()
    for k in range(n):
        t = 1.0 + k * dt
        X, Xd, _, _ = setup.reference.sample(t)
        noise = np.r_[rng.normal(0, 1e-3, 3), np.radians(rng.normal(0, 0.2, 3))]
        mpc.step(t, X + noise, Xd + np.r_[rng.normal(0, 1e-2, 3), rng.normal(0, 0.02, 3)])
    return mpc, rec, (time.perf_counter() - t0) / n * 1e9


def _stats(values: list[float]) -> dict:
    return {
        "median": float(np.median(values)),
        "min": float(min(values)),
        "max": float(max(values)),
        "repeats": len(values),
    }


def _python_mpc_passes(qp, rec, repeats: int) -> tuple[list[float], list[float], float]:
    """Python OSQP on the recorded sequence (same setup ``qp``, updates, warm starts,
    settings), per pass: ns per period spent in update + warm_start and in solve; total
    iterations of the last."""
    import time

    solver = new_osqp()  # the algebra of the generated C: builtin
    solver.setup(qp.P.copy(), qp.q, qp.A.copy(), qp.l, qp.u, **qp.settings)
    upd, sol, iters = [], [], 0.0
    for _ in range(repeats):
        tu = ts = 0
        iters = 0.0
        for s in rec.solves:
            kw = {"q": s.qp.q, "l": s.qp.l, "u": s.qp.u}
            if s.update_P:
                kw["Px"] = s.qp.P.data
            if s.update_A:
                kw["Ax"] = s.qp.A.data
            t0 = time.perf_counter_ns()
            solver.update(**kw)
            if s.warm_x is not None:
                solver.warm_start(x=s.warm_x, y=s.warm_y)
            t1 = time.perf_counter_ns()
            r = solver.solve(raise_error=False)
            t2 = time.perf_counter_ns()
            tu, ts, iters = tu + t1 - t0, ts + t2 - t1, iters + r.info.iter
        upd.append(tu / len(rec.solves))
        sol.append(ts / len(rec.solves))
    return upd, sol, iters


def _mpc_rows(quick: bool) -> tuple[dict, dict]:
    """C (generated, -O2) and Python OSQP on the same MPC QP sequence, ns per period."""
    from wdpss_opt.codegen.mpc_qp import driver_records, time_mpc_qp, write_mpc_qp

    n, repeats = (50, 3) if quick else (500, 7)
    mpc, rec, step_ns = _mpc_sequence(n)
    passes, py_upd, py_sol = [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        res = write_mpc_qp(mpc, Path(tmp) / "mpc_qp")
        build(res.folder, cflags="-O2")
        records = driver_records(rec.solves)
        # C and Python passes interleaved (C, Python, C, ...), each from a fresh solver: on a
        # shared machine the load changes within seconds, and timing all C passes before all
        # Python ones made a difference of load look like a difference of code.
        for _ in range(repeats):
            passes += time_mpc_qp(res.driver, records, 1)
            upd, sol, py_iters = _python_mpc_passes(mpc.qp_data(), rec, 1)
            py_upd += upd
            py_sol += sol
    c_all = [(p["update_ns"] + p["solve_ns"]) / p["records"] for p in passes]
    c_sol = [p["solve_ns"] / p["records"] for p in passes]
    rows = {
        _C_MPC: _stats(c_all),
        _C_MPC_SOLVE: _stats(c_sol),
        _PY_MPC: _stats([a + b for a, b in zip(py_upd, py_sol, strict=True)]),
        _PY_MPC_SOLVE: _stats(py_sol),
    }
    extra = {
        "periods": n,
        "variables": res.n,
        "constraints": res.m,
        "matrix_updates": int(sum(s.update_A for s in rec.solves)),
        "iterations_per_period_C": passes[-1]["iterations"] / n,
        "iterations_per_period_Python": py_iters / n,
        "python_mpc_step_ns": step_ns,
    }
    return rows, extra


_STEP = "MPC step H=20"
_C_STEP = f"C {_STEP}, generated (whole step)"
_PY_STEP = f"Python {_STEP}, MPC.step"
_C_STEP_LQP = f"C {_STEP}, generated, Riccati + active set"
_PY_STEP_LQP = f"Python {_STEP}, MPC.step, Riccati + active set"


def _step_setup(quick: bool):
    """The H = 20 MPC (the [mpc] options of track_paper.toml) reset on the paper sweep (full)
    or holding the home pose for 0.2 s (quick: a short reference table), and the measured
    states of the periods to time: from t = 1 s (quick: 0.02 s) on the reference, 1 mm /
    0.2 deg / 1 cm/s / 1 deg/s of noise. ``fresh(qp)``: a new reset MPC with that QP method."""
    from wdpss_opt.control import SetPoint
    from wdpss_opt.control.mpc import MPC
    from wdpss_opt.studies import load_tracking

    setup = load_tracking(ROOT / "problems" / "track_paper.toml")
    opts = {k: v for k, v in setup.options["mpc"].items() if k != "horizon"}
    dt = 1.0 / setup.rate
    ref = SetPoint(setup.plant.home, 0.2) if quick else setup.reference
    n, t0 = (20, 0.02) if quick else (300, 1.0)
    rng = np.random.default_rng(12)
    T = t0 + np.arange(n) * dt
    X, Xd = (np.array(a) for a in zip(*[ref.sample(t)[:2] for t in T], strict=True))
    X = X + np.hstack([rng.normal(0, 1e-3, (n, 3)), np.radians(rng.normal(0, 0.2, (n, 3)))])
    Xd = Xd + np.hstack([rng.normal(0, 1e-2, (n, 3)), np.radians(rng.normal(0, 1, (n, 3)))])

    def fresh(qp: str = "osqp"):
        mpc = MPC(horizon=20, **opts, qp=qp)
        mpc.reset(setup.plant, ref, dt)
        return mpc

    return fresh, T, X, Xd


def _build_steps(mpcs: dict, tmp: str, quick: bool) -> tuple[dict, tuple]:
    """Generate and build the C step of each MPC (``{qp: mpc}``). CasADi's Jacobian file is
    the same for all (same Functions): compiled once (at -O1 it takes minutes) and its object
    copied to the others, after checking the sources are identical."""
    import shutil

    from wdpss_opt.codegen.mpc_step import write_mpc_step

    # The quick form (a smoke test in the test suite) builds everything at -O0, in
    # seconds; the full form -O2, CasADi's Jacobian file -O1 (see the generated Makefile).
    flags = ("-O0", "MODEL_CFLAGS=-O0", "LIN_CFLAGS=-O0")
    if not quick:
        flags = ("-O2", "", "LIN_CFLAGS=-O1")
    results, first = {}, None
    for qp, mpc in mpcs.items():
        res = write_mpc_step(mpc, Path(tmp) / f"mpc_step_{qp}")
        if first is not None:
            src = first.folder / "mpc_step_lin.c"
            if src.read_bytes() == (res.folder / "mpc_step_lin.c").read_bytes():
                shutil.copy(first.folder / "mpc_step_lin.o", res.folder / "mpc_step_lin.o")
        build(res.folder, ("-j2", *filter(None, flags[1:]), "all"), cflags=flags[0])
        results[qp] = res
        first = first or res
    return results, flags


#: The C functions that solve the QP in each method's step (callgrind's --toggle-collect).
_QP_FUNCTIONS = {
    "osqp": ("osqp_solve", "osqp_update_data_vec", "osqp_update_data_mat", "osqp_warm_start"),
    "riccati": ("mpc_lqp_solve", "mpc_lqp_set_stages"),
}


def mpc_step_instructions(res, qp: str, T, X, Xd) -> dict | None:
    """Instructions per period counted by callgrind in the built driver of ``res`` over the
    records: the whole ``mpc_step`` and its QP part (the functions of ``_QP_FUNCTIONS``).
    None when valgrind is not installed."""
    import shutil

    from wdpss_opt.codegen.mpc_step import _records

    if shutil.which("valgrind") is None:
        return None
    data = _records(T, X, Xd).tobytes()
    counts = {}
    with tempfile.TemporaryDirectory() as tmp:
        for part, funcs in (("step", ("mpc_step",)), ("qp", _QP_FUNCTIONS[qp])):
            out = Path(tmp) / f"callgrind.{part}"
            cmd = ["valgrind", "--tool=callgrind", *(f"--toggle-collect={f}" for f in funcs)]
            cmd += [f"--callgrind-out-file={out}", str(res.driver), str(res.table)]
            proc = subprocess.run(cmd, input=data, capture_output=True, check=False)
            if proc.returncode != 0:
                return {"error": proc.stderr.decode(errors="replace").strip().splitlines()[-1:]}
            total = next(
                int(line.split()[1])
                for line in out.read_text().splitlines()
                if line.startswith("summary:")
            )
            counts[part] = total / len(T)
    return {
        "instructions_per_period": counts["step"],
        "qp_instructions_per_period": counts["qp"],
        "periods": len(T),
        "command": "valgrind --tool=callgrind --toggle-collect=mpc_step mpc_step_driver "
        "reference.bin < records (and --toggle-collect=" + ",".join(_QP_FUNCTIONS[qp]) + ")",
    }


def _mpc_step_rows(quick: bool) -> tuple[dict, dict]:
    """The whole MPC step at H = 20, QP by OSQP and by the Riccati + active-set solver:
    generated C (driver, the step timed inside C) against MPC.step in this process, on the
    same measured states from a fresh reset each pass; the four passes interleaved."""
    import time

    from wdpss_opt.codegen.mpc_step import run_mpc_step

    fresh, T, X, Xd = _step_setup(quick)
    repeats = 2 if quick else 5
    methods = ("osqp", "riccati")
    first = {qp: fresh(qp) for qp in methods}
    c_med = {qp: [] for qp in methods}
    py_med = {qp: [] for qp in methods}
    c_iter, taus, runs = {}, {}, {}
    with tempfile.TemporaryDirectory() as tmp:
        res, flags = _build_steps(first, tmp, quick)
        for r in range(repeats):  # interleaved: C passes, then Python passes
            for qp in methods:
                run = run_mpc_step(res[qp], T, X, Xd)
                c_med[qp].append(float(np.median(run.step_ns)))
                c_iter[qp] = float(run.iterations.mean())
                runs[qp] = run
            for qp in methods:
                m = first[qp] if r == 0 else fresh(qp)
                per, out = [], []
                for k in range(len(T)):
                    t0 = time.perf_counter_ns()
                    out.append(m.step(T[k], X[k], Xd[k]))
                    per.append(time.perf_counter_ns() - t0)
                py_med[qp].append(float(np.median(per)))
                taus[qp] = np.array(out)
        counted = (
            {}
            if quick
            else {qp: mpc_step_instructions(res[qp], qp, T[:60], X[:60], Xd[:60]) for qp in methods}
        )
    rows = {
        _C_STEP: _stats(c_med["osqp"]),
        _C_STEP_LQP: _stats(c_med["riccati"]),
        _PY_STEP: _stats(py_med["osqp"]),
        _PY_STEP_LQP: _stats(py_med["riccati"]),
    }
    extra = {
        "periods": len(T),
        "reference": "home hold 0.2 s (quick)" if quick else "paper sweep",
        "iterations_per_period": c_iter["osqp"],
        "riccati_passes_per_period": c_iter["riccati"],
        "max_force_difference_N": float(np.abs(runs["osqp"].tau - taus["osqp"]).max()),
        "riccati_max_force_difference_N": float(
            np.abs(runs["riccati"].tau - taus["riccati"]).max()
        ),
        "riccati_vs_osqp_force_difference_N": float(
            np.abs(runs["riccati"].tau - runs["osqp"].tau).max()
        ),
        "cflags": " ".join(filter(None, flags)),
        "callgrind_60_periods": counted,
    }
    return rows, extra


_PY_LS = "Python lengths + A, FastFunction"
_PY_FD = "Python forward dynamics, FastFunction"
_PY_TENSION = "Python tension, polygon per pose"
_PY_PD = "Python PD step (PaperPD way)"


def _baseline_of(label: str) -> str:
    """The Python row of the same operation, per pose (see the module docstring)."""
    if _MPC in label:
        return _PY_MPC_SOLVE if "solve only" in label else _PY_MPC
    if _STEP in label:
        return _PY_STEP_LQP if "Riccati" in label else _PY_STEP
    if "lengths + A" in label:
        return _PY_LS
    if "lengths" in label:
        return "Python lengths, FastFunction"
    if "forward dynamics" in label:
        return _PY_FD
    if "tension" in label:
        return _PY_TENSION
    return _PY_PD


#: The row of the library issue 15 timed at 2.5 us (benchmarks.pd_baseline).
_PD_BASE = "C PD step, the library issue 15 was set on"


def _pd_baseline_rows(quick: bool, skipped: list) -> tuple[dict, dict | None]:
    """The PD step of the tree issue 15 was written against, timed alternately with today's by
    one driver (:func:`benchmarks.pd_baseline.compare`): its row and the comparison; nothing in
    the quick run (left out, as rockit is: it builds a second library from the git history) or
    where the baseline cannot be made (the reason goes to ``skipped``)."""
    from benchmarks.pd_baseline import BaselineUnavailable, compare

    if quick:
        return {}, None
    try:
        res = compare(rounds=3)
    except BaselineUnavailable as exc:
        skipped.append(f"{_PD_BASE}: {exc}")
        return {}, None
    med, lo = res["baseline_ns"], res["baseline_fastest_ns"]
    return {_PD_BASE: {"median": med, "min": lo, "max": med, "repeats": 3}}, res


def _pd_issue_aim(res: dict | None) -> dict:
    """Issue 15's PD aim as a ratio to its own baseline (see benchmarks.pd_baseline)."""
    if res is None:
        return {}
    return {
        "C PD step <= 1 us at the issue's speed (2.5 us x today / baseline, same run)": {
            "target": 1.0,
            "value": res["at_issue_speed_us"],
            "met": res["met"],
        }
    }


def run(quick: bool = False) -> dict:
    robot = Robot.from_file(GEOMETRY)
    n = 200 if quick else 1000
    data = _records(robot, n)
    values, skipped = _run_harness(robot, data, 0.02 if quick else 0.2)
    rows = {}
    for key, label in _C_ROWS.items():
        if key + "_ns" in values:
            med, lo, hi = values[key + "_ns"]
            rows[label] = {"median": med, "min": lo, "max": hi, "repeats": 3}
    rows.update(_python_rows(robot, data, 2 if quick else 5))
    mpc_rows, mpc_extra = _mpc_rows(quick)
    rows.update(mpc_rows)
    step_rows, step_extra = _mpc_step_rows(quick)
    rows.update(step_rows)
    pd_rows, pd_base = _pd_baseline_rows(quick, skipped)
    rows.update(pd_rows)
    baseline = _PY_PD
    baseline_of_row = {label: _baseline_of(label) for label in rows}
    for label, r in rows.items():
        r["ratio_to_baseline"] = rows[baseline_of_row[label]]["median"] / r["median"]
    ls = rows["C lengths + A"]["median"] / 1e3
    step = (
        rows["C PD step (law + exact v)"]["median"]
        + rows["C tension, distribute (A, gravity, polygon)"]["median"]
    ) / 1e3
    # the aim is met by the faster of the two C steps (OSQP, Riccati + active set)
    mpc_step_ms = min(rows[_C_STEP]["median"], rows[_C_STEP_LQP]["median"]) / 1e6
    pd_us = rows["C PD step (law + exact v)"]["median"] / 1e3
    pd_count = {f: pd_step_instructions(robot, data, f) for f in ("-O2", "-O2 -march=x86-64-v3")}
    accuracy = {
        k: values[k][0]
        for k in ("osqp_maxdiff", "osqp_fail", "qrqp_maxdiff", "qrqp_fail")
        if k in values
    }
    return {
        "name": "codegen",
        "title": f"Generated C library vs Python (ratio: speed-up over the Python call of the "
        f"same operation), paper rig, {n} poses",
        "machine": machine(),
        "unit": "ns per call",
        "rows": rows,
        "baseline": baseline,
        "aims": {
            "C lengths + structure matrix <= 1 us": {
                "target": 1.0,
                "value": ls,
                "met": bool(ls <= 1.0),
            },
            "C PD step + tension solve <= 20 us": {
                "target": 20.0,
                "value": step,
                "met": bool(step <= 20.0),
            },
            "C MPC step H=20 <= 0.3 ms (issue 15; the faster QP method)": {
                "target": 0.3,
                "value": mpc_step_ms,
                "met": bool(mpc_step_ms <= 0.3),
            },
            "C PD step (law + exact v) <= 1 us (issue 15), this run's wall time": {
                "target": 1.0,
                "value": pd_us,
                "met": bool(pd_us <= 1.0),
            },
            **_pd_issue_aim(pd_base),
        },
        "extra": {
            "baseline_of_row": baseline_of_row,
            "feasible_records": values.get("feasible", [0])[0],
            "alternatives_vs_polygon_N": accuracy,
            "speedup_vs_python": {
                "lengths + A (FastFunction)": rows[_PY_LS]["median"]
                / rows["C lengths + A"]["median"],
                "tension (polygon per pose)": rows[_PY_TENSION]["median"]
                / rows["C tension, distribute (A, gravity, polygon)"]["median"],
                "tension (OSQP warm)": rows["Python tension, OSQP warm-started"]["median"]
                / rows["C tension, distribute (A, gravity, polygon)"]["median"],
                "PD step": rows[baseline]["median"] / rows["C PD step (law + exact v)"]["median"],
            },
            "cflags": " ".join(CFLAGS),
            "pd_step_instructions": pd_count,
            "pd_step_vs_issue15_baseline": pd_base,
            "mpc_qp": mpc_extra,
            "mpc_step": step_extra,
        },
        "skipped": skipped,
    }


def main(argv: list[str]) -> None:
    res = run(quick="--quick" in argv)
    m = res["machine"]
    print(f"{res['title']} ({m['cpu']}, {m['cores']} cores)")
    print(f"{'':<52}{'median ns':>12}{'min':>12}{'max':>12}{'speed-up':>10}  vs")
    for name, r in res["rows"].items():
        print(
            f"{name:<52}{r['median']:>12.1f}{r['min']:>12.1f}{r['max']:>12.1f}"
            f"{r['ratio_to_baseline']:>9.1f}x  {res['extra']['baseline_of_row'][name]}"
        )
    for name, aim in res["aims"].items():
        unit = "ms" if "ms" in name else "us"
        print(f"aim {name}: {aim['value']:.3f} {unit}, {'met' if aim['met'] else 'NOT met'}")
    print("alternatives vs the exact polygon solver:", res["extra"]["alternatives_vs_polygon_N"])
    print(
        "speed-up of C over Python:",
        {k: round(v, 1) for k, v in res["extra"]["speedup_vs_python"].items()},
    )
    for flags, count in res["extra"]["pd_step_instructions"].items():
        print(f"PD step instructions (callgrind, {flags}):", count)
    print("MPC QP (C and Python OSQP, same sequence):", res["extra"]["mpc_qp"])
    print("MPC step (C and Python, same states):", res["extra"]["mpc_step"])
    for case in res["skipped"]:
        print("skipped:", case)


if __name__ == "__main__":
    main(sys.argv[1:])
