"""The paper's PD law, Eq. (7), exactly as published, with the null-space term v made explicit.

Eq. (7): ``tau = (J_p^T)^+ (K_P (X_d - X) + K_v (X_d_dot - X_dot) + F_g) + v`` with
``J_p^T v = 0``. The paper writes its dynamics with the right-hand side ``J_p^T tau - F_g``. In
our conventions (``docs/model.md``) the generalised force of tau is ``-J^T tau`` with
``J = dl/dX``, so the paper's Jacobian is ``J_p = -J = A^T diag(I, E)`` and the law reads

    tau0 = -(J^T)^+ Q,   Q = K_P (X_d - X) + K_v (X_d_dot - X_dot) + F_g,
    F_g  = -diag(I, E)^T (w_grav(X) + w_load),   (J^T)^+ = J (J^T J)^-1,

which gives ``-J^T tau0 = Q`` and the closed loop
``M(X) X_ddot + C X_dot = K_P e + K_v e_dot`` (plus any load-model error). F_g is the generalised
static load: for the paper rig (centre of mass at the reference point, no wind) it is exactly the
paper's ``(0, 0, m_p g, 0, 0, 0)``. Angle errors are wrapped to (-pi, pi]. Errors are Euler-angle
differences, as the paper's X is; the law is singular where E is (pitch +/-90 degrees).

The choice of v (the paper leaves it open): the smallest null-space term that keeps every wire
between its limits, ``v = argmin |v|^2`` s.t. ``J^T v = 0`` and
``t_min <= t(tau0) + v <= t_max``, where ``t(tau0) = tau0 + M l_ddot + B l_dot`` is the tension the
controller's model predicts at the measured state. A null-space term changes neither the motion nor
``l_ddot``, so ``t(tau0 + v) = t(tau0) + v`` exactly (in the model). With a basis N of the null
space this is the minimum-norm point of a polygon (n = 8: two dimensions); it is solved exactly by
enumerating the active sets of at most ``n - 6`` constraints (:func:`min_norm_nullspace`).
"""

from __future__ import annotations

import itertools
import math
from typing import Any

import casadi as ca
import numpy as np

from ..errors import InputError
from ..evaluators import FastFunction
from ..model import Robot
from ..rotations import wrap_angles_sym
from ..signals import ControllerStatus
from .base import Controller, check_option, gain_matrix

__all__ = [
    "PaperPD",
    "paper_pd_function",
    "paper_pd_v_function",
    "paper_pd_law_function",
    "min_norm_nullspace",
]


def pd_force_sym(robot: Robot, Kp: np.ndarray, Kv: np.ndarray, X, Xd, Xr, Xdr, w_load):
    """The generalised force of Eq. (7) and the matrices it acts through (SX, the one home of
    these formulas; :func:`paper_pd_function` and the generated C step both use it).

    Returns ``(J, E_full, Q)``: the length Jacobian ``J = -A^T diag(I, E)`` (n x 6), ``E_full =
    diag(I, E)`` and ``Q = K_P e + K_v e_dot + F_g``, ``F_g = -E_full^T (w_grav + w_load)``, ``e =
    X_ref - X`` with angle errors wrapped to (-pi, pi]. The law is ``tau0 = -(J^T)^+ Q``.
    """
    fns = robot.functions
    J = fns["length_jacobian_closed"](X)  # n x 6, -A^T diag(I, E)
    E = fns["euler_rate_map"](X)
    Ef = ca.diagcat(ca.DM.eye(3), E)
    Fg = -ca.mtimes(Ef.T, fns["gravity_wrench"](X) + w_load)
    e = Xr - X
    e = ca.vertcat(e[0:3], wrap_angles_sym(e[3:6]))
    Q = ca.mtimes(ca.DM(Kp), e) + ca.mtimes(ca.DM(Kv), Xdr - Xd) + Fg
    return J, Ef, Q


def _paper_pd_sym(robot: Robot, Kp: np.ndarray, Kv: np.ndarray, with_load: bool):
    X, Xd = ca.SX.sym("X", 6), ca.SX.sym("Xd", 6)
    Xr, Xdr = ca.SX.sym("X_ref", 6), ca.SX.sym("Xd_ref", 6)
    w_load = ca.SX.sym("w_load", 6) if with_load else ca.SX.zeros(6)
    fns = robot.functions
    J, _, Q = pd_force_sym(robot, Kp, Kv, X, Xd, Xr, Xdr, w_load)
    tau0 = -ca.mtimes(J, ca.solve(ca.mtimes(J.T, J), Q))
    t_pred = fns["tensions"](X, Xd, tau0, w_load)
    ins = [X, Xd, Xr, Xdr] + ([w_load] if with_load else [])
    names = ["X", "Xd", "X_ref", "Xd_ref"] + (["w_load"] if with_load else [])
    return ins, names, [ca.densify(tau0), ca.densify(t_pred), ca.densify(J.T)]


