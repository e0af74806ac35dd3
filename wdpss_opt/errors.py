"""Typed exceptions of wdpss-opt.

Every error a user can cause derives from :class:`WdpssError`; input errors are also
``ValueError`` so generic code that catches ``ValueError`` keeps working.
"""

from __future__ import annotations


class WdpssError(Exception):
    """Base class of every error raised on purpose by wdpss-opt."""


class InputError(WdpssError, ValueError):
    """A value passed in (array, option, file entry) is unusable."""


class FileFieldError(InputError):
    """An input file is wrong: the message names the file, the field and the reason."""

    def __init__(self, file: object, field: str, reason: str) -> None:
        self.file = str(file)
        self.field = field
        self.reason = reason
        super().__init__(f"{self.file}: {field}: {reason}")


class GeometryError(FileFieldError):
    """A geometry file (or a geometry built in code) is invalid."""


class ScenarioError(FileFieldError):
    """A scenario file (sweep, tracking run, wind case) is invalid."""


class AeroDataError(FileFieldError):
    """An aerodynamic coefficient file is invalid."""


class StingError(FileFieldError):
    """A sting file (or a sting built in code) is invalid: names the file, field and reason."""


class PlanFileError(FileFieldError):
    """A saved plan (``.npz`` / ``.json``) is unreadable, truncated or inconsistent."""


class KinematicsError(WdpssError):
    """Forward kinematics failed: lengths no pose can produce, or no convergence."""


class TopologyError(WdpssError):
    """The geometry does not have the topology a closed-form method needs."""


class UnknownSolverError(InputError):
    """A solver name that no backend implements; ``valid`` lists the names that would work."""

    def __init__(self, name: object, valid: list[str]) -> None:
        self.name = name
        self.valid = list(valid)
        super().__init__(f"solver: unknown solver {name!r} (valid: {', '.join(valid)})")


class InfeasibleError(WdpssError):
    """A request cannot be met; the message names the constraint that cannot be satisfied."""


class SolverError(WdpssError):
    """A numerical solver failed for a reason other than proven infeasibility."""


class SolveTimeout(SolverError):
    """A plan ran out of its time limit (``[solver] max_time_s`` / ``--max-time``).

    Attributes: ``limit`` and ``elapsed`` (s), ``iterations`` done, the last ``inf_pr`` and
    ``inf_du`` (NaN when no iteration ran), ``stage`` ("build" or the solver's name).
    """

    def __init__(
        self,
        source: str,
        limit: float,
        elapsed: float,
        stage: str,
        iterations: int = 0,
        inf_pr: float = float("nan"),
        inf_du: float = float("nan"),
    ) -> None:
        self.limit, self.elapsed, self.stage = limit, elapsed, stage
        self.iterations, self.inf_pr, self.inf_du = iterations, inf_pr, inf_du
        where = (
            "before the solve started (building the NLP and checking the request)"
            if stage == "build"
            else f"in {stage}: {iterations} iterations, last primal infeasibility "
            f"{inf_pr:.3g}, dual infeasibility {inf_du:.3g}"
        )
        super().__init__(
            f"time limit: the plan took {elapsed:.1f} s, beyond its limit of {limit:g} s "
            f"(solver.max_time_s of {source}, or --max-time), {where}; raise [solver] "
            "max_time_s in the scenario or pass --max-time S to wdpss-opt plan"
        )


class SharedStateError(WdpssError):
    """An object that belongs to one thread (evaluation buffers, a solver's workspace) was used
    from another thread; create one per thread."""
