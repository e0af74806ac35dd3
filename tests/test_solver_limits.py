"""Time limits and progress of planner solves (issue 16): bounded, reported, never silent.

The references are independent of the code under test: IPOPT's own iteration count and
infeasibilities against what the iteration callback saw, IPOPT's own ``max_wall_time`` status,
the final plan's objective and constraint violation against the last iterate, the KKT
stationarity of a converged solution, and the closed-form peak rate of a ramp-ramp reference.
"""

from __future__ import annotations

import io
import math
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from wdpss_opt.cli import main
from wdpss_opt.errors import InputError, ScenarioError, SolverError
from wdpss_opt.planning import Planner, SolveTimeout
from wdpss_opt.planning import planner as planner_module
from wdpss_opt.planning.guess import initial_guess
from wdpss_opt.planning.problem import cruise, guess_duration
from wdpss_opt.planning.progress import Iterate, StderrProgress
from wdpss_opt.scenario import MAX_TIME_DEFAULT, load_scenario, ramp_motion

PROBLEMS = Path(__file__).resolve().parents[1] / "problems"
K = 30  # a small grid: the paper sweep in 15 iterations, about 2 s


@pytest.fixture(scope="module")
def paper():
    return load_scenario(PROBLEMS / "sweep_paper.toml")


@pytest.fixture(scope="module")
def planner(paper):
    return Planner(paper, intervals=K)


@pytest.fixture(scope="module")
def converged(planner):
    """A cold solve with every iterate recorded."""
    seen: list[Iterate] = []
    p = planner.solve(warm=False, progress=seen.append)
    return p, seen


def test_default_and_field(paper):
    assert paper.solver.max_time == MAX_TIME_DEFAULT == 180.0
    assert paper.replace({"solver.max_time_s": 5}).solver.max_time == 5.0
    for bad in (0.0, -1.0, math.nan, math.inf, "60", 1e7):
        with pytest.raises(ScenarioError) as info:
            paper.replace({"solver.max_time_s": bad})
        assert info.value.field == "solver.max_time_s"


def test_progress_hook_sees_every_ipopt_iteration(converged):
    p, seen = converged
    st = p.stats
    # iteration 0 (the start) and then one call per IPOPT iteration
    assert [it.iteration for it in seen] == list(range(st["iterations"] + 1))
    assert all(b.elapsed >= a.elapsed for a, b in zip(seen, seen[1:], strict=False))
    last = seen[-1]
    assert last.objective == st["objective"]  # the solution is the last iterate
    assert last.inf_pr == pytest.approx(st["max_violation"], rel=1e-9, abs=1e-15)
    # at the optimum the Lagrangian's gradient vanishes; at the start it does not
    assert last.inf_du < 1e-6 and seen[1].inf_du > 1e3 * last.inf_du
    assert st["time_limit"] == MAX_TIME_DEFAULT


def test_time_limit_stops_ipopt_and_says_where(planner):
    seen: list[Iterate] = []

    def slow(it: Iterate) -> None:  # 0.1 s more an iteration: the limit falls mid-solve
        seen.append(it)
        time.sleep(0.1)

    limit = 1.0
    with pytest.raises(SolveTimeout) as info:
        planner.solve(warm=False, max_time=limit, progress=slow)
    exc = info.value
    assert isinstance(exc, SolverError) and exc.stage == "ipopt"
    assert exc.limit == limit and exc.elapsed >= limit
    # IPOPT's own count against the callback's
    assert exc.iterations == len(seen) - 1 >= 1
    assert math.isfinite(exc.inf_pr) and math.isfinite(exc.inf_du)
    msg = str(exc)
    for words in ("time limit", f"limit of {limit:g} s", "solver.max_time_s", "--max-time"):
        assert words in msg, msg
    assert f"{exc.iterations} iterations" in msg
    # IPOPT's own (unscaled) dual infeasibility of the last iterate is the callback's, computed
    # from the iterate and the NLP's gradient and Jacobian
    assert seen[-1].inf_du == pytest.approx(exc.inf_du, rel=1e-6)
    # the planner still works afterwards (the monitor let go of the run), in more iterations
    full = planner.solve(warm=False).stats
    assert full["success"] and exc.iterations < full["iterations"]


def test_time_limit_counts_from_the_start_of_plan(planner):
    # a plan that started 10 s ago with a 5 s limit stops before IPOPT runs
    with pytest.raises(SolveTimeout) as info:
        planner.solve(max_time=5.0, started=time.perf_counter() - 10.0)
    assert info.value.stage == "build" and info.value.elapsed >= 10.0
    assert "before the solve started" in str(info.value)


