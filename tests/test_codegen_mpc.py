"""The MPC's QP in C (OSQP's generated solver): C = Python OSQP = an independent solver.

The MPC (H = 10) tracks the paper's sweep on the paper rig as ``problems/track_paper.toml``
sets it up; it describes its QP (``MPC.qp_data()``, ``qp_updates``, ``last_update``), its solver
is made by a ``QPRecorder`` given to that one instance (``solver_factory``), and the controller is
stepped at 12 control periods with perturbed measured states. A second MPC, on the rig with a
25 N tension ceiling and a 5 cm / 10 deg initial error (as in tests/test_control.py), gives QPs
with many active tension limits; the solver generated for the sweep solves them too, after
updating all of P, A, q, l and u (one pattern, any values). The generated folder is built once
per module.
"""

from __future__ import annotations

import dataclasses
import math
import shutil
import subprocess
from types import SimpleNamespace

import numpy as np
import osqp
import pytest
import scipy.sparse as sp
from conftest import PAPER, PROBLEMS, clarabel_qp

from wdpss_opt import Robot
from wdpss_opt.codegen import CodegenError, build
from wdpss_opt.codegen.mpc_qp import (
    QPData,
    QPRecorder,
    driver_records,
    generate_mpc_qp,
    replay_python,
    run_mpc_qp,
    write_mpc_qp,
)
from wdpss_opt.control import SetPoint
from wdpss_opt.control.mpc import MPC
from wdpss_opt.errors import InputError
from wdpss_opt.tension.osqp_backend import new_osqp

qpsolvers = pytest.importorskip("qpsolvers")
pytestmark = pytest.mark.skipif(
    shutil.which("cc") is None or shutil.which("make") is None, reason="needs cc and make"
)

TIMES = (0.0, 0.001, 0.002, 0.003, 0.004, 0.005, 0.006, 3.0, 3.001, 6.0, 6.001, 9.5)
TIGHT = {"eps_abs": 1e-8, "eps_rel": 1e-8, "max_iter": 50000, "polishing": False}
SOLVED = 1  # OSQP_SOLVED


@pytest.fixture(scope="module")
def sweep():
    from wdpss_opt.studies import load_tracking

    setup = load_tracking(PROBLEMS / "track_paper.toml")
    opts = {k: v for k, v in setup.options["mpc"].items() if k != "horizon"}
    rec = QPRecorder()
    mpc = MPC(horizon=10, **opts, solver_factory=rec)
    mpc.reset(setup.plant, setup.reference, 1.0 / setup.rate, setup.loads()[1])
    rng = np.random.default_rng(6)
    deviations, taus, updates, current = [], [], [], []
    for t in TIMES:
        X, Xd, _, _ = setup.reference.sample(t)
        d = np.r_[
            rng.normal(0, 3e-3, 3),
            np.radians(rng.normal(0, 2, 3)),
            rng.normal(0, 2e-2, 3),
            np.radians(rng.normal(0, 5, 3)),
        ]
        taus.append(mpc.step(t, X + d[:6], Xd + d[6:]))
        deviations.append(d)
        updates.append(mpc.last_update)
        current.append(mpc.qp_data(current=True))
    return SimpleNamespace(
        setup=setup,
        opts=opts,
        mpc=mpc,
        rec=rec,
        deviations=np.array(deviations),
        taus=np.array(taus),
        updates=updates,
        current=current,
    )


@pytest.fixture(scope="module")
def ceiling(robot):
    """QPs with active tension limits: 25 N ceiling, large initial error."""
    r25 = Robot(dataclasses.replace(robot.geometry, tension_max=np.full(8, 25.0)))
    rec = QPRecorder()
    mpc = MPC(horizon=10, q=(1e4, 1e4, 1.0, 1.0), margin=0.5, solver_factory=rec)
    mpc.reset(r25, SetPoint(r25.home, 0.5), 1e-3)
    for k, z in enumerate((0.05, 0.045, 0.04, 0.02, 0.01)):
        X = r25.home + np.r_[0.0, 0.0, z, 0.0, math.radians(200 * z), 0.0]
        mpc.step(k * 1e-3, X, np.r_[0.0, 0.0, -0.1 * k, 0.0, 0.0, 0.0])
    return [s.qp for s in rec.solves]


