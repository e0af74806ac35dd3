"""Tension distribution: three solvers agree, feasibility matches an independent LP, invariances."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import LITERAL
from scipy.optimize import linprog

from wdpss_opt import tension as T
from wdpss_opt.errors import InfeasibleError, InputError
from wdpss_opt.model import Robot
from wdpss_opt.rotations import rot_zyx_np


@pytest.fixture(scope="module")
def literal() -> Robot:
    return Robot.from_file(LITERAL)


def _random_poses(robot, rng, n, ang_deg=60.0, pos=0.1):
    P = np.tile(robot.home, (n, 1))
    P[:, :3] += rng.uniform(-pos, pos, (n, 3))
    P[:, 3:] += np.deg2rad(rng.uniform(-ang_deg, ang_deg, (n, 3)))
    return P


def _required(robot, P, w):
    """b = -(gravity + w_ext) from the model's own wrappers (not the tension module's)."""
    return -(robot.gravity_wrench(P) + w)


def _lp_feasible(A, b, lo, hi):
    """Independent phase-1 LP: is there t with A t = b, lo <= t <= hi? (None: undecidable)."""
    n = A.shape[1]

    def feas(lo_, hi_):
        res = linprog(
            np.zeros(n), A_eq=A, b_eq=b, bounds=list(zip(lo_, hi_, strict=True)), method="highs"
        )
        return res.status == 0

    tight = feas(lo + 1e-6, hi - 1e-6)
    loose = feas(lo - 1e-6, hi + 1e-6)
    if tight:
        return True
    if not loose:
        return False
    return None


def _unconstrained(A, b, t_ref, W):
    """Closed-form equality-constrained optimum (valid when no limit is active)."""
    Wi = np.linalg.inv(W)
    return t_ref + Wi @ A.T @ np.linalg.solve(A @ Wi @ A.T, b - A @ t_ref)


def test_500_random_feasible_poses_three_solvers_agree(robot):
    rng = np.random.default_rng(1)
    P = _random_poses(robot, rng, 1000)
    w = rng.normal(0.0, 30.0, (1000, 6))
    ref = T.distribute_many(robot, P, w, solver="polygon")
    keep = np.nonzero(ref.ok)[0][:500]
    assert keep.size == 500
    P, w = P[keep], w[keep]
    poly = T.distribute_many(robot, P, w, solver="polygon")
    osqp = T.distribute_many(robot, P, w, solver="osqp")
    quad = T.distribute_many(robot, P, w, solver="quadprog")
    A = robot.structure_matrix(P)
    b = _required(robot, P, w)
    lo, hi = robot.tension_min, robot.tension_max
    for batch in (poly, osqp, quad):
        assert batch.ok.all(), batch.solver
        t = batch.tensions
        assert np.all(t >= lo) and np.all(t <= hi), batch.solver
        res = np.abs(np.einsum("kij,kj->ki", A, t) - b).max()
        assert res <= 1e-8, (batch.solver, res)
        np.testing.assert_allclose(
            batch.residual, np.abs(np.einsum("kij,kj->ki", A, t) - b).max(axis=1), atol=1e-12
        )
        np.testing.assert_allclose(batch.margin, np.minimum(t - lo, hi - t).min(axis=1), atol=1e-12)
    assert np.abs(poly.tensions - osqp.tensions).max() <= 1e-5
    assert np.abs(poly.tensions - quad.tensions).max() <= 1e-5
    # Some limits are active in this sample: the test exercises the constrained case too.
    at_limit = np.isclose(poly.tensions, lo, atol=1e-9) | np.isclose(poly.tensions, hi, atol=1e-9)
    assert at_limit.any(axis=1).sum() >= 50
    # Where no limit is active, the optimum is the closed-form equality-constrained one.
    free = np.nonzero(~at_limit.any(axis=1))[0][:50]
    W = np.eye(8)
    t_ref = 0.5 * (lo + hi)
    for k in free:
        np.testing.assert_allclose(
            poly.tensions[k], _unconstrained(A[k], b[k], t_ref, W), atol=1e-9
        )


@pytest.mark.parametrize("solver", ["daqp", "proxqp", "clarabel"])
def test_other_qpsolvers_backends_agree(robot, solver):
    rng = np.random.default_rng(2)
    P = _random_poses(robot, rng, 40)
    w = rng.normal(0.0, 15.0, (40, 6))
    ref = T.distribute_many(robot, P, w, solver="polygon")
    other = T.distribute_many(robot, P, w, solver=solver)
    assert other.solver == solver
    np.testing.assert_array_equal(ref.status, other.status)
    m = ref.ok
    assert m.sum() >= 30
    assert np.abs(ref.tensions[m] - other.tensions[m]).max() <= 1e-5


def test_weights_and_reference(robot):
    rng = np.random.default_rng(3)
    P = _random_poses(robot, rng, 60, ang_deg=45)
    w = rng.normal(0.0, 10.0, (60, 6))
    Wd = rng.uniform(0.5, 3.0, 8)
    B = rng.normal(size=(8, 8))
    Wf = B @ B.T + 8 * np.eye(8)
    t_ref = rng.uniform(20.0, 120.0, 8)
    for W in (Wd, Wf):
        poly = T.distribute_many(robot, P, w, t_ref=t_ref, W=W, solver="polygon")
        osqp = T.distribute_many(robot, P, w, t_ref=t_ref, W=W, solver="osqp")
        quad = T.distribute_many(robot, P, w, t_ref=t_ref, W=W, solver="quadprog")
        m = poly.ok
        assert m.sum() >= 50
        np.testing.assert_array_equal(poly.status, osqp.status)
        np.testing.assert_array_equal(poly.status, quad.status)
        assert np.abs(poly.tensions[m] - osqp.tensions[m]).max() <= 1e-5
        assert np.abs(poly.tensions[m] - quad.tensions[m]).max() <= 1e-5
    # Interior optimum equals the closed form with the weights.
    X = robot.home
    A = robot.structure_matrix(X)
    b = -robot.gravity_wrench(X)
    r = T.distribute(robot, X, t_ref=np.full(8, 80.0), W=Wf, solver="polygon")
    np.testing.assert_allclose(r.tensions, _unconstrained(A, b, np.full(8, 80.0), Wf), atol=1e-9)


def test_infeasibility_agrees_with_independent_lp(robot):
    """Grid over pitch and a vertical external force that crosses the workspace boundary."""
    pitch = np.deg2rad(np.linspace(-85.0, 85.0, 12))
    fz = np.linspace(-900.0, 900.0, 15)
    PP, FF = np.meshgrid(pitch, fz, indexing="ij")
    P = np.tile(robot.home, (PP.size, 1))
    P[:, 4] = PP.ravel()
    w = np.zeros((PP.size, 6))
    w[:, 2] = FF.ravel()
    A = robot.structure_matrix(P)
    b = _required(robot, P, w)
    lo, hi = robot.tension_min, robot.tension_max
    truth = [_lp_feasible(A[k], b[k], lo, hi) for k in range(len(P))]
    decided = np.array([x is not None for x in truth])
    truth = np.array([bool(x) for x in truth])
    assert decided.sum() >= len(P) - 3
    assert truth[decided].sum() >= 20 and (~truth[decided]).sum() >= 20  # crosses the boundary
    for solver in ("polygon", "osqp", "quadprog"):
        batch = T.distribute_many(robot, P, w, solver=solver)
        np.testing.assert_array_equal(batch.ok[decided], truth[decided], err_msg=solver)
        bad = decided & ~truth
        assert set(batch.status[bad]) == {"infeasible"}
        assert np.all(batch.margin[bad] < 0)
        assert np.all(batch.margin[decided & truth] >= 0)
        for k in np.nonzero(bad)[0]:
            msg = batch.messages[k]
            assert msg.startswith("cannot produce"), msg
            # the negative margin is the uniform violation that makes the pose feasible
            widen = -batch.margin[k] + 1e-6
            assert _lp_feasible(A[k], b[k], lo - widen, hi + widen)
            assert not _lp_feasible(A[k], b[k], lo - widen + 2e-3, hi + widen - 2e-3)
            # the reported tensions meet the wrench exactly
            assert np.abs(A[k] @ batch.tensions[k] - b[k]).max() <= 1e-6


def test_infeasible_message_names_the_direction_and_raise(robot):
    X = robot.home
    w = np.array([0.0, 0.0, 5000.0, 0.0, 0.0, 0.0])  # pushes up: wires must pull down 4990 N
    for solver in ("osqp", "polygon", "quadprog"):
        r = T.distribute(robot, X, w_ext=w, solver=solver)
        assert r.status == "infeasible" and not r.ok
        assert "cannot produce force along -z" in r.message, r.message
        assert "roll, pitch, yaw" in r.message
        assert r.margin < 0
    with pytest.raises(InfeasibleError, match="force along -z"):
        T.distribute(robot, X, w_ext=w, raise_on_infeasible=True)


def test_osqp_certificate_is_a_farkas_direction(robot):
    """The direction in the message really bounds what the wires can do."""
    rng = np.random.default_rng(4)
    spec = T.make_spec(robot)
    hits = 0
    for _ in range(60):
        X = _random_poses(robot, rng, 1, ang_deg=70)[0]
        w = rng.normal(0.0, 150.0, 6)
        r = T.distribute(robot, X, w_ext=w)
        if r.status != "infeasible":
            continue
        hits += 1
        part = r.message.split("direction force (")[1]
        f = [float(v) for v in part.split(")")[0].split(",")]
        m = [float(v) for v in part.split("moment (")[1].split(")")[0].split(",")]
        d = np.array(f + m)
        A = robot.structure_matrix(X)
        b = -(robot.gravity_wrench(X) + w)
        c = A.T @ d
        cap = np.sum(np.where(c > 0, c * spec.t_max, c * spec.t_min))
        assert d @ b > cap - 0.02 * np.abs(c).sum()  # rounding of the printed direction
    assert hits >= 5


def test_reference_point_invariance(robot):
    """Nose-referenced and midpoint-referenced descriptions give the same tensions."""
    g = robot.geometry
    nose = g.attach[0]
    robot_n = Robot(g.with_reference(nose))
    np.testing.assert_allclose(robot_n.geometry.attach[0], 0.0, atol=1e-15)
    rng = np.random.default_rng(5)
    P = _random_poses(robot, rng, 60, ang_deg=50)
    w = rng.normal(0.0, 10.0, (60, 6))
    R = rot_zyx_np(P[:, 3:])
    r_off = np.einsum("kij,j->ki", R, nose)
    Pn = P.copy()
    Pn[:, :3] += r_off
    wn = w.copy()
    wn[:, 3:] = w[:, 3:] - np.cross(r_off, w[:, :3])  # moment about the nose joint
    for solver in ("polygon", "osqp"):
        a = T.distribute_many(robot, P, w, solver=solver)
        c = T.distribute_many(robot_n, Pn, wn, solver=solver)
        np.testing.assert_array_equal(a.status, c.status)
        assert a.ok.sum() >= 50
        assert np.abs(a.tensions[a.ok] - c.tensions[a.ok]).max() <= 1e-6


def test_reference_invariance_with_com_offset(robot):
    import dataclasses

    g = dataclasses.replace(robot.geometry, com=np.array([0.05, -0.02, 0.01]))
    rm = Robot(g)
    nose = g.attach[0]
    rn = Robot(g.with_reference(nose))
    X = robot.home.copy()
    X[3:] = np.deg2rad([10.0, 25.0, -15.0])
    Xn = X.copy()
    Xn[:3] += rot_zyx_np(X[3:]) @ nose
    a = T.distribute(rm, X, solver="polygon")
    c = T.distribute(rn, Xn, solver="polygon")
    assert a.ok and c.ok
    np.testing.assert_allclose(a.tensions, c.tensions, atol=1e-8)
    # the com offset matters: the tensions differ from the centred model
    assert np.abs(a.tensions - T.distribute(robot, X, solver="polygon").tensions).max() > 1e-3


def test_gravity_free_mode_and_precomputed_A(robot):
    X = robot.home.copy()
    X[3:] = np.deg2rad([5.0, 30.0, 10.0])
    w = np.array([1.0, -2.0, 3.0, 0.1, 0.2, -0.3])
    base = T.distribute(robot, X, w_ext=w)
    A = robot.structure_matrix(X)
    wg = robot.gravity_wrench(X)
    free = T.TensionSolver(robot, include_gravity=False)
    r1 = free.solve(X, w_ext=wg + w)
    r2 = free.solve(None, w_ext=wg + w, A=A)
    r3 = T.TensionSolver(robot).solve(X, w_ext=w, A=A)
    for r in (r1, r2, r3):
        assert r.ok
        np.testing.assert_allclose(r.tensions, base.tensions, atol=1e-7)
    # a perturbed A is used as given
    A2 = A * 1.01
    r4 = T.TensionSolver(robot).solve(X, w_ext=w, A=A2)
    assert np.abs(A2 @ r4.tensions + wg + w).max() <= 1e-8


def test_warm_start_same_answer_fewer_iterations(robot):
    N = 200
    P = np.tile(robot.home, (N, 1))
    P[:, 4] = np.deg2rad(np.linspace(-60.0, 60.0, N))
    P[:, 5] = np.deg2rad(np.linspace(-20.0, 30.0, N))
    warm = T.distribute_many(robot, P, solver="osqp", warm_start=True)
    cold = T.distribute_many(robot, P, solver="osqp", warm_start=False)
    assert warm.ok.all() and cold.ok.all()
    assert np.abs(warm.tensions - cold.tensions).max() <= 1e-8
    assert warm.iterations.sum() < cold.iterations.sum()


def test_result_types(robot):
    r = T.distribute(robot, robot.home)
    assert isinstance(r.status, T.Status) and r.status == "solved" and r.ok
    assert r.solver == "osqp" and r.message == "" and r.iterations > 0 and r.solve_time > 0
    with pytest.raises(AttributeError):
        r.margin = 0.0  # frozen
    b = T.distribute_many(robot, np.tile(robot.home, (3, 1)), solver="polygon")
    assert len(b) == 3 and b.result(1).ok
    np.testing.assert_allclose(b.result(1).tensions, r.tensions, atol=1e-8)


def test_rank_at_exactly_90_degrees(robot):
    """ERRATA: rank 3 at pitch +/-90, 4 at yaw +/-90, 5 at roll +/-90 (home position)."""
    expected = {3: 5, 4: 3, 5: 4}
    for axis, rank in expected.items():
        for sign in (1.0, -1.0):
            X = robot.home.copy()
            X[axis] = sign * np.pi / 2
            A = robot.structure_matrix(X)
            s = np.linalg.svd(A, compute_uv=False)
            assert int(np.sum(s > 1e-9 * s[0])) == rank
            X[axis] = sign * np.deg2rad(89.9)
            s = np.linalg.svd(robot.structure_matrix(X), compute_uv=False)
            assert s[-1] > 1e-4 * s[0]
            X[axis] = sign * np.pi / 2
            # the polygon method refuses a rank-deficient A; OSQP still balances gravity there
            # (gravity lies in the range of A), with the same optimum as the dense quadprog
            rp = T.distribute(robot, X, solver="polygon")
            assert rp.status == "solver_error" and f"rank {rank}" in rp.message
            ro = T.distribute(robot, X, solver="osqp")
            rq = T.distribute(robot, X, solver="quadprog")
            assert ro.ok and rq.ok
            np.testing.assert_allclose(ro.tensions, rq.tensions, atol=1e-5)
            # no limit is active here: the optimum is the pseudo-inverse (minimum-norm) one on
            # the rank-deficient A (the ~1e-17 rounding entries of A must not steer it)
            A = robot.structure_matrix(X)
            b = -robot.gravity_wrench(X)
            t_ref = 0.5 * (robot.tension_min + robot.tension_max)
            t_pinv = t_ref + np.linalg.pinv(A, rcond=1e-10) @ (b - A @ t_ref)
            assert np.all(t_pinv > robot.tension_min) and np.all(t_pinv < robot.tension_max)
            np.testing.assert_allclose(ro.tensions, t_pinv, atol=1e-8)


def test_literal_geometry_holds_no_pose(literal):
    rng = np.random.default_rng(6)
    P = [_random_poses(literal, rng, 150, ang_deg=85, pos=0.2)]
    for axis in (3, 4, 5):
        S = np.tile(literal.home, (37, 1))
        S[:, axis] = np.deg2rad(np.linspace(-89.0, 89.0, 37))
        P.append(S)
    P = np.vstack(P)
    batch = T.distribute_many(literal, P, solver="polygon")
    assert not batch.ok.any()
    assert np.all(batch.margin < 0)
    A = literal.structure_matrix(P)
    b = -literal.gravity_wrench(P)
    lo, hi = literal.tension_min, literal.tension_max
    for k in range(0, len(P), 7):
        assert _lp_feasible(A[k], b[k], lo, hi) is False
    # even with slack wires allowed (t >= 0) and huge limits no pose at attitude 0 is held
    r = T.distribute(literal, literal.home, t_min=0.0, t_max=1e5)
    assert r.status == "infeasible" and "moment about" in r.message


def test_bad_input(robot):
    X = robot.home
    bad = [
        dict(X=np.r_[X[:5], np.nan]),
        dict(X=X[:5]),
        dict(X=X, w_ext=np.r_[np.zeros(5), np.inf]),
        dict(X=X, w_ext=np.zeros(3)),
        dict(X=X, t_min=np.full(8, 50.0), t_max=np.full(8, 40.0)),
        dict(X=X, t_min=-1.0),
        dict(X=X, t_ref=np.zeros(7)),
        dict(X=X, W=np.r_[np.ones(7), -1.0]),
        dict(X=X, W=np.zeros((8, 8))),
        dict(X=X, W=np.diag(np.r_[np.ones(7), -1.0])),
        dict(X=X, W=np.triu(np.ones((8, 8)))),
        dict(X=X, W=np.ones((3, 3))),
        dict(X=X, solver="nope"),
        dict(X=X, A=np.zeros((6, 7))),
        dict(X=X, A=np.full((6, 8), np.nan)),
    ]
    for kw in bad:
        with pytest.raises(InputError):
            T.distribute(robot, **kw)
    with pytest.raises(ValueError, match="t_min > t_max for wire 1"):
        T.distribute(robot, X, t_min=np.full(8, 50.0), t_max=np.full(8, 40.0))
    with pytest.raises(InputError, match="valid: osqp, polygon"):
        T.distribute(robot, X, solver="nope")
    with pytest.raises(InputError, match="positive definite"):
        T.distribute(robot, X, W=np.diag(np.r_[np.ones(7), -1.0]))
    with pytest.raises(InputError, match=r"poses"):
        T.distribute_many(robot, np.zeros((4, 5)))
    with pytest.raises(InputError, match="w_ext"):
        T.distribute_many(robot, np.tile(X, (4, 1)), w_ext=np.zeros((3, 6)))
    with pytest.raises(InputError, match="pose"):
        T.TensionSolver(robot).solve(None)


def _sweep_data(robot, N=300):
    P = np.tile(robot.home, (N, 1))
    P[:, 4] = np.deg2rad(np.linspace(-80.0, 80.0, N))
    P[:, 5] = np.deg2rad(20.0 * np.sin(np.linspace(0.0, 2 * np.pi, N)))
    w = np.zeros((N, 6))
    w[:, 0] = np.linspace(-40.0, 40.0, N)  # drag-like load, limits active at the ends
    return P, w


def test_pose_data_matches_the_model_wrappers(robot):
    """The zero-copy CasADi buffers give what robot.structure_matrix / gravity_wrench give."""
    P, _ = _sweep_data(robot, 50)
    A, wg = T.pose_data(robot, P)
    np.testing.assert_array_equal(A, robot.structure_matrix(P))
    np.testing.assert_array_equal(wg, robot.gravity_wrench(P))
    A0, w0 = T.pose_data(robot, P[0])
    A1, _ = T.pose_data(robot, P[1])  # the buffer is reused: earlier results must not change
    np.testing.assert_array_equal(A0, robot.structure_matrix(P[0]))
    np.testing.assert_array_equal(w0, robot.gravity_wrench(P[0]))
    assert np.abs(A1 - A0).max() > 1e-3


def test_osqp_variants_and_fallbacks_agree_with_polygon(robot):
    """Warm, same instance without warm start, new set-up per pose, no OSQP polish (so every
    answer goes through the exact active-set check) and OSQP's public wrapper all give the
    polygon optimum."""
    P, w = _sweep_data(robot)
    A, wg = T.pose_data(robot, P)
    total = wg + w
    ref = T.distribute_many(robot, P, w, solver="polygon")
    assert ref.ok.all()
    at_limit = np.isclose(ref.tensions, robot.tension_min, atol=1e-9) | np.isclose(
        ref.tensions, robot.tension_max, atol=1e-9
    )
    assert at_limit.any(axis=1).sum() >= 10
    solvers = {
        "warm": T.TensionSolver(robot, include_gravity=False),
        "no warm": T.TensionSolver(robot, include_gravity=False, warm_start=False),
        "cold": T.TensionSolver(robot, include_gravity=False),
        "no polish": T.TensionSolver(
            robot, include_gravity=False, osqp_settings={"polishing": False}
        ),
        "public wrapper": T.TensionSolver(robot, include_gravity=False, osqp_fast_path=False),
    }
    for name, s in solvers.items():
        t = np.empty_like(ref.tensions)
        for k in range(len(P)):
            if name == "cold":
                s.reset()
            r = s.solve(None, w_ext=total[k], A=A[k])
            assert r.ok, (name, k, r.message)
            assert r.residual <= 1e-8
            assert abs(r.residual - np.abs(A[k] @ r.tensions + total[k]).max()) <= 1e-12
            assert np.all(r.tensions >= robot.tension_min) and np.all(
                r.tensions <= robot.tension_max
            )
            t[k] = r.tensions
        assert np.abs(t - ref.tensions).max() <= 1e-8, name
    # the public-wrapper solver really ran without the fast path, the others with it
    assert not solvers["public wrapper"].backend.fast_path
    assert solvers["warm"].backend.fast_path


def test_kkt_certificate_accepts_optima_and_rejects_non_optima(robot):
    """certify accepts OSQP's polished pair (its tensions are the polygon optimum) and rejects
    feasible non-optimal tensions, wrong-signed multipliers and a broken wrench."""
    from wdpss_opt.tension.backend import Outcome
    from wdpss_opt.tension.check import certify, kkt_system
    from wdpss_opt.tension.osqp_backend import OsqpBackend

    P, w = _sweep_data(robot, 300)
    A, wg = T.pose_data(robot, P)
    b = -(wg + w)
    spec = T.make_spec(robot)
    ref = T.distribute_many(robot, P, w, solver="polygon")
    be = OsqpBackend(spec)
    tested_active = 0
    for k in range(len(P)):
        a = be.attempt(A[k], b[k])
        assert a.outcome is Outcome.SOLVED
        x, y = a.x, a.y
        K = kkt_system(spec, A[k], b[k])
        out = certify(spec, *K, x, y)
        assert out, f"pose {k}: the certificate rejected an optimum"
        t, res, mg = out
        assert np.abs(t - ref.tensions[k]).max() <= 1e-8 * spec.span.max()
        assert abs(res - np.abs(A[k] @ t - b[k]).max()) <= 1e-12  # same, other rounding
        assert abs(mg - ref.margin[k]) <= 1e-8
        # a feasible but non-optimal point: move 0.1 N along the null space of A
        n0 = np.linalg.svd(A[k])[2][-1]
        assert certify(spec, *K, np.clip(t + 0.1 * n0, spec.t_min, spec.t_max), y) is None
        # a different wrench
        K2 = kkt_system(spec, A[k], b[k] + 1e-6)
        assert certify(spec, *K2, x, y) is None
        yb = y[6:]
        if np.any(yb != 0):  # flip a bound multiplier: the sign condition must fail
            tested_active += 1
            y_bad = y.copy()
            i = 6 + int(np.argmax(np.abs(yb)))
            y_bad[i] = -y_bad[i]
            assert certify(spec, *K, x, y_bad) is None
    assert tested_active >= 8


def test_polygon_null_spaces_against_svd(robot):
    """The Cholesky null spaces span null(A) orthonormally and t_p is the least-squares
    solution nearest t_ref; near rank loss the SVD path is used and gives the same."""
    from wdpss_opt.tension.polygon import _cholesky_rows, _null_spaces

    rng = np.random.default_rng(8)
    P = _random_poses(robot, rng, 200, ang_deg=80)
    P[:5] = robot.home  # towards the rank loss at pitch 90 deg (ERRATA)
    P[:5, 4] = np.deg2rad(90.0 - np.array([1e-2, 1e-4, 1e-6, 1e-8, 0.0]))
    A = robot.structure_matrix(P)
    b = rng.normal(0.0, 30.0, (200, 6))
    tref = np.full(8, 100.5)
    v1, v2, tp, full = _null_spaces(A, b, tref)
    ok_chol = _cholesky_rows(A, b, tref)[3]
    assert ok_chol[5:].all() and not ok_chol[:5].all()  # some poses went through the SVD
    for k in range(200):
        U, S, Vt = np.linalg.svd(A[k])
        Nk = np.stack([v1[:, k], v2[:, k]], axis=1)
        np.testing.assert_allclose(Nk.T @ Nk, np.eye(2), atol=1e-12)
        if not full[k]:
            continue
        np.testing.assert_allclose(Nk @ Nk.T, Vt[6:].T @ Vt[6:], atol=1e-8)
        t_ls = tref + np.linalg.lstsq(A[k], b[k] - A[k] @ tref, rcond=None)[0]
        np.testing.assert_allclose(tp[:, k], t_ls, atol=1e-7 * (1 + np.abs(t_ls).max()))
    assert not full[4] and full[5:].all()


def test_backend_registry_and_options(robot, literal):
    """Names resolve to backends, unknown names and foreign options fail at once, and every
    backend answers one pose with the polygon optimum."""
    names = T.backend_names()
    assert names[:2] == ["osqp", "polygon"] and "quadprog" in names
    with pytest.raises(T.UnknownSolverError, match="valid: osqp, polygon, ") as err:
        T.TensionSolver(robot, solver="quadprogg")
    assert err.value.valid == names
    with pytest.raises(InputError, match="options of solver 'osqp'"):
        T.TensionSolver(robot, solver="quadprog", osqp_settings={"polishing": False})
    with pytest.raises(InputError, match="options of solver 'osqp'"):
        T.TensionSolver(robot, solver="polygon", osqp_fast_path=False)
    assert T.default_solver(robot) == "polygon"
    seven = Robot(robot.geometry.select_wires(range(7)))
    assert T.default_solver(seven) == "osqp"
    with pytest.raises(InputError, match="redundancy 2"):
        T.TensionSolver(seven, solver="polygon")
    X = robot.home.copy()
    X[3:] = np.deg2rad([10.0, -20.0, 15.0])
    ref = T.distribute(robot, X, solver="polygon")
    for name in ("osqp", "polygon", "quadprog", "daqp"):
        s = T.TensionSolver(robot, solver=name)
        assert isinstance(s.backend, T.Backend) and s.backend.name == name
        r = s.solve(X)
        assert r.ok and r.solver == name
        np.testing.assert_allclose(r.tensions, ref.tensions, rtol=0, atol=1e-8)


def test_distribute_reuses_a_solver_per_options(robot):
    """One solver per (options, thread): the same object for the same options (arrays by
    value), another for other options; its answers equal a fresh solver's optimum."""
    s1 = T.cached_solver(robot)
    assert T.cached_solver(robot) is s1
    lo = np.full(8, 2.0)
    s2 = T.cached_solver(robot, t_min=lo)
    assert s2 is not s1 and T.cached_solver(robot, t_min=lo.copy()) is s2
    lo[0] = 3.0  # the caller's array changes: the cached spec must not
    assert s2.spec.t_min[0] == 2.0 and T.cached_solver(robot, t_min=lo) is not s2
    P, w = _sweep_data(robot, 60)
    ref = T.distribute_many(robot, P, w, solver="polygon", t_min=2.0)
    got = np.array([T.distribute(robot, P[k], w[k], t_min=2.0).tensions for k in range(60)])
    assert ref.ok.all()
    assert np.abs(got - ref.tensions).max() <= 1e-8


