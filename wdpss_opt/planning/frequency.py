"""The lowest rigid-body mode along a plan: the smooth NLP rows, the screen, the checks.

``[limits] min_frequency_hz = f_min`` asks that the lowest natural frequency of the model on its
elastic wires, winches locked at the tensions the plan has at that instant
(:mod:`wdpss_opt.model.stiffness`), stays at least ``f_min`` along the sweep. With
``S(X, t)`` the mass-normalised body-frame stiffness (eigenvalues ``omega^2``, rad^2/s^2) and
``c = (2 pi f_min)^2`` that is the matrix inequality ``sym(S) - c I >= 0`` (positive
semidefinite), ``sym(S) = (S + S^T) / 2`` as ``robot.modes`` uses.

**The smooth bound** (:func:`pivot_function`): the six pivots ``d_k`` of the LDL^T factorisation
without pivoting of ``M = (sym(S) - c I) / c`` (``d_k = minor_k / minor_k-1``, the Schur
complements of Sylvester's criterion), each kept ``>= PIVOT_MIN``. All pivots positive is
equivalent to M positive definite, so the rows are exact: a point that meets them has its lowest
frequency above ``f_min`` (by a factor ``sqrt(1 + lambda_min(M))``, about ``1 + PIVOT_MIN / 2``
where one binds). On the positive-definite set each pivot is a smooth (rational) function of X
and t, concave in the tensions (a Schur complement of a matrix affine in t), scaled like the
shifted eigenvalues ``omega_i^2 / c - 1`` (dimensionless, between the smallest and the largest);
the polynomial alternatives (leading minors, the characteristic polynomial's coefficients) are
smooth everywhere but scale like products of six such numbers (1e5 on the paper rig).

The rows sit at every collocation check point, with the tensions the NLP computes there
(``tensions_implicit`` of the node's pose, rate, acceleration and tau: both sides of every jump
of tau). Their second derivatives are left out of the Lagrangian Hessian (a Gauss-Newton
treatment of these rows only: the Hessian of ``S`` through the tension dynamics is 380 000 SX
instructions per check point, 13 times the rest of an interval's Hessian); IPOPT still converges
to a KKT point of the exact rows, in a few more iterations.

The screen (:func:`needs_rows`): without any pose on the swept range (home position) whose lowest
frequency, over every tension set within the tension limits, comes within ``SCREEN`` of
``f_min``, the NLP carries no frequency rows at all (the plan is then the unconstrained one) and
the checks after the solve still apply. The tension box minimum is exact: the stiffness is a sum
of per-wire terms, each a function of its own tension, and its lowest eigenvalue is concave in
the tensions, so the minimum over the box is at one of its 2^n corners.

Before the solve, :func:`best_static` bounds the lowest frequency any static tension set can give
at a rest pose (a cutting-plane LP: Kelley's method on the concave ``lambda_min``); after it,
:func:`check_plan` evaluates ``robot.modes`` at every check point (``plan.stats``) and on a
dense grid between them.
"""

from __future__ import annotations

import itertools
import math

import casadi as ca
import numpy as np
from scipy.optimize import linprog

from ..errors import InfeasibleError
from ..model import Robot
from ..model.stiffness import frequency_hz, omega_squared
from ..scenario import AXES, Scenario

#: Lower bound of every pivot row (dimensionless, units of ``omega^2 / c - 1``): strictly
#: positive, so the rows imply positive definiteness (the frequency ``>= f_min``) exactly.
PIVOT_MIN = 1e-6
#: Frequency rows are left out of the NLP when the tension-box lower bound along the swept range
#: stays above ``(1 + SCREEN) f_min`` (a relative margin: 1 cm of position moves the paper rig's
#: lowest frequency by about 1 %, the default 0.2 m position box about 20 %).
SCREEN = 0.2
#: Angles per corner of the position box in the screen.
CORNER_ANGLES = 31
#: Samples per collocation interval of the dense check between the check points.
SAMPLES = 10
#: Relative tolerance of the checks after the solve: at the check points the rows hold to IPOPT's
#: tolerance; between them the frequency may dip below ``f_min`` by this much.
TOL_NODES = 1e-6
TOL_DENSE = 2e-3
#: Most wires for which the screen enumerates the tension box's corners (2^n of them); above it
#: the screen uses Weyl's bound, a lower bound that is never tighter.
CORNERS_MAX_WIRES = 10


