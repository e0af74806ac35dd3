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

With ``fault_tolerant=True`` the rig must also survive any single wire break
(:func:`single_breaks`; ``fault_tolerant=[3, 7]``: the loss of wire 3 and, separately, of
wire 7): a pose *survives the loss of wire i* when the structure matrix without column i has
rank 6 (the same :data:`RANK_TOL` rule) and tensions of the remaining wires within their limits
balance the same wrench; the *fault-tolerant workspace* is the set of poses the intact rig
holds that survive each of those losses. The broken wire is modelled as limits [0, 0] on the
intact rig (not as a 7-column matrix): one structure-matrix evaluation per pose serves all n
breaks, the batched exact polygon solver still applies (it needs 8 columns), and the QP over
the other tensions is unchanged (the broken wire's term of the objective is constant); the
rank test is done on the matrix without column i explicitly. Poses where the one-dimensional
null space of the 7-column matrix proves the limits cannot be met (by more than
:data:`SCREEN_TOL`) are not sent to the solver; every pose reported as surviving has tensions
certified by :func:`~wdpss_opt.tension.distribute_many`.

``executor`` (any :class:`concurrent.futures.Executor`, e.g. a process pool or Dask's
``client.get_executor()``) spreads the 2-D maps over workers in chunks of poses; the robot travels
as its geometry (it pickles so) and the results equal the serial ones exactly (same chunks).
Angles are degrees in the result (it is read by people), radians inside.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from concurrent.futures import Executor
from dataclasses import dataclass, field

import numpy as np

from . import loads
from .errors import InputError
from .model.arrays import real_array
from .tension import default_solver, distribute_many, make_spec, pose_data

AXES = {"roll": 3, "pitch": 4, "yaw": 5}
MAPS = (("pitch", "yaw"), ("pitch", "roll"))
RANK_TOL = 1e-10
"""A has full rank when its smallest singular value exceeds RANK_TOL times its largest."""
SCREEN_TOL = 1e-6
"""N: a break is sent to the tension solver unless the limits are missed by more than this."""
CHUNK = 400
"""Poses per batched tension solve (and per task given to an executor)."""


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
    survives: np.ndarray | None = None  # (n, wires) survives that wire's loss (fault_tolerant)
    intact: np.ndarray | None = None  # (n,) the intact rig holds it (fault_tolerant)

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
    survives: np.ndarray | None = None  # (n1, n2, wires) survives that wire's loss
    intact: np.ndarray | None = None  # (n1, n2) the intact rig holds it (fault_tolerant)

    @property
    def feasible_fraction(self) -> float:
        return float(np.mean(self.feasible))

    @property
    def survivable(self) -> np.ndarray | None:
        """(n1, n2) number of single-wire losses each pose survives (0..n), or None."""
        return None if self.survives is None else self.survives.sum(axis=-1)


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
    fault_wires: tuple[int, ...] = ()  # 1-based: feasible = intact and surviving each loss
    wire_names: tuple[str, ...] = ()

    @property
    def fault_tolerant(self) -> bool:
        """True when feasibility includes surviving single wire breaks."""
        return bool(self.fault_wires)

    def ranges(self) -> dict[str, tuple[float, float] | None]:
        """Feasible single-axis ranges (deg, open intervals) by axis name."""
        return {k: s.range_deg for k, s in self.sweeps.items()}

    def summary(self) -> str:
        """Human-readable table of the ranges, their ends and the map coverage."""
        lim = f"[{self.t_min.min():g}, {self.t_max.max():g}] N"
        lines = [f"{self.problem}: wind {self.wind_speed:g} m/s, tension limits {lim}"]
        if self.clearance_min is not None:
            lines[0] += f", clearance >= {1e3 * self.clearance_min:g} mm"
        if len(self.fault_wires) == len(self.t_min):
            lines[0] += ", surviving any single wire break"
        elif self.fault_wires:
            which = ", ".join(self._name(i - 1) for i in self.fault_wires)
            what = "wire" if len(self.fault_wires) == 1 else "any one of wires"
            lines[0] += f", surviving the loss of {what} {which}"
        for name, s in self.sweeps.items():
            if s.range_deg is None:
                lines.append(f"  {name:<5}  no feasible pose at attitude 0")
                if s.survives is not None:
                    lines.append("         " + self._at_zero(s))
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
            if m.survives is not None:
                lines.append("         " + self._critical(m))
        return "\n".join(lines)

    def _name(self, i: int) -> str:
        return self.wire_names[i] if self.wire_names else f"wire {i + 1}"

    def _at_zero(self, s: AxisRange) -> str:
        """Which breaks the home attitude survives (for a sweep without a fault-tolerant 0)."""
        i0 = int(np.argmin(np.abs(s.angles_deg)))
        ok = s.survives[i0]
        lost = ", ".join(self._name(i) for i in np.nonzero(~ok)[0]) or "none"
        return f"at attitude 0: survives {int(ok.sum())} of {ok.size} breaks; critical: {lost}"

    def _critical(self, m: Map2D) -> str:
        """Per wire: share of the intact-feasible map poses whose loss it survives."""
        held = m.survives[m.intact]
        if held.shape[0] == 0:
            return "no intact-feasible pose on the map"
        share = ", ".join(
            f"{self._name(i)} {100 * np.mean(held[:, i]):.0f} %" for i in range(held.shape[1])
        )
        most = int(m.survivable[m.intact].max())
        return (
            f"at most {most} of {held.shape[1]} breaks survived at one pose; a break is "
            f"survivable at (share of the intact-feasible poses): {share}"
        )


def _cond(A: np.ndarray) -> np.ndarray:
    s = np.linalg.svd(A, compute_uv=False)
    full = s[:, -1] > RANK_TOL * s[:, 0]
    return np.where(full, s[:, 0] / np.where(full, s[:, -1], 1.0), np.inf)


def _break_limits(t_min: np.ndarray, t_max: np.ndarray, i: int):
    """Tension limits with wire ``i`` broken: its limits [0, 0], the others unchanged."""
    lo, hi = t_min.copy(), t_max.copy()
    lo[i] = hi[i] = 0.0
    return lo, hi


def _break_candidates(A7: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray):
    """Rank-6 flag (N,) of the remaining wires' matrices A7 (N, 6, m) and whether tensions
    within [lo, hi] (widened by :data:`SCREEN_TOL`) may meet ``A7 t = b`` (N,). For m = 7 at
    rank 6 the solutions are ``t_p + lambda v`` (``v`` the unit null vector): an interval of
    lambda per wire, empty when the limits cannot be met; for m > 7 every rank-6 pose is a
    candidate (the solver decides)."""
    U, S, Vt = np.linalg.svd(A7)  # S (N, 6), Vt (N, m, m)
    rank6 = S[:, -1] > RANK_TOL * S[:, 0]
    if A7.shape[2] != 7:
        return rank6, rank6
    Sinv = np.where(rank6[:, None], 1.0 / np.where(S > 0, S, 1.0), 0.0)
    coef = np.einsum("kji,kj->ki", U, b) * Sinv
    tp = np.einsum("kij,ki->kj", Vt[:, :6, :], coef)  # (N, m) least-norm solution
    v = Vt[:, -1, :]  # (N, m)
    lo, hi = lo - SCREEN_TOL, hi + SCREEN_TOL
    flat = np.abs(v) < 1e-12
    vs = np.where(flat, 1.0, v)
    a, c = (lo - tp) / vs, (hi - tp) / vs
    lam_lo = np.where(flat, -np.inf, np.minimum(a, c)).max(axis=1)
    lam_hi = np.where(flat, np.inf, np.maximum(a, c)).min(axis=1)
    fixed_ok = np.all(~flat | ((tp >= lo) & (tp <= hi)), axis=1)
    return rank6, rank6 & fixed_ok & (lam_lo <= lam_hi)


def single_breaks(robot, P, wind_speed: float = 0.0, aero=None, *, t_min=None, t_max=None):
    """Which single wire losses each pose survives: (N, n) bool, entry (k, i) True when pose
    ``P[k]`` (N, 6) survives the loss of wire i (0-based; the module docstring gives the rule).

    The wrench is gravity plus the aerodynamic wrench at ``wind_speed`` (m/s, ``aero`` as in
    :func:`analyse`); ``t_min``, ``t_max`` (N, scalar or per wire) default to the geometry's.
    """
    spec = make_spec(robot, t_min=t_min, t_max=t_max)
    P = real_array("P", P)
    if P.ndim == 1:
        P = P[None]
    A, wg = pose_data(robot, P)  # checks the poses: (N, 6), finite
    w = loads.aero_wrench(P, _number("wind_speed", wind_speed, 0.0, loads.MAX_WIND), aero)
    return _breaks(robot, P, A, -(wg + w), w, spec.t_min, spec.t_max)


def _breaks(robot, P, A, b, w, t_min, t_max) -> np.ndarray:
    """:func:`single_breaks` from the pose data: A (N, 6, n), b = -(w_grav + w) (N, 6) the
    wrench the wires must make, w (N, 6) the external wrench."""
    N, _, n = A.shape
    out = np.zeros((N, n), dtype=bool)
    solver = default_solver(robot)
    for i in range(n):
        keep = np.arange(n) != i
        lo, hi = _break_limits(t_min, t_max, i)
        _, cand = _break_candidates(A[:, :, keep], b, lo[keep], hi[keep])
        if cand.any():
            r = distribute_many(
                robot, P[cand], w[cand], solver=solver, t_min=lo, t_max=hi, A=A[cand]
            )
            out[cand, i] = r.ok
    return out


def _break_reason(robot, X_in, X_out, i: int, w_in, t_min, t_max) -> str:
    """Why wire ``i``'s loss is survivable at X_in but not at X_out (both very close)."""
    name = robot.geometry.wire_names[i]
    keep = np.arange(robot.n_wires) != i
    A_out, _ = pose_data(robot, X_out)
    s = np.linalg.svd(A_out[:, keep], compute_uv=False)
    if s[-1] <= RANK_TOL * s[0]:
        rank = int(np.linalg.matrix_rank(A_out[:, keep], tol=RANK_TOL * s[0]))
        return f"without wire {name}: A loses rank (rank {rank})"
    lo, hi = _break_limits(t_min, t_max, i)
    t = distribute_many(
        robot, X_in[None], w_in[None], solver=default_solver(robot), t_min=lo, t_max=hi
    ).tensions[0]
    names = robot.geometry.wire_names
    at = [(f"wire {names[j]} at t_max", hi[j] - t[j]) for j in np.nonzero(keep)[0]]
    at += [(f"wire {names[j]} at t_min", t[j] - lo[j]) for j in np.nonzero(keep)[0]]
    parts = [what for what, gap in at if gap <= 1e-6]
    if not parts:  # X_in further inside than the bisection's last step: the nearest limit
        what, gap = min(at, key=lambda e: e[1])
        parts = [f"{what.replace(' at ', ' nearest ')} ({gap:.3g} N from it)"]
    return f"without wire {name}: " + ", ".join(parts)


class _Evaluator:
    """Feasibility of batches of poses for one rig, limits and wind (tension solves batched)."""

    def __init__(
        self,
        robot,
        wind_speed,
        aero,
        t_min,
        t_max,
        progress,
        clearance=None,
        breaks=(),
        executor: Executor | None = None,
    ):
        self.robot = robot
        self.clearance = clearance
        self.V = float(wind_speed)
        self.aero = aero
        self.t_min, self.t_max = t_min, t_max
        self.progress = progress
        self.breaks = np.asarray(breaks, dtype=int)  # 0-based wires whose loss must be held
        self.fault_tolerant = self.breaks.size > 0
        self.executor = executor
        self.solver = default_solver(robot)

    def options(self) -> tuple:
        """What a worker needs to rebuild this evaluator (all of it pickles)."""
        return (
            self.robot,
            self.V,
            self.aero,
            self.t_min,
            self.t_max,
            self.clearance,
            tuple(self.breaks),
        )

    def chunk(self, Pc: np.ndarray) -> dict:
        """Every per-pose result for the poses Pc (N, 6), one batched solve."""
        out = {}
        A, wg = pose_data(self.robot, Pc)
        w = loads.aero_wrench(Pc, self.V, self.aero)
        b = distribute_many(
            self.robot, Pc, w, solver=self.solver, t_min=self.t_min, t_max=self.t_max, A=A
        )
        cond = _cond(A)
        ok = b.ok & np.isfinite(cond)
        if self.clearance is not None:
            c = self.robot.clearances(Pc, minimum_only=True).minimum
            clear = c >= self.clearance
            out["clearance"] = c
            out["interference"] = ok & ~clear
            ok = ok & clear
        if self.fault_tolerant:
            surv = _breaks(self.robot, Pc, A, -(wg + w), w, self.t_min, self.t_max)
            out["survives"], out["intact"] = surv, ok
            ok = ok & surv[:, self.breaks].all(axis=1)
        out.update(feasible=ok, status=b.status, margin=b.margin, cond=cond, tensions=b.tensions)
        return out

    def __call__(self, P: np.ndarray, desc: str = "", chunk: int | None = None, parallel=False):
        N = P.shape[0]
        chunk = CHUNK if chunk is None else chunk
        keys = (
            "feasible",
            "status",
            "margin",
            "cond",
            "tensions",
            "clearance",
            "interference",
            "survives",
            "intact",
        )
        out = {k: [] for k in keys}
        bar = None
        if self.progress:
            from tqdm import tqdm

            bar = tqdm(total=N, desc=desc, unit="pose", leave=False)
        starts = range(0, N, chunk)
        if not parallel or self.executor is None or N <= chunk:
            parts = (self.chunk(P[s : s + chunk]) for s in starts)
        else:
            opts = self.options()
            futs = [self.executor.submit(_chunk_task, opts, P[s : s + chunk]) for s in starts]
            parts = (f.result() for f in futs)
        for r in parts:
            for k, v in r.items():
                out[k].append(v)
            if bar is not None:
                bar.update(len(r["feasible"]))
        if bar is not None:
            bar.close()
        return {k: np.concatenate(v) if v else None for k, v in out.items()}


def _chunk_task(options: tuple, Pc: np.ndarray) -> dict:
    """One executor task: rebuild the evaluator from ``options`` (the robot arrives as its
    geometry) and evaluate the poses ``Pc``; arguments and result are arrays and numbers."""
    robot, V, aero, t_min, t_max, clearance, breaks = options
    return _Evaluator(robot, V, aero, t_min, t_max, False, clearance, breaks).chunk(Pc)


def _pose(home, axis_values: dict[str, float]) -> np.ndarray:
    X = home.copy()
    for name, v in axis_values.items():
        X[AXES[name]] = v
    return X


def _end_reason(ev: _Evaluator, spec, X_in: np.ndarray, X_out: np.ndarray, angle: float) -> str:
    """Why the range stops between a feasible X_in and a non-feasible X_out (both very close)."""
    r_out = ev(X_out[None])
    r_in = ev(X_in[None])
    if ev.fault_tolerant and r_out["intact"][0]:  # the intact rig holds it: a break does not
        return _ft_end_reason(ev, r_in, r_out, X_in, X_out)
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


def _ft_end_reason(ev: _Evaluator, r_in, r_out, X_in, X_out) -> str:
    """Why a fault-tolerant range stops although the intact rig still holds X_out."""
    lost = [i for i in ev.breaks if r_in["survives"][0, i] and not r_out["survives"][0, i]]
    if not lost:  # the grid end (+/-90 deg): name what is not survivable there
        lost = [i for i in ev.breaks if not r_out["survives"][0, i]]
    w_in = loads.aero_wrench(X_in, ev.V, ev.aero)
    parts = [_break_reason(ev.robot, X_in, X_out, i, w_in, ev.t_min, ev.t_max) for i in lost]
    return "; ".join(parts) + " beyond it (intact rig still feasible)"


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
        r["survives"],
        r["intact"],
    )


