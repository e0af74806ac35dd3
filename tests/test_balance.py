"""Loads (gravity, aero, inertial) and the tension balance with its propagated covariance."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.stats import chi2

from wdpss_opt import balance, loads
from wdpss_opt import tension as T
from wdpss_opt.errors import InputError
from wdpss_opt.model import Robot

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def robot() -> Robot:
    return Robot.from_file(ROOT / "problems" / "wdpss8_paper.toml")


def _poses(robot, rng, n, ang=35.0):
    P = np.tile(robot.home, (n, 1))
    P[:, :3] += rng.uniform(-0.05, 0.05, (n, 3))
    P[:, 3:] += np.deg2rad(rng.uniform(-ang, ang, (n, 3)))
    return P


def test_inertial_wrench_pure_translation(robot):
    X = robot.home.copy()
    X[3:] = np.deg2rad([10.0, -20.0, 15.0])
    a = np.array([0.3, -1.2, 2.0])
    Xdd = np.r_[a, 0.0, 0.0, 0.0]
    w = loads.inertial_wrench(robot, X, np.zeros(6), Xdd)
    m = robot.geometry.mass
    np.testing.assert_allclose(w, np.r_[-m * a, 0.0, 0.0, 0.0], atol=1e-12)
    assert np.allclose(loads.inertial_wrench(robot, X, np.zeros(6), np.zeros(6)), 0.0)


def test_inertial_wrench_gyroscopic_spin(robot):
    """Constant spin about a non-principal axis at attitude 0: moment -(w x I w)."""
    w_b = np.array([0.8, 0.0, 0.6])  # at attitude 0, E = I so Euler rates = omega
    Xd = np.r_[0.0, 0.0, 0.0, w_b]
    X = robot.home
    # Euler-angle accelerations that keep omega constant at this instant: omega_dot = 0 means
    # E att_dd + E_dot att_d = 0; E_dot at attitude 0 is nonzero, get it by finite differences.
    E = robot.euler_rate_map
    h = 1e-6
    Edot = (E(X + h * Xd) - E(X - h * Xd)) / (2 * h)
    att_dd = -np.linalg.solve(E(X), Edot @ w_b)
    wrench = loads.inertial_wrench(robot, X, Xd, np.r_[0.0, 0.0, 0.0, att_dd])
    I_ = robot.geometry.inertia
    np.testing.assert_allclose(wrench[:3], 0.0, atol=1e-9)
    np.testing.assert_allclose(wrench[3:], -np.cross(w_b, I_ @ w_b), atol=1e-7)


def test_tensions_for_a_motion_satisfy_the_dynamics(robot):
    """distribute(w_ext = aero + inertial) gives tensions that make the Eq. 6 residual zero."""
    rng = np.random.default_rng(7)
    X = _poses(robot, rng, 1)[0]
    Xd = rng.normal(0, 0.3, 6)
    Xdd = rng.normal(0, 0.5, 6)
    w = loads.extra_wrench(robot, X, Xd, Xdd, wind_speed=20.0)
    r = T.distribute(robot, X, w_ext=w, raise_on_infeasible=True)
    tau = r.tensions - loads.actuator_forces(robot, X, Xd, Xdd)
    w_aero = loads.aero_wrench(X, 20.0, Xd=Xd)  # the motion enters the flow and rate terms
    res = robot.residual(X, Xd, Xdd, tau, w_aero)
    np.testing.assert_allclose(res, 0.0, atol=1e-8)
    total = loads.wrench_to_balance(robot, X, Xd, Xdd, wind_speed=20.0)
    r2 = T.distribute(robot, X, w_ext=total, include_gravity=False)
    np.testing.assert_allclose(r2.tensions, r.tensions, atol=1e-7)


def test_aero_wrench_off_and_on(robot):
    X = robot.home
    np.testing.assert_array_equal(loads.aero_wrench(X, 0.0), np.zeros(6))
    w = loads.aero_wrench(X, 28.8)
    assert w[0] > 0  # drag pushes downstream (+x)
    np.testing.assert_allclose(loads.aero_wrench(X, 2 * 28.8), 4 * w, rtol=1e-12)  # q ~ V^2
    with pytest.raises(InputError):
        loads.aero_wrench(X, -1.0)


def test_noise_free_estimate_recovers_the_wrench(robot):
    rng = np.random.default_rng(8)
    P = _poses(robot, rng, 50)
    w_true = loads.aero_wrench(P, 28.8) + rng.normal(0, 2.0, (50, 6))
    b = T.distribute_many(robot, P, w_true, solver="polygon")
    assert b.ok.all()
    est = balance.estimate_aero(robot, P, b.tensions)
    np.testing.assert_allclose(est.wrench, w_true, atol=1e-7)
    one = balance.estimate_aero(robot, P[3], b.tensions[3])
    assert one.wrench.shape == (6,) and one.covariance.shape == (6, 6)
    np.testing.assert_allclose(one.wrench, w_true[3], atol=1e-7)


def test_pose_jacobian_matches_finite_differences(robot):
    rng = np.random.default_rng(9)
    X = _poses(robot, rng, 1)[0]
    t = rng.uniform(10, 150, 8)
    J = balance.pose_jacobian(robot, X, t)
    h = 1e-6
    Jfd = np.empty((6, 6))
    for j in range(6):
        e = np.zeros(6)
        e[j] = h
        Jfd[:, j] = (
            balance.estimate_aero(robot, X + e, t).wrench
            - balance.estimate_aero(robot, X - e, t).wrench
        ) / (2 * h)
    np.testing.assert_allclose(J, Jfd, atol=1e-5)


def test_three_sigma_coverage_of_1000_trials(robot):
    rng = np.random.default_rng(10)
    N = 1000
    P = _poses(robot, rng, N)
    w_true = loads.aero_wrench(P, 28.8)
    b = T.distribute_many(robot, P, w_true, solver="polygon")
    assert b.ok.all()
    sig_t = rng.uniform(0.2, 1.0, 8)  # N, per load cell
    sig_X = np.r_[3e-3, 3e-3, 3e-3, np.deg2rad([0.3, 0.3, 0.3])]
    t_meas = b.tensions + rng.normal(size=(N, 8)) * sig_t
    X_meas = P + rng.normal(size=(N, 6)) * sig_X
    est = balance.estimate_aero(robot, X_meas, t_meas, sigma_t=sig_t, sigma_X=sig_X)
    z = (est.wrench - w_true) / est.sigma
    cover3 = np.mean(np.abs(z) <= 3.0, axis=0)
    assert np.all(cover3 >= 0.99), cover3
    # the covariance is not merely conservative: 1-sigma coverage is about 68 %
    cover1 = np.mean(np.abs(z) <= 1.0)
    assert 0.64 <= cover1 <= 0.72, cover1
    # joint check: Mahalanobis distances follow chi2(6)
    e = est.wrench - w_true
    d2 = np.einsum("ki,kij,kj->k", e, np.linalg.inv(est.covariance), e)
    assert np.mean(d2 <= chi2.ppf(0.9973, 6)) >= 0.99
    assert 5.4 <= d2.mean() <= 6.6
    # pose noise matters: without it the coverage drops
    est_t = balance.estimate_aero(robot, X_meas, t_meas, sigma_t=sig_t)
    assert np.mean(np.abs((est_t.wrench - w_true) / est_t.sigma) <= 3.0) < 0.95


def test_balance_bad_input(robot):
    X, t = robot.home, np.full(8, 50.0)
    for kw in (
        dict(X=X[:5], t=t),
        dict(X=X, t=t[:7]),
        dict(X=np.r_[X[:5], np.nan], t=t),
        dict(X=X, t=t, sigma_t=-1.0),
        dict(X=X, t=t, sigma_X=np.ones((6, 5))),
        dict(X=X, t=t, sigma_X=-np.eye(6)),
        dict(X=np.tile(X, (3, 1)), t=np.tile(t, (4, 1))),
    ):
        with pytest.raises(InputError):
            balance.estimate_aero(robot, **kw)