def pivot_function(robot: Robot) -> ca.Function:
    """``(X (6), t (n), c) -> d (6)``: the LDL^T pivots, without pivoting, of
    ``(sym(S(X, t)) - c I) / c`` (dimensionless; all > 0 iff the lowest mode is above
    ``sqrt(c) / 2 pi`` Hz). SX, built once per robot."""

    def build() -> ca.Function:
        X, t, c = ca.SX.sym("X", 6), ca.SX.sym("t", robot.n_wires), ca.SX.sym("c")
        S = robot.functions["stiffness"](X, t)[1]
        M = (0.5 * (S + S.T) - c * ca.SX.eye(6)) / c
        W = [[M[i, j] for j in range(6)] for i in range(6)]
        piv = []
        for k in range(6):  # Gaussian elimination on the symmetric matrix: d_k = Schur pivot
            d = W[k][k]
            piv.append(d)
            for i in range(k + 1, 6):
                f = W[i][k] / d
                for j in range(i, 6):
                    W[i][j] = W[i][j] - f * W[k][j]
                    W[j][i] = W[i][j]
        return ca.Function(
            "frequency_pivots", [X, t, c], [ca.vertcat(*piv)], ["X", "t", "c"], ["d"]
        )

    return robot.derived(("frequency_pivots",), build)


# ------------------------------------------------------------------ per-wire decomposition
def _wire_terms(robot: Robot, X: np.ndarray, lo: np.ndarray, hi: np.ndarray):
    """``sym(S)`` at the tensions ``hi`` and its change when wire i alone goes to ``lo[i]``:
    (P, 6, 6) and (P, n, 6, 6) at the P poses X. Exact (the stiffness is a sum of one term per
    wire, each a function of its own tension, plus gravity's)."""
    P, n = X.shape[0], robot.n_wires
    T = np.repeat(hi[None, :], n + 1, axis=0)
    T[np.arange(1, n + 1), np.arange(n)] = lo
    Xs = np.repeat(X, n + 1, axis=0)
    S = robot.call("stiffness", Xs, np.tile(T, (P, 1)))[1].reshape(P, n + 1, 6, 6)
    S = 0.5 * (S + S.transpose(0, 1, 3, 2))
    return S[:, 0], S[:, 1:] - S[:, :1]


