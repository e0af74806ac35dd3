"""Tracking runs from files: a tracking file becomes a :class:`TrackingSetup`, :func:`run`
simulates one controller on it.

A *tracking file* (TOML, format in ``docs/tracking.md``) names a planner scenario (geometry,
sweep, wind) and adds what tracking needs: the reference (analytic or planned), the simulation
rate, the plant's wires (``[simulation] wires = "rigid"`` (default) or ``"elastic"``), the
sensor, the controller model's errors and each controller's gains. A planner scenario
file can also be given directly (all tracking options at their defaults). Unknown keys are
errors (:class:`~wdpss_opt.errors.ScenarioError` naming the file, the field and the reason).

Python use::

    from wdpss_opt.studies import load_tracking, run, table1

    setup = load_tracking("problems/track_paper.toml")
    res = run(setup, "mpc")                      # a SimResult
    tab = table1({"mpc": res}, setup.reference)  # the paper's 10 points
    print(tab.format())
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np

from ..control import Controller
from ..control.base import ControllerOptionError
from ..control.faults import RESPONSES, FaultMonitor
from ..control.reference import PlanReference, from_scenario
from ..control.registry import CONTROLLERS, make_controller
from ..errors import InputError, ScenarioError
from ..evaluators import FastFunction
from ..fields import Fields, read_toml
from ..geometry import perturbed_geometry
from ..model import Robot
from ..sim import SensorModel, SimResult, WireFault, simulate
from ..sim.elastic import needed_substeps, omega_max
from ..sim.faults import FAULT_KINDS
from ..sim.loop import MAX_RATE, MAX_SUBSTEPS, MIN_RATE, WIRES, check_run

__all__ = ["TrackingSetup", "load_tracking", "run"]

_TOP = {
    "name",
    "description",
    "scenario",
    "reference",
    "controllers",
    "simulation",
    "sensor",
    "model_error",
    "fault",
} | set(CONTROLLERS)
_SIM = {"rate_hz", "substeps", "duration", "unilateral", "wires"}
_SENSOR = {"position_noise_mm", "attitude_noise_deg", "rate_noise", "delay_periods", "seed"}
_MODEL_ERR = {"attach_mm", "base_mm", "mass_rel", "inertia_rel", "aero_rel", "seed"}
_FAULT = {"wire", "time_s", "kind", "response"}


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
    wires: str = "rigid"
    sensor: SensorModel = SensorModel()
    model_error: dict[str, float] = dataclasses.field(default_factory=dict)
    data: dict = dataclasses.field(default_factory=dict, repr=False)
    #: wire faults (``[fault]`` / ``[[fault]]``, wire 0-based here) and the response to each
    faults: tuple[WireFault, ...] = ()
    fault_responses: tuple[str, ...] = ()

    def fault_monitor(self) -> FaultMonitor | None:
        """A new fault monitor with the file's responses (None without faults)."""
        if not self.faults:
            return None
        per = {f.wire: r for f, r in zip(self.faults, self.fault_responses, strict=True)}
        return FaultMonitor("auto", per)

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
            rng=int(me.get("seed", 1)),  # a whole number (checked at load)
        )
        model = Robot(g)
        object.__setattr__(self, "_controller_model", model)  # frozen dataclass: cache only
        return model

    def loads(self) -> tuple[Any, Any]:
        """(plant load, controller load): aerodynamic wrenches ``load(t, X, Xd)`` or None.

        The aero model (the scenario's data) is the plant robot's, loaded once per robot and
        file (:func:`wdpss_opt.planning.nlp.aero_model`); each call makes its own evaluator.
        """
        V = float(self.scenario.wind_speed)
        if V <= 0:
            return None, None
        from ..planning.nlp import aero_model

        aero = aero_model(self.plant, self.scenario.aero_data)
        fn = FastFunction(aero.casadi_function())
        scale = 1.0 + float(self.model_error.get("aero_rel", 0.0))

        def plant_load(t: float, X: np.ndarray, Xd: np.ndarray) -> np.ndarray:
            return fn(X, Xd, V)[0].copy()

        def ctrl_load(t: float, X: np.ndarray, Xd: np.ndarray) -> np.ndarray:
            return scale * fn(X, Xd, V)[0].copy()

        return plant_load, ctrl_load

    def replace(self, **changes: Any) -> TrackingSetup:
        return dataclasses.replace(self, **changes)


