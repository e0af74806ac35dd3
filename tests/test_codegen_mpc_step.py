"""The whole MPC step in C (wdpss_opt.codegen.mpc_step) = the Python MPC, closed loop.

The MPC (H = 10, the ``[mpc]`` options of ``problems/track_paper.toml``) tracks the paper's
sweep on the paper rig; the run starts 1 cm / 1 deg off the reference and lasts 0.3 s. The
Python MPC runs the loop against the Python plant (``wdpss_opt.sim.simulate``); the C step,
generated from an MPC reset the same way, runs the same loop through the driver's pipe
(:class:`CMpcController`), and replays the Python run's measurements in one batch. The forces
must agree to 1e-8 N in every period. The fallback (OSQP stopped after one iteration: last
iterate projected on the tension limits) is compared with a Python MPC with ``max_iter=1``. The
folder is generated and built once per module (``-O2``; CasADi's Jacobians at ``-O0``, see the
Makefile).
"""

from __future__ import annotations

import shutil
import subprocess
from types import SimpleNamespace

import numpy as np
import pytest
from conftest import PROBLEMS

from wdpss_opt.codegen import build
from wdpss_opt.codegen.mpc_step import (
    CMpcController,
    run_mpc_step,
    simulate_mpc_step,
    write_mpc_step,
)
from wdpss_opt.control.mpc import MPC
from wdpss_opt.errors import InputError
from wdpss_opt.signals import ControllerStatus
from wdpss_opt.studies.tracking import run

pytestmark = pytest.mark.skipif(
    shutil.which("cc") is None or shutil.which("make") is None,
    reason="the generated MPC step needs a C compiler (cc) and make on PATH",
)

H = 10
DURATION = 0.3
OFFSET = np.r_[0.01, -0.01, 0.005, np.radians([1.0, -1.0, 0.5])]
TOL = 1e-8  # N


class Recorder:
    """A controller that forwards to ``inner`` and records what it saw and returned."""

    def __init__(self, inner):
        self.inner, self.name, self.rows = inner, inner.name, []

    def reset(self, *args, **kw):
        self.inner.reset(*args, **kw)

    def step(self, t, X, Xd):
        tau = self.inner.step(t, X, Xd)
        self.rows.append((t, np.array(X), np.array(Xd), np.array(tau), self.inner.status))
        return tau

    @property
    def status(self):
        return self.inner.status

    def arrays(self):
        t, X, Xd, tau, st = zip(*self.rows, strict=True)
        return np.array(t), np.array(X), np.array(Xd), np.array(tau), list(st)


def _run(setup, ctrl):
    X0 = setup.reference.sample(0.0)[0] + OFFSET
    return run(setup, ctrl, duration=DURATION, X0=X0, Xd0=np.zeros(6), clearances=False)


@pytest.fixture(scope="module")
def gen(tmp_path_factory):
    from wdpss_opt.studies import load_tracking

    setup = load_tracking(PROBLEMS / "track_paper.toml")
    opts = {k: v for k, v in setup.options["mpc"].items() if k != "horizon"}
    mpc = MPC(horizon=H, **opts)
    py = Recorder(mpc)
    sim_py = _run(setup, py)  # resets the MPC with the controller model, reference and rate
    folder = tmp_path_factory.mktemp("mpcstep") / "mpc_step"
    res = write_mpc_step(mpc, folder)  # from the MPC's state at reset (qp_data, table)
    log = build(folder, ("-j2", "all", "mpc_step_driver_malloc"))
    return SimpleNamespace(
        setup=setup, opts=opts, mpc=mpc, py=py, sim_py=sim_py, res=res, log=log, folder=folder
    )


