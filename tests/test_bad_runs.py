"""Issue 11, the tracking side: no false "ok", no lost results, no raw tracebacks.

Table-driven: each table row is a case that was run; every row failed on the code before the
fix. The last tests are hypothesis property tests over tracking-file fields and the CLI
arguments of ``plan``, ``track``, ``workspace``, ``codegen`` and ``info``: each call exits with
0, or with 2 and one ``error: ...`` line; no other exception escapes ``wdpss_opt.cli.main``.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
from conftest import PAPER, PROBLEMS
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from wdpss_opt import sim
from wdpss_opt.cli import main
from wdpss_opt.control import SetPoint
from wdpss_opt.control.ctc import ComputedTorque
from wdpss_opt.errors import InputError, ScenarioError, WdpssError
from wdpss_opt.studies import load_tracking, run, summarise

TRACK = PROBLEMS / "track_paper.toml"
SWEEP = PROBLEMS / "sweep_paper.toml"


@pytest.fixture(scope="module")
def setup():
    return load_tracking(TRACK)


def _one_error_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert "Traceback" not in err
    return lines[0]


# ------------------------------------------------------------------ 1. status tells the truth
def _roll_moment(t, X):
    """An unmodelled 200 N m roll moment from t = 0.2 s: wire 6 pays out, the run diverges."""
    return np.array([0.0, 0.0, 0.0, 200.0, 0.0, 0.0]) if t > 0.2 else np.zeros(6)


def _no_load(t, X):
    return np.zeros(6)


class _NaNAfter(ComputedTorque):
    """Computed torque whose output turns NaN at t = 0.05 s (a broken law)."""

    def _step(self, t, X, Xd):
        tau = super()._step(t, X, Xd)
        return tau * np.nan if t >= 0.05 - 1e-12 else tau


class _Foreign:
    """A protocol controller (not our base class) that says nothing and returns NaN."""

    name = "foreign"

    def reset(self, model, reference, dt, load=None):
        pass

    def step(self, t, X, Xd):
        return np.full(8, np.nan)


#: case -> (controller, load on the plant, duration, final status, stop reason, diverged at)
STATUS_CASES = {
    "ctc, wire pays out": ("ctc", _roll_moment, 1.0, "tracking-lost", "diverged", 0.317),
    "mpc, wire pays out": ("mpc", _roll_moment, 1.0, "tracking-lost", "diverged", 0.308),
    "ctc, NaN output": (_NaNAfter, None, 0.2, "non-finite-output", "not finite", 0.05),
    "foreign NaN output": (_Foreign, None, 0.2, "non-finite-output", "not finite", 0.0),
}


@pytest.mark.parametrize("case", list(STATUS_CASES))
def test_controller_status_says_when_it_cannot_do_its_job(setup, case):
    ctrl, load, T, final, stop, t_div = STATUS_CASES[case]
    ctrl = ctrl if isinstance(ctrl, str) else ctrl()
    kw = {} if load is None else {"load": load, "controller_load": _no_load}
    res = run(setup, ctrl, duration=T, **kw)
    assert res.diverged_at == pytest.approx(t_div, abs=1e-9)
    assert res.final_status == final
    assert stop in res.stop_reason
    s = summarise(res)
    assert s["final_status"] == final and s["stop_reason"] == res.stop_reason
    assert s["status_counts"][final] >= 1
    assert s["first_degraded_at"] <= t_div
    if load is not None:  # the wire went slack, then the controller said it lost the pose
        assert res.slack_events >= 1 and res.events[0].time == pytest.approx(0.201, abs=1e-9)
        assert 0.2 < s["first_degraded_at"] < t_div
        assert s["status_counts"]["ok"] == round(s["first_degraded_at"] * 1000)


def test_bad_measurement_and_nominal_status(robot):
    ctrl = ComputedTorque()
    ctrl.reset(robot, SetPoint(robot.home, 1.0), 1e-3)
    tau = ctrl.step(0.0, robot.home, np.zeros(6))
    assert ctrl.status.value == "ok" and np.all(np.isfinite(tau))
    far = robot.home + np.r_[0.0, 0.0, 0.0, 0.3, 0.0, 0.0]  # 0.3 rad off: beyond 0.25 rad
    ctrl.step(0.0, far, np.zeros(6))
    assert ctrl.status.value == "tracking-lost" and "17.19 deg" in ctrl.detail
    tau = ctrl.step(0.0, np.full(6, np.nan), np.zeros(6))
    assert ctrl.status.value == "bad-measurement" and np.all(np.isnan(tau))
    # Only the position trips, at pitch 90 deg - 1e-6 with roll and yaw turned together by 0.1
    # rad (the same rotation to 1e-7 rad, gimbal lock): the message gives the SO(3) angle
    # (scipy), not the Euler-angle bound (0.2 rad, within the limit) that skipped it.
    from scipy.spatial.transform import Rotation

    ref = robot.home + np.r_[0.0, 0.0, 0.0, 0.0, math.pi / 2 - 1e-6, 0.0]
    ctrl.reset(robot, SetPoint(ref, 1.0), 1e-3)
    X = ref + np.r_[0.0, 0.0, 0.6, 0.1, 0.0, 0.1]
    exact = (
        Rotation.from_euler("ZYX", ref[[5, 4, 3]]).inv() * Rotation.from_euler("ZYX", X[[5, 4, 3]])
    ).magnitude()
    assert exact < 1e-6
    ctrl.step(0.0, X, np.zeros(6))
    assert ctrl.status.value == "tracking-lost" and "pose error 0.6 m, " in ctrl.detail
    shown = float(re.search(r"0\.6 m, ([-\d.e+]+) deg", ctrl.detail).group(1))
    assert shown == pytest.approx(np.degrees(exact), abs=1e-6)


def test_cli_track_prints_the_status(setup, capsys, tmp_path):
    bad = tmp_path / "t.toml"
    bad.write_text(TRACK.read_text().replace('"sweep_paper.toml"', f'"{SWEEP}"'))
    assert main(["track", str(bad), "--controller", "ctc", "--duration", "0.01"]) == 0
    assert "controller status ok;" in capsys.readouterr().out


# ------------------------------------------------------------------ 2. results are not lost
class _SolveStarted(WdpssError):
    pass


def _no_solve(*a, **k):
    raise _SolveStarted("solve started")


#: a 5 ms tracking run of computed torque on the paper sweep, quiet
_TRACK_SHORT = ["track", str(TRACK), "--controller", "ctc", "--duration", "0.005", "--quiet"]

#: case -> (argv with {d} = a tmp folder, {f} = a file there, exit code, error text or
#: created file)
PATH_CASES = {
    "track --out missing folder": (
        [*_TRACK_SHORT, "--out", "{d}/missing/dir/run.npz"], 0, "{d}/missing/dir/run.npz"),
    "track --out under a file": (
        [*_TRACK_SHORT, "--out", "{f}/run.npz"], 2, "--out: cannot create the folder"),
    "track --plot under a file": (
        [*_TRACK_SHORT, "--plot", "{f}/x/run.png"], 2, "--plot: cannot create the folder"),
    "track --plot unknown format": (
        [*_TRACK_SHORT, "--plot", "{d}/run.xyz"], 2, "unknown image format '.xyz'"),
    "plan --out missing folder": (
        ["plan", str(SWEEP), "--quiet", "--no-plot", "--out", "{d}/missing/dir/p.npz"],
        2, "solve started"),
    "plan --out under a file": (
        ["plan", str(SWEEP), "--quiet", "--no-plot", "--out", "{f}/p.npz"],
        2, "--out: cannot create the folder"),
    "plan --plot under a file": (
        ["plan", str(SWEEP), "--quiet", "--plot", "{f}/p.png"],
        2, "--plot: cannot create the folder"),
    "plan --out is a folder": (
        ["plan", str(SWEEP), "--quiet", "--no-plot", "--out", "{d}"], 2, "it is a folder"),
    "workspace --plot under a file": (
        ["workspace", str(PAPER), "--plot", "{f}/w.png"], 2, "--plot: cannot create the folder"),
}  # fmt: skip


@pytest.mark.parametrize("case", list(PATH_CASES))
def test_output_paths_checked_before_the_work(case, tmp_path, capsys, monkeypatch):
    import wdpss_opt.planning
    import wdpss_opt.workspace

    monkeypatch.setattr(wdpss_opt.planning, "plan", _no_solve)  # plan: never the real solve
    monkeypatch.setattr(wdpss_opt.workspace, "analyse", _no_solve)
    argv_t, code, what = PATH_CASES[case]
    a_file = tmp_path / "file.txt"
    a_file.write_text("x")
    argv = [a.format(d=tmp_path, f=a_file) for a in argv_t]
    assert main(argv) == code
    err = capsys.readouterr().err
    if code == 0:
        assert Path(what.format(d=tmp_path)).is_file() and err == ""
    else:
        assert what in _one_error_line(err)
    if "missing" in case:
        assert (tmp_path / "missing" / "dir").is_dir()  # created before the solve or run


# ------------------------------------------------------------------ 3. every event is saved
def test_events_saved_and_read_back(robot, tmp_path):
    class PayOut:
        name = "pay-out"

        def reset(self, model, reference, dt, load=None):
            from wdpss_opt.tension import distribute

            self.tau = distribute(robot, robot.home, t_ref=np.full(8, 20.0)).tensions

        def step(self, t, X, Xd):
            tau = self.tau.copy()
            if 0.1 <= t < 0.12:
                tau[4] = -300.0  # wire 5 pays out, goes slack, and re-tensions later
            return tau

    res = sim.simulate(robot, PayOut(), SetPoint(robot.home, 0.5), rate=1000.0)
    kinds = [(e.wire, e.kind) for e in res.events]
    assert (4, "slack") in kinds and (4, "retension") in kinds
    path = res.save_npz(tmp_path / "run.npz")
    z = np.load(path)
    assert z["event_kind"].tolist() == [e.kind for e in res.events]
    assert z["event_wire"].tolist() == [e.wire for e in res.events]
    np.testing.assert_array_equal(z["event_time"], [e.time for e in res.events])
    back = sim.SimResult.load_npz(path)
    assert back.events == res.events  # time, wire, kind, value: exactly
    for k in ("t", "X", "R", "twist", "X_ref", "tau", "tensions", "tension_lo", "tension_hi"):
        np.testing.assert_array_equal(getattr(back, k), getattr(res, k), err_msg=k)
    assert back.status.tolist() == res.status.tolist() and back.info == res.info
    assert back.slack_events == res.slack_events and back.controller == "pay-out"
    np.testing.assert_array_equal(back.attack_error(), res.attack_error())
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(InputError, match="junk.npz: not a tracking result file"):
        sim.SimResult.load_npz(tmp_path / "junk.npz")
    np.savez(tmp_path / "old.npz", t=res.t)
    with pytest.raises(InputError, match="missing X, R"):
        sim.SimResult.load_npz(tmp_path / "old.npz")


# ------------------------------------------------------------------ 4, 5. tracking-file fields
#: case -> (text added to / replaced in track_paper.toml, field named, words in the reason)
FILE_CASES = {
    "rate 1e300": (("rate_hz = 1000.0", "rate_hz = 1e300"), "simulation.rate_hz",
                   "within 1 .. 1e+06 Hz"),
    "rate 1e-300": (("rate_hz = 1000.0", "rate_hz = 1e-300"), "simulation.rate_hz",
                    "within 1 .. 1e+06 Hz"),
    "short run at 1 Hz": (("rate_hz = 1000.0", "rate_hz = 1.0\nduration = 0.1"),
                          "simulation.duration", "less than one control period"),
    "substeps 1e8 (int)": (("substeps = 4", "substeps = 100000000"), "simulation.substeps",
                           "1 .. 100"),
    "substeps 1e8 (float)": (("substeps = 4", "substeps = 1e8"), "simulation.substeps",
                             "whole number"),
    "duration 1e7": (("substeps = 4", "substeps = 4\nduration = 1e7"), "simulation.duration",
                     "1e+10 control periods"),
    "duration inf": (("substeps = 4", "substeps = 4\nduration = inf"), "simulation.duration",
                     "finite"),
    "ctc wn negative": (("wn = [20.0, 20.0]", "wn = [-20.0, 20.0]"), "ctc.wn", "> 0"),
    "ctc wn three values": (("wn = [20.0, 20.0]", "wn = [1, 2, 3]"), "ctc.wn", "1 or 2 values"),
    "ctc zeta string": (("zeta = 1.0", 'zeta = "one"'), "ctc.zeta", "number"),
    "mpc horizon 2.5": (("horizon = 20", "horizon = 2.5"), "mpc.horizon", "whole number"),
    "mpc q string": (("q = [1e2, 1e2, 0.1, 0.1]", 'q = "x"'), "mpc.q", "number"),
    "sensor seed 1.7": ((None, "\n[sensor]\nseed = 1.7\n"), "sensor.seed", "whole number"),
    "model_error seed 1.7": ((None, "\n[model_error]\nattach_mm = 1.0\nseed = 1.7\n"),
                             "model_error.seed", "whole number"),
    "controllers not names": (('controllers = ["paper-pd", "pd-qp", "ctc", "mpc"]',
                               "controllers = [[1], 2]"), "controllers", "unknown controller"),
}  # fmt: skip


def _track_file(tmp_path, change) -> Path:
    text = TRACK.read_text().replace('"sweep_paper.toml"', f'"{SWEEP}"')
    old, new = change
    if old is None:
        text += new
    else:
        assert old in text
        text = text.replace(old, new)
    p = tmp_path / "track.toml"
    p.write_text(text)
    return p


@pytest.mark.parametrize("case", list(FILE_CASES))
def test_tracking_file_ranges_and_types(case, tmp_path):
    change, field, reason = FILE_CASES[case]
    with pytest.raises(ScenarioError) as info:
        load_tracking(_track_file(tmp_path, change))
    assert info.value.field == field
    assert reason in info.value.reason


#: case -> (--duration value, words in the error)
DURATION_CASES = {
    "inf": ("inf", "finite"),
    "nan": ("nan", "positive"),
    "1e7": ("1e7", "1e+10 control periods"),
    "negative": ("-1", "positive"),
    "below a period": ("1e-5", "less than one control period"),
}


@pytest.mark.parametrize("case", list(DURATION_CASES))
def test_cli_duration_range(case, capsys):
    value, words = DURATION_CASES[case]
    assert main(["track", str(TRACK), "--controller", "ctc", "--duration", value]) == 2
    line = _one_error_line(capsys.readouterr().err)
    assert line.startswith("error: --duration: ") and words in line


def test_simulate_refuses_what_cannot_be_computed(robot):
    ref = SetPoint(robot.home, 1.0)
    for kw, words in [
        ({"rate": 1e300}, "rate: must be within 1 .. 1e+06 Hz"),
        ({"rate": 1e-300}, "rate: must be within 1 .. 1e+06 Hz"),
        ({"rate": 1.0, "duration": 0.1}, "less than one control period"),
        ({"duration": 1e7}, "1e+10 control periods"),
        ({"substeps": 10**8}, "substeps: must be a whole number 1 .. 100"),
        ({"substeps": 2.5}, "substeps: must be a whole number"),
        ({"divergence": float("nan")}, "divergence: must be > 0 (m, rad), got nan"),
        ({"divergence": 0.0}, "divergence: must be > 0"),
    ]:
        with pytest.raises(InputError, match=re.escape(words)):
            sim.simulate(robot, ComputedTorque(), ref, **kw)


# ------------------------------------------------------------------ 7. property tests
_bad_numbers = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -1.0, 1e-300, 1e300, 1e7, 0.5, 2.5, 1.7]),
    st.integers(min_value=-(2**63), max_value=2**63 - 1),
    st.sampled_from([10**8, 0, -1, 1, 3]),
)
_values = st.one_of(
    _bad_numbers,
    st.booleans(),
    st.text(max_size=5),
    st.lists(_bad_numbers, max_size=4),
)

#: tracking-file fields (dotted) the property test sets
_FIELDS = [
    "simulation.rate_hz", "simulation.substeps", "simulation.duration", "simulation.unilateral",
    "sensor.position_noise_mm", "sensor.attitude_noise_deg", "sensor.rate_noise",
    "sensor.delay_periods", "sensor.seed", "model_error.attach_mm", "model_error.mass_rel",
    "model_error.seed", "ctc.wn", "ctc.zeta", "ctc.kp", "ctc.kv", "ctc.margin", "ctc.backend",
    "mpc.horizon", "mpc.q", "mpc.r", "mpc.eps", "mpc.max_iter", "mpc.lin_every",
    "paper-pd.kp", "pd-qp.margin", "reference", "controllers", "name",
]  # fmt: skip


def _toml(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return (
            "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
        )
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return '"' + "".join(c if c.isalnum() else f"\\u{ord(c):04x}" for c in v) + '"'
    return "[" + ", ".join(_toml(x) for x in v) + "]"


def _call(argv, capsys) -> int:
    try:
        rc = main(argv)
    except SystemExit as exc:  # argparse: a value of the wrong type, exit 2 with usage
        rc = exc.code
    out = capsys.readouterr()
    assert rc in (0, 2), (argv, rc, out.err)
    if rc == 2 and "usage:" not in out.err:
        _one_error_line(out.err)
    assert "Traceback" not in out.err
    return rc


_PROP = settings(
    max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)


@_PROP
@given(field=st.sampled_from(_FIELDS), value=_values)
def test_property_tracking_file_fields(field, value, tmp_path, capsys):
    text = TRACK.read_text().replace('"sweep_paper.toml"', f'"{SWEEP}"')
    table, _, key = field.rpartition(".")
    line = f"{key} = {_toml(value)}\n"
    if not table:
        text = line + text
    elif f"[{table}]\n" in text:
        text = re.sub(rf"(?m)^{key} = .*\n", "", text) if table in ("simulation",) else text
        text = text.replace(f"[{table}]\n", f"[{table}]\n{line}", 1)
    else:
        text += f"\n[{table}]\n{line}"
    if table in ("ctc", "mpc", "paper-pd", "pd-qp"):  # one key once per table
        head, sep, rest = text.partition(f"[{table}]\n{line}")
        body, nxt, tail = rest.partition("\n[")
        body = re.sub(rf"(?m)^{re.escape(key)} = .*\n?", "", body)
        text = head + sep + body + nxt + tail
    p = tmp_path / "prop.toml"
    p.write_text(text)
    _call(["track", str(p), "--controller", "ctc", "--duration", "0.002", "--quiet"], capsys)


_args = st.one_of(
    st.sampled_from(["0", "-1", "nan", "inf", "-inf", "1e300", "1e-300", "2.5", "x", ""]),
    st.integers(min_value=-(10**9), max_value=10**9).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
)
_paths = st.sampled_from(
    ["{f}/x.npz", "{d}", "{d}/new/x.png", "{d}/x.xyz", "/proc/x/y.npz", "", "{d}/x"]
)


@_PROP
@given(
    cmd=st.sampled_from(["plan", "track", "workspace", "codegen", "info"]),
    opt=st.integers(0, 5),
    value=_args,
    path=_paths,
)
def test_property_cli_arguments(cmd, opt, value, path, tmp_path_factory, capsys, monkeypatch):
    import wdpss_opt.planning
    import wdpss_opt.studies
    import wdpss_opt.workspace

    monkeypatch.setattr(wdpss_opt.planning, "plan", _no_solve)  # argument checks only
    monkeypatch.setattr(wdpss_opt.workspace, "analyse", _no_solve)
    real_run = wdpss_opt.studies.run

    def short_run(setup, name, duration=None, **kw):  # a valid --duration of hours: 2 ms
        return real_run(setup, name, duration=min(duration, 0.002), **kw)

    monkeypatch.setattr(wdpss_opt.studies, "run", short_run)
    d = tmp_path_factory.mktemp("cli")
    monkeypatch.chdir(d)  # a relative or empty output path lands here, never in the source tree
    (d / "file.txt").write_text("x")
    path = path.format(d=d, f=d / "file.txt")
    argv = {
        "plan": [
            ["plan", str(SWEEP), "--intervals", value],
            ["plan", str(SWEEP), "--wind", value],
            ["plan", str(SWEEP), "--out", path],
            ["plan", str(SWEEP), "--plot", path],
            ["plan", path],
            ["plan", str(SWEEP), "--solver", value],
        ],
        "track": [
            ["track", str(TRACK), "--controller", "ctc", "--duration", value],
            ["track", str(TRACK), "--controller", "ctc", "--duration", "0.002", "--out", path],
            ["track", str(TRACK), "--controller", "ctc", "--duration", "0.002", "--plot", path],
            ["track", path],
            ["track", str(TRACK), "--controller", value],
            ["track", str(TRACK), "--controller", "ctc", "--duration", f"0.00{value[-1:]}"],
        ],
        "workspace": [
            ["workspace", str(PAPER), "--grid", value],
            ["workspace", str(PAPER), "--wind", value],
            ["workspace", str(PAPER), "--t-min", value],
            ["workspace", str(PAPER), "--t-max", value],
            ["workspace", str(PAPER), "--plot", path],
            ["workspace", path],
        ],
        "codegen": [
            ["codegen", str(PAPER), "-o", str(d / "c"), "--no-pd", "--mpc-horizon", value],
            ["codegen", str(PAPER), "-o", str(d / "c"), "--no-pd", "--mpc-horizon", "1",
             "--mpc-rate", value],
            ["codegen", str(PAPER), "-o", str(d / "c"), "--kp", value],
            ["codegen", str(PAPER), "-o", str(d / "c"), "--kv", value, value],
            ["codegen", str(PAPER), "-o", path, "--no-pd"],
            ["codegen", path, "-o", str(d / "c"), "--no-pd"],
        ],
        "info": [["info", path], ["info", value], ["info", str(d)], ["info", str(PAPER)],
                 ["info", str(d / "file.txt")], ["info", str(SWEEP)]],
    }[cmd][opt]  # fmt: skip
    _call([*argv, "--quiet"] if cmd in ("plan", "track") else argv, capsys)
