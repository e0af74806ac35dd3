"""Forced-oscillation data -> aerodynamic moment -> in-phase and out-of-phase derivatives.

The reduction (``docs/dynamic_testing.md``), for one run sampled at times ``t_j`` over whole
steady cycles of the oscillation frequency ``f`` (``omega = 2 pi f``):

1. Motion: a least-squares fit of a truncated Fourier series (the constant, ``f`` and its
   harmonics up to ``H f``) to the measured poses gives ``X``, ``Xd`` and ``Xdd`` at every
   sample without differentiating noise (:func:`fit_harmonics`).
2. Balance: the aerodynamic wrench ``w_aero = w_wires(X, Xd, Xdd) - A(X) t`` from the measured
   tensions ``t`` (:func:`wdpss_opt.balance.estimate_aero`: the inertial and gravity wrenches
   have their one home there); force, moment about the reference point, fixed frame.
3. Coefficients: the moment about the aero data's moment reference point, in aircraft axes
   (``M_ac = T R^T (M_O - (R r_ref) x F)``, ``T`` = :data:`wdpss_opt.aero.BODY_TO_AIRCRAFT`),
   divided by ``q S c`` (pitch, Cm) or ``q S b`` (roll Cl, yaw Cn), ``q`` the wind-on dynamic
   pressure (also for the wind-off tare) (:func:`moment_coefficients`).
4. First harmonics: the swept angle and the coefficient are fitted by the same Fourier series;
   with phasors ``Z = a_1 - i b_1`` (so ``y_1(t) = Re(Z e^{i omega t})``) the transfer
   ``G = Z_C / Z_theta = K_s + i omega k K_d`` holds the in-phase slope ``K_s`` (per rad of the
   rig's angle) and the out-of-phase (damping) term ``K_d`` (per rad of ``theta_dot k``,
   ``k = c / (2 V)`` or ``b / (2 V)``) (:func:`transfer`).
5. Tare: ``G_aero = G_wind_on - G_wind_off`` (the same motion wind-off: whatever the model of the
   inertia and gravity misses cancels); standard errors from the residuals of both fits,
   propagated to first order (:func:`in_out_of_phase`).

Everything here is numpy on recorded arrays; nothing runs a simulation.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from ..aero import BODY_TO_AIRCRAFT
from ..balance import estimate_aero
from ..errors import InputError
from ..rotations import rot_zyx_np
from ..scenario import AXES

__all__ = [
    "HarmonicFit",
    "Reduced",
    "fit_harmonics",
    "harmonic_basis",
    "in_out_of_phase",
    "moment_coefficients",
    "reduce_run",
    "transfer",
]

#: Column of :func:`moment_coefficients` per axis: Cl (roll), Cm (pitch), Cn (yaw).
MOMENT_COLUMN = {"roll": 0, "pitch": 1, "yaw": 2}


def harmonic_basis(t: Any, frequency: float, harmonics: int, der: int = 0) -> np.ndarray:
    """Fourier regressors (N, 2H+1) at times ``t`` (s), or their ``der``-th time derivative.

    Columns: ``1, cos(w t), sin(w t), cos(2 w t), sin(2 w t), ..., sin(H w t)``, ``w = 2 pi f``.
    """
    t = np.asarray(t, dtype=float)
    w = 2 * math.pi * frequency
    cols = [np.full(t.shape, 1.0 if der == 0 else 0.0)]
    for h in range(1, harmonics + 1):
        hw = h * w
        c, s = np.cos(hw * t), np.sin(hw * t)
        if der == 0:
            cols += [c, s]
        elif der == 1:
            cols += [-hw * s, hw * c]
        elif der == 2:
            cols += [-(hw**2) * c, -(hw**2) * s]
        else:
            raise InputError(f"harmonic_basis: der must be 0, 1 or 2, got {der}")
    return np.stack(cols, axis=-1)


@dataclasses.dataclass(frozen=True, eq=False)
class HarmonicFit:
    """A least-squares Fourier series fitted to k signals (see :func:`fit_harmonics`).

    Attributes:
        frequency: Hz; harmonics: H.
        coef: (2H+1, k) coefficients in the order of :func:`harmonic_basis`.
        gram_inv: (2H+1, 2H+1) ``(B^T B)^-1``.
        sigma2: (k,) residual variances ``RSS / (N - 2H - 1)`` (the noise estimate).
        n: number of samples.
    """

    frequency: float
    harmonics: int
    coef: np.ndarray
    gram_inv: np.ndarray
    sigma2: np.ndarray
    n: int

    @property
    def dof(self) -> int:
        """Residual degrees of freedom ``N - (2H + 1)``."""
        return self.n - self.coef.shape[0]

    def __call__(self, t: Any, der: int = 0) -> np.ndarray:
        """The fitted signals (or their ``der``-th derivative) at times ``t``: (N, k)."""
        return harmonic_basis(t, self.frequency, self.harmonics, der) @ self.coef

    def first(self, col: int = 0) -> np.ndarray:
        """``(a_1, b_1)`` of signal ``col``: its first harmonic is ``a_1 cos + b_1 sin``."""
        return self.coef[1:3, col].copy()

    def first_cov(self, col: int = 0) -> np.ndarray:
        """Covariance (2, 2) of :meth:`first` from the residuals (white noise assumed)."""
        return self.sigma2[col] * self.gram_inv[1:3, 1:3]

    def amplitude(self, col: int = 0) -> float:
        """Amplitude of the first harmonic of signal ``col``."""
        return float(np.hypot(*self.first(col)))


def fit_harmonics(t: Any, y: Any, frequency: float, harmonics: int) -> HarmonicFit:
    """Fit ``y`` (N,) or (N, k) sampled at ``t`` (N,) by a Fourier series of ``frequency`` Hz
    with ``harmonics`` harmonics (least squares by the normal equations: over whole cycles the
    columns are nearly orthogonal; :class:`InputError` when they are not, e.g. samples
    spanning much less than a cycle)."""
    t = np.asarray(t, dtype=float)
    Y = np.asarray(y, dtype=float)
    Y = Y[:, None] if Y.ndim == 1 else Y
    B = harmonic_basis(t, frequency, harmonics)
    if Y.shape[0] != t.shape[0]:
        raise InputError(f"fit_harmonics: {t.shape[0]} times but {Y.shape[0]} samples")
    if t.shape[0] <= B.shape[1]:
        raise InputError(
            f"fit_harmonics: {t.shape[0]} samples cannot fit {B.shape[1]} Fourier terms"
        )
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(Y))):
        raise InputError("fit_harmonics: times and samples must be finite")
    # normal equations: over whole cycles B^T B is nearly diagonal (condition number near 2)
    gram = B.T @ B
    if np.linalg.cond(gram) > 1e8:
        raise InputError("fit_harmonics: the samples do not determine the Fourier series")
    gram_inv = np.linalg.inv(gram)
    coef = gram_inv @ (B.T @ Y)
    res = Y - B @ coef
    dof = t.shape[0] - B.shape[1]
    return HarmonicFit(
        frequency=float(frequency),
        harmonics=int(harmonics),
        coef=coef,
        gram_inv=gram_inv,
        sigma2=np.sum(res**2, axis=0) / dof,
        n=int(t.shape[0]),
    )


def moment_coefficients(aero: Any, X: Any, w: Any, V: float) -> np.ndarray:
    """Moment coefficients (N, 3) ``(Cl, Cm, Cn)`` of wrenches ``w`` (N, 6) at poses ``X``.

    ``w``: force, moment about the reference point, fixed frame (N, N m). The moment is moved to
    the aero data's moment reference point, turned into aircraft axes (x forward, y starboard,
    z down; :data:`~wdpss_opt.aero.BODY_TO_AIRCRAFT` and the pose's ``R``) and divided by
    ``q S b`` (Cl, Cn) or ``q S c`` (Cm) with ``q = rho V^2 / 2`` at ``V`` m/s (> 0).
    """
    X = np.atleast_2d(np.asarray(X, dtype=float))
    w = np.atleast_2d(np.asarray(w, dtype=float))
    if not V > 0:
        raise InputError(f"moment_coefficients: V must be positive, got {V}")
    R = rot_zyx_np(X[:, 3:6])
    r = R @ np.asarray(aero.moment_reference, dtype=float)
    M_ref = w[:, 3:6] - np.cross(r, w[:, 0:3])
    M_ac = np.einsum("ij,nkj,nk->ni", BODY_TO_AIRCRAFT, R, M_ref)  # T R^T M
    qS = aero.dynamic_pressure(V) * aero.area
    return M_ac / (qS * np.array([aero.span, aero.chord, aero.span]))


@dataclasses.dataclass(frozen=True, eq=False)
class Reduced:
    """One run reduced to the swept angle and the moment coefficient (see the module docstring).

    Attributes:
        t: (N,) times of the aerodynamic load at the samples, s. angle: (N,) the fitted swept
            angle then, rad. coefficient: (N,) the moment coefficient (Cm or Cn) from the
            balance.
        motion: the Fourier fit of the six pose components; moment: that of the coefficient.
        index: index of the swept angle in the pose.
        G, G_cov: the transfer (Re, Im) of :func:`transfer` and its covariance (2, 2).
    """

    t: np.ndarray
    angle: np.ndarray
    coefficient: np.ndarray
    motion: HarmonicFit
    moment: HarmonicFit
    index: int
    G: np.ndarray
    G_cov: np.ndarray


def reduce_run(
    robot: Any,
    aero: Any,
    t: Any,
    X: Any,
    tensions: Any,
    *,
    frequency: float,
    harmonics: int,
    axis: str,
    wind_speed: float,
    load_delay: float = 0.0,
) -> Reduced:
    """Reduce one run's samples (times ``t`` (N,) s, measured poses ``X`` (N, 6), measured
    tensions (N, n) N) over whole cycles of ``frequency`` to its transfer (steps 1-4 of the
    module docstring). ``axis``: ``"pitch"`` (Cm) or ``"yaw"`` (Cn); ``wind_speed``: the
    wind-on speed that normalises the coefficient (m/s); ``load_delay``: how long before the
    sample the aerodynamic load acting at it was evaluated (s; the simulator holds it over the
    control period from its start), its coefficient is time-stamped and turned into aircraft
    axes there.

    The covariance of the transfer has two parts: the moment fit's residuals (the load cells'
    noise) and the pose noise, which reaches the moment through the fitted motion (the wires'
    moment arms, the inertia) coherently at the oscillation frequency, and the angle's own
    phasor (:func:`_pose_sensitivity`).
    """
    t = np.asarray(t, dtype=float)
    ten = np.asarray(tensions, dtype=float)
    motion = fit_harmonics(t, X, frequency, harmonics)
    t_load = t - load_delay
    col = MOMENT_COLUMN[axis]

    def balance(states: list[np.ndarray]) -> np.ndarray:
        reps = states[0].shape[0] // ten.shape[0]  # batched perturbations: tile the tensions
        t_all = ten if reps == 1 else np.tile(ten, (reps, 1))
        return estimate_aero(robot, states[0], t_all, states[1], states[2]).wrench

    def convert(X_load: np.ndarray, w: np.ndarray) -> np.ndarray:
        return moment_coefficients(aero, X_load, w, wind_speed)[:, col]

    X_load = motion(t_load)
    w = balance([motion(t, d) for d in (0, 1, 2)])
    C = convert(X_load, w)
    moment = fit_harmonics(t_load, C, frequency, harmonics)
    index = AXES[axis]
    G, J_c, J_a = _phasor_ratio(motion.first(index), moment.first(0))
    cov = J_c @ moment.first_cov(0) @ J_c.T
    sens = _pose_sensitivity(balance, convert, motion, t, t_load, w)
    P = (moment.gram_inv @ harmonic_basis(t_load, frequency, harmonics).T)[1:3]  # (2, N)
    for ax in range(6):
        L = J_c @ (P @ sens[ax])
        if ax == index:
            L[:, 1:3] += J_a
        cov += motion.sigma2[ax] * (L @ motion.gram_inv @ L.T)
    return Reduced(t_load, X_load[:, index], C, motion, moment, index, G, cov)


#: Steps of the one-sided differences of the coefficient in pose (m, rad), rate and
#: acceleration (the coefficient is linear in the acceleration).
_STEPS = (1e-6, 1e-5, 1.0)


def _pose_sensitivity(balance, convert, motion, t, t_load, w) -> list[np.ndarray]:
    """Per pose component, the coefficient's sensitivity (N, 2H+1) to the motion fit's
    coefficients of that component: the balance's to the fitted pose, rate and acceleration
    at the samples and the axes' conversion's to the pose at the load times (one-sided
    differences, :data:`_STEPS`), times the Fourier basis there. With the fit's coefficient
    covariance (residual variance times ``(B^T B)^-1``) it carries the pose noise into the
    moment's first harmonic (:func:`reduce_run`)."""
    f, H = motion.frequency, motion.harmonics
    B = [harmonic_basis(t, f, H, d) for d in (0, 1, 2)]
    B_load = harmonic_basis(t_load, f, H)
    states = [motion(t, d) for d in (0, 1, 2)]
    X_load = motion(t_load)
    C0 = convert(X_load, w)
    n = t.size
    pert = [np.tile(v, (18, 1)) for v in states]  # 6 axes x (pose, rate, acceleration)
    for ax in range(6):
        for d, h in enumerate(_STEPS):
            pert[d][(3 * ax + d) * n : (3 * ax + d + 1) * n, ax] += h
    w_pert = balance(pert).reshape(18, n, 6)  # one batched balance for all 18
    out = []
    for ax in range(6):
        Xl = X_load.copy()
        Xl[:, ax] += _STEPS[0]
        D = ((convert(Xl, w) - C0) / _STEPS[0])[:, None] * B_load
        for d, h in enumerate(_STEPS):
            D += ((convert(X_load, w_pert[3 * ax + d]) - C0) / h)[:, None] * B[d]
        out.append(D)
    return out


