"""Controllers: the paper's PD law (Eq. 7), PD + OSQP, computed torque, MPC, on the paper rig.

Every test asserts numbers against something independent: a second solver, the model's own
numpy wrappers, Lyapunov convergence, the planner's trajectory, the issue's aims.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from wdpss_opt import sim
from wdpss_opt.control import (
    PaperPD,
    PitchRamp,
    SetPoint,
    min_norm_nullspace,
    paper_pd_function,
    paper_pd_law_function,
    paper_pd_v_function,
)
from wdpss_opt.errors import InputError

qpsolvers = pytest.importorskip("qpsolvers")


def _random_state(robot, rng):
    X = robot.home + np.r_[rng.normal(0, 0.02, 3), rng.normal(0, 0.15, 3)]
    Xd = rng.normal(0, 0.1, 6)
    Xr = X + np.r_[rng.normal(0, 0.01, 3), rng.normal(0, 0.05, 3)]
    Xdr = rng.normal(0, 0.1, 6)
    return X, Xd, Xr, Xdr


# ---------------------------------------------------------------------------- paper PD function
def test_paper_pd_step_realises_the_pd_generalised_force(robot):
    """-J^T tau0 = Kp e + Kv e_dot + F_g with J from the model's AD Jacobian; tau0 minimal."""
    Kp, Kv = np.diag([300.0, 310, 320, 90, 100, 110]), np.diag([50.0, 51, 52, 20, 21, 22])
    f = paper_pd_function(robot, Kp, Kv)
    rng = np.random.default_rng(1)
    for _ in range(20):
        X, Xd, Xr, Xdr = _random_state(robot, rng)
        tau0, t_pred, JT = (np.asarray(o).squeeze() for o in f(X, Xd, Xr, Xdr))
        J = robot.length_jacobian(X)
        E = robot.euler_rate_map(X)
        Ef = np.block([[np.eye(3), np.zeros((3, 3))], [np.zeros((3, 3)), E]])
        Fg = -Ef.T @ robot.gravity_wrench(X)
        Q = Kp @ (Xr - X) + Kv @ (Xdr - Xd) + Fg
        np.testing.assert_allclose(-J.T @ tau0, Q, atol=1e-9 * (1 + np.abs(Q).max()))
        np.testing.assert_allclose(JT, J.T, atol=1e-12)
        # minimum norm: tau0 lies in the range of J (orthogonal to the null space of J^T)
        N = np.linalg.svd(J.T)[2][6:].T
        assert np.abs(N.T @ tau0).max() < 1e-9 * np.abs(tau0).max()
        np.testing.assert_allclose(t_pred, robot.tensions(X, Xd, tau0), atol=1e-9)


def test_paper_fg_is_the_papers_gravity_vector(robot):
    """With the com at the reference point, F_g = (0, 0, m g, 0, 0, 0) at any attitude."""
    f = paper_pd_function(robot, 0.0, 0.0)
    X = robot.home + np.r_[0.0, 0.0, 0.0, 0.2, -0.4, 0.3]
    tau0 = np.asarray(f(X, np.zeros(6), X, np.zeros(6))[0]).ravel()
    gen = -robot.length_jacobian(X).T @ tau0
    np.testing.assert_allclose(gen, [0, 0, robot.geometry.mass * 9.81, 0, 0, 0], atol=1e-9)


def test_min_norm_nullspace_matches_quadprog():
    rng = np.random.default_rng(2)
    n_feasible = 0
    for _ in range(300):
        B = rng.normal(size=(6, 8))
        N = np.linalg.svd(B)[2][6:].T
        c = N @ rng.normal(0, 2.0, 2) + rng.normal(0, 0.3, 8)  # mostly feasible, not always
        lo = c - rng.uniform(0.0, 1.0, 8)
        hi = c + rng.uniform(0.0, 1.0, 8)
        v, ok = min_norm_nullspace(N, lo, hi)
        try:
            lam = qpsolvers.solve_qp(
                np.eye(2), np.zeros(2), G=np.vstack([N, -N]), h=np.r_[hi, -lo], solver="quadprog"
            )
        except ValueError:
            lam = None
        if lam is None:
            assert not ok
            continue
        n_feasible += 1
        assert ok
        np.testing.assert_allclose(v, N @ lam, atol=1e-7)
        assert np.all(v >= lo - 1e-8) and np.all(v <= hi + 1e-8)
    assert 50 < n_feasible < 300


