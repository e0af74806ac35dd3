"""Aerodynamic rate terms: the flow angles and body rates of a moving pose against finite
differences and closed forms, the damping increments against their definition, the ``[damping]``
table's reading, and a file without it behaving as the static model."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from wdpss_opt.aero import DAMPING, AeroModel, default_data_file
from wdpss_opt.errors import AeroDataError, InputError
from wdpss_opt.rotations import rot_zyx_np

V = 28.8


@pytest.fixture(scope="module")
def model() -> AeroModel:
    return AeroModel.from_file()


def _qS(m: AeroModel, v: float = V) -> float:
    return 0.5 * m.air_density * v * v * m.area


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "aero.toml"
    p.write_text(text)
    return p


def _without_damping(tmp_path: Path) -> Path:
    text = default_data_file().read_text()
    return _write(tmp_path, text[: text.index("[damping]")])


def _with_damping(tmp_path: Path, table: str) -> Path:
    text = default_data_file().read_text()
    return _write(tmp_path, text[: text.index("[damping]")] + "[damping]\n" + table)


def test_shipped_values_are_the_sources(model):
    """The shipped [damping] table holds AERO.md's JSBSim numbers (CLq with the sign stated)."""
    d = model.damping_derivatives(np.radians(30.0))
    assert d["Cmq"] + d["Cmalphadot"] == pytest.approx(-16.587, abs=1e-12)
    assert d["Cnr"] == pytest.approx(-0.4447, abs=1e-12)
    # Clp: -0.400 at 0 rad, -0.310 at 0.349 rad, linear between, held beyond
    clp = model.damping_derivatives(np.radians([-30.0, 0.0, 10.0, 20.0, 40.0]))["Clp"]
    lin = np.interp([-30.0, 0.0, 10.0, 20.0, 40.0], [0.0, 20.0], [-0.400, -0.310])
    np.testing.assert_allclose(clp, lin, atol=2e-3)  # the B-spline rounds the corners only
    # Cnp: JSBSim's table in radians, linear between its points
    a = np.array([-0.349, -0.087, 0.0, 0.279, 0.419, 0.873])
    cnp = np.array([0.110, -0.140, -0.100, 0.010, -0.130, -0.180])
    mid = 0.5 * (a[1:] + a[:-1])
    np.testing.assert_allclose(
        model.damping_derivatives(mid)["Cnp"], np.interp(mid, a, cnp), atol=2e-3
    )


def test_flow_of_a_pure_pitch_rate(model):
    """Pitch about the reference point at roll = yaw = 0: alpha = pitch, alpha_dot = q = rate."""
    for pitch, rate in ((0.0, 0.7), (0.5, -1.3), (-1.2, 0.4)):
        X = np.array([0, 0, 1.0, 0, pitch, 0])
        fl = model.flow(X, V, np.array([0, 0, 0, 0, rate, 0]))
        assert fl["alpha"] == pytest.approx(pitch, abs=1e-14)
        assert fl["q"] == pytest.approx(rate, abs=1e-14)
        assert fl["alpha_dot"] == pytest.approx(rate, abs=1e-14)
        assert fl["p"] == pytest.approx(0.0, abs=1e-14) and fl["r"] == pytest.approx(0.0, abs=1e-14)


def test_pitch_damping_moment_is_its_definition(model):
    """dM_y = q S c (c / 2V) (Cmq + Cmalphadot) pitch_rate at every pitch (fixed axis, no
    sideslip): the moment increment over the static wrench, exactly."""
    for pitch in np.radians([-40.0, -10.0, 0.0, 25.0, 55.0]):
        X = np.array([0, 0, 1.0, 0, pitch, 0])
        Xd = np.array([0, 0, 0, 0, 0.8, 0])
        dw = model.wrench(X, V, Xd) - model.wrench(X, V)
        d = model.damping_derivatives(pitch)
        qSc = _qS(model) * model.chord
        expect = qSc * model.chord / (2 * V) * (d["Cmq"] + d["Cmalphadot"]) * 0.8
        assert dw[4] == pytest.approx(expect, rel=1e-12)
        # lift increment (CLq + CLalphadot) q_hat: wind axes, so straight up (+z) at any pitch
        dL = _qS(model) * model.chord / (2 * V) * (d["CLq"] + d["CLalphadot"]) * 0.8
        np.testing.assert_allclose(dw[[0, 1, 2]], [0.0, 0.0, dL], atol=1e-12)


