"""Scenario files: an attack-angle sweep on a rig, with its objective, limits and solver settings.

A scenario is a TOML file (format in ``docs/planning.md``) that names its geometry file by a path
relative to itself and describes one sweep. Units: SI, except angles, which are typed in degrees
(keys ending in ``_deg``). Rates are in **rad/s** (the paper gives 0.157 rad/s). Unknown keys are
errors; every error is a :class:`~wdpss_opt.errors.ScenarioError` naming the file, the field and
the reason. Everything but ``geometry`` and ``[sweep]`` has a default.

Stable API (the tracking controllers build on it)::

    sc = load_scenario("problems/sweep_paper.toml")
    sc.robot            # wdpss_opt.model.Robot of the geometry
    sc.geometry_path    # absolute Path of the geometry file
    sc.sweep            # Sweep: kind, axis, angles (rad), rate (rad/s), holds (s), ...
    sc.sweep.reference(t)   # attack-angle reference (rad) where the sweep defines one
    sc.wind_speed       # m/s (0.0 = wind off); sc.aero_data: Path or None (shipped data)
    sc.objective, sc.collocation, sc.limits, sc.solver
    sc.replace({"sweep.rate": 0.2, "wind_speed": 10.0})   # a validated variant

Scenarios pickle as their source dictionary (cheap to send to a process pool); the robot is
rebuilt on the other side. ``replace`` keeps the scenario's Robot (so what the Robot owns, such
as the planner's NLP, is reused); ``load_scenario(path, robots=...)`` shares Robots between
scenarios through a mapping the caller owns (resolved geometry path -> Robot).
"""

from __future__ import annotations

import copy
import dataclasses
import math
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from .errors import ScenarioError
from .fields import Fields, read_toml
from .model import Robot

AXES = {"roll": 3, "pitch": 4, "yaw": 5}
KINDS = ("continuous", "dwell", "oscillation")
SCHEMES = ("radau", "legendre")
SOLVERS = ("ipopt", "fatrop")
EFFORTS = ("tension", "actuator")

_TOP = {
    "name",
    "description",
    "geometry",
    "wind_speed",
    "aero_data",
    "sweep",
    "objective",
    "collocation",
    "limits",
    "solver",
}
_SWEEP = {
    "continuous": {"kind", "axis", "start_deg", "end_deg", "rate", "ramp", "tolerance_deg"},
    "dwell": {
        "kind",
        "axis",
        "angles_deg",
        "hold",
        "move_time",
        "angle_tolerance_deg",
        "still_tolerance",
    },
    "oscillation": {
        "kind",
        "axis",
        "mean_deg",
        "amplitude_deg",
        "frequency_hz",
        "periods",
        "tolerance_deg",
    },
}
_REQUIRED = {
    "continuous": {"start_deg", "end_deg"},
    "dwell": {"angles_deg"},
    "oscillation": {"mean_deg", "amplitude_deg"},
}
_OBJECTIVE = {"time", "effort", "effort_kind", "t_ref", "smoothness"}
_COLLOCATION = {"intervals", "degree", "scheme", "move_intervals", "hold_intervals"}
_LIMITS = {
    "actuator_min",
    "actuator_max",
    "wire_speed_max",
    "tension_min",
    "tension_max",
    "position_min",
    "position_max",
    "attitude_min_deg",
    "attitude_max_deg",
    "tension_margin",
    "clearance_min",
    "min_frequency_hz",
}
_SOLVER = {"name", "max_iter", "tol", "verbose", "options", "max_time_s"}

#: Highest collocation degree (CasADi's collocation points go up to 9).
DEGREE_MAX = 9
#: Shortest step of a fixed-duration phase (s): the planner's bound on free steps too.
STEP_MIN = 1e-3
#: Longest fixed step (s) of a phase that moves (holds are still: any step holds them): the
#: actuator forces are constant on a step, and on longer steps IPOPT does not converge. Measured
#: on the paper sweep at 0.01 rad/s (160 s, ramp 2.5 s): 1 s steps plan in 18 iterations (26 s);
#: 2 s and 5 s steps did not converge in 150 s (docs/planning.md, "Requests that cannot work").
STEP_MAX = 1.0
#: Fewest collocation intervals each acceleration ramp of a continuous sweep spans: half a step
#: (with degree 3 the check points are at most 0.49 of a step apart, so every ramp holds one);
#: shorter ramps are the jump from rest that ``ramp = 0`` asks for, which no rig can follow.
RAMP_INTERVALS_MIN = 0.5
#: Most collocation intervals of one phase (the NLP grows linearly: 10 000 intervals are about
#: 800 000 variables and minutes of building).
INTERVALS_MAX = 10_000
#: Default time limit of one plan (s, ``[solver] max_time_s``), build and solve: see
#: docs/planning.md, "Time limits, progress and requests that cannot work".
MAX_TIME_DEFAULT = 180.0
#: Largest ``max_time_s`` (s, 11.6 days): a larger value is a typo, not a time limit.
MAX_TIME_MAX = 1e6
#: Largest objective weight: far above any useful one (defaults 1 and 1e-4), and far below where
#: the objective's Hessian overflows (effort = 1e300 hung IPOPT inside its first iteration,
#: where neither its time limit nor the iteration callback can stop it).
WEIGHT_MAX = 1e6
#: Largest force (N) in ``[limits]`` and ``objective.t_ref``: ten tonnes, beyond any wire of a
#: wind-tunnel support; larger values overflow the squared-tension objective the same way.
FORCE_MAX = 1e5
#: Loosest ``solver.tol``: the planner accepts a solution only within 1e-5 of every constraint.
TOL_MAX = 1e-2
#: Most solver iterations (``solver.max_iter``): IPOPT reads the limit as a C int.
ITER_MAX = 1_000_000
#: Narrowest and widest tolerance band (deg) about a reference: IPOPT meets bounds to about 1e-8
#: (rad), and the whole circle.
BAND_MIN_DEG, BAND_MAX_DEG = 1e-6, 180.0
#: Longest sweep (s), about 28 hours: longer is no wind-tunnel run, and its rates vanish below the
#: solver's tolerances.
DURATION_MAX = 1e5
#: Highest wind speed (m/s): the quasi-steady, incompressible aerodynamic model and the low-speed
#: tunnels it describes end well below the speed of sound.
WIND_SPEED_MAX = 340.0
#: Highest ``[limits] min_frequency_hz`` (Hz): a rigid-body mode of a model held by wires above
#: 1 kHz would need wires stiffer than steel bars; a larger value is a typo (a unit slip).
MIN_FREQUENCY_MAX = 1e3


