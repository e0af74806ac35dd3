"""Wrench-feasible orientation workspace at the home position.

A pose is *feasible* when the structure matrix has full rank 6 and tensions within the limits
balance gravity plus the aerodynamic wrench at the given wind speed (:mod:`wdpss_opt.tension`).
Rank matters on its own: at exactly +/-90 degrees of roll, pitch or yaw A loses rank (5, 3, 4)
and the wires can no longer resist every disturbance, even where gravity alone happens to lie in
the range of A, so those poses are not feasible and the ranges are open intervals.

:func:`analyse` computes single-axis sweeps (roll, pitch, yaw from -90 to +90 degrees, the other
two angles zero) and 2-D maps (pitch x yaw, pitch x roll), each pose with its status, margin (N,
distance of the nearest tension to its limits, negative outside, see
:class:`~wdpss_opt.tension.TensionResult`) and the condition number of A; the end of each
single-axis range is located by bisection between the grid points and its cause named.
With ``clearance`` (m) a pose must also keep every wire-wire, wire-shape and shape-wall
clearance (:meth:`Robot.clearances <wdpss_opt.model.Robot.clearances>`) at least that large; a
range that ends on interference names the pair.
Angles are degrees in the result (it is read by people), radians inside.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field

import numpy as np

from . import loads
from .errors import InputError
from .tension import default_solver, distribute_many, make_spec, pose_data

AXES = {"roll": 3, "pitch": 4, "yaw": 5}
MAPS = (("pitch", "yaw"), ("pitch", "roll"))
RANK_TOL = 1e-10
"""A has full rank when its smallest singular value exceeds RANK_TOL times its largest."""


@dataclass(frozen=True)
class RangeEnd:
    """One end of a single-axis range: the open bound (deg) and why the range stops there."""

    angle_deg: float
    reason: str


@dataclass(frozen=True)
class AxisRange:
    """The feasible range along one attitude axis: arrays indexed by the angle swept (not to be
    confused with :class:`wdpss_opt.scenario.Sweep`, the motion a planner plans)."""

    axis: str
    angles_deg: np.ndarray
    feasible: np.ndarray
    status: np.ndarray
    margin: np.ndarray
    cond: np.ndarray
    tensions: np.ndarray
    lower: RangeEnd | None  # None: the home attitude itself is not feasible
    upper: RangeEnd | None
    clearance: np.ndarray | None = None  # (n,) smallest clearance, m (with clearance checks)
    interference: np.ndarray | None = None  # (n,) tensions feasible, clearance too small

    @property
    def range_deg(self) -> tuple[float, float] | None:
        """Open interval (lo, hi) of feasible angles around 0, or None if 0 is not feasible."""
        if self.lower is None or self.upper is None:
            return None
        return (self.lower.angle_deg, self.upper.angle_deg)


@dataclass(frozen=True)
class Map2D:
    """2-D map: arrays (n1, n2) over ``angles1_deg`` (first axis) x ``angles2_deg``."""

    axes: tuple[str, str]
    angles1_deg: np.ndarray
    angles2_deg: np.ndarray
    feasible: np.ndarray
    margin: np.ndarray
    cond: np.ndarray
    interference: np.ndarray | None = None  # tensions feasible, clearance too small

    @property
    def feasible_fraction(self) -> float:
        return float(np.mean(self.feasible))


@dataclass(frozen=True)
class WorkspaceResult:
    """Everything :func:`analyse` computed for one rig, tension limits and wind speed."""

    problem: str
    wind_speed: float
    t_min: np.ndarray
    t_max: np.ndarray
    home: np.ndarray
    sweeps: dict[str, AxisRange]
    maps: dict[str, Map2D] = field(default_factory=dict)
    clearance_min: float | None = None  # m, when interference was checked

    def ranges(self) -> dict[str, tuple[float, float] | None]:
        """Feasible single-axis ranges (deg, open intervals) by axis name."""
        return {k: s.range_deg for k, s in self.sweeps.items()}

    def summary(self) -> str:
        """Human-readable table of the ranges, their ends and the map coverage."""
        lim = f"[{self.t_min.min():g}, {self.t_max.max():g}] N"
        lines = [f"{self.problem}: wind {self.wind_speed:g} m/s, tension limits {lim}"]
        if self.clearance_min is not None:
            lines[0] += f", clearance >= {1e3 * self.clearance_min:g} mm"
        for name, s in self.sweeps.items():
            if s.range_deg is None:
                lines.append(f"  {name:<5}  no feasible pose at attitude 0")
                continue
            lo, hi = s.lower, s.upper
            lines.append(
                f"  {name:<5}  ({lo.angle_deg:+.2f}, {hi.angle_deg:+.2f}) deg   "
                f"min margin on the grid inside {np.min(s.margin[s.feasible]):.2f} N"
            )
            lines.append(f"         lower end: {lo.reason}")
            lines.append(f"         upper end: {hi.reason}")
        for m in self.maps.values():
            lines.append(
                f"  map {m.axes[0]} x {m.axes[1]}: {100 * m.feasible_fraction:.1f} % "
                f"of {m.feasible.size} poses feasible"
                + (
                    f", {100 * np.mean(m.interference):.1f} % lost to interference"
                    if m.interference is not None
                    else ""
                )
            )
        return "\n".join(lines)


def _cond(A: np.ndarray) -> np.ndarray:
    s = np.linalg.svd(A, compute_uv=False)
    full = s[:, -1] > RANK_TOL * s[:, 0]
    return np.where(full, s[:, 0] / np.where(full, s[:, -1], 1.0), np.inf)


class _Evaluator:
    """Feasibility of batches of poses for one rig, limits and wind (tension solves batched)."""

    def __init__(self, robot, wind_speed, aero, t_min, t_max, progress, clearance=None):
        self.robot = robot
        self.clearance = clearance
        self.V = float(wind_speed)
        self.aero = aero
        self.t_min, self.t_max = t_min, t_max
        self.progress = progress
        self.solver = default_solver(robot)

    def __call__(self, P: np.ndarray, desc: str = "", chunk: int = 400):
        N = P.shape[0]
        keys = ("feasible", "status", "margin", "cond", "tensions", "clearance", "interference")
        out = {k: [] for k in keys}
        bar = None
        if self.progress:
            from tqdm import tqdm

            bar = tqdm(total=N, desc=desc, unit="pose", leave=False)
        for s in range(0, N, chunk):
            Pc = P[s : s + chunk]
            A, _ = pose_data(self.robot, Pc)
            w = loads.aero_wrench(Pc, self.V, self.aero)
            b = distribute_many(
                self.robot, Pc, w, solver=self.solver, t_min=self.t_min, t_max=self.t_max, A=A
            )
            cond = _cond(A)
            ok = b.ok & np.isfinite(cond)
            if self.clearance is not None:
                c = self.robot.clearances(Pc, minimum_only=True).minimum
                clear = c >= self.clearance
                out["clearance"].append(c)
                out["interference"].append(ok & ~clear)
                ok = ok & clear
            out["feasible"].append(ok)
            out["status"].append(b.status)
            out["margin"].append(b.margin)
            out["cond"].append(cond)
            out["tensions"].append(b.tensions)
            if bar is not None:
                bar.update(len(Pc))
        if bar is not None:
            bar.close()
        return {k: np.concatenate(v) if v else None for k, v in out.items()}


def _pose(home, axis_values: dict[str, float]) -> np.ndarray:
    X = home.copy()
    for name, v in axis_values.items():
        X[AXES[name]] = v
    return X


def _end_reason(ev: _Evaluator, spec, X_in: np.ndarray, X_out: np.ndarray, angle: float) -> str:
    """Why the range stops between a feasible X_in and a non-feasible X_out (both very close)."""
    r_out = ev(X_out[None])
    r_in = ev(X_in[None])
    if r_out["interference"] is not None and r_out["interference"][0]:
        c = ev.robot.clearances(X_out)
        return (
            f"interference: {c.closest} clearance {1e3 * c.minimum:.4f} mm "
            f"< {1e3 * ev.clearance:g} mm beyond it (tensions still feasible)"
        )
    if not np.isfinite(r_out["cond"][0]):
        A, _ = pose_data(ev.robot, X_out)
        rank = int(np.linalg.matrix_rank(A, tol=RANK_TOL * np.linalg.norm(A, 2)))
        return f"A loses rank (rank {rank}) at exactly {angle:+.4g} deg"
    t = r_in["tensions"][0]
    names = ev.robot.geometry.wire_names
    lo = np.isclose(t, spec.t_min, atol=1e-6)
    hi = np.isclose(t, spec.t_max, atol=1e-6)
    parts = [f"wire {names[i]} at t_max" for i in np.nonzero(hi)[0]]
    parts += [f"wire {names[i]} at t_min" for i in np.nonzero(lo)[0]]
    what = ", ".join(parts) if parts else "tension limits"
    return (
        f"{what}; beyond it infeasible (margin {r_out['margin'][0]:.3g} N), "
        f"cond(A) {r_in['cond'][0]:.3g} at the end"
    )


def _bisect(ev: _Evaluator, home, axis: str, a: float, b: float, tol_deg: float):
    """Boundary between feasible angle a and non-feasible angle b (rad)."""
    while abs(b - a) > np.deg2rad(tol_deg):
        m = 0.5 * (a + b)
        ok = ev(_pose(home, {axis: m})[None])["feasible"][0]
        a, b = (m, b) if ok else (a, m)
    return a, b


def _sweep(ev: _Evaluator, spec, home, axis: str, n: int, tol_deg: float) -> AxisRange:
    ang = np.linspace(-np.pi / 2, np.pi / 2, n)
    P = np.tile(home, (n, 1))
    P[:, AXES[axis]] = ang
    r = ev(P, desc=f"{axis} sweep")
    i0 = int(np.argmin(np.abs(ang)))
    ends: list[RangeEnd | None] = [None, None]
    if r["feasible"][i0]:
        for side, step in ((0, -1), (1, 1)):
            i = i0
            while 0 <= i + step < n and r["feasible"][i + step]:
                i += step
            if 0 <= i + step < n:
                a, b = _bisect(ev, home, axis, ang[i], ang[i + step], tol_deg)
            else:  # feasible up to the grid end (+/-90 deg): look just beyond it
                a, b = ang[i], ang[i]
            bound = np.rad2deg(b)
            reason = _end_reason(ev, spec, _pose(home, {axis: a}), _pose(home, {axis: b}), bound)
            ends[side] = RangeEnd(float(bound), reason)
    return AxisRange(
        axis,
        np.rad2deg(ang),
        r["feasible"],
        r["status"],
        r["margin"],
        r["cond"],
        r["tensions"],
        ends[0],
        ends[1],
        r["clearance"],
        r["interference"],
    )


def _map(ev: _Evaluator, home, axes: tuple[str, str], n: int) -> Map2D:
    ang = np.linspace(-np.pi / 2, np.pi / 2, n)
    G1, G2 = np.meshgrid(ang, ang, indexing="ij")
    P = np.tile(home, (G1.size, 1))
    P[:, AXES[axes[0]]] = G1.ravel()
    P[:, AXES[axes[1]]] = G2.ravel()
    r = ev(P, desc=f"{axes[0]} x {axes[1]} map")
    shape = G1.shape
    return Map2D(
        axes,
        np.rad2deg(ang),
        np.rad2deg(ang),
        r["feasible"].reshape(shape),
        r["margin"].reshape(shape),
        r["cond"].reshape(shape),
        None if r["interference"] is None else r["interference"].reshape(shape),
    )


MAX_POINTS = 100_001
"""Most angles per single-axis sweep (and, 2001, per map axis: 4 million poses)."""


def _count(name: str, value, lo: int, hi: int) -> int:
    """An integer option within [lo, hi] (an integral float is accepted, 3.7 is not)."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InputError(f"{name}: expected an integer, got {value!r}")
    if not (np.isfinite(value) and float(value) == int(value)):
        raise InputError(f"{name}: expected an integer, got {value!r}")
    k = int(value)
    if not lo <= k <= hi:
        raise InputError(f"{name}: must be within [{lo}, {hi}], got {k}")
    return k