def _err(src: str, field: str, reason: str) -> ScenarioError:
    return ScenarioError(src, field, reason)


def _keys(src: str, where: str, table: Any, allowed: set[str]) -> dict:
    return Fields(src, ScenarioError).keys(where, table, allowed)


def _num(src: str, field: str, v: Any, lo: float | None = None, strict: bool = False) -> float:
    return Fields(src, ScenarioError).number(field, v, lo=lo, strict_lo=strict)


def _whole(src: str, field: str, v: Any) -> int:
    """A whole number >= 0 (a random seed): 1.7 or true is an error, not truncated."""
    if isinstance(v, bool) or not isinstance(v, int) or v < 0:
        raise _err(src, field, f"must be a whole number >= 0, got {v!r}")
    return v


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
        if not isinstance(c, str) or c not in CONTROLLERS:
            raise _err(
                src, "controllers", f"unknown controller {c!r} (valid: {', '.join(CONTROLLERS)})"
            )
    options = {}
    for name, entry in CONTROLLERS.items():
        options[name] = dict(_keys(src, name, data.get(name, {}), set(entry.options)))
    simd = _keys(src, "simulation", data.get("simulation", {}), _SIM)
    rate = _num(src, "simulation.rate_hz", simd.get("rate_hz", 1000.0), 0.0, strict=True)
    if not MIN_RATE <= rate <= MAX_RATE:
        raise _err(
            src,
            "simulation.rate_hz",
            f"must be within {MIN_RATE:g} .. {MAX_RATE:g} Hz, got {rate:g}",
        )
    sub = simd.get("substeps", 4)
    if isinstance(sub, bool) or not isinstance(sub, int) or not 1 <= sub <= MAX_SUBSTEPS:
        raise _err(
            src, "simulation.substeps", f"must be a whole number 1 .. {MAX_SUBSTEPS}, got {sub!r}"
        )
    dur = simd.get("duration")
    dur = None if dur is None else _num(src, "simulation.duration", dur, 0.0, strict=True)
    # the run must be computable: at least one, at most MAX_PERIODS control periods
    try:
        check_run(rate, reference.duration + 2.0 / rate if dur is None else dur, sub)
    except InputError as exc:
        field = "simulation.rate_hz" if dur is None else "simulation.duration"
        raise _err(src, field, str(exc).removeprefix("duration: ")) from None
    uni = simd.get("unilateral", True)
    if not isinstance(uni, bool):
        raise _err(src, "simulation.unilateral", "must be true or false")
    wires = Fields(src, ScenarioError).choice("simulation.wires", simd.get("wires", "rigid"), WIRES)
    if wires == "elastic":
        if not uni:
            raise _err(
                src, "simulation.unilateral", "elastic wires are unilateral springs (must be true)"
            )
        _check_elastic_substeps(src, sc.robot, reference, rate, int(sub))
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
        seed=_whole(src, "sensor.seed", sd.get("seed", 0)),
    )
    me = _keys(src, "model_error", data.get("model_error", {}), _MODEL_ERR)
    model_error = {}
    for k in _MODEL_ERR:
        if k == "seed" and k in me:
            model_error[k] = _whole(src, "model_error.seed", me[k])
        elif k in me:
            lo = 0.0 if k in ("attach_mm", "base_mm") else -0.99
            model_error[k] = _num(src, f"model_error.{k}", me[k], lo)
    run_time = reference.duration + 2.0 / rate if dur is None else dur
    faults, responses = _faults(src, data.get("fault"), sc.robot, run_time)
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
        wires=wires,
        sensor=sensor,
        model_error=model_error,
        data=data,
        faults=faults,
        fault_responses=responses,
    )
    for name in CONTROLLERS:  # fail now, not in the middle of a batch
        try:
            make_controller(name, options[name])
        except ControllerOptionError as exc:
            raise _err(src, f"{name}.{exc.option}", exc.reason) from None
        except InputError as exc:
            raise _err(src, name, str(exc)) from None
    return setup