def test_build_is_clean_and_files_are_there(gen):
    assert gen.log.warnings == []
    for name in (
        "mpc_step.c",
        "mpc_step.h",
        "mpc_step_lin.c",
        "mpc_step_model.c",
        "mpc_step_driver.c",
        "reference.bin",
        "osqp/wdpss_mpc_workspace.c",
    ):
        assert (gen.folder / name).is_file(), name
    assert gen.res.n_grid * (12 + 8 + 6) * 8 == (gen.folder / "reference.bin").stat().st_size
    strict = ["-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Wshadow", "-Werror", "-fsyntax-only"]
    inc = ["-I.", "-Iosqp", "-Iosqp/inc/public", "-Iosqp/inc/private"]
    for name in ("mpc_step.c", "mpc_step_driver.c", "mpc_step_data.c"):
        subprocess.run(["cc", *strict, *inc, name], cwd=gen.folder, check=True)


def test_closed_loop_through_the_pipe_matches_python(gen):
    c = CMpcController(gen.res)
    try:
        sim_c = _run(gen.setup, c)
    finally:
        c.close()
    assert c._proc is None
    assert sim_c.info["stop_reason"] == "complete"
    assert sim_c.tau.shape == gen.sim_py.tau.shape
    diff = np.abs(sim_c.tau - gen.sim_py.tau).max()
    assert diff < TOL, diff
    assert np.abs(sim_c.X - gen.sim_py.X).max() < 1e-10
    assert list(sim_c.status) == list(gen.sim_py.status)
    assert len(c.step_ns) == len(sim_c.t)


def test_simulate_mpc_step_runs_the_tracking_problem(gen):
    X0 = gen.setup.reference.sample(0.0)[0] + OFFSET
    sim_c = simulate_mpc_step(gen.res, gen.setup, 0.05, X0=X0, Xd0=np.zeros(6), clearances=False)
    assert np.abs(sim_c.tau - gen.sim_py.tau[: len(sim_c.t)]).max() < TOL


def test_replay_of_the_python_run_matches(gen):
    t, X, Xd, tau, status = gen.py.arrays()
    run = run_mpc_step(gen.res, t, X, Xd)
    assert np.abs(run.tau - tau).max() < TOL
    assert np.all(run.rc == 0) and all(s is ControllerStatus.OK for s in status)
    # refresh periods as Python's qp_updates says: the first step, then every lin_every
    j = run.grid_index
    assert run.refreshed[0] == 1
    assert np.array_equal(np.nonzero(run.refreshed)[0], np.nonzero(j % gen.mpc.lin_every == 0)[0])


def test_fallback_when_the_qp_is_not_solved(gen):
    """OSQP stopped after one iteration: the last iterate projected on the exact tension
    limits, in C as in Python (MPC with max_iter=1). The times jump back (a refresh) and run
    past the reference's end (the grid index held at its last window); one measured yaw is
    off by a whole turn (the error wraps it)."""
    setup = gen.setup
    mpc = MPC(horizon=H, **gen.opts, max_iter=1)
    mpc.reset(setup.controller_model(), setup.reference, 1.0 / setup.rate)
    rng = np.random.default_rng(3)
    dur = setup.reference.duration
    T = np.r_[
        2.0 + np.arange(14) * 1e-3, 1.5 + np.arange(8) * 1e-3, dur + 0.01 + np.arange(8) * 1e-3
    ]
    Xs, Xds, taus, st = [], [], [], []
    for k, t in enumerate(T):
        X, Xd, _, _ = setup.reference.sample(min(t, dur))
        X = X + np.r_[rng.normal(0, 5e-3, 3), np.radians(rng.normal(0, 3, 3))]
        X[5] += 2 * np.pi if k == 5 else 0.0
        Xd = Xd + np.r_[rng.normal(0, 5e-2, 3), np.radians(rng.normal(0, 10, 3))]
        taus.append(mpc.step(t, X, Xd))
        st.append(mpc.status)
        Xs.append(X)
        Xds.append(Xd)
    run = run_mpc_step(gen.res, T, np.array(Xs), np.array(Xds), max_iter=1)
    assert all(s is ControllerStatus.QP_NOT_SOLVED for s in st)
    assert np.all(run.rc == 1)  # MPC_STEP_QP_NOT_SOLVED
    assert np.all(run.iterations == 1)
    assert np.abs(run.tau - np.array(taus)).max() < TOL
    # the projection was needed somewhere, and the limits hold at the measured states
    lo = gen.mpc.model.tension_min + gen.mpc.margin
    hi = gen.mpc.model.tension_max - gen.mpc.margin
    zero = np.zeros(6)
    t_c = np.array(
        [mpc._eval(x, xd, u, zero)[1] for x, xd, u in zip(Xs, Xds, run.tau, strict=True)]
    )
    assert np.all(t_c >= lo - 1e-6) and np.all(t_c <= hi + 1e-6)
    K = mpc._U.shape[0]
    u_ref = np.array([mpc._U[min(int(round(t / mpc.dt)), K - H - 1)] for t in T])
    assert run.grid_index[-1] == K - H - 1 and np.all(run.refreshed[[0, 14]] == 1)
    assert np.any(np.abs(run.tau - u_ref).max(axis=1) > 0)


