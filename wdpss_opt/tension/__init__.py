"""Tension distribution: the best wire tensions that hold a pose (see :mod:`.api`)."""

from .api import (
    RESIDUAL_TOL,
    Status,
    TensionBatch,
    TensionResult,
    TensionSolver,
    distribute,
    distribute_many,
    make_spec,
    pose_data,
)

__all__ = [
    "RESIDUAL_TOL",
    "Status",
    "TensionBatch",
    "TensionResult",
    "TensionSolver",
    "distribute",
    "distribute_many",
    "make_spec",
    "pose_data",
]