def test_yaw_and_roll_damping_at_zero_alpha(model):
    """At home: a yaw rate gives r = -yaw_dot in aircraft axes (z down) and dCn = Cnr r b/(2V)
    (+ Cnp p); a roll rate gives p = -roll_dot (x forward = -x_b) and dCl = Clp p b/(2V)."""
    X = np.array([0, 0, 1.0, 0, 0, 0])
    d = model.damping_derivatives(0.0)
    qSb = _qS(model) * model.span
    k = model.span / (2 * V)
    yaw_dot, roll_dot = 0.6, -0.9
    fl = model.flow(X, V, np.array([0, 0, 0, 0, 0, yaw_dot]))
    assert fl["r"] == pytest.approx(-yaw_dot, abs=1e-14)
    dw = model.wrench(X, V, np.array([0, 0, 0, 0, 0, yaw_dot])) - model.wrench(X, V)
    # the fixed-frame z moment is minus the aircraft-axes yaw moment at home
    assert -dw[5] == pytest.approx(qSb * k * d["Cnr"] * fl["r"], rel=1e-12)
    assert -dw[3] == pytest.approx(qSb * k * d["Clr"] * fl["r"], rel=1e-12)
    fl = model.flow(X, V, np.array([0, 0, 0, roll_dot, 0, 0]))
    assert fl["p"] == pytest.approx(-roll_dot, abs=1e-14)
    dw = model.wrench(X, V, np.array([0, 0, 0, roll_dot, 0, 0])) - model.wrench(X, V)
    assert -dw[3] == pytest.approx(qSb * k * d["Clp"] * fl["p"], rel=1e-12)
    assert -dw[5] == pytest.approx(qSb * k * d["Cnp"] * fl["p"], rel=1e-12)


def test_alpha_dot_and_body_rates_against_finite_differences(model):
    """Random poses and rates (constant velocity of the reference point, which is the moment
    reference of the shipped data): alpha_dot is the time derivative of alpha along the motion,
    equal to q - tan(beta) (p cos(alpha) + r sin(alpha)); (p, q, r) = T w_body with
    [w_body]x = R^T R_dot, both by central differences in time."""
    rng = np.random.default_rng(11)
    T = np.diag([-1.0, 1.0, -1.0])
    h = 1e-6
    for _ in range(25):
        X = np.r_[rng.normal(0, 0.1, 3), rng.uniform(-1.0, 1.0, 3)]
        Xd = np.r_[rng.normal(0, 0.5, 3), rng.normal(0, 0.8, 3)]
        fl = model.flow(X, V, Xd)
        a_p, a_m = (model.flow(X + s * h * Xd, V, Xd)["alpha"] for s in (1, -1))
        assert fl["alpha_dot"] == pytest.approx((a_p - a_m) / (2 * h), rel=1e-6, abs=1e-8)
        a, b = fl["alpha"], fl["beta"]
        kin = fl["q"] - math.tan(b) * (fl["p"] * math.cos(a) + fl["r"] * math.sin(a))
        assert fl["alpha_dot"] == pytest.approx(kin, rel=1e-12, abs=1e-12)
        R, Rp, Rm = (rot_zyx_np(X[3:] + s * h * Xd[3:]) for s in (0, 1, -1))
        W = R.T @ (Rp - Rm) / (2 * h)
        w_body = np.array([W[2, 1], W[0, 2], W[1, 0]])
        np.testing.assert_allclose([fl["p"], fl["q"], fl["r"]], T @ w_body, atol=1e-7)


def test_plunge_velocity_changes_the_flow_angle(model):
    """Moving up at z_dot in a wind V sees the air from above: alpha = pitch - atan(z_dot / V);
    moving to +y at y_dot sees it from -y: beta = atan(y_dot / V) at home."""
    for pitch, zd in ((0.0, 0.5), (0.3, -1.0)):
        X = np.array([0, 0, 1.0, 0, pitch, 0])
        fl = model.flow(X, V, np.array([0, 0, zd, 0, 0, 0]))
        assert fl["alpha"] == pytest.approx(pitch - math.atan2(zd, V), abs=1e-13)
        assert fl["alpha_dot"] == pytest.approx(0.0, abs=1e-13)  # translation: no rotation rate
    fl = model.flow(np.array([0, 0, 1.0, 0, 0, 0]), V, np.array([0, 0.4, 0, 0, 0, 0]))
    # the model moving to +y sees the air from -y: v_ac = (V, 0.4, 0) -> beta = atan(0.4 / V)
    assert fl["beta"] == pytest.approx(math.atan2(0.4, V), abs=1e-13)


def test_a_file_without_damping_is_the_static_model_for_rotations(tmp_path, model):
    """Without [damping], a rotation about the reference point (the moment reference) does not
    change the wrench; with the shipped table it does (by the rate terms only)."""
    plain = AeroModel.from_file(_without_damping(tmp_path))
    assert not plain.has_damping
    rng = np.random.default_rng(2)
    X = np.column_stack([rng.normal(0, 0.1, (8, 3)), rng.uniform(-1, 1, (8, 3))])
    Xd = np.column_stack([np.zeros((8, 3)), rng.normal(0, 1, (8, 3))])
    np.testing.assert_array_equal(plain.wrench(X, V, Xd), plain.wrench(X, V))
    np.testing.assert_allclose(plain.wrench(X, V), model.wrench(X, V), rtol=1e-13, atol=1e-13)
    assert not np.allclose(model.wrench(X, V, Xd), model.wrench(X, V))
    assert all(np.all(v == 0) for v in plain.damping_derivatives(np.zeros(3)).values())


