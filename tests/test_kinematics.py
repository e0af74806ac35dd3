"""Forward kinematics: FK(IK(X)) = X, every branch reproduces the lengths, noisy and bad input."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import LITERAL, PAPER
from hypothesis import given, settings
from hypothesis import strategies as st

from wdpss_opt import InputError, KinematicsError, Robot
from wdpss_opt.errors import TopologyError

RNG = np.random.default_rng(7)
_ROBOT = Robot.from_file(PAPER)


def _poses(robot, n):
    return robot.home + np.hstack(
        [RNG.uniform(-0.1, 0.1, (n, 3)), np.deg2rad(RNG.uniform(-30, 30, (n, 3)))]
    )


def _wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


def test_closed_form_roundtrip_1000_poses(robot):
    poses = _poses(robot, 1000)
    L = robot.lengths(poses)
    err = max(
        np.abs(robot.fk(lens, near=X, method="closed").X - X).max()
        for X, lens in zip(poses, L, strict=True)
    )
    assert err <= 1e-9, err


def test_numeric_roundtrip_1000_poses(robot):
    poses = _poses(robot, 1000)
    L = robot.lengths(poses)
    errs = []
    for X, lens in zip(poses, L, strict=True):
        res = robot.fk(lens, method="numeric")  # from the home pose, not from the answer
        assert res.converged
        errs.append(np.abs(np.r_[res.X[:3] - X[:3], _wrap(res.X[3:] - X[3:])]).max())
    assert max(errs) <= 1e-8, max(errs)


def test_every_branch_reproduces_lengths_and_the_paper_count(robot):
    X = robot.home + np.r_[0.03, -0.02, 0.05, 0.1, 0.4, -0.2]
    L = robot.lengths(X)
    branches = robot.fk_all(L)
    exact = [b for b in branches if b.residual < 1e-10]
    # nose and tail each up to a mirror image (paper: 4 solutions, of which the two that put
    # both joints on one point or at the wrong distance fail), times two roll branches
    assert len(exact) == 4
    for b in exact:
        np.testing.assert_allclose(robot.lengths(b.X), L, atol=1e-10)
    assert any(np.abs(b.X - X).max() < 1e-10 for b in exact)
    # the branches are physically distinct poses
    P = [robot.joints(b.X) for b in exact]
    assert min(np.abs(P[i] - P[j]).max() for i in range(4) for j in range(i)) > 0.1


def test_nearest_branch_follows_the_hint(robot):
    X = robot.home + np.r_[0.0, 0.0, 0.0, 0.0, 0.3, 0.0]
    L = robot.lengths(X)
    for b in robot.fk_all(L):
        if b.residual < 1e-10:
            got = robot.fk(L, near=b.X + 1e-3, method="closed")
            np.testing.assert_allclose(got.X, b.X, atol=1e-9)


def test_noisy_lengths_error_bounded_by_conditioning(robot):
    sigma = 1e-4  # 0.1 mm
    worst_ratio, errs = 0.0, []
    for X in _poses(robot, 200):
        L = robot.lengths(X)
        noise = RNG.normal(scale=sigma, size=8)
        res = robot.fk(L + noise, near=robot.home)
        dX = np.r_[res.X[:3] - X[:3], _wrap(res.X[3:] - X[3:])]
        J = robot.length_jacobian(X)
        bound = np.linalg.norm(noise) / np.linalg.svd(J, compute_uv=False)[-1]
        worst_ratio = max(worst_ratio, np.linalg.norm(dX) / bound)
        errs.append(np.abs(dX))
        # the least-squares pose fits the noisy lengths at least as well as the true one
        assert res.residual_rms <= np.sqrt(np.mean(noise**2)) + 1e-12
    assert worst_ratio <= 1.05
    errs = np.array(errs)
    print(
        f"0.1 mm noise: max position error {errs[:, :3].max() * 1e3:.3f} mm, "
        f"max angle error {np.rad2deg(errs[:, 3:].max()):.4f} deg"
    )
    assert errs[:, :3].max() < 1e-3 and np.rad2deg(errs[:, 3:].max()) < 0.2


def test_impossible_lengths_raise(robot):
    L = robot.lengths(robot.home)
    with pytest.raises(KinematicsError, match="non-finite"):
        robot.fk(np.r_[L[:7], np.nan])
    with pytest.raises(KinematicsError, match="positive"):
        robot.fk(np.r_[L[:7], -1.0])
    bad = L.copy()
    bad[4] += 0.2  # one wing wire 20 cm too long: no rigid pose fits
    with pytest.raises(KinematicsError, match="inconsistent"):
        robot.fk(bad, method="numeric")
    with pytest.raises(KinematicsError):
        robot.fk(bad)
    with pytest.raises(KinematicsError, match="do not meet"):
        robot.fk_all(np.r_[0.1, L[1], 0.1, L[3:6], 0.1, L[7]])
    with pytest.raises(InputError, match="shape"):
        robot.fk(L[:6])
    with pytest.raises(InputError, match="method"):
        robot.fk(L, method="magic")


def test_topology_required_for_closed_form(robot):
    g = robot.geometry
    import dataclasses

    attach = g.attach.copy()
    attach[2] += [0.01, 0.0, 0.0]  # wire 3 no longer shares the nose joint
    other = Robot(dataclasses.replace(g, attach=attach))
    X = other.home + np.r_[0.01, 0, 0, 0, 0.1, 0]
    with pytest.raises(TopologyError):
        other.fk_all(other.lengths(X))
    res = other.fk(other.lengths(X))  # auto falls back to the numeric solver
    assert res.method == "numeric" and np.abs(res.X - X).max() < 1e-8


def test_literal_geometry_fk_still_works():
    lit = Robot.from_file(LITERAL)
    X = lit.home + np.r_[0, 0, 0, 0.0, 0.2, 0.1]
    res = lit.fk(lit.lengths(X), near=X, method="closed")
    np.testing.assert_allclose(res.X, X, atol=1e-9)


@settings(max_examples=60, deadline=None)
@given(
    dp=st.lists(st.floats(-0.1, 0.1), min_size=3, max_size=3),
    da=st.lists(st.floats(-60.0, 60.0), min_size=3, max_size=3),
)
def test_fk_roundtrip_property(dp, da):
    rob = _ROBOT
    X = rob.home + np.r_[dp, np.deg2rad(da)]
    res = rob.fk(rob.lengths(X), near=X)
    assert np.abs(res.X - X).max() <= 1e-9


# --------------------------------------------------------------------------- issue 11
@pytest.mark.parametrize("offset", [0.005, 0.02, 1.0])
def test_closed_form_checks_the_tolerance(robot, offset):
    """Issue 11: method="closed" returned a pose 9.97 mm off (home + 5 mm) or 1.15 m off
    (+1 m) with converged=True. The closed form fits 6 of the 8 lengths; the RMS over all 8
    is now checked against tol: the error reports the RMS of the branch it picked, equal to
    the one computed here from fk_all's branches."""
    ell = robot.lengths(robot.home) + offset
    branches = robot.fk_all(ell)
    with pytest.raises(KinematicsError, match="inconsistent") as e:
        robot.fk(ell, method="closed")
    rms = [np.sqrt(np.mean((robot.lengths(b.X) - ell) ** 2)) for b in branches]
    assert e.value.rms == pytest.approx(min(rms, key=lambda r: abs(r - e.value.rms)), rel=1e-12)
    assert e.value.rms > e.value.tol == 1e-3
    assert e.value.rms >= 0.5 * offset  # the lengths are about offset off
    # a loose enough tol accepts the same branch and reports its residuals
    res = robot.fk(ell, method="closed", tol=2 * e.value.rms)
    assert res.residual_rms == pytest.approx(e.value.rms, rel=1e-12)
    assert res.residual_max == pytest.approx(np.abs(robot.lengths(res.X) - ell).max())


