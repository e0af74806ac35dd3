"""The paper's PD step (Eq. 7) for the generated C library.

The law is the one of :func:`wdpss_opt.control.paper_pd_function` (``with_load=True``) and
:class:`wdpss_opt.control.PaperPD`:

    tau0 = -(J^T)^+ Q,   Q = K_P e + K_v e_dot + F_g,   F_g = -diag(I, E)^T (w_grav + w_load),

with ``(J^T)^+ = J (J^T J)^-1``, angle errors wrapped to (-pi, pi], ``t_pred`` the tensions the
model predicts under tau0, and the null-space term ``v = argmin |v|`` s.t. ``J^T v = 0`` and
``t_min <= t_pred + v <= t_max``. Where no such v exists the C step returns
``WDPSS_INFEASIBLE`` (Python's PaperPD then uses the least-violating v).

How the C computes it (issue 15: one factorisation instead of two symbolic inverses and a second
QR). The C wraps the angle errors itself (``pd_wrap``, the translation of
:func:`wdpss_opt.rotations.wrap_angles_sym` without libm away from the jumps at odd multiples of
pi) and passes the wrapped pose error ``e`` to the CasADi part ``wdpss_ca_pd_terms``, which
gives only formulas of the model, no solve: ``J`` and ``Q`` (from
:func:`wdpss_opt.control.paper_pd.pd_force_sym`, the law's one home, see :func:`pd_terms_sym`)
and the terms of the dynamics from the model's ``inverse_dynamics`` (wire wrench ``w(Xdd)``,
actuator forces ``f(Xdd) = f0 + diag(m) J Xdd``, both affine in the pose acceleration). The wire
balance ``w(Xdd) = A (tau0 + f(Xdd))`` premultiplied by ``diag(I, E)^T`` (``diag(I, E)^T A =
-J^T``) and ``-J^T tau0 = Q`` give the symmetric positive definite system

    (M0 + J^T diag(m) J) Xdd = g - J^T f0,   M0 = diag(I, E)^T dw/dXdd,
    g = Q - diag(I, E)^T w(0),   t_pred = tau0 + f0 + diag(m) J Xdd.

The CasADi part is one Function with its common subexpressions merged, ``J`` and ``f0`` wire by
wire in one output ``JF`` (:func:`per_wire_terms`) and the outputs in the order ``(M0, JF, g,
Q)``: CasADi emits the operations in the order of the output elements, and this order keeps the
fewest values alive at once (``scripts/pd_instructions.py`` counts them).

In ``wdpss_tension.c``: ``wdpss_pinv_factor_jf`` makes one Householder QR ``J = Q1 R`` from
``JF``; ``wdpss_pinv_dynamics`` adds ``J^T diag(m) J`` (``m R^T R`` when all actuator inertias
are equal, ``PD_EQUAL_INERTIA``) and solves the system by Cholesky; ``wdpss_pinv_solve`` gives
``tau0 = -Q1 R^-T Q`` and the null space ``Q2`` of the exact polygon search for v, in one pass
over the reflectors. The numbers are the Python controller's to rounding
(``tests/test_codegen_pd_fast.py``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from ..control import gain_matrix
from ..control.paper_pd import pd_force_sym
from ..model import Robot
from .common import CodegenError, template
from .ctext import c_array, function_doc
from .functions import PREFIX, CFunction, Port, check_ports

#: Default gains, those of :class:`wdpss_opt.control.PaperPD` (translation, rotation):
#: K_P in N/m and N m/rad, K_v in N s/m and N m s/rad.
DEFAULT_KP = (400.0, 100.0)
DEFAULT_KV = (140.0, 40.0)


@dataclass(frozen=True)
class PDFunction(CFunction):
    """The CasADi part of the PD step and what the C step around it compiles in."""

    actuator_inertia: tuple[float, ...] = ()
    gains_text: tuple[str, str] = ("", "")


def pd_terms_sym(robot: Robot, Kp: np.ndarray, Kv: np.ndarray):
    """Inputs, input names and outputs ``(M0 packed upper, JF, g, Q)`` of the CasADi part (see
    the module docstring; ``JF`` holds ``J`` and ``f0`` wire by wire, :func:`per_wire_terms`).

    The pose error enters already wrapped (input ``e``, wrapped by the C, ``pd_wrap``): ``Q`` of
    :func:`~wdpss_opt.control.paper_pd.pd_force_sym` (the law's one home) is
    ``Q(X_ref) = Q|_{X_ref = X} + K e``, ``K = dQ/dX_ref`` (its error term ``K_P e`` with ``e``
    the wrapped ``X_ref - X``, whose derivative is 1 at ``X_ref = X``), exactly, as long as the
    law is affine in the wrapped error with a constant ``K``: checked here
    (:class:`~wdpss_opt.codegen.common.CodegenError` if not) and, on random states with angle
    errors beyond pi, against the Python controller by ``tests/test_codegen_pd_fast.py``.
    """
    X, Xd = ca.SX.sym("X", 6), ca.SX.sym("Xd", 6)
    Xr, Xdr, w_load = ca.SX.sym("X_ref", 6), ca.SX.sym("Xd_ref", 6), ca.SX.sym("w_load", 6)
    e = ca.SX.sym("e", 6)
    J, Ef, Q_ref = pd_force_sym(robot, Kp, Kv, X, Xd, Xr, Xdr, w_load)
    K = ca.substitute(ca.jacobian(Q_ref, Xr), Xr, X)
    if ca.depends_on(K, ca.vertcat(X, Xd, Xr, Xdr, w_load)):
        raise CodegenError(
            "pd_force_sym: the PD law is no longer affine in the wrapped pose error with a "
            "constant gain; the generated step (wdpss_opt.codegen.pd) must be adapted"
        )
    Q = ca.substitute(Q_ref, Xr, X) + ca.mtimes(K, e)
    Xdd = ca.SX.sym("Xdd", 6)
    w_wires, f_act = robot.functions["inverse_dynamics"](X, Xd, Xdd, w_load)
    zero = ca.DM.zeros(6)
    M0 = ca.mtimes(Ef.T, ca.jacobian(w_wires, Xdd))
    g = Q - ca.mtimes(Ef.T, ca.substitute(w_wires, Xdd, zero))
    f0 = ca.substitute(f_act, Xdd, zero)
    packed = ca.vertcat(*[M0[i, j] for j in range(6) for i in range(j + 1)])
    # this order of the outputs (and JF wire by wire) gives the fewest instructions at -O2
    outs = [ca.densify(o) for o in (packed, per_wire_terms(J, f0), g, Q)]
    return [X, Xd, e, Xdr, w_load], ["X", "Xd", "e", "Xd_ref", "w_load"], outs


def per_wire_terms(J, f0):
    """``JF`` (7 x n): column k is wire k's row of ``J`` (6) and its ``f0`` (1).

    The layout is chosen for the generated code, not for the caller: CasADi emits the
    operations in the order of the output elements, so wire by wire the values of one wire
    (its unit vector, its rates) are used up before the next wire's are computed and far fewer
    must be kept in memory (211 instructions fewer a call than ``J``, ``f0`` as two outputs,
    ``scripts/pd_instructions.py``)."""
    n = J.shape[0]
    return ca.horzcat(*[ca.vertcat(J[k, :].T, f0[k]) for k in range(n)])


def pd_function(robot: Robot, Kp: Any = None, Kv: Any = None) -> PDFunction:
    """The CasADi part of the PD step as :class:`PDFunction` ``wdpss_ca_pd_terms``.

    ``pd_terms(X, Xd, e, Xd_ref, w_load) -> (M0, JF, g, Q)``, ``e`` the wrapped pose error,
    ``JF`` the per-wire ``(J, f0)`` of :func:`per_wire_terms`;
    gains as for :func:`wdpss_opt.control.gain_matrix` (scalar, 2 values, 6 values or 6 x 6),
    default :data:`DEFAULT_KP`, :data:`DEFAULT_KV`. The gains are compiled in.
    """
    Kp = gain_matrix("Kp", DEFAULT_KP if Kp is None else Kp)
    Kv = gain_matrix("Kv", DEFAULT_KV if Kv is None else Kv)
    ins, names, outs = pd_terms_sym(robot, Kp, Kv)
    out_names = ["M0", "JF", "g", "Q"]
    f = ca.Function(PREFIX + "pd_terms", ins, outs, names, out_names, {"cse": True})
    n = robot.n_wires
    in_ports = (
        Port("X", 6, 1, "m, rad", "measured pose"),
        Port("Xd", 6, 1, "m/s, rad/s", "measured pose rate (Euler-angle rates)"),
        Port(
            "e",
            6,
            1,
            "m, rad",
            "pose error X_ref - X, angle errors wrapped to (-pi, pi] (wdpss_pd_step wraps them)",
        ),
        Port("Xd_ref", 6, 1, "m/s, rad/s", "desired pose rate"),
        Port(
            "w_load",
            6,
            1,
            "N, N m",
            "static load to compensate besides gravity (force, "
            "moment about the reference point, fixed frame); zeros for none",
        ),
    )
    out_ports = (
        Port(
            "M0",
            21,
            1,
            "kg, kg m, kg m^2",
            "rigid-body mass matrix in Euler coordinates, packed upper triangle "
            "((i, j), i <= j, at i + j (j + 1) / 2)",
        ),
        Port(
            "JF",
            7,
            n,
            "1, m/rad; N",
            "wire by wire (column k = wire k): rows 0-5 the length Jacobian's row dl_k/dX, "
            "row 6 f0_k, the actuator inertia and damping force at Xdd = 0",
        ),
        Port("g", 6, 1, "N, N m", "Q - diag(I, E)^T w(Xdd = 0)"),
        Port("Q", 6, 1, "N, N m", "K_P e + K_v e_dot + F_g, generalised force of the law"),
    )
    doc = (
        "Eq. (7) PD law, the formulas without any solve (wdpss_opt.codegen.pd): "
        f"gains K_P = {_gain_text(Kp)}, K_v = {_gain_text(Kv)}; called by wdpss_pd_step."
    )
    check_ports(f, in_ports, out_ports)
    return PDFunction(
        "pd_terms",
        f,
        doc,
        in_ports,
        out_ports,
        tuple(float(m) for m in robot.geometry.actuator_inertia),
        (_gain_text(Kp), _gain_text(Kv)),
    )


def _gain_text(K: np.ndarray) -> str:
    if np.count_nonzero(K - np.diag(np.diag(K))) == 0:
        return "diag(" + ", ".join(f"{v:g}" for v in np.diag(K)) + ")"
    return "[" + "; ".join(" ".join(f"{v:g}" for v in row) for row in K) + "]"


def pd_header(pd: PDFunction, sizes: dict[str, int]) -> str:
    """Header text of the PD step (law, full step, its solver, the raw CasADi part)."""
    text = template("pd_step.h.in").replace(
        "@@PD_TERMS_DOC@@", function_doc(pd, pd.c_name + " (raw CasADi API only)", sizes)
    )
    kp, kv = pd.gains_text
    return text.replace("@@KP@@", kp).replace("@@KV@@", kv).replace("@@N@@", _n(pd))


def pd_source(pd: PDFunction) -> str:
    """C source of the PD step (``wdpss_pd_law``, ``wdpss_pd_step``)."""
    text = template("pd_step.c.in").replace("@@MV@@", c_array(pd.actuator_inertia))
    text = text.replace("@@EQUAL_INERTIA@@", _equal_inertia(pd.actuator_inertia))
    return text.replace("@@CA@@", pd.c_name).replace("@@N@@", _n(pd))


def _equal_inertia(m: tuple[float, ...]) -> str:
    """``#define PD_EQUAL_INERTIA 1`` when every actuator inertia is the same (then J^T diag(m)
    J = m R^T R from the QR of J), else 0."""
    if len(set(m)) == 1:
        note, flag = "Every actuator inertia is the same: J^T diag(m) J = m R^T R.", 1
    else:
        note, flag = "Actuator inertias differ: J^T diag(m) J from J.", 0
    return f"/* {note} */\n#define PD_EQUAL_INERTIA {flag}\n"


def _n(pd: CFunction) -> str:
    """The number of wires: the columns of the output JF."""
    return str(next(p.cols for p in pd.outputs if p.name == "JF"))
