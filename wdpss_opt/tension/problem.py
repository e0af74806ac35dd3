"""The QP of a tension distribution: validated options (:class:`Spec`), input checks, and the
structure matrix and gravity wrench per pose (:func:`pose_data`).

State: the CasADi Function of A and gravity (and its maps) is built once per robot and kept by
the robot (:meth:`Robot.derived <wdpss_opt.model.Robot.derived>`); the evaluation buffers
belong to one thread (:func:`pose_evaluator`, kept with :meth:`Robot.per_thread
<wdpss_opt.model.Robot.per_thread>`). Nothing is cached at module level.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..errors import InputError, SharedStateError


@dataclass(frozen=True)
class Spec:
    """Options of one tension distribution, validated, with derived constants.

    ``w`` is the diagonal of ``W``; ``q = -W t_ref`` the QP's linear term; ``lam_min`` the
    smallest eigenvalue of ``W``; ``span = max(t_max - t_min, 1)`` (N) and ``grad_scale =
    1 + max|W| max|t_max|`` set the tolerances of the checks: ``bound_tol = 1e-9 max(span)`` (N)
    is how far a tension may be moved onto a limit it is found active at, ``grad_tol =
    1e-8 max(span) lam_min / sqrt(n)`` the largest KKT stationarity error accepted by
    :func:`~wdpss_opt.tension.check.certify` (it bounds the distance to the optimum by
    ``1e-8 max(span)`` N).
    """

    n: int
    t_min: np.ndarray
    t_max: np.ndarray
    t_ref: np.ndarray
    W: np.ndarray  # (n, n) SPD
    W_diag: bool
    include_gravity: bool
    w: np.ndarray
    q: np.ndarray
    lam_min: float
    span: np.ndarray
    grad_scale: float
    bound_tol: float
    grad_tol: float


_sum = np.add.reduce


def finite(a: np.ndarray) -> bool:
    """All entries finite (a NaN or inf makes the sum non-finite; a huge sum is re-checked).

    ``np.add.reduce(a, None)`` is ``a.sum()`` without its Python-level wrapper."""
    s = float(_sum(a, None))
    return s - s == 0.0 or bool(np.isfinite(a).all())


def _vec(name: str, value, n: int) -> np.ndarray:
    a = np.asarray(value, dtype=float)
    if a.ndim == 0:
        a = np.full(n, float(a))
    if a.shape != (n,):
        raise InputError(f"{name}: expected a scalar or shape ({n},), got shape {a.shape}")
    if not finite(a):
        raise InputError(f"{name}: contains NaN or inf")
    return a.copy()  # the Spec owns its arrays (a caller may change theirs later)


def _weights(W, n: int) -> tuple[np.ndarray, bool]:
    if W is None:
        return np.eye(n), True
    a = np.asarray(W, dtype=float)
    if a.ndim == 0:
        a = np.full(n, float(a))
    if a.shape == (n,):
        if not finite(a) or np.any(a <= 0):
            raise InputError(f"W: diagonal weights must be finite and positive, got {a.tolist()}")
        return np.diag(a), True
    if a.shape != (n, n):
        raise InputError(f"W: expected shape ({n},) or ({n}, {n}), got {a.shape}")
    if not finite(a):
        raise InputError("W: contains NaN or inf")
    if not np.allclose(a, a.T, rtol=0, atol=1e-12 * max(1.0, np.abs(a).max())):
        raise InputError("W: must be symmetric")
    lam = np.linalg.eigvalsh(a)
    if lam.min() <= 1e-12 * max(1.0, lam.max()):
        raise InputError(f"W: must be positive definite (smallest eigenvalue {lam.min():.3g})")
    return 0.5 * (a + a.T), bool(np.count_nonzero(a - np.diag(np.diag(a))) == 0)


def make_spec(
    robot, t_ref=None, W=None, t_min=None, t_max=None, include_gravity: bool = True
) -> Spec:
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
    w = np.diagonal(Wm).copy()
    lam_min = float(w.min()) if diag else float(np.linalg.eigvalsh(Wm).min())
    span = np.maximum(hi - lo, 1.0)
    grad_scale = 1.0 + float(np.abs(Wm).max() * np.abs(hi).max())
    return Spec(
        n,
        lo,
        hi,
        ref,
        Wm,
        diag,
        bool(include_gravity),
        w,
        -Wm @ ref,
        lam_min,
        span,
        grad_scale,
        1e-9 * float(span.max()),
        1e-8 * float(span.max()) * lam_min / np.sqrt(n),
    )


# --------------------------------------------------------------------------- input checks
def poses(name: str, X) -> np.ndarray:
    """Poses as an (N, 6) array (one pose (6,) gives N = 1), finite."""
    a = np.asarray(X, dtype=float)
    if a.ndim == 1:
        a = a[None, :]
    if a.ndim != 2 or a.shape[1] != 6:
        raise InputError(
            f"{name}: expected a pose of shape (6,) or poses (N, 6), got {np.shape(X)}"
        )
    if not finite(a):
        raise InputError(f"{name}: pose contains NaN or inf")
    return a


def pose(name: str, X) -> np.ndarray:
    """One pose (6,), finite."""
    a = np.asarray(X, dtype=float)
    if a.shape != (6,):
        raise InputError(f"{name}: expected a pose of shape (6,), got {np.shape(X)}")
    if not finite(a):
        raise InputError(f"{name}: pose contains NaN or inf")
    return a


def wrench(name: str, w, N: int | None) -> np.ndarray:
    """A wrench (6,) (or (N, 6) when N is given), finite."""
    a = np.asarray(w, dtype=float)
    if not (a.shape == (6,) or (N is not None and a.shape == (N, 6))):
        want = "(6,)" if N is None else f"(6,) or ({N}, 6)"
        raise InputError(f"{name}: expected shape {want}, got {a.shape}")
    if not finite(a):
        raise InputError(f"{name}: wrench contains NaN or inf")
    return a


def structure(name: str, A, n: int, N: int | None = None) -> np.ndarray:
    """A structure matrix (6, n) (or (N, 6, n) when N is given), finite."""
    a = np.asarray(A, dtype=float)
    want = (6, n) if N is None else (N, 6, n)
    if a.shape != want:
        raise InputError(f"{name}: expected a structure matrix of shape {want}, got {a.shape}")
    if not finite(a):
        raise InputError(f"{name}: structure matrix contains NaN or inf")
    return a


# --------------------------------------------------------------------------- pose data
def _data_function(robot) -> ca.Function:
    """``X -> (A flattened column-major, w_grav)``, built once per robot (robot.derived)."""

    def build():
        X = ca.SX.sym("X", 6)
        A = robot.functions["structure_matrix"](X)
        wg = robot.functions["gravity_wrench"](X)
        return ca.Function("tension_data", [X], [ca.reshape(A, -1, 1), wg], ["X"], ["A", "wg"])

    return robot.derived("tension.data", build)


def _data_map(robot, N: int) -> ca.Function:
    """:func:`_data_function` mapped over N poses, built once per (robot, N)."""
    return robot.derived(("tension.data_map", N), lambda: _data_function(robot).map(N, "serial"))


class PoseData:
    """``(A, w_grav)`` of one robot through CasADi's zero-copy buffers (one pose or N poses).

    Owns evaluation buffers, so it belongs to the thread that created it: using it from another
    thread raises :class:`~wdpss_opt.errors.SharedStateError`. Get the calling thread's one
    with :func:`pose_evaluator`.
    """

    def __init__(self, robot):
        self._owner = threading.get_ident()
        self.robot = robot
        self.n = n = robot.n_wires
        self._x, self._A, self._wg = np.zeros(6), np.zeros(6 * n), np.zeros(6)
        self._buf, self._trigger = _data_function(robot).buffer()  # holds these arrays
        self._buf.set_arg(0, memoryview(self._x))
        self._buf.set_res(0, memoryview(self._A))
        self._buf.set_res(1, memoryview(self._wg))
        self._AT = self._A.reshape(n, 6).T  # A (6, n), a view of the output buffer
        self._maps: dict[int, tuple] = {}  # this thread's buffers of the mapped Functions

    def _check_thread(self) -> None:
        raise SharedStateError(
            "tension PoseData belongs to the thread that created it and must not be shared "
            "between threads: use pose_evaluator(robot) in each thread"
        )

    def one(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """A (6, n) and w_grav (6,) at one pose (fresh arrays)."""
        if threading.get_ident() != self._owner:
            self._check_thread()
        self._x[:] = X
        self._trigger()
        return self._AT.copy(), self._wg.copy()

    def one_b(self, X: np.ndarray, w) -> tuple[np.ndarray, np.ndarray]:
        """A (6, n) and ``b = -(w_grav + w)`` (6,) at one pose (fresh arrays; ``w`` checked)."""
        if threading.get_ident() != self._owner:
            self._check_thread()
        self._x[:] = X
        self._trigger()
        b = np.add(self._wg, w)
        np.negative(b, out=b)
        return self._AT.copy(), b

    def many(self, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """A (N, 6, n) and w_grav (N, 6) at N poses (fresh arrays)."""
        if threading.get_ident() != self._owner:
            self._check_thread()
        N, n = P.shape[0], self.n
        entry = self._maps.get(N)
        if entry is None:
            entry = self._maps[N] = _data_map(self.robot, N).buffer()
        buf, trigger = entry
        x = np.ascontiguousarray(P)
        A, wg = np.empty((N, n, 6)), np.empty((N, 6))
        buf.set_arg(0, memoryview(x))
        buf.set_res(0, memoryview(A))
        buf.set_res(1, memoryview(wg))
        trigger()
        return A.transpose(0, 2, 1).copy(), wg


def pose_evaluator(robot) -> PoseData:
    """The calling thread's :class:`PoseData` of ``robot`` (``.one(X)``, ``.many(P)``), kept by
    the robot per thread (:meth:`Robot.per_thread <wdpss_opt.model.Robot.per_thread>`)."""
    return robot.per_thread("tension.pose_data", lambda: PoseData(robot))


def pose_data(robot, X) -> tuple[np.ndarray, np.ndarray]:
    """Structure matrix and gravity wrench: (6, n), (6,) for one pose; (N, 6, n), (N, 6) for N.

    Safe when threads share ``robot`` (each thread evaluates with its own buffers)."""
    if np.ndim(X) == 1:
        return pose_evaluator(robot).one(pose("X", X))
    return pose_evaluator(robot).many(poses("X", X))
