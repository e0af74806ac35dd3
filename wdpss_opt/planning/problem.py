"""From a scenario to phases: the shape of the NLP and the numbers that fill its bounds.

A sweep becomes a list of phases on one time grid. Each phase has ``K`` collocation intervals and a
duration that is fixed (a parameter of the NLP) or free (a variable, minimised). Phase kinds:

* ``move``: no attitude reference (continuous minimum-time sweep, dwell moves);
* ``track``: the swept angle stays within ``tolerance`` of a reference of normalised time (a
  continuous sweep at a prescribed rate, an oscillation);
* ``hold``: the pose is still (``|Xd| <= still_tolerance``) at a dwell angle.

The *shape* (what forces a rebuild of the NLP) is the tuple of phases' (kind, K, free), the
collocation degree and scheme, whether wind is on, periodicity, the effort kind, the constrained
clearance rows and whether the lowest-frequency rows are in (:mod:`.frequency`); everything else
(durations, angles, limits, wind speed, weights) is data, so one built NLP serves many sweeps.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np

from ..errors import InputError
from ..scenario import AXES, INTERVALS_MAX, Scenario, check_grid, ramp_profile
from .frequency import needs_rows


@dataclasses.dataclass(frozen=True)
class Phase:
    """One phase of the sweep (angles in rad, times in s)."""

    kind: str  # "move" | "track" | "hold"
    K: int
    duration: float | None  # None: free (minimised through objective.time)
    start: float  # swept angle at the phase start
    end: float  # swept angle at the phase end
    reference: Callable[[np.ndarray], np.ndarray] | None = None  # of normalised time s in [0, 1]
    tolerance: float = 0.0
    still: float = 0.0

    @property
    def free(self) -> bool:
        return self.duration is None


@dataclasses.dataclass(frozen=True)
class Layout:
    """The NLP's shape key plus the phases that fill it."""

    phases: tuple[Phase, ...]
    degree: int
    scheme: str
    wind: bool
    periodic: bool
    effort_kind: str
    aero_data: str | None = None  # aero coefficient file (None: shipped data), when wind is on
    # rows of the robot's clearance function constrained at every check point (those that can
    # come near the limit along the sweep, see clearance_rows); () without limits.clearance_min
    clearance: tuple[int, ...] = ()
    # whether the lowest-frequency rows (limits.min_frequency_hz) are in the NLP: False without
    # the limit or when the screen finds the swept range far above it (frequency.needs_rows)
    frequency: bool = False

    @property
    def key(self) -> tuple:
        return (
            tuple((p.kind, p.K, p.free) for p in self.phases),
            self.degree,
            self.scheme,
            self.wind,
            self.periodic,
            self.effort_kind,
            self.aero_data if self.wind else None,
            self.clearance,
            self.frequency,
        )

    @property
    def K(self) -> int:
        return sum(p.K for p in self.phases)


def layout(sc: Scenario, intervals: int | None = None) -> Layout:
    """Phases of the scenario's sweep (``intervals`` overrides the collocation setting)."""
    sw, col = sc.sweep, sc.collocation
    K = intervals or col.intervals
    if sw.kind == "continuous":
        a0, a1 = sw.angles
        if sw.rate is None:
            phases = (Phase("move", K, None, a0, a1),)
        else:
            T = sw.duration

            def ref(s, a0=a0, a1=a1, T=T, ramp=sw.ramp):
                return ramp_profile(np.asarray(s) * T, a0, a1, T, ramp)

            phases = (Phase("track", K, T, a0, a1, ref, sw.tolerance),)
        periodic = False
    elif sw.kind == "oscillation":
        mean, amp, P = sw.angles[0], sw.amplitude, sw.periods

        def ref(s, mean=mean, amp=amp, P=P):
            return mean + amp * np.sin(2 * math.pi * P * np.asarray(s))

        phases = (Phase("track", K, sw.duration, mean, mean, ref, sw.tolerance),)
        periodic = True
    else:
        phases = []
        Km, Kh = col.move_intervals, col.hold_intervals
        for i, (a, hold) in enumerate(zip(sw.angles, sw.hold, strict=True)):
            if i > 0:
                phases.append(Phase("move", Km, sw.move_time, sw.angles[i - 1], a))
            phases.append(Phase("hold", Kh, hold, a, a, None, sw.tolerance, sw.still_tolerance))
        phases = tuple(phases)
        periodic = False
    if intervals is not None:  # the loader checked the file's own grid for what needs no plan
        check_grid(sc.source, sw, dataclasses.replace(col, intervals=K), True, coarse=False)
    aero = None if sc.aero_data is None else str(sc.aero_data)
    return Layout(
        phases,
        col.degree,
        col.scheme,
        sc.wind_speed > 0,
        periodic,
        sc.objective.effort_kind,
        aero,
        clearance_rows(sc, phases),
        needs_rows(sc, phases, SCREEN_POINTS),
    )


def check_intervals(intervals: int | None) -> int | None:
    """An ``intervals`` argument (None: the scenario's): an integer 2 .. INTERVALS_MAX."""
    if intervals is None:
        return None
    ok = isinstance(intervals, int) and not isinstance(intervals, bool)
    if not ok or not 2 <= intervals <= INTERVALS_MAX:
        raise InputError(f"intervals: must be an integer 2 .. {INTERVALS_MAX}, got {intervals!r}")
    return intervals


