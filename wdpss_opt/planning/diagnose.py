"""Infeasible requests: a cheap static check before solving, and words for a failed solve.

Before solving, every pose where the plan must be at rest (start, end, holds) is checked with a
linear feasibility problem (scipy's HiGHS): is there a tension set within the limits with
``A t + w_gravity + w_aero = 0`` at the home position? With ``limits.min_frequency_hz`` the start
and the end are also checked for a static tension set stiff enough (:func:`check_rest_frequency`).
After a failed solve, the final iterate's constraint violations (and, where the dynamics absorbed
the failure, the multipliers of the inequalities) say which constraint binds, and where along the
sweep.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import linprog

from ..errors import InfeasibleError, SolverError
from ..scenario import AXES, Scenario, ramp_motion
from .nlp import NLP
from .problem import CLEARANCE_SCREEN, Layout, rest_angles

_NAMES = ("x", "y", "z", "roll", "pitch", "yaw")


def static_margin(sc: Scenario, X: np.ndarray, actuator: bool = False) -> float:
    """Largest s (N) with ``A t = -(w_grav + w_aero)``, ``t_min + s <= t <= t_max - s``.

    Negative: no tension set within the limits holds the pose still. ``actuator``: the range is
    also cut to the actuator force limits (at rest the actuator force equals the tension).
    """
    from .guess import aero_wrench

    r, lim = sc.robot, sc.limits
    A = r.structure_matrix(X)
    w = r.gravity_wrench(X) + aero_wrench(r, X[None, :], sc.wind_speed, sc.aero_data)[0]
    n = r.n_wires
    # variables (t, s): max s; t - s >= t_min, t + s <= t_max
    c = np.zeros(n + 1)
    c[-1] = -1.0
    A_ub = np.block([[-np.eye(n), np.ones((n, 1))], [np.eye(n), np.ones((n, 1))]])
    lo, hi = lim.tension_min, lim.tension_max
    if actuator:
        lo, hi = np.maximum(lo, lim.actuator_min), np.minimum(hi, lim.actuator_max)
    b_ub = np.concatenate([-lo, hi])
    A_eq = np.hstack([A, np.zeros((6, 1))])
    res = linprog(
        c,
        A_ub=A_ub,
        b_ub=b_ub,
        A_eq=A_eq,
        b_eq=-w,
        bounds=[(None, None)] * n + [(None, 1e6)],
        method="highs",
    )
    if res.status != 0:
        return -np.inf
    return float(res.x[-1])


def check_request(sc: Scenario, lay: Layout) -> None:
    """Raise InfeasibleError if a sweep angle is outside the limits, the reference needs wire
    speeds far above the limit (:func:`check_wire_speed`) or a rest pose is not static."""
    ax, lim = AXES[sc.sweep.axis], sc.limits
    lo, hi = lim.attitude_min[ax - 3], lim.attitude_max[ax - 3]
    extremes = [(p.start, p.end) for p in lay.phases]
    angs = [a for pair in extremes for a in pair]
    if sc.sweep.kind == "oscillation":
        angs = [sc.sweep.angles[0] - sc.sweep.amplitude, sc.sweep.angles[0] + sc.sweep.amplitude]
    for a in angs:
        if not lo <= a <= hi:
            raise InfeasibleError(
                f"attitude limit: the sweep reaches {sc.sweep.axis} {math.degrees(a):.2f} deg, "
                f"outside [limits] attitude_min_deg/attitude_max_deg "
                f"[{math.degrees(lo):.1f}, {math.degrees(hi):.1f}] deg of {sc.source}"
            )
    check_wire_speed(sc)
    rests = rest_angles(lay)
    if lim.clearance_min is not None and rests:
        Xs = np.tile(sc.robot.home, (len(rests), 1))
        Xs[:, ax] = [a for a, _ in rests]
        cs = sc.robot.clearances(Xs, minimum_only=True)  # every rest pose in one batch
    for r, (a, where) in enumerate(rests):
        X = sc.robot.home.copy()
        X[ax] = a
        if lim.clearance_min is not None:
            c = cs.at(r)
            if c.minimum < lim.clearance_min:
                raise InfeasibleError(
                    f"clearance: {c.closest} is {1e3 * c.minimum:.2f} mm at {sc.sweep.axis} "
                    f"{math.degrees(a):.2f} deg ({where}, home position, where the plan is at "
                    f"rest), below limits.clearance_min {1e3 * lim.clearance_min:g} mm "
                    f"[{sc.source}]"
                )
        s = static_margin(sc, X) - lim.tension_margin
        if s < 0:
            raise InfeasibleError(
                f"static workspace: no tension set within [{lim.tension_min.min():g}, "
                f"{lim.tension_max.max():g}] N holds the model still at {sc.sweep.axis} "
                f"{math.degrees(a):.2f} deg ({where}, home position"
                + (f", wind {sc.wind_speed:.1f} m/s" if sc.wind_speed else "")
                + ")"
                + ("" if not np.isfinite(s) else f": best tension margin {s:.3g} N")
                + f" [{sc.source}]"
            )
        cut = np.any(lim.actuator_min > lim.tension_min) or np.any(
            lim.actuator_max < lim.tension_max
        )
        if cut and static_margin(sc, X, actuator=True) - lim.tension_margin < 0:
            raise InfeasibleError(
                f"actuator force limit: no tension set within both the tension limits and "
                f"limits.actuator_min/actuator_max [{lim.actuator_min.min():g}, "
                f"{lim.actuator_max.max():g}] N holds the model still at {sc.sweep.axis} "
                f"{math.degrees(a):.2f} deg ({where}, home position; at rest the actuator force "
                f"equals the tension) [{sc.source}]"
            )
        if lim.min_frequency_hz is not None and not where.startswith("hold"):
            check_rest_frequency(sc, X, a, where)


#: The wire-speed check refuses a sweep only when the speed its reference needs at the home
#: position is above this multiple of ``limits.wire_speed_max``: the plan may leave home inside
#: the position box, which changes the lever arms; between the limit and this, the solve decides.
WIRE_SPEED_SLACK = 2.0
#: Times along the reference at which the wire-speed check looks.
SPEED_SAMPLES = 41


def reference_motion(sc: Scenario, n: int = SPEED_SAMPLES) -> tuple | None:
    """``(t, angle, rate)`` (s, rad, rad/s) at n times along a prescribed reference (a
    continuous sweep with a rate, an oscillation with a frequency), else None."""
    sw, T = sc.sweep, sc.sweep.duration
    if T is None or sw.kind == "dwell":
        return None
    t = np.linspace(0.0, T, n)
    if sw.kind == "continuous":
        angle, rate, _ = ramp_motion(t, sw.angles[0], sw.angles[1], T, sw.ramp)
        return t, angle, rate
    w = 2 * math.pi * sw.periods / T
    return t, sw.angles[0] + sw.amplitude * np.sin(w * t), sw.amplitude * w * np.cos(w * t)


def least_peak_speed(J: np.ndarray, ax: int, rate: float) -> tuple[float, int]:
    """Smallest ``max_i |l_dot_i|`` (m/s) over the rates of the five other coordinates, with
    ``l_dot = J Xd`` and ``Xd[ax] = rate`` (an LP), and the wire that has it at the optimum."""
    n = J.shape[0]
    others = [k for k in range(6) if k != ax]
    Jo, ja = J[:, others], J[:, ax] * rate
    # variables (v (5), s): min s, |Jo v + ja| <= s
    c = np.zeros(6)
    c[-1] = 1.0
    A_ub = np.block([[Jo, -np.ones((n, 1))], [-Jo, -np.ones((n, 1))]])
    res = linprog(c, A_ub=A_ub, b_ub=np.concatenate([-ja, ja]), bounds=[(None, None)] * 6)
    if res.status != 0:
        return float(np.abs(ja).max()), int(np.argmax(np.abs(ja)))
    ldot = Jo @ res.x[:5] + ja
    return float(res.x[-1]), int(np.argmax(np.abs(ldot)))


def check_wire_speed(sc: Scenario) -> None:
    """Raise InfeasibleError when the prescribed reference needs wire speeds far above
    ``limits.wire_speed_max``: at the home position with the swept angle on the reference,
    ``l_dot = J(X) Xd`` (the model's length Jacobian) can keep no wire below the limit times
    WIRE_SPEED_SLACK, whatever the other five coordinates' rates (the least such peak, an LP)."""
    ref = reference_motion(sc)
    if ref is None:
        return
    t, angle, rate = ref
    vmax, ax = sc.limits.wire_speed_max, AXES[sc.sweep.axis]
    X = np.tile(sc.robot.home, (t.size, 1))
    X[:, ax] = angle
    J = np.asarray(sc.robot.length_jacobian(X))  # (N, n, 6)
    pure = np.abs(J[:, :, ax] * rate[:, None]).max(axis=1)  # the swept angle alone
    for k in np.argsort(-pure):
        if pure[k] <= WIRE_SPEED_SLACK * vmax:
            return  # the LP's peak is at most the pure rotation's
        need, w = least_peak_speed(J[k], ax, float(rate[k]))
        if need > WIRE_SPEED_SLACK * vmax:
            names = sc.robot.geometry.wire_names
            raise InfeasibleError(
                f"wire speed limit: following the reference ({sc.sweep.axis} "
                f"{math.degrees(angle[k]):.2f} deg at {abs(rate[k]):.4g} rad/s, t = "
                f"{t[k]:.3f} s) needs wire {w + 1} ({names[w]}) at {need:.4g} m/s or more "
                f"(at the home position, whatever the other coordinates do), above "
                f"limits.wire_speed_max = {vmax:g} m/s [{sc.source}]; lower "
                + (
                    "sweep.rate"
                    if sc.sweep.kind == "continuous"
                    else "sweep.frequency_hz or sweep.amplitude_deg"
                )
                + " or raise the limit"
            )


def check_rest_frequency(sc: Scenario, X: np.ndarray, angle: float, where: str) -> None:
    """Raise InfeasibleError if no static tension set at the rest pose X (the start or the end:
    exactly at home) gives a lowest frequency of at least ``limits.min_frequency_hz``. Holds are
    left to the solve: their position is free, and moving the model changes its stiffness."""
    from .frequency import best_static
    from .guess import aero_wrench

    f_min = sc.limits.min_frequency_hz
    w = aero_wrench(sc.robot, X[None, :], sc.wind_speed, sc.aero_data)[0]
    best = best_static(sc, X, w)
    if best is None or best[0] >= f_min:
        return
    upper, achieved, _ = best
    raise InfeasibleError(
        f"minimum frequency: the lowest rigid-body mode at {sc.sweep.axis} "
        f"{math.degrees(angle):.2f} deg ({where}, home position, where the plan is at rest) is at "
        f"most {upper:.3f} Hz for every tension set within the limits that holds the model still "
        f"(best found {achieved:.3f} Hz), below limits.min_frequency_hz {f_min:g} Hz "
        f"[{sc.source}]"
    )


def violations(nlp: NLP, out: dict, data: dict) -> dict:
    """Constraint and bound violations of a solver's final iterate, by group."""
    g, x = out["g"], out["x"]
    lbg, ubg, lbx, ubx = data["lbg"], data["ubg"], data["lbx"], data["ubx"]
    vg = np.maximum(lbg - g, g - ubg).clip(min=0)
    vx = np.maximum(lbx - x, x - ubx).clip(min=0)
    eq = vg[nlp.ig_eq]
    return {
        "g": vg,
        "x": vx,
        "eq": eq,
        "t": vg[nlp.ig_t],
        "v": vg[nlp.ig_v],
        "c": vg[nlp.ig_c],
        "f": vg[nlp.ig_f],
        "max": float(max(vg.max(initial=0), vx.max(initial=0))),
    }


def _where(sc: Scenario, lay: Layout, nlp: NLP, x: np.ndarray, data: dict, k: int, q: int) -> str:
    """'t = 3.21 s (pitch 12.3 deg, move 2 from -35 to -25 deg)' for interval k, check point q."""
    h_fixed = data["p"][: len(nlp.fixed_phases)]
    h_of = {ph: h_fixed[j] for j, ph in enumerate(nlp.fixed_phases)}
    h_of.update({ph: x[nlp.ih[j]] for j, ph in enumerate(nlp.free_phases)})
    h = np.array([h_of[int(nlp.phase_of[i])] for i in range(nlp.K)])
    t = float(np.sum(h[:k]) + nlp.check_tau[q] * h[k])
    ax = AXES[sc.sweep.axis]
    if q == 0:
        ang = x[nlp.iz[k, ax]]
    elif q <= nlp.d:
        ang = x[nlp.iZ[k, q - 1, ax]]
    else:
        ang = x[nlp.iz[k + 1, ax]]
    ph = lay.phases[int(nlp.phase_of[k])]
    i_kind = sum(1 for p in lay.phases[: int(nlp.phase_of[k]) + 1] if p.kind == ph.kind)
    desc = (
        f"hold {i_kind} at {math.degrees(ph.start):.1f} deg"
        if ph.kind == "hold"
        else f"{'move' if ph.kind == 'move' else 'sweep'}"
        + (f" {i_kind}" if len(lay.phases) > 1 else "")
        + f" from {math.degrees(ph.start):.1f} to {math.degrees(ph.end):.1f} deg"
    )
    if lay.periodic:
        desc = "oscillation"
    return f"t = {t:.3f} s ({sc.sweep.axis} {math.degrees(ang):.2f} deg, {desc})"


def _describe_x(sc: Scenario, nlp: NLP, i: int, high: bool) -> tuple[str, int, int]:
    """Name of the bound on x[i] and its (interval, check point)."""
    names = sc.robot.geometry.wire_names
    lim = sc.limits
    hit = np.argwhere(nlp.itau == i)
    if hit.size:
        k, w = hit[0]
        val = lim.actuator_max[w] if high else lim.actuator_min[w]
        return (
            f"actuator force limit: wire {w + 1} ({names[w]}) at its "
            f"{'maximum' if high else 'minimum'} {val:g} N (limits.actuator_"
            f"{'max' if high else 'min'})",
            int(k),
            0,
        )
    if np.any(nlp.ih == i):
        return ("phase duration: a step length reached its bound (sweep too long/short)", 0, 0)
    for arr, off in ((nlp.iz, 0), (nlp.iZ, 1)):
        hit = np.argwhere(arr == i)
        if hit.size:
            k, c = int(hit[0][0]), int(hit[0][-1])
            q = 0 if off == 0 else int(hit[0][1]) + 1
            if k == nlp.K:
                k, q = nlp.K - 1, nlp.m - 1
            comp = _NAMES[c % 6] + (" rate" if c >= 6 else "")
            if c >= 6:
                return (
                    f"stillness during a hold: {comp} at its still_tolerance "
                    f"{sc.sweep.still_tolerance:g}",
                    k,
                    q,
                )
            if c == AXES[sc.sweep.axis]:
                return (
                    f"attitude reference: {comp} at the edge of its tolerance band "
                    f"(sweep.tolerance_deg / angle_tolerance_deg, or the attitude limits)",
                    k,
                    q,
                )
            return f"position/attitude box: {comp} at its [limits] bound", k, q
    hit = np.argwhere(nlp.ia == i)
    k, q = (int(hit[0][0]), int(hit[0][1])) if hit.size else (0, 0)
    return "rest at the ends of the sweep (zero acceleration)", k, q


def _describe_g(sc: Scenario, nlp: NLP, i: int, high: bool) -> tuple[str, int, int]:
    names = sc.robot.geometry.wire_names
    lim = sc.limits
    hit = np.argwhere(nlp.ig_c == i)
    if hit.size:
        k, q, c = (int(v) for v in hit[0])
        return (
            f"clearance: {nlp.clearance.labels[c]} below limits.clearance_min "
            f"{lim.clearance_min:g} m",
            k,
            q,
        )
    hit = np.argwhere(nlp.ig_f == i)
    if hit.size:
        k, q, _ = (int(v) for v in hit[0])
        return (
            f"minimum frequency: the lowest rigid-body mode below limits.min_frequency_hz "
            f"{lim.min_frequency_hz:g} Hz",
            k,
            q,
        )
    for arr, what in ((nlp.ig_t, "tension"), (nlp.ig_v, "wire speed")):
        hit = np.argwhere(arr == i)
        if hit.size:
            k, q, w = (int(v) for v in hit[0])
            if what == "tension":
                val = lim.tension_max[w] if high else lim.tension_min[w]
                return (
                    f"tension limit: wire {w + 1} ({names[w]}) "
                    f"{'above its maximum' if high else 'below its minimum'} {val:g} N",
                    k,
                    q,
                )
            return (
                f"wire speed limit: wire {w + 1} ({names[w]}) at "
                f"{lim.wire_speed_max:g} m/s (limits.wire_speed_max)",
                k,
                q,
            )
    k, kind = nlp.ig_tag[i]
    return f"{kind} constraints", int(k), 0


def raise_failure(
    sc: Scenario, lay: Layout, nlp: NLP, out: dict, data: dict, stats: dict, viol: dict
) -> None:
    """Raise InfeasibleError (or SolverError) describing why the solve failed."""
    x, g = out["x"], out["g"]
    status = str(stats["status"])
    ineq = np.concatenate([nlp.ig_t.ravel(), nlp.ig_v.ravel(), nlp.ig_c.ravel(), nlp.ig_f.ravel()])
    v_in = viol["g"][ineq]
    if viol["max"] <= 1e-5:
        raise SolverError(
            f"{stats['solver']} stopped with status {status} after "
            f"{stats['iterations']} iterations on a feasible point; raise "
            f"solver.max_iter or loosen solver.tol"
        )

    def where(k: int, q: int) -> str:
        return _where(sc, lay, nlp, x, data, k, q)

    physical = _hardest_limit(sc, nlp, out)
    if v_in.size and v_in.max() > 1e-4:
        i = int(ineq[np.argmax(v_in)])
        name, k, q = _describe_g(sc, nlp, i, g[i] > data["ubg"][i])
        amount = float(v_in.max())
        extra = ""
    else:
        # the dynamics took the violation: the binding inequality has the largest multiplier
        lam_g = np.abs(out["lam_g"])
        lam_g[nlp.ig_eq] = 0.0
        lam_x = np.abs(out["lam_x"])
        lam_x[data["lbx"] == data["ubx"]] = 0.0
        if lam_g.max(initial=0) >= lam_x.max(initial=0) and lam_g.size:
            i = int(np.argmax(lam_g))
            name, k, q = _describe_g(sc, nlp, i, out["lam_g"][i] > 0)
        else:
            i = int(np.argmax(lam_x))
            name, k, q = _describe_x(sc, nlp, i, out["lam_x"][i] > 0)
        amount = float(viol["eq"].max())
        name += "; the dynamics cannot be met with it"
        extra = ""
        if physical is not None and not name.startswith(physical[0].split(":")[0]):
            extra = f"; limit working hardest: {physical[0]} at {where(physical[1], physical[2])}"
    raise InfeasibleError(
        f"{name}, binding at {where(k, q)}{extra} "
        f"(largest violation {amount:.3g}; {stats['solver']} status {status}"
        + (
            ", not proven: the solver stopped at solver.max_iter"
            if "Maximum_Iter" in status
            else ""
        )
        + ")"
        f" [{sc.source}]"
    )


def _hardest_limit(sc: Scenario, nlp: NLP, out: dict) -> tuple[str, int, int] | None:
    """The tension, wire-speed, clearance, frequency or actuator-force limit with the largest
    multiplier, if any."""
    lam_g, lam_x = np.abs(out["lam_g"]), np.abs(out["lam_x"])
    cands = []
    for arr in (nlp.ig_t, nlp.ig_v, nlp.ig_c, nlp.ig_f):
        if not arr.size:
            continue
        i = int(arr.ravel()[np.argmax(lam_g[arr.ravel()])])
        cands.append((lam_g[i], "g", i))
    i = int(nlp.itau.ravel()[np.argmax(lam_x[nlp.itau.ravel()])])
    cands.append((lam_x[i], "x", i))
    lam, kind, i = max(cands)
    if lam <= 1e-9:
        return None
    if kind == "g":
        return _describe_g(sc, nlp, i, out["lam_g"][i] > 0)
    return _describe_x(sc, nlp, i, out["lam_x"][i] > 0)


#: Samples per collocation interval of the clearance check between the nodes.
CLEARANCE_SAMPLES = 10
#: Tolerance of that check (m): the NLP meets the rows at the check points to its own tolerance.
CLEARANCE_TOL = 1e-4


def check_clearance(sc: Scenario, plan, nlp: NLP | None = None) -> None:
    """Exact clearances along the plan on a fine grid (``CLEARANCE_SAMPLES`` per interval,
    meshes included); recorded in ``plan.stats`` (``clearance_min`` m, ``clearance_pair``,
    ``clearance_time`` s). With ``limits.clearance_min`` set, a plan whose clearance falls below
    it between the nodes raises :class:`InfeasibleError` naming the pair and the time."""
    g = sc.robot.geometry
    if not g.shapes and g.tunnel is None and not np.any(g.cable_diameter > 0):
        if sc.limits.clearance_min is None:
            return
    s = np.linspace(0.0, 1.0, CLEARANCE_SAMPLES, endpoint=False)
    t = np.concatenate([(plan.t[:-1, None] + s * np.diff(plan.t)[:, None]).ravel(), plan.t[-1:]])
    X = plan.sample(t)[0]
    c = sc.robot.clearances(X)
    k = int(np.argmin(c.minimum))
    plan.stats["clearance_min"] = float(c.minimum[k])
    plan.stats["clearance_pair"] = c.closest[k]
    plan.stats["clearance_time"] = float(t[k])
    cmin = sc.limits.clearance_min
    if cmin is not None and c.minimum[k] < cmin - CLEARANCE_TOL:
        ax = AXES[sc.sweep.axis]
        meshes = [s.name for s in g.shapes if s.kind == "mesh"]
        label = c.closest[k]
        rows = () if nlp is None or nlp.clearance is None else nlp.clearance.labels
        wall = label.endswith(" - tunnel wall")
        constrained = any(
            r.startswith(label.removesuffix(" - tunnel wall") + " point") if wall else r == label
            for r in rows
        )
        if any(f"shape {m!r}" in label for m in meshes):
            why = "on a mesh shape, which the planner does not constrain (use primitives)"
        elif nlp is not None and not constrained:
            why = (
                "on a pair the planner did not constrain (more than "
                f"{100 * CLEARANCE_SCREEN:g} cm from the limit along the reference at the home "
                "position, but the plan moved the model close)"
            )
        else:
            why = "between the collocation nodes; use more intervals"
        raise InfeasibleError(
            f"clearance: {c.closest[k]} is {1e3 * c.minimum[k]:.2f} mm at t = {t[k]:.3f} s "
            f"({sc.sweep.axis} {math.degrees(X[k, ax]):.2f} deg), below limits.clearance_min "
            f"{1e3 * cmin:g} mm {why} [{sc.source}]"
        )
