"""The rig as a wind-tunnel balance: aerodynamic wrench from measured tensions and pose.

Statics with motion (``docs/model.md``): ``A(X) t + w_grav(X) + w_aero + w_inertial = 0``, so

    w_aero = -(A(X) t + w_grav(X) + w_inertial(X, Xd, Xdd)) = w_wires(X, Xd, Xdd) - A(X) t

with ``w_wires`` from :meth:`Robot.inverse_dynamics` (the wrench the wires must make for the
motion with no aerodynamic load). Force, then moment about the reference point, fixed frame.

Uncertainty, first order: with tension noise covariance ``S_t`` (N^2) and pose noise covariance
``S_X`` (m^2, rad^2), ``cov(w_aero) = A S_t A^T + J_X S_X J_X^T`` where ``J_X = d w_aero / d X``
(at the measured tensions) is taken exactly with CasADi. Rate and acceleration estimates are
taken as exact (set them to zero for a static balance).

State: the CasADi Function (and its maps per batch size) is built once per robot and kept by
the robot (:meth:`Robot.derived <wdpss_opt.model.Robot.derived>`); it is evaluated through
CasADi's ordinary call, which allocates per call, so threads may share the robot.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from .errors import InputError
from .model.arrays import nonfinite_error, real_array


@dataclass(frozen=True)
class AeroEstimate:
    """Estimated aerodynamic wrench (6,) or (N, 6) and its covariance (6, 6) or (N, 6, 6)."""

    wrench: np.ndarray
    covariance: np.ndarray

    @property
    def sigma(self) -> np.ndarray:
        """Standard deviations of the six components (N, N m)."""
        return np.sqrt(np.diagonal(self.covariance, axis1=-2, axis2=-1))


def _function(robot) -> ca.Function:
    """``(X, Xd, Xdd, t) -> (w_aero, J_X, A)``, built once per robot (robot.derived)."""

    def build():
        n = robot.n_wires
        X, Xd, Xdd = ca.SX.sym("X", 6), ca.SX.sym("Xd", 6), ca.SX.sym("Xdd", 6)
        t = ca.SX.sym("t", n)
        A = robot.functions["structure_matrix"](X)
        w_wires, _ = robot.functions["inverse_dynamics"](X, Xd, Xdd, ca.DM.zeros(6))
        w = w_wires - ca.mtimes(A, t)
        J = ca.jacobian(w, X)
        return ca.Function(
            "aero_balance",
            [X, Xd, Xdd, t],
            [w, ca.reshape(J, -1, 1), ca.reshape(A, -1, 1)],
            ["X", "Xd", "Xdd", "t"],
            ["w_aero", "J_X", "A"],
        )

    return robot.derived("balance.aero", build)


def _mapped(robot, N: int) -> ca.Function:
    """:func:`_function` mapped over N poses, built once per (robot, N)."""
    return robot.derived(("balance.aero_map", N), lambda: _function(robot).map(N, "serial"))


def _cov(name: str, value, k: int, N: int) -> np.ndarray:
    """Noise description -> covariance (N, k, k): scalar/(k,) std devs or (k, k) covariance."""
    a = real_array(name, value)
    if not np.all(np.abs(a) <= 1e100):
        raise InputError(f"{name}: contains NaN, inf or entries above 1e100")
    if a.ndim == 0 or a.shape == (k,):
        if np.any(a < 0):
            raise InputError(f"{name}: standard deviations must be >= 0")
        c = np.diag(np.broadcast_to(a, (k,)) ** 2)
    elif a.shape == (k, k):
        if not np.allclose(a, a.T, atol=1e-12 * max(1.0, np.abs(a).max())):
            raise InputError(f"{name}: covariance must be symmetric")
        if np.linalg.eigvalsh(a).min() < -1e-12 * max(1.0, np.abs(a).max()):
            raise InputError(f"{name}: covariance must be positive semidefinite")
        c = a
    else:
        raise InputError(
            f"{name}: expected a scalar, ({k},) standard deviations or a ({k}, {k}) "
            f"covariance, got shape {a.shape}"
        )
    return np.broadcast_to(c, (N, k, k))


def _batch(name: str, v, k: int) -> tuple[np.ndarray, bool]:
    a = real_array(name, v)
    if a.ndim == 1 and a.shape[0] == k:
        return a[None], False
    if a.ndim == 2 and a.shape[1] == k:
        return a, True
    raise InputError(f"{name}: expected shape ({k},) or (N, {k}), got {a.shape}")


def estimate_aero(robot, X, t, Xd=None, Xdd=None, sigma_t=0.0, sigma_X=0.0) -> AeroEstimate:
    """Aerodynamic wrench from measured tensions ``t`` (n,) or (N, n) at measured pose ``X``.

    Args:
        X: pose (6,) or (N, 6) (m, rad). ``Xd``, ``Xdd``: Euler-angle rates and accelerations
            (default 0, a static balance).
        t: measured wire tensions, N.
        sigma_t: tension noise: a standard deviation (N, scalar or (n,)) or an (n, n) covariance.
        sigma_X: pose noise: standard deviations (6,) (m, rad) or a (6, 6) covariance.
    """
    n = robot.n_wires
    Xa, bx = _batch("X", X, 6)
    ta, bt = _batch("t", t, n)
    N = max(Xa.shape[0], ta.shape[0])
    if Xa.shape[0] not in (1, N) or ta.shape[0] not in (1, N):
        raise InputError(f"X and t: batch sizes differ ({Xa.shape[0]} and {ta.shape[0]})")
    Xda = np.zeros((1, 6)) if Xd is None else _batch("Xd", Xd, 6)[0]
    Xdda = np.zeros((1, 6)) if Xdd is None else _batch("Xdd", Xdd, 6)[0]
    for name, v in (("X", Xa), ("t", ta), ("Xd", Xda), ("Xdd", Xdda)):
        if v.shape[0] not in (1, N):
            raise InputError(f"{name}: batch size {v.shape[0]} differs from {N}")
        if not np.all(np.abs(v) <= 1e150):
            raise InputError(f"{name}: contains NaN, inf or entries above 1e150")
    if N == 0:
        return AeroEstimate(np.empty((0, 6)), np.empty((0, 6, 6)))
    St = _cov("sigma_t", sigma_t, n, N)
    SX = _cov("sigma_X", sigma_X, 6, N)
    f = _mapped(robot, N) if N > 1 else _function(robot)
    args = [np.broadcast_to(v, (N, v.shape[1])).T for v in (Xa, Xda, Xdda, ta)]
    w, J, A = f(*args)
    w = np.asarray(w).T
    J = np.asarray(J).T.reshape(N, 6, 6).transpose(0, 2, 1)
    A = np.asarray(A).T.reshape(N, n, 6).transpose(0, 2, 1)
    cov = A @ St @ np.transpose(A, (0, 2, 1)) + J @ SX @ np.transpose(J, (0, 2, 1))
    cov = 0.5 * (cov + np.transpose(cov, (0, 2, 1)))
    if not (np.all(np.isfinite(w)) and np.all(np.isfinite(cov))):
        raise nonfinite_error(robot, "the aerodynamic wrench estimate", Xa)
    if not (bx or bt):
        return AeroEstimate(w[0], cov[0])
    return AeroEstimate(w, cov)


def pose_jacobian(robot, X, t, Xd=None, Xdd=None) -> np.ndarray:
    """``d w_aero / d X`` (6, 6) at one pose and tension set (CasADi, exact)."""
    n = robot.n_wires
    args = []
    for name, v, k in (("X", X, 6), ("t", t, n), ("Xd", Xd, 6), ("Xdd", Xdd, 6)):
        a = np.zeros(6) if v is None else real_array(name, v)
        if a.shape != (k,):
            raise InputError(f"{name}: expected shape ({k},), got {a.shape}")
        if not np.all(np.abs(a) <= 1e150):
            raise InputError(f"{name}: contains NaN, inf or entries above 1e150")
        args.append(a)
    Xa, ta, Xda, Xdda = args
    out = np.asarray(_function(robot)(Xa, Xda, Xdda, ta)[1]).reshape(6, 6, order="F")
    if not np.all(np.isfinite(out)):
        raise nonfinite_error(robot, "d w_aero / d X", Xa)
    return out
