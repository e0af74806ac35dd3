"""The collocation NLP: built once per (robot, problem shape), solved many times.

Decision variables, stage by stage (interval k = 0..K-1, then the final state):
``z_k = (X_k, Xd_k)`` (12) at the interval start, ``tau_k`` (n, constant on the interval),
``Z_kj`` (12 each) at the collocation nodes j = 1..d, and the accelerations ``a_kp`` (6 each) at
the *check points* p: tau = 0, the collocation nodes and, for Legendre, tau = 1. Free phase
durations enter as one step length h per phase, after the stages.

Lean form (``lean=True``, not the default): the acceleration is a variable only at the check
points that are not nodes (tau = 0, and tau = 1 for Legendre, where it jumps with tau); at the
nodes it is the derivative of the rate polynomial, ``a_j = sum_r C_rj Xd_r / h``, substituted;
with Radau ``z_k+1`` *is* the last node (:attr:`NLP.shared_end`: one variable, no continuity
row) and the wire-speed rows at tau = 0, which see the same state as the previous interval's
last node, are not repeated. The paper sweep goes from 8012 variables and 13 600 rows to 5012 and
9808, IPOPT's linear algebra falls by a third and a warm start takes 7 iterations instead of 11,
but an infeasible request takes IPOPT 4.5x as many iterations to detect (689 against 151 on the
notebook's 2 cm/s wire-speed case): docs/planning.md, "Where the time goes".

Constraints per interval: the collocation equations ``sum_r C_rj X_r = h Xd_j`` and
``sum_r C_rj Xd_r = h a_j`` (linear in the node values), the implicit Eq. 6 wrench residual
``robot.functions["residual"](X_p, Xd_p, a_p, tau_k, w_aero(X_p, V)) = 0`` at every check point
(no 6 x 6 solve in the NLP: this is what keeps the Hessian cheap), continuity
``z_{k+1} = sum_r D_r z_r`` (Legendre, or the stage form), and the path constraints at every
check point: tensions
``tensions_implicit`` within the limits and wire speeds ``wire_rates`` within +/- the maximum. The
checks at tau = 0 and 1 make the tension limits hold on both sides of every jump of tau. With
``limits.clearance_min`` set, the elementary clearances of
:func:`wdpss_opt.model.clearance.build_clearance_function` (wire-wire, wire-primitive,
shape-wall) are path rows at every check point as well. With ``limits.min_frequency_hz`` (and
the screen of :func:`wdpss_opt.planning.frequency.needs_rows`), the six LDL^T pivots of
``(sym(S) - omega_min^2 I) / omega_min^2`` (:func:`~wdpss_opt.planning.frequency.pivot_function`,
S the mass-normalised stiffness at the node's pose and tensions) are rows ``>= PIVOT_MIN`` at every
check point; their curvature is left out of the Lagrangian Hessian (see that module).

Stage form (``stages=True``, what fatrop needs): the smoothness term couples tau of neighbouring
intervals, which no stage structure allows. The stage form carries the previous interval's tau
as part of the state, ``x_k = (z_k, tp_k)`` with the gap row ``tp_{k+1} = tau_k``, and penalises
``|tau_k - tp_k|^2`` inside stage k (``tp_0`` is free, so the k = 0 term vanishes at the optimum):
the same optimum, with a block-banded Hessian.

Everything that varies between sweeps of one shape is a parameter (fixed step lengths, wind speed,
t_ref, the weights) or a bound (angles, references, limits), so re-solving never rebuilds.
"""

from __future__ import annotations

import inspect
import time
from pathlib import Path

import casadi as ca
import numpy as np

from ..errors import InputError
from ..model import Robot
from .collocation import coefficients, nodes
from .frequency import pivot_function
from .problem import Layout
from .progress import Monitor


def point_function(robot: Robot, wind: bool, aero_data: str | None = None) -> ca.Function:
    """``(X, Xd, a, tau, V) -> (residual 6, tensions n, wire speeds n)`` (one CSE'd SX Function)."""
    n = robot.n_wires
    X, Xd, a = ca.SX.sym("X", 6), ca.SX.sym("Xd", 6), ca.SX.sym("a", 6)
    tau, V = ca.SX.sym("tau", n), ca.SX.sym("V")
    f = robot.functions
    w = aero_model(robot, aero_data).casadi_function()(X, Xd, V) if wind else ca.SX.zeros(6)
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


