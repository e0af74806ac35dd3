"""The closed-loop simulator: plant dynamics, unilateral wires, integrator, sensor, model errors."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from wdpss_opt import sim
from wdpss_opt.errors import InputError
from wdpss_opt.geometry import Geometry, perturbed_geometry
from wdpss_opt.model import Robot
from wdpss_opt.rotations import rot_zyx_np, so3_log_np
from wdpss_opt.tension import distribute


def _state(robot, rng, scale=0.1):
    X = robot.home + np.r_[rng.normal(0, 0.02, 3), rng.normal(0, scale, 3)]
    R = rot_zyx_np(X[3:])
    return X, R, rng.normal(0, 0.2, 3), rng.normal(0, 0.3, 3)


def _hold_tau(robot, X, w_ext=None):
    res = distribute(robot, X, w_ext=w_ext, t_ref=np.full(robot.n_wires, 20.0))
    assert res.ok
    return res.tensions


@pytest.fixture(scope="module")
def free_robot(robot):
    """No gravity, an offset centre of mass (so the rigid-body coupling terms are exercised)."""
    g = dataclasses.replace(robot.geometry, gravity=np.zeros(3), com=np.array([0.03, -0.01, 0.02]))
    return Robot(g)


# ---------------------------------------------------------------------------- plant dynamics
def test_twist_dynamics_match_the_core_model(robot):
    """All wires taut: the simulator's own derivation equals model.forward_dynamics_twist."""
    tm = robot.twist
    f = robot.functions["forward_dynamics_twist"]
    rng = np.random.default_rng(0)
    for _ in range(50):
        X, R, v, w = _state(robot, rng, 0.5)
        tau, we = rng.uniform(5, 50, 8), rng.normal(0, 2, 6)
        a = [np.asarray(o).ravel() for o in f(X[:3], R.T.ravel(), v, w, tau, we)]
        b = [np.asarray(o).ravel() for o in tm.dyn(X[:3], R.T.ravel(), v, w, tau, we, np.ones(8))]
        np.testing.assert_allclose(b[0], a[0], atol=1e-10)
        np.testing.assert_allclose(b[1], a[1], atol=1e-9)


def test_slack_wire_equals_the_rig_without_it(robot):
    """Mask s_i = 0: the dynamics of the 7-wire rig with wire i removed (built independently)."""
    tm = robot.twist
    g = robot.geometry
    rng = np.random.default_rng(1)
    for i in (0, 4, 7):
        keep = [k for k in range(8) if k != i]
        g7 = g.select_wires(keep)
        f7 = Robot(g7).functions["forward_dynamics_twist"]
        X, R, v, w = _state(robot, rng)
        tau, we = rng.uniform(5, 50, 8), rng.normal(0, 2, 6)
        s = np.ones(8)
        s[i] = 0.0
        nud, t_all, _ = (
            np.asarray(o).ravel() for o in tm.dyn(X[:3], R.T.ravel(), v, w, tau, we, s)
        )
        nud7, t7 = (np.asarray(o).ravel() for o in f7(X[:3], R.T.ravel(), v, w, tau[keep], we))
        np.testing.assert_allclose(nud, nud7, atol=1e-10)
        np.testing.assert_allclose(t_all[keep], t7, atol=1e-9)


def test_energy_is_conserved_without_gravity_damping_and_actuation(free_robot):
    pl = sim.Plant(free_robot, 1e-3, substeps=4, unilateral=False)
    pl.set_state(
        free_robot.home + np.r_[0.01, 0, 0, 0, 0.1, 0], [0.05, -0.02, 0.03, 0.2, -0.3, 0.1]
    )
    E0 = sum(pl.energy())
    E = []
    for _ in range(3000):
        pl.step(np.zeros(8), np.zeros(6))
        E.append(sum(pl.energy()))
    assert E0 > 0.1
    assert np.abs(np.array(E) - E0).max() < 1e-10 * E0
    assert pl.negative_tension_steps > 0  # tau = 0: rods push at times, and that is counted


