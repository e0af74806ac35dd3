"""Wire-fault detection and the reconfiguration that follows (``docs/tracking.md``, "A wire
breaks"). The controller sees measurements only; it never imports the simulator.

Measurements: the load-cell tension ``t_i`` (N) and the drum-encoder length ``lw_i`` (m) of every
wire, handed to ``controller.observe_wires(t, tensions, drum_lengths)`` before each step.

Detection (:class:`FaultMonitor`), per wire, with the documented constants below:

* **break**: the measured tension is below the wire's break threshold,
  :data:`BREAK_TENSION_FRACTION` times its ``tension_min`` but at least
  :data:`BREAK_TENSION_FLOOR` (so that a rig with ``tension_min = 0`` still has one), while the
  controller's last planned tension for it is at least twice that threshold, *and* the drum has
  reeled in more than :data:`BREAK_GAP` beyond the wire's geometric length at the measured pose
  (``l_i(X) - lw_i > BREAK_GAP``), for :data:`BREAK_PERIODS` consecutive checked control periods
  (a period the controller could not plan restarts the count). A tension near 0 alone is not a
  break: a healthy wire can go slack for a few ms (the elastic plant's CTC run does); but a slack
  wire has ``lw_i >= l_i`` (wire lying slack; an elastic wire under less than 1 N is stretched by
  less than 0.1 mm), while a broken wire's drum, driven by the motor force alone, reels in past
  the joint. The delay is the time the drum takes to reel in ``BREAK_GAP`` (about ``sqrt(2
  BREAK_GAP m_i / tau_i)``, ~10 ms on the paper rig at 100 N, less when the model falls away from
  the drum) plus ``BREAK_PERIODS - 1`` periods.
* **stuck**: the drum is still (measured speed ``v_k = (lw_k - lw_{k-1}) / dt`` below
  :data:`STUCK_MAX_SPEED`) for at least :data:`STUCK_PERIODS` consecutive periods *and* its own
  equation of motion, ``m_i L_ddot_i = t_i - tau_i - b_i L_dot_i`` (the drum's inertia and
  friction of the controller's model, the load cell's tension, the controller's commands), has
  stopped holding over the last :data:`STUCK_WINDOW` s of the still spell (or the whole spell,
  when shorter). The discrete form compares mean speeds of consecutive periods: with the command
  ``tau_{k-1}`` held over period k-1 -> k and ``tau_k`` over k -> k+1, the triangle-weighted
  mean of the drum's acceleration about reading k gives, exactly when the tension is linear
  over the two periods,

      m_i (v_{k+1} - v_k) = dt (t_k - (tau_{k-1} + tau_k) / 2 - b_i (v_k + v_{k+1}) / 2),

  so the momentum ``m_i (v_n - v_a)`` a drum gains from period a to period n equals the sum of
  those impulses over the readings a .. n-1 (the reading before a still spell starts included:
  that is when its last momentum went). A drum is off its equation when the two differ by more
  than :data:`STUCK_IMPULSE`. A healthy drum obeys it whatever the tracking error (a lagging
  controller's drums are still and balanced, not stuck; a drum braked hard to rest is not stuck);
  a held drum stops with the impulse ``m_i v`` at once, or, held at rest, collects
  ``|t_i - tau_i| dt`` per period as soon as the command pulls on it (found when that force
  exceeds ``STUCK_IMPULSE / STUCK_WINDOW``, 2 N). The window keeps load-cell noise from adding up:
  over a still spell of N periods white noise of sigma N would reach ``dt sigma sqrt(N)``, over
  the window only ``dt sigma sqrt(STUCK_WINDOW / dt)`` (0.014 N s at 2 N and 1 kHz). A drum held
  at rest with the forces balanced is not found (nothing tells it from a healthy one, and
  nothing moves it). Before the first reading the drum is taken to be at rest; before the first
  command, the command is taken to be the first one.

Reconfiguration (:meth:`wdpss_opt.control.base.Controller.observe_wires`): the failed wire's
tension bounds become [0, 0] in the controller's distribution / QP and its command is no longer
used; then, by the ``response`` ("auto", "hold" or "safe-stop"):

* **hold**: keep the reference when the 7-wire distribution (inverse dynamics of the reference,
  :func:`feasible_along`) is feasible at every :data:`CHECK_STEP` s of the rest of it;
* **safe stop**: otherwise (or when asked) replace the reference by :class:`SafeStop`: decelerate
  along the reference's motion with the sweep's own raised-cosine ramp (acceleration at most
  the sweep's), then move rest-to-rest to the nearest attitude along the reference that the
  remaining wires hold statically with tensions in limits (:func:`holdable`: reduced structure
  matrix of rank 6 and a feasible distribution), and hold it;
* when no attitude along the reference is holdable the controller keeps tracking with the
  reduced distribution (best effort) and records ``"none: no holdable attitude"``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..errors import InputError
from ..evaluators import FastFunction
from ..scenario import ramp_motion

__all__ = [
    "BREAK_GAP",
    "BREAK_PERIODS",
    "BREAK_TENSION_FLOOR",
    "BREAK_TENSION_FRACTION",
    "CHECK_STEP",
    "RESPONSES",
    "STUCK_IMPULSE",
    "STUCK_MAX_SPEED",
    "STUCK_PERIODS",
    "STUCK_WINDOW",
    "FaultMonitor",
    "SafeStop",
    "feasible_along",
    "holdable",
    "limits_without",
]

#: A break: measured tension below this fraction of tension_min (N), but at least
#: BREAK_TENSION_FLOOR ...
BREAK_TENSION_FRACTION = 0.5
BREAK_TENSION_FLOOR = 0.5
#: ... and the drum reeled in this far (m) beyond the wire's geometric length ...
BREAK_GAP = 1e-3
#: ... for this many consecutive control periods.
BREAK_PERIODS = 3
#: A stuck winch: the drum still (speed below this, m/s) ...
STUCK_MAX_SPEED = 2e-3
#: ... for at least this many consecutive control periods ...
STUCK_PERIODS = 3
#: ... and its equation of motion off by this impulse (N s; 2 cm/s on the paper's 5 kg drums) ...
STUCK_IMPULSE = 0.1
#: ... over at most this much of the still spell (s): the window of the impulse balance.
STUCK_WINDOW = 0.05
#: Spacing (s) of the reference samples checked for a hold and for holdable attitudes.
CHECK_STEP = 0.05
#: What a controller does after a detection.
RESPONSES = ("auto", "hold", "safe-stop")


def limits_without(model: Any, failed, margin: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Tension limits (N) tightened by ``margin``, with [0, 0] for the failed wires."""
    lo = np.asarray(model.tension_min, dtype=float) + margin
    hi = np.asarray(model.tension_max, dtype=float) - margin
    for i in failed:
        lo[i] = hi[i] = 0.0
    return lo, hi