def robot_for(path: str | Path, robots: dict[str, Robot] | None = None) -> Robot:
    """The Robot of a geometry file: from ``robots`` (a mapping the caller owns, resolved path ->
    Robot, filled on first use) or, without it, built anew."""
    p = str(Path(path).resolve())
    if robots is None:
        return Robot.from_file(p)
    if p not in robots:
        robots[p] = Robot.from_file(p)
    return robots[p]


# ---------------------------------------------------------------------------------- dataclasses
@dataclasses.dataclass(frozen=True)
class Sweep:
    """The attack-angle motion to plan (angles in rad, times in s, rates in rad/s).

    kind "continuous": from ``angles[0]`` to ``angles[1]``; with ``rate`` the attitude follows a
        ramp-cruise-ramp reference at that cruise rate (``ramp`` s of raised-cosine acceleration at
        each end, duration ``|delta| / rate + ramp``) within ``tolerance``; when the ramps would
        overlap (``|delta| / rate < ramp``) the cruise vanishes and each ramp takes half the
        duration (see :func:`ramp_profile`: the peak rate stays below ``rate``); without ``rate``
        the duration is free (minimum time).
    kind "dwell": through ``angles``, holding each still for ``hold[i]`` s (``|Xd|`` within
        ``still_tolerance``, angle within ``tolerance``); moves take ``move_time`` s, or are free.
    kind "oscillation": ``angles[0] + amplitude sin(2 pi frequency t)``, periodic over
        ``periods`` periods, within ``tolerance``; without ``frequency`` the planner finds the
        highest frequency the wires allow.
    """

    kind: str
    axis: str
    angles: tuple[float, ...]
    rate: float | None = None
    ramp: float = 1.0
    tolerance: float = math.radians(0.05)
    hold: tuple[float, ...] = ()
    move_time: float | None = None
    still_tolerance: float = 1e-3
    amplitude: float = 0.0
    frequency: float | None = None
    periods: int = 1

    @property
    def index(self) -> int:
        """Index of the swept angle in the pose X (3 roll, 4 pitch, 5 yaw)."""
        return AXES[self.axis]

    @property
    def duration(self) -> float | None:
        """Duration fixed by the sweep itself (s), or None when the planner chooses it."""
        if self.kind == "continuous":
            if self.rate is None:
                return None
            return abs(self.angles[1] - self.angles[0]) / self.rate + self.ramp
        if self.kind == "oscillation":
            return None if self.frequency is None else self.periods / self.frequency
        if self.move_time is None:
            return None
        return sum(self.hold) + self.move_time * (len(self.angles) - 1)

    def reference(self, t, duration: float | None = None) -> np.ndarray:
        """Reference angle (rad) at times ``t`` (s) of a continuous sweep with a rate, or of an
        oscillation (give ``duration`` when the frequency is free)."""
        t = np.asarray(t, dtype=float)
        T = self.duration if duration is None else duration
        if T is None or self.kind == "dwell":
            raise ValueError("this sweep has no attitude reference without a duration")
        if self.kind == "oscillation":
            return self.angles[0] + self.amplitude * np.sin(2 * np.pi * self.periods * t / T)
        return ramp_profile(t, self.angles[0], self.angles[1], T, self.ramp)


