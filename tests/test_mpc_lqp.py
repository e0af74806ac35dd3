"""The MPC's QP by Riccati recursion + primal-dual active set (``MPC(qp="riccati")``).

References, all independent of the Riccati code: an interior-point QP solver (Clarabel, through
qpsolvers) on the QP as :meth:`MPC.qp_data` describes it; the KKT conditions of that QP checked
directly (stationarity with least-squares equality multipliers, feasibility, complementarity,
signs); numpy's dense solve of the KKT matrix of the same QP with a given working set as
equalities; the exact tensions of the model at the measured state; the OSQP MPC's closed loop.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from conftest import PROBLEMS
from qpsolvers import solve_qp

from wdpss_opt.control.base import ControllerOptionError
from wdpss_opt.control.lqp import FREE, LOWER, UPPER, StageLQP
from wdpss_opt.control.mpc import MPC
from wdpss_opt.errors import SolverError
from wdpss_opt.signals import ControllerStatus

H = 10
DT = 1e-3


@pytest.fixture(scope="module")
def setup():
    from wdpss_opt.studies import load_tracking

    return load_tracking(PROBLEMS / "track_paper.toml")


def _mpc(setup, **kw) -> MPC:
    opts = {k: v for k, v in setup.options["mpc"].items() if k != "horizon"}
    opts.update(kw)
    m = MPC(horizon=H, qp="riccati", **opts)
    m.reset(setup.controller_model(), setup.reference, DT)
    return m


def _perturbed(setup, t: float, scale: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    X, Xd, _, _ = setup.reference.sample(t)
    return X + np.r_[rng.normal(0, scale, 3), rng.normal(0, 3 * scale, 3)], Xd


def _split(qp):
    """The OSQP-form QP as equalities (rows with l == u) and two-sided inequalities."""
    A = qp.A.toarray()
    eq = qp.l == qp.u
    return A, eq


def _reference_solution(qp) -> np.ndarray:
    """Clarabel (interior point) on the QP data, tight tolerances."""
    A, eq = _split(qp)
    G = np.vstack([A[~eq], -A[~eq]])
    h = np.r_[qp.u[~eq], -qp.l[~eq]]
    z = solve_qp(
        qp.full_P(),
        qp.q,
        sp.csc_matrix(G),
        h,
        sp.csc_matrix(A[eq]),
        qp.l[eq],
        solver="clarabel",
        tol_gap_abs=1e-12,
        tol_gap_rel=1e-12,
        tol_feas=1e-12,
    )
    assert z is not None, "Clarabel found no solution: the reference QP is missing"
    return z


def _solve_again(m: MPC):
    """The MPC's last QP solved by its StageLQP once more (same data), for the multipliers."""
    upd = m.last_update
    x0, e, lt, ut = m._stage_data(upd.l, upd.u)
    return m._lqp.solve(x0, e, lt, ut, None, 50), lt, ut


def _check_kkt(m: MPC, res, lt, ut) -> None:
    """KKT of the QP as qp_data describes it, directly: A z within [l, u] (equalities to
    rounding), P z + A_t' y + A_eq' lambda = 0 for some lambda (least squares), y >= 0 only at
    an upper bound, y <= 0 only at a lower bound."""
    qp = m.qp_data(current=True)
    z = m._z
    A = qp.A.toarray()
    Az = A @ z
    scale = 1.0 + np.abs(qp.u[np.isfinite(qp.u)]).max()
    assert np.all(Az >= qp.l - 1e-9 * scale) and np.all(Az <= qp.u + 1e-9 * scale)
    nt = m.n * H
    At, Aeq = A[-nt:], A[:-nt]
    y = res.y.ravel()
    grad = qp.full_P() @ z + At.T @ y
    lam = np.linalg.lstsq(Aeq.T, -grad, rcond=None)[0]
    resid = grad + Aeq.T @ lam
    assert np.abs(resid).max() < 1e-8 * (1 + np.abs(grad).max()), np.abs(resid).max()
    v = res.v.ravel()
    at_lo = np.abs(v - lt.ravel()) < 1e-9
    at_hi = np.abs(v - ut.ravel()) < 1e-9
    assert np.all(y[~at_lo & ~at_hi] == 0)
    assert np.all(y[at_lo & ~at_hi] <= 1e-12) and np.all(y[at_hi & ~at_lo] >= -1e-12)
    # tension rows of z are the Riccati's v
    assert np.allclose(At @ z, v, rtol=0, atol=1e-9 * scale)