@pytest.fixture(scope="module")
def built(sweep, tmp_path_factory):
    folder = tmp_path_factory.mktemp("mpcqp") / "mpc_qp"
    res = write_mpc_qp(sweep.mpc, folder)
    log = build(folder, ("all", "mpc_qp_driver_malloc"))
    return SimpleNamespace(res=res, log=log, folder=folder)


def _independent(qp: QPData) -> np.ndarray:
    """Clarabel (interior point) on the same QP: equalities, then both sides of the rest."""
    return clarabel_qp(qp)


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.abs(a - b).max() / max(np.abs(b).max(), 1e-12))


# ------------------------------------------------------------------------------ the QP description
def _same_matrix(a: sp.csc_matrix, b: sp.csc_matrix) -> bool:
    return (
        a.shape == b.shape
        and np.array_equal(a.indptr, b.indptr)
        and np.array_equal(a.indices, b.indices)
        and np.array_equal(a.data, b.data)
    )


def test_the_mpc_describes_its_qp(sweep):
    """qp_data(): sizes, settings, layout; read-only; the QP at reset even after the steps (the
    solver's own matrix updates do not reach it); the recorder saw the same setup."""
    mpc, qp, rec = sweep.mpc, sweep.mpc.qp_data(), sweep.rec
    assert qp.horizon == 10 and qp.n_wires == 8 and qp.du0 == 12 * 11
    assert qp.n == 12 * 11 + 8 * 10 and qp.m == 12 + 12 * 10 + 8 * 10
    assert qp.settings["eps_abs"] == mpc.eps and qp.settings["max_iter"] == mpc.max_iter
    assert qp.settings["warm_starting"] and not qp.settings["polishing"]
    for a in (qp.q, qp.l, qp.u, qp.P.data, qp.A.data, qp.perm):
        assert not a.flags.writeable
    with pytest.raises(TypeError):
        qp.settings["eps_abs"] = 1.0
    assert sorted(qp.perm.tolist()) == list(range(qp.A.nnz))
    # P: the stage weights and the DARE terminal cost, upper triangle, symmetric as a whole
    assert sp.tril(qp.P, -1).nnz == 0
    np.testing.assert_array_equal(qp.P.diagonal()[12:24], mpc.qdiag)
    np.testing.assert_array_equal(qp.P.diagonal()[qp.du0 :], np.full(80, mpc.r))
    # at reset the first rows pin dx_0 = 0, the dynamics rows are equalities, tension rows ranges
    np.testing.assert_array_equal(qp.l[:12], 0.0)
    np.testing.assert_array_equal(qp.l[:132], qp.u[:132])
    assert np.all(qp.l[132:] < qp.u[132:]) and np.all(qp.q == 0)
    ref = mpc.qp_matrices()
    assert _same_matrix(qp.A, ref["A"]) and _same_matrix(qp.P, ref["P"])
    # what the recorder saw the solver set up with is the description, bit for bit
    assert _same_matrix(rec.setup.P, qp.P) and _same_matrix(rec.setup.A, qp.A)
    for k in "qlu":
        np.testing.assert_array_equal(getattr(rec.setup, k), getattr(qp, k))
    assert dict(rec.setup.settings) == dict(qp.settings)


