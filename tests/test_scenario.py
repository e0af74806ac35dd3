"""Scenario files: values, defaults, strictness, pickling, the reference profile."""

from __future__ import annotations

import math
import pickle
from pathlib import Path

import numpy as np
import pytest

from wdpss_opt.errors import ScenarioError
from wdpss_opt.model import Robot
from wdpss_opt.scenario import load_scenario, ramp_profile, scenario_from_dict

PROBLEMS = Path(__file__).resolve().parents[1] / "problems"


def _base(**sweep):
    s = {"kind": "continuous", "start_deg": -10.0, "end_deg": 10.0}
    s.update(sweep)
    return {"geometry": "wdpss8_paper.toml", "sweep": s}


def _load(data):
    return scenario_from_dict(data, "test.toml", PROBLEMS)


def test_paper_sweep_values():
    sc = load_scenario(PROBLEMS / "sweep_paper.toml")
    assert isinstance(sc.robot, Robot)
    assert sc.geometry_path == (PROBLEMS / "wdpss8_paper.toml").resolve()
    sw = sc.sweep
    assert sw.kind == "continuous" and sw.axis == "pitch" and sw.index == 4
    assert sw.angles == pytest.approx((-math.pi / 4, math.pi / 4), abs=1e-15)
    assert sw.rate == 0.157
    # 90 deg at 0.157 rad/s plus the 1 s of ramps
    assert sw.duration == pytest.approx(math.pi / 2 / 0.157 + 1.0, abs=1e-12)
    assert sc.wind_speed == 0.0 and sc.aero_data is None
    assert sc.collocation.intervals == 100 and sc.collocation.degree == 3
    np.testing.assert_array_equal(sc.limits.tension_min, sc.robot.tension_min)
    np.testing.assert_array_equal(sc.limits.tension_max, sc.robot.tension_max)


def test_every_shipped_scenario_loads():
    names = [
        "sweep_paper",
        "sweep_paper_dwell",
        "sweep_large_attack",
        "sweep_wind",
        "oscillation_pitch",
    ]
    scs = {n: load_scenario(PROBLEMS / f"{n}.toml") for n in names}
    dwell = scs["sweep_paper_dwell"].sweep
    np.testing.assert_allclose(np.degrees(dwell.angles), np.arange(-45, 46, 10), atol=1e-12)
    assert dwell.hold == (2.0,) * 10
    assert scs["sweep_wind"].wind_speed == 28.8
    osc = scs["oscillation_pitch"].sweep
    assert osc.frequency == 1.0 and math.degrees(osc.amplitude) == pytest.approx(10.0)
    # the reference passes through mean + amplitude a quarter period in
    assert osc.reference(0.25) == pytest.approx(math.radians(40.0), abs=1e-12)
    assert scs["sweep_large_attack"].sweep.angles[1] == pytest.approx(math.radians(85.0))


def test_defaults_for_everything_but_geometry_and_sweep():
    sc = _load(_base(rate=0.1))
    assert sc.objective.time == 0.0  # the rate fixes the duration
    assert sc.solver.name == "ipopt" and sc.collocation.scheme == "radau"
    np.testing.assert_allclose(sc.limits.position_min, sc.robot.home[:3] - 0.2)
    assert sc.limits.wire_speed_max == 2.0
    # without a rate the duration is free and minimum time is the default objective
    assert _load(_base()).objective.time == 1.0


