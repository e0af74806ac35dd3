"""Wire faults seen by the controllers: detection from the wire measurements, reconfiguration
on the remaining wires (hold or safe stop), no false alarm on the shipped fault-free runs, and
the tracking-file / CLI surface (``docs/tracking.md``, "A wire breaks")."""

from __future__ import annotations

import dataclasses
import math
import re

import numpy as np
import pytest
from conftest import PROBLEMS

from wdpss_opt.cli import main
from wdpss_opt.control import Ramp
from wdpss_opt.control.faults import (
    BREAK_GAP,
    BREAK_PERIODS,
    STUCK_IMPULSE,
    STUCK_PERIODS,
    FaultMonitor,
    SafeStop,
)
from wdpss_opt.control.reference import Shifted
from wdpss_opt.control.registry import make_controller
from wdpss_opt.errors import ScenarioError
from wdpss_opt.model import Robot
from wdpss_opt.sim import WireFault, simulate
from wdpss_opt.studies.campaigns import fault_outcomes
from wdpss_opt.studies.tracking import load_tracking

DT = 1e-3
T_FAULT = 0.6


@pytest.fixture(scope="module")
def rig9(robot):
    """The paper rig plus a ninth wire repeating wire 1: without wire 9 it is the paper rig,
    which holds every attitude of the sweep (so a hold and a safe stop both exist)."""
    g = dataclasses.replace(robot.geometry, allow_repeated_wires=True).select_wires(
        [0, 1, 2, 3, 4, 5, 6, 7, 0]
    )
    return Robot(dataclasses.replace(g, wire_names=(*g.wire_names[:8], "w9")))


@pytest.fixture(scope="module")
def short_sweep(robot):
    """-5 .. 5 deg of pitch at the paper's rate, 0.3 s ramps (1.41 s)."""
    return Ramp(math.radians(-5), math.radians(5), 0.157, 0.3, X0=robot.home)


def _run(rig, name, ref, fault, duration, response="auto"):
    ctrl = make_controller(name, {"margin": 0.5})
    ctrl.fault_monitor = FaultMonitor(response)
    res = simulate(rig, ctrl, ref, duration, faults=[fault], clearances=False)
    return res, fault_outcomes(res, ref)[0]


@pytest.mark.parametrize("name", ["ctc", "mpc", "pd-qp"])
def test_break_detected_and_held_on_the_remaining_wires(rig9, short_sweep, name):
    """Wire 9 breaks mid-sweep: found once its drum has reeled in BREAK_GAP past the joint
    (the drum under the motor force alone: t = sqrt(2 BREAK_GAP m / tau), the body held),
    the sweep held on the other 8 wires, tensions in limits; the law on 8 wires converges back
    to the reference (CTC: e'' + Kv e' + Kp e = 0 at wn = 20 rad/s: 0.3 s later the error is
    far below the transient's)."""
    res, out = _run(rig9, name, short_sweep, WireFault(8, T_FAULT, "break"), 0.9)
    assert out["outcome"] == "held", out
    k = int(round(T_FAULT / DT))
    tau9 = res.tau[k, 8]
    reel = math.sqrt(2 * BREAK_GAP * 5.0 / tau9)  # m_i = 5 kg
    assert 1e-3 * out["delay_ms"] == pytest.approx(reel + (BREAK_PERIODS - 1) * DT, abs=2.5 * DT)
    assert out["response"] == "hold"
    assert np.all(res.tensions[int(T_FAULT / DT) :, 8] == 0.0)
    assert out["peak_tension"] <= 199.0 + 1e-6
    err = np.degrees(res.orientation_error())
    # CTC: exponential at wn = 20 rad/s; the MPC (q, r of the paper file) and the PD law
    # (which lags the ramp: its drums are still at the start, not stuck) settle slower
    assert err[-1] < {"ctc": 0.05, "mpc": 0.25, "pd-qp": 0.5}[name] * err[k:].max()
    # one detection, the real one (before the stuck rule read the drum physics, pd-qp's lag
    # behind the ramp's start read as two stuck winches at 64 ms)
    assert [(f["wire"], f["kind"]) for f in res.fault_log] == [(9, "break")]