# --------------------------------------------------------------------------- issue 11
BACKENDS4 = ("osqp", "polygon", "quadprog", "daqp")


def _widening_lp(A, b, lo, hi):
    """Independent LP: the smallest uniform widening s >= ... of the limits that holds b
    (max s: A t = b, lo + s <= t <= hi - s), straight on A (well conditioned poses only)."""
    n = A.shape[1]
    one = np.ones((n, 1))
    res = linprog(
        np.r_[np.zeros(n), -1.0],
        A_ub=np.block([[-np.eye(n), one], [np.eye(n), one]]),
        b_ub=np.r_[-lo, hi],
        A_eq=np.hstack([A, np.zeros((6, 1))]),
        b_eq=b,
        bounds=[(None, None)] * (n + 1),
        method="highs",
    )
    assert res.status == 0
    return float(res.x[-1])


@pytest.mark.parametrize("t_max", [1e5, 1e8, 1e9, 1e10])
@pytest.mark.parametrize("solver", BACKENDS4)
def test_huge_upper_limit_solved_on_every_backend(robot, solver, t_max):
    """Issue 11: t_max 1e8 / 1e9 gave solver_error, the pose is trivially feasible. Solved in
    tensions relative to their range; the optimum is the interior closed form (no limit active)
    to rounding of the tension size, the residual within the scaled tolerance."""
    X = robot.home.copy()
    X[4] = np.deg2rad(20.0)
    A, b = robot.structure_matrix(X), -robot.gravity_wrench(X)
    lo, hi = robot.tension_min, np.full(8, t_max)
    ref = 0.5 * (lo + hi)
    t_cf = _unconstrained(A, b, ref, np.eye(8))
    r = T.distribute(robot, X, t_max=t_max, solver=solver)
    assert r.status == "solved", r.message
    assert np.all(r.tensions >= lo) and np.all(r.tensions <= hi)
    assert np.abs(r.tensions - t_cf).max() <= 1e-13 * t_max + 1e-8
    tol = max(T.RESIDUAL_TOL, 1e-13 * t_max)
    assert r.residual == pytest.approx(np.abs(A @ r.tensions - b).max(), abs=1e-15 * t_max)
    assert r.residual <= tol
    assert r.margin == pytest.approx(np.minimum(r.tensions - lo, hi - r.tensions).min())
    batch = T.distribute_many(robot, np.tile(X, (3, 1)), t_max=t_max, solver=solver)
    assert batch.ok.all() and np.abs(batch.tensions - t_cf).max() <= 1e-13 * t_max + 1e-8


