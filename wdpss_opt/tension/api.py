"""Public entry points: :class:`TensionSolver` (hot loops), :func:`distribute` (one pose),
:func:`distribute_many` (N poses)."""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np

from ..errors import InfeasibleError, InputError, SolverError
from . import polygon
from .check import verified
from .infeasible import diagnose, pose_text
from .osqp_backend import OsqpBackend
from .problem import finite, make_spec, pose, pose_evaluator, structure, wrench
from .problem import poses as _poses
from .qpsolvers_backend import QpsolversBackend, check_solver
from .result import Status, TensionBatch, TensionResult


class TensionSolver:
    """Reusable tension distribution for one robot and one set of options (hot loops).

    ``solve(X, w_ext=None, A=None)`` balances gravity at ``X`` (unless ``include_gravity`` is
    False) plus ``w_ext`` (6,) (N, N m, fixed frame, about the reference point). ``A`` (6, n)
    may be given (e.g. from a perturbed model); ``X`` is then only used for gravity and the
    messages and may be None when ``include_gravity=False``.

    With ``solver="osqp"`` the OSQP instance is set up on the first call and then only updated
    (``Ax``, ``l``, ``u``; same sparsity pattern) and warm-started from the previous pose.
    ``warm_start=False`` keeps the instance but starts every solve from zero; :meth:`reset`
    drops it (the next solve sets OSQP up anew). ``osqp_settings`` overrides settings.
    One solver is not thread-safe (it owns OSQP's workspace and CasADi evaluation buffers).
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
        self.solver = check_solver(solver)
        self.spec = make_spec(
            robot, t_ref=t_ref, W=W, t_min=t_min, t_max=t_max, include_gravity=include_gravity
        )
        if solver == "polygon" and self.spec.n != 8:
            raise InputError(
                f"solver 'polygon' needs redundancy 2 (8 wires), the rig has {self.spec.n}"
            )
        if solver == "osqp":
            self._backend = OsqpBackend(self.spec, warm_start, osqp_settings)
        elif solver == "polygon":
            self._backend = None
        else:
            self._backend = QpsolversBackend(self.spec, solver)
        self._data = pose_evaluator(robot)

    def reset(self) -> None:
        """Forget the warm start (the next OSQP solve sets OSQP up anew and starts cold)."""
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
        t0 = time.perf_counter()
        A, b = self.required_wrench(X, w_ext, A)
        return self._solve_Ab(A, b, X, t0)

    def _solve_Ab(self, A, b, X, t0: float) -> TensionResult:
        if self.solver == "polygon":
            st, t, mg, msg = polygon.solve_batch(
                self.spec, A[None], b[None], None if X is None else np.asarray(X)[None]
            )
            t_ = t[0]
            res = float(np.abs(A @ t_ - b).max())
            dt = time.perf_counter() - t0
            return TensionResult(Status(st[0]), t_, res, float(mg[0]), 0, dt, "polygon", msg[0])
        kind, x, y, iters, extra = self._backend.solve(A, b)
        out = None
        if kind in ("solved", "max_iter") and x is not None and finite(x):
            kkt = self._backend.kkt if self.solver == "osqp" else None
            out = verified(self.spec, A, b, x, y, kkt)
        if out is not None:
            t, res, mg = out
            dt = time.perf_counter() - t0
            return TensionResult(Status.SOLVED, t, res, mg, iters, dt, self.solver)
        return self._unsolved(A, b, X, kind, iters, extra, t0)

    def _unsolved(self, A, b, X, kind, iters, extra, t0) -> TensionResult:
        """Result for a pose the backend did not solve (or whose answer failed the checks)."""
        direction = extra if (kind == "infeasible" and self.solver == "osqp") else None
        st, t, msg, mg = diagnose(self.spec, A, b, X, direction)
        if st == Status.INFEASIBLE and kind == "max_iter":
            msg = f"(OSQP reached its iteration limit) {msg}"
        if st != Status.SOLVED and st != Status.INFEASIBLE:
            if kind == "error":
                st = Status.SOLVER_ERROR
                msg = f"{self.solver} failed at {pose_text(X)}: {extra or msg}"
            elif kind == "max_iter":
                st = Status.MAX_ITER
                msg = f"{self.solver} reached its iteration limit at {pose_text(X)}: {msg}"
        res = float(np.abs(A @ t - b).max())
        dt = time.perf_counter() - t0
        return TensionResult(st, t, res, float(mg), iters, dt, self.solver, msg)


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
    the ``W`` metric (see :mod:`wdpss_opt.tension`). ``raise_on_infeasible=True`` raises
    :class:`~wdpss_opt.errors.InfeasibleError` (or :class:`~wdpss_opt.errors.SolverError`)
    instead of returning an unsolved result. For many poses prefer :func:`distribute_many` or a
    :class:`TensionSolver`.
    """
    ts = TensionSolver(robot, solver, W, t_ref, t_min, t_max, include_gravity)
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
    ts = TensionSolver(robot, solver, W, t_ref, t_min, t_max, include_gravity, warm_start)
    spec = ts.spec
    w = np.zeros(6) if w_ext is None else wrench("w_ext", w_ext, N)
    w = np.broadcast_to(w, (N, 6))
    if A is None:
        A, wg = ts._data.many(P)
    else:
        A = structure("A", A, spec.n, N)
        wg = ts._data.many(P)[1] if spec.include_gravity else None
    b = -w if not spec.include_gravity else -(wg + w)
    if solver == "polygon":
        t0 = time.perf_counter()
        st, t, mg, msgs = polygon.solve_batch(spec, A, b, P)
        dt = (time.perf_counter() - t0) / max(N, 1)
        resid = np.max(np.abs(np.einsum("kij,kj->ki", A, t) - b), axis=1)
        zeros = np.zeros(N, dtype=int)
        batch = TensionBatch(st, t, resid, mg, zeros, np.full(N, dt), "polygon", tuple(msgs))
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
