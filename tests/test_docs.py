"""Every Python example in docs/ runs, pasted in order into a fresh folder beside problems/."""

from __future__ import annotations

import contextlib
import io
import re

import pytest
from conftest import ROOT

DOCS = sorted((ROOT / "docs").glob("*.md"))


def _blocks(text: str) -> list[str]:
    return re.findall(r"```python\n(.*?)```", text, flags=re.S)


def test_docs_have_examples():
    with_examples = [p.name for p in DOCS if _blocks(p.read_text())]
    for page in (
        "model.md",
        "aero.md",
        "tension.md",
        "workspace.md",
        "planning.md",
        "tracking.md",
        "codegen.md",
    ):
        assert page in with_examples


@pytest.mark.parametrize("page", DOCS, ids=[p.stem for p in DOCS])
def test_doc_examples_run(page, tmp_path, monkeypatch):
    monkeypatch.setenv("MPLBACKEND", "Agg")
    (tmp_path / "problems").symlink_to(ROOT / "problems")
    monkeypatch.chdir(tmp_path)
    ns: dict = {}
    for k, code in enumerate(_blocks(page.read_text())):
        with contextlib.redirect_stdout(io.StringIO()):
            exec(compile(code, f"{page.name} example {k}", "exec"), ns)
