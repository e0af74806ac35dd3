"""Issue 15: the fast batched paths give the reference paths' numbers.

* Kinematics: ``robot.call`` evaluates lengths, unit vectors, joints and structure matrices of
  batches of at least ``NUMPY_BATCH_MIN`` poses with the numpy kernel
  ``lengths_and_structure_np``; it must equal the CasADi Functions (``Function.map`` evaluated
  through DM, the symbolic home of the formulas) to 1e-14, on the paper rig and on a rig whose
  joints have every coordinate nonzero, and keep the wrappers' error behaviour.
* Polygon tensions: the component-major solver must satisfy ``A t = b`` and the limits, and
  equal a second solver (quadprog, an active-set QP solver) on poses with active limits, for
  W = I, a non-uniform diagonal W and a full W.
"""

from __future__ import annotations

import numpy as np
import pytest
import qpsolvers

from wdpss_opt import tension as T
from wdpss_opt.errors import InputError
from wdpss_opt.geometry import perturbed_geometry
from wdpss_opt.model import Robot
from wdpss_opt.model.kinematics import NUMPY_BATCH_MIN, lengths_and_structure_np
from wdpss_opt.tension import polygon

NAMES = ["lengths", "unit_vectors", "joints", "structure_matrix", "lengths_and_structure"]


@pytest.fixture(scope="module")
def dense(robot) -> Robot:
    """The paper rig with every joint and base moved by 5 cm in a random direction (no zero
    coordinates left: every term of R a_i counts)."""
    return Robot(perturbed_geometry(robot.geometry, attach_error=0.05, base_error=0.05, rng=3))


def _poses(robot, rng, n, ang_deg=85.0, pos=0.3):
    P = np.tile(robot.home, (n, 1))
    P[:, :3] += rng.uniform(-pos, pos, (n, 3))
    P[:, 3:] += np.deg2rad(rng.uniform(-ang_deg, ang_deg, (n, 3)))
    return P


def _casadi(robot, name, P):
    """``robot.functions[name]`` mapped over P and called with DM: outputs in ``call``'s
    shapes ((N, k) vectors, (N, r, c) matrices)."""
    f = robot.functions[name]
    outs = robot.mapped(name, P.shape[0])(P.T)
    outs = outs if isinstance(outs, tuple | list) else [outs]
    res = []
    for k, o in enumerate(outs):
        a = np.asarray(o.full())
        r, c = f.size1_out(k), f.size2_out(k)
        res.append(a.T if c == 1 else a.T.reshape(P.shape[0], c, r).transpose(0, 2, 1))
    return res


@pytest.mark.parametrize("which", ["paper", "dense"])
def test_numpy_kernel_equals_casadi_functions(robot, dense, which):
    rob = robot if which == "paper" else dense
    rng = np.random.default_rng(15)
    P = _poses(rob, rng, 2000)
    P[:5, 3:] = np.deg2rad([[0, 90, 0], [0, -90, 0], [180, 0, -180], [0, 0, 0], [45, 89.9, 30]])
    for name in NAMES:
        got, ref = rob.call(name, P), _casadi(rob, name, P)
        assert len(got) == len(ref)
        for g, r in zip(got, ref, strict=True):
            assert g.shape == r.shape, name
            np.testing.assert_allclose(g, r, rtol=0, atol=1e-14, err_msg=name)
    # one pose at a time (the CasADi Function itself) gives the same numbers
    for k in range(0, 2000, 97):
        np.testing.assert_allclose(rob.structure_matrix(P[k]), rob.structure_matrix(P)[k], 0, 1e-14)
        np.testing.assert_allclose(rob.lengths(P[k]), rob.lengths(P)[k], 0, 1e-14)


def test_kernel_fields_and_small_batches(robot):
    """The kernel's component-major fields are the model's quantities; batches below and above
    the threshold (CasADi map and numpy kernel) agree."""
    rng = np.random.default_rng(2)
    P = _poses(robot, rng, 3 * NUMPY_BATCH_MIN)
    kin = lengths_and_structure_np(robot.geometry, P, joints=True)
    g = robot.geometry
    np.testing.assert_allclose(
        kin.lengths, np.linalg.norm(g.base.T[:, :, None] - kin.joints, axis=0)
    )
    np.testing.assert_allclose(np.linalg.norm(kin.A[:3], axis=0), 1.0, atol=1e-15)
    for n in (1, NUMPY_BATCH_MIN - 1, NUMPY_BATCH_MIN, len(P)):
        l_n, A_n = robot.call("lengths_and_structure", P[:n])
        np.testing.assert_allclose(A_n, kin.A.transpose(2, 0, 1)[:n], rtol=0, atol=1e-14)
        np.testing.assert_allclose(l_n, kin.lengths.T[:n], rtol=0, atol=1e-14)


def test_numpy_batches_keep_the_error_behaviour(robot):
    """A zero-length wire in a large batch names the wire and the pose; NaN and huge inputs
    are refused; a far pose (1e140 m) gives unit vectors towards the bases, as one pose does."""
    g = robot.geometry
    P = np.tile(robot.home, (NUMPY_BATCH_MIN + 10, 1))
    k = NUMPY_BATCH_MIN + 3
    P[k] = 0.0
    P[k, :3] = g.base[5] - g.attach[5]
    assert robot.lengths(P)[k, 5] == 0.0
    with pytest.raises(InputError, match=f"wire {g.wire_names[5]} has length zero") as e:
        robot.structure_matrix(P)
    assert e.value.pose_index == k and e.value.wire_index == 5
    bad = np.tile(robot.home, (NUMPY_BATCH_MIN, 1))
    bad[7, 2] = np.nan
    with pytest.raises(InputError, match="NaN"):
        robot.lengths(bad)
    far = np.zeros((NUMPY_BATCH_MIN, 6))
    far[:, 0] = 1e140
    np.testing.assert_allclose(robot.unit_vectors(far)[:, 0], -1.0)
    np.testing.assert_array_equal(robot.unit_vectors(far)[0], robot.unit_vectors(far[0]))


