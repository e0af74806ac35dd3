"""Property test (issue 11): no public entry point of the model, tension, loads, balance and
workspace modules lets a non-wdpss_opt exception escape on bad arguments, and none returns a
non-finite number as an answer.

Every argument is drawn from: float arrays of random shapes (right and wrong), with NaN, inf,
huge and tiny entries; text, complex, boolean and object arrays; None; ragged lists. Each call
either returns finite results of the right shape (tensions reported solved within their
limits and balancing the wrench) or raises a :class:`wdpss_opt.errors.WdpssError` subclass.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from conftest import PAPER
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from wdpss_opt import balance, loads
from wdpss_opt import tension as T
from wdpss_opt import workspace as ws
from wdpss_opt.errors import WdpssError
from wdpss_opt.model import Robot
from wdpss_opt.model.kinematics import FKResult

ROBOT = Robot.from_file(PAPER)
N_WIRES = ROBOT.n_wires
SETTINGS = settings(
    max_examples=25,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)

_floats = st.one_of(
    st.floats(-2.0, 2.0),
    st.sampled_from([0.0, 1.0, -1.0, np.nan, np.inf, -np.inf, 1e300, -1e300, 1e-300, 1e20]),
    st.floats(allow_nan=True, allow_infinity=True),
)


def _shapes(widths):
    return st.one_of(
        st.sampled_from([(), (0,), (0, 6)]),
        st.sampled_from(widths).map(lambda w: (w,)),
        st.tuples(st.integers(0, 3), st.sampled_from(widths)),
        hnp.array_shapes(min_dims=1, max_dims=3, max_side=9),
    )


def _float_arrays(widths, base=None):
    arr = hnp.arrays(np.float64, _shapes(widths), elements=_floats)
    if base is None:
        return arr
    # mostly near a valid value, some entries replaced by bad ones
    near = hnp.arrays(np.float64, st.just(base.shape), elements=st.floats(-0.05, 0.05)).map(
        lambda d: base + d
    )
    return st.one_of(near, near, arr)


_weird = st.one_of(
    st.none(),
    st.text(max_size=5),
    st.just("home"),
    st.just([[0.0, 1.0], [2.0]]),
    hnp.arrays(
        np.complex128, st.sampled_from([(6,), (8,)]), elements=st.complex_numbers(max_magnitude=2)
    ),
    hnp.arrays(np.bool_, st.sampled_from([(6,), (8,)])),
    st.just(np.array([0, 0, 1, 0, "a", 0], dtype=object)),
    st.just(np.array([0, 0, 1, 0, None, 0, 0, 0], dtype=object)),
    st.just(10**400),
)


def arg(widths, base=None):
    return st.one_of(_float_arrays(widths, base), _weird)


POSE = arg([6], ROBOT.home)
WIRES = arg([N_WIRES], ROBOT.lengths(ROBOT.home))
TENSION = arg([N_WIRES], np.full(N_WIRES, 50.0))
WRENCH = arg([6], np.zeros(6))


def _check_finite(out, path="result"):
    """Every number in the result is finite (margins of unsolved tension results may be
    -inf: the wrench is outside the range of A, as documented)."""
    if isinstance(out, tuple):
        for k, o in enumerate(out):
            _check_finite(o, f"{path}[{k}]")
    elif isinstance(out, np.ndarray):
        assert out.dtype.kind == "f" and np.all(np.isfinite(out)), path
    elif isinstance(out, T.TensionResult):
        _check_tension(out.status, out.tensions, out.residual, out.margin, out.message)
    elif isinstance(out, T.TensionBatch):
        assert out.tensions.shape == (len(out), N_WIRES)
        for k in range(len(out)):
            r = out.result(k)
            _check_tension(r.status, r.tensions, r.residual, r.margin, r.message)
    elif isinstance(out, FKResult):
        assert out.X.shape == (6,) and np.all(np.isfinite(out.X))
        assert np.isfinite(out.residual_max) and np.isfinite(out.residual_rms)
    elif isinstance(out, balance.AeroEstimate):
        _check_finite((out.wrench, out.covariance), path)
    elif isinstance(out, ws.WorkspaceResult):
        for s in out.sweeps.values():
            assert not np.any(np.isnan(s.margin)) and np.all(np.isfinite(s.tensions))
    else:  # pragma: no cover - a new result type must be added here
        raise AssertionError(f"unexpected result type {type(out)}")


def _check_tension(status, t, residual, margin, message):
    assert t.shape == (N_WIRES,) and np.all(np.isfinite(t)), (status, t)
    assert not np.isnan(margin) and not np.isnan(residual)
    if status == "solved":
        assert np.isfinite(margin) and margin >= 0 and residual <= 1e-3, (margin, residual)
    else:
        assert message


def _call(f, *args, **kwargs):
    """f(...) returns finite results or raises a WdpssError (anything else fails the test)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            out = f(*args, **kwargs)
        except WdpssError:
            return None
    _check_finite(out)
    return out


@SETTINGS
@given(X=POSE)
def test_robot_kinematic_wrappers(X):
    for name, width in (("lengths", (N_WIRES,)), ("structure_matrix", (6, N_WIRES))):
        out = _call(getattr(ROBOT, name), X)
        if out is not None:
            assert out.shape[-len(width) :] == width and out.ndim in (len(width), len(width) + 1)


@SETTINGS
@given(X=POSE, Xd=WRENCH, tau=TENSION, w=st.one_of(st.none(), WRENCH))
def test_robot_dynamics_wrappers(X, Xd, tau, w):
    for f in (ROBOT.forward_dynamics, ROBOT.tensions):
        out = _call(f, X, Xd, tau, w)
        if out is not None:
            assert out.shape[-1] in (6, N_WIRES)
    _call(ROBOT.inverse_dynamics, X, Xd, Xd, w)


