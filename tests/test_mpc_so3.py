"""The MPC's attitude charts: Euler angles (the original) and SO(3) (``attitude="so3"``).

Each test checks numbers against something independent: numpy's wrapping, scipy's rotation
vectors and finite differences of rotation matrices, central differences of the nonlinear model
written out in numpy, one step of the model's twist form, the plant itself.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from conftest import PROBLEMS
from scipy.spatial.transform import Rotation

from wdpss_opt import sim
from wdpss_opt.control import SetPoint, make_controller
from wdpss_opt.control.base import Controller, ControllerOptionError
from wdpss_opt.control.mpc import MPC, _functions, wrap_angles_pose
from wdpss_opt.rotations import (
    euler_rates_np,
    euler_zyx_from_matrix,
    rot_zyx_np,
    so3_exp_np,
    wrap_angles_mod_sym,
    wrap_angles_np,
)
from wdpss_opt.tension import distribute

DT = 1e-3


def _omega(X: np.ndarray, Xd: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """Fixed-frame angular velocity from ``R_dot R^T`` by central differences of R."""
    Rp, Rm = rot_zyx_np(X[3:] + h * Xd[3:]), rot_zyx_np(X[3:] - h * Xd[3:])
    W = (Rp - Rm) / (2 * h) @ rot_zyx_np(X[3:]).T
    return np.array([W[2, 1] - W[1, 2], W[0, 2] - W[2, 0], W[1, 0] - W[0, 1]]) / 2


def _state(robot, rng, pitch_deg: float) -> tuple[np.ndarray, np.ndarray]:
    X = robot.home + np.r_[rng.normal(0, 0.02, 3), rng.normal(0, 0.1, 3)]
    X[4] = math.radians(pitch_deg)
    return X, rng.normal(0, 0.2, 6)


def _pose_call(fn, *args) -> list[np.ndarray]:
    """A CasADi Function's outputs as flat numpy arrays (a list, also for one output)."""
    out = fn.call([np.asarray(a, dtype=float) for a in args])
    return [np.asarray(o, dtype=float).ravel() for o in out]


# ---------------------------------------------------------------------------- the error maps
def test_wrap_angles_mod_sym_is_numpys_wrap_bit_for_bit():
    """rotations.wrap_angles_mod_sym (CasADi) against wrap_angles_np on random angles, tiny
    ones, the jumps at odd multiples of pi and signed zeros: identical doubles."""
    x = ca.SX.sym("x")
    f = ca.Function("wrap", [x], [wrap_angles_mod_sym(x)])
    rng = np.random.default_rng(5)
    special = [np.pi, -np.pi, 3 * np.pi, -3 * np.pi, 0.0, -0.0, 1e-300, np.nextafter(np.pi, 4)]
    d = np.r_[rng.uniform(-30, 30, 5000), rng.normal(0, 1e-9, 500), special]
    got = np.asarray(f.map(d.size)(d[None, :])).ravel()
    assert np.array_equal(got, wrap_angles_np(d))


def test_euler_chart_is_the_original_numpy_error_and_defects(robot):
    """Euler ``error`` is ``wrap_angles_pose`` bit for bit (angles far outside (-pi, pi) too);
    its ``defect`` is the original numpy formula of the reference defects."""
    fns = _functions(robot, "euler")
    rng = np.random.default_rng(3)
    for _ in range(50):
        X, Xr = rng.uniform(-10, 10, 6), rng.uniform(-10, 10, 6)
        Xd, Xdr = rng.normal(size=6), rng.normal(size=6)
        dx = _pose_call(fns["error"], X, Xd, Xr, Xdr)[0]
        assert np.array_equal(dx, np.r_[wrap_angles_pose(X - Xr), Xd - Xdr])
    X0, Xd0 = _state(robot, rng, 30.0)
    X1, Xd1 = X0 + DT * Xd0 + 1e-6, Xd0 + 1e-4
    tau = distribute(robot, X0).tensions
    w = rng.normal(0, 1, 6)
    dv, dq = _pose_call(fns["defect"], X0, Xd0, X0, Xd0, X1, Xd1, tau, w, np.zeros(6), DT)
    f = np.asarray(robot.functions["forward_dynamics"](X0, Xd0, tau, w)).ravel()
    np.testing.assert_allclose(dv, Xd0 + DT * f - Xd1, rtol=0, atol=1e-15)
    np.testing.assert_allclose(dq, wrap_angles_pose(X0 + DT * Xd1 - X1), rtol=0, atol=1e-15)


