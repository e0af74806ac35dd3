"""A user's install: ``pip install .`` (not editable) into a fresh virtual environment, then every
command of the README's ``bash`` blocks, run from a folder outside the source tree that holds a
copy of ``problems/`` (as a user who copied the problem files would have).

What this catches and the editable install of the other tests cannot: files the package reads
from the source tree instead of from its own data (``importlib.resources``), package data
missing from the wheel, dependencies missing from ``pyproject.toml``, console scripts.

Skipped: the Quick start block (its two commands create a ``.venv`` of their own; the second is
the dev command ``pytest``/``ruff``, which CI runs). ``wdpss-opt bench`` needs the source tree
(``benchmarks/`` is not installed): it must fail with a one-line ``error:`` saying so.

Slow (a full install, about 50 s here, and the README commands, about 3 min on one core): marked
``slow``, and part of the default suite (``pytest -n 2``, CI). Deselect with ``-m "not slow"``.
The README's blocks run two at a time (the commands of one block in order), so that the test
takes about as long as its longest block when a core is free.
"""

from __future__ import annotations

import concurrent.futures
import json
import os
import re
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import casadi
import numpy as np
import pytest
from conftest import ROOT

from wdpss_opt.planning.compiled import platform_tag

pytestmark = pytest.mark.slow

README = (ROOT / "README.md").read_text()
TIMEOUT = 900  # s, for any one command (track --controller all takes about 2 min on one core)


# ------------------------------------------------------------------------------ the README
def _bash_blocks() -> list[list[str]]:
    """Commands of every ```bash block (comment and blank lines dropped), in README order."""
    blocks = re.findall(r"```bash\n(.*?)```", README, flags=re.S)
    return [
        [ln.strip() for ln in b.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
        for b in blocks
    ]


def _user_blocks() -> list[list[str]]:
    """The README's commands a user runs after installing: all but the Quick start block."""
    quick, *rest = _bash_blocks()
    assert len(quick) == 2 and all(c.startswith("python3 -m venv .venv") for c in quick)
    assert ".venv/bin/pip install -q . " in quick[0], "Quick start no longer installs '.'"
    assert "pytest" in quick[1] and "pytest" not in " ".join(sum(rest, []))
    return [b for b in rest if b]


def _readme_table1() -> dict[str, tuple[str, str]]:
    """README's Table 1 comparison: controller -> (mean, max) error at the 10 points, as written."""
    rows = re.findall(r"^\| ([^|]+?) \| ([0-9.e-]+) / ([0-9.e-]+) \|$", README, flags=re.M)
    table = {
        ("paper" if name.startswith("paper's") else name.split()[0]): (a, b) for name, a, b in rows
    }
    assert {"paper", "paper-pd", "pd-qp", "ctc", "mpc"} <= set(table), table
    return table


def _half_ulp(written: str) -> float:
    """Half a unit in the last written digit: '0.042' -> 5e-4, '1.3e-4' -> 5e-6, '5' -> 0.5."""
    mant, _, exp = written.lower().partition("e")
    decimals = len(mant.partition(".")[2])
    return 0.5 * 10.0 ** (-decimals + (int(exp) if exp else 0))


# ------------------------------------------------------------------------------ install
def _install(base: Path) -> dict:
    """A fresh venv with the project installed (not editable) and a user folder to work in."""
    # build from a copy of what the build reads (pyproject, README, the package), so that the
    # setuptools build (build/, *.egg-info) stays out of the source tree and no stale build/lib
    # of the source tree gets into the wheel
    src = base / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(ROOT / name, src / name)
    shutil.copytree(
        ROOT / "wdpss_opt", src / "wdpss_opt", ignore=shutil.ignore_patterns("__pycache__")
    )
    venv = base / "venv"
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    env.update(
        PATH=f"{venv / 'bin'}{os.pathsep}{env.get('PATH', '')}",
        VIRTUAL_ENV=str(venv),
        MPLBACKEND="Agg",
        PYTHONNOUSERSITE="1",
    )
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=TIMEOUT)
    pip = subprocess.run(
        [str(venv / "bin" / "pip"), "install", "-q", str(src)],
        env=env,
        capture_output=True,
        text=True,
        timeout=TIMEOUT,
    )
    assert pip.returncode == 0, pip.stdout + pip.stderr
    work = base / "user"
    work.mkdir()
    shutil.copytree(ROOT / "problems", work / "problems")
    return {"venv": venv, "env": env, "work": work}


