"""Forced-oscillation tests as virtual experiments: the dynamic (damping) derivatives of the
model identified from the rig's wire tensions (``docs/dynamic_testing.md``).

* :mod:`.testfile`: the test file (:func:`load_test`, :class:`ForcedOscillationTest`).
* :mod:`.acquisition`: the repeated reference, the controller's clock, the data acquisition.
* :mod:`.reduction`: tensions and motion -> aerodynamic moment -> first harmonics.
* :mod:`.truth`: what the test should find (the aero model's derivatives, as measured).
* :mod:`.experiment`: :func:`identify`, :func:`monte_carlo`, :func:`plan_oscillation`.
* :mod:`.results`: :class:`Estimate`, :class:`FrequencyResult`, :class:`Identification`,
  :class:`MonteCarlo` (the JSON form, the printed table).
* :mod:`.plots`: the hysteresis loop and the derivatives against frequency.

Python use::

    from wdpss_opt.identify import identify, load_test

    result = identify(load_test("problems/forced_oscillation_pitch.toml"))
    print(result.format())
"""

from __future__ import annotations

from .experiment import Rig, identify, monte_carlo, plan_oscillation
from .results import Estimate, FrequencyResult, Identification, MonteCarlo
from .testfile import ForcedOscillationTest, load_test

__all__ = [
    "Estimate",
    "ForcedOscillationTest",
    "FrequencyResult",
    "Identification",
    "MonteCarlo",
    "Rig",
    "identify",
    "load_test",
    "monte_carlo",
    "plan_oscillation",
]
