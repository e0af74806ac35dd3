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
from conftest import PROBLEMS, clarabel, clarabel_qp

from wdpss_opt.control.base import ControllerOptionError
from wdpss_opt.control.lqp import FREE, LOWER, UPPER, StageLQP
from wdpss_opt.control.mpc import MPC
from wdpss_opt.errors import InputError, SolverError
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
        ref = clarabel_qp(m.qp_data(current=True))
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
    # the empty working set (the cached free factor's composed maps) = the dense KKT solve
    xf, vf, _, _ = lq.riccati(x0, e, np.zeros_like(ws), lt, ut)
    zf, _, _ = _dense_kkt(m, np.zeros_like(ws), lt, ut)
    duf = np.einsum("kij,kj->ki", lq.G, vf - np.einsum("kij,kj->ki", lq.C, xf[:H]))
    assert np.abs(np.r_[xf.ravel(), duf.ravel()] - zf).max() < 1e-9 * (1 + np.abs(zf).max())
    # ... and is stationary: every input fixed at its free value (the per-stage pass, not
    # the composed maps) gives the same point and a zero gradient in v (zero multipliers)
    all_fixed = np.full_like(ws, LOWER)
    x2, v2, g2, _ = lq.riccati(x0, e, all_fixed, vf, vf)
    assert np.abs(x2 - xf).max() < 1e-9 * (1 + np.abs(xf).max())
    _, y_all, _ = _dense_kkt(m, all_fixed, vf, vf)
    assert np.abs(y_all).max() < 1e-7 * (1 + np.abs(yd).max()), np.abs(y_all).max()
    assert np.abs(g2).max() < 1e-7 * (1 + np.abs(yd).max()), np.abs(g2).max()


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
    ref = clarabel_qp(qp)
    z = np.r_[res.x.ravel(), res.du.ravel()]
    assert np.abs(z - ref).max() / (1 + np.abs(ref).max()) < 1e-6


def test_fallback_when_the_active_set_is_capped(setup):
    """max_iter=1 on a step with active rows: status QP_NOT_SOLVED naming the method, and
    the applied forces still meet the exact tension limits at the measured state."""
    m = _mpc(setup, margin=53.0, max_iter=1)
    X, Xd = _perturbed(setup, 0.5, 0.01, seed=0)
    tau = m.step(0.5, X, Xd)
    assert m.status is ControllerStatus.QP_NOT_SOLVED
    assert "riccati" in m.detail
    # the one pass from the (cold) empty working set: the unconstrained optimum, by the
    # dense KKT solve of the same QP without tension rows, which violates a tension row
    # (so "not converged" is right) ...
    upd = m.last_update
    _, _, lt, ut = m._stage_data(upd.l, upd.u)
    zf, _, _ = _dense_kkt(m, np.zeros((H, m.n), np.int8), lt, ut)
    assert np.abs(m._z - zf).max() < 1e-9 * (1 + np.abs(zf).max())
    At = m.qp_data(current=True).A.toarray()[-m.n * H :]
    v = At @ zf
    assert np.any(v < lt.ravel() - 1e-6) or np.any(v > ut.ravel() + 1e-6)
    # ... and the applied forces still meet the exact tension limits at the measured state
    t = m._eval(X, Xd, tau, np.zeros(6))[1]
    assert np.all(t >= m._lo - 1e-6) and np.all(t <= m._hi + 1e-6)
    m2 = _mpc(setup, margin=53.0)
    m2.step(0.5, X, Xd)
    assert m2.status is ControllerStatus.OK
    ref = clarabel_qp(m2.qp_data(current=True))
    assert np.abs(m2._z - ref).max() / (1 + np.abs(ref).max()) < 1e-6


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


# ---------------------------------------------------------------------- stage problems
NXS = 12


def _random_stages(rng, Hs: int, n: int) -> tuple:
    """Random stage matrices (well conditioned Tu) and weights of a StageLQP."""
    Ad = np.eye(NXS) + 0.05 * rng.normal(size=(Hs, NXS, NXS))
    Bd = 0.1 * rng.normal(size=(Hs, NXS, n))
    C = rng.normal(size=(Hs, n, NXS))
    Tu = np.eye(n) + 0.3 * rng.normal(size=(Hs, n, n))
    q = rng.uniform(0.1, 10, NXS)
    M = rng.normal(size=(NXS, NXS))
    return Ad, Bd, C, Tu, q, M @ M.T, 0.1