def aero_model(robot: Robot, path: str | Path | None = None):
    """The aero model (shipped data unless ``path``) the planner uses with ``robot``, loaded once
    per robot and file (kept in the robot's store)."""
    from ..aero import AeroModel  # imported only when the wind is on

    key = None if path is None else str(path)
    return robot.derived(("aero_model", key), lambda: AeroModel.from_file(path))


class Vars:
    """Allocates named blocks of the decision vector in order, remembering their indices."""

    def __init__(self) -> None:
        self.n = 0

    def add(self, *shape: int) -> np.ndarray:
        size = int(np.prod(shape))
        idx = np.arange(self.n, self.n + size).reshape(shape, order="F" if len(shape) > 1 else "C")
        self.n += size
        return idx


def _ccs_index(n_rows: int, rows: np.ndarray, cols: np.ndarray):
    """Unique (row, col) pairs as a Sparsity and the nonzero position of every input pair."""
    key = cols.astype(np.int64) * n_rows + rows
    uniq, pos = np.unique(key, return_inverse=True)
    sp_rows, sp_cols = (uniq % n_rows).tolist(), (uniq // n_rows).tolist()
    return uniq, pos, sp_rows, sp_cols


class NLP:
    """The collocation NLP of one layout on one robot (see the module docstring).

    Index arrays (into x): ``iz`` (K+1, 12), ``itau`` (K, n), ``iZ`` (K, d, 12), ``ia``
    (K, m, 6), ``ih`` (n_free,); into g: ``ig_t``, ``ig_v`` (K, m, n), ``ig_c`` (K, m, nc)
    clearances, ``ig_f`` (K, m, 6 or 0) frequency pivots, ``ig_eq`` equalities, ``ig_tag``
    (interval, kind) per equality row for diagnosis.

    Parameters p: fixed step lengths (s), wind speed (m/s), t_ref (n, N), the weights (time,
    effort, smoothness) and, with the frequency rows, ``omega_min^2`` (rad^2/s^2) last.

    The NLP is an MX graph over one SX interval function mapped over the grid. Its derivatives
    are assembled from per-interval SX derivatives (Jacobian, Hessian of the interval's
    Lagrangian, gradient of its effort) scattered into the global sparsity, so building costs
    one small interval's AD and an evaluation costs K small dense-ish blocks; optionally those
    interval functions are compiled to C once and cached on disk (:mod:`.compiled`).
    """

    def __init__(
        self,
        robot: Robot,
        lay: Layout,
        compile: bool | None = None,
        stages: bool = False,
        lean: bool = False,
    ) -> None:
        t0 = time.perf_counter()
        self.robot, self.layout, self.stages, self.lean = robot, lay, stages, lean
        n, d, K = robot.n_wires, lay.degree, lay.K
        self.n, self.d, self.K = n, d, K
        tau_n = np.array(nodes(d, lay.scheme))
        self.check_tau = np.concatenate(
            [[0.0], tau_n[1:]] + ([[1.0]] if lay.scheme == "legendre" else [])
        )
        m = self.m = len(self.check_tau)
        self.phase_of = np.concatenate([[i] * p.K for i, p in enumerate(lay.phases)])
        self.free_phases = [i for i, p in enumerate(lay.phases) if p.free]
        self.fixed_phases = [i for i, p in enumerate(lay.phases) if not p.free]
        # lean: the accelerations are variables only at the check points that are not
        # collocation nodes (tau = 0 and, for Legendre, tau = 1); at the nodes they are the
        # derivative of the rate polynomial, sum_r C_rj Xd_r / h, substituted in the interval
        # function. With a free duration h is a variable and 1/h is hard on Newton (a dwell
        # took 127 iterations instead of 10): there they stay variables with h a_j = sum C Xd.
        self.substitute_a = lean and not self.free_phases
        self.free_a = (
            np.array([0] + ([m - 1] if m > d + 1 else [])) if self.substitute_a else np.arange(m)
        )
        self.C, self.D, self.B = coefficients(d, lay.scheme)
        # lean: Radau's last node is tau = 1, so z_k+1 *is* that node (one variable, no continuity
        # row). The stage form keeps them apart (fatrop's x_k+1 must follow u_k).
        self.shared_end = lean and lay.scheme == "radau" and not stages
        v = Vars()
        iz, itp, itau, iZ, ia = [v.add(12)], [], [], [], []
        for k in range(K):
            if k and not self.shared_end:
                iz.append(v.add(12))
            itp.append(v.add(n if stages else 0))
            itau.append(v.add(n))
            iZ.append(v.add(12, d).T)
            ia.append(v.add(6, len(self.free_a)).T)
            if self.shared_end:
                iz.append(iZ[-1][-1])
        if not self.shared_end:
            iz.append(v.add(12))
        itp.append(v.add(n if stages else 0))
        self.ih = v.add(len(self.free_phases))
        self.iz, self.itau, self.itp = np.array(iz), np.array(itau), np.array(itp)
        self.iZ, self.ia = np.array(iZ), np.array(ia)
        self.nx = v.n
        # parameters: fixed step lengths, wind speed, t_ref (n), weights (time, effort, smooth),
        # omega_min^2 (with the frequency rows)
        self.np_ = len(self.fixed_phases) + 1 + n + 3 + (1 if lay.frequency else 0)
        self._layout_maps(lay)
        self.F = self._interval_function(robot, lay)
        no_curv = self.rows_f_local if lay.frequency else None
        self.local = local_derivatives(self.F, self.GR.shape[0], compile, no_curv)
        self._build()
        self.symbolic_time = time.perf_counter() - t0
        self._solvers: dict = {}
        self.monitor = Monitor(self.nx, self.ng)  # IPOPT's iteration callback (see .progress)

    # ------------------------------------------------------------------ index maps
    def _layout_maps(self, lay: Layout) -> None:
        """Local-to-global maps of the interval function's variables and rows."""
        K, n, d, m = self.K, self.n, self.d, self.m
        cols = [
            np.concatenate(
                [self.iz[k], self.iz[k + 1], self.itau[k], self.iZ[k].ravel(), self.ia[k].ravel()]
            )
            for k in range(K)
        ]
        IW = np.array(cols).T  # (nw - 1, K) indices into x
        ih_xp = np.empty(K, int)  # index of each interval's h in vertcat(x, p)
        gi_h = np.full(K, -1)
        for k in range(K):
            ph = int(self.phase_of[k])
            if ph in self.free_phases:
                ih_xp[k] = gi_h[k] = self.ih[self.free_phases.index(ph)]
            else:
                ih_xp[k] = self.nx + self.fixed_phases.index(ph)
        self.IW, self.ih_xp = IW, ih_xp
        self.GI = np.vstack([IW, gi_h[None, :]])  # (nw, K), -1: a parameter, not in x
        self.nw = self.GI.shape[0]
        ne_f = (6 if self.substitute_a else 12) * d + 6 * m + 12  # interval function's equalities
        self.n_tp = n if self.stages else 0  # stage form: tp gap rows after the continuity rows
        self.neq_loc, self.nt_loc = ne_f + self.n_tp, n * m
        self.clearance = self.robot.clearance_function(lay.clearance) if lay.clearance else None
        nc = len(self.clearance.labels) if self.clearance is not None else 0
        nf = 6 if lay.frequency else 0
        # rows of the interval function: equalities, tensions, wire speeds, clearances, pivots
        o_t, o_v = ne_f, ne_f + n * m
        o_c = o_v + n * m
        o_f = o_c + nc * m
        nF = o_f + nf * m
        self.rows_f_local = o_f + np.arange(nf * m)
        drop = np.zeros((nF, K), bool)
        if self.shared_end:
            drop[:12, :] = True  # continuity: z_k+1 is the last node itself
            drop[o_v : o_v + n, 1:] = True  # wire speeds at tau = 0: the previous node's rows
        GR, ig_tp, r = np.full((nF, K), -1), np.zeros((K, self.n_tp), int), 0
        for k in range(K):  # g is stage-ordered (fatrop): interval k's rows, then the next's
            keep = np.nonzero(~drop[:, k])[0]
            n_cont = int(np.sum(keep < 12))
            GR[keep[:n_cont], k] = r + np.arange(n_cont)
            ig_tp[k] = r + n_cont + np.arange(self.n_tp)
            GR[keep[n_cont:], k] = r + n_cont + self.n_tp + np.arange(keep.size - n_cont)
            r += keep.size + self.n_tp
        self.GR, self.ig_tp, self.nF = GR, ig_tp, nF  # GR: global row of each local row, or -1
        self.ng = r + (12 if lay.periodic else 0)
        eq = GR[:ne_f]
        self.ig_eq = np.concatenate(
            [eq[eq >= 0], ig_tp.ravel(), r + np.arange(12 if lay.periodic else 0)]
        )
        self.ig_eq.sort()

        def rows(o: int, width: int) -> np.ndarray:
            return GR[o : o + width * m].T.reshape(K, m, width).copy()  # not a view of GR

        self.ig_t, self.ig_v = rows(o_t, n), rows(o_v, n)
        if self.shared_end:  # the dropped wire-speed rows name their twins
            self.ig_v[1:, 0] = self.ig_v[:-1, m - 1]
        self.ig_c, self.ig_f = rows(o_c, nc), rows(o_f, nf)
        self.ig_tag = [None] * self.ng
        for k in range(K):
            for i in np.concatenate([GR[GR[:, k] >= 0, k], ig_tp[k]]):
                self.ig_tag[i] = (k, "dynamics")
        for i in range(r, self.ng):
            self.ig_tag[i] = (K - 1, "periodicity")

    def _interval_function(self, robot: Robot, lay: Layout) -> ca.Function:
        """``(w, V, t_ref) -> (g_local, effort)`` of one interval (SX).

        ``w = (z_k, z_k+1, tau_k, vec Z_k, vec a_k, h)`` in the order of :attr:`GI` (``a_k``
        at the check points that are not collocation nodes: :attr:`free_a`);
        ``g_local = (continuity, collocation, residuals, tensions, wire speeds, clearances,
        frequency pivots)``; with the frequency rows ``t_ref`` carries ``omega_min^2`` last.
        """
        n, d, m = self.n, self.d, self.m
        C, D, B = self.C, self.D, self.B
        pf = point_function(robot, lay.wind, lay.aero_data)
        na = 6 * len(self.free_a)
        w = ca.SX.sym("w", 24 + n + 12 * d + na + 1)
        V, tref = ca.SX.sym("V"), ca.SX.sym("tr", n + (1 if lay.frequency else 0))
        piv = pivot_function(robot) if lay.frequency else None
        z0, z1, tau = w[0:12], w[12:24], w[24 : 24 + n]
        o = 24 + n
        Zc = ca.reshape(w[o : o + 12 * d], 12, d)
        a_free = ca.reshape(w[o + 12 * d : o + 12 * d + na], 6, len(self.free_a))
        h = w[-1]
        Zall = ca.horzcat(z0, Zc)  # 12 x (d+1)
        dZ = ca.mtimes(Zall, ca.DM(C))  # 12 x d: h * derivative at the nodes
        coll = ca.vec(dZ[0:6, :] - h * Zc[6:12, :])
        if self.substitute_a:
            A = ca.horzcat(a_free[:, 0], dZ[6:12, :] / h, a_free[:, 1:])  # 6 x m, check points
        else:
            A = a_free
            coll = ca.vertcat(coll, ca.vec(dZ[6:12, :] - h * A[:, 1 : d + 1]))
        states = [z0] + [Zc[:, j] for j in range(d)] + ([z1] if m > d + 1 else [])
        res, ts, lds, cs, fs, eff = [], [], [], [], [], 0
        for q, zq in enumerate(states):
            r, t, ld = pf(zq[0:6], zq[6:12], A[:, q], tau, V)
            res.append(r)
            ts.append(t)
            lds.append(ld)
            if self.clearance is not None:
                cs.append(self.clearance.function(zq[0:6]))
            if piv is not None:
                fs.append(piv(zq[0:6], t, tref[n]))
            if 1 <= q <= d:
                e = t - tref[:n] if lay.effort_kind == "tension" else tau
                eff += B[q - 1] * ca.sumsqr(e)
        cont = z1 - ca.mtimes(Zall, ca.DM(D))
        g = ca.vertcat(cont, coll, *res, *ts, *lds, *cs, *fs)  # gap-closing rows first (fatrop)
        return ca.Function("interval", [w, V, tref], [g, h * eff])

    # ------------------------------------------------------------------ NLP and derivatives
    def _build(self) -> None:
        K, n, nx, nw = self.K, self.n, self.nx, self.nw
        loc = self.local
        x, p = ca.MX.sym("x", nx), ca.MX.sym("p", self.np_)
        lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", self.ng)
        nfix = len(self.fixed_phases)
        V, tref, wts = p[nfix], p[nfix + 1 : nfix + 1 + n], p[nfix + 1 + n : nfix + 4 + n]
        if self.layout.frequency:
            tref = ca.vertcat(tref, p[nfix + 4 + n])
        xp = ca.vertcat(x, p)
        W = ca.vertcat(
            ca.reshape(x[self.IW.ravel(order="F").tolist()], nw - 1, K),
            ca.reshape(xp[self.ih_xp.tolist()], 1, K),
        )
        tau = ca.reshape(x[self.itau.ravel().tolist()], n, K)
        T = ca.sum2(W[-1, :])
        if self.stages:
            tp = ca.reshape(x[self.itp.ravel().tolist()], n, K + 1)
            smooth = ca.sumsqr(tau - tp[:, :K])
        else:
            smooth = ca.sumsqr(tau[:, 1:] - tau[:, :-1]) if K > 1 else ca.MX(0)
        f_simple = wts[0] * T + wts[2] * smooth
        periodic = self.layout.periodic
        per = x[self.iz[K].tolist()] - x[self.iz[0].tolist()] if periodic else ca.MX(0, 1)

        # values: g in global order = local rows scattered by GR (+ periodicity rows)
        gl, eff = loc["F"].map(K, "serial")(W, V, tref)
        # global rows gathered from the interval rows (column-major) and the tp gap rows
        nF = self.nF
        src = np.empty(self.ng - per.numel(), int)
        kept = self.GR >= 0
        src[self.GR[kept]] = (np.arange(nF)[:, None] + nF * np.arange(K)[None, :])[kept]
        src[self.ig_tp.ravel()] = nF * K + np.arange(self.ig_tp.size)
        parts = [ca.vec(gl)] + ([ca.vec(tp[:, 1:] - tau)] if self.stages else [])
        g_vals = ca.vertcat(ca.vertcat(*parts)[src.tolist()], per)
        ne_loc = src.size
        f = f_simple + wts[1] * ca.sum2(eff) / n
        self.nlp = {"x": x, "p": p, "f": f, "g": g_vals}
        self.time_fn = ca.Function("duration", [x, p], [T])

        # Jacobian of g: local nonzeros scattered (each global entry comes from one interval)
        jr, jc = loc["jac_rows"], loc["jac_cols"]
        R = self.GR[jr, :]  # (nnzJ, K)
        Cg = self.GI[jc, :]
        keep = ((Cg >= 0) & (R >= 0)).ravel(order="F")
        Rk, Ck = R.ravel(order="F")[keep], Cg.ravel(order="F")[keep]
        # constant entries: stage-form gap rows (+tp_k+1, -tau_k), periodicity (+z_K, -z_0)
        const_r, const_c, const_v = [np.zeros(0, int)], [np.zeros(0, int)], [np.zeros(0)]
        if self.n_tp:
            const_r += [self.ig_tp.ravel()] * 2
            const_c += [self.itp[1:].ravel(), self.itau.ravel()]
            const_v += [np.ones(self.ig_tp.size), -np.ones(self.ig_tp.size)]
        if periodic:
            const_r += [ne_loc + np.arange(12)] * 2
            const_c += [self.iz[K], self.iz[0]]
            const_v += [np.ones(12), -np.ones(12)]
        Rk, Ck = np.concatenate([Rk, *const_r]), np.concatenate([Ck, *const_c])
        uniq, pos, sr, sc = _ccs_index(self.ng, Rk, Ck)
        Jsp = ca.Sparsity.triplet(self.ng, nx, sr, sc)
        _, jnz = loc["jac"].map(K, "serial")(W, V, tref)
        src = ca.vertcat(ca.vec(jnz)[np.nonzero(keep)[0].tolist()], ca.DM(np.concatenate(const_v)))
        inv = np.empty(len(uniq), int)
        inv[pos] = np.arange(len(pos))
        J = ca.sparsity_cast(src[inv.tolist()], Jsp)
        self.jac_g = ca.Function("nlp_jac_g", [x, p], [g_vals, J], ["x", "p"], ["g", "jac_g_x"])

        # gradient of f: interval effort gradients summed into x, plus the simple terms
        _, ge = loc["grad"].map(K, "serial")(W, V, tref)  # (nw, K)
        gi = self.GI.ravel(order="F")
        kg = np.nonzero(gi >= 0)[0]
        Sg = ca.DM(ca.Sparsity.triplet(nx, nw * K, gi[kg].tolist(), kg.tolist()), 1.0)
        grad = wts[1] / n * ca.mtimes(Sg, ca.vec(ge)) + ca.gradient(f_simple, x)
        self.grad_f = ca.Function("nlp_grad_f", [x, p], [f, grad], ["x", "p"], ["f", "grad_f_x"])

        # Hessian of the Lagrangian (upper triangle): interval blocks + smoothness (constant)
        hr, hc = loc["hess_rows"], loc["hess_cols"]
        HR, HC = self.GI[hr, :], self.GI[hc, :]
        keepH = ((HR >= 0) & (HC >= 0)).ravel(order="F")
        a, b = HR.ravel(order="F")[keepH], HC.ravel(order="F")[keepH]
        rows, cols = np.minimum(a, b), np.maximum(a, b)
        s_r, s_c, s_v = _smooth_hessian(self.itau, self.itp if self.stages else None)
        rows_all, cols_all = np.concatenate([rows, s_r]), np.concatenate([cols, s_c])
        uniq, pos, sr, sc = _ccs_index(nx, rows_all, cols_all)
        Hsp = ca.Sparsity.triplet(nx, nx, sr, sc)
        # dropped local rows get a zero multiplier: their twin row carries the curvature
        GRx = np.where(self.GR >= 0, self.GR, self.ng).ravel(order="F")
        lam = ca.reshape(ca.vertcat(lam_g, 0)[GRx.tolist()], self.GR.shape[0], K)
        s_eff = lam_f * wts[1] / n
        hnz = loc["hess"].map(K, "serial")(W, V, tref, lam, s_eff)
        nL = len(rows)
        S = ca.DM(
            ca.Sparsity.triplet(len(uniq), nL, pos[:nL].tolist(), np.arange(nL).tolist()), 1.0
        )
        src_h = ca.vec(hnz)[np.nonzero(keepH)[0].tolist()]
        s_vals = np.zeros(len(uniq))
        np.add.at(s_vals, pos[nL:], s_v)  # (a DM from triplets would take values in CCS order)
        Ss = ca.DM(s_vals)
        Hnz = ca.mtimes(S, src_h) + lam_f * wts[2] * Ss
        H = ca.sparsity_cast(Hnz, Hsp)
        self.hess_lag = ca.Function(
            "nlp_hess_l",
            [x, p, lam_f, lam_g],
            [H],
            ["x", "p", "lam_f", "lam_g"],
            ["hess_gamma_x_x"],
        )

    # ------------------------------------------------------------------ solvers
    def solver(
        self,
        name: str,
        warm: bool,
        options: dict,
        max_iter: int,
        tol: float,
        verbose: bool,
        derivatives: str = "custom",
        max_time: float | None = None,
    ) -> ca.Function:
        """An nlpsol for this NLP, built on first use per (name, warm, options).

        ``derivatives`` (IPOPT): "custom" (the scattered interval derivatives), "casadi"
        (CasADi's AD through the mapped MX graph) or "expand" (the whole NLP expanded to one SX
        graph): the latter two are the benchmark's baselines. ``max_time`` (s): IPOPT's
        ``max_wall_time``; IPOPT also reports every iteration to :attr:`monitor` (the deadline
        of the whole plan and the progress hook, see :mod:`.progress`).
        """
        key = (
            name,
            warm,
            repr(sorted(options.items())),
            max_iter,
            tol,
            verbose,
            derivatives,
            max_time,
        )
        if key not in self._solvers:
            t0 = time.perf_counter()
            opts = solver_options(name, warm, options, max_iter, tol, verbose, max_time)
            if name == "ipopt":
                opts["iteration_callback"] = self.monitor
            if name == "ipopt" and derivatives == "custom":
                opts.update(jac_g=self.jac_g, grad_f=self.grad_f, hess_lag=self.hess_lag)
            elif name == "ipopt":
                opts["expand"] = derivatives == "expand"
            else:  # fatrop: x_k = (z_k, tp_k), u_k = (tau, Z, a); gap rows first in each stage
                self._check_stages()
                eq = np.zeros(self.ng, bool)
                eq[self.ig_eq] = True
                nu = self.nw - 1 - 24
                opts.update(
                    equality=eq.tolist(),
                    structure_detection="manual",
                    N=self.K,
                    nx=[12 + self.n_tp] * (self.K + 1),
                    nu=[nu] * self.K + [0],
                    ng=[self.GR.shape[0] - 12] * self.K + [0],
                )
            self._solvers[key] = (ca.nlpsol("plan", name, self.nlp, opts), time.perf_counter() - t0)
        return self._solvers[key]

    def _check_stages(self) -> None:
        """fatrop needs the stage form of a fixed-duration, open, Radau problem."""
        why = None
        if self.free_phases or self.layout.periodic:
            why = "only fixed-duration, non-periodic sweeps have the stage structure it needs"
        elif self.m > self.d + 1:
            why = "Legendre collocation checks tau = 1, which couples the next stage (use radau)"
        elif not self.stages:
            why = "the NLP was built without its stage form (nlp_for(..., stages=True))"
        if why:
            raise InputError(f"fatrop: {why}; use ipopt")


def _smooth_hessian(itau: np.ndarray, itp: np.ndarray | None = None):
    """Upper-triangle entries of the Hessian of sum_k |tau_k+1 - tau_k|^2 (unit weight), or of
    the stage form's sum_k |tau_k - tp_k|^2 when ``itp`` is given."""
    if itp is not None:
        a, b = itau.ravel(), itp[:-1].ravel()
        r = np.concatenate([a, b, np.minimum(a, b)])
        c = np.concatenate([a, b, np.maximum(a, b)])
        return r, c, np.concatenate([np.full(2 * a.size, 2.0), np.full(a.size, -2.0)])
    K = itau.shape[0]
    cnt = np.full(K, 2.0)
    if K == 1:
        return np.zeros(0, int), np.zeros(0, int), np.zeros(0)
    cnt[0] = cnt[-1] = 1.0
    r = [itau.ravel()]
    c = [itau.ravel()]
    v = [np.repeat(2.0 * cnt, itau.shape[1])]
    a, b = itau[:-1].ravel(), itau[1:].ravel()
    r.append(np.minimum(a, b))
    c.append(np.maximum(a, b))
    v.append(np.full(a.size, -2.0))
    return np.concatenate(r), np.concatenate(c), np.concatenate(v)


def local_derivatives(
    F: ca.Function,
    n_rows: int,
    compile: bool | None = None,
    no_curvature: np.ndarray | None = None,
) -> dict:
    """Per-interval value, Jacobian, effort gradient and Lagrangian Hessian.

    Returned with the (row, col) pattern of the Jacobian and of the Hessian's upper triangle,
    from a shipped or cached compiled library when there is one for exactly these functions
    (then nothing is differentiated symbolically here), else as SX Functions, compiled first if
    ``compile`` says so (see :mod:`.compiled`). Rows listed in ``no_curvature`` (local indices)
    enter the Hessian without their second derivatives (their multipliers are ignored there: a
    Gauss-Newton treatment of those rows).
    """
    from .compiled import maybe_compile

    keep = np.ones(n_rows, bool)
    if no_curvature is not None:
        keep[np.asarray(no_curvature, int)] = False
    out, patterns, info = maybe_compile(
        F,
        keep,
        lambda: derivative_functions(F, keep),
        inspect.getsource(derivative_functions),
        compile,
    )
    out["F"] = F  # values stay SX: casadi may differentiate them (e.g. final multipliers)
    out["compiled"], out["compile_time"], out["kernels"] = info.compiled, info.compile_time, info
    out.update(patterns)
    return out


def derivative_functions(F: ca.Function, keep: np.ndarray) -> tuple[dict, dict]:
    """The interval's SX derivative Functions and their patterns (rows with ``keep`` False get
    no curvature). Its source text is part of the kernels' hash: edit it and they are rebuilt."""
    w, V, tref = F.sx_in()
    g, eff = F(w, V, tref)
    J = ca.jacobian(g, w)
    jr, jc = J.sparsity().get_triplet()
    lam, s = ca.SX.sym("lam", keep.size), ca.SX.sym("s")
    rows = np.nonzero(keep)[0].tolist()
    L = ca.dot(lam[rows], g[rows]) + s * eff
    H = ca.triu(ca.hessian(L, w)[0])
    hr, hc = H.sparsity().get_triplet()
    fns = {
        "F": F,
        "jac": ca.Function("interval_jac", [w, V, tref], [g, ca.vertcat(*J.nonzeros())]),
        "grad": ca.Function("interval_grad", [w, V, tref], [eff, ca.gradient(eff, w)]),
        "hess": ca.Function("interval_hess", [w, V, tref, lam, s], [ca.vertcat(*H.nonzeros())]),
    }
    patterns = {"jac_rows": jr, "jac_cols": jc, "hess_rows": hr, "hess_cols": hc}
    return fns, {k: np.asarray(v, dtype=np.int64) for k, v in patterns.items()}


def solver_options(
    name: str,
    warm: bool,
    extra: dict,
    max_iter: int,
    tol: float,
    verbose: bool,
    max_time: float | None = None,
) -> dict:
    """Plugin options: quiet unless ``verbose``; warm starts keep the multipliers; ``max_time``
    (s) is IPOPT's ``max_wall_time`` (fatrop has no time option)."""
    if name == "ipopt":
        ip = {
            "print_level": 5 if verbose else 0,
            "sb": "yes",
            "max_iter": max_iter,
            "tol": tol,
            "acceptable_tol": max(tol, 1e-6),
            "mu_strategy": "adaptive",
            "linear_solver": "mumps",
            "mumps_pivot_order": 0,
        }
        if max_time is not None:
            ip["max_wall_time"] = float(max_time)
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
    # fatrop starts from mu_init = 1e2 by default: far from the central path of a good guess
    fo.update({"mu_init": 1e-5 if warm else 0.1})
    fo.update(extra)
    return {
        "fatrop": fo,
        "structure_detection": "auto",
        "print_time": False,
        "error_on_fail": False,
        "expand": True,
    }


def nlp_for(
    robot: Robot, lay: Layout, compile: bool | None = None, stages: bool = False, lean: bool = False
) -> NLP:
    """The NLP of (robot, layout shape), built once and cached per robot (see
    :mod:`.compiled` for ``compile``; ``stages``: the stage form fatrop needs; ``lean``: the
    form with fewer variables, see the module docstring)."""
    return robot.derived(
        ("nlp", lay.key, compile, stages, lean), lambda: NLP(robot, lay, compile, stages, lean)
    )
