"""The controller base class, gains, pose errors and the tension distribution used by controllers.

Every controller follows one protocol (:class:`wdpss_opt.signals.Controller`)::

    ctrl.reset(model, reference, dt, load=None)   # model: the controller's Robot
    tau = ctrl.step(t, X, Xd)                     # measured pose / Euler rates -> actuator forces
    ctrl.status                                   # a ControllerStatus; ctrl.detail says why

Whatever the law, :meth:`Controller.step` also checks that the controller can do its job: a
non-finite measurement gives ``BAD_MEASUREMENT`` (and a NaN command), a non-finite command
``NON_FINITE_OUTPUT``, and a measured pose farther from the reference than ``error_limit``
(``DEFAULT_ERROR_LIMIT``: 0.25 m, 0.25 rad of SO(3) error, half the simulator's divergence
limit) ``TRACKING_LOST``, even when its solver succeeded.

``tau`` (N, one per wire) reels the wire in: ``M l_ddot + B l_dot = t - tau``
(``docs/model.md``). The load is ``load(t, X, Xd) -> (6,)``, the external wrench (fixed frame,
about the reference point) the controller believes acts besides gravity at the pose ``X``
moving at ``Xd``, e.g. the aero model's at the tunnel speed. Controllers see a model and a
measurement; they never import the simulator.
"""

from __future__ import annotations

import math
from typing import Any

import casadi as ca
import numpy as np
import scipy.sparse as sp

from ..errors import InputError
from ..evaluators import FastFunction
from ..model import Robot
from ..rotations import (
    euler_angle_distance,
    euler_rate_map_dot_np,
    euler_rate_map_dot_sym,
    euler_rate_map_np,
    rot_zyx_np,
    so3_log_np,
    so3_log_sym,
)
from ..signals import ControllerStatus, as_load
from .faults import limits_without

__all__ = [
    "DEFAULT_ERROR_LIMIT",
    "Controller",
    "ControllerOptionError",
    "Distributor",
    "gain_matrix",
    "pose_error",
    "twist_reference",
]

#: (position m, angle rad): a measured pose this far from the reference is ``TRACKING_LOST``.
DEFAULT_ERROR_LIMIT = (0.25, 0.25)


class ControllerOptionError(InputError):
    """A controller option is unusable; ``option`` names it (e.g. "wn")."""

    def __init__(self, option: str, reason: str) -> None:
        self.option = option
        self.reason = reason
        super().__init__(f"{option}: {reason}")


def check_option(
    name: str, value: Any, *, lo: float | None = None, strict: bool = False, scalar: bool = False
) -> Any:
    """``value`` as floats (scalar or array; one number if ``scalar``), finite and above
    ``lo``, or a :class:`ControllerOptionError` naming the option."""
    if isinstance(value, (str, bytes, bool, np.bool_)):
        raise ControllerOptionError(name, f"must be a number or numbers, got {value!r}")
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ControllerOptionError(name, f"must be a number or numbers, got {value!r}") from None
    if scalar and a.size != 1:
        raise ControllerOptionError(name, f"must be one number, got {value!r}")
    if scalar:
        a = a.reshape(())
    if a.size == 0 or not np.all(np.isfinite(a)):
        raise ControllerOptionError(name, f"must be finite numbers, got {value!r}")
    if lo is not None and np.any(a <= lo if strict else a < lo):
        rel = ">" if strict else ">="
        raise ControllerOptionError(name, f"must be {rel} {lo:g}, got {value!r}")
    return a


def whole_option(name: str, value: Any, lo: int) -> int:
    """``value`` as a whole number >= lo, or a :class:`ControllerOptionError` naming it."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.number)):
        raise ControllerOptionError(name, f"must be a whole number >= {lo}, got {value!r}")
    if not (math.isfinite(value) and int(value) == value and value >= lo):
        raise ControllerOptionError(name, f"must be a whole number >= {lo}, got {value!r}")
    return int(value)


def gain_matrix(name: str, k: Any) -> np.ndarray:
    """A 6x6 gain from a scalar, two values (translation, rotation), six values or a matrix."""
    a = check_option(name, k)
    if a.ndim == 0:
        a = np.full(6, float(a))
    elif a.shape == (2,):
        a = np.repeat(a, 3)
    if a.shape == (6,):
        a = np.diag(a)
    if a.shape != (6, 6):
        raise ControllerOptionError(
            name, f"expected a scalar, 2 or 6 values or a 6x6 matrix, got {k!r}"
        )
    if np.any(np.linalg.eigvalsh(0.5 * (a + a.T)) < 0):
        raise ControllerOptionError(name, f"gain must be positive semi-definite, got {k!r}")
    return a


def twist_reference(X, Xd, Xdd) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(R, twist (v, omega), twist acceleration (a_O, omega_dot)) of an Euler-angle reference."""
    att, attd, attdd = X[3:], Xd[3:], Xdd[3:]
    E = euler_rate_map_np(att)
    om = E @ attd
    omd = E @ attdd + euler_rate_map_dot_np(att, attd) @ attd
    return rot_zyx_np(att), np.r_[Xd[:3], om], np.r_[Xdd[:3], omd]


