"""The generated PD step (one QR of J for the pseudo-inverse and the null space, the dynamics
solved by Cholesky in C) against the Python PaperPD computation, on many random states.

The reference is what :class:`wdpss_opt.control.PaperPD` computes each period:
``paper_pd_function`` (tau0, t_pred, J^T), an SVD null-space basis and ``min_norm_nullspace``.
"""

from __future__ import annotations

import numpy as np
import pytest

from wdpss_opt.codegen import build, generate, run_binary
from wdpss_opt.codegen.pd import DEFAULT_KP, DEFAULT_KV
from wdpss_opt.control import min_norm_nullspace, paper_pd_function

OK, INFEASIBLE = 0, 1
REL = 1e-9


@pytest.fixture(scope="module")
def pd_eval(tmp_path_factory, robot):
    folder = tmp_path_factory.mktemp("codegen_pd_fast") / "wdpss8"
    generate(robot, folder)
    log = build(folder, ("wdpss_eval",))
    assert log.warnings == []
    return folder / "wdpss_eval"


def _states(robot, n, seed):
    """X (+/-0.1 m, +/-40 deg), small errors and rates; loads: none, random, or pulling the model
    down hard (100 to 300 N: some wires then reach their upper limit, a few states none fits)."""
    rng = np.random.default_rng(seed)
    X = robot.home + np.hstack(
        [rng.uniform(-0.1, 0.1, (n, 3)), np.deg2rad(rng.uniform(-40, 40, (n, 3)))]
    )
    X_ref = X + np.hstack([rng.normal(0, 0.01, (n, 3)), rng.normal(0, 0.02, (n, 3))])
    X_ref[::7, 5] += 2 * np.pi  # the law wraps angle errors
    Xd, Xd_ref = rng.normal(0, 0.1, (n, 6)), rng.normal(0, 0.1, (n, 6))
    w_load = np.hstack([rng.normal(0, 2.0, (n, 3)), rng.normal(0, 0.5, (n, 3))])
    w_load[::3] = 0.0
    w_load[1::5, 2] -= rng.uniform(100.0, 300.0, len(w_load[1::5]))
    return np.hstack([X, Xd, X_ref, Xd_ref, w_load])


def _python(robot, data):
    """tau, tau0, t_pred, feasible per state, the PaperPD way."""
    n = len(data)
    f = paper_pd_function(robot, DEFAULT_KP, DEFAULT_KV, with_load=True).map(n)
    tau0, t_pred, JT = (np.array(r) for r in f(*[data[:, 6 * i : 6 * i + 6].T for i in range(5)]))
    lo, hi = robot.tension_min, robot.tension_max
    taus, ok = [], []
    for k in range(n):
        N = np.linalg.svd(JT[:, 8 * k : 8 * k + 8])[2][6:].T
        v, feasible = min_norm_nullspace(N, lo - t_pred[:, k], hi - t_pred[:, k])
        taus.append(tau0[:, k] + v)
        ok.append(feasible)
    return np.array(taus), tau0.T, t_pred.T, np.array(ok)


def _close(c, p, rel):
    scale = np.abs(p).max(axis=1)
    err = np.abs(c - p).max(axis=1)
    assert np.all(err <= rel * scale), f"worst relative error {np.max(err / scale):.3g}"


def test_pd_step_matches_paper_pd_on_random_states(robot, pd_eval):
    data = _states(robot, 1500, 20261216)
    out, _ = run_binary(pd_eval, "pd_step", data, 24)
    tau, tau0, t_pred, ok = _python(robot, data)
    np.testing.assert_array_equal(out[:, 0], np.where(ok, OK, INFEASIBLE))
    assert ok.mean() > 0.95, ok.mean()
    out, data, tau, tau0, t_pred = out[ok], data[ok], tau[ok], tau0[ok], t_pred[ok]
    _close(out[:, 9:17], tau0, REL)
    _close(out[:, 17:25], t_pred, REL)
    _close(out[:, 1:9], tau, REL)
    lo, hi = robot.tension_min, robot.tension_max
    t_new = out[:, 1:9] - out[:, 9:17] + out[:, 17:25]  # predicted tensions with v
    assert np.all(t_new >= lo - 1e-9) and np.all(t_new <= hi + 1e-9)
    # limits bind (the pseudo-inverse alone leaves wires slack) and v puts them on their limits
    binding = np.any((t_pred < lo) | (t_pred > hi), axis=1)
    assert binding.mean() > 0.5
    on_limit = np.isclose(t_new, lo, rtol=0, atol=1e-9) | np.isclose(t_new, hi, rtol=0, atol=1e-9)
    assert on_limit[binding].any(axis=1).all()


def test_pd_step_reports_infeasible_as_python_does(robot, pd_eval):
    data = _states(robot, 20, 7)
    data[:, 24:30] = 0.0
    data[:10, 24] = 3000.0  # a sideways load no tension set within the limits can hold
    out, _ = run_binary(pd_eval, "pd_step", data, 24)
    tau, tau0, t_pred, ok = _python(robot, data)
    np.testing.assert_array_equal(out[:, 0], np.where(ok, OK, INFEASIBLE))
    assert not ok[:10].any() and ok[10:].all()
    _close(out[:, 9:17], tau0, REL)  # the law's part is still reported
    _close(out[:, 17:25], t_pred, REL)
    _close(out[10:, 1:9], tau[10:], REL)
