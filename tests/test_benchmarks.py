"""The quick benchmark suite runs, every field of its JSON is filled, nothing is skipped."""

from __future__ import annotations

import json

import pytest
from conftest import ROOT

from benchmarks import suite


@pytest.fixture(scope="module")
def quick_results(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    code = suite.main(["--quick", "--json", str(out / "b.json"), "--report", str(out / "r")])
    return code, json.loads((out / "b.json").read_text()), out


def test_every_benchmark_module_ran(quick_results):
    code, data, _ = quick_results
    assert code == 0
    expected = sorted(p.stem[len("bench_") :] for p in (ROOT / "benchmarks").glob("bench_*.py"))
    assert sorted(data["benchmarks"]) == expected


def test_json_fields_filled_and_nothing_skipped(quick_results):
    _, data, _ = quick_results
    for key in ("cpu", "cores", "python", "casadi", "numpy", "osqp"):
        assert data["machine"][key]
    for name, res in data["benchmarks"].items():
        assert suite.validate(res) == [], name
        base = res["rows"][res["baseline"]]
        assert base["ratio_to_baseline"] == pytest.approx(1.0)
        for row in res["rows"].values():
            assert row["min"] <= row["median"] <= row["max"]


def test_validate_catches_a_skipped_case():
    res = {
        "name": "x",
        "title": "x",
        "unit": "s",
        "baseline": "a",
        "rows": {"a": {"median": 1, "min": 1, "max": 1, "repeats": 1, "ratio_to_baseline": 1}},
        "skipped": ["fatrop: not available"],
    }
    assert any("skipped" in p for p in suite.validate(res))
    res["skipped"] = []
    res["rows"]["a"]["median"] = float("nan")
    assert any("median" in p for p in suite.validate(res))


def test_report_written(quick_results):
    _, data, out = quick_results
    text = (out / "r" / "report.md").read_text()
    for res in data["benchmarks"].values():
        assert res["title"] in text
