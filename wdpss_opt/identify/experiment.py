"""The forced-oscillation test as a virtual experiment: plan, run wind-on and wind-off, reduce,
estimate (``docs/dynamic_testing.md``).

Per frequency ``f``:

1. Plan one periodic period of ``mean + A sin(2 pi f t)`` wind-on with the collocation planner
   (tensions and actuator forces within their limits; :func:`plan_oscillation`).
2. Repeat it for ``discard_cycles + cycles`` cycles as the tracking reference and run the
   closed loop (:func:`wdpss_opt.sim.simulate`, the test's controller from the registry, its
   own noisy pose sensor) wind-on, then the same reference wind-off (the tare).
3. Acquire the mid-period samples of the analysed cycles with load-cell and pose noise
   (:mod:`.acquisition`), reduce each run to the transfer from the angle to the moment
   coefficient (:mod:`.reduction`), subtract the tare and read the static slope and the damping
   sum off the in-phase and out-of-phase parts, with standard errors from the residuals.

Python use::

    from wdpss_opt.identify import identify, load_test

    test = load_test("problems/forced_oscillation_pitch.toml")
    result = identify(test)          # every frequency of the file
    print(result.format())
    result.save_json("pitch.json")

:func:`monte_carlo` repeats the whole test over seeds through any
``concurrent.futures.Executor``; the plans are made once here and the seeds go to the workers in
chunks, each of which builds its rig and controller once.

State: a :class:`Rig` (robot, aero model, controller, evaluators) belongs to the thread that
made it; :func:`identify` makes one unless given one.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable
from concurrent.futures import Executor
from pathlib import Path
from typing import Any

import numpy as np

from ..control.registry import make_controller
from ..errors import InputError
from ..evaluators import FastFunction
from ..model import Robot
from ..planning import Plan, plan, to_scenario
from ..planning.nlp import aero_model
from ..sim import SensorModel, simulate
from .acquisition import HOLD, HeldController, PeriodicReference, acquire
from .reduction import Reduced, fit_harmonics, in_out_of_phase, reduce_run
from .results import Estimate, FrequencyResult, Identification, MonteCarlo, combine
from .testfile import ForcedOscillationTest
from .truth import DERIVATIVES, damping_truth, flow_signs, static_truth

__all__ = ["Rig", "identify", "monte_carlo", "plan_oscillation", "run_frequency"]

#: Time limit of one plan (s, the scenario's ``[solver] max_time_s``) and its iteration limit.
PLAN_WALL_TIME = 300.0
PLAN_MAX_ITER = 500
#: Half-width of the band (m, deg) that holds the position and the other two angles at home in
#: the plan.
PIVOT_BAND = 1e-6
PIVOT_BAND_DEG = 1e-4


# ------------------------------------------------------------------------------ the rig
class Rig:
    """What the runs of one test share in one thread: the robot, the aero model (the planner's
    own, :func:`wdpss_opt.planning.nlp.aero_model`), the controller and the load evaluators.

    The controller and the evaluators belong to the thread that made the rig.
    """

    def __init__(self, test: ForcedOscillationTest, robot: Robot | None = None) -> None:
        self.test = test
        self.robot = Robot.from_file(test.geometry) if robot is None else robot
        self.robots = {str(Path(test.geometry).resolve()): self.robot}
        self.aero = aero_model(self.robot, test.aero_file)
        self.controller = HeldController(make_controller(test.controller, test.controller_options))
        self._fn = FastFunction(self.aero.casadi_function())

    def loads(self, wind: bool) -> tuple[Any, Any]:
        """(plant load, controller load): the aerodynamic wrench ``load(t, X, Xd)`` at the
        test's wind speed, or (None, None) wind-off.

        The plant's load is held over each control period at its value at the period start,
        like the command (:mod:`.acquisition`: the mid-period sample then sees no jump of the
        load either; its aerodynamic part belongs to the period start, and the reduction
        time-stamps it there). The controller evaluates the same model at its measured state.
        """
        if not wind:
            return None, None
        fn, V = self._fn, float(self.test.wind_speed)
        sim_rate = HOLD * self.test.control_rate
        held: dict[str, np.ndarray] = {}

        def ctrl_load(t: float, X: np.ndarray, Xd: np.ndarray) -> np.ndarray:
            return fn(X, Xd, V)[0].copy()

        def plant_load(t: float, X: np.ndarray, Xd: np.ndarray) -> np.ndarray:
            if round(t * sim_rate) % HOLD == 0 or "w" not in held:
                held["w"] = fn(X, Xd, V)[0].copy()
            return held["w"]

        return plant_load, ctrl_load


def _scenario(test: ForcedOscillationTest, frequency: float, home: np.ndarray) -> dict[str, Any]:
    """The planner scenario (a dict for :func:`wdpss_opt.planning.to_scenario`): the swept
    angle within ``tolerance`` of the sinusoid, everything else held at the home pose (within
    :data:`PIVOT_BAND`: a forced oscillation turns about a fixed axis; left free, the planner
    surges the model by 8 cm to save tension, which changes the flow)."""
    att = np.degrees(home[3:6])
    lo, hi = att - PIVOT_BAND_DEG, att + PIVOT_BAND_DEG
    k = test.index - 3
    lo[k], hi[k] = -89.0, 89.0
    return {
        "data": {
            "name": f"{test.name}: {frequency:g} Hz",
            "geometry": str(test.geometry),
            "wind_speed": float(test.wind_speed),
            "aero_data": str(test.aero_file),
            "sweep": {
                "kind": "oscillation",
                "axis": test.axis,
                "mean_deg": math.degrees(test.mean),
                "amplitude_deg": math.degrees(test.amplitude),
                "frequency_hz": float(frequency),
                "periods": 1,
                "tolerance_deg": math.degrees(test.tolerance),
            },
            "collocation": {"intervals": test.intervals},
            "limits": {
                "position_min": (home[:3] - PIVOT_BAND).tolist(),
                "position_max": (home[:3] + PIVOT_BAND).tolist(),
                "attitude_min_deg": lo.tolist(),
                "attitude_max_deg": hi.tolist(),
            },
            "solver": {"max_iter": PLAN_MAX_ITER, "max_time_s": PLAN_WALL_TIME},
        },
        "source": f"{test.source} ({frequency:g} Hz)",
        "base_dir": str(Path(test.source).parent),
    }


def plan_oscillation(test: ForcedOscillationTest, frequency: float, rig: Rig | None = None) -> Plan:
    """One periodic period of the test's oscillation at ``frequency`` Hz, planned wind-on
    (InfeasibleError naming the binding limit when the wires cannot do it)."""
    rig = Rig(test) if rig is None else rig
    return plan(to_scenario(_scenario(test, frequency, rig.robot.home), rig.robots))


# ------------------------------------------------------------------------------ one frequency
def _seeds(seed: int, index: int) -> list[int]:
    """Four independent seeds (controller sensor and acquisition, wind-on and tare)."""
    ss = np.random.SeedSequence([int(seed), int(index)])
    return [int(c.generate_state(1)[0]) for c in ss.spawn(4)]


def _run(
    rig: Rig, reference: PeriodicReference, wind: bool, sensor_seed: int, progress: Any
) -> Any:
    """One closed-loop run: the simulator at twice the control rate, the controller with its
    own noisy pose sensor (:class:`~.acquisition.HeldController`)."""
    t = rig.test
    plant_load, ctrl_load = rig.loads(wind)
    rig.controller.sensor_model = SensorModel(
        position_noise=t.position_noise, attitude_noise=t.attitude_noise, seed=sensor_seed
    )
    return simulate(
        rig.robot,
        rig.controller,
        reference,
        reference.duration + 1.0 / (HOLD * t.control_rate),
        rate=HOLD * t.control_rate,
        substeps=t.substeps,
        load=plant_load,
        controller_load=ctrl_load,
        clearances=False,
        progress=progress,
    )


def _reduce(rig: Rig, res: Any, frequency: float, daq_seed: int) -> tuple[Reduced, Any]:
    t = rig.test
    start = t.discard_cycles / frequency
    rec = acquire(
        res,
        start,
        start + t.cycles / frequency,
        np.random.default_rng(daq_seed),
        t.tension_noise,
        t.position_noise,
        t.attitude_noise,
    )
    red = reduce_run(
        rig.robot,
        rig.aero,
        rec.t,
        rec.X,
        rec.tensions,
        frequency=frequency,
        harmonics=t.harmonics,
        axis=t.axis,
        wind_speed=t.wind_speed,
        load_delay=0.5 / t.control_rate,
    )
    return red, rec


def run_frequency(
    rig: Rig, plan_: Plan, frequency: float, seed: int, index: int = 0, progress: Any = None
) -> FrequencyResult:
    """The wind-on run and its tare at one frequency, reduced to the two estimates
    (``index``: the frequency's place in the test, which picks its noise streams)."""
    t = rig.test
    ref = PeriodicReference(plan_, t.discard_cycles + t.cycles, t.harmonics)
    s_ctrl_on, s_ctrl_off, s_daq_on, s_daq_off = _seeds(seed, index)
    on, rec = _reduce(rig, _run(rig, ref, True, s_ctrl_on, progress), frequency, s_daq_on)
    tare = None
    if t.tare:
        tare, _ = _reduce(rig, _run(rig, ref, False, s_ctrl_off, progress), frequency, s_daq_off)
    length = rig.aero.chord if t.axis == "pitch" else rig.aero.span
    K, cov, dof = in_out_of_phase(on, tare, 2 * math.pi * frequency, length / (2 * t.wind_speed))
    X0, A, signs, truths = _truths(rig, rec.t, rec.X_true, frequency)
    static, damping = (
        Estimate(
            name,
            float(K[j] / signs[j]),
            float(math.sqrt(cov[j, j]) / abs(signs[j])),
            truths[j]["describing"],
            truths[j]["local"],
            dof,
        )
        for j, name in enumerate(DERIVATIVES[t.axis][:2])
    )
    return FrequencyResult(
        frequency, float(X0[t.index]), A, static, damping, on, tare, dict(plan_.stats)
    )


def _truths(rig: Rig, t: np.ndarray, X_true: np.ndarray, frequency: float) -> tuple:
    """The actual motion (mean pose, amplitude: the noise-free poses' fit), the flow signs and
    the two truths (:mod:`.truth`) at it."""
    test = rig.test
    fit = fit_harmonics(t, X_true, frequency, test.harmonics)
    X0, A = fit.coef[0].copy(), fit.amplitude(test.index)
    signs = flow_signs(rig.aero, X0, test.index, test.axis, test.wind_speed)
    truths = (
        static_truth(rig.aero, X0, test.index, test.axis, A, test.wind_speed),
        damping_truth(rig.aero, X0, test.index, test.axis, A),
    )
    return X0, A, signs, truths


# ------------------------------------------------------------------------------ the test
def _progress(total: int, enabled: bool, desc: str) -> Any:
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, disable=not enabled, leave=False, unit="step")


