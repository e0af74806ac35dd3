"""The interface every tension backend implements: :class:`Backend`, :class:`Attempt`.

A backend is set up once for one :class:`~wdpss_opt.tension.problem.Spec` (the QP's options)
and then solves ``A t = b, t_min <= t <= t_max`` pose by pose. Iterative and library backends
(OSQP, qpsolvers) implement :meth:`Backend.attempt`, which returns what the solver said as an
:class:`Attempt`; :meth:`Backend.solve` turns that into a verified
:class:`~wdpss_opt.tension.result.TensionResult` the same way for every backend (the checks of
:mod:`.check`, the diagnosis of :mod:`.infeasible`). A backend with its own exact method (the
polygon) overrides :meth:`Backend.solve` and :meth:`Backend.solve_many` instead.

A backend owns mutable solver state (OSQP's workspace, warm starts): it belongs to one
:class:`~wdpss_opt.tension.TensionSolver` and so to one thread.
"""

from __future__ import annotations

import enum
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from .check import verified
from .infeasible import diagnose, pose_text
from .problem import NotFiniteStructure, Spec, finite
from .result import Status, TensionBatch, TensionResult


class Outcome(enum.Enum):
    """What a backend's solver reported for one pose (before the checks)."""

    SOLVED = "solved"
    """An answer ``x`` (and perhaps multipliers ``y``), still to be verified."""
    INFEASIBLE = "infeasible"
    """The solver proved the QP infeasible (``direction``: its certificate, may be None)."""
    MAX_ITER = "max_iter"
    """Iteration limit: ``x`` is the last iterate (verified like an answer)."""
    NOT_FOUND = "not_found"
    """No answer and no proof (the caller diagnoses the pose)."""
    ERROR = "error"
    """The solver failed (``message`` says why)."""


@dataclass(slots=True)
class Attempt:
    """One backend solve, before verification (replaces the old ``(kind, x, y, iters, extra)``
    tuples). Not frozen (a frozen dataclass costs ~1 us more per pose to build); treat it as
    read-only.

    Attributes:
        outcome: :class:`Outcome`.
        x: (n,) tensions the solver returned (SOLVED, MAX_ITER) or None.
        y: (6 + n,) multipliers of ``[A; I]`` in OSQP's sign convention, or None.
        iterations: solver iterations (0 when the solver does not say).
        direction: (6,) candidate Farkas direction (a wrench the wires cannot produce), or None.
        message: error text (ERROR), else "".
        kkt: :func:`~wdpss_opt.tension.check.kkt_system` of this pose if the backend keeps it
            up to date (saves rebuilding it for the certificate), or None.
    """

    outcome: Outcome
    x: np.ndarray | None = None
    y: np.ndarray | None = None
    iterations: int = 0
    direction: np.ndarray | None = None
    message: str = ""
    kkt: tuple | None = None


class Backend:
    """Base class of the tension backends (see the module docstring).

    Subclasses set :attr:`name` and implement :meth:`attempt` (and :meth:`reset` if they keep
    state between poses); ``options`` are the names of the keyword options their constructor
    takes besides ``spec`` (``TensionSolver`` rejects others).
    """

    name: str = ""
    label: str = ""  # name in messages ("OSQP"); defaults to name
    options: ClassVar[frozenset[str]] = frozenset()

    def __init__(self, spec: Spec) -> None:
        self.spec = spec

    def reset(self) -> None:
        """Forget state kept between poses (warm starts); default: nothing to forget."""

    def attempt(self, A: np.ndarray, b: np.ndarray) -> Attempt:  # pragma: no cover - abstract
        raise NotImplementedError

    # ------------------------------------------------------------------ shared finishing
    def solve(self, A: np.ndarray, b: np.ndarray, X, t0: float) -> TensionResult:
        """Verified result for one pose (``X`` for messages, may be None; ``t0`` the start
        time of the call, for ``solve_time``)."""
        a = self.attempt(A, b)
        if (a.outcome is Outcome.SOLVED or a.outcome is Outcome.MAX_ITER) and (
            a.x is not None and finite(a.x)
        ):
            out = verified(self.spec, A, b, a.x, a.y, a.kkt)
            if out is not None:
                t, res, mg = out
                dt = time.perf_counter() - t0
                return TensionResult(Status.SOLVED, t, res, mg, a.iterations, dt, self.name)
        return self._unsolved(A, b, X, a, t0)

    def _unsolved(self, A, b, X, a: Attempt, t0: float) -> TensionResult:
        """Result for a pose the solver did not solve (or whose answer failed the checks).

        A non-finite A (a wire of zero length at the pose: the pose data are NaN there) raises
        :class:`~.problem.NotFiniteStructure`; checked here, off the hot path, since such an A
        never passes the checks of a solved answer (NaN fails every comparison)."""
        if not finite(A):
            raise NotFiniteStructure("the structure matrix contains NaN or inf")
        direction = a.direction if a.outcome is Outcome.INFEASIBLE else None
        st, t, msg, mg = diagnose(self.spec, A, b, X, direction)
        label = self.label or self.name
        if st == Status.INFEASIBLE and a.outcome is Outcome.MAX_ITER:
            msg = f"({label} reached its iteration limit) {msg}"
        if st != Status.SOLVED and st != Status.INFEASIBLE:
            if a.outcome is Outcome.ERROR:
                st = Status.SOLVER_ERROR
                msg = f"{self.name} failed at {pose_text(X)}: {a.message or msg}"
            elif a.outcome is Outcome.MAX_ITER:
                st = Status.MAX_ITER
                msg = f"{self.name} reached its iteration limit at {pose_text(X)}: {msg}"
        res = float(np.abs(A @ t - b).max())
        dt = time.perf_counter() - t0
        return TensionResult(st, t, res, float(mg), a.iterations, dt, self.name, msg)

    def solve_many(self, A: np.ndarray, b: np.ndarray, P, progress: bool = False) -> TensionBatch:
        """Results for N poses (A (N, 6, n), b (N, 6), poses P (N, 6) or None), pose by pose
        in order (warm starts carry along the sequence)."""
        N, n = A.shape[0], A.shape[2]
        status = np.empty(N, dtype=object)
        t = np.empty((N, n))
        res_, mg, it, dt = np.empty(N), np.empty(N), np.empty(N, dtype=int), np.empty(N)
        msgs: list[str] = []
        rng: Sequence[int] | object = range(N)
        if progress:
            from tqdm import tqdm

            rng = tqdm(rng, desc=f"tensions ({self.name})", unit="pose")
        for k in rng:
            r = self.solve(A[k], b[k], None if P is None else P[k], time.perf_counter())
            status[k] = r.status.value
            t[k], res_[k], mg[k], it[k], dt[k] = (
                r.tensions,
                r.residual,
                r.margin,
                r.iterations,
                r.solve_time,
            )
            msgs.append(r.message)
        return TensionBatch(status.astype(str), t, res_, mg, it, dt, self.name, tuple(msgs))
