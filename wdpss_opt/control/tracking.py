"""Tracking runs from files, the Table 1 comparison, the paper's two claims, Monte Carlo.

A *tracking file* (TOML, format in ``docs/tracking.md``) names a planner scenario (geometry,
sweep, wind) and adds what tracking needs: the reference (analytic or planned), the simulation
rate, the sensor, the controller model's errors and each controller's gains. A planner scenario
file can also be given directly (all tracking options at their defaults). Unknown keys are
errors (:class:`~wdpss_opt.errors.ScenarioError` naming the file, the field and the reason).

Python use::

    setup = load_tracking("problems/track_paper.toml")
    res = run(setup, "mpc")                      # a SimResult
    tab = table1({"mpc": res}, setup.reference)  # the paper's 10 points
    print(tab.format())
"""

from __future__ import annotations

import dataclasses
import math
from concurrent.futures import Executor
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError, ScenarioError
from ..fields import Fields, read_toml
from ..model import Robot
from ..sim import FastFunction, SensorModel, SimResult, perturbed_geometry, simulate
from .base import Controller
from .ctc import ComputedTorque, FeedForward
from .mpc import MPC
from .paper_pd import PaperPD
from .pdqp import PDQP
from .reference import PlanReference, from_scenario

__all__ = [
    "CONTROLLERS",
    "TrackingSetup",
    "load_tracking",
    "make_controller",
    "run",
    "Table1",
    "table1",
    "paper_table1",
    "summarise",
    "monte_carlo",
    "gain_curve",
    "attachment_curve",
    "noise_curve",
]

#: Controller names (CLI and files) -> classes.
CONTROLLERS: dict[str, type[Controller]] = {
    "paper-pd": PaperPD,
    "pd-qp": PDQP,
    "ctc": ComputedTorque,
    "mpc": MPC,
    "feed-forward": FeedForward,
}
_OPTIONS = {
    "paper-pd": {"kp", "kv", "margin"},
    "pd-qp": {"kp", "kv", "margin", "backend"},
    "ctc": {"wn", "zeta", "kp", "kv", "margin", "backend"},
    "mpc": {"horizon", "q", "r", "margin", "eps", "max_iter", "lin_every"},
    "feed-forward": set(),
}
_TOP = {
    "name",
    "description",
    "scenario",
    "reference",
    "controllers",
    "simulation",
    "sensor",
    "model_error",
} | set(CONTROLLERS)
_SIM = {"rate_hz", "substeps", "duration", "unilateral"}
_SENSOR = {"position_noise_mm", "attitude_noise_deg", "rate_noise", "delay_periods", "seed"}
_MODEL_ERR = {"attach_mm", "base_mm", "mass_rel", "inertia_rel", "aero_rel", "seed"}

ROOT = Path(__file__).resolve().parents[2]
PAPER_TABLE = ROOT / "problems" / "table1_paper.csv"


# ---------------------------------------------------------------------------------- setup
@dataclasses.dataclass(frozen=True, eq=False)
class TrackingSetup:
    """Everything a closed-loop run needs (see the module docstring)."""

    name: str
    source: str
    scenario: Any  # wdpss_opt.scenario.Scenario
    plant: Robot
    reference: Any
    controllers: tuple[str, ...]
    options: dict[str, dict[str, Any]]
    rate: float = 1000.0
    substeps: int = 4
    duration: float | None = None
    unilateral: bool = True
    sensor: SensorModel = SensorModel()
    model_error: dict[str, float] = dataclasses.field(default_factory=dict)
    data: dict = dataclasses.field(default_factory=dict, repr=False)

    def controller_model(self) -> Robot:
        """The controller's rig: the plant, or a perturbed copy when model errors are set."""
        me = self.model_error
        if not any(me.get(k, 0.0) for k in ("attach_mm", "base_mm", "mass_rel", "inertia_rel")):
            return self.plant
        cached = self.__dict__.get("_controller_model")
        if cached is not None:  # built once per setup: every run of it shares the model
            return cached
        g = perturbed_geometry(
            self.plant.geometry,
            attach_error=me.get("attach_mm", 0.0) * 1e-3,
            base_error=me.get("base_mm", 0.0) * 1e-3,
            mass_error=me.get("mass_rel", 0.0),
            inertia_error=me.get("inertia_rel", 0.0),
            rng=int(me.get("seed", 1)),
        )
        model = Robot(g)
        object.__setattr__(self, "_controller_model", model)  # frozen dataclass: cache only
        return model

    def loads(self) -> tuple[Any, Any]:
        """(plant load, controller load): aerodynamic wrenches ``load(t, X)`` or None."""
        V = float(self.scenario.wind_speed)
        if V <= 0:
            return None, None
        from ..aero import AeroModel

        aero = AeroModel.from_file(self.scenario.aero_data)
        fn = FastFunction(aero.casadi_function())
        scale = 1.0 + float(self.model_error.get("aero_rel", 0.0))

        def plant_load(t: float, X: np.ndarray) -> np.ndarray:
            return fn(X, V)[0].copy()

        def ctrl_load(t: float, X: np.ndarray) -> np.ndarray:
            return scale * fn(X, V)[0].copy()

        return plant_load, ctrl_load

    def replace(self, **changes: Any) -> TrackingSetup:
        return dataclasses.replace(self, **changes)


