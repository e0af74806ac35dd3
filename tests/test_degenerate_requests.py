"""Requests that cannot work fail fast, typed, naming the file and the field (issue 16).

Every case runs through the public ``plan()`` with the NLP build replaced by a function that
fails the test: an error raised before it proves the request was refused without building (let
alone solving) the NLP. The numbers in the messages are checked against values computed here
independently (closed-form durations and step counts, the wire-rate function of the model).
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from wdpss_opt.errors import InfeasibleError, InputError, ScenarioError, WdpssError
from wdpss_opt.planning import diagnose, plan
from wdpss_opt.planning import planner as planner_module
from wdpss_opt.scenario import scenario_from_dict, with_overrides

PROBLEMS = Path(__file__).resolve().parents[1] / "problems"
PAPER = tomllib.loads((PROBLEMS / "sweep_paper.toml").read_text())
SOURCE = "degenerate.toml"


class NLPReached(AssertionError):
    """The request got as far as building the NLP."""


@pytest.fixture
def no_nlp(monkeypatch):
    """Building the NLP fails the test (the pre-checks must refuse first)."""

    def refuse(*args, **kwargs):
        raise NLPReached("the NLP was built: the request was not refused before solving")

    monkeypatch.setattr(planner_module, "nlp_for", refuse)


@pytest.fixture(scope="module")
def robots():
    return {}  # one Robot for every case (resolved geometry path -> Robot)


def _data(**edits) -> dict:
    """The paper sweep with dotted-key edits (None removes a key)."""
    return with_overrides(PAPER, edits)


def _plan(robots, **edits):
    return plan(scenario_from_dict(_data(**edits), SOURCE, PROBLEMS, robots=robots))


def _duration(rate: float, ramp: float = 1.0, span_deg: float = 90.0) -> float:
    return math.radians(span_deg) / rate + ramp


# (case, edits, error type, field named, words in the message)
CASES = [
    (
        "rate 1e-3 rad/s over 90 deg: 15.7 s steps on 100 intervals",
        {"sweep.rate": 1e-3},
        ScenarioError,
        "sweep.rate",
        # steps of at most 1 s: ceil(T / 1 s) intervals
        f"intervals = {math.ceil(_duration(1e-3))} or more",
    ),
    (
        "a 10 000 s sweep",
        {"sweep.rate": math.radians(90.0) / 9999.0},
        ScenarioError,
        "sweep.rate",
        "intervals = 10000 or more",  # 1 s steps
    ),
    (
        "ramp 0: a jump from rest to the cruise rate",
        {"sweep.ramp": 0.0},
        ScenarioError,
        "sweep.ramp",
        "infinite acceleration",
    ),
    (
        "ramp 1e-9 s: the jump of ramp 0 by another name",
        {"sweep.ramp": 1e-9},
        ScenarioError,
        "sweep.rate",
        "(or sweep.ramp >= 0.05 s on these 100 intervals)",
    ),
    (
        "tension limits inverted",
        {"limits.tension_min": 100.0, "limits.tension_max": 50.0},
        ScenarioError,
        "limits.tension_max",
        "must exceed the minimum",
    ),
    (
        "tension limits equal",
        {"limits.tension_min": 50.0, "limits.tension_max": 50.0},
        ScenarioError,
        "limits.tension_max",
        "must exceed the minimum",
    ),
    (
        "a 100 000 s sweep: more intervals than the planner accepts",
        {"sweep.rate": math.radians(90.0) / 99_999.0},
        ScenarioError,
        "sweep.rate",
        "100000 intervals, more than the 10000 the planner accepts",
    ),
    (
        "sweep range 0",
        {"sweep.end_deg": -45.0},
        ScenarioError,
        "sweep.end_deg",
        "must differ from start_deg",
    ),
    (
        "1-interval grid",
        {"collocation.intervals": 1},
        ScenarioError,
        "collocation.intervals",
        ">= 2",
    ),
    (
        "100 000 intervals",
        {"collocation.intervals": 100_000},
        ScenarioError,
        "collocation.intervals",
        "must be <= 10000",
    ),
    ("band 0", {"sweep.tolerance_deg": 0.0}, ScenarioError, "sweep.tolerance_deg", "must be > 0"),
    ("solver tolerance 0", {"solver.tol": 0.0}, ScenarioError, "solver.tol", "must be > 0"),
    ("band 1e300 deg", {"sweep.tolerance_deg": 1e300}, ScenarioError, "sweep.tolerance_deg", "<="),
    (
        "effort weight 1e300 (hung IPOPT in its first iteration)",
        {"objective.effort": 1e300},
        ScenarioError,
        "objective.effort",
        "must be <= 1e+06",
    ),
    (
        "tension limit 1e300 N",
        {"limits.tension_max": 1e300},
        ScenarioError,
        "limits.tension_max",
        "within +/-100000 N",
    ),
    ("time limit 0", {"solver.max_time_s": 0.0}, ScenarioError, "solver.max_time_s", "> 0"),
    ("time limit 1e300", {"solver.max_time_s": 1e300}, ScenarioError, "solver.max_time_s", "<="),
    (
        "wire speed limit 1e-9 m/s",
        {"limits.wire_speed_max": 1e-9},
        InfeasibleError,
        "limits.wire_speed_max",
        "wire speed limit: following the reference",
    ),
]


@pytest.mark.parametrize(
    "edits, error, field, words", [c[1:] for c in CASES], ids=[c[0] for c in CASES]
)
def test_degenerate_request_is_refused_before_the_nlp(no_nlp, robots, edits, error, field, words):
    with pytest.raises(error) as info:
        _plan(robots, **edits)
    msg = str(info.value)
    assert SOURCE in msg and field in msg and words in msg, msg
    if isinstance(info.value, ScenarioError):
        assert info.value.field == field


@pytest.mark.parametrize("intervals", [100_000, 1, 0, 2.5, True])
def test_intervals_argument_is_bounded(no_nlp, robots, intervals):
    sc = scenario_from_dict(_data(), SOURCE, PROBLEMS, robots=robots)
    with pytest.raises(InputError, match=r"intervals: must be an integer 2 \.\. 10000"):
        plan(sc, intervals=intervals)


def test_slow_sweep_with_the_intervals_it_asks_for_gets_past_the_checks(no_nlp, robots):
    # the count the refusal names is enough: with it the request reaches the NLP build
    need = math.ceil(_duration(0.01, ramp=2.5) / 1.0)  # 1 s steps
    with pytest.raises(ScenarioError, match=f"intervals = {need} or more"):
        _plan(robots, **{"sweep.rate": 0.01, "sweep.ramp": 2.5})
    with pytest.raises(NLPReached):
        _plan(robots, **{"sweep.rate": 0.01, "sweep.ramp": 2.5, "collocation.intervals": need})
    with pytest.raises(ScenarioError, match="longer than the planner's longest step"):
        _plan(robots, **{"sweep.rate": 0.01, "sweep.ramp": 2.5, "collocation.intervals": need - 1})


def test_intervals_override_is_checked_as_the_file_would_be(no_nlp, robots):
    sc = scenario_from_dict(_data(**{"sweep.rate": 1e-3}), SOURCE, PROBLEMS, robots=robots)
    with pytest.raises(ScenarioError, match=r"intervals \(overriding collocation.intervals\) = 50"):
        plan(sc, intervals=50)
    with pytest.raises(NLPReached):  # enough intervals: only the grid the caller gives counts
        plan(sc, intervals=math.ceil(_duration(1e-3)))


def test_wire_speed_needed_is_a_lower_bound_on_the_model_wire_rates(robots):
    """The speed the check names is at most what the pure rotation at that pose needs (the
    model's own ``wire_rates`` function, not the Jacobian the check uses) and at least the
    largest wire's share the other rates can cancel: the LP's bound checked both ways."""
    sc = scenario_from_dict(
        _data(**{"limits.wire_speed_max": 1e-9}), SOURCE, PROBLEMS, robots=robots
    )
    t, angle, rate = diagnose.reference_motion(sc)
    k = int(np.argmax(np.abs(rate)))
    X = sc.robot.home.copy()
    X[4] = angle[k]
    Xd = np.zeros(6)
    Xd[4] = rate[k]
    pure = np.abs(np.asarray(sc.robot.functions["wire_rates"](X, Xd, np.zeros(6))[0])).max()
    J = sc.robot.length_jacobian(X)
    need, wire = diagnose.least_peak_speed(J, 4, float(rate[k]))
    assert 0 < need <= pure + 1e-12
    # optimality: no random rates of the other coordinates do better than the LP
    rng = np.random.default_rng(1)
    for _ in range(200):
        v = Xd.copy()
        v[[0, 1, 2, 3, 5]] = rng.normal(0, 0.05, 5)
        assert np.abs(J @ v).max() >= need - 1e-9
    with pytest.raises(InfeasibleError, match=f"at {need:.4g} m/s or more"):
        diagnose.check_wire_speed(sc)


def test_least_peak_speed_on_hand_made_jacobians():
    # two wires l1 = w + v, l2 = w - v: the best v is 0 and the peak is |w|
    J = np.zeros((2, 6))
    J[:, 4] = 1.0
    J[0, 0], J[1, 0] = 1.0, -1.0
    assert diagnose.least_peak_speed(J, 4, 0.3)[0] == pytest.approx(0.3, abs=1e-9)
    # one wire l1 = w + v: a translation cancels it exactly
    J1 = np.zeros((1, 6))
    J1[0, 4] = J1[0, 0] = 1.0
    assert diagnose.least_peak_speed(J1, 4, 0.3)[0] == pytest.approx(0.0, abs=1e-9)
    # l1 = 2 w + v, l2 = v: min over v of max(|0.6 + v|, |v|) = 0.3 at v = -0.3
    J2 = np.zeros((2, 6))
    J2[0, 4], J2[0, 0], J2[1, 0] = 2.0, 1.0, 1.0
    assert diagnose.least_peak_speed(J2, 4, 0.3)[0] == pytest.approx(0.3, abs=1e-9)


def test_a_limit_twice_below_the_need_is_left_to_the_solve(no_nlp, robots):
    # the check refuses only beyond WIRE_SPEED_SLACK: a limit just above need / slack goes on
    sc = scenario_from_dict(_data(), SOURCE, PROBLEMS, robots=robots)
    t, angle, rate = diagnose.reference_motion(sc)
    X = np.tile(sc.robot.home, (t.size, 1))
    X[:, 4] = angle
    J = sc.robot.length_jacobian(X)
    need = max(diagnose.least_peak_speed(J[k], 4, float(rate[k]))[0] for k in range(t.size))
    slack = diagnose.WIRE_SPEED_SLACK
    with pytest.raises(NLPReached):
        _plan(robots, **{"limits.wire_speed_max": 1.001 * need / slack})
    with pytest.raises(InfeasibleError, match="wire speed limit"):
        _plan(robots, **{"limits.wire_speed_max": 0.999 * need / slack})


# every numeric field of sweep_paper.toml, with values that are not numbers a rig can use
FIELDS = [
    "sweep.start_deg",
    "sweep.end_deg",
    "sweep.rate",
    "sweep.ramp",
    "sweep.tolerance_deg",
    "objective.effort",
    "objective.smoothness",
    "collocation.intervals",
    "collocation.degree",
    # and the ones it leaves at their defaults
    "objective.time",
    "objective.t_ref",
    "limits.tension_max",
    "limits.wire_speed_max",
    "solver.max_iter",
    "solver.tol",
    "solver.max_time_s",
]
VALUES = [math.nan, math.inf, -math.inf, -1.0, 0.0, 1e300, -1e300, 1e-300, 2**63, "12", True]


def test_fuzz_every_numeric_field(no_nlp, robots):
    """No value of any field gets a traceback or a silent acceptance that would need the NLP to
    find out: each either raises a typed error naming the file and that field before the NLP
    exists, or is a request the planner may try (it then reaches the NLP build)."""
    accepted = []
    for field in FIELDS:
        for value in VALUES:
            try:
                _plan(robots, **{field: value})
            except NLPReached:
                accepted.append((field, value))
            except WdpssError as exc:
                assert isinstance(exc, ScenarioError | InputError | InfeasibleError), exc
                msg = str(exc)
                assert SOURCE in msg, (field, value, msg)
                if isinstance(exc, ScenarioError):
                    # the field itself, or the one the grid check names for a sweep duration
                    assert exc.field in (field, "sweep.rate", "sweep.end_deg"), (field, value, msg)
    # what may go on to a solve: finite numbers in the ranges a rig can use (effort = 1e300 hung
    # IPOPT inside its first iteration, out of reach of any time limit: refused now)
    assert ("objective.effort", 0.0) in accepted and ("objective.effort", 1e-300) in accepted
    assert ("sweep.rate", 1e300) in accepted  # ramp-ramp (see test_solver_limits)
    positive = ("sweep.rate", "sweep.ramp", "sweep.tolerance_deg", "collocation", "solver")
    for field, value in accepted:
        assert not isinstance(value, bool | str) and math.isfinite(value), (field, value)
        assert not field.startswith(positive) or value > 0, (field, value)
        # (no wire speed limit at all is a limit IPOPT treats as absent)
        huge_ok = ("sweep.rate", "limits.wire_speed_max")
        assert field in huge_ok or abs(value) < 1e300, (field, value)
