"""Any qpsolvers backend (``quadprog``, ``daqp``, ``proxqp``, ``clarabel``, ...), per pose."""

from __future__ import annotations

import warnings

import numpy as np

from ..errors import InputError
from .problem import Spec


class QpsolversBackend:
    """The tension QP through ``qpsolvers.solve_problem`` (dense or sparse as the solver wants)."""

    def __init__(self, spec: Spec, name: str):
        import qpsolvers
        import scipy.sparse as sp

        self.spec = spec
        self.name = name
        self._sparse = name not in qpsolvers.dense_solvers
        self._P = sp.csc_matrix(spec.W) if self._sparse else spec.W

    def reset(self) -> None:
        pass

    def solve(self, A: np.ndarray, b: np.ndarray):
        """(kind, t, y, iterations, extra): see :meth:`OsqpBackend.solve`; ``y`` from the
        solver's equality and box multipliers where it gives both, kind "infeasible?" when the
        solver found nothing (the caller diagnoses), extra the error text on "error"."""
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
            return "error", None, None, 0, f"{type(exc).__name__}: {exc}"
        iters = _iterations(sol.extras)
        if sol.found and sol.x is not None and np.all(np.isfinite(sol.x)):
            y = None
            if sol.y is not None and sol.z_box is not None:
                y = np.concatenate([np.ravel(sol.y), np.ravel(sol.z_box)])
            return "solved", np.asarray(sol.x, dtype=float), y, iters, None
        return "infeasible?", None, None, iters, None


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


def check_solver(name: str) -> str:
    """``name`` if it is "osqp", "polygon" or an installed qpsolvers backend, else InputError."""
    import qpsolvers

    if not isinstance(name, str):
        raise InputError(f"solver: expected a name, got {name!r}")
    valid = ["osqp", "polygon"] + [s for s in qpsolvers.available_solvers if s != "osqp"]
    if name not in valid:
        raise InputError(f"solver: unknown solver {name!r} (valid: {', '.join(valid)})")
    return name
