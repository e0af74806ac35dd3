"""Wire faults in the simulator: a break equals the rig without that wire, a stuck winch holds
its length, and a stuck rod conserves energy (``docs/tracking.md``, "A wire breaks")."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from wdpss_opt import sim
from wdpss_opt.errors import InputError
from wdpss_opt.model import Robot
from wdpss_opt.sim import WireFault
from wdpss_opt.tension import distribute

X_HOLD = np.r_[0.0, 0.0, 1.0, 0.0, 0.3, 0.0]


def _hold(robot, X, t_min=None, t_max=None):
    res = distribute(robot, X, t_ref=np.full(robot.n_wires, 40.0), t_min=t_min, t_max=t_max)
    return res.tensions


@pytest.fixture(scope="module")
def free_robot(robot):
    """No gravity, an offset centre of mass (as the plant's energy test)."""
    g = dataclasses.replace(robot.geometry, gravity=np.zeros(3), com=np.array([0.03, -0.01, 0.02]))
    return Robot(g)


@pytest.mark.parametrize("i", [0, 4])
def test_break_at_zero_equals_the_rig_without_the_wire(robot, i):
    """Wire i broken at t = 0 on the 8-wire plant: the trajectory of the 7-wire plant built from
    ``select_wires`` (an independent model), same commands on the other wires, to 1e-9."""
    keep = [k for k in range(8) if k != i]
    r7 = Robot(robot.geometry.select_wires(keep))
    rng = np.random.default_rng(i)
    tau = _hold(robot, X_HOLD) + rng.uniform(-3, 3, 8)
    Xd0 = np.r_[0.01, -0.02, 0.0, 0.05, 0.1, -0.05]
    p8 = sim.Plant(robot, 2e-3, substeps=2, unilateral=False)
    p7 = sim.Plant(r7, 2e-3, substeps=2, unilateral=False)
    p8.set_state(X_HOLD, Xd0)
    p7.set_state(X_HOLD, Xd0)
    p8.apply_fault(WireFault(i, 0.0, "break"))
    x0 = p8.x[:18].copy()
    for _ in range(100):
        t8 = p8.step(tau, np.zeros(6))[0]
        t7 = p7.step(tau[keep], np.zeros(6))[0]
        np.testing.assert_allclose(t8[keep], t7, atol=1e-7)
        assert t8[i] == 0.0
    np.testing.assert_allclose(p8.x[:18], p7.x[:18], atol=1e-9)
    assert np.abs(p8.x[:18] - x0).max() > 1e-3  # it moved: a real comparison


def test_stuck_wire_keeps_its_length_while_taut(robot):
    """A stuck winch: its drum length stays put and, while taut, the wire's geometric length
    equals it to 1e-9 m (the holding constraint solved exactly in the RK4 stages)."""
    i = 2
    tau = _hold(robot, X_HOLD) + np.r_[2.0, -2.0, 0, 1.0, 0, 0, 0, 0]
    pl = sim.Plant(robot, 1e-3, substeps=4)
    pl.set_state(X_HOLD, np.r_[0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    pl.apply_fault(WireFault(i, 0.0, "stuck"))
    held = pl.x[18 + i]
    lengths = []
    for _ in range(300):
        tens = pl.step(tau, np.zeros(6))[0]
        lengths.append(float(pl.lengths_rates(pl.x)[0][i]))
        assert pl.s[i] == 1 and tens[i] > 0
    assert pl.x[18 + i] == held and pl.x[18 + 8 + i] == 0.0
    np.testing.assert_allclose(lengths, held, atol=1e-9)
    # the others moved: the held wire's length is a constraint, not a frozen body
    assert np.ptp(pl.lengths_rates(pl.x)[0] - robot.call("lengths", X_HOLD)[0]) > 1e-4


def test_stuck_rod_conserves_energy(free_robot):
    """Bilateral rods, no gravity, no actuation (the plant's energy test) with one drum held
    from the start: the held rod's force is a constraint force (no work), so the energy of the
    body and the free drums is conserved to 1e-10 of itself."""
    pl = sim.Plant(free_robot, 1e-3, substeps=4, unilateral=False)
    pl.set_state(
        free_robot.home + np.r_[0.01, 0, 0, 0, 0.1, 0], [0.05, -0.02, 0.03, 0.2, -0.3, 0.1]
    )
    pl.apply_fault(WireFault(3, 0.0, "stuck"))  # the onset impulse is inelastic: start after it
    E0 = sum(pl.energy())
    E = []
    for _ in range(500):
        pl.step(np.zeros(8), np.zeros(6))
        E.append(sum(pl.energy()))
    assert E0 > 0.1
    assert np.abs(np.array(E) - E0).max() < 1e-10 * E0


def test_faults_are_checked_and_recorded(robot, tmp_path):
    from wdpss_opt.control import SetPoint
    from wdpss_opt.control.ctc import FeedForward

    ref = SetPoint(X_HOLD, 0.02)
    with pytest.raises(InputError, match="wire 9 out of range"):
        sim.simulate(robot, FeedForward(), ref, faults=[WireFault(8, 0.0)])
    with pytest.raises(InputError, match="not before the end"):
        sim.simulate(robot, FeedForward(), ref, faults=[WireFault(1, 0.5)])
    with pytest.raises(InputError, match="kind"):
        WireFault(1, 0.0, "frayed")
    res = sim.simulate(robot, FeedForward(), ref, faults=[WireFault(1, 0.0101, "break")])
    assert res.faults == [{"wire": 2, "kind": "break", "time": pytest.approx(0.011),
                           "requested": 0.0101}]  # fmt: skip
    assert np.all(res.tensions[11:, 1] == 0.0) and np.all(res.tensions[:11, 1] > 1.0)
    back = sim.SimResult.load_npz(res.save_npz(tmp_path / "f.npz"))
    assert back.faults == res.faults


def _elastic_pair(robot, keep, c, dt=1e-3, substeps=8):
    """An 8-wire and a kept-wires elastic plant at X_HOLD, same dampers, same stretch."""
    r7 = Robot(robot.geometry.select_wires(keep))
    t0 = _hold(robot, X_HOLD)
    Xd0 = np.r_[0.01, -0.02, 0.0, 0.05, 0.1, -0.05]
    p8 = sim.ElasticPlant(robot, dt, substeps, damping=c)
    p7 = sim.ElasticPlant(r7, dt, substeps, damping=c[keep])
    p8.set_state(X_HOLD, Xd0, tensions=t0)
    p7.set_state(X_HOLD, Xd0, tensions=t0[keep])
    return p8, p7, t0


@pytest.mark.parametrize("i", [1, 5])
def test_elastic_break_at_zero_equals_the_rig_without_the_wire(robot, i):
    """The elastic plant with wire i broken at t = 0: body, drums and springs of the other
    wires follow the 7-wire elastic plant built from ``select_wires`` (an independent model)
    to 1e-9; the broken wire's drum runs free under its motor force, m L'' = -tau - b L'
    (closed form: L' = (L'_0 + tau/b) e^(-b t / m) - tau/b, or L'_0 - tau t / m for b = 0)."""
    keep = [k for k in range(8) if k != i]
    c = np.linspace(20.0, 55.0, 8)
    p8, p7, t0 = _elastic_pair(robot, keep, c)
    p8.apply_fault(WireFault(i, 0.0, "break"))
    tau = t0 + np.random.default_rng(i).uniform(-3, 3, 8)
    n = 8
    L0, Ld0 = p8.x[18 + i], p8.x[18 + n + i]
    x0 = p8.x[:18].copy()
    steps = 150
    for _ in range(steps):
        t8 = p8.step(tau, np.zeros(6))[0]
        t7 = p7.step(tau[keep], np.zeros(6))[0]
        np.testing.assert_allclose(t8[keep], t7, atol=1e-7)
        assert t8[i] == 0.0
    np.testing.assert_allclose(p8.x[:18], p7.x[:18], atol=1e-9)
    np.testing.assert_allclose(p8.x[18 : 18 + n][keep], p7.x[18 : 18 + 7], atol=1e-9)
    np.testing.assert_allclose(p8.x[18 + n :][keep], p7.x[18 + 7 :], atol=1e-9)
    assert np.abs(p8.x[:18] - x0).max() > 1e-3  # it moved: a real comparison
    m, b = robot.geometry.actuator_inertia[i], robot.geometry.actuator_damping[i]
    T = steps * p8.dt
    if b > 0:
        k = b / m
        ld = (Ld0 + tau[i] / b) * np.exp(-k * T) - tau[i] / b
        L = L0 - tau[i] / b * T + (Ld0 + tau[i] / b) * (1 - np.exp(-k * T)) / k
    else:
        ld, L = Ld0 - tau[i] / m * T, L0 + Ld0 * T - 0.5 * tau[i] / m * T**2
    assert p8.x[18 + n + i] == pytest.approx(ld, abs=1e-9)
    assert p8.x[18 + i] == pytest.approx(L, abs=1e-10)


def test_elastic_all_winches_stuck_equal_the_locked_plant(robot):
    """Every winch stuck at t = 0 on the elastic plant: the locked-winch plant
    (``ElasticPlant(..., locked=True)``, L fixed, tau ignored) from the same state, to 1e-9;
    the held lengths never move."""
    c = np.full(8, 30.0)
    t0 = _hold(robot, X_HOLD)
    Xd0 = np.r_[0.0, 0.01, 0.0, 0.0, -0.05, 0.02]
    free = sim.ElasticPlant(robot, 1e-3, 8, damping=c)
    lock = sim.ElasticPlant(robot, 1e-3, 8, damping=c, locked=True)
    free.set_state(X_HOLD, Xd0, tensions=t0)
    lock.set_state(X_HOLD, Xd0, tensions=t0)
    for w in range(8):
        free.apply_fault(WireFault(w, 0.0, "stuck"))
    held = free.x[18:26].copy()
    np.testing.assert_array_equal(held, lock.x[18:26])
    tau = t0 + 5.0  # ignored by both: the drums do not move
    for _ in range(150):
        tf = free.step(tau, np.zeros(6))[0]
        tl = lock.step(tau, np.zeros(6))[0]
        np.testing.assert_allclose(tf, tl, atol=1e-7)
    np.testing.assert_allclose(free.x[:18], lock.x[:18], atol=1e-9)
    np.testing.assert_array_equal(free.x[18:26], held)
    assert np.abs(free.x[12:18]).max() > 1e-3  # the body moves on the springs