def test_bad_input_names_the_field(gen):
    t, X, Xd, _, _ = gen.py.arrays()
    t, X, Xd = t[:3].copy(), X[:3].copy(), Xd[:3].copy()
    Xd[1, 4] = np.nan
    with pytest.raises(InputError, match="record 1: Xd"):
        run_mpc_step(gen.res, t, X, Xd)
    raw = run_mpc_step(gen.res, t, X, Xd, check=False)
    assert raw.rc.tolist() == [0, -1, 0] and raw.bad_field[1] == 3  # MPC_STEP_FIELD_XD
    t[2] = -1.0
    with pytest.raises(InputError, match="record 2: t"):
        run_mpc_step(gen.res, t, X, np.nan_to_num(Xd))
    with pytest.raises(InputError, match="X must have shape"):
        run_mpc_step(gen.res, t, X[:, :5], Xd)
    w = np.zeros((3, 6))
    w[0, 0] = np.inf
    with pytest.raises(InputError, match="record 0: w"):
        run_mpc_step(gen.res, t[:2], X[:2], Xd[:2], w[:2])


def _counted_run(g, self_test: bool) -> str:
    """The malloc-counting driver of ``g`` on its first 40 measured states (and the counter's
    self-test record, one malloc and one free, when ``self_test``): what it reports."""
    t, X, Xd, _, _ = g.py.arrays()
    rec = np.hstack([t[:40, None], X[:40], Xd[:40], np.zeros((40, 6))])
    if self_test:
        rec = np.vstack([rec, np.r_[-1e300, np.zeros(18)]])
    proc = subprocess.run(
        [str(g.folder / "mpc_step_driver_malloc"), str(g.res.table)],
        input=rec.tobytes(),
        capture_output=True,
        check=True,
    )
    return proc.stderr.decode().strip()


def test_no_allocation_in_the_step(gen):
    assert _counted_run(gen, self_test=True) == "records 41 allocations 2"
    out = subprocess.run(
        ["nm", "-u", str(gen.folder / "libmpcstep.a")], capture_output=True, text=True
    ).stdout
    assert not {"malloc", "calloc", "realloc", "free"} & set(out.split())


def test_deterministic_and_bad_table(gen, tmp_path):
    res2 = write_mpc_step(gen.mpc, tmp_path / "again")
    for name in gen.res.files:
        assert (tmp_path / "again" / name).read_bytes() == (gen.folder / name).read_bytes(), name
    (tmp_path / "short.bin").write_bytes(b"\0" * 80)
    proc = subprocess.run(
        [str(gen.res.driver), str(tmp_path / "short.bin")], capture_output=True, text=True
    )
    assert proc.returncode == 2 and "is not a reference table" in proc.stderr
    assert res2.n_grid == gen.res.n_grid


