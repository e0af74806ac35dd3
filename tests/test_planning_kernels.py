"""The compiled interval kernels shipped as package data (wdpss_opt.planning.compiled).

They must be current (their hash is the one the planner computes today, on the CasADi version and
platform that built them), be what a default planner loads, and give the same numbers as CasADi's
SX virtual machine, an independent evaluation of the same expressions.
"""

from __future__ import annotations

import json
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from wdpss_opt.planning import compiled
from wdpss_opt.planning.nlp import NLP
from wdpss_opt.planning.problem import layout
from wdpss_opt.scenario import load_scenario

ROOT = Path(__file__).resolve().parent.parent
ENTRIES = json.loads((compiled.SHIPPED_DIR / compiled.MANIFEST).read_text())


def _ours(entry: dict) -> bool:
    return entry["casadi"] == ca.__version__ and entry["platform"] == compiled.platform_tag()


@pytest.fixture(autouse=True)
def _no_env(monkeypatch):
    monkeypatch.delenv("WDPSS_OPT_COMPILE", raising=False)


def test_manifest_lists_existing_libraries():
    assert {e["scenario"] for e in ENTRIES} >= {"problems/sweep_paper.toml"}
    for e in ENTRIES:
        lib = compiled.SHIPPED_DIR / e["file"]
        assert lib.is_file() and lib.with_suffix(".npz").is_file(), e["file"]
        assert e["file"] == f"interval_{e['digest']}-{e['platform']}.so"


@pytest.mark.parametrize("entry", ENTRIES, ids=lambda e: Path(e["scenario"]).stem)
def test_shipped_kernels_are_current_and_exact(entry):
    if not _ours(entry):
        pytest.skip(f"built with casadi {entry['casadi']} on {entry['platform']}")
    sc = load_scenario(ROOT / entry["scenario"])
    lay = layout(sc, 4)
    sx = NLP(sc.robot, lay, compile=False).local
    assert sx["kernels"].digest == entry["digest"], (
        f"{entry['file']} is stale: run python scripts/build_kernels.py"
    )
    shipped = NLP(sc.robot, lay, compile=None).local
    assert shipped["kernels"].source == "shipped"
    for k in ("jac_rows", "jac_cols", "hess_rows", "hess_cols"):  # the sidecar's patterns
        np.testing.assert_array_equal(shipped[k], sx[k])
    assert shipped["kernels"].library == str(compiled.SHIPPED_DIR / entry["file"])
    rng = np.random.default_rng(3)
    w = sc.robot.home.mean() + 0.1 * rng.standard_normal(sx["F"].size1_in(0))
    tref = rng.uniform(5.0, 50.0, sx["F"].size1_in(2))
    lam = rng.standard_normal(sx["hess"].size1_in(3))
    V = 20.0
    for name, args in (
        ("jac", (w, V, tref)),
        ("grad", (w, V, tref)),
        ("hess", (w, V, tref, lam, 0.7)),
    ):
        a, b = sx[name](*args), shipped[name](*args)
        a, b = (a, b) if isinstance(a, tuple) else ((a,), (b,))
        for x, y in zip(a, b, strict=True):
            x, y = np.asarray(x).ravel(), np.asarray(y).ravel()
            scale = max(1.0, float(np.abs(x).max()))
            assert np.abs(x - y).max() <= 1e-12 * scale, name


def test_a_broken_shipped_library_falls_back_to_sx(tmp_path, monkeypatch):
    """A library that cannot be loaded is skipped, never an error."""
    sc = load_scenario(ROOT / "problems/sweep_paper.toml")
    lay = layout(sc, 4)
    dig = NLP(sc.robot, lay, compile=False).local["kernels"].digest
    monkeypatch.setattr(compiled, "SHIPPED_DIR", tmp_path)
    monkeypatch.setenv("WDPSS_OPT_CACHE", str(tmp_path / "cache"))
    compiled.shipped_library(dig).write_bytes(b"not a shared library")
    loc = NLP(sc.robot, lay, compile=None).local
    assert loc["kernels"].source == "sx" and not loc["compiled"]
    # and the SX functions it fell back to are the ones the planner differentiates
    w = np.full(loc["F"].size1_in(0), 0.1)
    g_sx = np.asarray(loc["jac"](w, 0.0, np.zeros(loc["F"].size1_in(2)))[0]).ravel()
    g_f = np.asarray(loc["F"](w, 0.0, np.zeros(loc["F"].size1_in(2)))[0]).ravel()
    np.testing.assert_array_equal(g_sx, g_f)