@SETTINGS
@given(
    lengths=WIRES,
    near=st.one_of(st.none(), POSE),
    method=st.sampled_from(["auto", "closed", "numeric"]),
    tol=st.one_of(st.just(1e-3), _floats, st.text(max_size=2)),
)
def test_forward_kinematics(lengths, near, method, tol):
    res = _call(ROBOT.fk, lengths, near=near, method=method, tol=tol)
    if res is not None:  # an accepted pose reproduces the lengths within tol
        ell = np.asarray(lengths, dtype=float)
        rms = np.sqrt(np.mean((ROBOT.lengths(res.X) - ell) ** 2))
        assert rms <= float(tol) * (1 + 1e-9) + 1e-12


@SETTINGS
@given(
    X=POSE,
    w=st.one_of(st.none(), WRENCH),
    solver=st.sampled_from(["osqp", "polygon", "quadprog"]),
    t_min=st.one_of(st.none(), arg([N_WIRES], np.full(N_WIRES, 1.0))),
    t_max=st.one_of(st.none(), arg([N_WIRES], np.full(N_WIRES, 200.0))),
    W=st.one_of(st.none(), arg([N_WIRES], np.ones(N_WIRES))),
)
def test_distribute(X, w, solver, t_min, t_max, W):
    r = _call(T.distribute, ROBOT, X, w_ext=w, solver=solver, t_min=t_min, t_max=t_max, W=W)
    if r is not None and r.ok:  # solved: the wrench is balanced (checked independently)
        b = -(ROBOT.gravity_wrench(X) + (0.0 if w is None else np.asarray(w, dtype=float)))
        A = ROBOT.structure_matrix(X)
        scale = max(1.0, float(np.abs(r.tensions).max()))
        assert np.abs(A @ r.tensions - b).max() <= 1e-8 * scale


@SETTINGS
@given(
    P=arg([6], np.tile(ROBOT.home, (3, 1))),
    w=st.one_of(st.none(), WRENCH, arg([6], np.zeros((3, 6)))),
    solver=st.sampled_from(["osqp", "polygon"]),
    A=st.one_of(st.none(), arg([N_WIRES], ROBOT.structure_matrix(np.tile(ROBOT.home, (3, 1))))),
)
def test_distribute_many(P, w, solver, A):
    b = _call(T.distribute_many, ROBOT, P, w_ext=w, solver=solver, A=A)
    if b is not None:
        assert len(b) == np.asarray(P).reshape(-1, 6).shape[0]


@SETTINGS
@given(X=POSE, w=st.one_of(st.none(), WRENCH), A=st.one_of(st.none(), arg([N_WIRES])))
def test_tension_solver(X, w, A):
    _call(lambda: T.TensionSolver(ROBOT).solve(X, w, A))


@SETTINGS
@given(X=POSE, Xd=st.one_of(st.none(), WRENCH), V=st.one_of(st.just(0.0), _floats, _weird))
def test_loads(X, Xd, V):
    _call(loads.gravity_wrench, ROBOT, X)
    _call(loads.inertial_wrench, ROBOT, X, Xd, Xd)
    _call(loads.actuator_forces, ROBOT, X, Xd, Xd)
    _call(loads.extra_wrench, ROBOT, X, Xd, None, V)
    _call(loads.wrench_to_balance, ROBOT, X, Xd, None, V)


@SETTINGS
@given(X=POSE, t=TENSION, sigma_t=st.one_of(st.just(0.5), _floats, TENSION), sigma_X=POSE)
def test_balance(X, t, sigma_t, sigma_X):
    _call(balance.estimate_aero, ROBOT, X, t, sigma_t=sigma_t, sigma_X=sigma_X)


@settings(max_examples=8, deadline=None, derandomize=True)
@given(
    wind=st.one_of(st.just(0.0), _floats, _weird),
    t_max=st.one_of(st.none(), st.sampled_from([150.0, 1e9, np.nan, -1.0, 1e20])),
    points=st.one_of(st.just(5), st.sampled_from([2, 3.5, -1, 10**12, np.nan, "5"])),
    tol_deg=st.sampled_from([1.0, 0.0, -1.0, np.nan, 1e-300]),
)
def test_workspace(wind, t_max, points, tol_deg):
    res = _call(
        ws.analyse,
        ROBOT,
        wind,
        t_max=t_max,
        sweep_points=points,
        map_points=2,
        maps=False,
        tol_deg=tol_deg,
        progress=False,
    )
    if res is not None:
        for s in res.sweeps.values():
            assert s.feasible.shape == (int(points),)
            assert not np.any(np.isnan(s.margin))


@pytest.mark.parametrize(
    "case",
    [
        lambda: T.distribute(ROBOT, "home"),
        lambda: T.distribute(ROBOT, ROBOT.home + 0j),
        lambda: ROBOT.fk(np.full(N_WIRES, 1e300)),
        lambda: ROBOT.fk(ROBOT.lengths(ROBOT.home), tol=np.nan),
        lambda: ROBOT.lengths("abc"),
        lambda: balance.estimate_aero(ROBOT, "x", np.ones(N_WIRES)),
        lambda: loads.aero_wrench(ROBOT.home, 1e300),
    ],
)
def test_issue_cases_raise_input_errors(case):
    """The reported cases, each an InputError / KinematicsError (a WdpssError)."""
    with pytest.raises(WdpssError):
        case()
