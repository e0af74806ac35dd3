"""Threads sharing one robot: every result equals a serial run of the same inputs, bit for bit.

Four threads (more than the cores here) start together at a barrier and each run hundreds of
poses through one shared ``Robot``; the reference runs the same per-thread inputs one after the
other, each in a fresh thread, so per-thread state (cached solvers and their warm starts) has
the same history in both runs. Before this test's fixes the shared evaluation buffers of the
tension module gave wrong tensions reported as solved (``distribute``: 24 of 800 poses) and
crashed the process with heap corruption (``distribute_many``).
"""

from __future__ import annotations

import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
from conftest import PAPER

from wdpss_opt import tension as T
from wdpss_opt.errors import SharedStateError
from wdpss_opt.evaluators import FastFunction
from wdpss_opt.model import Robot

THREADS = 4


@pytest.fixture(scope="module")
def shared() -> Robot:
    """A fresh robot, so the threads also race to build what is derived from it."""
    return Robot.from_file(PAPER)


def _poses(robot, seed: int, n: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    P = np.tile(robot.home, (n, 1))
    P[:, :3] += rng.uniform(-0.05, 0.05, (n, 3))
    P[:, 3:] += np.deg2rad(rng.uniform(-40.0, 40.0, (n, 3)))
    return P


def _wrenches(seed: int, n: int) -> np.ndarray:
    return np.random.default_rng(100 + seed).normal(0.0, 10.0, (n, 6))


def _overlapped(work, seeds):
    """``work(seed)`` for every seed, all in threads started together."""
    barrier = threading.Barrier(len(seeds))

    def run(seed):
        barrier.wait()
        return work(seed)

    with ThreadPoolExecutor(len(seeds)) as ex:
        return list(ex.map(run, seeds))


def _serial(work, seeds):
    """``work(seed)`` one seed after the other, each in a fresh thread (fresh thread state)."""
    out = []
    for s in seeds:
        with ThreadPoolExecutor(1) as ex:
            out.append(ex.submit(work, s).result())
    return out


def _same(par, ser):
    for a, b in zip(par, ser, strict=True):
        if isinstance(a, tuple):
            _same(a, b)
        else:
            np.testing.assert_array_equal(a, b)


def _check(work, seeds=tuple(range(THREADS))):
    par = _overlapped(work, list(seeds))
    ser = _serial(work, list(seeds))
    _same(par, ser)
    return par


def test_distribute_one_call_per_pose(shared):
    def work(seed):
        P, w = _poses(shared, seed, 200), _wrenches(seed, 200)
        rs = [T.distribute(shared, P[k], w[k]) for k in range(len(P))]
        return (
            np.array([r.tensions for r in rs]),
            np.array([r.status.value for r in rs]),
            np.array([r.margin for r in rs]),
        )

    par = _check(work)
    # and the answers are the optima: the exact polygon method agrees
    for seed, (t, st, _) in enumerate(par):
        ref = T.distribute_many(
            shared, _poses(shared, seed, 200), _wrenches(seed, 200), solver="polygon"
        )
        np.testing.assert_array_equal(st, ref.status)
        assert ref.ok.sum() >= 150
        assert np.abs(t[ref.ok] - ref.tensions[ref.ok]).max() <= 1e-8


@pytest.mark.parametrize("solver", ["polygon", "osqp"])
def test_distribute_many(shared, solver):
    sizes = {"polygon": (7, 25, 40), "osqp": (10, 25)}[solver]  # maps of several sizes

    def work(seed):
        P, w = _poses(shared, seed, 300), _wrenches(seed, 300)
        out, k, i = [], 0, 0
        while k < len(P):
            m = sizes[i % len(sizes)]
            b = T.distribute_many(shared, P[k : k + m], w[k : k + m], solver=solver)
            out.append(np.column_stack([b.tensions, b.margin, b.ok]))
            k, i = k + m, i + 1
        return np.vstack(out)

    par = _check(work)
    assert sum(int(p[:, -1].sum()) for p in par) >= 0.75 * THREADS * 300


def test_a_tension_solver_per_thread(shared):
    def work(seed):
        s = T.TensionSolver(shared)
        P, w = _poses(shared, seed, 250), _wrenches(seed, 250)
        return np.array([s.solve(P[k], w[k]).tensions for k in range(len(P))])

    _check(work)


def test_lengths_and_forward_dynamics(shared):
    n = shared.n_wires

    def work(seed):
        P = _poses(shared, seed, 300)
        rng = np.random.default_rng(200 + seed)
        Xd = rng.normal(0.0, 0.2, (300, 6))
        tau = rng.uniform(20.0, 150.0, (300, n))
        single = np.array([shared.lengths(X) for X in P])
        batched = [shared.lengths(P[k : k + 30]) for k in range(0, 300, 30)]
        fd = np.array([shared.forward_dynamics(P[k], Xd[k], tau[k]) for k in range(300)])
        fd_b = shared.forward_dynamics(P, Xd, tau)
        return single, np.vstack(batched), fd, fd_b

    par = _check(work)
    for single, batched, fd, fd_b in par:  # single and batched evaluations agree
        np.testing.assert_allclose(single, batched, rtol=0, atol=1e-12)
        np.testing.assert_allclose(fd, fd_b, rtol=0, atol=1e-9)


def test_one_thread_objects_raise_elsewhere(shared):
    ts = T.TensionSolver(shared)
    ff = FastFunction(shared.functions["lengths"])
    pd = T.problem.pose_evaluator(shared)
    X = shared.home
    expect = ts.solve(X).tensions
    calls = {
        "TensionSolver.solve": lambda: ts.solve(X),
        "TensionSolver.reset": ts.reset,
        "TensionSolver.required_wrench": lambda: ts.required_wrench(X),
        "FastFunction": lambda: ff(X),
        "PoseData": lambda: pd.one(X),
    }
    errors = {}

    def other():
        for name, fn in calls.items():
            try:
                fn()
            except SharedStateError as exc:
                errors[name] = str(exc)

    th = threading.Thread(target=other)
    th.start()
    th.join()
    assert set(errors) == set(calls), errors
    assert all("thread" in m for m in errors.values())
    # the owner still works, and the failed calls changed nothing
    np.testing.assert_allclose(ts.solve(X).tensions, expect, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(ff(X)[0], shared.lengths(X))