@pytest.mark.parametrize(
    ("data", "field"),
    [
        (
            {
                "geometry": "wdpss8_paper.toml",
                "sweep": {"kind": "continuous", "start_deg": 0, "end_deg": 1},
                "colour": 1,
            },
            "colour",
        ),
        (_base(speed=0.1), "sweep.speed"),
        ({"sweep": _base()["sweep"]}, "geometry"),
        ({"geometry": "wdpss8_paper.toml"}, "sweep"),
        ({"geometry": "nope.toml", "sweep": _base()["sweep"]}, "geometry"),
        (_base(kind="zigzag"), "sweep.kind"),
        ({"geometry": "wdpss8_paper.toml", "sweep": {"kind": "dwell"}}, "sweep.angles_deg"),
        (_base(rate=-0.1), "sweep.rate"),
        (_base(rate="fast"), "sweep.rate"),
        (_base(end_deg=-10.0), "sweep.end_deg"),
        (_base(start_deg=200.0), "sweep.start_deg"),
        (dict(_base(), limits={"tension_min": 50.0, "tension_max": 40.0}), "limits.tension_max"),
        (dict(_base(), limits={"tension_max": [1.0, 2.0]}), "limits.tension_max"),
        (dict(_base(), collocation={"scheme": "chebyshev"}), "collocation.scheme"),
        (dict(_base(), collocation={"intervals": 1}), "collocation.intervals"),
        (dict(_base(), solver={"name": "snopt"}), "solver.name"),
        (dict(_base(), objective={"time": 0.0}), "objective.time"),
        (dict(_base(), wind_speed=-3.0), "wind_speed"),
        (
            {
                "geometry": "wdpss8_paper.toml",
                "sweep": {"kind": "dwell", "angles_deg": [0, 10], "hold": [1.0]},
            },
            "sweep.hold",
        ),
    ],
)
def test_scenario_errors_name_the_field(data, field):
    with pytest.raises(ScenarioError) as exc:
        _load(data)
    assert exc.value.field == field
    assert exc.value.file == "test.toml"
    assert field in str(exc.value)


def _lim(**limits):
    return dict(_base(rate=0.1), limits=limits)


def _opts(name="ipopt", **options):
    return dict(_base(rate=0.1), solver={"name": name, "options": options})


ISSUE11_CASES = [
    # the right field for each limit
    ("attitude max", _lim(attitude_max_deg=95.0), "limits.attitude_max_deg", "got 95"),
    ("attitude min", _lim(attitude_min_deg=[0.0, -91.0, 0.0]), "limits.attitude_min_deg", "-91"),
    (
        "actuator max at tension min",
        _lim(actuator_max=1.0),
        "limits.actuator_max",
        "entry 0 is 1 N, not above tension_min + tension_margin = 1 N",
    ),
    (
        "actuator min above tension max",
        _lim(actuator_min=250.0, actuator_max=400.0),
        "limits.actuator_min",
        "not below tension_max - tension_margin = 200 N",
    ),
    ("geometry folder", dict(_base(rate=0.1), geometry="."), "geometry", "is a folder, not a file"),
    ("aero folder", dict(_base(rate=0.1), aero_data="."), "aero_data", "is a folder, not a file"),
    ("name not a string", dict(_base(rate=0.1), name=[1, 2]), "name", "must be a string"),
    # a position box that excludes the home pose (0, 0, 1) m
    (
        "box excludes home (x)",
        _lim(position_min=[0.5, -1.0, 0.0], position_max=[1.0, 1.0, 2.0]),
        "limits.position_min",
        "the box [0.5, 1] m in x excludes the home position 0 m",
    ),
    (
        "box excludes home (z)",
        _lim(position_min=[-1.0, -1.0, 0.0], position_max=[1.0, 1.0, 0.9]),
        "limits.position_max",
        "the box [0, 0.9] m in z excludes the home position 1 m",
    ),
    # ranges the planner can compute
    ("degree 10", dict(_base(rate=0.1), collocation={"degree": 10}), "collocation.degree", "<= 9"),
    ("rate 1e-300", _base(rate=1e-300), "sweep.rate", "beyond the longest plan (100000 s)"),
    ("rate 1e300, no ramp", _base(rate=1e300, ramp=0.0), "sweep.ramp", "infinite acceleration"),
    (
        "frequency 1e300",
        {
            "geometry": "wdpss8_paper.toml",
            "sweep": {
                "kind": "oscillation",
                "mean_deg": 0,
                "amplitude_deg": 5,
                "frequency_hz": 1e300,
            },
        },
        "sweep.frequency_hz",
        "below the shortest step",
    ),
    (
        "hold 1e-9",
        {
            "geometry": "wdpss8_paper.toml",
            "sweep": {"kind": "dwell", "angles_deg": [0, 10], "hold": 1e-9, "move_time": 1.0},
        },
        "sweep.hold",
        "below the shortest step",
    ),
    ("wind 1e300", dict(_base(rate=0.1), wind_speed=1e300), "wind_speed", "must be <= 340"),
    # solver options, asked of the plugin at load
    ("unknown ipopt option", _opts(foo_bar=1), "solver.options.foo_bar", "No such IPOPT option"),
    ("ipopt wrong type", _opts(tol="abc"), "solver.options.tol", "type mismatch"),
    (
        "ipopt invalid value",
        _opts(mu_strategy="x"),
        "solver.options.mu_strategy",
        "Invalid options",
    ),
    ("ipopt out of range", _opts(max_iter=-3), "solver.options.max_iter", "Invalid options"),
    (
        "linear solver not installed",
        _opts(linear_solver="ma57"),
        "solver.options.linear_solver",
        "cannot use linear_solver = 'ma57' (Invalid_Option",
    ),
    ("fatrop unknown", _opts("fatrop", foo=1), "solver.options.foo", "Fatrop option not supported"),
    ("fatrop wrong type", _opts("fatrop", tol="abc"), "solver.options.tol", "type mismatch"),
    ("option a list", _opts(tol=[1e-8]), "solver.options.tol", "must be a string, number or bool"),
]


