"""Time limits and progress of planner solves: one CasADi iteration callback per built solver.

IPOPT calls :class:`Monitor` once per iteration (CasADi's ``iteration_callback``) with the
iterate (x, f, g and the multipliers). The monitor does two things, for the run the calling
thread registered with :meth:`Monitor.watch`:

* stops the solve (a nonzero return: IPOPT's ``User_Requested_Stop``) once the deadline of the
  whole ``plan()`` (build + checks + solve) has passed; IPOPT's own ``max_wall_time`` is set to
  the same limit, counted from the solve's start;
* hands an :class:`Iterate` to the ``progress`` hook, if any. Its infeasibilities are computed
  only when read (the dual one costs one Jacobian evaluation), so a hook that draws a line a few
  times a second costs nothing measurable.

Nothing is scraped from IPOPT's output. fatrop (CasADi 3.8) calls no iteration callback and has
no time option: there the limit is checked before and after its solve only.
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Callable
from typing import TextIO

import casadi as ca
import numpy as np

#: Statuses of a solve stopped by the time limit (IPOPT's own, or this module's callback).
TIMEOUT_STATUSES = ("Maximum_WallTime_Exceeded", "Maximum_CpuTime_Exceeded", "User_Requested_Stop")


class Iterate:
    """One solver iteration as the ``progress`` hook sees it.

    ``iteration`` (0 = the starting point), ``objective``, ``elapsed`` (s since the plan
    started), ``limit`` (s); ``inf_pr`` the largest bound or constraint violation (unscaled,
    the units of the rows: N, m/s, rad) and ``inf_du`` the max-norm of the Lagrangian's gradient
    (unscaled), both computed on first access.
    """

    __slots__ = ("iteration", "objective", "elapsed", "limit", "_arg", "_run", "_pr", "_du")

    def __init__(self, iteration: int, elapsed: float, arg: list, run: _Run) -> None:
        self.iteration, self.elapsed, self.limit = iteration, elapsed, run.limit
        self.objective = float(arg[1])
        self._arg, self._run, self._pr, self._du = arg, run, None, None

    @property
    def inf_pr(self) -> float:
        if self._pr is None:
            self._pr = self._run.primal(self._arg)
        return self._pr

    @property
    def inf_du(self) -> float:
        if self._du is None:
            self._du = self._run.dual(self._arg)
        return self._du


class _Run:
    """What one solve's iterations go to: its deadline, hook, bounds and the last iterate."""

    def __init__(self, deadline, limit, started, hook, data, nlp) -> None:
        self.deadline, self.limit, self.started, self.hook = deadline, limit, started, hook
        self.data, self.nlp = data, nlp
        self.iterations, self.last, self.stopped = -1, None, False

    def step(self, arg: list) -> int:
        self.iterations += 1
        self.last = arg
        now = time.perf_counter()
        if self.hook is not None:
            self.hook(Iterate(self.iterations, now - self.started, arg, self))
        if now > self.deadline:
            self.stopped = True
            return 1
        return 0

    def primal(self, arg: list) -> float:
        d = self.data
        x, g = np.asarray(arg[0]).ravel(), np.asarray(arg[2]).ravel()
        vx = np.maximum(d["lbx"] - x, x - d["ubx"]).max(initial=0.0)
        vg = np.maximum(d["lbg"] - g, g - d["ubg"]).max(initial=0.0)
        return float(max(vx, vg, 0.0))

    def dual(self, arg: list) -> float:
        x, lam_x, lam_g = arg[0], arg[3], arg[4]
        p = self.data["p"]
        grad = self.nlp.grad_f(x, p)[1]
        J = self.nlp.jac_g(x, p)[1]
        r = grad + ca.mtimes(J.T, lam_g) + lam_x
        return float(np.abs(np.asarray(r)).max(initial=0.0))


class Monitor(ca.Callback):
    """CasADi iteration callback of one built solver; the calling thread's run gets the calls."""

    def __init__(self, nx: int, ng: int) -> None:
        ca.Callback.__init__(self)
        self.nx, self.ng = nx, ng
        self._local = threading.local()
        self.construct("plan_monitor", {})

    def get_n_in(self) -> int:
        return ca.nlpsol_n_out()

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return ca.nlpsol_out(i)

    def get_name_out(self, i: int) -> str:
        return "stop"

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        name = ca.nlpsol_out(i)
        if name == "f":
            return ca.Sparsity.scalar()
        if name in ("x", "lam_x"):
            return ca.Sparsity.dense(self.nx)
        if name in ("g", "lam_g"):
            return ca.Sparsity.dense(self.ng)
        return ca.Sparsity(0, 0)

    def eval(self, arg):
        run = getattr(self._local, "run", None)
        return [0 if run is None else run.step(arg)]

    def watch(self, deadline: float, limit: float, started: float, hook, data: dict, nlp) -> _Run:
        """Register the calling thread's next solve; :meth:`done` unregisters it."""
        run = _Run(deadline, limit, started, hook, data, nlp)
        self._local.run = run
        return run

    def done(self) -> None:
        self._local.run = None


class StderrProgress:
    """A ``progress`` hook drawing one tqdm-like line on a terminal once a solve has run longer
    than ``after`` s, redrawn at most every ``every`` s; :meth:`close` ends the line."""

    def __init__(self, stream: TextIO | None = None, after: float = 2.0, every: float = 1.0):
        self.stream = stream or sys.stderr
        self.after, self.every = after, every
        self._shown, self._next = False, 0.0

    def __call__(self, it: Iterate) -> None:
        if it.elapsed < self.after or it.elapsed < self._next:
            return
        self._next = it.elapsed + self.every
        self._shown = True
        self.stream.write("\r" + line(it) + "\033[K")
        self.stream.flush()

    def close(self) -> None:
        if self._shown:
            self.stream.write("\n")
            self.stream.flush()
            self._shown = False


def line(it: Iterate) -> str:
    """``solving: iteration 57, objective 1.234e-02, primal inf 3.1e-04, dual inf 2.2e-01,
    4.1 s of 120 s``."""
    return (
        f"  solving: iteration {it.iteration}, objective {it.objective:.4g}, primal inf "
        f"{it.inf_pr:.2g}, dual inf {it.inf_du:.2g}, {it.elapsed:.1f} s of {it.limit:g} s"
    )


Hook = Callable[[Iterate], None]
