"""Bad input files never escape as a raw exception: every reader says what is wrong (issue 11).

A table of non-UTF-8 files (one per file kind), then hypothesis property tests: random mutations
of the fields of a geometry, scenario and aero file (wrong types, huge / NaN / negative numbers,
missing keys, stray non-UTF-8 bytes) either load or raise a :class:`wdpss_opt.errors.WdpssError`;
and corrupted plan files raise :class:`~wdpss_opt.errors.PlanFileError` at load.
"""

from __future__ import annotations

import copy
import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from wdpss_opt import Geometry
from wdpss_opt.aero import AeroModel, default_data_file
from wdpss_opt.errors import (
    AeroDataError,
    GeometryError,
    InputError,
    ScenarioError,
    WdpssError,
)
from wdpss_opt.planning import Plan
from wdpss_opt.scenario import load_scenario
from wdpss_opt.studies.tracking import load_tracking

PROBLEMS = Path(__file__).resolve().parents[1] / "problems"
GEOMETRY = PROBLEMS / "wdpss8_paper.toml"
SCENARIO = PROBLEMS / "sweep_paper.toml"
TRACKING = PROBLEMS / "track_paper.toml"
AERO = default_data_file()

SETTINGS = settings(
    max_examples=60,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)


# ------------------------------------------------------------------------------ not UTF-8
def _latin1_copy(src: Path, folder: Path) -> Path:
    """``src`` with a comment holding an e-acute, written as latin-1 (not UTF-8) next to it."""
    text = "# r\u00e9sum\u00e9\n" + src.read_text().replace(
        'geometry = "', f'geometry = "{src.parent}/'
    )
    out = folder / src.name
    out.write_bytes(text.encode("latin-1"))
    return out


NON_UTF8 = [
    ("geometry", GEOMETRY, Geometry.from_file, GeometryError),
    ("scenario", SCENARIO, load_scenario, ScenarioError),
    ("tracking", TRACKING, load_tracking, ScenarioError),
    ("aero", AERO, AeroModel.from_file, AeroDataError),
]


@pytest.mark.parametrize(("kind", "src", "reader", "error"), NON_UTF8, ids=[c[0] for c in NON_UTF8])
def test_non_utf8_files_say_so(tmp_path, kind, src, reader, error):
    path = _latin1_copy(src, tmp_path)
    with pytest.raises(error) as info:
        reader(path)
    assert type(info.value) is error
    assert (info.value.file, info.value.field, info.value.reason) == (
        str(path),
        "<file>",
        "not UTF-8 text",
    )
    assert str(info.value) == f"{path}: <file>: not UTF-8 text"


# ------------------------------------------------------------------------------ TOML writer
def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(v)


def _is_table_array(v) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)


def _toml(data: dict, prefix: str = "") -> str:
    """TOML text of ``data`` (tables and arrays of tables as sections, the rest inline)."""
    lines = []
    for k, v in data.items():
        if not isinstance(v, dict) and not _is_table_array(v):
            lines.append(f"{json.dumps(k)} = {_value(v)}")
    for k, v in data.items():
        name = f"{prefix}{json.dumps(k)}"
        if isinstance(v, dict):
            lines.append(f"[{name}]")
            lines.append(_toml(v, name + "."))
        elif _is_table_array(v):
            for item in v:
                lines.append(f"[[{name}]]")
                lines.append(_toml(item, name + "."))
    return "\n".join(lines)


def _leaves(d, path=()):
    """Paths of every value in a nested dict/list (tables and lists included)."""
    out = []
    items = d.items() if isinstance(d, dict) else enumerate(d)
    for k, v in items:
        out.append((*path, k))
        if isinstance(v, dict | list) and len(v) < 20:
            out += _leaves(v, (*path, k))
    return out


_BAD_NUMBERS = st.sampled_from(
    [0.0, -1.0, -1e-300, 1e-300, 1e6 + 1.0, 1e200, -1e300, 1e308, math.nan, math.inf, -math.inf]
)
_SCALARS = st.one_of(
    _BAD_NUMBERS,
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-(2**63), max_value=2**63 - 1),
    st.booleans(),
    st.text(max_size=4),
)
_VALUES = st.one_of(
    st.none(),  # None: delete the key
    _SCALARS,
    st.lists(_SCALARS, max_size=4),
    st.lists(st.one_of(_BAD_NUMBERS, st.floats(-10, 10)), min_size=3, max_size=3),
    st.dictionaries(st.sampled_from(["a", "tol", "mu_init"]), _SCALARS, max_size=2),
)