@pytest.mark.parametrize("scale, margin, active", [(0.01, 0.5, False), (0.01, 53.0, True)])
def test_optimum_equals_an_interior_point_solver_and_kkt_holds(setup, scale, margin, active):
    """Without and with active tension rows: the Riccati + active-set optimum equals
    Clarabel's to 1e-6 (relative to the largest entry), and the KKT conditions hold."""
    m = _mpc(setup, margin=margin)
    n_active = 0
    for k, t in enumerate((0.5, 0.501, 0.502)):
        X, Xd = _perturbed(setup, t, scale, seed=k)
        m.step(t, X, Xd)
        assert m.status is ControllerStatus.OK
        ref = _reference_solution(m.qp_data(current=True))
        err = np.abs(m._z - ref).max() / (1 + np.abs(ref).max())
        assert err < 1e-6, err
        res, lt, ut = _solve_again(m)
        assert res.converged and np.allclose(np.r_[res.x.ravel(), res.du.ravel()], m._z)
        _check_kkt(m, res, lt, ut)
        n_active += int(np.count_nonzero(res.ws))
    assert (n_active > 0) == active, n_active


def _dense_kkt(m: MPC, ws: np.ndarray, lt: np.ndarray, ut: np.ndarray) -> tuple:
    """min 1/2 z'Pz s.t. the equality rows and the tension rows of ``ws`` fixed at their
    bounds, by numpy's solve of the KKT matrix; returns z and the fixed rows' multipliers."""
    qp = m.qp_data(current=True)
    A = qp.A.toarray()
    nt = m.n * H
    Aeq, beq = A[:-nt], qp.l[:-nt]
    fixed = ws.ravel() != FREE
    bnd = np.where(ws.ravel() == UPPER, ut.ravel(), lt.ravel())
    Ac = np.vstack([Aeq, A[-nt:][fixed]])
    bc = np.r_[beq, bnd[fixed]]
    nz, nc = A.shape[1], Ac.shape[0]
    KKT = np.block([[qp.full_P().toarray(), Ac.T], [Ac, np.zeros((nc, nc))]])
    sol = np.linalg.solve(KKT, np.r_[np.zeros(nz), bc])
    return sol[:nz], sol[nz + Aeq.shape[0] :], fixed


def test_riccati_pass_equals_a_dense_kkt_solve_for_a_given_working_set(setup):
    """One Riccati pass with an arbitrary working set (upper and lower bounds, several
    stages, incl. the last) = the dense KKT solve of the same equality-constrained QP to
    1e-9; the fixed inputs' multipliers (-g, g = Huu v + Hux x + hu) = the KKT multipliers."""
    m = _mpc(setup)
    X, Xd = _perturbed(setup, 0.5, 0.01, seed=4)
    m.step(0.5, X, Xd)
    upd = m.last_update
    x0, e, lt, ut = m._stage_data(upd.l, upd.u)
    ws = np.zeros((H, m.n), dtype=np.int8)
    ws[0, 1], ws[2, 3], ws[2, 4], ws[5, 0], ws[H - 1, 7] = LOWER, UPPER, LOWER, UPPER, LOWER
    x, v, g, _ = m._lqp.riccati(x0, e, ws, lt, ut)
    lq = m._lqp
    du = np.einsum("kij,kj->ki", lq.G, v - np.einsum("kij,kj->ki", lq.C, x[:H]))
    z = np.r_[x.ravel(), du.ravel()]
    zd, yd, fixed = _dense_kkt(m, ws, lt, ut)
    assert np.abs(z - zd).max() < 1e-9 * (1 + np.abs(zd).max()), np.abs(z - zd).max()
    # KKT: P z + A'y = 0, so y of a fixed tension row = minus the gradient in v
    assert np.abs(-g.ravel()[fixed] - yd).max() < 1e-9 * (1 + np.abs(yd).max())
    # a working set is what the cached free factor reproduces when empty
    xf, vf, gf, _ = lq.riccati(x0, e, np.zeros_like(ws), lt, ut)
    zf, _, _ = _dense_kkt(m, np.zeros_like(ws), lt, ut)
    duf = np.einsum("kij,kj->ki", lq.G, vf - np.einsum("kij,kj->ki", lq.C, xf[:H]))
    assert np.abs(np.r_[xf.ravel(), duf.ravel()] - zf).max() < 1e-9 * (1 + np.abs(zf).max())
    assert not gf.any()