def paper_pd_function(robot: Robot, Kp: Any, Kv: Any, with_load: bool = False) -> ca.Function:
    """CasADi Function of the pseudo-inverse part of the paper's PD step (Eq. 7), SX.

    ``paper_pd_step(X, Xd, X_ref, Xd_ref) -> (tau0, t_pred, JT)``:

    * inputs: measured pose X (6: m, m, m, rad roll, pitch, yaw; Z-Y-X), its rate Xd (6: m/s,
      rad/s of the Euler angles), reference pose X_ref and rate Xd_ref (same units); with
      ``with_load=True`` a fifth input ``w_load`` (6: N, N m, fixed frame, about the reference
      point) is added to the compensated static load;
    * ``tau0`` (n, N): ``-(J^T)^+ (K_P e + K_v e_dot + F_g)`` (the paper's ``(J_p^T)^+ (...)``
      with ``J_p = -J``), e with wrapped angle errors;
    * ``t_pred`` (n, N): wire tensions the model predicts at (X, Xd) under tau0;
    * ``JT`` (6 x n): ``J^T`` at X, whose null space holds the admissible v.

    The full law is ``tau = tau0 + v`` with v from :func:`paper_pd_v_function` (or
    :func:`min_norm_nullspace`). Kp, Kv: scalars, 2 values (translation, rotation), 6 values or
    6x6 matrices, in N/m, N m/rad and N s/m, N m s/rad. Built once per call (no caching).
    """
    Kp, Kv = gain_matrix("Kp", Kp), gain_matrix("Kv", Kv)
    ins, names, outs = _paper_pd_sym(robot, Kp, Kv, with_load)
    return ca.Function("paper_pd_step", ins, outs, names, ["tau0", "t_pred", "JT"])


def paper_pd_v_function(robot: Robot) -> ca.Function:
    """CasADi Function of the null-space term: ``paper_pd_v(t_pred, JT) -> v`` (MX, qrqp).

    Solves ``min 1/2 |v|^2`` s.t. ``JT v = 0``, ``t_min - t_pred <= v <= t_max - t_pred`` with
    CasADi's code-generatable active-set solver qrqp. Inputs: t_pred (n, N) and JT (6 x n) from
    :func:`paper_pd_function`; output v (n, N). On an infeasible problem qrqp returns its last
    iterate (no exception: error_on_fail is off), so check ``t_pred + v`` against the limits.
    """
    n = robot.n_wires
    t_pred, JT = ca.MX.sym("t_pred", n), ca.MX.sym("JT", 6, n)
    qp = {"h": ca.Sparsity.dense(n, n), "a": ca.Sparsity.dense(6, n)}
    solver = ca.conic(
        "paper_pd_v_qp",
        "qrqp",
        qp,
        {"print_iter": False, "print_header": False, "error_on_fail": False},
    )
    lo, hi = ca.DM(robot.tension_min), ca.DM(robot.tension_max)
    r = solver(
        h=ca.DM.eye(n),
        g=ca.DM.zeros(n),
        a=JT,
        lba=ca.DM.zeros(6),
        uba=ca.DM.zeros(6),
        lbx=lo - t_pred,
        ubx=hi - t_pred,
    )
    return ca.Function("paper_pd_v", [t_pred, JT], [r["x"]], ["t_pred", "JT"], ["v"])


def paper_pd_law_function(robot: Robot, Kp: Any, Kv: Any) -> ca.Function:
    """The whole law as one Function: ``paper_pd(X, Xd, X_ref, Xd_ref) -> tau = tau0 + v``."""
    step = paper_pd_function(robot, Kp, Kv)
    vfun = paper_pd_v_function(robot)
    X, Xd, Xr, Xdr = (ca.MX.sym(s, 6) for s in ("X", "Xd", "X_ref", "Xd_ref"))
    tau0, t_pred, JT = step(X, Xd, Xr, Xdr)
    return ca.Function(
        "paper_pd",
        [X, Xd, Xr, Xdr],
        [tau0 + vfun(t_pred, JT)],
        ["X", "Xd", "X_ref", "Xd_ref"],
        ["tau"],
    )


def active_sets(m: int, r: int) -> tuple | list[np.ndarray]:
    """Index tables of the active sets :func:`min_norm_nullspace` enumerates for m bounds and a
    null space of dimension r: for r = 2 the pairs ``(i, j)``, else every set of at most r bounds
    grouped by size. Pure combinatorics: build once (e.g. in a controller's set-up) and pass as
    ``sets``."""
    if r == 2:
        return np.triu_indices(m, 1)
    total = sum(math.comb(m, k) for k in range(1, r + 1))
    if total > 200_000:
        raise InputError(
            f"min_norm_nullspace: redundancy {r} with {m} bounds gives "
            f"{total} active sets; too many to enumerate"
        )
    return [np.array(list(itertools.combinations(range(m), k))) for k in range(1, r + 1)]