def _run(user: dict, command: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        ["bash", "-o", "pipefail", "-c", command],
        cwd=user["work"],
        env=user["env"],
        capture_output=True,
        text=True,
        timeout=TIMEOUT,
    )


def _python(user: dict, code: str) -> str:
    proc = subprocess.run(
        [str(user["venv"] / "bin" / "python"), "-c", code],
        cwd=user["work"],
        env=user["env"],
        capture_output=True,
        text=True,
        timeout=TIMEOUT,
    )
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


# ------------------------------------------------------------------------------ checks
def _number(pattern: str, text: str) -> float:
    m = re.search(pattern, text)
    assert m, f"{pattern!r} not in the output:\n{text}"
    return float(m.group(1))


def _png(path: Path) -> None:
    assert path.is_file(), f"{path.name} was not written"
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000, path


def _check_plan_sweep(out: str, work: Path) -> None:
    # duration of a ramp-cruise-ramp sweep: angle / cruise rate + one ramp (README: 11.005 s)
    sw = tomllib.loads((work / "problems" / "sweep_paper.toml").read_text())["sweep"]
    T = np.radians(sw["end_deg"] - sw["start_deg"]) / sw["rate"] + sw["ramp"]
    assert _number(r"duration: ([\d.]+) s", out) == pytest.approx(round(T, 3), abs=1e-9)
    assert round(T, 3) == 11.005
    assert round(_number(r"tension: peak ([\d.]+) N", out), 1) == 125.9  # README
    assert round(_number(r"minimum ([\d.]+) N", out), 1) == 54.2  # README
    assert "limits 1..200 N" in out
    # the fresh install plans with the compiled kernels shipped in the wheel (no compile step)
    manifest = json.loads((ROOT / "wdpss_opt/data/kernels/kernels.json").read_text())
    if any(e["casadi"] == casadi.__version__ and e["platform"] == platform_tag() for e in manifest):
        assert "(shipped compiled kernels)" in out
    _png(work / "sweep_paper.png")


def _check_plan_dwell(out: str, work: Path) -> None:
    sc = tomllib.loads((work / "problems" / "sweep_paper_dwell.toml").read_text())["sweep"]
    p = np.load(work / "dwell.npz")
    assert _number(r"duration: ([\d.]+) s", out) == pytest.approx(p["t"][-1], abs=5e-4)
    pitch = np.degrees(p["X"][:, 4])
    # every point held still for `hold` seconds, within the file's tolerances (+ IPOPT's: the
    # minimum-time moves put the interior holds on the edge of the angle band)
    for angle in sc["angles_deg"]:
        held = (np.abs(pitch - angle) <= sc["angle_tolerance_deg"] + 1e-6) & (
            np.abs(p["Xd"]).max(axis=1) <= sc["still_tolerance"] + 1e-9
        )
        assert held.any(), angle
        assert p["t"][held].max() - p["t"][held].min() >= sc["hold"] - 1e-9, angle
    assert p["tensions"].min() >= 1.0 - 1e-6 and p["tensions"].max() <= 200.0 + 1e-6
    _png(work / "dwell.png")


