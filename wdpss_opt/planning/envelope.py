"""The rig's amplitude-frequency envelope for forced-oscillation tests.

``max_amplitude(scenario, frequencies_hz)`` finds, at each frequency, the largest amplitude of the
scenario's oscillation (its mean angle, axis, limits and wind speed) that the planner can meet:
fixed-frequency feasibility probes (:func:`.batch.probe`, each bounded by ``probe_iter`` IPOPT
iterations), first at a small amplitude, then stepping from a guess and bisecting
(:func:`.batch.largest_feasible`) to ``rel_tol``. Every limit the scenario sets is enforced by
the planner, so the envelope includes the tension, actuator, wire speed, position and attitude
limits always, and the lowest mode (``limits.min_frequency_hz``) and the clearance
(``limits.clearance_min``) when the scenario sets them (``Envelope.limits``).

At the largest feasible amplitude the plan's margin to every enforced limit is recorded as a
fraction of that limit's range (``Envelope.margins``); the *binding* limits are those within
``bind_tol`` of their bound. ``plot_envelope`` draws envelopes (amplitude against frequency),
each point labelled with its binding limits.
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from ..errors import InfeasibleError, InputError, SolverError, SolveTimeout
from ..scenario import AXES, Scenario
from .batch import (
    PROBE_OBJECTIVE,
    largest_feasible,
    min_period_scenario,
    plan,
    probe,
    to_scenario,
)
from .result import Plan

#: Limits every plan enforces (names used in ``Envelope.binding`` and ``Envelope.margins``).
ALWAYS = ("tension max", "tension min", "actuator max", "actuator min", "wire speed", "position")
#: Margin (fraction of the limit's range) within which a limit counts as binding.
BIND_TOL = 0.01
#: The guess at a new frequency f: the previous result A_prev (f_prev / f) ** GUESS_EXPONENT,
#: between the wire-speed-limited 1/f (wire rates grow as A f) and the force-limited 1/f^2 (the
#: inertial moment grows as A f^2); measured on the paper rig, 0.8 to 2.2 between 1 and 8 Hz.
GUESS_EXPONENT = 1.5
#: Clearance margins are fractions of ``max(clearance_min, CLEARANCE_SCALE)`` (m).
CLEARANCE_SCALE = 1e-3


@dataclasses.dataclass(frozen=True)
class Envelope:
    """The largest oscillation amplitude per frequency (see the module docstring).

    ``frequencies_hz`` (Hz) and ``amplitudes_deg`` (deg; None where even ``amplitude_min_deg``
    is infeasible) pair up; ``binding``: the limits within ``bind_tol`` of their bound at that
    amplitude, in the order of ``ALWAYS`` then lowest mode and clearance, joined by " + "
    ("amplitude max" / "attitude limit" when the search stopped at its cap, "" when no limit is
    that close, None without an amplitude);
    ``margins``: each enforced limit's margin at that amplitude as a fraction of its range;
    ``stats``: that plan's extremes (``tension_min``/``tension_max``, ``actuator_min``/
    ``actuator_max`` N, ``wire_speed_max`` m/s, ``lowest_frequency_hz`` Hz and, with
    interference data, ``clearance_min`` m: reported whether or not the scenario limits them);
    ``limits``: the limits the planner enforced; ``probes``: planner solves per frequency;
    ``above``: what the planner named at the smallest amplitude found infeasible (the bracket's
    upper end; :func:`failure`), None when the search stopped at its cap;
    ``wind_speed`` m/s, ``mean_deg`` deg, ``axis`` roll | pitch | yaw; ``plans``: the plan at
    each largest amplitude (not in :meth:`to_dict`).
    """

    frequencies_hz: tuple[float, ...]
    amplitudes_deg: tuple[float | None, ...]
    binding: tuple[str | None, ...]
    margins: tuple[dict[str, float] | None, ...]
    stats: tuple[dict[str, float] | None, ...]
    limits: tuple[str, ...]
    probes: tuple[int, ...]
    above: tuple[str | None, ...]
    wind_speed: float
    mean_deg: float
    axis: str
    rel_tol: float
    name: str = ""
    plans: tuple[Plan | None, ...] = dataclasses.field(default=(), repr=False, compare=False)

    def table(self) -> str:
        """A markdown table: per frequency (Hz) the largest amplitude (deg), the binding limits
        and the plan's extremes there (tensions and actuator forces N, wire speed m/s, lowest
        mode Hz, smallest clearance mm) and what the planner named just above it, under a line
        naming the case and the enforced limits."""
        head = (
            f"{self.axis} oscillation about {self.mean_deg:g} deg, wind {self.wind_speed:g} m/s "
            f"(amplitudes to {100 * self.rel_tol:g} %; limits enforced: {', '.join(self.limits)})"
            "\n\n| frequency (Hz) | largest amplitude (deg) | binding limits | tensions (N) | "
            "actuator forces (N) | wire speed (m/s) | lowest mode (Hz) | clearance (mm) | "
            "above it, the planner names |\n|---|---|---|---|---|---|---|---|---|\n"
        )
        rows = [
            _row(f, a, b, s) + f" {u or '-'} |"
            for f, a, b, s, u in zip(
                self.frequencies_hz,
                self.amplitudes_deg,
                self.binding,
                self.stats,
                self.above,
                strict=True,
            )
        ]
        return head + "\n".join(rows) + "\n"

    def to_dict(self) -> dict[str, Any]:
        """The envelope as JSON-ready lists and numbers (None for a missing amplitude)."""
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "plans"}
        return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}


def _row(f: float, a: float | None, b: str | None, s: dict | None) -> str:
    if a is None or s is None:
        return f"| {f:g} | infeasible | - | - | - | - | - | - |"
    c = s.get("clearance_min")
    clear = "-" if c is None else f"{1e3 * c:.1f}" + (" (contact)" if c < 0 else "")
    t = {k: round(v, 1) + 0.0 for k, v in s.items()}  # + 0.0: no "-0.0" for -1e-8 N
    return (
        f"| {f:g} | {a:.2f} | {b or '-'} | {t['tension_min']:.1f} .. {t['tension_max']:.1f} | "
        f"{t['actuator_min']:.1f} .. {t['actuator_max']:.1f} | {s['wire_speed_max']:.2f} | "
        f"{s['lowest_frequency_hz']:.2f} | {clear} |"
    )


def max_amplitude(
    problem: Scenario | str | Path | dict,
    frequencies_hz: Iterable[float],
    *,
    amplitude_max_deg: float | None = None,
    amplitude_min_deg: float = 0.5,
    rel_tol: float = 0.02,
    probe_iter: int = 150,
    step: float = 1.25,
    bind_tol: float = BIND_TOL,
    warm: bool = True,
    progress: bool = True,
    **kw: Any,
) -> Envelope:
    """Largest amplitude (deg) of the scenario's oscillation the rig holds at each frequency (Hz).

    Per frequency, fixed-frequency feasibility probes: one at ``amplitude_min_deg`` from a cold
    start (the amplitude is None when it fails); one at a guess, the previous frequency's result
    (at the first frequency the scenario's own amplitude at its highest frequency, from one
    minimum-period solve) times ``(f_prev / f) ** GUESS_EXPONENT``; from it, steps by the factor
    ``step`` up until a probe fails (or down until one succeeds), and bisection until the bracket
    is within ``rel_tol`` (relative). The search stops at ``amplitude_max_deg`` (default and at
    most: the attitude limits' room about the mean).

    Every solve is bounded: a probe needing more than ``probe_iter`` IPOPT iterations fails.
    After the first, a probe starts from the last feasible plan at that frequency and, when that
    fails, again cold (from the sine): an amplitude counts as infeasible only when both fail
    (``warm=False``: cold starts only). Measured on the paper rig (12 intervals, 60 iterations
    per probe): a warm start from the 0.5 deg plan failed at 9.07 deg and 4.98 Hz where a cold
    one converged in 26 iterations, and cold starts at 2 Hz need 51-136 iterations as the
    amplitude grows to 30 deg.

    Units: frequencies Hz, amplitudes deg, ``rel_tol`` relative to the amplitude, ``bind_tol`` a
    fraction of each limit's range (:func:`margins`). ``kw`` goes to :func:`.batch.plan`
    (``intervals``, ``solver``, ``compile``); ``progress``: a tqdm bar over the frequencies.
    Raises InputError for a scenario that is not an oscillation and for unusable frequencies or
    search settings.
    """
    sc = to_scenario(problem)
    freqs = _frequencies(frequencies_hz)
    room = _room_deg(sc)
    cap = room if amplitude_max_deg is None else min(float(amplitude_max_deg), room)
    _check_search(amplitude_max_deg, amplitude_min_deg, cap, rel_tol, probe_iter, step)
    base = sc.replace({**PROBE_OBJECTIVE, "solver.max_iter": int(probe_iter)})
    capped_by = "attitude limit" if cap == room else "amplitude max"
    search = dict(a_min=amplitude_min_deg, cap=cap, rel_tol=rel_tol, step=step, warm=warm)
    rows = _sweep(sc, base, freqs, search, int(probe_iter), progress, kw)
    return _envelope(sc, freqs, rows, capped_by, bind_tol, rel_tol)


def _sweep(sc, base, freqs, search: dict, probe_iter: int, progress: bool, kw: dict) -> list:
    """The ``_search`` row of every frequency, in order, with a tqdm bar."""
    from tqdm import tqdm

    anchor: list[tuple[float, float]] = []  # solved on first need

    def reference() -> tuple[float, float]:
        if not anchor:
            anchor.append(_anchor(sc, probe_iter, kw))
        return anchor[0]

    rows, prev = [], reference
    bar = tqdm(
        total=len(freqs), desc=f"envelope {sc.wind_speed:g} m/s", disable=not progress, leave=False
    )
    try:
        for f in freqs:
            rows.append(_search(base, f, prev=prev, kw=kw, **search))
            a = rows[-1][0]
            prev = (lambda f=f, a=a: (f, a)) if a is not None else prev
            bar.update(1)
            bar.set_postfix_str(f"{f:g} Hz: {'-' if a is None else f'{a:.2f} deg'}")
    finally:
        bar.close()
    return rows


def _anchor(sc: Scenario, probe_iter: int, kw: dict) -> tuple[float, float]:
    """A point ``(Hz, deg)`` on the envelope to guess from: the scenario's own amplitude at its
    highest frequency (a minimum-period solve, as in :func:`.batch.max_frequency`, bounded by
    ``probe_iter``); where that fails, the scenario's own frequency (0: none)."""
    a = math.degrees(sc.sweep.amplitude)
    v = min_period_scenario(sc, a).replace({"solver.max_iter": probe_iter})
    try:
        return float(plan(v, **kw).stats["frequency_hz"]), a
    except (InfeasibleError, SolverError):
        return float(sc.sweep.frequency or 0.0), a


def _search(base, f, *, a_min, cap, rel_tol, step, warm, prev, kw) -> tuple:
    """``(amplitude or None, plan at it or None, capped, probes, what failed just above)`` at
    frequency f (Hz); ``prev()``: the guess's reference point (Hz, deg)."""
    plans: dict[float, Plan] = {}
    failed: dict[float, Exception] = {}
    solves = [0]

    def run(sc: Scenario, warm_start: bool) -> Plan | Exception:
        solves[0] += 1
        errors: list = []
        p = probe(sc, warm=warm_start, errors=errors, **kw)
        return p if p is not None else errors[-1]

    def feasible(a: float) -> bool:
        # the first probe at a frequency starts cold (from the sine); the others from the last
        # feasible plan, then cold again if that fails
        sc = base.replace({"sweep.frequency_hz": f, "sweep.amplitude_deg": a})
        p = run(sc, True) if warm and plans else None
        p = run(sc, False) if not isinstance(p, Plan) else p
        if isinstance(p, Plan):
            plans[a] = p
        else:
            failed[a] = p
        return isinstance(p, Plan)

    if not feasible(a_min):
        return None, None, False, solves[0], failure(failed[a_min])
    f0, a0 = prev()
    first = a0 * (f0 / f) ** GUESS_EXPONENT if f0 else a0
    a, capped = largest_feasible(feasible, a_min, rel_tol, step=step, cap=cap, first=first)
    above = [x for x in failed if x > a]
    return a, plans[a], capped, solves[0], failure(failed[min(above)]) if above else None


def failure(exc: Exception) -> str:
    """What the planner named for a failed probe, short: the constraint (the message's first
    phrase, e.g. "tension limit", "attitude reference"), the limit working hardest when it names
    another, and "not proven" when the solve stopped at its iteration limit."""
    if isinstance(exc, SolveTimeout):
        return f"time limit ({exc.limit:g} s, solver.max_time_s)"
    if isinstance(exc, SolverError):
        return "not converged (stopped at the iteration limit on a feasible point)"
    msg = str(exc)
    out = msg.split(":", 1)[0].strip()
    hard = re.search(r"limit working hardest: ([^:]+):", msg)
    if hard:
        out += f"; hardest: {hard.group(1).strip()}"
    return out + ("; not proven" if "not proven" in msg else "")


def _frequencies(frequencies_hz: Iterable[float]) -> list[float]:
    try:
        freqs = [float(f) for f in frequencies_hz]
    except (TypeError, ValueError) as exc:
        raise InputError(f"max_amplitude: frequencies_hz must be numbers (Hz): {exc}") from None
    if not freqs:
        raise InputError("max_amplitude: frequencies_hz is empty: give at least one frequency")
    bad = [f for f in freqs if not (math.isfinite(f) and f > 0.0)]
    if bad:
        raise InputError(
            f"max_amplitude: frequencies must be finite and > 0 Hz, got {bad[0]!r} in "
            "frequencies_hz"
        )
    return freqs


def _room_deg(sc: Scenario) -> float:
    """The largest amplitude (deg) the attitude limits leave about the oscillation's mean."""
    if sc.sweep.kind != "oscillation":
        raise InputError(
            f"max_amplitude: the scenario's sweep must be an oscillation, got sweep.kind = "
            f"{sc.sweep.kind!r} ({sc.source})"
        )
    i, mean = AXES[sc.sweep.axis] - 3, sc.sweep.angles[0]
    lo, hi = sc.limits.attitude_min[i], sc.limits.attitude_max[i]
    return math.degrees(min(mean - lo, hi - mean)) - 1e-9


def _check_search(a_max, a_min, cap, rel_tol, probe_iter, step) -> None:
    if a_max is not None and not (math.isfinite(a_max) and a_max > 0.0):
        raise InputError(f"max_amplitude: amplitude_max_deg must be > 0 deg, got {a_max!r}")
    if not (math.isfinite(a_min) and 0.0 < a_min < cap):
        raise InputError(
            f"max_amplitude: amplitude_min_deg must be > 0 and below the search's cap {cap:.3g} "
            f"deg (amplitude_max_deg and the attitude limits about the mean), got {a_min!r}"
        )
    if not 0.0 < rel_tol < 1.0:
        raise InputError(f"max_amplitude: rel_tol must lie in (0, 1), got {rel_tol!r}")
    if isinstance(probe_iter, bool) or int(probe_iter) != probe_iter or probe_iter < 1:
        raise InputError(
            f"max_amplitude: probe_iter must be a positive integer, got {probe_iter!r}"
        )
    if not step > 1.0:
        raise InputError(f"max_amplitude: step must be > 1, got {step!r}")


# ------------------------------------------------------------------ binding limits
def margins(sc: Scenario, plan: Plan) -> dict[str, float]:
    """Each enforced limit's margin in ``plan`` as a fraction of the limit's range (0: at its
    bound): tensions of ``tension_max - tension_min`` (the bounds moved in by
    ``tension_margin``), actuator forces of ``actuator_max - actuator_min``, the wire speed of
    ``wire_speed_max``, the position of the box's narrowest side, the lowest mode of
    ``min_frequency_hz`` and the clearance of ``max(clearance_min, CLEARANCE_SCALE)`` (the last
    two only when the scenario sets them). Extremes over all wires against the loosest bound
    (exact for equal limits on every wire, as on the paper rig)."""
    lim, st = sc.limits, plan.stats
    t_lo = float(lim.tension_min.min()) + lim.tension_margin
    t_hi = float(lim.tension_max.max()) - lim.tension_margin
    a_lo, a_hi = float(lim.actuator_min.min()), float(lim.actuator_max.max())
    pos = plan.nodes[:, :, :3].reshape(-1, 3)
    box = lim.position_max - lim.position_min
    out = {
        "tension max": (t_hi - st["tension_max"]) / (t_hi - t_lo),
        "tension min": (st["tension_min"] - t_lo) / (t_hi - t_lo),
        "actuator max": (a_hi - float(plan.tau.max())) / (a_hi - a_lo),
        "actuator min": (float(plan.tau.min()) - a_lo) / (a_hi - a_lo),
        "wire speed": 1.0 - st["wire_speed_max"] / lim.wire_speed_max,
        "position": float(
            min((pos - lim.position_min).min(), (lim.position_max - pos).min()) / box.min()
        ),
    }
    if lim.min_frequency_hz is not None:
        out["lowest mode"] = st["lowest_frequency_hz"] / lim.min_frequency_hz - 1.0
    if lim.clearance_min is not None and "clearance_min" in st:
        scale = max(lim.clearance_min, CLEARANCE_SCALE)
        out["clearance"] = (st["clearance_min"] - lim.clearance_min) / scale
    return {k: float(v) for k, v in out.items()}


def extremes(plan: Plan) -> dict[str, float]:
    """The plan's tension (N), actuator force (N) and wire speed (m/s) extremes, its lowest mode
    (Hz) and, when computed, its smallest clearance (m)."""
    st = plan.stats
    out = {
        "tension_min": st["tension_min"],
        "tension_max": st["tension_max"],
        "actuator_min": float(plan.tau.min()),
        "actuator_max": float(plan.tau.max()),
        "wire_speed_max": st["wire_speed_max"],
        "lowest_frequency_hz": st["lowest_frequency_hz"],
    }
    if "clearance_min" in st:
        out["clearance_min"] = st["clearance_min"]
    return {k: float(v) for k, v in out.items()}


def binding(m: dict[str, float], tol: float = BIND_TOL) -> str:
    """The limits of margins ``m`` within ``tol`` of their bound, " + "-joined in the order of
    ``m`` ("" when none is)."""
    return " + ".join(k for k, v in m.items() if v <= tol)


def enforced(sc: Scenario, cap_name: str) -> tuple[str, ...]:
    """The limits the planner enforces on the scenario, plus the search's cap."""
    lim = sc.limits
    extra = ("lowest mode",) * (lim.min_frequency_hz is not None) + ("clearance",) * (
        lim.clearance_min is not None
    )
    return (*ALWAYS, *extra, cap_name)


def _envelope(sc, freqs, rows, capped_by, bind_tol, rel_tol) -> Envelope:
    """The Envelope of the per-frequency ``_search`` rows."""
    marg = [None if r[1] is None else margins(sc, r[1]) for r in rows]
    binds = [
        None if m is None else (capped_by if r[2] else binding(m, bind_tol))
        for r, m in zip(rows, marg, strict=True)
    ]
    return Envelope(
        frequencies_hz=tuple(freqs),
        amplitudes_deg=tuple(r[0] for r in rows),
        binding=tuple(binds),
        margins=tuple(marg),
        stats=tuple(None if r[1] is None else extremes(r[1]) for r in rows),
        limits=enforced(sc, capped_by),
        probes=tuple(r[3] for r in rows),
        above=tuple(r[4] for r in rows),
        wind_speed=float(sc.wind_speed),
        mean_deg=math.degrees(sc.sweep.angles[0]),
        axis=sc.sweep.axis,
        rel_tol=float(rel_tol),
        name=sc.name,
        plans=tuple(r[1] for r in rows),
    )


# ------------------------------------------------------------------ figure
#: Short labels of the binding limits on the figure's markers.
CODES = {
    "tension max": "T+",
    "tension min": "T-",
    "actuator max": "A+",
    "actuator min": "A-",
    "wire speed": "v",
    "position": "x",
    "lowest mode": "f",
    "clearance": "c",
    "attitude limit": "att",
    "amplitude max": "cap",
}


def plot_envelope(
    envelopes: Sequence[Envelope], path: str | Path, title: str | None = None
) -> Path:
    """Amplitude (deg) against frequency (Hz) on log axes, one curve per envelope (labelled by its
    wind speed), each point labelled with its binding limits (:data:`CODES`); open markers where
    the plan's smallest clearance is negative (a wire touches the model: only possible when the
    scenario does not limit the clearance). Writes PNG/PDF/SVG by suffix and returns the path."""
    from ..plots import colors, figure, save

    if not envelopes:
        raise InputError("plot_envelope: no envelopes to draw")
    fig, ax = figure(figsize=(7.5, 5.0), layout="constrained")
    for i, (e, c) in enumerate(zip(envelopes, colors(len(envelopes)), strict=True)):
        _curve(ax, e, i, c)
    if any(s.get("clearance_min", 0.0) < 0.0 for e in envelopes for s in e.stats if s):
        ax.plot([], [], "o", color="0.4", mfc="white", label="wire touches the model")
    _axes(ax)
    e0 = envelopes[0]
    ax.set_title(
        title or f"Largest {e0.axis} oscillation amplitude about {e0.mean_deg:g} deg", fontsize=9
    )
    ax.legend(fontsize=8, loc="lower left", title=_legend_codes(envelopes), title_fontsize=6.5)
    return save(fig, path)


def _curve(ax, e: Envelope, i: int, color) -> None:
    """Envelope ``e`` as the i-th curve: line, markers (open at a contact), binding codes."""
    pts = [r for r in zip(*_columns(e), strict=True) if r[1] is not None]
    if not pts:
        return
    f, a, _, _ = zip(*pts, strict=True)
    # later curves thinner and smaller, so that equal envelopes stay visible
    mk, ls, ms = "os^vD"[i % 5], ("-", "--", ":", "-.")[i % 4], max(3.0, 8.0 - 2.5 * i)
    lab = f"wind {e.wind_speed:g} m/s"
    ax.plot(f, a, ls, marker=mk, color=color, lw=max(0.8, 2.0 - 0.6 * i), ms=ms, label=lab)
    for fi, ai, bi, si in pts:
        if si is not None and si.get("clearance_min", 0.0) < 0.0:
            ax.plot(fi, ai, mk, color=color, mfc="white", ms=ms, mew=1.2)
        text = " ".join(CODES.get(k, k) for k in bi.split(" + ")) if bi else "-"
        dy = 5 if i % 2 == 0 else -11
        ax.annotate(
            text, (fi, ai), xytext=(5, dy), textcoords="offset points", fontsize=6.5, color=color
        )


def _axes(ax) -> None:
    """Log axes labelled in plain numbers, grid, axis labels."""
    from matplotlib.ticker import FuncFormatter

    ax.set_xscale("log")
    ax.set_yscale("log")
    plain = FuncFormatter(lambda v, _: f"{v:g}")
    for axis in (ax.xaxis, ax.yaxis):
        axis.set_major_formatter(plain)
        axis.set_minor_formatter(plain)
    ax.tick_params(which="both", labelsize=7)
    ax.margins(x=0.12, y=0.08)
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("largest amplitude (deg)")
    ax.grid(alpha=0.3, which="both")


def _columns(e: Envelope) -> tuple:
    return e.frequencies_hz, e.amplitudes_deg, e.binding, e.stats


def _legend_codes(envelopes: Sequence[Envelope]) -> str:
    """The codes used on the figure, with their limits (one per line)."""
    used = {k for e in envelopes for b in e.binding if b for k in b.split(" + ")}
    lines = [f"{v}: {k}" for k, v in CODES.items() if k in used]
    return "binding limits\n" + "\n".join(lines)