def _err(src: str, field: str, reason: str) -> ScenarioError:
    return ScenarioError(src, field, reason)


def _keys(src: str, where: str, table: Any, allowed: set[str]) -> dict:
    return Fields(src, ScenarioError).keys(where, table, allowed)


def _num(src: str, field: str, v: Any, lo: float | None = None, strict: bool = False) -> float:
    return Fields(src, ScenarioError).number(field, v, lo=lo, strict_lo=strict)


def load_tracking(path: str | Path) -> TrackingSetup:
    """Read a tracking file (or a planner scenario file) into a :class:`TrackingSetup`."""
    from ..scenario import load_scenario

    p = Path(path)
    data = read_toml(p, ScenarioError)
    src = str(p)
    if "scenario" not in data:  # a planner scenario file: tracking defaults
        sc = load_scenario(p)
        return _setup_from(src, {}, sc)
    _keys(src, "", data, _TOP)
    if not isinstance(data["scenario"], str):
        raise _err(src, "scenario", "must be the path of a planner scenario file")
    sc_path = (p.parent / data["scenario"]).resolve()
    if not sc_path.exists():
        raise _err(src, "scenario", f"file {sc_path} does not exist")
    sc = load_scenario(sc_path)
    return _setup_from(src, data, sc)


def _setup_from(src: str, data: dict, sc: Any) -> TrackingSetup:
    ref_kind = data.get("reference", "analytic")
    if ref_kind not in ("analytic", "plan"):
        raise _err(src, "reference", f"must be 'analytic' or 'plan', got {ref_kind!r}")
    if ref_kind == "plan":
        from ..planning import plan

        reference = PlanReference(plan(sc))
    else:
        try:
            reference = from_scenario(sc)
        except InputError as exc:
            raise _err(src, "reference", str(exc)) from None
    ctrls = data.get("controllers", ["paper-pd", "pd-qp", "ctc", "mpc"])
    if not isinstance(ctrls, list) or not ctrls:
        raise _err(src, "controllers", "must be a non-empty list of controller names")
    for c in ctrls:
        if c not in CONTROLLERS:
            raise _err(
                src, "controllers", f"unknown controller {c!r} (valid: {', '.join(CONTROLLERS)})"
            )
    options = {}
    for name, allowed in _OPTIONS.items():
        options[name] = dict(_keys(src, name, data.get(name, {}), allowed))
    simd = _keys(src, "simulation", data.get("simulation", {}), _SIM)
    rate = _num(src, "simulation.rate_hz", simd.get("rate_hz", 1000.0), 0.0, strict=True)
    sub = simd.get("substeps", 4)
    if isinstance(sub, bool) or not isinstance(sub, int) or sub < 1:
        raise _err(src, "simulation.substeps", f"must be a whole number >= 1, got {sub!r}")
    dur = simd.get("duration")
    dur = None if dur is None else _num(src, "simulation.duration", dur, 0.0, strict=True)
    uni = simd.get("unilateral", True)
    if not isinstance(uni, bool):
        raise _err(src, "simulation.unilateral", "must be true or false")
    sd = _keys(src, "sensor", data.get("sensor", {}), _SENSOR)
    rn = sd.get("rate_noise", [0.0, 0.0])
    if not isinstance(rn, list) or len(rn) != 2:
        raise _err(src, "sensor.rate_noise", "must be [m/s, deg/s]")
    delay = sd.get("delay_periods", 0)
    if isinstance(delay, bool) or not isinstance(delay, int) or delay < 0:
        raise _err(src, "sensor.delay_periods", f"must be a whole number >= 0, got {delay!r}")
    sensor = SensorModel(
        position_noise=_num(src, "sensor.position_noise_mm", sd.get("position_noise_mm", 0.0), 0.0)
        * 1e-3,
        attitude_noise=math.radians(
            _num(src, "sensor.attitude_noise_deg", sd.get("attitude_noise_deg", 0.0), 0.0)
        ),
        rate_noise=(
            _num(src, "sensor.rate_noise[0]", rn[0], 0.0),
            math.radians(_num(src, "sensor.rate_noise[1]", rn[1], 0.0)),
        ),
        delay=delay,
        seed=int(_num(src, "sensor.seed", sd.get("seed", 0), 0.0)),
    )
    me = _keys(src, "model_error", data.get("model_error", {}), _MODEL_ERR)
    model_error = {}
    for k in _MODEL_ERR:
        if k in me:
            lo = 0.0 if k in ("attach_mm", "base_mm", "seed") else -0.99
            model_error[k] = _num(src, f"model_error.{k}", me[k], lo)
    setup = TrackingSetup(
        name=str(data.get("name", sc.name)),
        source=src,
        scenario=sc,
        plant=sc.robot,
        reference=reference,
        controllers=tuple(ctrls),
        options=options,
        rate=rate,
        substeps=int(sub),
        duration=dur,
        unilateral=uni,
        sensor=sensor,
        model_error=model_error,
        data=data,
    )
    for name in CONTROLLERS:  # fail now, not in the middle of a batch
        try:
            make_controller(name, options[name])
        except InputError as exc:
            raise _err(src, name, str(exc)) from None
    return setup