def test_unilateral_wires_never_create_energy(free_robot):
    """Slack phases conserve energy; re-tensioning (inelastic) only removes it."""
    pl = sim.Plant(free_robot, 1e-3, substeps=4, unilateral=True)
    pl.set_state(
        free_robot.home + np.r_[0.01, 0, 0, 0, 0.1, 0], [0.05, -0.02, 0.03, 0.2, -0.3, 0.1]
    )
    E = [sum(pl.energy())]
    for _ in range(3000):
        pl.step(np.zeros(8), np.zeros(6))
        E.append(sum(pl.energy()))
    E = np.array(E)
    assert np.diff(E).max() < 1e-12 * E[0]
    kinds = {e.kind for e in pl.events}
    assert kinds == {"slack", "retension"}
    assert E[-1] < E[0] * (1 - 1e-6)  # some energy went into the re-tension impacts


def test_rk4_converges_at_fourth_order(robot):
    """Trajectory error against a 32-substep reference falls ~16x per halving of the step."""
    rng = np.random.default_rng(3)
    X0 = robot.home + np.r_[0.01, 0.0, -0.01, 0.05, 0.2, -0.05]
    Xd0 = np.r_[0.05, -0.03, 0.02, 0.4, -0.6, 0.3]
    tau = _hold_tau(robot, robot.home) + rng.uniform(-2, 2, 8)

    def final(sub):
        pl = sim.Plant(robot, 0.02, substeps=sub, unilateral=False)
        pl.set_state(X0, Xd0)
        for _ in range(10):
            pl.step(tau, np.zeros(6))
        return pl.x[:18].copy()

    ref = final(32)
    errs = [np.abs(final(s) - ref).max() for s in (1, 2, 4)]
    ratios = [errs[0] / errs[1], errs[1] / errs[2]]
    assert all(11 < r < 22 for r in ratios), (errs, ratios)


def test_rotation_stays_orthonormal(robot):
    pl = sim.Plant(robot, 1e-3, substeps=2, unilateral=False)
    pl.set_state(robot.home, np.r_[0, 0, 0, 1.0, 2.0, -1.5])
    for _ in range(500):
        pl.step(_hold_tau(robot, robot.home), np.zeros(6))
    R = pl.R
    assert np.abs(R.T @ R - np.eye(3)).max() < 1e-14
    assert abs(np.linalg.det(R) - 1.0) < 1e-14


def test_holds_still_under_balancing_forces(robot):
    """tau = a tension set that balances gravity (and an external wrench): nothing moves."""
    X = robot.home + np.r_[0.02, -0.01, 0.03, 0.1, math.radians(30), -0.05]
    w = np.r_[1.0, -0.5, 2.0, 0.1, -0.2, 0.05]
    tau = _hold_tau(robot, X, w_ext=w)
    pl = sim.Plant(robot, 1e-3)
    pl.set_state(X)
    for _ in range(500):
        t_start, lo, hi = pl.step(tau, w)
    assert np.abs(pl.pose - X).max() < 1e-10
    np.testing.assert_allclose(t_start, tau, atol=1e-8)  # at rest tension = actuator force


def test_slack_event_detected_when_commanded(robot):
    """Command wire 1 to pay out actively: it goes slack at once, is reported, and re-tensions."""
    X = robot.home
    tau = _hold_tau(robot, X)
    pl = sim.Plant(robot, 1e-3, substeps=4)
    pl.set_state(X)
    for _ in range(100):
        pl.step(tau, np.zeros(6))
    assert pl.events == []
    bad = tau.copy()
    bad[0] = -200.0
    t_cmd = pl.t
    t_start, lo, hi = pl.step(bad, np.zeros(6))
    slack = [e for e in pl.events if e.kind == "slack"]
    assert len(slack) == 1 and slack[0].wire == 0
    assert slack[0].time == pytest.approx(t_cmd, abs=1e-12)
    assert slack[0].tension < 0
    assert t_start[0] == 0.0 and hi[0] == 0.0  # the plant never reports a negative tension
    for _ in range(20):
        pl.step(bad, np.zeros(6))
    gap = pl.x[18] - pl.robot.lengths(pl.pose)[0]
    assert gap > 0  # the drum paid out more wire than the joint distance: slack length
    for _ in range(2000):
        pl.step(tau, np.zeros(6))
        if any(e.kind == "retension" for e in pl.events):
            break
    assert any(e.kind == "retension" and e.wire == 0 for e in pl.events)