def _number(name: str, value, lo: float, hi: float) -> float:
    """A real option within [lo, hi]."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InputError(f"{name}: expected a number, got {value!r}")
    v = float(value)
    if not lo <= v <= hi:
        raise InputError(f"{name}: must be within [{lo:g}, {hi:g}], got {value!r}")
    return v


def analyse(
    robot,
    wind_speed: float = 0.0,
    aero=None,
    *,
    t_min=None,
    t_max=None,
    sweep_points: int = 181,
    map_points: int = 61,
    maps: bool = True,
    tol_deg: float = 1e-4,
    progress: bool | None = None,
    clearance: float | None = None,
) -> WorkspaceResult:
    """Wrench-feasible orientation workspace of ``robot`` at its home position.

    Args:
        wind_speed: m/s along +x; the aerodynamic wrench comes from ``aero`` (default: the
            shipped F-15 model). 0 = wind off.
        t_min, t_max: tension limits (N, scalar or per wire); default: the geometry's.
        sweep_points: angles per single-axis sweep over [-90, 90] deg (181 = 1 deg step).
        map_points: angles per axis of the 2-D maps (61 = 3 deg step).
        tol_deg: precision of the range ends (bisection).
        progress: tqdm bar (default: when stderr is a terminal).
        clearance: m; also require every clearance (wire-wire, wire-shape, shape-wall) to be at
            least this (None: tensions only). ``robot.geometry.interference.clearance_min`` is
            the rig's own value.
    """
    sweep_points = _count("sweep_points", sweep_points, 3, MAX_POINTS)
    map_points = _count("map_points", map_points, 2, 2001)
    wind_speed = _number("wind_speed", wind_speed, 0.0, loads.MAX_WIND)
    tol_deg = _number("tol_deg", tol_deg, 1e-9, 90.0)
    if clearance is not None:
        clearance = _number("clearance", clearance, 0.0, 1.0)
    if progress is None:
        progress = sys.stderr.isatty()
    spec = make_spec(robot, t_min=t_min, t_max=t_max)
    ev = _Evaluator(robot, wind_speed, aero, spec.t_min, spec.t_max, progress, clearance)
    home = robot.home
    sweeps = {a: _sweep(ev, spec, home, a, int(sweep_points), tol_deg) for a in AXES}
    mp = {f"{a} x {b}": _map(ev, home, (a, b), int(map_points)) for a, b in MAPS} if maps else {}
    return WorkspaceResult(
        robot.geometry.name, float(wind_speed), spec.t_min, spec.t_max, home, sweeps, mp, clearance
    )


# --------------------------------------------------------------------------- plots
def _title(result: WorkspaceResult) -> str:
    clear = (
        "" if result.clearance_min is None else f", clearance >= {1e3 * result.clearance_min:g} mm"
    )
    return (
        f"{result.problem}: wind {result.wind_speed:g} m/s, tension limits "
        f"[{result.t_min.min():g}, {result.t_max.max():g}] N{clear}"
    )


def _draw_sweeps(axs, result: WorkspaceResult, wire_names=None) -> None:
    for ax, (name, s) in zip(axs, result.sweeps.items(), strict=True):
        t = np.where(s.feasible[:, None], s.tensions, np.nan)
        for i in range(t.shape[1]):
            label = wire_names[i] if wire_names else f"wire {i + 1}"
            ax.plot(s.angles_deg, t[:, i], lw=1.2, label=label)
        ax.axhline(result.t_min.min(), color="k", ls="--", lw=1)
        ax.axhline(result.t_max.max(), color="k", ls="--", lw=1)
        blocked = s.interference if s.interference is not None else np.zeros_like(s.feasible)
        for where, color, label in (
            (~s.feasible & ~blocked, "red", "tensions infeasible"),
            (blocked, "orange", "interference"),
        ):
            if where.any():
                ax.fill_between(
                    s.angles_deg,
                    0,
                    1,
                    where=where,
                    color=color,
                    alpha=0.2,
                    transform=ax.get_xaxis_transform(),
                    step="mid",
                    label=label,
                )
        rng = s.range_deg
        ax.set_title(
            f"{name}: "
            + ("no feasible pose" if rng is None else f"({rng[0]:+.2f}, {rng[1]:+.2f}) deg")
        )
        ax.set_xlabel(f"{name} (deg)")
        ax.set_xlim(-90, 90)
        ax.grid(alpha=0.3)
    axs[0].set_ylabel("tension (N), limits dashed")
    axs[-1].legend(fontsize=7, loc="center right")


def _draw_maps(fig, axs, result: WorkspaceResult) -> None:
    from matplotlib.colors import ListedColormap

    ms = list(result.maps.values())
    vmax = max(float(np.max(m.margin[m.feasible], initial=1.0)) for m in ms)
    for ax, m in zip(axs, ms, strict=True):
        M = np.ma.masked_where(~m.feasible, m.margin)
        ax.set_facecolor("0.75")
        pc = ax.pcolormesh(
            m.angles2_deg, m.angles1_deg, M, shading="nearest", cmap="viridis", vmin=0.0, vmax=vmax
        )
        if m.interference is not None and m.interference.any():
            ax.pcolormesh(
                m.angles2_deg,
                m.angles1_deg,
                np.ma.masked_where(~m.interference, np.ones_like(m.margin)),
                shading="nearest",
                cmap=ListedColormap(["orange"]),
                vmin=0,
                vmax=1,
            )
        finite = np.where(np.isfinite(m.margin), m.margin, -1.0)
        if (finite > 0).any() and (finite <= 0).any():
            ax.contour(m.angles2_deg, m.angles1_deg, finite, levels=[0.0], colors="k", linewidths=1)
        ax.set_xlabel(f"{m.axes[1]} (deg)")
        ax.set_ylabel(f"{m.axes[0]} (deg)")
        blocked = "" if m.interference is None else ", orange: interference"
        ax.set_title(
            f"{m.axes[0]} x {m.axes[1]}: {100 * m.feasible_fraction:.1f} % feasible "
            f"(grey: tensions{blocked})",
            fontsize=10,
        )
        fig.colorbar(pc, ax=ax, label="tension margin (N)")


def _figure(path, build, figsize) -> None:
    from .plots import blank, save

    fig = blank(figsize=figsize)
    build(fig)
    save(fig, path, dpi=100)


def plot_sweeps(result: WorkspaceResult, path, wire_names=None) -> None:
    """Tensions against angle for the three sweeps, limits dashed, infeasible angles shaded."""

    def build(fig):
        axs = fig.subplots(1, 3, sharey=True)
        _draw_sweeps(axs, result, wire_names)
        fig.suptitle(_title(result))

    _figure(path, build, (15, 4.6))


def plot_maps(result: WorkspaceResult, path) -> None:
    """Feasibility maps with the margin as colour (grey: not feasible, black line: margin 0)."""

    def build(fig):
        axs = fig.subplots(1, len(result.maps), squeeze=False)[0]
        _draw_maps(fig, axs, result)
        fig.suptitle(_title(result))

    _figure(path, build, (6.5 * len(result.maps), 5.2))


def plot(result: WorkspaceResult, path) -> None:
    """Sweeps (top row) and maps (bottom row) in one figure file."""

    def build(fig):
        if not result.maps:
            _draw_sweeps(fig.subplots(1, 3, sharey=True), result)
        else:
            top, bottom = fig.subfigures(2, 1, height_ratios=[1.0, 1.15])
            _draw_sweeps(top.subplots(1, 3, sharey=True), result)
            _draw_maps(bottom, bottom.subplots(1, len(result.maps), squeeze=False)[0], result)
        fig.suptitle(_title(result))

    _figure(path, build, (15, 10.5) if result.maps else (15, 4.6))
