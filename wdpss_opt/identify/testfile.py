"""Forced-oscillation test files: the rig, the tunnel, the motion, the sensors, the analysis.

A *test file* (TOML, format in ``docs/dynamic_testing.md``) describes one forced-oscillation
test of the wind-tunnel model on the rig: the axis (pitch or yaw), the mean angle and the
amplitude, the frequencies, the number of cycles, the wind speed and aerodynamic data, the sensor
noise (load cells on every wire, the pose measurement), the wind-off tare run, the controller and
its rate. Angles are typed in degrees, the rest is SI. Unknown keys are errors; every error is a
:class:`~wdpss_opt.errors.ScenarioError` naming the file, the field and the reason.

Python use::

    from wdpss_opt.identify import load_test

    test = load_test("problems/forced_oscillation_pitch.toml")
    test.frequencies          # (Hz, ...)
    test.replace(frequencies=(2.0,), cycles=1)   # a validated variant
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

from ..aero import default_data_file
from ..control.base import ControllerOptionError
from ..control.registry import CONTROLLERS, make_controller
from ..errors import InputError, ScenarioError
from ..fields import Fields, read_toml
from ..scenario import AXES, WIND_SPEED_MAX
from ..sim.loop import MAX_RATE, MIN_RATE, check_run

__all__ = ["ForcedOscillationTest", "TEST_AXES", "load_test"]

#: The axes a forced-oscillation test may move (roll has no static derivative to identify).
TEST_AXES = ("pitch", "yaw")
#: Largest amplitude (deg): beyond it the quasi-steady first harmonic is no derivative.
AMPLITUDE_MAX_DEG = 30.0
#: Largest |mean angle| (deg): the Euler angles are singular at 90 deg of pitch.
MEAN_MAX_DEG = 80.0

_TOP = {
    "name",
    "description",
    "geometry",
    "aero_file",
    "wind_speed",
    "axis",
    "mean_deg",
    "amplitude_deg",
    "frequencies_hz",
    "cycles",
    "discard_cycles",
    "tare",
    "controller",
    "controller_options",
    "control_rate_hz",
    "substeps",
    "seed",
    "intervals",
    "tolerance_deg",
    "harmonics",
    "noise",
}
_REQUIRED = {"geometry", "wind_speed", "axis", "mean_deg", "amplitude_deg", "frequencies_hz"}
_NOISE = {"tension_N", "position_mm", "attitude_deg"}


@dataclasses.dataclass(frozen=True)
class ForcedOscillationTest:
    """One forced-oscillation test (SI units, angles in rad; see the module docstring).

    Attributes:
        name: free text.
        source: the file it came from (``"<memory>"`` if built in code).
        geometry: absolute path of the rig's geometry file.
        aero_file: absolute path of the aerodynamic data (default: the shipped F-15 file).
        wind_speed: V, m/s (> 0: the derivatives are normalised by the dynamic pressure).
        axis: ``"pitch"`` or ``"yaw"``; the other angles and the position stay at the home's.
        mean, amplitude: the angle is ``mean + amplitude sin(2 pi f t)``, rad.
        frequencies: oscillation frequencies f, Hz (each its own plan and runs).
        cycles: steady cycles analysed per frequency; ``discard_cycles`` (a number >= 0, may
            be fractional) run before them and dropped: the start transient (the plant starts
            on the reference, the zero-order hold then settles it half a control period behind,
            with the controller's time constant).
        tare: run the same motion wind-off and subtract it (standard practice).
        controller, controller_options: the tracking controller by name (registry) and options.
        control_rate: Hz. The data acquisition samples once per control period, in its middle.
        substeps: RK4 steps of the plant per half control period.
        seed: random seed of the sensor noise (controller sensor and data acquisition).
        intervals: collocation intervals of the one-period plan; tolerance: its band, rad.
        harmonics: harmonics of f in the Fourier fits of the motion and the moment.
        tension_noise: load-cell noise, N (standard deviation, each wire, each sample).
        position_noise, attitude_noise: pose measurement noise, m and rad (per axis).
    """

    name: str
    source: str
    geometry: Path
    aero_file: Path
    wind_speed: float
    axis: str
    mean: float
    amplitude: float
    frequencies: tuple[float, ...]
    cycles: int = 2
    discard_cycles: float = 1.0
    tare: bool = True
    controller: str = "ctc"
    controller_options: dict[str, Any] = dataclasses.field(default_factory=dict)
    control_rate: float = 500.0
    substeps: int = 2
    seed: int = 0
    intervals: int = 40
    tolerance: float = math.radians(0.01)
    harmonics: int = 10
    tension_noise: float = 0.1
    position_noise: float = 2e-5
    attitude_noise: float = math.radians(0.01)

    def __post_init__(self) -> None:
        _check(self)

    @property
    def index(self) -> int:
        """Index of the oscillating angle in the pose X (4 pitch, 5 yaw)."""
        return AXES[self.axis]

    def replace(self, **changes: Any) -> ForcedOscillationTest:
        """A validated copy with some attributes changed (names as the attributes)."""
        return dataclasses.replace(self, **changes)


def _fail(test: ForcedOscillationTest, field: str, reason: str) -> None:
    raise ScenarioError(test.source, field, reason)


def _check(t: ForcedOscillationTest) -> None:
    """Ranges and consistency (fields named as in the file)."""
    if t.axis not in TEST_AXES:
        _fail(t, "axis", f"must be one of {', '.join(TEST_AXES)}, got {t.axis!r}")
    if not (t.wind_speed > 0 and t.wind_speed <= WIND_SPEED_MAX):
        _fail(t, "wind_speed", f"must be within (0, {WIND_SPEED_MAX:g}] m/s, got {t.wind_speed}")
    if not abs(math.degrees(t.mean)) <= MEAN_MAX_DEG:
        _fail(t, "mean_deg", f"must be within +/-{MEAN_MAX_DEG:g} deg")
    if not 0 < math.degrees(t.amplitude) <= AMPLITUDE_MAX_DEG:
        _fail(t, "amplitude_deg", f"must be within (0, {AMPLITUDE_MAX_DEG:g}] deg")
    if not t.frequencies or not all(f > 0 and math.isfinite(f) for f in t.frequencies):
        _fail(t, "frequencies_hz", "must be a non-empty list of positive frequencies (Hz)")
    for name, v, lo in (
        ("cycles", t.cycles, 1),
        ("intervals", t.intervals, 4),
        ("harmonics", t.harmonics, 1),
        ("substeps", t.substeps, 1),
    ):
        if isinstance(v, bool) or not isinstance(v, int) or v < lo:
            _fail(t, name, f"must be a whole number >= {lo}, got {v!r}")
    d = t.discard_cycles
    if isinstance(d, bool) or not isinstance(d, int | float) or not (0 <= d < math.inf):
        _fail(t, "discard_cycles", f"must be a number of cycles >= 0, got {d!r}")
    if not MIN_RATE <= t.control_rate <= MAX_RATE / 2:
        _fail(t, "control_rate_hz", f"must be within {MIN_RATE:g} .. {MAX_RATE / 2:g} Hz")
    fmax = max(t.frequencies)
    if 2 * t.harmonics * fmax >= t.control_rate:
        _fail(
            t,
            "harmonics",
            f"{t.harmonics} harmonics of {fmax:g} Hz reach the Nyquist frequency of the "
            f"{t.control_rate:g} Hz sampling; lower harmonics or raise control_rate_hz",
        )
    fmin = min(t.frequencies)
    try:  # the longest run must be computable (the loop runs at twice the control rate)
        check_run(2 * t.control_rate, (t.cycles + t.discard_cycles) / fmin, t.substeps)
    except InputError as exc:
        field = "substeps" if str(exc).startswith("substeps") else "cycles"
        _fail(t, field, str(exc).split(": ", 1)[-1])
    for name, v in (
        ("noise.tension_N", t.tension_noise),
        ("noise.position_mm", t.position_noise),
        ("noise.attitude_deg", t.attitude_noise),
    ):
        if not (v >= 0 and math.isfinite(v)):
            _fail(t, name, f"must be >= 0, got {v}")
    if not (t.tolerance > 0 and math.isfinite(t.tolerance)):
        _fail(t, "tolerance_deg", "must be positive")
    if isinstance(t.seed, bool) or not isinstance(t.seed, int) or t.seed < 0:
        _fail(t, "seed", f"must be a whole number >= 0, got {t.seed!r}")
    _check_controller(t)


def _check_controller(t: ForcedOscillationTest) -> None:
    if t.controller not in CONTROLLERS:
        _fail(
            t,
            "controller",
            f"unknown controller {t.controller!r} (valid: {', '.join(CONTROLLERS)})",
        )
    try:
        make_controller(t.controller, t.controller_options)
    except ControllerOptionError as exc:
        _fail(t, f"controller_options.{exc.option}", exc.reason)
    except InputError as exc:
        _fail(t, "controller_options", str(exc))


def load_test(path: str | Path) -> ForcedOscillationTest:
    """Read and check a forced-oscillation test file (paths in it relative to the file)."""
    p = Path(path)
    data = read_toml(p, ScenarioError)
    f = Fields(p, ScenarioError)
    f.keys("", data, _TOP, _REQUIRED)
    noise = f.keys("noise", data.get("noise", {}), _NOISE)
    freqs = f.vector("frequencies_hz", data["frequencies_hz"])
    opts = data.get("controller_options", {})
    if not isinstance(opts, dict):
        f.fail("controller_options", "must be a table of the controller's options")
    kw: dict[str, Any] = {
        "name": f.string("name", data.get("name", p.stem)),
        "source": str(p),
        "geometry": _existing(f, p, "geometry", data["geometry"]),
        "aero_file": (
            _existing(f, p, "aero_file", data["aero_file"])
            if "aero_file" in data
            else default_data_file()
        ),
        "wind_speed": f.number("wind_speed", data["wind_speed"]),
        "axis": f.string("axis", data["axis"]),
        "mean": math.radians(f.number("mean_deg", data["mean_deg"])),
        "amplitude": math.radians(f.number("amplitude_deg", data["amplitude_deg"])),
        "frequencies": tuple(float(v) for v in freqs),
        "tare": f.flag("tare", data.get("tare"), default=True),
        "controller": f.string("controller", data.get("controller", "ctc")),
        "controller_options": dict(opts),
    }
    if "discard_cycles" in data:
        kw["discard_cycles"] = f.number("discard_cycles", data["discard_cycles"], lo=0.0)
    for key in ("cycles", "substeps", "seed", "intervals", "harmonics"):
        if key in data:
            kw[key] = data[key]  # whole numbers: checked by the dataclass
    if "control_rate_hz" in data:
        kw["control_rate"] = f.number("control_rate_hz", data["control_rate_hz"])
    if "tolerance_deg" in data:
        kw["tolerance"] = math.radians(f.number("tolerance_deg", data["tolerance_deg"]))
    if "tension_N" in noise:
        kw["tension_noise"] = f.number("noise.tension_N", noise["tension_N"])
    if "position_mm" in noise:
        kw["position_noise"] = 1e-3 * f.number("noise.position_mm", noise["position_mm"])
    if "attitude_deg" in noise:
        kw["attitude_noise"] = math.radians(f.number("noise.attitude_deg", noise["attitude_deg"]))
    return ForcedOscillationTest(**kw)


def _existing(f: Fields, path: Path, field: str, value: Any) -> Path:
    """A path given relative to the test file, which must exist."""
    rel = f.string(field, value)
    out = (path.parent / rel).resolve()
    if not out.is_file():
        f.fail(field, f"file {out} does not exist")
    return out