def test_paper_pd_v_function_qrqp_matches_enumeration(robot):
    """The code-generatable CasADi v (qrqp) equals the exact enumeration and keeps t >= t_min."""
    f = paper_pd_function(robot, (400.0, 100.0), (140.0, 40.0))
    fv = paper_pd_v_function(robot)
    law = paper_pd_law_function(robot, (400.0, 100.0), (140.0, 40.0))
    rng = np.random.default_rng(3)
    for _ in range(20):
        X, Xd, Xr, Xdr = _random_state(robot, rng)
        tau0, t_pred, JT = (np.asarray(o) for o in f(X, Xd, Xr, Xdr))
        t_pred = t_pred.ravel()
        v_qr = np.asarray(fv(t_pred, JT)).ravel()
        N = np.linalg.svd(JT)[2][6:].T
        v_en, ok = min_norm_nullspace(N, robot.tension_min - t_pred, robot.tension_max - t_pred)
        assert ok
        np.testing.assert_allclose(v_qr, v_en, atol=1e-6)
        tau = np.asarray(law(X, Xd, Xr, Xdr)).ravel()
        np.testing.assert_allclose(tau, tau0.ravel() + v_qr, atol=1e-9)
        t_plant = robot.tensions(X, Xd, tau)
        assert t_plant.min() >= robot.tension_min.min() - 1e-6
        np.testing.assert_allclose(t_plant, t_pred + v_en, atol=1e-6)


def test_paper_pd_function_generates_c(robot, tmp_path):
    f = paper_pd_function(robot, 100.0, 20.0)
    out = f.generate("paper_pd_step.c", {"with_header": True})
    assert out.endswith("paper_pd_step.c")
    import os
    import shutil

    shutil.move(out, tmp_path / "paper_pd_step.c")
    shutil.move(os.path.splitext(out)[0] + ".h", tmp_path / "paper_pd_step.h")
    assert (tmp_path / "paper_pd_step.c").stat().st_size > 1000


def test_gain_errors():
    with pytest.raises(InputError, match="kp"):
        PaperPD(kp=[1.0, 2.0, 3.0])
    with pytest.raises(InputError, match="semi-definite"):
        PaperPD(kv=-1.0)


# ---------------------------------------------------------------------------- paper PD in the loop
def test_paper_pd_converges_to_a_set_point(robot):
    """Lyapunov: X -> X_d; error below 1e-6 rad (and m) after settling, tensions within limits."""
    Xt = robot.home + np.r_[0.01, -0.005, 0.0, 0.02, math.radians(10.0), -0.03]
    res = sim.simulate(robot, PaperPD(), SetPoint(Xt, 6.0), X0=robot.home, rate=500.0, substeps=2)
    err = np.abs(res.X - Xt).max(axis=1)
    assert err[0] > 0.15
    assert err[-1] < 1e-6
    assert np.all(err[int(5.0 * 500) :] < 1e-5)
    assert res.slack_events == 0 and res.failed_steps() == 0
    # at rest tau converges to (J^T)^+ F_g + v: the tensions then balance gravity
    A = robot.structure_matrix(res.X[-1])
    np.testing.assert_allclose(A @ res.tau[-1], -robot.gravity_wrench(res.X[-1]), atol=1e-4)


def test_paper_pd_larger_gains_smaller_sweep_error(robot):
    """The paper's claim: larger feedback gains give smaller errors along the sweep."""
    ref = PitchRamp(math.radians(-45), math.radians(-15), rate=0.157, blend=0.5)
    errs = []
    for scale in (0.25, 1.0, 4.0):
        c = PaperPD(kp=np.array([400.0, 100.0]) * scale, kv=np.array([140.0, 40.0]) * scale**0.5)
        res = sim.simulate(robot, c, ref, rate=500.0, substeps=2)
        errs.append(np.abs(res.attack_error()).max())
        assert res.slack_events == 0
    assert errs[0] > 1.5 * errs[1] > 2.25 * errs[2]