def test_safe_stop_comes_to_rest_where_the_stop_planned(rig9, short_sweep):
    """Forced safe stop: the reference decelerates over the sweep's ramp (closed form: rest at
    theta(t_d) + omega(t_d) ramp / 2, that point holdable on 8 wires) and the rig rests there;
    the stop's peak deceleration is the sweep's own ramp bound 2 omega / ramp."""
    res, out = _run(rig9, "ctc", short_sweep, WireFault(8, T_FAULT, "break"), 1.1, "safe-stop")
    assert out["outcome"] == "safe stop", out
    log = res.fault_log[0]
    td = log["detected_at"]
    th, om = short_sweep.sample(td)[0][4], short_sweep.sample(td)[1][4]
    assert log["stop"]["target"][4] == pytest.approx(th + om * 0.3 / 2, abs=1e-12)
    assert res.X[-1, 4] == pytest.approx(th + om * 0.3 / 2, abs=1e-4)
    stop = SafeStop(short_sweep, td, log["stop"]["target"], 0.3, 0.157)
    tt = np.linspace(td, td + 0.3, 301)
    X, Xd, Xdd, _ = stop.sample(tt)
    np.testing.assert_allclose(np.gradient(X[:, 4], tt), Xd[:, 4], atol=2e-5)
    np.testing.assert_allclose(np.gradient(Xd[:, 4], tt), Xdd[:, 4], atol=3e-3)
    assert np.abs(Xdd[:, 4]).max() == pytest.approx(2 * om / 0.3, rel=1e-3)


def test_stuck_winch_detected_and_its_drum_held(robot):
    """A stuck winch mid-cruise (CTC on the paper sweep): its drum length is constant from the
    fault on, the monitor finds it after STUCK_PERIODS periods of a still drum (the first
    speed sample after the fault already reads 0, and the stop is an impulse m v of about
    0.5 N s, above STUCK_IMPULSE at once), and with no holdable attitude on 7 wires the rig is
    reported lost."""
    setup = load_tracking(PROBLEMS / "track_paper.toml")
    ref = Shifted(setup.reference, 5.0)
    ctrl = make_controller("ctc", setup.options["ctc"])
    ctrl.fault_monitor = FaultMonitor()
    res = simulate(robot, ctrl, ref, 0.2, faults=[WireFault(0, 0.1, "stuck")], clearances=False)
    out = fault_outcomes(res, ref)[0]
    assert out["kind"] == "stuck"
    assert out["delay_ms"] == pytest.approx(1e3 * STUCK_PERIODS * DT)
    assert out["outcome"] == "lost" and "holdable" in out["reason"]


def test_break_rule_on_hand_made_measurements_and_paper_pd(robot):
    """The break rule on measurements written by hand (paper-pd, which cannot drop a wire):
    tension 0 with the drum 2 mm short of the joint for BREAK_PERIODS periods is a break; the
    same readings with the drum at the joint (a slack wire) are not."""
    X = robot.home
    ref = Ramp(math.radians(-5), math.radians(5), 0.157, 0.3, X0=X)
    for gap, found in ((2 * BREAK_GAP, True), (0.0, False)):
        ctrl = make_controller("paper-pd")
        ctrl.fault_monitor = FaultMonitor()
        ctrl.reset(robot, ref, DT)
        lw = robot.call("lengths", X)[0].copy()
        lw[3] -= gap
        t = np.full(8, 50.0)
        t[3] = 0.0
        for k in range(BREAK_PERIODS):
            ctrl.step(k * DT, X, np.zeros(6))
            ctrl.observe_wires((k + 1) * DT, t, lw)
        assert bool(ctrl.fault_log) is found
    assert ctrl.fault_monitor.detections == []
    ctrl = make_controller("paper-pd")
    ctrl.fault_monitor = FaultMonitor()
    ctrl.reset(robot, ref, DT)
    lw[3] -= 2 * BREAK_GAP
    for k in range(BREAK_PERIODS):
        ctrl.step(k * DT, X, np.zeros(6))
        ctrl.observe_wires((k + 1) * DT, t, lw)
    assert ctrl.fault_log == [
        {
            "wire": 4,
            "kind": "break",
            "detected_at": BREAK_PERIODS * DT,
            "response": "none: this controller cannot drop a wire",
        }
    ]


