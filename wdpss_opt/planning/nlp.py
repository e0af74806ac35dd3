"""The collocation NLP: built once per (robot, problem shape), solved many times.

Decision variables, stage by stage (interval k = 0..K-1, then the final state):
``z_k = (X_k, Xd_k)`` (12) at the interval start, ``tau_k`` (n, constant on the interval),
``Z_kj`` (12 each) at the collocation nodes j = 1..d, and the accelerations ``a_kp`` (6 each) at
the *check points* p: tau = 0, the collocation nodes and, for Legendre, tau = 1. Free phase
durations enter as one step length h per phase, after the stages.

Constraints per interval: the collocation equations ``sum_r C_rj X_r = h Xd_j`` and
``sum_r C_rj Xd_r = h a_j`` (linear in the node values), the implicit Eq. 6 wrench residual
``robot.functions["residual"](X_p, Xd_p, a_p, tau_k, w_aero(X_p, V)) = 0`` at every check point
(no 6 x 6 solve in the NLP: this is what keeps the Hessian cheap), continuity
``z_{k+1} = sum_r D_r z_r``, and the path constraints at every check point: tensions
``tensions_implicit`` within the limits and wire speeds ``wire_rates`` within +/- the maximum. The
checks at tau = 0 and 1 make the tension limits hold on both sides of every jump of tau.

Everything that varies between sweeps of one shape is a parameter (fixed step lengths, wind speed,
t_ref, the weights) or a bound (angles, references, limits), so re-solving never rebuilds.
"""

from __future__ import annotations

import time
import weakref

import casadi as ca
import numpy as np

from ..model import Robot
from .collocation import coefficients, nodes
from .problem import Layout

_CACHE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def point_function(robot: Robot, wind: bool) -> ca.Function:
    """``(X, Xd, a, tau, V) -> (residual 6, tensions n, wire speeds n)`` (one CSE'd SX Function)."""
    n = robot.n_wires
    X, Xd, a = ca.SX.sym("X", 6), ca.SX.sym("Xd", 6), ca.SX.sym("a", 6)
    tau, V = ca.SX.sym("tau", n), ca.SX.sym("V")
    f = robot.functions
    w = aero_function(robot)(X, V) if wind else ca.SX.zeros(6)
    r = f["residual"](X, Xd, a, tau, w)
    t = f["tensions_implicit"](X, Xd, a, tau)
    ldot = f["wire_rates"](X, Xd, a)[0]
    outs = ca.cse([r, t, ldot])
    return ca.Function(
        "collocation_point",
        [X, Xd, a, tau, V],
        outs,
        ["X", "Xd", "a", "tau", "V"],
        ["r", "t", "ldot"],
    )


_AERO: dict = {}


def aero_function(robot: Robot, path=None) -> ca.Function:
    """The aero model's ``aero_wrench(X, V)`` (shipped data unless ``path``), built once."""
    from ..aero import AeroModel  # layer 3; imported only when the wind is on

    key = None if path is None else str(path)
    if key not in _AERO:
        _AERO[key] = AeroModel.from_file(path).casadi_function()
    return _AERO[key]


class Vars:
    """Allocates named blocks of the decision vector in order, remembering their indices."""

    def __init__(self) -> None:
        self.syms: list[ca.SX] = []
        self.n = 0

    def add(self, name: str, *shape: int) -> tuple[ca.SX, np.ndarray]:
        size = int(np.prod(shape))
        s = ca.SX.sym(name, size)
        self.syms.append(s)
        idx = np.arange(self.n, self.n + size).reshape(shape, order="F" if len(shape) > 1 else "C")
        self.n += size
        return s, idx


