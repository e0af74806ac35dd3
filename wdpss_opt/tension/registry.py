"""Backends by name: :data:`BACKENDS`, :func:`backend_names`, :func:`make_backend`,
:func:`default_solver`.

``"osqp"`` and ``"polygon"`` are this package's own backends; every other installed qpsolvers
solver (``"quadprog"``, ``"daqp"``, ``"proxqp"``, ``"clarabel"``, ...) is reached by its
qpsolvers name through :class:`~.qpsolvers_backend.QpsolversBackend`. An unknown name raises
:class:`UnknownSolverError` at once, listing the valid names. The table is a constant; nothing
here is registered or cached at run time.
"""

from __future__ import annotations

from types import MappingProxyType

from ..errors import InputError, UnknownSolverError
from .backend import Backend
from .osqp_backend import OsqpBackend
from .polygon import PolygonBackend
from .problem import Spec
from .qpsolvers_backend import QpsolversBackend

BACKENDS = MappingProxyType({"osqp": OsqpBackend, "polygon": PolygonBackend})
"""This package's own backends, name -> class (read-only)."""


def backend_names() -> list[str]:
    """Every valid ``solver=`` name: ``osqp``, ``polygon``, then the installed qpsolvers ones."""
    import qpsolvers

    return list(BACKENDS) + [s for s in qpsolvers.available_solvers if s not in BACKENDS]


def check_solver(name: str) -> str:
    """``name`` if it is a valid solver name, else :class:`UnknownSolverError`."""
    if isinstance(name, str) and name in BACKENDS:
        return name
    valid = backend_names()
    if not isinstance(name, str) or name not in valid:
        raise UnknownSolverError(name, valid)
    return name


def backend_class(name: str) -> type[Backend]:
    """The class that implements solver ``name`` (:class:`UnknownSolverError` if none)."""
    return BACKENDS.get(check_solver(name), QpsolversBackend)


def make_backend(name: str, spec: Spec, **options) -> Backend:
    """A new backend ``name`` for ``spec``. ``options`` are the backend's own keyword options
    (see its ``options``; e.g. OSQP's ``warm_start``, ``settings``, ``fast_path``); an option
    the backend does not take raises :class:`~wdpss_opt.errors.InputError` listing those it
    takes."""
    cls = backend_class(name)
    bad = sorted(set(options) - cls.options)
    if bad:
        takes = ", ".join(sorted(cls.options)) or "none"
        raise InputError(f"solver {name!r}: unknown option(s) {', '.join(bad)} (takes: {takes})")
    if cls is QpsolversBackend:
        return QpsolversBackend(spec, name)
    return cls(spec, **options)


def default_solver(robot) -> str:
    """The backend for batches of poses on ``robot``: ``"polygon"`` (exact, vectorised) for
    8 wires (redundancy 2), ``"osqp"`` otherwise."""
    return "polygon" if robot.n_wires == 8 else "osqp"