def _dense_box_qp(stages, x0, e, lt, ut) -> np.ndarray:
    """The stage QP in its original variables z = (x_0..x_H, du_0..du_H-1), solved by
    Clarabel (interior point, tight tolerances): the independent reference."""
    Ad, Bd, C, Tu, q, Pt, r = stages
    Hs, n = Tu.shape[0], Tu.shape[1]
    nx = NXS * (Hs + 1)
    nz = nx + n * Hs
    P = np.zeros((nz, nz))
    for k in range(1, Hs + 1):
        P[NXS * k : NXS * (k + 1), NXS * k : NXS * (k + 1)] = np.diag(q) + (Pt if k == Hs else 0)
    P[nx:, nx:] = r * np.eye(n * Hs)
    Aeq = np.zeros((nx, nz))
    beq = np.zeros(nx)
    Aeq[:NXS, :NXS] = np.eye(NXS)
    beq[:NXS] = x0
    Ain = np.zeros((n * Hs, nz))
    for k in range(Hs):
        rr = NXS * (k + 1)
        Aeq[rr : rr + NXS, rr : rr + NXS] = np.eye(NXS)
        Aeq[rr : rr + NXS, NXS * k : NXS * (k + 1)] = -Ad[k]
        Aeq[rr : rr + NXS, nx + n * k : nx + n * (k + 1)] = -Bd[k]
        beq[rr : rr + NXS] = e[k]
        Ain[n * k : n * (k + 1), NXS * k : NXS * (k + 1)] = C[k]
        Ain[n * k : n * (k + 1), nx + n * k : nx + n * (k + 1)] = Tu[k]
    lo, hi = lt.ravel(), ut.ravel()
    fu, fl = np.isfinite(hi), np.isfinite(lo)
    G = np.vstack([Ain[fu], -Ain[fl]])
    h = np.r_[hi[fu], -lo[fl]]
    return clarabel(P, np.zeros(nz), G, h, Aeq, beq)


def _stage_problem(seed: int, Hs: int = 6, n: int = 4):
    """A StageLQP on random stages, x0, e, and its unconstrained optimum's v."""
    rng = np.random.default_rng(seed)
    stages = _random_stages(rng, Hs, n)
    Ad, Bd, C, Tu, q, Pt, r = stages
    x0 = rng.normal(size=NXS)
    e = 0.1 * rng.normal(size=(Hs, NXS))
    lq = StageLQP(Hs, q, r, Pt)
    lq.set_stages(Ad, Bd, C, Tu)
    inf = np.full((Hs, n), np.inf)
    return lq, stages, x0, e, lq.solve(x0, e, -inf, inf).v


def _rel_err(res, ref) -> float:
    z = np.r_[res.x.ravel(), res.du.ravel()]
    return np.abs(z - ref).max() / (1 + np.abs(ref).max())


def test_a_bound_at_the_free_optimum_converges_in_few_passes():
    """A lower bound within a few ulps of the unconstrained optimum (below, at, above; cold
    and warm with that input fixed): once cycled LOWER/FREE to the cap (528 of 2640 cases of
    the reviewer's family not converged). Now every case converges within 3 passes and v is
    the free optimum (the bound is weakly active: same point) to 1e-9 relative (the warm
    starts reach it through the fixed-input Riccati pass, not the free one); a few equal
    Clarabel's optimum of the dense QP to 1e-5 (Clarabel's own accuracy there, ~1e-6)."""
    Hs, n = 6, 4
    worst, passes = 0.0, 0
    for seed in range(2):
        lq, stages, x0, e, vf = _stage_problem(seed, Hs, n)
        inf = np.full((Hs, n), np.inf)
        for k, i in [(0, 0), (2, 1), (5, 3)]:
            for m in range(-4, 30, 3):
                lt = -inf.copy()
                lt[k, i] = vf[k, i] + m * np.spacing(abs(vf[k, i]))
                for warm in (False, True):
                    ws0 = None
                    if warm:
                        ws0 = np.zeros((Hs, n), np.int8)
                        ws0[k, i] = LOWER
                    res = lq.solve(x0, e, lt, inf, ws0, 25)
                    assert res.converged, (seed, k, i, m, warm, res.iterations)
                    passes = max(passes, res.iterations)
                    worst = max(worst, np.abs(res.v - vf).max() / (1 + np.abs(vf).max()))
                    if m in (-4, 2, 29) and not warm and (k, i) == (2, 1):
                        # an interior point on a weakly active bound: ~1e-6 accurate
                        assert _rel_err(res, _dense_box_qp(stages, x0, e, lt, inf)) < 1e-5
    assert passes <= 3 and worst < 1e-9, (passes, worst)