def _check_workspace(out: str, work: Path) -> None:
    wind0, wind = out.split("wind 28.8 m/s")
    for axis in ("roll", "pitch", "yaw"):  # README: (-90, 90) wind off
        lo = _number(rf"{axis}\s+\((-[\d.]+),", wind0)
        hi = _number(rf"{axis}\s+\(-[\d.]+, \+([\d.]+)\)", wind0)
        assert (lo, hi) == (-90.0, 90.0), axis
    lo = _number(r"pitch\s+\((-[\d.]+),", wind)
    hi = _number(r"pitch\s+\(-[\d.]+, \+([\d.]+)\)", wind)
    assert (round(lo, 1), round(hi, 1)) == (-80.6, 80.6)  # README: (-80.6, 80.6) at 28.8 m/s
    _png(work / "ws.png")


def _check_table1(out: str, work: Path) -> None:
    rows = {}
    for ln in out.replace("(deg)", "").splitlines():
        name, *vals = ln.split() or [""]
        if vals and all(re.fullmatch(r"-?\d+(\.\d+)?", v) for v in vals):
            rows[name] = np.array(vals, dtype=float)
    np.testing.assert_array_equal(rows["beta_d"], np.arange(-45, 46, 10))
    # the paper's Table 1 row (measured attack angles under its PD law)
    np.testing.assert_array_equal(rows["paper"][:10], [-43, -36, -20, -17, -2, 3, 12, 23, 31, 40])
    for name, (mean, peak) in _readme_table1().items():
        e = np.abs(rows[name][:10] - rows["beta_d"])
        # the printed mean / max columns are the errors of the printed row (4 decimals)
        np.testing.assert_allclose(rows[name][10:], [e.mean(), e.max()], atol=1e-4)
        # and they are the README's figures, to the README's precision (+ the printed one)
        for got, written in zip(rows[name][10:], (mean, peak), strict=True):
            assert abs(got - float(written)) <= _half_ulp(written) + 5e-5, (name, got, written)


def _check_track_robust(out: str, work: Path) -> None:
    r = np.load(work / "mpc.npz")
    err = np.degrees(np.abs(r["X"][:, 4] - r["X_ref"][:, 4]))  # attack angle error, whole sweep
    assert _number(r"attack-angle error max ([\d.]+) deg", out) == pytest.approx(err.max(), 1e-3)
    assert round(err.max(), 3) <= 0.016  # README: within 0.016 deg over the whole sweep
    assert int(r["slack_events"]) == 0 and "slack events 0" in out  # README: no slack event
    assert r["tensions"].min() >= 1.0 - 1e-6 and r["tensions"].max() <= 200.0 + 1e-6
    _png(work / "mpc.png")


def _check_codegen(out: str, work: Path) -> None:
    assert (work / "build" / "wdpss8" / "example").is_file()
    assert (work / "build" / "wdpss8" / "libwdpss.a").is_file()


def _check_example(out: str, work: Path) -> None:
    """Eight 'length tension' lines for X = (0, 0, 1, 0, 0, 0), checked from the geometry file."""
    geo = tomllib.loads((work / "problems" / "wdpss8_paper.toml").read_text())
    base = np.array([w["base"] for w in geo["wires"]])
    attach = np.array([w["attach"] for w in geo["wires"]])  # body frame; R = I at this pose
    r = np.array([0.0, 0.0, 1.0])
    vals = np.array([ln.split() for ln in out.split("\n") if ln.strip()], dtype=float)
    assert vals.shape == (8, 2), out
    lengths, t = vals[:, 0], vals[:, 1]
    d = base - (r + attach)  # from the model joint to the base point
    np.testing.assert_allclose(lengths, np.linalg.norm(d, axis=1), rtol=0, atol=1e-12)
    # the tensions hold the model: sum t_i u_i + m g = 0, sum b_i x t_i u_i = 0 (com at origin)
    u = d / np.linalg.norm(d, axis=1)[:, None]
    A = np.vstack([u.T, np.cross(attach, u).T])
    w_grav = np.r_[geo["platform"]["mass"] * np.array(geo["gravity"]), 0.0, 0.0, 0.0]
    np.testing.assert_allclose(A @ t + w_grav, 0.0, atol=1e-8)
    act = geo["actuators"]
    assert t.min() >= act["tension_min"] - 1e-9 and t.max() <= act["tension_max"] + 1e-9


