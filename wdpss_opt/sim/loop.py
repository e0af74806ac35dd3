"""The closed loop: plant + sensor + controller at the control rate (:func:`simulate`)."""

from __future__ import annotations

import inspect
import math
import time
from typing import Any

import numpy as np

from ..errors import InputError
from ..model import Robot
from ..rotations import euler_angle_distance, euler_rates_np, euler_zyx_from_matrix
from ..signals import Controller, ControllerStatus, Load, Reference, as_load
from .elastic import ElasticPlant
from .events import contact_events
from .faults import WireFault, check_faults
from .plant import Plant
from .result import SimResult
from .sensor import Sensor, SensorModel

__all__ = [
    "MAX_PERIODS",
    "MAX_RATE",
    "MAX_SUBSTEPS",
    "MIN_RATE",
    "WIRES",
    "check_run",
    "check_wires",
    "simulate",
]

#: The plants a run may use: "rigid" (the default, :class:`~wdpss_opt.sim.plant.Plant`) or
#: "elastic" (:class:`~wdpss_opt.sim.elastic.ElasticPlant`).
WIRES = ("rigid", "elastic")

#: Longest run, in control periods: a run keeps about 500 bytes per period (1 GB at the limit).
MAX_PERIODS = 2_000_000
#: Fastest control rate (Hz): a 1 us period.
MAX_RATE = 1e6
#: Slowest control rate (Hz): RK4 over a longer period is meaningless at the rig's time scales
#: (its open loop diverges at up to 4 1/s).
MIN_RATE = 1.0
#: Most RK4 steps per control period (the period function is built with all of them unrolled).
MAX_SUBSTEPS = 100


def check_run(rate: Any, duration: Any = None, substeps: Any = 4) -> tuple[float, int, int]:
    """``(rate, periods, substeps)`` of a run that can be computed, else :class:`InputError`
    whose message starts with the argument at fault (``rate``, ``duration``, ``substeps``).

    ``rate`` (Hz) within MIN_RATE .. MAX_RATE; ``substeps`` a whole number within 1..MAX_SUBSTEPS;
    ``duration`` (s, None: not checked, 0 periods) positive and finite, giving 1..MAX_PERIODS
    control periods at that rate.
    """
    if isinstance(rate, bool) or not isinstance(rate, (int, float, np.number)):
        raise InputError(f"rate: must be a number (Hz), got {rate!r}")
    if not (MIN_RATE <= rate <= MAX_RATE):
        raise InputError(f"rate: must be within {MIN_RATE:g} .. {MAX_RATE:g} Hz, got {rate!r}")
    if (
        isinstance(substeps, bool)
        or not isinstance(substeps, (int, float, np.number))
        or not math.isfinite(substeps)
        or int(substeps) != substeps
        or not 1 <= substeps <= MAX_SUBSTEPS
    ):
        raise InputError(f"substeps: must be a whole number 1 .. {MAX_SUBSTEPS}, got {substeps!r}")
    if duration is None:
        return float(rate), 0, int(substeps)
    if isinstance(duration, bool) or not isinstance(duration, (int, float, np.number)):
        raise InputError(f"duration: must be a number (s), got {duration!r}")
    if not (duration > 0 and math.isfinite(duration)):
        raise InputError(f"duration: must be positive and finite (s), got {duration!r}")
    periods = duration * rate
    if periods > MAX_PERIODS:
        raise InputError(
            f"duration: {duration:g} s at {rate:g} Hz is {periods:.3g} control periods; "
            f"at most {MAX_PERIODS:g} can be simulated in one run"
        )
    if round(periods) < 1:
        raise InputError(f"duration: {duration:g} s at {rate:g} Hz is less than one control period")
    return float(rate), int(round(periods)), int(substeps)


def check_wires(wires: Any, unilateral: Any = True) -> str:
    """``wires`` if it names a plant of :data:`WIRES`, else :class:`InputError` starting with
    ``wires``; elastic wires are always unilateral (``unilateral=False`` is an error)."""
    if not isinstance(wires, str) or wires not in WIRES:
        raise InputError(f"wires: must be one of {', '.join(map(repr, WIRES))}, got {wires!r}")
    if wires == "elastic" and unilateral is not True:
        raise InputError("wires: elastic wires are unilateral springs (unilateral must be true)")
    return wires


