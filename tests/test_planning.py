"""Planner proofs: plans re-simulated by an independent RK4, limits between nodes, minimum time,
stillness in holds, periodicity, infeasible requests named, files, warm starts, batches."""

from __future__ import annotations

import concurrent.futures as cf
import json
import math
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from wdpss_opt.cli import main as cli_main
from wdpss_opt.errors import InfeasibleError
from wdpss_opt.planning import Plan, Planner, max_frequency, plan, plan_many
from wdpss_opt.planning.nlp import NLP
from wdpss_opt.planning.problem import layout
from wdpss_opt.scenario import load_scenario

PROBLEMS = Path(__file__).resolve().parents[1] / "problems"


@pytest.fixture(scope="module")
def paper():
    return load_scenario(PROBLEMS / "sweep_paper.toml")


@pytest.fixture(scope="module")
def paper_plan(paper):
    return plan(paper)  # 100 intervals, degree 3 Radau, as shipped


def rk4_intervals(robot, p: Plan, sub: int = 10, w_ext=None):
    """Integrate every interval from the plan's state with its tau (batched over intervals)."""
    X, Xd = p.X[:-1].copy(), p.Xd[:-1].copy()
    h = np.diff(p.t)[:, None] / sub

    def f(X, Xd):
        w = None if w_ext is None else w_ext(X)
        return Xd, robot.forward_dynamics(X, Xd, p.tau, w)

    return _rk4(f, X, Xd, h, sub)


def _rk4(f, X, Xd, h, sub: int):
    """``sub`` classic RK4 steps of length h of (X, Xd)' = f(X, Xd) (independent of the toolkit)."""
    for _ in range(sub):
        k1 = f(X, Xd)
        k2 = f(X + h / 2 * k1[0], Xd + h / 2 * k1[1])
        k3 = f(X + h / 2 * k2[0], Xd + h / 2 * k2[1])
        k4 = f(X + h * k3[0], Xd + h * k3[1])
        X = X + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        Xd = Xd + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
    return X, Xd


def rk4_open_loop(robot, p: Plan, sub: int = 10, stop_deg: float = 5.0) -> np.ndarray:
    """Attitude error (deg) at each boundary of the whole sweep integrated open loop from the
    initial state (no reset), until it exceeds ``stop_deg`` (the open loop is unstable)."""
    X, Xd = p.X[0].copy(), p.Xd[0].copy()
    errs = [0.0]
    for k in range(p.K):
        h = (p.t[k + 1] - p.t[k]) / sub
        tau = p.tau[k]

        def f(X, Xd, tau=tau):
            return Xd, robot.forward_dynamics(X, Xd, tau)

        X, Xd = _rk4(f, X, Xd, h, sub)
        errs.append(float(np.degrees(np.abs(X[3:] - p.X[k + 1, 3:]).max())))
        if errs[-1] > stop_deg:
            break
    return np.array(errs)


def test_paper_plan_resimulated_interval_by_interval(paper, paper_plan, record_property):
    p = paper_plan
    assert p.stats["status"] == "Solve_Succeeded"
    assert p.duration == pytest.approx(paper.sweep.duration, abs=1e-9)
    X, _ = rk4_intervals(paper.robot, p)
    pos_err = np.abs(X[:, :3] - p.X[1:, :3]).max()
    att_err = np.degrees(np.abs(X[:, 3:] - p.X[1:, 3:]).max())
    assert pos_err < 1e-5
    assert att_err < 1e-3
    drift = rk4_open_loop(paper.robot, p)
    t_1deg = float(p.t[np.argmax(drift > 1.0)]) if drift.max() > 1.0 else p.duration
    record_property("open_loop_error_after_1s_deg", float(drift[np.searchsorted(p.t, 1.0)]))
    record_property("open_loop_time_to_1deg_s", t_1deg)
    print(
        f"interval error {pos_err:.2e} m {att_err:.2e} deg; open loop: "
        f"{drift[np.searchsorted(p.t, 1.0)]:.2e} deg after 1 s, 1 deg after {t_1deg:.2f} s "
        f"of {p.duration:.2f} s, {drift[-1]:.3g} deg at {p.t[len(drift) - 1]:.2f} s"
    )
    # open loop the interval errors accumulate and grow (the rig is open-loop unstable about
    # the sweep): early on the error is of the size of the interval errors, later it is not
    assert drift[1] <= 2 * att_err + 1e-12
    assert drift.max() > 10 * att_err