def test_cli_refuses_a_tracking_problem_of_another_rig(tmp_path, capsys):
    from conftest import LITERAL

    from wdpss_opt.cli import main

    out = tmp_path / "x"
    args = ["codegen", str(LITERAL), "-o", str(out), "--mpc-step"]
    assert main([*args, str(PROBLEMS / "track_paper.toml")]) == 2
    assert "controller model is not the rig" in capsys.readouterr().err
    assert not out.exists()  # refused before anything was written


# ---------------------------------------------------------------------- qp="riccati" (mpc_lqp.c)
TIGHT = 53.0  # N of margin: limits 54 / 147 N, the reference's wire 1 at 54.4 N: rows active


class ActiveRecorder(Recorder):
    """A Recorder that also keeps, per period, the number of tension rows in the MPC's
    working set at its optimum and its Riccati passes."""

    def step(self, t, X, Xd):
        tau = super().step(t, X, Xd)
        self.active = [*getattr(self, "active", []), int(np.count_nonzero(self.inner._ws))]
        return tau


@pytest.fixture(scope="module")
def gen_lqp(tmp_path_factory, gen):
    """The step generated from a Riccati MPC (same options, tension margin TIGHT) after its
    Python closed loop; built once."""
    opts = {k: v for k, v in gen.opts.items() if k != "margin"}
    mpc = MPC(horizon=H, **opts, margin=TIGHT, qp="riccati")
    py = ActiveRecorder(mpc)
    sim_py = _run(gen.setup, py)
    folder = tmp_path_factory.mktemp("mpclqp") / "mpc_step"
    res = write_mpc_step(mpc, folder)
    # CasADi's Jacobian file is the OSQP step's (same Functions): reuse its object
    lin = "mpc_step_lin.c"
    assert (folder / lin).read_bytes() == (gen.folder / lin).read_bytes()
    shutil.copy(gen.folder / "mpc_step_lin.o", folder / "mpc_step_lin.o")
    log = build(folder, ("-j2", "all", "mpc_step_driver_malloc"))
    return SimpleNamespace(
        mpc=mpc, opts=opts, py=py, sim_py=sim_py, res=res, log=log, folder=folder
    )


def test_riccati_step_has_no_osqp_and_builds_clean(gen_lqp):
    names = set(gen_lqp.res.files)
    assert {"mpc_lqp.c", "mpc_lqp.h"} <= names
    assert not any(n.startswith("osqp/") for n in names)
    assert gen_lqp.log.warnings == []
    strict = ["-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Wshadow", "-Werror", "-fsyntax-only"]
    for name in ("mpc_step.c", "mpc_lqp.c", "mpc_step_driver.c"):
        subprocess.run(["cc", *strict, "-I.", name], cwd=gen_lqp.folder, check=True)
    out = subprocess.run(
        ["nm", str(gen_lqp.folder / "libmpcstep.a")], capture_output=True, text=True
    ).stdout
    assert "osqp_solve" not in out and "mpc_lqp_solve" in out