def make_controller(name: str, options: dict[str, Any] | None = None) -> Controller:
    """A controller by name ("paper-pd", "pd-qp", "ctc", "mpc", "feed-forward") with options."""
    if name not in CONTROLLERS:
        raise InputError(f"unknown controller {name!r}; valid: {', '.join(CONTROLLERS)}")
    opts = dict(options or {})
    bad = sorted(set(opts) - _OPTIONS[name])
    if bad:
        raise InputError(
            f"controller {name}: unknown option {bad[0]!r} "
            f"(valid: {', '.join(sorted(_OPTIONS[name]))})"
        )
    try:
        return CONTROLLERS[name](**opts)
    except TypeError as exc:
        raise InputError(f"controller {name}: {exc}") from None


def run(
    setup: TrackingSetup,
    controller: str | Controller,
    *,
    duration: float | None = None,
    progress: Any = None,
    **overrides: Any,
) -> SimResult:
    """One closed-loop run of ``setup`` with a controller (name or instance).

    ``overrides`` go to :func:`wdpss_opt.sim.simulate` (e.g. ``sensor=``, ``controller_model=``).
    The run lasts the reference's duration plus two periods (so the end point is sampled).
    """
    ctrl = (
        make_controller(controller, setup.options.get(controller))
        if isinstance(controller, str)
        else controller
    )
    plant_load, ctrl_load = setup.loads()
    rate = overrides.get("rate", setup.rate)
    T = duration or setup.duration or setup.reference.duration + 2.0 / rate
    kw = dict(
        rate=setup.rate,
        substeps=setup.substeps,
        controller_model=setup.controller_model(),
        sensor=setup.sensor,
        load=plant_load,
        controller_load=ctrl_load,
        unilateral=setup.unilateral,
        progress=progress,
    )
    kw.update(overrides)
    return simulate(setup.plant, ctrl, setup.reference, T, **kw)


# ---------------------------------------------------------------------------------- Table 1
def paper_table1(path: str | Path = PAPER_TABLE) -> tuple[np.ndarray, np.ndarray]:
    """The paper's Table 1: desired and measured attack angles (deg), from the CSV file."""
    rows = [
        ln
        for ln in Path(path).read_text().splitlines()
        if ln.strip() and not ln.lstrip().startswith("#")
    ]
    vals = np.array([[float(x) for x in ln.split(",")] for ln in rows[1:]])
    return vals[:, 0], vals[:, 1]


@dataclasses.dataclass
class Table1:
    """Desired and achieved attack angle (deg) at the paper's 10 points for several runs."""

    beta_d: np.ndarray
    times: np.ndarray
    rows: dict[str, np.ndarray]  # name -> achieved attack angle (deg) at the points
    paper: np.ndarray

    def errors(self) -> dict[str, np.ndarray]:
        out = {"paper": self.paper - self.beta_d}
        out.update({k: v - self.beta_d for k, v in self.rows.items()})
        return out

    def format(self, digits: int = 4) -> str:
        """Table 1's layout: one column per point, one row per controller, with error stats."""
        head = f"{'':<14}" + "".join(f"{i + 1:>9}" for i in range(self.beta_d.size))
        head += f"{'mean|e|':>10}{'max|e|':>9}"
        lines = [head, f"{'beta_d (deg)':<14}" + "".join(f"{b:>9.0f}" for b in self.beta_d)]
        e = self.errors()
        for name, vals in [("paper", self.paper)] + list(self.rows.items()):
            fmt = ".0f" if name == "paper" else f".{digits}f"
            line = f"{name:<14}" + "".join(f"{v:>9{fmt}}" for v in vals)
            ab = np.abs(e[name])
            line += f"{ab.mean():>10.{digits}f}{ab.max():>9.{digits}f}"
            lines.append(line)
        return "\n".join(lines)