@pytest.mark.parametrize(
    ("label", "data", "field", "reason"), ISSUE11_CASES, ids=[c[0] for c in ISSUE11_CASES]
)
def test_bad_scenarios_name_the_field_and_reason(label, data, field, reason):
    with pytest.raises(ScenarioError) as exc:
        _load(data)
    assert exc.value.field == field, str(exc.value)
    assert reason in exc.value.reason, str(exc.value)


def test_valid_solver_options_and_limits_still_load():
    sc = _load(
        dict(
            _lim(actuator_max=2.0, position_min=[-1, -1, 1.0]),
            solver={"options": {"mu_init": 0.1, "max_iter": 0}},
        )
    )
    assert sc.solver.options == {"mu_init": 0.1, "max_iter": 0}
    assert sc.limits.actuator_max[0] == 2.0 and sc.limits.position_min[2] == 1.0
    fat = _load(_opts("fatrop", mu_init=0.1))
    assert fat.solver.options == {"mu_init": 0.1}


def test_file_errors(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("geometry = [")
    with pytest.raises(ScenarioError, match="not valid TOML"):
        load_scenario(bad)
    with pytest.raises(ScenarioError, match="cannot be read"):
        load_scenario(tmp_path / "missing.toml")
    # the geometry path is relative to the scenario file, not to the current folder
    ok = tmp_path / "ok.toml"
    ok.write_text(
        'geometry = "wdpss8_paper.toml"\n[sweep]\nkind = "continuous"\nstart_deg = 0\nend_deg = 5\n'
    )
    with pytest.raises(ScenarioError, match="does not exist"):
        load_scenario(ok)


def test_pickle_and_replace():
    sc = load_scenario(PROBLEMS / "sweep_paper.toml")
    back = pickle.loads(pickle.dumps(sc))
    assert back.data == sc.data and back.sweep == sc.sweep
    # the robot is rebuilt from the geometry file on the other side: the same rig
    assert back.robot is not sc.robot
    np.testing.assert_array_equal(
        back.robot.lengths(back.robot.home), sc.robot.lengths(sc.robot.home)
    )
    v = sc.replace({"sweep.rate": 0.2, "wind_speed": 10.0})
    assert v.sweep.rate == 0.2 and v.wind_speed == 10.0 and sc.sweep.rate == 0.157
    assert v.robot is sc.robot  # a variant keeps the Robot (and what it owns: the planner's NLP)
    robots: dict = {}
    a = load_scenario(PROBLEMS / "sweep_paper.toml", robots)
    b = load_scenario(PROBLEMS / "sweep_wind.toml", robots)
    assert a.robot is b.robot and list(robots) == [str(a.geometry_path)]  # caller-owned sharing
    assert load_scenario(PROBLEMS / "sweep_paper.toml").robot is not a.robot  # no hidden cache
    with pytest.raises(ScenarioError, match="sweep.rate"):
        sc.replace({"sweep.rate": -1.0})


def test_ramp_profile_is_rest_to_rest_at_the_cruise_rate():
    a0, a1, T, r = -0.5, 0.7, 6.0, 1.0
    t = np.linspace(0, T, 60001)
    a = ramp_profile(t, a0, a1, T, r)
    v = np.gradient(a, t)
    acc = np.gradient(v, t)
    w = (a1 - a0) / (T - r)
    assert a[0] == pytest.approx(a0, abs=1e-15) and a[-1] == pytest.approx(a1, abs=1e-12)
    assert abs(v[0]) < 1e-3 and abs(v[-1]) < 1e-3
    cruise = (t > r + 0.01) & (t < T - r - 0.01)
    np.testing.assert_allclose(v[cruise], w, rtol=1e-6)
    # C1 with a continuous acceleration: no jumps in the numerical acceleration
    assert np.max(np.abs(np.diff(acc[5:-5]))) < 1e-2
    assert np.all(np.diff(a) >= -1e-15)


# (distance rad, rate rad/s, ramp s): the issue's -45 to 45 deg cases, the boundary, a tiny move
OVERLAP_CASES = [
    (math.pi / 2, 2.0, 1.0),
    (math.pi / 2, 5.0, 1.0),
    (math.pi / 2, 1e300, 1.0),
    (math.pi / 2, math.pi / 2, 1.0),  # |delta| / rate == ramp: the cruise just vanishes
    (1e-3, 0.157, 1.0),
    (0.3, 0.1, 0.5),  # no overlap: the cruise rate is the rate
]


@pytest.mark.parametrize(("dist", "rate", "ramp"), OVERLAP_CASES)
def test_ramp_profile_is_correct_for_every_distance_rate_and_ramp(dist, rate, ramp):
    a0, a1 = -math.pi / 4, -math.pi / 4 + dist
    T = dist / rate + ramp
    t = np.linspace(0.0, T, 200001)
    a = ramp_profile(t, a0, a1, T, ramp)
    assert a[0] == a0 and a[-1] == pytest.approx(a1, abs=1e-15)
    assert np.all(np.diff(a) >= 0)  # monotone, never beyond the ends
    r = min(ramp, T / 2)
    peak = dist / (T - r)  # the cruise rate, or the ramp-ramp peak when the cruise vanishes
    assert peak <= rate * (1 + 1e-12)  # never faster than asked
    # continuous: no step larger than the peak rate allows
    dt = t[1] - t[0]
    assert np.abs(np.diff(a)).max() == pytest.approx(peak * dt, rel=1e-6)
    v = np.gradient(a, t)
    assert v[0] == pytest.approx(0.0, abs=1e-6 * peak) and v[-1] == pytest.approx(
        0, abs=1e-6 * peak
    )
    assert v.max() == pytest.approx(peak, rel=1e-6)
    assert np.abs(np.gradient(v, t)).max() <= 2 * rate / ramp * (1 + 1e-4)  # no harder than asked


@pytest.mark.parametrize(("dist", "rate", "ramp"), OVERLAP_CASES)
def test_ramp_motion_gives_the_profile_and_its_derivatives(dist, rate, ramp):
    from wdpss_opt.scenario import ramp_motion

    a0, a1 = 0.2, 0.2 - dist
    T = dist / rate + ramp
    t = np.linspace(-0.1, T + 0.1, 100001)
    a, v, acc = ramp_motion(t, a0, a1, T, ramp)
    np.testing.assert_array_equal(a, ramp_profile(t, a0, a1, T, ramp))
    inside = (t > 0) & (t < T)
    assert np.all(v[~inside] == 0.0) and np.all(acc[~inside] == 0.0)  # at rest outside [0, T]
    peak = dist / (T - min(ramp, T / 2))
    np.testing.assert_allclose(np.gradient(a, t)[inside][1:-1], v[inside][1:-1], atol=1e-6 * peak)
    acc_num = np.gradient(v, t)[inside][2:-2]
    np.testing.assert_allclose(acc_num, acc[inside][2:-2], atol=1e-4 * peak / min(ramp, T / 2))


def test_overlapping_sweep_reference_keeps_the_duration_and_stays_in_range():
    # -45 to 45 deg at 5 rad/s with ramp 1 s: the issue's 57 deg jump, reaching -98 deg
    sc = _load(_base(start_deg=-45.0, end_deg=45.0, rate=5.0))
    sw = sc.sweep
    assert sw.duration == pytest.approx(math.pi / 2 / 5.0 + 1.0, abs=1e-15)
    t = np.linspace(0.0, sw.duration, 100001)
    ref = np.degrees(sw.reference(t))
    assert ref.min() == -45.0 and ref.max() == pytest.approx(45.0, abs=1e-12)
    # no jump: the largest step is the ramp-ramp peak rate 2 * 90 deg / T times the time step
    dt = t[1] - t[0]
    assert np.abs(np.diff(ref)).max() == pytest.approx(180.0 / sw.duration * dt, rel=1e-6)
    assert 180.0 / sw.duration < math.degrees(5.0)  # below the asked rate
