"""The pose sensor: white noise on position, attitude and rates, and a delay.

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


class Sensor:
    """A running sensor: draws the noise (its own generator) and holds the delay line."""

    def __init__(self, model: SensorModel) -> None:
        self.m = model
        self.rng = np.random.default_rng(model.seed)
        self.buf: deque[tuple[np.ndarray, np.ndarray]] = deque()

    def measure(self, p, R, v, omega) -> tuple[np.ndarray, np.ndarray]:
        m = self.m
        if m.position_noise > 0:
            p = p + self.rng.normal(0.0, m.position_noise, 3)
        if m.attitude_noise > 0:
            R = so3_exp_np(self.rng.normal(0.0, m.attitude_noise, 3)) @ R
        att = euler_zyx_from_matrix(R)
        X = np.r_[p, att]
        Xd = np.r_[v, euler_rates_np(att, omega)]
        if m.rate_noise[0] > 0:
            Xd[:3] += self.rng.normal(0.0, m.rate_noise[0], 3)
        if m.rate_noise[1] > 0:
            Xd[3:] += self.rng.normal(0.0, m.rate_noise[1], 3)
        self.buf.append((X, Xd))
        if len(self.buf) > m.delay + 1:
            self.buf.popleft()
        return self.buf[0]
