"""Exact tension distribution for redundancy 2 (n = 8, rank A = 6), vectorised over poses.

``t = t_p + N lambda`` with ``N`` an orthonormal basis of the null space of A; the limits become
2 n half-planes in ``lambda`` (a convex polygon, the idea of Gouttefarde et al., IEEE T-RO 2015).
In the metric of ``N^T W N`` the QP optimum is the projection of the unconstrained minimiser onto
the polygon: the point itself, its projection onto a violated edge, or a vertex whose KKT
multipliers are non-negative.
"""

from __future__ import annotations

import time

import numpy as np

from ..errors import InputError
from .backend import Backend
from .check import margin, polish_active_set
from .infeasible import diagnose, pose_text
from .problem import NotFiniteStructure, Spec, finite
from .result import Status, TensionBatch, TensionResult


def _cholesky_rows(A: np.ndarray, b: np.ndarray, tref: np.ndarray):
    """Null spaces and particular solutions through the Cholesky factor of ``A A^T``.

    With ``A A^T = L L^T`` (6 x 6, factorised by hand, vectorised over poses) ``Y = L^-1 A`` has
    orthonormal rows spanning the row space of A, so ``I - Y^T Y`` projects onto the null space
    and ``t_p = t_ref + Y^T L^-1 (b - A t_ref)`` is the particular solution nearest ``t_ref``.
    The null-space basis is two projector columns (the longest, then the longest remainder),
    orthonormalised. Arrays are (index, pose): every formula runs on length-N vectors.

    Returns ``v1, v2`` (n, N) the basis, ``tp`` (n, N), ``ok`` (N,): False where a pivot is
    not positive or ``L`` is ill-conditioned (``min L_ii < 1e-6 max L_ii``, i.e. cond(A) above
    about 1e6: the normal equations would lose too many digits).
    """
    N, m, n = A.shape
    S = np.ascontiguousarray((A @ A.transpose(0, 2, 1)).transpose(1, 2, 0))  # (m, m, N)
    R = np.empty((m, n + 1, N))  # right-hand sides [A | b - A t_ref]
    R[:, :n] = A.transpose(1, 2, 0)
    R[:, n] = (b - A @ tref).T
    L = np.zeros((m, m, N))
    ok = np.ones(N, dtype=bool)
    for i in range(m):
        col = S[i:, i] - np.einsum("jkN,kN->jN", L[i:, :i], L[i, :i])
        ok &= col[0] > 0.0
        d = np.sqrt(np.where(col[0] > 0.0, col[0], 1.0))
        L[i, i] = d
        L[i + 1 :, i] = col[1:] / d
        R[i] -= np.einsum("kN,kcN->cN", L[i, :i], R[:i])  # forward substitution, in place
        R[i] /= d
    diag = np.einsum("iiN->iN", L)
    ok &= diag.min(axis=0) > 1e-6 * diag.max(axis=0)
    Y, z = R[:, :n], R[:, n]
    tp = tref[:, None] + np.einsum("kjN,kN->jN", Y, z)
    pdiag = 1.0 - np.einsum("kjN,kjN->jN", Y, Y)  # diagonal of the projector I - Y^T Y
    poses = np.arange(N)
    j1 = np.argmax(pdiag, axis=0)
    v1 = -np.einsum("kjN,kN->jN", Y, Y[:, j1, poses])  # column j1 of the projector
    v1[j1, poses] += 1.0
    v1 /= np.sqrt(pdiag[j1, poses])
    j2 = np.argmax(pdiag - v1 * v1, axis=0)  # |P e_j - v1 (v1 . P e_j)|^2 = P_jj - v1_j^2
    v2 = -np.einsum("kjN,kN->jN", Y, Y[:, j2, poses])
    v2[j2, poses] += 1.0
    v2 -= v1 * np.einsum("jN,jN->N", v1, v2)
    v2 /= np.sqrt(np.einsum("jN,jN->N", v2, v2))
    return v1, v2, tp, ok


