"""The simulated rig on elastic wires: each wire a unilateral spring-damper between its winch and
the model (``docs/tracking.md``, "Elastic wires").

Plant:

* State ``x = (p, R9, v, omega, L, L_dot)`` as the rigid :class:`~wdpss_opt.sim.plant.Plant`'s,
  with ``L_i`` the *unstretched* paid-out length of wire i; dynamics
  :class:`wdpss_opt.model.twist.ElasticTwistModel` (tension ``t_i = max(0, EA_i e_i / L_i +
  c_i (l_dot_i - L_dot_i))`` while the stretch ``e_i = l_i - L_i > 0``, else 0; drums
  ``m_i L_ddot_i = t_i - tau_i - b_i L_dot_i``). Slack is a physical event here: a wire whose
  tension reaches 0 simply stops pulling, and pulls again when it is stretched; no
  complementarity problem, no impulse.
* Damping ``c_i = wire_damping(EA_i, L_i, damping_ratio_i, m)`` (:func:`wdpss_opt.cables.
  wire_damping`, m the model's mass) with the unstretched lengths at the start of the run, then
  held fixed; ``damping=`` overrides it (N s/m per wire, e.g. zeros for the energy test).
* Start: :meth:`ElasticPlant.set_state` puts the model at a pose with the wires stretched to
  given tensions (``L = EA l / (EA + t)``, :func:`wdpss_opt.cables.unstretched_lengths`; the
  drums move with the joints so that the dampers are idle), by default the tensions
  :func:`wdpss_opt.tension.distribute` gives there: the static equilibrium, gravity included.
* Integrator: RK4 with ``substeps`` steps per control period and R put back on SO(3) after each
  step, as the rigid plant. The elastic plant is stiff (the model's modes on its wires reach
  ~170 Hz on the paper rig, the drums add more), so the step must obey the **substep rule**
  ``h omega_max <= H_OMEGA`` (0.5), with ``omega_max`` the largest ``|eigenvalue|`` of the plant
  linearised at its start state (:func:`omega_max`); by eigenvalue interlacing it is at least
  ``2 pi`` times the highest frequency of ``robot.modes`` (winches locked) and the drum mode
  ``sqrt(k_i / m_i)`` (``k_i = EA_i / L_i``, model held), both also computed as floors. At
  ``h omega = 0.5`` RK4 is far inside its stability limit (2.83 on the imaginary axis), its
  frequency error is ``(h omega)^4 / 120 = 5e-4`` and its numerical damping ratio
  ``(h omega)^5 / 144 = 2e-4`` (1 % of the wires' 0.02). A coarser step is refused with an
  :class:`~wdpss_opt.errors.InputError` that names the substeps needed
  (:func:`needed_substeps`); nothing is raised silently.
* Events: at every substep boundary the indicator ``g_i = min(EA_i e_i / L_i, f_i)`` (positive
  exactly when the wire pulls) is checked; a sign change is a
  :class:`~wdpss_opt.sim.events.SlackEvent` ("slack" or "retension") at the time where ``g``
  crosses zero (linear between the boundaries), its ``tension`` the value of ``g`` (N) at the
  boundary after the change. Tensions are never negative by construction.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from ..cables import unstretched_lengths, wire_damping
from ..errors import InputError
from ..evaluators import FastFunction
from ..model import Robot
from ..model.twist import ElasticTwistModel
from ..rotations import euler_rate_map_np, rot_zyx_np
from .events import SlackEvent
from .faults import WireFault, elastic_fault_period_function
from .plant import BodyState
from .rk4 import rk4_so3_step

__all__ = [
    "H_OMEGA",
    "ElasticPlant",
    "elastic_model",
    "elastic_period_functions",
    "needed_substeps",
    "omega_max",
]

#: Largest RK4 step times the plant's highest angular frequency (see the module docstring).
H_OMEGA = 0.5


def elastic_model(robot: Robot) -> ElasticTwistModel:
    """The elastic-wire twist model of ``robot`` (built once per robot)."""
    return robot.derived("twist_elastic", lambda: ElasticTwistModel(robot.geometry))


def elastic_period_functions(
    robot: Robot, n_sub: int, h: float, locked: bool = False
) -> ca.Function:
    """``period(x, tau, w_ext, c) -> (x_end, T, G, Xs)``: ``n_sub`` RK4 steps of ``h`` s (built
    once per robot, n_sub, h and locked). T and G (n, n_sub + 1): tensions and indicators ``g``
    at every substep boundary, the start included; Xs (nx, n_sub) the state at each substep
    end. ``locked``: winches locked (tau is then ignored)."""
    key = ("elastic_period", int(n_sub), float(h), bool(locked))
    return robot.derived(key, lambda: _build_period(robot, int(n_sub), float(h), bool(locked)))


def _build_period(robot: Robot, n_sub: int, h: float, locked: bool) -> ca.Function:
    em = elastic_model(robot)
    n = em.n
    x = ca.SX.sym("x", em.nx)
    tau, w_ext, c = ca.SX.sym("tau", n), ca.SX.sym("w_ext", 6), ca.SX.sym("c", n)

    def f(xx):
        if locked:
            return em.rhs_locked(xx, w_ext, c)[0]
        return em.rhs(xx, tau, w_ext, c)[0]

    xn = rk4_so3_step(f, x, h)
    sub = ca.Function("elastic_substep", [x, tau, w_ext, c], [xn])
    t0, g0, _, _ = em.forces(x, c)
    ts, gs, xs = [t0], [g0], []
    xk = x
    for _ in range(n_sub):
        xk = sub(xk, tau, w_ext, c)
        tk, gk, _, _ = em.forces(xk, c)
        xs.append(xk)
        ts.append(tk)
        gs.append(gk)
    return ca.Function(
        "elastic_period",
        [x, tau, w_ext, c],
        [xk, ca.horzcat(*ts), ca.horzcat(*gs), ca.horzcat(*xs)],
        ["x", "tau", "w_ext", "c"],
        ["x_end", "T", "G", "Xs"],
    )


def omega_max(
    robot: Robot, X: np.ndarray, tensions: np.ndarray, damping: np.ndarray | None = None
) -> dict[str, float]:
    """The plant's highest angular frequency (rad/s) at rest at pose ``X`` (Euler) with wire
    tensions ``tensions`` (N): ``{"omega_max", "linearised", "modes", "drum"}``.

    ``linearised``: the largest ``|eigenvalue|`` of ``d xdot / d x`` of the free-drum plant
    (damping ``damping``, default the geometry's); ``modes``: ``2 pi`` times the highest
    frequency of :meth:`Robot.modes` (winches locked); ``drum``: ``max sqrt(EA_i / (L_i m_i))``;
    ``omega_max`` the largest of the three.
    """
    g = robot.geometry
    X = np.asarray(X, dtype=float)
    t = np.asarray(tensions, dtype=float)
    em = elastic_model(robot)
    x = _rest_state(robot, X, t)
    L = x[18 : 18 + em.n]
    c = _damping(robot, L, damping)
    J = np.asarray(em.jac(x, np.zeros(6), c)[0])
    if not np.all(np.isfinite(J)):
        raise InputError("omega_max: the plant's linearisation is not finite at this state")
    lin = float(np.max(np.abs(np.linalg.eigvals(J))))
    f = robot.modes(X, t).frequencies_hz
    modes = 2.0 * math.pi * float(np.max(np.abs(f)))
    m = np.asarray(g.actuator_inertia, dtype=float)
    drum = float(np.max(np.sqrt(em.EA / L / np.where(m > 0, m, np.inf))))
    return {
        "omega_max": max(lin, modes, drum),
        "linearised": lin,
        "modes": modes,
        "drum": drum,
    }


def needed_substeps(omega: float, dt: float) -> int:
    """Fewest RK4 substeps per control period of ``dt`` s for ``h omega <= H_OMEGA``."""
    return max(1, math.ceil(dt * omega / H_OMEGA - 1e-9))


def _rest_state(robot: Robot, X: np.ndarray, tensions: np.ndarray) -> np.ndarray:
    n = robot.n_wires
    x = np.zeros(18 + 2 * n)
    x[0:3] = X[:3]
    x[3:12] = rot_zyx_np(X[3:]).T.ravel()
    lengths = robot.call("lengths", X)[0]
    x[18 : 18 + n] = unstretched_lengths(robot.geometry.cable_EA, lengths, tensions)
    return x


def _damping(robot: Robot, L: np.ndarray, damping: np.ndarray | None) -> np.ndarray:
    g = robot.geometry
    if damping is None:
        return wire_damping(g.cable_EA, L, g.cable_damping_ratio, g.mass)
    return np.asarray(damping, dtype=float)


class ElasticPlant(BodyState):
    """The simulated rig on elastic wires (see the module docstring); the interface of
    :class:`~wdpss_opt.sim.plant.Plant` that :func:`~wdpss_opt.sim.simulate` uses.

    Args:
        robot: the rig (``[cable]`` EA, damping_ratio; actuator inertia m_i > 0 unless locked).
        dt: control period (s).
        substeps: RK4 steps per period; checked against the substep rule at :meth:`set_state`.
        damping: per-wire damper coefficients c_i (N s/m), or None for the geometry's ratio.
        locked: winches locked (L fixed, tau ignored): the setting of :meth:`Robot.modes`.

    Belongs to the thread that created it (its evaluation buffers).
    """

    wires = "elastic"

    def __init__(
        self,
        robot: Robot,
        dt: float,
        substeps: int = 4,
        *,
        damping: np.ndarray | None = None,
        locked: bool = False,
    ) -> None:
        real = (int, float, np.integer, np.floating)
        if isinstance(dt, bool) or not isinstance(dt, real) or not (dt > 0 and math.isfinite(dt)):
            raise InputError(f"ElasticPlant: dt must be a positive number (s), got {dt!r}")
        if (
            isinstance(substeps, bool)
            or not isinstance(substeps, real)
            or not math.isfinite(substeps)
            or int(substeps) != substeps
            or int(substeps) < 1
        ):
            raise InputError(
                f"ElasticPlant: substeps must be a whole number >= 1, got {substeps!r}"
            )
        g = robot.geometry
        if not locked and np.any(g.actuator_inertia <= 0):
            raise InputError(
                "ElasticPlant: free drums need actuator inertia m_i > 0 "
                "(m L_ddot = t - tau - b L_dot); use locked=True for locked winches"
            )
        self.n = n = robot.n_wires
        if damping is not None:
            d = np.asarray(damping, dtype=float)
            if d.shape != (n,) or not np.all(np.isfinite(d)) or np.any(d < 0):
                raise InputError(
                    f"ElasticPlant: damping must be {n} finite values >= 0 (N s/m), got {damping}"
                )
            damping = d
        self.robot = robot
        self.model = elastic_model(robot)
        self.dt = float(dt)
        self.substeps = int(substeps)
        self.h = self.dt / self.substeps
        self.locked = bool(locked)
        self.unilateral = True
        self._damping_given = damping
        self.c = np.zeros(n) if damping is None else damping
        per = elastic_period_functions(robot, self.substeps, self.h, self.locked)
        self._per = FastFunction(per)
        self._forces = FastFunction(self.model.forces)
        self._energy = FastFunction(self.model.energy)
        self.x = np.zeros(self.model.nx)
        self.t = 0.0
        self.events: list[SlackEvent] = []
        self.negative_tension_steps = 0
        self.omega: dict[str, float] = {}
        self._g = np.ones(n)
        self._ready = False
        #: wire faults in effect (:meth:`apply_fault`, :mod:`wdpss_opt.sim.faults`)
        self.broken = np.zeros(n, dtype=bool)
        self.stuck = np.zeros(n, dtype=bool)
        self._fper = None

    def apply_fault(self, fault: WireFault) -> None:
        """Put a wire fault into effect now: a break removes the spring (no force on the model
        or the drum, which runs free), a stuck winch holds its unstretched length L_i."""
        i = int(fault.wire)
        if self._fper is None:
            per = elastic_fault_period_function(self.robot, self.substeps, self.h)
            self._fper = FastFunction(per)
        if fault.kind == "break":
            self.broken[i], self.stuck[i] = True, False
            self._g[i] = -1.0  # no slack event: the wire is gone
        else:
            self.stuck[i] = True
            self.x[18 + self.n + i] = 0.0  # the drum stops; the spring takes up the motion

    # .............................................................................. state
    def set_state(
        self,
        X: np.ndarray,
        Xd: np.ndarray | None = None,
        t: float = 0.0,
        tensions: np.ndarray | None = None,
    ) -> None:
        """Pose X (Euler, m and rad), its rate Xd, and the wires stretched to ``tensions`` (N;
        default: :func:`~wdpss_opt.tension.distribute` at X, the static equilibrium): the
        same as :meth:`set_pose` then :meth:`stretch`."""
        self.set_pose(X, Xd, t)
        self.stretch(tensions)

    def set_pose(self, X: np.ndarray, Xd: np.ndarray | None = None, t: float = 0.0) -> None:
        """Pose and rate only; the wires are stretched by :meth:`stretch` before the first
        step (so a caller can choose the tensions after seeing the pose)."""
        X = np.asarray(X, dtype=float)
        Xd = np.zeros(6) if Xd is None else np.asarray(Xd, dtype=float)
        if X.shape != (6,) or Xd.shape != (6,) or not np.all(np.isfinite(np.r_[X, Xd])):
            raise InputError("ElasticPlant.set_state: X and Xd must be finite (6,) arrays")
        x = np.zeros(self.model.nx)
        x[0:3] = X[:3]
        x[3:12] = rot_zyx_np(X[3:]).T.ravel()
        x[12:15] = Xd[:3]
        x[15:18] = euler_rate_map_np(X[3:]) @ Xd[3:]
        self.x = x
        self.t = float(t)
        self._ready = False

    def stretch(self, tensions: np.ndarray | None = None) -> None:
        """Stretch the wires to ``tensions`` (N, >= 0; default: :func:`distribute` at the
        pose) at the current pose: ``L = EA l / (EA + t)``; the drums move with the joints
        (``L_dot = l_dot``, dampers idle). Fixes the damping (unless given) and checks the
        substep rule: :class:`InputError` when ``h omega_max > H_OMEGA``, naming the
        substeps needed."""
        X = self.pose
        if tensions is None:
            from ..tension import distribute

            res = distribute(self.robot, X)
            if not res.ok:
                raise InputError(
                    "ElasticPlant.stretch: no feasible tensions at the start pose; pass tensions"
                )
            tensions = res.tensions
        t0 = np.asarray(tensions, dtype=float)
        if t0.shape != (self.n,) or not np.all(np.isfinite(t0)) or np.any(t0 < 0):
            raise InputError(
                f"ElasticPlant.stretch: tensions must be {self.n} finite values >= 0 N, got "
                f"{tensions}"
            )
        n = self.n
        x = self.x.copy()
        x[18 : 18 + n] = _rest_state(self.robot, X, t0)[18 : 18 + n]
        c = _damping(self.robot, x[18 : 18 + n], self._damping_given)
        _, _, _, ldot = self._forces(x, c)
        x[18 + n :] = 0.0 if self.locked else ldot
        self.omega = omega_max(self.robot, X, t0, c)
        need = needed_substeps(self.omega["omega_max"], self.dt)
        if self.h * self.omega["omega_max"] > H_OMEGA * (1 + 1e-9):
            raise InputError(
                f"substeps: the elastic plant needs h omega_max <= {H_OMEGA:g}: omega_max = "
                f"{self.omega['omega_max']:.4g} rad/s here (highest locked-winch mode "
                f"{self.omega['modes'] / (2 * math.pi):.4g} Hz, with the drums free "
                f"{self.omega['linearised'] / (2 * math.pi):.4g} Hz), so at "
                f"{1 / self.dt:g} Hz control at least {need} substeps; got {self.substeps}"
            )
        self.c = c
        self.x = x
        self.initial_tensions = t0.copy()
        self._g = np.asarray(self._forces(x, c)[1]).copy()
        self._ready = True

    @property
    def unstretched(self) -> np.ndarray:
        """Unstretched paid-out lengths L (m)."""
        return self.x[18 : 18 + self.n].copy()

    def tensions_now(self) -> np.ndarray:
        """Wire tensions now (N, >= 0; 0 on a broken wire)."""
        t = np.asarray(self._forces(self.x, self.c)[0]).copy()
        t[self.broken] = 0.0
        return t

    def energy(self, tau: np.ndarray | None = None) -> tuple[float, float]:
        """(kinetic, potential) in J; potential: gravity, springs and ``tau . L`` (constant
        drum forces tau, default 0)."""
        tau = np.zeros(self.n) if tau is None else np.asarray(tau, dtype=float)
        k, v = self._energy(self.x, tau)
        return float(k[0]), float(v[0])

    # .............................................................................. stepping
    def step(
        self, tau: np.ndarray, w_ext: np.ndarray, record: bool = False
    ) -> tuple[np.ndarray, ...]:
        """Integrate one control period under constant tau and w_ext.

        Returns (tensions at the period start, min and max tension over the substep
        boundaries), and with ``record`` also the states at the substep ends (nx, substeps).
        """
        if not self._ready:
            raise InputError("ElasticPlant.step: call set_state first")
        tau = np.asarray(tau, dtype=float)
        w_ext = np.asarray(w_ext, dtype=float)
        if tau.shape != (self.n,) or not np.all(np.isfinite(tau)):
            raise InputError(
                f"ElasticPlant.step: tau must be a finite ({self.n},) array, got {tau}"
            )
        if self._fper is None:
            x_end, T, G, Xs = self._per(self.x, tau, w_ext, self.c)
        else:
            alive = (~self.broken).astype(float)
            x_end, T, G, Xs = self._fper(
                self.x, tau, w_ext, self.c, alive, self.stuck.astype(float)
            )
        n, ns = self.n, self.substeps
        T = T.reshape(n, ns + 1, order="F")
        G = G.reshape(n, ns + 1, order="F")
        self._record_events(G)
        self.x = x_end.copy()
        self.t += self.dt
        out = (T[:, 0].copy(), T.min(axis=1), T.max(axis=1))
        if record:
            return (*out, Xs.reshape(self.model.nx, ns, order="F").copy())
        return out

    def _record_events(self, G: np.ndarray) -> None:
        prev = self._g
        for j in range(G.shape[1]):
            gj = G[:, j]
            change = (prev > 0) != (gj > 0)
            for i in np.nonzero(change)[0]:
                if j == 0:  # a change at the period start itself (state set from outside)
                    at = self.t
                else:
                    a, b = prev[i], gj[i]
                    frac = a / (a - b) if a != b else 1.0
                    at = self.t + self.h * (j - 1 + min(max(frac, 0.0), 1.0))
                kind = "slack" if gj[i] <= 0 else "retension"
                self.events.append(SlackEvent(float(at), int(i), kind, float(gj[i])))
            prev = gj
        self._g = G[:, -1].copy()