def _mutated(base: dict, draw) -> dict:
    data = copy.deepcopy(base)
    paths = _leaves(data)
    for _ in range(draw(st.integers(1, 3))):
        path = draw(st.sampled_from(paths))
        node = data
        try:
            for k in path[:-1]:
                node = node[k]
            value = draw(_VALUES)
            if value is None:
                del node[path[-1]]
            else:
                node[path[-1]] = value
        except (KeyError, IndexError, TypeError):
            pass  # an earlier mutation removed or replaced the parent
    return data


@st.composite
def _file_text(draw, base: dict) -> bytes:
    """TOML bytes of a mutated ``base``, sometimes with stray non-UTF-8 bytes."""
    raw = _toml(_mutated(base, draw)).encode("utf-8")
    if draw(st.integers(0, 3)) == 0:
        junk = draw(st.binary(min_size=1, max_size=3))
        at = draw(st.integers(0, len(raw)))
        raw = raw[:at] + junk + raw[at:]
    return raw


def _check_loads_or_typed(reader, path: Path, raw: bytes) -> None:
    path.write_bytes(raw)
    try:
        reader(path)
    except WdpssError:
        pass  # the only acceptable failure; anything else escapes and fails the test


def test_writer_reproduces_the_shipped_files(tmp_path):
    # the property tests below mutate what this writer writes: it must be faithful
    for src, reader in ((GEOMETRY, Geometry.from_file), (AERO, AeroModel.from_file)):
        out = tmp_path / src.name
        out.write_text(_toml(tomllib.loads(src.read_text())))
        assert tomllib.loads(out.read_text()) == tomllib.loads(src.read_text())
        reader(out)


_GEOMETRY_DATA = tomllib.loads(GEOMETRY.read_text())
_SCENARIO_DATA = dict(tomllib.loads(SCENARIO.read_text()), geometry=str(GEOMETRY))
_AERO_DATA = tomllib.loads(AERO.read_text())


@SETTINGS
@given(raw=_file_text(_GEOMETRY_DATA))
def test_random_geometry_files_load_or_raise_typed(tmp_path, raw):
    _check_loads_or_typed(Geometry.from_file, tmp_path / "rig.toml", raw)


_ROBOTS: dict = {}  # shared by the examples of the next test only (caller-owned mapping)


@SETTINGS
@given(raw=_file_text(_SCENARIO_DATA))
def test_random_scenario_files_load_or_raise_typed(tmp_path, raw):
    _check_loads_or_typed(lambda p: load_scenario(p, robots=_ROBOTS), tmp_path / "sweep.toml", raw)


@SETTINGS
@given(raw=_file_text(_AERO_DATA))
def test_random_aero_files_load_or_raise_typed(tmp_path, raw):
    _check_loads_or_typed(AeroModel.from_file, tmp_path / "aero.toml", raw)


# ------------------------------------------------------------------------------ plan files
def _small_plan() -> Plan:
    K, n, d = 3, 8, 3
    rng = np.random.default_rng(0)
    return Plan(
        t=np.array([0.0, 0.5, 1.0, 1.5]),
        X=rng.normal(size=(K + 1, 6)),
        Xd=rng.normal(size=(K + 1, 6)),
        tau=rng.uniform(1, 100, size=(K, n)),
        tensions=rng.uniform(1, 100, size=(K + 1, n)),
        geometry=str(GEOMETRY),
        nodes=rng.normal(size=(K, d + 1, 12)),
        degree=d,
        scheme="radau",
        stats={"solver": "ipopt"},
    )


@SETTINGS
@given(
    suffix=st.sampled_from([".npz", ".json"]),
    cut=st.floats(0.0, 1.0),
    flips=st.lists(st.tuples(st.floats(0.0, 1.0), st.integers(0, 255)), max_size=4),
)
def test_corrupted_plan_files_raise_typed_at_load(tmp_path, suffix, cut, flips):
    path = _small_plan().save(tmp_path / f"plan{suffix}")
    raw = bytearray(path.read_bytes())
    for where, byte in flips:
        raw[int(where * (len(raw) - 1))] = byte
    raw = raw[: max(0, int(cut * len(raw)))] if cut < 0.999 else raw
    path.write_bytes(bytes(raw))
    try:
        p = Plan.load(path)
    except InputError as exc:
        from wdpss_opt.errors import PlanFileError

        assert isinstance(exc, PlanFileError) and exc.file == str(path)
        return
    # what loads is a usable plan: sampling works at every boundary
    X, _, _, tau = p.sample(p.t)
    assert X.shape == (p.K + 1, 6) and tau.shape == (p.K + 1, p.tau.shape[1])