@pytest.mark.parametrize("solver", BACKENDS4)
@pytest.mark.parametrize("value", [1e11, 1e20, 1e300])
def test_limits_beyond_double_precision_are_refused(robot, solver, value):
    """t_max 1e20 was reported 'infeasible' (the rounding of 5e19 N tensions exceeds the
    wrench): refused, naming the argument, on every backend."""
    with pytest.raises(InputError, match=r"^t_max: wire 1 has .* above the largest supported"):
        T.distribute(robot, robot.home, t_max=value, solver=solver)
    with pytest.raises(InputError, match=r"^t_ref: wire 1 has"):
        T.distribute(robot, robot.home, t_ref=np.full(8, value), solver=solver)


@pytest.mark.parametrize("axis", [3, 4, 5])
@pytest.mark.parametrize("solver", BACKENDS4)
def test_near_singular_poses_agree_on_every_backend(robot, solver, axis):
    """89.9999999 deg of roll, pitch or yaw: quadprog said infeasible (the diagnosis LP saw A's
    rows of ~1e-9 singular values as noise); every backend finds the same optimum."""
    X = robot.home.copy()
    X[axis] = np.deg2rad(89.9999999)
    ref = T.distribute(robot, X, solver="osqp")
    r = T.distribute(robot, X, solver=solver)
    assert ref.status == "solved" and r.status == "solved", r.message
    # cond(A) ~ 2e9 there: rounding of A (1e-16) moves the optimum by ~1e-6 N
    assert np.abs(r.tensions - ref.tensions).max() <= 1e-5
    assert r.margin == pytest.approx(ref.margin, abs=1e-5)
    assert r.margin > 13.0
    assert r.residual <= T.RESIDUAL_TOL


