"""The MPC's QP solved exactly: Riccati recursion + primal-dual active set on the tension rows.

The QP of :class:`wdpss_opt.control.mpc.MPC` (``docs/tracking.md``, "MPC QP by Riccati
recursion") in stage form, ``x_k = (dq_k, dqd_k)`` (12, chart coordinates: m, rad, m/s, rad/s),
``du_k`` (n, N, the actuator-force deviation), ``k = 0..H-1``:

    min  sum_{k=1}^{H} 1/2 x_k' Q_k x_k + sum_{k=0}^{H-1} 1/2 r |du_k|^2
    s.t. x_0 = x0,   x_{k+1} = Ad_k x_k + Bd_k du_k + e_k,
         lt_k <= v_k = C_k x_k + Tu_k du_k <= ut_k                     (tension deviations, N)

with ``Q_k = diag(q)`` for ``k < H``, ``Q_H = diag(q) + P_term``, ``C_k = [Tq_k Tqd_k]``, and
``Ad_k``, ``Bd_k``, ``e_k`` the semi-implicit Euler rows of the MPC (``e_k = (dt d^v_k + d^q_k,
d^v_k)``). ``Tu_k`` (dt/dtau) is invertible (condition number about 100 on the paper rig; checked,
:class:`~wdpss_opt.errors.SolverError` if not), so the tension deviations ``v_k`` can be the
inputs: ``du_k = G_k (v_k - C_k x_k)``, ``G_k = Tu_k^{-1}``, and

    x_{k+1} = Abar_k x_k + Bbar_k v_k + e_k,   Abar = Ad - Bd G C,  Bbar = Bd G
    stage cost 1/2 x'Qbar x + v'Sbar x + 1/2 v'Rbar v,
    Qbar = Q + r C'G'G C,  Sbar = -r G'G C,  Rbar = r G'G               (Q_0 = 0: x_0 is fixed)

with the box ``lt_k <= v_k <= ut_k`` as the only inequality. For a working set ``W`` (inputs
fixed at a bound, value ``b``) the problem is an equality-constrained LQ problem, solved by one
backward Riccati pass, ``V_k(x) = 1/2 x'P_k x + p_k'x + const``, ``P_H = Q_H``, ``p_H = 0``:

    s = P_{k+1} e_k + p_{k+1}
    Hxx = Qbar + Abar'P Abar,  Hux = Sbar + Bbar'P Abar,  Huu = Rbar + Bbar'P Bbar
    hx = Abar's,  hu = Bbar's
    free F: v_F = K_F x + k_F,  K_F = -Huu_FF^{-1} Hux_F,  k_F = -Huu_FF^{-1}(Huu_FW b + hu_F)
    fixed W: K_W = 0, k_W = b
    P_k = Hxx + Hux'K + K'Hux + K'Huu K,  p_k = hx + K'hu + Hux'k + K'Huu k

and a forward rollout from ``x_0``. The gradient of the Lagrangian with respect to ``v_k``,
``g_k = Huu v_k + Hux x_k + hu`` (the costate ``lambda_{k+1} = P_{k+1} x_{k+1} + p_{k+1}``
folded in), is zero on F and is the bound multiplier on W (OSQP's sign: ``y = -g``, > 0 at an
upper bound). The primal-dual active set step (Hintermueller, Ito, Kunisch 2002) takes the new
working set from ``z_i = v_i - g_i / Huu_ii`` (``g_i = 0`` for free inputs): below ``lt`` ->
lower, above ``ut`` -> upper, else free; an input with ``lt == ut`` (a failed wire) is always
fixed, and a warm start fixing an input at an infinite bound frees it. Each pass first checks
the KKT conditions to the tolerance ``tol = KKT_TOL (1 + max |v|)`` (N): free inputs within
``[lt - tol, ut + tol]``, ``g >= -tol Huu_ii`` on inputs at a lower bound (not ``lt == ut``),
``g <= tol Huu_ii`` at an upper one; when they hold the pass is the optimum (converged; this
also ends the LOWER/FREE alternation of a bound within rounding of the free optimum). Else the
working set is renewed. The primal-dual step can cycle on non-degenerate problems (a set
repeats after several passes, after 28 in one random case); when the new set equals one of the
last ``HISTORY`` sets, or after ``PDAS_PASSES`` passes, the solve goes on, for good, by single
pivots: only the first violated input (stage-major order) changes, by the same rule (Murty's
least-index rule, finite for an LCP with a P-matrix; here finite on every random box QP
tried, not proven for the box). A set repeated in that mode, or ``max_iter`` passes, stop the
solve with status "not converged" (the last iterate is returned).

What is cached. Between matrix refreshes the stage matrices are fixed, so :meth:`StageLQP.
set_stages` computes the substituted matrices and the Riccati factor of the empty working set
once (``P_k``, ``K_k``, ``Kf_k = -Huu^{-1} Bbar'``, ``Acl_k = Abar + Bbar K``); a pass with
stages ``> k`` free reuses them (``k_k = Kf s``, ``p_k = Acl's``), so a period with nothing
active costs one affine backward pass and one forward pass (here composed, once per refresh,
into one linear map of ``x0`` and ``e``: two matrix-vector products instead of 4 H small
ones, which numpy's per-call cost makes slower; the C runs the passes). A warm start is the
previous period's working set shifted by one stage (the last stage kept). The generated C
(``wdpss_opt/data/codegen/mpc_lqp.c``) is the same algorithm in the same order (it solves
with the Cholesky factor; numpy only here, no CasADi).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError, SolverError

__all__ = [
    "FREE",
    "LOWER",
    "UPPER",
    "TU_COND_MAX",
    "KKT_TOL",
    "HISTORY",
    "PDAS_PASSES",
    "LQPResult",
    "StageLQP",
    "shift_working_set",
]

NX = 12
FREE, LOWER, UPPER = 0, -1, 1
#: Largest accepted condition number (1-norm, as the C computes it) of a stage's Tu = dt/dtau.
TU_COND_MAX = 1e10
#: Relative KKT tolerance: ``tol = KKT_TOL (1 + max |v|)`` in N (1e-7 N at 100 N deviations).
KKT_TOL = 1e-9
#: Working sets remembered for the cycle check (the current one included).
HISTORY = 8
#: Primal-dual passes after which the solve goes on by single pivots.
PDAS_PASSES = 12


@dataclass(frozen=True, eq=False)
class LQPResult:
    """One solve: states ``x`` (H+1, 12), inputs ``du`` (H, n, N), tension deviations ``v``
    (H, n, N), bound multipliers ``y`` (H, n; OSQP's sign, 0 on free inputs), the working set
    ``ws`` (H, n: FREE, LOWER, UPPER; converged: the optimum's, else the next guess),
    ``iterations`` (Riccati passes), ``converged``."""

    x: np.ndarray
    du: np.ndarray
    v: np.ndarray
    y: np.ndarray
    ws: np.ndarray
    iterations: int
    converged: bool


def _check_pd(M: np.ndarray) -> None:
    """SolverError unless the symmetric M (or each of a stack) is positive definite."""
    try:
        np.linalg.cholesky(M)
    except np.linalg.LinAlgError:
        raise SolverError("lqp: a stage Hessian Huu is not positive definite") from None


def _chol_solve(M: np.ndarray, B: np.ndarray) -> np.ndarray:
    """``M^{-1} B`` for a symmetric positive definite M; SolverError if it is not (Cholesky)."""
    _check_pd(M)  # the check; numpy's LU solve is cheaper to call than cho_solve
    return np.linalg.solve(M, B)


class StageLQP:
    """The MPC's QP for one set of stage matrices (see the module docstring).

    Args:
        horizon: H; qdiag: the 12 state weights; r: input weight (> 0); P_term: the 12 x 12
        terminal cost added to ``diag(qdiag)`` at stage H.
    """

    def __init__(self, horizon: int, qdiag: np.ndarray, r: float, P_term: np.ndarray) -> None:
        self.H = int(horizon)
        self.Q = np.diag(np.asarray(qdiag, dtype=float))
        self.r = float(r)
        self.QH = self.Q + np.asarray(P_term, dtype=float)
        if self.Q.shape != (NX, NX) or self.QH.shape != (NX, NX) or not self.r > 0:
            raise InputError("lqp: qdiag needs 12 values, P_term 12 x 12, r > 0")
        if not (np.isfinite(self.QH).all() and np.isfinite(self.r)):
            raise InputError("lqp: qdiag, P_term: entries not finite")
        self._ready = False

    # ------------------------------------------------------------------ matrices
    def set_stages(self, Ad: np.ndarray, Bd: np.ndarray, C: np.ndarray, Tu: np.ndarray) -> None:
        """The stage matrices, (H, 12, 12), (H, 12, n), (H, n, 12), (H, n, n); computes the
        substituted stages and the empty-working-set Riccati factor (cached until the next
        call). SolverError if a Tu is singular or too ill-conditioned (1-norm condition number
        > TU_COND_MAX)."""
        self._ready = False  # a failed call leaves no stale stages behind
        H = self.H
        n = Tu.shape[-1]
        if Ad.shape != (H, NX, NX) or Bd.shape != (H, NX, n) or C.shape != (H, n, NX):
            raise InputError("lqp.set_stages: stage matrices of the wrong shape")
        cond = np.linalg.cond(Tu, 1)
        bad = np.nonzero(~(cond <= TU_COND_MAX))[0]
        if bad.size:
            k = int(bad[0])
            raise SolverError(
                f"lqp: Tu (dt/dtau) of stage {k} has condition number {cond[k]:.3g} "
                f"(> {TU_COND_MAX:g}): the tension rows cannot be the inputs"
            )
        G = np.linalg.inv(Tu)
        r = self.r
        GtG = np.einsum("kij,kil->kjl", G, G)
        self.n, self.G, self.C = n, G, C
        self.Abar = Ad - Bd @ G @ C
        self.Bbar = Bd @ G
        self.Rbar = r * GtG
        self.Sbar = -r * GtG @ C
        self.Qbar = np.array([self.Q if k else np.zeros((NX, NX)) for k in range(H)])
        self.Qbar = self.Qbar + r * np.einsum("kji,kjl->kil", C, GtG @ C)
        self._factor_free()
        self._ready = True

    def _factor_free(self) -> None:
        """Riccati factor of the empty working set: P_k, K_k, Kf_k, Acl_k, Huu_k, Hux_k."""
        H, n = self.H, self.n
        self.P0 = np.zeros((H + 1, NX, NX))
        self.K0 = np.zeros((H, n, NX))
        self.Kf0 = np.zeros((H, n, NX))
        self.Acl0 = np.zeros((H, NX, NX))
        self.Huu0 = np.zeros((H, n, n))
        self.Hux0 = np.zeros((H, n, NX))
        self.P0[H] = self.QH
        AB = np.concatenate([self.Abar, self.Bbar], axis=2)
        ABT = np.ascontiguousarray(AB.transpose(0, 2, 1))
        for k in range(H - 1, -1, -1):
            # [A B]' P [A B] holds A'PA, B'PA and B'PB (two products instead of five)
            M = ABT[k] @ (self.P0[k + 1] @ AB[k])
            Huu = self.Rbar[k] + M[NX:, NX:]
            Hux = self.Sbar[k] + M[NX:, :NX]
            sol = -np.linalg.solve(Huu, np.hstack([Hux, ABT[k, NX:]]))
            K = sol[:, :NX]
            Pk = self.Qbar[k] + M[:NX, :NX] + Hux.T @ K
            self.P0[k] = 0.5 * (Pk + Pk.T)
            self.K0[k], self.Kf0[k] = K, sol[:, NX:]
            self.Huu0[k], self.Hux0[k] = Huu, Hux
        self.Acl0 = self.Abar + self.Bbar @ self.K0
        _check_pd(self.Huu0)  # every stage (Rbar is PD, P_k >= 0): checked at once
        self.AclT0 = np.ascontiguousarray(self.Acl0.transpose(0, 2, 1))
        self.huu0 = np.einsum("kii->ki", self.Huu0).copy()
        self._free_maps()

    def _free_maps(self) -> None:
        """The empty working set's affine and forward passes composed into one linear map:
        ``x = Xx x0 + Xe e``, ``v = Vx x0 + Ve e`` (e flattened, H 12). The same passes as
        :meth:`riccati` with every input free, run once per refresh on the columns of the
        identity (numpy's per-call cost makes 2 H small products slower than two larger)."""
        H, n, ne = self.H, self.n, self.H * NX
        KF = np.zeros((H, n, ne))
        S_p = np.zeros((NX, ne))  # p_{k+1} as a map of e
        for k in range(H - 1, -1, -1):
            S = self.P0[k + 1] @ np.eye(NX, ne, NX * k) + S_p  # s_k = P e_k + p_{k+1}
            KF[k] = self.Kf0[k] @ S
            S_p = self.AclT0[k] @ S
        Xx = np.zeros((H + 1, NX, NX))
        Xe = np.zeros((H + 1, NX, ne))
        Vx = np.zeros((H, n, NX))
        Ve = np.zeros((H, n, ne))
        Xx[0] = np.eye(NX)
        for k in range(H):
            Vx[k] = self.K0[k] @ Xx[k]
            Ve[k] = self.K0[k] @ Xe[k] + KF[k]
            Xx[k + 1] = self.Abar[k] @ Xx[k] + self.Bbar[k] @ Vx[k]
            Xe[k + 1] = self.Abar[k] @ Xe[k] + self.Bbar[k] @ Ve[k] + np.eye(NX, ne, NX * k)
        self._maps = (
            Xx.reshape(-1, NX),
            Xe.reshape(-1, ne),
            Vx.reshape(-1, NX),
            Ve.reshape(-1, ne),
        )

    # ------------------------------------------------------------------ one working set
    def riccati(
        self, x0: np.ndarray, e: np.ndarray, ws: np.ndarray, lt: np.ndarray, ut: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The LQ problem with the inputs of ``ws`` fixed at their bounds: one backward pass
        and one forward rollout. Returns ``x`` (H+1, 12), ``v`` (H, n), ``g`` (H, n: the
        Lagrangian's gradient in v, zero on free inputs) and the stage's Huu diagonals."""
        H, n = self.H, self.n
        has_fixed = (ws != FREE).any(axis=1).tolist()
        if not any(has_fixed):  # the composed passes of the empty working set
            Xx, Xe, Vx, Ve = self._maps
            ef = e.ravel()
            x = (Xx @ x0 + Xe @ ef).reshape(H + 1, NX)
            v = (Vx @ x0 + Ve @ ef).reshape(H, n)
            return x, v, np.zeros((H, n)), self.huu0.copy()
        K: list = [None] * H
        kff = np.zeros((H, n))
        huu = self.huu0.copy()
        fixed_data: dict[int, tuple] = {}  # stage -> (Huu, Hux, hu) where inputs are fixed
        P, p = self.QH, np.zeros(NX)
        dirty = False
        for k in range(H - 1, -1, -1):
            s = P @ e[k] + p
            if not dirty and not has_fixed[k]:
                # the cached factor of the empty working set: only the affine terms
                K[k], kff[k] = self.K0[k], self.Kf0[k] @ s
                P, p = self.P0[k], self.AclT0[k] @ s
                continue
            dirty = True
            A, B = self.Abar[k], self.Bbar[k]
            hu = B.T @ s
            fixed = ws[k] != FREE
            PB = P @ B
            Huu = self.Rbar[k] + B.T @ PB
            Hux = self.Sbar[k] + PB.T @ A
            b = np.where(ws[k] == UPPER, ut[k], lt[k])
            Kk, kk = np.zeros((n, NX)), np.where(fixed, b, 0.0)
            F = np.nonzero(~fixed)[0]
            if F.size:
                W = np.nonzero(fixed)[0]
                rhs = np.hstack([Hux[F], (Huu[np.ix_(F, W)] @ b[W] + hu[F])[:, None]])
                sol = _chol_solve(Huu[np.ix_(F, F)], rhs)
                Kk[F], kk[F] = -sol[:, :NX], -sol[:, NX]
            HK = Hux.T @ Kk
            Pk = self.Qbar[k] + A.T @ P @ A + HK + HK.T + Kk.T @ Huu @ Kk
            p = A.T @ s + Kk.T @ hu + Hux.T @ kk + Kk.T @ (Huu @ kk)
            P = 0.5 * (Pk + Pk.T)
            K[k], kff[k], huu[k] = Kk, kk, np.diag(Huu)
            if has_fixed[k]:
                fixed_data[k] = (Huu, Hux, hu, fixed)
        x = np.zeros((H + 1, NX))
        v = np.zeros((H, n))
        g = np.zeros((H, n))
        x[0] = x0
        Abar, Bbar = self.Abar, self.Bbar
        for k in range(H):
            xk = x[k]
            v[k] = vk = K[k] @ xk + kff[k]
            if has_fixed[k]:
                Huu, Hux, hu, fixed = fixed_data[k]
                g[k] = np.where(fixed, Huu @ vk + Hux @ xk + hu, 0.0)
            x[k + 1] = Abar[k] @ xk + Bbar[k] @ vk + e[k]
        return x, v, g, huu

    # ------------------------------------------------------------------ the active set
    def _inputs(self, x0, e, lt, ut, ws0, max_iter) -> tuple[np.ndarray, ...]:
        """The arguments of :meth:`solve` as float arrays; InputError naming a bad one (the
        common, good case costs five reductions)."""
        H, n = self.H, self.n
        arrs = {"x0": x0, "e": e, "lt": lt, "ut": ut}
        shapes = {"x0": (NX,), "e": (H, NX), "lt": (H, n), "ut": (H, n)}
        for name in arrs:
            arrs[name] = a = np.asarray(arrs[name], dtype=float)
            if a.shape != shapes[name]:
                raise InputError(f"lqp.solve: {name} has shape {a.shape}, needs {shapes[name]}")
        x0, e, lt, ut = arrs.values()
        ok = (
            np.isfinite(x0).all()
            and np.isfinite(e).all()
            and (lt < np.inf).all()
            and (ut > -np.inf).all()
            and (lt <= ut).all()
        )
        if not ok:
            _bad_values(arrs)
        if isinstance(max_iter, bool) or int(max_iter) != max_iter or max_iter < 1:
            raise InputError(f"lqp.solve: max_iter must be an integer >= 1, not {max_iter!r}")
        if ws0 is None:
            return x0, e, lt, ut, np.zeros((H, n), dtype=np.int8)
        ws = np.asarray(ws0)
        w8 = ws.astype(np.int8) if ws.shape == (H, n) else None
        if w8 is None or not ((w8 == ws).all() and (np.abs(w8) <= 1).all()):
            raise InputError(f"lqp.solve: ws0 needs shape {(H, n)} and values -1, 0, 1")
        return x0, e, lt, ut, w8

    def solve(
        self,
        x0: np.ndarray,
        e: np.ndarray,
        lt: np.ndarray,
        ut: np.ndarray,
        ws0: np.ndarray | None = None,
        max_iter: int = 25,
    ) -> LQPResult:
        """The QP's optimum from ``x0`` (12), offsets ``e`` (H, 12) and tension-deviation
        bounds ``lt <= v <= ut`` (H, n, N, ``lt <= ut``; -inf / +inf: no bound, never NaN),
        starting from the working set ``ws0`` (H, n; None: all free) for at most ``max_iter``
        Riccati passes (see the module docstring for the stopping rules)."""
        if not self._ready:
            raise InputError("lqp.solve: no stage matrices (set_stages first)")
        x0, e, lt, ut, ws = self._inputs(x0, e, lt, ut, ws0, max_iter)
        equal = lt == ut
        ws[equal] = LOWER
        ws[((ws == LOWER) & (lt == -np.inf)) | ((ws == UPPER) & (ut == np.inf))] = FREE
        history = [ws.tobytes()]
        converged, pivot, it = False, False, 0
        while it < max_iter:
            x, v, g, huu = self.riccati(x0, e, ws, lt, ut)
            it += 1
            if not np.isfinite(v).all():
                break  # overflow: not converged, no set to pivot from
            tol = KKT_TOL * (1.0 + np.abs(v).max())
            bad = _violations(v, g, huu, ws, lt, ut, equal, tol)
            if not bad.any():
                converged = True
                break
            zi = v - g / huu
            new = np.where(zi < lt, LOWER, np.where(zi > ut, UPPER, FREE)).astype(np.int8)
            new[equal] = LOWER
            if not pivot and (new.tobytes() in history or it >= PDAS_PASSES):
                # a cycle (or too long): single pivots from here
                pivot, history = True, history[-1:]
            if pivot:  # only the first violated input takes the rule's value
                first = int(np.flatnonzero(bad)[0])
                rule, new = new, ws.copy()
                new.flat[first] = rule.flat[first]
            ws = new
            if pivot and ws.tobytes() in history:
                break  # single pivots repeat a set: give up (rounding)
            history = (history + [ws.tobytes()])[-HISTORY:]
        du = np.einsum("kij,kj->ki", self.G, v - np.einsum("kij,kj->ki", self.C, x[:-1]))
        return LQPResult(x, du, v, -g, ws, it, converged)


def _bad_values(arrs: dict[str, np.ndarray]) -> None:
    """InputError naming the first argument of :meth:`StageLQP.solve` with a bad value."""
    for name, a in arrs.items():
        if np.isnan(a).any():
            raise InputError(f"lqp.solve: {name} has NaN entries (no bound is +-inf)")
    for name in ("x0", "e"):
        if not np.isfinite(arrs[name]).all():
            raise InputError(f"lqp.solve: {name} is not finite")
    if np.isposinf(arrs["lt"]).any():
        raise InputError("lqp.solve: lt has an infinite entry of the wrong sign (+inf)")
    if np.isneginf(arrs["ut"]).any():
        raise InputError("lqp.solve: ut has an infinite entry of the wrong sign (-inf)")
    raise InputError("lqp.solve: lt, ut: a lower tension bound above its upper bound")


def _violations(v, g, huu, ws, lt, ut, equal, tol) -> np.ndarray:
    """(H, n) True where a KKT condition fails by more than ``tol`` (N): a free input outside
    ``[lt - tol, ut + tol]``, a lower-bound multiplier ``g < -tol Huu_ii`` (not ``lt == ut``),
    an upper-bound one ``g > tol Huu_ii``."""
    primal = (v < lt - tol) | (v > ut + tol)
    if not ws.any():  # all free (g = 0): the box only
        return primal
    primal &= ws == FREE
    low = (ws == LOWER) & ~equal & (g < -tol * huu)
    up = (ws == UPPER) & (g > tol * huu)
    return primal | low | up


def shift_working_set(ws: np.ndarray) -> np.ndarray:
    """The working set one period on: stage k takes stage k + 1's, the last stage kept."""
    return np.vstack([ws[1:], ws[-1:]])
