"""The paper's PD step (Eq. 7) for the generated C library.

The CasADi part is :func:`wdpss_opt.control.paper_pd_function` (``with_load=True``), generated
as ``wdpss_ca_pd_law``:

    tau0 = -(J^T)^+ (K_P e + K_v e_dot + F_g),   F_g = -diag(I, E)^T (w_grav + w_load),

with ``(J^T)^+ = J (J^T J)^-1``, angle errors wrapped to (-pi, pi], together with the tensions
``t_pred`` the model predicts under tau0 and ``J^T``. The null-space term is the one of
:class:`wdpss_opt.control.PaperPD`: ``v = argmin |v|`` s.t. ``J^T v = 0`` and
``t_min <= t_pred + v <= t_max``, solved exactly in C by the tension solver: ``wdpss_box_qp``
with ``M = J^T``, ``b = J^T tau0``, ``t_ref = tau0`` and the box
``tau0 + t_min - t_pred <= tau <= tau0 + t_max - t_pred``. Where no such v exists the C step
returns ``WDPSS_INFEASIBLE`` (Python's PaperPD then uses the least-violating v).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..control import gain_matrix, paper_pd_function
from ..model import Robot
from .common import template
from .ctext import function_doc, prototype, wrapper_source
from .functions import PREFIX, CFunction, Port, check_ports, dense_copy

#: Default gains, those of :class:`wdpss_opt.control.PaperPD` (translation, rotation):
#: K_P in N/m and N m/rad, K_v in N s/m and N m s/rad.
DEFAULT_KP = (400.0, 100.0)
DEFAULT_KV = (140.0, 40.0)


def pd_function(robot: Robot, Kp: Any = None, Kv: Any = None) -> CFunction:
    """The CasADi part of the PD step as :class:`CFunction` ``wdpss_ca_pd_law``.

    ``pd_law(X, Xd, X_ref, Xd_ref, w_load) -> (tau0, t_pred, JT)``; gains as for
    :func:`wdpss_opt.control.gain_matrix` (scalar, 2 values, 6 values or 6 x 6), default
    :data:`DEFAULT_KP`, :data:`DEFAULT_KV`. The gains are compiled in.
    """
    Kp = gain_matrix("Kp", DEFAULT_KP if Kp is None else Kp)
    Kv = gain_matrix("Kv", DEFAULT_KV if Kv is None else Kv)
    f = dense_copy(paper_pd_function(robot, Kp, Kv, with_load=True), PREFIX + "pd_law")
    n = robot.n_wires
    ins = (
        Port("X", 6, 1, "m, rad", "measured pose"),
        Port("Xd", 6, 1, "m/s, rad/s", "measured pose rate (Euler-angle rates)"),
        Port("X_ref", 6, 1, "m, rad", "desired pose"),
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
    outs = (
        Port("tau0", n, 1, "N", "-(J^T)^+ (K_P e + K_v e_dot + F_g), actuator forces"),
        Port("t_pred", n, 1, "N", "wire tensions the model predicts at (X, Xd) under tau0"),
        Port("JT", 6, n, "1, m", "J^T, transpose of the length Jacobian dl/dX"),
    )
    doc = (
        "Eq. (7) PD law without its null-space term v (wdpss_opt.control.paper_pd_function); "
        f"gains K_P = {_gain_text(Kp)}, K_v = {_gain_text(Kv)}."
    )
    check_ports(f, ins, outs)
    return CFunction("pd_law", f, doc, ins, outs)


def _gain_text(K: np.ndarray) -> str:
    if np.count_nonzero(K - np.diag(np.diag(K))) == 0:
        return "diag(" + ", ".join(f"{v:g}" for v in np.diag(K)) + ")"
    return "[" + "; ".join(" ".join(f"{v:g}" for v in row) for row in K) + "]"


def pd_header(pd: CFunction, sizes: dict[str, int]) -> str:
    """Header text of the PD step (CasADi part and full step)."""
    law = function_doc(pd, "wdpss_pd_law", sizes) + "\n" + prototype("wdpss_pd_law", pd)
    text = template("pd_step.h.in").replace("@@PD_LAW_DOC@@", law)
    return text.replace("@@N@@", str(pd.outputs[0].rows))


def pd_source(pd: CFunction) -> str:
    """C source of the PD wrappers (CasADi part and the full step)."""
    n = pd.outputs[0].rows
    return wrapper_source(pd, "wdpss_pd_law") + template("pd_step.c.in").replace("@@N@@", str(n))