def _drum(L0: float, v0: float, f: float, m: float, b: float, dt: float) -> tuple[float, float]:
    """Exact length (m) and speed (m/s) after ``dt`` of a drum ``m L'' = f - b L'`` from
    (L0, v0) under the constant force f (N): the closed form, b >= 0."""
    if b == 0.0:
        return L0 + v0 * dt + f * dt**2 / (2 * m), v0 + f * dt / m
    v_inf, e = f / b, math.expm1(-b * dt / m)
    return L0 + v_inf * dt - (v0 - v_inf) * (m / b) * e, v_inf + (v0 - v_inf) * (1 + e)


def test_stuck_rule_reads_the_drum_equation_on_hand_made_measurements(robot):
    """The stuck rule on measurements written by hand: a still drum whose load-cell tension
    equals the command (m L'' = t - tau - b L' holds: balanced, healthy) is never stuck, however
    long; a still drum pulled by F = t - tau = 8 N is stuck as soon as the impulse F dt k it
    did not move under exceeds STUCK_IMPULSE (k = ceil(STUCK_IMPULSE / (F dt)) = 13 readings'
    impulses, the first reading's judged with the speed of the period after it: reading 14);
    and neither a still drum whose wire breaks (tension 0 at a reading, the drum free from then
    on) nor a drum braked hard to rest by its command (at 500 Hz, 150 N: its last momentum,
    0.15 N s, goes at the reading before the still spell) is stuck."""
    X = robot.home
    ref = Ramp(math.radians(-5), math.radians(5), 0.157, 0.3, X0=X)
    F = 8.0
    first = math.ceil(STUCK_IMPULSE / (F * DT))
    assert first > STUCK_PERIODS
    for case in ("balanced", "pulled"):
        ctrl = make_controller("paper-pd")
        ctrl.fault_monitor = FaultMonitor()
        ctrl.reset(robot, ref, DT)
        lw0 = robot.call("lengths", X)[0].copy()
        found = None
        for k in range(40):
            tau = ctrl.step(k * DT, X, np.zeros(6))
            t = tau.copy()
            if case != "balanced":
                t[5] += F
            ctrl.observe_wires((k + 1) * DT, t, lw0.copy())
            if ctrl.fault_log and found is None:
                found = k + 1
        if case == "pulled":
            assert found == first + 1 and ctrl.fault_log[0]["kind"] == "stuck", found
            assert ctrl.fault_log[0]["wire"] == 6
        else:
            assert found is None, (case, ctrl.fault_log)
    # A still drum held at 150 N whose wire breaks at reading 20: the 150 N it loses there is
    # no force the drum ignored: it runs free in the next period, L = L0 - tau t^2 / (2 m).
    m, b = robot.geometry.actuator_inertia[5], robot.geometry.actuator_damping[5]
    mon = FaultMonitor()
    mon.reset(robot, DT)
    tau = np.full(8, 150.0)
    for k in range(40):
        t = tau.copy()
        lw = lw0.copy()
        if k >= 19:
            t[5] = 0.0
            lw[5] -= tau[5] * ((k - 19) * DT) ** 2 / (2 * m)
        found = mon.update((k + 1) * DT, t, lw, None, None, tau)
        assert all(kind != "stuck" for _, kind in found), (k, found)
    # Braked to rest: 0.3 m/s, then tau = t + 150 N for 5 periods of 2 ms (the exact drum
    # motion, _drum), then balanced; the rule as it was (the impulse from the first still
    # reading on) called this stuck at the first still period.
    dt, t_wire = 2e-3, 50.0
    mon.reset(robot, dt)
    L, v = float(lw0[5]), 0.3
    for k in range(60):
        f = -150.0 if 10 <= k < 15 else 0.0
        tau = np.full(8, t_wire)
        tau[5] = t_wire - f + b * (v if k < 10 else 0.0)  # coasting at 0.3 m/s, braking, held
        L, v = _drum(L, v, t_wire - tau[5], m, b, dt)
        lw = lw0.copy()
        lw[5] = L
        found = mon.update((k + 1) * dt, np.full(8, t_wire), lw, None, None, tau)
        assert found == [], (k, found)
    assert abs(v) < 1e-12 and mon.detections == []