def _steps(test: ForcedOscillationTest) -> int:
    runs = 2 if test.tare else 1
    return sum(
        runs * round((test.discard_cycles + test.cycles) / f * HOLD * test.control_rate) + 1
        for f in test.frequencies
    )


def identify(
    test: ForcedOscillationTest,
    *,
    seed: int | None = None,
    plans: list[Plan] | None = None,
    rig: Rig | None = None,
    progress: bool = False,
) -> Identification:
    """Run the test at every frequency (``seed``: default the test's) and identify.

    ``plans`` (one per frequency) skips the planning; ``rig`` reuses a :class:`Rig` of this
    thread; ``progress`` shows a tqdm bar over the simulated steps.
    """
    rig = Rig(test) if rig is None else rig
    if rig.test is not test:
        rig = _rebind(rig, test)
    seed = test.seed if seed is None else int(seed)
    if plans is not None and len(plans) != len(test.frequencies):
        raise InputError(f"identify: {len(plans)} plans for {len(test.frequencies)} frequencies")
    bar = _progress(_steps(test), progress, f"identify {test.axis}")
    results = []
    try:
        for i, f in enumerate(test.frequencies):
            p = plan_oscillation(test, f, rig) if plans is None else plans[i]
            results.append(run_frequency(rig, p, f, seed, i, bar))
    finally:
        bar.close()
    combined = (combine([r.static for r in results]), combine([r.damping for r in results]))
    return Identification(test, seed, tuple(results), combined)