def _null_spaces(A: np.ndarray, b: np.ndarray, tref: np.ndarray):
    """Orthonormal null-space bases ``v1, v2`` (n, N), particular solutions ``tp`` (n, N)
    nearest ``tref``, rank-6 flag (N,): :func:`_cholesky_rows`, and the SVD where A is near
    rank loss (rank 6 there when the smallest singular value exceeds 1e-10 of the largest)."""
    v1, v2, tp, ok = _cholesky_rows(A, b, tref)
    full = np.ones(A.shape[0], dtype=bool)
    if not ok.all():
        idx = np.nonzero(~ok)[0]
        if not finite(A[idx]):  # a wire of zero length at a pose (NaN pose data)
            raise NotFiniteStructure("the structure matrix contains NaN or inf")
        U, S, Vt = np.linalg.svd(A[idx])
        full[idx] = S[:, -1] > 1e-10 * S[:, 0]
        v1[:, idx], v2[:, idx] = Vt[:, 6, :].T, Vt[:, 7, :].T
        Sinv = np.where(S > 1e-10 * S[:, :1], 1.0 / np.where(S > 0, S, 1.0), 0.0)
        r = b[idx] - A[idx] @ tref
        coef = np.einsum("kji,kj->ki", U, r) * Sinv
        tp[:, idx] = (tref + np.einsum("kji,kj->ki", Vt[:, :6, :], coef)).T
    return v1, v2, tp, full


def solve(spec: Spec, A: np.ndarray, b: np.ndarray):
    """Exact QP optimum for N poses (redundancy 2): t (N, n), found (N,), rank6 (N,).

    ``t = t_p + v1 lam_1 + v2 lam_2``; the unconstrained optimum ``lam0 = -Q^-1 c`` (``Q = N^T W
    N``, ``c = N^T W (t_p - t_ref)``, 2 x 2 in closed form) is the answer where it is within
    the limits; the other poses go to :func:`_on_polygon`.
    """
    v1, v2, tp, rank6 = _null_spaces(A, b, spec.t_ref)
    e = tp - spec.t_ref[:, None]
    if spec.W_diag:
        w = spec.w[:, None]
        Wv1, Wv2 = w * v1, w * v2
    else:
        Wv1, Wv2 = spec.W @ v1, spec.W @ v2
    q11, q12, q22 = (Wv1 * v1).sum(0), (Wv1 * v2).sum(0), (Wv2 * v2).sum(0)
    c1, c2 = (Wv1 * e).sum(0), (Wv2 * e).sum(0)
    det = q11 * q22 - q12 * q12
    lam1 = (q12 * c2 - q22 * c1) / det
    lam2 = (q12 * c1 - q11 * c2) / det
    t = (tp + v1 * lam1 + v2 * lam2).T  # (N, n)
    inside = rank6 & np.all((t >= spec.t_min) & (t <= spec.t_max), axis=1)
    found = inside.copy()
    rest = np.nonzero(~inside & rank6)[0]
    if rest.size:
        Nb = np.stack([v1[:, rest].T, v2[:, rest].T], axis=2)  # (K, n, 2)
        Q = np.stack([q11[rest], q12[rest], q22[rest]], axis=1)
        lam = np.stack([lam1[rest], lam2[rest]], axis=1)
        t[rest], found[rest] = _on_polygon(spec, Nb, tp[:, rest].T, Q, lam)
    return t, found, rank6


