"""Tension distribution: the best wire tensions that hold a pose, with proven feasibility.

Problem (one pose ``X``, structure matrix ``A = A(X)`` of shape (6, n)):

    minimise   1/2 (t - t_ref)^T W (t - t_ref)
    subject to A t + w_grav(X) + w_ext = 0,   t_min <= t <= t_max

``w_grav`` is the gravity wrench of the model (centre-of-mass offset included, moment about the
reference point, fixed frame); ``include_gravity=False`` drops it so that callers can balance an
arbitrary total wrench. The wires must produce ``b = -(w_grav + w_ext)``. Defaults: ``t_ref`` the
middle of the limits, ``W = I``; ``W`` may be any symmetric positive definite (n, n) matrix, or
(n,) positive diagonal weights.

Solvers (``solver=``), one backend each (:mod:`.registry`: :data:`BACKENDS`,
:func:`backend_names`; every backend implements :class:`~.backend.Backend` and reports an
:class:`~.backend.Attempt`; an unknown name raises :class:`UnknownSolverError` listing the valid
ones):

* ``"osqp"`` (:mod:`.osqp_backend`): OSQP set up once per :class:`TensionSolver` with a fixed
  sparsity pattern (explicit zeros kept), updated and warm-started per pose, polished.
* ``"polygon"`` (:mod:`.polygon`): exact method for redundancy 2 (n = 8, rank A = 6), the limits
  as a convex polygon in the 2-D null space of A; vectorised over poses. Ground truth in tests
  and the fast batch path.
* any qpsolvers backend by name (:mod:`.qpsolvers_backend`: ``"quadprog"``, ``"daqp"``,
  ``"proxqp"``, ``"clarabel"``, ...).

:func:`default_solver` is the choice for batches: ``"polygon"`` for 8 wires, else ``"osqp"``.

Threads: a robot may be shared; :func:`distribute`, :func:`distribute_many` and
:func:`pose_data` use the calling thread's solvers and buffers (kept by the robot per thread).
A :class:`TensionSolver` belongs to the thread that created it and raises
:class:`~wdpss_opt.errors.SharedStateError` elsewhere.

Every answer is verified (:mod:`.check`) before it is reported: ``"solved"`` means every tension
lies within its limits exactly, the wrench residual is <= :data:`RESIDUAL_TOL` (1e-8 N, N m;
for limits above 1e5 N, 1e-13 of the largest: ``Spec.res_tol``) and the KKT conditions hold
(from the solver's multipliers, or by an exact active-set solve). The backends solve in tensions
relative to the limits' range (``Spec.scaled``, a power-of-two unit: 1 N for the paper's limits).

Infeasible poses (:mod:`.infeasible`): the status is ``"infeasible"``; ``tensions`` then meet the
wrench exactly with the smallest uniform violation of the limits (a linear programme) and
``margin`` is negative: the amount (N) by which the limits would have to widen. When no tension
set, even outside the limits, produces the wrench (A loses rank and the wrench is outside its
range) ``tensions`` are the bounded least-squares tensions and ``margin`` is ``-inf``.
``message`` names the wrench direction ``d`` the wires cannot produce (a Farkas certificate:
``d . b`` exceeds the maximum of ``d . A t`` over the limits), from OSQP's primal infeasibility
certificate for ``"osqp"`` and from the bounded least-squares residual otherwise. ``margin`` is
never NaN.

Modules: :mod:`.result` (result types), :mod:`.problem` (options, input checks, A and gravity
per pose), :mod:`.check`, :mod:`.infeasible`, :mod:`.backend` (the backend interface), the
backends, :mod:`.registry` (names), :mod:`.api` (entry points).
"""

from .api import TensionSolver, cached_solver, distribute, distribute_many
from .backend import Attempt, Backend, Outcome
from .problem import Spec, make_spec, pose_data
from .registry import BACKENDS, UnknownSolverError, backend_names, default_solver
from .result import RESIDUAL_TOL, Status, TensionBatch, TensionResult

__all__ = [
    "BACKENDS",
    "RESIDUAL_TOL",
    "Attempt",
    "Backend",
    "Outcome",
    "Spec",
    "Status",
    "TensionBatch",
    "TensionResult",
    "TensionSolver",
    "UnknownSolverError",
    "backend_names",
    "cached_solver",
    "default_solver",
    "distribute",
    "distribute_many",
    "make_spec",
    "pose_data",
]
