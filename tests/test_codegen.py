"""Generated C library: compiled with the system compiler and checked against Python.

The folder is generated and built once per session. Every comparison runs the C code on at
least 1000 random inputs through ``wdpss_eval`` (binary records on stdin/stdout) and checks it
against the Python model (CasADi), an independent numpy computation, or a second QP solver
(quadprog) for the tension solver.
"""

from __future__ import annotations

import dataclasses
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import quadprog
from scipy.optimize import linprog

from wdpss_opt import GeometryError, Robot, WdpssError
from wdpss_opt.codegen import CodegenError, build, generate, run_binary
from wdpss_opt.codegen.pd import DEFAULT_KP, DEFAULT_KV
from wdpss_opt.errors import TopologyError

ROOT = Path(__file__).resolve().parent.parent
PAPER = ROOT / "problems" / "wdpss8_paper.toml"
LITERAL = ROOT / "problems" / "wdpss8_paper_literal.toml"
N_POSES = 1000
RNG_SEED = 20261214
OK, INFEASIBLE, SINGULAR, BAD_INPUT = 0, 1, 2, 3


@dataclasses.dataclass
class Built:
    folder: Path
    robot: Robot
    warnings: list[str]

    def eval(self, function: str, inputs: np.ndarray, n_out: int) -> np.ndarray:
        out, _ = run_binary(self.folder / "wdpss_eval", function, inputs, n_out)
        return out


@pytest.fixture(scope="session")
def built(tmp_path_factory, robot) -> Built:
    folder = tmp_path_factory.mktemp("codegen") / "wdpss8"
    generate(robot, folder, aero=True)
    log = build(folder, ("all", "wdpss_eval_malloc"))
    return Built(folder, robot, log.warnings)


def _poses(robot: Robot, n: int, seed: int, dp: float = 0.15, da_deg: float = 60.0):
    rng = np.random.default_rng(seed)
    return robot.home + np.hstack(
        [rng.uniform(-dp, dp, (n, 3)), np.deg2rad(rng.uniform(-da_deg, da_deg, (n, 3)))]
    )


def _close(c: np.ndarray, p: np.ndarray, rel: float) -> None:
    """|c - p| <= rel * max(|p|) per record (relative to the size of each result)."""
    scale = np.maximum(np.abs(p).reshape(len(p), -1).max(axis=1), 1e-300)
    err = np.abs(c - p).reshape(len(p), -1).max(axis=1)
    assert np.all(err <= rel * scale), f"worst relative error {np.max(err / scale):.3g}"


# --------------------------------------------------------------------------- build
def test_build_is_warning_free(built):
    assert built.warnings == []
    for name in ("example", "wdpss_eval", "wdpss_eval_malloc", "libwdpss.a"):
        assert (built.folder / name).is_file()


def test_our_sources_are_warning_free_with_pedantic_flags(built, tmp_path):
    # Our files (not CasADi's) also pass -Wpedantic -Wshadow -Wconversion-free checks as errors.
    flags = ["-std=c99", "-O2", "-Wall", "-Wextra", "-Wpedantic", "-Wshadow", "-Werror", "-c"]
    for src in ("wdpss.c", "wdpss_tension.c", "example.c", "wdpss_eval.c"):
        proc = subprocess.run(
            ["cc", *flags, str(built.folder / src), "-o", str(tmp_path / (src + ".o"))],
            capture_output=True,
            text=True,
        )
        assert proc.returncode == 0, proc.stderr


# --------------------------------------------------------------------------- model functions
@pytest.mark.parametrize(
    "name, width",
    [
        ("lengths", 8),
        ("structure_matrix", 48),
        ("length_jacobian", 48),
        ("gravity_wrench", 6),
    ],
)
def test_kinematics_match_python(built, name, width):
    poses = _poses(built.robot, N_POSES, RNG_SEED)
    out = built.eval(name, poses, width)
    assert np.all(out[:, 0] == OK)
    ref = built.robot.call(name, poses)[0].reshape(N_POSES, -1, order="C")
    # casadi matrices are column-major: compare against the transposed numpy layout
    if ref.shape[1] == 48:
        ref = built.robot.call(name, poses)[0].transpose(0, 2, 1).reshape(N_POSES, 48)
    _close(out[:, 1:], ref, 1e-12)


