"""The one home of the rotation formulas: each numpy / CasADi pair agrees, and each agrees with an
independent reference (scipy's Rotation, finite differences, the defining identity)."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from wdpss_opt import rotations as rot
from wdpss_opt.aero import AeroModel
from wdpss_opt.errors import InputError

RNG = np.random.default_rng(20261216)
ATTS = np.vstack([RNG.uniform(-1.4, 1.4, (40, 3)), [[0.0, 0.0, 0.0], [0.3, -1.5, 2.9]]])


def _sym(fn, *args):
    """Evaluate a ``*_sym`` function numerically through an SX Function (not on DM directly, so
    the symbolic path is the one tested)."""
    syms = [
        ca.SX.sym(f"a{i}", *np.shape(a)) if np.ndim(a) else ca.SX.sym(f"a{i}")
        for i, a in enumerate(args)
    ]
    f = ca.Function("f", syms, [fn(*syms)])
    return np.array(f(*args))


def test_rot_zyx_pair_and_scipy():
    for att in ATTS:
        R = rot.rot_zyx_np(att)
        np.testing.assert_allclose(_sym(rot.rot_zyx_sym, att), R, atol=1e-15)
        ref = Rotation.from_euler("ZYX", att[::-1]).as_matrix()  # intrinsic yaw, pitch, roll
        np.testing.assert_allclose(R, ref, atol=1e-14)
    batch = rot.rot_zyx_np(ATTS)
    np.testing.assert_allclose(batch[5], rot.rot_zyx_np(ATTS[5]), atol=0)
    back = rot.euler_zyx_from_matrix(batch)
    np.testing.assert_allclose(rot.rot_zyx_np(back), batch, atol=1e-13)


def test_euler_rate_map_pair_and_finite_difference():
    """omega from R_dot R^T = [omega]x along a path, against E(att) att_dot."""
    h = 1e-6
    for att in ATTS[:20]:
        attd = RNG.normal(size=3)
        E = rot.euler_rate_map_np(att)
        np.testing.assert_allclose(_sym(rot.euler_rate_map_sym, att), E, atol=1e-15)
        Rd = (rot.rot_zyx_np(att + h * attd) - rot.rot_zyx_np(att - h * attd)) / (2 * h)
        W = Rd @ rot.rot_zyx_np(att).T
        omega = np.array([W[2, 1], W[0, 2], W[1, 0]])
        np.testing.assert_allclose(E @ attd, omega, atol=1e-8)


def test_euler_rate_map_dot_pair_and_finite_difference():
    h = 1e-6
    for att in ATTS[:20]:
        attd = RNG.normal(size=3)
        Ed = rot.euler_rate_map_dot_np(att, attd)
        np.testing.assert_allclose(_sym(rot.euler_rate_map_dot_sym, att, attd), Ed, atol=1e-14)
        fd = (rot.euler_rate_map_np(att + h * attd) - rot.euler_rate_map_np(att - h * attd)) / (
            2 * h
        )
        np.testing.assert_allclose(Ed, fd, atol=1e-8)


def test_euler_rates_pair_invert_the_rate_map():
    for att in ATTS[:-1]:
        attd = RNG.normal(size=3)
        omega = rot.euler_rate_map_np(att) @ attd
        np.testing.assert_allclose(rot.euler_rates_np(att, omega), attd, atol=1e-10)
        np.testing.assert_allclose(_sym(rot.euler_rates_sym, att, omega).ravel(), attd, atol=1e-10)
    with pytest.raises(InputError, match="90"):
        rot.euler_rates_np(np.r_[0.0, math.pi / 2, 0.0], np.ones(3))


def test_skew_pair_is_the_cross_product():
    for _ in range(10):
        w, v = RNG.normal(size=3), RNG.normal(size=3)
        np.testing.assert_allclose(rot.skew_np(w) @ v, np.cross(w, v), atol=1e-15)
        np.testing.assert_allclose(_sym(rot.skew_sym, w), rot.skew_np(w), atol=0)


@pytest.mark.parametrize("th", [0.0, 1e-9, 1e-5, 3e-4, 0.3, 2.0, math.pi - 1e-3])
def test_so3_exp_log_pairs_and_scipy(th):
    axis = RNG.normal(size=3)
    w = th * axis / np.linalg.norm(axis)
    R = rot.so3_exp_np(w)
    np.testing.assert_allclose(R, Rotation.from_rotvec(w).as_matrix(), atol=1e-14)
    np.testing.assert_allclose(_sym(rot.so3_exp_sym, w), R, atol=1e-14)
    np.testing.assert_allclose(rot.so3_log_np(R), w, atol=1e-7 * max(1, th))
    if th < math.pi - 1e-2:  # the CasADi log is for |w| < pi (controller errors)
        np.testing.assert_allclose(_sym(rot.so3_log_sym, R).ravel(), w, atol=1e-9)


def test_so3_log_near_pi_and_batches():
    w = np.r_[0.0, 0.0, math.pi - 1e-6]
    np.testing.assert_allclose(rot.so3_log_np(rot.so3_exp_np(w)), w, atol=1e-6)
    Rs = np.array([rot.so3_exp_np(RNG.normal(size=3) * 0.5) for _ in range(5)])
    np.testing.assert_allclose(rot.so3_log_np(Rs)[3], rot.so3_log_np(Rs[3]), atol=0)
    angles = rot.rotation_angle(Rs)
    np.testing.assert_allclose(angles, np.linalg.norm(rot.so3_log_np(Rs), axis=1), atol=1e-12)
    tiny = rot.so3_exp_np(np.r_[1e-10, 0.0, 0.0])
    assert rot.rotation_angle(tiny) == pytest.approx(1e-10, rel=1e-6)  # atan2 form, not arccos


def test_wrap_angles_pair():
    d = np.r_[RNG.uniform(-20, 20, 50), 0.0, 3.0, -3.0]
    a = rot.wrap_angles_np(d)
    assert np.all(a >= -math.pi) and np.all(a < math.pi)
    np.testing.assert_allclose(np.sin(a), np.sin(d), atol=1e-12)  # same angle
    np.testing.assert_allclose(np.cos(a), np.cos(d), atol=1e-12)
    np.testing.assert_allclose(_sym(rot.wrap_angles_sym, d).ravel(), a, atol=1e-12)


def test_inertia_about_point_pair_and_point_masses():
    """Point masses: inertia about O summed directly equals the parallel-axis formula."""
    pts = RNG.normal(size=(6, 3))
    ms = RNG.uniform(0.1, 1.0, 6)
    com = ms @ pts / ms.sum()

    def inertia(about):
        r = pts - about
        return sum(m * (q @ q * np.eye(3) - np.outer(q, q)) for m, q in zip(ms, r, strict=True))

    c = com - np.zeros(3)  # the centre of mass seen from O = origin
    I_O = rot.inertia_about_point_np(inertia(com), ms.sum(), c)
    np.testing.assert_allclose(I_O, inertia(np.zeros(3)), atol=1e-12)
    np.testing.assert_allclose(
        _sym(rot.inertia_about_point_sym, inertia(com), ms.sum(), c), I_O, atol=1e-12
    )


def test_attack_angle_is_the_aero_models_alpha():
    aero = AeroModel.from_file()
    X = np.column_stack(
        [
            np.zeros((200, 3)),
            RNG.uniform(-0.3, 0.3, 200),
            RNG.uniform(-1.5, 1.5, 200),
            RNG.uniform(-0.3, 0.3, 200),
        ]
    )
    alpha, _ = aero.angles(X)
    np.testing.assert_allclose(rot.attack_angle(rot.rot_zyx_np(X[:, 3:])), alpha, atol=1e-12)
    pure = np.zeros((5, 3))
    pure[:, 1] = [-1.5, -0.5, 0.0, 0.7, math.pi / 2]
    np.testing.assert_allclose(rot.attack_angle(rot.rot_zyx_np(pure)), pure[:, 1], atol=1e-12)


def test_euler_angle_distance_bounds_the_angle_and_is_exact_past_the_limit():
    """Against scipy's magnitude of R_b^T R_a on 4000 random pairs (angles to +/-4 rad, so the
    wrap is needed): with no limit the angle to 1e-12; with a limit, the answer is at least
    the true angle, and it exceeds the limit exactly when the true angle does."""
    rng = np.random.default_rng(8)
    for k in range(4000):
        a = rng.uniform(-4, 4, 3)
        b = a + rng.normal(0, 10 ** rng.uniform(-4, 0.5), 3)
        Ra = Rotation.from_euler("ZYX", a[::-1])
        Rb = Rotation.from_euler("ZYX", b[::-1])
        true = (Rb.inv() * Ra).magnitude()
        assert rot.euler_angle_distance(a, b) == pytest.approx(true, abs=1e-12)
        lim = float(rng.uniform(0, 1.5))
        d = rot.euler_angle_distance(a, b, lim)
        assert d >= true - 1e-12
        if abs(true - lim) > 1e-9:
            assert (d > lim) == (true > lim), (k, a, b, lim, d, true)
