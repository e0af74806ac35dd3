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
from ..model.arrays import real_array
from .result import RESIDUAL_REL, RESIDUAL_TOL

MAX_TENSION = 1e10
"""Largest tension limit or reference (N) a distribution accepts. Double precision resolves a
tension of size T only to about 1e-16 T, so the wrench residual of tensions that large is at
best ~1e-15 n T: at 1e20 N (a user's "no upper limit") the rounding of the tensions is larger
than the wrench they must balance, and no honest "solved" exists. Up to 1e10 N the accepted
residual is at most 1e-13 of the largest limit (1e-3 N, see :attr:`Spec.res_tol`)."""

MAX_WRENCH = 1e12
"""Largest magnitude (N, N m) of the wrench the wires must make; above it no set of tensions
within :data:`MAX_TENSION` could produce it (the rig's moment arms are metres)."""

MAX_POSE = 1e12
"""Largest magnitude of a pose entry (m, rad) the tension functions accept."""

UNIT_SPAN = 256.0
"""The QP is solved in a tension unit (a power of two, :attr:`Spec.solve_unit`) near
``max(span) / UNIT_SPAN`` N: the range of the limits then spans 181 to 362 units whatever the
limits are (1 N for the paper's 1..200 N: no scaling there)."""


class NotFiniteStructure(InputError):
    """Raised by a backend that finds a non-finite structure matrix from the pose data (a wire
    of zero length at the pose); the entry points turn it into an
    :class:`~wdpss_opt.errors.InputError` naming the wire."""


