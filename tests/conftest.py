"""Shared fixtures: the paper rig, built once per test session."""

from __future__ import annotations

from pathlib import Path

import pytest

from wdpss_opt import Robot

ROOT = Path(__file__).resolve().parent.parent
PROBLEMS = ROOT / "problems"
PAPER = PROBLEMS / "wdpss8_paper.toml"
LITERAL = PROBLEMS / "wdpss8_paper_literal.toml"


@pytest.fixture(scope="session")
def robot() -> Robot:
    return Robot.from_file(PAPER)
