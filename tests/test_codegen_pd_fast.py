"""The generated PD step (one QR of J for the pseudo-inverse, the mass matrix and the null
space, the dynamics solved by Cholesky in C, the angle errors wrapped in C) against the Python
PaperPD computation, on many random states.

The reference is what :class:`wdpss_opt.control.PaperPD` computes each period:
``paper_pd_function`` (tau0, t_pred, J^T), an SVD null-space basis and ``min_norm_nullspace``;
for the C angle wrap ``pd_wrap``, :func:`wdpss_opt.rotations.wrap_angles_sym` (the law's wrap,
``atan2(sin d, cos d)``) evaluated by CasADi.
"""

from __future__ import annotations

import dataclasses
import shutil
import subprocess

import casadi as ca
import numpy as np
import pytest

from wdpss_opt import Robot
from wdpss_opt.codegen import build, generate, run_binary
from wdpss_opt.codegen.pd import DEFAULT_KP, DEFAULT_KV
from wdpss_opt.control import min_norm_nullspace, paper_pd_function
from wdpss_opt.rotations import wrap_angles_sym

OK, INFEASIBLE = 0, 1
REL = 1e-9


@pytest.fixture(scope="module")
def pd_eval(tmp_path_factory, robot):
    folder = tmp_path_factory.mktemp("codegen_pd_fast") / "wdpss8"
    generate(robot, folder)
    log = build(folder, ("wdpss_eval",))
    assert log.warnings == []
    # the paper rig's winches are equal: the mass matrix comes from the QR (m R^T R)
    assert "#define PD_EQUAL_INERTIA 1" in (folder / "wdpss.c").read_text()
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


# --------------------------------------------------------------------------- the C angle wrap
WRAP_HARNESS = r"""
#include <stdio.h>
#include "wdpss.c" /* pd_wrap is static: compiled into this test program */
int main(void)
{
    double d, r;
    while (fread(&d, sizeof d, 1, stdin) == 1) {
        r = pd_wrap(d);
        fwrite(&r, sizeof r, 1, stdout);
    }
    return 0;
}
"""


