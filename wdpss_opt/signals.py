"""What flows around the closed loop, shared by the simulator and the controllers.

The simulator (:mod:`wdpss_opt.sim`) holds a controller; a controller (:mod:`wdpss_opt.control`)
sees a model and a measurement and never imports the simulator. Both meet here:

* :class:`ControllerStatus`: what a controller says about its last step.
* :class:`Controller` (protocol): ``reset(model, reference, dt, load=None)`` once, then
  ``step(t, X, Xd) -> tau`` per control period with the measured pose ``X`` (m, rad; Z-Y-X
  Euler angles) and its rate ``Xd``; ``tau`` (N, one per wire) reels the wire in
  (``M l_ddot + B l_dot = t - tau``).
* :class:`Reference` (protocol): ``duration`` (s) and ``sample(t) -> (X, Xd, Xdd, tau or None)``.
* :data:`Load`: ``load(t, X, Xd) -> (6,)``, an external wrench (N, N m; fixed frame, about the
  reference point) at time ``t`` for the pose ``X`` moving at ``Xd`` (Euler-angle rates), e.g.
  the aero model's at the tunnel speed; :func:`as_load` adapts a two-argument ``load(t, X)``.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from enum import StrEnum
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

if TYPE_CHECKING:
    from .model import Robot

__all__ = ["ControllerStatus", "Controller", "Reference", "Load", "as_load"]

#: An external load: ``load(t, X, Xd) -> (6,)`` wrench (fixed frame, about the reference point).
Load = Callable[[float, np.ndarray, np.ndarray], np.ndarray]


def as_load(load: Callable[..., np.ndarray] | None) -> Load | None:
    """``load`` as a three-argument :data:`Load`: a callable taking exactly two positional
    arguments ``(t, X)`` (the form before rate-dependent loads) is wrapped to ignore ``Xd``;
    anything else is returned as it is (None stays None)."""
    if load is None:
        return None
    try:
        params = inspect.signature(load).parameters.values()
    except (TypeError, ValueError):  # builtins without a signature: take them as they are
        return load
    kinds = [p.kind for p in params]
    if inspect.Parameter.VAR_POSITIONAL in kinds:
        return load
    positional = (inspect.Parameter.POSITIONAL_ONLY, inspect.Parameter.POSITIONAL_OR_KEYWORD)
    if sum(k in positional for k in kinds) == 2:

        def load3(t: float, X: np.ndarray, Xd: np.ndarray, _f=load) -> np.ndarray:
            return _f(t, X)

        return load3
    return load


class ControllerStatus(StrEnum):
    """Outcome of a controller's last step; anything but ``OK`` is a degraded step.

    ``detail`` on the controller (a string) says why, with numbers.
    """

    OK = "ok"
    #: no tensions within the limits realise the commanded wrench: the nearest were clipped.
    TENSION_INFEASIBLE = "tension-infeasible"
    #: the MPC's QP was not solved; its fallback was projected on the tension limits.
    QP_NOT_SOLVED = "qp-not-solved"
    #: the projection of a command on the tension limits failed.
    PROJECTION_FAILED = "projection-failed"
    #: the measured pose is farther from the reference than the controller's ``error_limit``
    #: (m, rad of SO(3) error): it is no longer tracking, whatever its solver said (a wire went
    #: slack, an unmodelled load, a model far from the plant).
    TRACKING_LOST = "tracking-lost"
    #: the measurement handed to the controller (pose or rate) was not finite; no command.
    BAD_MEASUREMENT = "bad-measurement"
    #: the controller's output was not finite (NaN or inf): nothing usable was commanded.
    NON_FINITE_OUTPUT = "non-finite-output"


class Reference(Protocol):
    duration: float

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, Any]: ...


class Controller(Protocol):
    name: str
    status: ControllerStatus

    def reset(self, model: Robot, reference: Any, dt: float, load: Load | None = None) -> None: ...

    def step(self, t: float, X: np.ndarray, Xd: np.ndarray) -> np.ndarray: ...