def test_a_cycling_primal_dual_case_ends_at_the_optimum():
    """The reviewer's non-degenerate cycle (H 4, n 3, box [-1, 1]: the set after pass 10 =
    the one after pass 6, never converged): the repeat is detected, single pivots finish,
    the optimum = Clarabel's to 1e-8, within the default cap of 25 passes."""
    Hs, n = 4, 3
    rng = np.random.default_rng(0)
    stages = _random_stages(rng, Hs, n)
    Ad, Bd, C, Tu, q, Pt, r = stages
    x0 = rng.normal(size=NXS)
    e = 0.1 * rng.normal(size=(Hs, NXS))
    lt, ut = -np.ones((Hs, n)), np.ones((Hs, n))
    lq = StageLQP(Hs, q, r, Pt)
    lq.set_stages(Ad, Bd, C, Tu)
    res = lq.solve(x0, e, lt, ut)
    assert res.converged and res.iterations > 10, res.iterations
    assert _rel_err(res, _dense_box_qp(stages, x0, e, lt, ut)) < 1e-8
    # the primal-dual rule alone (no single pivots within 10 passes) does not settle
    assert not lq.solve(x0, e, lt, ut, None, 10).converged


def test_random_box_qps_equal_an_interior_point_solver_or_are_flagged():
    """Random box QPs, most inputs active (box 0.3 mean |v_free|; boxes only, with equal
    bounds, with infinite ones and warm starts at them): every converged solve = Clarabel to
    1e-6; with the default cap 25 the hard ones may stop, and then they are flagged (their
    iterate is not the optimum), and with 200 passes all converge."""
    Hs, n = 6, 4
    flagged = 0
    for seed in range(10):
        lq, stages, x0, e, vf = _stage_problem(seed, Hs, n)
        s = np.abs(vf).mean()
        lt, ut = -0.3 * s * np.ones((Hs, n)), 0.3 * s * np.ones((Hs, n))
        mode = seed % 3
        ws0 = None
        if mode == 1:
            lt[:, 2] = ut[:, 2] = 0.1 * s
        if mode == 2:
            lt[:, 0], ut[:, 1] = -np.inf, np.inf
            ws0 = np.full((Hs, n), LOWER if seed % 2 else UPPER, np.int8)
        ref = _dense_box_qp(stages, x0, e, lt, ut)
        res = lq.solve(x0, e, lt, ut, ws0, 25)
        if res.converged:
            assert _rel_err(res, ref) < 1e-6, seed
        else:
            flagged += 1
            assert _rel_err(res, ref) > 1e-6, seed
            long = lq.solve(x0, e, lt, ut, ws0, 200)
            assert long.converged and _rel_err(long, ref) < 1e-6, seed
    assert flagged <= 3, flagged


def test_a_failed_refresh_leaves_no_stale_stages():
    """set_stages with a singular Tu after a good one: solve raises instead of using the
    previous window's matrices; a good set_stages afterwards equals a fresh solver's."""
    lq, stages, x0, e, vf = _stage_problem(3, 4, 3)
    Ad, Bd, C, Tu, q, Pt, r = stages
    bad = Tu.copy()
    bad[1] = 0.0
    with pytest.raises(SolverError, match="stage 1"):
        lq.set_stages(2 * Ad, Bd, C, bad)
    lt, ut = -np.ones((4, 3)), np.ones((4, 3))
    with pytest.raises(InputError, match="set_stages first"):
        lq.solve(x0, e, lt, ut)
    lq.set_stages(Ad, Bd, C, Tu)
    ref = _dense_box_qp(stages, x0, e, lt, ut)
    assert _rel_err(lq.solve(x0, e, lt, ut, None, 200), ref) < 1e-6