def ramp_motion(t, a0: float, a1: float, T: float, ramp: float) -> tuple:
    """Angle, rate and acceleration of :func:`ramp_profile` at times ``t`` (closed form).

    Rate and acceleration are zero outside ``[0, T]`` (at rest before and after). ``t`` a float
    gives three floats (the controllers' 1 kHz path, without numpy overhead); an array gives
    three arrays. The one home of the ramp formula (the planner's sweeps and
    :class:`wdpss_opt.control.Ramp` both use it).
    """
    if not (T > 0 and math.isfinite(T)) or not (ramp >= 0) or not math.isfinite(ramp):
        raise ValueError(f"ramp_profile: needs T > 0 and ramp >= 0 s, got T = {T}, ramp = {ramp}")
    r = min(float(ramp), 0.5 * T)  # overlapping ramps: no cruise, each ramp half the duration
    w = (a1 - a0) / (T - r)
    if isinstance(t, float | int):
        return _ramp_scalar(float(t), a0, a1, T, r, w)
    t = np.asarray(t, dtype=float)
    moving = (t >= 0.0) & (t <= T)
    t = np.clip(t, 0.0, T)
    if r <= 0:
        return a0 + w * t, np.where(moving, w, 0.0), np.zeros_like(t)

    def up(s):  # angle, rate, acceleration during the first s seconds of a ramp
        s = np.clip(s, 0.0, r)
        c, sn = np.cos(2 * np.pi * s / r), np.sin(2 * np.pi * s / r)
        th = w * (s * s / (2 * r) + r / (4 * np.pi**2) * (c - 1))
        return th, w * (s / r - sn / (2 * np.pi)), w / r * (1 - c)

    th0, v0, acc0 = up(t)
    th1, v1, acc1 = up(T - t)
    first, last = t < r, t > T - r
    angle = np.where(first, a0 + th0, np.where(last, a1 - th1, a0 + w * r / 2 + w * (t - r)))
    rate = np.where(first, v0, np.where(last, v1, w))
    acc = np.where(first, acc0, np.where(last, -acc1, 0.0))
    return angle, np.where(moving, rate, 0.0), np.where(moving, acc, 0.0)


def _ramp_scalar(t: float, a0: float, a1: float, T: float, r: float, w: float) -> tuple:
    """:func:`ramp_motion` for one time, in plain floats (the same formula, term by term)."""
    moving = 0.0 <= t <= T
    t = min(max(t, 0.0), T)
    if r <= 0:
        return a0 + w * t, (w if moving else 0.0), 0.0
    if t < r or t > T - r:
        s = t if t < r else T - t
        c, sn = math.cos(2 * math.pi * s / r), math.sin(2 * math.pi * s / r)
        th = w * (s * s / (2 * r) + r / (4 * math.pi**2) * (c - 1))
        v, acc = w * (s / r - sn / (2 * math.pi)), w / r * (1 - c)
        angle, acc = (a0 + th, acc) if t < r else (a1 - th, -acc)
    else:
        angle, v, acc = a0 + w * r / 2 + w * (t - r), w, 0.0
    return (angle, v, acc) if moving else (angle, 0.0, 0.0)


def ramp_profile(t, a0: float, a1: float, T: float, ramp: float) -> np.ndarray:
    """Rest-to-rest ramp-cruise-ramp from a0 to a1 in T s, raised-cosine accelerations of ramp s.

    Velocity ``w (s/r - sin(2 pi s/r)/(2 pi))`` on the first ramp, ``w`` cruising, mirrored at the
    end; ``w = (a1 - a0) / (T - r)``. Twice continuously differentiable and monotone for every
    ``T > 0`` and ``ramp >= 0``: the ramps take ``r = min(ramp, T / 2)`` s each, so when they would
    overlap the cruise vanishes and the profile is ramp-ramp with peak rate ``2 |a1 - a0| / T``.
    For a sweep (``T = |a1 - a0| / rate + ramp``) that peak is at most ``rate``, and the peak
    acceleration at most the nominal ``2 rate / ramp``.
    """
    return ramp_motion(t, a0, a1, T, ramp)[0]


@dataclasses.dataclass(frozen=True)
class Objective:
    """Weights of the cost: ``time * T + effort * integral(e^2) / n + smoothness * sum(dtau^2)``.

    ``effort_kind`` "tension": ``e = t - t_ref`` (t_ref, N, defaults to the middle of the tension
    limits); "actuator": ``e = tau`` (N). ``smoothness`` weighs squared jumps of tau between
    intervals (N^2). Units of the weights: 1/s, 1/(N^2 s), 1/N^2.
    """

    time: float = 0.0
    effort: float = 1e-4
    effort_kind: str = "tension"
    t_ref: float | None = None
    smoothness: float = 1e-4


@dataclasses.dataclass(frozen=True)
class Collocation:
    """Direct-collocation grid: ``intervals`` (continuous, oscillation) or ``move_intervals`` per
    move and ``hold_intervals`` per hold (dwell), polynomial ``degree`` and ``scheme``."""

    intervals: int = 100
    degree: int = 3
    scheme: str = "radau"
    move_intervals: int = 12
    hold_intervals: int = 2