@pytest.mark.parametrize("pitch_deg", [0.0, 60.0, 89.0, -89.9])
def test_so3_error_is_the_rotation_vector_and_body_rate_error(robot, pitch_deg):
    """``phi = log(R_ref^T R)`` (scipy's rotation vector), ``eta = R^T (omega - omega_ref)``
    with omega from finite differences of R; exp(phi) puts R_ref back onto R."""
    fns = _functions(robot, "so3")
    rng = np.random.default_rng(int(100 + pitch_deg))
    for _ in range(10):
        X, Xd = _state(robot, rng, pitch_deg)
        Xr, Xdr = X + np.r_[rng.normal(0, 0.01, 3), rng.normal(0, 0.3, 3)], rng.normal(0, 0.2, 6)
        dx = _pose_call(fns["error"], X, Xd, Xr, Xdr)[0]
        R, Rr = rot_zyx_np(X[3:]), rot_zyx_np(Xr[3:])
        phi = Rotation.from_matrix(Rr.T @ R).as_rotvec()
        eta = R.T @ (_omega(X, Xd) - _omega(Xr, Xdr))
        np.testing.assert_allclose(dx[:3], X[:3] - Xr[:3], atol=1e-15)
        np.testing.assert_allclose(dx[3:6], phi, atol=1e-12)
        np.testing.assert_allclose(dx[6:9], Xd[:3] - Xdr[:3], atol=1e-15)
        np.testing.assert_allclose(dx[9:], eta, atol=1e-8)
        np.testing.assert_allclose(Rr @ so3_exp_np(dx[3:6]), R, atol=1e-12)


# ---------------------------------------------------------------------------- linearisation
def _chart_model(robot, X, Xd, tau, w):
    """The nonlinear chart dynamics about the reference (X, Xd), written out in numpy: chart
    coordinates z = (dq, dqd, u) -> (chart acceleration, plant tensions)."""
    fdt = robot.functions["forward_dynamics_twist"]
    pr, Rr, vr = X[:3], rot_zyx_np(X[3:]), Xd[:3]
    wr = _omega(X, Xd, 1e-7)

    def twist(p, R, v, om, u):
        nud, t = fdt(p, R.T.ravel(), v, om, u, w)
        return np.asarray(nud).ravel(), np.asarray(t).ravel()

    nud_r = twist(pr, Rr, vr, wr, tau)[0]

    def model(z):
        dq, dqd, u = z[:6], z[6:12], z[12:]
        R = Rr @ so3_exp_np(dq[3:])
        om = wr + R @ dqd[3:]
        nud, t = twist(pr + dq[:3], R, vr + dqd[:3], om, u)
        eta_dot = R.T @ (nud[3:] - nud_r[3:] + np.cross(om, wr))
        return np.r_[nud[:3] - nud_r[:3], eta_dot, t]

    return model


@pytest.mark.parametrize("pitch_deg", [20.0, 88.5])
def test_so3_jacobians_are_central_differences_of_the_chart_model(robot, pitch_deg):
    rng = np.random.default_rng(7)
    X, Xd = _state(robot, rng, pitch_deg)
    tau = distribute(robot, X).tensions + rng.normal(0, 2.0, robot.n_wires)
    w = rng.normal(0, 1.0, 6)
    model = _chart_model(robot, X, Xd, tau, w)
    n = robot.n_wires
    z0 = np.r_[np.zeros(12), tau]
    h = 1e-6
    J = np.column_stack([(model(z0 + h * e) - model(z0 - h * e)) / (2 * h) for e in np.eye(12 + n)])
    Fq, Fqd, Fu, Tq, Tqd, Tu = (
        np.asarray(o) for o in _functions(robot, "so3")["lin"](X, Xd, tau, w)
    )
    lin = np.block([[Fq, Fqd, Fu], [Tq, Tqd, Tu]])
    assert np.abs(lin - J).max() < 1e-6 * (1.0 + np.abs(J).max())
    # the zero-order terms agree too: the chart model at z0 is (0, model tensions)
    np.testing.assert_allclose(model(z0)[:6], 0.0, atol=1e-12)
    np.testing.assert_allclose(model(z0)[6:], robot.tensions(X, Xd, tau, w), atol=1e-9)


