"""scripts/tracking_figures.py (the study behind docs/tracking.md) in its quick CI form: every
part runs, writes its figures, and the numbers it reports are those of a direct run."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
from conftest import PROBLEMS, ROOT

from wdpss_opt.studies import load_tracking, run, summarise


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("figures")
    env = dict(os.environ, MPLBACKEND="Agg")
    proc = subprocess.run(
        [
            sys.executable,
            str(ROOT / "scripts" / "tracking_figures.py"),
            "--quick",
            "--out",
            str(out),
            "--workers",
            "1",
        ],
        capture_output=True,
        text=True,
        env=env,
        timeout=900,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    return out, json.loads((out / "tracking_results.json").read_text())


def test_quick_form_writes_every_figure(quick):
    out, results = quick
    for tag in ("nominal", "robust", "large", "wind", "wind_bias"):
        assert (out / f"tracking_{tag}_errors.png").stat().st_size > 10_000
        assert set(results[tag]) >= {"paper-pd", "pd-qp", "ctc", "mpc"}
    for name in ("claim_gain", "claim_attachment", "monte_carlo"):
        assert (out / f"tracking_{name}.png").stat().st_size > 10_000
    assert len(results["monte_carlo"]["ctc"]) == 2


def test_quick_numbers_are_those_of_a_direct_run(quick):
    _, results = quick
    from importlib import util

    spec = util.spec_from_file_location(
        "tracking_figures", ROOT / "scripts" / "tracking_figures.py"
    )
    mod = util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    setup = load_tracking(PROBLEMS / "track_paper.toml")
    s = summarise(run(setup, "ctc", duration=mod.QUICK_DURATION), setup.reference)
    got = results["nominal"]["ctc"]
    for key in ("max_attack_error_deg", "max_position_error_mm", "min_tension", "max_tension"):
        assert got[key] == pytest.approx(s[key], rel=1e-9, abs=1e-12)
    # computed torque holds the paper sweep's start to well under 1e-3 deg (docs/tracking.md)
    assert got["max_attack_error_deg"] < 1e-3 and got["within_limits"]