def test_near_singular_diagnosis_lp_and_certificates(robot):
    """The diagnosis on its own (what quadprog's failures go through): the largest-margin LP
    at 89.9999999 deg pitch equals the margin of the optimum's best rival bound... and an
    infeasible load there prints a certificate that proves what it says (needs > gives)."""
    import re

    from wdpss_opt.tension.infeasible import _max_margin_lp, diagnose

    X = robot.home.copy()
    X[4] = np.deg2rad(89.9999999)
    spec = T.make_spec(robot)
    A, wg = T.pose_data(robot, X)
    t, s = _max_margin_lp(spec, A, -wg)
    assert s > 0 and np.abs(A @ t + wg).max() <= 1e-6
    st, t2, msg, mg = diagnose(spec, A, -wg, X)
    assert st == "solved" and mg == pytest.approx(T.distribute(robot, X).margin, abs=1e-6)
    for w in ([0, 0, 5000.0, 0, 0, 0], [3000.0, 0, 0, 0, 0, 0], [0, 0, 0, 0, 400.0, 0]):
        for solver in BACKENDS4:
            r = T.distribute(robot, X, w_ext=np.array(w), solver=solver)
            assert r.status in ("infeasible", "solver_error"), solver
            m = re.search(r"needs (\S+) along it, .* give at most (\S+)$", r.message)
            if m is not None:
                assert float(m.group(1)) > float(m.group(2)), r.message