def test_mpc_retries_a_failed_riccati_refresh(setup, monkeypatch):
    """MPC(qp="riccati"): a refresh whose set_stages fails raises, and the refresh index is
    not kept: the next step refreshes again (and equals Clarabel on its QP)."""
    m = _mpc(setup)
    X, Xd = _perturbed(setup, 0.5, 0.01, seed=1)
    m.step(0.5, X, Xd)
    good = m._lqp.set_stages

    def broken(*args):
        raise SolverError("lqp: injected failure")

    monkeypatch.setattr(m._lqp, "set_stages", broken)
    t_next = 0.5 + m.lin_every * DT  # a refresh period
    with pytest.raises(SolverError, match="injected"):
        m.step(t_next, X, Xd)
    assert m._j_matrix is None
    monkeypatch.setattr(m._lqp, "set_stages", good)
    m.step(t_next + DT, X, Xd)
    assert m.status is ControllerStatus.OK and m._j_matrix is not None
    ref = clarabel_qp(m.qp_data(current=True))
    assert np.abs(m._z - ref).max() / (1 + np.abs(ref).max()) < 1e-6


def test_bad_solve_arguments_are_named():
    """NaN in x0, e, lt or ut, wrong shapes, lt = +inf, lt > ut, a bad ws0 or max_iter:
    InputError naming the argument; +-inf bounds are no bound (= the free optimum), and a
    warm start fixing an input at an infinite bound frees it (no NaN)."""
    Hs, n = 4, 3
    lq, stages, x0, e, vf = _stage_problem(0, Hs, n)
    lt, ut = -np.ones((Hs, n)), np.ones((Hs, n))

    def nan_at(a, idx):
        a = np.array(a, dtype=float)
        a[idx] = np.nan
        return a

    cases = {
        "x0": dict(x0=nan_at(x0, 3)),
        "e": dict(e=nan_at(e, (1, 2))),
        "lt": dict(lt=nan_at(lt, (0, 0))),
        "ut": dict(ut=nan_at(ut, (2, 1))),
    }
    for name, kw in cases.items():
        args = dict(x0=x0, e=e, lt=lt, ut=ut) | kw
        with pytest.raises(InputError, match=rf"\b{name}\b.*NaN"):
            lq.solve(**args)
    shapes = {"x0": x0[:-1], "e": e[:-1], "lt": lt[0], "ut": ut.T}
    for name, val in shapes.items():
        args = dict(x0=x0, e=e, lt=lt, ut=ut) | {name: val}
        with pytest.raises(InputError, match=rf"\b{name}\b has shape"):
            lq.solve(**args)
    with pytest.raises(InputError, match="x0 is not finite"):
        lq.solve(np.r_[np.inf, x0[1:]], e, lt, ut)
    with pytest.raises(InputError, match="lt has an infinite"):
        lq.solve(x0, e, np.full((Hs, n), np.inf), np.full((Hs, n), np.inf))
    with pytest.raises(InputError, match="lower tension bound above"):
        lq.solve(x0, e, ut, lt)
    with pytest.raises(InputError, match="ws0"):
        lq.solve(x0, e, lt, ut, np.full((Hs, n), 5))
    with pytest.raises(InputError, match="ws0"):
        lq.solve(x0, e, lt, ut, np.zeros(n))
    for bad in (0, 1.5, True):
        with pytest.raises(InputError, match="max_iter"):
            lq.solve(x0, e, lt, ut, None, bad)
    # infinite bounds, warm start fixed at them: freed, the free optimum in one pass
    inf = np.full((Hs, n), np.inf)
    for w in (LOWER, UPPER):
        res = lq.solve(x0, e, -inf, inf, np.full((Hs, n), w, np.int8), 1)
        assert res.converged and np.all(res.ws == FREE)
        assert np.abs(res.v - vf).max() < 1e-9 * (1 + np.abs(vf).max())
    with pytest.raises(InputError, match="finite"):
        StageLQP(Hs, np.r_[np.nan, np.ones(11)], 0.1, np.eye(12))