def pose_error(X_ref: np.ndarray, X: np.ndarray) -> np.ndarray:
    """(p_ref - p, log(R_ref R^T)): position error and the fixed-frame rotation vector (rad)."""
    return np.r_[X_ref[:3] - X[:3], so3_log_np(rot_zyx_np(X_ref[3:]) @ rot_zyx_np(X[3:]).T)]


class Controller:
    """Base class: stores the model, reference, period and load; subclasses define ``_step``."""

    name = "controller"

    def __init__(self) -> None:
        self.status = ControllerStatus.OK
        self.detail = ""
        self.model: Robot | None = None
        self.reference: Any = None
        self.dt = 0.0
        self.load = None
        #: (m, rad): measured poses farther from the reference are ``TRACKING_LOST``.
        self.error_limit = DEFAULT_ERROR_LIMIT
        self._x_ref: np.ndarray | None = None  # reference pose of this step (set by _step)
        #: wire-fault detection (:class:`~wdpss_opt.control.faults.FaultMonitor`); None: off
        self.fault_monitor: Any = None
        #: wires found failed (0-based) and what was done about each (``observe_wires``)
        self.failed: set[int] = set()
        self.fault_log: list[dict[str, Any]] = []
        #: the tensions (N) the last step planned, for the monitor (set with a monitor only)
        self.planned_tensions: np.ndarray | None = None
        self._last_X: np.ndarray | None = None  # the last measured pose (for the monitor)
        self._last_tau: np.ndarray | None = None  # the last command (for the monitor)
        self.until: float | None = None  # the run's last time, s (see reset)

    def reset(
        self,
        model: Robot,
        reference: Any,
        dt: float,
        load: Any = None,
        until: float | None = None,
    ) -> None:
        """Start a run on ``model`` along ``reference`` at period ``dt`` (s). ``until`` (s):
        the run's last time when the caller knows it (the simulator passes it), so that
        controllers that precompute along the reference (the MPC's linearisation) stop
        there; None: the whole reference."""
        if not isinstance(model, Robot):
            raise InputError(f"{self.name}.reset: model must be a Robot, got {type(model)}")
        if not (dt > 0 and math.isfinite(dt)):
            raise InputError(f"{self.name}.reset: dt must be positive, got {dt}")
        lim = np.asarray(self.error_limit, dtype=float)
        if lim.shape != (2,) or not np.all(lim > 0):
            raise InputError(
                f"{self.name}.reset: error_limit must be (m, rad) > 0, got {self.error_limit!r}"
            )
        if until is not None and not (until > 0 and math.isfinite(until)):
            raise InputError(f"{self.name}.reset: until must be positive (s), got {until!r}")
        self.model, self.reference, self.dt = model, reference, float(dt)
        self.until = None if until is None else float(until)
        self.load = as_load(load)
        self.set_status(ControllerStatus.OK)
        self.failed, self.fault_log, self.planned_tensions = set(), [], None
        self._last_X = self._last_tau = None
        self._setup()
        if self.fault_monitor is not None:
            self.fault_monitor.reset(model, self.dt)

    # ------------------------------------------------------------------ wire faults
    @property
    def wants_wire_measurements(self) -> bool:
        """Whether :meth:`observe_wires` uses the measurements (only with a fault monitor): the
        simulator skips measuring the wires for a controller that does not."""
        return self.fault_monitor is not None

    def observe_wires(self, t: float, tensions: np.ndarray, drum_lengths: np.ndarray) -> None:
        """The wire measurements before a step: load-cell tensions (N) and drum-encoder
        lengths (m). With a :attr:`fault_monitor`, a detected fault reconfigures the
        controller (``docs/tracking.md``, "A wire breaks"); without one, nothing happens."""
        mon = self.fault_monitor
        if mon is None or self.model is None:
            return
        # planned tensions are trusted only from a step whose distribution succeeded (after a
        # loss the clipped tensions of an infeasible distribution would read as more breaks)
        planned = self.planned_tensions if self.status is ControllerStatus.OK else None
        found = mon.update(t, tensions, drum_lengths, planned, self._last_X, self._last_tau)
        for i, kind in found:
            self._handle_fault(float(t), i, kind)

    def _handle_fault(self, t: float, i: int, kind: str) -> None:
        from .faults import limits_without

        self.failed.add(i)
        entry: dict[str, Any] = {"wire": i + 1, "kind": kind, "detected_at": t}
        self.fault_log.append(entry)
        if not self._reconfigure():
            entry["response"] = "none: this controller cannot drop a wire"
            return
        lo, hi = limits_without(self.model, self.failed, float(getattr(self, "margin", 0.0)))
        entry.update(self._respond(t, lo, hi, self.fault_monitor.response_for(i)))
        if entry["response"] == "hold":
            self._replan(t)

    def _replan(self, t: float) -> None:
        """After a hold: recompute what the law precomputed along the reference (MPC)."""

    def _respond(self, t: float, lo: np.ndarray, hi: np.ndarray, mode: str) -> dict[str, Any]:
        """Hold the reference when the reduced distribution is feasible along the rest of it
        (response "auto" or "hold"), else plan a safe stop (see :mod:`.faults`)."""
        from .faults import CHECK_STEP, SafeStop, feasible_along, holdable

        ref, model = self.reference, self.model
        T = float(ref.duration)
        if mode != "safe-stop":
            times = np.r_[np.arange(t, T, CHECK_STEP), T]
            ok = feasible_along(model, ref, times, lo, hi, self.load)
            if ok.all() or mode == "hold":
                bad = "" if ok.all() else f" (infeasible from {times[np.argmin(ok)]:.3f} s)"
                return {"response": "hold" + bad}
        ramp = float(getattr(ref, "ramp", 1.0) or 1.0)
        rate = float(getattr(ref, "rate", 0.157))
        stop = SafeStop(ref, t, ref.sample(t)[0], ramp, rate)
        tt = np.r_[np.arange(0.0, T, CHECK_STEP), T]
        poses = np.vstack([stop.X1, np.asarray(ref.sample(tt)[0])])
        loads = None
        if self.load is not None:
            loads = np.array([self._load(t, X, np.zeros(6)) for X in poses])
        ok = holdable(model, poses, self.failed, lo, hi, loads)
        if not ok.any():
            return {"response": "none: no holdable attitude"}
        d = np.max(np.abs(poses - stop.X1), axis=1)
        j = int(np.argmin(np.where(ok, d, np.inf)))
        stop = SafeStop(ref, t, poses[j], ramp, rate)
        self._set_reference(stop)
        return {"response": "safe-stop", "stop": stop.spec()}

    def _reconfigure(self) -> bool:
        """Drop the wires of :attr:`failed` (bounds [0, 0]); False when the law cannot."""
        return False

    def _set_reference(self, reference: Any) -> None:
        """Follow a new reference from now on (a safe stop)."""
        self.reference = reference

    def set_status(self, status: ControllerStatus, detail: str = "") -> None:
        """Record the outcome of the current step (``detail``: why, with numbers)."""
        self.status, self.detail = status, detail

    def _setup(self) -> None:  # pragma: no cover - overridden
        pass

    def _load(self, t: float, X: np.ndarray, Xd: np.ndarray) -> np.ndarray:
        """The believed external wrench at ``t`` for the pose ``X`` moving at ``Xd``."""
        if self.load is None:
            return np.zeros(6)
        return np.asarray(self.load(t, X, Xd), dtype=float)

    def step(self, t: float, X: np.ndarray, Xd: np.ndarray) -> np.ndarray:
        if self.model is None:
            raise InputError(f"{self.name}.step called before reset")
        t, X, Xd = float(t), np.asarray(X, dtype=float), np.asarray(Xd, dtype=float)
        n = self.model.n_wires
        if not (np.all(np.isfinite(X)) and np.all(np.isfinite(Xd))):
            self.set_status(
                ControllerStatus.BAD_MEASUREMENT,
                f"{self.name}: measurement not finite at t = {t:.6g} s: X {X}, Xd {Xd}",
            )
            return np.full(n, np.nan)
        self._x_ref = None
        tau = np.asarray(self._step(t, X, Xd), dtype=float)
        if self.fault_monitor is not None:
            self.planned_tensions = self._planned_tensions(t, X, Xd, tau)
            self._last_X, self._last_tau = X, tau
        if tau.shape != (n,) or not np.all(np.isfinite(tau)):
            bad = np.nonzero(~np.isfinite(tau.ravel()))[0] + 1
            self.set_status(
                ControllerStatus.NON_FINITE_OUTPUT,
                f"{self.name}: command not finite at t = {t:.6g} s (wires {bad.tolist()}; "
                f"{self.status.value}: {self.detail})",
            )
            return tau
        lost = self._tracking_lost(t, X)
        if lost:
            if self.status is not ControllerStatus.OK:
                lost += f"; {self.status.value}: {self.detail}"
            self.set_status(ControllerStatus.TRACKING_LOST, lost)
        return tau

    def _tracking_lost(self, t: float, X: np.ndarray) -> str:
        """Why the measured pose X is beyond ``error_limit`` from the reference ("" if not)."""
        Xr = self._x_ref
        if Xr is None:
            Xr = np.asarray(self.reference.sample(t)[0], dtype=float)
        lim_p, lim_a = self.error_limit
        x, xr = X.tolist(), Xr.tolist()  # six numbers: plain floats are ~20x faster than numpy
        dp = math.sqrt(sum((xr[i] - x[i]) ** 2 for i in range(3)))
        da = euler_angle_distance(x[3:], xr[3:], lim_a)
        if dp <= lim_p and da <= lim_a:
            return ""
        da = euler_angle_distance(x[3:], xr[3:])  # the angle itself: `da` may be the bound
        return (
            f"{self.name}: tracking lost at t = {t:.6g} s: pose error {dp:.4g} m, "
            f"{np.degrees(da):.4g} deg (limit {lim_p:g} m, {np.degrees(lim_a):.4g} deg)"
        )

    def _step(self, t: float, X: np.ndarray, Xd: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def _planned_tensions(self, t, X, Xd, tau) -> np.ndarray | None:
        """The tensions (N) this step's command is meant to give (default: the last
        distribution's, ``_last_t``, when the law keeps one, else the command itself: at rest
        the actuator force is the tension)."""
        last = getattr(self, "_last_t", None)
        return np.array(tau if last is None else last, dtype=float)


class Distributor:
    """Tensions ``t`` with ``A t = w`` and ``t_min <= t <= t_max``, nearest to ``t_ref``.

    ``backend="tension-solver"`` (default): :class:`wdpss_opt.tension.TensionSolver` with
    ``include_gravity=False``: one warm OSQP instance on a fixed sparsity pattern, every answer
    re-verified exactly (active set, KKT), about 35 us per call on the paper rig.
    ``backend="osqp"``: a plain OSQP instance through the public ``osqp.OSQP`` wrapper (same QP
    ``min 1/2 |t - t_ref|^2``, constraints ``[A; I]``, polished; accepted when solved, inside
    the limits to 1e-9 N and with a wrench residual below 1e-6), kept for comparison in the
    benchmark. ``solve`` returns ``(t, ok, message)``; when not ok, t is the solver's best
    point clipped to the limits, and the caller records the status.
    """

    def __init__(
        self,
        robot: Robot,
        t_ref: np.ndarray | None = None,
        margin: float = 0.0,
        backend: str = "tension-solver",
        failed: Any = (),
    ) -> None:
        self.robot = robot
        self.n = n = robot.n_wires
        lo, hi = limits_without(robot, (), margin)
        if np.any(lo >= hi):
            raise InputError(f"Distributor: margin {margin} N leaves no room between the limits")
        failed = sorted(int(i) for i in failed)  # failed wires: bounds [0, 0]
        self.lo, self.hi = limits_without(robot, failed, margin)
        self.t_ref = 0.5 * (self.lo + self.hi) if t_ref is None else np.array(t_ref, float)
        if failed and self.t_ref.shape == (n,):
            self.t_ref[failed] = 0.0
        if self.t_ref.shape != (n,):
            raise InputError(f"Distributor: t_ref must have shape ({n},), got {self.t_ref.shape}")
        if backend == "tension-solver":
            from ..tension import TensionSolver

            self._ext = TensionSolver(
                robot, t_ref=self.t_ref, t_min=self.lo, t_max=self.hi, include_gravity=False
            )
        elif backend == "osqp":
            self._ext = None
            self._setup_osqp(n)
        else:
            raise InputError(
                f"Distributor: backend must be 'osqp' or 'tension-solver', got {backend!r}"
            )
        self.backend = backend

    def _setup_osqp(self, n: int) -> None:
        from ..tension.osqp_backend import DEFAULT_SETTINGS, new_osqp

        P = sp.eye(n, format="csc")
        A = sp.vstack([sp.csc_matrix(np.ones((6, n))), sp.eye(n)], format="csc")
        # CSC of [dense 6 x n; I]: column j holds rows 0..5 then row 6 + j.
        self._dense_pos = np.array([j * 7 + i for j in range(n) for i in range(6)])
        self._Ax = A.data.copy()
        self._l = np.r_[np.zeros(6), self.lo]
        self._u = np.r_[np.zeros(6), self.hi]
        self._osqp = new_osqp()
        self._osqp.setup(
            P,
            -self.t_ref,
            A,
            self._l.copy(),
            self._u.copy(),
            verbose=False,
            polishing=True,
            eps_abs=1e-6,
            eps_rel=1e-6,
            max_iter=DEFAULT_SETTINGS["max_iter"],  # 4000 stopped short of solvable poses
            warm_starting=True,
            polish_refine_iter=3,
        )

    def solve(self, X: np.ndarray, w: np.ndarray, A: np.ndarray) -> tuple[np.ndarray, bool, str]:
        """Tensions for the wire wrench w (6,) with structure matrix A (6, n) at pose X."""
        if self._ext is not None:
            res = self._ext.solve(X, w_ext=-np.asarray(w), A=A)
            t = np.asarray(res.tensions, dtype=float)
            if res.ok:
                return t, True, "ok"
            return np.clip(np.nan_to_num(t, nan=0.0), self.lo, self.hi), False, str(res.message)
        self._Ax[self._dense_pos] = A.ravel(order="F")
        self._l[:6] = w
        self._u[:6] = w
        self._osqp.update(Ax=self._Ax, l=self._l, u=self._u)
        r = self._osqp.solve(raise_error=False)
        t = np.asarray(r.x, dtype=float)
        if not np.all(np.isfinite(t)):
            return np.clip(self.t_ref, self.lo, self.hi), False, (f"tension QP: {r.info.status}")
        t = (
            np.clip(t, self.lo, self.hi)
            if np.all(t >= self.lo - 1e-9) and np.all(t <= self.hi + 1e-9)
            else t
        )
        resid = float(np.abs(A @ t - w).max())
        inside = bool(np.all(t >= self.lo) and np.all(t <= self.hi))
        if r.info.status_val in (1, 2) and inside and resid < 1e-6:
            return t, True, "ok"
        return (
            np.clip(t, self.lo, self.hi),
            False,
            (
                f"tension QP: {r.info.status} (polish {r.info.status_polish}), "
                f"wrench residual {resid:.2e} N"
            ),
        )


def inverse_twist(robot: Robot) -> FastFunction:
    """Fast handle on the twist-form inverse dynamics (:attr:`wdpss_opt.model.Robot.twist`)."""
    return FastFunction(robot.twist.inverse)


def reference_inverse_many(
    model: Robot, times: np.ndarray, Xr: np.ndarray, Xdr: np.ndarray, Xddr: np.ndarray, load=None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Inverse dynamics of a reference sampled at K times, one mapped call (``ref_inverse`` of
    :func:`law_functions`): the wire wrench the wires must supply (K, 6, N and N m), the actuator
    inertia/damping forces ``f_act`` (n, K, N) and the structure matrices A (K, 6, n); ``load``
    ``load(t, X, Xd)`` the controller's external wrench (None: none)."""
    K = times.size
    W = np.zeros((K, 6))
    if load is not None:
        W = np.array([load(t, x, xd) for t, x, xd in zip(times, Xr, Xdr, strict=True)])
    fn = law_functions(model)["ref_inverse"].map(K, "serial")
    w_wires, f_act, Af = (np.asarray(o.full()) for o in fn(Xr.T, Xdr.T, Xddr.T, W.T))
    A = Af.reshape(6, model.n_wires, K, order="F").transpose(2, 0, 1)  # horzcat'ed -> (K, 6, n)
    return w_wires.T, f_act, A


def law_functions(robot: Robot) -> dict[str, ca.Function]:
    """CasADi Functions shared by the SO(3) controllers, built once per robot.

    * ``pd_terms(X, Xd, X_ref, Xd_ref, Xdd_ref) -> (e, e_dot, nud_ref, A, w_grav)``: pose error
      ``(p_ref - p, log(R_ref R^T))``, twist error ``nu_ref - nu``, reference twist acceleration,
      structure matrix (column-major) and gravity wrench at X.
    * ``ctc_terms(X, Xd, X_ref, Xd_ref, Xdd_ref, w_load, Kp, Kv) -> (w_wires, f_act, A)``: the
      computed-torque wire wrench and actuator inertia/damping forces for
      ``a = nud_ref + Kv e_dot + Kp e``.
    * ``ref_inverse(X_ref, Xd_ref, Xdd_ref, w_load) -> (w_wires, f_act, A)``: inverse dynamics of
      the reference itself.
    """
    return robot.derived("control_laws", lambda: _build_laws(robot))


def _build_laws(robot: Robot) -> dict[str, ca.Function]:
    X, Xd, Xr, Xdr, Xddr = (ca.SX.sym(s, 6) for s in ("X", "Xd", "X_ref", "Xd_ref", "Xdd_ref"))
    w_load = ca.SX.sym("w_load", 6)
    Kp, Kv = ca.SX.sym("Kp", 6, 6), ca.SX.sym("Kv", 6, 6)
    f = robot.functions
    R, Rr = f["rotation"](X), f["rotation"](Xr)
    E, Er = f["euler_rate_map"](X), f["euler_rate_map"](Xr)
    om = ca.mtimes(E, Xd[3:])
    om_r = ca.mtimes(Er, Xdr[3:])
    omd_r = ca.mtimes(Er, Xddr[3:]) + ca.mtimes(euler_rate_map_dot_sym(Xr[3:], Xdr[3:]), Xdr[3:])
    e = ca.vertcat(Xr[:3] - X[:3], so3_log_sym(ca.mtimes(Rr, R.T)))
    edot = ca.vertcat(Xdr[:3] - Xd[:3], om_r - om)
    nud_r = ca.vertcat(Xddr[:3], omd_r)
    A = f["structure_matrix"](X)
    wg = f["gravity_wrench"](X)
    pd_terms = ca.Function(
        "pd_terms",
        [X, Xd, Xr, Xdr, Xddr],
        [ca.densify(v) for v in (e, edot, nud_r, A, wg)],
        ["X", "Xd", "X_ref", "Xd_ref", "Xdd_ref"],
        ["e", "e_dot", "nud_ref", "A", "w_grav"],
    )
    a = nud_r + ca.mtimes(Kv, edot) + ca.mtimes(Kp, e)
    w_wires, f_act = robot.twist.inverse(X[:3], ca.reshape(R, 9, 1), Xd[:3], om, a, w_load)
    ctc_terms = ca.Function(
        "ctc_terms",
        [X, Xd, Xr, Xdr, Xddr, w_load, Kp, Kv],
        [ca.densify(w_wires), ca.densify(f_act), ca.densify(A)],
        ["X", "Xd", "X_ref", "Xd_ref", "Xdd_ref", "w_load", "Kp", "Kv"],
        ["w_wires", "f_act", "A"],
    )
    wr, far = robot.twist.inverse(Xr[:3], ca.reshape(Rr, 9, 1), Xdr[:3], om_r, nud_r, w_load)
    Ar = ca.densify(f["structure_matrix"](Xr))
    ref_inverse = ca.Function(
        "ref_inverse",
        [Xr, Xdr, Xddr, w_load],
        [ca.densify(wr), ca.densify(far), Ar],
        ["X_ref", "Xd_ref", "Xdd_ref", "w_load"],
        ["w_wires", "f_act", "A"],
    )
    return {"pd_terms": pd_terms, "ctc_terms": ctc_terms, "ref_inverse": ref_inverse}