@pytest.mark.parametrize("solver", BACKENDS4)
def test_equal_limits(robot, solver):
    """t_min == t_max: a wire held at a set tension is a valid problem (bvls raised). One wire
    fixed: solved with that wire exactly at its value, the same on every backend, equal to the
    optimum with that wire's column moved to the right-hand side; all fixed: infeasible with the
    margin the independent LP gives."""
    X = robot.home.copy()
    X[4] = np.deg2rad(10.0)
    A, b = robot.structure_matrix(X), -robot.gravity_wrench(X)
    lo, hi = robot.tension_min.copy(), robot.tension_max.copy()
    lo[2] = hi[2] = 100.0
    r = T.distribute(robot, X, t_min=lo, t_max=hi, solver=solver)
    assert r.status == "solved", r.message
    assert r.tensions[2] == 100.0
    free = np.arange(8) != 2
    ref = 0.5 * (lo + hi)
    t_f = _unconstrained(A[:, free], b - A[:, 2] * 100.0, ref[free], np.eye(7))
    assert np.abs(r.tensions[free] - t_f).max() <= 1e-7
    r2 = T.distribute(robot, X, t_min=50.0, t_max=50.0, solver=solver)
    assert r2.status == "infeasible"
    assert r2.margin == pytest.approx(_widening_lp(A, b, np.full(8, 50.0), np.full(8, 50.0)))