def test_stuck_rule_is_not_fooled_by_load_cell_noise(robot, monkeypatch):
    """Held at rest, balanced, with 2 N of white noise on every load cell for 3 s at 1 kHz: no
    stuck winch (the impulse balance over STUCK_WINDOW: noise dt sigma sqrt(50) = 0.014 N s,
    against 0.1 N s). The same readings judged over the whole still spell (the window made
    longer than the run) add up to dt sigma sqrt(3000) = 0.11 N s and raise alarms: the window
    is what keeps them away. A drum pulled by 8 N in the same noise is still found, at reading
    14 (noise-free: 14)."""
    from wdpss_opt.control import faults

    rng = np.random.default_rng(3)
    noise = rng.normal(0.0, 2.0, (3000, 8))
    lw = robot.call("lengths", robot.home)[0].copy()
    tau = np.full(8, 100.0)

    def run(pull: float) -> list:
        mon = FaultMonitor()
        mon.reset(robot, DT)
        for k in range(3000):
            t = tau + noise[k]
            t[2] += pull
            mon.update((k + 1) * DT, t, lw, None, None, tau)
        return mon.detections

    assert run(0.0) == []
    pulled = run(8.0)
    assert pulled[0][:2] == (2, "stuck") and pulled[0][2] == pytest.approx(14 * DT, abs=2 * DT)
    monkeypatch.setattr(faults, "STUCK_WINDOW", 10.0)
    assert len(run(0.0)) > 0


def test_a_bad_period_is_not_a_fault(robot, monkeypatch):
    """A NaN pose measurement (status bad-measurement) and a controller step that returns NaN
    (non-finite-output: the monitor is handed that NaN command) are no wire faults: the monitor
    reads the controller's own non-finite values as unknown (no error, no detection; before, the
    NaN command raised InputError inside the run), and the balanced readings after them give
    no stuck winch either."""
    ref = Ramp(math.radians(-5), math.radians(5), 0.157, 0.3, X0=robot.home)
    ctrl = make_controller("paper-pd")
    ctrl.fault_monitor = FaultMonitor()
    ctrl.reset(robot, ref, DT)
    plain_step = ctrl._step
    monkeypatch.setattr(
        ctrl, "_step", lambda t, X, Xd: np.full(8, np.nan) if t == 30 * DT else plain_step(t, X, Xd)
    )
    lw = robot.call("lengths", robot.home)[0].copy()
    statuses = set()
    for k in range(60):
        X = np.full(6, np.nan) if k == 20 else robot.home
        tau = ctrl.step(k * DT, X, np.zeros(6))
        statuses.add(ctrl.status.value)
        t = np.where(np.isfinite(tau), tau, 50.0)
        ctrl.observe_wires((k + 1) * DT, t, lw)
    assert {"bad-measurement", "non-finite-output"} <= statuses
    assert ctrl.fault_log == [] and ctrl.fault_monitor.detections == []


def test_break_rule_edges_and_bad_measurements(robot):
    """With tension_min = 0 a break is still found (the threshold's floor, BREAK_TENSION_FLOOR,
    0.5 N: 0.5 tension_min alone would ask for a negative reading); BREAK_PERIODS means
    consecutive *checked* periods (an unchecked one, planned None, restarts the count); bad
    measurements raise InputError naming the argument."""
    import types

    from wdpss_opt.control.faults import BREAK_TENSION_FLOOR
    from wdpss_opt.errors import InputError

    X = robot.home
    lw = robot.call("lengths", X)[0].copy()
    lw[3] -= 2 * BREAK_GAP
    t = np.full(8, 50.0)
    t[3] = 0.0
    zero_min = types.SimpleNamespace(
        n_wires=8, tension_min=np.zeros(8), functions=robot.functions, geometry=robot.geometry
    )
    planned = np.full(8, 50.0)
    for model, expected in ((zero_min, 3), (robot, 3)):
        mon = FaultMonitor()
        mon.reset(model, DT)
        hits = [bool(mon.update(k * DT, t, lw, planned, X)) for k in range(1, 6)]
        assert hits.index(True) + 1 == expected, hits
    assert BREAK_TENSION_FLOOR == 0.5
    mon = FaultMonitor()
    mon.reset(robot, DT)
    seq = [planned, planned, None, planned, planned, planned]
    hits = [bool(mon.update(k * DT, t, lw, p, X)) for k, p in enumerate(seq, 1)]
    assert hits == [False, False, False, False, False, True]
    with pytest.raises(InputError, match="tensions must be 8 finite"):
        mon.update(1.0, t[:7], lw, planned, X)
    with pytest.raises(InputError, match="drum_lengths .*non-finite"):
        mon.update(1.0, t, np.full(8, np.nan), planned, X)
    with pytest.raises(InputError, match="dt must be"):
        mon.reset(robot, 0.0)