def box_lowest(robot: Robot, X: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Lower bound of the lowest ``omega^2`` (rad^2/s^2) at poses X (P, 6) over every tension set
    in the box ``lo <= t <= hi`` (N): exact (the box's corners) for up to CORNERS_MAX_WIRES
    wires, Weyl's bound above."""
    S_hi, D = _wire_terms(robot, X, lo, hi)
    n = robot.n_wires
    if n > CORNERS_MAX_WIRES:
        dmin = np.linalg.eigvalsh(D)[..., 0]
        return np.linalg.eigvalsh(S_hi)[:, 0] + np.minimum(dmin, 0.0).sum(axis=1)
    corners = np.array(list(itertools.product((0.0, 1.0), repeat=n)))  # (2^n, n): 1 = at lo
    Sc = S_hi[:, None] + np.einsum("cn,pnij->pcij", corners, D)
    return np.linalg.eigvalsh(Sc)[..., 0].min(axis=1)


def needs_rows(sc: Scenario, phases, points: int = 121) -> bool:
    """Whether the NLP needs the frequency rows: some pose on the sweep's angle range (home
    position, ``points`` angles; the 8 corners of the position box, CORNER_ANGLES angles) has
    a tension set within the limits whose lowest frequency is below
    ``(1 + SCREEN) min_frequency_hz``. False without the limit. A screen, not a proof (the
    lowest frequency need not be smallest at the box's corners): :func:`check_plan` checks the
    plan, and names a violation at a pose the screen left unconstrained."""
    f_min = sc.limits.min_frequency_hz
    if f_min is None:
        return False
    lo_a = min(min(p.start, p.end) for p in phases)
    hi_a = max(max(p.start, p.end) for p in phases)
    if sc.sweep.kind == "oscillation":
        lo_a = sc.sweep.angles[0] - sc.sweep.amplitude
        hi_a = sc.sweep.angles[0] + sc.sweep.amplitude
    lim = sc.limits
    X = np.tile(sc.robot.home, (points, 1))
    X[:, AXES[sc.sweep.axis]] = np.linspace(lo_a, hi_a, points)
    # the plan's position is free within the box: its 8 corners too, on a coarser angle grid
    box = zip(lim.position_min, lim.position_max, strict=True)
    corners = np.array(list(itertools.product(*box)))
    Xc = np.tile(sc.robot.home, (len(corners) * CORNER_ANGLES, 1))
    Xc[:, :3] = np.repeat(corners, CORNER_ANGLES, axis=0)
    Xc[:, AXES[sc.sweep.axis]] = np.tile(np.linspace(lo_a, hi_a, CORNER_ANGLES), len(corners))
    X = np.vstack([X, Xc])
    lo = lim.tension_min + lim.tension_margin
    hi = lim.tension_max - lim.tension_margin
    lam = box_lowest(sc.robot, X, lo, hi)
    return bool(lam.min() < omega_squared((1.0 + SCREEN) * f_min))


# ------------------------------------------------------------------ rest poses
def best_static(
    sc: Scenario, X: np.ndarray, w_ext: np.ndarray, iters: int = 60, rtol: float = 1e-7
) -> tuple[float, float, np.ndarray] | None:
    """The highest lowest frequency any static tension set gives at pose X: ``(upper_hz,
    achieved_hz, t)`` with ``t`` (n,) the best tension set found (``achieved_hz`` its lowest
    frequency) and ``upper_hz`` a proven upper bound over every t within the tension limits (and
    the actuator limits: at rest tau = t) with ``A t + w_grav + w_ext = 0``. None: no such t.

    Kelley's cutting planes on the concave ``lambda_min(S(t))``: maximise s subject to
    ``s <= v_j^T S(t) v_j`` for the eigenvectors v_j found so far (an LP), add the lowest
    eigenvector at the LP's answer, repeat. ``S`` is affine in the tensions while every wire is
    taut (the model at tensions > 0); a wire at 0 N is slack and only loses stiffness, so the LP
    bound stays an upper bound."""
    r, lim = sc.robot, sc.limits
    n = r.n_wires
    lo = np.maximum(lim.tension_min, lim.actuator_min) + lim.tension_margin
    hi = np.minimum(lim.tension_max, lim.actuator_max) - lim.tension_margin
    if np.any(lo > hi):
        return None
    A = r.structure_matrix(X)
    b = -(r.gravity_wrench(X) + w_ext)
    hi_pos = np.maximum(hi, 1e-3)
    delta = 0.5 * hi_pos  # S is affine in t while taut: any secant on (0, hi] gives the slope
    S_hi, D = _wire_terms(r, X[None, :], hi_pos - delta, hi_pos)
    S_hi, G = S_hi[0], -D[0] / delta[:, None, None]  # S(t) = S_hi + sum (t_i - hi_i) G_i

    def exact(t: np.ndarray) -> np.ndarray:
        S = r.call("stiffness", X[None, :], np.maximum(t, 0.0)[None, :])[1][0]
        return np.linalg.eigh(0.5 * (S + S.T))

    cuts = list(np.eye(6)) + list(np.linalg.eigh(S_hi)[1].T)
    best, t_best, upper = -np.inf, None, np.inf
    scale = max(abs(np.linalg.eigvalsh(S_hi)).max(), 1.0)
    for _ in range(iters):
        V = np.array(cuts)  # (m, 6)
        q0 = np.einsum("mi,ij,mj->m", V, S_hi, V) - np.einsum("mi,nij,mj->mn", V, G, V) @ hi_pos
        qt = np.einsum("mi,nij,mj->mn", V, G, V)
        c = np.zeros(n + 1)
        c[-1] = -1.0
        res = linprog(
            c,
            A_ub=np.hstack([-qt, np.ones((len(cuts), 1))]),
            b_ub=q0,
            A_eq=np.hstack([A, np.zeros((6, 1))]),
            b_eq=b,
            bounds=[(a, z) for a, z in zip(lo, hi, strict=True)] + [(None, None)],
            method="highs",
        )
        if res.status != 0:
            return (
                None
                if t_best is None
                else (float(frequency_hz(upper)), float(frequency_hz(best)), t_best)
            )
        t, s = res.x[:n], float(res.x[-1])
        upper = min(upper, s)
        lam, Y = exact(t)
        if lam[0] > best:
            best, t_best = float(lam[0]), t
        if upper - best <= rtol * scale:
            break
        cuts.append(Y[:, 0])
    return float(frequency_hz(upper)), float(frequency_hz(best)), t_best


# ------------------------------------------------------------------ after the solve
def check_points(nlp, out: dict, data: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Times (K, m) s, poses (K, m, 6) and tensions (K, m, n) N of the NLP's check points."""
    x, K, d = out["x"], nlp.K, nlp.d
    h_fixed = data["p"][: len(nlp.fixed_phases)]
    h_of = {ph: h_fixed[j] for j, ph in enumerate(nlp.fixed_phases)}
    h_of.update({ph: x[nlp.ih[j]] for j, ph in enumerate(nlp.free_phases)})
    h = np.array([h_of[int(nlp.phase_of[k])] for k in range(K)])
    tk = np.concatenate([[0.0], np.cumsum(h)])
    t = tk[:-1, None] + nlp.check_tau[None, :] * h[:, None]
    X = [x[nlp.iz[:-1, :6]]] + [x[nlp.iZ[:, j, :6]] for j in range(d)]
    if nlp.m > d + 1:  # Legendre: tau = 1 as well
        X.append(x[nlp.iz[1:, :6]])
    return t, np.stack(X, axis=1), out["g"][nlp.ig_t]


def check_plan(sc: Scenario, plan, nlp, out: dict, data: dict) -> None:
    """Lowest frequency at every check point into ``plan.stats`` (``lowest_frequency_hz``,
    ``lowest_frequency_time`` s, ``lowest_frequency_angle_deg``: the swept angle there); with
    ``limits.min_frequency_hz`` also on a dense grid between them (``SAMPLES`` per interval,
    tensions from the forward dynamics of the sampled state and tau), raising InfeasibleError
    naming the time and the angle where it falls below the limit (beyond TOL_NODES at the check
    points, TOL_DENSE between them)."""
    r, ax = sc.robot, AXES[sc.sweep.axis]
    t, X, T = check_points(nlp, out, data)
    f = r.modes(X.reshape(-1, 6), np.maximum(T.reshape(-1, r.n_wires), 0.0)).lowest_hz
    i = int(np.argmin(f))
    st = plan.stats
    st["lowest_frequency_hz"] = float(f[i])
    st["lowest_frequency_time"] = float(t.ravel()[i])
    st["lowest_frequency_angle_deg"] = math.degrees(float(X.reshape(-1, 6)[i, ax]))
    f_min = sc.limits.min_frequency_hz
    if f_min is None:
        return
    where, value, between = None, None, False
    if f[i] < f_min * (1.0 - TOL_NODES):
        where, value = (float(t.ravel()[i]), float(X.reshape(-1, 6)[i, ax])), float(f[i])
    else:
        from .guess import aero_wrench

        s = np.linspace(0.0, 1.0, SAMPLES, endpoint=False)
        td = np.concatenate(
            [(plan.t[:-1, None] + s * np.diff(plan.t)[:, None]).ravel(), plan.t[-1:]]
        )
        Xs, Xds, _, taus = plan.sample(td)
        w = aero_wrench(r, Xs, sc.wind_speed, sc.aero_data, Xds)  # the moving pose's wrench
        ts = r.tensions(Xs, Xds, taus, w)
        # a wire below 0 N between the nodes is slack: the stiffness model's t0 = 0
        fd = r.modes(Xs, np.maximum(ts, 0.0)).lowest_hz
        j = int(np.argmin(fd))
        st["lowest_frequency_dense_hz"] = float(fd[j])
        if fd[j] < f_min * (1.0 - TOL_DENSE):
            where, value, between = (float(td[j]), float(Xs[j, ax])), float(fd[j]), True
    if where is not None:
        why = (
            "between the collocation nodes; use more intervals"
            if between and nlp.ig_f.size
            else (
                "at a pose the planner did not constrain (the screen found the whole swept range "
                f"more than {100 * SCREEN:g} % above the limit at the home position and the "
                "corners of the position box, but the plan moved the model or its tensions away)"
                if not nlp.ig_f.size
                else "at a collocation check point"
            )
        )
        raise InfeasibleError(
            f"minimum frequency: the lowest rigid-body mode is {value:.3f} Hz at t = "
            f"{where[0]:.3f} s ({sc.sweep.axis} {math.degrees(where[1]):.2f} deg), below "
            f"limits.min_frequency_hz {f_min:g} Hz {why} [{sc.source}]"
        )