def test_aero_wrench_matches_python(built):
    """wdpss_aero_wrench (static tables, flow angles of the moving pose, rate terms) against
    the Python AeroModel on random poses, rates and wind speeds (wind off included)."""
    from wdpss_opt.loads import default_aero

    rng = np.random.default_rng(RNG_SEED + 7)
    X = _poses(built.robot, N_POSES, RNG_SEED + 7)
    Xd = np.hstack([rng.uniform(-0.5, 0.5, (N_POSES, 3)), rng.uniform(-1.0, 1.0, (N_POSES, 3))])
    V = rng.uniform(0.0, 40.0, (N_POSES, 1))
    V[:10] = 0.0
    out = built.eval("aero_wrench", np.hstack([X, Xd, V]), 6)
    assert np.all(out[:, 0] == OK)
    ref = default_aero().wrench(X, V[:, 0], Xd)
    _close(out[11:, 1:], ref[11:], 1e-12)
    np.testing.assert_array_equal(out[:10, 1:], 0.0)


def test_lengths_and_structure_match_independent_numpy(built):
    from scipy.spatial.transform import Rotation

    g = built.robot.geometry
    poses = _poses(built.robot, N_POSES, RNG_SEED + 1)
    out = built.eval("lengths_and_structure", poses, 56)
    R = Rotation.from_euler("ZYX", poses[:, [5, 4, 3]]).as_matrix()
    r = np.einsum("nij,wj->nwi", R, g.attach)  # (N, wires, 3)
    d = g.base[None] - (poses[:, None, :3] + r)
    lengths = np.linalg.norm(d, axis=2)
    u = d / lengths[..., None]
    A = np.concatenate([u, np.cross(r, u)], axis=2)  # (N, wires, 6) = columns of A
    _close(out[:, 1:9], lengths, 1e-12)
    _close(out[:, 9:], A.reshape(N_POSES, 48), 1e-12)