def test_closed_form_consistent_lengths_still_pass(robot):
    X = robot.home + np.r_[0.02, -0.01, 0.03, 0.1, 0.2, -0.1]
    res = robot.fk(robot.lengths(X), method="closed", tol=1e-9)
    assert np.abs(res.X - X).max() <= 1e-9 and res.converged and res.residual_rms <= 1e-9


BAD_FK = [
    (dict(lengths=np.full(8, 1e300)), KinematicsError, "wire 1: length 1e+300 m is above"),
    (dict(lengths="abc"), InputError, "lengths: expected real numbers, got text"),
    (dict(lengths=np.ones(8) + 0j), InputError, "lengths: expected real numbers, got complex"),
    (dict(lengths=[None] * 8), KinematicsError, "lengths contain non-finite values"),
    (dict(tol=float("nan")), InputError, "tol: expected a finite positive"),
    (dict(tol=-1.0), InputError, "tol: expected a finite positive"),
    (dict(tol=0.0), InputError, "tol: expected a finite positive"),
    (dict(tol="1mm"), InputError, "tol: expected a positive number"),
    (dict(near="home"), InputError, "near: expected real numbers, got text"),
    (dict(near=np.full(6, np.inf)), InputError, "near: expected a finite pose"),
    (dict(method=3), InputError, "method: 3 is not one of"),
]


@pytest.mark.parametrize(("kw", "exc", "message"), BAD_FK)
@pytest.mark.parametrize("method", ["auto", "closed", "numeric"])
def test_fk_bad_arguments(robot, kw, exc, message, method):
    """Issue 11: lengths of 1e300 ('SVD did not converge'), non-numeric arguments, tol NaN
    ('min() arg is an empty sequence') or negative: typed errors naming the argument."""
    args = dict(lengths=robot.lengths(robot.home), method=method) | kw
    with pytest.raises(exc) as e:
        robot.fk(args.pop("lengths"), **args)
    assert type(e.value) is exc and str(e.value).startswith(message), str(e.value)
