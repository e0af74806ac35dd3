"""The pose sensor: white noise on position, attitude and rates, and a delay; and the wire
sensors a rig has (load cells and drum encoders, :meth:`Sensor.measure_wires`).

The attitude noise is a random rotation ``exp([dtheta]x) R`` applied on the left of the true
rotation; the controller sees Z-Y-X Euler angles ``X`` and their rates ``Xd``.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..rotations import euler_rates_np, euler_zyx_from_matrix, so3_exp_np

__all__ = ["SensorModel", "Sensor"]


@dataclass(frozen=True)
class SensorModel:
    """Pose sensor: white noise (standard deviations) and a delay in whole control periods.

    Attributes:
        position_noise: m, per axis.
        attitude_noise: rad, per axis of a small rotation applied on the left of R.
        rate_noise: (m/s, rad/s) per axis on the Euler-angle rates handed to the controller.
        delay: periods between the sample and the controller seeing it.
        seed: random seed (numpy default_rng).
        tension_noise: N, white noise of the load cells (wire tensions, read >= 0).
        length_noise: m, white noise of the drum encoders (paid-out drum lengths).
    """

    position_noise: float = 0.0
    attitude_noise: float = 0.0
    rate_noise: tuple[float, float] = (0.0, 0.0)
    delay: int = 0
    seed: int | None = 0
    tension_noise: float = 0.0
    length_noise: float = 0.0

    def __post_init__(self) -> None:
        for name in ("position_noise", "attitude_noise", "tension_noise", "length_noise"):
            v = getattr(self, name)
            if not (v >= 0 and math.isfinite(v)):
                raise InputError(f"SensorModel.{name} must be >= 0, got {v}")
        if len(self.rate_noise) != 2 or min(self.rate_noise) < 0:
            raise InputError(
                f"SensorModel.rate_noise must be two values >= 0, got {self.rate_noise}"
            )
        if int(self.delay) != self.delay or self.delay < 0:
            raise InputError(f"SensorModel.delay must be a whole number >= 0, got {self.delay}")


class Sensor:
    """A running sensor: draws the noise (its own generator) and holds the delay line."""

    def __init__(self, model: SensorModel) -> None:
        self.m = model
        self.rng = np.random.default_rng(model.seed)
        self.buf: deque[tuple[np.ndarray, np.ndarray]] = deque()
        # the wire sensors draw from their own generator: the pose noise is the same with them
        self.wire_rng = np.random.default_rng(None if model.seed is None else model.seed + 1)

    def measure_wires(
        self, tensions: np.ndarray, drum_lengths: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Load-cell tensions (N, clipped at 0: a load cell reads no push) and drum-encoder
        lengths (m) with the model's white noise; no delay."""
        m = self.m
        t = np.array(tensions, dtype=float)
        lw = np.array(drum_lengths, dtype=float)
        if m.tension_noise > 0:
            t += self.wire_rng.normal(0.0, m.tension_noise, t.shape)
        if m.length_noise > 0:
            lw += self.wire_rng.normal(0.0, m.length_noise, lw.shape)
        return np.maximum(t, 0.0), lw

    def measure(self, p, R, v, omega) -> tuple[np.ndarray, np.ndarray]:
        m = self.m
        if m.position_noise > 0:
            p = p + self.rng.normal(0.0, m.position_noise, 3)
        if m.attitude_noise > 0:
            R = so3_exp_np(self.rng.normal(0.0, m.attitude_noise, 3)) @ R
        att = euler_zyx_from_matrix(R)
        X = np.concatenate((p, att))
        Xd = np.concatenate((v, euler_rates_np(att, omega)))
        if m.rate_noise[0] > 0:
            Xd[:3] += self.rng.normal(0.0, m.rate_noise[0], 3)
        if m.rate_noise[1] > 0:
            Xd[3:] += self.rng.normal(0.0, m.rate_noise[1], 3)
        self.buf.append((X, Xd))
        if len(self.buf) > m.delay + 1:
            self.buf.popleft()
        return self.buf[0]