class FaultMonitor:
    """Break and stuck-winch detection from the wire measurements (see the module docstring).

    ``response``: "auto" (hold when feasible, else a safe stop), "hold" or "safe-stop";
    ``responses``: per wire (0-based) where it differs. ``detections``: ``(wire 0-based,
    kind, time s)`` in the order found.
    """

    def __init__(self, response: str = "auto", responses: dict[int, str] | None = None) -> None:
        for r in [response, *(responses or {}).values()]:
            if r not in RESPONSES:
                raise InputError(f"response: must be one of {', '.join(RESPONSES)}, got {r!r}")
        self.response = response
        self.responses = dict(responses or {})
        self.detections: list[tuple[int, str, float]] = []
        self._model = None

    def reset(self, model: Any, dt: float) -> None:
        """Start a run: the controller's model and the control period (s). (The rules read the
        measurements, the model's drums and the commands, never the reference.)"""
        dt = float(dt)
        if not (math.isfinite(dt) and dt > 0):
            raise InputError(f"FaultMonitor.reset: dt must be a finite period > 0 s, got {dt!r}")
        n = model.n_wires
        self._model, self._dt, self._n = model, dt, n
        tmin = np.asarray(model.tension_min, dtype=float)
        self._t_break = np.maximum(BREAK_TENSION_FRACTION * tmin, BREAK_TENSION_FLOOR)
        self._lengths = FastFunction(model.functions["lengths"])
        g = model.geometry
        self._m = np.asarray(g.actuator_inertia, dtype=float)
        self._b = np.asarray(g.actuator_damping, dtype=float)
        self._low = np.zeros(n, dtype=int)
        self._still = np.zeros(n, dtype=int)
        # the impulse balance (module docstring): S = the sum of the readings' impulses so far,
        # D_k = S_k - m v_k after reading k; D over the last `window` readings in a ring, and
        # D_{s-1} of the reading before the current still spell began
        self._window = max(1, round(STUCK_WINDOW / dt))
        self._S = np.zeros(n)
        self._D_ring = np.zeros((self._window, n))
        self._ring_pos = 0
        self._D_prev = np.zeros(n)  # the drum at rest before the first reading
        self._D_base = np.zeros(n)
        self._v_prev = np.zeros(n)
        self._t_prev: np.ndarray | None = None
        self._tau_prev: np.ndarray | None = None
        self._lw_prev: np.ndarray | None = None
        self.failed = np.zeros(n, dtype=bool)
        self.detections = []

    def response_for(self, wire: int) -> str:
        """The response to a fault of ``wire`` (0-based)."""
        return self.responses.get(int(wire), self.response)

    def _vector(self, name: str, value, optional: bool = False) -> np.ndarray | None:
        """``value`` as a finite (n,) float array (X: 6), or InputError naming ``name``. An
        ``optional`` one (the controller's own planned tensions, pose, command) that is None or
        not finite, as after a bad measurement, is None: not known, so not used."""
        if value is None and optional:
            return None
        a = np.asarray(value, dtype=float)
        size = 6 if name == "X" else self._n
        finite = bool(np.all(np.isfinite(a)))
        if a.shape == (size,) and not finite and optional:
            return None
        if a.shape != (size,) or not finite:
            raise InputError(
                f"FaultMonitor.update: {name} must be {size} finite numbers, got shape "
                f"{a.shape}{'' if finite else ' with a non-finite value'}"
            )
        return a

    def update(
        self,
        t: float,
        tensions: np.ndarray,
        drum_lengths: np.ndarray,
        planned: np.ndarray | None,
        X: np.ndarray | None,
        tau: np.ndarray | None = None,
    ) -> list[tuple[int, str]]:
        """One period's measurements (N, m), the controller's last planned tensions (N), its
        last measured pose and its last command ``tau`` (N, applied over the period these
        measurements end; None before its first step); returns the new detections
        ``(wire, kind)``. InputError for arrays of the wrong size, or measurements with a
        non-finite value; a non-finite planned tension, pose or command counts as unknown."""
        if self._model is None:
            raise InputError("FaultMonitor.update called before reset")
        t_meas = self._vector("tensions", tensions)
        lw = self._vector("drum_lengths", drum_lengths)
        planned = self._vector("planned", planned, optional=True)
        X = self._vector("X", X, optional=True)
        tau = self._vector("tau", tau, optional=True)
        new: list[tuple[int, str]] = []
        if planned is not None and X is not None:
            low = (t_meas < self._t_break) & (planned >= 2.0 * self._t_break)
            low &= self._lengths(X)[0] - lw > BREAK_GAP
            self._low = np.where(low & ~self.failed, self._low + 1, 0)
            for i in np.nonzero(self._low >= BREAK_PERIODS)[0]:
                new.append((int(i), "break"))
        else:  # an unchecked period: "consecutive" starts again
            self._low[:] = 0
        for i in self._stuck(t_meas, lw, tau):
            if all(i != j for j, _ in new):
                new.append((int(i), "stuck"))
        for i, kind in new:
            self.failed[i] = True
            self.detections.append((i, kind, float(t)))
        return new

    def _stuck(self, t_meas: np.ndarray, lw: np.ndarray, tau: np.ndarray | None) -> np.ndarray:
        """Wires whose drum is still and off its equation of motion (module docstring).

        Reading n: ``t_meas`` = t_n, ``lw`` = lw_n, ``tau`` = tau_{n-1} (the command over the
        period that just ended). The impulse of reading n-1 needs tau_{n-2}, tau_{n-1}, v_{n-1}
        and v_n, so it is added now; D_n = S_n - m v_n, and the balance over periods a .. n is
        D_n - D_a."""
        v = np.zeros(self._n) if self._lw_prev is None else (lw - self._lw_prev) / self._dt
        if tau is not None and self._t_prev is not None:
            tau_before = tau if self._tau_prev is None else self._tau_prev
            force = self._t_prev - 0.5 * (tau_before + tau) - 0.5 * self._b * (self._v_prev + v)
            self._S = self._S + self._dt * force
        elif self._t_prev is not None:  # no command known for this period: spells start again
            self._still[:] = 0
        D = self._S - self._m * v
        found = np.zeros(0, dtype=int)
        if self._lw_prev is not None and tau is not None:
            still = (np.abs(v) < STUCK_MAX_SPEED) & ~self.failed
            self._D_base = np.where(still & (self._still == 0), self._D_prev, self._D_base)
            self._still = np.where(still, self._still + 1, 0)
            # D of `window` readings ago while the spell is that long, else D before it began
            old = np.where(self._still >= self._window, self._D_ring[self._ring_pos], self._D_base)
            off = np.abs(D - old) > STUCK_IMPULSE
            found = np.nonzero(off & (self._still >= STUCK_PERIODS))[0]
        self._D_ring[self._ring_pos] = D
        self._ring_pos = (self._ring_pos + 1) % self._window
        self._D_prev, self._v_prev, self._lw_prev = D, v, lw.copy()
        self._t_prev = t_meas.copy()
        if tau is not None:
            self._tau_prev = tau.copy()
        return found