def _check_view(out: str, work: Path) -> None:
    # pitch 45 deg: the nose wire closest to the nose tip (docs/interference.md: 5.15 mm)
    assert round(_number(r"smallest clearance ([\d.]+) mm", out), 2) == 5.15
    assert "wire 1 (1 bottom-nose) - shape 'nose tip'" in out
    _png(work / "rig.png")


def _check_workspace_clearance(out: str, work: Path) -> None:
    for axis, v in (("roll", 38.4), ("pitch", 45.8), ("yaw", 11.5)):  # README
        lo = _number(rf"{axis}\s+\((-[\d.]+),", out)
        hi = _number(rf"{axis}\s+\(-[\d.]+, \+([\d.]+)\)", out)
        assert (round(lo, 1), round(hi, 1)) == (-v, v), axis
    assert "interference: wire 1 (1 bottom-nose) - shape 'nose tip'" in out


def _check_workspace_fault_tolerant(out: str, work: Path) -> None:
    """README: no attitude of the paper rig survives every single wire break, wind off or on."""
    assert out.count("surviving any single wire break") == 2, out  # wind 0 and 28.8 m/s
    for axis in ("roll", "pitch", "yaw"):
        assert len(re.findall(rf"{axis}\s+no feasible pose at attitude 0", out)) == 2, out
    assert out.count("survives 0 of 8 breaks") == 6, out


def _check_wire_break(out: str, work: Path) -> None:
    """README: wire 1 breaks at 10.76 s, detected within 9 ms, and the paper rig is lost."""
    assert "fault: wire 1 break at 10.76 s: lost" in out, out
    assert _number(r"detection delay (\d+) ms", out) <= 9, out
    assert "no holdable attitude" in out, out


def _check_modes(out: str, work: Path) -> None:
    """README: the rig's lowest mode 32.4 Hz at home, the sting's 15.1 Hz."""
    rig, sting = re.search(r"lowest frequency \(Hz\)\s+([\d.]+)\s+([\d.]+)", out).groups()
    assert (round(float(rig), 1), round(float(sting), 1)) == (32.4, 15.1), out
    assert "WITHIN" not in out.split("rigid-body modes:")[1].splitlines()[0]  # no lock-in
    _png(work / "modes.png")


def _check_identify(out: str, work: Path) -> None:
    """README: the combined estimates' 95 % intervals hold the truths; the JSON has them."""
    for name in ("Cm_alpha", "Cmq_plus_Cmalphadot"):
        row = re.search(rf"{name}\s+all\s+(\S+)\s+\[\s*(\S+),\s*(\S+)\]\s+(\S+)", out)
        est, lo, hi, truth = (float(v) for v in row.groups())
        assert lo <= truth <= hi and lo <= est <= hi, out
    d = json.loads((work / "pitch.json").read_text())["derivatives"]
    s = d["Cmq_plus_Cmalphadot"]
    assert s["truth"] == pytest.approx(-4.70 - 11.887, abs=1e-9)  # the shipped file's sum
    assert s["ci95"][0] <= s["truth"] <= s["ci95"][1] and s["stderr"] > 0