class NLP:
    """The SX collocation NLP of one layout on one robot (see the module docstring).

    Index arrays (into x): ``iz`` (K+1, 12), ``itau`` (K, n), ``iZ`` (K, d, 12), ``ia``
    (K, m, 6), ``ih`` (n_free,); into g: ``ig_t``, ``ig_v`` (K, m, n), ``ig_eq`` equalities,
    ``ig_tag`` (interval, kind) per equality row for diagnosis.
    """

    def __init__(self, robot: Robot, lay: Layout) -> None:
        t0 = time.perf_counter()
        self.robot, self.layout = robot, lay
        n, d, K = robot.n_wires, lay.degree, lay.K
        self.n, self.d, self.K = n, d, K
        tau_n = np.array(nodes(d, lay.scheme))
        self.check_tau = np.concatenate(
            [[0.0], tau_n[1:]] + ([[1.0]] if lay.scheme == "legendre" else [])
        )
        m = self.m = len(self.check_tau)
        C, D, B = coefficients(d, lay.scheme)
        self.C, self.D, self.B = C, D, B
        self.phase_of = np.concatenate([[i] * p.K for i, p in enumerate(lay.phases)])
        free = [i for i, p in enumerate(lay.phases) if p.free]
        fixed = [i for i, p in enumerate(lay.phases) if not p.free]
        self.free_phases, self.fixed_phases = free, fixed

        v = Vars()
        z, tau, Zc, A = [], [], [], []
        iz, itau, iZ, ia = [], [], [], []
        for _ in range(K):
            s, i = v.add("z", 12)
            z.append(s)
            iz.append(i)
            s, i = v.add("tau", n)
            tau.append(s)
            itau.append(i)
            s, i = v.add("Z", 12, d)
            Zc.append(ca.reshape(s, 12, d))
            iZ.append(i.T)
            s, i = v.add("a", 6, m)
            A.append(ca.reshape(s, 6, m))
            ia.append(i.T)
        s, i = v.add("z", 12)
        z.append(s)
        iz.append(i)
        h_free, ih = v.add("h", len(free)) if free else (ca.SX(0, 1), np.zeros(0, int))
        self.iz, self.itau = np.array(iz), np.array(itau)
        self.iZ, self.ia, self.ih = np.array(iZ), np.array(ia), ih
        self.nx = v.n
        x = ca.vertcat(*v.syms)

        # parameters: fixed step lengths, wind speed, t_ref (n), weights (time, effort, smooth)
        p_h = ca.SX.sym("h_fixed", len(fixed))
        V, tref, wts = ca.SX.sym("V"), ca.SX.sym("t_ref", n), ca.SX.sym("weights", 3)
        p = ca.vertcat(p_h, V, tref, wts)
        self.np_ = p.numel()
        h_of_phase = {}
        for j, ph in enumerate(free):
            h_of_phase[ph] = h_free[j]
        for j, ph in enumerate(fixed):
            h_of_phase[ph] = p_h[j]

        F = self._interval_function(robot, lay)
        g_eq, g_t, g_v, tags = [], [], [], []
        effort, total_time = 0, 0
        for k in range(K):
            h = h_of_phase[int(self.phase_of[k])]
            eq, t, ld, e = F(z[k], z[k + 1], Zc[k], A[k], tau[k], h, V, tref)
            g_eq.append(eq)
            g_t.append(t)
            g_v.append(ld)
            tags += [(k, "dynamics")] * eq.numel()
            effort += e
            total_time += h
        smooth = sum(ca.sumsqr(tau[k + 1] - tau[k]) for k in range(K - 1))
        if lay.periodic:
            g_eq.append(z[K] - z[0])
            tags += [(K - 1, "periodicity")] * 12
        g_eq, g_t, g_v = ca.vertcat(*g_eq), ca.vertcat(*g_t), ca.vertcat(*g_v)
        ne, nt = g_eq.numel(), g_t.numel()
        self.ig_eq = np.arange(ne)
        self.ig_t = (ne + np.arange(nt)).reshape(K, m, n)
        self.ig_v = (ne + nt + np.arange(nt)).reshape(K, m, n)
        self.ig_tag = tags
        g = ca.vertcat(g_eq, g_t, g_v)
        self.ng = g.numel()
        f = wts[0] * total_time + wts[1] * effort / n + wts[2] * smooth
        self.nlp = {"x": x, "p": p, "f": f, "g": g}
        self.time_fn = ca.Function("phase_T", [x, p], [total_time])
        self.symbolic_time = time.perf_counter() - t0
        self._solvers: dict = {}

    def _interval_function(self, robot: Robot, lay: Layout) -> ca.Function:
        n, d, m = self.n, self.d, self.m
        C, D, B = self.C, self.D, self.B
        pf = point_function(robot, lay.wind)
        z0, z1 = ca.SX.sym("z0", 12), ca.SX.sym("z1", 12)
        Zc, A = ca.SX.sym("Z", 12, d), ca.SX.sym("a", 6, m)
        tau, h, V, tref = ca.SX.sym("tau", n), ca.SX.sym("h"), ca.SX.sym("V"), ca.SX.sym("tr", n)
        Zall = ca.horzcat(z0, Zc)  # 12 x (d+1)
        dZ = ca.mtimes(Zall, ca.DM(C))  # 12 x d: h * derivative at the nodes
        coll = ca.vertcat(
            ca.vec(dZ[0:6, :] - h * Zc[6:12, :]), ca.vec(dZ[6:12, :] - h * A[:, 1 : d + 1])
        )
        states = [z0] + [Zc[:, j] for j in range(d)] + ([z1] if m > d + 1 else [])
        res, ts, lds, eff = [], [], [], 0
        for q, zq in enumerate(states):
            r, t, ld = pf(zq[0:6], zq[6:12], A[:, q], tau, V)
            res.append(r)
            ts.append(t)
            lds.append(ld)
            if 1 <= q <= d:
                e = t - tref if lay.effort_kind == "tension" else tau
                eff += B[q - 1] * ca.sumsqr(e)
        cont = z1 - ca.mtimes(Zall, ca.DM(D))
        eq = ca.vertcat(coll, *res, cont)
        return ca.Function(
            "interval",
            [z0, z1, Zc, A, tau, h, V, tref],
            [eq, ca.vertcat(*ts), ca.vertcat(*lds), h * eff],
        )

    # ------------------------------------------------------------------ solvers
    def solver(
        self, name: str, warm: bool, options: dict, max_iter: int, tol: float, verbose: bool
    ) -> ca.Function:
        """An nlpsol for this NLP, built on first use per (name, warm, options)."""
        key = (name, warm, repr(sorted(options.items())), max_iter, tol, verbose)
        if key not in self._solvers:
            t0 = time.perf_counter()
            opts = solver_options(name, warm, options, max_iter, tol, verbose)
            self._solvers[key] = (ca.nlpsol("plan", name, self.nlp, opts), time.perf_counter() - t0)
        return self._solvers[key]


