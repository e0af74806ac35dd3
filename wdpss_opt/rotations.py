"""The one home of every rotation formula, numpy and CasADi side by side.

Convention: ``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)`` maps body-frame vectors to the fixed frame.
Angles are in radians, ordered ``(roll, pitch, yaw)`` as in the pose ``X[3:6]``.
The angular velocity in the fixed frame is ``omega = E(att) @ att_dot``; ``E`` is singular at
pitch = +/-90 degrees (``det E = cos(pitch)``).

Every formula comes as a pair: ``*_np`` (plain numpy; ``(3,)`` or ``(N, 3)`` where stated)
and ``*_sym`` (CasADi SX/MX/DM, or numpy scalars, returning CasADi matrices).
``tests/test_rotations.py`` checks each pair against each other and against an independent
reference (scipy, finite
differences). Contents:

* Z-Y-X rotation ``rot_zyx``; angles back from a matrix ``euler_zyx_from_matrix`` (numpy).
* Euler-rate map ``euler_rate_map`` (E), its time derivative ``euler_rate_map_dot`` and its
  inverse ``euler_rates`` (``att_dot = E^-1 omega``).
* ``skew`` (``[w]x``), SO(3) ``so3_exp`` (Rodrigues) and ``so3_log`` (rotation vector).
* ``rotation_angle`` (|log R|, atan2 form) and ``attack_angle`` (wind along +x), numpy.
* ``wrap_angles`` to (-pi, pi]; ``wrap_angles_mod_sym``: the CasADi form of ``wrap_angles_np``
  itself (same floating-point operations, bit-identical results).
* ``inertia_about_point``: the parallel-axis theorem, inertia about a point offset from the
  centre of mass.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from .errors import InputError

__all__ = [
    "attack_angle",
    "euler_angle_distance",
    "euler_rate_map_dot_np",
    "euler_rate_map_dot_sym",
    "euler_rate_map_np",
    "euler_rate_map_sym",
    "euler_rates_np",
    "euler_rates_sym",
    "euler_zyx_from_matrix",
    "inertia_about_point_np",
    "inertia_about_point_sym",
    "rot_zyx_np",
    "rot_zyx_sym",
    "rotation_angle",
    "skew_np",
    "skew_sym",
    "so3_exp_np",
    "so3_exp_sym",
    "so3_log_np",
    "so3_log_sym",
    "wrap_angles_mod_sym",
    "wrap_angles_np",
    "wrap_angles_sym",
]


# ---------------------------------------------------------------------------- Z-Y-X rotation
def _rot_rows(cr, sr, cp, sp, cy, sy) -> list[list]:
    return [
        [cp * cy, cy * sp * sr - sy * cr, sy * sr + cy * sp * cr],
        [cp * sy, cy * cr + sr * sp * sy, sp * sy * cr - cy * sr],
        [-sp, sr * cp, cp * cr],
    ]


def rot_zyx_sym(att) -> ca.SX:
    """Rotation matrix body -> fixed for Z-Y-X angles ``att = (roll, pitch, yaw)`` (CasADi)."""
    rows = _rot_rows(
        ca.cos(att[0]),
        ca.sin(att[0]),
        ca.cos(att[1]),
        ca.sin(att[1]),
        ca.cos(att[2]),
        ca.sin(att[2]),
    )
    return ca.vertcat(*[ca.horzcat(*r) for r in rows])


def rot_zyx_np(att: np.ndarray) -> np.ndarray:
    """Numpy rotation matrices for ``att`` of shape (3,) -> (3, 3) or (N, 3) -> (N, 3, 3)."""
    a = np.asarray(att, dtype=float)
    c, s = np.cos(a), np.sin(a)
    rows = _rot_rows(c[..., 0], s[..., 0], c[..., 1], s[..., 1], c[..., 2], s[..., 2])
    return np.moveaxis(np.array(rows), (0, 1), (-2, -1))


def euler_zyx_from_matrix(R: np.ndarray) -> np.ndarray:
    """Z-Y-X angles ``(roll, pitch, yaw)`` of rotation matrices (3, 3) or (N, 3, 3).

    Pitch is returned in [-pi/2, pi/2]; at pitch = +/-pi/2 roll and yaw are not unique and the
    split returned is free of NaNs but arbitrary.
    """
    R = np.asarray(R, dtype=float)
    pitch = np.arctan2(-R[..., 2, 0], np.hypot(R[..., 0, 0], R[..., 1, 0]))
    yaw = np.arctan2(R[..., 1, 0], R[..., 0, 0])
    roll = np.arctan2(R[..., 2, 1], R[..., 2, 2])
    return np.stack([roll, pitch, yaw], axis=-1)


# ---------------------------------------------------------------------------- Euler-rate map
def _e_rows(cp, sp, cy, sy) -> list[list]:
    return [[cp * cy, -sy, 0.0], [cp * sy, cy, 0.0], [-sp, 0.0, 1.0]]


def euler_rate_map_sym(att) -> ca.SX:
    """``E(att)`` with ``omega_fixed = E @ (roll_dot, pitch_dot, yaw_dot)`` (CasADi)."""
    rows = _e_rows(ca.cos(att[1]), ca.sin(att[1]), ca.cos(att[2]), ca.sin(att[2]))
    return ca.vertcat(*[ca.horzcat(*r) for r in rows])


def euler_rate_map_np(att: np.ndarray) -> np.ndarray:
    """``E(att)`` (3, 3) for one attitude (3,) (numpy)."""
    return np.array(_e_rows(math.cos(att[1]), math.sin(att[1]), math.cos(att[2]), math.sin(att[2])))


def euler_rate_map_dot_sym(att, attd) -> ca.SX:
    """``d/dt E(att)`` along the angle rates ``attd`` (CasADi)."""
    return ca.jtimes(euler_rate_map_sym(att), att, attd)


def euler_rate_map_dot_np(att: np.ndarray, attd: np.ndarray) -> np.ndarray:
    """``d/dt E(att)`` along the angle rates ``attd`` (3, 3) (numpy)."""
    cp, sp = math.cos(att[1]), math.sin(att[1])
    cy, sy = math.cos(att[2]), math.sin(att[2])
    dEp = np.array([[-sp * cy, 0, 0], [-sp * sy, 0, 0], [-cp, 0, 0]])
    dEy = np.array([[-cp * sy, -cy, 0], [cp * cy, -sy, 0], [0, 0, 0]])
    return attd[1] * dEp + attd[2] * dEy


def _rates(cp, sp, cy, sy, omega) -> tuple:
    roll_d = (cy * omega[0] + sy * omega[1]) / cp
    return roll_d, -sy * omega[0] + cy * omega[1], omega[2] + sp * roll_d


def euler_rates_sym(att, omega) -> ca.SX:
    """Closed-form ``E(att)^-1 omega`` (CasADi; singular at pitch = +/-90 deg)."""
    return ca.vertcat(
        *_rates(ca.cos(att[1]), ca.sin(att[1]), ca.cos(att[2]), ca.sin(att[2]), omega)
    )


def euler_rates_np(att: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """Z-Y-X angle rates from the fixed-frame angular velocity (numpy, one attitude).

    Raises :class:`~wdpss_opt.errors.InputError` at pitch = +/-90 degrees, where they are
    undefined.
    """
    cp = math.cos(att[1])
    if abs(cp) < 1e-9:
        raise InputError("euler_rates: pitch is +/-90 degrees, Euler rates are undefined")
    return np.array(_rates(cp, math.sin(att[1]), math.cos(att[2]), math.sin(att[2]), omega))


# ---------------------------------------------------------------------------- SO(3)
def skew_np(w: np.ndarray) -> np.ndarray:
    """``[w]x`` with ``[w]x v = w x v`` (numpy): (3,) -> (3, 3), (..., 3) -> (..., 3, 3)."""
    w = np.asarray(w, dtype=float)
    x, y, z = w[..., 0], w[..., 1], w[..., 2]
    o = np.zeros_like(x)
    return np.stack(
        [np.stack([o, -z, y], -1), np.stack([z, o, -x], -1), np.stack([-y, x, o], -1)], -2
    )


def skew_sym(w) -> ca.SX:
    """``[w]x`` (3, 3) with ``[w]x v = w x v`` (CasADi)."""
    return ca.skew(w)


def so3_exp_np(w: np.ndarray) -> np.ndarray:
    """Rotation matrix ``exp([w]x)`` of a rotation vector w (rad), Rodrigues' formula."""
    w = np.asarray(w, dtype=float)
    th = float(np.linalg.norm(w))
    K = skew_np(w)
    if th < 1e-8:
        return np.eye(3) + K + 0.5 * K @ K
    return np.eye(3) + math.sin(th) / th * K + (1.0 - math.cos(th)) / th**2 * K @ K