@pytest.fixture(scope="module")
def wrap_exe(pd_eval):
    folder = pd_eval.parent
    (folder / "wrap_harness.c").write_text(WRAP_HARNESS)
    exe = folder / "wrap_harness"
    cmd = ["cc", "-std=c99", "-O2", "-Wall", "-Wextra", "-I", str(folder), "-o", str(exe)]
    cmd += [str(folder / "wrap_harness.c"), str(folder / "libwdpss.a"), "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    assert proc.returncode == 0 and "warning" not in proc.stderr, proc.stderr
    return exe


def _c_wrap(exe, d):
    proc = subprocess.run([str(exe)], input=d.tobytes(), capture_output=True, check=True)
    return np.frombuffer(proc.stdout, dtype=np.float64)


def _edge_values():
    """Doubles next to the odd multiples of pi (the jumps of the wrap), to the bounds of the C
    fast paths (|d| = 3, |d - 2 pi k| = 3, |d| = 1e5), and random ones."""
    rng = np.random.default_rng(15)
    out = [0.0, -0.0, 1e-300, -1e-300, 3.0, -3.0, 1e5, -1e5, 1e5 + 1e-9, 1e12, -1e12]
    for m in (1, 3, 5, 7, 101, 100001):
        for sign in (1.0, -1.0):
            c = sign * m * np.pi
            lo, hi = c, c
            for _ in range(4):
                lo, hi = np.nextafter(lo, -np.inf), np.nextafter(hi, np.inf)
                out += [lo, hi]
            out += [c, c + 1e-9, c - 1e-9, c + 0.1, c - 0.1, c + 0.2, c - 0.2]
    for k in (1, 2, 3, 1000):
        for c in (2 * np.pi * k + 3.0, 2 * np.pi * k - 3.0, 3.0, -3.0):
            for s in (1.0, -1.0):
                x = s * c
                out += [x, np.nextafter(x, np.inf), np.nextafter(x, -np.inf)]
    out += (
        list(rng.uniform(-20, 20, 3000))
        + list(rng.uniform(-1e5, 1e5, 1000))
        + list(rng.uniform(-1e7, 1e7, 100))
    )
    return np.array(out)


def test_c_angle_wrap_is_the_python_wrap(wrap_exe):
    d = _edge_values()
    c = _c_wrap(wrap_exe, d)
    x = ca.SX.sym("d")
    py = np.array(ca.Function("wrap", [x], [wrap_angles_sym(x)]).map(len(d))(d)).ravel()
    assert np.all(np.abs(c) <= np.pi)
    # everywhere: the same angle to rounding (the C reduces d - 2 pi k in two exact parts)
    err = np.abs(c - py)
    assert err.max() <= 1e-15, f"worst {err.max():.3g} at d = {d[err.argmax()]!r}"
    # within 0.14 rad of a jump (and beyond 1e5) the C evaluates the formula itself: the same
    # side of the jump, bit for bit
    k = np.round((d - np.pi) / (2 * np.pi))
    near_jump = (np.abs(d - (2 * k + 1) * np.pi) < 0.13) | (np.abs(d) > 1e5)
    assert near_jump.sum() > 100
    np.testing.assert_array_equal(c[near_jump], py[near_jump])
    # on both sides of pi the wrap jumps from about pi to about -pi, as Python's
    above = (d > 0) & (np.abs(d - np.pi) < 1e-14)
    assert set(np.sign(c[above])) == {-1.0, 1.0}


def test_pd_step_with_angle_errors_at_the_jump(robot, pd_eval):
    """Angle errors a few ulps either side of +/-pi and +/-3 pi: C and Python take the same side
    (a 2 pi slip would change tau0 by about 100 N m * 2 pi through the gain)."""
    data = _states(robot, 40, 3)
    data[:, 24:30] = 0.0
    edges = []
    for c in (np.pi, -np.pi, 3 * np.pi, -3 * np.pi):
        lo, hi = np.nextafter(c, -np.inf), np.nextafter(c, np.inf)
        edges += [c, lo, hi, np.nextafter(hi, np.inf), np.nextafter(lo, -np.inf)]
    for k in range(len(data)):
        i = 3 + k % 3
        data[k, i] = 0.0  # X angle 0: X_ref - X is the edge value exactly
        data[k, 12 + i] = edges[k % len(edges)]
    out, _ = run_binary(pd_eval, "pd_step", data, 24)
    tau, tau0, t_pred, ok = _python(robot, data)
    np.testing.assert_array_equal(out[:, 0], np.where(ok, OK, INFEASIBLE))
    _close(out[:, 9:17], tau0, REL)
    _close(out[:, 17:25], t_pred, REL)
    _close(out[ok, 1:9], tau[ok], REL)


# --------------------------------------------------------------------------- unequal inertias
def test_pd_step_with_unequal_actuator_inertias(robot, tmp_path):
    """The mass-matrix path for actuator inertias that differ (J^T diag(m) J from J, not from
    the QR), against Python on a rig whose winches differ."""
    g = robot.geometry
    inertia = g.actuator_inertia * np.linspace(0.5, 2.0, g.n_wires)
    other = Robot(dataclasses.replace(g, actuator_inertia=inertia))
    folder = tmp_path / "unequal"
    generate(other, folder)
    assert "#define PD_EQUAL_INERTIA 0" in (folder / "wdpss.c").read_text()
    build(folder, ("wdpss_eval",), cflags="-O0")  # the numbers do not depend on it; builds fast
    data = _states(other, 300, 11)
    out, _ = run_binary(folder / "wdpss_eval", "pd_step", data, 24)
    tau, tau0, t_pred, ok = _python(other, data)
    np.testing.assert_array_equal(out[:, 0], np.where(ok, OK, INFEASIBLE))
    _close(out[:, 9:17], tau0, REL)
    _close(out[:, 17:25], t_pred, REL)
    _close(out[ok, 1:9], tau[ok], REL)


# --------------------------------------------------------------------------- the pair fallback
def test_scalar_fallback_of_the_pairs_gives_the_same_bits(robot, pd_eval, tmp_path):
    """wdpss_tension.c's two-double helpers as a struct (-DWDPSS_NO_VECTOR_EXT, what a compiler
    without gcc / clang vector extensions builds) against the vector build: the same numbers,
    bit for bit, for the PD step and the tension distribution."""
    other = tmp_path / "no_vector"
    shutil.copytree(pd_eval.parent, other)
    build(other, ("clean", "wdpss_eval"), cflags="-O0 -DWDPSS_NO_VECTOR_EXT")
    data = _states(robot, 300, 5)
    vec, _ = run_binary(pd_eval, "pd_step", data, 24)
    sca, _ = run_binary(other / "wdpss_eval", "pd_step", data, 24)
    np.testing.assert_array_equal(vec, sca)
    assert (vec[:, 0] == OK).mean() > 0.9
    poses = np.hstack([data[:, :6], data[:, 24:30]])
    vec, _ = run_binary(pd_eval, "distribute", poses, 20)
    sca, _ = run_binary(other / "wdpss_eval", "distribute", poses, 20)
    np.testing.assert_array_equal(vec[:, :2], sca[:, :2])  # codes and wires
    ok = vec[:, 0] == OK  # (the info fields of a failed solve are unspecified)
    np.testing.assert_array_equal(vec[ok], sca[ok])
    assert ok.mean() > 0.5


# --------------------------------------------------------------------------- the CasADi part
def test_merged_casadi_part_equals_the_model_functions(robot):
    """wdpss_ca_pd_terms (one CasADi Function: J and f0 wire by wire in JF) against the model's
    separate functions on random states:
    J = length_jacobian_closed, f0 = the actuator forces of inverse_dynamics at Xdd = 0, Q =
    pd_force_sym's at X_ref = X + e (errors within pi: no wrap), g = Q - diag(I, E)^T w(0) and
    M0 = diag(I, E)^T (w(e_j) - w(0)) column by column (inverse_dynamics is affine in Xdd: the
    difference is exact to rounding); all to 1e-14 relative."""
    from wdpss_opt.codegen.pd import pd_function
    from wdpss_opt.control import gain_matrix
    from wdpss_opt.control.paper_pd import pd_force_sym

    f = pd_function(robot).function
    fns = robot.functions
    Kp, Kv = gain_matrix("Kp", DEFAULT_KP), gain_matrix("Kv", DEFAULT_KV)
    sym = [ca.SX.sym(s, 6) for s in ("X", "Xd", "Xr", "Xdr", "w")]
    _, _, Q_sym = pd_force_sym(robot, Kp, Kv, *sym)
    law_Q = ca.Function("Q", sym, [Q_sym])
    data = _states(robot, 60, 99)
    n, upper = robot.n_wires, [(i, j) for j in range(6) for i in range(j + 1)]
    for row in data:
        X, Xd, X_ref, Xd_ref, w_load = (row[6 * i : 6 * i + 6] for i in range(5))
        X_ref = X + np.clip(X_ref - X, -1.0, 1.0)  # within pi: the law does not wrap
        M0, JF, g, Q = (np.array(o) for o in f(X, Xd, X_ref - X, Xd_ref, w_load))
        assert JF.shape == (7, n)
        J = np.array(fns["length_jacobian_closed"](X))
        w0, f0 = (np.array(o).ravel() for o in fns["inverse_dynamics"](X, Xd, np.zeros(6), w_load))
        Ef = np.eye(6)
        Ef[3:, 3:] = np.array(fns["euler_rate_map"](X))
        Q_ref = np.array(law_Q(X, Xd, X_ref, Xd_ref, w_load)).ravel()
        M_ref = np.column_stack(
            [
                Ef.T
                @ (np.array(fns["inverse_dynamics"](X, Xd, np.eye(6)[j], w_load)[0]).ravel() - w0)
                for j in range(6)
            ]
        )
        g_ref = Q_ref - Ef.T @ w0
        for got, ref, rel in (
            (JF[:6].T, J, 1e-14),
            (JF[6], f0, 1e-14),
            (Q.ravel(), Q_ref, 1e-14),
            (g.ravel(), g_ref, 1e-14),
            (M0.ravel(), np.array([M_ref[i, j] for i, j in upper]), 1e-14),
        ):
            err = np.abs(got - ref).max()
            assert err <= rel * np.abs(ref).max(), (err, np.abs(ref).max())
        # M0 is the symmetric mass matrix: the packed triangle mirrors the lower one
        np.testing.assert_allclose(M_ref, M_ref.T, rtol=0, atol=1e-12 * np.abs(M_ref).max())


# --------------------------------------------------------------------------- law and report
LAW_HARNESS = r"""
#include <stdio.h>
#include "wdpss.h"
/* per record of 30 inputs: rc_law, tau0, t_pred, JT (48) of wdpss_pd_law; rc, tau, tau0,
   t_pred, status, wire, residual, margin, objective of wdpss_pd_step with a report */
int main(void)
{
    double in[30], out[2 + 16 + 48 + 24 + 5];
    wdpss_qp_info info;
    while (fread(in, sizeof in[0], 30, stdin) == 30) {
        out[0] = wdpss_pd_law(in, in + 6, in + 12, in + 18, in + 24, out + 1, out + 9, out + 17);
        out[65] = wdpss_pd_step(in, in + 6, in + 12, in + 18, in + 24, out + 66, out + 74,
                                out + 82, &info);
        out[90] = info.status;
        out[91] = info.wire;
        out[92] = info.residual;
        out[93] = info.margin;
        out[94] = info.objective;
        fwrite(out, sizeof out[0], 95, stdout);
    }
    return 0;
}
"""


def test_pd_law_and_the_step_with_a_report(robot, pd_eval):
    """wdpss_pd_law's J^T (unpacked from JF) against Python's, its tau0 and t_pred against the
    step's; wdpss_pd_step with a report (J unpacked for it) gives the same bits as without,
    and the report holds J^T v = 0, the limits (margin >= 0) and 1/2 |v|^2."""
    folder = pd_eval.parent
    (folder / "law_harness.c").write_text(LAW_HARNESS)
    exe = folder / "law_harness"
    cmd = ["cc", "-std=c99", "-O2", "-Wall", "-Wextra", "-I", str(folder), "-o", str(exe)]
    cmd += [str(folder / "law_harness.c"), str(folder / "libwdpss.a"), "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    assert proc.returncode == 0 and "warning" not in proc.stderr, proc.stderr
    data = _states(robot, 200, 17)
    raw = subprocess.run([str(exe)], input=data.tobytes(), capture_output=True, check=True)
    out = np.frombuffer(raw.stdout).reshape(-1, 95)
    flat, _ = run_binary(pd_eval, "pd_step", data, 24)
    n = len(data)
    f = paper_pd_function(robot, DEFAULT_KP, DEFAULT_KV, with_load=True).map(n)
    _, _, JT = (np.array(r) for r in f(*[data[:, 6 * i : 6 * i + 6].T for i in range(5)]))
    JT = JT.reshape(6, n, 8).transpose(1, 0, 2)  # (state, 6, 8)
    assert np.all(out[:, 0] == OK)
    c_JT = out[:, 17:65].reshape(n, 8, 6).transpose(0, 2, 1)  # column-major 6 x 8
    np.testing.assert_allclose(c_JT, JT, rtol=0, atol=1e-13 * np.abs(JT).max())
    np.testing.assert_array_equal(out[:, 1:17], flat[:, 9:25])  # tau0, t_pred as the step's
    # a report changes nothing: codes, tau0, t_pred, and tau where it is defined
    np.testing.assert_array_equal(out[:, 65], flat[:, 0])
    np.testing.assert_array_equal(out[:, 74:90], flat[:, 9:25])
    ok = out[:, 65] == OK
    assert 0.9 < ok.mean() < 1.0  # some infeasible (their report's status is theirs)
    np.testing.assert_array_equal(out[ok, 66:74], flat[ok, 1:9])
    np.testing.assert_array_equal(out[:, 90], out[:, 65])
    assert np.all(out[ok, 91] == -1)
    v = out[ok, 66:74] - out[ok, 74:82]
    assert np.all(out[ok, 92] <= 1e-9 * (1.0 + np.abs(out[ok, 66:74]).max(axis=1)))
    assert np.all(out[ok, 93] >= 0.0)
    np.testing.assert_allclose(out[ok, 94], 0.5 * (v * v).sum(axis=1), rtol=1e-12, atol=1e-12)