@dataclasses.dataclass(frozen=True)
class Limits:
    """Path limits. Tensions (n,) N; actuator force (n,) N; wire speed m/s; position box (3,) m
    (absolute, fixed frame); attitude box (3,) rad; ``tension_margin`` N kept inside the limits;
    ``clearance_min`` m (None: not constrained); ``min_frequency_hz`` Hz: the lowest rigid-body
    mode (winches locked at the planned tensions, :mod:`wdpss_opt.model.stiffness`) stays at
    least this high along the sweep (None: not constrained, still reported)."""

    tension_min: np.ndarray
    tension_max: np.ndarray
    actuator_min: np.ndarray
    actuator_max: np.ndarray
    wire_speed_max: float
    position_min: np.ndarray
    position_max: np.ndarray
    attitude_min: np.ndarray
    attitude_max: np.ndarray
    tension_margin: float = 0.0
    clearance_min: float | None = None  # m; None: interference not constrained
    min_frequency_hz: float | None = None  # Hz; None: stiffness not constrained


@dataclasses.dataclass(frozen=True)
class SolverOptions:
    """NLP solver: ``name`` ipopt | fatrop, iteration limit, tolerance, extra plugin options,
    ``max_time`` (s): the time limit of one whole plan (build + solve)."""

    name: str = "ipopt"
    max_iter: int = 1000
    tol: float = 1e-8
    verbose: bool = False
    options: dict = dataclasses.field(default_factory=dict)
    max_time: float = MAX_TIME_DEFAULT


def with_overrides(data: dict[str, Any], overrides: dict[str, Any]) -> dict[str, Any]:
    """A deep copy of a scenario's TOML ``data`` with dotted keys replaced, e.g.
    ``{"sweep.rate": 0.2}`` (a value of None removes the key); not validated."""
    data = copy.deepcopy(data)
    for key, value in overrides.items():
        *path, last = key.split(".")
        node = data
        for p in path:
            node = node.setdefault(p, {})
        if value is None:
            node.pop(last, None)
        else:
            node[last] = value
    return data


@dataclasses.dataclass(frozen=True, eq=False)
class Scenario:
    """A loaded scenario (see the module docstring for the stable attributes)."""

    name: str
    source: str
    geometry_path: Path
    robot: Robot
    sweep: Sweep
    objective: Objective
    collocation: Collocation
    limits: Limits
    solver: SolverOptions
    wind_speed: float = 0.0
    aero_data: Path | None = None
    data: dict = dataclasses.field(default_factory=dict, repr=False)
    base_dir: str = "."

    def __reduce__(self):
        return (scenario_from_dict, (self.data, self.source, self.base_dir))

    def replace(self, overrides: dict[str, Any]) -> Scenario:
        """A new scenario with dotted keys replaced, e.g. ``{"sweep.rate": 0.2}`` (validated)."""
        data = with_overrides(self.data, overrides)
        robots = {str(self.geometry_path): self.robot}  # same file: the same Robot
        return scenario_from_dict(data, self.source, self.base_dir, robots=robots)


# ---------------------------------------------------------------------------------- loading
def load_scenario(path: str | Path, robots: dict[str, Robot] | None = None) -> Scenario:
    """Read and validate a scenario TOML file (errors: :class:`ScenarioError`); ``robots``: see
    :func:`robot_for`."""
    p = Path(path)
    data = read_toml(p, ScenarioError)
    return scenario_from_dict(data, str(p), str(p.resolve().parent), robots=robots)


def scenario_from_dict(
    data: dict[str, Any],
    source: str = "<memory>",
    base_dir: str | Path = ".",
    robots: dict[str, Robot] | None = None,
) -> Scenario:
    """Validate a scenario given as a dictionary; relative paths are taken from ``base_dir``;
    ``robots``: see :func:`robot_for`."""
    _keys(source, "<top>", data, _TOP, {"geometry", "sweep"})
    base = Path(base_dir)
    geo = data["geometry"]
    if not isinstance(geo, str):
        raise ScenarioError(source, "geometry", "must be a path (string)")
    geometry_path = (base / geo).resolve()
    _existing_file(source, "geometry", geometry_path)
    robot = robot_for(geometry_path, robots)
    wind = _num(source, "wind_speed", data.get("wind_speed", 0.0), lo=0.0, hi=WIND_SPEED_MAX)
    aero = data.get("aero_data")
    aero_path = None
    if aero is not None:
        if not isinstance(aero, str):
            raise ScenarioError(source, "aero_data", "must be a path (string)")
        aero_path = (base / aero).resolve()
        _existing_file(source, "aero_data", aero_path)
    sweep = _sweep(source, data["sweep"])
    collocation = _collocation(source, data.get("collocation", {}))
    check_grid(source, sweep, collocation, coarse=False)  # the planner checks the rest
    name = data.get("name", Path(source).stem)
    return Scenario(
        name=Fields(source, ScenarioError).string("name", name),
        source=str(source),
        geometry_path=geometry_path,
        robot=robot,
        sweep=sweep,
        objective=_objective(source, data.get("objective", {}), sweep),
        collocation=collocation,
        limits=_limits(source, data.get("limits", {}), robot),
        solver=_solver(source, data.get("solver", {})),
        wind_speed=wind,
        aero_data=aero_path,
        data=copy.deepcopy(data),
        base_dir=str(base),
    )


def _existing_file(src, field: str, path: Path) -> None:
    if path.is_dir():
        raise ScenarioError(src, field, f"{path} is a folder, not a file")
    if not path.is_file():
        raise ScenarioError(src, field, f"file {path} does not exist")