def min_norm_nullspace(
    N: np.ndarray, lo: np.ndarray, hi: np.ndarray, tol: float = 1e-9, sets=None
) -> tuple[np.ndarray, bool]:
    """Exact ``argmin |lam|`` s.t. ``lo <= N lam <= hi`` (N with orthonormal columns).

    Returns ``(v = N lam, feasible)``. The optimum is the minimum-norm point of the affine set of
    some active set of at most r = N.shape[1] bounds (KKT), so enumerating those sets, keeping
    the feasible candidates and taking the shortest is exact. If none is feasible, the candidate
    with the smallest worst violation is returned with ``feasible = False``. ``sets``:
    :func:`active_sets` of ``(2 n, r)``, built here when not given.
    """
    n, r = N.shape
    G = np.vstack([N, -N])  # G lam >= h
    h = np.r_[lo, -hi]
    scale = tol * (1.0 + np.abs(h).max())
    if np.all(h <= scale):
        return np.zeros(n), True
    if sets is None:
        sets = active_sets(G.shape[0], r)
    lam = _candidates_2(G, h, sets) if r == 2 else _candidates(G, h, r, sets)
    viol = (h[None, :] - lam @ G.T).max(axis=1)
    feas = viol <= scale
    if np.any(feas):
        norms = np.einsum("ij,ij->i", lam, lam)
        k = int(np.argmin(np.where(feas, norms, np.inf)))
        return N @ lam[k], True
    k = int(np.argmin(viol))
    return N @ lam[k], False


def _candidates(G: np.ndarray, h: np.ndarray, r: int, subsets: list) -> np.ndarray:
    """Minimum-norm points of every active set of at most r constraints (general r)."""
    cands = [np.zeros((1, r))]
    for S in subsets:
        GS, hS = G[S], h[S]  # (m, k, r), (m, k)
        gram = GS @ np.swapaxes(GS, 1, 2)
        ok = np.abs(np.linalg.det(gram)) > 1e-12
        if np.any(ok):
            mu = np.linalg.solve(gram[ok], hS[ok][..., None])[..., 0]
            cands.append(np.einsum("mkr,mk->mr", GS[ok], mu))
    return np.vstack(cands)


def _candidates_2(G: np.ndarray, h: np.ndarray, pairs: tuple) -> np.ndarray:
    """Candidates for a two-dimensional null space (n = 8 wires), closed-form and vectorised."""
    i, j = pairs
    gx, gy = G[:, 0], G[:, 1]
    g2 = gx * gx + gy * gy
    single = (h / g2)[:, None] * G
    det = gx[i] * gy[j] - gy[i] * gx[j]
    ok = np.abs(det) > 1e-12
    i, j, det = i[ok], j[ok], det[ok]
    px = (h[i] * gy[j] - h[j] * gy[i]) / det
    py = (gx[i] * h[j] - gx[j] * h[i]) / det
    return np.vstack([np.zeros((1, 2)), single, np.column_stack([px, py])])


class PaperPD(Controller):
    """The paper's PD law (Eq. 7) with the minimum-norm tension-keeping null-space term v.

    Args:
        kp, kv: gains on the Euler-coordinate errors (see :func:`paper_pd_function`).
        margin: keep tensions at least this far (N) inside the limits (default 0).

    ``status`` is ``OK``, or ``TENSION_INFEASIBLE`` when no null-space term keeps every wire within
    its limits (then the least-violating term is used).
    """

    name = "paper-pd"

    def __init__(
        self, kp: Any = (400.0, 100.0), kv: Any = (140.0, 40.0), margin: float = 0.0
    ) -> None:
        super().__init__()
        self.Kp, self.Kv = gain_matrix("kp", kp), gain_matrix("kv", kv)
        self.margin = float(check_option("margin", margin, lo=0.0, scalar=True))

    def _setup(self) -> None:
        key = ("paper_pd_step", self.Kp.tobytes(), self.Kv.tobytes())  # gains are constants
        fn = self.model.derived(
            key, lambda: paper_pd_function(self.model, self.Kp, self.Kv, with_load=True)
        )
        self._fn = FastFunction(fn)
        n = self.model.n_wires
        self._n = n
        self._lo = np.asarray(self.model.tension_min) + self.margin
        self._hi = np.asarray(self.model.tension_max) - self.margin
        self._sets = active_sets(2 * n, n - 6) if n > 6 else None

    def _step(self, t: float, X: np.ndarray, Xd: np.ndarray) -> np.ndarray:
        Xr, Xdr, _, _ = self.reference.sample(t)
        self._x_ref = Xr
        tau0, t_pred, JTf = self._fn(X, Xd, Xr, Xdr, self._load(t, X, Xd))
        JT = JTf.reshape(6, self._n, order="F")
        _, _, Vt = np.linalg.svd(JT)
        N = Vt[6:].T
        v, ok = min_norm_nullspace(N, self._lo - t_pred, self._hi - t_pred, sets=self._sets)
        if ok:
            self.set_status(ControllerStatus.OK)
        else:
            self.set_status(
                ControllerStatus.TENSION_INFEASIBLE,
                "no null-space term keeps every wire within its limits: least-violating used",
            )
        return tau0 + v