def simulate(
    plant: Robot,
    controller: Controller,
    reference: Reference,
    duration: float | None = None,
    *,
    rate: float = 1000.0,
    substeps: int = 4,
    controller_model: Robot | None = None,
    sensor: SensorModel | None = None,
    load: Load | None = None,
    controller_load: Load | None = None,
    X0: np.ndarray | None = None,
    Xd0: np.ndarray | None = None,
    unilateral: bool = True,
    wires: str = "rigid",
    progress: Any = None,
    divergence: float = 0.5,
    clearances: bool = True,
    faults: list[WireFault] | tuple[WireFault, ...] | None = None,
) -> SimResult:
    """Run the closed loop: plant (Eq. 6, unilateral wires) + sensor + controller at ``rate`` Hz.

    Args:
        plant: the simulated rig.
        controller: an object with ``reset(model, reference, dt, load)`` and
            ``step(t, X, Xd) -> tau``; reset is called here with ``controller_model``.
        reference: ``duration`` and ``sample(t) -> (X, Xd, Xdd, tau_or_None)``.
        duration: seconds (default: the reference's duration).
        rate: control rate, Hz; tau is held constant over each period (zero-order hold).
        substeps: RK4 steps per control period.
        controller_model: the controller's rig (default: the plant itself, a perfect model).
        sensor: pose/rate noise and delay (default: perfect, no delay).
        load: external wrench on the plant ``load(t, X, Xd)`` (e.g. aerodynamics) at the true
            pose and its rate (Euler-angle rates) at the period start, held over the period; a
            two-argument ``load(t, X)`` is accepted (:func:`~wdpss_opt.signals.as_load`).
        controller_load: the load the controller believes in (default: ``load``).
        X0, Xd0: initial plant state (default: the reference at t = 0, at rest).
        unilateral: wires can only pull (default); False makes them rods (tests).
        wires: "rigid" (default: rigid wires, slack by complementarity,
            :class:`~wdpss_opt.sim.plant.Plant`) or "elastic" (unilateral spring-dampers,
            :class:`~wdpss_opt.sim.elastic.ElasticPlant`). The elastic plant starts with its
            wires stretched to the controller's first command (its drums then start in
            equilibrium with it; at rest on the reference with the plant's model that is a
            static equilibrium), or to :func:`~wdpss_opt.tension.distribute`'s tensions at
            the start pose when that command has a negative entry; ``substeps`` must obey
            its substep rule (:data:`~wdpss_opt.sim.elastic.H_OMEGA`), else InputError
            naming the substeps needed.
        progress: optional tqdm-like object with ``update(n)``.
        divergence: the run stops when the plant is this far (m, or rad of SO(3) error) from
            the reference, or its state is no longer finite; the result then ends there and
            ``result.diverged_at`` holds the time (None for a complete run),
            ``result.stop_reason`` why and ``result.final_status`` the controller's status at
            the step it stopped on (its row is not in the result).
        clearances: record the plant's smallest clearance in every period and the contacts
            (clearance below 0) after the run, batched (``result.clearance``,
            ``result.contacts``); False skips it.
        faults: wire faults (:class:`~wdpss_opt.sim.faults.WireFault`, wire 0-based) put into
            effect at the first period boundary at or after their time; recorded in
            ``result.faults`` with the time they took effect (``docs/tracking.md``, "A wire
            breaks").

    Wire measurements: a controller with a method ``observe_wires(t, tensions,
    drum_lengths)`` (unless its ``wants_wire_measurements`` is False) gets, before each
    ``step`` from the second period on, the load-cell tensions (N) at the period boundary under
    the previous command and the drum-encoder lengths (m), through the sensor model
    (:meth:`~wdpss_opt.sim.sensor.Sensor.measure_wires`). Controllers without it are not
    affected.

    Raises :class:`InputError` for a run that cannot be computed (:func:`check_run`).
    """
    T = reference.duration if duration is None else duration
    try:
        rate, K, substeps = check_run(rate, T, substeps)
        wires = check_wires(wires, unilateral)
        if isinstance(divergence, bool) or not (
            isinstance(divergence, (int, float, np.number)) and divergence > 0
        ):  # NaN too: a NaN limit would never stop a run
            raise InputError(f"divergence: must be > 0 (m, rad), got {divergence!r}")
    except InputError as exc:
        raise InputError(f"simulate: {exc}") from None
    T = float(T)
    try:
        fault_list = list(check_faults(faults, plant.n_wires, T))
    except InputError as exc:
        raise InputError(f"simulate: {exc}") from None
    dt = 1.0 / rate
    model = plant if controller_model is None else controller_model
    load = as_load(load)
    ctrl_load = load if controller_load is None else as_load(controller_load)
    if "until" in inspect.signature(controller.reset).parameters:  # the run's end, if it asks
        controller.reset(model, reference, dt, load=ctrl_load, until=T)
    else:
        controller.reset(model, reference, dt, load=ctrl_load)
    Xr0, Xdr0, _, _ = reference.sample(0.0)
    X_start = Xr0 if X0 is None else X0
    Xd_start = Xdr0 if Xd0 is None and X0 is None else Xd0
    pl: Plant | ElasticPlant
    if wires == "elastic":
        pl = ElasticPlant(plant, dt, substeps=substeps)
        pl.set_pose(X_start, Xd_start)
    else:
        pl = Plant(plant, dt, substeps=substeps, unilateral=unilateral)
        pl.set_state(X_start, Xd_start)
    sens = Sensor(sensor or SensorModel())
    n = plant.n_wires
    out = {
        k: np.zeros((K, w))
        for k, w in [
            ("X", 6),
            ("twist", 6),
            ("X_ref", 6),
            ("tau", n),
            ("tensions", n),
            ("lo", n),
            ("hi", n),
        ]
    }
    Rs = np.zeros((K, 3, 3))
    ctime = np.zeros(K)
    status = np.empty(K, dtype=object)
    zero = np.zeros(6)
    diverged_at = None
    stop = "complete"
    final_status = ControllerStatus.OK.value
    observe = getattr(controller, "observe_wires", None)
    applied: list[dict[str, Any]] = []
    tau_prev = w_prev = None
    for k in range(K):
        t = k * dt
        while fault_list and fault_list[0].time <= t + 1e-9 * dt:
            f = fault_list.pop(0)
            pl.apply_fault(f)
            applied.append({"wire": f.wire + 1, "kind": f.kind, "time": t, "requested": f.time})
        wants = observe is not None and getattr(controller, "wants_wire_measurements", True)
        if wants and tau_prev is not None:
            tw = (
                pl.tensions_now()
                if isinstance(pl, ElasticPlant)
                else pl.tensions_now(tau_prev, w_prev)
            )
            observe(t, *sens.measure_wires(tw, pl.x[18 : 18 + n]))
        p, R, v, om = pl.x[0:3].copy(), pl.R, pl.x[12:15].copy(), pl.x[15:18].copy()
        X_true = np.concatenate((p, euler_zyx_from_matrix(R)))
        Xm, Xdm = sens.measure(p, R, v, om)
        c0 = time.perf_counter()
        tau = np.asarray(controller.step(t, Xm, Xdm), dtype=float)
        ctime[k] = time.perf_counter() - c0
        st = ControllerStatus(getattr(controller, "status", ControllerStatus.OK))
        finite = bool(np.all(np.isfinite(tau)))
        if not finite and st is ControllerStatus.OK:  # a controller that did not say so
            st = ControllerStatus.NON_FINITE_OUTPUT
        status[k] = final_status = st.value
        w = zero if load is None else _plant_load(load, t, X_true, v, om)
        Xr = reference.sample(t)[0]
        if not finite:
            diverged_at, stop = t, f"controller output not finite ({st.value})"
            break
        if _diverged(X_true, R, Xr, divergence):
            diverged_at, stop = t, f"diverged: pose more than {divergence:g} from the reference"
            break
        if k == 0 and isinstance(pl, ElasticPlant):
            try:
                pl.stretch(tau if np.all(tau >= 0) else None)
            except InputError as exc:
                raise InputError(f"simulate: {exc}") from None
        try:
            tens, lo, hi = pl.step(tau, w)
        except np.linalg.LinAlgError:
            diverged_at, stop = t, "diverged: singular plant dynamics"
            break
        tau_prev, w_prev = tau, w
        out["X"][k], out["twist"][k] = X_true, np.concatenate((v, om))
        out["X_ref"][k] = Xr
        out["tau"][k], out["tensions"][k], out["lo"][k], out["hi"][k] = tau, tens, lo, hi
        Rs[k] = R
        if progress is not None and (k % 100 == 99 or k == K - 1):
            progress.update(100 if k % 100 == 99 else (k % 100) + 1)
    Kd = K if diverged_at is None else int(round(diverged_at * rate))
    clear, contacts = None, []
    if clearances and Kd:
        c = plant.clearances(out["X"][:Kd], minimum_only=True)
        clear = c.minimum
        bad = np.nonzero(clear < 0)[0]
        labels = [""] * Kd
        for i, label in zip(bad, c.closest_at(bad), strict=True):
            labels[i] = label
        contacts = contact_events(np.arange(Kd) * dt, clear, labels)
    return SimResult(
        clearance=clear,
        contacts=contacts,
        controller=getattr(controller, "name", type(controller).__name__),
        t=np.arange(Kd) * dt,
        X=out["X"][:Kd],
        R=Rs[:Kd],
        twist=out["twist"][:Kd],
        X_ref=out["X_ref"][:Kd],
        tau=out["tau"][:Kd],
        tensions=out["tensions"][:Kd],
        tension_lo=out["lo"][:Kd],
        tension_hi=out["hi"][:Kd],
        controller_time=ctime[:Kd],
        status=status[:Kd].astype(str),
        events=list(pl.events),
        negative_tension_steps=pl.negative_tension_steps,
        t_min=np.asarray(plant.tension_min),
        t_max=np.asarray(plant.tension_max),
        info={
            "rate": rate,
            "substeps": substeps,
            "unilateral": unilateral,
            "wires": wires,
            "nose_point": [float(v) for v in plant.geometry.attach[0]],
            **_elastic_info(pl),
            "duration": T,
            "diverged_at": diverged_at,
            "stop_reason": stop,
            "final_status": final_status,
            "faults": applied,
            "fault_log": [dict(e) for e in getattr(controller, "fault_log", [])],
        },
    )