def check_grid(
    src, sw: Sweep, col: Collocation, override: bool = False, coarse: bool = True
) -> None:
    """Fixed durations the planner can compute: steps of at least STEP_MIN s, at most
    DURATION_MAX s in all and, with ``coarse`` (the planner's check, which knows the grid it
    will use), steps of at most STEP_MAX s with each ramp of a continuous sweep on at least
    RAMP_INTERVALS_MIN intervals. ``override``: ``col.intervals`` came from the caller
    (``--intervals``), not the file. Raises :class:`ScenarioError` naming the field and, where
    more intervals would do, how many.
    """
    if sw.kind == "continuous":
        fixed = [("sweep.rate", sw.duration, col.intervals, "collocation.intervals")]
    elif sw.kind == "oscillation":
        fixed = [("sweep.frequency_hz", sw.duration, col.intervals, "collocation.intervals")]
    else:
        fixed = [
            ("sweep.move_time", sw.move_time, col.move_intervals, "collocation.move_intervals")
        ]
        fixed += [
            (
                f"sweep.hold[{i}]" if len(set(sw.hold)) > 1 else "sweep.hold",
                h,
                col.hold_intervals,
                "collocation.hold_intervals",
            )
            for i, h in enumerate(sw.hold)
        ]

    def label(grid: str) -> str:
        return f"intervals (overriding {grid})" if override else grid

    for field, T, K, grid in fixed:
        if T is not None and T / K < STEP_MIN:
            raise ScenarioError(
                src,
                field,
                f"makes a phase of {T:.3g} s: steps of {T / K:.3g} s on {label(grid)} = {K}, "
                "below the "
                f"shortest step the planner takes ({STEP_MIN:g} s)",
            )
    total = sw.duration
    if total is not None and total > DURATION_MAX:
        field = fixed[0][0] if sw.kind != "dwell" else max(fixed, key=lambda f: f[1] or 0)[0]
        raise ScenarioError(
            src,
            field,
            f"makes a sweep of {total:.3g} s, beyond the longest plan ({DURATION_MAX:g} s)",
        )
    if not coarse:
        return
    for field, T, K, grid in fixed:
        if T is not None and T / K > STEP_MAX and not field.startswith("sweep.hold"):
            _too_coarse(src, sw, field, T, K, grid, label(grid))
    if sw.kind == "continuous" and sw.rate is not None:
        T, K = sw.duration, col.intervals
        r = min(sw.ramp, 0.5 * T)
        if r / (T / K) < RAMP_INTERVALS_MIN:
            _too_coarse(src, sw, "sweep.rate", T, K, fixed[0][3], label(fixed[0][3]))


def intervals_needed(sw: Sweep, T: float) -> int:
    """Fewest intervals a fixed phase of T s needs: steps of at most STEP_MAX and, for a
    continuous sweep with a rate, RAMP_INTERVALS_MIN intervals on each ramp."""
    h = STEP_MAX
    if sw.kind == "continuous" and sw.rate is not None:
        h = min(h, min(sw.ramp, 0.5 * T) / RAMP_INTERVALS_MIN)
    return math.ceil(T / h * (1 - 1e-12))


def _too_coarse(src, sw: Sweep, field: str, T: float, K: int, grid: str, label: str) -> None:
    """ScenarioError: the steps T / K are too long; how many intervals (or what ramp) would do."""
    need = intervals_needed(sw, T)
    h, key = T / K, grid.split(".")[-1]
    r = min(sw.ramp, 0.5 * T) if sw.kind == "continuous" and sw.rate is not None else None
    why = (
        f"longer than the planner's longest step ({STEP_MAX:g} s; the actuator forces are "
        "constant on a step and IPOPT does not converge on longer ones)"
        if h > STEP_MAX
        else f"so each {r:.3g} s acceleration ramp (sweep.ramp) is {r / h:.2g} of a step, less "
        f"than the {RAMP_INTERVALS_MIN:g} that puts a collocation point on it"
    )
    fix = (
        f"[collocation] {key} = {need} or more"
        if need <= INTERVALS_MAX
        else f"{need} intervals, more than the {INTERVALS_MAX} the planner accepts"
    )
    ramp_min = RAMP_INTERVALS_MIN * STEP_MAX
    if r is not None and h <= STEP_MAX:  # only the ramp is too short for this grid
        fix += f" (or sweep.ramp >= {RAMP_INTERVALS_MIN * h:.3g} s on these {K} intervals)"
    elif r is not None and r < ramp_min and 0.5 * T >= ramp_min:  # the ramp sets the count
        longer = math.ceil((T - sw.ramp + ramp_min) / STEP_MAX)  # T = |delta| / rate + ramp
        fix += f" (or a longer sweep.ramp: {ramp_min:g} s needs {longer})"
    raise ScenarioError(
        src,
        field,
        f"makes a phase of {T:.4g} s: steps of {h:.3g} s on {label} = {K}, {why}; it needs {fix}",
    )


def _keys(src, where, table, allowed, required=frozenset()) -> None:
    Fields(src, ScenarioError).keys("" if where == "<top>" else where, table, allowed, required)


