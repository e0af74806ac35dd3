"""The closed loop: plant + sensor + controller at the control rate (:func:`simulate`)."""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from ..errors import InputError
from ..model import Robot
from ..rotations import euler_zyx_from_matrix, rot_zyx_np, rotation_angle
from ..signals import Controller, ControllerStatus, Load, Reference
from .plant import Plant
from .result import SimResult
from .sensor import Sensor, SensorModel

__all__ = ["simulate"]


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
    progress: Any = None,
    divergence: float = 0.5,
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
        load: external wrench on the plant ``load(t, X)`` (e.g. aerodynamics), held over a period.
        controller_load: the load the controller believes in (default: ``load``).
        X0, Xd0: initial plant state (default: the reference at t = 0, at rest).
        unilateral: wires can only pull (default); False makes them rods (tests).
        progress: optional tqdm-like object with ``update(n)``.
        divergence: the run stops when the plant is this far (m, or rad of SO(3) error) from
            the reference, or its state is no longer finite; the result then ends there and
            ``result.diverged_at`` holds the time (None for a complete run).
    """
    if not (rate > 0 and math.isfinite(rate)):
        raise InputError(f"simulate: rate must be positive (Hz), got {rate}")
    dt = 1.0 / rate
    T = float(reference.duration if duration is None else duration)
    if not (T > 0 and math.isfinite(T)):
        raise InputError(f"simulate: duration must be positive, got {T}")
    K = int(round(T * rate))
    model = plant if controller_model is None else controller_model
    ctrl_load = load if controller_load is None else controller_load
    controller.reset(model, reference, dt, load=ctrl_load)
    pl = Plant(plant, dt, substeps=substeps, unilateral=unilateral)
    Xr0, Xdr0, _, _ = reference.sample(0.0)
    pl.set_state(Xr0 if X0 is None else X0, Xdr0 if Xd0 is None and X0 is None else Xd0)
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
    for k in range(K):
        t = k * dt
        p, R, v, om = pl.x[0:3].copy(), pl.R, pl.x[12:15].copy(), pl.x[15:18].copy()
        X_true = np.r_[p, euler_zyx_from_matrix(R)]
        Xm, Xdm = sens.measure(p, R, v, om)
        c0 = time.perf_counter()
        tau = np.asarray(controller.step(t, Xm, Xdm), dtype=float)
        ctime[k] = time.perf_counter() - c0
        status[k] = ControllerStatus(getattr(controller, "status", ControllerStatus.OK)).value
        w = zero if load is None else np.asarray(load(t, X_true), dtype=float)
        Xr = reference.sample(t)[0]
        if _diverged(X_true, R, Xr, divergence) or not np.all(np.isfinite(tau)):
            diverged_at = t
            break
        try:
            tens, lo, hi = pl.step(tau, w)
        except np.linalg.LinAlgError:
            diverged_at = t
            break
        out["X"][k], out["twist"][k] = X_true, np.r_[v, om]
        out["X_ref"][k] = Xr
        out["tau"][k], out["tensions"][k], out["lo"][k], out["hi"][k] = tau, tens, lo, hi
        Rs[k] = R
        if progress is not None and (k % 100 == 99 or k == K - 1):
            progress.update(100 if k % 100 == 99 else (k % 100) + 1)
    Kd = K if diverged_at is None else int(round(diverged_at * rate))
    return SimResult(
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
            "duration": T,
            "diverged_at": diverged_at,
        },
    )


def _diverged(X: np.ndarray, R: np.ndarray, X_ref: np.ndarray, limit: float) -> bool:
    if not (np.all(np.isfinite(X)) and np.all(np.isfinite(R))):
        return True
    if np.linalg.norm(X[:3] - X_ref[:3]) > limit:
        return True
    return float(rotation_angle(rot_zyx_np(X_ref[3:]).T @ R)) > limit