def _map(ev: _Evaluator, home, axes: tuple[str, str], n: int) -> Map2D:
    ang = np.linspace(-np.pi / 2, np.pi / 2, n)
    G1, G2 = np.meshgrid(ang, ang, indexing="ij")
    P = np.tile(home, (G1.size, 1))
    P[:, AXES[axes[0]]] = G1.ravel()
    P[:, AXES[axes[1]]] = G2.ravel()
    r = ev(P, desc=f"{axes[0]} x {axes[1]} map", parallel=True)
    shape = G1.shape

    def grid(key, extra=()):
        return None if r[key] is None else r[key].reshape(shape + extra)

    return Map2D(
        axes,
        np.rad2deg(ang),
        np.rad2deg(ang),
        grid("feasible"),
        grid("margin"),
        grid("cond"),
        grid("interference"),
        grid("survives", (ev.robot.n_wires,)),
        grid("intact"),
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


def _fault_wires(value, n: int) -> tuple[int, ...]:
    """``fault_tolerant`` as the 1-based wires whose loss must be survived (() when off)."""
    if isinstance(value, (bool, np.bool_)):
        return tuple(range(1, n + 1)) if value else ()
    try:
        wires = list(value)
    except TypeError:
        raise InputError(
            f"fault_tolerant: expected True, False or a list of wire numbers, got {value!r}"
        ) from None
    if not wires:
        raise InputError("fault_tolerant: an empty list of wires (use False for none)")
    for w in wires:
        _count("fault_tolerant wire", w, 1, n)
    return tuple(sorted({int(w) for w in wires}))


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
    sweeps: bool = True,
    tol_deg: float = 1e-4,
    progress: bool | None = None,
    clearance: float | None = None,
    fault_tolerant: bool | Sequence[int] = False,
    executor: Executor | None = None,
) -> WorkspaceResult:
    """Wrench-feasible orientation workspace of ``robot`` at its home position.

    Args:
        wind_speed: m/s along +x; the aerodynamic wrench comes from ``aero`` (default: the
            shipped F-15 model). 0 = wind off.
        t_min, t_max: tension limits (N, scalar or per wire); default: the geometry's.
        sweep_points: angles per single-axis sweep over [-90, 90] deg (181 = 1 deg step).
        map_points: angles per axis of the 2-D maps (61 = 3 deg step).
        maps, sweeps: compute the 2-D maps, the single-axis sweeps (False: an empty dict).
        tol_deg: precision of the range ends (bisection).
        progress: tqdm bar (default: when stderr is a terminal).
        clearance: m; also require every clearance (wire-wire, wire-shape, shape-wall) to be at
            least this (None: tensions only). ``robot.geometry.interference.clearance_min`` is
            the rig's own value.
        fault_tolerant: True: a pose must also survive the loss of any single wire (see the
            module docstring); a list of wire numbers (1-based, as in the geometry's names):
            the loss of each of those. The sweeps and maps then carry ``survives`` (which of
            all n losses each pose survives) and ``intact`` (the intact rig's feasibility).
        executor: a :class:`concurrent.futures.Executor` for the 2-D maps (chunks of
            :data:`CHUNK` poses per task; the same results as without one).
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
    fault_wires = _fault_wires(fault_tolerant, robot.n_wires)
    if executor is not None and not isinstance(executor, Executor):
        raise InputError(
            f"executor: expected a concurrent.futures.Executor, got {type(executor).__name__}"
        )
    ev = _Evaluator(
        robot,
        wind_speed,
        aero,
        spec.t_min,
        spec.t_max,
        progress,
        clearance,
        tuple(i - 1 for i in fault_wires),
        executor,
    )
    home = robot.home
    sw = {a: _sweep(ev, spec, home, a, sweep_points, tol_deg) for a in AXES} if sweeps else {}
    mp = {f"{a} x {b}": _map(ev, home, (a, b), int(map_points)) for a, b in MAPS} if maps else {}
    return WorkspaceResult(
        robot.geometry.name,
        float(wind_speed),
        spec.t_min,
        spec.t_max,
        home,
        sw,
        mp,
        clearance,
        fault_wires,
        tuple(robot.geometry.wire_names),
    )


# --------------------------------------------------------------------------- plots
def _title(result: WorkspaceResult) -> str:
    clear = (
        "" if result.clearance_min is None else f", clearance >= {1e3 * result.clearance_min:g} mm"
    )
    ft = ""
    if result.fault_tolerant:
        n = len(result.t_min)
        which = "any" if len(result.fault_wires) == n else ", ".join(map(str, result.fault_wires))
        ft = f", surviving the loss of {which} single wire"
    return (
        f"{result.problem}: wind {result.wind_speed:g} m/s, tension limits "
        f"[{result.t_min.min():g}, {result.t_max.max():g}] N{clear}{ft}"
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

    if not result.sweeps:
        return plot_maps(result, path)

    def build(fig):
        if not result.maps:
            _draw_sweeps(fig.subplots(1, 3, sharey=True), result)
        else:
            top, bottom = fig.subfigures(2, 1, height_ratios=[1.0, 1.15])
            _draw_sweeps(top.subplots(1, 3, sharey=True), result)
            _draw_maps(bottom, bottom.subplots(1, len(result.maps), squeeze=False)[0], result)
        fig.suptitle(_title(result))

    _figure(path, build, (15, 10.5) if result.maps else (15, 4.6))


def _draw_survivable(fig, axs, result: WorkspaceResult) -> None:
    """Maps coloured by the number of survivable single breaks (grey: the intact rig cannot
    hold the pose), the fault-tolerant region outlined, and a bar per wire."""
    from matplotlib.colors import BoundaryNorm

    n = len(result.t_min)
    cmap = _count_cmap(n)
    norm = BoundaryNorm(np.arange(-0.5, n + 1.5), cmap.N)
    ms = list(result.maps.values())
    for ax, m in zip(axs[:-1], ms, strict=True):
        ax.set_facecolor("0.75")
        count = np.ma.masked_where(~m.intact, m.survivable)
        pc = ax.pcolormesh(
            m.angles2_deg, m.angles1_deg, count, shading="nearest", cmap=cmap, norm=norm
        )
        if m.feasible.any() and not m.feasible.all():
            ax.contour(m.angles2_deg, m.angles1_deg, m.feasible.astype(float), [0.5], colors="k")
        ax.set_xlabel(f"{m.axes[1]} (deg)")
        ax.set_ylabel(f"{m.axes[0]} (deg)")
        ax.set_title(
            f"{m.axes[0]} x {m.axes[1]}: fault tolerant {100 * m.feasible_fraction:.1f} %",
            fontsize=10,
        )
        fig.colorbar(pc, ax=ax, ticks=range(n + 1), label="single breaks survived")
    ax = axs[-1]
    x = np.arange(n)
    width = 0.8 / max(len(ms), 1)
    for k, m in enumerate(ms):
        held = m.survives[m.intact]
        share = 100 * held.mean(axis=0) if held.size else np.zeros(n)
        ax.bar(x + (k - 0.5 * (len(ms) - 1)) * width, share, width, label=" x ".join(m.axes))
    ax.set_xticks(x, [str(i + 1) for i in x])
    ax.set_xlabel("wire lost")
    ax.set_ylabel("intact-feasible map poses that survive it (%)")
    ax.set_ylim(0, 100)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, axis="y")
    ax.set_title(f"wind {result.wind_speed:g} m/s", fontsize=10)


def _count_cmap(n: int):
    from matplotlib import colormaps
    from matplotlib.colors import ListedColormap

    base = colormaps["viridis"].resampled(n + 1)
    colours = base(np.arange(n + 1))
    colours[0] = (0.85, 0.15, 0.1, 1.0)  # 0 breaks survived: red
    return ListedColormap(colours)


def plot_fault_tolerant(results, path) -> None:
    """One row per result (computed with ``fault_tolerant`` and maps): the maps coloured by the
    number of single wire breaks each pose survives, and per wire the share of the
    intact-feasible poses that survive its loss."""
    results = [results] if isinstance(results, WorkspaceResult) else list(results)
    for r in results:
        if not r.fault_tolerant or not r.maps:
            raise InputError("plot_fault_tolerant: needs results of analyse(fault_tolerant=...)")

    def build(fig):
        rows = fig.subfigures(len(results), 1, squeeze=False)[:, 0]
        for row, res in zip(rows, results, strict=True):
            axs = row.subplots(1, len(res.maps) + 1)
            _draw_survivable(row, axs, res)
            row.suptitle(_title(res), fontsize=10)

    _figure(path, build, (6 * (len(results[0].maps) + 1), 4.8 * len(results)))
