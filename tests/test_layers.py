"""The import-layer contracts of pyproject.toml ([tool.importlinter]) hold, and they bite.

CI runs ``lint-imports`` as well (.ci/run); this test makes ``pytest`` catch a violation too.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

from conftest import ROOT

_LINT = (
    "import sys; from importlinter.cli import lint_imports; "
    "sys.exit(lint_imports(config_filename='pyproject.toml', no_cache=True, no_logo=True))"
)


def _lint(folder: Path) -> subprocess.CompletedProcess:
    """lint-imports on the wdpss_opt package in `folder` (its cwd goes first on sys.path)."""
    return subprocess.run(
        [sys.executable, "-c", _LINT], cwd=folder, capture_output=True, text=True, timeout=300
    )


def test_import_layers_hold():
    proc = _lint(ROOT)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "Contracts: 2 kept, 0 broken." in proc.stdout


def test_layer_contracts_catch_violations(tmp_path):
    """A copy of the package with two planted imports: a leaf importing up, control -> sim."""
    shutil.copy2(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    pkg = tmp_path / "wdpss_opt"
    shutil.copytree(ROOT / "wdpss_opt", pkg, ignore=shutil.ignore_patterns("__pycache__"))
    (pkg / "errors.py").write_text((pkg / "errors.py").read_text() + "\nfrom . import planning\n")
    control = pkg / "control" / "__init__.py"
    control.write_text(control.read_text() + "\nfrom .. import sim\n")
    proc = _lint(tmp_path)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    out = proc.stdout
    assert "Contracts: 0 kept, 2 broken." in out, out
    assert "wdpss_opt.errors is not allowed to import wdpss_opt.planning" in out
    assert "wdpss_opt.control is not allowed to import wdpss_opt.sim" in out


def test_every_top_level_module_has_a_layer():
    """Exhaustive: a new module must be placed; and the layers list the issue's order."""
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]
    layers = next(c for c in cfg["contracts"] if c["type"] == "layers")
    assert layers["exhaustive"] is True and layers["containers"] == ["wdpss_opt"]
    rank = {
        name.strip(): k
        for k, layer in enumerate(reversed(layers["layers"]))
        for name in layer.split("|")
    }
    modules = {
        p.stem if p.is_file() else p.name
        for p in (ROOT / "wdpss_opt").iterdir()
        if (p.suffix == ".py" and p.stem != "__init__") or (p / "__init__.py").is_file()
    }
    assert modules == set(rank)
    order = [
        ("errors", "fields"),
        ("fields", "geometry"),
        ("rotations", "geometry"),
        ("geometry", "model"),
        ("model", "tension"),
        ("model", "aero"),
        ("aero", "loads"),
        ("loads", "workspace"),
        ("signals", "sim"),
        ("sim", "control"),
        ("scenario", "planning"),
        ("control", "codegen"),
        ("studies", "codegen"),
        ("codegen", "commands"),
        ("commands", "cli"),
        ("plots", "aero"),
    ]
    for low, high in order:
        assert rank[low] < rank[high], (low, high)
