"""The singularity-free twist form of the dynamics, with wires that may be slack.

Pose as ``(p, R)`` (``R9 = R.T.ravel()``, column-major), twist ``nu = (v, omega)`` (velocity of
the reference point O and angular velocity, fixed frame), twist acceleration
``nud = (a_O, omega_dot)``. A taut mask ``s`` (1 taut, 0 slack) removes slack wires from the
model: the residual of :func:`~wdpss_opt.model.expressions.core_terms`,

    r(nud) = w_inertia - A diag(s) t_all - w_grav - w_ext,   t_all = tau + M l_ddot + B l_dot,

is affine in ``nud`` with Jacobian ``H = M_rb + A diag(s m) A^T`` (the mass matrix), so
``nud = -H^-1 r(0)``. Nothing here is written twice: the terms are those of the Euler-form
functions in :func:`~wdpss_opt.model.expressions.build_functions`.

Simulation state ``x = (p, R9, v, omega, lw, lwd)`` (18 + 2 n): the last 2 n entries are the
paid-out drum length and its rate per wire; a slack drum runs free, ``m lw_ddot = -tau - b lw_dot``.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from ..geometry import Geometry
from .expressions import core_terms

__all__ = ["TwistModel"]


class TwistModel:
    """CasADi functions of the twist-form plant for one geometry (built once per robot; use
    :attr:`wdpss_opt.model.Robot.twist`).

    Functions (all dense, SX):

    * ``dyn(p, R, v, omega, tau, w_ext, s) -> (nud, t, H)``: twist acceleration with the taut
      mask ``s``, the would-be tension of every wire ``tau + M l_ddot + B l_dot`` (the tension
      of the taut ones), and the mass matrix ``H``.
    * ``inverse(p, R, v, omega, nud, w_ext) -> (w_wires, f_act)``: the wrench the wires must
      exert for the twist acceleration nud, and the actuator forces ``M l_ddot + B l_dot``
      (``tau = t - f_act`` for tensions t with ``A t = w_wires``), all wires taut.
    * ``energy(x, s) -> (kinetic, potential)``: J; potential of gravity about the fixed origin.
    * ``lengths_rates(x) -> (l, ldot, A)``.
    * ``rhs(x, tau, w_ext, s) -> (xdot, t, l)``: the state derivative, for integrators.
    """

    def __init__(self, geometry: Geometry) -> None:
        g = self.geometry = geometry
        self.n = n = g.n_wires
        self.nx = 18 + 2 * n
        self.m = np.asarray(g.actuator_inertia, dtype=float)
        self.b = np.asarray(g.actuator_damping, dtype=float)
        p, R9 = ca.SX.sym("p", 3), ca.SX.sym("R", 9)
        v, w = ca.SX.sym("v", 3), ca.SX.sym("omega", 3)
        tau, w_ext, s = ca.SX.sym("tau", n), ca.SX.sym("w_ext", 6), ca.SX.sym("s", n)
        nud = ca.SX.sym("nud", 6)
        F = ca.Function
        d = self._masked(p, R9, v, w, tau, w_ext, s)
        self.dyn = F(
            "twist_dyn",
            [p, R9, v, w, tau, w_ext, s],
            [ca.densify(d["nud"]), ca.densify(d["t"]), ca.densify(d["H"])],
            ["p", "R", "v", "omega", "tau", "w_ext", "s"],
            ["nud", "t", "H"],
        )
        c = core_terms(g, p, ca.reshape(R9, 3, 3), v, w, nud[0:3], nud[3:6])
        w_wires = c.w_inertia - c.w_grav - w_ext
        f_act = ca.DM(self.m) * c.lddot + ca.DM(self.b) * c.ldot
        self.inverse = F(
            "twist_inverse",
            [p, R9, v, w, nud, w_ext],
            [ca.densify(w_wires), ca.densify(f_act)],
            ["p", "R", "v", "omega", "nud", "w_ext"],
            ["w_wires", "f_act"],
        )
        x = ca.SX.sym("x", self.nx)
        self.energy = F(
            "energy", [x, s], list(self._energy(x, s)), ["x", "s"], ["kinetic", "potential"]
        )
        px, R9x, vx, wx, _, _ = self.split(x)
        c0 = core_terms(g, px, ca.reshape(R9x, 3, 3), vx, wx, ca.DM.zeros(3), ca.DM.zeros(3))
        self.lengths_rates = F(
            "lengths_rates",
            [x],
            [c0.lengths, c0.ldot, ca.densify(c0.A)],
            ["x"],
            ["l", "ldot", "A"],
        )
        self.rhs = F(
            "twist_rhs",
            [x, tau, w_ext, s],
            list(self._rhs(x, tau, w_ext, s)),
            ["x", "tau", "w_ext", "s"],
            ["xdot", "t", "l"],
        )

    def split(self, x) -> tuple:
        """``(p, R9, v, omega, lw, lwd)`` slices of a state vector."""
        n = self.n
        return x[0:3], x[3:12], x[12:15], x[15:18], x[18 : 18 + n], x[18 + n : 18 + 2 * n]

    def _masked(self, p, R9, v, w, tau, w_ext, s) -> dict[str, Any]:
        """Masked twist dynamics (symbolic): nud, would-be tensions, mass matrix, wire terms."""
        g = self.geometry
        nud = ca.SX.sym("nud", 6)
        c = core_terms(g, p, ca.reshape(R9, 3, 3), v, w, nud[0:3], nud[3:6])
        t_all = tau + ca.DM(self.m) * c.lddot + ca.DM(self.b) * c.ldot
        res = c.w_inertia - ca.mtimes(c.A, s * t_all) - c.w_grav - w_ext
        H = ca.jacobian(res, nud)
        nud_sol = ca.solve(H, -ca.substitute(res, nud, ca.DM.zeros(6)))
        t_sol, lddot = ca.substitute([t_all, c.lddot], [nud], [nud_sol])
        return {"nud": nud_sol, "t": t_sol, "H": H, "lddot": lddot, "ldot": c.ldot, "l": c.lengths}

    def _energy(self, x, s) -> tuple:
        g = self.geometry
        p, R9, v, w, _, lwd = self.split(x)
        Rm = ca.reshape(R9, 3, 3)
        nud = ca.SX.sym("nud", 6)
        c = core_terms(g, p, Rm, v, w, nud[0:3], nud[3:6])
        nu = ca.vertcat(v, w)
        Mrb = ca.jacobian(c.w_inertia, nud)  # the rigid-body mass matrix about O
        Mv = ca.DM(self.m)
        kin = 0.5 * ca.dot(nu, ca.mtimes(Mrb, nu)) + 0.5 * ca.sum1(
            Mv * (s * c.ldot**2 + (1 - s) * lwd**2)
        )
        pot = -g.mass * ca.dot(ca.DM(g.gravity), p + ca.mtimes(Rm, ca.DM(g.com)))
        return kin, pot

    def _rhs(self, x, tau, w_ext, s) -> tuple:
        p, R9, v, w, _, lwd = self.split(x)
        d = self._masked(p, R9, v, w, tau, w_ext, s)
        Rdot = ca.mtimes(ca.skew(w), ca.reshape(R9, 3, 3))
        m_safe = ca.DM(np.where(self.m > 0, self.m, 1.0))
        drum_free = -(tau + ca.DM(self.b) * lwd) / m_safe
        lw_dot = s * d["ldot"] + (1 - s) * lwd
        lwd_dot = s * d["lddot"] + (1 - s) * drum_free
        xdot = ca.vertcat(v, ca.reshape(Rdot, 9, 1), d["nud"], lw_dot, lwd_dot)
        return xdot, d["t"], d["l"]
