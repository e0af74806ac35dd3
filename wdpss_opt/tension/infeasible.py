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

    sol = lsq_linear(A, b, bounds=(spec.t_min, spec.t_max + 1e-300), method="bvls", tol=1e-13)
    return b - A @ sol.x, sol.x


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
    A_eq = np.hstack([A, np.zeros((6, 1))])
    res = linprog(
        c, A_ub=A_ub, b_ub=b_ub, A_eq=A_eq, b_eq=b, bounds=[(None, None)] * (n + 1), method="highs"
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
    d = d / np.linalg.norm(d)
    need, cap = farkas_gap(d, A, b, spec)
    k = int(np.argmax(np.abs(d)))
    main = _AXES[k].format(s="+" if d[k] > 0 else "-")
    return (
        f"cannot produce {main}: direction force ({d[0]:.2f}, {d[1]:.2f}, {d[2]:.2f}) "
        f"with moment ({d[3]:.2f}, {d[4]:.2f}, {d[5]:.2f}) at {pose_text(X)}: the balance "
        f"needs {need:.4g} along it, tensions within [{spec.t_min.min():g}, "
        f"{spec.t_max.max():g}] N give at most {cap:.4g}"
    )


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
                f"feasible tensions exist at {pose_text(X)} (LP margin {lp[1]:.3g} N) but could "
                "not be refined to the exact optimum"
            ),
            margin(spec, t),
        )
    scale = 1.0 + np.abs(b).max()
    d = None
    if direction is not None and np.all(np.isfinite(direction)) and np.any(direction):
        dd = direction / np.linalg.norm(direction)
        need, cap = farkas_gap(dd, A, b, spec)
        if need > cap + 1e-12 * scale:
            d = dd
    r, t_bls = _bls_direction(spec, A, b)
    if d is None and np.linalg.norm(r) > 1e-12 * scale:
        d = r
    if lp is None:
        t, mg = t_bls, -np.inf
    else:
        t, mg = lp[0], lp[1]
    msg = (
        _message(d, A, b, spec, X)
        if d is not None
        else (f"no tensions within the limits at {pose_text(X)} (LP margin {mg:.3g} N)")
    )
    return Status.INFEASIBLE, t, msg, float(mg)