def test_riccati_closed_loop_matches_python_with_active_limits(gen_lqp, gen):
    """The C step (mpc_lqp.c) closes the loop through the pipe: forces = the Python Riccati
    MPC's to 1e-8 N every period, with tension rows active at the optimum in some periods
    (and none in others), and the OSQP MPC at the same margin agrees to its tolerance."""
    active = np.array(gen_lqp.py.active)
    assert 20 <= np.count_nonzero(active) <= len(active) - 20, np.count_nonzero(active)
    c = CMpcController(gen_lqp.res)
    try:
        sim_c = _run(gen.setup, c)
    finally:
        c.close()
    assert sim_c.info["stop_reason"] == "complete"
    diff = np.abs(sim_c.tau - gen_lqp.sim_py.tau).max()
    assert diff < TOL, diff
    assert list(sim_c.status) == list(gen_lqp.sim_py.status)
    assert np.all(sim_c.status == ControllerStatus.OK.value)
    t, X, Xd, tau, _ = gen_lqp.py.arrays()
    run = run_mpc_step(gen_lqp.res, t, X, Xd)
    assert np.abs(run.tau - tau).max() < TOL
    assert np.all(run.qp_status == 1) and run.iterations.max() >= 2
    # the same QPs by OSQP (eps 1e-4): equal to a few 1e-3 N
    osqp_mpc = MPC(horizon=H, **gen_lqp.opts, margin=TIGHT)
    osqp_mpc.reset(gen.setup.controller_model(), gen.setup.reference, 1.0 / gen.setup.rate)
    tau_o = np.array([osqp_mpc.step(*a) for a in zip(t, X, Xd, strict=True)])
    assert np.abs(tau_o - tau).max() < 0.05, np.abs(tau_o - tau).max()