def _num(src, field, value, lo=None, hi=None, strict_lo=False) -> float:
    return Fields(src, ScenarioError).number(field, value, lo, hi, strict_lo)


def _int(src, field, value, lo) -> int:
    return Fields(src, ScenarioError).integer(field, value, lo)


def _choice(src, field, value, options) -> str:
    return Fields(src, ScenarioError).choice(field, value, options)


def _vec(src, field, value, n) -> np.ndarray:
    return Fields(src, ScenarioError).per_item(field, value, n)


def _angle(src, field, value) -> float:
    v = _num(src, field, value, lo=-180.0, hi=180.0)
    return math.radians(v)


def _band(src, field, value) -> float:
    """A tolerance band (deg): within [BAND_MIN_DEG, BAND_MAX_DEG]."""
    v = _num(src, field, value, lo=0.0, hi=BAND_MAX_DEG, strict_lo=True)
    if v < BAND_MIN_DEG:
        raise ScenarioError(
            src,
            field,
            f"must be >= {BAND_MIN_DEG:g} deg, got {v:g}: a narrower band is below what the "
            "solver resolves (its bounds are met to about 1e-8)",
        )
    return v


def _sweep(src, s) -> Sweep:
    if not isinstance(s, dict):
        raise ScenarioError(src, "sweep", "must be a table")
    kind = _choice(src, "sweep.kind", s.get("kind"), KINDS)
    _keys(src, "sweep", s, _SWEEP[kind], _REQUIRED[kind])
    axis = _choice(src, "sweep.axis", s.get("axis", "pitch"), tuple(AXES))
    if kind == "continuous":
        a0 = _angle(src, "sweep.start_deg", s["start_deg"])
        a1 = _angle(src, "sweep.end_deg", s["end_deg"])
        if a0 == a1:
            raise ScenarioError(src, "sweep.end_deg", "must differ from start_deg")
        rate = s.get("rate")
        rate = None if rate is None else _num(src, "sweep.rate", rate, lo=0.0, strict_lo=True)
        ramp = _num(src, "sweep.ramp", s.get("ramp", 1.0), lo=0.0)
        if rate is not None and ramp == 0.0:
            raise ScenarioError(
                src,
                "sweep.ramp",
                "must be > 0 s with a rate: a sweep starts and ends at rest, and ramp = 0 asks "
                f"for a jump from rest to {rate:g} rad/s in no time (an infinite acceleration); "
                "the paper's sweeps use ramp = 1.0",
            )
        tol = math.radians(_band(src, "sweep.tolerance_deg", s.get("tolerance_deg", 0.05)))
        return Sweep(kind, axis, (a0, a1), rate=rate, ramp=ramp, tolerance=tol)
    if kind == "dwell":
        angles = s["angles_deg"]
        if not isinstance(angles, list) or len(angles) < 1:
            raise ScenarioError(src, "sweep.angles_deg", "must be a non-empty list of angles")
        ang = tuple(_angle(src, f"sweep.angles_deg[{i}]", a) for i, a in enumerate(angles))
        hold = s.get("hold", 2.0)
        if isinstance(hold, list):
            if len(hold) != len(ang):
                raise ScenarioError(src, "sweep.hold", f"must have {len(ang)} entries")
            holds = tuple(
                _num(src, f"sweep.hold[{i}]", h, lo=0.0, strict_lo=True) for i, h in enumerate(hold)
            )
        else:
            holds = (_num(src, "sweep.hold", hold, lo=0.0, strict_lo=True),) * len(ang)
        mt = s.get("move_time")
        mt = None if mt is None else _num(src, "sweep.move_time", mt, lo=0.0, strict_lo=True)
        tol = math.radians(
            _band(src, "sweep.angle_tolerance_deg", s.get("angle_tolerance_deg", 0.01))
        )
        still = _num(
            src, "sweep.still_tolerance", s.get("still_tolerance", 1e-3), lo=0.0, strict_lo=True
        )
        return Sweep(
            kind, axis, ang, hold=holds, move_time=mt, tolerance=tol, still_tolerance=still
        )
    mean = _angle(src, "sweep.mean_deg", s["mean_deg"])
    amp = math.radians(_num(src, "sweep.amplitude_deg", s["amplitude_deg"], lo=0.0, strict_lo=True))
    f = s.get("frequency_hz")
    f = None if f is None else _num(src, "sweep.frequency_hz", f, lo=0.0, strict_lo=True)
    periods = _int(src, "sweep.periods", s.get("periods", 1), 1)
    tol = math.radians(_band(src, "sweep.tolerance_deg", s.get("tolerance_deg", 0.05)))
    return Sweep(kind, axis, (mean,), amplitude=amp, frequency=f, periods=periods, tolerance=tol)


