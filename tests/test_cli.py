"""The command line: info prints the home lengths of the paper rig; errors are one clean line."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
from conftest import PAPER

from wdpss_opt.cli import main


def test_info_prints_home_lengths(capsys, robot):
    assert main(["info", str(PAPER)]) == 0
    out = capsys.readouterr().out
    printed = [float(line.split()[-1]) for line in out.splitlines() if line.strip()[:1].isdigit()]
    np.testing.assert_allclose(printed, robot.lengths(robot.home), atol=5e-7)
    # the paper rig is symmetric: nose/tail wires 1.2606 m (sqrt(1 + 0.7675^2)), wing wires
    np.testing.assert_allclose(printed[0], np.hypot(1.0, 0.7675), atol=5e-7)
    np.testing.assert_allclose(printed[4], np.hypot(1.0, 0.6488), atol=5e-7)


def test_bad_file_is_one_line_error(tmp_path):
    bad = tmp_path / "rig.toml"
    bad.write_text('name = "x"\n')
    proc = subprocess.run(
        [sys.executable, "-m", "wdpss_opt.cli", "info", str(bad)], capture_output=True, text=True
    )
    assert proc.returncode == 2
    assert proc.stderr.startswith("error: ") and "missing key" in proc.stderr
    assert "Traceback" not in proc.stderr