def _faults(
    src: str, table: Any, robot: Robot, run_time: float
) -> tuple[tuple[WireFault, ...], tuple[str, ...]]:
    """``[fault]`` (one table) or ``[[fault]]`` (several): wire (1-based), time_s, kind,
    response; ScenarioError naming ``fault`` or ``fault[k].<field>`` and the reason."""
    if table is None:
        return (), ()
    many = isinstance(table, list)
    tables = table if many else [table]
    if not tables or not all(isinstance(t, dict) for t in tables):
        raise _err(src, "fault", "must be a table [fault] or tables [[fault]]")
    faults, responses, seen = [], [], set()
    n = robot.n_wires
    for k, t in enumerate(tables):
        where = f"fault[{k}]" if many else "fault"
        t = _keys(src, where, t, _FAULT)
        w = t.get("wire")
        if isinstance(w, bool) or not isinstance(w, int):
            raise _err(src, f"{where}.wire", f"must be a wire number 1 .. {n}, got {w!r}")
        if not 1 <= w <= n:
            raise _err(src, f"{where}.wire", f"wire {w} out of range: the rig has wires 1 .. {n}")
        if w in seen:
            raise _err(src, f"{where}.wire", f"wire {w} has a fault already (one per wire)")
        seen.add(w)
        if "time_s" not in t:
            raise _err(src, f"{where}.time_s", "missing: the time of the fault (s)")
        ts = _num(src, f"{where}.time_s", t["time_s"], 0.0)
        if ts >= run_time:
            raise _err(src, f"{where}.time_s", f"{ts:g} s is beyond the run ({run_time:g} s)")
        fields = Fields(src, ScenarioError)
        kind = fields.choice(f"{where}.kind", t.get("kind", "break"), FAULT_KINDS)
        resp = fields.choice(f"{where}.response", t.get("response", "auto"), RESPONSES)
        faults.append(WireFault(w - 1, float(ts), kind))
        responses.append(resp)
    return tuple(faults), tuple(responses)


def _check_elastic_substeps(src: str, robot: Robot, reference: Any, rate: float, sub: int) -> None:
    """The elastic plant's substep rule (:mod:`wdpss_opt.sim.elastic`) at the reference's start,
    wires at :func:`~wdpss_opt.tension.distribute`'s tensions: a ScenarioError naming
    ``simulation.substeps`` and the value needed when the step is too coarse."""
    from ..tension import distribute

    if np.any(robot.geometry.actuator_inertia <= 0):
        raise _err(src, "simulation.wires", "elastic wires need actuator inertia m_i > 0")
    X0 = np.asarray(reference.sample(0.0)[0], dtype=float)
    res = distribute(robot, X0)
    if not res.ok:  # the plant checks again at the start of each run
        return
    om = omega_max(robot, X0, res.tensions)["omega_max"]
    need = needed_substeps(om, 1.0 / rate)
    if need > MAX_SUBSTEPS:
        raise _err(
            src,
            "simulation.rate_hz",
            f"the elastic plant (omega_max {om:.4g} rad/s) needs {need} substeps at {rate:g} Hz, "
            f"more than {MAX_SUBSTEPS}; raise the rate",
        )
    if sub < need:
        raise _err(
            src,
            "simulation.substeps",
            f"the elastic plant needs at least {need} at {rate:g} Hz (RK4 step h with "
            f"h omega_max <= 0.5, omega_max = {om:.4g} rad/s at the start), got {sub}",
        )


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
    With faults in the file they are injected and a controller without a fault monitor gets
    one (:meth:`TrackingSetup.fault_monitor`).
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
        wires=setup.wires,
        progress=progress,
    )
    if setup.faults:
        kw["faults"] = list(setup.faults)
        if getattr(ctrl, "fault_monitor", None) is None:
            ctrl.fault_monitor = setup.fault_monitor()
    kw.update(overrides)
    return simulate(setup.plant, ctrl, setup.reference, T, **kw)
