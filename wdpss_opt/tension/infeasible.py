"""Poses no solver could solve: the largest-margin LP, a Farkas direction put into words.

Infeasible poses get ``tensions`` that meet the wrench exactly with the smallest uniform
violation of the limits (LP ``max s: A t = b, t_min + s <= t <= t_max - s``) and ``margin = s
< 0``; when ``b`` is outside the range of A, the bounded least-squares tensions and ``margin =
-inf``. The message names a direction ``d`` with ``d . b`` above the most the wires can do along
it, ``max over the limits of d . A t``.
"""

from __future__ import annotations

import numpy as np

from .check import margin, polish_active_set
from .problem import Spec
from .result import Status

_AXES = (
    "force along {s}x",
    "force along {s}y",
    "force along {s}z",
    "moment about {s}x",
    "moment about {s}y",
    "moment about {s}z",
)


def farkas_gap(d, A, b, spec: Spec) -> tuple[float, float]:
    """(d . b, max over the limits of d . A t): infeasibility is proven when the first is larger."""
    c = A.T @ d
    cap = float(np.sum(np.where(c > 0, c * spec.t_max, c * spec.t_min)))
    return float(d @ b), cap


def _bls_direction(spec: Spec, A, b) -> tuple[np.ndarray, np.ndarray]:
    """Residual of the bounded least-squares tensions (a Farkas direction when nonzero), t."""
    from scipy.optimize import lsq_linear

    # bvls needs t_min < t_max strictly: wires with t_min == t_max are fixed, the rest solved
    fixed = spec.t_min >= spec.t_max
    t = spec.t_min.copy()
    free = ~fixed
    if free.any():
        r0 = b - A[:, fixed] @ spec.t_min[fixed]
        sol = lsq_linear(
            A[:, free], r0, bounds=(spec.t_min[free], spec.t_max[free]), method="bvls", tol=1e-13
        )
        t[free] = np.minimum(np.maximum(sol.x, spec.t_min[free]), spec.t_max[free])
    return b - A @ t, t


def _max_margin_lp(spec: Spec, A, b):
    """Tensions meeting the wrench with the largest uniform distance s to the limits (LP).

    Returns (t, s) or None when the equality A t = b has no solution at all.
    """
    from scipy.optimize import linprog

    n = spec.n
    c = np.zeros(n + 1)
    c[-1] = -1.0
    one = np.ones((n, 1))
    A_ub = np.block([[-np.eye(n), one], [np.eye(n), one]])
    b_ub = np.concatenate([-spec.t_min, spec.t_max])
    # A t = b with orthonormal rows: V^T t = S^-1 U^T b over the singular values above 1e-13 of
    # the largest (near +/-90 deg A has singular values of ~1e-9; as rows of ~1e-9 norm the
    # LP solver's absolute tolerance ignored them and found "margin -1" where 15-26 N hold).
    # Directions of smaller singular values are rank loss: b must have no part along them.
    U, S, Vt = np.linalg.svd(A, full_matrices=False)
    keep = S > 1e-13 * S[0]
    c_b = U.T @ b
    if np.any(np.abs(c_b[~keep]) > 1e-12 * (1.0 + np.abs(b).max())):
        return None  # b outside the range of A
    A_eq = np.hstack([Vt[keep], np.zeros((int(keep.sum()), 1))])
    b_eq = c_b[keep] / S[keep]
    res = linprog(
        c,
        A_ub=A_ub,
        b_ub=b_ub,
        A_eq=A_eq,
        b_eq=b_eq,
        bounds=[(None, None)] * (n + 1),
        method="highs",
    )
    if res.status != 0:
        return None
    return res.x[:n], float(res.x[n])


def pose_text(X) -> str:
    """The pose in words (m, deg) for messages."""
    if X is None:
        return "the given structure matrix"
    X = np.asarray(X, dtype=float)
    a = np.rad2deg(X[3:])
    return (
        f"pose (x, y, z) = ({X[0]:.4g}, {X[1]:.4g}, {X[2]:.4g}) m, "
        f"(roll, pitch, yaw) = ({a[0]:.4g}, {a[1]:.4g}, {a[2]:.4g}) deg"
    )


def _message(d, A, b, spec: Spec, X) -> str:
    """The Farkas direction in words; numbers in N (``spec.unit`` N per tension unit)."""
    d = d / np.linalg.norm(d)
    need, cap = farkas_gap(d, A, b, spec)
    u = spec.unit
    k = int(np.argmax(np.abs(d)))
    main = _AXES[k].format(s="+" if d[k] > 0 else "-")
    return (
        f"cannot produce {main}: direction force ({d[0]:.2f}, {d[1]:.2f}, {d[2]:.2f}) "
        f"with moment ({d[3]:.2f}, {d[4]:.2f}, {d[5]:.2f}) at {pose_text(X)}: the balance "
        f"needs {need * u:.4g} along it, tensions within [{spec.t_min.min() * u:g}, "
        f"{spec.t_max.max() * u:g}] N give at most {cap * u:.4g}"
    )


def _proves(d, A, b, spec: Spec, scale: float) -> bool:
    """True when ``d`` is a Farkas certificate: ``d . b`` above the most the wires give."""
    if d is None or not np.all(np.isfinite(d)) or not np.any(d):
        return False
    need, cap = farkas_gap(d / np.linalg.norm(d), A, b, spec)
    return need > cap + 1e-12 * scale


def diagnose(spec: Spec, A, b, X, direction=None):
    """Status, tensions, message and margin for a pose a solver could not solve.

    ``direction``: a candidate Farkas direction (OSQP's certificate); used when it proves
    infeasibility, else the bounded least-squares residual is used.
    """
    lp = _max_margin_lp(spec, A, b)
    if lp is not None and lp[1] >= 0.0:
        t = polish_active_set(spec, A, b, np.clip(lp[0], spec.t_min, spec.t_max))
        if t is not None:
            return Status.SOLVED, t, "", margin(spec, t)
        t = np.clip(lp[0], spec.t_min, spec.t_max)
        return (
            Status.SOLVER_ERROR,
            t,
            (
                f"feasible tensions exist at {pose_text(X)} (LP margin "
                f"{lp[1] * spec.unit:.3g} N) but could not be refined to the exact optimum"
            ),
            margin(spec, t),
        )
    scale = 1.0 + np.abs(b).max()
    d = None
    if _proves(direction, A, b, spec, scale):
        d = direction / np.linalg.norm(direction)
    r, t_bls = _bls_direction(spec, A, b)
    if d is None and np.linalg.norm(r) > 1e-12 * scale and _proves(r, A, b, spec, scale):
        d = r  # only a direction that proves it is printed (never "needs 2e-6, gives 1e-4")
    if lp is None:
        t, mg = t_bls, -np.inf
    else:
        t, mg = lp[0], lp[1]
    msg = (
        _message(d, A, b, spec, X)
        if d is not None
        else (f"no tensions within the limits at {pose_text(X)} (LP margin {mg * spec.unit:.3g} N)")
    )
    return Status.INFEASIBLE, t, msg, float(mg)
