"""Fault-tolerant workspace (issue 16): single wire breaks checked against a 7-wire rig built
from the geometry with that wire dropped, against an LP (scipy linprog), and the FT ranges
against the intact ones."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
from conftest import PAPER
from scipy.optimize import linprog

from wdpss_opt import loads
from wdpss_opt import workspace as ws
from wdpss_opt.cli import main
from wdpss_opt.errors import InputError
from wdpss_opt.model import Robot
from wdpss_opt.tension import distribute_many

V = 28.8  # m/s: with wind some breaks are survivable on the paper rig, without none is


def _random_poses(robot, n, seed, span_deg=70.0):
    rng = np.random.default_rng(seed)
    P = np.tile(robot.home, (n, 1))
    P[:, 3:] = np.deg2rad(rng.uniform(-span_deg, span_deg, (n, 3)))
    return P


def _lp_survives(robot, X, wind, i, t_min=1.0, t_max=200.0) -> bool:
    """Independent check of one break: rank 6 without column i and an LP feasible point."""
    A = np.delete(robot.structure_matrix(X), i, axis=1)
    s = np.linalg.svd(A, compute_uv=False)
    if s[-1] <= 1e-10 * s[0]:
        return False
    b = -(robot.gravity_wrench(X) + loads.aero_wrench(X, wind))
    res = linprog(np.zeros(7), A_eq=A, b_eq=b, bounds=[(t_min, t_max)] * 7, method="highs")
    return res.status == 0


def _lp_intact(robot, X, wind, t_min=1.0, t_max=200.0) -> bool:
    A = robot.structure_matrix(X)
    s = np.linalg.svd(A, compute_uv=False)
    if s[-1] <= 1e-10 * s[0]:
        return False
    b = -(robot.gravity_wrench(X) + loads.aero_wrench(X, wind))
    res = linprog(np.zeros(8), A_eq=A, b_eq=b, bounds=[(t_min, t_max)] * 8, method="highs")
    return res.status == 0


def test_breaks_equal_the_seven_wire_rig(robot):
    """Wire i broken on the 8-wire rig (limits [0, 0]) == the rig built without wire i."""
    P = _random_poses(robot, 16, seed=3)
    w = loads.aero_wrench(P, V)
    got = ws.single_breaks(robot, P, V)
    for i in range(8):
        r7 = Robot(robot.geometry.select_wires([j for j in range(8) if j != i]))
        A7 = r7.structure_matrix(P)
        s = np.linalg.svd(A7, compute_uv=False)
        rank6 = s[:, -1] > ws.RANK_TOL * s[:, 0]
        b7 = distribute_many(r7, P, w, solver="osqp")
        want = b7.ok & rank6
        assert np.array_equal(got[:, i], want), i
        # the same optimum: the broken wire's QP term is a constant
        lo, hi = robot.tension_min.copy(), robot.tension_max.copy()
        lo[i] = hi[i] = 0.0
        b8 = distribute_many(robot, P[want], w[want], solver="polygon", t_min=lo, t_max=hi)
        assert np.all(b8.tensions[:, i] == 0.0)
        t8 = np.delete(b8.tensions, i, axis=1)
        assert np.allclose(t8, b7.tensions[want], atol=1e-5), i
    assert got.any() and not got.all()  # both outcomes occur: the comparison can fail


def test_breaks_equal_lp(robot):
    P = _random_poses(robot, 12, seed=11, span_deg=80.0)
    got = ws.single_breaks(robot, P, V)
    want = np.array([[_lp_survives(robot, X, V, i) for i in range(8)] for X in P])
    assert np.array_equal(got, want)
    assert 0 < got.sum() < got.size


def test_paper_rig_has_no_fault_tolerant_attitude_zero(robot):
    """At attitude 0 no single break is survivable, wind on or off (LP): FT ranges empty."""
    for wind in (0.0, V):
        assert not any(_lp_survives(robot, robot.home, wind, i) for i in range(8))
        res = ws.analyse(robot, wind, sweep_points=7, maps=False, fault_tolerant=True)
        assert all(r is None for r in res.ranges().values())
        assert "at attitude 0: survives 0 of 8 breaks" in res.summary()


@pytest.fixture(scope="module")
def wire2(robot):
    """Survive the loss of wire 2 with t_min 0.01 N (the paper rig then has a range)."""
    kw = dict(t_min=0.01, sweep_points=31, map_points=7, tol_deg=1e-3, progress=False)
    return (
        ws.analyse(robot, V, **kw),
        ws.analyse(robot, V, fault_tolerant=[2], **kw),
    )


def test_ft_ranges_are_subsets_and_ends_match_lp(robot, wire2):
    intact, ft = wire2
    checked = 0
    for axis, s in ft.sweeps.items():
        lo, hi = s.range_deg
        ilo, ihi = intact.sweeps[axis].range_deg
        assert ilo <= lo < 0.0 < hi <= ihi
        for end, inward in ((lo, 1.0), (hi, -1.0)):
            if abs(end) > 89.0:
                continue
            X_in, X_out = robot.home.copy(), robot.home.copy()
            X_in[ws.AXES[axis]] = np.deg2rad(end + inward * 0.01)
            X_out[ws.AXES[axis]] = np.deg2rad(end - inward * 0.01)
            assert _lp_intact(robot, X_in, V, 0.01)
            assert _lp_survives(robot, X_in, V, 1, 0.01)
            ok_out = _lp_intact(robot, X_out, V, 0.01) and _lp_survives(robot, X_out, V, 1, 0.01)
            assert not ok_out, (axis, end)
            checked += 1
    assert checked >= 2
    lo, hi = ft.sweeps["pitch"].range_deg
    assert lo > -10.0 and hi < 10.0  # the loss of wire 2 confines pitch to a few degrees
    assert "without wire 2 bottom-tail: wire 1 bottom-nose at t_min" in ft.summary()


def test_ft_map_matches_lp(robot, wire2):
    intact, ft = wire2
    m, mi = ft.maps["pitch x yaw"], intact.maps["pitch x yaw"]
    assert np.array_equal(m.intact, mi.feasible)
    assert not np.any(m.feasible & ~mi.feasible)  # the FT map is within the intact one
    assert 0 < m.feasible.sum() < mi.feasible.sum()
    for i, a1 in enumerate(m.angles1_deg[1:-1], start=1):
        for j, a2 in enumerate(m.angles2_deg[1:-1], start=1):
            X = robot.home.copy()
            X[4], X[5] = np.deg2rad(a1), np.deg2rad(a2)
            want = [_lp_survives(robot, X, V, k, 0.01) for k in range(8)]
            assert list(m.survives[i, j]) == want, (a1, a2)
            assert m.survivable[i, j] == sum(want)


def test_map_with_an_executor_equals_serial(robot, monkeypatch):
    """Chunks of 20 poses spread over threads: the same arrays, bit for bit."""
    kw = dict(t_min=0.01, map_points=9, sweeps=False, fault_tolerant=[2], progress=False)
    monkeypatch.setattr(ws, "CHUNK", 20)  # 81 poses per map: 5 tasks
    serial = ws.analyse(robot, V, **kw)
    with ThreadPoolExecutor(2) as ex:
        res = ws.analyse(robot, V, executor=ex, **kw)
    for k, m in res.maps.items():
        s = serial.maps[k]
        for f in ("feasible", "margin", "cond", "survives", "intact"):
            assert np.array_equal(getattr(m, f), getattr(s, f)), (k, f)
        assert 0 < m.feasible.sum() < m.intact.sum()


@pytest.mark.parametrize(
    ("value", "message"),
    [
        ([0], "fault_tolerant wire: must be within [1, 8], got 0"),
        ([9], "fault_tolerant wire: must be within [1, 8], got 9"),
        ([], "fault_tolerant: an empty list of wires"),
        (2.5, "fault_tolerant: expected True, False or a list of wire numbers"),
        (["a"], "fault_tolerant wire: expected an integer, got 'a'"),
    ],
)
def test_bad_fault_option(robot, value, message):
    with pytest.raises(InputError) as e:
        ws.analyse(robot, maps=False, progress=False, fault_tolerant=value)
    assert str(e.value).startswith(message), str(e.value)


def test_cli_fault_tolerant(tmp_path, capsys):
    """Wind off: the CLI names the critical wires at attitude 0 (the LP test above shows all
    8 are) and draws the survivable-breaks map."""
    out = tmp_path / "ft.png"
    args = ["workspace", str(PAPER), "--grid", "5", "--quiet"]
    assert main(args + ["--fault-tolerant", "--plot", str(out)]) == 0
    text = capsys.readouterr().out
    assert "surviving any single wire break" in text
    assert text.count("at attitude 0: survives 0 of 8 breaks; critical: 1 bottom-nose") == 3
    assert "at most 0 of 8 breaks survived at one pose" in text
    assert out.stat().st_size > 10_000
    assert main(args + ["--fault-tolerant", "3,9", "--no-maps"]) == 2
    assert "--fault-tolerant: wire numbers must be within 1 .. 8" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("P", "message"),
    [
        ("home", "P: expected real numbers, got text"),
        ([0.0, 0.0, 1.0], "X: expected a pose of shape (6,) or poses (N, 6)"),
        ([[0.0, 0.0, np.nan, 0.0, 0.0, 0.0]], "X: pose contains NaN or inf"),
    ],
)
def test_bad_poses_for_single_breaks(robot, P, message):
    with pytest.raises(InputError) as e:
        ws.single_breaks(robot, P)
    assert str(e.value).startswith(message), str(e.value)