def so3_exp_sym(w) -> ca.SX:
    """``exp([w]x)`` (CasADi), Rodrigues' formula with exact series near zero."""
    th2 = ca.dot(w, w)
    th = ca.sqrt(th2)
    small = th < 1e-4
    a = ca.if_else(small, 1.0 - th2 / 6.0, ca.sin(th) / (th + small))
    b = ca.if_else(small, 0.5 - th2 / 24.0, (1.0 - ca.cos(th)) / (th2 + small))
    K = ca.skew(w)
    return ca.DM.eye(3) + a * K + b * ca.mtimes(K, K)


def so3_log_np(R: np.ndarray) -> np.ndarray:
    """Rotation vector w (rad) with ``exp([w]x) = R``, |w| <= pi; R of shape (3, 3) or (N, 3, 3)."""
    R = np.asarray(R, dtype=float)
    if R.ndim == 3:
        return np.array([so3_log_np(r) for r in R])
    c = np.clip(0.5 * (np.trace(R) - 1.0), -1.0, 1.0)
    th = math.acos(c)
    vee = 0.5 * np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if th < 1e-6:
        return vee * (1.0 + th**2 / 6.0)
    if th < math.pi - 1e-4:
        return vee * th / math.sin(th)
    # Near pi: axis from the symmetric part.
    B = 0.25 * (R + R.T) + 0.5 * np.eye(3)  # = a a^T + O(1 + cos th)
    k = int(np.argmax(np.diag(B)))
    axis = B[:, k] / math.sqrt(max(B[k, k], 1e-300))
    if np.dot(axis, vee) < 0:
        axis = -axis
    return axis * th


