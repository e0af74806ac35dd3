"""Z-Y-X Euler angles (the paper's T matrix) and their rate maps, for CasADi and numpy.

Convention: ``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)`` maps body-frame vectors to the fixed frame.
Angles are in radians, ordered ``(roll, pitch, yaw)`` as in the pose ``X[3:6]``.
The angular velocity in the fixed frame is ``omega = E(att) @ att_dot``; ``E`` is singular at
pitch = +/-90 degrees (``det E = cos(pitch)``).

The ``*_sym`` functions accept CasADi SX/MX/DM (or numpy scalars) and return CasADi matrices;
the ``*_np`` functions are plain numpy and accept ``(3,)`` or ``(N, 3)``.
"""

from __future__ import annotations

import casadi as ca
import numpy as np


def rot_zyx_sym(att) -> ca.SX:
    """Rotation matrix body -> fixed for Z-Y-X angles ``att = (roll, pitch, yaw)`` (CasADi)."""
    cr, sr = ca.cos(att[0]), ca.sin(att[0])
    cp, sp = ca.cos(att[1]), ca.sin(att[1])
    cy, sy = ca.cos(att[2]), ca.sin(att[2])
    return ca.vertcat(
        ca.horzcat(cp * cy, cy * sp * sr - sy * cr, sy * sr + cy * sp * cr),
        ca.horzcat(cp * sy, cy * cr + sr * sp * sy, sp * sy * cr - cy * sr),
        ca.horzcat(-sp, sr * cp, cp * cr),
    )


def euler_rate_map_sym(att) -> ca.SX:
    """``E(att)`` with ``omega_fixed = E @ (roll_dot, pitch_dot, yaw_dot)`` (CasADi)."""
    cp, sp = ca.cos(att[1]), ca.sin(att[1])
    cy, sy = ca.cos(att[2]), ca.sin(att[2])
    return ca.vertcat(
        ca.horzcat(cp * cy, -sy, 0),
        ca.horzcat(cp * sy, cy, 0),
        ca.horzcat(-sp, 0, 1),
    )


def rot_zyx_np(att: np.ndarray) -> np.ndarray:
    """Numpy rotation matrices for ``att`` of shape (3,) -> (3, 3) or (N, 3) -> (N, 3, 3)."""
    a = np.asarray(att, dtype=float)
    cr, sr = np.cos(a[..., 0]), np.sin(a[..., 0])
    cp, sp = np.cos(a[..., 1]), np.sin(a[..., 1])
    cy, sy = np.cos(a[..., 2]), np.sin(a[..., 2])
    rows = [
        [cp * cy, cy * sp * sr - sy * cr, sy * sr + cy * sp * cr],
        [cp * sy, cy * cr + sr * sp * sy, sp * sy * cr - cy * sr],
        [-sp, sr * cp, cp * cr],
    ]
    return np.moveaxis(np.array(rows), (0, 1), (-2, -1))


def euler_zyx_from_matrix(R: np.ndarray) -> np.ndarray:
    """Z-Y-X angles ``(roll, pitch, yaw)`` of rotation matrices (3, 3) or (N, 3, 3).

    Pitch is returned in [-pi/2, pi/2]; at pitch = +/-pi/2 roll and yaw are not unique and the
    split returned is ``yaw = 0``-free of NaNs but arbitrary.
    """
    R = np.asarray(R, dtype=float)
    pitch = np.arctan2(-R[..., 2, 0], np.hypot(R[..., 0, 0], R[..., 1, 0]))
    yaw = np.arctan2(R[..., 1, 0], R[..., 0, 0])
    roll = np.arctan2(R[..., 2, 1], R[..., 2, 2])
    return np.stack([roll, pitch, yaw], axis=-1)
