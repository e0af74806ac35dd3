"""Geometry files: the shipped rigs load, every bad-file case raises a named GeometryError."""

from __future__ import annotations

import copy
import dataclasses
import tomllib

import numpy as np
import pytest
from conftest import LITERAL, PAPER

from wdpss_opt import Geometry, GeometryError


def _base() -> dict:
    return tomllib.loads(PAPER.read_text())


def _write(tmp_path, data: dict) -> str:
    def val(v):
        if isinstance(v, str):
            return '"' + v + '"'
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, list):
            return "[" + ", ".join(val(x) for x in v) + "]"
        return repr(v)

    lines = []
    for k, v in data.items():
        if not isinstance(v, dict) and not (isinstance(v, list) and v and isinstance(v[0], dict)):
            lines.append(f"{k} = {val(v)}")
    for k, v in data.items():
        if isinstance(v, dict):
            lines.append(f"[{k}]")
            lines += [f"{kk} = {val(vv)}" for kk, vv in v.items()]
    for k, v in data.items():
        if isinstance(v, list) and v and isinstance(v[0], dict):
            for w in v:
                lines.append(f"[[{k}]]")
                lines += [f"{kk} = {val(vv)}" for kk, vv in w.items()]
    path = tmp_path / "rig.toml"
    path.write_text("\n".join(lines) + "\n")
    return str(path)


def test_paper_file_values():
    g = Geometry.from_file(PAPER)
    assert g.n_wires == 8
    # the paper's joints, shifted to the fuselage midpoint, with P6 mirrored
    paper_P = np.array(
        [
            [0, 0, 0],
            [1.535, 0, 0],
            [0, 0, 0],
            [1.535, 0, 0],
            [0.7675, -0.6488, 0],
            [0.7675, 0.6488, 0],
            [0, 0, 0],
            [1.535, 0, 0],
        ]
    )
    np.testing.assert_allclose(g.attach, paper_P - [0.7675, 0, 0], atol=1e-15)
    paper_B = np.array(
        [[0, 0, 0], [0, 0, 0], [0, -1, 1], [0, -1, 1], [0, 0, 2], [0, 0, 2], [0, 1, 1], [0, 1, 1]]
    )
    np.testing.assert_array_equal(g.base, paper_B)
    assert g.mass == 1.0 and np.all(g.actuator_inertia == 5.0) and np.all(g.actuator_damping == 0)
    np.testing.assert_array_equal(g.home, [0, 0, 1, 0, 0, 0])
    with pytest.raises(ValueError):
        g.base[0, 0] = 1.0  # immutable


def test_literal_file_has_p5_equal_p6():
    g = Geometry.from_file(LITERAL)
    np.testing.assert_array_equal(g.attach[4], g.attach[5])
    np.testing.assert_array_equal(g.base[4], g.base[5])


def _mut(path, value=None, delete=False):
    def f(d):
        node = d
        for k in path[:-1]:
            node = node[k]
        if delete:
            del node[path[-1]]
        else:
            node[path[-1]] = value
        return d

    return f


BAD_CASES = [
    ("missing key", _mut(["platform", "mass"], delete=True), "platform.mass", "missing key"),
    ("missing top", _mut(["gravity"], delete=True), "gravity", "missing key"),
    ("unknown key", _mut(["platform", "masss"], 1.0), "platform.masss", "unknown key"),
    ("unknown wire key", _mut(["wires", 0, "bse"], [0, 0, 0]), "wires[0].bse", "unknown key"),
    ("vector length", _mut(["wires", 2, "base"], [0.0, 1.0]), "wires[2].base", "3 entries"),
    ("gravity length", _mut(["gravity"], [0.0, -9.81]), "gravity", "3 entries"),
    (
        "non-finite",
        _mut(["wires", 1, "attach"], [float("nan"), 0.0, 0.0]),
        "wires[1].attach",
        "not finite",
    ),
    ("inf mass", _mut(["platform", "mass"], float("inf")), "platform.mass", "finite"),
    ("not a number", _mut(["home", "position"], [0, "a", 1]), "home.position", "not a number"),
    (
        "few wires",
        lambda d: (d.__setitem__("wires", d["wires"][:6]), d)[1],
        "wires",
        "at least 7 wires",
    ),
    (
        "repeated wire",
        lambda d: (d["wires"].__setitem__(7, dict(d["wires"][1])), d)[1],
        "wires[7]",
        "repeats wire 2",
    ),
    ("zero mass", _mut(["platform", "mass"], 0.0), "platform.mass", "must be positive"),
    ("negative mass", _mut(["platform", "mass"], -1.0), "platform.mass", "must be positive"),
    (
        "asymmetric inertia",
        _mut(["platform", "inertia"], [[0.02, 0.01, 0], [0, 0.2, 0], [0, 0, 0.21]]),
        "platform.inertia",
        "symmetric",
    ),
    (
        "indefinite inertia",
        _mut(["platform", "inertia"], [[0.02, 0, 0], [0, -0.2, 0], [0, 0, 0.21]]),
        "platform.inertia",
        "positive definite",
    ),
    (
        "inertia shape",
        _mut(["platform", "inertia"], [[0.02, 0, 0], [0, 0.2, 0]]),
        "platform.inertia",
        "3 x 3",
    ),
    ("tension_min < 0", _mut(["actuators", "tension_min"], -1.0), "actuators.tension_min", ">= 0"),
    (
        "tension_min >= max",
        _mut(["actuators", "tension_min"], 200.0),
        "actuators.tension_max",
        "tension_min 200.0 >= tension_max 200.0",
    ),
    (
        "per-wire list length",
        _mut(["actuators", "inertia"], [5.0] * 7),
        "actuators.inertia",
        "must have 8 entries",
    ),
    (
        "per-wire bad entry",
        _mut(["actuators", "tension_max"], [200.0] * 7 + [0.5]),
        "actuators.tension_max",
        "wire 8",
    ),
    ("negative damping", _mut(["actuators", "damping"], -0.1), "actuators.damping", ">= 0"),
    # issue 11: a wire of zero length at home (attach on its base, or home on a base point)
    (
        "zero-length wire: attach on the base",
        _mut(["wires", 0, "attach"], [0.0, 0.0, -1.0]),  # home (0, 0, 1) + a = B_1 = (0, 0, 0)
        "wires[0]",
        "wire 1 (1 bottom-nose) has length 0 m at the home pose",
    ),
    (
        "zero-length wire: home on a base point",
        _mut(["home", "position"], [0.7675, 1.0, 1.0]),  # P_7 = (0, 1, 1) = B_7
        "wires[6]",
        "wire 7 (7 right-nose) has length 0 m at the home pose",
    ),
    # issue 11: magnitudes whose squares overflow (any coordinate beyond 1e6 m)
    (
        "huge base",
        _mut(["wires", 2, "base"], [0.0, 1e200, 1.0]),
        "wires[2].base",
        "1e+200 m is beyond +/-1e+06 m",
    ),
    (
        "huge attach",
        _mut(["wires", 1, "attach"], [1e300, 0.0, 0.0]),
        "wires[1].attach",
        "1e+300 m is beyond",
    ),
    (
        "huge com",
        _mut(["platform", "com"], [0.0, 0.0, -1e250]),
        "platform.com",
        "-1e+250 m is beyond",
    ),
    (
        "huge home",
        _mut(["home", "position"], [0.0, 0.0, 1e7]),
        "home.position",
        "1e+07 m is beyond",
    ),
    (
        "home attitude",
        _mut(["home", "attitude_deg"], [0.0, 1e300, 0.0]),
        "home.attitude_deg",
        "+/-180 deg",
    ),
    # issue 11: a wire's name is a string, not stringified
    (
        "wire name list",
        _mut(["wires", 0, "name"], [1, 2]),
        "wires[0].name",
        "must be a string, got [1, 2]",
    ),
]


