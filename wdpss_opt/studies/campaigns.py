"""Campaigns of closed-loop runs: summaries, Monte Carlo, and the paper's claims as curves
(error against gain, attachment error and sensor noise), through any
``concurrent.futures.Executor``."""

from __future__ import annotations

import dataclasses
import math
from concurrent.futures import Executor
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError
from ..sim import SimResult
from .table1 import table1
from .tracking import TrackingSetup, load_tracking, run

__all__ = [
    "attachment_curve",
    "gain_curve",
    "monte_carlo",
    "noise_curve",
    "run_cases",
    "summarise",
]


def _max(a: np.ndarray) -> float:
    """Largest entry, NaN for a run with no rows (stopped at its first step)."""
    return float(np.max(a)) if np.size(a) else float("nan")


def summarise(res: SimResult, reference: Any = None) -> dict[str, Any]:
    """Figures of one run (JSON-able): attack-angle errors (deg), limits, slack, timing, and
    how the controller fared: ``final_status`` (its status at its last step), ``status_counts``
    (steps per status), ``first_degraded_at`` (s), ``stop_reason``."""
    e = np.degrees(np.abs(res.attack_error()))
    out = {
        "controller": res.controller,
        "max_attack_error_deg": float(e.max()) if e.size else float("nan"),
        "rms_attack_error_deg": float(np.sqrt(np.mean(e**2))) if e.size else float("nan"),
        "max_orientation_error_deg": _max(np.degrees(res.orientation_error())),
        "max_position_error_mm": _max(1e3 * res.position_error()),
        "slack_events": int(res.slack_events),
        "within_limits": bool(res.within_limits()),
        "min_tension": -_max(-res.tension_lo),
        "max_tension": _max(res.tension_hi),
        "failed_steps": int(res.failed_steps()),
        "diverged_at": res.diverged_at,
        "stop_reason": res.stop_reason,
        "final_status": res.final_status,
        "status_counts": res.status_counts(),
        "first_degraded_at": res.first_degraded_at(),
        "controller_us_median": (
            float(1e6 * np.median(res.controller_time)) if res.t.size else float("nan")
        ),
        "clearance_min_mm": None if res.clearance_min is None else 1e3 * res.clearance_min,
        "contacts": [
            {"time": c.time, "end": c.end, "pair": c.pair, "clearance_mm": 1e3 * c.clearance}
            for c in res.contacts
        ],
    }
    complete = res.t.size and res.t[-1] >= reference.duration - 1e-9 if reference else False
    if complete and hasattr(reference, "time_of") and res.diverged_at is None:
        tab = table1({"run": res}, reference)
        err = tab.rows["run"] - tab.beta_d
        out["table1_deg"] = tab.rows["run"].round(6).tolist()
        out["table1_mean_abs_error_deg"] = float(np.abs(err).mean())
        out["table1_max_abs_error_deg"] = float(np.abs(err).max())
    return out


def _case(case: dict[str, Any], setups: dict[str, TrackingSetup]) -> dict[str, Any]:
    """One run described by a picklable dict (see :func:`monte_carlo`); ``setups`` holds the
    tracking setups already loaded by this caller, by path."""
    path = case["setup"]
    if path not in setups:
        setups[path] = load_tracking(path)
    setup = setups[path]
    me = dict(setup.model_error)
    me.update(case.get("model_error", {}))
    sens = dataclasses.replace(setup.sensor, **case.get("sensor", {}))
    opts = {k: dict(v) for k, v in setup.options.items()}
    opts[case["controller"]].update(case.get("options", {}))
    s = setup.replace(model_error=me, sensor=sens, options=opts)
    res = run(s, case["controller"], duration=case.get("duration"))
    out = summarise(res, s.reference if case.get("table", True) else None)
    out.update({k: case[k] for k in ("tag",) if k in case})
    return out


def _progress(total: int, desc: str, enabled: bool):
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, disable=not enabled, leave=False)


def run_cases(
    cases: list[dict[str, Any]],
    executor: Executor | None = None,
    progress: bool = True,
    desc: str = "runs",
) -> list[dict[str, Any]]:
    """Run case dicts through any ``concurrent.futures.Executor`` (None: in this process),
    with a tqdm bar; results in the order of the cases."""
    out: list[dict[str, Any] | None] = [None] * len(cases)
    bar = _progress(len(cases), desc, progress)
    try:
        if executor is None:
            setups: dict[str, TrackingSetup] = {}
            for i, c in enumerate(cases):
                out[i] = _case(c, setups)
                bar.update(1)
        else:
            from concurrent.futures import as_completed

            # chunks: a worker loads each tracking file once per chunk, not once per case
            chunks = [
                list(range(i, min(i + CHUNK, len(cases)))) for i in range(0, len(cases), CHUNK)
            ]
            futs = {executor.submit(_chunk, [cases[i] for i in ch]): ch for ch in chunks}
            for f in as_completed(futs):
                for i, r in zip(futs[f], f.result(), strict=True):
                    out[i] = r
                bar.update(len(futs[f]))
    finally:
        bar.close()
    return out  # type: ignore[return-value]


