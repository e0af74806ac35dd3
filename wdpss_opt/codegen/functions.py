"""The CasADi functions that go into the generated C library, with their documentation.

Each :class:`CFunction` is a dense copy of one of the model's functions under a C-safe name
(``wdpss_ca_<name>``), together with a description of every input and output (shape, unit,
meaning) that the generator writes into the header. Matrices are stored column-major, as CasADi
does: element ``(i, j)`` of an ``r x c`` matrix is at ``[i + r * j]``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca

from ..model import Robot

PREFIX = "wdpss_ca_"


@dataclass(frozen=True)
class Port:
    """One input or output: name, shape (rows, cols), unit and meaning."""

    name: str
    rows: int
    cols: int
    unit: str
    doc: str

    @property
    def size(self) -> int:
        return self.rows * self.cols

    @property
    def shape_text(self) -> str:
        return f"{self.rows}" if self.cols == 1 else f"{self.rows}x{self.cols}, column-major"


@dataclass(frozen=True)
class CFunction:
    """A casadi.Function to generate (dense outputs, C name) and its documentation."""

    key: str
    function: ca.Function
    doc: str
    inputs: tuple[Port, ...]
    outputs: tuple[Port, ...]

    @property
    def c_name(self) -> str:
        return self.function.name()

    def work_sizes(self) -> dict[str, int]:
        """CasADi work-vector sizes: sz_arg, sz_res, sz_iw, sz_w."""
        f = self.function
        return {
            "sz_arg": int(f.sz_arg()),
            "sz_res": int(f.sz_res()),
            "sz_iw": int(f.sz_iw()),
            "sz_w": int(f.sz_w()),
        }


def dense_copy(f: ca.Function, name: str) -> ca.Function:
    """``f`` under another name, with every output densified (structural zeros stored)."""
    ins = [ca.SX.sym(f.name_in(i), f.sparsity_in(i)) for i in range(f.n_in())]
    outs = f.call(ins)
    outs = [ca.densify(o) for o in outs]
    return ca.Function(name, ins, outs, f.name_in(), f.name_out())


def _pose(name: str = "X") -> Port:
    return Port(
        name,
        6,
        1,
        "m, rad",
        "pose (x, y, z, roll, pitch, yaw) of the reference point, Z-Y-X Euler angles",
    )


def model_functions(robot: Robot) -> list[CFunction]:
    """The model functions every generated folder contains, in header order."""
    n = robot.n_wires
    fns = robot.functions
    X = _pose()
    Xd = Port("Xd", 6, 1, "m/s, rad/s", "pose rate (velocity, Euler-angle rates)")
    tau = Port("tau", n, 1, "N", "actuator forces, reel-in sense (tau = t at rest)")
    w_ext = Port(
        "w_ext",
        6,
        1,
        "N, N m",
        "external wrench on the model besides gravity (force, moment about the "
        "reference point, fixed frame)",
    )
    lengths = Port("l", n, 1, "m", "wire lengths |B_i - P_i|")
    A = Port(
        "A", 6, n, "1, m", "structure matrix, column i = [u_i; (R a_i) x u_i]; wire wrench = A t"
    )
    specs = [
        ("lengths", "Wire lengths.", (X,), (lengths,)),
        ("structure_matrix", "Structure matrix A(X).", (X,), (A,)),
        (
            "lengths_and_structure",
            "Wire lengths and structure matrix in one pass.",
            (X,),
            (lengths, A),
        ),
        (
            "length_jacobian",
            "Length Jacobian J = dl/dX = -A^T diag(I, E).",
            (X,),
            (Port("J", n, 6, "1, m/rad", "dl/dX with respect to (x, y, z, roll, pitch, yaw)"),),
        ),
        (
            "gravity_wrench",
            "Gravity wrench on the model (with the centre-of-mass offset).",
            (X,),
            (
                Port(
                    "w_grav", 6, 1, "N, N m", "force, moment about the reference point, fixed frame"
                ),
            ),
        ),
        (
            "forward_dynamics",
            "Eq. (6) forward dynamics: pose acceleration for actuator forces tau "
            "(M l_ddot + B l_dot = t - tau).",
            (X, Xd, tau, w_ext),
            (Port("Xdd", 6, 1, "m/s^2, rad/s^2", "pose acceleration (Euler-angle accelerations)"),),
        ),
        (
            "tensions",
            "Wire tensions t = tau + M l_ddot + B l_dot implied by the state and tau.",
            (X, Xd, tau, w_ext),
            (Port("t", n, 1, "N", "wire tensions"),),
        ),
    ]
    out = []
    for key, doc, ins, outs in specs:
        f = dense_copy(fns[key], PREFIX + key)
        check_ports(f, ins, outs)
        out.append(CFunction(key, f, doc, ins, outs))
    return out


def aero_function(aero: Any) -> CFunction:
    """The aerodynamic wrench of an :class:`~wdpss_opt.aero.AeroModel` (its CasADi function,
    static tables and rate terms, B-spline tables included) as a C function."""
    f = dense_copy(aero.casadi_function(), PREFIX + "aero_wrench")
    ins = (
        _pose(),
        Port("Xd", 6, 1, "m/s, rad/s", "pose rate (velocity, Euler-angle rates)"),
        Port("V", 1, 1, "m/s", "wind speed along +x of the fixed frame (>= 0)"),
    )
    outs = (
        Port(
            "w_aero",
            6,
            1,
            "N, N m",
            "aerodynamic force, moment about the reference point, fixed frame",
        ),
    )
    check_ports(f, ins, outs)
    doc = (
        f"Quasi-steady aerodynamic wrench of '{aero.name}' (static tables, flow angles from the "
        "air-relative velocity, rate derivatives), the Python AeroModel.casadi_function()."
    )
    return CFunction("aero_wrench", f, doc, ins, outs)


def check_ports(f: ca.Function, ins: tuple[Port, ...], outs: tuple[Port, ...]) -> None:
    """The documentation must describe the function exactly (guards against model changes)."""
    got_in = [(f.size1_in(i), f.size2_in(i)) for i in range(f.n_in())]
    got_out = [(f.size1_out(i), f.size2_out(i)) for i in range(f.n_out())]
    if got_in != [(p.rows, p.cols) for p in ins] or got_out != [(p.rows, p.cols) for p in outs]:
        raise AssertionError(
            f"{f.name()}: documented ports {ins}, {outs} do not match {got_in} -> {got_out}"
        )
