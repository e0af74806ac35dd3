"""The amplitude-frequency envelope (planning.envelope): consistent with max_frequency, every
amplitude a bracket (its plan a real motion within the limits, 2 rel_tol above it no plan), the
binding limits at their bounds in an independent re-evaluation of the plan, typed errors."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from conftest import PROBLEMS
from test_planning import _rk4  # the independent RK4 of the planner proofs

from wdpss_opt.errors import InfeasibleError, InputError
from wdpss_opt.planning import Envelope, max_amplitude, max_frequency, plan, plot_envelope
from wdpss_opt.planning.batch import largest_feasible
from wdpss_opt.planning.envelope import BIND_TOL, margins
from wdpss_opt.scenario import load_scenario

A = 10.0  # deg: the amplitude whose highest frequency anchors the envelope
TOL = 0.08  # relative tolerance of both searches
ITER = 60  # IPOPT iterations per probe (feasible probes here take 15-30)


@pytest.fixture(scope="module")
def sc():
    # 12 intervals and a 0.2 deg band: a coarse but self-consistent version of the shipped case
    return load_scenario(PROBLEMS / "oscillation_pitch.toml").replace(
        {"collocation.intervals": 12, "sweep.tolerance_deg": 0.2}
    )


@pytest.fixture(scope="module")
def f_star(sc):
    ((_, f),) = max_frequency(sc, [A], rel_tol=TOL, probe_iter=ITER)
    return f


@pytest.fixture(scope="module")
def env(sc, f_star):
    return max_amplitude(
        sc,
        [f_star, (1.0 + TOL) * f_star],
        rel_tol=TOL,
        probe_iter=ITER,
        step=1.1,
        progress=False,
    )


def _old_max_frequency_search(feasible, f_lo: float, rel_tol: float) -> float:
    """max_frequency's search as it was written before largest_feasible was shared."""
    f_hi = 1.05 * f_lo
    for _ in range(20):
        if not feasible(f_hi):
            break
        f_lo, f_hi = f_hi, 1.05 * f_hi
    while f_hi - f_lo > rel_tol * f_lo:
        mid = 0.5 * (f_lo + f_hi)
        f_lo, f_hi = (mid, f_hi) if feasible(mid) else (f_lo, mid)
    return f_lo


@pytest.mark.parametrize("limit", [1.0004, 1.3, 2.2, 2.6533, 7.3, 3.0e3])
def test_the_shared_search_brackets_a_threshold(limit):
    calls: list[float] = []

    def feasible(x: float) -> bool:
        calls.append(x)
        return x <= limit

    # max_frequency's use (5 % steps from lo): the very probes of the loop it replaced
    got = largest_feasible(feasible, 1.0, 0.01)
    old_calls, calls[:] = list(calls), []
    assert got == (_old_max_frequency_search(feasible, 1.0, 0.01), False)
    assert calls == old_calls
    # the envelope's use: a guess above or below the threshold, 25 % steps, a cap
    for first in (0.5 * limit, 2.0 * limit, 40.0):
        x, capped = largest_feasible(feasible, 1.0, 0.02, step=1.25, cap=1e3, first=first)
        if limit >= 1e3:
            assert (x, capped) == (1e3, True)
        else:
            assert limit / 1.02 <= x <= limit and not capped  # within rel_tol below it


def test_envelope_agrees_with_max_frequency(env, f_star):
    a0, a1 = env.amplitudes_deg
    # A is feasible at f_star (max_frequency's last feasible probe), so the largest amplitude
    # there is at least A, to the envelope's bracket
    assert a0 >= A / (1.0 + TOL)
    # max_frequency found A infeasible within TOL above f_star: the envelope there is below A
    assert a1 < A
    assert a1 < a0  # and falls with frequency
    assert env.probes[0] >= 3 and env.probes[1] >= 3  # small amplitude, guess, bracket


def test_no_amplitude_where_the_smallest_fails(sc, f_star):
    # A cannot be held above f_star * (1 + TOL) (max_frequency's bracket), so not at 2 f_star
    e = max_amplitude(sc, [2.0 * f_star], amplitude_min_deg=A, probe_iter=ITER, progress=False)
    assert e.amplitudes_deg == (None,) and e.binding == (None,) and e.probes == (1,)  # no anchor
    assert "limit" in e.above[0] or "reference" in e.above[0]  # the planner's named constraint
    assert "| infeasible |" in e.table()


def _rk4_interval_error(robot, p) -> float:
    """Largest attitude error (deg) at the interval ends of the plan integrated interval by
    interval from its own states with its tau (classic RK4, 20 substeps)."""
    X, Xd, sub = p.X[:-1].copy(), p.Xd[:-1].copy(), 20
    h = np.diff(p.t)[:, None] / sub

    def f(X, Xd):
        return Xd, robot.forward_dynamics(X, Xd, p.tau)

    X, _ = _rk4(f, X, Xd, h, sub)
    return float(np.degrees(np.abs(X[:, 3:] - p.X[1:, 3:]).max()))


def _dense(sc, p, n: int = 20) -> dict[str, np.ndarray]:
    """Tensions (forward dynamics of the sampled motion), wire speeds (J(X) Xd) and positions
    on n samples per interval: the plan re-evaluated without the planner's own numbers."""
    ts = np.linspace(0.0, p.duration, p.K * n + 1)
    X, Xd, _, tau = p.sample(ts)
    t = sc.robot.tensions(X, Xd, tau)
    v = np.einsum("nij,nj->ni", sc.robot.length_jacobian(X), Xd)
    return {"t": t, "v": np.abs(v), "pos": X[:, :3], "angle": X[:, p.axis], "ts": ts}