def so3_log_sym(R) -> ca.SX:
    """Rotation vector of R (CasADi, valid for |w| < pi); exact series near the identity."""
    c = ca.fmin(ca.fmax(0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0), -1.0), 1.0)
    th = ca.acos(c)
    small = th < 1e-4
    factor = ca.if_else(small, 1.0 + th**2 / 6.0, th / (ca.sin(th) + small))
    vee = 0.5 * ca.vertcat(R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1])
    return factor * vee


def rotation_angle(R: np.ndarray) -> np.ndarray:
    """Angle (rad, in [0, pi]) of rotations (3, 3) or (N, 3, 3): ``atan2(|vee(R - R^T)| / 2,
    (tr R - 1) / 2)``, accurate for tiny angles (unlike ``arccos``)."""
    R = np.asarray(R, dtype=float)
    vee = np.stack(
        [R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]],
        axis=-1,
    )
    s = 0.5 * np.linalg.norm(vee, axis=-1)
    c = 0.5 * (np.trace(R, axis1=-2, axis2=-1) - 1.0)
    return np.arctan2(s, c)


def euler_angle_distance(a, b, limit: float | None = None) -> float:
    """SO(3) angle (rad) between the rotations of the Z-Y-X Euler angles ``a`` and ``b`` (3
    each), or an upper bound of it that is at most ``limit``.

    The sum of the three wrapped Euler-angle differences bounds the angle (each factor of
    ``R = Rz Ry Rx`` is a rotation by its angle and the metric is bi-invariant); when that sum
    is at most ``limit`` it is returned (about 20 times cheaper on plain floats than the exact
    angle), else the exact :func:`rotation_angle`. So ``euler_angle_distance(a, b, lim) > lim``
    exactly when the angle exceeds ``lim``; with ``limit=None`` the angle is exact. A NaN or
    infinite angle gives NaN (then ``> lim`` and ``<= lim`` are both False: callers test
    finiteness first, or read "not within" as lost).
    """
    x, y = [float(v) for v in a], [float(v) for v in b]
    bound = sum(abs((x[i] - y[i] + math.pi) % (2 * math.pi) - math.pi) for i in range(3))
    if limit is not None and bound <= limit:
        return bound
    return float(rotation_angle(rot_zyx_np(np.asarray(y)).T @ rot_zyx_np(np.asarray(x))))