def _on_polygon(spec: Spec, Nb, tp, Q, lam0):
    """Optimum on the polygon for K poses whose unconstrained optimum ``lam0`` is outside.

    With ``Q = L L^T`` (2 x 2 Cholesky, closed form) and ``mu = L^T lambda`` the metric is
    Euclidean: the optimum is the projection of ``mu0`` onto the polygon, i.e. ``mu0`` itself
    (within 1e-9 N), its projection onto a violated side that is feasible, or else the vertex
    with non-negative KKT multipliers nearest ``mu0``. Returns t (K, n) and found (K,).
    """
    K = Nb.shape[0]
    l11 = np.sqrt(Q[:, 0])
    l21 = Q[:, 1] / l11
    l22 = np.sqrt(np.maximum(Q[:, 2] - l21 * l21, 1e-300))
    mu0 = np.stack([l11 * lam0[:, 0] + l21 * lam0[:, 1], l22 * lam0[:, 1]], axis=1)
    # wire i: t_i = tp_i + Nb_i . lambda = tp_i + nt_i . mu with nt_i = L^{-1} Nb_i
    nt0 = Nb[:, :, 0] / l11[:, None]
    nt1 = (Nb[:, :, 1] - l21[:, None] * nt0) / l22[:, None]
    nt = np.stack([nt0, nt1], axis=2)  # (K, n, 2)
    norm = np.sqrt(nt0 * nt0 + nt1 * nt1)
    tiny = norm < 1e-12
    safe = np.where(tiny, 1.0, norm)
    nu = nt / safe[:, :, None]
    lo = (spec.t_min - tp) / safe
    hi = (spec.t_max - tp) / safe
    tol = 1e-9 * spec.span / safe  # 1e-9 N-scale tolerance in mu units
    p0 = (nu @ mu0[:, :, None])[:, :, 0]
    fixed_bad = np.any(
        tiny & ((tp < spec.t_min - 1e-9 * spec.span) | (tp > spec.t_max + 1e-9 * spec.span)),
        axis=1,
    )
    lo = np.where(tiny, -np.inf, lo)
    hi = np.where(tiny, np.inf, hi)

    def feasible(proj):  # proj (K, n) or (K, m, n): nu_i . mu for candidates
        ex = (slice(None),) + (None,) * (proj.ndim - 2)
        lo_, hi_, tol_ = lo[ex], hi[ex], tol[ex]
        return np.all((proj >= lo_ - tol_) & (proj <= hi_ + tol_), axis=-1)

    best = np.full(K, np.inf)
    mu_best = np.zeros((K, 2))
    ok0 = feasible(p0) & ~fixed_bad
    best[ok0] = 0.0
    mu_best[ok0] = mu0[ok0]
    # Sides: project mu0 onto the violated side of each slab.
    target = np.where(p0 > hi, hi, np.where(p0 < lo, lo, np.nan))
    step = target - p0  # (K, n)
    gram = nu @ nu.transpose(0, 2, 1)
    proj_e = p0[:, None, :] + step[:, :, None] * gram  # [k, i, j] = nu_j . (mu0 + step_i nu_i)
    ok_e = feasible(proj_e) & np.isfinite(step) & ~fixed_bad[:, None] & ~ok0[:, None]
    dist_e = np.where(ok_e, step * step, np.inf)
    ie = np.argmin(dist_e, axis=1)
    de = dist_e[np.arange(K), ie]
    upd = de < best
    best[upd] = de[upd]
    mu_best[upd] = mu0[upd] + step[upd, ie[upd], None] * nu[upd, ie[upd]]
    # Vertices: pairs of slab sides with KKT multipliers >= 0, where no side was optimal.
    need = ~np.isfinite(best) & ~fixed_bad
    if need.any():
        mu_v, dv = _vertices(nu[need], lo[need], hi[need], tol[need], mu0[need])
        k = np.nonzero(need)[0]
        upd = dv < np.inf
        mu_best[k[upd]] = mu_v[upd]
        best[k[upd]] = dv[upd]
    # lambda = L^{-T} mu
    lam2 = mu_best[:, 1] / l22
    lam1 = (mu_best[:, 0] - l21 * lam2) / l11
    t = tp + Nb[:, :, 0] * lam1[:, None] + Nb[:, :, 1] * lam2[:, None]
    return t, np.isfinite(best)


def _vertices(nu, lo, hi, tol, mu0):
    """Best KKT vertex of the polygon per pose: (mu (K, 2), squared distance (K,), inf if none).

    Every pair of slabs (i < j) and side (lower or upper of each) is a candidate vertex; it
    counts when its KKT multipliers (the coefficients of ``mu0 - v`` on the outward normals)
    are >= 0 and it is feasible. All candidates are evaluated at once.
    """
    K, n, _ = nu.shape
    ii, jj = np.triu_indices(n, 1)
    a_i, a_j = nu[:, ii, :], nu[:, jj, :]  # (K, P, 2)
    det = a_i[..., 0] * a_j[..., 1] - a_i[..., 1] * a_j[..., 0]
    ok_det = np.abs(det) > 1e-10
    det = np.where(ok_det, det, 1.0)
    cands, dists = [], []
    for si in (0, 1):
        for sj in (0, 1):
            hi_i = (hi if si else lo)[:, ii]
            hi_j = (hi if sj else lo)[:, jj]
            vx = (hi_i * a_j[..., 1] - hi_j * a_i[..., 1]) / det
            vy = (a_i[..., 0] * hi_j - a_j[..., 0] * hi_i) / det
            rx, ry = mu0[:, None, 0] - vx, mu0[:, None, 1] - vy
            alpha = (rx * a_j[..., 1] - ry * a_j[..., 0]) / det
            beta = (a_i[..., 0] * ry - a_i[..., 1] * rx) / det
            # outward normals: +nu on the hi side, -nu on the lo side
            alpha = alpha if si else -alpha
            beta = beta if sj else -beta
            with np.errstate(invalid="ignore"):
                proj = nu[:, None, :, 0] * vx[..., None] + nu[:, None, :, 1] * vy[..., None]
                feas = np.all(
                    (proj >= (lo - tol)[:, None, :]) & (proj <= (hi + tol)[:, None, :]), axis=2
                )
            ok = ok_det & (alpha >= -1e-12) & (beta >= -1e-12) & np.isfinite(vx + vy) & feas
            cands.append(np.stack([vx, vy], axis=2))
            dists.append(np.where(ok, rx * rx + ry * ry, np.inf))
    d = np.concatenate(dists, axis=1)  # (K, 4 P)
    v = np.concatenate(cands, axis=1)
    k = np.argmin(d, axis=1)
    rows = np.arange(K)
    return v[rows, k], d[rows, k]


