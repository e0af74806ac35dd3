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
    "HELD_ERROR",
    "REST_SPEED",
    "STOP_ERROR",
    "attachment_curve",
    "fault_outcomes",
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


#: "held": the pose stays within (m, rad) of the reference from the fault to the end.
HELD_ERROR = (0.01, math.radians(1.0))
#: "safe stop": at the end the pose is within (m, rad) of the stop's target ...
STOP_ERROR = (1e-3, math.radians(0.1))
#: ... and at rest: every twist component below this (m/s, rad/s).
REST_SPEED = 1e-3
_TENSION_TOL = 1e-6


def fault_outcomes(res: SimResult, reference: Any) -> list[dict[str, Any]]:
    """The outcome of every wire fault of a run (``docs/tracking.md``, "A wire breaks").

    Per fault (``res.faults``): ``outcome`` "held" (the run completed on the reference with
    the pose within :data:`HELD_ERROR` of it and the other wires' tensions within their limits
    from the fault on), "safe stop" (the controller planned a stop, and the run ended at rest,
    :data:`REST_SPEED`, within :data:`STOP_ERROR` of its target, tensions in limits) or "lost"
    (diverged, tensions out of limits, no holdable attitude, ...; ``reason`` says which);
    ``detected_at`` (s) and ``delay_ms`` (None when not detected); ``response`` (the
    controller's); ``peak_position_mm`` and ``peak_angle_deg``: the largest position error and
    SO(3) angle from the reference the controller followed (the stop, after a safe stop), from
    the fault to the end; ``peak_tension`` (N, the other wires, substep maxima).
    ``reference``: the run's reference (the one given to ``simulate``).
    """
    from ..control.faults import SafeStop
    from ..rotations import rot_zyx_np, rotation_angle

    out = []
    logs = res.fault_log
    for f in res.faults:
        i = int(f["wire"]) - 1
        k0 = int(np.searchsorted(res.t, f["time"] - 1e-12))
        log = next((e for e in logs if e["wire"] == f["wire"]), None)
        row: dict[str, Any] = {
            "wire": f["wire"],
            "kind": f["kind"],
            "time": float(f["time"]),
            "detected_at": None if log is None else float(log["detected_at"]),
            "delay_ms": None if log is None else 1e3 * (log["detected_at"] - f["time"]),
            "response": "none: not detected" if log is None else str(log.get("response")),
        }
        X_ref = res.X_ref
        target = None
        if log is not None and "stop" in log:
            sp = {k: v for k, v in log["stop"].items() if k != "t_rest"}
            stop = SafeStop(reference, **sp)
            X_ref = np.asarray(stop.sample(res.t)[0])
            target = stop.target
        post = slice(k0, None)
        other = np.arange(res.tau.shape[1]) != i
        if res.t.size > k0:
            dp = np.linalg.norm(res.X[post, :3] - X_ref[post, :3], axis=1)
            Rr = rot_zyx_np(X_ref[post, 3:])
            da = rotation_angle(np.einsum("kji,kjl->kil", Rr, res.R[post]))
            lo, hi = res.tension_lo[post][:, other], res.tension_hi[post][:, other]
            row["peak_position_mm"] = float(1e3 * dp.max())
            row["peak_angle_deg"] = float(np.degrees(da.max()))
            row["peak_tension"] = float(hi.max())
            in_limits = bool(
                np.all(lo >= res.t_min[other] - _TENSION_TOL)
                and np.all(hi <= res.t_max[other] + _TENSION_TOL)
            )
        else:
            dp = da = np.zeros(1)
            row.update(peak_position_mm=float("nan"), peak_angle_deg=float("nan"))
            row["peak_tension"] = float("nan")
            in_limits = False
        row["outcome"], row["reason"] = _outcome(res, row, dp, da, in_limits, target)
        out.append(row)
    return out


def _outcome(res, row, dp, da, in_limits, target) -> tuple[str, str]:
    resp = row["response"]
    if res.diverged_at is not None:
        return "lost", f"{res.stop_reason} at {res.diverged_at:.3f} s"
    if resp.startswith("none: no holdable"):
        return "lost", "no attitude along the reference is holdable without the wire"
    if not in_limits:
        return "lost", "tensions of the other wires out of their limits"
    if target is not None:
        speed = float(np.abs(res.twist[-1]).max())
        e_p = float(np.linalg.norm(res.X[-1, :3] - target[:3]))
        from ..rotations import rot_zyx_np, rotation_angle

        e_a = float(rotation_angle(rot_zyx_np(target[3:]).T @ res.R[-1]))
        if speed < REST_SPEED and e_p < STOP_ERROR[0] and e_a < STOP_ERROR[1]:
            return "safe stop", "at rest at a holdable attitude"
        return "lost", f"not at rest at the stop's target (speed {speed:.3g}, {e_p:.3g} m)"
    if dp.max() <= HELD_ERROR[0] and da.max() <= HELD_ERROR[1]:
        return "held", "sweep completed within the error bound"
    return "lost", "pose error beyond the held bound"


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
            "setup": str(Path(setup_path).resolve()),  # absolute: workers run elsewhere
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
            "setup": str(Path(setup_path).resolve()),  # absolute: workers run elsewhere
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
            "setup": str(Path(setup_path).resolve()),  # absolute: workers run elsewhere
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
            "setup": str(Path(setup_path).resolve()),  # absolute: workers run elsewhere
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
