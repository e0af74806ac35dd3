"""What a forced-oscillation test should find: the aero model's own derivatives, in the form
the first-harmonic reduction measures them.

* Static: the describing-function slope of the model's static coefficient over the actual
  amplitude, ``(1 / (pi A)) integral_0^{2 pi} C(theta0 + A sin(phi)) sin(phi) dphi`` (per rad of
  the rig's angle; the in-phase first harmonic of a sinusoidal motion), beside the local slope
  ``dC/dtheta`` at the mean. They differ where the curve bends within the amplitude (the F-15's
  Cm near 10 deg); the describing slope is what an oscillation measures, so it is ``truth``.
* Damping: ``(1 / pi) integral D(theta0 + A sin(phi)) cos^2(phi) dphi`` of the model's rate
  derivatives ``D`` (pitch: Cmq + Cmalphadot; yaw: Cnr), which is ``D`` itself where the table is
  constant in alpha (the shipped data).
* Signs: the flow angle and the body rate in terms of the rig's angle and rate
  (:func:`flow_signs`), read off :meth:`wdpss_opt.aero.AeroModel.flow` numerically, not assumed.

The quadratures use a uniform grid on the periodic ``phi`` (the trapezoidal rule, exact to
machine precision for smooth periodic integrands of this size).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = [
    "DERIVATIVES",
    "axis_poses",
    "damping_truth",
    "flow_signs",
    "static_coefficient",
    "static_truth",
]

#: Per axis: (static derivative, damping derivative, flow angle, body rate, static coefficient).
DERIVATIVES = {
    "pitch": ("Cm_alpha", "Cmq_plus_Cmalphadot", "alpha", "q", "Cm"),
    "yaw": ("Cn_beta", "Cnr", "beta", "r", "Cn"),
}
#: Points of the quadratures over one period of phi.
QUADRATURE_POINTS = 512
#: Step (rad) of the central differences of the local slope and the signs.
_H = 1e-4


def axis_poses(X0: Any, index: int, angles: np.ndarray) -> np.ndarray:
    """Poses (N, 6): ``X0`` with its angle ``index`` set to each of ``angles`` (rad)."""
    X = np.tile(np.asarray(X0, dtype=float), (angles.size, 1))
    X[:, index] = angles
    return X


def flow_signs(aero: Any, X0: Any, index: int, axis: str, V: float) -> tuple[float, float]:
    """``(d angle / d theta, d rate / d theta_dot)`` at the pose ``X0``: the flow angle (alpha
    for pitch, beta for yaw) per rad of the rig's angle ``X[index]``, the body rate (q, r) per
    rad/s of its rate. Pitch at zero roll and yaw: (1, 1); yaw at zero pitch: (1, -1) (the
    aircraft's z axis points down, the rig's up)."""
    _, _, ang, rate, _ = DERIVATIVES[axis]
    th = np.array([X0[index] - _H, X0[index] + _H])
    fl = aero.flow(axis_poses(X0, index, th), V)
    s_angle = (fl[ang][1] - fl[ang][0]) / (2 * _H)
    Xd = np.zeros(6)
    Xd[index] = 1.0
    s_rate = aero.flow(np.asarray(X0, dtype=float), V, Xd)[rate]
    return float(s_angle), float(s_rate)


def static_coefficient(aero: Any, X: np.ndarray, axis: str) -> np.ndarray:
    """The model's static moment coefficient (Cm for pitch, Cn for yaw) at poses ``X``."""
    alpha, beta = aero.angles(X)
    return np.asarray(aero.coefficients(alpha, beta)[DERIVATIVES[axis][4]], dtype=float)


def static_truth(
    aero: Any, X0: Any, index: int, axis: str, amplitude: float, V: float
) -> dict[str, float]:
    """The static derivative (per rad of the flow angle): ``describing`` (the first-harmonic
    slope over ``amplitude`` rad about the angle of ``X0``) and ``local`` (the slope at it)."""
    s_angle, _ = flow_signs(aero, X0, index, axis, V)
    phi = 2 * math.pi * np.arange(QUADRATURE_POINTS) / QUADRATURE_POINTS
    C = static_coefficient(aero, axis_poses(X0, index, X0[index] + amplitude * np.sin(phi)), axis)
    describing = 2.0 * np.mean(C * np.sin(phi)) / amplitude
    th = np.array([X0[index] - _H, X0[index] + _H])
    Cl = static_coefficient(aero, axis_poses(X0, index, th), axis)
    local = (Cl[1] - Cl[0]) / (2 * _H)
    return {"describing": float(describing / s_angle), "local": float(local / s_angle)}


def damping_truth(aero: Any, X0: Any, index: int, axis: str, amplitude: float) -> dict[str, float]:
    """The damping derivative: ``describing`` (the cos^2-weighted mean over the cycle) and
    ``local`` (at the mean angle). Pitch: Cmq + Cmalphadot; yaw: Cnr (the model has no
    Cn_beta_dot, so the yaw damping sum Cnr - Cn_beta_dot cos(alpha) is Cnr)."""
    phi = 2 * math.pi * np.arange(QUADRATURE_POINTS) / QUADRATURE_POINTS
    X = axis_poses(X0, index, X0[index] + amplitude * np.sin(phi))
    alpha, _ = aero.angles(X)
    alpha0, _ = aero.angles(np.asarray(X0, dtype=float))

    def D(a: Any) -> np.ndarray:
        d = aero.damping_derivatives(a)
        return d["Cmq"] + d["Cmalphadot"] if axis == "pitch" else d["Cnr"]

    describing = 2.0 * np.mean(D(alpha) * np.cos(phi) ** 2)
    return {"describing": float(describing), "local": float(D(alpha0))}