def _objective(src, o, sweep: Sweep) -> Objective:
    _keys(src, "objective", o, _OBJECTIVE)
    free_time = sweep.duration is None
    time = _num(
        src, "objective.time", o.get("time", 1.0 if free_time else 0.0), lo=0.0, hi=WEIGHT_MAX
    )
    if free_time and time == 0.0:
        raise ScenarioError(
            src,
            "objective.time",
            "must be > 0 when the sweep leaves the duration free (no rate / move_time / frequency)",
        )
    t_ref = o.get("t_ref")
    t_ref = None if t_ref is None else _num(src, "objective.t_ref", t_ref, lo=0.0, hi=FORCE_MAX)
    return Objective(
        time=time,
        effort=_num(src, "objective.effort", o.get("effort", 1e-4), lo=0.0, hi=WEIGHT_MAX),
        effort_kind=_choice(src, "objective.effort_kind", o.get("effort_kind", "tension"), EFFORTS),
        t_ref=t_ref,
        smoothness=_num(
            src, "objective.smoothness", o.get("smoothness", 1e-4), lo=0.0, hi=WEIGHT_MAX
        ),
    )


def _collocation(src, c) -> Collocation:
    _keys(src, "collocation", c, _COLLOCATION)

    def count(key: str, default: int, lo: int) -> int:
        k = _int(src, f"collocation.{key}", c.get(key, default), lo)
        if k > INTERVALS_MAX:
            raise ScenarioError(
                src,
                f"collocation.{key}",
                f"must be <= {INTERVALS_MAX}, got {k} (the NLP grows linearly with the grid)",
            )
        return k

    return Collocation(
        intervals=count("intervals", 100, 2),
        degree=_degree(src, c.get("degree", 3)),
        scheme=_choice(src, "collocation.scheme", c.get("scheme", "radau"), SCHEMES),
        move_intervals=count("move_intervals", 12, 2),
        hold_intervals=count("hold_intervals", 2, 1),
    )


def _degree(src, value) -> int:
    d = _int(src, "collocation.degree", value, 1)
    if d > DEGREE_MAX:
        raise ScenarioError(src, "collocation.degree", f"must be <= {DEGREE_MAX}, got {d}")
    return d


def _limits(src, lim, robot: Robot) -> Limits:
    _keys(src, "limits", lim, _LIMITS)
    n = robot.n_wires
    g = robot.geometry
    tmin = _vec(src, "limits.tension_min", lim.get("tension_min", list(g.tension_min)), n)
    tmax = _vec(src, "limits.tension_max", lim.get("tension_max", list(g.tension_max)), n)
    amin = _vec(src, "limits.actuator_min", lim.get("actuator_min", 0.0), n)
    amax = _vec(src, "limits.actuator_max", lim.get("actuator_max", 400.0), n)
    home = robot.home
    pmin = _vec(src, "limits.position_min", lim.get("position_min", list(home[:3] - 0.2)), 3)
    pmax = _vec(src, "limits.position_max", lim.get("position_max", list(home[:3] + 0.2)), 3)
    att_lo = _vec(src, "limits.attitude_min_deg", lim.get("attitude_min_deg", -89.0), 3)
    att_hi = _vec(src, "limits.attitude_max_deg", lim.get("attitude_max_deg", 89.0), 3)
    for key, v in (
        ("tension_min", tmin),
        ("tension_max", tmax),
        ("actuator_min", amin),
        ("actuator_max", amax),
    ):
        big = np.nonzero(np.abs(v) > FORCE_MAX)[0]
        if big.size:
            raise ScenarioError(
                src, f"limits.{key}", f"must be within +/-{FORCE_MAX:g} N, got {v[big[0]]:g}"
            )
    for name, lo, hi in (
        ("tension", tmin, tmax),
        ("actuator", amin, amax),
        ("position", pmin, pmax),
        ("attitude", att_lo, att_hi),
    ):
        bad = np.nonzero(lo >= hi)[0]
        if bad.size:
            key = {
                "tension": "tension_max",
                "actuator": "actuator_max",
                "position": "position_max",
                "attitude": "attitude_max_deg",
            }[name]
            raise ScenarioError(src, f"limits.{key}", f"must exceed the minimum (entry {bad[0]})")
    if np.any(tmin < 0):
        raise ScenarioError(src, "limits.tension_min", "wires can only pull: must be >= 0")
    for key, att in (("attitude_min_deg", att_lo), ("attitude_max_deg", att_hi)):
        big = np.nonzero(np.abs(att) > 90)[0]
        if big.size:
            raise ScenarioError(
                src, f"limits.{key}", f"Z-Y-X angles: keep within +/-90, got {att[big[0]]:g}"
            )
    margin = _num(src, "limits.tension_margin", lim.get("tension_margin", 0.0), lo=0.0)
    # at rest the actuator force equals the tension (tau = t): the two ranges must overlap
    for key, value, bound, what in (
        ("actuator_max", amax, tmin + margin, "above tension_min + tension_margin"),
        ("actuator_min", -amin, -(tmax - margin), "below tension_max - tension_margin"),
    ):
        i = np.nonzero(value <= bound)[0]
        if i.size:
            k = int(i[0])
            raise ScenarioError(
                src,
                f"limits.{key}",
                f"entry {k} is {abs(value[k]):g} N, not {what} = {abs(bound[k]):g} N: at rest the "
                "actuator force equals the tension, so the wire could not be held still",
            )
    names = ("x", "y", "z")
    for k in range(3):
        h = float(home[k])
        if not pmin[k] <= h <= pmax[k]:
            key = "position_min" if h < pmin[k] else "position_max"
            raise ScenarioError(
                src,
                f"limits.{key}",
                f"the box [{pmin[k]:g}, {pmax[k]:g}] m in {names[k]} excludes the home position "
                f"{h:g} m (home.position of {robot.geometry.source}): every plan starts and ends "
                "there",
            )
    return Limits(
        tension_min=tmin,
        tension_max=tmax,
        actuator_min=amin,
        actuator_max=amax,
        wire_speed_max=_num(
            src, "limits.wire_speed_max", lim.get("wire_speed_max", 2.0), lo=0.0, strict_lo=True
        ),
        position_min=pmin,
        position_max=pmax,
        attitude_min=np.radians(att_lo),
        attitude_max=np.radians(att_hi),
        tension_margin=margin,
        clearance_min=(
            None
            if "clearance_min" not in lim
            else _num(src, "limits.clearance_min", lim["clearance_min"], lo=0.0, hi=1.0)
        ),
        min_frequency_hz=(
            None
            if "min_frequency_hz" not in lim
            else _num(
                src,
                "limits.min_frequency_hz",
                lim["min_frequency_hz"],
                lo=0.0,
                hi=MIN_FREQUENCY_MAX,
                strict_lo=True,
            )
        ),
    )


