"""wdpss-opt: modelling, planning and control of wire-driven parallel support systems."""

from .errors import (
    GeometryError,
    InfeasibleError,
    InputError,
    KinematicsError,
    SolverError,
    WdpssError,
)
from .geometry import Geometry
from .model import Robot

__all__ = [
    "Geometry",
    "GeometryError",
    "InfeasibleError",
    "InputError",
    "KinematicsError",
    "Robot",
    "SolverError",
    "WdpssError",
]
__version__ = "0.1.0"
