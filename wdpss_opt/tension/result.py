"""Result types of a tension distribution: :class:`Status`, :class:`TensionResult`,
:class:`TensionBatch`."""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

RESIDUAL_TOL = 1e-8
"""Largest wrench residual (N, N m) of a tension set reported as solved (for limits up to
1e5 N; above, :data:`RESIDUAL_REL` of the largest limit: see ``Spec.res_tol``)."""

RESIDUAL_REL = 1e-13
"""Largest wrench residual of a solved tension set relative to the largest tension limit
(N, N m per N), where that exceeds :data:`RESIDUAL_TOL`: tensions of size T carry rounding of
~1e-16 T each, so the residual of an exact answer is ~1e-15 T (measured: 4e-16 T to 3e-15 T)."""


class Status(enum.StrEnum):
    """Outcome of a tension distribution."""

    SOLVED = "solved"
    INFEASIBLE = "infeasible"
    MAX_ITER = "max_iter"
    SOLVER_ERROR = "solver_error"

    def __str__(self) -> str:
        return self.value


@dataclass(frozen=True, slots=True)
class TensionResult:
    """Tensions for one pose.

    Attributes:
        status: :class:`Status` (a ``str``: "solved", "infeasible", "max_iter", "solver_error").
        tensions: (n,) wire tensions, N.
        residual: max abs of ``A t - b`` (N, N m).
        margin: ``min_i min(t_i - t_min_i, t_max_i - t_i)`` (N); negative when infeasible (see
            :mod:`wdpss_opt.tension`), ``-inf`` when the wrench is outside the range of A.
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
