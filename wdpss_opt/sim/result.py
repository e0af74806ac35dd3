"""The record of one closed-loop run (:class:`SimResult`) and its error measures.

Vibration measures (``docs/tracking.md``, "Elastic wires"), for either plant:

* :meth:`SimResult.tension_ripple`: per wire, the RMS of the plant tension high-passed at
  ``cutoff_hz`` (default :data:`RIPPLE_CUTOFF_HZ`, 5 Hz), N;
* :meth:`SimResult.nose_vibration`: peak and RMS of the magnitude of the high-passed
  displacement of a body point (default the nose: the body point of wire 1's joint) from where
  the reference pose puts it, m.

High-pass (:func:`highpass`): 4th-order Butterworth applied forwards and backwards
(``scipy.signal.sosfiltfilt``: zero phase, gain 1/2 at the cut-off, an 8th-order roll-off
below it), on the samples of the control periods, the record extended at both ends by its odd
reflection over three cut-off periods (0.6 s at 5 Hz: a linear trend passes without an edge
transient). It separates the vibration (the model's
modes on its wires, 25 to 180 Hz on the paper rig) from the tracking error (the sweep's ramps,
below 2 Hz).
"""

from __future__ import annotations

import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError
from ..rotations import attack_angle, rot_zyx_np, rotation_angle, wrap_angles_np
from ..signals import ControllerStatus
from .events import ContactEvent, SlackEvent

__all__ = ["RIPPLE_CUTOFF_HZ", "SimResult", "highpass"]

#: Default cut-off (Hz) of the high-pass behind the tension ripple and the nose vibration.
RIPPLE_CUTOFF_HZ = 5.0


def highpass(signal: np.ndarray, rate: float, cutoff_hz: float = RIPPLE_CUTOFF_HZ) -> np.ndarray:
    """Zero-phase high-pass of ``signal`` (K, ...) sampled at ``rate`` Hz along axis 0 (see the
    module docstring). :class:`InputError` for a cut-off outside (0, rate / 2) or a record
    too short for the filter (at most ``3 (2 * order + 1)`` = 15 samples for the 4th order)."""
    from scipy.signal import butter, sosfiltfilt

    signal = np.asarray(signal, dtype=float)
    if not (isinstance(rate, (int, float)) and rate > 0 and np.isfinite(rate)):
        raise InputError(f"highpass: rate must be positive (Hz), got {rate!r}")
    if not (isinstance(cutoff_hz, (int, float)) and 0 < cutoff_hz < 0.5 * rate):
        raise InputError(
            f"cutoff_hz: must be within 0 .. {0.5 * rate:g} Hz (half the sampling rate), "
            f"got {cutoff_hz!r}"
        )
    sos = butter(4, cutoff_hz, btype="highpass", fs=rate, output="sos")
    pad = 3 * (2 * len(sos) + 1)
    if signal.shape[0] <= pad:
        raise InputError(
            f"highpass: {signal.shape[0]} samples are too few for the filter (needs > {pad})"
        )
    padlen = min(signal.shape[0] - 1, int(np.ceil(3 * rate / cutoff_hz)))
    return sosfiltfilt(sos, signal, axis=0, padtype="odd", padlen=padlen)


