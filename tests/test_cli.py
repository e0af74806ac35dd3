"""The command line: info prints the home lengths of the paper rig; errors are one clean line."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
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
    # natural frequencies at home: those of robot.modes at the static tensions (2 decimals)
    from wdpss_opt.tension import distribute

    line = next(x for x in out.splitlines() if "natural frequencies at home" in x)
    freqs = [float(v) for v in line.split(":")[1].removesuffix(" Hz").split(",")]
    modes = robot.modes(robot.home, distribute(robot, robot.home).tensions)
    np.testing.assert_allclose(freqs, modes.frequencies_hz, atol=0.006)
    assert "EA 45 kN" in out


def test_bad_file_is_one_line_error(tmp_path):
    bad = tmp_path / "rig.toml"
    bad.write_text('name = "x"\n')
    proc = subprocess.run(
        [sys.executable, "-m", "wdpss_opt.cli", "info", str(bad)], capture_output=True, text=True
    )
    assert proc.returncode == 2
    assert proc.stderr.startswith("error: ") and "missing key" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_view_prints_the_smallest_clearances_and_writes_the_picture(tmp_path, capsys, robot):
    out = tmp_path / "rig.png"
    assert main(["view", str(PAPER), "--attitude", "0", "45", "0", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    X = robot.home.copy()
    X[4] = np.deg2rad(45.0)
    expected = robot.clearances(X).smallest(5)
    printed = [
        (float(a), b.strip()) for a, b in (ln.split(" mm  ", 1) for ln in text.splitlines()
                                            if " mm  " in ln)
    ]  # fmt: skip
    assert len(printed) == 5
    for (v, label), (ve, le) in zip(printed, expected, strict=True):
        assert v == pytest.approx(1e3 * ve, abs=0.006) and label == le
    assert out.stat().st_size > 10_000 and out.read_bytes()[:4] == b"\x89PNG"


def test_workspace_with_clearance_names_the_interfering_pair(capsys):
    assert main(["workspace", str(PAPER), "--clearance", "--no-maps", "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "clearance >= 5 mm" in text
    assert "interference: wire 1 (1 bottom-nose) - shape 'nose tip'" in text
    # the pitch range ends where the exact clearance of that pair crosses 5 mm
    from wdpss_opt import Robot

    robot = Robot.from_file(PAPER)
    hi = float(text.split("pitch  (")[1].split(",")[1].split(")")[0])
    X = np.tile(robot.home, (2, 1))
    X[:, 4] = np.deg2rad([hi - 0.01, hi + 0.01])
    c = robot.clearances(X).minimum
    assert c[0] > 0.005 > c[1]
    assert main(["workspace", str(PAPER), "--clearance", "-1", "--no-maps", "--quiet"]) == 2


def test_plan_animate_writes_one_frame_per_tenth_of_a_second(tmp_path, capsys):
    from conftest import PROBLEMS
    from PIL import Image

    gif = tmp_path / "osc.gif"
    args = ["plan", str(PROBLEMS / "oscillation_pitch.toml"), "--intervals", "10", "--no-plot"]
    assert main([*args, "--animate", str(gif), "--quiet"]) == 0
    with Image.open(gif) as im:
        assert im.n_frames == 11  # 1 s at 10 frames per second, both ends
    assert main([*args, "--animate", str(tmp_path / "osc.avi")]) == 2  # refused before the solve
    assert "write a .gif or an .mp4" in capsys.readouterr().err


@pytest.mark.parametrize(
    "argv",
    [
        ["--attitude", "0", "nan", "0"],
        ["--attitude", "0", "200", "0"],
        ["--position", "0", "0", "1e9"],
        ["--top", "0"],
        ["--out", ""],
    ],
)
def test_view_bad_arguments_are_one_line_errors(argv, capsys):
    assert main(["view", str(PAPER), *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1


def test_a_command_imports_only_its_own_module():
    """``wdpss-opt plan --help`` registers the plan command alone: the controllers, the code
    generator and the other commands' modules are not imported (they cost about a second on
    every call); ``wdpss-opt --help`` and a mistyped command still list every command."""
    probe = (
        "import sys; from wdpss_opt.cli import build_parser, _COMMANDS; "
        "p = build_parser(['plan', '--help']); "
        "print(sorted(m for m in sys.modules if m.startswith('wdpss_opt.')))"
    )
    out = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, check=True
    ).stdout
    loaded = eval(out)  # noqa: S307 - our own printed list
    assert "wdpss_opt.commands.plan" in loaded
    for heavy in ("wdpss_opt.control.mpc", "wdpss_opt.codegen", "wdpss_opt.commands.track"):
        assert heavy not in loaded, (heavy, loaded)
    from wdpss_opt.cli import _COMMANDS, build_parser

    for argv in (None, ["--help"], ["plam", "x"]):
        parser = build_parser(argv)
        sub = next(a for a in parser._actions if a.dest == "command")
        assert list(sub.choices) == list(_COMMANDS)
    proc = subprocess.run(
        [sys.executable, "-m", "wdpss_opt.cli", "plam", "x"], capture_output=True, text=True
    )
    assert proc.returncode == 2 and "invalid choice: 'plam'" in proc.stderr
    assert all(f"'{c}'" in proc.stderr for c in _COMMANDS)
