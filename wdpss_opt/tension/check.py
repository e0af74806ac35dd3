"""What "solved" means: every answer is verified before it is reported.

Two checks, both ending in tensions exactly within the limits with a wrench residual
<= ``spec.res_tol`` (:data:`~.result.RESIDUAL_TOL`, 1e-8, for limits up to 1e5 N):

* :func:`certify` (fast, vectorised): a solver's primal-dual pair ``(x, y)`` (OSQP's polished
  answer) is accepted when, after moving the wires with a nonzero bound multiplier onto that
  bound (by at most ``bound_tol``), every tension is within its limits, the residual is
  <= res_tol and the KKT stationarity error ``g = W (t - t_ref) + A^T y_eq + y_bound`` is
  at most ``grad_tol`` (see :class:`~wdpss_opt.tension.problem.Spec`). The multiplier signs
  hold by construction, so ``t`` is the exact optimum of the QP whose linear term is shifted by
  ``g`` (and whose wrench is ``A t``): it lies within ``sqrt(n) |g| / lam_min(W) <=
  1e-8 max(span)`` N of the true optimum (strong convexity).
* :func:`polish_active_set` (exact): the active set is read off the solver's tensions, the
  equality-constrained QP on it is solved exactly (6 x 6 Schur complement for diagonal W, the
  KKT system or its SVD otherwise) and its KKT conditions are verified; wires that leave their
  limits are added and wrong-signed multipliers released.
"""

from __future__ import annotations

import numpy as np

from .problem import NotFiniteStructure, Spec, finite


def margin(spec: Spec, t: np.ndarray) -> float:
    """Distance (N) of the nearest tension to its limits (negative outside)."""
    return float(np.minimum(t - spec.t_min, spec.t_max - t).min())


