"""Initial guess: a smooth interpolation of the sweep with tensions that realise it.

The swept angle follows the phase references (or a rest-to-rest ramp on moves) with its rates
and accelerations; the other coordinates stay at home. At every check point the wrench the wires
must exert (``robot.inverse_dynamics``, with the aero wrench when the wind is on) is shared out
by the exact polygon solver of :func:`wdpss_opt.tension.distribute_many` where it succeeds, else
by the least-squares tension ``t = t_ref + A^+ (w - A t_ref)``; ``tau = t - f_act`` is averaged over
each interval (tau is piecewise constant).
"""

from __future__ import annotations

import numpy as np

from ..model import Robot
from ..scenario import AXES, Scenario
from .nlp import NLP, aero_model
from .problem import Layout, guess_angle


def aero_wrench(robot: Robot, X: np.ndarray, V: float, aero_data=None, Xd=None) -> np.ndarray:
    """Aero wrench (N, 6) at poses X (N, 6) moving at Xd (default: at rest) for wind speed V
    (m/s); zeros when V = 0."""
    if V <= 0:
        return np.zeros_like(X)
    return aero_model(robot, aero_data).wrench(X, V, Xd)


def tensions_for(robot: Robot, X, w_wires, t_ref, t_min, t_max) -> np.ndarray:
    """Tensions (N, n) with ``A t = w_wires``: the exact polygon distribution where it succeeds
    (:func:`wdpss_opt.tension.distribute_many`), else least squares about ``t_ref``."""
    A = robot.structure_matrix(X)
    try:
        from ..tension import distribute_many

        res = distribute_many(
            robot,
            X,
            w_ext=-w_wires - robot.gravity_wrench(X),
            t_ref=t_ref,
            solver="polygon",
            t_min=t_min,
            t_max=t_max,
            A=A,
        )
        if np.all(res.ok):
            return np.asarray(res.tensions)
    except Exception:  # noqa: BLE001 - any failure falls back to the least-squares guess
        pass
    r = w_wires - np.einsum("kij,j->ki", A, t_ref)
    return t_ref + np.einsum("kij,kj->ki", np.linalg.pinv(A), r)


def initial_guess(sc: Scenario, lay: Layout, nlp: NLP, T_phase: list[float]) -> np.ndarray:
    """The decision vector of the guess (see :class:`~wdpss_opt.planning.nlp.NLP`)."""
    robot, K, d, m = sc.robot, nlp.K, nlp.d, nlp.m
    h = np.concatenate([[T / p.K] * p.K for T, p in zip(T_phase, lay.phases, strict=True)])
    tk = np.concatenate([[0.0], np.cumsum(h)])
    tc = tk[:-1, None] + nlp.check_tau[None, :] * h[:, None]  # (K, m)
    ax = AXES[sc.sweep.axis]
    a, ad, add = guess_angle(lay, T_phase, np.concatenate([tk, tc.ravel()]))
    N = a.size
    X = np.repeat(robot.home[None, :], N, axis=0)
    Xd, Xdd = np.zeros((N, 6)), np.zeros((N, 6))
    X[:, ax], Xd[:, ax], Xdd[:, ax] = a, ad, add
    x = np.zeros(nlp.nx)
    x[nlp.iz] = np.concatenate([X[: K + 1], Xd[: K + 1]], axis=1)
    Xc, Xdc, Xddc = X[K + 1 :], Xd[K + 1 :], Xdd[K + 1 :]
    x[nlp.iZ] = np.concatenate([Xc, Xdc], axis=1).reshape(K, m, 12)[:, 1 : d + 1, :]
    x[nlp.ia] = Xddc.reshape(K, m, 6)[:, nlp.free_a]
    w_ext = aero_wrench(robot, Xc, sc.wind_speed, sc.aero_data, Xdc)
    w_wires, f_act = robot.inverse_dynamics(Xc, Xdc, Xddc, w_ext)
    lim = sc.limits
    t_ref = (
        np.full(robot.n_wires, sc.objective.t_ref)
        if sc.objective.t_ref is not None
        else 0.5 * (lim.tension_min + lim.tension_max)
    )
    t = tensions_for(robot, Xc, w_wires, t_ref, lim.tension_min, lim.tension_max)
    tau = (t - f_act).reshape(K, m, robot.n_wires).mean(axis=1)
    x[nlp.itau] = np.clip(tau, lim.actuator_min, lim.actuator_max)
    if nlp.stages:  # tp_k = tau_{k-1} (tp_0 = tau_0)
        x[nlp.itp] = x[nlp.itau[np.r_[0, np.arange(K)]]]
    for j, ph in enumerate(nlp.free_phases):
        x[nlp.ih[j]] = T_phase[ph] / lay.phases[ph].K
    return x