def attack_angle(R: np.ndarray) -> np.ndarray:
    """Attack angle (rad) ``atan2(R[0, 2], R[0, 0])`` of rotations (3, 3) or (N, 3, 3).

    It is the aero model's alpha at zero sideslip (wind along +x, ``docs/aero.md``) and equals
    the pitch when roll and yaw are zero; it has no singularity at pitch = +/-90 degrees.
    """
    R = np.asarray(R, dtype=float)
    return np.arctan2(R[..., 0, 2], R[..., 0, 0])


# ---------------------------------------------------------------------------- angles, inertia
def wrap_angles_np(d: np.ndarray) -> np.ndarray:
    """Angles (rad) wrapped to [-pi, pi) by ``(d + pi) mod 2 pi - pi`` (numpy, any shape)."""
    return (np.asarray(d, dtype=float) + np.pi) % (2 * np.pi) - np.pi


def wrap_angles_sym(d) -> ca.SX:
    """Angles (rad) wrapped to (-pi, pi] by ``atan2(sin d, cos d)`` (CasADi, smooth away from
    pi; equal to :func:`wrap_angles_np` except exactly at +/-pi)."""
    return ca.atan2(ca.sin(d), ca.cos(d))


def wrap_angles_mod_sym(d) -> ca.SX:
    """Angles (rad) wrapped to [-pi, pi) by numpy's floor-mod rule ``(d + pi) mod 2 pi - pi``
    (CasADi): the operations of :func:`wrap_angles_np` (``fmod``, then ``+ 2 pi`` when the
    remainder is negative, as numpy's ``%`` does), so its results are bit-identical to the
    numpy form's. Piecewise linear, derivative 1 away from the jumps at odd multiples of pi;
    use :func:`wrap_angles_sym` where a smooth expression is wanted."""
    two_pi = 2 * np.pi
    m = ca.fmod(d + np.pi, two_pi)
    return ca.if_else(m < 0, m + two_pi, m) - np.pi


def inertia_about_point_np(inertia_c: np.ndarray, mass: float, c: np.ndarray) -> np.ndarray:
    """Inertia (kg m^2, 3 x 3) about a point O from the inertia about the centre of mass and the
    offset ``c`` (m) of the centre of mass from O, in the same axes (parallel-axis theorem):
    ``I_O = I_c + m (|c|^2 I - c c^T)``."""
    c = np.asarray(c, dtype=float)
    return np.asarray(inertia_c, dtype=float) + mass * (float(c @ c) * np.eye(3) - np.outer(c, c))


def inertia_about_point_sym(inertia_c, mass, c) -> ca.SX:
    """CasADi form of :func:`inertia_about_point_np`."""
    return inertia_c + mass * (ca.dot(c, c) * ca.DM.eye(3) - ca.mtimes(c, c.T))
