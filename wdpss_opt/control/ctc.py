"""Computed torque (inverse dynamics + PD on SO(3) + OSQP distribution) and pure feed-forward.

Computed torque, in the singularity-free twist form of :class:`wdpss_opt.model.TwistModel`:

    a_des = nud_ref + K_v (nu_ref - nu) + K_P (p_ref - p, log(R_ref R^T))
    (w_wires, f_act) = inverse(p, R, v, omega, a_des, w_load)       # controller's model
    t = argmin |t - t_ref|^2  s.t.  A t = w_wires,  t_min <= t <= t_max   (OSQP)
    tau = t - f_act                                                   # f_act = M l_ddot + B l_dot

so that with a perfect model the closed loop is ``e_ddot + K_v e_dot + K_P e = 0`` per axis, and the
plant tension equals t (within its limits). ``nu = (v, omega)`` is the twist of the reference
point, ``nud_ref`` the reference twist acceleration, K_P in 1/s^2 and K_v in 1/s (acceleration
gains, natural frequency ``sqrt(K_P)``). The feed-forward is the planner's trajectory (its X, Xd,
Xdd) through the inverse dynamics.

:class:`FeedForward` replays the reference's actuator forces (a planner Plan's tau), or with a
reference that has none, the inverse dynamics of the reference alone, with no feedback at all.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..evaluators import FastFunction
from ..signals import ControllerStatus
from .base import (
    Controller,
    ControllerOptionError,
    Distributor,
    check_option,
    gain_matrix,
    inverse_twist,
    law_functions,
    reference_inverse_many,
    twist_reference,
)
from .faults import limits_without

__all__ = ["ComputedTorque", "FeedForward", "reference_actuation"]


class ComputedTorque(Controller):
    """Computed-torque control with OSQP tension distribution (see module docstring).

    Args:
        wn: natural frequency (rad/s), scalar or (translation, rotation); zeta: damping ratio.
        kp, kv: explicit acceleration gains instead of (wn, zeta).
        t_ref: preferred tensions (default: middle of the limits).
        margin: N kept inside the tension limits in the distribution (covers the change of the
            tension within a control period under the zero-order hold).
        backend: "tension-solver" (default) or "osqp" (see :class:`Distributor`).
    """

    name = "ctc"

    def __init__(
        self,
        wn: Any = (20.0, 20.0),
        zeta: float = 1.0,
        kp: Any = None,
        kv: Any = None,
        t_ref: np.ndarray | None = None,
        margin: float = 0.5,
        backend: str = "tension-solver",
    ) -> None:
        super().__init__()
        w = check_option("wn", wn, lo=0.0, strict=True)
        if w.shape not in ((), (1,), (2,)):
            raise ControllerOptionError("wn", f"must be 1 or 2 values (rad/s), got {wn!r}")
        w = np.broadcast_to(w.ravel() if w.ndim else w, (2,))
        z = float(check_option("zeta", zeta, lo=0.0, scalar=True))
        self.Kp = gain_matrix("kp", np.repeat(w**2, 3) if kp is None else kp)
        self.Kv = gain_matrix("kv", np.repeat(2 * z * w, 3) if kv is None else kv)
        self.t_ref = t_ref
        self.margin = float(check_option("margin", margin, lo=0.0, scalar=True))
        self.backend = backend

    def _setup(self) -> None:
        m = self.model
        self._dist = Distributor(m, t_ref=self.t_ref, margin=self.margin, backend=self.backend)
        self._terms = FastFunction(law_functions(m)["ctc_terms"])
        self._n = m.n_wires

    def _step(self, t: float, X: np.ndarray, Xd: np.ndarray) -> np.ndarray:
        Xr, Xdr, Xddr, _ = self.reference.sample(t)
        self._x_ref = Xr
        w_wires, f_act, Af = self._terms(
            X, Xd, Xr, Xdr, Xddr, self._load(t, X, Xd), self.Kp, self.Kv
        )
        tens, ok, msg = self._dist.solve(X, w_wires, Af.reshape(6, self._n, order="F"))
        self.set_status(ControllerStatus.OK if ok else ControllerStatus.TENSION_INFEASIBLE, msg)
        self._last_t = tens
        return tens - f_act

    def _reconfigure(self) -> bool:
        """Failed wires get tension bounds [0, 0] in the distribution (the rest carry it)."""
        m = self.model
        self._dist = Distributor(
            m, t_ref=self.t_ref, margin=self.margin, backend=self.backend, failed=self.failed
        )
        return True


def reference_actuation(
    model, reference, t: float, dist: Distributor, inv: FastFunction, A_fn: FastFunction, load=None
) -> tuple[np.ndarray, bool]:
    """Actuator forces realising the reference at time t: its tau if it has one, else ID + QP."""
    Xr, Xdr, Xddr, tau = reference.sample(t)
    if tau is not None:
        return np.asarray(tau, dtype=float), True
    R, nu_r, nud_r = twist_reference(Xr, Xdr, Xddr)
    w_load = np.zeros(6) if load is None else np.asarray(load(t, Xr, Xdr), dtype=float)
    w_wires, f_act = inv(Xr[:3], R.T.ravel(), nu_r[:3], nu_r[3:], nud_r, w_load)
    A = A_fn(Xr)[0].reshape(6, model.n_wires, order="F")
    tens, ok, _ = dist.solve(Xr, w_wires.copy(), A)
    return tens - f_act, ok


def reference_actuation_many(
    model, reference, times: np.ndarray, load=None, margin: float = 0.0, failed=()
) -> tuple[np.ndarray, np.ndarray]:
    """Actuator forces (K, n) realising the reference at the times (K,), and an ok flag (K,).

    The reference's own tau when it has one; else batched inverse dynamics (one mapped CasADi
    call) and the tension distribution of ``wdpss_opt.tension`` for all times at once (the exact
    polygon solver for 8 wires, OSQP warm-started along the times otherwise), limits tightened by
    ``margin``. ``failed``: wires (0-based) whose tension bounds are [0, 0] (a wire fault; OSQP
    then).
    """
    from ..tension import default_solver, distribute_many

    times = np.asarray(times, dtype=float)
    Xr, Xdr, Xddr, tau = reference.sample(times)
    if tau is not None:
        return np.asarray(tau, dtype=float), np.ones(times.size, dtype=bool)
    w_wires, f_act, A = reference_inverse_many(model, times, Xr, Xdr, Xddr, load)
    t_min, t_max = limits_without(model, failed, margin)
    solver = "osqp" if len(failed) else default_solver(model)
    batch = distribute_many(
        model,
        Xr,
        w_ext=-w_wires,
        include_gravity=False,
        A=A,
        solver=solver,
        t_min=t_min,
        t_max=t_max,
    )
    return batch.tensions - f_act.T, np.asarray(batch.ok, dtype=bool)


class FeedForward(Controller):
    """No feedback: the reference's actuator forces, sampled at the middle of each period.

    Sampling at ``t + dt/2`` makes the zero-order hold a midpoint rule (error O(dt^2)).
    """

    name = "feed-forward"

    def _setup(self) -> None:
        m = self.model
        self._dist = Distributor(m)
        self._inv = inverse_twist(m)
        self._A = FastFunction(m.functions["structure_matrix"])

    def _step(self, t: float, X: np.ndarray, Xd: np.ndarray) -> np.ndarray:
        tau, ok = reference_actuation(
            self.model, self.reference, t + 0.5 * self.dt, self._dist, self._inv, self._A, self.load
        )
        self.set_status(ControllerStatus.OK if ok else ControllerStatus.TENSION_INFEASIBLE)
        return tau