def _quadprog(spec, A, b):
    return qpsolvers.solve_qp(
        spec.W, -spec.W @ spec.t_ref, A=A, b=b, lb=spec.t_min, ub=spec.t_max, solver="quadprog"
    )


@pytest.mark.parametrize("weights", ["identity", "diagonal", "full"])
def test_polygon_batched_solves_the_qp(robot, weights):
    """Random poses and wrenches, many with limits active: every solved pose balances the
    wrench within the limits and equals quadprog's optimum; quadprog finds no answer where the
    polygon reports infeasible."""
    rng = np.random.default_rng(4)
    N = 250
    P = _poses(robot, rng, N, ang_deg=60.0, pos=0.1)
    A = robot.structure_matrix(P)
    b = -(robot.gravity_wrench(P) + rng.normal(0.0, 40.0, (N, 6)))
    W = {
        "identity": None,
        "diagonal": rng.uniform(0.5, 3.0, 8),
        "full": (lambda M: M @ M.T + 8 * np.eye(8))(rng.normal(size=(8, 8))),
    }[weights]
    t_ref = rng.uniform(30.0, 150.0, 8)
    spec = T.make_spec(robot, W=W, t_ref=t_ref, include_gravity=False)
    status, t, resid, mg, _ = polygon.solve_batch(spec, A, b, P)
    ok = status == "solved"
    assert 0.2 < ok.mean() < 1.0  # some infeasible, most solved
    active = np.any((t[ok] - spec.t_min < 1e-9) | (spec.t_max - t[ok] < 1e-9), axis=1)
    assert active.sum() > 30  # the polygon's sides and corners are exercised
    Ao = A[ok]
    np.testing.assert_allclose(np.einsum("kij,kj->ki", Ao, t[ok]), b[ok], rtol=0, atol=1e-8)
    assert np.all(t[ok] >= spec.t_min) and np.all(t[ok] <= spec.t_max)
    np.testing.assert_allclose(
        resid[ok], np.abs(np.einsum("kij,kj->ki", Ao, t[ok]) - b[ok]).max(1), rtol=0, atol=1e-12
    )
    np.testing.assert_allclose(
        mg[ok], np.minimum(t[ok] - spec.t_min, spec.t_max - t[ok]).min(1), rtol=0, atol=1e-12
    )
    for k in range(N):
        tq = _quadprog(spec, A[k], b[k])
        if ok[k]:
            assert tq is not None
            np.testing.assert_allclose(t[k], tq, rtol=0, atol=1e-6)
        elif status[k] == "infeasible":
            assert tq is None or np.abs(A[k] @ tq - b[k]).max() > 1e-6


def test_polygon_layouts_and_single_pose_agree(robot):
    """The same answers from pose-major A, from the component-major view robot.structure_matrix
    returns, and pose by pose through distribute."""
    rng = np.random.default_rng(5)
    N = 200
    P = _poses(robot, rng, N, ang_deg=60.0, pos=0.1)
    w = rng.normal(0.0, 30.0, (N, 6))
    A_cm = robot.structure_matrix(P)
    assert A_cm.transpose(1, 2, 0).flags.c_contiguous  # the kernel's storage, no copy
    A_pm = np.ascontiguousarray(A_cm)
    a = T.distribute_many(robot, P, w, solver="polygon", A=A_cm)
    b = T.distribute_many(robot, P, w, solver="polygon", A=A_pm)
    c = T.distribute_many(robot, P, w, solver="polygon")
    for other in (b, c):
        np.testing.assert_array_equal(a.status, other.status)
        np.testing.assert_allclose(a.tensions, other.tensions, rtol=0, atol=1e-10)
    for k in range(0, N, 41):
        r = T.distribute(robot, P[k], w[k], solver="polygon")
        assert r.status == a.status[k]
        np.testing.assert_allclose(r.tensions, a.tensions[k], rtol=0, atol=1e-10)


def test_orthonormal_rows_against_cholesky(robot):
    """Modified Gram-Schmidt: Y has orthonormal rows, L Y = A with L the Cholesky factor of
    A A^T (numpy's), and z = L^-1 r."""
    rng = np.random.default_rng(6)
    P = _poses(robot, rng, 200)
    A = robot.structure_matrix(P)
    r = rng.normal(size=(200, 6))
    R = np.concatenate([A, r[:, :, None]], axis=2).transpose(1, 2, 0).copy()
    ok = polygon._orthonormal_rows_t(R)
    assert ok.all()
    Y, z = R[:, :8].transpose(2, 0, 1), R[:, 8].T
    np.testing.assert_allclose(
        Y @ Y.transpose(0, 2, 1), np.broadcast_to(np.eye(6), (200, 6, 6)), atol=1e-13
    )
    L = np.linalg.cholesky(A @ A.transpose(0, 2, 1))
    np.testing.assert_allclose(L @ Y, A, rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.einsum("kij,kj->ki", L, z), r, rtol=0, atol=1e-12)
