"""The forced-oscillation test as a virtual experiment: planned, flown wind-on and wind-off
with the tracking controller, reduced to the derivatives, against the aero file's values."""

from __future__ import annotations

import json
import math
import tomllib
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import pytest

from wdpss_opt.aero import default_data_file
from wdpss_opt.cli import main
from wdpss_opt.identify import Rig, identify, load_test, monte_carlo, plan_oscillation
from wdpss_opt.identify.reduction import in_out_of_phase

ROOT = Path(__file__).resolve().parents[1]
PITCH = ROOT / "problems" / "forced_oscillation_pitch.toml"
YAW = ROOT / "problems" / "forced_oscillation_yaw.toml"
QUIET = {"tension_noise": 0.0, "position_noise": 0.0, "attitude_noise": 0.0}
RAW = tomllib.loads(default_data_file().read_text())
PITCH_DAMPING = RAW["damping"]["Cmq"] + RAW["damping"]["Cmalphadot"]  # -16.587


@pytest.fixture(scope="module")
def pitch_quiet():
    """The shipped pitch test at 2 Hz (2 cycles after 1 discarded, 500 Hz, tare), noise off."""
    test = load_test(PITCH).replace(frequencies=(2.0,), **QUIET)
    rig = Rig(test)
    plan = plan_oscillation(test, 2.0, rig)
    return test, rig, plan, identify(test, plans=[plan], rig=rig)


def test_noise_off_pitch_recovers_the_derivatives_to_1e_3(pitch_quiet):
    test, rig, plan, result = pitch_quiet
    r = result.results[0]
    assert r.damping.truth == pytest.approx(PITCH_DAMPING, rel=1e-12)
    assert abs(r.damping.error) <= 1e-3 * abs(r.damping.truth)
    assert abs(r.static.error) <= 1e-3 * abs(r.static.truth)
    # the describing slope over +/-5 deg (-0.386) is not the local slope at 10 deg (-0.346):
    # the test measures the former, ~100 times more closely than they differ
    assert abs(r.static.truth - r.static.truth_local) > 100 * abs(r.static.error)
    # the motion flown is the test's: 10 +/- 5 deg, tensions of the plan within the limits
    assert math.degrees(r.amplitude) == pytest.approx(5.0, abs=0.01)
    assert math.degrees(r.mean) == pytest.approx(10.0, abs=0.01)
    g = rig.robot.geometry
    assert plan.tensions.min() >= g.tension_min.min() - 1e-6
    assert plan.tensions.max() <= g.tension_max.max() + 1e-6
    # the JSON entries carry the same numbers
    doc = result.to_dict()["derivatives"]
    assert doc["Cmq_plus_Cmalphadot"]["truth"] == pytest.approx(PITCH_DAMPING)
    assert doc["Cm_alpha"]["per_frequency"][0]["estimate"] == r.static.estimate


def test_changing_cmq_in_a_copy_moves_the_estimate_by_the_same_amount(pitch_quiet, tmp_path):
    """The same motion flown with Cmq - 5 in a copy of the aero file: the damping estimate
    moves by -5 (wind-on runs only; the tare is the same wind-off run for both)."""
    test, rig, plan, result = pitch_quiet
    text = default_data_file().read_text()
    assert text.count("\nCmq = -4.70\n") == 1
    copy = tmp_path / "f15_more_damping.toml"
    copy.write_text(text.replace("\nCmq = -4.70\n", "\nCmq = -9.70\n"))
    test2 = test.replace(aero_file=copy, tare=False)
    r2 = identify(test2, plans=[plan], rig=Rig(test2, robot=rig.robot)).results[0]
    base = result.results[0]
    omega, k = 2 * math.pi * 2.0, rig.aero.chord / (2 * test.wind_speed)
    K_base = in_out_of_phase(base.on, None, omega, k)[0]
    assert r2.damping.truth == pytest.approx(PITCH_DAMPING - 5.0)
    assert r2.damping.estimate - K_base[1] == pytest.approx(-5.0, abs=5e-3)
    # the static slope does not move
    assert r2.static.estimate == pytest.approx(K_base[0], abs=1e-4)


def test_noise_off_yaw_recovers_cn_beta_and_cnr_to_1e_3():
    """Yaw at alpha 0, 3 Hz, one cycle after one discarded, 300 Hz. The truths are the file's:
    Cn at beta 9 deg over 9 deg (the linear beta law) and Cnr (the model has no Cn_beta_dot)."""
    test = load_test(YAW).replace(frequencies=(3.0,), cycles=1, control_rate=300.0, **QUIET)
    r = identify(test).results[0]
    lat = RAW["lateral"]
    assert r.static.truth == pytest.approx(lat["Cn"][0] / math.radians(lat["beta_deg"]), rel=1e-6)
    assert r.damping.truth == pytest.approx(RAW["damping"]["Cnr"], rel=1e-12)
    assert abs(r.static.error) <= 1e-3 * abs(r.static.truth)
    assert abs(r.damping.error) <= 1e-3 * abs(r.damping.truth)


