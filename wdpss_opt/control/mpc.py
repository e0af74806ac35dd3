"""Linear time-varying MPC about the planned reference, tension limits as hard constraints, OSQP.

Model (Euler coordinates, state ``x = (q, q_dot)``, ``q = X``, input ``u = tau``), discretised with
the control period ``dt`` by semi-implicit Euler and linearised about the reference
``(x_ref,k, u_ref,k)`` at the grid times ``t_k = t + k dt``:

    dqd_{k+1} = dqd_k + dt (Fq_k dq_k + Fqd_k dqd_k + Fu_k du_k) + d^v_k
    dq_{k+1}  = dq_k + dt dqd_{k+1} + d^q_k
    t_min <= t_ref,k + Tq_k dq_k + Tqd_k dqd_k + Tu_k du_k <= t_max        (hard, k = 0..H-1)

with ``f = forward_dynamics(X, Xd, tau, w_load)``, ``t = tensions(X, Xd, tau, w_load)`` (the plant
tension ``tau + M l_ddot + B l_dot``), their Jacobians F and T, and the reference defects ``d``
(zero when the reference obeys the discrete model). ``u_ref`` is the reference's own tau (a planner
Plan) or, if it has none, inverse dynamics + tension distribution at the middle of each period.
All linearisations are about the reference, not the measured state, so they are computed once at
``reset`` for the whole run (one mapped CasADi call) and each period only slices them.

The chart of ``dq, dqd`` is the ``attitude`` option. ``"euler"`` (default): the Euler coordinates
above, angle differences wrapped. ``"so3"``: ``dq = (p - p_r, phi)``, ``phi = log(R_r^T R)``
(body-frame rotation vector), ``dqd = (v - v_r, eta)``, ``eta = R^T (omega - omega_r)`` (body
rate error, rad/s), ``f`` the chart acceleration from the model's twist form; ``phi_dot = eta`` to
first order, so the QP above (rows, sparsity pattern) is the same for both charts and only the
CasADi Functions of :func:`_functions` differ (``docs/tracking.md``, "MPC on SO(3)"). Every
nonlinear piece of a step is one of those Functions: ``lin``, ``eval``, ``tu``, ``error`` (the
measured deviation ``dx_0``) and ``defect`` (reference defects, exact first stage).

QP in ``z = (dx_0 .. dx_H, du_0 .. du_{H-1})``: ``min sum_k dx_k' Q dx_k + dx_H' P dx_H +
du_k' R du_k`` subject to ``dx_0 = x_meas - x_ref,0`` (angles wrapped), the dynamics and the
tension rows. P is the discrete LQR (DARE) cost of the first linearisation. The constraint matrix
keeps one sparsity pattern (dense blocks, explicit zeros kept) and is updated with ``Ax`` every
period; OSQP is warm-started from the previous solution shifted by one period. The first input
``u_ref,0 + du_0`` is applied, after an exact check of its tensions at the measured state (the QP
meets its constraints only to OSQP's tolerance; a violating input is projected onto the limits
with a small QP). The first stage starts at the measured state: its dynamics and
tensions are evaluated exactly there each period (both are affine in tau), so the first input's
tensions are the model's, not a linearisation's. If OSQP does not converge within ``max_iter``,
its last iterate (or the LQR law ``u_ref,0 - K dx_0`` if it has none) is projected onto the exact
tension limits at the measured state (a small QP), so the limits hold anyway; ``status`` says so.

The QP method is the ``qp`` option: ``"osqp"`` (above, the default) or ``"riccati"``, the same
QP solved exactly by :class:`wdpss_opt.control.lqp.StageLQP` (the tension rows substituted as
inputs, a Riccati recursion over the stages, a primal-dual active set on the tension limits;
its stage matrices and empty-working-set factor set on each refresh, warm-started from the
previous working set shifted by one stage; ``iterations`` counts its Riccati passes). The rest
of the step is shared: exact first stage, the ``_project`` check of ``du_0``, and, when the
active set does not settle within ``max_iter`` passes, its last iterate projected
(``docs/tracking.md``, "MPC QP by Riccati recursion").

The QP as a description. ``qp_data()`` returns the QP the solver was set up with at ``reset``
(:class:`QPData`: P, q, A, l, u, the OSQP settings, the horizon and the index maps),
``qp_updates`` says which of its data each period changes (:class:`QPUpdates`) and
``last_update`` holds what the last ``step`` gave the solver (:class:`QPUpdate`; with
``qp="riccati"`` the same l, u and Ax, no warm start). Code generation
(``wdpss_opt.codegen.mpc_qp``) reads these; it never intercepts the solver. The solver itself is
made by ``solver_factory()`` (default :func:`~wdpss_opt.tension.osqp_backend.new_osqp`, an
``osqp.OSQP`` on the builtin algebra), called once per ``reset``; any object with
OSQP's ``setup``, ``update``, ``warm_start`` and ``solve`` will do, e.g. a recording wrapper
given to this one instance.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import casadi as ca
import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
from scipy.optimize import lsq_linear

from ..errors import InputError
from ..evaluators import FastFunction
from ..rotations import so3_exp_sym, so3_log_sym, wrap_angles_mod_sym, wrap_angles_np
from ..signals import ControllerStatus
from ..tension.osqp_backend import new_osqp
from .base import Controller, ControllerOptionError, check_option, whole_option
from .ctc import reference_actuation_many
from .lqp import StageLQP, shift_working_set

__all__ = ["ATTITUDES", "MPC", "QP_METHODS", "QPData", "QPUpdate", "QPUpdates"]

_NX = 12


def _frozen(v: Any) -> np.ndarray:
    """A read-only float vector (a copy)."""
    a = np.array(v, dtype=float).ravel()
    a.setflags(write=False)
    return a


def _frozen_csc(M: Any, values: Any = None) -> sp.csc_matrix:
    """A CSC copy with sorted indices whose arrays are read-only; ``values`` replace its data."""
    M = sp.csc_matrix(M, dtype=float, copy=True)
    M.sort_indices()
    if values is not None:
        data = np.array(values, dtype=float).ravel()
        if data.shape != M.data.shape:
            raise InputError(
                f"QPData: {data.size} matrix values for a pattern of {M.data.size} entries"
            )
        M.data = data
    for a in (M.data, M.indices, M.indptr):
        a.setflags(write=False)
    return M


@dataclass(frozen=True, eq=False)
class QPData:
    """One QP in OSQP's form, ``min 1/2 z'Pz + q'z`` s.t. ``l <= A z <= u``, with its settings.

    ``P`` is the upper triangle (CSC), ``A`` keeps the MPC's fixed sparsity pattern (explicit
    zeros stored); their arrays and the vectors are read-only. For the MPC's QP,
    ``z = (dx_0 .. dx_H, du_0 .. du_{H-1})`` and the rows are: 12 pinning ``dx_0``, ``12 H``
    dynamics rows, ``n H`` tension rows. ``perm`` maps the MPC's COO assembly order of A's values
    to CSC order (``A.data = coo[perm]``); ``horizon``, ``n_wires`` and ``perm`` are None for a
    QP that is not the MPC's.
    """

    P: sp.csc_matrix
    q: np.ndarray
    A: sp.csc_matrix
    l: np.ndarray  # noqa: E741 - OSQP's name
    u: np.ndarray
    settings: Mapping[str, Any] = field(default_factory=dict)
    horizon: int | None = None
    n_wires: int | None = None
    perm: np.ndarray | None = None

    @classmethod
    def make(cls, P: Any, q: Any, A: Any, l: Any, u: Any, **kw: Any) -> QPData:  # noqa: E741
        """Validated read-only copies (P reduced to its upper triangle if given in full)."""
        P = sp.csc_matrix(P, dtype=float)
        if sp.tril(P, -1).nnz:
            P = sp.triu(P, format="csc")
        P, A = _frozen_csc(P), _frozen_csc(A)
        q, l, u = _frozen(q), _frozen(l), _frozen(u)  # noqa: E741
        n, m = A.shape[1], A.shape[0]
        if P.shape != (n, n) or q.shape != (n,) or l.shape != (m,) or u.shape != (m,):
            raise InputError(
                f"QPData: P {P.shape}, q {q.shape}, A {A.shape}, l {l.shape}, u {u.shape} "
                "do not fit together"
            )
        settings = MappingProxyType(dict(kw.pop("settings", {})))
        perm = kw.pop("perm", None)
        if perm is not None:
            perm = np.array(perm, dtype=np.int64)
            perm.setflags(write=False)
        return cls(P, q, A, l, u, settings, perm=perm, **kw)

    @property
    def n(self) -> int:
        """Number of variables."""
        return self.A.shape[1]

    @property
    def m(self) -> int:
        """Number of constraint rows."""
        return self.A.shape[0]

    @property
    def du0(self) -> int:
        """Index of ``du_0`` in z (the first input's deviation; the MPC's QP only)."""
        if self.horizon is None:
            raise InputError("QPData.du0: not an MPC QP (no horizon)")
        return _NX * (self.horizon + 1)

    def full_P(self) -> sp.csc_matrix:
        """The symmetric P from its stored upper triangle."""
        return (self.P + sp.triu(self.P, 1).T).tocsc()

    def with_values(self, **values: Any) -> QPData:
        """A copy with some of q, l, u, Px (P values, CSC order), Ax (A values) replaced; the
        pattern, settings and index maps are kept."""
        P = _frozen_csc(self.P, values.pop("Px")) if "Px" in values else self.P
        A = _frozen_csc(self.A, values.pop("Ax")) if "Ax" in values else self.A
        vec = {k: _frozen(values.pop(k)) if k in values else getattr(self, k) for k in "qlu"}
        if values:
            raise InputError(f"QPData.with_values: unknown fields {sorted(values)}")
        for k, size in (("q", self.n), ("l", self.m), ("u", self.m)):
            if vec[k].shape != (size,):
                raise InputError(f"QPData.with_values: {k} needs {size} values")
        return QPData(
            P, vec["q"], A, vec["l"], vec["u"], self.settings, self.horizon, self.n_wires, self.perm
        )


@dataclass(frozen=True)
class QPUpdates:
    """Which of the QP's data the MPC changes in its solver, and when: the sequence generated
    code must reproduce.

    Each period one ``update`` with ``every_period`` (``l``, ``u``: the measured deviation, the
    exact first stage, the reference's defects and tension rows), joined on a refresh period by
    ``on_refresh`` (``Ax``: all of A's values, same pattern, CSC order). A refresh happens at the
    first step after ``reset`` and whenever the grid index has moved on by ``refresh_every``
    periods (or backwards) since the last one. Then, when ``warm_start`` and a previous solution
    exists, ``warm_start(x, y)`` with that solution shifted by one period; then ``solve``.
    ``fixed`` (``P``, ``q``) are set at reset and never updated.
    """

    every_period: tuple[str, ...]
    on_refresh: tuple[str, ...]
    fixed: tuple[str, ...]
    refresh_every: int
    warm_start: bool


@dataclass(frozen=True, eq=False)
class QPUpdate:
    """What one ``MPC.step`` gave its solver: the ``update`` call's data (``Ax`` None when the
    matrix was not refreshed), then the warm start (None when there was none); read-only."""

    grid_index: int
    l: np.ndarray  # noqa: E741 - OSQP's name
    u: np.ndarray
    Ax: np.ndarray | None
    warm_x: np.ndarray | None
    warm_y: np.ndarray | None

    @property
    def refreshed(self) -> bool:
        """True when A's values were updated in this step."""
        return self.Ax is not None

    @property
    def fields(self) -> tuple[str, ...]:
        """The data given to ``update``, in the order of :class:`QPUpdates`."""
        return ("l", "u", "Ax") if self.refreshed else ("l", "u")


#: The attitude charts of the MPC's error state (the ``attitude`` option).
ATTITUDES = ("euler", "so3")
#: The QP methods (the ``qp`` option): OSQP (ADMM) or the exact Riccati + active-set solver.
QP_METHODS = ("osqp", "riccati")
#: Default iteration caps of the two methods (ADMM iterations; Riccati passes).
_MAX_ITER = {"osqp": 400, "riccati": 25}


def _functions(robot, attitude: str = "euler") -> dict[str, ca.Function]:
    """The MPC's CasADi Functions for one attitude chart, built once per robot and chart.

    Every nonlinear piece of the MPC step is one of these (generated code relies on it):

    * ``lin(X, Xd, tau, w) -> (Fq, Fqd, Fu, Tq, Tqd, Tu)``: Jacobians, at the reference state
      ``(X, Xd)`` (Euler pose, m and rad; Euler rates) under ``tau`` (N) and the load ``w``, of
      the chart acceleration (6) and of the plant tensions (n) with respect to the chart
      coordinates ``dq`` (6), their rates ``dqd`` (6) and tau; dense, column-major.
    * ``eval(X, Xd, tau, w) -> (f, t)``: Euler-form forward dynamics ``X_ddot`` and plant
      tensions at a state (both charts: the tensions are what the MPC checks).
    * ``tu(X, Xd, tau, w) -> Tu``: ``dt/dtau`` (n x n) at a state (the projection).
    * ``error(X, Xd, Xr, Xdr) -> dx`` (12): the chart coordinates of the state ``(X, Xd)``
      about the reference state ``(Xr, Xdr)``.
    * ``defect(X, Xd, Xr0, Xdr0, Xr1, Xdr1, tau, w, a, dt) -> (dv, dq)``: the constant terms
      of the velocity and position rows of one prediction step (period ``dt``, s) from grid k
      (reference ``Xr0, Xdr0``) to k + 1 (``Xr1, Xdr1``) when the state at k is ``(X, Xd)``:
      ``dv`` is the chart rate at k + 1 of one semi-implicit Euler step of the model from
      ``(X, Xd)`` under ``tau``, minus the chart rate at k, minus ``dt a`` (``a``, 6: the
      part of the chart acceleration the QP matrix already carries); ``dq`` is the reference's
      own kinematic defect. At ``(X, Xd) = (Xr0, Xdr0)``, ``a = 0`` they are the reference
      defects ``d^v_k``, ``d^q_k``; at the measured state with ``a = Fq dq_0 + Fqd dqd_0``,
      ``dv`` is the exact first stage's ``d^v_0``.

    ``attitude="euler"``: chart = Euler coordinates, ``dx = (X - Xr, Xd - Xdr)`` with the angles
    wrapped to [-pi, pi) exactly as :func:`wrap_angles_pose`. ``attitude="so3"``: see
    :func:`_build_so3` and ``docs/tracking.md`` ("MPC on SO(3)").
    """
    if attitude == "euler":
        return robot.derived("mpc_functions", lambda: _build_functions(robot))
    if attitude == "so3":
        return robot.derived(("mpc_functions", "so3"), lambda: _build_so3(robot))
    raise ControllerOptionError("attitude", f"must be one of {ATTITUDES}, got {attitude!r}")


def _pose_sym(robot, X, Xd) -> tuple:
    """``(p, R, v, omega)`` of an Euler state: position, rotation body -> fixed, velocity of
    the reference point and the fixed-frame angular velocity ``E(att) att_dot``."""
    f = robot.functions
    R = f["rotation"](X)
    return X[:3], R, Xd[:3], ca.mtimes(f["euler_rate_map"](X), Xd[3:])


def _lin(name: str, ins: list, jacobians: list) -> ca.Function:
    """``(X, Xd, tau, w) -> (Fq, Fqd, Fu, Tq, Tqd, Tu)``, dense, of one attitude chart."""
    return ca.Function(
        name,
        ins,
        [ca.densify(o) for o in jacobians],
        ["X", "Xd", "tau", "w"],
        ["Fq", "Fqd", "Fu", "Tq", "Tqd", "Tu"],
    )


def _build_functions(robot) -> dict[str, ca.Function]:
    X, Xd = ca.SX.sym("X", 6), ca.SX.sym("Xd", 6)
    tau, w = ca.SX.sym("tau", robot.n_wires), ca.SX.sym("w", 6)
    f = robot.functions["forward_dynamics"](X, Xd, tau, w)
    t = robot.functions["tensions"](X, Xd, tau, w)
    lin = _lin(
        "mpc_lin", [X, Xd, tau, w], [ca.jacobian(e, v) for e in (f, t) for v in (X, Xd, tau)]
    )
    ev = ca.Function(
        "mpc_eval",
        [X, Xd, tau, w],
        [ca.densify(f), ca.densify(t)],
        ["X", "Xd", "tau", "w"],
        ["f", "t"],
    )
    tu = ca.Function(
        "mpc_tu",
        [X, Xd, tau, w],
        [ca.densify(ca.jacobian(t, tau))],
        ["X", "Xd", "tau", "w"],
        ["Tu"],
    )
    # Euler chart: wrapped angle differences, exactly numpy's wrap_angles_pose.
    Xr, Xdr = ca.SX.sym("Xr", 6), ca.SX.sym("Xdr", 6)
    d = X - Xr
    err = ca.Function(
        "mpc_error",
        [X, Xd, Xr, Xdr],
        [ca.vertcat(d[:3], wrap_angles_mod_sym(d[3:]), Xd - Xdr)],
        ["X", "Xd", "Xr", "Xdr"],
        ["dx"],
    )
    Xr0, Xdr0, Xr1, Xdr1 = (ca.SX.sym(s, 6) for s in ("Xr0", "Xdr0", "Xr1", "Xdr1"))
    acc, dt = ca.SX.sym("a", 6), ca.SX.sym("dt")
    kin = Xr0 + dt * Xdr1 - Xr1
    defect = ca.Function(
        "mpc_defect",
        [X, Xd, Xr0, Xdr0, Xr1, Xdr1, tau, w, acc, dt],
        [
            ca.densify(Xdr0 + dt * (f - acc) - Xdr1),
            ca.densify(ca.vertcat(kin[:3], wrap_angles_mod_sym(kin[3:]))),
        ],
        ["X", "Xd", "Xr0", "Xdr0", "Xr1", "Xdr1", "tau", "w", "a", "dt"],
        ["dv", "dq"],
    )
    return {"lin": lin, "eval": ev, "tu": tu, "error": err, "defect": defect}


def _build_so3(robot) -> dict[str, ca.Function]:
    """The SO(3) chart (``docs/tracking.md``, "MPC on SO(3)").

    About a reference ``(p_r, R_r, v_r, omega_r)`` the state ``(p, R, v, omega)`` has the chart
    coordinates ``dq = (p - p_r, phi)``, ``dqd = (v - v_r, eta)`` with

        R = R_r exp([phi]x),   phi = log(R_r^T R)           (body-frame rotation vector, rad)
        eta = R^T (omega - omega_r)                         (body-frame rate error, rad/s)

    (left-invariant error ``R_r^T R``), for which ``d/dt exp([phi]x) = exp([phi]x) [eta]x``
    exactly, so ``phi_dot = eta`` to first order: the position rows of the QP keep their
    identity form. The chart acceleration is ``(a - a_r, R^T (omega_dot - omega_dot_r +
    omega x omega_r))`` with the twist accelerations of the model's ``forward_dynamics_twist``;
    ``(a_r, omega_dot_r)`` is the model's at the reference under the linearisation's tau, so
    the Jacobians are those of the error dynamics about a trajectory of the model.
    """
    n = robot.n_wires
    fdt = robot.functions["forward_dynamics_twist"]
    base = _functions(robot, "euler")
    X, Xd = ca.SX.sym("X", 6), ca.SX.sym("Xd", 6)
    tau, w = ca.SX.sym("tau", n), ca.SX.sym("w", 6)
    dq, dqd, u = ca.SX.sym("dq", 6), ca.SX.sym("dqd", 6), ca.SX.sym("u", n)
    pr, Rr, vr, wr = _pose_sym(robot, X, Xd)
    R = ca.mtimes(Rr, so3_exp_sym(dq[3:]))
    om = wr + ca.mtimes(R, dqd[3:])
    nud, t = fdt(pr + dq[:3], ca.reshape(R, 9, 1), vr + dqd[:3], om, u, w)
    nud_r = fdt(pr, ca.reshape(Rr, 9, 1), vr, wr, tau, w)[0]
    fc = ca.vertcat(nud[:3] - nud_r[:3], ca.mtimes(R.T, nud[3:] - nud_r[3:] + ca.cross(om, wr)))
    jac = [ca.jacobian(e, v) for e in (fc, t) for v in (dq, dqd, u)]
    jac = ca.substitute(jac, [dq, dqd, u], [ca.DM.zeros(6), ca.DM.zeros(6), tau])
    lin = _lin("mpc_so3_lin", [X, Xd, tau, w], jac)
    # chart coordinates of a state about a reference state
    Xr, Xdr = ca.SX.sym("Xr", 6), ca.SX.sym("Xdr", 6)
    p, Rm, v, omega = _pose_sym(robot, X, Xd)
    pr2, Rr2, vr2, wr2 = _pose_sym(robot, Xr, Xdr)
    dx = ca.vertcat(
        p - pr2, so3_log_sym(ca.mtimes(Rr2.T, Rm)), v - vr2, ca.mtimes(Rm.T, omega - wr2)
    )
    err = ca.Function(
        "mpc_so3_error", [X, Xd, Xr, Xdr], [ca.densify(dx)], ["X", "Xd", "Xr", "Xdr"], ["dx"]
    )
    # one semi-implicit Euler step of the twist form from (X, Xd), in the charts at k and k + 1
    Xr0, Xdr0, Xr1, Xdr1 = (ca.SX.sym(s, 6) for s in ("Xr0", "Xdr0", "Xr1", "Xdr1"))
    acc, dt = ca.SX.sym("a", 6), ca.SX.sym("dt")
    p0, R0, v0, w0 = _pose_sym(robot, Xr0, Xdr0)
    p1, R1, v1, w1 = _pose_sym(robot, Xr1, Xdr1)
    a = fdt(p, ca.reshape(Rm, 9, 1), v, omega, tau, w)[0]
    om_n = omega + dt * a[3:]
    R_n = ca.mtimes(so3_exp_sym(dt * om_n), Rm)
    dv = ca.vertcat(
        v0 + dt * (a[:3] - acc[:3]) - v1,
        ca.mtimes(R_n.T, om_n - w1) - ca.mtimes(Rm.T, omega - w0) - dt * acc[3:],
    )
    dqk = ca.vertcat(p0 + dt * v1 - p1, so3_log_sym(ca.mtimes([R1.T, so3_exp_sym(dt * w1), R0])))
    defect = ca.Function(
        "mpc_so3_defect",
        [X, Xd, Xr0, Xdr0, Xr1, Xdr1, tau, w, acc, dt],
        [ca.densify(dv), ca.densify(dqk)],
        ["X", "Xd", "Xr0", "Xdr0", "Xr1", "Xdr1", "tau", "w", "a", "dt"],
        ["dv", "dq"],
    )
    return {"lin": lin, "eval": base["eval"], "tu": base["tu"], "error": err, "defect": defect}


def _lin_function(robot, attitude: str = "euler") -> ca.Function:
    """Jacobians of the chart acceleration and of the tensions (see :func:`_functions`)."""
    return _functions(robot, attitude)["lin"]


def _eval_function(robot) -> ca.Function:
    """Forward dynamics and tensions at (X, Xd, tau, w), cached."""
    return _functions(robot)["eval"]


class _Pattern:
    """COO triplets collected block by block; ``perm`` maps COO order to CSC data order."""

    def __init__(self) -> None:
        self.rows: list[np.ndarray] = []
        self.cols: list[np.ndarray] = []
        self.sizes: dict[str, int] = {}

    def block(self, name: str, r0: int, c0: int, nr: int, nc: int) -> None:
        rr, cc = np.meshgrid(np.arange(nr), np.arange(nc), indexing="ij")
        self.rows.append((r0 + rr).ravel())
        self.cols.append((c0 + cc).ravel())
        self.sizes[name] = self.sizes.get(name, 0) + nr * nc

    def diag(self, name: str, r0: int, c0: int, n: int) -> None:
        self.rows.append(r0 + np.arange(n))
        self.cols.append(c0 + np.arange(n))
        self.sizes[name] = self.sizes.get(name, 0) + n

    def build(self, shape: tuple[int, int]) -> tuple[sp.csc_matrix, np.ndarray]:
        rows, cols = np.concatenate(self.rows), np.concatenate(self.cols)
        ids = np.arange(1, rows.size + 1, dtype=float)
        M = sp.csc_matrix((ids, (rows, cols)), shape=shape)
        M.sort_indices()
        if M.nnz != rows.size:
            raise RuntimeError("MPC pattern: duplicate entries")
        perm = M.data.astype(np.int64) - 1
        return M, perm


class MPC(Controller):
    """LTV MPC, its QP by OSQP or by a Riccati recursion + active set (module docstring).

    Args:
        horizon: H, prediction steps of one control period each.
        q: state weights (q_pos, q_att, q_vel, q_rate) or 12 values; r: input weight (1/N^2).
        margin: N kept inside the tension limits (constraint tightening).
        eps: OSQP absolute and relative tolerance; max_iter: iteration cap, ADMM iterations
            for ``qp="osqp"`` (default 400), Riccati passes of the active-set method for
            ``qp="riccati"`` (default 25).
        lin_every: Jacobians are evaluated every lin_every periods along the reference and held
            in between (the reference moves little in a few ms); values and defects every period.
        attitude: the chart of the error state, ``"euler"`` (Euler-angle differences, wrapped;
            the model linearised in Euler coordinates) or ``"so3"`` (rotation vector
            ``log(R_ref^T R)`` and body rate error ``R^T (omega - omega_ref)``, the model
            linearised in that chart: no singularity at pitch +/-90 deg; ``docs/tracking.md``).
        solver_factory: called with no arguments once per ``reset`` to make the QP solver
            (default :func:`~wdpss_opt.tension.osqp_backend.new_osqp`); the object needs
            OSQP's ``setup``, ``update``,
            ``warm_start`` and ``solve(raise_error=False)``. Not used with ``qp="riccati"``.
        qp: the QP method, ``"osqp"`` (ADMM, tolerance ``eps``) or ``"riccati"`` (exact: a
            Riccati recursion over the stages with the tension rows as inputs and a
            primal-dual active set on their limits, :mod:`wdpss_opt.control.lqp`;
            ``iterations`` counts its Riccati passes, warm start: the previous working set
            shifted by one stage; ``docs/tracking.md``, "MPC QP by Riccati recursion").
    """

    name = "mpc"

    def __init__(
        self,
        horizon: int = 20,
        q: Any = (1e2, 1e2, 0.1, 0.1),
        r: float = 1e-4,
        margin: float = 0.5,
        eps: float = 1e-4,
        max_iter: int | None = None,
        lin_every: int = 5,
        solver_factory: Callable[[], Any] = new_osqp,
        attitude: str = "euler",
        qp: str = "osqp",
    ) -> None:
        super().__init__()
        if not callable(solver_factory):
            raise InputError(f"MPC: solver_factory must be callable, got {solver_factory!r}")
        horizon = whole_option("horizon", horizon, 1)
        qv = check_option("q", q, lo=0.0)
        if qv.shape == (4,):
            qv = np.repeat(qv, 3)
        if qv.shape != (12,):
            raise ControllerOptionError("q", f"needs 4 or 12 values >= 0, got {q!r}")
        self.H, self.qdiag, self.r = (
            horizon,
            qv,
            float(check_option("r", r, lo=0.0, strict=True, scalar=True)),
        )
        self.margin = float(check_option("margin", margin, lo=0.0, scalar=True))
        self.eps = float(check_option("eps", eps, lo=0.0, strict=True, scalar=True))
        if not isinstance(qp, str) or qp not in QP_METHODS:
            raise ControllerOptionError(
                "qp", f"must be one of {', '.join(map(repr, QP_METHODS))}, got {qp!r}"
            )
        self.qp = qp
        if max_iter is None:
            max_iter = _MAX_ITER[qp]
        self.max_iter = whole_option("max_iter", max_iter, 1)
        self.iterations = 0
        self.lin_every = whole_option("lin_every", lin_every, 1)
        if not isinstance(attitude, str) or attitude not in ATTITUDES:
            raise ControllerOptionError(
                "attitude", f"must be one of {', '.join(map(repr, ATTITUDES))}, got {attitude!r}"
            )
        self.attitude = attitude
        self.solver_factory = solver_factory
        self.last_update: QPUpdate | None = None
        self._qp: QPData | None = None

    # ------------------------------------------------------------------ setup
    def _setup(self) -> None:
        m, H, dt = self.model, self.H, self.dt
        self.n = m.n_wires
        self._lo = np.asarray(m.tension_min, float) + self.margin
        self._hi = np.asarray(m.tension_max, float) - self.margin
        # the reference up to the run's end (the simulator says when), plus a horizon
        T = (
            self.reference.duration
            if self.until is None
            else min(self.reference.duration, self.until)
        )
        K = int(np.ceil(T / dt)) + H + 2
        self._fns = _functions(m, self.attitude)
        self._linearise(K)
        self._build_qp()
        self._K_lqr = self._lqr_gain()
        self._eval = FastFunction(self._fns["eval"])
        self._eval_tu = FastFunction(self._fns["tu"])
        self._error = FastFunction(self._fns["error"])
        self._defect = FastFunction(self._fns["defect"])
        self._z = self._y = None
        self._ws = None
        self._j_matrix = None
        self.last_update = None

    def _linearise(self, K: int) -> None:
        dt, ref = self.dt, self.reference
        tk = np.arange(K) * dt
        Xr, Xdr, _, _ = ref.sample(np.minimum(tk, ref.duration))
        times = np.minimum(tk + 0.5 * dt, ref.duration)
        U, ok = self._reference_inputs(times)
        self.reference_infeasible = int(np.sum(~ok))
        W = np.array([self._load(float(t), x, xd) for t, x, xd in zip(tk, Xr, Xdr, strict=True)])
        n, fns = self.n, self._fns
        t_all = np.asarray(fns["eval"].map(K, "serial")(Xr.T, Xdr.T, U.T, W.T)[1].full()).T
        # Jacobians on a coarser grid (every lin_every periods), held in between.
        idx = np.arange(0, K, self.lin_every)
        Kc = idx.size
        outs = fns["lin"].map(Kc, "serial")(Xr[idx].T, Xdr[idx].T, U[idx].T, W[idx].T)
        Fq, Fqd, Fu, Tq, Tqd, Tu = (np.asarray(o.full()) for o in outs)

        def blocks(a: np.ndarray, rows: int, cols: int) -> np.ndarray:
            # mapped outputs are horzcat'ed: (rows, Kc*cols) -> (K, rows, cols), held
            b = a.reshape(rows, cols, Kc, order="F").transpose(2, 0, 1)
            return np.repeat(b, self.lin_every, axis=0)[:K].copy()

        self._Xr, self._Xdr, self._U = Xr, Xdr, U
        self._Fq, self._Fqd, self._Fu = blocks(Fq, 6, 6), blocks(Fqd, 6, 6), blocks(Fu, 6, n)
        self._Tq, self._Tqd, self._Tu = blocks(Tq, n, 6), blocks(Tqd, n, 6), blocks(Tu, n, n)
        self._tref = t_all
        # reference defects of the discrete model, in the chart (last row: none)
        dv = np.zeros((K, 6))
        dq = np.zeros((K, 6))
        a, b = Xr[:-1].T, Xdr[:-1].T
        dv_k, dq_k = fns["defect"].map(K - 1, "serial")(
            a, b, a, b, Xr[1:].T, Xdr[1:].T, U[:-1].T, W[:-1].T, np.zeros(6), dt
        )
        dv[:-1], dq[:-1] = np.asarray(dv_k.full()).T, np.asarray(dq_k.full()).T
        self._dv, self._dq = dv, dq

    def _build_qp(self) -> None:
        H, n = self.H, self.n
        nxv = _NX * (H + 1)
        nz = nxv + n * H
        ncon = _NX + _NX * H + n * H
        xi = lambda k: _NX * k  # noqa: E731 - column of dx_k
        ui = lambda k: nxv + n * k  # noqa: E731 - column of du_k
        pat = _Pattern()
        pat.diag("init", 0, xi(0), _NX)
        for k in range(H):
            r = _NX + _NX * k
            # velocity rows r..r+5: dqd_{k+1} - (I + dt Fqd) dqd_k - dt Fq dq_k - dt Fu du_k
            pat.diag("one_v", r, xi(k + 1) + 6, 6)
            pat.block("Fq", r, xi(k), 6, 6)
            pat.block("Fqd", r, xi(k) + 6, 6, 6)
            pat.block("Fu", r, ui(k), 6, n)
            # position rows r+6..r+11: dq_{k+1} - dq_k - dt dqd_{k+1}
            pat.diag("one_q", r + 6, xi(k + 1), 6)
            pat.diag("minus_q", r + 6, xi(k), 6)
            pat.diag("dt_q", r + 6, xi(k + 1) + 6, 6)
        for k in range(H):
            r = _NX + _NX * H + n * k
            pat.block("Tq", r, xi(k), n, 6)
            pat.block("Tqd", r, xi(k) + 6, n, 6)
            pat.block("Tu", r, ui(k), n, n)
        # COO values are assembled (_assemble) in the order the blocks were added here.
        M, self._perm = pat.build((ncon, nz))
        self._coo = np.zeros(self._perm.size)
        self._dims = (nz, ncon, nxv)
        self._assemble(0)
        M.data = self._coo[self._perm]
        Q = np.diag(self.qdiag)
        P_term = self._terminal_cost()
        blocks = [sp.csc_matrix(np.zeros((_NX, _NX)))]
        blocks += [sp.csc_matrix(Q)] * (H - 1) + [sp.csc_matrix(Q + P_term)]
        blocks += [sp.eye(n, format="csc") * self.r] * H
        P = sp.triu(sp.block_diag(blocks, format="csc"), format="csc")
        lb, ub = self._bounds(0, np.zeros(_NX))
        self._P = P
        self._M = M
        self._qp = QPData.make(
            P,
            np.zeros(nz),
            M,
            lb,
            ub,
            settings=self._settings(),
            horizon=H,
            n_wires=n,
            perm=self._perm,
        )
        qp = self._qp
        if self.qp == "riccati":
            self._solver = None
            self._lqp = StageLQP(H, self.qdiag, self.r, P_term)
            return
        self._solver = self.solver_factory()
        # The solver gets its own matrices: OSQP's wrapper keeps the objects it is set up with
        # and rebinds their ``data`` on every matrix update.
        self._solver.setup(qp.P.copy(), qp.q, qp.A.copy(), qp.l, qp.u, **qp.settings)

    def _settings(self) -> dict[str, Any]:
        """The OSQP settings of the MPC's solver."""
        return {
            "verbose": False,
            "warm_starting": True,
            "polishing": False,
            "eps_abs": self.eps,
            "eps_rel": self.eps,
            "max_iter": self.max_iter,
            "check_termination": 5,
            # rho adapted on a fixed iteration interval (OSQP 1.x mode 1), stated explicitly:
            # an interval of 0 lets OSQP choose it, and in the time-based mode from the setup
            # time, which differs between this process and generated C; a fixed interval keeps
            # Python and the generated solver on identical iterates (50: OSQP 1.1's default).
            "adaptive_rho": True,
            "adaptive_rho_interval": 50,
        }

    def _assemble(self, j: int) -> None:
        """COO values of the constraint matrix for the horizon starting at grid index j."""
        H, dt = self.H, self.dt
        s = slice(j, j + H)
        eye6 = np.eye(6)
        Fq = (-dt * self._Fq[s]).reshape(H, -1)
        Fqd = (-(eye6 + dt * self._Fqd[s])).reshape(H, -1)
        Fu = (-dt * self._Fu[s]).reshape(H, -1)
        dyn = np.concatenate(
            [np.ones((H, 6)), Fq, Fqd, Fu, np.ones((H, 6)), -np.ones((H, 6)), np.full((H, 6), -dt)],
            axis=1,
        ).ravel()
        Tq, Tqd = self._Tq[s].reshape(H, -1), self._Tqd[s].reshape(H, -1)
        ten = np.concatenate([Tq, Tqd, self._Tu[s].reshape(H, -1)], axis=1).ravel()
        self._coo[:_NX] = 1.0
        self._coo[_NX : _NX + dyn.size] = dyn
        self._coo[_NX + dyn.size :] = ten

    def _bounds(
        self,
        j: int,
        dx0: np.ndarray,
        X: np.ndarray | None = None,
        Xd: np.ndarray | None = None,
        w: np.ndarray | None = None,
        t0: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Bounds for the window at grid j; X, Xd, w, t0: the measured state, the load and the
        tensions there under u_ref,j (exact first stage; None: the reference's own)."""
        H = self.H
        s = slice(j, j + H)
        dv = self._dv[s].copy()
        tref = self._tref[s].copy()
        if X is not None:
            # Exact first stage: the matrix's stage-0 state blocks (grid jm) act on the fixed
            # dx_0; move their product to the right-hand side and put the exact values there.
            jm = j if self._j_matrix is None else self._j_matrix
            dq0, dqd0 = dx0[:6], dx0[6:]
            lin_f = self._Fq[jm] @ dq0 + self._Fqd[jm] @ dqd0
            lin_t = self._Tq[jm] @ dq0 + self._Tqd[jm] @ dqd0
            Xr, Xdr = self._Xr, self._Xdr
            g = self._defect(
                X, Xd, Xr[j], Xdr[j], Xr[j + 1], Xdr[j + 1], self._U[j], w, lin_f, self.dt
            )
            dv[0] = g[0]
            tref[0] = t0 - lin_t
        eq = np.concatenate([dv, self._dq[s]], axis=1).ravel()
        tl = (self._lo - tref).ravel()
        tu = (self._hi - tref).ravel()
        return np.concatenate((dx0, eq, tl)), np.concatenate((dx0, eq, tu))

    def _discrete(self, j: int) -> tuple[np.ndarray, np.ndarray]:
        """Ad, Bd of the discrete model at grid j (the first stage of :meth:`_stages`)."""
        Ad, Bd, _, _ = self._stages(j, 1)
        return Ad[0], Bd[0]

    def _terminal_cost(self) -> np.ndarray:
        Ad, Bd = self._discrete(0)
        P = sla.solve_discrete_are(Ad, Bd, np.diag(self.qdiag), self.r * np.eye(self.n))
        self._P_term = 0.5 * (P + P.T)
        return self._P_term

    def _lqr_gain(self) -> np.ndarray:
        Ad, Bd = self._discrete(0)
        P = self._P_term
        return np.linalg.solve(self.r * np.eye(self.n) + Bd.T @ P @ Bd, Bd.T @ P @ Ad)

    # ------------------------------------------------------------------ step
    def _step(self, t: float, X: np.ndarray, Xd: np.ndarray) -> np.ndarray:
        j = min(int(round(t / self.dt)), self._Xr.shape[0] - self.H - 1)
        self._x_ref = self._Xr[j]
        Xr, Xdr = self._Xr, self._Xdr
        dx0 = self._error(X, Xd, Xr[j], Xdr[j])[0].copy()
        w = self._load(t, X, Xd)
        t0 = self._eval(X, Xd, self._U[j], w)[1].copy()
        refresh = self._j_matrix is None or not (0 <= j - self._j_matrix < self.lin_every)
        if refresh:
            # Jacobians change every lin_every periods: refresh the matrix (and OSQP's
            # factorisation) then, with the blocks of the window starting now. The refresh
            # index is kept only once every matrix is in place (a failed refresh is retried).
            self._j_matrix = None
            self._assemble(j)
            if self.qp == "riccati":
                self._lqp.set_stages(*self._stages(j))
            self._j_matrix = j
        lb, ub = self._bounds(j, dx0, X, Xd, w, t0)
        lb.setflags(write=False)
        ub.setflags(write=False)
        if self.qp == "riccati":
            return self._step_riccati(t, X, Xd, j, refresh, lb, ub, t0)
        Ax = wx = wy = None
        if refresh:
            Ax = self._coo[self._perm]
            Ax.setflags(write=False)
            self._solver.update(Ax=Ax, l=lb, u=ub)
        else:
            self._solver.update(l=lb, u=ub)
        if self._z is not None:
            wx, wy = self._shift(self._z), self._shift_dual(self._y)
            wx.setflags(write=False)
            wy.setflags(write=False)
            self._solver.warm_start(x=wx, y=wy)
        self.last_update = QPUpdate(j, lb, ub, Ax, wx, wy)
        res = self._solver.solve(raise_error=False)
        self.iterations = int(res.info.iter)
        z = np.asarray(res.x, dtype=float)
        nxv = self._dims[2]
        if res.info.status_val == 1 and np.all(np.isfinite(z)):
            self._z, self._y = z, np.asarray(res.y, dtype=float)
            du, ok = self._project(X, Xd, j, t, z[nxv : nxv + self.n], t0)
            if ok:
                self.set_status(ControllerStatus.OK)
            else:
                self.set_status(
                    ControllerStatus.PROJECTION_FAILED, "mpc: tension projection failed"
                )
            return self._U[j] + du
        # Not converged: take OSQP's last iterate (or the LQR law) and project its first input
        # onto the exact tension limits at the measured state, so the hard limits still hold.
        if np.all(np.isfinite(z)):
            du, how = z[nxv : nxv + self.n], "last iterate"
            self._z, self._y = z, np.asarray(res.y, dtype=float)
        else:
            du, how = -self._K_lqr @ dx0, "LQR"
            self._z = self._y = None
        du, ok = self._project(X, Xd, j, t, du, t0)
        self.set_status(
            ControllerStatus.QP_NOT_SOLVED if ok else ControllerStatus.PROJECTION_FAILED,
            f"mpc: {res.info.status}, {how} projected on the tension limits"
            + ("" if ok else " (projection failed)"),
        )
        return self._U[j] + du

    def _stages(self, jm: int, count: int | None = None) -> tuple[np.ndarray, ...]:
        """Stage matrices (Ad, Bd, C = [Tq Tqd], Tu) of ``count`` stages (default H) from grid
        jm: the semi-implicit Euler rows of the constraint matrix (``_assemble``), ``dqd_k+1 =
        Av x_k + Bv du_k``, ``dq_k+1 = dq_k + dt dqd_k+1``."""
        dt, s = self.dt, slice(jm, jm + (self.H if count is None else count))
        Av = np.concatenate([dt * self._Fq[s], np.eye(6) + dt * self._Fqd[s]], axis=2)
        top = np.hstack([np.eye(6), np.zeros((6, 6))]) + dt * Av
        Bv = dt * self._Fu[s]
        Ad = np.concatenate([top, Av], axis=1)
        Bd = np.concatenate([dt * Bv, Bv], axis=1)
        C = np.concatenate([self._Tq[s], self._Tqd[s]], axis=2)
        return Ad, Bd, C, self._Tu[s]

    def _stage_data(self, lb: np.ndarray, ub: np.ndarray) -> tuple[np.ndarray, ...]:
        """x0 (12), offsets e (H, 12) and tension-deviation bounds (H, n) from OSQP's l, u:
        ``e_k = (dt d^v_k + d^q_k, d^v_k)`` (the position row uses dqd_{k+1})."""
        H, n = self.H, self.n
        eq = lb[_NX : _NX + _NX * H].reshape(H, _NX)
        dv, dq = eq[:, :6], eq[:, 6:]
        e = np.hstack([self.dt * dv + dq, dv])
        r0 = _NX + _NX * H
        return lb[:_NX], e, lb[r0:].reshape(H, n), ub[r0:].reshape(H, n)

    def _step_riccati(self, t, X, Xd, j, refresh, lb, ub, t0) -> np.ndarray:
        """The QP by Riccati recursion + primal-dual active set (``qp="riccati"``)."""
        Ax = None
        if refresh:  # the stages are set in _step, before the refresh index is
            Ax = self._coo[self._perm]
            Ax.setflags(write=False)
        self.last_update = QPUpdate(j, lb, ub, Ax, None, None)
        x0, e, lt, ut = self._stage_data(lb, ub)
        ws0 = None if self._ws is None else shift_working_set(self._ws)
        res = self._lqp.solve(x0, e, lt, ut, ws0, self.max_iter)
        self.iterations = res.iterations
        self._ws = res.ws
        self._z = np.concatenate((res.x.ravel(), res.du.ravel()))
        self._y = None
        du, ok = self._project(X, Xd, j, t, res.du[0], t0)
        if res.converged:
            if ok:
                self.set_status(ControllerStatus.OK)
            else:
                self.set_status(
                    ControllerStatus.PROJECTION_FAILED, "mpc: tension projection failed"
                )
        else:
            self.set_status(
                ControllerStatus.QP_NOT_SOLVED if ok else ControllerStatus.PROJECTION_FAILED,
                f"mpc: riccati active set not converged in {res.iterations} passes, last "
                "iterate projected on the tension limits" + ("" if ok else " (projection failed)"),
            )
        return self._U[j] + du

    # ------------------------------------------------------------------ wire faults
    def _reference_inputs(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """u_ref at the times (and ok flags); with failed wires, their tensions at 0 from the
        grid index ``_replan_from`` on (the past keeps the full rig's inputs)."""
        m, ref = self.model, self.reference
        j0 = min(getattr(self, "_replan_from", 0), times.size) if self.failed else 0
        if not self.failed:
            return reference_actuation_many(m, ref, times, self.load, margin=self.margin)
        U, ok = reference_actuation_many(m, ref, times, self.load, margin=self.margin)
        if j0 < times.size:
            U[j0:], ok[j0:] = reference_actuation_many(
                m, ref, times[j0:], self.load, margin=self.margin, failed=sorted(self.failed)
            )
        return U, ok

    def _reconfigure(self) -> bool:
        """Failed wires: tension rows bounded to [0, 0] (the model then predicts the body under
        the other wires; the failed wire's command only moves its own drum)."""
        self._drop_failed()
        return True

    def _replan(self, t: float) -> None:
        """After a hold: the reference inputs ``u_ref`` and the linearisation recomputed from
        ``t`` on with the failed wires' tensions at 0 (so that the QP's optimum is again on the
        reference: no steady offset)."""
        self._replan_from = int(round(t / self.dt))
        self._setup()
        self._drop_failed()

    def _drop_failed(self) -> None:
        for i in self.failed:
            self._lo[i] = self._hi[i] = 0.0

    def _set_reference(self, reference: Any) -> None:
        """A new reference (a safe stop): linearised anew, as at reset, failed wires kept."""
        self.reference = reference
        self._replan_from = int(round(getattr(reference, "t0", 0.0) / self.dt))
        self._setup()
        self._drop_failed()

    def _planned_tensions(self, t, X, Xd, tau) -> np.ndarray:
        return self._eval(X, Xd, tau, self._load(t, X, Xd))[1].copy()

    def _project(self, X, Xd, j, t, du, t0) -> tuple[np.ndarray, bool]:
        """Nearest du with t_min <= t(X, Xd, u_ref + du) <= t_max (tension is affine in tau)."""
        w = self._load(t, X, Xd)
        t_c = self._eval(X, Xd, self._U[j] + du, w)[1]
        if np.all(t_c >= self._lo - 1e-9) and np.all(t_c <= self._hi + 1e-9):
            return du, True
        Tu = self._eval_tu(X, Xd, self._U[j], w)[0].reshape(self.n, self.n, order="F")
        # In tension space: t = t0 + Tu du exactly, so min |du - du_c| over lo <= t <= hi is a
        # bounded least-squares problem in t (BVLS, exact active set).
        B = np.linalg.inv(Tu)
        hi = self._hi
        if self.failed:  # bounds [0, 0]: BVLS needs lo < hi
            hi = np.maximum(hi, self._lo + 1e-9)
        r = lsq_linear(B, du + B @ t0, bounds=(self._lo, hi), method="bvls")
        x = B @ (r.x - t0)
        if r.success and np.all(np.isfinite(x)):
            t_p = self._eval(X, Xd, self._U[j] + x, w)[1]
            if np.all(t_p >= self._lo - 1e-6) and np.all(t_p <= self._hi + 1e-6):
                return x, True
        return du, False

    def _shift_dual(self, y: np.ndarray) -> np.ndarray:
        H, n = self.H, self.n
        dyn = y[_NX : _NX + _NX * H].reshape(H, _NX)
        ten = y[_NX + _NX * H :].reshape(H, n)
        dyn = np.vstack([dyn[1:], dyn[-1:]])
        ten = np.vstack([ten[1:], ten[-1:]])
        return np.concatenate((y[:_NX], dyn.ravel(), ten.ravel()))

    def _shift(self, z: np.ndarray) -> np.ndarray:
        nxv, n = self._dims[2], self.n
        xs = z[:nxv].reshape(-1, _NX)
        us = z[nxv:].reshape(-1, n)
        xs = np.vstack([xs[1:], xs[-1:]])
        us = np.vstack([us[1:], us[-1:]])
        return np.concatenate((xs.ravel(), us.ravel()))

    # ------------------------------------------------------------------ the QP as data
    def qp_data(self, *, current: bool = False) -> QPData:
        """The QP as a description (:class:`QPData`, read-only).

        By default the QP the solver was set up with at ``reset`` (A at grid 0, ``dx_0 = 0``);
        with ``current=True`` the QP as the solver holds it after the last ``step`` (that step's
        ``l``, ``u`` and the latest A values). Raises InputError before ``reset``.
        """
        if self._qp is None:
            raise InputError("MPC.qp_data: the MPC has no QP before reset")
        upd = self.last_update
        if not current or upd is None:
            return self._qp
        return self._qp.with_values(l=upd.l, u=upd.u, Ax=self._coo[self._perm])

    @property
    def qp_updates(self) -> QPUpdates:
        """Which QP data each period changes (see :class:`QPUpdates`)."""
        return QPUpdates(
            every_period=("l", "u"),
            on_refresh=("Ax",),
            fixed=("P", "q"),
            refresh_every=self.lin_every,
            warm_start=self.qp == "osqp",
        )

    def qp_matrices(self) -> dict[str, Any]:
        """The QP's fixed-pattern matrices (P upper, constraint matrix M at grid 0) and sizes;
        :meth:`qp_data` gives the whole QP with its settings."""
        nz, ncon, nxv = self._dims
        return {
            "P": self._P,
            "A": self._M,
            "n_variables": nz,
            "n_constraints": ncon,
            "horizon": self.H,
            "perm": self._perm,
        }


def wrap_angles_pose(d: np.ndarray) -> np.ndarray:
    """Pose differences with the angle entries wrapped to (-pi, pi]."""
    d = np.array(d, dtype=float)
    d[..., 3:6] = wrap_angles_np(d[..., 3:6])
    return d
