"""The forced-oscillation reduction without a simulation: closed forms, synthetic balances, the
truth's signs and the test file's errors."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from wdpss_opt.aero import AeroModel, default_data_file
from wdpss_opt.errors import ScenarioError
from wdpss_opt.identify import load_test
from wdpss_opt.identify.reduction import (
    fit_harmonics,
    in_out_of_phase,
    moment_coefficients,
    reduce_run,
    transfer,
)
from wdpss_opt.identify.truth import damping_truth, flow_signs, static_truth
from wdpss_opt.model import Robot

ROOT = Path(__file__).resolve().parents[1]
PITCH = ROOT / "problems" / "forced_oscillation_pitch.toml"
YAW = ROOT / "problems" / "forced_oscillation_yaw.toml"
V = 28.8


@pytest.fixture(scope="module")
def robot() -> Robot:
    return Robot.from_file(ROOT / "problems" / "wdpss8_paper.toml")


@pytest.fixture(scope="module")
def aero() -> AeroModel:
    return AeroModel.from_file(None)


def _data(text_edit=None) -> dict:
    data = tomllib.loads(default_data_file().read_text())
    if text_edit:
        text_edit(data)
    return data


def _write_toml(path: Path, data: dict) -> Path:
    """A minimal TOML writer for the aero file's tables (numbers, strings, lists)."""

    def val(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return '"""' + v + '"""' if "\n" in v else f'"{v}"'
        if isinstance(v, list):
            return "[" + ", ".join(val(x) for x in v) + "]"
        return repr(float(v)) if isinstance(v, float) else repr(v)

    lines = [f"{k} = {val(v)}" for k, v in data.items() if not isinstance(v, dict)]
    for k, tab in data.items():
        if isinstance(tab, dict):
            lines.append(f"\n[{k}]")
            lines += [f"{kk} = {val(vv)}" for kk, vv in tab.items()]  # flat tables only
    path.write_text("\n".join(lines) + "\n")
    return path


def _sinusoid(X0, index, A, f, t):
    w = 2 * math.pi * f
    X = np.tile(X0, (t.size, 1))
    Xd = np.zeros_like(X)
    Xdd = np.zeros_like(X)
    X[:, index] += A * np.sin(w * t)
    Xd[:, index] = A * w * np.cos(w * t)
    Xdd[:, index] = -A * w * w * np.sin(w * t)
    return X, Xd, Xdd


def test_pure_damping_out_of_phase_moment_is_the_closed_form(tmp_path, robot):
    """A model with no static Cm and Cmq only: the moment's out-of-phase part of a sinusoidal
    pitch is q S c (c / 2V) Cmq A w, its in-phase part zero, and the reduction returns Cmq."""
    data = _data()
    data["longitudinal"]["Cm"] = [0.0] * len(data["longitudinal"]["Cm"])
    data["damping"] = {"Cmq": -7.5}
    aero = AeroModel.from_file(_write_toml(tmp_path / "damping_only.toml", data))
    f, A = 2.0, math.radians(5.0)
    X0 = robot.home.copy()
    X0[4] = math.radians(10.0)
    t = np.arange(500) / 250.0  # 2 cycles at 250 samples per second
    X, Xd, _ = _sinusoid(X0, 4, A, f, t)
    M = aero.wrench(X, V, Xd)[:, 4]  # pitch moment about the reference point = the MRP
    qSc = aero.dynamic_pressure(V) * aero.area * aero.chord
    k = aero.chord / (2 * V)
    closed = qSc * k * -7.5 * A * 2 * math.pi * f  # amplitude of the cos(w t) part
    fit = fit_harmonics(t, M, f, 3)
    a1, b1 = fit.first()
    assert a1 == pytest.approx(closed, rel=1e-9)
    assert abs(b1) < 1e-12 * abs(closed)
    # and through the coefficient and the transfer: K_d = Cmq, K_s = 0
    w = aero.wrench(X, V, Xd)
    C = moment_coefficients(aero, X, w, V)[:, 1]
    np.testing.assert_allclose(C, M / qSc, rtol=1e-12, atol=1e-15)
    K, _, _ = _transfer_of(t, X, C, f, k)
    assert K[1] == pytest.approx(-7.5, rel=1e-9)
    assert abs(K[0]) < 1e-9


def _transfer_of(t, X, C, f, k):
    motion = fit_harmonics(t, X, f, 3)
    moment = fit_harmonics(t, C, f, 3)
    G, cov = transfer(motion, moment, 4)

    class R:  # the two fields in_out_of_phase reads
        pass

    r = R()
    r.G, r.G_cov, r.moment = G, cov, moment
    return in_out_of_phase(r, None, 2 * math.pi * f, k)


def test_balance_reduction_recovers_a_known_aero_wrench(robot, aero):
    """Tensions made for a sinusoidal motion with the F-15 wrench on it (least-norm solution
    of A t = w_wires(X, Xd, Xdd) - w_aero): the reduction returns the wrench's transfer, and
    its in-phase part equals the first harmonic of the model's own Cm along the motion."""
    f, A = 2.0, math.radians(5.0)
    X0 = robot.home.copy()
    X0[4] = math.radians(10.0)
    t = np.arange(400) / 200.0
    X, Xd, Xdd = _sinusoid(X0, 4, A, f, t)
    w_aero = aero.wrench(X, V, Xd)
    ten = np.empty((t.size, robot.n_wires))
    for i in range(t.size):
        w_wires, _ = robot.inverse_dynamics(X[i], Xd[i], Xdd[i], w_aero[i])
        ten[i] = np.linalg.pinv(robot.structure_matrix(X[i])) @ w_wires
    red = reduce_run(robot, aero, t, X, ten, frequency=f, harmonics=8, axis="pitch", wind_speed=V)
    C = aero.wrench(X, V, Xd)
    C = moment_coefficients(aero, X, C, V)[:, 1]
    np.testing.assert_allclose(red.coefficient, C, atol=1e-9)
    k = aero.chord / (2 * V)
    K, cov, dof = in_out_of_phase(red, None, 2 * math.pi * f, k)
    d = aero.damping_derivatives(X0[4])
    assert K[1] == pytest.approx(d["Cmq"] + d["Cmalphadot"], rel=1e-6)
    st = static_truth(aero, X0, 4, "pitch", A, V)
    assert K[0] == pytest.approx(st["describing"], rel=1e-6)
    # the residuals: Cm's harmonics above the 8th only (the curve bends), so tiny stderrs
    assert dof == t.size - 17 and np.all(np.sqrt(np.diag(cov)) < 1e-4 * np.abs(K))


def test_tare_subtracts_its_transfer(robot, aero):
    """A tare equal to the wind-on run cancels it exactly; its covariance adds."""
    f = 2.0
    t = np.arange(400) / 200.0
    X, _, _ = _sinusoid(robot.home, 4, 0.1, f, t)
    rng = np.random.default_rng(3)
    C = 0.3 * np.cos(2 * math.pi * f * t) + 0.01 * rng.normal(size=t.size)
    K1, cov1, _ = _transfer_of(t, X, C, f, 0.01)

    class R:
        pass

    on = R()
    motion, moment = fit_harmonics(t, X, f, 3), fit_harmonics(t, C, f, 3)
    on.G, on.G_cov = transfer(motion, moment, 4)
    on.moment = moment
    K, cov, _ = in_out_of_phase(on, on, 2 * math.pi * f, 0.01)
    np.testing.assert_allclose(K, 0.0, atol=1e-15)
    np.testing.assert_allclose(cov, 2 * cov1, rtol=1e-12)
    # the residual noise estimate: the 0.01 white noise, within its sampling error
    assert math.sqrt(moment.sigma2[0]) == pytest.approx(0.01, rel=0.1)


def test_flow_signs_and_truths_against_the_file(robot, aero):
    """Pitch: alpha = theta, q = theta_dot; yaw at alpha 0: beta = psi, r = -psi_dot (the
    aircraft's z axis points down). The truths equal the file's numbers: Cnr; Cmq +
    Cmalphadot; the linear-beta Cn slope Cn(0) / beta_table."""
    X = robot.home.copy()
    X[4] = math.radians(10.0)
    assert flow_signs(aero, X, 4, "pitch", V) == pytest.approx((1.0, 1.0), abs=1e-9)
    assert flow_signs(aero, robot.home, 5, "yaw", V) == pytest.approx((1.0, -1.0), abs=1e-9)
    raw = tomllib.loads(default_data_file().read_text())
    dmp = damping_truth(aero, X, 4, "pitch", math.radians(5.0))
    assert dmp["describing"] == pytest.approx(raw["damping"]["Cmq"] + raw["damping"]["Cmalphadot"])
    assert damping_truth(aero, robot.home, 5, "yaw", 0.1)["describing"] == pytest.approx(
        raw["damping"]["Cnr"]
    )
    lat = raw["lateral"]
    slope = lat["Cn"][0] / math.radians(lat["beta_deg"])
    st = static_truth(aero, robot.home, 5, "yaw", math.radians(5.0), V)
    assert st["describing"] == pytest.approx(slope, rel=1e-6)
    assert st["local"] == pytest.approx(slope, rel=1e-6)
    # pitch: the describing slope over +/-5 deg is the first-harmonic slope of Cm
    th = X[4] + math.radians(5.0) * np.sin(np.linspace(0, 2 * math.pi, 4001))
    cm = aero.coefficients(th, 0.0)["Cm"]
    phi = np.linspace(0, 2 * math.pi, 4001)
    ref = np.trapezoid(cm * np.sin(phi), phi) / (math.pi * math.radians(5.0))
    assert static_truth(aero, X, 4, "pitch", math.radians(5.0), V)["describing"] == (
        pytest.approx(ref, rel=1e-6)
    )


def test_shipped_test_files_load():
    p, y = load_test(PITCH), load_test(YAW)
    assert (p.axis, y.axis) == ("pitch", "yaw")
    assert p.aero_file == default_data_file() and p.tare and p.controller == "ctc"
    assert p.mean == pytest.approx(math.radians(10.0)) and p.frequencies == (1.0, 2.0, 3.0)
    assert p.tension_noise == 0.1 and p.attitude_noise == pytest.approx(math.radians(0.01))


@pytest.mark.parametrize(
    ("edit", "field", "reason"),
    [
        (lambda d: d.update(wind_sped=28.8), "wind_sped", "unknown key"),
        (lambda d: d.pop("frequencies_hz"), "frequencies_hz", "missing key"),
        (lambda d: d.update(axis="roll"), "axis", "must be one of pitch, yaw"),
        (lambda d: d.update(aero_file="nowhere.toml"), "aero_file", "does not exist"),
        (lambda d: d.update(frequencies_hz=[2.0, -1.0]), "frequencies_hz", "positive"),
        (lambda d: d.update(cycles=1.5), "cycles", "whole number"),
        (lambda d: d.update(harmonics=90), "harmonics", "Nyquist"),
        (lambda d: d.update(wind_speed=0.0), "wind_speed", "must be within"),
        (lambda d: d.update(controller="pid"), "controller", "unknown controller"),
        (lambda d: d.update(controller_options={"wn": -1.0}), "controller_options.wn", ""),
        (lambda d: d["noise"].update(tension_N=-0.1), "noise.tension_N", ">= 0"),
        (lambda d: d["noise"].update(load_cell=0.1), "noise.load_cell", "unknown key"),
        (lambda d: d.update(amplitude_deg=45.0), "amplitude_deg", "must be within"),
    ],
)
def test_bad_test_files_name_file_field_and_reason(tmp_path, edit, field, reason):
    data = tomllib.loads(PITCH.read_text())
    data["geometry"] = str(ROOT / "problems" / "wdpss8_paper.toml")
    edit(data)
    path = _write_toml(tmp_path / "bad.toml", data)
    with pytest.raises(ScenarioError) as exc:
        load_test(path)
    assert exc.value.file == str(path) and exc.value.field == field
    assert reason in exc.value.reason
