"""Closed-loop simulation of a WDPSS: the Eq. 6 plant with unilateral wires, a sensor, a controller.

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

Sensor: pose noise (position, and attitude as a random rotation ``exp([dtheta]x) R``), rate
noise, and a delay of whole control periods. The controller sees Euler angles (``X``, ``Xd``),
sampled at the control rate with a zero-order hold on its output ``tau``.

Orientation errors are computed on SO(3): ``angle = |log(R_ref^T R)|``. The attack angle is the
aero model's ``alpha = atan2(R[0, 2], R[0, 0])`` (the wind along +x in body axes), equal to the
pitch when roll and yaw are zero, and well defined through +/-90 degrees of pitch.
"""

from __future__ import annotations

import dataclasses
import math
import time
import weakref
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import casadi as ca
import numpy as np

from .errors import InputError
from .geometry import Geometry
from .model import Robot
from .rotations import euler_zyx_from_matrix, rot_zyx_np

__all__ = [
    "FastFunction",
    "TwistModel",
    "twist_model",
    "Plant",
    "SensorModel",
    "SimResult",
    "SlackEvent",
    "simulate",
    "perturbed_geometry",
    "so3_log",
    "so3_exp",
    "attack_angle",
    "rotation_angle",
    "euler_rates",
]

_TWIST_CACHE: weakref.WeakKeyDictionary[Robot, TwistModel] = weakref.WeakKeyDictionary()


# ---------------------------------------------------------------------------------- helpers
class FastFunction:
    """Call a ``casadi.Function`` through its zero-copy buffer API (~0.3 us overhead per call).

    Inputs are copied into preallocated numpy arrays; outputs are views of preallocated arrays
    (column-major flattening for matrices): copy them if they must outlive the next call.
    Every output must be dense.
    """

    def __init__(self, fn: ca.Function) -> None:
        self.fn = fn
        self._buf, self._trigger = fn.buffer()
        self.ins = [np.zeros(fn.nnz_in(i)) for i in range(fn.n_in())]
        self.outs = [np.zeros(fn.nnz_out(i)) for i in range(fn.n_out())]
        for i in range(fn.n_in()):
            if not fn.sparsity_in(i).is_dense():
                raise InputError(f"FastFunction({fn.name()}): input {i} is not dense")
            self._buf.set_arg(i, memoryview(self.ins[i]))
        for i in range(fn.n_out()):
            if not fn.sparsity_out(i).is_dense():
                raise InputError(f"FastFunction({fn.name()}): output {i} is not dense")
            self._buf.set_res(i, memoryview(self.outs[i]))

    def __call__(self, *args) -> list[np.ndarray]:
        for dst, a in zip(self.ins, args, strict=True):
            dst[:] = np.ravel(a, order="F") if np.ndim(a) > 1 else a
        self._trigger()
        return self.outs


