"""The rig's symbolic model: CasADi functions built once per geometry, with numpy wrappers.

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
premultiplied by ``diag(I, E)^-T``, valid also where E is singular).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from .errors import InputError
from .geometry import Geometry
from .rotations import euler_rate_map_sym, rot_zyx_sym


def _skew_cross(a: ca.SX, b: ca.SX) -> ca.SX:
    return ca.cross(a, b)


def _euler_rates_from_omega(att: ca.SX, omega: ca.SX) -> ca.SX:
    """Closed-form ``E(att)^-1 omega`` (singular at pitch = +/-90 deg)."""
    cp, sp = ca.cos(att[1]), ca.sin(att[1])
    cy, sy = ca.cos(att[2]), ca.sin(att[2])
    roll_d = (cy * omega[0] + sy * omega[1]) / cp
    pitch_d = -sy * omega[0] + cy * omega[1]
    yaw_d = omega[2] + sp * roll_d
    return ca.vertcat(roll_d, pitch_d, yaw_d)


@dataclass
class _Core:
    """Expressions of the rigid body + wires for a pose given as (p, R) and a twist."""

    joints: ca.SX
    lengths: ca.SX
    units: ca.SX
    A: ca.SX
    ldot: ca.SX
    lddot: ca.SX
    w_inertia: ca.SX
    w_grav: ca.SX


def _core(g: Geometry, p, R, v, omega, vdot, omegadot) -> _Core:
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
    I_ref_body = g.inertia + m * (float(g.com @ g.com) * np.eye(3) - np.outer(g.com, g.com))
    I_O = ca.mtimes([R, ca.DM(I_ref_body), R.T])
    F_in = m * (vdot + _skew_cross(omegadot, c) + _skew_cross(omega, _skew_cross(omega, c)))
    M_in = (
        ca.mtimes(I_O, omegadot)
        + _skew_cross(omega, ca.mtimes(I_O, omega))
        + m * _skew_cross(c, vdot)
    )
    fg = m * ca.DM(g.gravity)
    w_grav = ca.vertcat(fg, _skew_cross(c, fg))
    return _Core(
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
    E_dot_attd = ca.jtimes(ca.mtimes(E, attd), att, attd)
    omegadot = ca.mtimes(E, attdd) + E_dot_attd
    core = _core(g, X[0:3], R, Xd[0:3], omega, Xdd[0:3], omegadot)
    Mv, Bv = ca.DM(g.actuator_inertia), ca.DM(g.actuator_damping)
    t_impl = tau + Mv * core.lddot + Bv * core.ldot
    resid = core.w_inertia - ca.mtimes(core.A, t_impl) - core.w_grav - w_ext
    E_full = ca.diagcat(ca.DM.eye(3), E)

    # Forward dynamics: the residual is affine in the twist acceleration nu_dot = (a_O, w_dot).
    nud = ca.SX.sym("nud", 6)
    core_t = _core(g, X[0:3], R, Xd[0:3], omega, nud[0:3], nud[3:6])
    t_t = tau + Mv * core_t.lddot + Bv * core_t.ldot
    res_t = core_t.w_inertia - ca.mtimes(core_t.A, t_t) - core_t.w_grav - w_ext
    H = ca.jacobian(res_t, nud)
    b0 = ca.substitute(res_t, nud, ca.DM.zeros(6))
    nud_sol = ca.solve(H, -b0)
    Xdd_sol = ca.vertcat(nud_sol[0:3], _euler_rates_from_omega(att, nud_sol[3:6] - E_dot_attd))
    t_sol = ca.substitute(t_t, nud, nud_sol)

    # Inverse dynamics: wrench the wires must exert, and the actuator inertia/damping forces.
    f_act = Mv * core.lddot + Bv * core.ldot
    w_wires = core.w_inertia - core.w_grav - w_ext

    # Singularity-free twist form for simulation: pose (p, R as 9 column-major entries).
    p_s, R9 = ca.SX.sym("p", 3), ca.SX.sym("R", 9)
    v_s, om_s = ca.SX.sym("v", 3), ca.SX.sym("omega", 3)
    Rm = ca.reshape(R9, 3, 3)
    core_r = _core(g, p_s, Rm, v_s, om_s, nud[0:3], nud[3:6])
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


def _as_batch(name: str, x, width: int) -> tuple[np.ndarray, bool]:
    a = np.asarray(x, dtype=float)
    if a.ndim == 1 and a.shape[0] == width:
        return a[None, :], False
    if a.ndim == 2 and a.shape[1] == width:
        return a, True
    raise InputError(f"{name}: expected shape ({width},) or (N, {width}), got {a.shape}")


@dataclass(eq=False)
class Robot:
    """A rig: its geometry and the CasADi functions of its model (built once, reused).

    Numpy wrappers accept one pose ``(6,)`` or many ``(N, 6)``; many poses go through a cached
    ``Function.map(N)``. Vector outputs come back as ``(k,)`` or ``(N, k)``, matrix outputs as
    ``(r, c)`` or ``(N, r, c)``.
    """

    geometry: Geometry
    functions: dict[str, ca.Function] = field(init=False, repr=False)
    _maps: dict[tuple[str, int], ca.Function] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self.functions = build_functions(self.geometry)
        self._maps = {}

    @classmethod
    def from_file(cls, path: str | Path) -> Robot:
        return cls(Geometry.from_file(path))

    # ------------------------------------------------------------------ basic properties
    @property
    def n_wires(self) -> int:
        return self.geometry.n_wires

    @property
    def home(self) -> np.ndarray:
        return self.geometry.home.copy()

    @property
    def tension_min(self) -> np.ndarray:
        return self.geometry.tension_min

    @property
    def tension_max(self) -> np.ndarray:
        return self.geometry.tension_max

    # ------------------------------------------------------------------ evaluation core
    def mapped(self, name: str, n: int) -> ca.Function:
        """``functions[name].map(n)``, built once per (name, n) and cached."""
        key = (name, n)
        if key not in self._maps:
            self._maps[key] = self.functions[name].map(n, "serial")
        return self._maps[key]

    def _spec(self, name: str) -> tuple[list[int], list[str], list[tuple[int, int]]]:
        """Input widths, input names and output shapes of ``functions[name]`` (cached)."""
        key = ("spec", name, 0)
        if key not in self._maps:
            f = self.functions[name]
            self._maps[key] = (
                [f.size1_in(i) for i in range(f.n_in())],
                [f.name_in(i) for i in range(f.n_in())],
                [(f.size1_out(k), f.size2_out(k)) for k in range(f.n_out())],
            )
        return self._maps[key]

    def _buffer(self, name: str, n: int | None):
        """Zero-copy evaluation buffer of ``functions[name]`` (or its map over n), cached."""
        key = ("buffer", name, n)
        if key not in self._maps:
            f = self.functions[name] if n is None else self.mapped(name, n)
            self._maps[key] = f.buffer()
        return self._maps[key]

    def call(self, name: str, *args) -> tuple[np.ndarray, ...]:
        """Evaluate ``functions[name]`` on numpy arguments, batched when any is 2-D.

        Single arguments are broadcast over a batch. Returns a tuple of numpy outputs: vectors
        as ``(k,)`` or ``(N, k)``, matrices as ``(r, c)`` or ``(N, r, c)``. Evaluation goes
        through CasADi's zero-copy buffer interface (numpy memory in and out).
        """
        widths, in_names, out_shapes = self._spec(name)
        if len(args) != len(widths):
            raise InputError(f"{name}: expects {len(widths)} arguments, got {len(args)}")
        batches = [
            _as_batch(f"{name}: {in_names[i]}", a, w)
            for i, (a, w) in enumerate(zip(args, widths, strict=True))
        ]
        sizes = {b.shape[0] for b, is_b in batches if is_b}
        if len(sizes) > 1:
            raise InputError(f"{name}: batched inputs have different lengths {sorted(sizes)}")
        for (b, _), i in zip(batches, range(len(batches)), strict=True):
            if not np.all(np.isfinite(b)):
                raise InputError(f"{name}: input {in_names[i]} contains NaN or inf")
        batched = bool(sizes)
        N = sizes.pop() if batched else 1
        buf, trigger = self._buffer(name, N if batched else None)
        ins = [
            np.ascontiguousarray(
                b if (is_b or not batched) else np.broadcast_to(b, (N, b.shape[1]))
            )
            for b, is_b in batches
        ]
        for i, a in enumerate(ins):
            buf.set_arg(i, memoryview(a))
        outs = [np.empty((N * cols, rows)) for rows, cols in out_shapes]
        for k, o in enumerate(outs):
            buf.set_res(k, memoryview(o))
        trigger()
        result = []
        for o, (rows, cols) in zip(outs, out_shapes, strict=True):
            if cols == 1:
                result.append(o if batched else o[0])
            else:
                block = o.reshape(N, cols, rows).transpose(0, 2, 1)
                result.append(block if batched else np.ascontiguousarray(block[0]))
        return tuple(result)

    # ------------------------------------------------------------------ kinematics
    def lengths(self, X) -> np.ndarray:
        """Wire lengths l_i (m), shape (n,) or (N, n)."""
        return self.call("lengths", X)[0]

    def joints(self, X) -> np.ndarray:
        """Model joints P_i in the fixed frame (m), shape (3, n) or (N, 3, n)."""
        return self.call("joints", X)[0]

    def unit_vectors(self, X) -> np.ndarray:
        """Unit vectors u_i from P_i towards B_i, shape (3, n) or (N, 3, n)."""
        return self.call("unit_vectors", X)[0]

    def structure_matrix(self, X) -> np.ndarray:
        """Structure matrix A (6, n) or (N, 6, n): wire wrench = A t."""
        return self.call("structure_matrix", X)[0]

    def length_jacobian(self, X) -> np.ndarray:
        """J = dl/dX (n, 6) or (N, n, 6), X with Euler angles (rad)."""
        return self.call("length_jacobian", X)[0]

    def euler_rate_map(self, X) -> np.ndarray:
        """E with omega = E att_dot, (3, 3) or (N, 3, 3)."""
        return self.call("euler_rate_map", X)[0]

    def gravity_wrench(self, X) -> np.ndarray:
        """Gravity wrench (force, moment about the reference point), (6,) or (N, 6)."""
        return self.call("gravity_wrench", X)[0]

    # ------------------------------------------------------------------ dynamics
    def _w(self, w_ext, X):
        if w_ext is None:
            return np.zeros(6)
        return w_ext

    def forward_dynamics(self, X, Xd, tau, w_ext=None) -> np.ndarray:
        """Pose acceleration X_ddot (Euler-angle accelerations) for actuator forces tau (N)."""
        return self.call("forward_dynamics", X, Xd, tau, self._w(w_ext, X))[0]

    def tensions(self, X, Xd, tau, w_ext=None) -> np.ndarray:
        """Wire tensions t = tau + M l_ddot + B l_dot implied by the state and tau (N)."""
        return self.call("tensions", X, Xd, tau, self._w(w_ext, X))[0]

    def inverse_dynamics(self, X, Xd, Xdd, w_ext=None) -> tuple[np.ndarray, np.ndarray]:
        """Wrench the wires must exert (6,) and actuator forces f_act (n,) of the motion.

        Any tension set t with ``A t = w_wires`` realises the motion with ``tau = t - f_act``.
        """
        return self.call("inverse_dynamics", X, Xd, Xdd, self._w(w_ext, X))

    def residual(self, X, Xd, Xdd, tau, w_ext=None) -> np.ndarray:
        """Wrench residual of Eq. (6), zero exactly when the motion obeys the dynamics."""
        return self.call("residual", X, Xd, Xdd, tau, self._w(w_ext, X))[0]

    # ------------------------------------------------------------------ forward kinematics
    def fk(self, lengths, near=None, **options):
        """Pose from wire lengths; the closed-form branch nearest ``near`` (or numeric).

        See :func:`wdpss_opt.kinematics.fk`.
        """
        from .kinematics import fk

        return fk(self, lengths, near=near, **options)

    def fk_all(self, lengths):
        """Every closed-form forward-kinematics branch, see :func:`wdpss_opt.kinematics.fk_all`."""
        from .kinematics import fk_all

        return fk_all(self, lengths)
