"""External wrenches on the model: gravity, aerodynamics and the inertial (d'Alembert) wrench.

Convention (``docs/model.md``): the wires put ``A t`` on the model and statics reads
``A t + w_ext = 0`` with ``w_ext = w_grav + w_aero + w_inertial``; every wrench is (force, moment
about the model's reference point), fixed frame, N and N m.

* ``w_grav(X)``: ``(m g, (R com) x m g)`` from the model (centre-of-mass offset included).
* ``w_aero(X, Xd, V)``: :meth:`wdpss_opt.aero.AeroModel.wrench` (wind along +x at ``V`` m/s;
  the pose rate ``Xd`` enters the flow angles and the rate derivatives).
* ``w_inertial(X, Xd, Xdd) = -[m a_c; I_O w_dot + w x I_O w + m c x a_O]``: minus the rate of
  momentum the motion needs, from :meth:`Robot.inverse_dynamics`, whose ``w_wires`` is the wrench
  the wires must produce with every other load zero: ``w_wires = -(w_grav + w_inertial)``.

The wires must then produce ``b = -w_ext``; :func:`wrench_to_balance` returns ``w_ext`` for a
state and a wind speed, ready for :func:`wdpss_opt.tension.distribute` with
``include_gravity=False`` (or use :func:`extra_wrench`, which leaves gravity out, with the default
``include_gravity=True``). The actuators' own inertia and damping do not load the model: the wire
tension ``t`` and the winch force ``tau`` differ by ``f_act = M l_ddot + B l_dot`` (see
:func:`actuator_forces`), ``tau = t - f_act``.
"""

from __future__ import annotations

import functools

import numpy as np

from .errors import InputError
from .model.arrays import real_array

MAX_WIND = 1e4
"""Largest wind speed (m/s) the aerodynamic wrench accepts (the quasi-steady tables are for
low-speed tunnels; 1e300 overflowed the dynamic pressure)."""


def _state(robot, X, Xd, Xdd):
    X = real_array("X", X)
    if X.shape[-1:] != (6,) or X.ndim not in (1, 2):
        raise InputError(f"X: expected a pose (6,) or poses (N, 6), got shape {X.shape}")
    Xd = np.zeros_like(X) if Xd is None else real_array("Xd", Xd)
    Xdd = np.zeros_like(X) if Xdd is None else real_array("Xdd", Xdd)
    for name, v in (("Xd", Xd), ("Xdd", Xdd)):
        if v.shape != X.shape:
            raise InputError(f"{name}: expected shape {X.shape} like X, got {v.shape}")
    for name, v in (("X", X), ("Xd", Xd), ("Xdd", Xdd)):
        if not np.all(np.isfinite(v)):
            raise InputError(f"{name}: contains NaN or inf")
    return X, Xd, Xdd


def gravity_wrench(robot, X) -> np.ndarray:
    """Gravity wrench (6,) or (N, 6) with the centre-of-mass offset (``robot.gravity_wrench``)."""
    X, _, _ = _state(robot, X, None, None)
    return robot.gravity_wrench(X)


def inertial_wrench(robot, X, Xd, Xdd) -> np.ndarray:
    """d'Alembert wrench ``-(rate of momentum)`` of a motion, (6,) or (N, 6).

    ``X, Xd, Xdd``: pose, Euler-angle rates and accelerations (m, rad, s). Zero at rest.
    """
    X, Xd, Xdd = _state(robot, X, Xd, Xdd)
    w_wires, _ = robot.inverse_dynamics(X, Xd, Xdd)
    return -(w_wires + robot.gravity_wrench(X))


def actuator_forces(robot, X, Xd, Xdd) -> np.ndarray:
    """``f_act = M l_ddot + B l_dot`` (n,) or (N, n): winch force ``tau = t - f_act``."""
    X, Xd, Xdd = _state(robot, X, Xd, Xdd)
    return robot.inverse_dynamics(X, Xd, Xdd)[1]


@functools.cache
def default_aero():
    """The shipped aerodynamic model (F-15 1:40 tables), loaded once per process.

    The one process-wide object of the package (``docs/architecture.md``): immutable package
    data, whose first evaluation fits its B-spline tables (about a second), so it is not
    rebuilt per call. Pass your own :class:`~wdpss_opt.aero.AeroModel` as ``aero`` to use
    other data.
    """
    from .aero import AeroModel

    return AeroModel.from_file(None)


def aero_wrench(X, wind_speed: float | np.ndarray, aero=None, Xd=None) -> np.ndarray:
    """Aerodynamic wrench (6,) or (N, 6) at wind speed ``wind_speed`` (m/s, >= 0).

    ``aero``: an :class:`~wdpss_opt.aero.AeroModel` (default: the shipped F-15 model);
    ``Xd``: the pose rate like ``X`` (m/s, Euler-angle rates in rad/s; default: at rest).
    """
    X = real_array("X", X)
    if X.shape[-1:] != (6,) or X.ndim not in (1, 2):
        raise InputError(f"X: expected a pose (6,) or poses (N, 6), got shape {X.shape}")
    if not np.all(np.abs(X) <= 1e150):
        raise InputError("X: contains NaN, inf or entries above 1e150 in magnitude")
    if Xd is not None:
        Xd = real_array("Xd", Xd)
        if Xd.shape != X.shape or not np.all(np.abs(Xd) <= 1e150):
            raise InputError(f"Xd: expected finite rates of the shape of X {X.shape}")
    V = real_array("wind_speed", wind_speed)
    if V.ndim > 1 or (V.ndim == 1 and V.shape[0] not in (1, len(X) if X.ndim == 2 else 1)):
        raise InputError(f"wind_speed: expected a scalar or one per pose, got shape {V.shape}")
    if not np.all(np.isfinite(V)) or np.any(V < 0) or np.any(V > MAX_WIND):
        raise InputError(
            f"wind_speed: must be finite, >= 0 and at most {MAX_WIND:g} m/s, got {wind_speed!r}"
        )
    if np.all(V == 0):
        return np.zeros(X.shape)
    model = default_aero() if aero is None else aero
    w = np.asarray(model.wrench(X, V, Xd), dtype=float)
    if not np.all(np.isfinite(w)):
        raise InputError("aero wrench: not finite at these poses and wind speeds")
    return w


def extra_wrench(robot, X, Xd=None, Xdd=None, wind_speed: float = 0.0, aero=None) -> np.ndarray:
    """``w_aero + w_inertial``: the ``w_ext`` argument of :func:`wdpss_opt.tension.distribute`
    (which adds gravity itself)."""
    X, Xd, Xdd = _state(robot, X, Xd, Xdd)
    w = aero_wrench(X, wind_speed, aero, Xd)
    if np.any(Xd) or np.any(Xdd):
        w = w + inertial_wrench(robot, X, Xd, Xdd)
    return w


def wrench_to_balance(
    robot, X, Xd=None, Xdd=None, wind_speed: float = 0.0, aero=None
) -> np.ndarray:
    """Total external wrench ``w_ext = w_grav + w_aero + w_inertial`` (6,) or (N, 6).

    The wires must produce ``-w_ext``: pass it to ``distribute(..., include_gravity=False)``.
    """
    X, Xd, Xdd = _state(robot, X, Xd, Xdd)
    return robot.gravity_wrench(X) + extra_wrench(robot, X, Xd, Xdd, wind_speed, aero)
