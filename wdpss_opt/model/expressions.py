"""The rig's symbolic model: every kinematics and dynamics expression, built once per geometry.

Conventions (see ``docs/model.md`` for the derivation):

* Pose ``X = (x, y, z, roll, pitch, yaw)``: reference point in the fixed frame (m), Z-Y-X Euler
  angles (rad), ``R = Rz(yaw) Ry(pitch) Rx(roll)``.
* Wire i: ``P_i = p + R a_i``, ``l_i = |B_i - P_i|``, ``u_i = (B_i - P_i) / l_i`` (to the base).
* Structure matrix ``A`` (6 x n), column ``[u_i; (R a_i) x u_i]``: the wires put ``A t`` on the
  model (force, moment about the reference point, fixed frame).
* Length Jacobian ``J = dl/dX = -A^T diag(I, E)``, with ``omega = E(att) att_dot``.
* Actuators: ``M l_ddot + B l_dot = t - tau`` (``tau`` reels in; ``tau = t`` at rest).
* Rigid body about the reference point O, centre of mass ``c = R com``:
  ``m (a_O + w_dot x c + w x (w x c)) = F`` and ``I_O w_dot + w x I_O w + m c x a_O = M_O``.

The implicit wrench residual ``r(X, Xd, Xdd, tau, w_ext) = [F_in; M_in] - A t - w_grav - w_ext``
with ``t = tau + M l_ddot + B l_dot`` is zero exactly when the motion obeys Eq. (6) (it is Eq. (6)
premultiplied by ``diag(I, E)^-T``, valid also where E is singular). :func:`core_terms` is the
one home of these terms; :func:`build_functions` (Euler form) and :mod:`.twist` (the
singularity-free twist form the simulator and the SO(3) controllers use) both derive from it.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from ..geometry import Geometry
from ..rotations import (
    euler_rate_map_dot_sym,
    euler_rate_map_sym,
    euler_rates_sym,
    inertia_about_point_np,
    rot_zyx_sym,
)

_skew_cross = ca.cross


@dataclass
class Core:
    """Expressions of the rigid body + wires for a pose given as (p, R) and a twist."""

    joints: ca.SX
    lengths: ca.SX
    units: ca.SX
    A: ca.SX
    ldot: ca.SX
    lddot: ca.SX
    w_inertia: ca.SX
    w_grav: ca.SX


def core_terms(g: Geometry, p, R, v, omega, vdot, omegadot) -> Core:
    """Every term of the rigid body on its wires, for a pose (p, R), twist (v, omega) and twist
    acceleration (vdot, omegadot): the one home of the kinematics and dynamics expressions."""
    n = g.n_wires
    B = ca.DM(g.base.T)
    a = ca.DM(g.attach.T)
    r = ca.mtimes(R, a)  # 3 x n, joint offsets in the fixed frame
    P = ca.repmat(p, 1, n) + r
    d = B - P
    lengths = ca.sqrt(ca.sum1(d * d)).T
    U = d / ca.repmat(lengths.T, 3, 1)
    moments = ca.horzcat(*[_skew_cross(r[:, i], U[:, i]) for i in range(n)])
    A = ca.vertcat(U, moments)
    ldot, lddot = [], []
    ww_r = [_skew_cross(omega, _skew_cross(omega, r[:, i])) for i in range(n)]
    for i in range(n):
        vp = v + _skew_cross(omega, r[:, i])
        ap = vdot + _skew_cross(omegadot, r[:, i]) + ww_r[i]
        ld = -ca.dot(U[:, i], vp)
        ldot.append(ld)
        lddot.append((ca.dot(vp, vp) - ld * ld) / lengths[i] - ca.dot(U[:, i], ap))
    m = g.mass
    cb = ca.DM(g.com)
    c = ca.mtimes(R, cb)
    I_ref_body = inertia_about_point_np(g.inertia, m, g.com)
    I_O = ca.mtimes([R, ca.DM(I_ref_body), R.T])
    F_in = m * (vdot + _skew_cross(omegadot, c) + _skew_cross(omega, _skew_cross(omega, c)))
    M_in = (
        ca.mtimes(I_O, omegadot)
        + _skew_cross(omega, ca.mtimes(I_O, omega))
        + m * _skew_cross(c, vdot)
    )
    fg = m * ca.DM(g.gravity)
    w_grav = ca.vertcat(fg, _skew_cross(c, fg))
    return Core(
        P, lengths, U, A, ca.vertcat(*ldot), ca.vertcat(*lddot), ca.vertcat(F_in, M_in), w_grav
    )


def build_functions(g: Geometry) -> dict[str, ca.Function]:
    """Build every named ``casadi.Function`` of the model for geometry ``g`` (SX, once)."""
    n = g.n_wires
    X, Xd, Xdd = ca.SX.sym("X", 6), ca.SX.sym("Xd", 6), ca.SX.sym("Xdd", 6)
    tau, w_ext = ca.SX.sym("tau", n), ca.SX.sym("w_ext", 6)
    att, attd, attdd = X[3:6], Xd[3:6], Xdd[3:6]
    R = rot_zyx_sym(att)
    E = euler_rate_map_sym(att)
    omega = ca.mtimes(E, attd)
    E_dot_attd = ca.mtimes(euler_rate_map_dot_sym(att, attd), attd)
    omegadot = ca.mtimes(E, attdd) + E_dot_attd
    core = core_terms(g, X[0:3], R, Xd[0:3], omega, Xdd[0:3], omegadot)
    Mv, Bv = ca.DM(g.actuator_inertia), ca.DM(g.actuator_damping)
    t_impl = tau + Mv * core.lddot + Bv * core.ldot
    resid = core.w_inertia - ca.mtimes(core.A, t_impl) - core.w_grav - w_ext
    E_full = ca.diagcat(ca.DM.eye(3), E)

    # Forward dynamics: the residual is affine in the twist acceleration nu_dot = (a_O, w_dot).
    nud = ca.SX.sym("nud", 6)
    core_t = core_terms(g, X[0:3], R, Xd[0:3], omega, nud[0:3], nud[3:6])
    t_t = tau + Mv * core_t.lddot + Bv * core_t.ldot
    res_t = core_t.w_inertia - ca.mtimes(core_t.A, t_t) - core_t.w_grav - w_ext
    H = ca.jacobian(res_t, nud)
    b0 = ca.substitute(res_t, nud, ca.DM.zeros(6))
    nud_sol = ca.solve(H, -b0)
    Xdd_sol = ca.vertcat(nud_sol[0:3], euler_rates_sym(att, nud_sol[3:6] - E_dot_attd))
    t_sol = ca.substitute(t_t, nud, nud_sol)

    # Inverse dynamics: wrench the wires must exert, and the actuator inertia/damping forces.
    f_act = Mv * core.lddot + Bv * core.ldot
    w_wires = core.w_inertia - core.w_grav - w_ext

    # Singularity-free twist form for simulation: pose (p, R as 9 column-major entries).
    p_s, R9 = ca.SX.sym("p", 3), ca.SX.sym("R", 9)
    v_s, om_s = ca.SX.sym("v", 3), ca.SX.sym("omega", 3)
    Rm = ca.reshape(R9, 3, 3)
    core_r = core_terms(g, p_s, Rm, v_s, om_s, nud[0:3], nud[3:6])
    t_r = tau + Mv * core_r.lddot + Bv * core_r.ldot
    res_r = core_r.w_inertia - ca.mtimes(core_r.A, t_r) - core_r.w_grav - w_ext
    nud_r = ca.solve(ca.jacobian(res_r, nud), -ca.substitute(res_r, nud, ca.DM.zeros(6)))
    t_r_sol = ca.substitute(t_r, nud, nud_r)

    def F(name, ins, outs, in_names, out_names):  # dense outputs: numpy buffers need them
        return ca.Function(name, ins, [ca.densify(o) for o in outs], in_names, out_names)

    fns = [
        F("rotation", [X], [R], ["X"], ["R"]),
        F("euler_rate_map", [X], [E], ["X"], ["E"]),
        F("joints", [X], [core.joints], ["X"], ["P"]),
        F("lengths", [X], [core.lengths], ["X"], ["l"]),
        F("unit_vectors", [X], [core.units], ["X"], ["U"]),
        F("structure_matrix", [X], [core.A], ["X"], ["A"]),
        F("lengths_and_structure", [X], [core.lengths, core.A], ["X"], ["l", "A"]),
        F("length_jacobian", [X], [ca.jacobian(core.lengths, X)], ["X"], ["J"]),
        F(
            "lengths_and_jacobian",
            [X],
            [core.lengths, ca.jacobian(core.lengths, X)],
            ["X"],
            ["l", "J"],
        ),
        F("length_jacobian_closed", [X], [-ca.mtimes(core.A.T, E_full)], ["X"], ["J"]),
        F("gravity_wrench", [X], [core.w_grav], ["X"], ["w_grav"]),
        F(
            "wire_rates",
            [X, Xd, Xdd],
            [core.ldot, core.lddot],
            ["X", "Xd", "Xdd"],
            ["ldot", "lddot"],
        ),
        F("residual", [X, Xd, Xdd, tau, w_ext], [resid], ["X", "Xd", "Xdd", "tau", "w_ext"], ["r"]),
        F("tensions_implicit", [X, Xd, Xdd, tau], [t_impl], ["X", "Xd", "Xdd", "tau"], ["t"]),
        F("forward_dynamics", [X, Xd, tau, w_ext], [Xdd_sol], ["X", "Xd", "tau", "w_ext"], ["Xdd"]),
        F("tensions", [X, Xd, tau, w_ext], [t_sol], ["X", "Xd", "tau", "w_ext"], ["t"]),
        F(
            "inverse_dynamics",
            [X, Xd, Xdd, w_ext],
            [w_wires, f_act],
            ["X", "Xd", "Xdd", "w_ext"],
            ["w_wires", "f_act"],
        ),
        F(
            "forward_dynamics_twist",
            [p_s, R9, v_s, om_s, tau, w_ext],
            [nud_r, t_r_sol],
            ["p", "R", "v", "omega", "tau", "w_ext"],
            ["nud", "t"],
        ),
        F("lengths_and_structure_R", [p_s, R9], [core_r.lengths, core_r.A], ["p", "R"], ["l", "A"]),
    ]
    return {f.name(): f for f in fns}
