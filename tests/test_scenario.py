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