def _elastic_info(pl: Plant | ElasticPlant) -> dict[str, Any]:
    if not isinstance(pl, ElasticPlant) or not pl.omega:
        return {}
    return {
        "omega_max": pl.omega["omega_max"],
        "wire_damping": [float(v) for v in pl.c],
        "initial_tensions": [float(v) for v in pl.initial_tensions],
    }


def _plant_load(load: Load, t: float, X: np.ndarray, v: np.ndarray, om: np.ndarray) -> np.ndarray:
    """The load on the plant at its true pose and pose rate (Euler-angle rates from omega)."""
    return np.asarray(load(t, X, np.concatenate((v, euler_rates_np(X[3:], om)))), dtype=float)


def _diverged(X: np.ndarray, R: np.ndarray, X_ref: np.ndarray, limit: float) -> bool:
    if not (np.all(np.isfinite(X)) and np.all(np.isfinite(R))):
        return True
    x, xr = X.tolist(), X_ref.tolist()  # six numbers: plain floats are ~20x faster than numpy
    if math.sqrt(sum((x[i] - xr[i]) ** 2 for i in range(3))) > limit:
        return True
    # X's angles are R's (euler_zyx_from_matrix): the bound, or the exact angle past it
    return euler_angle_distance(x[3:], xr[3:], limit) > limit