def check_steps(sc: Scenario, intervals: int | None = None) -> None:
    """ScenarioError when the grid the planner would use (``intervals`` or the file's) has steps
    longer than STEP_MAX or ramps shorter than RAMP_INTERVALS_MIN steps, naming the intervals
    that would do (:func:`wdpss_opt.scenario.check_grid`). Called before any NLP is built;
    :func:`layout` itself stays usable on any grid (the derivative tests use 3 intervals)."""
    col = sc.collocation
    if intervals is not None:
        col = dataclasses.replace(col, intervals=check_intervals(intervals))
    check_grid(sc.source, sc.sweep, col, intervals is not None)


#: Elementary clearances farther than this (m) above ``clearance_min`` everywhere along the
#: swept reference at the home position are not rows of the NLP (the exact check after the solve
#: still covers them): the planner moves the model by millimetres to centimetres off it.
CLEARANCE_SCREEN = 0.10
#: Poses along the swept range on which the screen evaluates the clearances (fixed, so that the
#: mapped CasADi function is built once per robot, not once per scenario).
SCREEN_POINTS = 121


def clearance_rows(sc: Scenario, phases) -> tuple[int, ...]:
    """Rows of ``robot.clearance_function()`` within CLEARANCE_SCREEN of the limit somewhere on
    the sweep's angle range (home position, other angles as at home); () without a limit."""
    cmin = sc.limits.clearance_min
    if cmin is None:
        return ()
    fn = sc.robot.clearance_function()
    if not fn.labels:
        return ()
    lo = min(min(p.start, p.end) for p in phases)
    hi = max(max(p.start, p.end) for p in phases)
    if sc.sweep.kind == "oscillation":
        lo, hi = sc.sweep.angles[0] - sc.sweep.amplitude, sc.sweep.angles[0] + sc.sweep.amplitude
    X = np.tile(sc.robot.home, (SCREEN_POINTS, 1))
    X[:, AXES[sc.sweep.axis]] = np.linspace(lo, hi, SCREEN_POINTS)
    mapped = sc.robot.derived(
        ("clearance_screen", SCREEN_POINTS), lambda: fn.function.map(SCREEN_POINTS)
    )
    c = np.asarray(mapped(X.T))  # (rows, poses)
    return tuple(int(i) for i in np.nonzero(c.min(axis=1) < cmin + CLEARANCE_SCREEN)[0])


def cruise(sw) -> bool | None:
    """Whether a continuous sweep with a rate reaches its cruise rate (None: no prescribed
    rate). The ramps take ``min(ramp, T / 2)`` s each (:func:`~wdpss_opt.scenario.ramp_profile`):
    when ``|delta| / rate < ramp`` they meet, the profile is ramp-ramp and its peak rate
    ``2 |delta| / T`` stays below ``rate``."""
    if sw.kind != "continuous" or sw.rate is None:
        return None
    return abs(sw.angles[1] - sw.angles[0]) / sw.rate >= sw.ramp


def rest_angles(lay: Layout) -> list[tuple[float, str]]:
    """Swept angles at which the plan is at rest, with a description (for the static check)."""
    if lay.periodic:
        return []
    out = [(lay.phases[0].start, "start of the sweep"), (lay.phases[-1].end, "end of the sweep")]
    out += [
        (p.start, f"hold {i + 1}") for i, p in enumerate(q for q in lay.phases if q.kind == "hold")
    ]
    return out


def guess_angle(lay: Layout, T_phase: list[float], s_global: np.ndarray) -> tuple[np.ndarray, ...]:
    """Initial guess of the swept angle and its rates at times t (s): a smooth interpolation.

    ``s_global`` are times in seconds from the sweep's start; phases take ``T_phase`` s each.
    Returns (angle, rate, acceleration) by finite differences of a C2 profile.
    """
    edges = np.concatenate([[0.0], np.cumsum(T_phase)])

    def angle(t):
        t = np.asarray(t, dtype=float)
        idx = np.clip(np.searchsorted(edges, t, side="right") - 1, 0, len(lay.phases) - 1)
        out = np.empty_like(t)
        for i, p in enumerate(lay.phases):
            m = idx == i
            s = (t[m] - edges[i]) / T_phase[i]
            if p.reference is not None:
                out[m] = p.reference(s)
            else:
                out[m] = ramp_profile(s, p.start, p.end, 1.0, 0.5)
        return out

    eps = 1e-4
    a = angle(s_global)
    ad = (angle(s_global + eps) - angle(s_global - eps)) / (2 * eps)
    add = (angle(s_global + eps) - 2 * a + angle(s_global - eps)) / eps**2
    return a, ad, add


def guess_duration(p: Phase, rate: float = 0.25) -> float:
    """Duration of a free phase for the initial guess (s): the move at ``rate`` rad/s."""
    if p.duration is not None:
        return p.duration
    if p.reference is not None:  # free-frequency oscillation: one period of about 1 s
        return 1.0
    return max(abs(p.end - p.start) / rate + 0.5, 0.5)