def _on_base(robot, i):
    """A pose that puts joint i on its base point (attitude zero)."""
    g = robot.geometry
    X = np.zeros(6)
    X[:3] = g.base[i] - g.attach[i]
    return X


@pytest.mark.parametrize("wire", [0, 3, 5])
@pytest.mark.parametrize("solver", ["osqp", "polygon", "quadprog"])
def test_zero_length_wire_names_the_wire(robot, solver, wire):
    """A joint on its base point: A is 0/0 there. Was a linprog / SVD failure; now an
    InputError naming the wire, from distribute, distribute_many and TensionSolver.solve."""
    X = _on_base(robot, wire)
    name = robot.geometry.wire_names[wire]
    assert robot.lengths(X)[wire] == 0.0
    calls = [
        lambda: T.distribute(robot, X, solver=solver),
        lambda: T.distribute_many(robot, np.stack([robot.home, X]), solver=solver),
        lambda: T.TensionSolver(robot, solver).solve(X, np.zeros(6)),
    ]
    for call in calls:
        with pytest.raises(InputError, match=f"wire {name} has length zero") as e:
            call()
        assert e.value.wire == name and e.value.wire_index == wire
    # the solver is still usable after the error
    assert T.distribute(robot, robot.home, solver=solver).ok


BAD_POSES = [
    ("home", "X: expected real numbers, got text"),
    (np.array(["0"] * 6), "X: expected real numbers, got text"),
    (np.zeros(6) + 0j, "X: expected real numbers, got complex numbers"),
    ([True] * 6, "X: expected real numbers, got booleans"),
    (np.array([0, 0, 1, 0, None, 0], dtype=object), "X: pose contains NaN or inf"),
    (np.array([0, 0, 1, 0, "a", 0], dtype=object), "X: expected an array of numbers"),
    ([[0, 0], [1]], "X: expected an array of numbers"),
    (None, "X: a pose is needed"),
    (np.full(6, 1e300), "X: pose has entries above 1e+12"),
    (np.r_[0, 0, 1, 0, 0, np.nan], "X: pose contains NaN or inf"),
]