def test_each_amplitude_is_feasible_and_2_tol_above_is_not(sc, env):
    lim = sc.limits
    for f, a, p in zip(env.frequencies_hz, env.amplitudes_deg, env.plans, strict=True):
        # feasible: the envelope's plan is a motion of the model (independent RK4) at that
        # frequency and amplitude, within the limits between the nodes too
        assert p.duration == pytest.approx(1.0 / f, rel=1e-12)
        assert _rk4_interval_error(sc.robot, p) < 1e-2
        d = _dense(sc, p)
        ref = sc.sweep.angles[0] + math.radians(a) * np.sin(2 * np.pi * f * d["ts"])
        assert np.degrees(np.abs(d["angle"] - ref).max()) < 0.2 + 0.05
        assert d["t"].max() <= lim.tension_max.max() + 1e-2
        assert d["t"].min() >= lim.tension_min.min() - 1e-2
        assert d["v"].max() <= lim.wire_speed_max + 1e-3
    # infeasible 2 rel_tol above: a cold start with the scenario's own objective finds no plan
    # within the probes' iteration budget
    f, a = env.frequencies_hz[1], env.amplitudes_deg[1]
    with pytest.raises(InfeasibleError):
        plan(
            sc.replace(
                {
                    "sweep.frequency_hz": f,
                    "sweep.amplitude_deg": a * (1.0 + 2.0 * TOL),
                    "solver.max_iter": ITER,
                }
            )
        )


def test_binding_limits_are_at_their_bounds(sc, env):
    lim = sc.limits
    t_lo, t_hi = lim.tension_min.max(), lim.tension_max.min()
    a_lo, a_hi = lim.actuator_min.max(), lim.actuator_max.min()
    for b, p in zip(env.binding, env.plans, strict=True):
        assert b  # the search stopped at a limit, not at a probe that ran out of iterations
        d = _dense(sc, p)
        box = lim.position_max - lim.position_min
        pos = min((d["pos"] - lim.position_min).min(), (lim.position_max - d["pos"]).min())
        indep = {
            "tension max": (t_hi - d["t"].max()) / (t_hi - t_lo),
            "tension min": (d["t"].min() - t_lo) / (t_hi - t_lo),
            "actuator max": (a_hi - p.tau.max()) / (a_hi - a_lo),
            "actuator min": (p.tau.min() - a_lo) / (a_hi - a_lo),
            "wire speed": 1.0 - d["v"].max() / lim.wire_speed_max,
            "position": pos / box.min(),
        }
        named = set(b.split(" + "))
        assert named <= set(indep)
        for k, m in indep.items():
            if k in named:  # at its bound (dense samples may pass a node's value by ~1e-4)
                assert m <= BIND_TOL + 1e-4, (k, m)
            else:
                assert m > BIND_TOL - 1e-3, (k, m)
        # a limit the scenario adds is judged too: the lowest mode's margin from robot.modes
        f_lo = float(sc.robot.modes(p.X, np.maximum(p.tensions, 0.0)).lowest_hz.min())
        m = margins(sc.replace({"limits.min_frequency_hz": 5.0}), p)
        assert m["lowest mode"] <= f_lo / 5.0 - 1.0 + 1e-9  # the check points include the ends
        assert m["lowest mode"] == pytest.approx(f_lo / 5.0 - 1.0, rel=0.05)
    assert "lowest mode" not in env.limits and "clearance" not in env.limits
    assert env.limits[-1] == "attitude limit"  # the search's cap: the attitude box (+/-89 deg)


def test_table_dict_and_figure_carry_the_numbers(env, tmp_path):
    doc = json.loads(json.dumps(env.to_dict()))
    assert doc["amplitudes_deg"] == list(env.amplitudes_deg)
    assert doc["binding"] == list(env.binding) and "plans" not in doc
    rebuilt = Envelope(**{k: tuple(v) if isinstance(v, list) else v for k, v in doc.items()})
    assert rebuilt == env  # every field but the plans survives JSON
    table = env.table()
    for a, b in zip(env.amplitudes_deg, env.binding, strict=True):
        assert f"| {a:.2f} | {b} |" in table
    out = plot_envelope([env], tmp_path / "envelope.png")
    assert out.stat().st_size > 10_000


@pytest.mark.parametrize(
    ("freqs", "kw", "match"),
    [
        ([], {}, "empty"),
        ([1.0, 0.0], {}, "> 0 Hz, got 0.0"),
        ([-2.0], {}, "> 0 Hz, got -2.0"),
        ([math.nan], {}, "finite"),
        ([math.inf], {}, "finite"),
        (["fast"], {}, "must be numbers"),
        ([1.0], {"rel_tol": 0.0}, "rel_tol"),
        ([1.0], {"amplitude_min_deg": 60.0}, "amplitude_min_deg"),
        ([1.0], {"amplitude_max_deg": -1.0}, "amplitude_max_deg"),
        ([1.0], {"probe_iter": 0}, "probe_iter"),
        ([1.0], {"step": 1.0}, "step"),
    ],
)
def test_bad_requests_are_typed_errors(sc, freqs, kw, match):
    with pytest.raises(InputError, match=match):
        max_amplitude(sc, freqs, progress=False, **kw)


def test_a_sweep_that_is_not_an_oscillation_is_refused():
    with pytest.raises(InputError, match="must be an oscillation, got sweep.kind = 'continuous'"):
        max_amplitude(PROBLEMS / "sweep_paper.toml", [1.0], progress=False)
    with pytest.raises(InputError, match="no envelopes"):
        plot_envelope([], "unused.png")