@dataclass
class SimResult:
    """One closed-loop run, one row per control period (start of the period).

    Attributes: t (K,), X (K, 6) plant pose (Euler from R), R (K, 3, 3), twist (K, 6) (v, omega),
    X_ref (K, 6), tau (K, n) applied over the period, tensions (K, n) plant tensions at the
    period start, tension_lo / tension_hi (K, n) min / max over the substep boundaries,
    controller_time (K,) s, status (K,) :class:`~wdpss_opt.signals.ControllerStatus` values,
    events (slack/re-tension),
    negative_tension_steps (bilateral runs), limits (t_min, t_max); clearance (K,) the smallest
    wire-wire / wire-shape / shape-wall clearance of the plant in each period (m, None when not
    computed) and contacts (:class:`~wdpss_opt.sim.events.ContactEvent`, clearance below 0).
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
    clearance: np.ndarray | None = None
    contacts: list[ContactEvent] = field(default_factory=list)

    @property
    def clearance_min(self) -> float | None:
        """Smallest clearance along the run (m), None when not computed."""
        if self.clearance is None or self.clearance.size == 0:
            return None
        return float(np.min(self.clearance))

    @property
    def diverged_at(self) -> float | None:
        """Time (s) at which the run left the reference by more than the divergence limit."""
        return self.info.get("diverged_at")

    @property
    def stop_reason(self) -> str:
        """Why the run ended: "complete", or what stopped it (divergence, non-finite output)."""
        return str(self.info.get("stop_reason", "complete"))

    @property
    def final_status(self) -> str:
        """The controller's status at its last step (a ``ControllerStatus`` value); when the run
        stopped early, that of the step it stopped on, whose row is not in the arrays."""
        if "final_status" in self.info:
            return str(self.info["final_status"])
        return str(self.status[-1]) if self.status.size else ControllerStatus.OK.value

    def status_counts(self) -> dict[str, int]:
        """Control periods per controller status (the rows, plus the step a run stopped on)."""
        vals, counts = np.unique(self.status.astype(str), return_counts=True)
        out = {str(v): int(c) for v, c in zip(vals, counts, strict=True)}
        if self.diverged_at is not None:
            out[self.final_status] = out.get(self.final_status, 0) + 1
        return out

    def first_degraded_at(self) -> float | None:
        """Time (s) of the first step whose status was not OK (None if every step was)."""
        bad = np.nonzero(self.status.astype(str) != ControllerStatus.OK.value)[0]
        if bad.size:
            return float(self.t[bad[0]])
        if self.diverged_at is not None and self.final_status != ControllerStatus.OK.value:
            return float(self.diverged_at)
        return None

    @property
    def faults(self) -> list[dict[str, Any]]:
        """The wire faults of the run, as they took effect: ``{"wire"`` (1-based), ``"kind"``,
        ``"time"`` (s, the period boundary), ``"requested"`` (s)``}``; [] for none."""
        return [dict(f) for f in self.info.get("faults", [])]

    @property
    def fault_log(self) -> list[dict[str, Any]]:
        """What the controller detected and did (its ``fault_log``): per detection the wire
        (1-based), kind, ``detected_at`` (s), response and, for a safe stop, its target."""
        return [dict(f) for f in self.info.get("fault_log", [])]

    @property
    def wires(self) -> str:
        """The plant's wires: "rigid" or "elastic" (older files: "rigid")."""
        return str(self.info.get("wires", "rigid"))

    def _rate(self) -> float:
        if self.t.size < 2:
            raise InputError("vibration measures need at least two control periods")
        return float(self.info.get("rate") or 1.0 / (self.t[1] - self.t[0]))

    def highpassed(
        self, signal: np.ndarray, cutoff_hz: float = RIPPLE_CUTOFF_HZ
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(t, hp)``: ``signal`` (K, ...) (one row per period) high-passed at ``cutoff_hz``
        (:func:`highpass`), without its first and last 1.5 cut-off periods (the filter's
        edges). :class:`InputError` when nothing would be left."""
        rate = self._rate()
        hp = highpass(signal, rate, cutoff_hz)
        trim = int(np.ceil(1.5 * rate / cutoff_hz))
        if hp.shape[0] <= 2 * trim + 1:
            raise InputError(
                f"vibration measures: a run of {hp.shape[0]} periods is too few; they leave out "
                f"{trim} periods at each end (1.5 / cutoff_hz)"
            )
        return self.t[trim:-trim], hp[trim:-trim]

    def tension_ripple(self, cutoff_hz: float = RIPPLE_CUTOFF_HZ) -> np.ndarray:
        """Tension ripple per wire (n,), N: RMS of the plant tension (period starts)
        high-passed at ``cutoff_hz`` (:meth:`highpassed`)."""
        _, hp = self.highpassed(self.tensions, cutoff_hz)
        return np.sqrt(np.mean(hp**2, axis=0))

    def point_displacement(self, point: np.ndarray | None = None) -> np.ndarray:
        """(K, 3) displacement (m, fixed frame) of a body point (body frame, m; default the
        nose, ``info["nose_point"]``: wire 1's joint) from where the reference pose puts it:
        ``p + R a - (p_ref + R_ref a)``."""
        if point is None:
            if "nose_point" not in self.info:
                raise InputError("point: this result does not record the nose; pass point=")
            point = self.info["nose_point"]
        a = np.asarray(point, dtype=float)
        if a.shape != (3,) or not np.all(np.isfinite(a)):
            raise InputError(f"point: must be 3 finite coordinates (m, body frame), got {point!r}")
        return self.X[:, :3] + self.R @ a - (self.X_ref[:, :3] + self.R_ref @ a)

    def nose_vibration(
        self, cutoff_hz: float = RIPPLE_CUTOFF_HZ, point: np.ndarray | None = None
    ) -> dict[str, float]:
        """Vibration at the nose (or ``point``): ``{"peak", "rms"}`` (m) of the magnitude of
        :meth:`point_displacement` high-passed at ``cutoff_hz`` (:meth:`highpassed`)."""
        _, hp = self.highpassed(self.point_displacement(point), cutoff_hz)
        mag = np.linalg.norm(hp, axis=1)
        return {"peak": float(mag.max()), "rms": float(np.sqrt(np.mean(mag**2)))}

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
        """Attack angle minus the reference's (rad), wrapped to [-pi, pi)
        (:func:`~wdpss_opt.rotations.wrap_angles_np`)."""
        return wrap_angles_np(attack_angle(self.R) - attack_angle(self.R_ref))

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
        """Write the run to an ``.npz`` file (:meth:`load_npz` reads it back).

        Arrays per control period: t, X, R, twist, X_ref, tau, tensions, tension_lo,
        tension_hi, attack_error, orientation_error, controller_time, status. Every wire event
        with its time, wire (0-based) and kind: event_time, event_wire, event_kind ("slack" or
        "retension"), event_value (the would-be tension in N, or the impulse in N s); the
        counts slack_events and slack_times as before; controller, t_min, t_max,
        negative_tension_steps, and info (JSON: rate, substeps, duration, diverged_at,
        stop_reason, final_status, wires ("rigid" or "elastic"), nose_point, faults (the
        wire faults with the times they took effect), fault_log (the controller's
        detections); elastic runs also omega_max, wire_damping, initial_tensions). With
        clearances: clearance (K,) and the contacts as contact_time, contact_end,
        contact_pair, contact_clearance.
        """
        path = Path(path)
        ev = self.events
        np.savez(
            path,
            t=self.t,
            X=self.X,
            R=self.R,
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
            event_time=np.array([e.time for e in ev], dtype=float),
            event_wire=np.array([e.wire for e in ev], dtype=np.int64),
            event_kind=np.array([e.kind for e in ev], dtype="<U9"),
            event_value=np.array([e.tension for e in ev], dtype=float),
            controller=np.array(self.controller),
            controller_time=self.controller_time,
            status=self.status.astype(str),
            t_min=np.asarray(self.t_min, dtype=float),
            t_max=np.asarray(self.t_max, dtype=float),
            negative_tension_steps=np.array(self.negative_tension_steps),
            info=np.array(json.dumps(self.info)),
            **self._clearance_arrays(),
        )
        return path

    def _clearance_arrays(self) -> dict[str, np.ndarray]:
        if self.clearance is None:
            return {}
        c = self.contacts
        return {
            "clearance": np.asarray(self.clearance, dtype=float),
            "contact_time": np.array([e.time for e in c], dtype=float),
            "contact_end": np.array([e.end for e in c], dtype=float),
            "contact_pair": np.array([e.pair for e in c], dtype=str),
            "contact_clearance": np.array([e.clearance for e in c], dtype=float),
        }

    @classmethod
    def load_npz(cls, path: str | Path) -> SimResult:
        """Read a file written by :meth:`save_npz` (:class:`InputError` naming the file and
        what is wrong if it is not one)."""
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as z:
                d = {k: z[k] for k in z.files}
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
            raise InputError(f"{path}: not a tracking result file ({exc})") from None
        need = (
            "t X R twist X_ref tau tensions tension_lo tension_hi controller_time status "
            "event_time event_wire event_kind event_value controller t_min t_max "
            "negative_tension_steps info"
        ).split()
        missing = [k for k in need if k not in d]
        if missing:
            raise InputError(f"{path}: not a tracking result file (missing {', '.join(missing)})")
        K = d["t"].shape[0] if d["t"].ndim == 1 else -1
        n = d["tau"].shape[1] if d["tau"].ndim == 2 else -1
        shapes = {
            "X": (K, 6), "R": (K, 3, 3), "twist": (K, 6), "X_ref": (K, 6), "tau": (K, n),
            "tensions": (K, n), "tension_lo": (K, n), "tension_hi": (K, n),
            "controller_time": (K,), "status": (K,), "t_min": (n,), "t_max": (n,),
        }  # fmt: skip
        for k, shape in shapes.items():
            if K < 0 or n < 0 or d[k].shape != shape:
                raise InputError(f"{path}: {k}: shape {d[k].shape}, expected {shape}")
        m = d["event_time"].shape
        kinds = d["event_kind"].astype(str)
        if not (d["event_wire"].shape == kinds.shape == d["event_value"].shape == m):
            raise InputError(f"{path}: event_*: arrays of different lengths")
        if not set(kinds.tolist()) <= {"slack", "retension"}:
            raise InputError(f"{path}: event_kind: kinds other than slack and retension")
        try:
            info = json.loads(str(d["info"]))
        except ValueError:
            raise InputError(f"{path}: info: not JSON") from None
        if not isinstance(info, dict):
            raise InputError(f"{path}: info: not a JSON object")
        events = [
            SlackEvent(float(a), int(b), str(c), float(v))
            for a, b, c, v in zip(
                d["event_time"], d["event_wire"], kinds, d["event_value"], strict=True
            )
        ]
        clearance, contacts = None, []
        if "clearance" in d:
            clearance = d["clearance"].astype(float)
            keys = ("contact_time", "contact_end", "contact_pair", "contact_clearance")
            if clearance.shape != (K,) or any(k not in d for k in keys):
                raise InputError(f"{path}: clearance: shape {clearance.shape} or contacts missing")
            cols = [d[k] for k in keys]
            if len({c.shape for c in cols}) != 1:
                raise InputError(f"{path}: contact_*: arrays of different lengths")
            contacts = [
                ContactEvent(float(a), float(b), str(p), float(v))
                for a, b, p, v in zip(*cols, strict=True)
            ]
        return cls(
            clearance=clearance,
            contacts=contacts,
            controller=str(d["controller"]),
            t=d["t"].astype(float),
            X=d["X"].astype(float),
            R=d["R"].astype(float),
            twist=d["twist"].astype(float),
            X_ref=d["X_ref"].astype(float),
            tau=d["tau"].astype(float),
            tensions=d["tensions"].astype(float),
            tension_lo=d["tension_lo"].astype(float),
            tension_hi=d["tension_hi"].astype(float),
            controller_time=d["controller_time"].astype(float),
            status=d["status"].astype(str),
            events=events,
            negative_tension_steps=int(d["negative_tension_steps"]),
            t_min=d["t_min"].astype(float),
            t_max=d["t_max"].astype(float),
            info=info,
        )