# ---------------------------------------------------------------------- C (mpc_lqp.c) vs Python
_HARNESS = r"""
#include <stdio.h>
#include "mpc_lqp.h"
#define NW MPC_STEP_N_WIRES
#define H MPC_STEP_HORIZON
#define NL (72 + 18 * NW + NW * NW)
#define NR (12 + 12 * H + NW * H)
double mpc_step_dt, mpc_step_r, mpc_step_qdiag[12], mpc_step_P_term[144];
static int get(double *a, size_t n) { return fread(a, sizeof *a, n, stdin) == n; }
int main(void)
{
    static double L[H][NL], lb[NR], ub[NR];
    const double *lin[H];
    double cmd, mi, du[NW];
    int k, it, rc;
    for (k = 0; k < H; ++k) lin[k] = L[k];
    while (get(&cmd, 1)) {
        if (cmd == 1.0) {
            if (!get(&mpc_step_dt, 1) || !get(&mpc_step_r, 1) || !get(mpc_step_qdiag, 12) ||
                !get(mpc_step_P_term, 144) || !get(&L[0][0], H * NL)) return 3;
            printf("set %d\n", mpc_lqp_set_stages(lin));
        } else if (cmd == 2.0) {
            mpc_lqp_reset();
        } else {
            if (!get(&mi, 1) || !get(lb, NR) || !get(ub, NR)) return 4;
            for (k = 0; k < NW; ++k) du[k] = 0.0;
            rc = mpc_lqp_solve(lb, ub, (int)mi, du, &it);
            printf("%d %d", rc, it);
            for (k = 0; k < NW; ++k) printf(" %.17g", du[k]);
            printf("\n");
        }
    }
    return 0;
}
"""
CH, CNW, CDT, CR = 6, 4, 1e-2, 0.1
CNL = 72 + 18 * CNW + CNW * CNW


@pytest.fixture(scope="module")
def lqp_harness(tmp_path_factory):
    """mpc_lqp.c (as shipped) compiled with a harness reading commands on stdin (H 6, 4
    wires; dt, r, q, P_term and the stages per problem), its MPC_LQP_* constants from
    codegen's lqp_defines (as the generated config header)."""
    import shutil
    import subprocess

    from wdpss_opt.codegen.common import template
    from wdpss_opt.codegen.mpc_step import lqp_defines

    if shutil.which("cc") is None:
        pytest.skip("no C compiler")
    d = tmp_path_factory.mktemp("lqp_c")
    for name in ("mpc_lqp.c", "mpc_lqp.h", "mpc_linalg.h"):
        (d / name).write_text(template(name))
    cfg = [f"#define MPC_STEP_N_WIRES {CNW}", f"#define MPC_STEP_HORIZON {CH}", *lqp_defines()]
    cfg.append("extern double mpc_step_dt, mpc_step_r, mpc_step_qdiag[12], mpc_step_P_term[144];")
    (d / "mpc_step_config.h").write_text("\n".join(cfg) + "\n")
    (d / "harness.c").write_text(_HARNESS)
    cmd = ["cc", "-O2", "-std=c99", "-Wall", "-Wextra", "-Werror", "-I.", "-o", "h"]
    subprocess.run([*cmd, "harness.c", "mpc_lqp.c", "-lm"], cwd=d, check=True)

    def run(chunks: list[np.ndarray]) -> list[str]:
        buf = b"".join(np.asarray(c, dtype=float).tobytes() for c in chunks)
        out = subprocess.run([str(d / "h")], input=buf, capture_output=True, check=True)
        return out.stdout.decode().strip().split("\n")

    return run


def _packed_stages(rng) -> np.ndarray:
    """Random packed Jacobians (Fq, Fqd, Fu, Tq, Tqd, Tu; column-major) of CH stages."""
    L = np.zeros((CH, CNL))
    for k in range(CH):
        blocks = (
            rng.normal(size=(6, 6)),
            rng.normal(size=(6, 6)),
            3 * rng.normal(size=(6, CNW)),
            rng.normal(size=(CNW, 6)),
            rng.normal(size=(CNW, 6)),
            np.eye(CNW) + 0.3 * rng.normal(size=(CNW, CNW)),
        )
        L[k] = np.concatenate([b.ravel(order="F") for b in blocks])
    return L


