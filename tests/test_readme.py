"""The README's promises: its test command is what CI runs, and its Python example runs."""

from __future__ import annotations

import contextlib
import io
import os
import re

import numpy as np
from conftest import ROOT

README = (ROOT / "README.md").read_text()


def _blocks(text: str, lang: str) -> list[str]:
    return re.findall(rf"```{lang}\n(.*?)```", text, flags=re.S)


def test_ci_runs_the_readme_test_command():
    bash = _blocks(README, "bash")[0]
    commands = [line for line in bash.splitlines() if line and not line.startswith("#")]
    assert len(commands) == 2, "the Quick start must have exactly two commands"
    ci = (ROOT / ".ci" / "run").read_text()
    assert commands[1] in ci.splitlines()


def test_readme_python_example_runs(monkeypatch):
    monkeypatch.chdir(ROOT)
    code = _blocks(README, "python")[0]
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(code, "README.md", "exec"), {})
    printed = np.array(re.findall(r"-?\d+\.?\d*", out.getvalue()), dtype=float)
    np.testing.assert_allclose(printed, [0.0, 30.0, 0.0], atol=1e-6)


def test_all_readme_python_blocks_run_in_sequence(tmp_path, monkeypatch):
    # a user pastes the blocks one after the other, in a folder of their own
    (tmp_path / "problems").symlink_to(ROOT / "problems")
    monkeypatch.chdir(tmp_path)
    ns: dict = {}
    with contextlib.redirect_stdout(io.StringIO()):
        for k, code in enumerate(_blocks(README, "python")):
            exec(compile(code, f"README.md block {k}", "exec"), ns)
    from wdpss_opt.planning import Plan

    saved = Plan.load(tmp_path / "sweep.npz")
    np.testing.assert_allclose(saved.X, ns["p"].X)
    assert (tmp_path / "sweep.png").stat().st_size > 10_000
    res = ns["res"]
    assert res.ok and np.all(res.tensions >= ns["robot"].tension_min - 1e-12)
    np.testing.assert_allclose(ns["batch"].tensions[0], res.tensions, atol=1e-6)


def test_model_doc_example_runs():
    code = _blocks((ROOT / "docs" / "model.md").read_text(), "python")[-1]
    cwd = os.getcwd()
    try:
        os.chdir(ROOT)
        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            exec(compile(code, "docs/model.md", "exec"), {})
    finally:
        os.chdir(cwd)
    X = np.array(re.findall(r"-?\d+\.?\d*(?:e[-+]?\d+)?", out.getvalue()), dtype=float)
    np.testing.assert_allclose(X, [0, 0, 1, 0, np.deg2rad(30), 0], atol=1e-6)
