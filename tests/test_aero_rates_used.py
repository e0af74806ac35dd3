"""The rate-dependent aero wrench reaches every user: the planner's collocation point, the
simulator's plant load and the controllers' believed load (measured rates; the MPC and the
computed-torque feed-forward along the reference's rates), each against ``AeroModel.wrench`` at
the state it should see."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wdpss_opt import sim
from wdpss_opt.control.reference import Oscillation
from wdpss_opt.control.registry import make_controller
from wdpss_opt.loads import default_aero
from wdpss_opt.planning.nlp import point_function
from wdpss_opt.rotations import euler_rates_np

V = 28.8


class Spy:
    """A load that records every state it is asked about and returns the aero wrench there."""

    def __init__(self) -> None:
        self.calls: list[tuple[float, np.ndarray, np.ndarray]] = []
        self.aero = default_aero()

    def __call__(self, t: float, X: np.ndarray, Xd: np.ndarray) -> np.ndarray:
        self.calls.append((float(t), np.array(X, float), np.array(Xd, float)))
        return self.aero.wrench(X, V, Xd)


def test_planner_point_uses_the_moving_wrench(robot):
    """The collocation point's residual equals Eq. 6 with w = aero(X, Xd, V) (rates included)."""
    f = point_function(robot, True, None)
    rng = np.random.default_rng(3)
    aero = default_aero()
    for _ in range(5):
        X = robot.home + np.r_[rng.normal(0, 0.02, 3), rng.normal(0, 0.4, 3)]
        Xd, a = rng.normal(0, 0.5, 6), rng.normal(0, 1.0, 6)
        tau = rng.uniform(20, 150, robot.n_wires)
        r = np.array(f(X, Xd, a, tau, V)[0]).ravel()
        w = aero.wrench(X, V, Xd)
        np.testing.assert_allclose(r, robot.residual(X, Xd, a, tau, w), rtol=1e-12, atol=1e-10)
        assert not np.allclose(w, aero.wrench(X, V))  # the rates do change it


@pytest.mark.parametrize("name", ["ctc", "mpc", "pd-qp", "paper-pd"])
def test_simulator_and_controllers_pass_the_true_and_measured_rates(robot, name):
    """A short pitch oscillation: the plant's load is called at the recorded true state (Euler
    rates from the recorded twist); the controller's at the measured state it was stepped with
    or along the reference (times, poses and rates of ``reference.sample``)."""
    ref = Oscillation(0.3, math.radians(3.0), 2.0, 1, "pitch", robot.home)
    plant, believed = Spy(), Spy()
    res = sim.simulate(
        robot,
        make_controller(name),
        ref,
        0.05,
        rate=500.0,
        load=plant,
        controller_load=believed,
        clearances=False,
    )
    assert res.diverged_at is None
    assert len(plant.calls) == len(res.t)
    for k, (t, X, Xd) in enumerate(plant.calls):
        assert t == pytest.approx(res.t[k], abs=1e-15)
        np.testing.assert_array_equal(X, res.X[k])
        om = res.twist[k, 3:]
        np.testing.assert_allclose(Xd, np.r_[res.twist[k, :3], euler_rates_np(X[3:], om)], 1e-14)
    # every believed-load call is at a state the controller saw or a reference state
    seen = {round(t, 9) for t in res.t}
    on_reference = 0
    for t, X, Xd in believed.calls:
        Xr, Xdr, _, _ = ref.sample(min(t, ref.duration))
        if np.allclose(X, Xr, atol=1e-12) and np.allclose(Xd, Xdr, atol=1e-12):
            on_reference += 1
        else:  # the measured state of a step: the plant's true state (no sensor noise here)
            k = int(round(t * 500.0))
            assert round(t, 9) in seen
            np.testing.assert_allclose(X, res.X[k], atol=1e-12)
            np.testing.assert_allclose(Xd[:3], res.twist[k, :3], atol=1e-12)
    assert len(believed.calls) >= len(res.t)
    if name in ("ctc", "mpc"):  # reference feed-forward with the reference's rates
        assert on_reference > 0