def table1(
    results: dict[str, SimResult], reference: Any, beta_d_deg: np.ndarray | None = None
) -> Table1:
    """Achieved attack angle where the reference passes the paper's 10 desired angles.

    The plant's attack angle (:func:`wdpss_opt.sim.attack_angle`) is interpolated linearly
    between control periods at the time the reference attack angle equals each beta_d.
    """
    bd, paper = paper_table1()
    if beta_d_deg is not None:
        bd = np.asarray(beta_d_deg, dtype=float)
    if not hasattr(reference, "time_of"):
        raise InputError("table1: the reference must be a Ramp (it needs time_of)")
    times = np.minimum(reference.time_of(np.radians(bd)), reference.duration)
    rows = {}
    for name, res in results.items():
        if res.t[-1] < times.max() - 1e-9:
            raise InputError(
                f"table1: run {name!r} ends at {res.t[-1]:.3f} s, before the last "
                f"point at {times.max():.3f} s"
            )
        alpha = np.unwrap(res.attack_angle())
        rows[name] = np.degrees(np.interp(times, res.t, alpha))
    return Table1(bd, times, rows, paper)


# ---------------------------------------------------------------------------------- summaries
def summarise(res: SimResult, reference: Any = None) -> dict[str, Any]:
    """Figures of one run (JSON-able): attack-angle errors (deg), limits, slack, timing."""
    e = np.degrees(np.abs(res.attack_error()))
    out = {
        "controller": res.controller,
        "max_attack_error_deg": float(e.max()) if e.size else float("nan"),
        "rms_attack_error_deg": float(np.sqrt(np.mean(e**2))) if e.size else float("nan"),
        "max_orientation_error_deg": float(np.degrees(res.orientation_error().max())),
        "max_position_error_mm": float(1e3 * res.position_error().max()),
        "slack_events": int(res.slack_events),
        "within_limits": bool(res.within_limits()),
        "min_tension": float(res.tension_lo.min()),
        "max_tension": float(res.tension_hi.max()),
        "failed_steps": int(res.failed_steps()),
        "diverged_at": res.diverged_at,
        "controller_us_median": float(1e6 * np.median(res.controller_time)),
    }
    complete = res.t.size and res.t[-1] >= reference.duration - 1e-9 if reference else False
    if complete and hasattr(reference, "time_of") and res.diverged_at is None:
        tab = table1({"run": res}, reference)
        err = tab.rows["run"] - tab.beta_d
        out["table1_deg"] = tab.rows["run"].round(6).tolist()
        out["table1_mean_abs_error_deg"] = float(np.abs(err).mean())
        out["table1_max_abs_error_deg"] = float(np.abs(err).max())
    return out


_SETUPS: dict[str, TrackingSetup] = {}


def _case(case: dict[str, Any]) -> dict[str, Any]:
    """Worker: one run described by a picklable dict (see :func:`monte_carlo`)."""
    path = case["setup"]
    if path not in _SETUPS:
        _SETUPS[path] = load_tracking(path)
    setup = _SETUPS[path]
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
            for i, c in enumerate(cases):
                out[i] = _case(c)
                bar.update(1)
        else:
            from concurrent.futures import as_completed

            futs = {executor.submit(_case, c): i for i, c in enumerate(cases)}
            for f in as_completed(futs):
                out[futs[f]] = f.result()
                bar.update(1)
    finally:
        bar.close()
    return out  # type: ignore[return-value]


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
) -> list[dict[str, Any]]:
    """The paper's first claim: error against gain. K_P scaled by s, K_v by sqrt(s) (constant
    damping ratio), everything else as in the setup."""
    base = load_tracking(setup_path)
    o = base.options.get(controller, {})
    kp0 = np.asarray(o.get("kp", (400.0, 100.0)), dtype=float)
    kv0 = np.asarray(o.get("kv", (140.0, 40.0)), dtype=float)
    cases = [
        {
            "setup": str(setup_path),
            "controller": controller,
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
) -> list[dict[str, Any]]:
    """The paper's measuring-accuracy remark: error against attitude noise (deg, per axis;
    position noise scaled alongside at 2 mm per degree)."""
    cases = [
        {
            "setup": str(setup_path),
            "controller": c,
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
) -> list[dict[str, Any]]:
    """The paper's second claim: error against the structure-matrix (attachment) error."""
    cases = [
        {
            "setup": str(setup_path),
            "controller": c,
            "tag": (c, float(e), k),
            "model_error": {"attach_mm": float(e), "seed": 500 + k},
        }
        for c in controllers
        for e in errors_mm
        for k in range(seeds if e > 0 else 1)
    ]
    return run_cases(cases, executor, progress, desc="attachment curve")