@pytest.mark.parametrize(("X", "message"), BAD_POSES)
@pytest.mark.parametrize("solver", ["osqp", "polygon"])
def test_bad_pose_arguments(robot, solver, X, message):
    """Issue 11: distribute(robot, "home") gave numpy's ValueError and complex poses were
    solved with their imaginary part dropped."""
    with pytest.raises(InputError) as e:
        T.distribute(robot, X, solver=solver)
    assert str(e.value).startswith(message), str(e.value)


BAD_WRENCHES = [
    (np.full(6, 1e300), "w_ext: wrench has entries above 1e+12"),
    (np.r_[0, 0, 1e13, 0, 0, 0], "w_ext: wrench has entries above 1e+12"),
    (np.zeros(6) + 1j, "w_ext: expected real numbers, got complex numbers"),
    ("zero", "w_ext: expected real numbers, got text"),
]


@pytest.mark.parametrize(("w", "message"), BAD_WRENCHES)
@pytest.mark.parametrize("solver", ["osqp", "polygon", "quadprog"])
def test_bad_wrench_arguments(robot, solver, w, message):
    """w_ext of 1e300 raised OSQPException (distribute_many) or gave margin -inf."""
    for call in (
        lambda: T.distribute(robot, robot.home, w_ext=w, solver=solver),
        lambda: T.distribute_many(robot, np.tile(robot.home, (2, 1)), w_ext=w, solver=solver),
    ):
        with pytest.raises(InputError) as e:
            call()
        assert str(e.value).startswith(message), str(e.value)