def test_equal_bounds_are_always_fixed_and_match_an_interior_point_solver(setup):
    """A failed wire ([0, 0] on its tension, here lt == ut on wire 2 of every stage): the
    input is fixed at that value and the optimum equals Clarabel's on the same QP."""
    m = _mpc(setup)
    X, Xd = _perturbed(setup, 0.5, 0.01, seed=5)
    m.step(0.5, X, Xd)
    upd = m.last_update
    x0, e, lt, ut = m._stage_data(upd.l, upd.u)
    lt, ut2 = lt.copy(), ut.copy()
    ut2[:, 2] = lt[:, 2] = lt[:, 2] + 30.0
    res = m._lqp.solve(x0, e, lt, ut2)
    assert res.converged and np.all(res.ws[:, 2] == LOWER)
    assert np.allclose(res.v[:, 2], lt[:, 2], rtol=0, atol=1e-9)
    l_new, u_new = upd.l.copy(), upd.u.copy()
    r0 = 12 + 12 * H
    l_new[r0:], u_new[r0:] = lt.ravel(), ut2.ravel()
    qp = m.qp_data(current=True).with_values(l=l_new, u=u_new)
    ref = _reference_solution(qp)
    z = np.r_[res.x.ravel(), res.du.ravel()]
    assert np.abs(z - ref).max() / (1 + np.abs(ref).max()) < 1e-6


def test_fallback_when_the_active_set_is_capped(setup):
    """max_iter=1 on a step with active rows: status QP_NOT_SOLVED naming the method, and
    the applied forces still meet the exact tension limits at the measured state."""
    m = _mpc(setup, margin=53.0, max_iter=1)
    X, Xd = _perturbed(setup, 0.5, 0.01, seed=0)
    tau = m.step(0.5, X, Xd)
    assert m.status is ControllerStatus.QP_NOT_SOLVED and m.iterations == 1
    assert "riccati" in m.detail
    t = m._eval(X, Xd, tau, np.zeros(6))[1]
    assert np.all(t >= m._lo - 1e-6) and np.all(t <= m._hi + 1e-6)
    m2 = _mpc(setup, margin=53.0)
    m2.step(0.5, X, Xd)
    assert m2.status is ControllerStatus.OK and m2.iterations > 1


def test_bad_options_and_a_singular_tu():
    with pytest.raises(ControllerOptionError, match="qp"):
        MPC(qp="admm")
    assert MPC(qp="riccati").max_iter == 25 and MPC().max_iter == 400
    # a tracking file's [mpc] table sets it (the registry's options), and a bad one is named
    from wdpss_opt.control.registry import make_controller

    assert make_controller("mpc", {"qp": "riccati", "horizon": 5}).qp == "riccati"
    with pytest.raises(ControllerOptionError, match="qp"):
        make_controller("mpc", {"qp": "qpoases"})
    lq = StageLQP(2, np.ones(12), 1e-4, np.eye(12))
    n = 3
    Ad, Bd, C = np.tile(np.eye(12), (2, 1, 1)), np.ones((2, 12, n)), np.ones((2, n, 12))
    Tu = np.tile(np.eye(n), (2, 1, 1))
    Tu[1, 2, 2] = 0.0
    with pytest.raises(SolverError, match="stage 1"):
        lq.set_stages(Ad, Bd, C, Tu)


def test_closed_loop_tracking_no_worse_than_osqp(setup):
    """track_paper.toml, 1 s from 1 cm / 1 deg off: the Riccati MPC's largest tracking error
    is within 1e-3 (relative) of the OSQP MPC's (OSQP solves to eps 1e-4), every period OK."""
    from wdpss_opt.studies.tracking import run

    X0 = setup.reference.sample(0.0)[0] + np.r_[0.01, -0.01, 0.005, np.radians([1, -1, 0.5])]
    errs = {}
    for qp in ("osqp", "riccati"):
        opts = {k: v for k, v in setup.options["mpc"].items() if k != "horizon"}
        ctrl = MPC(horizon=H, qp=qp, **opts)
        s = run(setup, ctrl, duration=1.0, X0=X0, Xd0=np.zeros(6), clearances=False)
        assert np.all(s.status == ControllerStatus.OK.value)
        e = s.X - setup.reference.sample(s.t)[0]
        errs[qp] = np.abs(e[len(s.t) // 2 :]).max(axis=0)
    assert np.all(errs["riccati"] <= errs["osqp"] * (1 + 1e-3) + 1e-9), errs
