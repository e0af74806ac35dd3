"""The :class:`Robot`: a geometry, its CasADi model built once, and numpy wrappers.

State rules (``docs/architecture.md``): the ``Robot`` is constant after construction and may be
shared between threads. What is derived from it (mapped Functions, the twist-form model,
per-interval kernels, topologies) lives in its own store, built once under a lock
(:meth:`Robot.derived`); evaluation buffers live in per-thread
:class:`~wdpss_opt.evaluators.Workspace` objects (:meth:`Robot.workspace`), never shared.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import casadi as ca
import numpy as np

from ..errors import InputError
from ..evaluators import Workspace
from ..geometry import Geometry
from .arrays import nonfinite_error, real_array
from .expressions import build_functions
from .kinematics import NUMPY_BATCH_MIN, lengths_and_structure_np
from .stiffness import build_stiffness_function
from .twist import TwistModel

T = TypeVar("T")

MAX_INPUT = 1e150
"""Largest magnitude of an input of :meth:`Robot.call` (m, rad, s, N): squares of larger
numbers overflow (a length of ``inf``, a unit vector of zeros), so they are refused."""


class _Functions(dict):
    """The model's named Functions; the ones in ``lazy`` are built on first use, under the
    robot's lock (most runs never need them, and building costs tens of ms)."""

    def __init__(self, built: dict[str, ca.Function], lazy: dict[str, Callable], lock) -> None:
        super().__init__(built)
        self._lazy, self._lock = lazy, lock

    def __missing__(self, name: str) -> ca.Function:
        if name not in self._lazy:
            raise KeyError(name)
        with self._lock:
            if not dict.__contains__(self, name):
                dict.__setitem__(self, name, self._lazy[name]())
            return dict.__getitem__(self, name)

    # the lazy names count as present: iterating, ``in``, ``get``, keys/values/items see them
    def _names(self) -> list[str]:
        return list(dict.keys(self)) + [k for k in self._lazy if not dict.__contains__(self, k)]

    def __contains__(self, name: object) -> bool:
        return dict.__contains__(self, name) or name in self._lazy

    def __iter__(self):
        return iter(self._names())

    def __len__(self) -> int:
        return len(self._names())

    def get(self, name: str, default=None):
        return self[name] if name in self else default

    def keys(self):
        return self._names()

    def values(self):
        return [self[k] for k in self._names()]

    def items(self):
        return [(k, self[k]) for k in self._names()]


_NUMPY_FORMS = {  # Functions of X alone that robot.call batches with lengths_and_structure_np
    "lengths": (("lengths", None),),
    "structure_matrix": (("A", slice(None)),),
    "lengths_and_structure": (("lengths", None), ("A", slice(None))),
    "unit_vectors": (("A", slice(0, 3)),),
    "joints": (("joints", slice(None)),),
}


def _as_batch(name: str, x, width: int) -> tuple[np.ndarray, bool]:
    a = real_array(name, x)
    if a.ndim == 1 and a.shape[0] == width:
        return a[None, :], False
    if a.ndim == 2 and a.shape[1] == width:
        return a, True
    raise InputError(f"{name}: expected shape ({width},) or (N, {width}), got {a.shape}")