def _phasor_ratio(angle: np.ndarray, moment: np.ndarray) -> tuple:
    """``(Re G, Im G)`` of ``G = Z_C / Z_theta`` with ``Z = a_1 - i b_1`` and its Jacobians
    (2, 2) with respect to the moment's ``(a_1, b_1)`` and the angle's ``(p, q)``."""
    p, q = angle
    a, b = moment
    D = p * p + q * q
    if not D > 0:
        raise InputError("transfer: the swept angle has no first harmonic (no oscillation)")
    re, im = (a * p + b * q) / D, (a * q - b * p) / D
    J_c = np.array([[p, q], [q, -p]]) / D
    J_a = np.array(
        [
            [a / D - 2 * p * re / D, b / D - 2 * q * re / D],
            [-b / D - 2 * p * im / D, a / D - 2 * q * im / D],
        ]
    )
    return np.array([re, im]), J_c, J_a


def transfer(angle: HarmonicFit, moment: HarmonicFit, col: int = 0) -> tuple:
    """``G = Z_C / Z_theta`` as ``(Re G, Im G)`` and its covariance (2, 2).

    ``Z = a_1 - i b_1`` is the first-harmonic phasor of a fit (``angle`` column ``col``, the
    ``moment`` column 0). For ``theta = theta0 + A sin(w t)`` and ``C = K_s theta + K_d k
    theta_dot``: ``Re G = K_s``, ``Im G = w k K_d``. The covariance propagates both fits'
    residual covariances to first order, as independent (the moment computed without the
    angle's noise; :func:`reduce_run` also follows the pose noise into the moment).
    """
    G, J_c, J_a = _phasor_ratio(angle.first(col), moment.first(0))
    return G, J_c @ moment.first_cov(0) @ J_c.T + J_a @ angle.first_cov(col) @ J_a.T


def in_out_of_phase(
    on: Reduced, tare: Reduced | None, omega: float, k: float
) -> tuple[np.ndarray, np.ndarray, int]:
    """``(K_s, K_d)``, their covariance (2, 2) and the residual degrees of freedom, from the
    wind-on run less the wind-off tare (None: no tare). ``omega``: rad/s; ``k``: the reference
    length over twice the wind speed, s (``c / 2V`` or ``b / 2V``)."""
    G, cov = on.G.copy(), on.G_cov.copy()
    dof = on.moment.dof
    if tare is not None:
        G, cov = G - tare.G, cov + tare.G_cov
        dof = min(dof, tare.moment.dof)
    S = np.diag([1.0, 1.0 / (omega * k)])
    return S @ G, S @ cov @ S, dof
