"""Wire faults in the simulated rig: a wire that breaks, a winch that sticks (``docs/tracking.md``,
"A wire breaks").

A fault is :class:`WireFault` ``(wire, time, kind)`` (wire 0-based here, 1-based in files and
messages as the geometry names it), given to :func:`~wdpss_opt.sim.simulate` as ``faults=``. It
takes effect at the first control-period boundary at or after ``time`` (the plant integrates
whole periods; the time it took effect is recorded).

Physics, rigid plant (:class:`~wdpss_opt.sim.plant.Plant`):

* ``kind="break"``: from then on the wire carries tension 0 on the model forever. Its taut mask
  ``s_i`` is forced to 0 and it is excluded from the slack/re-tension logic
  (:func:`~wdpss_opt.sim.events.resolve` never re-tensions it); its drum, no longer connected,
  runs free under the motor force, ``m_i lw_ddot = -tau_i - b_i lw_dot`` (what its encoder
  then reads).
* ``kind="stuck"``: the drum holds its length (drum speed 0 whatever the command). The wire is a
  fixed-length unilateral link of length ``lw_i`` (the held drum length): slack while the
  geometric length ``l_i < lw_i``, taut when it reaches it. Taut, it is the rigid-wire case with
  the drum acceleration 0 instead of the motor law: with the drum force ``u_i`` (the brake's,
  unknown) in place of ``tau_i``, the twist dynamics ``nud(u)`` and the joint acceleration
  ``l_ddot_i(u)`` are affine in u, and ``u`` solves ``l_ddot_i(u) = 0`` for every taut stuck wire
  (a linear system, solved exactly inside the RK4 stages). The tension is then the constraint
  force ``t_i = u_i + m_i l_ddot_i + b_i l_dot_i = u_i + b_i l_dot_i`` (``l_dot_i = 0`` on the
  constraint): a Lagrange multiplier, workless, so with bilateral rods the energy is conserved as
  for healthy wires. The drum rows of the state are zero (``lw_dot = lw_ddot = 0``). Onset: the
  drum stops at once; a taut wire whose joint moves away (``l_dot_i > 0``) gets the inelastic
  impulse of a re-tension against a drum of infinite inertia (the model stops along the wire),
  one whose joint approaches turns slack. A slack stuck wire whose gap closes re-tensions with
  that same impulse. Its slack indicator is ``m_i l_ddot_i`` at the joint (the gap
  ``lw_i - l_i`` closes when it is positive).

Elastic plant (:class:`~wdpss_opt.sim.elastic.ElasticPlant`): a break removes the spring (the
wire's force on the model and on its drum is 0; the drum runs free), a stuck winch holds ``L_i``
(``L_dot_i = L_ddot_i = 0``) and the spring stays.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..errors import InputError
from ..model import Robot
from .rk4 import rk4_so3_step

__all__ = ["FAULT_KINDS", "WireFault", "check_faults", "fault_period_functions"]

#: The kinds of wire fault the simulator injects.
FAULT_KINDS = ("break", "stuck")


@dataclass(frozen=True)
class WireFault:
    """A wire fault: ``wire`` (0-based), ``time`` (s from the start of the run), ``kind``
    ("break" or "stuck", :data:`FAULT_KINDS`)."""

    wire: int
    time: float
    kind: str = "break"

    def __post_init__(self) -> None:
        if isinstance(self.wire, bool) or not isinstance(self.wire, (int, np.integer)):
            raise InputError(f"WireFault.wire: must be a whole number (0-based), got {self.wire!r}")
        if self.wire < 0:
            raise InputError(f"WireFault.wire: must be >= 0 (0-based), got {self.wire}")
        t = self.time
        if isinstance(t, bool) or not isinstance(t, (int, float, np.number)):
            raise InputError(f"WireFault.time: must be a number (s), got {t!r}")
        if not (math.isfinite(t) and t >= 0):
            raise InputError(f"WireFault.time: must be finite and >= 0 s, got {t!r}")
        if self.kind not in FAULT_KINDS:
            raise InputError(f"WireFault.kind: must be one of {FAULT_KINDS}, got {self.kind!r}")

    def label(self) -> str:
        """``wire N break at T s`` (1-based)."""
        return f"wire {self.wire + 1} {self.kind} at {self.time:g} s"


def check_faults(faults, n_wires: int, duration: float) -> tuple[WireFault, ...]:
    """The faults as a tuple sorted by time, else :class:`InputError` naming the fault
    (1-based wire) and the reason: wire out of range, time beyond the run, or a wire given
    two faults."""
    if faults is None:
        return ()
    out = []
    for f in faults:
        if not isinstance(f, WireFault):
            raise InputError(f"faults: expected WireFault entries, got {f!r}")
        if f.wire >= n_wires:
            raise InputError(
                f"faults: wire {f.wire + 1} out of range: the rig has wires 1 .. {n_wires}"
            )
        if f.time >= duration:
            raise InputError(
                f"faults: {f.label()} is not before the end of the run ({duration:g} s)"
            )
        out.append(f)
    wires = [f.wire for f in out]
    if len(set(wires)) != len(wires):
        raise InputError("faults: at most one fault per wire")
    return tuple(sorted(out, key=lambda f: f.time))


# ------------------------------------------------------------------------ rigid plant, faulty
def fault_dynamics(robot: Robot) -> ca.Function:
    """``fault_rhs(x, tau, w_ext, s, k) -> (xdot, t)`` (built once per robot): the rigid plant's
    state derivative with the taut mask ``s`` and the stuck mask ``k`` (1: drum held; see the
    module docstring), and per wire the tension (taut wires), the would-be tension (slack
    healthy wires) or ``m_i l_ddot_i`` (slack stuck wires: positive when the gap closes)."""
    return robot.derived("plant_fault_rhs", lambda: _build_fault_rhs(robot))


def _build_fault_rhs(robot: Robot) -> ca.Function:
    tm = robot.twist
    n = tm.n
    x = ca.SX.sym("x", tm.nx)
    tau, w_ext = ca.SX.sym("tau", n), ca.SX.sym("w_ext", 6)
    s, k = ca.SX.sym("s", n), ca.SX.sym("k", n)
    u = ca.SX.sym("u", n)  # the held drums' forces (unknown)
    tau_e = (1 - k) * tau + k * u
    xdot, t_all, _ = tm.rhs(x, tau_e, w_ext, s)
    held = k * s
    # taut stuck wires: joint acceleration (the drum-rate row of a taut wire) is 0
    eq = held * xdot[18 + n :] + (1 - held) * u
    J = ca.jacobian(eq, u)
    u_sol = ca.solve(J, -ca.substitute(eq, u, ca.DM.zeros(n)))
    xdot, t_all = ca.substitute([xdot, t_all], [u], [u_sol])
    tau_s = ca.substitute(tau_e, u, u_sol)
    ldot = tm.lengths_rates(x)[1]
    m_lddot = t_all - tau_s - ca.DM(tm.b) * ldot
    t_out = (1 - k) * t_all + k * (s * t_all + (1 - s) * m_lddot)
    free = 1 - k
    xdot = ca.vertcat(xdot[:18], free * xdot[18 : 18 + n], free * xdot[18 + n :])
    return ca.Function(
        "plant_fault_rhs",
        [x, tau, w_ext, s, k],
        [ca.densify(xdot), ca.densify(t_out)],
        ["x", "tau", "w_ext", "s", "k"],
        ["xdot", "t"],
    )


def fault_period_functions(robot: Robot, n_sub: int, h: float) -> tuple[ca.Function, ca.Function]:
    """``(substep, period)`` of the rigid plant with faults, as
    :func:`~wdpss_opt.sim.plant.period_functions` with the stuck mask ``k`` as a fifth input
    (built once per robot, n_sub and h)."""
    key = ("plant_fault_period", int(n_sub), float(h))
    return robot.derived(key, lambda: _build_fault_period(robot, int(n_sub), float(h)))


def _build_fault_period(robot: Robot, n_sub: int, h: float) -> tuple[ca.Function, ca.Function]:
    tm = robot.twist
    n = tm.n
    rhs = fault_dynamics(robot)
    x = ca.SX.sym("x", tm.nx)
    tau, w_ext = ca.SX.sym("tau", n), ca.SX.sym("w_ext", 6)
    s, k = ca.SX.sym("s", n), ca.SX.sym("k", n)
    t0 = rhs(x, tau, w_ext, s, k)[1]
    xn = rk4_so3_step(lambda xx: rhs(xx, tau, w_ext, s, k)[0], x, h)
    gap = xn[18 : 18 + n] - robot.functions["lengths_and_structure_R"](xn[0:3], xn[3:12])[0]
    names = (["x", "tau", "w_ext", "s", "k"], ["x_next", "t_start", "gap_end"])
    sub = ca.Function("plant_fault_substep", [x, tau, w_ext, s, k], [xn, t0, gap], *names)
    xs, ts, gs = [], [], []
    xk = x
    for _ in range(n_sub):
        xk, tk, gk = sub(xk, tau, w_ext, s, k)
        xs.append(xk)
        ts.append(tk)
        gs.append(gk)
    per = ca.Function(
        "plant_fault_period",
        [x, tau, w_ext, s, k],
        [xk, ca.horzcat(*ts), ca.horzcat(*gs), ca.horzcat(*xs)],
        ["x", "tau", "w_ext", "s", "k"],
        ["x_end", "T", "G", "Xs"],
    )
    return sub, per


# ---------------------------------------------------------------------- elastic plant, faulty
def elastic_fault_period_function(robot: Robot, n_sub: int, h: float) -> ca.Function:
    """``period(x, tau, w_ext, c, alive, k) -> (x_end, T, G, Xs)`` of the elastic plant with
    faults (built once per robot, n_sub, h): ``alive`` 0 for a broken wire (its force on the
    model and on its drum removed), ``k`` 1 for a held drum (``L_dot = L_ddot = 0``). T, G
    (n, n_sub + 1) as :func:`~wdpss_opt.sim.elastic.elastic_period_functions`, a broken wire's
    tension 0 and indicator -1."""
    key = ("elastic_fault_period", int(n_sub), float(h))
    return robot.derived(key, lambda: _build_elastic_fault(robot, int(n_sub), float(h)))


def _build_elastic_fault(robot: Robot, n_sub: int, h: float) -> ca.Function:
    from .elastic import elastic_model

    em = elastic_model(robot)
    n = em.n
    x = ca.SX.sym("x", em.nx)
    tau, w_ext, c = ca.SX.sym("tau", n), ca.SX.sym("w_ext", 6), ca.SX.sym("c", n)
    alive, k = ca.SX.sym("alive", n), ca.SX.sym("k", n)
    lengths_rates = robot.twist.lengths_rates

    def forces(xx):
        t, g, _, _ = em.forces(xx, c)
        return alive * t, alive * g - (1 - alive), t

    def f(xx):
        _, _, t = forces(xx)
        A = lengths_rates(xx)[2]
        cut = (1 - alive) * t  # a broken wire's spring force: taken off the model and the drum
        xdot = em.rhs(xx, tau + cut, w_ext - ca.mtimes(A, cut), c)[0]
        free = 1 - k
        return ca.vertcat(xdot[:18], free * xdot[18 : 18 + n], free * xdot[18 + n :])

    t0, g0, _ = forces(x)
    ts, gs, xs = [t0], [g0], []
    xk = x
    sub = ca.Function(
        "elastic_fault_substep", [x, tau, w_ext, c, alive, k], [rk4_so3_step(f, x, h)]
    )
    for _ in range(n_sub):
        xk = sub(xk, tau, w_ext, c, alive, k)
        tk, gk, _ = forces(xk)
        xs.append(xk)
        ts.append(tk)
        gs.append(gk)
    return ca.Function(
        "elastic_fault_period",
        [x, tau, w_ext, c, alive, k],
        [xk, ca.horzcat(*ts), ca.horzcat(*gs), ca.horzcat(*xs)],
        ["x", "tau", "w_ext", "c", "alive", "k"],
        ["x_end", "T", "G", "Xs"],
    )
