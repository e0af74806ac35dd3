"""OSQP backend: one instance per solver, fixed sparsity pattern, updated and warm-started.

P = W (upper triangle), constraints ``[A; I] t`` between ``[b; t_min]`` and ``[b; t_max]``. The
constraint matrix is stored column by column with all 6 n entries of A kept (explicit zeros
included), so a new pose only rewrites the values (``Ax``) and the first six bounds.

Per pose the backend talks to OSQP's compiled solver object directly (``update_data_vec``,
``update_data_mat``, ``solve``, ``info``, ``solution``) instead of ``osqp.OSQP.update`` /
``solve``: those wrappers clip the bounds, fill a derivative cache and copy every info field
into a namespace, about 15 us per pose, for nothing this solver uses. If an OSQP version does
not expose that object, or with ``fast_path=False`` (``TensionSolver(..., osqp_fast_path=False)``),
the public wrapper is used.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import InputError, SolverError
from .backend import Attempt, Backend, Outcome
from .check import kkt_system
from .problem import Spec

ALGEBRA = "builtin"
"""OSQP's linear-algebra backend used everywhere in the package (QDLDL, the one OSQP's code
generation writes, so Python and generated C iterate alike)."""


def new_osqp():
    """A new ``osqp.OSQP`` instance on :data:`ALGEBRA`.

    Named explicitly because ``osqp.OSQP()`` without it probes for the CUDA and MKL algebras by
    importing their modules every time (a failed import is not cached: 0.65 ms per instance
    here, against 12 us), and its answer would depend on which OSQP extras are installed.
    """
    import osqp

    return osqp.OSQP(algebra=ALGEBRA)


DEFAULT_SETTINGS = {
    "verbose": False,
    "polishing": True,
    "polish_refine_iter": 3,
    "warm_starting": True,
    "eps_abs": 1e-6,
    "eps_rel": 1e-6,
    "eps_prim_inf": 1e-7,
    "eps_dual_inf": 1e-7,
    "max_iter": 10000,
    "check_termination": 5,
    "adaptive_rho": True,
    "alpha": 1.0,
    "scaling": 0,
}
"""OSQP settings (``osqp_settings`` overrides them). ``scaling = 0``: the data are already
well scaled (columns of A are unit forces and moments of at most ~1 m) and Ruiz equilibration
on every matrix update costs more than it saves (measured: 7-11 us against 3.5 us per update,
same iteration counts)."""


class OsqpBackend(Backend):
    """The tension QP on one OSQP instance; :meth:`attempt` per pose.

    Options: ``warm_start`` (start each solve from the previous pose's answer), ``settings``
    (override :data:`DEFAULT_SETTINGS`), ``fast_path`` (True: talk to OSQP's compiled solver
    object; False: only the public ``osqp.OSQP`` wrapper). Owns OSQP's workspace: one thread.
    """

    name = "osqp"
    label = "OSQP"
    options = frozenset({"warm_start", "settings", "fast_path"})

    def __init__(
        self,
        spec: Spec,
        warm_start: bool = True,
        settings: dict | None = None,
        fast_path: bool = True,
    ):
        import scipy.sparse as sp

        super().__init__(spec)
        self.fast_path_requested = bool(fast_path)
        n = spec.n
        self.settings = dict(DEFAULT_SETTINGS, **(settings or {}))
        if "warm_starting" in (settings or {}) and bool(settings["warm_starting"]) != warm_start:
            raise InputError(
                f"osqp_settings.warm_starting = {settings['warm_starting']!r} contradicts "
                f"warm_start={warm_start!r}: set warm_start instead"
            )
        self.settings["warm_starting"] = bool(warm_start)
        for key in settings or {}:  # fail now, naming the setting, not at the first solve
            check_setting(key, self.settings[key])
        # Column j of [A; I]: rows 0..5 (A[:, j], zeros kept) then row 6 + j.
        indptr = np.arange(0, 7 * n + 1, 7)
        indices = np.concatenate([np.r_[0:6, 6 + j] for j in range(n)])
        self._Ax = np.ones(7 * n)
        self._Ax_view = self._Ax.reshape(n, 7)
        self._pattern = (indices, indptr)
        self._l = np.concatenate([np.zeros(6), spec.t_min])
        self._u = np.concatenate([np.zeros(6), spec.t_max])
        self._kkt = kkt_system(spec, np.zeros((6, n)), np.zeros(6))  # for the checks
        self._P = sp.triu(sp.csc_matrix(spec.W), format="csc")
        # Views written per pose (made once: slicing costs as much as the copies it feeds)
        K, k_lo, k_hi = self._kkt
        self._views = (
            self._Ax_view[:, :6].T,  # (6, n): A in OSQP's Ax
            self._l[:6],
            self._u[:6],
            K[n : n + 6, :n],  # A in the KKT matrix
            K[:n, n : n + 6].T,  # A^T there, seen as (6, n)
            k_lo[n : n + 6],
            k_hi[n : n + 6],
        )
        self._osqp = None  # osqp.OSQP
        self._ext = None  # its compiled solver, when exposed
        self._S = None  # osqp.SolverStatus, set with the instance
        self.last_run_time = 0.0

    def _setup(self) -> None:
        import osqp
        import scipy.sparse as sp

        n = self.spec.n
        C = sp.csc_matrix((self._Ax.copy(), *self._pattern), shape=(6 + n, n))
        self._osqp = new_osqp()
        self._osqp.setup(self._P, self.spec.q, C, self._l.copy(), self._u.copy(), **self.settings)
        ext = getattr(self._osqp, "_solver", None)
        ok = all(hasattr(ext, k) for k in ("update_data_vec", "update_data_mat", "solution"))
        self._ext = ext if (ok and self.fast_path_requested) else None
        self._S = osqp.SolverStatus

    @property
    def fast_path(self) -> bool:
        """True when the current OSQP instance is driven through its compiled solver object
        (False before the first solve, after :meth:`reset`, or with ``fast_path=False``)."""
        return self._ext is not None

    @property
    def kkt(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:func:`~wdpss_opt.tension.check.kkt_system` of the last pose (kept up to date)."""
        return self._kkt

    def reset(self) -> None:
        """Drop the instance: the next solve sets OSQP up anew (a cold start)."""
        self._osqp = self._ext = None

    def attempt(self, A: np.ndarray, b: np.ndarray) -> Attempt:
        """One pose: SOLVED (with the multipliers ``y`` of ``[A; I]`` and :attr:`kkt`),
        INFEASIBLE (``direction``: the wrench part of OSQP's primal infeasibility certificate
        turned into a direction), MAX_ITER (the last iterate) or ERROR."""
        ax, l6, u6, kA, kAT, klo, khi = self._views
        ax[...] = A
        l6[...] = b
        u6[...] = b
        kA[...] = A
        kAT[...] = A
        klo[...] = b
        khi[...] = b
        ext = self._ext
        if self._osqp is None:
            self._setup()
            ext = self._ext
        elif ext is not None:
            ext.update_data_vec(None, self._l, self._u)
            ext.update_data_mat(None, None, self._Ax, None)
        else:
            self._osqp.update(Ax=self._Ax, l=self._l, u=self._u)
        if ext is not None:
            ext.solve()
            info, sol = ext.info, ext.solution
        else:
            sol = self._osqp.solve(raise_error=False)
            info = sol.info
        self.last_run_time = info.run_time
        sv = info.status_val
        iters = info.iter
        S = self._S
        if sv == S.OSQP_SOLVED or sv == S.OSQP_SOLVED_INACCURATE:
            return Attempt(Outcome.SOLVED, sol.x, sol.y, iters, None, "", self._kkt)
        if sv == S.OSQP_PRIMAL_INFEASIBLE or sv == S.OSQP_PRIMAL_INFEASIBLE_INACCURATE:
            cert = np.asarray(sol.prim_inf_cert, dtype=float)
            self.reset()  # an infeasible solve leaves poor iterates for the next warm start
            return Attempt(Outcome.INFEASIBLE, iterations=iters, direction=-cert[:6])
        if sv == S.OSQP_MAX_ITER_REACHED:
            return Attempt(Outcome.MAX_ITER, np.asarray(sol.x, dtype=float), None, iters)
        self.reset()
        return Attempt(Outcome.ERROR, iterations=iters)


def check_setting(key: str, value) -> None:
    """Raise :class:`~wdpss_opt.errors.SolverError` naming ``osqp_settings.<key>`` when OSQP
    rejects the setting (unknown name, wrong type, invalid value), probed on a 1-variable QP."""
    import scipy.sparse as sp

    default = DEFAULT_SETTINGS.get(key)
    if isinstance(value, float) and not math.isfinite(value):
        raise SolverError(f"osqp_settings.{key} = {value!r}: must be finite")
    if isinstance(value, bool) and default is not None and not isinstance(default, bool):
        raise SolverError(f"osqp_settings.{key} = {value!r}: a number is needed, not a bool")
    try:
        probe = new_osqp()
        probe.setup(
            sp.csc_matrix([[1.0]]), np.zeros(1), sp.csc_matrix([[1.0]]), -np.ones(1), np.ones(1),
            **{"verbose": False, key: value},
        )  # fmt: skip
    except Exception as exc:  # noqa: BLE001 - OSQP raises OSQPException, TypeError, ValueError
        text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        if text.isdigit():  # OSQP's settings-validation error code
            text = "invalid value"
        raise SolverError(f"osqp_settings.{key} = {value!r}: OSQP rejects it ({text})") from None
