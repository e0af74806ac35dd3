"""The results of a forced-oscillation test: one :class:`Estimate` per derivative, per
frequency (:class:`FrequencyResult`) and combined (:class:`Identification`, with its JSON form
and printed table), and a Monte Carlo over seeds (:class:`MonteCarlo`)."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from .reduction import Reduced
from .testfile import ForcedOscillationTest

__all__ = [
    "CONFIDENCE",
    "NOTES",
    "Estimate",
    "FrequencyResult",
    "Identification",
    "MonteCarlo",
    "combine",
]

#: Two-sided confidence level of the reported intervals.
CONFIDENCE = 0.95


@dataclasses.dataclass(frozen=True)
class Estimate:
    """One identified derivative (per rad): ``estimate``, ``stderr``, ``truth`` (the model's,
    see :mod:`.truth`), ``truth_local`` (the slope at the mean angle), ``dof`` (residual degrees
    of freedom of the Student t interval)."""

    name: str
    estimate: float
    stderr: float
    truth: float
    truth_local: float
    dof: int

    @property
    def interval(self) -> tuple[float, float]:
        """The two-sided 95 % interval ``estimate -/+ t_{0.975, dof} stderr``."""
        from scipy.stats import t as student

        h = float(student.ppf(0.5 + CONFIDENCE / 2, max(self.dof, 1))) * self.stderr
        return self.estimate - h, self.estimate + h

    @property
    def covers(self) -> bool:
        """True when the truth lies inside :attr:`interval`."""
        lo, hi = self.interval
        return lo <= self.truth <= hi

    @property
    def error(self) -> float:
        """``estimate - truth``."""
        return self.estimate - self.truth

    def to_dict(self) -> dict[str, Any]:
        lo, hi = self.interval
        return {
            "estimate": self.estimate,
            "stderr": self.stderr,
            "truth": self.truth,
            "truth_local": self.truth_local,
            "ci95": [lo, hi],
            "dof": self.dof,
        }


@dataclasses.dataclass(frozen=True, eq=False)
class FrequencyResult:
    """The test at one frequency: the two estimates, the actual motion and the reduced runs.

    Attributes:
        frequency: Hz. mean, amplitude: the wind-on run's actual first harmonic (rad, from the
            noise-free poses). static, damping: :class:`Estimate`. on, tare: the reduced runs
            (:class:`~wdpss_opt.identify.reduction.Reduced`; tare None when off).
        plan_stats: the planner's statistics (solve time, tensions, ...).
    """

    frequency: float
    mean: float
    amplitude: float
    static: Estimate
    damping: Estimate
    on: Reduced
    tare: Reduced | None
    plan_stats: dict


@dataclasses.dataclass(frozen=True, eq=False)
class Identification:
    """The whole test: one :class:`FrequencyResult` per frequency and the combined estimates
    (inverse-variance weighted means over the frequencies; the quasi-steady derivatives do not
    depend on the frequency)."""

    test: ForcedOscillationTest
    seed: int
    results: tuple[FrequencyResult, ...]
    combined: tuple[Estimate, Estimate]

    def to_dict(self) -> dict[str, Any]:
        """JSON-able summary: the test, one entry per derivative (estimate, stderr, truth,
        ci95, per frequency) and notes."""
        t = self.test
        out: dict[str, Any] = {
            "test": {
                "name": t.name,
                "source": t.source,
                "axis": t.axis,
                "mean_deg": math.degrees(t.mean),
                "amplitude_deg": math.degrees(t.amplitude),
                "wind_speed": t.wind_speed,
                "aero_file": str(t.aero_file),
                "frequencies_hz": list(t.frequencies),
                "cycles": t.cycles,
                "tare": t.tare,
                "controller": t.controller,
                "control_rate_hz": t.control_rate,
                "seed": self.seed,
                "noise": {
                    "tension_N": t.tension_noise,
                    "position_mm": 1e3 * t.position_noise,
                    "attitude_deg": math.degrees(t.attitude_noise),
                },
            },
            "derivatives": {},
            "notes": NOTES[t.axis],
        }
        for j, est in enumerate(self.combined):
            entry = est.to_dict()
            entry["per_frequency"] = [
                {
                    "frequency_hz": r.frequency,
                    "amplitude_deg": math.degrees(r.amplitude),
                    "mean_deg": math.degrees(r.mean),
                    **(r.static, r.damping)[j].to_dict(),
                }
                for r in self.results
            ]
            out["derivatives"][est.name] = entry
        return out

    def save_json(self, path: str | Path) -> Path:
        p = Path(path)
        p.write_text(json.dumps(self.to_dict(), indent=1))
        return p

    def format(self) -> str:
        """The printed table: per frequency and combined, estimate, 95 % interval, truth."""
        t = self.test
        lines = [
            f"{t.name}  ({t.source})",
            f"  {t.axis} {math.degrees(t.mean):g} +/- {math.degrees(t.amplitude):g} deg, "
            f"{t.wind_speed:g} m/s, {t.cycles} cycles, tare {'on' if t.tare else 'off'}, "
            f"{t.controller} at {t.control_rate:g} Hz, seed {self.seed}",
            f"  {'derivative':<22}{'f (Hz)':>8}{'estimate':>11}{'95 % interval':>24}"
            f"{'truth':>10}{'local':>10}",
        ]
        for j in range(2):
            rows = [((r.static, r.damping)[j], f"{r.frequency:g}") for r in self.results]
            rows.append((self.combined[j], "all"))
            for e, f in rows:
                lo, hi = e.interval
                lines.append(
                    f"  {e.name:<22}{f:>8}{e.estimate:>11.4f}   [{lo:>9.4f}, {hi:>9.4f}]"
                    f"{e.truth:>10.4f}{e.truth_local:>10.4f}"
                )
        lines.append("  " + NOTES[t.axis]["truth"])
        return "\n".join(lines)


NOTES = {
    "pitch": {
        "truth": "truth: the describing-function slope of the model's static Cm over the actual "
        "amplitude, and Cmq + Cmalphadot (local: the slope at the mean angle)",
        "damping": "pitch oscillation about a fixed axis: alpha_dot = q, so the out-of-phase "
        "part measures the sum Cmq + Cmalphadot",
    },
    "yaw": {
        "truth": "truth: the describing-function slope of the model's static Cn in beta over "
        "the actual amplitude, and Cnr (local: the slope at the mean angle)",
        "damping": "yaw oscillation measures the sum Cnr - Cn_beta_dot cos(alpha); the aero model "
        "has no Cn_beta_dot, so its truth is Cnr",
    },
}


@dataclasses.dataclass(frozen=True, eq=False)
class MonteCarlo:
    """:func:`monte_carlo`'s runs: one :class:`Identification` per seed."""

    seeds: tuple[int, ...]
    runs: tuple[Identification, ...]

    def coverage(self, j: int, frequency: int | None = None) -> int:
        """Seeds whose 95 % interval of derivative ``j`` (0 static, 1 damping) holds the truth
        (of the combined estimate, or of the frequency with index ``frequency``)."""
        return sum(bool(self._est(r, j, frequency).covers) for r in self.runs)

    @staticmethod
    def _est(r: Identification, j: int, frequency: int | None) -> Estimate:
        if frequency is None:
            return r.combined[j]
        return (r.results[frequency].static, r.results[frequency].damping)[j]

    def summary(self, j: int) -> dict[str, float]:
        """Mean and scatter of the combined estimate of derivative ``j`` over the seeds, the
        mean reported stderr, the truth and the coverage."""
        e = np.array([r.combined[j].estimate for r in self.runs])
        s = np.array([r.combined[j].stderr for r in self.runs])
        return {
            "name": self.runs[0].combined[j].name,
            "mean": float(e.mean()),
            "scatter": float(e.std(ddof=1)) if e.size > 1 else float("nan"),
            "mean_stderr": float(s.mean()),
            "truth": float(np.mean([r.combined[j].truth for r in self.runs])),
            "covered": self.coverage(j),
            "seeds": len(self.runs),
        }


def combine(ests: list[Estimate]) -> Estimate:
    """Inverse-variance weighted mean of per-frequency estimates (plain mean when a stderr is
    zero); the truth is weighted alike."""
    s = np.array([e.stderr for e in ests])
    w = 1.0 / s**2 if np.all(s > 0) else np.ones(len(ests))
    w = w / w.sum()
    est = float(np.dot(w, [e.estimate for e in ests]))
    se = float(np.sqrt(np.sum(w**2 * s**2)))
    return Estimate(
        ests[0].name,
        est,
        se,
        float(np.dot(w, [e.truth for e in ests])),
        float(np.dot(w, [e.truth_local for e in ests])),
        int(sum(e.dof for e in ests)),
    )