def test_riccati_fallback_when_the_cap_is_hit(gen_lqp, gen):
    """A cap of one Riccati pass on perturbed states with active rows: the last iterate
    projected on the tension limits, in C (driver -n 1) as in Python (max_iter=1)."""
    setup = gen.setup
    mpc = MPC(horizon=H, **gen_lqp.opts, margin=TIGHT, qp="riccati", max_iter=1)
    mpc.reset(setup.controller_model(), setup.reference, 1.0 / setup.rate)
    rng = np.random.default_rng(3)
    T = 0.5 + np.arange(12) * 1e-3
    Xs, Xds, taus, st = [], [], [], []
    for t in T:
        X, Xd, _, _ = setup.reference.sample(t)
        X = X + np.r_[rng.normal(0, 1e-2, 3), rng.normal(0, 3e-2, 3)]
        taus.append(mpc.step(t, X, Xd))
        st.append(mpc.status)
        Xs.append(X)
        Xds.append(Xd)
    run = run_mpc_step(gen_lqp.res, T, np.array(Xs), np.array(Xds), max_iter=1)
    not_solved = np.array([s is ControllerStatus.QP_NOT_SOLVED for s in st])
    assert 0 < np.count_nonzero(not_solved) < len(T)
    assert np.array_equal(run.rc == 1, not_solved) and np.all(run.iterations == 1)
    assert np.abs(run.tau - np.array(taus)).max() < TOL
    lo, hi = mpc._lo, mpc._hi
    t_c = np.array(
        [mpc._eval(x, xd, u, np.zeros(6))[1] for x, xd, u in zip(Xs, Xds, run.tau, strict=True)]
    )
    assert np.all(t_c >= lo - 1e-6) and np.all(t_c <= hi + 1e-6)
    proc = subprocess.run(
        [str(gen_lqp.res.driver), "-e", "1e-6", str(gen_lqp.res.table)],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2 and "no tolerance" in proc.stderr


def test_riccati_step_does_not_allocate(gen_lqp):
    assert _counted_run(gen_lqp, self_test=False) == "records 40 allocations 0"


def test_riccati_constants_have_one_home(gen_lqp):
    """The MPC_LQP_* constants of mpc_lqp.c are written into mpc_step_config.h from
    wdpss_opt.control.lqp (equal to the Python values), and mpc_lqp.h has no literal."""
    import re

    from wdpss_opt.control import lqp

    cfg = (gen_lqp.folder / "mpc_step_config.h").read_text()
    found = dict(re.findall(r"#define (MPC_LQP_\w+) (\S+)", cfg))
    assert float(found["MPC_LQP_TU_COND_MAX"]) == lqp.TU_COND_MAX
    assert float(found["MPC_LQP_KKT_TOL"]) == lqp.KKT_TOL
    assert int(found["MPC_LQP_HISTORY"]) == lqp.HISTORY
    assert int(found["MPC_LQP_PDAS_PASSES"]) == lqp.PDAS_PASSES
    header = (gen_lqp.folder / "mpc_lqp.h").read_text()
    assert not re.search(r"#define MPC_LQP_(TU_COND_MAX|KKT_TOL|HISTORY|PDAS_PASSES)\b", header)


_STUB_LQP = r"""
#include "mpc_lqp.h"
int calls = 0; /* set_stages: 1st fails (singular Tu), then OK; solve: 1st not PD, then 1 */
static int solves = 0;
void mpc_lqp_reset(void) {}
int mpc_lqp_set_stages(const double *const lin[MPC_STEP_HORIZON])
{
    (void)lin;
    return ++calls == 1 ? MPC_LQP_SINGULAR_TU : 0;
}
int mpc_lqp_solve(const double *lb, const double *ub, int max_iter,
                  double du0[MPC_STEP_N_WIRES], int *iterations)
{
    int i;
    (void)lb; (void)ub; (void)max_iter;
    for (i = 0; i < MPC_STEP_N_WIRES; ++i) du0[i] = 0.0;
    *iterations = 3;
    return ++solves == 1 ? MPC_LQP_NOT_PD : 1;
}
"""
_STUB_MAIN = r"""
#include <stdio.h>
#include "mpc_step.h"
extern int calls;
static double table[MPC_STEP_N_GRID * MPC_STEP_REF_COLS];
int main(int argc, char **argv)
{
    FILE *f = fopen(argv[1], "rb");
    mpc_step_info info;
    double tau[MPC_STEP_N_WIRES], w[6] = {0};
    int i, rc;
    if (argc < 2 || f == NULL || fread(table, sizeof table, 1, f) != 1) return 3;
    fclose(f);
    if (mpc_step_init(table, MPC_STEP_N_GRID) != MPC_STEP_OK) return 4;
    for (i = 0; i < 3; ++i) {
        const double *row = table + i * MPC_STEP_REF_COLS;
        rc = mpc_step(i * mpc_step_dt, row, row + 6, w, tau, &info);
        printf("%d %d %d %d\n", rc, info.qp_status, info.refreshed, calls);
    }
    return 0;
}
"""


def test_riccati_step_passes_the_solver_codes_through(gen_lqp, tmp_path):
    """mpc_step.c with mpc_lqp replaced by a stub (set_stages fails once with a singular Tu,
    the first solve reports Huu not PD): the step returns MPC_STEP_EVAL_ERROR with the
    solver's own code in info.qp_status (-1, then -2), the failed refresh is retried on the
    next period (set_stages called again), then a normal step (not refreshed: lin_every)."""
    (tmp_path / "stub_lqp.c").write_text(_STUB_LQP)
    (tmp_path / "main.c").write_text(_STUB_MAIN)
    objs = [
        str(gen_lqp.folder / f"{n}.o")
        for n in ("mpc_step", "mpc_step_data", "mpc_step_model", "mpc_step_lin")
    ]
    cmd = ["cc", "-std=c99", "-Wall", "-Werror", f"-I{gen_lqp.folder}", "-o", "stub"]
    subprocess.run([*cmd, "main.c", "stub_lqp.c", *objs, "-lm"], cwd=tmp_path, check=True)
    out = subprocess.run(
        [str(tmp_path / "stub"), str(gen_lqp.res.table)], capture_output=True, text=True, check=True
    ).stdout.split("\n")
    rows = [list(map(int, line.split())) for line in out if line]
    assert rows[0] == [-2, -1, 0, 1]  # EVAL_ERROR, MPC_LQP_SINGULAR_TU, set_stages once
    assert rows[1] == [-2, -2, 0, 2]  # refresh retried (2nd call), solve: MPC_LQP_NOT_PD
    refreshed = int(gen_lqp.mpc.lin_every == 1)
    assert rows[2][0] in (0, 2) and rows[2][1:] == [1, refreshed, 2 + refreshed]
