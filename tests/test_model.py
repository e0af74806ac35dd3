"""The symbolic model against independent numpy code, finite differences and conservation laws."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import linprog
from scipy.spatial.transform import Rotation

from wdpss_opt import InputError, Robot

RNG = np.random.default_rng(20261213)


def _rot(att):
    # independent of wdpss_opt.rotations: scipy's intrinsic Z-Y-X = Rz(yaw) Ry(pitch) Rx(roll)
    return Rotation.from_euler("ZYX", [att[2], att[1], att[0]]).as_matrix()


def _np_lengths(g, X):
    P = X[:3] + (_rot(X[3:]) @ g.attach.T).T
    return np.linalg.norm(g.base - P, axis=1)


def _random_poses(robot, n, dp=0.1, da_deg=30.0):
    return robot.home + np.hstack(
        [RNG.uniform(-dp, dp, (n, 3)), np.deg2rad(RNG.uniform(-da_deg, da_deg, (n, 3)))]
    )


def test_lengths_match_independent_numpy(robot):
    poses = _random_poses(robot, 500)
    ref = np.array([_np_lengths(robot.geometry, X) for X in poses])
    np.testing.assert_allclose(robot.lengths(poses), ref, rtol=0, atol=1e-13)
    np.testing.assert_allclose(robot.lengths(poses[3]), ref[3], rtol=0, atol=1e-13)


def test_structure_matrix_columns_and_batch(robot):
    poses = _random_poses(robot, 50)
    A = robot.structure_matrix(poses)
    g = robot.geometry
    for X, Ak in zip(poses, A, strict=True):
        R = _rot(X[3:])
        r = (R @ g.attach.T).T
        d = g.base - (X[:3] + r)
        u = d / np.linalg.norm(d, axis=1)[:, None]
        np.testing.assert_allclose(Ak, np.vstack([u.T, np.cross(r, u).T]), atol=1e-13)


def test_euler_rate_map_matches_rotation_derivative(robot):
    for X in _random_poses(robot, 20):
        attd = RNG.normal(size=3)
        h = 1e-6
        Rd = (_rot(X[3:] + h * attd) - _rot(X[3:] - h * attd)) / (2 * h)
        W = Rd @ _rot(X[3:]).T  # [omega]_x
        omega = np.array([W[2, 1], W[0, 2], W[1, 0]])
        np.testing.assert_allclose(robot.euler_rate_map(X) @ attd, omega, atol=1e-8)


def test_jacobian_is_minus_AT_E_and_finite_differences(robot):
    for X in _random_poses(robot, 30):
        A = robot.structure_matrix(X)
        Ef = np.eye(6)
        Ef[3:, 3:] = robot.euler_rate_map(X)
        h = 1e-6
        J_fd = np.column_stack(
            [
                (_np_lengths(robot.geometry, X + h * e) - _np_lengths(robot.geometry, X - h * e))
                / (2 * h)
                for e in np.eye(6)
            ]
        )
        np.testing.assert_allclose(-A.T @ Ef, J_fd, atol=1e-7)
        np.testing.assert_allclose(robot.length_jacobian(X), J_fd, atol=1e-7)


def test_wire_rates_against_finite_differences(robot):
    X, Xd, Xdd = _random_poses(robot, 1)[0], RNG.normal(size=6) * 0.3, RNG.normal(size=6)
    ld, ldd = robot.call("wire_rates", X, Xd, Xdd)

    def path(s):
        return X + s * Xd + 0.5 * s**2 * Xdd

    h = 1e-4
    lp, l0, lm = (_np_lengths(robot.geometry, path(s)) for s in (h, 0.0, -h))
    np.testing.assert_allclose(ld, (lp - lm) / (2 * h), atol=1e-8)
    np.testing.assert_allclose(ldd, (lp - 2 * l0 + lm) / h**2, atol=1e-5)


def _balancing_tensions(robot, X, w_ext=None):
    A = robot.structure_matrix(X)
    w = robot.gravity_wrench(X) + (0 if w_ext is None else w_ext)
    g = robot.geometry
    res = linprog(
        np.ones(robot.n_wires),
        A_eq=A,
        b_eq=-w,
        bounds=list(zip(g.tension_min, g.tension_max, strict=True)),
    )
    assert res.status == 0
    return res.x


def test_gravity_balance_holds_still(robot):
    for X in _random_poses(robot, 20, da_deg=20):
        t = _balancing_tensions(robot, X)
        Xdd = robot.forward_dynamics(X, np.zeros(6), t)
        assert np.abs(Xdd).max() <= 1e-9
        # at rest the tension equals tau
        np.testing.assert_allclose(robot.tensions(X, np.zeros(6), t), t, atol=1e-9)


def test_residual_consistent_with_forward_dynamics(robot):
    poses = _random_poses(robot, 40)
    Xd = RNG.normal(size=(40, 6)) * 0.5
    tau = RNG.uniform(1, 20, (40, 8))
    w = RNG.normal(size=(40, 6))
    Xdd = robot.forward_dynamics(poses, Xd, tau, w)
    assert np.abs(robot.residual(poses, Xd, Xdd, tau, w)).max() < 1e-10
    # and the residual is not trivially zero: a perturbed acceleration violates it
    assert np.abs(robot.residual(poses, Xd, Xdd + 1e-3, tau, w)).max() > 1e-4
    # actuator law: t = tau + M l_ddot + B l_dot
    t = robot.tensions(poses, Xd, tau, w)
    _, ldd = robot.call("wire_rates", poses, Xd, Xdd)
    np.testing.assert_allclose(t, tau + 5.0 * ldd, atol=1e-10)


def test_inverse_dynamics_roundtrip(robot):
    X, Xd = _random_poses(robot, 1)[0], RNG.normal(size=6) * 0.3
    tau = RNG.uniform(1, 20, 8)
    Xdd = robot.forward_dynamics(X, Xd, tau)
    w_wires, f_act = robot.inverse_dynamics(X, Xd, Xdd)
    t = tau + f_act
    np.testing.assert_allclose(robot.structure_matrix(X) @ t, w_wires, atol=1e-10)


def _energy(robot, X, Xd, gravity=True):
    g = robot.geometry
    R = _rot(X[3:])
    omega = robot.euler_rate_map(X) @ Xd[3:]
    c = R @ g.com
    v_c = Xd[:3] + np.cross(omega, c)
    kin = 0.5 * g.mass * v_c @ v_c + 0.5 * omega @ (R @ g.inertia @ R.T) @ omega
    ldot = robot.length_jacobian(X) @ Xd
    kin += 0.5 * np.sum(g.actuator_inertia * ldot**2)
    pot = -g.mass * g.gravity @ (X[:3] + c) if gravity else 0.0
    return kin + pot


@pytest.mark.parametrize("gravity", [False, True])
def test_energy_conserved_with_free_actuators(robot, gravity):
    geo = robot.geometry
    geo = dataclasses.replace(
        geo, com=np.array([0.05, -0.02, 0.03]), gravity=geo.gravity if gravity else np.zeros(3)
    )
    rob = Robot(geo)
    X0 = rob.home + np.r_[0.01, -0.02, 0.0, 0.1, 0.2, -0.1]
    Xd0 = np.r_[0.05, -0.03, 0.02, 0.3, -0.2, 0.25]
    zero = np.zeros(8)

    def rhs(_t, s):
        return np.r_[s[6:], rob.forward_dynamics(s[:6], s[6:], zero)]

    sol = solve_ivp(
        rhs,
        (0, 5.0),
        np.r_[X0, Xd0],
        method="DOP853",
        rtol=1e-11,
        atol=1e-12,
        t_eval=np.linspace(0, 5, 11),
    )
    assert sol.success
    E = np.array([_energy(rob, s[:6], s[6:], gravity) for s in sol.y.T])
    scale = _energy(rob, X0, Xd0, False)  # kinetic energy sets the scale
    assert np.abs(E - E[0]).max() / scale <= 1e-6
    assert np.abs(sol.y[:6, -1] - X0).max() > 1e-2  # it really moved


def test_external_wrench_does_positive_work(robot):
    geo = dataclasses.replace(robot.geometry, gravity=np.zeros(3))
    rob = Robot(geo)
    for w in np.eye(6):
        Xdd = rob.forward_dynamics(rob.home, np.zeros(6), np.zeros(8), w)
        E = np.eye(6)
        E[3:, 3:] = rob.euler_rate_map(rob.home)
        assert w @ (E @ Xdd) > 0  # the wrench's power rate: positive-definite mass matrix


def test_other_reference_point_same_physics(robot):
    g = dataclasses.replace(robot.geometry, com=np.array([0.1, 0.0, -0.02]))
    mid = Robot(g)
    nose_ref = g.attach[0]
    nose = Robot(g.with_reference(nose_ref))
    np.testing.assert_allclose(nose.geometry.attach[0], 0.0)
    for X in _random_poses(mid, 10, da_deg=20):
        R = _rot(X[3:])
        Xn = np.r_[X[:3] + R @ nose_ref, X[3:]]
        np.testing.assert_allclose(nose.lengths(Xn), mid.lengths(X), atol=1e-13)
        t = _balancing_tensions(mid, X)
        assert np.abs(nose.forward_dynamics(Xn, np.zeros(6), t)).max() < 1e-9
        # the min-norm tension set of the two descriptions is the same
        tm = np.linalg.lstsq(mid.structure_matrix(X), -mid.gravity_wrench(X), rcond=None)[0]
        tn = np.linalg.lstsq(nose.structure_matrix(Xn), -nose.gravity_wrench(Xn), rcond=None)[0]
        np.testing.assert_allclose(tn, tm, atol=1e-10)
        # same motion: same tau, same state -> same acceleration of the physical nose point
        Xd = RNG.normal(size=6) * 0.2
        omega = mid.euler_rate_map(X) @ Xd[3:]
        Xdn = np.r_[Xd[:3] + np.cross(omega, R @ nose_ref), Xd[3:]]
        tau = RNG.uniform(1, 20, 8)
        a_mid = mid.forward_dynamics(X, Xd, tau)
        a_nose = nose.forward_dynamics(Xn, Xdn, tau)
        np.testing.assert_allclose(a_nose[3:], a_mid[3:], atol=1e-9)
        E = mid.euler_rate_map(X)
        Edot = (mid.euler_rate_map(X + 1e-6 * Xd) - mid.euler_rate_map(X - 1e-6 * Xd)) / 2e-6
        wdot = E @ a_mid[3:] + Edot @ Xd[3:]
        rn = R @ nose_ref
        acc_nose = a_mid[:3] + np.cross(wdot, rn) + np.cross(omega, np.cross(omega, rn))
        np.testing.assert_allclose(a_nose[:3], acc_nose, atol=1e-6)
        np.testing.assert_allclose(nose.tensions(Xn, Xdn, tau), mid.tensions(X, Xd, tau), atol=1e-9)


def test_twist_form_matches_euler_form(robot):
    for X in _random_poses(robot, 10):
        Xd, tau = RNG.normal(size=6) * 0.3, RNG.uniform(1, 20, 8)
        R = _rot(X[3:])
        E = robot.euler_rate_map(X)
        omega = E @ Xd[3:]
        nud, t = robot.call(
            "forward_dynamics_twist", X[:3], R.T.ravel(), Xd[:3], omega, tau, np.zeros(6)
        )
        Xdd = robot.forward_dynamics(X, Xd, tau)
        Edot = (robot.euler_rate_map(X + 1e-6 * Xd) - robot.euler_rate_map(X - 1e-6 * Xd)) / 2e-6
        np.testing.assert_allclose(nud[:3], Xdd[:3], atol=1e-10)
        np.testing.assert_allclose(nud[3:], E @ Xdd[3:] + Edot @ Xd[3:], atol=1e-7)
        np.testing.assert_allclose(t, robot.tensions(X, Xd, tau), atol=1e-9)


def test_bad_inputs_raise():
    from conftest import PAPER

    rob = Robot.from_file(PAPER)
    with pytest.raises(InputError, match="expected shape"):
        rob.lengths(np.zeros(5))
    with pytest.raises(InputError, match="NaN"):
        rob.lengths(np.r_[0, 0, np.nan, 0, 0, 0])
    with pytest.raises(InputError, match="different lengths"):
        rob.forward_dynamics(np.zeros((3, 6)), np.zeros((4, 6)), np.ones(8))


# --------------------------------------------------------------------------- issue 11
WRAPPERS = ["lengths", "joints", "unit_vectors", "structure_matrix", "length_jacobian"]
BAD_X = [
    ("home", "expected real numbers, got text"),
    (np.zeros(6) + 1j, "expected real numbers, got complex numbers"),
    (np.zeros(6, dtype=bool), "expected real numbers, got booleans"),
    (np.array([0, 0, 1, 0, "a", 0], dtype=object), "expected an array of numbers"),
    ([[0.0] * 6, [0.0] * 5], "expected an array of numbers"),
    (np.full(6, 1e300), "has entries above 1e+150 in magnitude"),
]


@pytest.mark.parametrize(("X", "message"), BAD_X)
@pytest.mark.parametrize("name", WRAPPERS)
def test_wrappers_refuse_non_real_input(robot, name, X, message):
    """Issue 11: strings gave numpy's ValueError, complex numbers were cut to their real part
    silently, 1e300 gave lengths of inf and a structure matrix of zeros."""
    with pytest.raises(InputError) as e:
        getattr(robot, name)(X)
    assert str(e.value) == f"{name}: X: {message}" or message in str(e.value), str(e.value)
    assert message in str(e.value)


@pytest.mark.parametrize("wire", range(8))
def test_zero_length_wire_named(robot, wire):
    """A pose that puts joint i on its base point: lengths are exact (0 for that wire, as
    numpy computes them); everything that needs the wire's direction raises InputError naming
    it (was NaN)."""
    g = robot.geometry
    X = np.zeros(6)
    X[:3] = g.base[wire] - g.attach[wire]
    ell = robot.lengths(X)
    assert ell[wire] == 0.0
    assert np.allclose(ell, np.linalg.norm(g.base - (X[:3] + g.attach), axis=1), atol=1e-15)
    name = g.wire_names[wire]
    calls = {
        "structure_matrix": lambda: robot.structure_matrix(X),
        "unit_vectors": lambda: robot.unit_vectors(X),
        "length_jacobian": lambda: robot.length_jacobian(X),
        "forward_dynamics": lambda: robot.forward_dynamics(X, np.zeros(6), np.ones(8)),
        "inverse_dynamics": lambda: robot.inverse_dynamics(X, np.zeros(6), np.zeros(6)),
        "batched": lambda: robot.structure_matrix(np.stack([robot.home, X])),
    }
    for what, call in calls.items():
        with pytest.raises(InputError, match=f"wire {name} has length zero") as e:
            call()
        assert e.value.wire == name and e.value.wire_index == wire, what
    with pytest.raises(InputError) as e:
        robot.structure_matrix(np.stack([robot.home, X]))
    assert e.value.pose_index == 1


def test_empty_batches_and_overflowing_outputs(robot):
    """Zero poses: empty outputs of the right shape (was CasADi's 'Degenerate map'); inputs
    up to the 1e150 bound are computed (a far pose: unit vectors exactly towards the bases)."""
    assert robot.lengths(np.zeros((0, 6))).shape == (0, 8)
    assert robot.structure_matrix(np.zeros((0, 6))).shape == (0, 6, 8)
    assert robot.forward_dynamics(np.zeros((0, 6)), np.zeros(6), np.ones(8)).shape == (0, 6)
    w, f = robot.inverse_dynamics(np.zeros((0, 6)), np.zeros(6), np.zeros(6))
    assert w.shape == (0, 6) and f.shape == (0, 8)
    X = np.r_[1e140, 0, 0, 0, 0, 0]
    assert np.allclose(robot.unit_vectors(X)[0], -1.0)