@pytest.mark.parametrize("label,mutate,field,reason", BAD_CASES, ids=[c[0] for c in BAD_CASES])
def test_bad_file(tmp_path, label, mutate, field, reason):
    data = mutate(copy.deepcopy(_base()))
    path = _write(tmp_path, data)
    with pytest.raises(GeometryError) as info:
        Geometry.from_file(path)
    msg = str(info.value)
    assert path in msg and field in msg and reason in msg, msg
    assert info.value.field == field


def test_roundtrip_writer_is_faithful(tmp_path):
    # the test's own TOML writer must reproduce the shipped file exactly, else the cases above
    # would test something else than they claim
    g0 = Geometry.from_file(PAPER)
    g1 = Geometry.from_file(_write(tmp_path, _base()))
    for f in ("base", "attach", "inertia", "home", "tension_max", "actuator_inertia"):
        np.testing.assert_array_equal(getattr(g0, f), getattr(g1, f))


def test_unreadable_and_invalid_toml(tmp_path):
    with pytest.raises(GeometryError, match="cannot be read"):
        Geometry.from_file(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("name = \n")
    with pytest.raises(GeometryError, match="not valid TOML"):
        Geometry.from_file(bad)


def test_folder_and_non_utf8_file(tmp_path):
    with pytest.raises(GeometryError) as info:
        Geometry.from_file(tmp_path)
    assert info.value.field == "<file>" and info.value.reason == "is a folder, not a file"
    bad = tmp_path / "latin1.toml"
    bad.write_bytes(PAPER.read_text().replace("WDPSS-8", "WDPSS-8 \u00e9").encode("latin-1"))
    with pytest.raises(GeometryError) as info:
        Geometry.from_file(bad)
    assert info.value.field == "<file>" and info.value.reason == "not UTF-8 text"
    assert str(info.value) == f"{bad}: <file>: not UTF-8 text"


def test_coordinates_up_to_the_bound_load(tmp_path):
    # the bound is on coordinates, not on sizes that are fine: a rig 1e5 m away still loads
    g = Geometry.from_file(PAPER)
    far = dataclasses.replace(g, base=g.base + 1e5, home=g.home + np.r_[1e5, 1e5, 1e5, 0, 0, 0])
    np.testing.assert_allclose(far.base - g.base, 1e5)


def test_error_is_a_value_error():
    with pytest.raises(ValueError):
        Geometry.from_file("/nonexistent/rig.toml")


def test_select_wires_keeps_the_chosen_wires():
    from wdpss_opt import Robot

    full = Robot.from_file(PAPER)
    keep = [7, 0, 1, 2, 3, 4, 6]
    sub = Robot(full.geometry.select_wires(keep))
    X = full.home + np.r_[0.01, 0.02, -0.03, 0.1, 0.2, 0.3]
    np.testing.assert_array_equal(sub.lengths(X), full.lengths(X)[keep])
    np.testing.assert_array_equal(sub.structure_matrix(X), full.structure_matrix(X)[:, keep])
    assert sub.geometry.wire_names[0] == "8 right-tail"
    with pytest.raises(GeometryError, match="at least 7"):
        full.geometry.select_wires([0, 1, 2, 3, 4, 5])