# ------------------------------------------------------------------------ feasibility checks
def feasible_along(
    model: Any, reference: Any, times: np.ndarray, lo: np.ndarray, hi: np.ndarray, load=None
) -> np.ndarray:
    """Per time (K,): can the wires realise the reference there, tensions within [lo, hi] (N)?
    Inverse dynamics of the reference (controller's model and load), then the distribution
    (:func:`wdpss_opt.tension.distribute_many`, OSQP)."""
    from ..tension import distribute_many
    from .base import reference_inverse_many

    times = np.asarray(times, dtype=float)
    Xr, Xdr, Xddr, _ = reference.sample(times)
    w_wires, _, A = reference_inverse_many(model, times, Xr, Xdr, Xddr, load)
    batch = distribute_many(
        model, Xr, w_ext=-w_wires, include_gravity=False, A=A, t_min=lo, t_max=hi
    )
    return np.asarray(batch.ok, dtype=bool)


def holdable(
    model: Any, poses: np.ndarray, failed, lo: np.ndarray, hi: np.ndarray, loads=None
) -> np.ndarray:
    """Per pose (K, 6): can the wires other than ``failed`` hold it at rest (static: gravity
    and the load at rest, ``loads`` (K, 6) or None), i.e. the reduced structure matrix has
    rank 6 and a distribution within [lo, hi] (N) exists?"""
    from ..tension import distribute_many

    poses = np.atleast_2d(np.asarray(poses, dtype=float))
    keep = [i for i in range(model.n_wires) if i not in set(failed)]
    A_fn = FastFunction(model.functions["structure_matrix"])
    rank = np.array(
        [
            np.linalg.matrix_rank(A_fn(X)[0].reshape(6, model.n_wires, order="F")[:, keep]) == 6
            for X in poses
        ]
    )
    batch = distribute_many(model, poses, w_ext=loads, t_min=lo, t_max=hi)
    return rank & np.asarray(batch.ok, dtype=bool)