CHECKS = {
    "wdpss-opt plan problems/sweep_paper.toml": _check_plan_sweep,
    "wdpss-opt plan problems/sweep_paper_dwell.toml --out dwell.npz": _check_plan_dwell,
    "wdpss-opt workspace problems/wdpss8_paper.toml --wind 28.8 --plot ws.png": _check_workspace,
    "wdpss-opt workspace problems/wdpss8_paper.toml --wind 28.8 --fault-tolerant --no-maps": (
        _check_workspace_fault_tolerant
    ),
    "wdpss-opt track problems/track_paper.toml --controller all": _check_table1,
    "wdpss-opt track problems/track_paper_robust.toml --controller mpc --plot mpc.png "
    "--out mpc.npz": _check_track_robust,
    "wdpss-opt track problems/track_wire_break.toml --controller ctc": _check_wire_break,
    "wdpss-opt codegen problems/wdpss8_paper.toml -o build/wdpss8 --build": _check_codegen,
    'echo "0 0 1 0 0 0  0 0 0 0 0 0" | build/wdpss8/example': _check_example,
    "wdpss-opt view problems/wdpss8_paper.toml --attitude 0 45 0 --out rig.png": _check_view,
    "wdpss-opt workspace problems/wdpss8_paper.toml --clearance 0.005 --no-maps": (
        _check_workspace_clearance
    ),
    "wdpss-opt modes problems/wdpss8_paper.toml --sting problems/sting_paper.toml "
    "--plot modes.png": _check_modes,
    "wdpss-opt identify problems/forced_oscillation_pitch.toml --json pitch.json": _check_identify,
}


def _command(line: str) -> str:
    return line.split(" #")[0].strip()


# ------------------------------------------------------------------------------ tests
def test_every_readme_command_has_a_check():
    commands = [_command(c) for b in _user_blocks() for c in b]
    assert sorted(commands) == sorted(CHECKS), "add a check for each new README command"


def _check_installed_package(user: dict) -> None:
    """wdpss_opt comes from the venv, not the source tree, and its data files are in the wheel."""
    out = _python(
        user,
        "import wdpss_opt, importlib.resources as r; print(wdpss_opt.__file__); "
        "d = r.files('wdpss_opt').joinpath('data'); "
        "print(*(d.joinpath(*n.split('/')).is_file() for n in "
        "('table1_paper.csv', 'f15_aero.toml', 'codegen/example.c')))",
    )
    where, data = out.splitlines()
    assert Path(where).is_relative_to(user["venv"]) and not Path(where).is_relative_to(ROOT)
    assert data.split() == ["True", "True", "True"], f"package data missing from the wheel: {data}"
    table = _python(
        user,
        "import importlib.resources as r; "
        "print(r.files('wdpss_opt').joinpath('data', 'table1_paper.csv').read_text(), end='')",
    )
    assert table == (ROOT / "wdpss_opt" / "data" / "table1_paper.csv").read_text()


def _check_bench(user: dict) -> None:
    """Without the source tree, bench fails with one line 'error: ...' saying what it needs."""
    proc = _run(user, "wdpss-opt bench --quick")
    assert "Traceback" not in proc.stderr, proc.stderr
    assert proc.returncode == 2 and proc.stdout == "", (proc.returncode, proc.stdout)
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
    assert "source tree" in lines[0] and "clone" in lines[0], lines[0]


def test_user_install_runs_the_readme(tmp_path):
    """One test (one install: a module fixture would install once per xdist worker)."""
    user = _install(tmp_path)
    failures = []

    def check(what: str, fn, *args) -> None:
        try:
            fn(*args)
        except AssertionError as exc:
            failures.append(f"{what}: {exc}")

    check("installed package", _check_installed_package, user)
    check("wdpss-opt bench", _check_bench, user)

    def block(commands: list[str]) -> list[tuple[str, subprocess.CompletedProcess]]:
        return [(c, _run(user, c)) for c in commands]

    # two blocks at a time, the longest (tracking: every controller simulated) first
    blocks = sorted(_user_blocks(), key=lambda b: not any(" track " in c for c in b))
    with concurrent.futures.ThreadPoolExecutor(max_workers=2) as pool:
        done = [r for rs in pool.map(block, blocks) for r in rs]
    for line, proc in done:
        text = proc.stdout + proc.stderr
        if proc.returncode != 0 or "Traceback" in text:
            failures.append(f"$ {line}\nexit {proc.returncode}\n{text[-3000:]}")
        else:
            check(f"$ {line}", CHECKS[_command(line)], proc.stdout, user["work"])
    assert not failures, "\n\n".join(failures)