def test_rate_jacobian_matches_finite_differences(model):
    """d w / d Xd of the CasADi function (the planner's) against central differences."""
    f = model.casadi_function()
    Xs, Xds = ca.SX.sym("X", 6), ca.SX.sym("Xd", 6)
    J = ca.Function("J", [Xs, Xds], [ca.jacobian(f(Xs, Xds, V), Xds)])
    rng = np.random.default_rng(4)
    h = 1e-6
    for _ in range(10):
        X = np.r_[rng.normal(0, 0.1, 3), rng.uniform(-1.0, 1.0, 3)]
        Xd = rng.normal(0, 0.5, 6)
        fd = np.column_stack(
            [
                (model.wrench(X, V, Xd + h * e) - model.wrench(X, V, Xd - h * e)) / (2 * h)
                for e in np.eye(6)
            ]
        )
        np.testing.assert_allclose(np.array(J(X, Xd)), fd, rtol=1e-5, atol=1e-7)


def test_wind_off_is_zero_and_finite(model):
    """V = 0: no wrench, finite derivatives, whatever the motion."""
    f = model.casadi_function()
    Xs, Xds, Vs = ca.SX.sym("X", 6), ca.SX.sym("Xd", 6), ca.SX.sym("V")
    w = f(Xs, Xds, Vs)
    J = ca.Function("J", [Xs, Xds, Vs], [w, ca.jacobian(w, ca.vertcat(Xs, Xds, Vs))])
    for Xd in (np.zeros(6), np.array([0.3, 0, -0.2, 0.5, 1.0, -0.4])):
        wv, Jv = (np.array(o) for o in J(np.array([0, 0, 1, 0.2, 0.4, 0.1]), Xd, 0.0))
        np.testing.assert_array_equal(wv, 0.0)
        assert np.all(np.isfinite(Jv))


def test_table_and_constant_forms_read_the_same(tmp_path, model):
    """A constant given as a number equals the same constant given as a list per angle."""
    const = AeroModel.from_file(_with_damping(tmp_path, "Cmq = -4.7\nCnr = -0.5\n"))
    listed = AeroModel.from_file(
        _with_damping(tmp_path, "alpha_deg = [-10.0, 30.0]\nCmq = [-4.7, -4.7]\nCnr = -0.5\n")
    )
    a = np.radians(np.linspace(-60, 80, 15))
    for key in DAMPING:
        np.testing.assert_allclose(
            const.damping_derivatives(a)[key], listed.damping_derivatives(a)[key], atol=1e-12
        )
    assert const.damping_derivatives(0.3)["Cmalphadot"] == 0.0  # not given: zero


@pytest.mark.parametrize(
    ("table", "field", "reason"),
    [
        ("Cmq = 'x'\n", "damping.Cmq", "number"),
        ("Cmq = [-4.7, -4.0]\n", "damping.Cmq", "alpha_deg"),
        ("alpha_deg = [0.0, 10.0]\nCmq = [-4.7]\n", "damping.Cmq", "has 1 values"),
        ("alpha_deg = [10.0, 0.0]\nCmq = [-4.7, -4.0]\n", "damping.alpha_deg", "increasing"),
        ("alpha_deg = [0.0, 95.0]\nCmq = [-4.7, -4.0]\n", "damping.alpha_deg", "between"),
        ("Cmq = nan\n", "damping.Cmq", "finite"),
        ("Cmqq = 1.0\n", "damping", "Cmqq"),
        ("source = 'only text'\n", "damping", "names no rate derivative"),
    ],
)
def test_bad_damping_tables_name_the_field(tmp_path, table, field, reason):
    with pytest.raises(AeroDataError) as exc:
        AeroModel.from_file(_with_damping(tmp_path, table))
    msg = str(exc.value)
    assert field in msg and reason in msg and "aero.toml" in msg


def test_bad_rate_arguments_are_typed(model):
    X = np.zeros(6)
    with pytest.raises(InputError, match="Xd"):
        model.wrench(X, V, np.zeros(5))
    with pytest.raises(InputError, match="Xd"):
        model.wrench(X, V, np.full(6, np.nan))
    with pytest.raises(InputError, match="shape"):
        model.wrench(np.zeros((3, 6)), V, np.zeros((2, 6)))


def test_shipped_file_parses_as_plain_toml():
    """The shipped file's [damping] table is where the docs say (a reader of the TOML alone)."""
    data = tomllib.loads(default_data_file().read_text())
    assert set(data["damping"]) - {"source", "alpha_deg"} <= set(DAMPING)
