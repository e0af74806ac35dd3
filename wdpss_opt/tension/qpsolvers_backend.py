"""Any qpsolvers backend (``quadprog``, ``daqp``, ``proxqp``, ``clarabel``, ...), per pose."""

from __future__ import annotations

import warnings

import numpy as np

from .backend import Attempt, Backend, Outcome
from .problem import Spec


class QpsolversBackend(Backend):
    """The tension QP through ``qpsolvers.solve_problem`` (dense or sparse as the solver wants).

    One class for every qpsolvers backend: the instance's :attr:`name` is the qpsolvers solver.
    No state between poses.
    """

    def __init__(self, spec: Spec, name: str):
        import qpsolvers
        import scipy.sparse as sp

        super().__init__(spec)
        self.name = name  # per instance: the qpsolvers solver
        self._sparse = name not in qpsolvers.dense_solvers
        self._P = sp.csc_matrix(spec.W) if self._sparse else spec.W

    def attempt(self, A: np.ndarray, b: np.ndarray) -> Attempt:
        """SOLVED (``y`` from the solver's equality and box multipliers where it gives both),
        NOT_FOUND when the solver found nothing (the caller diagnoses), ERROR with the text of
        the solver's exception."""
        import qpsolvers

        s = self.spec
        if self._sparse:
            import scipy.sparse as sp

            A = sp.csc_matrix(A)
        prob = qpsolvers.Problem(P=self._P, q=s.q, A=A, b=b, lb=s.t_min, ub=s.t_max)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                sol = qpsolvers.solve_problem(prob, solver=self.name)
        except Exception as exc:  # a backend's own exception must not escape raw
            return Attempt(Outcome.ERROR, message=f"{type(exc).__name__}: {exc}")
        iters = _iterations(sol.extras)
        if sol.found and sol.x is not None and np.all(np.isfinite(sol.x)):
            y = None
            if sol.y is not None and sol.z_box is not None:
                y = np.concatenate([np.ravel(sol.y), np.ravel(sol.z_box)])
            return Attempt(Outcome.SOLVED, np.asarray(sol.x, dtype=float), y, iters)
        return Attempt(Outcome.NOT_FOUND, iterations=iters)


def _iterations(extras: dict) -> int:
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