def _rebind(rig: Rig, test: ForcedOscillationTest) -> Rig:
    """``rig`` for a variant of its test: the same robot when the geometry file is the same
    (the aero model and the controller are rebuilt when they differ)."""
    if Path(test.geometry) != Path(rig.test.geometry):
        return Rig(test)
    if test.aero_file != rig.test.aero_file:
        return Rig(test, robot=rig.robot)
    same_ctrl = (test.controller, test.controller_options) == (
        rig.test.controller,
        rig.test.controller_options,
    )
    new = Rig.__new__(Rig)
    new.__dict__.update(rig.__dict__)
    new.test = test
    if not same_ctrl:
        new.controller = HeldController(make_controller(test.controller, test.controller_options))
    return new


def _mc_chunk(test: ForcedOscillationTest, plans: list[Plan], seeds: list[int]) -> list:
    """Worker: the seeds of one chunk on one rig (robot and controller built once)."""
    rig = Rig(test)
    return [identify(test, seed=s, plans=plans, rig=rig) for s in seeds]


def monte_carlo(
    test: ForcedOscillationTest,
    seeds: Iterable[int],
    *,
    executor: Executor | None = None,
    chunks: int | None = None,
    plans: list[Plan] | None = None,
    progress: bool = False,
) -> MonteCarlo:
    """The test repeated for every seed of ``seeds`` (new sensor and acquisition noise, own
    tare each), through any ``concurrent.futures.Executor`` (None: in this process).

    The plans are made here once per frequency (or given: ``plans``, one per frequency); the
    seeds are cut into ``chunks`` consecutive chunks (default: the number of CPUs), one task
    each, so every worker builds its rig and controller once per chunk.
    """
    seeds = [int(s) for s in seeds]
    if not seeds:
        raise InputError("monte_carlo: no seeds")
    if plans is None:
        rig = Rig(test)
        plans = [plan_oscillation(test, f, rig) for f in test.frequencies]
    elif len(plans) != len(test.frequencies):
        raise InputError(f"monte_carlo: {len(plans)} plans for {len(test.frequencies)} frequencies")
    n = max(1, min(len(seeds), chunks or os.cpu_count() or 1))
    parts = [list(c) for c in np.array_split(np.array(seeds), n) if len(c)]
    from tqdm import tqdm

    bar = tqdm(total=len(seeds), desc="monte carlo", disable=not progress, leave=False)
    out: list = []
    try:
        if executor is None:
            for part in parts:
                out.extend(_mc_chunk(test, plans, [int(s) for s in part]))
                bar.update(len(part))
        else:
            futs = [executor.submit(_mc_chunk, test, plans, [int(s) for s in p]) for p in parts]
            for fut, part in zip(futs, parts, strict=True):
                out.extend(fut.result())
                bar.update(len(part))
    finally:
        bar.close()
    return MonteCarlo(tuple(seeds), tuple(out))