@pytest.mark.parametrize(
    ("file", "name", "start", "duration"),
    [("track_paper.toml", "mpc", 9.95, 0.4), ("track_paper_elastic.toml", "ctc", 0.0, 1.0)],
)
def test_no_false_alarm_on_the_fault_free_runs(file, name, start, duration):
    """Shipped fault-free runs with a monitor: the paper sweep's cruise into its end ramp
    (MPC), and the elastic file's CTC run, whose wires go slack for a few ms from 0.89 s
    (a tension near 0 that is not a break): no detection, and the commands are the run's
    without a monitor, bit for bit."""
    setup = load_tracking(PROBLEMS / file)
    ref = Shifted(setup.reference, start) if start else setup.reference
    kw = dict(clearances=False, wires=setup.wires, substeps=setup.substeps)
    ctrl = make_controller(name, setup.options[name])
    ctrl.fault_monitor = FaultMonitor()
    res = simulate(setup.plant, ctrl, ref, duration, **kw)
    assert res.fault_log == [] and ctrl.fault_monitor.detections == []
    if file.endswith("elastic.toml"):
        assert res.slack_events > 0 and (res.tensions < 0.5).any()
    plain = simulate(setup.plant, make_controller(name, setup.options[name]), ref, 0.03, **kw)
    np.testing.assert_array_equal(plain.tau, res.tau[:30])


def _track_file(tmp_path, fault: str) -> str:
    p = tmp_path / "t.toml"
    p.write_text(
        f'scenario = "{PROBLEMS / "sweep_paper.toml"}"\ncontrollers = ["ctc"]\n'
        f"[simulation]\nduration = 0.35\n{fault}"
    )
    return str(p)


@pytest.mark.parametrize(
    ("fault", "field", "reason"),
    [
        ("[fault]\nwire = 9\ntime_s = 0.1\n", "fault.wire", "out of range"),
        ("[fault]\nwire = 1\ntime_s = 3.0\n", "fault.time_s", "beyond the run"),
        ('[fault]\nwire = 1\ntime_s = 0.1\nkind = "frayed"\n', "fault.kind", "must be one of"),
        ("[fault]\nwire = 1\ntime_s = 0.1\nwhen = 2\n", "fault", "when"),
        ('[[fault]]\nwire = 1\ntime_s = 0.1\n[[fault]]\nwire = 2\ntime_s = 0.1\nresponse = "x"\n',
         "fault[1].response", "must be one of"),
    ],
)  # fmt: skip
def test_bad_fault_tables_name_file_field_and_reason(tmp_path, fault, field, reason):
    path = _track_file(tmp_path, fault)
    with pytest.raises(ScenarioError) as e:
        load_tracking(path)
    msg = str(e.value)
    assert path in msg and field in msg and reason in msg


def test_track_prints_one_line_per_fault(tmp_path, capsys):
    """`wdpss-opt track` on a file with a break: the fault line and its figures; the shipped
    file loads with its fault (wire 1 at its worst point, 10.76 s)."""
    path = _track_file(tmp_path, "[fault]\nwire = 5\ntime_s = 0.3\n")
    assert main(["track", path, "--controller", "ctc"]) == 0
    out = capsys.readouterr().out
    assert "fault: wire 5 break at 0.3 s: lost" in out
    assert re.search(r"peak tension [\d.]+ N; detection delay \d+ ms", out)
    setup = load_tracking(PROBLEMS / "track_wire_break.toml")
    assert setup.faults == (WireFault(0, 10.76, "break"),)
