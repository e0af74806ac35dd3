"""Quasi-steady aerodynamic loads on the wind-tunnel model (``docs/aero.md``).

The model maps a pose ``X = (x, y, z, roll, pitch, yaw)`` and a wind speed ``V`` (m/s, the wind
blows along +x of the fixed frame) to the aerodynamic wrench on the model: force, then moment
about the model's reference point (the pose's position), fixed frame, N and N m.

Axes (see ``docs/aero.md`` for the derivation and the signs):

* rig body frame ``b``: ``x_b`` from the nose to the tail, ``z_b`` up at the home pose;
* aircraft axes ``ac`` (x forward, y starboard, z down): ``v_ac = T @ v_b`` with
  ``T = diag(-1, 1, -1)``;
* angle of attack and sideslip from the aircraft's velocity relative to the air,
  ``v_ac = T R^T (-V, 0, 0)``: ``alpha = atan2(w, u)``, ``beta = asin(v / V)``. At roll = 0,
  ``alpha = pitch`` and ``beta = yaw``.

Coefficients come from a TOML data file (default: the shipped F-15 table
``wdpss_opt/data/f15_aero.toml``): CL, CD, Cm against alpha, and the lateral CY, Cl, Cn at one
sideslip angle used as secant slopes. Beyond the table a Viterna-Corrigan post-stall extension
carries the normal-force level on to +/-90 degrees; the whole alpha circle is then represented by
one cubic B-spline (``casadi.interpolant('bspline')``), so the wrench is twice differentiable for
NLP solvers.
"""

from __future__ import annotations

import dataclasses
import math
from functools import cached_property
from importlib import resources
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from .errors import AeroDataError, InputError
from .fields import Fields, frozen, read_toml
from .rotations import euler_rate_map_sym, rot_zyx_np, rot_zyx_sym

__all__ = ["AeroModel", "default_data_file", "plot_coefficients"]

#: Rig body axes -> aircraft axes (a proper rotation: 180 degrees about y).
BODY_TO_AIRCRAFT = np.diag([-1.0, 1.0, -1.0])

_BETA_LAWS = ("linear", "sine")
_EXTRAPOLATIONS = ("viterna-corrigan",)
_COEFFS = ("CL", "CD", "Cm", "CY", "Cl", "Cn")
#: The rate (damping) derivatives of the optional ``[damping]`` table, per radian of the
#: non-dimensional rates q c/(2V), alpha_dot c/(2V), p b/(2V), r b/(2V) (aircraft axes).
DAMPING = ("CLq", "CLalphadot", "Cmq", "Cmalphadot", "Clp", "Clr", "Cnp", "Cnr")
#: Wind speed (m/s) below which the flow direction is taken as that of a 1 um/s wind: the
#: wrench is zero there (q = 0) and its derivatives stay finite.
_V_FLOOR = 1e-6
# Spacing (deg) of the post-stall samples and of the final B-spline grid.
_EXTRAP_STEP_DEG = 5.0
_GRID_STEP_DEG = 1.0
_MIN_KNOT_GAP_DEG = 0.25

_TEXT = {"source", "notes"}
_SCHEMA: dict[str, tuple[set[str], set[str]]] = {
    # section: (required keys, optional keys)
    "": (
        {"name", "reference", "air", "longitudinal", "lateral", "extrapolation"},
        _TEXT | {"damping"},
    ),
    "reference": (
        {"scale", "area_full_m2", "span_full_m", "chord_full_m", "moment_reference_m"},
        _TEXT,
    ),
    "air": ({"density_kg_m3"}, _TEXT),
    "longitudinal": ({"alpha_deg", "CL", "CD", "Cm"}, _TEXT),
    "lateral": ({"beta_deg", "beta_law", "alpha_deg", "CY", "Cl", "Cn"}, _TEXT),
    "extrapolation": ({"method", "cd_max_positive", "cd_max_negative"}, _TEXT),
    "damping": (set(), {"alpha_deg", *DAMPING} | _TEXT),
}


def default_data_file() -> Path:
    """Path of the shipped F-15 coefficient file."""
    return Path(str(resources.files("wdpss_opt").joinpath("data", "f15_aero.toml")))