def kkt_system(spec: Spec, A, b) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(K, k_lo, k_hi)`` of :func:`certify` for a structure matrix A and wrench b.

    The QP in OSQP's form has the constraints ``l <= C t <= u`` with ``C = [A; I]``,
    ``l = [b; t_min]``, ``u = [b; t_max]``; ``K = [[W, C^T], [C, 0]]`` is its KKT matrix
    (n + 6 + n square), ``k_lo = [-q; l]``, ``k_hi = [-q; u]`` (``q = -W t_ref``).
    """
    n = spec.n
    K = np.zeros((2 * n + 6, 2 * n + 6))
    K[:n, :n] = spec.W
    K[:n, n : n + 6] = A.T
    K[n : n + 6, :n] = A
    K[:n, n + 6 :] = K[n + 6 :, :n] = np.eye(n)
    k_lo = np.concatenate([-spec.q, b, spec.t_min])
    k_hi = np.concatenate([-spec.q, b, spec.t_max])
    return K, k_lo, k_hi


def certify(spec: Spec, K, k_lo, k_hi, x, y):
    """(t, residual, margin) verified from a primal-dual pair, or None when it is not verified.

    ``K, k_lo, k_hi`` from :func:`kkt_system`; ``x`` (n,) finite; ``y`` (6 + n,) the
    multipliers of ``C = [A; I]`` in OSQP's sign convention (``W (t - t_ref) + C^T y = 0`` at
    the optimum, bound multipliers > 0 on upper, < 0 on lower bounds). One product
    ``K [t; y] = [W t + C^T y; A t; t]`` gives the stationarity error, the wrench residual and
    the margin. Written for speed (a dozen numpy calls; reductions in Python on ``tolist()``,
    faster than numpy's on vectors this short).
    """
    n = spec.n
    yb = y[6:]
    # wires with a bound multiplier onto that bound (sign(yb) 1e300 pushes past it), all clipped
    t = np.minimum(np.maximum(x + np.sign(yb) * 1e300, spec.t_min), spec.t_max)  # a clip
    d = (t - x).tolist()
    if max(d) > spec.bound_tol or min(d) < -spec.bound_tol:
        return None
    p = K @ np.concatenate((t, y))
    # min(p - k_lo, k_hi - p) = (-|W (t - t_ref) + C^T y|, -|A t - b|, distance to the limits)
    m = np.minimum(p - k_lo, k_hi - p).tolist()
    res = -min(m[n : n + 6])
    if not (res <= spec.res_tol and -min(m[:n]) <= spec.grad_tol):
        return None
    return t, res, min(m[n + 6 :])


def _kkt_diag(spec: Spec, A, b, lo, hi):
    """:func:`_kkt_free` for diagonal W through the 6 x 6 Schur complement (fast path)."""
    w = spec.w
    t = np.where(lo, spec.t_min, np.where(hi, spec.t_max, spec.t_ref))
    free = ~(lo | hi)
    Af = A * free  # fixed columns zeroed
    D = free / w
    S = (Af * D) @ Af.T
    r = b - A @ t
    try:
        y = np.linalg.solve(S, r)
    except np.linalg.LinAlgError:
        return None
    if not np.abs(y).max() <= 1e9 * (1.0 + np.abs(r).max()):
        return None  # S (nearly) singular: rounding noise in A would steer t; see _kkt_svd
    t = t + D * (A.T @ y)
    g = w * (t - spec.t_ref) - A.T @ y
    g[free] = 0.0
    return t, g


def _kkt_free(spec: Spec, A, b, lo, hi):
    """Exact QP optimum with the wires in ``lo`` / ``hi`` fixed at their limits.

    Returns (t, bound multipliers g) with ``g_i = [W (t - t_ref) + A^T nu]_i`` (zero on free
    wires, >= 0 required on lower-bound wires, <= 0 on upper-bound wires), or None.
    """
    if spec.W_diag and np.count_nonzero(~(lo | hi)) >= 6:
        out = _kkt_diag(spec, A, b, lo, hi)
        if (
            out is not None
            and np.all(np.isfinite(out[0]))
            and np.abs(A @ out[0] - b).max() <= 1e-10 * (1.0 + np.abs(b).max())
        ):
            return out
    fixed = lo | hi
    free = ~fixed
    t = np.where(lo, spec.t_min, np.where(hi, spec.t_max, 0.0))
    F = np.nonzero(free)[0]
    rhs_eq = b - A[:, fixed] @ t[fixed]
    W = spec.W
    k = F.size
    K = np.zeros((k + 6, k + 6))
    K[:k, :k] = W[np.ix_(F, F)]
    K[:k, k:] = A[:, F].T
    K[k:, :k] = A[:, F]
    rhs = np.concatenate(
        [W[F] @ spec.t_ref - W[np.ix_(F, np.nonzero(fixed)[0])] @ t[fixed], rhs_eq]
    )
    sol = None
    try:
        sol = np.linalg.solve(K, rhs)
        big = 1e9 * (1.0 + np.abs(rhs).max())
        if (
            not np.all(np.isfinite(sol))
            or np.abs(sol).max() > big
            or np.abs(K @ sol - rhs).max() > 1e-9 * (1.0 + np.abs(rhs).max())
        ):
            sol = None
    except np.linalg.LinAlgError:
        sol = None
    if sol is None:  # rank-deficient A_F: minimum-norm multipliers through the SVD
        sol = _kkt_svd(W[np.ix_(F, F)], A[:, F], rhs[:k], rhs_eq)
        if sol is None:
            return None
    t[F] = sol[:k]
    nu = sol[k:]
    g = W @ (t - spec.t_ref) + A.T @ nu
    g[F] = 0.0
    return t, g


def _kkt_svd(Wff, Af, h, r):
    """Solve ``Wff x + Af^T nu = h``, ``Af x = r`` when Af may lose rank (x exact, nu min-norm)."""
    try:
        L = np.linalg.cholesky(Wff)
    except np.linalg.LinAlgError:
        return None
    c = np.linalg.solve(Wff, h)  # unconstrained minimiser
    B = np.linalg.solve(L, Af.T).T  # Af L^{-T}
    y0 = L.T @ c
    Bp = np.linalg.pinv(B, rcond=1e-10)
    y = y0 + Bp @ (r - B @ y0)
    nu = -Bp.T @ (y - y0)
    x = np.linalg.solve(L.T, y)
    return np.concatenate([x, nu])


def polish_active_set(spec: Spec, A, b, t0, max_rounds: int | None = None):
    """Exact optimum near a solver's tensions ``t0`` by a short active-set iteration.

    Returns verified tensions (within the limits exactly, residual <= res_tol, KKT
    multiplier signs right to a relative 1e-7) or None.
    """
    span = spec.span
    tol = 1e-6 * span
    lo = t0 <= spec.t_min + tol
    hi = (t0 >= spec.t_max - tol) & ~lo
    gscale = 1e-7 * spec.grad_scale
    for _ in range(max_rounds or 2 * spec.n + 2):
        out = _kkt_free(spec, A, b, lo, hi)
        if out is None:
            return None
        t, g = out
        free = ~(lo | hi)
        v_lo = free & (t < spec.t_min - 1e-10 * span)
        v_hi = free & (t > spec.t_max + 1e-10 * span)
        if v_lo.any() or v_hi.any():
            viol = np.where(v_lo, spec.t_min - t, 0.0) + np.where(v_hi, t - spec.t_max, 0.0)
            i = int(np.argmax(viol))
            lo[i] |= bool(v_lo[i])
            hi[i] |= bool(v_hi[i])
            continue
        bad = np.where(lo, -g, 0.0) + np.where(hi, g, 0.0)
        if bad.max(initial=0.0) > gscale:
            i = int(np.argmax(bad))
            lo[i] = hi[i] = False
            continue
        t = np.minimum(np.maximum(t, spec.t_min), spec.t_max)
        if np.abs(A @ t - b).max() <= spec.res_tol:
            return t
        return None
    return None


def verified(spec: Spec, A, b, x, y=None, kkt=None):
    """(t, residual, margin) verified by :func:`certify` (when the multipliers ``y`` are given;
    ``kkt`` the :func:`kkt_system` if at hand) or else by :func:`polish_active_set`; None when
    neither verifies an optimum near ``x``."""
    if y is not None:
        out = certify(spec, *(kkt or kkt_system(spec, A, b)), x, y)
        if out is not None:
            return out
    if not finite(A):  # a wire of zero length at the pose (checked off the hot path)
        raise NotFiniteStructure("the structure matrix contains NaN or inf")
    t = polish_active_set(spec, A, b, x)
    if t is None:
        return None
    return t, float(np.abs(A @ t - b).max()), margin(spec, t)