@pytest.mark.parametrize("solver", ["osqp", "polygon", "quadprog"])
def test_zero_poses_give_an_empty_batch(robot, solver):
    """distribute_many with no poses: CasADi's 'Degenerate map' before; now an empty batch."""
    for w in (None, np.zeros(6), np.zeros((0, 6))):
        b = T.distribute_many(robot, np.zeros((0, 6)), w_ext=w, solver=solver)
        assert len(b) == 0 and b.tensions.shape == (0, 8) and b.ok.shape == (0,)
        assert b.margin.shape == b.residual.shape == (0,) and b.messages == ()
    with pytest.raises(InputError, match="A: expected a structure matrix of shape"):
        T.distribute_many(robot, np.zeros((0, 6)), A=np.zeros((1, 6, 8)), solver=solver)


@pytest.mark.parametrize(
    "settings, field, why",
    [
        ({"bogus": 1}, "bogus", "Unrecognized settings"),
        ({"eps_abs": -1.0}, "eps_abs", "invalid value"),
        ({"max_iter": "x"}, "max_iter", "incompatible function arguments"),
    ],
)
def test_osqp_settings_osqp_rejects_are_named(robot, settings, field, why):
    """Issue 11: OSQP settings OSQP rejects raised OSQPException / TypeError at the first solve;
    now a SolverError at construction naming the setting. Valid overrides still solve, to the
    polygon's answer."""
    from wdpss_opt.errors import SolverError

    with pytest.raises(SolverError, match=rf"osqp_settings\.{field} = .*OSQP rejects it.*{why}"):
        T.TensionSolver(robot, osqp_settings=settings)
    ok = T.TensionSolver(robot, osqp_settings={"eps_abs": 1e-7}).solve(robot.home)
    exact = T.TensionSolver(robot, solver="polygon").solve(robot.home)
    assert ok.ok and np.abs(ok.tensions - exact.tensions).max() < 1e-6


@pytest.mark.parametrize(
    "settings, error, why",
    [
        ({"eps_abs": float("nan")}, "SolverError", r"osqp_settings\.eps_abs = nan: must be finite"),
        ({"sigma": float("inf")}, "SolverError", r"osqp_settings\.sigma = inf: must be finite"),
        ({"max_iter": True}, "SolverError", r"max_iter = True: a number is needed, not a bool"),
        ({"warm_starting": False}, "InputError", r"warm_starting = False contradicts warm_start"),
    ],
)
def test_osqp_settings_that_osqp_would_take_wrongly(robot, settings, error, why):
    """Settings OSQP accepts but runs wrongly: a NaN tolerance or an infinite sigma ran every
    pose to the iteration cap (7.8 ms instead of 1), True was taken as max_iter = 1, and
    warm_starting was silently replaced by the warm_start argument; each is now a typed error
    naming the setting. The default ``verbose = False`` given explicitly is accepted (it was
    passed to OSQP twice) and solves to the polygon's answer."""
    from wdpss_opt import errors

    with pytest.raises(getattr(errors, error), match=why):
        T.TensionSolver(robot, osqp_settings=settings)
    ok = T.TensionSolver(robot, osqp_settings={"verbose": False}).solve(robot.home)
    exact = T.TensionSolver(robot, solver="polygon").solve(robot.home)
    assert ok.ok and np.abs(ok.tensions - exact.tensions).max() < 1e-6


def test_osqp_instances_never_probe_other_algebras(robot, monkeypatch):
    """Every OSQP the package makes names the builtin algebra: ``osqp.OSQP()`` without it imports
    the CUDA and MKL modules on each call to see whether they exist (0.65 ms a time). With the
    probe made to fail, the tension solver (set up anew after an infeasible pose), the
    controllers' distributor and the MPC's QP recorder still work, and give the same tensions
    as the polygon solver (an independent method) to 1e-5 N."""
    import osqp.interface as oi

    from wdpss_opt.codegen.mpc_qp import QPRecorder
    from wdpss_opt.control.base import Distributor

    real = oi.algebra_available

    def no_probe(algebra):
        if algebra != "builtin":
            raise AssertionError(f"probed algebra {algebra!r}")
        return real(algebra)

    monkeypatch.setattr(oi, "algebra_available", no_probe)
    monkeypatch.setattr(oi, "default_algebra", lambda: no_probe("default"))
    rng = np.random.default_rng(5)
    P = _random_poses(robot, rng, 20, ang_deg=30.0, pos=0.05)
    solver = T.TensionSolver(robot)
    poly = T.TensionSolver(robot, solver="polygon")
    far = robot.home.copy()
    far[3:] = np.deg2rad([0.0, 89.0, 0.0])
    for k, X in enumerate(P):
        if k == 10:  # an infeasible pose drops the instance: the next solve sets OSQP up anew
            assert solver.solve(far, w_ext=np.r_[0, 0, 5e3, 0, 0, 0]).status != T.Status.SOLVED
        r, q = solver.solve(X), poly.solve(X)
        if q.status == T.Status.SOLVED:
            assert r.status == T.Status.SOLVED
            assert np.abs(r.tensions - q.tensions).max() < 1e-5
    dist = Distributor(robot, margin=0.0, backend="osqp")
    X = P[0]
    A = np.asarray(robot.structure_matrix(X))
    w = -np.asarray(robot.gravity_wrench(X)).ravel()
    t, ok, _ = dist.solve(X, w, A)
    assert ok and np.abs(A @ t - w).max() < 1e-6
    assert QPRecorder()().inner.algebra == "builtin"