def test_ipopt_max_wall_time_is_set_and_named(paper, planner):
    """IPOPT's own wall-time limit: a solver built with 1 ms stops on it (its own status), and
    the planner turns that status into SolveTimeout."""
    nlp, so = planner.nlp, paper.solver
    solver, _ = nlp.solver("ipopt", False, {}, so.max_iter, so.tol, False, "custom", 1e-3)
    lay = planner.layout
    T = [guess_duration(ph) for ph in lay.phases]
    data = planner_module._bounds(paper, lay, nlp, T)
    x0 = np.clip(initial_guess(paper, lay, nlp, T), data["lbx"], data["ubx"])
    keys = ("lbx", "ubx", "lbg", "ubg", "p")
    solver(x0=x0, **{k: data[k] for k in keys})
    st = solver.stats()
    assert st["return_status"] == "Maximum_WallTime_Exceeded"
    run = SimpleNamespace(stopped=False, iterations=0)
    with pytest.raises(SolveTimeout) as info:
        planner_module._check_time(paper, st, run, 1e-3, time.perf_counter(), "ipopt")
    assert info.value.iterations == st["iter_count"]
    assert info.value.inf_pr == st["iterations"]["inf_pr"][-1]


@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf, True, "5"])
def test_max_time_in_code_is_checked(planner, bad):
    with pytest.raises(InputError, match="max_time"):
        planner.solve(max_time=bad)


def _fake(iteration: int, elapsed: float) -> Iterate:
    run = SimpleNamespace(limit=10.0, primal=lambda arg: 1e-3, dual=lambda arg: 2.0)
    return Iterate(iteration, elapsed, [None, 1.5], run)


def test_stderr_progress_line():
    out = io.StringIO()
    bar = StderrProgress(out, after=2.0, every=0.25)
    bar(_fake(1, 0.5))  # quiet during the first 2 s
    bar.close()
    assert out.getvalue() == ""
    bar(_fake(5, 2.1))
    bar(_fake(6, 2.2))  # within 0.25 s of the last line: not redrawn
    bar(_fake(9, 2.4))
    bar.close()
    line = "  solving: iteration {}, objective 1.5, primal inf 0.001, dual inf 2, {} s of 10 s"
    assert out.getvalue() == (
        "\r" + line.format(5, "2.1") + "\033[K" + "\r" + line.format(9, "2.4") + "\033[K\n"
    )


def test_cli_max_time_flag(capsys):
    sweep = str(PROBLEMS / "sweep_paper.toml")
    for bad in ("0", "-3", "nan", "inf"):
        assert main(["plan", sweep, "--no-plot", "--max-time", bad]) == 2
        assert "--max-time: must be > 0" in capsys.readouterr().err
    # a limit no plan can meet: the one-line error, not a traceback
    assert main(["plan", sweep, "--no-plot", "--intervals", str(K), "--max-time", "1e-9"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: time limit:") and "--max-time" in err


def test_overlapping_ramps_say_cruise_is_never_reached(tmp_path, capsys, paper):
    # 90 deg at 1e300 rad/s with 1 s ramps: a 1 s ramp-ramp move, peak rate 2 |delta| / T
    sw = paper.replace({"sweep.rate": 1e300}).sweep
    assert cruise(sw) is False and cruise(paper.sweep) is True
    T = sw.duration
    peak = 2 * abs(sw.angles[1] - sw.angles[0]) / T
    t = np.linspace(0.0, T, 20001)
    assert np.abs(ramp_motion(t, *sw.angles, T, sw.ramp)[1]).max() == pytest.approx(peak, 1e-6)
    scenario = tmp_path / "fast.toml"
    text = (PROBLEMS / "sweep_paper.toml").read_text().replace("rate = 0.157", "rate = 1e300")
    scenario.write_text(text.replace('"wdpss8_paper.toml"', f'"{PROBLEMS / "wdpss8_paper.toml"}"'))
    assert main(["plan", str(scenario), "--no-plot", "--intervals", str(K)]) == 0
    out = capsys.readouterr().out
    assert "rate: cruise 1e+300 rad/s never reached" in out
    shown = float(out.split("peak rate ")[1].split()[0])
    assert shown == pytest.approx(peak, rel=0.05)  # the plan follows the reference's peak


def test_identify_plans_use_the_time_limit_field():
    from wdpss_opt.identify import experiment
    from wdpss_opt.identify.testfile import load_test
    from wdpss_opt.planning import to_scenario

    test = load_test(PROBLEMS / "forced_oscillation_pitch.toml")
    robot = load_scenario(PROBLEMS / "sweep_paper.toml").robot
    sc = to_scenario(experiment._scenario(test, 1.0, robot.home))
    assert sc.solver.max_time == experiment.PLAN_WALL_TIME
    assert "max_wall_time" not in sc.solver.options