def solve_batch(spec: Spec, A: np.ndarray, b: np.ndarray, poses):
    """Polygon solver over N poses: statuses (N,) str, tensions, margins, messages (N lists).

    Every optimum is re-checked: tensions within the limits (after a clip of at most 1e-7 N)
    and residual <= res_tol; near-degenerate polygons are refined on the active set, and
    the rest diagnosed (infeasible, or rank loss with the rank in the message).
    """
    N = A.shape[0]
    if spec.n != 8:
        raise InputError(f"solver 'polygon' needs redundancy 2 (8 wires), the rig has {spec.n}")
    t, found, rank6 = solve(spec, A, b)
    tensions = np.minimum(np.maximum(t, spec.t_min), spec.t_max)
    clip_err = np.max(np.abs(t - tensions), axis=1)
    resid = np.max(np.abs((A @ tensions[:, :, None])[:, :, 0] - b), axis=1)
    good = found & (clip_err <= 1e-7) & (resid <= spec.res_tol)
    status = np.full(N, Status.SOLVED.value, dtype=object)
    mg = np.min(np.minimum(tensions - spec.t_min, spec.t_max - tensions), axis=1)
    messages = [""] * N
    for k in np.nonzero(~good)[0]:
        X = None if poses is None else poses[k]
        if not rank6[k]:
            rk = int(np.linalg.matrix_rank(A[k], tol=1e-10 * np.linalg.norm(A[k], 2)))
            st, tk, msg, mk = diagnose(spec, A[k], b[k], X)
            status[k] = Status.SOLVER_ERROR.value
            tensions[k], mg[k] = tk, mk
            messages[k] = (
                f"solver 'polygon' needs rank(A) = 6 (redundancy 2); A has rank {rk} "
                f"at {pose_text(X)}; use solver='osqp' ({st.value}: {msg})"
            )
            continue
        if found[k]:  # near-degenerate polygon: refine exactly on the active set
            tr = polish_active_set(spec, A[k], b[k], tensions[k])
            if tr is not None:
                tensions[k], mg[k] = tr, margin(spec, tr)
                continue
        st, tk, msg, mk = diagnose(spec, A[k], b[k], X)
        status[k], tensions[k], messages[k], mg[k] = st.value, tk, msg, mk
    return status.astype(str), tensions, mg, messages


class PolygonBackend(Backend):
    """The exact polygon method as a backend: :meth:`solve` and :meth:`solve_many` go through
    :func:`solve_batch` (vectorised over the poses, checks included). No state between poses.
    Needs 8 wires (redundancy 2)."""

    name = "polygon"

    def __init__(self, spec: Spec):
        if spec.n != 8:
            raise InputError(f"solver 'polygon' needs redundancy 2 (8 wires), the rig has {spec.n}")
        super().__init__(spec)

    def solve(self, A: np.ndarray, b: np.ndarray, X, t0: float) -> TensionResult:
        st, t, mg, msg = solve_batch(
            self.spec, A[None], b[None], None if X is None else np.asarray(X)[None]
        )
        t_ = t[0]
        res = float(np.abs(A @ t_ - b).max())
        dt = time.perf_counter() - t0
        return TensionResult(Status(st[0]), t_, res, float(mg[0]), 0, dt, self.name, msg[0])

    def solve_many(self, A: np.ndarray, b: np.ndarray, P, progress: bool = False) -> TensionBatch:
        N = A.shape[0]
        t0 = time.perf_counter()
        st, t, mg, msgs = solve_batch(self.spec, A, b, P)
        dt = (time.perf_counter() - t0) / max(N, 1)
        resid = np.max(np.abs(np.einsum("kij,kj->ki", A, t) - b), axis=1)
        zeros = np.zeros(N, dtype=int)
        return TensionBatch(st, t, resid, mg, zeros, np.full(N, dt), self.name, tuple(msgs))