def test_paper_plan_meets_the_sweep(paper, paper_plan):
    p = paper_plan
    # at rest at both ends, on the reference within the tolerance at every boundary
    np.testing.assert_allclose(p.Xd[[0, -1]], 0.0, atol=1e-9)
    ref = paper.sweep.reference(p.t)
    assert np.abs(p.angle - ref).max() <= paper.sweep.tolerance + 1e-7
    # the dynamics hold at the collocation nodes: residual of Eq. 6 from the polynomials
    tn = p.t[:-1, None] + np.diff(p.t)[:, None] * np.array([0.155051, 0.644949, 0.999])
    X, Xd, Xdd, tau = p.sample(tn.ravel())
    r = paper.robot.residual(X, Xd, Xdd, tau)
    assert np.abs(r).max() < 1e-3  # N (off-node samples; nodes themselves are exact)
    # tensions and actuator forces within limits at the boundaries
    assert p.tensions.min() >= 1.0 - 1e-6 and p.tensions.max() <= 200.0 + 1e-6


def test_tensions_within_limits_between_nodes_when_a_limit_binds(paper):
    sc = paper.replace(
        {"limits.tension_max": 110.0, "objective.t_ref": 100.0, "sweep.tolerance_deg": 0.2}
    )
    p = plan(sc, intervals=40)
    assert p.tensions.max() == pytest.approx(110.0, abs=1e-4)  # the limit is active
    ts = np.linspace(0.0, p.duration, 40 * 50 + 1)
    X, Xd, Xdd, tau = p.sample(ts)
    t = paper.robot.tensions(X, Xd, tau)  # forward-dynamics tensions of the sampled motion
    assert t.max() <= 110.0 + 1e-3
    assert t.min() >= 1.0 - 1e-3


def test_minimum_time_is_no_slower_than_constant_rate(paper):
    # (effort and smoothness weights tiny: the time alone is minimised)
    p_min = plan(
        paper.replace(
            {
                "sweep.rate": None,
                "objective.time": 1.0,
                "objective.effort": 1e-7,
                "objective.smoothness": 1e-7,
            }
        ),
        intervals=30,
    )
    assert p_min.duration <= paper.sweep.duration
    # optimality: a limit must bind, else the sweep could go faster
    lim = paper.limits
    speed = p_min.stats["wire_speed_max"] >= lim.wire_speed_max - 1e-6
    tens = p_min.tensions.max() >= lim.tension_max.max() - 1e-3
    act = p_min.tau.max() >= lim.actuator_max.max() - 1e-3 or p_min.tau.min() <= 1e-3
    assert speed or tens or act


