"""Exact tension distribution for redundancy 2 (n = 8, rank A = 6), vectorised over poses.

``t = t_p + N lambda`` with ``N`` an orthonormal basis of the null space of A; the limits become
2 n half-planes in ``lambda`` (a convex polygon, the idea of Gouttefarde et al., IEEE T-RO 2015).
In the metric of ``N^T W N`` the QP optimum is the projection of the unconstrained minimiser onto
the polygon: the point itself, its projection onto a violated edge, or a vertex whose KKT
multipliers are non-negative.

For a diagonal W the unconstrained minimiser is the particular solution nearest ``t_ref`` in the
W metric, ``t_ref + W^-1/2 Y^T z`` with ``Y`` the orthonormalised rows of ``A W^-1/2`` (modified
Gram-Schmidt, :func:`_orthonormal_rows_t`): the null space is needed only for the few poses
where that point leaves the limits. Every array is component-major, (index, pose), so each
numpy call runs over all poses at once.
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

_BLOCK = 512
"""Poses per block of a transposing copy (pose-major A to component-major)."""


def _by_index(A: np.ndarray) -> np.ndarray:
    """Structure matrices A (N, m, n) as the component-major view (m, n, N) (no copy;
    C-contiguous when A comes from :meth:`Robot.call <wdpss_opt.model.Robot.call>`'s batched
    path)."""
    return A.transpose(1, 2, 0)


def _cholesky_rows(A: np.ndarray, b: np.ndarray, tref: np.ndarray):
    """:func:`_cholesky_rows_t` of pose-major A (N, m, n) and b (N, m)."""
    return _cholesky_rows_t(_by_index(A), np.ascontiguousarray(b.T), tref)


def _rhs_rows(At: np.ndarray, bT: np.ndarray, tref: np.ndarray) -> np.ndarray:
    """``[A | b - A t_ref]`` (m, n + 1, N), a fresh array, from ``At`` (m, n, N), ``bT`` (m, N)."""
    m, n, N = At.shape
    R = np.empty((m, n + 1, N))
    if At.flags.c_contiguous:
        R[:, :n] = At
    else:  # a transposing copy, in blocks of poses that stay in cache (twice as fast)
        for k in range(0, N, _BLOCK):
            R[:, :n, k : k + _BLOCK] = At[:, :, k : k + _BLOCK]
    np.subtract(bT, tref @ R[:, :n], out=R[:, n])
    return R


def _orthonormal_rows_t(R: np.ndarray) -> np.ndarray:
    """Modified Gram-Schmidt on the rows of ``A`` in ``R = [A | r]`` (m, n + 1, N), in place.

    Afterwards ``R = [Y | z]`` with ``A = L Y`` (L lower triangular, the Cholesky factor of
    ``A A^T``; Y orthonormal rows spanning the row space of A) and ``z = L^-1 r``. Returns ``ok``
    (N,): False where a pivot ``L_kk`` is not positive or ``min L_kk < 1e-6 max L_kk`` (cond(A)
    above about 1e6: A is near rank loss and the SVD decides).
    """
    m, n1, N = R.shape
    n = n1 - 1
    diag = np.empty((m, N))
    tmp = np.empty((n1, N))
    for k in range(m):
        yk = R[k]
        nrm = np.sqrt(np.einsum("wN,wN->N", yk[:n], yk[:n]))
        diag[k] = nrm
        yk /= np.where(nrm > 0.0, nrm, 1.0)
        if k + 1 < m:
            c = np.einsum("wN,iwN->iN", yk[:n], R[k + 1 :, :n])
            for i in range(k + 1, m):
                R[i] -= np.multiply(yk, c[i - k - 1], out=tmp)
    return diag.min(axis=0) > 1e-6 * diag.max(axis=0)


def _null_basis_t(Y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Orthonormal basis ``v1, v2`` (n, K) of the complement of the orthonormal rows Y
    (m, n, K) (m = n - 2): two columns of the projector ``I - Y^T Y`` (the longest, then the
    longest remainder), orthonormalised."""
    K = Y.shape[2]
    poses = np.arange(K)
    pdiag = np.einsum("kjN,kjN->jN", Y, Y)
    np.subtract(1.0, pdiag, out=pdiag)  # diagonal of the projector I - Y^T Y
    j1 = np.argmax(pdiag, axis=0)
    v1 = np.einsum("kjN,kN->jN", Y, np.take_along_axis(Y, j1[None, None], 1)[:, 0])
    np.negative(v1, out=v1)  # column j1 of the projector
    v1[j1, poses] += 1.0
    v1 /= np.sqrt(pdiag[j1, poses])
    pdiag -= v1 * v1  # |P e_j - v1 (v1 . P e_j)|^2 = P_jj - v1_j^2
    j2 = np.argmax(pdiag, axis=0)
    v2 = np.einsum("kjN,kN->jN", Y, np.take_along_axis(Y, j2[None, None], 1)[:, 0])
    np.negative(v2, out=v2)
    v2[j2, poses] += 1.0
    v2 -= v1 * np.einsum("jN,jN->N", v1, v2)
    v2 /= np.sqrt(np.einsum("jN,jN->N", v2, v2))
    return v1, v2


