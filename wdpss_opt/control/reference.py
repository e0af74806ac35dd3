"""Reference trajectories for tracking: a set-point, the paper's pitch ramp, a planner's Plan.

Every reference has ``duration`` (s) and ``sample(t) -> (X, Xd, Xdd, tau)``: pose (m, rad,
Z-Y-X angles), its first and second derivatives, and the planned actuator forces (N) or ``None``
when the reference carries none (then controllers that need them derive them by inverse dynamics).
``sample`` also accepts an array of times and returns arrays with a leading time axis.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..errors import InputError
from ..scenario import ramp_motion

__all__ = [
    "SetPoint",
    "Ramp",
    "PitchRamp",
    "Oscillation",
    "PlanReference",
    "Shifted",
    "as_reference",
    "from_scenario",
]


class SetPoint:
    """Hold the pose X (6,) for ``duration`` seconds."""

    def __init__(self, X: np.ndarray, duration: float) -> None:
        X = np.asarray(X, dtype=float)
        if X.shape != (6,) or not np.all(np.isfinite(X)):
            raise InputError(f"SetPoint: X must be a finite (6,) pose, got {X}")
        if not (duration > 0):
            raise InputError(f"SetPoint: duration must be positive, got {duration}")
        self.X = X
        self.duration = float(duration)

    def sample(self, t: Any):
        t = np.asarray(t, dtype=float)
        shape = t.shape + (6,)
        return np.broadcast_to(self.X, shape).copy(), np.zeros(shape), np.zeros(shape), None


_AXES = {"roll": 3, "pitch": 4, "yaw": 5}


def _axis_index(axis: str) -> int:
    if axis not in _AXES:
        raise InputError(f"axis must be one of {sorted(_AXES)}, got {axis!r}")
    return _AXES[axis]


class _AxisReference:
    """One attitude angle moving, the rest of the pose held at X0 (shared sampling code)."""

    axis_index = 4
    X0 = np.zeros(6)

    def _profile(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        raise NotImplementedError

    def _profile_scalar(self, t: float) -> tuple[float, float, float]:
        th, rt, ac = self._profile(np.array([t]))
        return float(th[0]), float(rt[0]), float(ac[0])

    def sample(self, t: Any):
        scalar = isinstance(t, float | int) or np.ndim(t) == 0
        k = self.axis_index
        if scalar:  # the controllers' hot path: plain floats
            X = self.X0.copy()
            Xd, Xdd = np.zeros(6), np.zeros(6)
            X[k], Xd[k], Xdd[k] = self._profile_scalar(float(t))
            return X, Xd, Xdd, None
        tt = np.atleast_1d(np.asarray(t, dtype=float))
        th, rt, ac = self._profile(tt)
        n = tt.shape[0]
        X = np.tile(self.X0, (n, 1))
        Xd, Xdd = np.zeros((n, 6)), np.zeros((n, 6))
        X[:, k], Xd[:, k], Xdd[:, k] = th, rt, ac
        return X, Xd, Xdd, None

    def angle_at(self, t: Any) -> np.ndarray:
        """Reference angle of the moving axis (rad) at time(s) t."""
        return self._profile(np.atleast_1d(np.asarray(t, dtype=float)))[0]


class Ramp(_AxisReference):
    """Rest-to-rest ramp-cruise-ramp of one attitude angle: the paper's sweep (Section 3.2).

    From ``start`` to ``end`` (rad) cruising at ``rate`` (rad/s), with ``ramp`` s of raised-cosine
    acceleration at each end: rate ``w (s/r - sin(2 pi s/r) / (2 pi))`` over the first ramp,
    mirrored at the end, so angle, rate and acceleration are continuous and the reference starts
    and ends at rest. It is the planner's reference (``wdpss_opt.scenario.ramp_profile``), with its
    derivatives in closed form. Duration ``hold_before + |end - start| / rate + ramp +
    hold_after``. The position and the other two angles stay at ``X0`` (default (0, 0, 1) m, level).
    ``ramp = 0`` gives the paper's literal constant rate (a velocity step at both ends). When
    the ramps would overlap (``|end - start| / rate < ramp``) the profile is ramp-ramp, as the
    planner's (:func:`wdpss_opt.scenario.ramp_motion`, the one home of the formula).
    """

    def __init__(
        self,
        start: float = math.radians(-45.0),
        end: float = math.radians(45.0),
        rate: float = 0.157,
        ramp: float = 1.0,
        axis: str = "pitch",
        X0: np.ndarray | None = None,
        hold_before: float = 0.0,
        hold_after: float = 0.0,
    ) -> None:
        if not (rate > 0 and math.isfinite(rate)):
            raise InputError(f"Ramp: rate must be positive (rad/s), got {rate}")
        if not (ramp >= 0 and hold_before >= 0 and hold_after >= 0):
            raise InputError("Ramp: ramp and holds must be >= 0 s")
        if not (math.isfinite(start) and math.isfinite(end)) or start == end:
            raise InputError(f"Ramp: start and end must be finite and differ, got {start}, {end}")
        self.axis, self.axis_index = axis, _axis_index(axis)
        self.start, self.end = float(start), float(end)
        self.sign = 1.0 if end > start else -1.0
        self.rate, self.ramp = float(rate), float(ramp)
        self.hold_before, self.hold_after = float(hold_before), float(hold_after)
        self.ramp_time = abs(end - start) / rate + ramp
        self.duration = hold_before + self.ramp_time + hold_after
        X0 = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0]) if X0 is None else np.asarray(X0, float)
        if X0.shape != (6,) or not np.all(np.isfinite(X0)):
            raise InputError(f"Ramp: X0 must be a finite (6,) pose, got {X0}")
        self.X0 = X0.copy()
        self.X0[self.axis_index] = self.start

    def _profile(self, t: np.ndarray):
        return ramp_motion(t - self.hold_before, self.start, self.end, self.ramp_time, self.ramp)

    def _profile_scalar(self, t: float) -> tuple[float, float, float]:
        return ramp_motion(t - self.hold_before, self.start, self.end, self.ramp_time, self.ramp)

    def time_of(self, angle: Any) -> np.ndarray:
        """Time(s) at which the reference passes ``angle`` (rad), by bisection."""
        p = np.atleast_1d(np.asarray(angle, dtype=float))
        lo = np.full(p.shape, self.hold_before)
        hi = np.full(p.shape, self.hold_before + self.ramp_time)
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            below = self.sign * (self._profile(mid)[0] - p) < 0
            lo, hi = np.where(below, mid, lo), np.where(below, hi, mid)
        return 0.5 * (lo + hi)


#: The paper's sweep is a pitch ramp.
PitchRamp = Ramp


class Oscillation(_AxisReference):
    """``mean + amplitude sin(2 pi frequency t)`` on one axis for ``periods`` periods (rad, Hz)."""

    def __init__(
        self,
        mean: float,
        amplitude: float,
        frequency: float,
        periods: int = 1,
        axis: str = "pitch",
        X0: np.ndarray | None = None,
    ) -> None:
        if not (frequency > 0 and amplitude >= 0 and periods >= 1):
            raise InputError("Oscillation: needs frequency > 0, amplitude >= 0, periods >= 1")
        self.axis, self.axis_index = axis, _axis_index(axis)
        self.mean, self.amplitude, self.frequency = float(mean), float(amplitude), float(frequency)
        self.duration = periods / frequency
        X0 = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0]) if X0 is None else np.asarray(X0, float)
        self.X0 = X0.copy()

    def _profile(self, t: np.ndarray):
        w = 2 * np.pi * self.frequency
        tt = np.clip(t, 0.0, self.duration)
        a = self.amplitude
        return self.mean + a * np.sin(w * tt), a * w * np.cos(w * tt), -a * w * w * np.sin(w * tt)


def from_scenario(scenario: Any) -> Ramp | Oscillation:
    """The analytic reference of a planner scenario (continuous sweep with a rate, or an
    oscillation with a frequency); other sweeps need a plan (:class:`PlanReference`)."""
    sw = scenario.sweep
    X0 = np.asarray(scenario.robot.home, dtype=float)
    if sw.kind == "continuous" and sw.rate is not None:
        return Ramp(sw.angles[0], sw.angles[1], sw.rate, sw.ramp, axis=sw.axis, X0=X0)
    if sw.kind == "oscillation" and sw.frequency is not None:
        return Oscillation(sw.angles[0], sw.amplitude, sw.frequency, sw.periods, sw.axis, X0)
    raise InputError(
        f"{scenario.source}: a {sw.kind} sweep without a fixed timing has no "
        "analytic reference; plan it first (reference = 'plan')"
    )


class PlanReference:
    """Wrap a planner ``Plan`` (``plan.t``, ``plan.sample(t) -> (X, Xd, Xdd, tau)``)."""

    def __init__(self, plan: Any) -> None:
        self.plan = plan
        t = np.asarray(plan.t, dtype=float)
        self.t0 = float(t[0])
        self.duration = float(t[-1] - t[0])

    def sample(self, t: Any):
        t = np.asarray(t, dtype=float)
        if t.ndim == 0:
            X, Xd, Xdd, tau = self.plan.sample(self.t0 + float(np.clip(t, 0, self.duration)))
            return (
                np.asarray(X, float),
                np.asarray(Xd, float),
                np.asarray(Xdd, float),
                None if tau is None else np.asarray(tau, float),
            )
        outs = [self.sample(ti) for ti in t]
        taus = [o[3] for o in outs]
        return (
            np.array([o[0] for o in outs]),
            np.array([o[1] for o in outs]),
            np.array([o[2] for o in outs]),
            None if any(x is None for x in taus) else np.array(taus),
        )


class Shifted:
    """A reference seen from ``start`` s on: ``sample(t) = base.sample(start + t)``, duration
    ``base.duration - start`` (a run that starts mid-sweep, e.g. just before a wire fault).
    ``ramp`` and ``rate`` are the base's (a safe stop uses them)."""

    def __init__(self, base: Any, start: float) -> None:
        if not (0 <= start < base.duration):
            raise InputError(
                f"Shifted: start must be within 0 .. {base.duration:g} s, got {start!r}"
            )
        self.base, self.start = base, float(start)
        self.duration = float(base.duration) - self.start
        self.ramp = getattr(base, "ramp", 1.0)
        self.rate = getattr(base, "rate", 0.157)

    def sample(self, t: Any):
        if np.ndim(t) == 0:
            return self.base.sample(self.start + float(t))
        return self.base.sample(self.start + np.asarray(t, dtype=float))


def as_reference(obj: Any) -> Any:
    """A reference from a reference or a planner Plan."""
    if hasattr(obj, "duration") and hasattr(obj, "sample"):
        return obj
    if hasattr(obj, "t") and hasattr(obj, "sample"):
        return PlanReference(obj)
    raise InputError(f"as_reference: expected a reference or a Plan, got {type(obj).__name__}")
