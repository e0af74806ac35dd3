"""Per-step controller time and simulation speed of the tracking loop (issue 5 benchmark).

Every controller runs the same closed loop: the paper's sweep on the paper rig at 1 kHz, from
t = 0.5 s (inside the acceleration ramp) for ``T`` = 3 s (quick run: from 0.1 s for 0.1 s), with
1 mm attachment errors in the controller's model and 0.05 deg / 0.1 mm pose noise, so that no
step is a trivial repeat of the previous one (warm starts must earn their keep). The time of
each ``controller.step`` call is measured inside the loop (``SimResult.controller_time``); rows
give its median, min and max over the steps. Baseline: the paper's PD law (Eq. 7, exact
minimum-norm null-space term).

Also: the plant alone (one control period: RK4, 4 substeps, slack checks) and the closed loop's
real-time factor (simulated seconds per wall second). Aims (issue 5): PD + OSQP <= 100 us per
step; MPC with H = 20 <= 2 ms per step, reported against the 1 ms a 1 kHz loop allows.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from benchmarks.common import machine, timeit
from wdpss_opt.control import make_controller
from wdpss_opt.sim import Plant
from wdpss_opt.studies import load_tracking
from wdpss_opt.studies import run as run_tracking

ROOT = Path(__file__).resolve().parents[1]
SETUP = ROOT / "problems" / "track_paper_robust.toml"


def _row(times: np.ndarray) -> dict:
    us = 1e6 * np.asarray(times)
    return {
        "median": float(np.median(us)),
        "min": float(us.min()),
        "max": float(us.max()),
        "repeats": int(us.size),
    }


def run(quick: bool = False) -> dict:
    setup = load_tracking(SETUP)
    # quick (CI: every row runs and fills): 100 timed steps from t = 0.1 s, still in the ramp
    T = 0.1 if quick else 3.0
    t_start = 0.1 if quick else 0.5
    cases = {
        "paper PD (Eq. 7, exact v)": ("paper-pd", {}),
        "PD + OSQP (TensionSolver)": ("pd-qp", {}),
        "PD + OSQP (plain osqp.OSQP wrapper)": ("pd-qp", {"backend": "osqp"}),
        "computed torque + OSQP": ("ctc", {}),
        "MPC H=10": ("mpc", {"horizon": 10}),
        "MPC H=20": ("mpc", {"horizon": 20}),
        "MPC H=40": ("mpc", {"horizon": 40}),
    }
    rows, extra = {}, {"reset_s": {}, "max_error_deg": {}, "degraded_steps": {}}
    for label, (name, opts) in cases.items():
        ctrl = make_controller(name, {**setup.options.get(name, {}), **opts})
        t0 = time.perf_counter()
        res = run_tracking(setup, ctrl, duration=t_start + T)
        wall = time.perf_counter() - t0
        k0 = int(t_start * setup.rate)
        rows[label] = _row(res.controller_time[k0:])
        extra["max_error_deg"][label] = float(np.degrees(np.abs(res.attack_error()).max()))
        extra["degraded_steps"][label] = int(res.failed_steps())
        extra["reset_s"][label] = float(wall - res.controller_time.sum() - 0.0)
    # plant alone and the closed loop's real-time factor
    plant = Plant(setup.plant, 1.0 / setup.rate, substeps=setup.substeps)
    X0, Xd0, _, _ = setup.reference.sample(t_start)
    plant.set_state(X0, Xd0)
    from wdpss_opt.tension import distribute

    tau = distribute(setup.plant, X0).tensions
    n_steps = 100 if quick else 1000
    stats = timeit(lambda: [plant.step(tau, np.zeros(6)) for _ in range(n_steps)], 3)
    rows["plant: one 1 ms period (RK4 x4)"] = {
        k: (v / n_steps * 1e6 if k != "repeats" else v) for k, v in stats.items()
    }
    t0 = time.perf_counter()
    run_tracking(setup, "ctc", duration=T)
    rtf = T / (time.perf_counter() - t0)
    base = rows["paper PD (Eq. 7, exact v)"]["median"]
    for r in rows.values():
        r["ratio_to_baseline"] = base / r["median"]
    pdqp = rows["PD + OSQP (TensionSolver)"]["median"]
    mpc20 = rows["MPC H=20"]["median"]
    extra["real_time_factor_ctc_loop"] = rtf
    extra["plant_real_time_factor"] = 1e3 / rows["plant: one 1 ms period (RK4 x4)"]["median"]
    extra["note"] = (
        "reset_s: wall time of the run outside the controller steps (plant, sensor, "
        "MPC linearisation along the whole reference at reset)"
    )
    return {
        "name": "control",
        "title": f"Tracking controllers, per step, paper sweep at 1 kHz ({T:g} s, noisy)",
        "machine": machine(),
        "unit": "us per step",
        "rows": rows,
        "baseline": "paper PD (Eq. 7, exact v)",
        "aims": {
            "PD + OSQP per step <= 100 us": {"target": 100.0, "value": pdqp, "met": pdqp <= 100},
            "MPC H=20 per step <= 2 ms": {"target": 2000.0, "value": mpc20, "met": mpc20 <= 2000},
            "MPC H=20 within the 1 ms period of a 1 kHz loop": {
                "target": 1000.0,
                "value": mpc20,
                "met": mpc20 <= 1000,
            },
            "closed loop (CTC) faster than real time": {
                "target": 1.0,
                "value": rtf,
                "met": rtf >= 1.0,
            },
        },
        "scaling": {
            "MPC horizon": {
                "x": [10, 20, 40],
                "y": [rows[f"MPC H={h}"]["median"] for h in (10, 20, 40)],
                "xlabel": "horizon H (steps of 1 ms)",
                "ylabel": "us per step",
            },
        },
        "extra": extra,
    }


if __name__ == "__main__":
    from benchmarks.suite import table

    res = run(quick=False)
    print(table({"machine": res["machine"], "benchmarks": {"control": res}}))
    for k, v in res["extra"].items():
        print(f"  {k}: {v}")
