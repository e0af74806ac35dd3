"""The stage form of the collocation NLP (what fatrop needs; wdpss_opt.planning.nlp).

The stage form carries the previous interval's tau as state (``tp_k+1 = tau_k``) and penalises
``|tau_k - tp_k|^2`` in stage k. It must be the same problem as the plain NLP: the same objective
and constraints at corresponding points, derivatives equal to CasADi's own AD of its graph, the
same optimum under IPOPT, and fatrop must reach that optimum in a number of iterations like
IPOPT's (it needed 345 on the plain NLP, whose smoothness term couples neighbouring stages).
"""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from wdpss_opt.errors import InputError
from wdpss_opt.planning import Planner
from wdpss_opt.planning.nlp import NLP
from wdpss_opt.planning.problem import layout
from wdpss_opt.scenario import load_scenario

ROOT = Path(__file__).resolve().parent.parent
SWEEP = load_scenario(ROOT / "problems/sweep_paper.toml")


@pytest.fixture(scope="module")
def pair():
    lay = layout(SWEEP, 6)
    return NLP(SWEEP.robot, lay, stages=False), NLP(SWEEP.robot, lay, stages=True)


def _to_stage(plain: NLP, stage: NLP, x: np.ndarray) -> np.ndarray:
    xs = np.zeros(stage.nx)
    for name in ("iz", "itau", "iZ", "ia", "ih"):
        xs[getattr(stage, name)] = x[getattr(plain, name)]
    K = plain.K
    xs[stage.itp] = x[plain.itau[np.r_[0, np.arange(K)]]]  # tp_k = tau_k-1, tp_0 = tau_0
    return xs


def test_same_objective_and_constraints(pair):
    plain, stage = pair
    rng = np.random.default_rng(0)
    x = rng.uniform(-0.3, 0.3, plain.nx)
    x[plain.itau] = rng.uniform(20, 80, plain.itau.shape)
    p = np.r_[0.11, 0.0, np.full(plain.n, 50.0), 0.0, 1e-4, 1e-3]
    xs = _to_stage(plain, stage, x)
    fp, fs = (ca.Function("f", [n.nlp["x"], n.nlp["p"]], [n.nlp["f"], n.nlp["g"]]) for n in pair)
    f0, g0 = (np.asarray(v).ravel() for v in fp(x, p))
    f1, g1 = (np.asarray(v).ravel() for v in fs(xs, p))
    assert abs(f0[0] - f1[0]) <= 1e-12 * abs(f0[0])
    # the same tension, wire-speed and residual rows, named by the index maps of each form
    for name in ("ig_t", "ig_v"):
        np.testing.assert_array_equal(g1[getattr(stage, name)], g0[getattr(plain, name)])
    # the stage form adds the tp gap rows, which vanish at the mapped point (tp = shifted tau)
    assert not plain.shared_end and not stage.shared_end
    assert plain.ng == stage.ng - plain.K * plain.n
    np.testing.assert_array_equal(g1[stage.ig_tp.ravel()], 0.0)
    keep = np.ones(stage.ng, bool)
    keep[stage.ig_tp.ravel()] = False
    np.testing.assert_allclose(g1[keep], g0, rtol=0, atol=1e-9)


def test_custom_derivatives_equal_casadi_ad(pair):
    _, stage = pair
    rng = np.random.default_rng(1)
    x = rng.uniform(-0.3, 0.3, stage.nx)
    x[stage.itau] = rng.uniform(20, 80, stage.itau.shape)
    x[stage.itp] = rng.uniform(20, 80, stage.itp.shape)
    p = np.r_[0.11, 0.0, np.full(stage.n, 50.0), 0.0, 1e-4, 1e-3]
    lam = rng.standard_normal(stage.ng)
    X, P = stage.nlp["x"], stage.nlp["p"]
    f, g = stage.nlp["f"], stage.nlp["g"]
    lf, lg = ca.MX.sym("lf"), ca.MX.sym("lg", stage.ng)
    ad = ca.Function(
        "ad",
        [X, P, lf, lg],
        [ca.jacobian(g, X), ca.gradient(f, X), ca.triu(ca.hessian(lf * f + ca.dot(lg, g), X)[0])],
    )
    J_ad, gr_ad, H_ad = (np.asarray(ca.DM(v).full()) for v in ad(x, p, 0.7, lam))
    J = np.asarray(stage.jac_g(x, p)[1].full())
    gr = np.asarray(stage.grad_f(x, p)[1].full()).ravel()
    H = np.asarray(stage.hess_lag(x, p, 0.7, lam).full())
    np.testing.assert_allclose(J, J_ad, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(gr, gr_ad.ravel(), rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(H, H_ad, rtol=1e-9, atol=1e-9 * np.abs(H_ad).max())


def test_ipopt_same_optimum_in_both_forms():
    sc = SWEEP.replace({"solver.tol": 1e-8})
    a = Planner(sc, intervals=30).solve()
    stage = Planner(sc, intervals=30)
    stage.nlp = NLP(sc.robot, stage.layout, stages=True)
    b = stage.solve()
    assert abs(a.stats["objective"] - b.stats["objective"]) <= 1e-7 * a.stats["objective"]
    np.testing.assert_allclose(b.X, a.X, atol=1e-5)  # m and rad, at tol 1e-8
    np.testing.assert_allclose(b.tau, a.tau, atol=2e-3)  # N, of tensions about 50 N


def test_fatrop_reaches_the_ipopt_optimum():
    sc = SWEEP.replace({"solver.tol": 1e-6})
    ref = Planner(sc, intervals=30).solve()
    plan = Planner(sc, intervals=30, solver="fatrop").solve()
    assert plan.stats["iterations"] <= 3 * ref.stats["iterations"]  # 345 before the stage form
    rel = abs(plan.stats["objective"] - ref.stats["objective"]) / ref.stats["objective"]
    assert rel <= 1e-4
    np.testing.assert_allclose(plan.X, ref.X, atol=1e-3)
    assert plan.stats["tension_min"] >= np.min(sc.limits.tension_min) - 1e-6


def test_fatrop_refuses_shapes_without_stages():
    osc = load_scenario(ROOT / "problems/oscillation_pitch.toml")
    with pytest.raises(InputError, match="fatrop: only fixed-duration, non-periodic"):
        Planner(osc, intervals=8, solver="fatrop").solve()
