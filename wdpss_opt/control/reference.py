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

__all__ = ["SetPoint", "PitchRamp", "PlanReference", "as_reference"]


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


class PitchRamp:
    """The paper's sweep (Section 3.2): pitch from ``start`` to ``end`` at a constant ``rate``.

    The rate rises from 0 to ``rate`` over ``blend`` seconds with the smoothstep
    ``3u^2 - 2u^3`` (continuous acceleration, finite jerk), stays constant, and falls the same
    way, so the reference starts and ends at rest. Duration ``hold_before + |end - start| / rate
    + blend + hold_after``. Position and roll, yaw stay at ``X0`` (default: the paper rig's home,
    (0, 0, 1) m). Angles in rad, rate in rad/s. With ``blend = 0`` the rate is a step (the
    paper's constant-speed reading, infinite acceleration at the ends).
    """

    def __init__(
        self,
        start: float = math.radians(-45.0),
        end: float = math.radians(45.0),
        rate: float = 0.157,
        blend: float = 1.0,
        hold_before: float = 0.0,
        hold_after: float = 0.0,
        X0: np.ndarray | None = None,
    ) -> None:
        if not (rate > 0 and math.isfinite(rate)):
            raise InputError(f"PitchRamp: rate must be positive (rad/s), got {rate}")
        if blend < 0 or hold_before < 0 or hold_after < 0:
            raise InputError("PitchRamp: blend and holds must be >= 0 s")
        if not (math.isfinite(start) and math.isfinite(end)) or start == end:
            raise InputError(
                f"PitchRamp: start and end must be finite and differ, got {start}, {end}"
            )
        self.start, self.end = float(start), float(end)
        self.sign = 1.0 if end > start else -1.0
        self.rate, self.blend = float(rate), float(blend)
        self.hold_before, self.hold_after = float(hold_before), float(hold_after)
        self.ramp_time = abs(end - start) / rate + blend
        self.duration = hold_before + self.ramp_time + hold_after
        X0 = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0]) if X0 is None else np.asarray(X0, float)
        self.X0 = X0.copy()

    def _theta(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Angle travelled, rate and acceleration at ramp time tau (array), sign excluded."""
        w, b, T = self.rate, self.blend, self.ramp_time
        tau = np.clip(tau, 0.0, T)
        th, rt, ac = np.zeros_like(tau), np.zeros_like(tau), np.zeros_like(tau)
        total = abs(self.end - self.start)
        if b > 0:
            u = tau / b
            m1 = tau < b
            th[m1] = w * b * (u[m1] ** 3 - 0.5 * u[m1] ** 4)
            rt[m1] = w * (3 * u[m1] ** 2 - 2 * u[m1] ** 3)
            ac[m1] = w / b * (6 * u[m1] - 6 * u[m1] ** 2)
            ue = (T - tau) / b
            m3 = tau > T - b
            th[m3] = total - w * b * (ue[m3] ** 3 - 0.5 * ue[m3] ** 4)
            rt[m3] = w * (3 * ue[m3] ** 2 - 2 * ue[m3] ** 3)
            ac[m3] = -w / b * (6 * ue[m3] - 6 * ue[m3] ** 2)
            m2 = ~(m1 | m3)
        else:
            m2 = np.ones_like(tau, dtype=bool)
        th[m2] = w * b / 2 + w * (tau[m2] - b)
        rt[m2] = w
        return th, rt, ac

    def pitch_at(self, t: Any) -> np.ndarray:
        """Reference pitch (rad) at time(s) t."""
        return self.sample(t)[0][..., 4]

    def time_of(self, pitch: Any) -> np.ndarray:
        """Time(s) at which the reference pitch passes ``pitch`` (rad), by bisection."""
        p = np.atleast_1d(np.asarray(pitch, dtype=float))
        lo = np.full(p.shape, self.hold_before)
        hi = np.full(p.shape, self.hold_before + self.ramp_time)
        target = self.sign * (p - self.start)
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            th = self._theta(mid - self.hold_before)[0]
            lo, hi = np.where(th < target, mid, lo), np.where(th < target, hi, mid)
        return 0.5 * (lo + hi)

    def _scalar(self, t: float):
        w, b, T = self.rate, self.blend, self.ramp_time
        tau = t - self.hold_before
        if tau <= 0.0 or tau >= T:
            th, rt, ac = (0.0 if tau <= 0.0 else abs(self.end - self.start)), 0.0, 0.0
        elif tau < b:
            u = tau / b
            th, rt, ac = (
                w * b * (u**3 - 0.5 * u**4),
                w * (3 * u**2 - 2 * u**3),
                w / b * (6 * u - 6 * u**2),
            )
        elif tau > T - b:
            u = (T - tau) / b
            th = abs(self.end - self.start) - w * b * (u**3 - 0.5 * u**4)
            rt, ac = w * (3 * u**2 - 2 * u**3), -w / b * (6 * u - 6 * u**2)
        else:
            th, rt, ac = w * b / 2 + w * (tau - b), w, 0.0
        X = self.X0.copy()
        Xd, Xdd = np.zeros(6), np.zeros(6)
        X[4] = self.start + self.sign * th
        Xd[4], Xdd[4] = self.sign * rt, self.sign * ac
        return X, Xd, Xdd, None

    def sample(self, t: Any):
        if isinstance(t, float | int):
            return self._scalar(float(t))
        t = np.asarray(t, dtype=float)
        tt = np.atleast_1d(t)
        th, rt, ac = self._theta(tt - self.hold_before)
        n = tt.shape[0]
        X = np.tile(self.X0, (n, 1))
        Xd, Xdd = np.zeros((n, 6)), np.zeros((n, 6))
        X[:, 4] = self.start + self.sign * th
        Xd[:, 4] = (
            self.sign * rt * ((tt >= self.hold_before) & (tt <= self.hold_before + self.ramp_time))
        )
        Xdd[:, 4] = (
            self.sign * ac * ((tt >= self.hold_before) & (tt <= self.hold_before + self.ramp_time))
        )
        if t.ndim == 0:
            return X[0], Xd[0], Xdd[0], None
        return X, Xd, Xdd, None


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


def as_reference(obj: Any) -> Any:
    """A reference from a reference or a planner Plan."""
    if hasattr(obj, "duration") and hasattr(obj, "sample"):
        return obj
    if hasattr(obj, "t") and hasattr(obj, "sample"):
        return PlanReference(obj)
    raise InputError(f"as_reference: expected a reference or a Plan, got {type(obj).__name__}")
