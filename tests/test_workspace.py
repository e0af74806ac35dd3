"""Workspace analysis: range ends checked by an independent LP, rank loss, CLI."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import LITERAL, PAPER
from scipy.optimize import linprog

from wdpss_opt import loads
from wdpss_opt import workspace as ws
from wdpss_opt.cli import main
from wdpss_opt.model import Robot


def _lp_feasible(robot, X, V, t_min, t_max) -> bool:
    """Independent check: full rank and some t in the limits balances gravity + aero."""
    A = robot.structure_matrix(X)
    s = np.linalg.svd(A, compute_uv=False)
    if s[-1] <= 1e-10 * s[0]:
        return False
    b = -(robot.gravity_wrench(X) + loads.aero_wrench(X, V))
    n = A.shape[1]
    res = linprog(np.zeros(n), A_eq=A, b_eq=b, bounds=[(t_min, t_max)] * n, method="highs")
    return res.status == 0


def _pose(robot, axis, deg):
    X = robot.home.copy()
    X[ws.AXES[axis]] = np.deg2rad(deg)
    return X


@pytest.fixture(scope="module")
def wind_off(robot):
    return ws.analyse(robot, 0.0, sweep_points=61, map_points=11, progress=False)


@pytest.fixture(scope="module")
def wind_on(robot):
    return ws.analyse(robot, 28.8, sweep_points=61, map_points=11, progress=False)


def test_wind_off_ranges_are_open_90_degree_intervals(robot, wind_off):
    ranks = {"roll": 5, "pitch": 3, "yaw": 4}
    for axis, s in wind_off.sweeps.items():
        assert s.range_deg == (-90.0, 90.0)
        for end in (s.lower, s.upper):
            assert f"A loses rank (rank {ranks[axis]}) at exactly" in end.reason
        assert not s.feasible[0] and not s.feasible[-1]  # exactly -90 and +90
        assert s.feasible[1:-1].all()
        for deg in (-89.99, 89.99):
            assert _lp_feasible(robot, _pose(robot, axis, deg), 0.0, 1.0, 200.0)
        assert np.isinf(s.cond[0]) and np.isfinite(s.cond[1:-1]).all()


def test_wind_on_range_ends_match_lp(robot, wind_on):
    """Each end found by bisection: just inside feasible, just outside not (independent LP)."""
    ended_early = 0
    for axis, s in wind_on.sweeps.items():
        for end, inward in ((s.lower, 1.0), (s.upper, -1.0)):
            if abs(end.angle_deg) == 90.0:
                assert "loses rank" in end.reason
                continue
            ended_early += 1
            assert "at t_max" in end.reason or "at t_min" in end.reason
            inside = _pose(robot, axis, end.angle_deg + inward * 0.01)
            outside = _pose(robot, axis, end.angle_deg - inward * 0.01)
            assert _lp_feasible(robot, inside, 28.8, 1.0, 200.0), (axis, end)
            assert not _lp_feasible(robot, outside, 28.8, 1.0, 200.0), (axis, end)
    assert ended_early >= 2  # wind shortens at least the pitch range
    lo, hi = wind_on.sweeps["pitch"].range_deg
    assert -89.0 < lo < -60.0 and 60.0 < hi < 89.0


def test_tighter_limits_shrink_the_range(robot):
    res = ws.analyse(robot, 0.0, t_min=1.0, t_max=10.0, sweep_points=61, maps=False, progress=False)
    lo, hi = res.sweeps["pitch"].range_deg
    assert -90.0 < lo and hi < 90.0
    for deg, want in ((lo + 0.01, True), (lo - 0.01, False), (hi - 0.01, True), (hi + 0.01, False)):
        assert _lp_feasible(robot, _pose(robot, "pitch", deg), 0.0, 1.0, 10.0) is want


def test_maps_agree_with_lp(robot, wind_on):
    for m in wind_on.maps.values():
        assert m.feasible.shape == (11, 11)
        assert 0.2 < m.feasible_fraction < 1.0
        for i, a1 in enumerate(m.angles1_deg):
            for j, a2 in enumerate(m.angles2_deg):
                X = robot.home.copy()
                X[ws.AXES[m.axes[0]]] = np.deg2rad(a1)
                X[ws.AXES[m.axes[1]]] = np.deg2rad(a2)
                assert m.feasible[i, j] == _lp_feasible(robot, X, 28.8, 1.0, 200.0), (a1, a2)
        assert np.all(m.margin[m.feasible] >= 0)
        assert np.all(np.isfinite(m.margin) | (m.margin == -np.inf))


def test_literal_geometry_holds_no_pose():
    lit = Robot.from_file(LITERAL)
    res = ws.analyse(lit, 0.0, sweep_points=31, map_points=7, progress=False)
    assert all(r is None for r in res.ranges().values())
    assert all(m.feasible_fraction == 0.0 for m in res.maps.values())
    assert "no feasible pose" in res.summary()


def test_cli_workspace(tmp_path, capsys):
    out = tmp_path / "ws.png"
    rc = main(
        ["workspace", str(PAPER), "--grid", "5", "--wind", "28.8", "--quiet", "--plot", str(out)]
    )
    text = capsys.readouterr().out
    assert rc == 0
    assert "wind 0 m/s" in text and "wind 28.8 m/s" in text
    assert "pitch  (-90.00, +90.00) deg" in text
    assert out.stat().st_size > 10_000
    assert (tmp_path / "ws_wind28.8.png").stat().st_size > 10_000
    assert main(["workspace", str(PAPER), "--grid", "1", "--quiet"]) == 2
    assert "--grid" in capsys.readouterr().err


# --------------------------------------------------------------------------- issue 11
BAD_OPTIONS = [
    (dict(sweep_points="many"), "sweep_points: expected an integer, got 'many'"),
    (dict(sweep_points=3.7), "sweep_points: expected an integer, got 3.7"),
    (dict(sweep_points=2), "sweep_points: must be within [3, 100001], got 2"),
    (dict(sweep_points=float("nan")), "sweep_points: expected an integer, got nan"),
    (dict(map_points=10**9), "map_points: must be within [2, 2001], got 1000000000"),
    (dict(wind_speed=float("nan")), "wind_speed: must be within [0, 10000], got nan"),
    (dict(wind_speed=1e300), "wind_speed: must be within [0, 10000], got 1e+300"),
    (dict(wind_speed="fast"), "wind_speed: expected a number, got 'fast'"),
    (dict(tol_deg=0.0), "tol_deg: must be within [1e-09, 90], got 0.0"),
    (dict(tol_deg=-1.0), "tol_deg: must be within [1e-09, 90], got -1.0"),
    (dict(t_max=1e20), "t_max: wire 1 has 1e+20 N, above the largest supported tension"),
    (dict(t_min="low"), "t_min: expected real numbers, got text"),
]


@pytest.mark.parametrize(("kw", "message"), BAD_OPTIONS)
def test_analyse_bad_options(robot, kw, message):
    """Issue 11: tol_deg <= 0 looped for ever, sweep_points 3.7 was truncated silently, text
    gave numpy's ValueError, wind 1e300 overflowed in linprog."""
    from wdpss_opt.errors import InputError

    with pytest.raises(InputError) as e:
        ws.analyse(robot, maps=False, progress=False, **kw)
    assert str(e.value).startswith(message), str(e.value)
