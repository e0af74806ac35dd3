"""The virtual test's hardware: the repeated reference, the controller's clock and the data
acquisition.

* :class:`PeriodicReference`: a planner's one-period (periodic) oscillation, smoothed to its
  first harmonics and repeated ``cycles`` times: the tracking reference.
* :class:`HeldController`: the simulator steps twice per control period; the controller runs on
  the first of the two steps and its command is held over both. The loop then records the rig
  in the middle of every control period as well.
* :func:`acquire`: the data acquisition. It keeps the mid-period records only: with rigid wires
  and a zero-order hold, the wire tensions jump when the command switches, and a sample taken
  right after the switch sees the acceleration of the new command, half a period ahead of the
  smooth motion (at 2 Hz, 500 Hz and the paper rig's 0.2 kg m^2, 20 % of the pitch damping).
  In the middle of the period the deviation of the acceleration from the smooth motion's passes
  through zero (the same reason motor drives sample their currents in the middle of the PWM
  period); the aerodynamic load is held over the whole control period as well
  (:meth:`wdpss_opt.identify.Rig.loads`), so that no jump of it falls on the sample either.
  White noise is added to the recorded tensions (load cells, N) and poses (m, rad) from the
  run's own generator.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from ..errors import InputError
from ..rotations import euler_rate_map_np, rot_zyx_np
from ..signals import ControllerStatus
from ..sim.sensor import Sensor, SensorModel

__all__ = ["HOLD", "HeldController", "PeriodicReference", "Record", "acquire"]

#: Simulator steps per control period (the acquisition keeps the second of each pair).
HOLD = 2
#: Uniform samples of the plan's period behind the Fourier projection of the reference.
PROJECTION_POINTS = 2048


class PeriodicReference:
    """A periodic :class:`~wdpss_opt.planning.Plan` of one period, as its first ``harmonics``
    Fourier harmonics, repeated over ``cycles`` cycles (any positive number): the tracking
    reference.

    The plan's pose and rate are continuous, its acceleration is not: it jumps at the
    collocation-interval boundaries (by up to 2.4 rad/s^2, a sixth of the pitch acceleration,
    on the shipped test at 2 Hz), and a controller that feeds the reference acceleration
    forward makes the rig's motion jump with it, at frequencies no Fourier fit of the motion can
    follow (80 Hz and up at 40 intervals). Projected on ``harmonics`` harmonics (least squares
    on :data:`PROJECTION_POINTS` uniform samples of the period) the reference is smooth, and
    within :attr:`deviation` of the plan (5.1e-5 rad on the shipped test at 2 Hz).

    ``sample(t) -> (X, Xd, Xdd, None)`` like every reference (t in s; a scalar gives (6,)
    arrays, an array of times (N, 6) arrays); beyond the end it holds the end point at rest.
    """

    def __init__(self, plan: Any, cycles: float, harmonics: int) -> None:
        from .reduction import fit_harmonics

        if not (cycles > 0 and np.isfinite(cycles)):
            raise InputError(f"PeriodicReference: cycles must be positive, got {cycles}")
        self.period = float(plan.duration)
        self.duration = cycles * self.period
        self.frequency = 1.0 / self.period
        ts = self.period * np.arange(PROJECTION_POINTS) / PROJECTION_POINTS
        X = plan.sample(ts)[0]
        fit = fit_harmonics(ts, X, self.frequency, harmonics)
        self.coef = fit.coef  # (2H+1, 6)
        self.harmonics = int(harmonics)
        self.deviation = float(np.max(np.abs(fit(ts) - X)))
        self._h = np.arange(1, harmonics + 1) * (2 * np.pi * self.frequency)

    def _one(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, None]:
        if t >= self.duration:
            X = self._one(0.0)[0]
            return X, np.zeros(6), np.zeros(6), None
        ph = self._h * t
        c, s = np.cos(ph), np.sin(ph)
        a, b = self.coef[1::2], self.coef[2::2]  # (H, 6) cosine and sine coefficients
        X = self.coef[0] + c @ a + s @ b
        Xd = (self._h * -s) @ a + (self._h * c) @ b
        h2 = self._h**2
        Xdd = (-h2 * c) @ a + (-h2 * s) @ b
        return X, Xd, Xdd, None

    def sample(self, t: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, None]:
        if np.ndim(t) == 0:
            return self._one(float(t))
        outs = [self._one(float(v)) for v in np.ravel(t)]
        return (
            np.array([o[0] for o in outs]),
            np.array([o[1] for o in outs]),
            np.array([o[2] for o in outs]),
            None,
        )


class HeldController:
    """Runs ``inner`` on every ``hold``-th step of the simulator and holds its command between
    (the control rate is the simulator's over ``hold``). The inner controller sees the control
    period ``hold * dt`` at its reset and, with a ``sensor`` model, its own noisy measurement
    (:class:`~wdpss_opt.sim.Sensor`, drawn on its steps only) of the true pose the simulator
    hands over (run the simulator with a perfect sensor)."""

    def __init__(self, inner: Any, hold: int = HOLD, sensor: SensorModel | None = None) -> None:
        self.inner = inner
        self.hold = int(hold)
        self.name = getattr(inner, "name", type(inner).__name__)
        self.sensor_model = sensor
        self._sensor: Sensor | None = None
        self._k = 0
        self._tau: np.ndarray | None = None

    @property
    def status(self) -> ControllerStatus:
        return ControllerStatus(getattr(self.inner, "status", ControllerStatus.OK))

    def reset(self, model: Any, reference: Any, dt: float, load: Any = None) -> None:
        self._k = 0
        self._tau = None
        self._sensor = None if self.sensor_model is None else Sensor(self.sensor_model)
        self.inner.reset(model, reference, dt * self.hold, load=load)

    def step(self, t: float, X: np.ndarray, Xd: np.ndarray) -> np.ndarray:
        if self._k % self.hold == 0 or self._tau is None:
            if self._sensor is not None:
                att = X[3:6]
                omega = euler_rate_map_np(att) @ Xd[3:6]
                X, Xd = self._sensor.measure(X[0:3], rot_zyx_np(att), Xd[0:3], omega)
            self._tau = np.asarray(self.inner.step(t, X, Xd), dtype=float)
        self._k += 1
        return self._tau


@dataclasses.dataclass(frozen=True, eq=False)
class Record:
    """The data acquisition's samples of one run over the analysed window.

    Attributes:
        t: (N,) times, s (mid control periods). X, tensions: measured poses (N, 6) (m, rad) and
            wire tensions (N, n) (N), noise included. X_true, tensions_true: the same without noise.
    """

    t: np.ndarray
    X: np.ndarray
    tensions: np.ndarray
    X_true: np.ndarray
    tensions_true: np.ndarray


def acquire(
    result: Any,
    start: float,
    end: float,
    rng: np.random.Generator,
    tension_noise: float,
    position_noise: float,
    attitude_noise: float,
    hold: int = HOLD,
) -> Record:
    """The mid-period samples of a :class:`~wdpss_opt.sim.SimResult` within ``[start, end)``
    (s), with white noise of the given standard deviations (N; m; rad, on the Euler angles)."""
    if result.diverged_at is not None:
        raise InputError(f"the run stopped at {result.diverged_at:g} s: {result.stop_reason}")
    k = np.arange(result.t.shape[0])
    eps = 1e-9
    sel = (k % hold == hold // 2) & (result.t >= start - eps) & (result.t < end - eps)
    t = result.t[sel]
    X_true, ten_true = result.X[sel], result.tensions[sel]
    if t.size < 8:
        raise InputError(f"only {t.size} samples in [{start:g}, {end:g}) s: raise the rate")
    sd = np.r_[np.full(3, position_noise), np.full(3, attitude_noise)]
    X = X_true + rng.normal(size=X_true.shape) * sd
    ten = ten_true + rng.normal(size=ten_true.shape) * tension_noise
    return Record(t, X, ten, X_true, ten_true)
