"""Scale-out on Dask distributed (issue 16): Monte Carlo, workspace maps, batch planning and
identification runs through ``client.get_executor()`` of a LocalCluster with two worker
processes give the serial results (a run's wall-clock timing aside).

Everything that crosses to a worker pickles as data: tracking and scenario files as paths or
source dicts, robots as their geometry, plans as arrays. Every comparison is exact (==): each
computation is deterministic (seeded noise, the same NLP and start on every process, the same
chunks of poses), so a worker process must reproduce the serial bits.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import PROBLEMS

distributed = pytest.importorskip(
    "dask.distributed", reason="dask[distributed] not installed (pip install -e '.[dask]')"
)


@pytest.fixture(scope="module")
def executor():
    cluster = distributed.LocalCluster(
        n_workers=2,
        processes=True,
        threads_per_worker=1,
        dashboard_address=None,
        silence_logs=40,  # logging.ERROR
    )
    client = distributed.Client(cluster)
    try:
        yield client.get_executor()
    finally:
        client.close()
        cluster.close()


def test_monte_carlo_on_dask_equals_serial(executor, monkeypatch):
    from wdpss_opt.studies import campaigns, monte_carlo

    monkeypatch.setattr(campaigns, "CHUNK", 1)  # one task per case: both workers busy
    kw = dict(attach_mm=1.0, attitude_noise_deg=0.05, duration=0.05, progress=False)
    path = PROBLEMS / "track_paper.toml"
    serial = monte_carlo(path, "paper-pd", 2, **kw)
    on_dask = monte_carlo(path, "paper-pd", 2, executor=executor, **kw)
    timing = "controller_us_median"  # wall-clock time per step: the one entry that differs
    assert [{k: v for k, v in r.items() if k != timing} for r in on_dask] == [
        {k: v for k, v in r.items() if k != timing} for r in serial
    ]
    errors = [s["max_attack_error_deg"] for s in serial]
    assert errors[0] != errors[1]  # two different draws: the comparison can fail


def test_workspace_map_on_dask_equals_serial(executor, robot, monkeypatch):
    from wdpss_opt import workspace as ws

    monkeypatch.setattr(ws, "CHUNK", 21)  # 81 poses per map: 4 tasks
    kw = dict(map_points=9, sweeps=False, fault_tolerant=True, progress=False)
    serial = ws.analyse(robot, 28.8, **kw)
    on_dask = ws.analyse(robot, 28.8, executor=executor, **kw)
    for k, m in serial.maps.items():
        d = on_dask.maps[k]
        for f in ("feasible", "margin", "cond", "survives", "intact"):
            assert np.array_equal(getattr(d, f), getattr(m, f)), (k, f)
        assert 0 < m.survivable.sum() and not m.intact.all()


def test_batch_planning_on_dask_equals_serial(executor):
    from wdpss_opt.planning import plan_many
    from wdpss_opt.scenario import load_scenario

    base = load_scenario(PROBLEMS / "sweep_paper.toml").replace(
        {"sweep.tolerance_deg": 0.5, "collocation.intervals": 12}
    )
    probs = [base, base.replace({"sweep.rate": 0.2})]
    serial = plan_many(probs, warm=False)
    on_dask = plan_many(probs, executor, warm=False, chunksize=1)
    for a, b in zip(serial, on_dask, strict=True):
        assert b.stats["objective"] == a.stats["objective"]
        assert np.array_equal(b.tensions, a.tensions) and np.array_equal(b.X, a.X)
    assert serial[0].duration != serial[1].duration


def test_identification_on_dask_equals_serial(executor):
    from wdpss_opt.identify import Rig, load_test, monte_carlo, plan_oscillation

    test = load_test(PROBLEMS / "forced_oscillation_pitch.toml").replace(
        frequencies=(3.0,), cycles=1, discard_cycles=0.25, control_rate=200.0
    )
    plans = [plan_oscillation(test, 3.0, Rig(test))]
    serial = monte_carlo(test, [7], plans=plans, chunks=1)
    on_dask = monte_carlo(test, [7], plans=plans, chunks=1, executor=executor)
    assert on_dask.runs[0].to_dict() == serial.runs[0].to_dict()
    damping = serial.runs[0].combined[1]  # a real estimate, near the model's Cmq + Cmalphadot
    assert damping.estimate != damping.truth
    assert abs(damping.estimate - damping.truth) < 0.2 * abs(damping.truth)
