"""rockit's formulation of the planning OCP (benchmarks/bench_planning.py) is the planner's OCP.

A second, independent transcription (rockit's DAE direct collocation, its own variables,
quadrature and grid bookkeeping, the reference band re-derived in CasADi) must reach the planner's
optimum on a small grid: the same objective to solver tolerance and the same trajectory. This is
what makes the benchmark's timing ratio a comparison on one problem.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("rockit", reason="rockit-meco (dev extra) is not installed")

from benchmarks.bench_planning import ROOT, RockitSweep, ramp_casadi  # noqa: E402
from wdpss_opt.planning import Planner  # noqa: E402
from wdpss_opt.planning.planner import _bounds  # noqa: E402
from wdpss_opt.planning.problem import guess_duration  # noqa: E402
from wdpss_opt.scenario import AXES, load_scenario  # noqa: E402

K = 6


@pytest.fixture(scope="module")
def small():
    """The paper sweep cut to -10..10 deg on 6 intervals (a few seconds for both), solved to
    full tolerance (no early stop at IPOPT's acceptable level)."""
    sc = load_scenario(ROOT / "problems" / "sweep_paper.toml").replace(
        {
            "sweep.start_deg": -10.0,
            "sweep.end_deg": 10.0,
            "sweep.tolerance_deg": 0.2,
            "solver.options": {"acceptable_iter": 0},
        }
    )
    pl = Planner(sc, intervals=K, compile=False)
    plan = pl.solve(warm=False)
    rk = RockitSweep(sc, K, expand=False)  # MX: the faster build on a grid this small
    rk.set_data(sc)
    rk.set_guess(pl)
    rk.solver(warm=False)
    return sc, pl, plan, rk, rk.solve()


def test_reference_band_matches_the_planners_bounds(small):
    sc, pl, _, rk, _ = small
    nlp, lay = pl.nlp, pl.layout
    data = _bounds(sc, lay, nlp, [guess_duration(p) for p in lay.phases])
    ax, T = AXES[sc.sweep.axis], sc.sweep.duration
    h = T / K
    t_z = h * np.arange(K)  # interval starts (z_0 is the rest pose: skip it)
    t_n = h * (np.arange(K)[:, None] + nlp.check_tau[None, 1 : nlp.d + 1])
    ref = np.vectorize(lambda t: float(ramp_casadi(t, *rk.angles, T, sc.sweep.ramp)))
    tol = sc.sweep.tolerance
    lo_box, hi_box = sc.limits.attitude_min[ax - 3], sc.limits.attitude_max[ax - 3]
    rest = np.concatenate([nlp.iz[0], nlp.iz[K]])  # the end poses (a Radau root may be one)
    for idx, t in ((nlp.iz[1:K, ax], t_z[1:]), (nlp.iZ[:, :, ax], t_n)):
        band = ~np.isin(idx, rest)
        assert band.sum() >= idx.size - 1
        idx, t = idx[band], t[band]
        np.testing.assert_allclose(data["lbx"][idx], np.maximum(ref(t) - tol, lo_box), atol=1e-12)
        np.testing.assert_allclose(data["ubx"][idx], np.minimum(ref(t) + tol, hi_box), atol=1e-12)


def test_rockit_reaches_the_planners_optimum(small):
    _, _, plan, _, res = small
    assert plan.stats["status"] == "Solve_Succeeded"
    assert res["status"] == "Solve_Succeeded"
    f = plan.stats["objective"]
    assert res["objective"] == pytest.approx(f, rel=1e-7)
    # the same trajectory: poses at the interval starts and the collocation roots, tensions
    np.testing.assert_allclose(res["X"], plan.X, atol=1e-6)
    np.testing.assert_allclose(res["X_nodes"], plan.nodes[:, 1:, :6], atol=1e-6)
    np.testing.assert_allclose(res["tensions"], plan.tensions, atol=1e-4)
    # and not trivially: the tension limits and the band shape the optimum
    assert plan.tensions.max() - plan.tensions.min() > 1.0
