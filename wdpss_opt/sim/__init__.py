"""Closed-loop simulation of a WDPSS (``docs/tracking.md``).

* :mod:`.plant`: the rig, the model layer's twist-form dynamics with unilateral wires,
  integrated by RK4 over control periods.
* :mod:`.elastic`: :class:`ElasticPlant`, the rig on elastic wires (unilateral
  spring-dampers between the winches and the model), ``simulate(..., wires="elastic")``.
* :mod:`.events`: slack events and re-tension impulses.
* :mod:`.faults`: wire faults (:class:`WireFault`: a wire that breaks, a winch that sticks).
* :mod:`.sensor`: pose noise and delay.
* :mod:`.loop`: :func:`simulate`, the loop that holds a controller (any object with the
  :class:`wdpss_opt.signals.Controller` interface).
* :mod:`.result`: :class:`SimResult`, the record of a run.

Orientation errors are computed on SO(3): ``angle = |log(R_ref^T R)|``. The attack angle is the
aero model's ``alpha = atan2(R[0, 2], R[0, 0])`` (the wind along +x in body axes), equal to the
pitch when roll and yaw are zero, and well defined through +/-90 degrees of pitch.
"""

from .elastic import ElasticPlant
from .events import SlackEvent
from .faults import WireFault
from .loop import simulate
from .plant import Plant, period_functions
from .result import SimResult
from .sensor import Sensor, SensorModel

__all__ = [
    "ElasticPlant",
    "Plant",
    "Sensor",
    "SensorModel",
    "SimResult",
    "SlackEvent",
    "WireFault",
    "period_functions",
    "simulate",
]