def solver_options(
    name: str, warm: bool, extra: dict, max_iter: int, tol: float, verbose: bool
) -> dict:
    """Plugin options: quiet unless ``verbose``; warm starts keep the multipliers."""
    if name == "ipopt":
        ip = {
            "print_level": 5 if verbose else 0,
            "sb": "yes",
            "max_iter": max_iter,
            "tol": tol,
            "acceptable_tol": max(tol, 1e-6),
            "mu_strategy": "adaptive",
            "linear_solver": "mumps",
        }
        if warm:
            ip.update(
                {
                    "warm_start_init_point": "yes",
                    "mu_init": 1e-5,
                    "warm_start_bound_push": 1e-8,
                    "warm_start_mult_bound_push": 1e-8,
                    "warm_start_slack_bound_push": 1e-8,
                }
            )
        ip.update(extra)
        return {"ipopt": ip, "print_time": False, "error_on_fail": False}
    fo = {"print_level": 5 if verbose else 0, "max_iter": max_iter, "tol": tol}
    fo.update(extra)
    return {
        "fatrop": fo,
        "structure_detection": "auto",
        "print_time": False,
        "error_on_fail": False,
        "expand": True,
    }


def nlp_for(robot: Robot, lay: Layout) -> NLP:
    """The NLP of (robot, layout shape), built once and cached per robot."""
    per_robot = _CACHE.setdefault(robot, {})
    if lay.key not in per_robot:
        per_robot[lay.key] = NLP(robot, lay)
    return per_robot[lay.key]