def _skew(w: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def so3_exp(w: np.ndarray) -> np.ndarray:
    """Rotation matrix ``exp([w]x)`` of a rotation vector w (rad), Rodrigues' formula."""
    w = np.asarray(w, dtype=float)
    th = float(np.linalg.norm(w))
    K = _skew(w)
    if th < 1e-8:
        return np.eye(3) + K + 0.5 * K @ K
    return np.eye(3) + math.sin(th) / th * K + (1.0 - math.cos(th)) / th**2 * K @ K


def so3_log(R: np.ndarray) -> np.ndarray:
    """Rotation vector w (rad) with ``exp([w]x) = R``, |w| <= pi; R of shape (3, 3) or (N, 3, 3)."""
    R = np.asarray(R, dtype=float)
    if R.ndim == 3:
        return np.array([so3_log(r) for r in R])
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


def attack_angle(R: np.ndarray) -> np.ndarray:
    """Attack angle (rad) ``atan2(R[0, 2], R[0, 0])`` of rotations (3, 3) or (N, 3, 3).

    It is the aero model's alpha (wind along +x, ``docs/aero.md``) and equals the pitch when roll
    and yaw are zero; it has no singularity at pitch = +/-90 degrees.
    """
    R = np.asarray(R, dtype=float)
    return np.arctan2(R[..., 0, 2], R[..., 0, 0])


def euler_rates(att: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """Z-Y-X angle rates from the fixed-frame angular velocity (singular at pitch = +/-90 deg)."""
    cp = math.cos(att[1])
    if abs(cp) < 1e-9:
        raise InputError("euler_rates: pitch is +/-90 degrees, Euler rates are undefined")
    sp = math.sin(att[1])
    cy, sy = math.cos(att[2]), math.sin(att[2])
    roll_d = (cy * omega[0] + sy * omega[1]) / cp
    return np.array([roll_d, -sy * omega[0] + cy * omega[1], omega[2] + sp * roll_d])


def _euler_rate_map(att: np.ndarray) -> np.ndarray:
    cp, sp = math.cos(att[1]), math.sin(att[1])
    cy, sy = math.cos(att[2]), math.sin(att[2])
    return np.array([[cp * cy, -sy, 0.0], [cp * sy, cy, 0.0], [-sp, 0.0, 1.0]])


# ---------------------------------------------------------------------------------- twist model
class TwistModel:
    """CasADi functions of the singularity-free plant for one geometry, built once.

    Functions (all dense, SX):

    * ``dyn(p, R9, v, omega, tau, w_ext, s) -> (nud, t_all, H)``: twist acceleration with the
      taut mask ``s`` (1 taut, 0 slack), the would-be tension of every wire
      ``tau + M l_ddot + B l_dot`` (the tension of the taut ones), and the mass matrix
      ``H = M_rb + A diag(s m) A^T``.
    * ``inverse(p, R9, v, omega, nud, w_ext) -> (w_wires, f_act)``: the wrench the wires must
      exert for the twist acceleration nud, and the actuator forces ``M l_ddot + B l_dot``
      (``tau = t - f_act`` for tensions t with ``A t = w_wires``), all wires taut.
    * ``energy(x, s) -> (kinetic, potential)``: J; potential of gravity about the fixed origin.
    * ``substep(x, tau, w_ext, s) -> (x_next, t_start, gap_end)`` for the step ``h`` given to
      :meth:`period`; ``period(n_sub, h)`` composes n_sub substeps.
    """

    def __init__(self, robot: Robot) -> None:
        self.robot = robot
        g = robot.geometry
        self.n = n = g.n_wires
        self.nx = 18 + 2 * n
        self._m = np.asarray(g.actuator_inertia, dtype=float)
        self._b = np.asarray(g.actuator_damping, dtype=float)
        p, R9 = ca.SX.sym("p", 3), ca.SX.sym("R", 9)
        v, w = ca.SX.sym("v", 3), ca.SX.sym("omega", 3)
        tau, w_ext, s = ca.SX.sym("tau", n), ca.SX.sym("w_ext", 6), ca.SX.sym("s", n)
        nud = ca.SX.sym("nud", 6)
        self._sym = (p, R9, v, w, tau, w_ext, s, nud)
        nud_sol, t_all, H, parts = self._dyn_sym(p, R9, v, w, tau, w_ext, s)
        lddot0, ldot, A, Mrb, h, wg = (parts[k] for k in ("c", "ldot", "A", "Mrb", "h", "wg"))
        Mv, Bv = ca.DM(self._m), ca.DM(self._b)
        F = ca.Function
        self.dyn = F(
            "twist_dyn",
            [p, R9, v, w, tau, w_ext, s],
            [nud_sol, t_all, ca.densify(H)],
            ["p", "R", "v", "omega", "tau", "w_ext", "s"],
            ["nud", "t", "H"],
        )
        lddot_n = -ca.mtimes(A.T, nud) + lddot0
        w_wires = ca.mtimes(Mrb, nud) + h - wg - w_ext
        f_act = Mv * lddot_n + Bv * ldot
        self.inverse = F(
            "twist_inverse",
            [p, R9, v, w, nud, w_ext],
            [ca.densify(w_wires), ca.densify(f_act)],
            ["p", "R", "v", "omega", "nud", "w_ext"],
            ["w_wires", "f_act"],
        )
        x = ca.SX.sym("x", self.nx)
        px, R9x, vx, wx, lwx, lwdx = self._split(x)
        pr = self._parts(px, R9x, vx, wx)
        nu = ca.vertcat(vx, wx)
        kin = 0.5 * ca.dot(nu, ca.mtimes(pr["Mrb"], nu)) + 0.5 * ca.sum1(
            Mv * (s * pr["ldot"] ** 2 + (1 - s) * lwdx**2)
        )
        Rm = ca.reshape(R9x, 3, 3)
        pot = -g.mass * ca.dot(ca.DM(g.gravity), px + ca.mtimes(Rm, ca.DM(g.com)))
        self.energy = F("energy", [x, s], [kin, pot], ["x", "s"], ["kinetic", "potential"])
        self.lengths_rates = F(
            "lengths_rates",
            [x],
            [pr["l"], pr["ldot"], ca.densify(pr["A"])],
            ["x"],
            ["l", "ldot", "A"],
        )
        self._periods: dict[tuple[int, float], tuple[ca.Function, ca.Function]] = {}

    # .............................................................................. pieces
    def _split(self, x):
        n = self.n
        return x[0:3], x[3:12], x[12:15], x[15:18], x[18 : 18 + n], x[18 + n : 18 + 2 * n]

    def _parts(self, p, R9, v, w) -> dict[str, Any]:
        """Rigid-body and wire terms for a pose (p, R) and twist (v, omega), symbolic."""
        g = self.robot.geometry
        n = self.n
        lengths, A = self.robot.functions["lengths_and_structure_R"](p, R9)
        Rm = ca.reshape(R9, 3, 3)
        U = A[0:3, :]
        r = ca.mtimes(Rm, ca.DM(g.attach.T))
        nu = ca.vertcat(v, w)
        ldot = -ca.mtimes(A.T, nu)
        c = []
        for i in range(n):
            vp = v + ca.cross(w, r[:, i])
            c.append(
                (ca.dot(vp, vp) - ldot[i] ** 2) / lengths[i]
                - ca.dot(U[:, i], ca.cross(w, ca.cross(w, r[:, i])))
            )
        m = g.mass
        com = ca.mtimes(Rm, ca.DM(g.com))
        I_ref = g.inertia + m * (float(g.com @ g.com) * np.eye(3) - np.outer(g.com, g.com))
        I_O = ca.mtimes([Rm, ca.DM(I_ref), Rm.T])
        Sc = ca.skew(com)
        Mrb = ca.blockcat([[m * ca.DM.eye(3), -m * Sc], [m * Sc, I_O]])
        h = ca.vertcat(m * ca.cross(w, ca.cross(w, com)), ca.cross(w, ca.mtimes(I_O, w)))
        fg = m * ca.DM(g.gravity)
        wg = ca.vertcat(fg, ca.cross(com, fg))
        c = ca.vertcat(*c)
        return {"l": lengths, "A": A, "ldot": ldot, "c": c, "Mrb": Mrb, "h": h, "wg": wg}

    def _dyn_sym(self, p, R9, v, w, tau, w_ext, s):
        """Masked twist dynamics (symbolic): nud, would-be tensions, mass matrix, parts."""
        pr = self._parts(p, R9, v, w)
        A = pr["A"]
        Mv, Bv = ca.DM(self._m), ca.DM(self._b)
        H = pr["Mrb"] + ca.mtimes([A, ca.diag(s * Mv), A.T])
        rhs = ca.mtimes(A, s * (tau + Mv * pr["c"] + Bv * pr["ldot"])) + pr["wg"] + w_ext - pr["h"]
        nud = ca.solve(H, rhs)
        lddot = -ca.mtimes(A.T, nud) + pr["c"]
        pr["lddot"] = lddot
        t_all = tau + Mv * lddot + Bv * pr["ldot"]
        return nud, t_all, H, pr

    def _rhs(self, x, tau, w_ext, s):
        """Time derivative of the state and the would-be tensions (symbolic)."""
        p, R9, v, w, lw, lwd = self._split(x)
        nud, t_all, _, pr = self._dyn_sym(p, R9, v, w, tau, w_ext, s)
        Rm = ca.reshape(R9, 3, 3)
        Rdot = ca.mtimes(ca.skew(w), Rm)
        m_safe = ca.DM(np.where(self._m > 0, self._m, 1.0))
        drum_free = -(tau + ca.DM(self._b) * lwd) / m_safe
        lw_dot = s * pr["ldot"] + (1 - s) * lwd
        lwd_dot = s * pr["lddot"] + (1 - s) * drum_free
        xdot = ca.vertcat(v, ca.reshape(Rdot, 9, 1), nud, lw_dot, lwd_dot)
        return xdot, t_all, pr["l"]

    def period(self, n_sub: int, h: float) -> tuple[ca.Function, ca.Function]:
        """``(substep, period)`` Functions for RK4 steps of h seconds, n_sub per period (cached).

        ``substep(x, tau, w_ext, s) -> (x_next, t_start, gap_end)``;
        ``period(x, tau, w_ext, s) -> (x_end, T, G, Xs)`` with T (n, n_sub) the would-be
        tensions at each substep start, G (n, n_sub) the gaps ``lw - l`` at each substep end and
        Xs (nx, n_sub) the state at each substep end.
        """
        key = (int(n_sub), float(h))
        if key in self._periods:
            return self._periods[key]
        x = ca.SX.sym("x", self.nx)
        tau, w_ext, s = ca.SX.sym("tau", self.n), ca.SX.sym("w_ext", 6), ca.SX.sym("s", self.n)
        k1, t0, _ = self._rhs(x, tau, w_ext, s)
        k2, _, _ = self._rhs(x + 0.5 * h * k1, tau, w_ext, s)
        k3, _, _ = self._rhs(x + 0.5 * h * k2, tau, w_ext, s)
        k4, _, _ = self._rhs(x + h * k3, tau, w_ext, s)
        xn = x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        Rm = ca.reshape(xn[3:12], 3, 3)
        Rm = 0.5 * ca.mtimes(Rm, 3 * ca.DM.eye(3) - ca.mtimes(Rm.T, Rm))
        xn = ca.vertcat(xn[0:3], ca.reshape(Rm, 9, 1), xn[12:])
        l_end = self.robot.functions["lengths_and_structure_R"](xn[0:3], xn[3:12])[0]
        gap = xn[18 : 18 + self.n] - l_end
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
        self._periods[key] = (sub, per)
        return sub, per


def twist_model(robot: Robot) -> TwistModel:
    """The :class:`TwistModel` of a robot, built once and cached per Robot."""
    tm = _TWIST_CACHE.get(robot)
    if tm is None:
        tm = TwistModel(robot)
        _TWIST_CACHE[robot] = tm
    return tm


# ---------------------------------------------------------------------------------- plant
@dataclass(frozen=True)
class SlackEvent:
    """A wire changing state in the plant: ``kind`` is "slack" or "retension"."""

    time: float
    wire: int  # 0-based
    kind: str
    tension: float  # the would-be tension (slack) or the impulse in N s (re-tension)


class Plant:
    """The simulated rig: integrates the unilateral-wire dynamics over control periods."""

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
        self.tm = twist_model(robot)
        self.n = robot.n_wires
        self.dt = float(dt)
        self.substeps = int(substeps)
        self.h = self.dt / self.substeps
        self.unilateral = bool(unilateral)
        sub, per = self.tm.period(self.substeps, self.h)
        self._sub, self._per = FastFunction(sub), FastFunction(per)
        self._dyn = FastFunction(self.tm.dyn)
        self._lr = FastFunction(self.tm.lengths_rates)
        self._energy = FastFunction(self.tm.energy)
        self.x = np.zeros(self.tm.nx)
        self.s = np.ones(self.n)
        self.t = 0.0
        self.events: list[SlackEvent] = []
        self.negative_tension_steps = 0

    # .............................................................................. state
    def set_state(self, X: np.ndarray, Xd: np.ndarray | None = None, t: float = 0.0) -> None:
        """Set the pose (Euler, m and rad) and its rate; every wire taut."""
        X = np.asarray(X, dtype=float)
        Xd = np.zeros(6) if Xd is None else np.asarray(Xd, dtype=float)
        if X.shape != (6,) or Xd.shape != (6,) or not np.all(np.isfinite(np.r_[X, Xd])):
            raise InputError("Plant.set_state: X and Xd must be finite (6,) arrays")
        R = rot_zyx_np(X[3:])
        omega = _euler_rate_map(X[3:]) @ Xd[3:]
        self.set_twist_state(X[:3], R, Xd[:3], omega, t)

    def set_twist_state(self, p, R, v, omega, t: float = 0.0) -> None:
        x = np.zeros(self.tm.nx)
        x[0:3], x[3:12], x[12:15], x[15:18] = p, np.asarray(R).T.ravel(), v, omega
        self.x = x
        self.s = np.ones(self.n)
        self._sync_drums(np.ones(self.n, dtype=bool))
        self.t = float(t)

    def _sync_drums(self, which: np.ndarray) -> None:
        lengths, ld, _ = self._lr(self.x)
        n = self.n
        self.x[18 : 18 + n][which] = lengths[which]
        self.x[18 + n :][which] = ld[which]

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

    def energy(self) -> tuple[float, float]:
        """(kinetic, potential) energy in J (potential of gravity only)."""
        k, v = self._energy(self.x, self.s)
        return float(k[0]), float(v[0])

    def tensions_now(self, tau: np.ndarray, w_ext: np.ndarray) -> np.ndarray:
        """Tensions in the wires now (0 on slack wires) under the actuator forces tau."""
        x = self.x
        _, t_all, _ = self._dyn(x[0:3], x[3:12], x[12:15], x[15:18], tau, w_ext, self.s)
        return self.s * t_all

    # .............................................................................. events
    def _resolve(self, tau: np.ndarray, w_ext: np.ndarray) -> None:
        """Make the taut/slack mask consistent at the current state (events recorded).

        Slack wires whose gap has closed re-tension first (impulse). Then the complementarity
        problem of the wires that are taut or just touching (gap 0, same speed) is solved by
        Murty's least-index principal pivoting, which terminates because the map from wire
        forces to wire accelerations is positive definite: a taut wire needs ``t >= 0``, a wire
        that goes slack needs its would-be tension ``tau + m l_ddot + b l_dot <= 0`` (its drum
        then pays out faster than the joint moves away, so the gap opens).
        """
        if not self.unilateral:
            return
        n = self.n
        if np.any(self.s == 0):
            gap = self.x[18 : 18 + n] - self._lr(self.x)[0]
            for i in np.nonzero((self.s == 0) & (gap < 0.0))[0]:
                self._retension(int(i))
        s0 = self.s.copy()
        touching = np.zeros(n, dtype=bool)  # slackened at this instant (gap 0, speeds equal)
        x = self.x
        for _ in range(4 * 2 ** min(n, 10)):
            _, t_all, _ = self._dyn(x[0:3], x[3:12], x[12:15], x[15:18], tau, w_ext, self.s)
            viol = ((self.s == 1) & (t_all < 0.0)) | (touching & (self.s == 0) & (t_all > 0.0))
            if not np.any(viol):
                break
            i = int(np.argmax(viol))
            if self.s[i] == 1:
                self.s[i] = 0.0
                touching[i] = True
                self._sync_drums(np.arange(n) == i)
            else:
                self.s[i] = 1.0
        for i in np.nonzero((s0 == 1) & (self.s == 0))[0]:
            _, t_all, _ = self._dyn(x[0:3], x[3:12], x[12:15], x[15:18], tau, w_ext, s0)
            self.events.append(SlackEvent(self.t, int(i), "slack", float(t_all[i])))

    def _retension(self, i: int) -> None:
        """Inelastic impulse that makes slack wire i taut again (drum and joint speeds match)."""
        x = self.x
        n = self.n
        _, _, Hf = self._dyn(x[0:3], x[3:12], x[12:15], x[15:18], np.zeros(n), np.zeros(6), self.s)
        H = Hf.reshape(6, 6, order="F")
        _, ld, Af = self._lr(x)
        a = Af.reshape(6, n, order="F")[:, i].copy()
        Hia = np.linalg.solve(H, a)
        lwd = x[18 + n + i]
        impulse = (ld[i] - lwd) / (1.0 / self.robot.geometry.actuator_inertia[i] + a @ Hia)
        impulse = max(impulse, 0.0)
        self.x[12:18] += Hia * impulse
        self.s[i] = 1.0
        self._sync_drums(np.arange(n) == i)
        self.events.append(SlackEvent(self.t, i, "retension", float(impulse)))

    # .............................................................................. stepping
    def step(self, tau: np.ndarray, w_ext: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Integrate one control period under constant tau and w_ext.

        Returns (tensions at the period start, min and max tension over the substep starts).
        """
        tau = np.asarray(tau, dtype=float)
        w_ext = np.asarray(w_ext, dtype=float)
        if tau.shape != (self.n,) or not np.all(np.isfinite(tau)):
            raise InputError(f"Plant.step: tau must be a finite ({self.n},) array, got {tau}")
        self._resolve(tau, w_ext)
        t_start = self.tensions_now(tau, w_ext)
        x_end, T, G, _ = self._per(self.x, tau, w_ext, self.s)
        n, ns = self.n, self.substeps
        T = T.reshape(n, ns, order="F")
        G = G.reshape(n, ns, order="F")
        taut = self.s == 1
        ok = not np.any(T[taut, :] < 0.0)
        if self.unilateral:
            ok = ok and not np.any(G[~taut, :] < 0.0)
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
            self._resolve(tau, w_ext)
            tk = self.tensions_now(tau, w_ext)
            lo, hi = np.minimum(lo, tk), np.maximum(hi, tk)
            x_next, _, _ = self._sub(self.x, tau, w_ext, self.s)
            self.x = x_next.copy()
        self.t = t0 + self.dt
        return t_start, lo, hi


# ---------------------------------------------------------------------------------- sensor
@dataclass(frozen=True)
class SensorModel:
    """Pose sensor: white noise (standard deviations) and a delay in whole control periods.

    Attributes:
        position_noise: m, per axis.
        attitude_noise: rad, per axis of a small rotation applied on the left of R.
        rate_noise: (m/s, rad/s) per axis on the Euler-angle rates handed to the controller.
        delay: periods between the sample and the controller seeing it.
        seed: random seed (numpy default_rng).
    """

    position_noise: float = 0.0
    attitude_noise: float = 0.0
    rate_noise: tuple[float, float] = (0.0, 0.0)
    delay: int = 0
    seed: int | None = 0

    def __post_init__(self) -> None:
        for name in ("position_noise", "attitude_noise"):
            v = getattr(self, name)
            if not (v >= 0 and math.isfinite(v)):
                raise InputError(f"SensorModel.{name} must be >= 0, got {v}")
        if len(self.rate_noise) != 2 or min(self.rate_noise) < 0:
            raise InputError(
                f"SensorModel.rate_noise must be two values >= 0, got {self.rate_noise}"
            )
        if int(self.delay) != self.delay or self.delay < 0:
            raise InputError(f"SensorModel.delay must be a whole number >= 0, got {self.delay}")


class _Sensor:
    def __init__(self, model: SensorModel) -> None:
        self.m = model
        self.rng = np.random.default_rng(model.seed)
        self.buf: deque[tuple[np.ndarray, np.ndarray]] = deque()

    def measure(self, p, R, v, omega) -> tuple[np.ndarray, np.ndarray]:
        m = self.m
        if m.position_noise > 0:
            p = p + self.rng.normal(0.0, m.position_noise, 3)
        if m.attitude_noise > 0:
            R = so3_exp(self.rng.normal(0.0, m.attitude_noise, 3)) @ R
        att = euler_zyx_from_matrix(R)
        X = np.r_[p, att]
        Xd = np.r_[v, euler_rates(att, omega)]
        if m.rate_noise[0] > 0:
            Xd[:3] += self.rng.normal(0.0, m.rate_noise[0], 3)
        if m.rate_noise[1] > 0:
            Xd[3:] += self.rng.normal(0.0, m.rate_noise[1], 3)
        self.buf.append((X, Xd))
        if len(self.buf) > m.delay + 1:
            self.buf.popleft()
        return self.buf[0]


# ---------------------------------------------------------------------------------- model errors
def perturbed_geometry(
    g: Geometry,
    attach_error: float = 0.0,
    base_error: float = 0.0,
    mass_error: float = 0.0,
    inertia_error: float = 0.0,
    rng: np.random.Generator | int | None = 0,
) -> Geometry:
    """A copy of g with estimation errors, for a controller model that differs from the plant.

    Every attachment point a_i (and base point B_i) moves by exactly ``attach_error``
    (``base_error``) metres in an independent uniformly random direction; mass and inertia are
    scaled by ``1 + mass_error`` and ``1 + inertia_error`` (relative, signed).
    """
    rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)

    def moved(a: np.ndarray, e: float) -> np.ndarray:
        if e == 0:
            return np.array(a)
        d = rng.normal(size=a.shape)
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        return a + e * d

    for name, v in [("attach_error", attach_error), ("base_error", base_error)]:
        if not (v >= 0 and math.isfinite(v)):
            raise InputError(f"perturbed_geometry: {name} must be >= 0 m, got {v}")
    for name, v in [("mass_error", mass_error), ("inertia_error", inertia_error)]:
        if not (v > -1 and math.isfinite(v)):
            raise InputError(f"perturbed_geometry: {name} must be > -1, got {v}")
    return dataclasses.replace(
        g,
        attach=moved(g.attach, attach_error),
        base=moved(g.base, base_error),
        mass=g.mass * (1.0 + mass_error),
        inertia=np.asarray(g.inertia) * (1.0 + inertia_error),
        source=f"{g.source} (perturbed)",
        allow_repeated_wires=True,
    )


# ---------------------------------------------------------------------------------- simulate
class ReferenceLike(Protocol):
    duration: float

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, Any]: ...


class ControllerLike(Protocol):
    name: str

    def reset(self, model: Robot, reference: Any, dt: float, load: Any = None) -> None: ...

    def step(self, t: float, X: np.ndarray, Xd: np.ndarray) -> np.ndarray: ...


#: An external load: ``load(t, X) -> (6,)`` wrench (fixed frame, about the reference point).
Load = Callable[[float, np.ndarray], np.ndarray]


@dataclass
class SimResult:
    """One closed-loop run, one row per control period (start of the period).

    Attributes: t (K,), X (K, 6) plant pose (Euler from R), R (K, 3, 3), twist (K, 6) (v, omega),
    X_ref (K, 6), tau (K, n) applied over the period, tensions (K, n) plant tensions at the
    period start, tension_lo / tension_hi (K, n) min / max over the substep boundaries,
    controller_time (K,) s, status (K,) controller status strings, events (slack/re-tension),
    negative_tension_steps (bilateral runs), limits (t_min, t_max).
    """

    controller: str
    t: np.ndarray
    X: np.ndarray
    R: np.ndarray
    twist: np.ndarray
    X_ref: np.ndarray
    tau: np.ndarray
    tensions: np.ndarray
    tension_lo: np.ndarray
    tension_hi: np.ndarray
    controller_time: np.ndarray
    status: np.ndarray
    events: list[SlackEvent]
    negative_tension_steps: int
    t_min: np.ndarray
    t_max: np.ndarray
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def diverged_at(self) -> float | None:
        """Time (s) at which the run left the reference by more than the divergence limit."""
        return self.info.get("diverged_at")

    @property
    def slack_events(self) -> int:
        """Number of times a wire went slack in the plant."""
        return sum(1 for e in self.events if e.kind == "slack")

    @property
    def slack_times(self) -> np.ndarray:
        return np.array([e.time for e in self.events if e.kind == "slack"])

    @property
    def R_ref(self) -> np.ndarray:
        return rot_zyx_np(self.X_ref[:, 3:])

    def attack_angle(self) -> np.ndarray:
        """Plant attack angle (rad), :func:`attack_angle` of R."""
        return attack_angle(self.R)

    def attack_error(self) -> np.ndarray:
        """Attack angle minus the reference's (rad), wrapped to (-pi, pi]."""
        d = attack_angle(self.R) - attack_angle(self.R_ref)
        return (d + np.pi) % (2 * np.pi) - np.pi

    def orientation_error(self) -> np.ndarray:
        """SO(3) error angle |log(R_ref^T R)| (rad) per period (atan2 form, exact when small)."""
        return rotation_angle(np.einsum("kji,kjl->kil", self.R_ref, self.R))

    def position_error(self) -> np.ndarray:
        """|p - p_ref| (m) per period."""
        return np.linalg.norm(self.X[:, :3] - self.X_ref[:, :3], axis=1)

    def within_limits(self, tol: float = 1e-6) -> bool:
        """Every plant tension within [t_min - tol, t_max + tol] at every substep boundary."""
        return bool(
            np.all(self.tension_lo >= self.t_min - tol)
            and np.all(self.tension_hi <= self.t_max + tol)
        )

    def failed_steps(self) -> int:
        """Control periods whose controller status was not "ok"."""
        return int(np.sum(self.status != "ok"))

    def save_npz(self, path: str | Path) -> Path:
        """Write t, X, X_ref, tau, tensions, slack_events (count) and extras to an .npz file."""
        path = Path(path)
        np.savez(
            path,
            t=self.t,
            X=self.X,
            X_ref=self.X_ref,
            tau=self.tau,
            tensions=self.tensions,
            slack_events=np.array(self.slack_events),
            twist=self.twist,
            tension_lo=self.tension_lo,
            tension_hi=self.tension_hi,
            attack_error=self.attack_error(),
            orientation_error=self.orientation_error(),
            slack_times=self.slack_times,
            controller=np.array(self.controller),
            controller_time=self.controller_time,
            status=self.status.astype(str),
        )
        return path


def simulate(
    plant: Robot,
    controller: ControllerLike,
    reference: ReferenceLike,
    duration: float | None = None,
    *,
    rate: float = 1000.0,
    substeps: int = 4,
    controller_model: Robot | None = None,
    sensor: SensorModel | None = None,
    load: Load | None = None,
    controller_load: Load | None = None,
    X0: np.ndarray | None = None,
    Xd0: np.ndarray | None = None,
    unilateral: bool = True,
    progress: Any = None,
    divergence: float = 0.5,
) -> SimResult:
    """Run the closed loop: plant (Eq. 6, unilateral wires) + sensor + controller at ``rate`` Hz.

    Args:
        plant: the simulated rig.
        controller: an object with ``reset(model, reference, dt, load)`` and
            ``step(t, X, Xd) -> tau``; reset is called here with ``controller_model``.
        reference: ``duration`` and ``sample(t) -> (X, Xd, Xdd, tau_or_None)``.
        duration: seconds (default: the reference's duration).
        rate: control rate, Hz; tau is held constant over each period (zero-order hold).
        substeps: RK4 steps per control period.
        controller_model: the controller's rig (default: the plant itself, a perfect model).
        sensor: pose/rate noise and delay (default: perfect, no delay).
        load: external wrench on the plant ``load(t, X)`` (e.g. aerodynamics), held over a period.
        controller_load: the load the controller believes in (default: ``load``).
        X0, Xd0: initial plant state (default: the reference at t = 0, at rest).
        unilateral: wires can only pull (default); False makes them rods (tests).
        progress: optional tqdm-like object with ``update(n)``.
        divergence: the run stops when the plant is this far (m, or rad of SO(3) error) from
            the reference, or its state is no longer finite; the result then ends there and
            ``result.diverged_at`` holds the time (None for a complete run).
    """
    if not (rate > 0 and math.isfinite(rate)):
        raise InputError(f"simulate: rate must be positive (Hz), got {rate}")
    dt = 1.0 / rate
    T = float(reference.duration if duration is None else duration)
    if not (T > 0 and math.isfinite(T)):
        raise InputError(f"simulate: duration must be positive, got {T}")
    K = int(round(T * rate))
    model = plant if controller_model is None else controller_model
    ctrl_load = load if controller_load is None else controller_load
    controller.reset(model, reference, dt, load=ctrl_load)
    pl = Plant(plant, dt, substeps=substeps, unilateral=unilateral)
    Xr0, Xdr0, _, _ = reference.sample(0.0)
    pl.set_state(Xr0 if X0 is None else X0, Xdr0 if Xd0 is None and X0 is None else Xd0)
    sens = _Sensor(sensor or SensorModel())
    n = plant.n_wires
    out = {
        k: np.zeros((K, w))
        for k, w in [
            ("X", 6),
            ("twist", 6),
            ("X_ref", 6),
            ("tau", n),
            ("tensions", n),
            ("lo", n),
            ("hi", n),
        ]
    }
    Rs = np.zeros((K, 3, 3))
    ctime = np.zeros(K)
    status = np.empty(K, dtype=object)
    zero = np.zeros(6)
    diverged_at = None
    for k in range(K):
        t = k * dt
        p, R, v, om = pl.x[0:3].copy(), pl.R, pl.x[12:15].copy(), pl.x[15:18].copy()
        X_true = np.r_[p, euler_zyx_from_matrix(R)]
        Xm, Xdm = sens.measure(p, R, v, om)
        c0 = time.perf_counter()
        tau = np.asarray(controller.step(t, Xm, Xdm), dtype=float)
        ctime[k] = time.perf_counter() - c0
        status[k] = getattr(controller, "status", "ok")
        w = zero if load is None else np.asarray(load(t, X_true), dtype=float)
        Xr = reference.sample(t)[0]
        if _diverged(X_true, R, Xr, divergence) or not np.all(np.isfinite(tau)):
            diverged_at = t
            break
        try:
            tens, lo, hi = pl.step(tau, w)
        except np.linalg.LinAlgError:
            diverged_at = t
            break
        out["X"][k], out["twist"][k] = X_true, np.r_[v, om]
        out["X_ref"][k] = Xr
        out["tau"][k], out["tensions"][k], out["lo"][k], out["hi"][k] = tau, tens, lo, hi
        Rs[k] = R
        if progress is not None and (k % 100 == 99 or k == K - 1):
            progress.update(100 if k % 100 == 99 else (k % 100) + 1)
    Kd = K if diverged_at is None else int(round(diverged_at * rate))
    return SimResult(
        controller=getattr(controller, "name", type(controller).__name__),
        t=np.arange(Kd) * dt,
        X=out["X"][:Kd],
        R=Rs[:Kd],
        twist=out["twist"][:Kd],
        X_ref=out["X_ref"][:Kd],
        tau=out["tau"][:Kd],
        tensions=out["tensions"][:Kd],
        tension_lo=out["lo"][:Kd],
        tension_hi=out["hi"][:Kd],
        controller_time=ctime[:Kd],
        status=status[:Kd].astype(str),
        events=list(pl.events),
        negative_tension_steps=pl.negative_tension_steps,
        t_min=np.asarray(plant.tension_min),
        t_max=np.asarray(plant.tension_max),
        info={
            "rate": rate,
            "substeps": substeps,
            "unilateral": unilateral,
            "duration": T,
            "diverged_at": diverged_at,
        },
    )


def _diverged(X: np.ndarray, R: np.ndarray, X_ref: np.ndarray, limit: float) -> bool:
    if not (np.all(np.isfinite(X)) and np.all(np.isfinite(R))):
        return True
    if np.linalg.norm(X[:3] - X_ref[:3]) > limit:
        return True
    return float(rotation_angle(rot_zyx_np(X_ref[3:]).T @ R)) > limit