def _unpacked(L: np.ndarray) -> tuple:
    """Ad, Bd, C, Tu of the packed stages: the semi-implicit Euler rows, written here again
    from the definition (dqd+ = dqd + dt (Fq dq + Fqd dqd + Fu du), dq+ = dq + dt dqd+)."""
    off = np.cumsum([0, 36, 36, 6 * CNW, 6 * CNW, 6 * CNW, CNW * CNW])
    shp = [(6, 6), (6, 6), (6, CNW), (CNW, 6), (CNW, 6), (CNW, CNW)]
    Fq, Fqd, Fu, Tq, Tqd, Tu = (
        np.array([row[off[b] : off[b + 1]].reshape(shp[b], order="F") for row in L])
        for b in range(6)
    )
    Ad = np.zeros((CH, 12, 12))
    Bd = np.zeros((CH, 12, CNW))
    Ad[:, 6:, :6], Ad[:, 6:, 6:] = CDT * Fq, np.eye(6) + CDT * Fqd
    Bd[:, 6:] = CDT * Fu
    Ad[:, :6] = np.concatenate([np.tile(np.eye(6), (CH, 1, 1)), np.zeros((CH, 6, 6))], 2)
    Ad[:, :6] += CDT * Ad[:, 6:]
    Bd[:, :6] = CDT * Bd[:, 6:]
    return Ad, Bd, np.concatenate([Tq, Tqd], axis=2), Tu


def _rows(x0, eq, lo, hi) -> tuple[np.ndarray, np.ndarray]:
    """OSQP's l, u (dx_0, the dynamics rows (d^v, d^q) per stage, the tension rows)."""
    lb = np.r_[x0, eq.ravel(), lo.ravel()]
    return lb, np.r_[x0, eq.ravel(), hi.ravel()]


def _c_problem(seed: int) -> tuple:
    """Random weights and packed stages, the harness's set command and a Python StageLQP."""
    rng = np.random.default_rng(seed)
    q = rng.uniform(0.1, 10, 12)
    M = rng.normal(size=(12, 12))
    Pt = M @ M.T
    L = _packed_stages(rng)
    lq = StageLQP(CH, q, CR, Pt)
    lq.set_stages(*_unpacked(L))
    return rng, [[1.0, CDT, CR], q, Pt, L], lq


def _c_record(rng) -> tuple:
    """x0, the dynamics rows and the StageLQP offsets e of one period."""
    x0, eq = rng.normal(size=12), 0.1 * rng.normal(size=(CH, 12))
    return x0, eq, np.hstack([CDT * eq[:, :6] + eq[:, 6:], eq[:, :6]])


def _tight(lq, x0, e, f: float) -> tuple[np.ndarray, np.ndarray]:
    """A box of +-f mean |v| of the unconstrained optimum: most inputs active."""
    inf = np.full((CH, CNW), np.inf)
    s = np.abs(lq.solve(x0, e, -inf, inf).v).mean()
    return np.full((CH, CNW), -f * s), np.full((CH, CNW), f * s)


def _c_vs_python_cases() -> tuple[list, list]:
    """Harness commands and the Python results they must give (status, passes, du_0)."""
    from wdpss_opt.control.lqp import shift_working_set

    chunks, expected = [], []
    for seed in range(3):
        rng, cmd, lq = _c_problem(seed)
        chunks += cmd
        expected.append(("set", 0))
        for mode in ("box", "equal", "inf", "tight"):
            for max_iter, warm in ((25, True), (25, False), (1, True), (2, True)):
                chunks.append([2.0])
                ws = None
                for _ in range(4):
                    x0, eq, e = _c_record(rng)
                    lo = -rng.uniform(0.5, 20, (CH, CNW))
                    hi = rng.uniform(0.5, 20, (CH, CNW))
                    if mode == "equal":
                        lo[:, 2] = hi[:, 2] = 0.1
                    if mode == "inf":
                        lo[:, 0], hi[:, 1] = -np.inf, np.inf
                    if mode == "tight":
                        lo, hi = _tight(lq, x0, e, 0.3)
                    if not warm:
                        chunks.append([2.0])
                        ws = None
                    chunks += [[3.0, max_iter], *_rows(x0, eq, lo, hi)]
                    ws0 = None if ws is None else shift_working_set(ws)
                    res = lq.solve(x0, e, lo, hi, ws0, max_iter)
                    ws = res.ws
                    expected.append((int(res.converged), res.iterations, res.du[0]))
    # cases that cycle (found by search: seed, record, box): single pivots, caps around them
    for seed, rec, f in ((3, 1, 0.1), (35, 4, 0.3)):
        rng, cmd, lq = _c_problem(seed)
        chunks += cmd
        expected.append(("set", 0))
        for _ in range(rec + 1):
            x0, eq, e = _c_record(rng)
        lo, hi = _tight(lq, x0, e, f)
        for max_iter in (12, 13, 20, 60):
            chunks += [[2.0], [3.0, max_iter], *_rows(x0, eq, lo, hi)]
            res = lq.solve(x0, e, lo, hi, None, max_iter)
            expected.append((int(res.converged), res.iterations, res.du[0]))
    return chunks, expected


