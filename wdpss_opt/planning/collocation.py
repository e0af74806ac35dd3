"""Lagrange collocation on one interval: nodes, differentiation, quadrature, interpolation.

Nodes ``tau_0 = 0 < tau_1 < ... < tau_d`` on the unit interval (Radau: tau_d = 1; Legendre: all
interior). A state polynomial of degree d through the node values ``z_r`` has
``z(tau) = sum_r L_r(tau) z_r``; its time derivative at node j is ``sum_r C[r, j] z_r / h``.
"""

from __future__ import annotations

from functools import cache

import casadi as ca
import numpy as np


@cache
def nodes(degree: int, scheme: str) -> tuple[float, ...]:
    """``(0, tau_1, ..., tau_d)`` of the scheme (radau | legendre)."""
    return (0.0, *[float(x) for x in ca.collocation_points(degree, scheme)])


@cache
def basis(degree: int, scheme: str) -> np.ndarray:
    """Polynomial coefficients (d+1, d+1), row r = L_r in increasing powers of tau."""
    tau = np.array(nodes(degree, scheme))
    V = np.vander(tau, increasing=True)  # V[i, p] = tau_i^p
    return np.linalg.inv(V).T  # L_r(tau_i) = delta_ri


def lagrange(degree: int, scheme: str, tau, der: int = 0) -> np.ndarray:
    """Basis values (or ``der``-th derivatives) at ``tau`` (m,) -> (m, d+1)."""
    coef = basis(degree, scheme)
    tau = np.atleast_1d(np.asarray(tau, dtype=float))
    out = np.empty((tau.size, degree + 1))
    for r in range(degree + 1):
        p = np.polynomial.Polynomial(coef[r])
        out[:, r] = p.deriv(der)(tau) if der else p(tau)
    return out


@cache
def coefficients(degree: int, scheme: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``C`` (d+1, d) derivative at the collocation nodes, ``D`` (d+1,) value at tau = 1,
    ``B`` (d,) quadrature weights of the collocation nodes on [0, 1]."""
    tau = np.array(nodes(degree, scheme))
    C = lagrange(degree, scheme, tau[1:], der=1).T
    D = lagrange(degree, scheme, [1.0])[0]
    # weights that integrate the interpolant of values at tau_1..tau_d (exact for degree d-1)
    Vq = np.vander(tau[1:], increasing=True).T
    moments = 1.0 / np.arange(1, degree + 1)
    B = np.linalg.solve(Vq, moments)
    return C, D, B
