"""The model layer: CasADi expressions built once per geometry and the :class:`Robot` that owns
them (``docs/model.md``, ``docs/architecture.md``).

* :mod:`.expressions`: :func:`~.expressions.core_terms` (the one home of the kinematics and
  dynamics terms) and :func:`~.expressions.build_functions` (the Euler-form Functions).
* :mod:`.twist`: the singularity-free twist form with a taut/slack mask (simulator, SO(3)
  controllers).
* :mod:`.robot`: :class:`Robot` (numpy wrappers, batch maps, the per-robot store).
* :mod:`.kinematics`: forward kinematics (closed form and least squares).
"""

from .expressions import build_functions, core_terms
from .robot import Robot
from .twist import TwistModel

__all__ = ["Robot", "TwistModel", "build_functions", "core_terms"]