def _cholesky_rows_t(At: np.ndarray, bT: np.ndarray, tref: np.ndarray):
    """Null spaces and particular solutions through the factor ``L`` of ``A A^T = L L^T``.

    ``Y = L^-1 A`` (:func:`_orthonormal_rows_t`: modified Gram-Schmidt, which gives the
    Cholesky factor without forming ``A A^T``) has orthonormal rows spanning the row space of
    A, so ``I - Y^T Y`` projects onto the null space and ``t_p = t_ref + Y^T L^-1 (b - A
    t_ref)`` is the particular solution nearest ``t_ref``; the basis is
    :func:`_null_basis_t`. Component-major: ``At`` (m, n, N) structure matrices, ``bT``
    (m, N) wrenches (N, N m), ``tref`` (n,) N.

    Returns ``v1, v2`` (n, N) the basis, ``tp`` (n, N), ``ok`` (N,) (see
    :func:`_orthonormal_rows_t`).
    """
    n = At.shape[1]
    R = _rhs_rows(At, bT, tref)
    ok = _orthonormal_rows_t(R)
    Y = R[:, :n]
    tp = np.einsum("kjN,kN->jN", Y, R[:, n])
    tp += tref[:, None]
    v1, v2 = _null_basis_t(Y)
    return v1, v2, tp, ok


def _null_spaces(A: np.ndarray, b: np.ndarray, tref: np.ndarray):
    """:func:`_null_spaces_t` of pose-major A (N, m, n) and b (N, m)."""
    return _null_spaces_t(_by_index(A), np.ascontiguousarray(b.T), tref)


def _null_spaces_t(At: np.ndarray, bT: np.ndarray, tref: np.ndarray):
    """Orthonormal null-space bases ``v1, v2`` (n, N), particular solutions ``tp`` (n, N)
    nearest ``tref``, rank-6 flag (N,): :func:`_cholesky_rows_t` (component-major ``At``
    (m, n, N), ``bT`` (m, N)), and the SVD where A is near rank loss (rank 6 there when the
    smallest singular value exceeds 1e-10 of the largest)."""
    v1, v2, tp, ok = _cholesky_rows_t(At, bT, tref)
    full = np.ones(At.shape[2], dtype=bool)
    if not ok.all():
        _svd_null_spaces(At, bT, tref, np.nonzero(~ok)[0], v1, v2, tp, full)
    return v1, v2, tp, full


def _svd_null_spaces(At, bT, tref, idx, v1, v2, tp, full) -> None:
    """The SVD's null-space basis, particular solution and rank-6 flag for the poses ``idx``,
    written into ``v1, v2, tp`` (n, N) and ``full`` (N,)."""
    Ak = At[:, :, idx].transpose(2, 0, 1)  # (K, m, n)
    if not finite(Ak):  # a wire of zero length at a pose (NaN pose data)
        raise NotFiniteStructure("the structure matrix contains NaN or inf")
    U, S, Vt = np.linalg.svd(Ak)
    full[idx] = S[:, -1] > 1e-10 * S[:, 0]
    v1[:, idx], v2[:, idx] = Vt[:, 6, :].T, Vt[:, 7, :].T
    Sinv = np.where(S > 1e-10 * S[:, :1], 1.0 / np.where(S > 0, S, 1.0), 0.0)
    r = bT[:, idx].T - Ak @ tref
    coef = np.einsum("kji,kj->ki", U, r) * Sinv
    tp[:, idx] = (tref + np.einsum("kji,kj->ki", Vt[:, :6, :], coef)).T