def test_so3_defect_is_one_step_of_the_twist_model(robot):
    """``dv``: chart rate at k + 1 of one semi-implicit Euler step of the twist form (numpy:
    v + dt a, omega + dt omega_dot, R <- exp(dt omega) R, angles and Euler rates back from R)
    minus the chart rate at k minus dt a; ``dq``: log(R1^T exp(dt omega1) R0) (scipy)."""
    fns = _functions(robot, "so3")
    rng = np.random.default_rng(11)
    fdt = robot.functions["forward_dynamics_twist"]
    for pitch in (10.0, 88.0):
        X0, Xd0 = _state(robot, rng, pitch)  # reference at k
        X, Xd = X0 + rng.normal(0, 1e-3, 6), Xd0 + rng.normal(0, 1e-2, 6)  # state at k
        X1, Xd1 = X0 + DT * Xd0 + rng.normal(0, 1e-5, 6), Xd0 + rng.normal(0, 1e-3, 6)
        tau, w, a = distribute(robot, X).tensions, rng.normal(0, 1, 6), rng.normal(0, 1, 6)
        dv, dq = _pose_call(fns["defect"], X, Xd, X0, Xd0, X1, Xd1, tau, w, a, DT)
        R, om = rot_zyx_np(X[3:]), _omega(X, Xd)
        nud = np.asarray(fdt(X[:3], R.T.ravel(), Xd[:3], om, tau, w)[0]).ravel()
        v_n, om_n = Xd[:3] + DT * nud[:3], om + DT * nud[3:]
        R_n = so3_exp_np(DT * om_n) @ R
        att_n = euler_zyx_from_matrix(R_n)
        X_n = np.r_[X[:3] + DT * v_n, att_n]
        Xd_n = np.r_[v_n, euler_rates_np(att_n, om_n)]
        err = lambda *s: _pose_call(fns["error"], *s)[0]  # noqa: E731
        expect = err(X_n, Xd_n, X1, Xd1)[6:] - err(X, Xd, X0, Xd0)[6:] - DT * a
        np.testing.assert_allclose(dv, expect, atol=1e-8)
        R0, R1, om1 = rot_zyx_np(X0[3:]), rot_zyx_np(X1[3:]), _omega(X1, Xd1)
        phi = Rotation.from_matrix(R1.T @ so3_exp_np(DT * om1) @ R0).as_rotvec()
        np.testing.assert_allclose(dq[:3], X0[:3] + DT * Xd1[:3] - X1[:3], atol=1e-15)
        np.testing.assert_allclose(dq[3:], phi, atol=1e-10)


class _Hold(Controller):
    """Constant actuator forces (open loop)."""

    name = "hold"

    def __init__(self, tau: np.ndarray) -> None:
        super().__init__()
        self.tau = np.asarray(tau, dtype=float)
        self.error_limit = (1.0, 1.0)

    def _step(self, t, X, Xd):
        return self.tau


def _prediction_error(robot, attitude: str, Xs, X0, steps: int) -> float:
    """Relative error of the MPC's own linear model (``Ad`` at the set point, its defects)
    predicting ``steps`` periods of the plant under the reference's tau from X0 at rest."""
    mpc = MPC(attitude=attitude, horizon=5)
    mpc.reset(robot, SetPoint(Xs, 0.05), DT)
    Ad, _ = mpc._discrete(0)
    err = mpc._fns["error"]
    Xr, Xdr = mpc._Xr[0], mpc._Xdr[0]
    ref = SetPoint(Xs, (steps + 1) * DT)
    res = sim.simulate(robot, _Hold(mpc._U[0]), ref, (steps + 1) * DT, X0=X0, rate=1e3)
    # chart coordinates of the plant's own states, from its R and twist
    att = euler_zyx_from_matrix(res.R[steps])
    nu = res.twist[steps]
    X_end = np.r_[res.X[steps, :3], att]
    Xd_end = np.r_[nu[:3], euler_rates_np(att, nu[3:])]
    d_true = np.asarray(err(X_end, Xd_end, Xr, Xdr)).ravel()
    dx = np.asarray(err(X0, np.zeros(6), Xr, Xdr)).ravel()
    for k in range(steps):  # x = (dq, dqd): dqd' = Av x + d^v, dq' = dq + dt dqd' + d^q
        dv, dq = mpc._dv[k], mpc._dq[k]
        dx = Ad @ dx + np.r_[DT * dv + dq, dv]
    return float(np.linalg.norm(dx - d_true) / np.linalg.norm(d_true))