@dataclasses.dataclass(frozen=True, eq=False)
class AeroModel:
    """Quasi-steady aerodynamic model of the scale model (immutable; SI units inside).

    Attributes:
        name: free text.
        area: reference area S of the model, m^2.
        span: reference span b (rolling and yawing moments), m.
        chord: mean aerodynamic chord c (pitching moment), m.
        moment_reference: (3,) point about which Cl, Cm, Cn are given, rig body frame, m.
        air_density: rho, kg/m^3; dynamic pressure ``q = rho V^2 / 2``.
        alpha_deg, CL, CD, Cm: longitudinal table (alpha in degrees, strictly increasing,
            strictly inside (-90, 90)).
        lateral_alpha_deg, CY, Cl, Cn: lateral table at the sideslip ``lateral_beta_deg``.
        lateral_beta_deg: sideslip of the lateral table, degrees (the secant-slope divisor).
        beta_law: ``"linear"`` (C = C_table * beta / beta_table) or ``"sine"``
            (C = C_table * sin(beta) / sin(beta_table)).
        cd_max_positive, cd_max_negative: Viterna-Corrigan CD_max at alpha = +90 and -90 deg
            (equal to the magnitude of the normal-force coefficient there).
        extrapolation: name of the post-stall method (``"viterna-corrigan"``).
        scale: model scale 1:scale (information; area, span and chord are the model's values).
        source: the file it came from (``"<memory>"`` if built in code).
        damping_alpha_deg: angles (deg) of the rate-derivative table, or None (no
            ``[damping]`` table: no rate terms).
        damping_table: (len(damping_alpha_deg), 8) rate derivatives, columns :data:`DAMPING`
            (per radian; a single row: constant in alpha), or None.
    """

    name: str
    area: float
    span: float
    chord: float
    moment_reference: np.ndarray
    air_density: float
    alpha_deg: np.ndarray = dataclasses.field(repr=False)
    CL: np.ndarray = dataclasses.field(repr=False)
    CD: np.ndarray = dataclasses.field(repr=False)
    Cm: np.ndarray = dataclasses.field(repr=False)
    lateral_alpha_deg: np.ndarray = dataclasses.field(repr=False)
    CY: np.ndarray = dataclasses.field(repr=False)
    Cl: np.ndarray = dataclasses.field(repr=False)
    Cn: np.ndarray = dataclasses.field(repr=False)
    lateral_beta_deg: float = 9.0
    beta_law: str = "linear"
    cd_max_positive: float = 2.2
    cd_max_negative: float = 2.2
    extrapolation: str = "viterna-corrigan"
    scale: float = 1.0
    source: str = "<memory>"
    damping_alpha_deg: np.ndarray | None = dataclasses.field(default=None, repr=False)
    damping_table: np.ndarray | None = dataclasses.field(default=None, repr=False)

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, (list, tuple, np.ndarray)):
                object.__setattr__(self, f.name, frozen(v))
        _validate(self)

    # ------------------------------------------------------------------ construction

    @classmethod
    def from_file(cls, path: str | Path | None = None) -> AeroModel:
        """Read and validate a TOML coefficient file (``None``: the shipped F-15 table)."""
        path = default_data_file() if path is None else Path(path)
        return _from_dict(read_toml(path, AeroDataError), str(path))

    # ------------------------------------------------------------------ derived quantities

    def dynamic_pressure(self, V: Any) -> Any:
        """``q = rho V^2 / 2`` in Pa (numpy or CasADi)."""
        return 0.5 * self.air_density * V * V

    @cached_property
    def _grid(self) -> tuple[np.ndarray, np.ndarray]:
        """B-spline grid (rad, on [-pi, pi]) and the six coefficient columns on it.

        Columns: CL, CD, Cm and the lateral slopes dCY, dCl, dCn (per unit of the beta law).
        """
        return _build_grid(self)

    @cached_property
    def _interpolant(self) -> ca.Function:
        grid, values = self._grid
        return ca.interpolant("aero_coefficient_table", "bspline", [grid], values.ravel())

    @cached_property
    def _coefficient_function(self) -> ca.Function:
        alpha = ca.SX.sym("alpha")
        beta = ca.SX.sym("beta")
        return ca.Function(
            "aero_coefficients",
            [alpha, beta],
            [self._coefficients_sym(alpha, beta)],
            ["alpha", "beta"],
            ["c"],
        )

    def _beta_factor(self, beta: Any) -> Any:
        # the grid holds C_table / beta_table ("linear") or C_table / sin(beta_table) ("sine")
        return beta if self.beta_law == "linear" else ca.sin(beta)

    def _coefficients_sym(self, alpha: Any, beta: Any) -> ca.SX:
        """(CL, CD, Cm, CY, Cl, Cn) as a CasADi 6-vector."""
        # atan2 keeps alpha in [-pi, pi]; the clamp only guards user calls (the interpolant
        # returns 0 outside its grid).
        a = ca.fmin(ca.fmax(alpha, -math.pi), math.pi)
        t = self._interpolant(a)
        g = self._beta_factor(beta)
        return ca.vertcat(t[0], t[1], t[2], t[3] * g, t[4] * g, t[5] * g)

    @property
    def has_damping(self) -> bool:
        """True when the file has a ``[damping]`` table (rate terms in the wrench)."""
        return self.damping_table is not None

    @cached_property
    def _damping_interpolant(self) -> ca.Function | None:
        if self.damping_table is None or self.damping_table.shape[0] == 1:
            return None
        grid, values = _build_damping_grid(self)
        return ca.interpolant("aero_damping_table", "bspline", [grid], values.ravel())

    def _damping_sym(self, alpha: Any) -> Any:
        """The eight rate derivatives (:data:`DAMPING`) at ``alpha`` (rad), CasADi."""
        if self._damping_interpolant is None:
            return ca.DM(self.damping_table[0])
        a = ca.fmin(ca.fmax(alpha, -math.pi), math.pi)
        return self._damping_interpolant(a)

    def _flow_sym(self, X: Any, Xd: Any, V: Any) -> dict[str, Any]:
        """Flow angles and body rates of the pose ``X`` moving at ``Xd`` in a wind ``V``.

        The moment reference point moves at ``v = p_dot + omega x (R r_ref)``; the model's
        velocity relative to the air is ``v - V e_x`` (fixed frame), ``(u, v, w) = T R^T (v - V
        e_x)`` in aircraft axes, ``alpha = atan2(w, u)``, ``beta = atan2(v, sqrt(u^2 + w^2))``.
        The body rates are ``(p, q, r) = T R^T omega`` with ``omega = E(att) att_dot``. The flow
        angle's rate follows from ``d/dt (u, v, w) = -(p, q, r) x (u, v, w)`` (the air-relative
        velocity fixed in the fixed frame while the body turns): ``alpha_dot = (u w_dot - w
        u_dot) / (u^2 + w^2) = q - tan(beta) (p cos(alpha) + r sin(alpha))``. The reference
        point's own acceleration is left out (``docs/aero.md``).
        """
        R = rot_zyx_sym(X[3:6])
        T = ca.DM(BODY_TO_AIRCRAFT)
        om = euler_rate_map_sym(X[3:6]) @ Xd[3:6]
        r = R @ ca.DM(self.moment_reference)
        v_rel = Xd[0:3] + ca.cross(om, r) - ca.vertcat(ca.fmax(V, _V_FLOOR), 0, 0)
        uvw = T @ (R.T @ v_rel)
        pqr = T @ (R.T @ om)
        u, v, w = uvw[0], uvw[1], uvw[2]
        duvw = -ca.cross(pqr, uvw)
        uw2 = u * u + w * w
        return {
            "alpha": ca.atan2(w, u),
            "beta": ca.atan2(v, ca.sqrt(uw2)),
            "alpha_dot": (u * duvw[2] - w * duvw[0]) / uw2,
            "p": pqr[0],
            "q": pqr[1],
            "r": pqr[2],
            "R": R,
        }

    def _rate_increments(self, fl: dict[str, Any], V: Any) -> tuple[Any, Any, Any, Any]:
        """(dCL, dCm, dCl, dCn) of the rate derivatives at the flow ``fl`` and wind ``V``."""
        d = self._damping_sym(fl["alpha"])
        CLq, CLad, Cmq, Cmad, Clp, Clr, Cnp, Cnr = (d[i] for i in range(len(DAMPING)))
        kc = self.chord / (2 * ca.fmax(V, _V_FLOOR))
        kb = self.span / (2 * ca.fmax(V, _V_FLOOR))
        q_hat, ad_hat = kc * fl["q"], kc * fl["alpha_dot"]
        p_hat, r_hat = kb * fl["p"], kb * fl["r"]
        return (
            CLq * q_hat + CLad * ad_hat,
            Cmq * q_hat + Cmad * ad_hat,
            Clp * p_hat + Clr * r_hat,
            Cnp * p_hat + Cnr * r_hat,
        )

    @cached_property
    def _wrench_function(self) -> ca.Function:
        X, Xd, V = ca.SX.sym("X", 6), ca.SX.sym("Xd", 6), ca.SX.sym("V")
        fl = self._flow_sym(X, Xd, V)
        alpha, beta, R = fl["alpha"], fl["beta"], fl["R"]
        c = self._coefficients_sym(alpha, beta)
        CL, CD, Cm, CY, Cl, Cn = (c[i] for i in range(6))
        if self.has_damping:
            dCL, dCm, dCl, dCn = self._rate_increments(fl, V)
            CL, Cm, Cl, Cn = CL + dCL, Cm + dCm, Cl + dCl, Cn + dCn
        qS = self.dynamic_pressure(V) * self.area
        ca_, sa = ca.cos(alpha), ca.sin(alpha)
        cb, sb = ca.cos(beta), ca.sin(beta)
        # wind axes (x along the aircraft's air-relative velocity, z_w in the plane of
        # symmetry, "down"): force (-D, Y, -L); C_bw maps wind -> aircraft axes.
        C_bw = ca.vertcat(
            ca.horzcat(ca_ * cb, -ca_ * sb, -sa),
            ca.horzcat(sb, cb, 0),
            ca.horzcat(sa * cb, -sa * sb, ca_),
        )
        F_ac = qS * (C_bw @ ca.vertcat(-CD, CY, -CL))
        M_ac = qS * ca.vertcat(self.span * Cl, self.chord * Cm, self.span * Cn)
        T = ca.DM(BODY_TO_AIRCRAFT)  # its own inverse
        F = R @ (T @ F_ac)
        r = R @ ca.DM(self.moment_reference)
        M = R @ (T @ M_ac) + ca.cross(r, F)
        return ca.Function("aero_wrench", [X, Xd, V], [ca.vertcat(F, M)], ["X", "Xd", "V"], ["w"])

    @cached_property
    def _flow_function(self) -> ca.Function:
        X, Xd, V = ca.SX.sym("X", 6), ca.SX.sym("Xd", 6), ca.SX.sym("V")
        fl = self._flow_sym(X, Xd, V)
        keys = ("alpha", "beta", "alpha_dot", "p", "q", "r")
        out = ca.vertcat(*[fl[k] for k in keys])
        return ca.Function("aero_flow", [X, Xd, V], [out], ["X", "Xd", "V"], ["flow"])

    # ------------------------------------------------------------------ public API

    def casadi_function(self) -> ca.Function:
        """``aero_wrench(X[6], Xd[6], V) -> w[6]``: force then moment about the pose's position,
        fixed frame, N and N m, for the pose ``X`` moving at ``Xd`` (the pose's time
        derivative: m/s and Z-Y-X Euler-angle rates, rad/s) in a wind of ``V`` m/s along +x.
        ``Xd`` enters through the flow angles (the reference point's velocity) and the rate
        derivatives of ``[damping]``; at ``Xd = 0`` it is the static wrench. Built once per
        model (an SX function holding B-spline call nodes): callable with SX, MX or numbers,
        differentiable twice, and ``.map(N)``-able."""
        return self._wrench_function

    @cached_property
    def _maps(self) -> dict[tuple[str, int], ca.Function]:
        return {}

    def _mapped(self, fn: ca.Function, n: int) -> ca.Function:
        """``fn.map(n)``, built once per function and n (batches reuse it)."""
        key = (fn.name(), n)
        if key not in self._maps:
            self._maps[key] = fn.map(n)
        return self._maps[key]

    def _call_batched(self, fn: ca.Function, X: Any, V: Any, Xd: Any) -> tuple[np.ndarray, bool]:
        """Evaluate ``fn(X, Xd, V)`` for one pose or many: (columns (k, N), single)."""
        Xa = _as_poses(X)
        single = Xa.ndim == 1
        Xa = np.atleast_2d(Xa)
        n = Xa.shape[0]
        Xda = np.zeros_like(Xa) if Xd is None else np.atleast_2d(_as_poses(Xd, "Xd"))
        if Xda.shape != Xa.shape:
            raise InputError(f"Xd must have the shape of X {Xa.shape}, got {Xda.shape}")
        Va = np.asarray(V, dtype=float)
        if Va.ndim > 1 or (Va.ndim == 1 and Va.shape[0] not in (1, n)):
            raise InputError(f"V must be a scalar or have one value per pose ({n}), got {Va.shape}")
        if not np.all(np.isfinite(Va)) or np.any(Va < 0):
            raise InputError("V (wind speed, m/s) must be finite and non-negative")
        if n == 0:
            return np.zeros((fn.size1_out(0), 0)), single
        Va = np.broadcast_to(Va.reshape(-1), (n,))
        f = fn if n == 1 else self._mapped(fn, n)
        return np.array(f(Xa.T, Xda.T, Va.reshape(1, n))), single

    def wrench(self, X: Any, V: Any, Xd: Any = None) -> np.ndarray:
        """Aerodynamic wrench for one pose (6,) -> (6,) or many (N, 6) -> (N, 6).

        ``V`` (m/s, >= 0) is a scalar or one value per pose; ``Xd`` (like ``X``; default 0: the
        static wrench) the pose's rate, m/s and Euler-angle rates in rad/s.
        """
        w, single = self._call_batched(self._wrench_function, X, V, Xd)
        return w[:, 0] if single else w.T

    def flow(self, X: Any, V: Any, Xd: Any = None) -> dict[str, Any]:
        """Flow angles and body rates of one pose (floats) or many (arrays (N,)):
        ``alpha``, ``beta`` (rad), ``alpha_dot`` (rad/s, the flow angle's rate from the
        rotation), ``p``, ``q``, ``r`` (rad/s, aircraft axes: roll, pitch nose-up, yaw)."""
        f, single = self._call_batched(self._flow_function, X, V, Xd)
        keys = ("alpha", "beta", "alpha_dot", "p", "q", "r")
        return {k: float(f[i, 0]) if single else f[i].copy() for i, k in enumerate(keys)}

    def damping_derivatives(self, alpha: Any) -> dict[str, np.ndarray]:
        """The rate derivatives (:data:`DAMPING`, per radian) at ``alpha`` (rad, any shape);
        all zero without a ``[damping]`` table."""
        a = np.asarray(alpha, dtype=float)
        if not np.all(np.isfinite(a)):
            raise InputError("alpha must be finite")
        if not self.has_damping:
            return {k: np.zeros(a.shape) for k in DAMPING}
        flat = a.reshape(1, -1)
        if self._damping_interpolant is None:
            vals = np.repeat(self.damping_table[0][:, None], flat.shape[1], axis=1)
        else:
            a_c = np.clip(flat, -math.pi, math.pi)
            vals = np.array(self._damping_interpolant(a_c)).reshape(len(DAMPING), -1)
        return {k: vals[i].reshape(a.shape) for i, k in enumerate(DAMPING)}

    def coefficients(self, alpha: Any, beta: Any = 0.0) -> dict[str, np.ndarray]:
        """Coefficients CL, CD, Cm, CY, Cl, Cn at ``alpha``, ``beta`` (radians, broadcast).

        Moments are about the moment reference point, aircraft axes (Cl roll, Cm pitch nose-up
        positive, Cn yaw); CY is the wind-axes side force.
        """
        a, b = np.broadcast_arrays(np.asarray(alpha, dtype=float), np.asarray(beta, dtype=float))
        if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
            raise InputError("alpha and beta must be finite")
        flat_a, flat_b = a.reshape(-1), b.reshape(-1)
        n = flat_a.shape[0]
        if n == 0:
            return {k: np.zeros(a.shape) for k in _COEFFS}
        f = self._coefficient_function if n == 1 else self._coefficient_function.map(n)
        c = np.array(f(flat_a.reshape(1, n), flat_b.reshape(1, n))).reshape(6, n)
        return {k: c[i].reshape(a.shape) for i, k in enumerate(_COEFFS)}

    def angles(self, X: Any) -> tuple[Any, Any]:
        """Angle of attack and sideslip (radians) of one pose (6,) or many (N, 6)."""
        Xa = _as_poses(X)
        R = rot_zyx_np(Xa[..., 3:6])
        u, v, w = R[..., 0, 0], -R[..., 0, 1], R[..., 0, 2]
        alpha = np.arctan2(w, u)
        beta = np.arctan2(v, np.hypot(u, w))
        if Xa.ndim == 1:
            return float(alpha), float(beta)
        return alpha, beta


