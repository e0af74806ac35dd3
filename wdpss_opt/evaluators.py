"""Fast numpy evaluation of ``casadi.Function``s through CasADi's zero-copy buffers.

Two objects, both *owned by one thread* (they hold preallocated memory that CasADi writes into):

* :class:`FastFunction`: one Function, fixed dense inputs and outputs (~0.3 us overhead per
  call). Controllers and the plant create their own in their set-up.
* :class:`Workspace`: the evaluation buffers behind :meth:`wdpss_opt.model.Robot.call`, one per
  (function, batch size), created on first use. ``Robot`` keeps one per thread; a caller may
  create its own (Pinocchio's ``Model`` / ``Data`` split: the ``Robot`` is constant and shared,
  a workspace is per thread).

Using either from a thread other than the one that created it raises
:class:`~wdpss_opt.errors.SharedStateError` instead of returning another caller's numbers.
"""

from __future__ import annotations

import threading

import casadi as ca
import numpy as np

from .errors import InputError, SharedStateError

__all__ = ["FastFunction", "Workspace"]


class _Owned:
    """Records the creating thread; :meth:`_check_thread` raises when called from another."""

    def __init__(self) -> None:
        self._owner = threading.get_ident()

    def _check_thread(self, what: str) -> None:
        if threading.get_ident() != self._owner:
            raise SharedStateError(
                f"{what} belongs to the thread that created it and must not be shared between "
                "threads: create one per thread"
            )


class FastFunction(_Owned):
    """Call a ``casadi.Function`` through its zero-copy buffer API (~0.3 us overhead per call).

    Inputs are copied into preallocated numpy arrays; outputs are views of preallocated arrays
    (column-major flattening for matrices): copy them if they must outlive the next call.
    Every input and output must be dense. One thread only (raises
    :class:`~wdpss_opt.errors.SharedStateError` otherwise).
    """

    def __init__(self, fn: ca.Function) -> None:
        super().__init__()
        self.fn = fn
        self._buf, self._trigger = fn.buffer()
        self.ins = [np.zeros(fn.nnz_in(i)) for i in range(fn.n_in())]
        self.outs = [np.zeros(fn.nnz_out(i)) for i in range(fn.n_out())]
        for i in range(fn.n_in()):
            if not fn.sparsity_in(i).is_dense():
                raise InputError(f"FastFunction({fn.name()}): input {i} is not dense")
            self._buf.set_arg(i, memoryview(self.ins[i]))
        for i in range(fn.n_out()):
            if not fn.sparsity_out(i).is_dense():
                raise InputError(f"FastFunction({fn.name()}): output {i} is not dense")
            self._buf.set_res(i, memoryview(self.outs[i]))

    def __call__(self, *args) -> list[np.ndarray]:
        if threading.get_ident() != self._owner:
            self._check_thread(f"FastFunction({self.fn.name()})")
        for dst, a in zip(self.ins, args, strict=True):
            dst[:] = np.ravel(a, order="F") if np.ndim(a) > 1 else a
        self._trigger()
        return self.outs


class Workspace(_Owned):
    """Evaluation buffers for the Functions of one robot, for one thread.

    ``buffer(fn, key)`` returns ``(buffer, trigger)`` of ``fn.buffer()``, created once per key.
    :meth:`wdpss_opt.model.Robot.call` binds fresh numpy arrays to the buffer on every call,
    so the memory CasADi writes into is always the caller's own.
    """

    def __init__(self) -> None:
        super().__init__()
        self._buffers: dict[object, tuple] = {}

    def buffer(self, fn: ca.Function, key: object) -> tuple:
        self._check_thread("Workspace")
        entry = self._buffers.get(key)
        if entry is None:
            entry = self._buffers[key] = fn.buffer()
        return entry