@dataclass(eq=False)
class Robot:
    """A rig: its geometry and the CasADi functions of its model (built once, reused).

    Numpy wrappers accept one pose ``(6,)`` or many ``(N, 6)``; many poses go through a
    ``Function.map(N)`` built once per N, except lengths, joints, unit vectors and structure
    matrices of at least :data:`~wdpss_opt.model.kinematics.NUMPY_BATCH_MIN` poses, which the
    batched numpy kernel :func:`~wdpss_opt.model.kinematics.lengths_and_structure_np`
    evaluates (the same operations, tested equal to the Functions to 1e-14). Vector outputs
    come back as ``(k,)`` or ``(N, k)``, matrix outputs as ``(r, c)`` or ``(N, r, c)`` (batched
    outputs may be views of arrays stored in another order). Safe to share between threads:
    every thread evaluates through its own :class:`~wdpss_opt.evaluators.Workspace`.
    """

    geometry: Geometry
    functions: dict[str, ca.Function] = field(init=False, repr=False)
    _store: dict[Any, Any] = field(init=False, repr=False)
    _lock: Any = field(init=False, repr=False)
    _local: Any = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self._store = {}
        self._lock = threading.RLock()
        g = self.geometry
        self.functions = _Functions(
            build_functions(g), {"stiffness": lambda: build_stiffness_function(g)}, self._lock
        )
        self._local = threading.local()

    def __reduce__(self):  # pickles as its geometry (locks and buffers are rebuilt)
        return (type(self), (self.geometry,))

    @classmethod
    def from_file(cls, path: str | Path) -> Robot:
        return cls(Geometry.from_file(path))

    # ------------------------------------------------------------------ derived state
    def derived(self, key: Any, build: Callable[[], T]) -> T:
        """``build()`` once per ``key`` for this robot, then the stored object.

        For immutable things derived from the geometry (CasADi Functions and dicts of them,
        topologies): built under the robot's lock, so threads never build twice or see half a
        build. Mutable per-caller state does not belong here: see :meth:`per_thread`.
        """
        try:
            return self._store[key]
        except KeyError:
            pass
        with self._lock:
            if key not in self._store:
                self._store[key] = build()
            return self._store[key]

    def per_thread(self, key: Any, build: Callable[[], T]) -> T:
        """``build()`` once per ``key`` and calling thread (mutable state: solvers, buffers)."""
        store = self._local.__dict__.setdefault("store", {})
        if key not in store:
            store[key] = build()
        return store[key]

    def workspace(self) -> Workspace:
        """The calling thread's evaluation buffers for :meth:`call`."""
        return self.per_thread("workspace", Workspace)

    @property
    def twist(self) -> TwistModel:
        """The singularity-free twist-form model (:mod:`wdpss_opt.model.twist`), built once."""
        return self.derived("twist", lambda: TwistModel(self.geometry))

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
        """``functions[name].map(n)``, built once per (name, n)."""
        return self.derived(("map", name, n), lambda: self.functions[name].map(n, "serial"))

    def _spec(self, name: str) -> tuple[list[int], list[str], list[tuple[int, int]]]:
        """Input widths, input names and output shapes of ``functions[name]``."""

        def build():
            f = self.functions[name]
            return (
                [f.size1_in(i) for i in range(f.n_in())],
                [f.name_in(i) for i in range(f.n_in())],
                [(f.size1_out(k), f.size2_out(k)) for k in range(f.n_out())],
            )

        return self.derived(("spec", name), build)

    def call(self, name: str, *args, workspace: Workspace | None = None) -> tuple[np.ndarray, ...]:
        """Evaluate ``functions[name]`` on numpy arguments, batched when any is 2-D.

        Single arguments are broadcast over a batch; a batch of 0 gives empty outputs. Inputs
        must be real, finite and at most :data:`MAX_INPUT` in magnitude, and the outputs
        finite: a wire of length zero at the pose (its direction undefined) or a result that
        overflows raises :class:`~wdpss_opt.errors.InputError` (naming the wire). Returns a
        tuple of numpy outputs: vectors as ``(k,)`` or ``(N, k)``, matrices as ``(r, c)`` or
        ``(N, r, c)``. Evaluation goes through CasADi's zero-copy buffer interface (numpy
        memory in and out), with the calling thread's workspace unless one is given; batches
        of at least :data:`~wdpss_opt.model.kinematics.NUMPY_BATCH_MIN` poses of ``lengths``,
        ``joints``, ``unit_vectors``, ``structure_matrix`` and ``lengths_and_structure`` go
        through the numpy kernel instead (component-major storage: the outputs are views,
        ``A.transpose(1, 2, 0)`` is C-contiguous).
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
            if not (np.abs(b) <= MAX_INPUT).all():
                if not np.all(np.isfinite(b)):
                    raise InputError(f"{name}: input {in_names[i]} contains NaN or inf")
                raise InputError(
                    f"{name}: input {in_names[i]} has entries above {MAX_INPUT:g} in magnitude "
                    f"(largest {np.abs(b).max():.3g}): their squares overflow"
                )
        batched = bool(sizes)
        N = sizes.pop() if batched else 1
        if N == 0:  # an empty batch: empty outputs (a map over 0 poses does not exist)
            return tuple(
                np.empty((0, rows) if cols == 1 else (0, rows, cols)) for rows, cols in out_shapes
            )
        if batched and N >= NUMPY_BATCH_MIN and name in _NUMPY_FORMS:
            return self._call_numpy(name, batches[0][0])
        ws = self.workspace() if workspace is None else workspace
        fn = self.mapped(name, N) if batched else self.functions[name]
        buf, trigger = ws.buffer(fn, (name, N if batched else None))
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
        for o in outs:
            if not np.isfinite(o).all():
                x = batches[0][0] if in_names and in_names[0] == "X" else None
                raise nonfinite_error(self, name, x)
        result = []
        for o, (rows, cols) in zip(outs, out_shapes, strict=True):
            if cols == 1:
                result.append(o if batched else o[0])
            else:
                block = o.reshape(N, cols, rows).transpose(0, 2, 1)
                result.append(block if batched else np.ascontiguousarray(block[0]))
        return tuple(result)

    def _call_numpy(self, name: str, X: np.ndarray) -> tuple[np.ndarray, ...]:
        """:meth:`call` of ``name`` (a key of ``_NUMPY_FORMS``) for a checked batch X (N, 6)
        through :func:`~wdpss_opt.model.kinematics.lengths_and_structure_np`: outputs as
        :meth:`call` gives them ((N, n), (N, r, n)), views of component-major arrays."""
        forms = _NUMPY_FORMS[name]
        structure = any(f == "A" for f, _ in forms)
        kin = lengths_and_structure_np(
            self.geometry, X, structure=structure, joints=any(f == "joints" for f, _ in forms)
        )
        # Inputs are finite and at most MAX_INPUT (1e150): every d_i^2 sum is below 1e301, so
        # lengths and joints are finite, and A is finite exactly when every length is positive
        # (|u_i| <= 1 then; a zero length, also one whose squares underflow, gives 0 / 0).
        if structure and not float(np.minimum.reduce(kin.lengths, None)) > 0.0:
            raise nonfinite_error(self, name, X)
        return tuple(
            getattr(kin, f).T if rows is None else getattr(kin, f)[rows].transpose(2, 0, 1)
            for f, rows in forms
        )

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

    # ------------------------------------------------------------------ stiffness and modes
    def stiffness(self, X, t0) -> np.ndarray:
        """Stiffness K (6, 6) or (N, 6, 6) with ``dw = -K dxi`` (wires + gravity) at pose(s)
        ``X`` with the winches locked at tensions ``t0`` (N); ``xi = (dp, dtheta)``, fixed
        frame. See :mod:`wdpss_opt.model.stiffness`."""
        from .stiffness import stiffness

        return stiffness(self, X, t0)

    def modes(self, X, t0):
        """Natural frequencies (Hz) and mode shapes of the model on its wires with the winches
        locked at tensions ``t0`` (a :class:`~wdpss_opt.model.stiffness.Modes`)."""
        from .stiffness import modes

        return modes(self, X, t0)

    # ------------------------------------------------------------------ interference
    def clearances(self, X, *, minimum_only: bool = False):
        """Exact clearances at one pose (6,) or many (N, 6): wire-wire, wire-shape, shape-wall
        (m, :class:`~wdpss_opt.model.clearance.Clearances`; conventions in that module).
        ``minimum_only``: only the smallest and its pair, faster (a broad phase)."""
        from .clearance import clearances

        return clearances(self, X, minimum_only=minimum_only)

    def clearance_function(self, rows: tuple[int, ...] | None = None):
        """The smooth CasADi clearances of the primitives (a
        :class:`~wdpss_opt.model.clearance.ClearanceFunction`), built once; ``rows``: only
        those entries of the full function, in that order."""
        from .clearance import build_clearance_function

        full = self.derived(
            ("clearance_function", None), lambda: build_clearance_function(self.geometry)
        )
        if rows is None:
            return full
        return self.derived(("clearance_function", tuple(rows)), lambda: full.select(rows))

    def fk(self, lengths, near=None, **options):
        """Pose from wire lengths; the closed-form branch nearest ``near`` (or numeric).

        See :func:`wdpss_opt.model.kinematics.fk`.
        """
        from .kinematics import fk

        return fk(self, lengths, near=near, **options)

    def fk_all(self, lengths):
        """Every closed-form forward-kinematics branch (:func:`.kinematics.fk_all`)."""
        from .kinematics import fk_all

        return fk_all(self, lengths)
