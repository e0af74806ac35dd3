"""Tracking controllers for a WDPSS (``docs/tracking.md``).

One interface (:class:`wdpss_opt.signals.Controller`, base class
:class:`~wdpss_opt.control.base.Controller`): ``reset(model, reference, dt, load=None)`` then
``step(t, X, Xd) -> tau`` once per control period; ``status`` is a
:class:`~wdpss_opt.signals.ControllerStatus`. Controllers never import the simulator. The
registry (:mod:`.registry`) is the one table of controller names and options.
"""

from __future__ import annotations

from .base import Controller, Distributor, gain_matrix, pose_error
from .faults import FaultMonitor, SafeStop
from .paper_pd import (
    PaperPD,
    min_norm_nullspace,
    paper_pd_function,
    paper_pd_law_function,
    paper_pd_v_function,
)
from .reference import (
    Oscillation,
    PitchRamp,
    PlanReference,
    Ramp,
    SetPoint,
    Shifted,
    as_reference,
    from_scenario,
)
from .registry import CONTROLLERS, make_controller

__all__ = [
    "CONTROLLERS",
    "make_controller",
    "Controller",
    "Distributor",
    "FaultMonitor",
    "SafeStop",
    "Shifted",
    "gain_matrix",
    "pose_error",
    "PaperPD",
    "min_norm_nullspace",
    "paper_pd_function",
    "paper_pd_law_function",
    "paper_pd_v_function",
    "Oscillation",
    "PitchRamp",
    "Ramp",
    "from_scenario",
    "PlanReference",
    "SetPoint",
    "as_reference",
]
