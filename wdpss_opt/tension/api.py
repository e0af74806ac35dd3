"""Public entry points: :class:`TensionSolver` (hot loops), :func:`distribute` (one pose),
:func:`distribute_many` (N poses).

Threads: a :class:`TensionSolver` belongs to the thread that created it (it raises
:class:`~wdpss_opt.errors.SharedStateError` elsewhere). :func:`distribute` and
:func:`distribute_many` may be called from any number of threads sharing one robot: each call
uses the calling thread's own solver and evaluation buffers.
"""

from __future__ import annotations

import threading
import time
from collections import OrderedDict

import numpy as np

from ..errors import InfeasibleError, InputError, SharedStateError, SolverError
from ..model.arrays import nonfinite_error, real_array
from .backend import Backend
from .problem import (
    MAX_WRENCH,
    NotFiniteStructure,
    make_spec,
    pose,
    pose_evaluator,
    structure,
    wrench,
)
from .problem import poses as _poses
from .registry import check_solver, make_backend
from .result import Status, TensionBatch, TensionResult

SOLVER_CACHE_SIZE = 8
"""Solvers :func:`distribute` keeps per robot and thread (one per set of options, least
recently used dropped first)."""


class TensionSolver:
    """Reusable tension distribution for one robot and one set of options (hot loops).

    ``solve(X, w_ext=None, A=None)`` balances gravity at ``X`` (unless ``include_gravity`` is
    False) plus ``w_ext`` (6,) (N, N m, fixed frame, about the reference point). ``A`` (6, n)
    may be given (e.g. from a perturbed model); ``X`` is then only used for gravity and the
    messages and may be None when ``include_gravity=False``.

    ``solver`` names the backend (:func:`~wdpss_opt.tension.registry.backend_names`; an unknown
    name raises :class:`~wdpss_opt.errors.UnknownSolverError` listing the valid ones).
    With ``solver="osqp"`` the OSQP instance is set up on the first call and then only updated
    (``Ax``, ``l``, ``u``; same sparsity pattern) and warm-started from the previous pose.
    ``warm_start=False`` keeps the instance but starts every solve from zero; :meth:`reset`
    drops it (the next solve sets OSQP up anew). ``osqp_settings`` overrides OSQP settings;
    ``osqp_fast_path=False`` drives OSQP only through its public Python wrapper (same answers,
    ~15 us slower per pose). Those two are OSQP options: given with another solver they raise
    :class:`~wdpss_opt.errors.InputError`.

    One solver belongs to the thread that created it (it owns OSQP's workspace and CasADi
    evaluation buffers): using it from another thread raises
    :class:`~wdpss_opt.errors.SharedStateError`. Create one per thread.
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
        *,
        osqp_fast_path: bool = True,
    ):
        self._owner = threading.get_ident()
        self.robot = robot
        self.solver = check_solver(solver)
        options: dict = {}
        if solver == "osqp":
            options = dict(warm_start=warm_start, settings=osqp_settings, fast_path=osqp_fast_path)
        elif osqp_settings is not None or not osqp_fast_path:
            raise InputError(
                f"osqp_settings / osqp_fast_path are options of solver 'osqp', not {solver!r}"
            )
        self.spec = make_spec(
            robot, t_ref=t_ref, W=W, t_min=t_min, t_max=t_max, include_gravity=include_gravity
        )
        # the backend solves in tensions of spec.solve_unit N (a power of two near the span /
        # 256: 1 N for the paper's limits, where nothing is scaled)
        scaled = self.spec.scaled()
        self._unit = None if scaled is self.spec else scaled.unit
        self.backend: Backend = make_backend(solver, scaled, **options)
        self._data = pose_evaluator(robot)

    def _check_thread(self) -> None:
        raise SharedStateError(
            "TensionSolver belongs to the thread that created it and must not be shared between "
            "threads: create one per thread (distribute() does that for you)"
        )

    def reset(self) -> None:
        """Forget the warm start (the next OSQP solve sets OSQP up anew and starts cold)."""
        if threading.get_ident() != self._owner:
            self._check_thread()
        self.backend.reset()

    def required_wrench(self, X, w_ext=None, A=None) -> tuple[np.ndarray, np.ndarray]:
        """(A, b): structure matrix and the wrench b = -(w_grav + w_ext) the wires must make."""
        if threading.get_ident() != self._owner:
            self._check_thread()
        return self._wrench(X, w_ext, A)

    def _wrench(self, X, w_ext, A) -> tuple[np.ndarray, np.ndarray]:
        spec = self.spec
        if A is None and X is not None and w_ext is not None and spec.include_gravity:
            # the common case, with one temporary less: b = -(w_grav + w_ext)
            return self._data.one_b(pose("X", X), wrench("w_ext", w_ext, None))
        if X is None:
            if A is None or spec.include_gravity:
                raise InputError(
                    "X: a pose is needed (for A and gravity); pass X, or A with "
                    "include_gravity=False"
                )
        else:
            X = pose("X", X)
        if A is not None:
            A = structure("A", A, spec.n)
            wg = self._data.one(X)[1] if spec.include_gravity else None
        elif spec.include_gravity:
            A, wg = self._data.one(X)
        else:
            A, wg = self._data.one(X)[0], None
        if w_ext is None:
            return A, (np.zeros(6) if wg is None else -wg)
        w = wrench("w_ext", w_ext, None)
        return A, (-w if wg is None else -(wg + w))

    def solve(self, X=None, w_ext=None, A=None) -> TensionResult:
        """Tensions for one pose; see the class docstring."""
        if threading.get_ident() != self._owner:
            self._check_thread()
        t0 = time.perf_counter()
        A, b = self._wrench(X, w_ext, A)
        r, t = self._scaled(self.backend.solve, A, b, X, t0)
        if t is None:
            return r
        res = float(np.abs(A @ t - b).max())
        u = self._unit
        return TensionResult(
            r.status, t, res, r.margin * u, r.iterations, r.solve_time, r.solver, r.message
        )

    def _scaled(self, solve, A, b, where, *args):
        """``solve(A, b / unit, where, *args)`` in the solver's tension unit; returns (result,
        tensions in N), or (result, None) when no scaling applies (the result is final)."""
        try:
            if self._unit is None:
                return solve(A, b, where, *args), None
            r = solve(A, b / self._unit, where, *args)
        except NotFiniteStructure:
            self.backend.reset()
            raise nonfinite_error(self.robot, "the structure matrix", where) from None
        return r, r.tensions * self._unit

    def solve_many(self, P, w_ext=None, A=None, progress: bool = False) -> TensionBatch:
        """Tensions for N poses (see :func:`distribute_many`), on this solver (OSQP's warm
        start carries on from the previous call)."""
        if threading.get_ident() != self._owner:
            self._check_thread()
        spec = self.spec
        P = _poses("poses", P)
        N = P.shape[0]
        w = np.zeros(6) if w_ext is None else wrench("w_ext", w_ext, N)
        w = np.broadcast_to(w, (N, 6))
        if N == 0:  # no poses: an empty batch (a CasADi map over 0 poses does not exist)
            if A is not None:
                structure("A", A, spec.n, 0)
            e = np.empty(0)
            return TensionBatch(
                e.astype(str),
                np.empty((0, spec.n)),
                e,
                e.copy(),
                e.astype(int),
                e.copy(),
                self.backend.name,
                (),
            )
        if A is None:
            A, wg = self._data.many(P)
        else:
            A = structure("A", A, spec.n, N)
            wg = self._data.many(P)[1] if spec.include_gravity else None
        b = -w if not spec.include_gravity else -(wg + w)
        if not np.abs(b).max() <= MAX_WRENCH:
            raise InputError(
                f"w_ext: the wrench the wires must make has entries above {MAX_WRENCH:g} "
                f"(largest {np.abs(b).max():.3g}, gravity included)"
            )
        r, t = self._scaled(self.backend.solve_many, A, b, P, progress)
        if t is None:
            return r
        u = self._unit
        res = np.max(np.abs(np.einsum("kij,kj->ki", A, t) - b), axis=1)
        return TensionBatch(
            r.status, t, res, r.margin * u, r.iterations, r.solve_time, r.solver, r.messages
        )


def _raise_for(res: TensionResult) -> None:
    if res.status == Status.INFEASIBLE:
        raise InfeasibleError(f"tension distribution infeasible: {res.message}")
    if res.status != Status.SOLVED:
        raise SolverError(f"tension distribution failed ({res.status.value}): {res.message}")


def _option_key(name: str, a):
    """Hashable key of an array option: None, or (shape, bytes) of it as float64."""
    if a is None:
        return None
    a = real_array(name, a)
    return a.shape, a.tobytes()


def cached_solver(
    robot, solver="osqp", W=None, t_ref=None, t_min=None, t_max=None, include_gravity=True
) -> TensionSolver:
    """The calling thread's :class:`TensionSolver` of ``robot`` for these options.

    Kept by the robot per thread (:meth:`Robot.per_thread <wdpss_opt.model.Robot.per_thread>`),
    keyed by the solver name, ``include_gravity`` and the values (shape and bytes) of ``W``,
    ``t_ref``, ``t_min``, ``t_max``; at most :data:`SOLVER_CACHE_SIZE` per thread (least
    recently used dropped). The solver keeps its warm start from call to call.
    """
    if W is None and t_ref is None and t_min is None and t_max is None:
        key: tuple = (solver, bool(include_gravity))
    else:
        key = (
            solver,
            bool(include_gravity),
            _option_key("W", W),
            _option_key("t_ref", t_ref),
            _option_key("t_min", t_min),
            _option_key("t_max", t_max),
        )
    cache = robot.per_thread("tension.solvers", OrderedDict)
    ts = cache.get(key)
    if ts is None:
        ts = TensionSolver(robot, solver, W, t_ref, t_min, t_max, include_gravity)
        cache[key] = ts
        if len(cache) > SOLVER_CACHE_SIZE:
            cache.popitem(last=False)
    elif len(cache) > 1:
        cache.move_to_end(key)
    return ts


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
    the ``W`` metric (see :mod:`wdpss_opt.tension`). ``raise_on_infeasible=True`` raises
    :class:`~wdpss_opt.errors.InfeasibleError` (or :class:`~wdpss_opt.errors.SolverError`)
    instead of returning an unsolved result.

    Calls reuse the calling thread's solver for these options (:func:`cached_solver`), so one
    call per pose costs about what :meth:`TensionSolver.solve` does; with OSQP each call is
    warm-started from the previous one in the same thread (answers are verified optima either
    way: only digits below the certificate's bound, 1e-8 of the limits' span, may depend on
    that history). Safe when threads share ``robot``. For many poses prefer
    :func:`distribute_many`.
    """
    ts = cached_solver(robot, solver, W, t_ref, t_min, t_max, include_gravity)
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

    ``solver="osqp"`` warm-starts along the sequence (a new instance per call, so the answer
    does not depend on earlier calls); ``"polygon"`` is vectorised over all poses; qpsolvers
    backends solve pose by pose. ``A`` (N, 6, n) may be given. ``progress`` shows a tqdm bar
    for per-pose solvers. Safe when threads share ``robot``.
    """
    ts = TensionSolver(robot, solver, W, t_ref, t_min, t_max, include_gravity, warm_start)
    batch = ts.solve_many(poses, w_ext, A, progress)
    if raise_on_infeasible and not batch.ok.all():
        _raise_for(batch.result(int(np.argmin(batch.ok))))
    return batch