def _tilted(Xs: np.ndarray, angle: float) -> np.ndarray:
    """Xs turned by ``angle`` (rad) about the fixed x axis and again about the fixed z axis (one
    rotation vector (angle, 0, angle)): at pitch 89 deg a rotation the Euler chart spreads over
    roll and yaw of about 40 times the angle."""
    R = so3_exp_np(np.array([angle, 0.0, angle])) @ rot_zyx_np(Xs[3:])
    return np.r_[Xs[:3], euler_zyx_from_matrix(R)]


def test_so3_model_predicts_the_plant_at_89_deg_where_the_euler_model_does_not(robot):
    """The MPC's own linear model (at the set point, 10 periods, open loop) against the plant
    started 1 deg off at pitch 89 deg: the SO(3) chart's prediction is within 0.5 % (measured
    0.18 %: the plant's own nonlinearity and RK4 against semi-implicit Euler), the Euler
    chart's at least 10 times worse (measured 5.5 %: its curvature at cos(pitch) = 0.017)."""
    Xs = robot.home + np.r_[0.0, 0.0, 0.0, 0.0, math.radians(89.0), 0.0]
    X0 = _tilted(Xs, math.radians(1.0))
    assert abs(math.degrees(X0[3])) > 30  # the Euler angles see a large roll and yaw
    e_so3 = _prediction_error(robot, "so3", Xs, X0, 10)
    e_euler = _prediction_error(robot, "euler", Xs, X0, 10)
    assert e_so3 < 5e-3
    assert e_euler > 10 * e_so3


def test_so3_mpc_recovers_a_tilt_at_89_deg_within_the_sweep_tolerance(robot):
    """Closed loop at pitch 89 deg, started 1.4 deg off (rotation vector (1, 0, 1) deg): after
    0.3 s the SO(3) MPC is within the sweep files' 0.05 deg tolerance (measured 0.02 deg), the
    error has fallen below half its start by 0.1 s, every tension is within its limits at every
    substep and no wire goes slack."""
    Xs = robot.home + np.r_[0.0, 0.0, 0.0, 0.0, math.radians(89.0), 0.0]
    X0 = _tilted(Xs, math.radians(1.0))
    mpc = MPC(attitude="so3", horizon=10)
    res = sim.simulate(robot, mpc, SetPoint(Xs, 0.3), X0=X0, rate=1e3, substeps=1)
    e = np.degrees(res.orientation_error())
    assert e[0] == pytest.approx(math.sqrt(2.0), rel=1e-6)
    assert e[100] < 0.5 * e[0]
    assert e[-1] < 0.05
    assert res.within_limits(tol=0.0) and res.slack_events == 0
    assert res.diverged_at is None


# ---------------------------------------------------------------------------- the option
def test_attitude_option_is_checked_and_reaches_the_mpc(robot, tmp_path):
    from wdpss_opt.errors import ScenarioError
    from wdpss_opt.studies import load_tracking

    for bad in ("quaternion", "SO3", 3, None):
        with pytest.raises(ControllerOptionError) as exc:
            MPC(attitude=bad)
        assert exc.value.option == "attitude" and "'euler', 'so3'" in exc.value.reason
    with pytest.raises(ControllerOptionError, match="attitude"):
        make_controller("mpc", {"attitude": "rodrigues"})
    assert make_controller("mpc", {"attitude": "so3"}).attitude == "so3"
    with pytest.raises(ControllerOptionError):
        _functions(robot, "quaternion")
    setup = load_tracking(PROBLEMS / "track_pitch89.toml")
    assert setup.options["mpc"]["attitude"] == "so3"
    text = (PROBLEMS / "track_pitch89.toml").read_text().replace('"so3"', '"euler-ish"')
    bad_file = tmp_path / "track.toml"
    bad_file.write_text(
        text.replace('"sweep_pitch89.toml"', f'"{PROBLEMS / "sweep_pitch89.toml"}"')
    )
    with pytest.raises(ScenarioError, match="mpc.attitude"):
        load_tracking(bad_file)