def test_c_solver_equals_python_step_for_step(lqp_harness):
    """mpc_lqp.c vs StageLQP on random stages: box, equal and infinite bounds, tight boxes,
    two cases that cycle (single pivots), caps 1, 2, 12, 13, 20, 25, 60, cold and warm
    (shifted) starts: the status, the Riccati passes and du_0 equal (du_0 to 1e-11
    relative)."""
    from wdpss_opt.control.lqp import PDAS_PASSES

    chunks, expected = _c_vs_python_cases()
    out = lqp_harness(chunks)
    worst, passes = 0.0, []
    for line, exp in zip(out, expected, strict=True):
        if exp[0] == "set":
            assert line == "set 0"
            continue
        f = line.split()
        assert (int(f[0]), int(f[1])) == exp[:2], (line, exp[:2])
        du = np.array(f[2:], float)
        worst = max(worst, np.abs(du - exp[2]).max() / (1 + np.abs(exp[2]).max()))
        passes.append(exp[1])
    assert worst < 1e-11, worst
    # the cases reached the single pivots and converged there (and were capped before)
    assert max(passes) > PDAS_PASSES + 5, max(passes)
    assert sum(e[0] == 1 and e[1] > PDAS_PASSES for e in expected) >= 2
    assert sum(e[0] == 0 and e[1] > PDAS_PASSES for e in expected) >= 1
    print(f"C vs Python: {len(passes)} solves, max |du0| difference {worst:.2e} (relative)")


def test_c_solver_error_codes(lqp_harness):
    """The C error codes: a singular Tu (-1) then no stages (-3) on solve; P_term -1e6 I:
    Huu not positive definite (-2); max_iter 0, a NaN bound, lt = +inf, lt > ut: bad input
    (-4), and after them a good solve still equals Python's."""
    rng, cmd, lq = _c_problem(0)
    x0, eq, e = _c_record(rng)
    lo, hi = -np.ones((CH, CNW)), np.ones((CH, CNW))
    good = [[3.0, 25], *_rows(x0, eq, lo, hi)]
    L = cmd[3].copy()
    L[3, 72 + 18 * CNW : 72 + 18 * CNW + CNW] = 0.0  # stage 3: Tu's first column
    bad_tu = [cmd[0], cmd[1], cmd[2], L]
    bad_pd = [cmd[0], cmd[1], -1e6 * np.eye(12), cmd[3]]
    nan_lo, inf_lo = lo.copy(), lo.copy()
    nan_lo[2, 1], inf_lo[0, 0] = np.nan, np.inf
    bad = [
        [[3.0, 0], *_rows(x0, eq, lo, hi)],
        [[3.0, 25], *_rows(x0, eq, nan_lo, hi)],
        [[3.0, 25], *_rows(x0, eq, inf_lo, np.full((CH, CNW), np.inf))],
        [[3.0, 25], *_rows(x0, eq, hi, lo)],
    ]
    out = lqp_harness([*bad_tu, *good, *bad_pd, *good, *cmd, *sum(bad, []), *good])
    res = lq.solve(x0, e, lo, hi)
    assert out[:2] == ["set -1", "-3 0 0 0 0 0"]
    assert out[2:4] == ["set -2", "-3 0 0 0 0 0"]
    assert out[4] == "set 0"
    assert [line.split()[:2] for line in out[5:9]] == [["-4", "0"]] * 4
    f = out[9].split()
    assert (int(f[0]), int(f[1])) == (1, res.iterations) and res.converged
    assert np.abs(np.array(f[2:], float) - res.du[0]).max() < 1e-11 * (1 + np.abs(res.du).max())