def test_dwell_is_still_during_every_hold():
    sc = load_scenario(PROBLEMS / "sweep_paper_dwell.toml").replace(
        {"sweep.angles_deg": [-45.0, -10.0, 30.0], "sweep.hold": [1.0, 1.5, 1.0]}
    )
    p = plan(sc)
    tol, still = sc.sweep.tolerance, sc.sweep.still_tolerance
    # phases: hold, move, hold, move, hold; hold intervals are 2 each, moves 12
    K = np.array([2, 12, 2, 12, 2])
    edges = np.concatenate([[0], np.cumsum(K)])
    for i, ang in zip((0, 2, 4), sc.sweep.angles, strict=True):
        t0, t1 = p.t[edges[i]], p.t[edges[i + 1]]
        assert t1 - t0 == pytest.approx(sc.sweep.hold[i // 2], abs=1e-9)
        ts = np.linspace(t0, t1, 101)
        X, Xd, _, _ = p.sample(ts)
        assert np.abs(Xd).max() <= still
        assert np.abs(X[:, 4] - ang).max() <= tol + 1e-7  # IPOPT relaxes bounds by 1e-8
    # re-simulated, the holds stay still too
    Xe, Xde = rk4_intervals(sc.robot, p)
    assert np.abs(Xde - p.Xd[1:]).max() < 1e-4


def test_oscillation_is_periodic_and_follows_the_sine():
    sc = load_scenario(PROBLEMS / "oscillation_pitch.toml")
    p = plan(sc)
    assert p.duration == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(p.X[0], p.X[-1], atol=1e-9)
    np.testing.assert_allclose(p.Xd[0], p.Xd[-1], atol=1e-9)
    ref = sc.sweep.reference(p.t)
    assert np.abs(p.angle - ref).max() <= sc.sweep.tolerance + 1e-7
    X, _ = rk4_intervals(sc.robot, p)
    assert np.degrees(np.abs(X[:, 3:] - p.X[1:, 3:]).max()) < 1e-3


def test_highest_oscillation_frequency_falls_with_amplitude():
    sc = load_scenario(PROBLEMS / "oscillation_pitch.toml").replace(
        {"collocation.intervals": 16, "sweep.tolerance_deg": 0.2}
    )
    res = max_frequency(sc, [5.0, 10.0], rel_tol=0.04, probe_iter=100)
    (a1, f1), (a2, f2) = res
    assert isinstance(f1, float) and isinstance(f2, float)  # both amplitudes bracketed
    assert f2 >= 1.0  # the 1 Hz scenario is feasible, so the limit is above it
    assert f1 > f2  # a larger amplitude at the same frequency needs more of the wires
    # it is a maximum: feasible at f_max, infeasible 5 % above (bracketed to 4 %)
    fixed = sc.replace({"sweep.amplitude_deg": 10.0})
    p = plan(fixed.replace({"sweep.frequency_hz": f2}))
    lim = sc.limits
    assert (
        p.tensions.max() >= lim.tension_max.max() - 1e-3
        or p.tau.max() >= lim.actuator_max.max() - 1e-3
        or p.stats["wire_speed_max"] >= lim.wire_speed_max - 1e-3
    )
    with pytest.raises(InfeasibleError):
        plan(fixed.replace({"sweep.frequency_hz": 1.05 * f2, "solver.max_iter": 100}))


def test_infeasible_requests_are_named(paper, capfd):
    with pytest.raises(InfeasibleError, match="attitude limit") as e1:
        plan(paper.replace({"sweep.end_deg": 95.0}), intervals=20)
    assert "95.00" in str(e1.value)
    with pytest.raises(InfeasibleError, match="static workspace") as e2:
        plan(paper.replace({"limits.tension_max": 5.0}), intervals=20)
    assert "start of the sweep" in str(e2.value)
    dwell = load_scenario(PROBLEMS / "sweep_paper_dwell.toml").replace(
        {
            "sweep.angles_deg": [-45.0, 45.0],
            "sweep.hold": 0.5,
            "sweep.move_time": 0.2,
            "objective.time": 0.0,
            "solver.max_iter": 150,  # proving infeasibility takes IPOPT hundreds of iterations
        }
    )
    with pytest.raises(InfeasibleError) as e3:
        plan(dwell)
    msg = str(e3.value)
    assert any(w in msg for w in ("wire speed limit", "tension limit", "actuator force limit"))
    assert "move" in msg and "t = " in msg
    out = capfd.readouterr()
    assert "Ipopt" not in out.out + out.err and "EXIT" not in out.out + out.err


def test_fast_oscillation_names_the_binding_limit():
    sc = load_scenario(PROBLEMS / "oscillation_pitch.toml").replace(
        {"sweep.frequency_hz": 8.0, "collocation.intervals": 24, "solver.max_iter": 100}
    )
    with pytest.raises(InfeasibleError, match="oscillation") as e:
        plan(sc)
    assert any(w in str(e.value) for w in ("wire speed", "tension", "actuator"))


def test_save_load_roundtrip(tmp_path, paper_plan):
    p = paper_plan
    for name in ("plan.npz", "plan.json"):
        path = p.save(tmp_path / name)
        q = Plan.load(path)
        for a in ("t", "X", "Xd", "tau", "tensions", "nodes"):
            np.testing.assert_allclose(getattr(q, a), getattr(p, a), rtol=0, atol=1e-12)
        assert q.geometry == p.geometry and Path(q.geometry).is_file()
        ts = np.linspace(0, p.duration, 37)
        for u, v in zip(q.sample(ts), p.sample(ts), strict=True):
            np.testing.assert_allclose(u, v, atol=1e-12)
    with np.load(tmp_path / "plan.npz") as z:  # readable without the toolkit
        assert str(z["geometry"]) == p.geometry
        assert z["tau"].shape == (p.K, 8) and z["X"].shape == (p.K + 1, 6)
    # the polynomials pass through the boundary states
    X, Xd, _, _ = p.sample(p.t)
    np.testing.assert_allclose(X, p.X, atol=1e-12)
    np.testing.assert_allclose(Xd, p.Xd, atol=1e-12)


def _tiny_plan():
    K, n, d = 2, 8, 3
    return Plan(
        t=np.array([0.0, 0.5, 1.0]),
        X=np.zeros((K + 1, 6)),
        Xd=np.zeros((K + 1, 6)),
        tau=np.full((K, n), 10.0),
        tensions=np.full((K + 1, n), 10.0),
        geometry=str(PROBLEMS / "wdpss8_paper.toml"),
        nodes=np.zeros((K, d + 1, 12)),
        degree=d,
        scheme="radau",
    )


def _json_edit(edit):
    def f(path):
        doc = json.loads(path.read_text())
        path.write_text(json.dumps(edit(doc)))

    return f


def _npz_edit(**changes):
    def f(path):
        with np.load(path) as z:
            arrays = {k: z[k] for k in z.files}
        arrays.update(changes)
        np.savez(path, **arrays)

    return f


BAD_PLANS = [
    ("json list", ".json", _json_edit(lambda d: [d]), "<top level>", "must be a table of arrays"),
    ("degree null", ".json", _json_edit(lambda d: d | {"degree": None}), "degree", "integer"),
    ("degree 12", ".json", _json_edit(lambda d: d | {"degree": 12}), "degree", "must be 1 to 9"),
    (
        "no tau",
        ".json",
        _json_edit(lambda d: {k: v for k, v in d.items() if k != "tau"}),
        "tau",
        "missing key",
    ),
    ("scheme", ".json", _json_edit(lambda d: d | {"scheme": 3}), "scheme", "must be a string"),
    (
        "nan time",
        ".json",
        _json_edit(lambda d: d | {"t": [0.0, float("nan"), 1.0]}),
        "t",
        "non-finite",
    ),
    ("times decrease", ".npz", _npz_edit(t=np.array([0.0, 0.7, 0.6])), "t", "increase strictly"),
    ("X shape", ".npz", _npz_edit(X=np.zeros((3, 5))), "X", "must have shape (3, 6)"),
    ("nodes shape", ".npz", _npz_edit(nodes=np.zeros((2, 3, 12))), "nodes", "(2, 4, 12)"),
    ("inf tau", ".npz", _npz_edit(tau=np.full((2, 8), np.inf)), "tau", "non-finite"),
    (
        "truncated npz",
        ".npz",
        lambda p: p.write_bytes(p.read_bytes()[:200]),
        "<file>",
        "not a plan file",
    ),
    (
        "truncated json",
        ".json",
        lambda p: p.write_text(p.read_text()[:50]),
        "<file>",
        "not a plan file",
    ),
]


@pytest.mark.parametrize(
    ("label", "suffix", "corrupt", "field", "reason"), BAD_PLANS, ids=[c[0] for c in BAD_PLANS]
)
def test_bad_plan_files_fail_at_load_naming_the_field(
    tmp_path, label, suffix, corrupt, field, reason
):
    from wdpss_opt.errors import PlanFileError

    path = _tiny_plan().save(tmp_path / f"plan{suffix}")
    assert Plan.load(path).K == 2  # the intact file loads
    corrupt(path)
    with pytest.raises(PlanFileError) as info:
        Plan.load(path)
    assert info.value.field == field and reason in info.value.reason, str(info.value)
    assert info.value.file == str(path)


def test_rejected_solver_options_are_solver_errors(paper):
    # options set in code skip the load-time probe: the planner names them instead of blaming a
    # tension limit (Invalid_Option from a linear solver that is not installed)
    import dataclasses

    from wdpss_opt.errors import SolverError
    from wdpss_opt.scenario import SolverOptions

    for options, words in (
        ({"linear_solver": "ma57"}, "Invalid_Option"),
        ({"foo_bar": 1}, "No such IPOPT option: foo_bar"),
    ):
        sc = dataclasses.replace(paper, solver=SolverOptions(options=options))
        with pytest.raises(SolverError) as info:
            Planner(sc, intervals=12).solve()  # 12: the longest steps the planner takes, 1 s
        assert words in str(info.value)


def test_actuator_limits_that_cannot_hold_the_rest_pose_are_named(paper):
    # 2 N of actuator force (just above tension_min) cannot hold the model still; it used to be
    # reported after the solve as a tension limit
    with pytest.raises(InfeasibleError) as info:
        plan(paper.replace({"limits.actuator_max": 2.0}), intervals=10)
    msg = str(info.value)
    assert msg.startswith("actuator force limit:") and "start of the sweep" in msg


def test_overlapping_ramps_plan_on_the_ramp_ramp_reference(paper):
    # 20 deg at 1e300 rad/s with the 1 s ramps: a 1 s ramp-ramp move (ZeroDivisionError before)
    sc = paper.replace({"sweep.start_deg": -10.0, "sweep.end_deg": 10.0, "sweep.rate": 1e300})
    assert sc.sweep.duration == 1.0
    p = plan(sc, intervals=40)
    assert p.duration == pytest.approx(1.0, abs=1e-12)
    ref = sc.sweep.reference(p.t)
    # within the band, up to IPOPT's bound relaxation (bound_relax_factor 1e-8)
    assert np.abs(p.angle - ref).max() <= sc.sweep.tolerance + 1e-8
    assert math.degrees(p.angle[0]) == pytest.approx(-10.0) and math.degrees(
        p.angle[-1]
    ) == pytest.approx(10.0)


def test_warm_resolve_matches_a_cold_solve(paper):
    sc = paper.replace({"sweep.tolerance_deg": 0.2})
    pl = Planner(sc, intervals=30)
    pl.solve()
    other = sc.replace({"sweep.rate": 0.17, "objective.t_ref": 90.0})
    warm = pl.solve(other, warm=True)
    cold = Planner(other, intervals=30).solve(other, warm=False)
    assert warm.stats["warm"] and not cold.stats["warm"]
    assert warm.stats["objective"] == pytest.approx(cold.stats["objective"], rel=1e-6)
    np.testing.assert_allclose(warm.tau, cold.tau, atol=1e-3)


def test_custom_derivatives_equal_casadi_ad():
    """The scattered per-interval Jacobian, gradient and Hessian equal CasADi's AD of the NLP."""
    sc = load_scenario(PROBLEMS / "sweep_paper_dwell.toml").replace(
        {
            "sweep.angles_deg": [0.0, 10.0],
            "collocation.move_intervals": 2,
            "collocation.hold_intervals": 1,
            "collocation.scheme": "legendre",
        }
    )
    osc = load_scenario(PROBLEMS / "oscillation_pitch.toml")
    sweep = load_scenario(PROBLEMS / "sweep_paper.toml")
    # the default form, and the lean one (substituted node accelerations, shared Radau ends,
    # wire-speed rows not repeated) on a fixed-duration Radau sweep and a periodic one
    for s, lean in ((sc, False), (osc, False), (osc, True), (sweep, True)):
        K = 3 if s.sweep.kind == "oscillation" else (4 if lean else None)
        nlp = NLP(s.robot, layout(s, K), compile=False, lean=lean)
        assert nlp.shared_end == lean
        x, p, g, f = (nlp.nlp[k] for k in ("x", "p", "g", "f"))
        rng = np.random.default_rng(1)
        xv = rng.normal(size=nlp.nx) * 0.1
        xv[nlp.itau] = 60.0
        xv[nlp.ih] = 0.1
        pv = rng.uniform(0.05, 0.2, size=nlp.np_)
        lg, lf = rng.normal(size=nlp.ng), 0.7
        J_ref = ca.Function("j", [x, p], [ca.jacobian(g, x)])(xv, pv)
        np.testing.assert_allclose(nlp.jac_g(xv, pv)[1].full(), J_ref.full(), atol=1e-10)
        G_ref = ca.Function("gr", [x, p], [ca.gradient(f, x)])(xv, pv)
        np.testing.assert_allclose(nlp.grad_f(xv, pv)[1].full(), G_ref.full(), atol=1e-10)
        L = lf * f + ca.dot(ca.MX(lg), g)
        H_ref = ca.Function("h", [x, p], [ca.triu(ca.hessian(L, x)[0])])(xv, pv)
        np.testing.assert_allclose(nlp.hess_lag(xv, pv, lf, lg).full(), H_ref.full(), atol=1e-9)


def test_wind_on_plan_obeys_the_aero_loaded_dynamics():
    from wdpss_opt.aero import AeroModel

    sc = load_scenario(PROBLEMS / "sweep_wind.toml").replace({"sweep.tolerance_deg": 0.2})
    p = plan(sc, intervals=40)
    aero = AeroModel.from_file(None)
    X, _ = rk4_intervals(sc.robot, p, w_ext=lambda X: aero.wrench(X, sc.wind_speed))
    err_on = np.degrees(np.abs(X[:, 3:] - p.X[1:, 3:]).max())
    # ignoring the wind breaks the dynamics: the wind-off integration of the same tau drifts
    X0, _ = rk4_intervals(sc.robot, p)
    err_off = np.degrees(np.abs(X0[:, 3:] - p.X[1:, 3:]).max())
    print(f"wind-on interval error {err_on:.2e} deg; integrated without the wind {err_off:.2e}")
    assert err_on < 0.05  # the tabulated (spline) coefficients are less smooth than gravity
    assert err_off > 10 * err_on
    off = plan(sc.replace({"wind_speed": 0.0}), intervals=40)
    # the wind changes the tensions by newtons (q S = 17.9 N per unit coefficient)
    assert np.abs(p.tensions - off.tensions).max() > 5.0


def test_plan_many_in_a_process_pool_matches_serial(paper):
    base = paper.replace({"sweep.tolerance_deg": 0.2, "collocation.intervals": 30})
    probs = [base, base.replace({"sweep.rate": 0.2}), base.replace({"limits.tension_max": 5.0})]
    serial = plan_many(probs, warm=False)
    with cf.ProcessPoolExecutor(max_workers=2) as ex:
        pooled = plan_many(probs, ex, warm=False)
    assert isinstance(serial[2], InfeasibleError) and isinstance(pooled[2], InfeasibleError)
    for a, b in zip(serial[:2], pooled[:2], strict=True):
        assert a.stats["objective"] == pytest.approx(b.stats["objective"], rel=1e-6)
    assert serial[1].duration == pytest.approx(math.pi / 2 / 0.2 + 1.0)


def test_cli_plan(tmp_path, capsys):
    out = tmp_path / "paper.npz"
    rc = cli_main(
        ["plan", str(PROBLEMS / "sweep_paper.toml"), "--intervals", "50", "--out", str(out)]
    )
    text = capsys.readouterr().out
    assert rc == 0
    assert "duration: 11.005 s" in text and "peak" in text and "solve" in text
    assert out.is_file() and (tmp_path / "paper.png").stat().st_size > 10_000
    assert Plan.load(out).K == 50
    rc = cli_main(
        [
            "plan",
            str(PROBLEMS / "sweep_paper.toml"),
            "--intervals",
            "20",
            "--wind",
            "-1",
            "--no-plot",
        ]
    )
    assert rc == 2 and "--wind" in capsys.readouterr().err


def test_docs_worked_example_runs(monkeypatch, capsys):
    import re

    root = Path(__file__).resolve().parents[1]
    monkeypatch.chdir(root)
    code = re.findall(
        r"```python\n(.*?)```", (root / "docs" / "planning.md").read_text(), flags=re.S
    )[0]
    exec(compile(code, "docs/planning.md", "exec"), {})
    out = capsys.readouterr().out
    assert "11.005 s" in out and "at 0.2 rad/s: 8.854 s" in out  # pi/2 / 0.2 + 1 s