# ------------------------------------------------------------------------ the safe stop
class SafeStop:
    """A planned stop from a reference: the reference until ``t0``; then a deceleration along
    its motion with the raised-cosine end ramp of ``ramp`` s (:func:`wdpss_opt.scenario.
    ramp_motion`: from the rate at t0 to rest, peak acceleration ``2 |rate| / ramp``, travel
    ``rate ramp / 2``); then a rest-to-rest move to ``target`` (pose, m and rad) at ``rate``
    (rad/s or m/s, the largest component) with the same ramps; then held until ``duration``.
    """

    def __init__(
        self,
        base: Any,
        t0: float,
        target: np.ndarray,
        ramp: float = 1.0,
        rate: float = 0.157,
        duration: float | None = None,
    ) -> None:
        if not (ramp > 0 and rate > 0 and math.isfinite(ramp) and math.isfinite(rate)):
            raise InputError(f"SafeStop: ramp and rate must be positive, got {ramp}, {rate}")
        self.base, self.t0, self.ramp, self.rate = base, float(t0), float(ramp), float(rate)
        X0, Xd0, _, _ = base.sample(self.t0)
        self.X0, self.Xd0 = np.asarray(X0, float), np.asarray(Xd0, float)
        self.X1 = self.X0 + self.Xd0 * 0.5 * self.ramp  # where the deceleration ends
        self.target = np.asarray(target, dtype=float)
        dist = float(np.max(np.abs(self.target - self.X1)))
        self.move_time = dist / self.rate + self.ramp if dist > 1e-12 else 0.0
        self.t_rest = self.t0 + self.ramp + self.move_time
        self.duration = max(float(duration or base.duration), self.t_rest + 0.5)

    def spec(self) -> dict[str, Any]:
        """What rebuilds it from its base reference (JSON-ready)."""
        return {
            "t0": self.t0,
            "target": [float(v) for v in self.target],
            "ramp": self.ramp,
            "rate": self.rate,
            "duration": self.duration,
            "t_rest": self.t_rest,
        }

    def sample(self, t: Any):
        if np.ndim(t) > 0:
            outs = [self.sample(float(tt)) for tt in np.asarray(t, dtype=float).ravel()]
            return tuple(np.array([o[j] for o in outs]) for j in range(3)) + (None,)
        t = float(t)
        if t <= self.t0:
            X, Xd, Xdd, _ = self.base.sample(t)
            return np.asarray(X, float), np.asarray(Xd, float), np.asarray(Xdd, float), None
        r = self.ramp
        tau = t - self.t0
        if tau <= r:  # the end ramp of a unit-rate profile: rate 1 -> 0 over r seconds
            ph, phd, phdd = ramp_motion(r + tau, 0.0, r, 2 * r, r)
            return self.X0 + self.Xd0 * (ph - 0.5 * r), self.Xd0 * phd, self.Xd0 * phdd, None
        d = self.target - self.X1
        if self.move_time <= 0.0:
            return self.X1.copy(), np.zeros(6), np.zeros(6), None
        ps, psd, psdd = ramp_motion(tau - r, 0.0, 1.0, self.move_time, self.ramp)
        return self.X1 + d * ps, d * psd, d * psdd, None
