"""PD + gravity compensation with an OSQP tension distribution, errors on SO(3).

The wire wrench wanted at the measured pose (fixed frame, force then moment about the reference
point):

    w = K_P (p_ref - p, log(R_ref R^T)) + K_v (v_ref - v, omega_ref - omega) - w_grav - w_load

and the tensions ``t`` nearest the middle of the limits with ``A(X) t = w`` and
``t_min <= t <= t_max`` (:class:`~wdpss_opt.control.base.Distributor`, one warm OSQP instance).
The command is ``tau = t`` (the actuator force equals the tension at rest; the actuator inertia is
left to the feedback, as in any PD). Attitude errors use the SO(3) log map, so the law has no
singularity at pitch +/-90 degrees (the structure matrix may still lose rank there).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..evaluators import FastFunction
from ..signals import ControllerStatus
from .base import Controller, Distributor, check_option, gain_matrix, law_functions

__all__ = ["PDQP"]


class PDQP(Controller):
    """PD on the pose error (SO(3)) + gravity and load compensation + OSQP tension distribution.

    Args:
        kp: N/m and N m/rad (scalar, 2, 6 values or 6x6); kv: N s/m and N m s/rad.
        t_ref: preferred tensions of the distribution (default: middle of the limits).
        margin: N kept inside the tension limits by the distribution.
        backend: "tension-solver" (default) or "osqp" (see :class:`Distributor`).
    """

    name = "pd-qp"

    def __init__(
        self,
        kp: Any = (400.0, 100.0),
        kv: Any = (140.0, 40.0),
        t_ref: np.ndarray | None = None,
        margin: float = 0.0,
        backend: str = "tension-solver",
    ) -> None:
        super().__init__()
        self.Kp, self.Kv = gain_matrix("kp", kp), gain_matrix("kv", kv)
        self.t_ref, self.backend = t_ref, backend
        self.margin = float(check_option("margin", margin, lo=0.0, scalar=True))

    def _setup(self) -> None:
        m = self.model
        self._dist = Distributor(m, t_ref=self.t_ref, margin=self.margin, backend=self.backend)
        self._terms = FastFunction(law_functions(m)["pd_terms"])
        self._n = m.n_wires

    def _step(self, t: float, X: np.ndarray, Xd: np.ndarray) -> np.ndarray:
        Xr, Xdr, Xddr, _ = self.reference.sample(t)
        self._x_ref = Xr
        e, edot, _, Af, wg = self._terms(X, Xd, Xr, Xdr, Xddr)
        w = self.Kp @ e + self.Kv @ edot - wg - self._load(t, X, Xd)
        tens, ok, msg = self._dist.solve(X, w, Af.reshape(6, self._n, order="F"))
        self.set_status(ControllerStatus.OK if ok else ControllerStatus.TENSION_INFEASIBLE, msg)
        self._last_t = tens
        return tens

    def _reconfigure(self) -> bool:
        """Failed wires get tension bounds [0, 0] in the distribution (the rest carry it)."""
        m = self.model
        self._dist = Distributor(
            m, t_ref=self.t_ref, margin=self.margin, backend=self.backend, failed=self.failed
        )
        return True