@dataclass(frozen=True)
class Spec:
    """Options of one tension distribution, validated, with derived constants.

    ``w`` is the diagonal of ``W``; ``q = -W t_ref`` the QP's linear term; ``lam_min`` the
    smallest eigenvalue of ``W``; ``span = max(t_max - t_min, 1)`` (N) and ``grad_scale =
    1 + max|W| max|t_max|`` set the tolerances of the checks: ``bound_tol = 1e-9 max(span)`` (N)
    is how far a tension may be moved onto a limit it is found active at, ``grad_tol =
    1e-8 max(span) lam_min / sqrt(n)`` the largest KKT stationarity error accepted by
    :func:`~wdpss_opt.tension.check.certify` (it bounds the distance to the optimum by
    ``1e-8 max(span)`` N). ``res_tol`` is the largest wrench residual of an answer reported
    solved: :data:`RESIDUAL_TOL` (1e-8), or ``RESIDUAL_REL`` (1e-13) of the largest limit
    when that is larger (limits above 1e5 N: their rounding alone exceeds 1e-8). ``unit`` is
    the size in N of one tension unit of this Spec's numbers (1 for :func:`make_spec`'s;
    :meth:`scaled` gives the problem in ``solve_unit``, the unit the backends solve in).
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
    res_tol: float = RESIDUAL_TOL
    unit: float = 1.0
    solve_unit: float = 1.0

    def scaled(self) -> Spec:
        """This problem in tensions of :attr:`solve_unit` N (``unit = solve_unit``): every
        limit, reference and tolerance divided by it, W unchanged (the objective scales by a
        constant). A power of two, so the division is exact. ``self`` when already in it."""
        u = self.solve_unit / self.unit
        if u == 1.0:
            return self
        lo, hi, ref = self.t_min / u, self.t_max / u, self.t_ref / u
        span = self.span / u
        return Spec(
            self.n,
            lo,
            hi,
            ref,
            self.W,
            self.W_diag,
            self.include_gravity,
            self.w,
            -self.W @ ref,
            self.lam_min,
            span,
            1.0 + float(np.abs(self.W).max() * np.abs(hi).max()),
            self.bound_tol / u,
            self.grad_tol / u,
            self.res_tol / u,
            self.solve_unit,
            self.solve_unit,
        )


_sum = np.add.reduce


def finite(a: np.ndarray) -> bool:
    """All entries finite (a NaN or inf makes the sum non-finite; a huge sum is re-checked).

    ``np.add.reduce(a, None)`` is ``a.sum()`` without its Python-level wrapper."""
    s = float(_sum(a, None))
    return s - s == 0.0 or bool(np.isfinite(a).all())


def _vec(name: str, value, n: int) -> np.ndarray:
    a = real_array(name, value)
    if a.ndim == 0:
        a = np.full(n, float(a))
    if a.shape != (n,):
        raise InputError(f"{name}: expected a scalar or shape ({n},), got shape {a.shape}")
    if not finite(a):
        raise InputError(f"{name}: contains NaN or inf")
    if np.abs(a).max() > MAX_TENSION:
        i = int(np.argmax(np.abs(a)))
        raise InputError(
            f"{name}: wire {i + 1} has {a[i]:g} N, above the largest supported tension "
            f"{MAX_TENSION:g} N (double precision cannot balance a wrench with tensions that "
            "large: their rounding exceeds it)"
        )
    return a.copy()  # the Spec owns its arrays (a caller may change theirs later)


def _weights(W, n: int) -> tuple[np.ndarray, bool]:
    if W is None:
        return np.eye(n), True
    a = real_array("W", W)
    if a.ndim == 0:
        a = np.full(n, float(a))
    if a.shape == (n,):
        if not finite(a) or np.any(a <= 0) or a.max() > 1e100 * a.min():
            raise InputError(f"W: diagonal weights must be finite and positive, got {a.tolist()}")
        return np.diag(a), True
    if a.shape != (n, n):
        raise InputError(f"W: expected shape ({n},) or ({n}, {n}), got {a.shape}")
    if not finite(a) or np.abs(a).max() > 1e100:
        raise InputError("W: contains NaN, inf or entries above 1e100")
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
    if lam_min <= 1e-12 * float(np.abs(Wm).max()):
        raise InputError(f"W: too ill-conditioned (smallest eigenvalue {lam_min:.3g})")
    span = np.maximum(hi - lo, 1.0)
    grad_scale = 1.0 + float(np.abs(Wm).max() * np.abs(hi).max())
    tmag = max(float(hi.max()), float(np.abs(ref).max()))
    res_tol = max(RESIDUAL_TOL, RESIDUAL_REL * tmag)
    solve_unit = 2.0 ** round(float(np.log2(float(span.max()) / UNIT_SPAN)))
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
        res_tol,
        1.0,
        solve_unit,
    )


# --------------------------------------------------------------------------- input checks
def _too_big(name: str, a: np.ndarray, limit: float, what: str) -> InputError:
    if not np.all(np.isfinite(a)):
        return InputError(f"{name}: {what} contains NaN or inf")
    return InputError(
        f"{name}: {what} has entries above {limit:g} in magnitude (largest {np.abs(a).max():.3g})"
    )


def poses(name: str, X) -> np.ndarray:
    """Poses as an (N, 6) array (one pose (6,) gives N = 1; N may be 0), finite, entries at
    most :data:`MAX_POSE` in magnitude."""
    a = real_array(name, X)
    if a.ndim == 1:
        a = a[None, :]
    if a.ndim != 2 or a.shape[1] != 6:
        raise InputError(
            f"{name}: expected a pose of shape (6,) or poses (N, 6), got {np.shape(a)}"
        )
    if a.size and not np.abs(a).max() <= MAX_POSE:
        raise _too_big(name, a, MAX_POSE, "pose")
    return a


def pose(name: str, X) -> np.ndarray:
    """One pose (6,), finite, entries at most :data:`MAX_POSE` in magnitude (one dot product:
    NaN, inf and huge entries all fail ``X . X <= MAX_POSE^2``)."""
    a = real_array(name, X)
    if a.shape != (6,):
        raise InputError(f"{name}: expected a pose of shape (6,), got {np.shape(a)}")
    if not _dot(a, a) <= _POSE2:
        raise _too_big(name, a, MAX_POSE, "pose")
    return a


_dot = np.dot
_POSE2 = MAX_POSE * MAX_POSE
_WRENCH2 = MAX_WRENCH * MAX_WRENCH


def wrench(name: str, w, N: int | None) -> np.ndarray:
    """A wrench (6,) (or (N, 6) when N is given), finite, at most :data:`MAX_WRENCH`."""
    a = real_array(name, w)
    if not (a.shape == (6,) or (N is not None and a.shape == (N, 6))):
        want = "(6,)" if N is None else f"(6,) or ({N}, 6)"
        raise InputError(f"{name}: expected shape {want}, got {a.shape}")
    if a.ndim == 1:
        if not _dot(a, a) <= _WRENCH2:
            raise _too_big(name, a, MAX_WRENCH, "wrench")
    elif a.size and not np.abs(a).max() <= MAX_WRENCH:
        raise _too_big(name, a, MAX_WRENCH, "wrench")
    return a


def structure(name: str, A, n: int, N: int | None = None) -> np.ndarray:
    """A structure matrix (6, n) (or (N, 6, n) when N is given), finite, entries at most 1e6
    (columns are unit forces and moment arms in metres)."""
    a = real_array(name, A)
    want = (6, n) if N is None else (N, 6, n)
    if a.shape != want:
        raise InputError(f"{name}: expected a structure matrix of shape {want}, got {a.shape}")
    if a.size and not np.abs(a).max() <= 1e6:
        raise _too_big(name, a, 1e6, "structure matrix")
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
