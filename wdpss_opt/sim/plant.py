"""The simulated rig: the Eq. 6 plant with unilateral wires, integrated over control periods.

Plant (``docs/tracking.md`` has the derivation):

* State ``x = (p, R9, v, omega, lw, lwd)``: position of the reference point O (fixed frame, m), the
  rotation matrix body -> fixed flattened column-major (``R9 = R.T.ravel()``), the velocity of O
  and the angular velocity (fixed frame), and per wire the paid-out drum length ``lw`` and its rate.
  The attitude is a rotation matrix, not Euler angles, so the simulation passes through any attack
  angle; ``R_dot = [omega]x R``. Classic RK4 with ``substeps`` steps per control period; after every
  RK4 step one Newton step of the polar decomposition ``R <- R (3 I - R^T R) / 2`` puts R back on
  SO(3) (the RK4 drift is ~1e-12 per step, the Newton step squares it).
* Rigid body about O: ``M_rb nud + h = A S t + w_grav + w_ext`` with the twist acceleration
  ``nud = (a_O, omega_dot)`` and ``S = diag(s)`` the taut-wire mask.
* Taut wire (``s_i = 1``): the wire is rigid, the drum follows the geometric length,
  ``t_i = tau_i + m_i l_ddot_i + b_i l_dot_i`` and ``l_ddot = -A^T nud + c(x)``.
* Slack wire (``s_i = 0``): tension 0 on the model; the drum runs free,
  ``m_i lw_ddot = -tau_i - b_i lw_dot``, and the gap ``lw - l >= 0`` is wire lying slack.
* Events, checked at every substep boundary: a taut wire whose tension would fall below zero turns
  slack (recorded with its time: a *slack event*); a slack wire whose gap closes turns taut again
  through an inelastic impulse along the wire (the drum and the joint speeds along the wire become
  equal; recorded as a *re-tension*). Unilateral wires need ``m_i > 0``. With ``unilateral=False``
  the wires are bilateral rods (used for the energy test); negative tensions are still counted.

The dynamics are the model layer's (:attr:`wdpss_opt.model.Robot.twist`); this module only
integrates them and handles the events (:mod:`.events`).
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from ..errors import InputError
from ..evaluators import FastFunction
from ..model import Robot
from ..rotations import euler_rate_map_np, euler_zyx_from_matrix, rot_zyx_np
from .events import SlackEvent, resolve, retension
from .faults import WireFault, fault_dynamics, fault_period_functions
from .rk4 import rk4_so3_step

__all__ = ["Plant", "period_functions"]


def period_functions(robot: Robot, n_sub: int, h: float) -> tuple[ca.Function, ca.Function]:
    """``(substep, period)`` Functions for RK4 steps of h seconds, n_sub per period (built once
    per robot, n_sub and h).

    ``substep(x, tau, w_ext, s) -> (x_next, t_start, gap_end)``;
    ``period(x, tau, w_ext, s) -> (x_end, T, G, Xs)`` with T (n, n_sub) the would-be
    tensions at each substep start, G (n, n_sub) the gaps ``lw - l`` at each substep end and
    Xs (nx, n_sub) the state at each substep end. After every RK4 step one Newton step of the
    polar decomposition ``R <- R (3 I - R^T R) / 2`` puts R back on SO(3).
    """
    return robot.derived(
        ("plant_period", int(n_sub), float(h)), lambda: _build_period(robot, n_sub, h)
    )


def _build_period(robot: Robot, n_sub: int, h: float) -> tuple[ca.Function, ca.Function]:
    tm = robot.twist
    x = ca.SX.sym("x", tm.nx)
    tau, w_ext, s = ca.SX.sym("tau", tm.n), ca.SX.sym("w_ext", 6), ca.SX.sym("s", tm.n)
    k1, t0, _ = tm.rhs(x, tau, w_ext, s)
    xn = rk4_so3_step(lambda xx: tm.rhs(xx, tau, w_ext, s)[0], x, h, k1)
    l_end = robot.functions["lengths_and_structure_R"](xn[0:3], xn[3:12])[0]
    gap = xn[18 : 18 + tm.n] - l_end
    sub = ca.Function(
        "plant_substep",
        [x, tau, w_ext, s],
        [xn, t0, gap],
        ["x", "tau", "w_ext", "s"],
        ["x_next", "t_start", "gap_end"],
    )
    xs, ts, gs = [], [], []
    xk = x
    for _ in range(n_sub):
        xk, tk, gk = sub(xk, tau, w_ext, s)
        xs.append(xk)
        ts.append(tk)
        gs.append(gk)
    per = ca.Function(
        "plant_period",
        [x, tau, w_ext, s],
        [xk, ca.horzcat(*ts), ca.horzcat(*gs), ca.horzcat(*xs)],
        ["x", "tau", "w_ext", "s"],
        ["x_end", "T", "G", "Xs"],
    )
    return sub, per


class BodyState:
    """The model's state read off a plant state ``x = (p, R9, v, omega, ...)``."""

    x: np.ndarray

    @property
    def R(self) -> np.ndarray:
        return self.x[3:12].reshape(3, 3).T.copy()

    @property
    def pose(self) -> np.ndarray:
        """Pose X (Euler angles from R; at pitch +/-90 deg the roll/yaw split is arbitrary)."""
        return np.r_[self.x[0:3], euler_zyx_from_matrix(self.R)]

    @property
    def twist(self) -> np.ndarray:
        return self.x[12:18].copy()