#: Cases per task handed to an executor.
CHUNK = 4


def _chunk(cases: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Worker: a chunk of cases, sharing the tracking setups they load."""
    setups: dict[str, TrackingSetup] = {}
    return [_case(c, setups) for c in cases]


def monte_carlo(
    setup_path: str | Path,
    controller: str,
    n_runs: int,
    *,
    attach_mm: float = 1.0,
    attitude_noise_deg: float = 0.05,
    position_noise_mm: float = 0.1,
    seed: int = 0,
    executor: Executor | None = None,
    progress: bool = True,
    duration: float | None = None,
) -> list[dict[str, Any]]:
    """Robustness: n_runs runs with random attachment errors (each joint moved by ``attach_mm``
    in a random direction, a new draw per run) and sensor noise (new seed per run)."""
    if int(n_runs) != n_runs or n_runs < 1:
        raise InputError(f"monte_carlo: n_runs must be a whole number >= 1, got {n_runs}")
    cases = [
        {
            "setup": str(setup_path),
            "controller": controller,
            "tag": i,
            "duration": duration,
            "model_error": {"attach_mm": attach_mm, "seed": seed + 1000 + i},
            "sensor": {
                "attitude_noise": math.radians(attitude_noise_deg),
                "position_noise": position_noise_mm * 1e-3,
                "seed": seed + i,
            },
        }
        for i in range(int(n_runs))
    ]
    return run_cases(cases, executor, progress, desc=f"monte carlo {controller}")


def gain_curve(
    setup_path: str | Path,
    scales: list[float],
    *,
    controller: str = "paper-pd",
    executor: Executor | None = None,
    progress: bool = True,
    duration: float | None = None,
) -> list[dict[str, Any]]:
    """The paper's first claim: error against gain. K_P scaled by s, K_v by sqrt(s) (constant
    damping ratio), everything else as in the setup. ``duration`` (s) shortens every run (None:
    the whole reference); the same holds for the other curves."""
    base = load_tracking(setup_path)
    o = base.options.get(controller, {})
    kp0 = np.asarray(o.get("kp", (400.0, 100.0)), dtype=float)
    kv0 = np.asarray(o.get("kv", (140.0, 40.0)), dtype=float)
    cases = [
        {
            "setup": str(setup_path),
            "controller": controller,
            "duration": duration,
            "tag": float(s),
            "options": {"kp": (kp0 * s).tolist(), "kv": (kv0 * math.sqrt(s)).tolist()},
        }
        for s in scales
    ]
    return run_cases(cases, executor, progress, desc="gain curve")


def noise_curve(
    setup_path: str | Path,
    noise_deg: list[float],
    *,
    controllers: tuple[str, ...] = ("paper-pd",),
    executor: Executor | None = None,
    progress: bool = True,
    duration: float | None = None,
) -> list[dict[str, Any]]:
    """The paper's measuring-accuracy remark: error against attitude noise (deg, per axis;
    position noise scaled alongside at 2 mm per degree)."""
    cases = [
        {
            "setup": str(setup_path),
            "controller": c,
            "duration": duration,
            "tag": (c, float(a)),
            "sensor": {"attitude_noise": math.radians(a), "position_noise": 2e-3 * a, "seed": 7},
        }
        for c in controllers
        for a in noise_deg
    ]
    return run_cases(cases, executor, progress, desc="noise curve")


def attachment_curve(
    setup_path: str | Path,
    errors_mm: list[float],
    seeds: int = 3,
    *,
    controllers: tuple[str, ...] = ("paper-pd",),
    executor: Executor | None = None,
    progress: bool = True,
    duration: float | None = None,
) -> list[dict[str, Any]]:
    """The paper's second claim: error against the structure-matrix (attachment) error."""
    cases = [
        {
            "setup": str(setup_path),
            "controller": c,
            "duration": duration,
            "tag": (c, float(e), k),
            "model_error": {"attach_mm": float(e), "seed": 500 + k},
        }
        for c in controllers
        for e in errors_mm
        for k in range(seeds if e > 0 else 1)
    ]
    return run_cases(cases, executor, progress, desc="attachment curve")
