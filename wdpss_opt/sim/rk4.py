"""One classic RK4 step of the plants' state, with R put back on SO(3): the plants' one integrator.

The state starts ``(p, R9, ...)`` with ``R9`` the rotation matrix flattened column-major (see
:mod:`.plant`). After the RK4 step one Newton step of the polar decomposition
``R <- R (3 I - R^T R) / 2`` puts R back on SO(3) (the RK4 drift is ~1e-12 per step, the Newton
step squares it).
"""

from __future__ import annotations

from collections.abc import Callable

import casadi as ca

__all__ = ["rk4_so3_step"]


def rk4_so3_step(f: Callable[[ca.SX], ca.SX], x: ca.SX, h: float, k1: ca.SX | None = None) -> ca.SX:
    """``x`` after one RK4 step of ``h`` seconds of ``x_dot = f(x)``, R re-orthonormalised.

    ``k1``: ``f(x)`` when the caller has it already (so that the expression is built once)."""
    k1 = f(x) if k1 is None else k1
    k2 = f(x + 0.5 * h * k1)
    k3 = f(x + 0.5 * h * k2)
    k4 = f(x + h * k3)
    xn = x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    Rm = ca.reshape(xn[3:12], 3, 3)
    Rm = 0.5 * ca.mtimes(Rm, 3 * ca.DM.eye(3) - ca.mtimes(Rm.T, Rm))
    return ca.vertcat(xn[0:3], ca.reshape(Rm, 9, 1), xn[12:])