class Plant(BodyState):
    """The simulated rig: integrates the unilateral-wire dynamics over control periods."""

    wires = "rigid"

    def __init__(self, robot: Robot, dt: float, substeps: int = 4, unilateral: bool = True):
        if not (dt > 0 and math.isfinite(dt)):
            raise InputError(f"Plant: dt must be positive, got {dt}")
        if int(substeps) < 1:
            raise InputError(f"Plant: substeps must be >= 1, got {substeps}")
        g = robot.geometry
        if unilateral and np.any(g.actuator_inertia <= 0):
            raise InputError(
                "Plant: unilateral wires need actuator inertia m_i > 0 (a slack "
                "drum has no dynamics otherwise); use unilateral=False"
            )
        self.robot = robot
        self.tm = robot.twist
        self.n = robot.n_wires
        self.dt = float(dt)
        self.substeps = int(substeps)
        self.h = self.dt / self.substeps
        self.unilateral = bool(unilateral)
        sub, per = period_functions(robot, self.substeps, self.h)
        self._sub, self._per = FastFunction(sub), FastFunction(per)
        self.dyn = FastFunction(self.tm.dyn)
        self.lengths_rates = FastFunction(self.tm.lengths_rates)
        self._energy = FastFunction(self.tm.energy)
        self.x = np.zeros(self.tm.nx)
        self.s = np.ones(self.n)
        self.t = 0.0
        self.events: list[SlackEvent] = []
        self.negative_tension_steps = 0
        #: wire faults in effect (``docs/tracking.md``, "A wire breaks"): broken wires and
        #: stuck (held) drums; :meth:`apply_fault` sets them.
        self.broken = np.zeros(self.n, dtype=bool)
        self.stuck = np.zeros(self.n, dtype=bool)
        self._faulty = False

    # .............................................................................. faults
    def apply_fault(self, fault: WireFault) -> None:
        """Put a wire fault into effect now (see :mod:`wdpss_opt.sim.faults` for the physics)."""
        i = int(fault.wire)
        if fault.kind == "break":  # the mask alone: the plant's own functions still apply
            self.broken[i] = True
            self.stuck[i] = False
            self.s[i] = 0.0
            return
        if not self._faulty:  # a held drum needs the constrained dynamics
            sub, per = fault_period_functions(self.robot, self.substeps, self.h)
            self._fsub, self._fper = FastFunction(sub), FastFunction(per)
            self._frhs = FastFunction(fault_dynamics(self.robot))
            self._faulty = True
        self.stuck[i] = True
        self.x[18 + self.n + i] = 0.0  # the drum stops at once
        if self.s[i] == 1:
            # against a held drum: the re-tension impulse if the joint moves away, else slack
            self.s[i] = 0.0
            retension(self, i, held=True)

    def wire_forces(self, tau: np.ndarray, w_ext: np.ndarray, s: np.ndarray) -> np.ndarray:
        """Per wire the tension with the taut mask ``s`` (would-be tension of slack wires;
        ``m_i l_ddot_i`` for a slack stuck wire), faults included."""
        x = self.x
        if not self._faulty:
            return self.dyn(x[0:3], x[3:12], x[12:15], x[15:18], tau, w_ext, s)[1]
        return self._frhs(x, tau, w_ext, s, self.stuck.astype(float))[1]

    # .............................................................................. state
    def set_state(self, X: np.ndarray, Xd: np.ndarray | None = None, t: float = 0.0) -> None:
        """Set the pose (Euler, m and rad) and its rate; every wire taut."""
        X = np.asarray(X, dtype=float)
        Xd = np.zeros(6) if Xd is None else np.asarray(Xd, dtype=float)
        if X.shape != (6,) or Xd.shape != (6,) or not np.all(np.isfinite(np.r_[X, Xd])):
            raise InputError("Plant.set_state: X and Xd must be finite (6,) arrays")
        R = rot_zyx_np(X[3:])
        omega = euler_rate_map_np(X[3:]) @ Xd[3:]
        self.set_twist_state(X[:3], R, Xd[:3], omega, t)

    def set_twist_state(self, p, R, v, omega, t: float = 0.0) -> None:
        x = np.zeros(self.tm.nx)
        x[0:3], x[3:12], x[12:15], x[15:18] = p, np.asarray(R).T.ravel(), v, omega
        self.x = x
        self.s = np.ones(self.n)
        self.sync_drums(np.ones(self.n, dtype=bool))
        self.t = float(t)

    def sync_drums(self, which: np.ndarray) -> None:
        lengths, ld, _ = self.lengths_rates(self.x)
        n = self.n
        self.x[18 : 18 + n][which] = lengths[which]
        self.x[18 + n :][which] = ld[which]
        if self._faulty:
            self.x[18 + n :][self.stuck] = 0.0  # held drums do not move

    def energy(self) -> tuple[float, float]:
        """(kinetic, potential) energy in J (potential of gravity only)."""
        k, v = self._energy(self.x, self.s)
        return float(k[0]), float(v[0])

    def tensions_now(self, tau: np.ndarray, w_ext: np.ndarray) -> np.ndarray:
        """Tensions in the wires now (0 on slack wires) under the actuator forces tau."""
        return self.s * self.wire_forces(tau, w_ext, self.s)

    # .............................................................................. stepping
    def step(self, tau: np.ndarray, w_ext: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Integrate one control period under constant tau and w_ext.

        Returns (tensions at the period start, min and max tension over the substep starts).
        """
        tau = np.asarray(tau, dtype=float)
        w_ext = np.asarray(w_ext, dtype=float)
        if tau.shape != (self.n,) or not np.all(np.isfinite(tau)):
            raise InputError(f"Plant.step: tau must be a finite ({self.n},) array, got {tau}")
        resolve(self, tau, w_ext)
        t_start = self.tensions_now(tau, w_ext)
        if self._faulty:
            x_end, T, G, _ = self._fper(self.x, tau, w_ext, self.s, self.stuck.astype(float))
        else:
            x_end, T, G, _ = self._per(self.x, tau, w_ext, self.s)
        n, ns = self.n, self.substeps
        T = T.reshape(n, ns, order="F")
        G = G.reshape(n, ns, order="F")
        taut = self.s == 1
        ok = not np.any(T[taut, :] < 0.0)
        if self.unilateral:
            watch = ~taut & ~self.broken
            ok = ok and not np.any(G[watch, :] < 0.0)
        elif not ok:
            self.negative_tension_steps += 1  # bilateral rods: counted, never hidden
            ok = True
        if ok:
            self.x = x_end.copy()
            self.t += self.dt
            Ts = T * self.s[:, None]
            return t_start, Ts.min(axis=1), Ts.max(axis=1)
        return self._step_fine(tau, w_ext, t_start)

    def _step_fine(self, tau, w_ext, t_start):
        lo = np.full(self.n, np.inf)
        hi = np.full(self.n, -np.inf)
        t0 = self.t
        for k in range(self.substeps):
            self.t = t0 + k * self.h
            resolve(self, tau, w_ext)
            tk = self.tensions_now(tau, w_ext)
            lo, hi = np.minimum(lo, tk), np.maximum(hi, tk)
            if self._faulty:
                x_next, _, _ = self._fsub(self.x, tau, w_ext, self.s, self.stuck.astype(float))
            else:
                x_next, _, _ = self._sub(self.x, tau, w_ext, self.s)
            self.x = x_next.copy()
        self.t = t0 + self.dt
        return t_start, lo, hi
