"""The record of one closed-loop run (:class:`SimResult`) and its error measures."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..rotations import attack_angle, rot_zyx_np, rotation_angle
from ..signals import ControllerStatus
from .events import SlackEvent

__all__ = ["SimResult"]


@dataclass
class SimResult:
    """One closed-loop run, one row per control period (start of the period).

    Attributes: t (K,), X (K, 6) plant pose (Euler from R), R (K, 3, 3), twist (K, 6) (v, omega),
    X_ref (K, 6), tau (K, n) applied over the period, tensions (K, n) plant tensions at the
    period start, tension_lo / tension_hi (K, n) min / max over the substep boundaries,
    controller_time (K,) s, status (K,) :class:`~wdpss_opt.signals.ControllerStatus` values,
    events (slack/re-tension),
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
        """Control periods whose controller status was not ``ControllerStatus.OK``."""
        return int(np.sum(self.status != ControllerStatus.OK.value))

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