# ---------------------------------------------------------------------- extrapolation


def viterna_corrigan(
    alpha: np.ndarray, alpha0: float, cl0: float, cd0: float, cd_max: float
) -> tuple[np.ndarray, np.ndarray]:
    """Viterna-Corrigan CL, CD at ``alpha`` (rad) matched to (cl0, cd0) at ``alpha0`` (rad).

    ``CL = CD_max/2 sin 2a + A2 cos^2 a / sin a``, ``CD = CD_max sin^2 a + B2 cos a``; valid on
    the side of ``alpha0`` away from 0 (``sin a`` has the sign of ``alpha0``).
    """
    s0, c0 = math.sin(alpha0), math.cos(alpha0)
    a2 = (cl0 - cd_max * s0 * c0) * s0 / c0**2
    b2 = (cd0 - cd_max * s0**2) / c0
    s, c = np.sin(alpha), np.cos(alpha)
    return 0.5 * cd_max * np.sin(2 * alpha) + a2 * c**2 / s, cd_max * s**2 + b2 * c


def _normal(alpha: np.ndarray, cl: np.ndarray, cd: np.ndarray) -> np.ndarray:
    return cl * np.cos(alpha) + cd * np.sin(alpha)


def _extension(
    model: AeroModel, side: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Post-stall samples (deg, CL, CD, Cm) beyond the table end on ``side`` (+1 or -1), up to
    and including +/-90 deg. Cm keeps the table end's centre of pressure: Cm ~ CN."""
    i = -1 if side > 0 else 0
    a0 = float(model.alpha_deg[i])
    cd_max = model.cd_max_positive if side > 0 else model.cd_max_negative
    n = max(2, math.ceil(abs(90.0 * side - a0) / _EXTRAP_STEP_DEG) + 1)
    deg = np.linspace(a0, 90.0 * side, n)[1:]
    rad, r0 = np.radians(deg), math.radians(a0)
    cl, cd = viterna_corrigan(rad, r0, float(model.CL[i]), float(model.CD[i]), cd_max)
    cn0 = float(_normal(np.array(r0), model.CL[i], model.CD[i]))
    cm = float(model.Cm[i]) * _normal(rad, cl, cd) / cn0
    return deg, cl, cd, cm


def _hold_ends(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Extend a lateral column to [-90, 90] by holding its end values (samples every 5 deg)."""
    lo = np.arange(-90.0, x[0] - _MIN_KNOT_GAP_DEG, _EXTRAP_STEP_DEG)
    hi = np.arange(90.0, x[-1] + _MIN_KNOT_GAP_DEG, -_EXTRAP_STEP_DEG)[::-1]
    xs = np.concatenate([lo, x, hi])
    ys = np.concatenate([np.full(lo.shape, y[0]), y, np.full(hi.shape, y[-1])])
    return xs, ys


def _mirror(deg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Map angles of [-180, 180] onto [-90, 90]: (mapped angle, True where mirrored)."""
    m = np.where(deg > 90.0, 180.0 - deg, np.where(deg < -90.0, -180.0 - deg, deg))
    return m, np.abs(deg) > 90.0


def _spline_grid(knots: np.ndarray) -> np.ndarray:
    """B-spline grid (deg) over the whole circle: every knot (and its mirror image about
    +/-90 deg) plus a regular 1-degree grid away from the knots."""
    knots = np.concatenate([knots, 180.0 - knots[knots > 0], -180.0 - knots[knots < 0]])
    knots = np.unique(np.concatenate([knots, [-180.0, 180.0]]))
    regular = np.arange(-180.0, 180.0 + 0.5 * _GRID_STEP_DEG, _GRID_STEP_DEG)
    gap = np.min(np.abs(regular[:, None] - knots[None, :]), axis=1)
    grid = np.unique(np.concatenate([knots, regular[gap > _MIN_KNOT_GAP_DEG]]))
    return grid[np.concatenate([[True], np.diff(grid) > 1e-9])]


def _build_grid(model: AeroModel) -> tuple[np.ndarray, np.ndarray]:
    from scipy.interpolate import PchipInterpolator

    # 1. longitudinal knots on [-90, 90]: table + Viterna-Corrigan samples beyond each end
    lo, hi = _extension(model, -1), _extension(model, +1)
    k_deg = np.concatenate([lo[0][::-1], model.alpha_deg, hi[0]])
    long_cols = [
        np.concatenate([lo[j][::-1], tab, hi[j]])
        for j, tab in ((1, model.CL), (2, model.CD), (3, model.Cm))
    ]
    # 2. lateral knots: table held constant beyond its ends, as secant slopes
    b_tab = math.radians(model.lateral_beta_deg)
    div = b_tab if model.beta_law == "linear" else math.sin(b_tab)
    lat = [_hold_ends(model.lateral_alpha_deg, col / div) for col in (model.CY, model.Cl, model.Cn)]
    pchips = [PchipInterpolator(k_deg, col) for col in long_cols]
    pchips += [PchipInterpolator(x, y) for x, y in lat]
    # 3. B-spline grid over the whole circle (_spline_grid)
    grid = _spline_grid(np.concatenate([k_deg] + [x for x, _ in lat]))
    # 4. values; beyond +/-90 deg (the tail facing the wind: no rig pose reaches it) the
    #    flat-plate mirror CL(180 - a) = -CL(a), the others even, keeps the spline continuous
    #    across +/-90 and +/-180 degrees.
    base, mirrored = _mirror(grid)
    values = np.stack([p(base) for p in pchips], axis=1)
    values[mirrored, 0] *= -1.0
    return np.radians(grid), values


def _build_damping_grid(model: AeroModel) -> tuple[np.ndarray, np.ndarray]:
    """B-spline grid (rad, on [-pi, pi]) and the eight rate-derivative columns on it: linear
    between the table's points (as JSBSim interpolates), held at the end values beyond them,
    even about +/-90 deg (as the static columns; no rig pose goes beyond). The B-spline through
    these samples rounds the corners at the table's points over about a degree."""
    grid = _spline_grid(np.asarray(model.damping_alpha_deg, dtype=float))
    base, _ = _mirror(grid)
    tab = model.damping_table
    values = np.stack([np.interp(base, model.damping_alpha_deg, tab[:, j]) for j in range(8)], 1)
    return np.radians(grid), values


# ---------------------------------------------------------------------- validation / parsing


def _as_poses(X: Any, name: str = "pose") -> np.ndarray:
    Xa = np.asarray(X, dtype=float)
    if Xa.ndim not in (1, 2) or Xa.shape[-1] != 6:
        raise InputError(f"{name} must have shape (6,) or (N, 6), got {Xa.shape}")
    if not np.all(np.isfinite(Xa)):
        raise InputError(f"{name} contains NaN or inf")
    return Xa


_FIELD_NAMES = {
    "area": "reference.area_full_m2",
    "span": "reference.span_full_m",
    "chord": "reference.chord_full_m",
    "scale": "reference.scale",
    "moment_reference": "reference.moment_reference_m",
    "air_density": "air.density_kg_m3",
    "alpha_deg": "longitudinal.alpha_deg",
    "CL": "longitudinal.CL",
    "CD": "longitudinal.CD",
    "Cm": "longitudinal.Cm",
    "lateral_alpha_deg": "lateral.alpha_deg",
    "CY": "lateral.CY",
    "Cl": "lateral.Cl",
    "Cn": "lateral.Cn",
    "lateral_beta_deg": "lateral.beta_deg",
    "beta_law": "lateral.beta_law",
    "cd_max_positive": "extrapolation.cd_max_positive",
    "cd_max_negative": "extrapolation.cd_max_negative",
    "extrapolation": "extrapolation.method",
}


def _validate(m: AeroModel) -> None:
    src = m.source

    def err(attr: str, reason: str) -> AeroDataError:
        return AeroDataError(src, _FIELD_NAMES.get(attr, attr), reason)

    for attr in ("area", "span", "chord", "scale", "air_density"):
        v = getattr(m, attr)
        if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
            raise err(attr, f"must be a finite number, got {v!r}")
        if v <= 0:
            raise err(attr, f"must be positive, got {v!r}")
    for attr in ("cd_max_positive", "cd_max_negative", "lateral_beta_deg"):
        v = getattr(m, attr)
        if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
            raise err(attr, f"must be a finite number, got {v!r}")
    for attr in ("cd_max_positive", "cd_max_negative"):
        if getattr(m, attr) <= 0:
            raise err(attr, f"must be positive, got {getattr(m, attr)!r}")
    if not 0.0 < abs(m.lateral_beta_deg) < 90.0:
        raise err("lateral_beta_deg", "must be non-zero and between -90 and 90 degrees")
    if m.beta_law not in _BETA_LAWS:
        raise err("beta_law", f"unknown law {m.beta_law!r}; valid: {', '.join(_BETA_LAWS)}")
    if m.extrapolation not in _EXTRAPOLATIONS:
        raise err(
            "extrapolation",
            f"unknown method {m.extrapolation!r}; valid: {', '.join(_EXTRAPOLATIONS)}",
        )
    if m.moment_reference.shape != (3,) or not np.all(np.isfinite(m.moment_reference)):
        raise err("moment_reference", "must be 3 finite numbers (body frame, m)")
    for grid_attr, cols in (("alpha_deg", ("CL", "CD", "Cm")), ("lateral_alpha_deg", _COEFFS[3:])):
        grid = getattr(m, grid_attr)
        for attr in (grid_attr, *cols):
            a = getattr(m, attr)
            if a.ndim != 1:
                raise err(attr, "must be a list of numbers")
            if not np.all(np.isfinite(a)):
                raise err(attr, "contains a non-finite number (nan or inf)")
        if grid.shape[0] < 2:
            raise err(grid_attr, "needs at least 2 angles")
        for attr in cols:
            if getattr(m, attr).shape != grid.shape:
                raise err(
                    attr,
                    f"has {getattr(m, attr).shape[0]} values but "
                    f"{_FIELD_NAMES[grid_attr]} has {grid.shape[0]} (columns of unequal length)",
                )
        if np.any(np.diff(grid) <= 0):
            k = int(np.argmax(np.diff(grid) <= 0))
            raise err(
                grid_attr,
                f"must be strictly increasing (non-monotonic at {grid[k]:g}, {grid[k + 1]:g})",
            )
        if grid[0] <= -90.0 or grid[-1] >= 90.0:
            raise err(grid_attr, "angles must lie strictly between -90 and 90 degrees")
    _validate_damping(m, err)
    if not (m.alpha_deg[0] < 0.0 < m.alpha_deg[-1]):
        raise err("alpha_deg", "must span alpha = 0 (the extrapolation starts at both ends)")
    for i, side in ((0, "first"), (-1, "last")):
        cn = float(_normal(np.radians(m.alpha_deg[i]), m.CL[i], m.CD[i]))
        if abs(cn) < 0.05:
            raise err(
                "alpha_deg",
                f"normal-force coefficient at the {side} angle is {cn:.3g}: the post-stall Cm "
                "keeps its centre of pressure and needs |CN| >= 0.05 there (extend the table)",
            )


def _validate_damping(m: AeroModel, err: Any) -> None:
    """The ``[damping]`` arrays: finite, (n, 8), angles increasing within (-90, 90) deg."""
    tab, alpha = m.damping_table, m.damping_alpha_deg
    if tab is None:
        if alpha is not None:
            raise err("damping.alpha_deg", "given without a damping table")
        return
    if tab.ndim != 2 or tab.shape[1] != len(DAMPING) or tab.shape[0] < 1:
        raise err("damping", f"the table must be (n, {len(DAMPING)}), got {tab.shape}")
    for j, key in enumerate(DAMPING):
        if not np.all(np.isfinite(tab[:, j])):
            raise err(f"damping.{key}", "contains a non-finite number (nan or inf)")
    if alpha is None:
        if tab.shape[0] != 1:
            raise err("damping.alpha_deg", f"missing for a table of {tab.shape[0]} rows")
        return
    if alpha.ndim != 1 or alpha.shape[0] != tab.shape[0] or alpha.shape[0] < 2:
        raise err("damping.alpha_deg", f"needs one angle per table row (>= 2), got {alpha.shape}")
    if not np.all(np.isfinite(alpha)) or np.any(np.diff(alpha) <= 0):
        raise err("damping.alpha_deg", "must be finite and strictly increasing")
    if alpha[0] <= -90.0 or alpha[-1] >= 90.0:
        raise err("damping.alpha_deg", "angles must lie strictly between -90 and 90 degrees")


def _check_section(f: Fields, where: str, table: Any) -> None:
    required, optional = _SCHEMA[where]
    f.keys(where, table, required | optional, required)
    for key in _TEXT & table.keys():
        f.string(f.join(where, key), table[key])


def _from_dict(data: dict[str, Any], src: str) -> AeroModel:
    f = Fields(src, AeroDataError)
    _check_section(f, "", data)
    for sec in ("reference", "air", "longitudinal", "lateral", "extrapolation"):
        _check_section(f, sec, data[sec])
    ref, air = data["reference"], data["air"]
    lon, lat, ext = data["longitudinal"], data["lateral"], data["extrapolation"]
    scale = f.number("reference.scale", ref["scale"], lo=0, strict_lo=True)
    if not 1e-6 <= scale <= 1e6:  # the model's sizes full / scale^2 would underflow or overflow
        f.fail(
            "reference.scale", f"must lie within 1e-06 to 1e+06 (a 1:scale model), got {scale:g}"
        )
    full = {}
    for key in ("area_full_m2", "span_full_m", "chord_full_m"):
        full[key] = f.number(f"reference.{key}", ref[key])
        if full[key] <= 0:
            reason = "reference area must be positive" if key == "area_full_m2" else "positive"
            f.fail(f"reference.{key}", f"{reason}, got {full[key]:g}")
    damping_alpha, damping = _read_damping(f, data)
    return AeroModel(
        name=f.string("name", data["name"]),
        area=full["area_full_m2"] / scale**2,
        span=full["span_full_m"] / scale,
        chord=full["chord_full_m"] / scale,
        moment_reference=f.vector("reference.moment_reference_m", ref["moment_reference_m"], 3),
        air_density=f.number("air.density_kg_m3", air["density_kg_m3"]),
        alpha_deg=f.vector("longitudinal.alpha_deg", lon["alpha_deg"]),
        CL=f.vector("longitudinal.CL", lon["CL"]),
        CD=f.vector("longitudinal.CD", lon["CD"]),
        Cm=f.vector("longitudinal.Cm", lon["Cm"]),
        lateral_alpha_deg=f.vector("lateral.alpha_deg", lat["alpha_deg"]),
        CY=f.vector("lateral.CY", lat["CY"]),
        Cl=f.vector("lateral.Cl", lat["Cl"]),
        Cn=f.vector("lateral.Cn", lat["Cn"]),
        lateral_beta_deg=f.number("lateral.beta_deg", lat["beta_deg"]),
        beta_law=f.string("lateral.beta_law", lat["beta_law"]),
        cd_max_positive=f.number("extrapolation.cd_max_positive", ext["cd_max_positive"]),
        cd_max_negative=f.number("extrapolation.cd_max_negative", ext["cd_max_negative"]),
        extrapolation=f.string("extrapolation.method", ext["method"]),
        scale=scale,
        source=src,
        damping_alpha_deg=damping_alpha,
        damping_table=damping,
    )


def _read_damping(f: Fields, data: dict[str, Any]) -> tuple[np.ndarray | None, np.ndarray | None]:
    """``[damping]``: (angles in deg or None, (n, 8) derivatives) or (None, None) if absent.

    Each derivative is one number (constant in alpha) or a list, one value per
    ``damping.alpha_deg``; derivatives not given are 0.
    """
    if "damping" not in data:
        return None, None
    tab = data["damping"]
    _check_section(f, "damping", tab)
    given = [k for k in DAMPING if k in tab]
    if not given:
        f.fail("damping", f"names no rate derivative; valid: {', '.join(DAMPING)}")
    lists = [k for k in given if isinstance(tab[k], list)]
    alpha = f.vector("damping.alpha_deg", tab["alpha_deg"]) if "alpha_deg" in tab else None
    if lists and alpha is None:
        f.fail(f"damping.{lists[0]}", "is a table: give damping.alpha_deg, its angles")
    n = len(alpha) if lists else 1
    table = np.zeros((n, len(DAMPING)))
    for j, key in enumerate(DAMPING):
        if key not in tab:
            continue
        field = f"damping.{key}"
        if isinstance(tab[key], list):
            col = f.vector(field, tab[key])
            if len(col) != n:
                f.fail(field, f"has {len(col)} values but damping.alpha_deg has {n}")
            table[:, j] = col
        else:
            table[:, j] = f.number(field, tab[key])
    return (alpha if lists else None), table


# ---------------------------------------------------------------------- plot


def _plot_damping(model: AeroModel, ax: Any, deg: np.ndarray) -> None:
    """The rate derivatives against alpha (table points marked); the pitch-damping sum a forced
    pitch oscillation measures on its own axis (right), it is 40 times the lateral ones."""
    d = model.damping_derivatives(np.radians(deg))
    ax.axhline(0, color="0.6", lw=0.6)
    ax.grid(alpha=0.3)
    for key, col in (("Clp", "C4"), ("Cnr", "C5"), ("Cnp", "C3"), ("Clr", "C7")):
        ax.plot(deg, d[key], color=col, label=key)
        if model.damping_alpha_deg is not None:
            pts = model.damping_table[:, DAMPING.index(key)]
            ax.plot(model.damping_alpha_deg, pts, "o", color=col, ms=4)
    ax.set_ylabel("lateral rate derivative (per rad)")
    right = ax.twinx()
    right.plot(deg, d["Cmq"] + d["Cmalphadot"], color="C2", lw=2, label="Cmq + Cmalphadot")
    right.set_ylabel("Cmq + Cmalphadot (per rad)", color="C2")
    lo = min(0.0, float(np.min(d["Cmq"] + d["Cmalphadot"]))) * 1.2
    right.set_ylim(lo - 1e-9, -0.25 * lo + 1e-9)
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = right.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, loc="upper right", fontsize=8, ncol=3)


def plot_coefficients(model: AeroModel, path: str | Path) -> Path:
    """Plot the coefficients against alpha in [-90, 90] deg (table points marked) to ``path``;
    with a ``[damping]`` table, a third panel shows the rate derivatives."""
    from .plots import figure, save

    deg = np.linspace(-90.0, 90.0, 721)
    rad = np.radians(deg)
    b_tab = math.radians(model.lateral_beta_deg)
    c = model.coefficients(rad, 0.0)
    cl = model.coefficients(rad, b_tab)
    cn = _normal(rad, c["CL"], c["CD"])
    rows = 3 if model.has_damping else 2
    fig, axes = figure(rows, 1, figsize=(8, 4 * rows), sharex=True)
    ax1, ax2 = axes[0], axes[1]
    for ax, tab in ((ax1, model.alpha_deg), (ax2, model.lateral_alpha_deg)):
        ax.axvspan(-90, tab[0], color="0.92", lw=0)
        ax.axvspan(tab[-1], 90, color="0.92", lw=0)
        ax.axhline(0, color="0.6", lw=0.6)
        ax.grid(alpha=0.3)
    for key, col in (("CL", "C0"), ("CD", "C1"), ("Cm", "C2")):
        ax1.plot(deg, c[key], color=col, label=key)
        ax1.plot(model.alpha_deg, getattr(model, key), "o", color=col, ms=4)
    ax1.plot(deg, cn, "k--", lw=1, label="CN = CL cos a + CD sin a")
    ax1.set_ylabel("coefficient (beta = 0)")
    ax1.set_title(f"{model.name}\nshaded: beyond the tables (extrapolation, {model.extrapolation})")
    ax1.legend(loc="upper left", fontsize=8)
    for key, col in (("CY", "C3"), ("Cl", "C4"), ("Cn", "C5")):
        ax2.plot(deg, cl[key], color=col, label=key)
        ax2.plot(model.lateral_alpha_deg, getattr(model, key), "o", color=col, ms=4)
    ax2.set_ylabel(f"coefficient (beta = {model.lateral_beta_deg:g} deg)")
    ax2.legend(loc="upper left", fontsize=8)
    if model.has_damping:
        _plot_damping(model, axes[2], deg)
    axes[-1].set_xlabel("angle of attack alpha (deg)")
    axes[-1].set_xlim(-90, 90)
    fig.tight_layout()
    return save(fig, path)