def _solver(src, s) -> SolverOptions:
    _keys(src, "solver", s, _SOLVER)
    opts = s.get("options", {})
    if not isinstance(opts, dict):
        raise ScenarioError(src, "solver.options", "must be a table of plugin options")
    verbose = s.get("verbose", False)
    if not isinstance(verbose, bool):
        raise ScenarioError(src, "solver.verbose", "must be true or false")
    name = _choice(src, "solver.name", s.get("name", "ipopt"), SOLVERS)
    for key, value in opts.items():
        _check_plugin_option(src, name, key, value)
    return SolverOptions(
        name=name,
        max_iter=_max_iter(src, s.get("max_iter", 1000)),
        tol=_num(src, "solver.tol", s.get("tol", 1e-8), lo=0.0, hi=TOL_MAX, strict_lo=True),
        verbose=verbose,
        options=dict(opts),
        max_time=_num(
            src,
            "solver.max_time_s",
            s.get("max_time_s", MAX_TIME_DEFAULT),
            lo=0.0,
            hi=MAX_TIME_MAX,
            strict_lo=True,
        ),
    )


def _max_iter(src, value) -> int:
    """solver.max_iter: 1 .. ITER_MAX (IPOPT reads it as a C int)."""
    k = _int(src, "solver.max_iter", value, 1)
    if k > ITER_MAX:
        raise ScenarioError(
            src, "solver.max_iter", f"must be <= {ITER_MAX}, got {k} (max_time_s bounds a solve)"
        )
    return k


def _probe_nlp(name: str) -> tuple[dict, dict]:
    """A tiny NLP with the stage structure the plugin needs, and the plugin's base options."""
    x0, u0, x1 = ca.SX.sym("x0"), ca.SX.sym("u0"), ca.SX.sym("x1")
    nlp = {"x": ca.vertcat(x0, u0, x1), "f": (x1 - 1) ** 2 + u0**2 + x0**2, "g": x1 - x0 - u0}
    base = {"print_time": False, "error_on_fail": False}
    if name == "fatrop":
        base.update(
            structure_detection="manual", N=1, nx=[1, 1], nu=[1, 0], ng=[0, 0], equality=[True]
        )
        base["expand"] = True
    return nlp, base


def _check_plugin_option(src, name: str, key: str, value: Any) -> None:
    """Ask the plugin itself whether it accepts ``key = value`` (on a three-variable NLP).

    Unknown options, values of the wrong type or range, and (IPOPT) a linear solver that is not
    installed are named here, at load, instead of failing the plan. Options naming files are
    not probed (the probe would write them); the planner reports them when it solves.
    """
    field = f"solver.options.{key}"
    if isinstance(value, dict | list) or not isinstance(value, str | int | float | bool):
        raise ScenarioError(src, field, f"must be a string, number or boolean, got {value!r}")
    if "file" in key:
        return
    plugin = {"print_level": 0} | ({"sb": "yes"} if name == "ipopt" else {})
    plugin[key] = value
    nlp, opts = _probe_nlp(name)
    opts[name] = plugin
    try:
        solver = ca.nlpsol("probe", name, nlp, opts)
        solver(x0=0.0, lbg=0.0, ubg=0.0)
    except RuntimeError as exc:
        lines = [ln for ln in str(exc).splitlines() if ln.strip()]
        why = lines[-1].split(": ", 1)[-1] if lines else "rejected"
        raise ScenarioError(src, field, f"{name} rejects {key} = {value!r} ({why})") from None
    if solver.stats().get("return_status") == "Invalid_Option":
        raise ScenarioError(
            src,
            field,
            f"{name} cannot use {key} = {value!r} (Invalid_Option: e.g. a linear solver that this "
            "IPOPT build does not have; mumps is always there)",
        )