def test_the_update_sequence_is_the_described_one(sweep):
    """Per step the solver got what ``last_update`` says, in the order ``qp_updates`` says; the
    recorded QP of each solve is ``qp_data(current=True)``; numbers as the maths says."""
    mpc, rec = sweep.mpc, sweep.rec
    rule = mpc.qp_updates
    assert rule.every_period == ("l", "u") and rule.on_refresh == ("Ax",)
    assert rule.fixed == ("P", "q") and rule.refresh_every == mpc.lin_every and rule.warm_start
    assert len(rec.solves) == len(TIMES)
    base, prev, j_last, refreshes = mpc.qp_data(), mpc.qp_data(), None, 0
    for s, upd, cur, d in zip(
        rec.solves, sweep.updates, sweep.current, sweep.deviations, strict=True
    ):
        qp = s.qp
        # the recorded QP = the MPC's own description of the QP after this step
        assert _same_matrix(qp.A, cur.A) and _same_matrix(qp.P, cur.P)
        for k in "qlu":
            np.testing.assert_array_equal(getattr(qp, k), getattr(cur, k))
        np.testing.assert_array_equal(qp.l, upd.l)
        np.testing.assert_array_equal(qp.u, upd.u)
        # refresh exactly when the rule says, with all of A's values
        j = upd.grid_index
        expect = j_last is None or not (0 <= j - j_last < rule.refresh_every)
        assert upd.refreshed == expect == s.update_A
        if upd.refreshed:
            np.testing.assert_array_equal(qp.A.data, upd.Ax)
            j_last = j
            refreshes += 1
        else:
            np.testing.assert_array_equal(qp.A.data, prev.A.data)
        assert upd.fields == (("l", "u", "Ax") if expect else ("l", "u"))
        # the warm start the MPC reports is the one the solver got
        if upd.warm_x is None:
            assert s.warm_x is None
        else:
            np.testing.assert_array_equal(s.warm_x, upd.warm_x)
            np.testing.assert_array_equal(s.warm_y, upd.warm_y)
        # the first 12 rows pin dx_0 to the measured deviation from the reference
        np.testing.assert_allclose(qp.l[:12], d, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(qp.u[:12], qp.l[:12])
        np.testing.assert_array_equal(qp.l[12:132], qp.u[12:132])  # dynamics: equalities
        assert np.all(qp.l[132:] < qp.u[132:])  # tension rows: ranges
        assert not s.update_P and np.array_equal(qp.P.data, base.P.data)
        np.testing.assert_array_equal(qp.q, base.q)
        # the recorded answer is OSQP's, to its tolerance (1e-4)
        r = qp.A @ s.x
        assert s.status_val == SOLVED
        assert np.all(r >= qp.l - 1e-3) and np.all(r <= qp.u + 1e-3)
        prev = qp
    assert refreshes >= 3  # the Jacobians were refreshed within the sample
    assert all(s.warm_x is not None for s in rec.solves[1:])  # warm-started from the shift


def test_recording_changes_nothing(sweep):
    """The same MPC with the default solver factory (new_osqp, no recorder) gives the same
    actuator forces bit for bit: the recorder only forwards."""
    setup = sweep.setup
    mpc = MPC(horizon=10, **sweep.opts)
    assert mpc.solver_factory is new_osqp
    mpc.reset(setup.plant, setup.reference, 1.0 / setup.rate, setup.loads()[1])
    taus = []
    for t, d in zip(TIMES, sweep.deviations, strict=True):
        X, Xd, _, _ = setup.reference.sample(t)
        taus.append(mpc.step(t, X + d[:6], Xd + d[6:]))
    np.testing.assert_array_equal(np.array(taus), sweep.taus)
    assert mpc.iterations == sweep.rec.solves[-1].iterations


# ------------------------------------------------------------------------------ the C solver
def test_build_is_warning_free(built, tmp_path):
    assert built.log.warnings == []
    for name in ("mpc_qp_driver", "mpc_qp_driver_malloc", "libmpcqp.a"):
        assert (built.folder / name).is_file()
    # our driver also with stricter flags, as an error
    cmd = ["cc", "-std=c99", "-O2", "-Wall", "-Wextra", "-Wshadow", "-Werror", "-c"]
    cmd += ["-Iosqp", "-Iosqp/inc/public", "-Iosqp/inc/private", "mpc_qp_driver.c"]
    cmd += ["-o", str(tmp_path / "d.o")]
    proc = subprocess.run(cmd, cwd=built.folder, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr


def test_c_matches_python_osqp_and_an_independent_solver(sweep, built, ceiling):
    """Tight eps 1e-8, no polish: C = Python OSQP to 1e-6, both = Clarabel to 1e-5, relative
    to the solution's largest entry; 12 sweep QPs, then 5 with active tension limits."""
    seq = list(sweep.rec.solves) + ceiling
    res = built.res
    out = run_mpc_qp(res.driver, driver_records(seq), res.n, res.m, eps=1e-8, max_iter=50000)
    xp, yp, status, iters = replay_python(sweep.mpc.qp_data(), seq, settings=TIGHT)
    assert np.all(out.exitflag == 0) and np.all(out.status_val == SOLVED)
    assert np.all(status == SOLVED)
    active = 0
    for k, s in enumerate(seq):
        qp = s if isinstance(s, QPData) else s.qp
        xi = _independent(qp)
        assert _rel(out.x[k], xp[k]) <= 1e-6, k
        assert _rel(out.x[k], xi) <= 1e-5, k
        assert _rel(xp[k], xi) <= 1e-5, k
        r = qp.A @ xi
        ranged = qp.l < qp.u
        active += int(np.sum(ranged & ((r > qp.u - 1e-6) | (r < qp.l + 1e-6))))
    assert active >= 50  # the ceiling QPs do exercise the tension limits
    np.testing.assert_allclose(out.y, yp, rtol=0, atol=1e-6 * np.abs(yp).max())


def test_c_replays_the_mpcs_own_solves(sweep, built):
    """The generated settings are the MPC's (eps 1e-4, max_iter 400); with its warm starts the
    C solver retraces Python OSQP iteration for iteration."""
    res, solves = built.res, sweep.rec.solves
    out = run_mpc_qp(res.driver, driver_records(solves), res.n, res.m)
    x = np.array([s.x for s in solves])
    assert out.iterations.tolist() == [s.iterations for s in solves]
    assert out.status_val.tolist() == [s.status_val for s in solves]
    assert _rel(out.x, x) <= 1e-9


def test_no_memory_allocated_at_run_time(sweep, built, ceiling):
    seq = list(sweep.rec.solves) + ceiling
    exe = built.folder / "mpc_qp_driver_malloc"
    res = built.res
    out = run_mpc_qp(exe, driver_records(seq), res.n, res.m)
    assert out.stderr.strip() == f"records {len(seq)} allocations 0"
    # the counter works: one malloc and one free per self-test record
    out = run_mpc_qp(exe, driver_records(ceiling, selftest=True), res.n, res.m)
    assert out.stderr.strip() == f"records {len(ceiling)} allocations {2 * len(ceiling)}"
    # and OSQP's embedded library does not even reference an allocator
    if shutil.which("nm"):
        syms = subprocess.run(
            ["nm", "-u", str(built.folder / "libmpcqp.a")], capture_output=True, text=True
        ).stdout.split()
        assert {"malloc", "calloc", "realloc", "free"}.isdisjoint(syms)
        assert "sqrt" in syms  # the listing is real


def test_text_mode_and_bad_input(sweep, built):
    res = built.res
    rec = driver_records(sweep.rec.solves[:3])
    binary = run_mpc_qp(res.driver, rec, res.n, res.m)
    proc = subprocess.run(
        [str(res.driver), "-t"], input=rec.tobytes(), capture_output=True, check=True
    )
    rows = np.array([line.split() for line in proc.stdout.decode().splitlines()], dtype=float)
    np.testing.assert_array_equal(rows[:, 0], binary.status_val)
    np.testing.assert_array_equal(rows[:, 1], binary.iterations)
    np.testing.assert_array_equal(rows[:, 2:], binary.x)  # %.17g round-trips
    # a truncated record stops the driver with a message
    with pytest.raises(CodegenError, match="record 2 is incomplete"):
        run_mpc_qp(res.driver, rec.ravel()[: res.record_in + 10], res.n, res.m)
    proc = subprocess.run([str(res.driver), "-x"], capture_output=True, text=True)
    assert proc.returncode == 2 and "usage" in proc.stderr


# ------------------------------------------------------------------------------ generation
def test_generation_is_deterministic(tmp_path):
    copy = tmp_path / "elsewhere" / "rig.toml"
    copy.parent.mkdir()
    copy.write_text(PAPER.read_text())
    a = generate_mpc_qp(PAPER, tmp_path / "a", 10)
    b = generate_mpc_qp(copy, tmp_path / "b" / "deeper", 10)
    assert a.files == b.files and "osqp/wdpss_mpc_workspace.c" in a.files
    for name in a.files:
        text = (a.folder / name).read_text()
        assert text == (b.folder / name).read_text(), name
        assert "autogenerated by OSQP on" not in text and str(tmp_path) not in text
    # OSQP itself stamps the time: the stripping is needed
    raw = osqp.OSQP()
    raw.setup(sp.eye(1, format="csc"), np.zeros(1), sp.eye(1, format="csc"), [0.0], [1.0])
    raw.codegen(str(tmp_path / "raw"), parameters="matrices", extension_name=None)
    assert "autogenerated by OSQP on" in (tmp_path / "raw" / "workspace.c").read_text()
    # another horizon gives another solver (the test can fail)
    c = generate_mpc_qp(PAPER, tmp_path / "c", 11)
    for name in ("mpc_qp.h", "osqp/wdpss_mpc_workspace.c"):
        assert (c.folder / name).read_bytes() != (a.folder / name).read_bytes()
    assert (c.n, c.m) == (12 * 12 + 8 * 11, 12 + 12 * 11 + 8 * 11)


def test_cli_and_generate_hook(sweep, built, tmp_path, capsys):
    from wdpss_opt.cli import main
    from wdpss_opt.codegen import generate

    out = tmp_path / "cli"
    args = ["codegen", str(PAPER), "-o", str(out), "--no-pd", "--mpc-horizon", "10"]
    assert main(args + ["--build", "--quiet"]) == 0
    assert (out / "example").is_file() and (out / "mpc_qp" / "mpc_qp_driver").is_file()
    # the rig-level solver (generated at rest at home) carries the sweep's QPs too
    res = built.res
    rec = driver_records([s.qp for s in sweep.rec.solves[:2]])
    mine = run_mpc_qp(out / "mpc_qp" / "mpc_qp_driver", rec, res.n, res.m, eps=1e-8, max_iter=50000)
    ref = run_mpc_qp(res.driver, rec, res.n, res.m, eps=1e-8, max_iter=50000)
    assert np.all(mine.status_val == SOLVED)
    assert _rel(mine.x, ref.x) <= 1e-6
    capsys.readouterr()
    assert main(["codegen", str(PAPER), "-o", str(tmp_path / "x"), "--mpc-horizon", "0"]) == 2
    assert "horizon must be a whole number >= 1" in capsys.readouterr().err
    with pytest.raises(InputError, match="rate must be a positive"):
        generate(PAPER, tmp_path / "y", pd=False, mpc_horizon=4, mpc_rate=-1.0)
    assert not (tmp_path / "y").exists()  # refused before anything was written


def test_bad_requests_give_clear_errors(tmp_path, robot):
    with pytest.raises(CodegenError, match="holds no QP"):
        write_mpc_qp(MPC(horizon=2), tmp_path / "never")
    assert not (tmp_path / "never").exists()
    with pytest.raises(InputError, match="no QP before reset"):
        MPC(horizon=2).qp_data()
    with pytest.raises(InputError, match="solver_factory must be callable"):
        MPC(horizon=2, solver_factory=osqp.OSQP())
    a_file = tmp_path / "file.txt"
    a_file.write_text("x")
    with pytest.raises(CodegenError, match="existing file, not a folder"):
        generate_mpc_qp(PAPER, a_file, 2)
    with pytest.raises(InputError, match="horizon must be a whole number"):
        generate_mpc_qp(PAPER, tmp_path / "h", 2.5)
    # one recorder records one solver: a second MPC given the same recorder takes it over
    rec = QPRecorder()
    first, second = MPC(horizon=1, solver_factory=rec), MPC(horizon=1, solver_factory=rec)
    first.reset(robot, SetPoint(robot.home, 0.1), 1e-3)
    second.reset(robot, SetPoint(robot.home, 0.1), 1e-3)
    second.step(0.0, robot.home, np.zeros(6))
    with pytest.raises(CodegenError, match="one recorder records one solver"):
        first.step(0.0, robot.home, np.zeros(6))
    assert len(rec.solves) == 1


def test_doc_example_runs(monkeypatch):
    import contextlib
    import io
    import re

    from conftest import ROOT

    monkeypatch.chdir(ROOT)
    text = (ROOT / "docs" / "codegen.md").read_text()
    section = text[text.index("## The MPC's QP in C") :]
    code = re.findall(r"```python\n(.*?)```", section, flags=re.S)[0]
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(code, "docs/codegen.md", "exec"), {})
    assert out.getvalue().split() == ["True", "True"]
