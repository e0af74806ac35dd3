"""Tension distribution: the best wire tensions that hold a pose, with proven feasibility.

Problem (one pose ``X``, structure matrix ``A = A(X)`` of shape (6, n)):

    minimise   1/2 (t - t_ref)^T W (t - t_ref)
    subject to A t + w_grav(X) + w_ext = 0,   t_min <= t <= t_max

``w_grav`` is the gravity wrench of the model (centre-of-mass offset included, moment about the
reference point, fixed frame); ``include_gravity=False`` drops it so that callers can balance an
arbitrary total wrench. The wires must produce ``b = -(w_grav + w_ext)``. Defaults: ``t_ref`` the
middle of the limits, ``W = I``; ``W`` may be any symmetric positive definite (n, n) matrix, or
(n,) positive diagonal weights.

Solvers (``solver=``):

* ``"osqp"``: OSQP set up once per :class:`TensionSolver` with a fixed sparsity pattern
  (explicit zeros kept), updated and warm-started per pose, polished.
* ``"polygon"``: exact method for redundancy 2 (n = 8, rank A = 6): ``t = t_p + N lambda`` with N
  the null space of A; the limits become a convex polygon in lambda and the QP optimum is found
  exactly (interior point, projection onto an edge, or a vertex, checked by its KKT conditions).
  Vectorised over poses with numpy. Ground truth in tests and the fast batch path.
* any qpsolvers backend by name (``"quadprog"``, ``"daqp"``, ``"proxqp"``, ``"clarabel"``, ...).

Every solver's answer goes through the same check (:func:`_polish_active_set`): the active set is
read off the solver's tensions, the equality-constrained QP on it is solved exactly and its KKT
conditions (bounds, equality, multiplier signs) are verified. A result is ``"solved"`` only if
every tension lies within its limits exactly and the wrench residual is <= 1e-8 (N, N m).

Infeasible poses: the status is ``"infeasible"``; ``tensions`` then meet the wrench exactly with
the smallest uniform violation of the limits (a linear programme) and ``margin`` is negative: the
amount (N) by which the limits would have to widen. When no tension set, even outside the limits,
produces the wrench (A loses rank and the wrench is outside its range) ``tensions`` are the
bounded least-squares tensions and ``margin`` is ``-inf``. ``message`` names the wrench direction
``d`` the wires cannot produce (a Farkas certificate: ``d . b`` exceeds the maximum of
``d . A t`` over the limits), from OSQP's primal infeasibility certificate for ``"osqp"`` and
from the bounded least-squares residual otherwise. ``margin`` is never NaN.
"""

from __future__ import annotations

import enum
import time
import warnings
import weakref
from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..errors import InfeasibleError, InputError, SolverError

RESIDUAL_TOL = 1e-8
"""Largest wrench residual (N, N m) of a tension set reported as solved."""

_DEFAULT_OSQP = {
    "verbose": False,
    "polishing": True,
    "polish_refine_iter": 3,
    "warm_starting": True,
    "eps_abs": 1e-7,
    "eps_rel": 1e-7,
    "eps_prim_inf": 1e-7,
    "eps_dual_inf": 1e-7,
    "max_iter": 10000,
    "check_termination": 5,
    "adaptive_rho": True,
}


class Status(enum.StrEnum):
    """Outcome of a tension distribution."""

    SOLVED = "solved"
    INFEASIBLE = "infeasible"
    MAX_ITER = "max_iter"
    SOLVER_ERROR = "solver_error"

    def __str__(self) -> str:
        return self.value


@dataclass(frozen=True)
class TensionResult:
    """Tensions for one pose.

    Attributes:
        status: :class:`Status` (a ``str``: "solved", "infeasible", "max_iter", "solver_error").
        tensions: (n,) wire tensions, N.
        residual: max abs of ``A t - b`` (N, N m).
        margin: ``min_i min(t_i - t_min_i, t_max_i - t_i)`` (N); negative when infeasible (see the
            module docstring), ``-inf`` when the wrench is outside the range of A.
        iterations: solver iterations (0 for the direct polygon method).
        solve_time: wall time of the solve and its checks, s.
        solver: backend name.
        message: "" when solved; otherwise what went wrong, in words.
    """

    status: Status
    tensions: np.ndarray
    residual: float
    margin: float
    iterations: int
    solve_time: float
    solver: str
    message: str = ""

    @property
    def ok(self) -> bool:
        """True when the tensions are within the limits and balance the wrench."""
        return self.status == Status.SOLVED


@dataclass(frozen=True)
class TensionBatch:
    """Tensions for N poses (arrays indexed by pose); see :class:`TensionResult` for fields."""

    status: np.ndarray  # (N,) str
    tensions: np.ndarray  # (N, n)
    residual: np.ndarray  # (N,)
    margin: np.ndarray  # (N,)
    iterations: np.ndarray  # (N,) int
    solve_time: np.ndarray  # (N,) s (batched methods: total time / N)
    solver: str
    messages: tuple[str, ...]

    @property
    def ok(self) -> np.ndarray:
        return self.status == Status.SOLVED.value

    def __len__(self) -> int:
        return int(self.status.shape[0])

    def result(self, i: int) -> TensionResult:
        """The :class:`TensionResult` of pose ``i``."""
        return TensionResult(
            Status(str(self.status[i])),
            self.tensions[i].copy(),
            float(self.residual[i]),
            float(self.margin[i]),
            int(self.iterations[i]),
            float(self.solve_time[i]),
            self.solver,
            self.messages[i],
        )