def solve(spec: Spec, A: np.ndarray, b: np.ndarray):
    """Exact QP optimum for N poses (redundancy 2): t (N, n), found (N,), rank6 (N,).

    :func:`solve_t` of pose-major A (N, 6, n) and b (N, 6).
    """
    tT, found, rank6, _ = solve_t(spec, _by_index(A), np.ascontiguousarray(b.T))
    return np.ascontiguousarray(tT.T), found, rank6


def solve_t(spec: Spec, At: np.ndarray, bT: np.ndarray):
    """Exact QP optimum for N poses (redundancy 2), component-major: ``At`` (6, n, N), ``bT``
    (6, N). Returns tensions (n, N) (N), found (N,), rank6 (N,), and ``inside`` (N,): the
    poses whose unconstrained optimum is within the limits (their tensions need no clip).

    Diagonal W: the unconstrained optimum is ``t_ref + W^-1/2 Y^T z`` from the orthonormalised
    rows of ``A W^-1/2`` (:func:`_orthonormal_rows_t`); the null space is built only for the
    poses where it leaves the limits (then :func:`_on_polygon`, in the basis ``W^-1/2 V``
    with ``V`` orthonormal, so ``Q = I`` and ``lambda_0 = 0``). Poses near rank loss and a
    full W go through :func:`_solve_general`.
    """
    if not spec.W_diag:
        return _solve_general(spec, At, bT)
    n = At.shape[1]
    w = spec.w
    scale = None if np.all(w == w[0]) else 1.0 / np.sqrt(w)  # W = c I: the Euclidean metric
    R = _rhs_rows(At, bT, spec.t_ref)
    if scale is not None:
        R[:, :n] *= scale[:, None]  # A W^-1/2 (the residual b - A t_ref is unchanged)
    ok = _orthonormal_rows_t(R)
    Y = R[:, :n]
    tT = np.einsum("kjN,kN->jN", Y, R[:, n])  # W^1/2 (t - t_ref)
    if scale is not None:
        tT *= scale[:, None]
    tT += spec.t_ref[:, None]
    with np.errstate(invalid="ignore"):  # NaN where A has NaN: not inside
        inside = ok & ((tT >= spec.t_min[:, None]) & (tT <= spec.t_max[:, None])).all(axis=0)
    found, rank6 = inside.copy(), ok.copy()
    rest = np.nonzero(~inside & ok)[0]
    if rest.size:
        v1, v2 = _null_basis_t(np.ascontiguousarray(Y[:, :, rest]))
        if scale is not None:
            v1 *= scale[:, None]
            v2 *= scale[:, None]
        K = rest.size
        Q = np.tile([1.0, 0.0, 1.0], (K, 1))
        Nb = np.stack([v1.T, v2.T], axis=2)  # (K, n, 2)
        t_rest, found[rest] = _on_polygon(spec, Nb, tT[:, rest].T, Q, np.zeros((K, 2)))
        tT[:, rest] = t_rest.T
    bad = np.nonzero(~ok)[0]
    if bad.size:  # near rank loss: the general path (the SVD decides the rank)
        tb, fb, rb, ib = _solve_general(spec, np.ascontiguousarray(At[:, :, bad]), bT[:, bad])
        tT[:, bad], found[bad], rank6[bad], inside[bad] = tb, fb, rb, ib
    return tT, found, rank6, inside


def _solve_general(spec: Spec, At: np.ndarray, bT: np.ndarray):
    """:func:`solve_t` for any W (and poses near rank loss): ``t = t_p + v1 lam_1 + v2
    lam_2`` from :func:`_null_spaces_t`; the unconstrained optimum ``lam0 = -Q^-1 c`` (``Q =
    N^T W N``, ``c = N^T W (t_p - t_ref)``, 2 x 2 in closed form) is the answer where it is
    within the limits; the other poses go to :func:`_on_polygon`."""
    v1, v2, tp, rank6 = _null_spaces_t(At, bT, spec.t_ref)
    e = tp - spec.t_ref[:, None]
    if spec.W_diag:
        w = spec.w[:, None]
        Wv1, Wv2 = w * v1, w * v2
    else:
        Wv1, Wv2 = spec.W @ v1, spec.W @ v2
    q11, q12, q22 = _colsum(Wv1, v1), _colsum(Wv1, v2), _colsum(Wv2, v2)
    c1, c2 = _colsum(Wv1, e), _colsum(Wv2, e)
    det = q11 * q22 - q12 * q12
    lam1 = (q12 * c2 - q22 * c1) / det
    lam2 = (q12 * c1 - q11 * c2) / det
    tT = v1 * lam1
    tT += tp
    tT += v2 * lam2
    with np.errstate(invalid="ignore"):  # NaN tensions where A lost rank: not inside
        inside = rank6 & ((tT >= spec.t_min[:, None]) & (tT <= spec.t_max[:, None])).all(axis=0)
    found = inside.copy()
    rest = np.nonzero(~inside & rank6)[0]
    if rest.size:
        Nb = np.stack([v1[:, rest].T, v2[:, rest].T], axis=2)  # (K, n, 2)
        Q = np.stack([q11[rest], q12[rest], q22[rest]], axis=1)
        lam = np.stack([lam1[rest], lam2[rest]], axis=1)
        t_rest, found[rest] = _on_polygon(spec, Nb, tp[:, rest].T, Q, lam)
        tT[:, rest] = t_rest.T
    return tT, found, rank6, inside