def _dynamics_inputs(robot: Robot, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    X = _poses(robot, n, seed)
    Xd = np.hstack([rng.uniform(-0.5, 0.5, (n, 3)), rng.uniform(-1.0, 1.0, (n, 3))])
    tau = rng.uniform(1.0, 150.0, (n, robot.n_wires))
    w = np.hstack([rng.uniform(-20, 20, (n, 3)), rng.uniform(-5, 5, (n, 3))])
    return np.hstack([X, Xd, tau, w])


@pytest.mark.parametrize("name, width", [("forward_dynamics", 6), ("tensions", 8)])
def test_dynamics_match_python(built, name, width):
    data = _dynamics_inputs(built.robot, N_POSES, RNG_SEED + 2)
    out = built.eval(name, data, width)
    assert np.all(out[:, 0] == OK)
    ref = built.robot.call(name, data[:, :6], data[:, 6:12], data[:, 12:20], data[:, 20:])[0]
    _close(out[:, 1:], ref, 1e-12)


def test_bad_input_is_reported_not_evaluated(built):
    X = built.robot.home.copy()
    X[4] = np.nan
    out = built.eval("lengths", X, 8)
    assert out[0, 0] == BAD_INPUT
    data = _dynamics_inputs(built.robot, 1, 5)
    data[0, 14] = np.inf
    assert built.eval("forward_dynamics", data, 6)[0, 0] == BAD_INPUT


# --------------------------------------------------------------------------- tension solver
def _quadprog(M, b, lo, hi, t_ref, W):
    """Reference QP: min 1/2 (t - t_ref)' W (t - t_ref), M t = b, lo <= t <= hi (finite bounds)."""
    n = M.shape[1]
    eye = np.eye(n)
    cols = [M.T]
    rhs = [b]
    for sign, bound in ((1.0, lo), (-1.0, hi)):
        keep = np.isfinite(bound)
        cols.append(sign * eye[:, keep])
        rhs.append(sign * bound[keep])
    try:
        x = quadprog.solve_qp(
            np.diag(W), W * t_ref, np.hstack(cols), np.concatenate(rhs), meq=M.shape[0]
        )[0]
    except ValueError:
        return None
    return x


def _lp_feasible(M, b, lo, hi) -> tuple[bool, float]:
    """Independent LP: largest margin s with M t = b, lo + s <= t <= hi - s (s <= 1)."""
    n = M.shape[1]
    c = np.r_[np.zeros(n), -1.0]
    A_ub = np.vstack(
        [np.hstack([-np.eye(n), np.ones((n, 1))]), np.hstack([np.eye(n), np.ones((n, 1))])]
    )
    b_ub = np.r_[-lo, hi]
    res = linprog(
        c,
        A_ub=A_ub,
        b_ub=b_ub,
        A_eq=np.hstack([M, np.zeros((6, 1))]),
        b_eq=b,
        bounds=[(None, None)] * n + [(None, 1.0)],
        method="highs",
    )
    return res.status == 0 and -res.fun >= 0.0, (-res.fun if res.status == 0 else -np.inf)


def _distribute_inputs(robot, n, seed):
    rng = np.random.default_rng(seed)
    X = _poses(robot, n, seed, dp=0.15, da_deg=50.0)
    scale = rng.choice([1.0, 30.0], size=(n, 1), p=[0.8, 0.2])  # some loads are too large
    w = scale * np.hstack([rng.normal(0, 5.0, (n, 3)), rng.normal(0, 1.0, (n, 3))])
    return np.hstack([X, w])


def test_distribute_matches_quadprog_and_lp(built):
    robot = built.robot
    data = _distribute_inputs(robot, 1200, RNG_SEED + 3)
    out = built.eval("distribute", data, 4 + 16)
    lo, hi = robot.tension_min, robot.tension_max
    t_mid = 0.5 * (lo + hi)
    A = robot.structure_matrix(data[:, :6])
    wg = robot.gravity_wrench(data[:, :6])
    n_ok = n_inf = 0
    for k in range(len(data)):
        b = -(wg[k] + data[k, 6:])
        feasible, margin = _lp_feasible(A[k], b, lo, hi)
        rc = out[k, 0]
        if abs(margin) < 1e-6:  # on the workspace boundary: either answer is right
            continue
        if not feasible:
            assert rc == INFEASIBLE, k
            n_inf += 1
            continue
        assert rc == OK, k
        t = out[k, 10:18]
        ref = _quadprog(A[k], b, lo, hi, t_mid, np.ones(8))
        np.testing.assert_allclose(t, ref, rtol=0, atol=1e-6)
        assert np.all(t >= lo) and np.all(t <= hi)
        assert np.abs(A[k] @ t - b).max() <= 1e-8
        assert out[k, 18] <= 1e-8 and out[k, 19] >= 0.0  # residual, margin as reported
        np.testing.assert_allclose(out[k, 2:10], robot.lengths(data[k, :6]), rtol=1e-14)
        n_ok += 1
    assert n_ok >= 1000 and n_inf >= 20, (n_ok, n_inf)


@pytest.mark.parametrize("solver", ["osqp", "polygon"])
def test_distribute_matches_python_tension_module(built, solver):
    from wdpss_opt.tension import distribute, distribute_many

    robot = built.robot
    data = _distribute_inputs(robot, 1000, RNG_SEED + 8)
    out = built.eval("distribute", data, 4 + 16)
    py = distribute_many(robot, data[:, :6], data[:, 6:], solver=solver)
    c_ok = out[:, 0] == OK
    clear = np.abs(py.margin) > 1e-6  # away from the workspace boundary
    np.testing.assert_array_equal(c_ok[clear], py.ok[clear])
    both = c_ok & py.ok
    assert both.sum() >= 700
    np.testing.assert_allclose(out[both, 10:18], py.tensions[both], rtol=0, atol=1e-6)
    np.testing.assert_allclose(out[both, 19], py.margin[both], rtol=0, atol=1e-6)
    k = int(np.flatnonzero(both)[0])  # and the single-pose entry point, as the issue names it
    one = distribute(robot, data[k, :6], data[k, 6:], solver=solver)
    np.testing.assert_allclose(out[k, 10:18], one.tensions, rtol=0, atol=1e-6)


def _random_box_qp(rng):
    n = 8
    M = rng.normal(size=(6, n))
    t_star = rng.uniform(0, 10, n)  # a feasible point with margin
    b = M @ t_star
    lo = t_star - rng.uniform(0.05, 5, n)
    hi = t_star + rng.uniform(0.05, 5, n)
    lo[rng.random(n) < 0.2] = -np.inf
    hi[rng.random(n) < 0.2] = np.inf
    t_ref = rng.uniform(-5, 15, n)
    W = rng.uniform(0.1, 10, n)
    return M, b, lo, hi, t_ref, W


def test_box_qp_general_weights_and_infinite_bounds(built):
    rng = np.random.default_rng(RNG_SEED + 4)
    cases = [_random_box_qp(rng) for _ in range(1000)]
    rows = [np.concatenate([M.T.ravel(), b, lo, hi, r, W]) for M, b, lo, hi, r, W in cases]
    out = built.eval("box_qp", np.array(rows), 4 + 8)
    n_active = 0
    for k, (M, b, lo, hi, t_ref, W) in enumerate(cases):
        assert out[k, 0] == OK
        t = out[k, 2:10]
        ref = _quadprog(M, b, lo, hi, t_ref, W)
        np.testing.assert_allclose(t, ref, rtol=0, atol=1e-7)
        assert np.all(t >= lo) and np.all(t <= hi)
        np.testing.assert_allclose(out[k, 12], 0.5 * np.sum(W * (t - t_ref) ** 2), rtol=1e-12)
        n_active += int(np.any(np.isclose(t, lo) | np.isclose(t, hi)))
    assert n_active > 500  # most cases have active bounds: the polygon edges are exercised


def test_box_qp_rejects_bad_problems(built):
    rng = np.random.default_rng(7)
    M, b, lo, hi, t_ref, W = _random_box_qp(rng)

    def run(M=M, b=b, lo=lo, hi=hi, t_ref=t_ref, W=W):
        row = np.concatenate([M.T.ravel(), b, lo, hi, t_ref, W])
        return built.eval("box_qp", row, 12)[0]

    bad_lo = lo.copy()
    bad_lo[3] = hi[3]
    assert tuple(run(lo=bad_lo)[:2]) == (BAD_INPUT, 3)
    bad_w = W.copy()
    bad_w[5] = 0.0
    assert tuple(run(W=bad_w)[:2]) == (BAD_INPUT, 5)
    assert run(b=np.r_[b[:5], np.nan])[0] == BAD_INPUT
    M5 = M.copy()
    M5[5] = M5[0] + M5[1]  # rank 5
    assert run(M=M5)[0] == SINGULAR
    far = np.full(8, 1e3)  # far away from the box: infeasible, and the LP agrees
    assert run(b=M @ far, lo=np.zeros(8), hi=np.ones(8))[0] == INFEASIBLE
    assert not _lp_feasible(M, M @ far, np.zeros(8), np.ones(8))[0]


def test_literal_geometry_holds_no_pose(tmp_path):
    # ERRATA: with P5 = P6 as printed no tension set balances gravity; the C solver agrees.
    generate(LITERAL, tmp_path / "lit", pd=False)
    build(tmp_path / "lit", ("example",))
    lines = "\n".join(f"0 0 1 0 {np.deg2rad(p)} 0  0 0 0 0 0 0" for p in (0, 30, 60, 89))
    proc = subprocess.run(
        [str(tmp_path / "lit" / "example")], input=lines, text=True, capture_output=True, check=True
    )
    assert proc.stdout.split("\n")[:4] == ["infeasible"] * 4


# --------------------------------------------------------------------------- PD step
def _pd_inputs(robot, n, seed):
    rng = np.random.default_rng(seed)
    X = _poses(robot, n, seed, dp=0.1, da_deg=45.0)
    X_ref = X + np.hstack([rng.normal(0, 0.01, (n, 3)), rng.normal(0, 0.02, (n, 3))])
    X_ref[::7, 5] += 2 * np.pi  # the law wraps angle errors
    Xd = rng.normal(0, 0.1, (n, 6))
    Xd_ref = rng.normal(0, 0.1, (n, 6))
    w_load = np.hstack([rng.normal(0, 2.0, (n, 3)), rng.normal(0, 0.5, (n, 3))])
    w_load[::3] = 0.0
    return np.hstack([X, Xd, X_ref, Xd_ref, w_load])


def _pd_numpy(robot, row, Kp, Kv):
    """Independent Eq. (7) pseudo-inverse term: numpy pinv (SVD) of J^T, numpy angle wrap."""
    X, Xd, X_ref, Xd_ref, w_load = (row[6 * i : 6 * i + 6] for i in range(5))
    J = robot.length_jacobian(X)
    E_full = np.eye(6)
    E_full[3:, 3:] = robot.euler_rate_map(X)
    e = X_ref - X
    e[3:] = np.angle(np.exp(1j * e[3:]))
    F = Kp @ e + Kv @ (Xd_ref - Xd) - E_full.T @ (robot.gravity_wrench(X) + w_load)
    return -np.linalg.pinv(J.T) @ F, J


def test_pd_gains_default_to_the_python_controller():
    from wdpss_opt.control import PaperPD, gain_matrix

    ctl = PaperPD()
    np.testing.assert_array_equal(gain_matrix("kp", DEFAULT_KP), ctl.Kp)
    np.testing.assert_array_equal(gain_matrix("kv", DEFAULT_KV), ctl.Kv)


def test_pd_step_matches_python_controller(built):
    from wdpss_opt.control import min_norm_nullspace, paper_pd_function

    robot = built.robot
    data = _pd_inputs(robot, N_POSES, RNG_SEED + 5)
    out = built.eval("pd_step", data, 24)
    assert np.all(out[:, 0] == OK)
    f = paper_pd_function(robot, DEFAULT_KP, DEFAULT_KV, with_load=True).map(N_POSES)
    tau0, t_pred, JT = (np.array(r) for r in f(*[data[:, 6 * i : 6 * i + 6].T for i in range(5)]))
    _close(out[:, 9:17], tau0.T, 1e-10)
    _close(out[:, 17:25], t_pred.T, 1e-10)
    lo, hi = robot.tension_min, robot.tension_max
    taus = []
    for k in range(N_POSES):
        JTk = JT[:, 8 * k : 8 * k + 8]
        N = np.linalg.svd(JTk)[2][6:].T
        v, ok = min_norm_nullspace(N, lo - t_pred[:, k], hi - t_pred[:, k])
        assert ok
        taus.append(tau0[:, k] + v)
    _close(out[:, 1:9], np.array(taus), 1e-10)


def test_pd_step_against_numpy_and_quadprog(built):
    robot = built.robot
    data = _pd_inputs(robot, 200, RNG_SEED + 6)
    out = built.eval("pd_step", data, 24)
    Kp, Kv = np.diag(np.repeat(DEFAULT_KP, 3)), np.diag(np.repeat(DEFAULT_KV, 3))
    lo, hi = robot.tension_min, robot.tension_max
    for k in range(len(data)):
        tau0, J = _pd_numpy(robot, data[k], Kp, Kv)
        np.testing.assert_allclose(out[k, 9:17], tau0, rtol=0, atol=1e-10 * np.abs(tau0).max())
        tau, t_pred = out[k, 1:9], out[k, 17:25]
        box = (tau0 + lo - t_pred, tau0 + hi - t_pred)
        ref = _quadprog(J.T, J.T @ tau0, *box, tau0, np.ones(8))
        np.testing.assert_allclose(tau, ref, rtol=0, atol=1e-8)
        t_new = tau - tau0 + t_pred  # predicted tensions with v
        assert np.all(t_new >= lo - 1e-12) and np.all(t_new <= hi + 1e-12)
        assert np.abs(J.T @ (tau - tau0)).max() <= 1e-9 * np.abs(tau0).max()


def test_pd_step_at_rest_balances_gravity(built):
    robot = built.robot
    X = _poses(robot, 50, RNG_SEED + 7, da_deg=40.0)
    zeros = np.zeros((50, 6))
    out = built.eval("pd_step", np.hstack([X, zeros, X, zeros, zeros]), 24)
    A, wg = robot.structure_matrix(X), robot.gravity_wrench(X)
    for k in range(50):
        for tau in (out[k, 1:9], out[k, 9:17]):  # with and without v: both hold the model
            assert np.abs(A[k] @ tau + wg[k]).max() <= 1e-10
        np.testing.assert_allclose(out[k, 17:25], out[k, 9:17], atol=1e-9)  # at rest t = tau


# --------------------------------------------------------------------------- no allocation
def test_no_memory_allocated_in_tension_and_controller_steps(built):
    exe = built.folder / "wdpss_eval_malloc"
    cases = {
        "distribute": (_distribute_inputs(built.robot, 200, 11), 20),
        "pd_step": (_pd_inputs(built.robot, 200, 12), 24),
        "forward_dynamics": (_dynamics_inputs(built.robot, 200, 13), 6),
        "lengths_and_structure": (_poses(built.robot, 200, 14), 56),
    }
    for name, (data, n_out) in cases.items():
        _, err = run_binary(exe, name, data, n_out)
        assert err.strip() == "records 200 allocations 0", (name, err)
    # the counter works: one malloc and one free per record
    _, err = run_binary(exe, "malloc_selftest", np.zeros((5, 6)), 0)
    assert err.strip() == "records 5 allocations 10"


@pytest.mark.skipif(shutil.which("valgrind") is None, reason="valgrind not installed")
def test_example_under_valgrind_allocates_nothing_per_pose(built):
    def heap_allocs(n_lines):
        text = "0.01 -0.02 1.03 0.1 0.2 -0.1  1 2 3 0.1 0.2 0.3\n" * n_lines
        proc = subprocess.run(
            ["valgrind", "--error-exitcode=3", "--leak-check=full", str(built.folder / "example")],
            input=text,
            text=True,
            capture_output=True,
        )
        assert proc.returncode == 0, proc.stderr
        line = next(s for s in proc.stderr.splitlines() if "total heap usage" in s)
        return int(line.split("usage:")[1].split("allocs")[0].replace(",", "").strip())

    assert heap_allocs(1) == heap_allocs(200)  # stdio buffers only, nothing per pose


# --------------------------------------------------------------------------- example.c
def test_example_prints_home_lengths_and_tensions(built):
    robot = built.robot
    pose = " ".join(repr(float(x)) for x in robot.home)
    text = "# home, gravity only\n\n" + pose + " 0 0 0 0 0 0\n"
    proc = subprocess.run(
        [str(built.folder / "example")], input=text, text=True, capture_output=True, check=True
    )
    vals = np.array([[float(x) for x in line.split()] for line in proc.stdout.splitlines()])
    assert vals.shape == (8, 2)
    np.testing.assert_allclose(vals[:, 0], robot.lengths(robot.home), rtol=1e-15, atol=0)
    A, wg = robot.structure_matrix(robot.home), robot.gravity_wrench(robot.home)
    ref = _quadprog(
        A,
        -wg,
        robot.tension_min,
        robot.tension_max,
        0.5 * (robot.tension_min + robot.tension_max),
        np.ones(8),
    )
    np.testing.assert_allclose(vals[:, 1], ref, rtol=0, atol=1e-6)


def test_example_infeasible_and_malformed_lines(built):
    exe = str(built.folder / "example")
    proc = subprocess.run(
        [exe], input="0 0 1 0 0 0  0 0 5000 0 0 0\n", text=True, capture_output=True, check=True
    )
    assert proc.stdout == "infeasible\n"
    proc = subprocess.run([exe], input="0 0 1 0 0 0  0 0 0\n", text=True, capture_output=True)
    assert proc.returncode == 2 and "line 1: expected 12 numbers" in proc.stderr
    proc = subprocess.run(
        [exe], input="0 0 1 nan 0 0  0 0 0 0 0 0\n", text=True, capture_output=True
    )
    assert proc.returncode == 2 and "bad input" in proc.stderr


_POSE = "0 0 1 0 0 0  0 0 0 0 0 0"
#: case -> (input bytes, exit code, message on stderr or number of output lines)
EXAMPLE_LINES = {
    "4095 characters": ((_POSE.ljust(4095) + "\n").encode(), 0, 8),
    "4095 characters, CRLF": ((_POSE.ljust(4095) + "\r\n").encode(), 0, 8),
    "4095 characters, no line end": (_POSE.ljust(4095).encode(), 0, 8),
    "4096 characters": ((_POSE.ljust(4096) + "\n").encode(), 2, "line 1: longer than 4095"),
    "4096 characters, CRLF": ((_POSE.ljust(4096) + "\r\n").encode(), 2, "longer than 4095"),
    "NUL byte": (b"# ok\n0 0 1\x00 0 0 0  0 0 0 0 0 0\n", 2, "line 2: NUL byte at column 6"),
    "NUL byte in a long line": (b"0\x00" + b" " * 5000 + b"\n", 2, "longer than 4095"),
    "two poses": ((_POSE + "\n" + _POSE).encode(), 0, 16),
}


@pytest.fixture(scope="module")
def cli_example(tmp_path_factory):
    """The example as ``wdpss-opt codegen ... --build`` builds it."""
    from wdpss_opt.cli import main

    out = tmp_path_factory.mktemp("cli_example") / "lib"
    assert main(["codegen", str(PAPER), "-o", str(out), "--no-pd", "--build", "--quiet"]) == 0
    return out / "example"


@pytest.mark.parametrize("case", list(EXAMPLE_LINES))
def test_example_line_limits(cli_example, case):
    data, code, expect = EXAMPLE_LINES[case]
    proc = subprocess.run([str(cli_example)], input=data, capture_output=True)
    assert proc.returncode == code, proc.stderr
    if code == 0:
        lines = proc.stdout.decode().splitlines()
        assert len(lines) == expect and proc.stderr == b""
        assert float(lines[0].split()[0]) == pytest.approx(np.hypot(1.0, 0.7675), abs=1e-12)
    else:
        err = proc.stderr.decode()
        assert err.startswith("error: line ") and err.count("\n") == 1
        assert expect in err and proc.stdout == b""


# --------------------------------------------------------------------------- generation
def test_generation_is_deterministic(tmp_path, robot):
    copy = tmp_path / "elsewhere" / "rig.toml"
    copy.parent.mkdir()
    copy.write_text(PAPER.read_text())
    a = generate(PAPER, tmp_path / "a")
    b = generate(copy, tmp_path / "b" / "deeper")
    assert a.files == b.files
    for name in a.files:
        assert (a.folder / name).read_bytes() == (b.folder / name).read_bytes(), name
        text = (a.folder / name).read_text()
        assert str(tmp_path) not in text and str(ROOT) not in text
    # a different rig gives a different library (the test can fail)
    heavier = Robot(dataclasses.replace(robot.geometry, mass=1.5))
    c = generate(heavier, tmp_path / "c", pd=False)
    assert (c.folder / "wdpss.h").read_bytes() != (a.folder / "wdpss.h").read_bytes()
    assert (c.folder / "wdpss_model.c").read_bytes() != (a.folder / "wdpss_model.c").read_bytes()


def test_bad_requests_give_clear_errors(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(PAPER.read_text().replace("mass = 1.0", "mass = -1.0"))
    with pytest.raises(GeometryError, match="platform.mass: must be positive"):
        generate(bad, tmp_path / "out")
    a_file = tmp_path / "file.txt"
    a_file.write_text("x")
    with pytest.raises(CodegenError, match="existing file, not a folder"):
        generate(PAPER, a_file, pd=False)
    with pytest.raises(CodegenError, match="cannot write"):
        generate(PAPER, a_file / "sub", pd=False)
    with pytest.raises(CodegenError, match="no Makefile"):
        build(tmp_path)


def test_seven_wire_rig_is_refused(robot):
    g = robot.geometry
    keep = [0, 1, 2, 3, 4, 6, 7]
    g7 = g.select_wires(keep)
    with pytest.raises(TopologyError, match="needs 8 wires.*has 7"):
        generate(g7, "/nonexistent/never-written")


def test_cli_codegen(tmp_path, capsys):
    from wdpss_opt.cli import main

    out = tmp_path / "cli"
    assert main(["codegen", str(PAPER), "-o", str(out), "--build", "--quiet"]) == 0
    assert (out / "example").is_file() and (out / "wdpss.h").is_file()
    bad = tmp_path / "bad.toml"
    bad.write_text("name = 3\n")
    assert main(["codegen", str(bad), "-o", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "bad.toml" in err
    assert isinstance(CodegenError("x"), WdpssError)


def test_codegen_never_overwrites_files_it_did_not_write(tmp_path):
    """A project folder (its own README.md and Makefile) is refused, untouched; an empty -o is
    refused; a previous output folder is regenerated in place, byte for byte the same."""
    from wdpss_opt.cli import main

    proj = tmp_path / "project"
    proj.mkdir()
    (proj / "README.md").write_text("# my project\n")
    (proj / "Makefile").write_text("all:\n")
    with pytest.raises(CodegenError, match="would overwrite Makefile .and 1 more.*did not write"):
        generate(Robot.from_file(PAPER), proj, pd=False)
    assert (proj / "README.md").read_text() == "# my project\n"
    assert sorted(p.name for p in proj.iterdir()) == ["Makefile", "README.md"]
    assert main(["codegen", str(PAPER), "-o", "", "--quiet"]) == 2
    out = tmp_path / "c"
    first = generate(Robot.from_file(PAPER), out, pd=False)
    before = {f: (out / f).read_bytes() for f in first.files}
    again = generate(Robot.from_file(PAPER), out, pd=False)
    assert again.files == first.files
    assert {f: (out / f).read_bytes() for f in again.files} == before