def test_simulation_reports_slack_in_results(robot):
    """A controller that commands slack: SimResult counts it and its times (never hidden)."""

    class Bad:
        name = "bad"

        def reset(self, model, reference, dt, load=None):
            self.tau = _hold_tau(robot, robot.home)

        def step(self, t, X, Xd):
            tau = self.tau.copy()
            if 0.1 <= t < 0.12:
                tau[4] = -300.0
            return tau

    from wdpss_opt.control import SetPoint

    res = sim.simulate(robot, Bad(), SetPoint(robot.home, 0.3), rate=1000.0)
    assert res.slack_events >= 1
    assert res.slack_times[0] == pytest.approx(0.1, abs=1e-9)
    assert np.all(res.tensions >= 0.0)
    assert not res.within_limits()


# ---------------------------------------------------------------------------- sensor
def test_sensor_noise_statistics_and_delay(robot):
    sm = sim.SensorModel(position_noise=1e-3, attitude_noise=math.radians(0.05), delay=3, seed=7)
    sens = sim.Sensor(sm)
    R = rot_zyx_np(np.r_[0.1, 0.4, -0.2])
    rot_err, pos_err, outs = [], [], []
    for k in range(4000):
        p = np.r_[0.0, 0.0, 1.0 + 1e-3 * k]
        X, Xd = sens.measure(p, R, np.zeros(3), np.zeros(3))
        outs.append(X)
        if k >= 3:
            pos_err.append(X[:3] - np.r_[0.0, 0.0, 1.0 + 1e-3 * (k - 3)])
            rot_err.append(so3_log_np(rot_zyx_np(X[3:]) @ R.T))
    pos_err, rot_err = np.array(pos_err), np.array(rot_err)
    np.testing.assert_allclose(pos_err.std(axis=0), 1e-3, rtol=0.06)
    np.testing.assert_allclose(rot_err.std(axis=0), math.radians(0.05), rtol=0.06)
    assert np.abs(pos_err.mean(axis=0)).max() < 1e-4  # delayed by exactly 3 samples


# ---------------------------------------------------------------------------- model errors, input
def test_perturbed_geometry(robot):
    g = robot.geometry
    p = perturbed_geometry(g, attach_error=1e-3, mass_error=0.1, inertia_error=-0.2, rng=4)
    np.testing.assert_allclose(np.linalg.norm(p.attach - g.attach, axis=1), 1e-3, rtol=1e-12)
    np.testing.assert_array_equal(p.base, g.base)
    assert p.mass == pytest.approx(1.1 * g.mass)
    np.testing.assert_allclose(p.inertia, 0.8 * np.asarray(g.inertia))
    assert isinstance(p, Geometry) and Robot(p).n_wires == 8
    with pytest.raises(InputError, match="attach_error"):
        perturbed_geometry(g, attach_error=-1.0)


def test_bad_inputs(robot):
    g0 = dataclasses.replace(robot.geometry, actuator_inertia=np.zeros(8))
    with pytest.raises(InputError, match="unilateral"):
        sim.Plant(Robot(g0), 1e-3)
    with pytest.raises(InputError, match="dt"):
        sim.Plant(robot, 0.0)
    pl = sim.Plant(robot, 1e-3)
    pl.set_state(robot.home)
    with pytest.raises(InputError, match="tau"):
        pl.step(np.full(8, np.nan), np.zeros(6))
    with pytest.raises(InputError, match="delay"):
        sim.SensorModel(delay=1.5)
    with pytest.raises(InputError, match="attitude_noise"):
        sim.SensorModel(attitude_noise=-1.0)