def _colsum(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``sum_j a_j b_j`` per pose of (n, N) arrays: (N,)."""
    return np.einsum("jN,jN->N", a, b)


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


_STATUS_DTYPE = f"<U{max(len(st.value) for st in Status)}"


def solve_batch(spec: Spec, A: np.ndarray, b: np.ndarray, poses):
    """Polygon solver over N poses: statuses (N,) str, tensions (N, n) (N), wrench residuals
    (N,) (N, N m), margins (N,) (N), messages (N strings).

    Every optimum is re-checked: tensions within the limits (after a clip of at most 1e-7 N)
    and residual <= res_tol; near-degenerate polygons are refined on the active set, and
    the rest diagnosed (infeasible, or rank loss with the rank in the message). The work runs
    component-major (:func:`solve_t`); only those poses are handled one by one.
    """
    N = A.shape[0]
    if spec.n != 8:
        raise InputError(f"solver 'polygon' needs redundancy 2 (8 wires), the rig has {spec.n}")
    At, bT = _by_index(A), np.ascontiguousarray(b.T)
    tT, found, rank6, inside = solve_t(spec, At, bT)
    lo, hi = spec.t_min[:, None], spec.t_max[:, None]
    clip_err = np.zeros(N)
    if not inside.all():  # clip the others (the poses inside are within the limits)
        idx = np.nonzero(~inside)[0]
        t_out = tT[:, idx]
        clipped = np.minimum(np.maximum(t_out, lo), hi)
        clip_err[idx] = np.max(np.abs(t_out - clipped), axis=0)
        tT[:, idx] = clipped
    tensions = np.ascontiguousarray(tT.T)
    if At.flags.c_contiguous:  # A t - b in the layout A is stored in
        r = np.einsum("iwN,wN->iN", At, tT)
        r -= bT
        resid = np.max(np.abs(r, out=r), axis=0)
    else:
        r = np.einsum("Niw,Nw->Ni", A, tensions)
        r -= b
        resid = np.max(np.abs(r, out=r), axis=1)
    good = found & (clip_err <= 1e-7) & (resid <= spec.res_tol)
    mg = np.min(np.minimum(tT - lo, hi - tT), axis=0)
    status = np.full(N, Status.SOLVED.value, dtype=_STATUS_DTYPE)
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
        else:
            tr = None
            if found[k]:  # near-degenerate polygon: refine exactly on the active set
                tr = polish_active_set(spec, A[k], b[k], tensions[k])
            if tr is not None:
                tensions[k], mg[k] = tr, margin(spec, tr)
            else:
                st, tk, msg, mk = diagnose(spec, A[k], b[k], X)
                status[k], tensions[k], messages[k], mg[k] = st.value, tk, msg, mk
        resid[k] = np.max(np.abs(A[k] @ tensions[k] - b[k]))
    return status, tensions, resid, mg, messages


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
        st, t, res, mg, msg = solve_batch(
            self.spec, A[None], b[None], None if X is None else np.asarray(X)[None]
        )
        dt = time.perf_counter() - t0
        return TensionResult(
            Status(str(st[0])), t[0], float(res[0]), float(mg[0]), 0, dt, self.name, msg[0]
        )

    def solve_many(self, A: np.ndarray, b: np.ndarray, P, progress: bool = False) -> TensionBatch:
        N = A.shape[0]
        t0 = time.perf_counter()
        st, t, resid, mg, msgs = solve_batch(self.spec, A, b, P)
        dt = (time.perf_counter() - t0) / max(N, 1)
        zeros = np.zeros(N, dtype=int)
        return TensionBatch(st, t, resid, mg, zeros, np.full(N, dt), self.name, tuple(msgs))