def test_monte_carlo_95_percent_intervals_hold_the_truth():
    """100 seeds with the shipped noise (load cells 0.1 N, pose 0.02 mm and 0.01 deg), each
    its own wind-on run and tare: 3 Hz, one cycle after a quarter, 200 Hz (short runs: the
    noise, not the start transient, sets the intervals). The intervals hold the truth in at
    least 90 of 100 (measured: 94 and 95), the reported stderr matches the seed-to-seed
    scatter (measured ratios 1.04 and 1.09) and the mean lies within its own scatter."""
    test = load_test(PITCH).replace(
        frequencies=(3.0,), cycles=1, discard_cycles=0.25, control_rate=200.0
    )
    with ProcessPoolExecutor(2) as ex:
        mc = monte_carlo(test, range(100), executor=ex, chunks=2)
    assert mc.seeds == tuple(range(100)) and len(mc.runs) == 100
    for j in range(2):
        s = mc.summary(j)
        assert s["covered"] >= 90, s
        assert 0.75 < s["scatter"] / s["mean_stderr"] < 1.3, s
        # no bias beyond the scatter of the mean
        assert abs(s["mean"] - s["truth"]) < 3.5 * s["scatter"] / math.sqrt(100), s
    # every seed is a different experiment
    assert len({r.combined[1].estimate for r in mc.runs}) == 100


def _quick_file(tmp_path) -> Path:
    """A short noise-off forced-oscillation test file (one 3 Hz cycle at 200 Hz)."""
    data = tomllib.loads(PITCH.read_text())
    data.update(
        geometry=str(ROOT / "problems" / "wdpss8_paper.toml"),
        frequencies_hz=[3.0],
        cycles=1,
        discard_cycles=0.5,
        control_rate_hz=200.0,
        noise={"tension_N": 0.0, "position_mm": 0.0, "attitude_deg": 0.0},
    )
    lines = [f"{k} = {json.dumps(v)}" for k, v in data.items() if not isinstance(v, dict)]
    lines += ["[noise]"] + [f"{k} = {v}" for k, v in data["noise"].items()]
    path = tmp_path / "quick.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def test_cli_identify_writes_json_and_plots(tmp_path, capsys):
    """``wdpss-opt identify`` on a short noise-off test with ``--seeds 2`` (two processes):
    the JSON's estimates meet the aero file's values, and the two seeds, which change only the
    noise, agree exactly."""
    path = _quick_file(tmp_path)
    out = tmp_path / "out" / "pitch.json"
    args = ["identify", str(path), "--json", str(out), "--plot", str(tmp_path / "p")]
    assert main([*args, "--seeds", "2"]) == 0
    text = capsys.readouterr().out
    doc = json.loads(out.read_text())
    d = doc["derivatives"]
    assert d["Cmq_plus_Cmalphadot"]["truth"] == pytest.approx(PITCH_DAMPING)
    for name in ("Cm_alpha", "Cmq_plus_Cmalphadot"):
        e = d[name]
        assert abs(e["estimate"] - e["truth"]) <= 1e-3 * abs(e["truth"])
        assert e["ci95"][0] < e["estimate"] < e["ci95"][1]
        assert [p["frequency_hz"] for p in e["per_frequency"]] == [3.0]
        assert f"{e['estimate']:.4f}" in text
        mc = doc["monte_carlo"][name]
        assert mc["estimates"] == [e["estimate"]] * 2 and mc["covered"] == 2
    assert doc["monte_carlo"]["seeds"] == [0, 1] and "in 2 of 2" in text
    for suffix in ("hysteresis", "derivatives"):
        png = tmp_path / f"p_{suffix}.png"
        assert png.read_bytes()[:4] == b"\x89PNG" and png.stat().st_size > 20_000


def test_cli_identify_names_the_file_that_failed_to_write(tmp_path, capsys, monkeypatch):
    """A write failing after the checks (disk full): the one-line error names the option and
    the file that failed, the second plot here, not --json (written fine) or the first plot."""
    from wdpss_opt.identify import plots

    def full(result, path):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(plots, "plot_derivatives", full)
    out, stem = tmp_path / "pitch.json", tmp_path / "p"
    args = ["identify", str(_quick_file(tmp_path)), "--json", str(out), "--plot", str(stem)]
    assert main([*args, "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err == f"error: --plot: writing {stem}_derivatives.png failed: No space left on device\n"
    assert json.loads(out.read_text())["derivatives"]


def test_cli_identify_bad_file_is_one_line_error(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    geometry = ROOT / "problems" / "wdpss8_paper.toml"
    text = PITCH.read_text().replace('"wdpss8_paper.toml"', json.dumps(str(geometry)))
    bad.write_text(text.replace('axis = "pitch"', 'axis = "roll"'))
    assert main(["identify", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err == f"error: {bad}: axis: must be one of pitch, yaw, got 'roll'\n"