# --------------------------------------------------------------------------- problem spec
@dataclass(frozen=True)
class _Spec:
    n: int
    t_min: np.ndarray
    t_max: np.ndarray
    t_ref: np.ndarray
    W: np.ndarray  # (n, n) SPD
    W_diag: bool
    include_gravity: bool

    @property
    def W_vec(self) -> np.ndarray:
        return np.diagonal(self.W)


def _vec(name: str, value, n: int) -> np.ndarray:
    a = np.asarray(value, dtype=float)
    if a.ndim == 0:
        a = np.full(n, float(a))
    if a.shape != (n,):
        raise InputError(f"{name}: expected a scalar or shape ({n},), got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InputError(f"{name}: contains NaN or inf")
    return a


def _weights(W, n: int) -> tuple[np.ndarray, bool]:
    if W is None:
        return np.eye(n), True
    a = np.asarray(W, dtype=float)
    if a.ndim == 0:
        a = np.full(n, float(a))
    if a.shape == (n,):
        if not np.all(np.isfinite(a)) or np.any(a <= 0):
            raise InputError(f"W: diagonal weights must be finite and positive, got {a.tolist()}")
        return np.diag(a), True
    if a.shape != (n, n):
        raise InputError(f"W: expected shape ({n},) or ({n}, {n}), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InputError("W: contains NaN or inf")
    if not np.allclose(a, a.T, rtol=0, atol=1e-12 * max(1.0, np.abs(a).max())):
        raise InputError("W: must be symmetric")
    lam = np.linalg.eigvalsh(a)
    if lam.min() <= 1e-12 * max(1.0, lam.max()):
        raise InputError(f"W: must be positive definite (smallest eigenvalue {lam.min():.3g})")
    return 0.5 * (a + a.T), bool(np.count_nonzero(a - np.diag(np.diag(a))) == 0)


def make_spec(
    robot, t_ref=None, W=None, t_min=None, t_max=None, include_gravity: bool = True
) -> _Spec:
    """Validate the options of a tension distribution for ``robot``."""
    n = robot.n_wires
    lo = _vec("t_min", robot.tension_min if t_min is None else t_min, n)
    hi = _vec("t_max", robot.tension_max if t_max is None else t_max, n)
    if np.any(lo < 0):
        i = int(np.argmin(lo))
        raise InputError(f"t_min: wire {i + 1} has t_min = {lo[i]:g} N < 0 (a wire can only pull)")
    bad = np.nonzero(lo > hi)[0]
    if bad.size:
        i = int(bad[0])
        raise InputError(f"t_min > t_max for wire {i + 1}: {lo[i]:g} N > {hi[i]:g} N")
    ref = 0.5 * (lo + hi) if t_ref is None else _vec("t_ref", t_ref, n)
    Wm, diag = _weights(W, n)
    return _Spec(n, lo, hi, ref, Wm, diag, bool(include_gravity))


# --------------------------------------------------------------------------- pose data
_DATA: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _data_functions(robot) -> dict:
    """Cached ``tension_data(X) -> (A, w_grav)`` Function of a robot and its maps."""
    entry = _DATA.get(robot)
    if entry is None:
        X = ca.SX.sym("X", 6)
        A = robot.functions["structure_matrix"](X)
        wg = robot.functions["gravity_wrench"](X)
        f = ca.Function("tension_data", [X], [ca.reshape(A, -1, 1), wg], ["X"], ["A", "w_grav"])
        entry = {"f": f, "maps": {}}
        _DATA[robot] = entry
    return entry


def pose_data(robot, X) -> tuple[np.ndarray, np.ndarray]:
    """Structure matrix and gravity wrench: (6, n), (6,) for one pose; (N, 6, n), (N, 6) for N."""
    n = robot.n_wires
    Xa = _poses("X", X)
    entry = _data_functions(robot)
    N = Xa.shape[0]
    if N == 1 and np.ndim(X) == 1:
        A, wg = entry["f"](Xa[0])
        return np.asarray(A).reshape(n, 6).T.copy(), np.asarray(wg).ravel()
    fm = entry["maps"].get(N)
    if fm is None:
        fm = entry["f"].map(N, "serial")
        entry["maps"][N] = fm
    A, wg = fm(Xa.T)
    A = np.asarray(A).T.reshape(N, n, 6).transpose(0, 2, 1).copy()
    return A, np.asarray(wg).T.copy()


def _poses(name: str, X) -> np.ndarray:
    a = np.asarray(X, dtype=float)
    if a.ndim == 1:
        a = a[None, :]
    if a.ndim != 2 or a.shape[1] != 6:
        raise InputError(
            f"{name}: expected a pose of shape (6,) or poses (N, 6), got {np.shape(X)}"
        )
    if not np.all(np.isfinite(a)):
        raise InputError(f"{name}: pose contains NaN or inf")
    return a


def _wrench(name: str, w, N: int | None) -> np.ndarray:
    a = np.asarray(w, dtype=float)
    ok = a.shape == (6,) or (N is not None and a.shape == (N, 6))
    if not ok:
        want = "(6,)" if N is None else f"(6,) or ({N}, 6)"
        raise InputError(f"{name}: expected shape {want}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InputError(f"{name}: wrench contains NaN or inf")
    return a


def _structure(name: str, A, n: int, N: int | None = None) -> np.ndarray:
    a = np.asarray(A, dtype=float)
    want = (6, n) if N is None else (N, 6, n)
    if a.shape != want:
        raise InputError(f"{name}: expected a structure matrix of shape {want}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InputError(f"{name}: structure matrix contains NaN or inf")
    return a


# --------------------------------------------------------------------------- exact checks
def _margin(spec: _Spec, t: np.ndarray) -> float:
    return float(np.min(np.minimum(t - spec.t_min, spec.t_max - t)))


def _kkt_diag(spec: _Spec, A, b, lo, hi):
    """:func:`_kkt_free` for diagonal W through the 6 x 6 Schur complement (fast path)."""
    w = spec.W_vec
    t = np.where(lo, spec.t_min, np.where(hi, spec.t_max, spec.t_ref))
    free = ~(lo | hi)
    Af = A * free  # fixed columns zeroed
    D = free / w
    S = (Af * D) @ Af.T
    try:
        y = np.linalg.solve(S, b - A @ t)
    except np.linalg.LinAlgError:
        return None
    t = t + D * (A.T @ y)
    g = w * (t - spec.t_ref) - A.T @ y
    g[free] = 0.0
    return t, g


def _kkt_free(spec: _Spec, A, b, lo, hi):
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


def _polish_active_set(spec: _Spec, A, b, t0, max_rounds: int | None = None):
    """Exact optimum near a solver's tensions ``t0`` by a short active-set iteration.

    Returns verified tensions (within the limits exactly, residual <= RESIDUAL_TOL, KKT
    multiplier signs right to a relative 1e-7) or None.
    """
    span = np.maximum(spec.t_max - spec.t_min, 1.0)
    tol = 1e-6 * span
    lo = t0 <= spec.t_min + tol
    hi = (t0 >= spec.t_max - tol) & ~lo
    gscale = 1e-7 * (1.0 + np.abs(spec.W).max() * np.abs(spec.t_max).max())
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
        if np.abs(A @ t - b).max() <= RESIDUAL_TOL:
            return t
        return None
    return None


def _farkas_gap(d, A, b, spec: _Spec) -> tuple[float, float]:
    """(d . b, max over the limits of d . A t): infeasibility is proven when the first is larger."""
    c = A.T @ d
    cap = float(np.sum(np.where(c > 0, c * spec.t_max, c * spec.t_min)))
    return float(d @ b), cap


def _bls_direction(spec: _Spec, A, b) -> np.ndarray:
    """Residual of the bounded least-squares tensions: a Farkas direction when nonzero."""
    from scipy.optimize import lsq_linear

    sol = lsq_linear(A, b, bounds=(spec.t_min, spec.t_max + 1e-300), method="bvls", tol=1e-13)
    return b - A @ sol.x, sol.x


def _max_margin_lp(spec: _Spec, A, b):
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


_AXES = (
    "force along {s}x",
    "force along {s}y",
    "force along {s}z",
    "moment about {s}x",
    "moment about {s}y",
    "moment about {s}z",
)


def _pose_text(X) -> str:
    if X is None:
        return "the given structure matrix"
    X = np.asarray(X, dtype=float)
    a = np.rad2deg(X[3:])
    return (
        f"pose (x, y, z) = ({X[0]:.4g}, {X[1]:.4g}, {X[2]:.4g}) m, "
        f"(roll, pitch, yaw) = ({a[0]:.4g}, {a[1]:.4g}, {a[2]:.4g}) deg"
    )


def _infeasible_message(d, A, b, spec: _Spec, X) -> str:
    d = d / np.linalg.norm(d)
    need, cap = _farkas_gap(d, A, b, spec)
    k = int(np.argmax(np.abs(d)))
    main = _AXES[k].format(s="+" if d[k] > 0 else "-")
    return (
        f"cannot produce {main}: direction force ({d[0]:.2f}, {d[1]:.2f}, {d[2]:.2f}) "
        f"with moment ({d[3]:.2f}, {d[4]:.2f}, {d[5]:.2f}) at {_pose_text(X)}: the balance "
        f"needs {need:.4g} along it, tensions within [{spec.t_min.min():g}, "
        f"{spec.t_max.max():g}] N give at most {cap:.4g}"
    )


def _diagnose(spec: _Spec, A, b, X, direction=None):
    """Status, tensions, margin and message for a pose a solver could not solve.

    ``direction``: a candidate Farkas direction (OSQP's certificate); used when it proves
    infeasibility, else the bounded least-squares residual is used.
    """
    lp = _max_margin_lp(spec, A, b)
    if lp is not None and lp[1] >= 0.0:
        t = _polish_active_set(spec, A, b, np.clip(lp[0], spec.t_min, spec.t_max))
        if t is not None:
            return Status.SOLVED, t, "", _margin(spec, t)
        t = np.clip(lp[0], spec.t_min, spec.t_max)
        return (
            Status.SOLVER_ERROR,
            t,
            (
                f"feasible tensions exist at {_pose_text(X)} (LP margin {lp[1]:.3g} N) but could "
                "not be refined to the exact optimum"
            ),
            _margin(spec, t),
        )
    scale = 1.0 + np.abs(b).max()
    d = None
    if direction is not None and np.all(np.isfinite(direction)) and np.any(direction):
        dd = direction / np.linalg.norm(direction)
        need, cap = _farkas_gap(dd, A, b, spec)
        if need > cap + 1e-12 * scale:
            d = dd
    r, t_bls = _bls_direction(spec, A, b)
    if d is None and np.linalg.norm(r) > 1e-12 * scale:
        d = r
    if lp is None:
        t, margin = t_bls, -np.inf
    else:
        t, margin = lp[0], lp[1]
    msg = (
        _infeasible_message(d, A, b, spec, X)
        if d is not None
        else (f"no tensions within the limits at {_pose_text(X)} (LP margin {margin:.3g} N)")
    )
    return Status.INFEASIBLE, t, msg, float(margin)


# --------------------------------------------------------------------------- backends
class _OsqpBackend:
    """One OSQP instance, fixed sparsity pattern: P = W (upper), constraints [A; I]."""

    name = "osqp"

    def __init__(self, spec: _Spec, warm_start: bool = True, settings: dict | None = None):
        import scipy.sparse as sp

        self.spec = spec
        n = spec.n
        self.settings = dict(_DEFAULT_OSQP, **(settings or {}))
        self.settings["warm_starting"] = bool(warm_start)
        # Column j of [A; I]: rows 0..5 (A[:, j], zeros kept) then row 6 + j.
        indptr = np.arange(0, 7 * n + 1, 7)
        indices = np.concatenate([np.r_[0:6, 6 + j] for j in range(n)])
        self._Ax = np.ones(7 * n)
        self._Ax_view = self._Ax.reshape(n, 7)
        self._pattern = (indices, indptr)
        self._sp = sp
        self._l = np.concatenate([np.zeros(6), spec.t_min])
        self._u = np.concatenate([np.zeros(6), spec.t_max])
        self._q = -spec.W @ spec.t_ref
        self._P = sp.triu(sp.csc_matrix(spec.W), format="csc")
        self._solver = None
        self.last_run_time = 0.0

    def _setup(self) -> None:
        import osqp

        n = self.spec.n
        C = self._sp.csc_matrix((self._Ax.copy(), *self._pattern), shape=(6 + n, n))
        self._solver = osqp.OSQP()
        self._solver.setup(self._P, self._q, C, self._l.copy(), self._u.copy(), **self.settings)

    def reset(self) -> None:
        self._solver = None

    def solve(self, A, b):
        """Returns (kind, t, iterations, y_eq) with kind in solved|infeasible|max_iter|error."""
        self._Ax_view[:, :6] = A.T
        self._l[:6] = b
        self._u[:6] = b
        if self._solver is None:
            self._setup()
        else:
            self._solver.update(Ax=self._Ax, l=self._l, u=self._u)
        res = self._solver.solve(raise_error=False)
        self.last_run_time = float(res.info.run_time)
        sv = res.info.status_val
        iters = int(res.info.iter)
        import osqp

        S = osqp.SolverStatus
        if sv in (S.OSQP_SOLVED, S.OSQP_SOLVED_INACCURATE):
            return "solved", np.asarray(res.x, dtype=float), iters, None
        if sv in (S.OSQP_PRIMAL_INFEASIBLE, S.OSQP_PRIMAL_INFEASIBLE_INACCURATE):
            cert = np.asarray(res.prim_inf_cert, dtype=float)
            self.reset()  # an infeasible solve leaves poor iterates for the next warm start
            return "infeasible", None, iters, -cert[:6]
        if sv == S.OSQP_MAX_ITER_REACHED:
            return "max_iter", np.asarray(res.x, dtype=float), iters, None
        self.reset()
        return "error", None, iters, None


class _QpsolversBackend:
    """A qpsolvers backend, solved per pose (dense)."""

    def __init__(self, spec: _Spec, name: str):
        import qpsolvers
        import scipy.sparse as sp

        self.spec = spec
        self.name = name
        self._sparse = name not in qpsolvers.dense_solvers
        self._P = sp.csc_matrix(spec.W) if self._sparse else spec.W
        self._q = -spec.W @ spec.t_ref

    def reset(self) -> None:
        pass

    def solve(self, A, b):
        import qpsolvers

        s = self.spec
        if self._sparse:
            import scipy.sparse as sp

            A = sp.csc_matrix(A)
        prob = qpsolvers.Problem(P=self._P, q=self._q, A=A, b=b, lb=s.t_min, ub=s.t_max)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                sol = qpsolvers.solve_problem(prob, solver=self.name)
        except Exception as exc:  # a backend's own exception must not escape raw
            return "error", None, 0, f"{type(exc).__name__}: {exc}"
        iters = int(_extra_iterations(sol.extras))
        if sol.found and sol.x is not None and np.all(np.isfinite(sol.x)):
            return "solved", np.asarray(sol.x, dtype=float), iters, None
        return "infeasible?", None, iters, None


def _extra_iterations(extras: dict) -> int:
    for key in ("iterations", "iter", "iters"):
        if key in extras:
            try:
                return int(np.asarray(extras[key]).ravel()[0])
            except (TypeError, ValueError, IndexError):
                return 0
    info = extras.get("info")
    for key in ("iter", "iterations"):
        if info is not None and hasattr(info, key):
            return int(getattr(info, key))
    return 0


def _qpsolvers_names() -> list[str]:
    import qpsolvers

    return list(qpsolvers.available_solvers)


def _check_solver(name: str) -> str:
    if not isinstance(name, str):
        raise InputError(f"solver: expected a name, got {name!r}")
    valid = ["osqp", "polygon"] + [s for s in _qpsolvers_names() if s != "osqp"]
    if name not in valid:
        raise InputError(f"solver: unknown solver {name!r} (valid: {', '.join(valid)})")
    return name


# --------------------------------------------------------------------------- polygon solver
def _null_spaces(A: np.ndarray, b: np.ndarray, tref: np.ndarray):
    """Orthonormal null-space bases (N, n, 2), particular solutions (N, n), rank-6 flag (N,).

    Normal equations ``M = (A A^T)^-1 A`` (one batched 6 x 6 solve: pinv(A) = M^T, null-space
    projector ``I - M^T A``, two columns orthonormalised, one refinement step for ``t_p``);
    poses where ``M`` grows large (A near rank loss) go through the SVD.
    """
    N, _, n = A.shape
    Nb = np.empty((N, n, 2))
    tp = np.empty((N, n))
    use_svd = np.ones(N, dtype=bool)
    AAt = A @ A.transpose(0, 2, 1)
    try:
        M = np.linalg.solve(AAt, A)
        # growth ~ cond(A): beyond 1e6 the normal equations lose too many digits. (Every
        # result is re-checked against the limits and the wrench before it is reported.)
        growth = np.abs(M).max(axis=(1, 2)) * np.abs(A).max(axis=(1, 2))
        good = np.isfinite(growth) & (growth < 1e6)
    except np.linalg.LinAlgError:
        good = np.zeros(N, dtype=bool)
    if good.any():
        Ag, Mg = A[good], M[good]
        MgT = Mg.transpose(0, 2, 1)
        r = b[good] - Ag @ tref
        t = tref + (MgT @ r[:, :, None])[:, :, 0]
        t += (MgT @ (b[good] - (Ag @ t[:, :, None])[:, :, 0])[:, :, None])[:, :, 0]
        tp[good] = t
        Pn = np.eye(n) - MgT @ Ag  # (K, n, n), columns span null(A)
        cn = np.sum(Pn * Pn, axis=1)
        K = Pn.shape[0]
        j1 = np.argmax(cn, axis=1)
        v1 = Pn[np.arange(K), :, j1]
        v1 /= np.linalg.norm(v1, axis=1, keepdims=True)
        rest = Pn - v1[:, :, None] * (v1[:, None, :] @ Pn)
        j2 = np.argmax(np.sum(rest * rest, axis=1), axis=1)
        v2 = rest[np.arange(K), :, j2]
        v2 -= v1 * np.sum(v1 * v2, axis=1, keepdims=True)
        v2 /= np.linalg.norm(v2, axis=1, keepdims=True)
        Nb[good] = np.stack([v1, v2], axis=2)
        use_svd &= ~good
    full = np.ones(N, dtype=bool)
    if use_svd.any():
        idx = np.nonzero(use_svd)[0]
        U, S, Vt = np.linalg.svd(A[idx])
        full[idx] = S[:, -1] > 1e-10 * S[:, 0]
        Nb[idx] = np.transpose(Vt[:, 6:, :], (0, 2, 1))
        Sinv = np.where(S > 1e-10 * S[:, :1], 1.0 / np.where(S > 0, S, 1.0), 0.0)
        r = b[idx] - np.einsum("kij,j->ki", A[idx], tref)
        coef = np.einsum("kji,kj->ki", U, r) * Sinv
        tp[idx] = tref + np.einsum("kji,kj->ki", Vt[:, :6, :], coef)
    return Nb, tp, full


def _polygon_solve(spec: _Spec, A: np.ndarray, b: np.ndarray):
    """Exact QP optimum for N poses (redundancy 2): t (N, n), found (N,), rank6 (N,)."""
    N = A.shape[0]
    Nb, tp, rank6 = _null_spaces(A, b, spec.t_ref)
    W = spec.W
    WN = W @ Nb if not spec.W_diag else np.diag(W)[None, :, None] * Nb
    Q = Nb.transpose(0, 2, 1) @ WN
    c = (WN.transpose(0, 2, 1) @ (tp - spec.t_ref)[:, :, None])[:, :, 0]
    # Cholesky Q = L L^T (2 x 2, closed form); mu = L^T lambda makes the metric Euclidean.
    l11 = np.sqrt(Q[:, 0, 0])
    l21 = Q[:, 1, 0] / l11
    l22 = np.sqrt(np.maximum(Q[:, 1, 1] - l21 * l21, 1e-300))
    det_q = Q[:, 0, 0] * Q[:, 1, 1] - Q[:, 0, 1] * Q[:, 1, 0]
    lam0 = (
        -np.stack(
            [
                Q[:, 1, 1] * c[:, 0] - Q[:, 0, 1] * c[:, 1],
                -Q[:, 1, 0] * c[:, 0] + Q[:, 0, 0] * c[:, 1],
            ],
            axis=1,
        )
        / det_q[:, None]
    )
    mu0 = np.stack([l11 * lam0[:, 0] + l21 * lam0[:, 1], l22 * lam0[:, 1]], axis=1)
    # wire i: t_i = tp_i + Nb_i . lambda = tp_i + nt_i . mu with nt_i = L^{-1} Nb_i
    nt0 = Nb[:, :, 0] / l11[:, None]
    nt1 = (Nb[:, :, 1] - l21[:, None] * nt0) / l22[:, None]
    nt = np.stack([nt0, nt1], axis=2)  # (N, n, 2)
    norm = np.linalg.norm(nt, axis=2)
    tiny = norm < 1e-12
    safe = np.where(tiny, 1.0, norm)
    nu = nt / safe[:, :, None]
    lo = (spec.t_min - tp) / safe
    hi = (spec.t_max - tp) / safe
    span = np.maximum(spec.t_max - spec.t_min, 1.0)
    tol = 1e-9 * span / safe  # 1e-9 N-scale tolerance in mu units
    p0 = (nu @ mu0[:, :, None])[:, :, 0]
    fixed_bad = np.any(
        tiny & ((tp < spec.t_min - 1e-9 * span) | (tp > spec.t_max + 1e-9 * span)), axis=1
    )
    lo = np.where(tiny, -np.inf, lo)
    hi = np.where(tiny, np.inf, hi)

    def feasible(proj):  # proj (N, n) or (N, m, n): nu_i . mu for candidates
        ex = (slice(None),) + (None,) * (proj.ndim - 2)
        lo_, hi_, tol_ = lo[ex], hi[ex], tol[ex]
        return np.all((proj >= lo_ - tol_) & (proj <= hi_ + tol_), axis=-1)

    best = np.full(N, np.inf)
    mu_best = np.zeros((N, 2))
    ok0 = feasible(p0) & ~fixed_bad
    best[ok0] = 0.0
    mu_best[ok0] = mu0[ok0]
    # Edges: project mu0 onto the violated side of each slab.
    target = np.where(p0 > hi, hi, np.where(p0 < lo, lo, np.nan))
    step = target - p0  # (N, n)
    gram = nu @ nu.transpose(0, 2, 1)
    proj_e = p0[:, None, :] + step[:, :, None] * gram  # [k, i, j] = nu_j . (mu0 + step_i nu_i)
    ok_e = feasible(proj_e) & np.isfinite(step) & ~fixed_bad[:, None] & ~ok0[:, None]
    dist_e = np.where(ok_e, step * step, np.inf)
    ie = np.argmin(dist_e, axis=1)
    de = dist_e[np.arange(N), ie]
    upd = de < best
    best[upd] = de[upd]
    mu_best[upd] = mu0[upd] + step[upd, ie[upd], None] * nu[upd, ie[upd]]
    # Vertices: pairs of slab sides with KKT multipliers >= 0, where no edge was optimal.
    need = ~np.isfinite(best) & ~fixed_bad
    if need.any():
        mu_v, dv = _polygon_vertices(nu[need], lo[need], hi[need], tol[need], mu0[need])
        k = np.nonzero(need)[0]
        upd = dv < np.inf
        mu_best[k[upd]] = mu_v[upd]
        best[k[upd]] = dv[upd]
    found = np.isfinite(best) & rank6
    # lambda = L^{-T} mu
    lam1 = mu_best[:, 1] / l22
    lam0_ = (mu_best[:, 0] - l21 * lam1) / l11
    t = tp + Nb[:, :, 0] * lam0_[:, None] + Nb[:, :, 1] * lam1[:, None]
    return t, found, rank6


def _polygon_vertices(nu, lo, hi, tol, mu0):
    """Best KKT vertex of the polygon per pose: (mu (K, 2), squared distance (K,), inf if none)."""
    K, n, _ = nu.shape
    ii, jj = np.triu_indices(n, 1)
    a_i, a_j = nu[:, ii, :], nu[:, jj, :]  # (K, P, 2)
    det = a_i[..., 0] * a_j[..., 1] - a_i[..., 1] * a_j[..., 0]
    ok_det = np.abs(det) > 1e-10
    det = np.where(ok_det, det, 1.0)
    best = np.full(K, np.inf)
    mu_b = np.zeros((K, 2))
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
            cand = ok_det & (alpha >= -1e-12) & (beta >= -1e-12) & np.isfinite(vx + vy)
            kk, pp = np.nonzero(cand)
            if kk.size == 0:
                continue
            v = np.stack([vx[kk, pp], vy[kk, pp]], axis=1)
            proj = np.einsum("kic,kc->ki", nu[kk], v)
            feas = np.all((proj >= lo[kk] - tol[kk]) & (proj <= hi[kk] + tol[kk]), axis=1)
            kk, v = kk[feas], v[feas]
            d = np.sum((v - mu0[kk]) ** 2, axis=1)
            for k_, v_, d_ in zip(kk, v, d, strict=True):
                if d_ < best[k_]:
                    best[k_] = d_
                    mu_b[k_] = v_
    return mu_b, best


def _polygon_batch(spec: _Spec, A: np.ndarray, b: np.ndarray, poses):
    """Polygon solver over N poses: lists of statuses, tensions, margins, messages."""
    N = A.shape[0]
    if spec.n != 8:
        raise InputError(f"solver 'polygon' needs redundancy 2 (8 wires), the rig has {spec.n}")
    t, found, rank6 = _polygon_solve(spec, A, b)
    tensions = np.clip(t, spec.t_min, spec.t_max)
    clip_err = np.max(np.abs(t - tensions), axis=1)
    resid = np.max(np.abs((A @ tensions[:, :, None])[:, :, 0] - b), axis=1)
    good = found & (clip_err <= 1e-7) & (resid <= RESIDUAL_TOL)
    status = np.full(N, Status.SOLVED.value, dtype=object)
    margin = np.min(np.minimum(tensions - spec.t_min, spec.t_max - tensions), axis=1)
    messages = [""] * N
    for k in np.nonzero(~good)[0]:
        X = None if poses is None else poses[k]
        if not rank6[k]:
            rk = int(np.linalg.matrix_rank(A[k], tol=1e-10 * np.linalg.norm(A[k], 2)))
            st, tk, msg, mg = _diagnose(spec, A[k], b[k], X)
            status[k] = Status.SOLVER_ERROR.value
            tensions[k], margin[k] = tk, mg
            messages[k] = (
                f"solver 'polygon' needs rank(A) = 6 (redundancy 2); A has rank {rk} "
                f"at {_pose_text(X)}; use solver='osqp' ({st.value}: {msg})"
            )
            continue
        if found[k]:  # near-degenerate polygon: refine exactly on the active set
            tr = _polish_active_set(spec, A[k], b[k], tensions[k])
            if tr is not None:
                tensions[k], margin[k] = tr, _margin(spec, tr)
                continue
        st, tk, msg, mg = _diagnose(spec, A[k], b[k], X)
        status[k], tensions[k], messages[k], margin[k] = st.value, tk, msg, mg
    return status, tensions, margin, messages


# --------------------------------------------------------------------------- public solver
class TensionSolver:
    """Reusable tension distribution for one robot and one set of options (hot loops).

    ``solve(X, w_ext=None, A=None)`` balances gravity at ``X`` (unless ``include_gravity`` is
    False) plus ``w_ext`` (6,) (N, N m, fixed frame, about the reference point). ``A`` (6, n)
    may be given (e.g. from a perturbed model); ``X`` is then only used for gravity and the
    messages and may be None when ``include_gravity=False``.

    With ``solver="osqp"`` the OSQP instance is set up on the first call and then only updated
    (``Ax``, ``l``, ``u``; same sparsity pattern) and warm-started from the previous pose.
    ``warm_start=False`` gives the cold-start baseline; ``osqp_settings`` overrides settings.
    """

    def __init__(
        self,
        robot,
        solver: str = "osqp",
        W=None,
        t_ref=None,
        t_min=None,
        t_max=None,
        include_gravity: bool = True,
        warm_start: bool = True,
        osqp_settings: dict | None = None,
    ):
        self.robot = robot
        self.solver = _check_solver(solver)
        self.spec = make_spec(
            robot, t_ref=t_ref, W=W, t_min=t_min, t_max=t_max, include_gravity=include_gravity
        )
        if solver == "polygon" and self.spec.n != 8:
            raise InputError(
                f"solver 'polygon' needs redundancy 2 (8 wires), the rig has {self.spec.n}"
            )
        if solver == "osqp":
            self._backend = _OsqpBackend(self.spec, warm_start, osqp_settings)
        elif solver == "polygon":
            self._backend = None
        else:
            self._backend = _QpsolversBackend(self.spec, solver)
        self._zero = np.zeros(6)

    def reset(self) -> None:
        """Forget the warm start (the next OSQP solve starts cold)."""
        if self._backend is not None:
            self._backend.reset()

    def required_wrench(self, X, w_ext=None, A=None) -> tuple[np.ndarray, np.ndarray]:
        """(A, b): structure matrix and the wrench b = -(w_grav + w_ext) the wires must make."""
        spec = self.spec
        if X is None:
            if A is None or spec.include_gravity:
                raise InputError(
                    "X: a pose is needed (for A and gravity); pass X, or A with "
                    "include_gravity=False"
                )
        else:
            if np.shape(X) != (6,):
                raise InputError(f"X: expected a pose of shape (6,), got {np.shape(X)}")
            X = _poses("X", X)[0]
        w = self._zero if w_ext is None else _wrench("w_ext", w_ext, None)
        if A is not None:
            A = _structure("A", A, spec.n)
            wg = pose_data(self.robot, X)[1] if spec.include_gravity else self._zero
        elif spec.include_gravity:
            A, wg = pose_data(self.robot, X)
        else:
            A = pose_data(self.robot, X)[0]
            wg = self._zero
        return A, -(wg + w)

    def solve(self, X=None, w_ext=None, A=None) -> TensionResult:
        """Tensions for one pose; see the class docstring."""
        t0 = time.perf_counter()
        A, b = self.required_wrench(X, w_ext, A)
        return self._solve_Ab(A, b, X, t0)

    def _solve_Ab(self, A, b, X, t0: float) -> TensionResult:
        spec = self.spec
        if self.solver == "polygon":
            st, t, mg, msg = _polygon_batch(
                spec, A[None], b[None], None if X is None else np.asarray(X)[None]
            )
            t_ = t[0]
            return TensionResult(
                Status(st[0]),
                t_,
                float(np.max(np.abs(A @ t_ - b))),
                float(mg[0]),
                0,
                time.perf_counter() - t0,
                "polygon",
                msg[0],
            )
        kind, x, iters, extra = self._backend.solve(A, b)
        t = None
        if kind in ("solved", "max_iter") and x is not None and np.all(np.isfinite(x)):
            t = _polish_active_set(spec, A, b, x)
        if t is not None:
            return TensionResult(
                Status.SOLVED,
                t,
                float(np.max(np.abs(A @ t - b))),
                _margin(spec, t),
                iters,
                time.perf_counter() - t0,
                self.solver,
            )
        direction = extra if (kind == "infeasible" and self.solver == "osqp") else None
        st, t, msg, mg = _diagnose(spec, A, b, X, direction)
        if st == Status.SOLVED:
            return TensionResult(
                Status.SOLVED,
                t,
                float(np.max(np.abs(A @ t - b))),
                mg,
                iters,
                time.perf_counter() - t0,
                self.solver,
            )
        if st == Status.INFEASIBLE and kind == "max_iter":
            msg = f"(OSQP reached its iteration limit) {msg}"
        if kind == "error" and st != Status.INFEASIBLE:
            st = Status.SOLVER_ERROR
            msg = f"{self.solver} failed at {_pose_text(X)}: {extra or msg}"
        elif kind == "max_iter" and st != Status.INFEASIBLE:
            st = Status.MAX_ITER
            msg = f"{self.solver} reached its iteration limit at {_pose_text(X)}: {msg}"
        return TensionResult(
            st,
            t,
            float(np.max(np.abs(A @ t - b))),
            float(mg),
            iters,
            time.perf_counter() - t0,
            self.solver,
            msg,
        )


def _raise_for(res: TensionResult) -> None:
    if res.status == Status.INFEASIBLE:
        raise InfeasibleError(f"tension distribution infeasible: {res.message}")
    if res.status != Status.SOLVED:
        raise SolverError(f"tension distribution failed ({res.status.value}): {res.message}")


def distribute(
    robot,
    X,
    w_ext=None,
    t_ref=None,
    W=None,
    solver: str = "osqp",
    raise_on_infeasible: bool = False,
    *,
    t_min=None,
    t_max=None,
    include_gravity: bool = True,
    A=None,
) -> TensionResult:
    """Best tensions holding pose ``X`` (6,) against gravity plus ``w_ext`` (6,).

    Solves ``A(X) t + w_grav(X) + w_ext = 0``, ``t_min <= t <= t_max`` closest to ``t_ref`` in
    the ``W`` metric (see the module docstring). ``raise_on_infeasible=True`` raises
    :class:`~wdpss_opt.errors.InfeasibleError` (or :class:`~wdpss_opt.errors.SolverError`)
    instead of returning an unsolved result. For many poses prefer :func:`distribute_many` or a
    :class:`TensionSolver`.
    """
    ts = TensionSolver(
        robot,
        solver=solver,
        W=W,
        t_ref=t_ref,
        t_min=t_min,
        t_max=t_max,
        include_gravity=include_gravity,
    )
    res = ts.solve(X, w_ext=w_ext, A=A)
    if raise_on_infeasible and not res.ok:
        _raise_for(res)
    return res


def distribute_many(
    robot,
    poses,
    w_ext=None,
    t_ref=None,
    W=None,
    solver: str = "osqp",
    *,
    t_min=None,
    t_max=None,
    include_gravity: bool = True,
    A=None,
    warm_start: bool = True,
    progress: bool = False,
    raise_on_infeasible: bool = False,
) -> TensionBatch:
    """Tensions for N poses (N, 6) and wrenches ``w_ext`` (6,) or (N, 6).

    ``solver="osqp"`` warm-starts along the sequence; ``"polygon"`` is vectorised over all poses;
    qpsolvers backends solve pose by pose. ``A`` (N, 6, n) may be given. ``progress`` shows a
    tqdm bar for per-pose solvers.
    """
    P = _poses("poses", poses)
    N = P.shape[0]
    ts = TensionSolver(
        robot,
        solver=solver,
        W=W,
        t_ref=t_ref,
        t_min=t_min,
        t_max=t_max,
        include_gravity=include_gravity,
        warm_start=warm_start,
    )
    spec = ts.spec
    w = np.zeros(6) if w_ext is None else _wrench("w_ext", w_ext, N)
    w = np.broadcast_to(w, (N, 6))
    if A is None:
        A, wg = pose_data(robot, P)
    else:
        A = _structure("A", A, spec.n, N)
        wg = pose_data(robot, P)[1] if spec.include_gravity else None
    if not spec.include_gravity:
        wg = np.zeros((N, 6))
    b = -(wg + w)
    if solver == "polygon":
        t0 = time.perf_counter()
        st, t, mg, msgs = _polygon_batch(spec, A, b, P)
        dt = (time.perf_counter() - t0) / max(N, 1)
        batch = TensionBatch(
            st.astype(str),
            t,
            np.max(np.abs(np.einsum("kij,kj->ki", A, t) - b), axis=1),
            mg,
            np.zeros(N, dtype=int),
            np.full(N, dt),
            "polygon",
            tuple(msgs),
        )
    else:
        batch = _loop(ts, A, b, P, progress)
    if raise_on_infeasible and not batch.ok.all():
        _raise_for(batch.result(int(np.argmin(batch.ok))))
    return batch


def _loop(ts: TensionSolver, A, b, P, progress: bool) -> TensionBatch:
    N, n = A.shape[0], A.shape[2]
    status = np.empty(N, dtype=object)
    t = np.empty((N, n))
    res_, mg, it, dt = np.empty(N), np.empty(N), np.empty(N, dtype=int), np.empty(N)
    msgs: list[str] = []
    rng: Sequence[int] | object = range(N)
    if progress:
        from tqdm import tqdm

        rng = tqdm(rng, desc=f"tensions ({ts.solver})", unit="pose")
    for k in rng:
        r = ts._solve_Ab(A[k], b[k], P[k], time.perf_counter())
        status[k] = r.status.value
        t[k], res_[k], mg[k], it[k], dt[k] = (
            r.tensions,
            r.residual,
            r.margin,
            r.iterations,
            r.solve_time,
        )
        msgs.append(r.message)
    return TensionBatch(status.astype(str), t, res_, mg, it, dt, ts.solver, tuple(msgs))
