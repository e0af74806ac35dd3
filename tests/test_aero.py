"""Tests of the quasi-steady aerodynamic model ``wdpss_opt.aero``.

Reference numbers are typed in from ``paper/AERO.md`` (not read from the data file), and the
geometry (alpha, beta, lift and drag directions) is rebuilt here from its definitions.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from wdpss_opt.aero import AeroModel, default_data_file
from wdpss_opt.errors import AeroDataError, InputError
from wdpss_opt.rotations import rot_zyx_np

# paper/AERO.md, longitudinal table (beta = 0) and lateral table (beta = +9 deg)
ALPHA = [-20, -10, 0, 10, 20, 30, 40, 45, 50, 60]
CL = [-0.997, -0.614, -0.004, 0.652, 1.216, 1.594, 1.733, 1.710, 1.627, 1.310]
CD = [0.441, 0.121, 0.0181, 0.0974, 0.538, 0.931, 1.296, 1.455, 1.593, 1.795]
CM = [0.097, -0.001, 0.005, -0.040, -0.124, -0.216, -0.309, -0.360, -0.415, -0.533]
ALPHA_LAT = [0, 10, 20, 30, 45, 60]
CY9 = [-0.163, -0.158, -0.118, -0.081, -0.034, 0.239]
CL9 = [-0.0141, -0.0203, -0.0205, -0.0182, -0.0171, -0.0203]
CN9 = [0.0237, 0.0150, -0.0012, -0.0139, -0.0184, -0.0134]
S, B, C = 0.0353, 0.326, 0.1215  # 1:40 reference values of AERO.md
RHO = 1.225
V = 28.8
D = math.radians


@pytest.fixture(scope="module")
def model() -> AeroModel:
    return AeroModel.from_file()


def pose(roll=0.0, pitch=0.0, yaw=0.0, p=(0.0, 0.0, 1.0)):
    return np.array([*p, roll, pitch, yaw], dtype=float)


def qS(model, v=V):
    return 0.5 * RHO * v**2 * model.area


# --------------------------------------------------------------------------- data


def test_reference_values_at_1_to_40(model):
    assert model.area == pytest.approx(S, rel=2e-3)
    assert model.span == pytest.approx(B, rel=2e-3)
    assert model.chord == pytest.approx(C, rel=2e-3)
    assert model.air_density == RHO
    np.testing.assert_array_equal(model.moment_reference, [0.0, 0.0, 0.0])
    # AERO.md: q = 508 Pa and q S = 17.9 N per unit coefficient at 28.8 m/s
    assert model.dynamic_pressure(V) == pytest.approx(508.0, abs=0.5)
    assert qS(model) == pytest.approx(17.9, abs=0.05)


def test_tabulated_points_reproduced(model):
    a = np.radians(ALPHA)
    c = model.coefficients(a, 0.0)
    np.testing.assert_allclose(c["CL"], CL, atol=1e-10)
    np.testing.assert_allclose(c["CD"], CD, atol=1e-10)
    np.testing.assert_allclose(c["Cm"], CM, atol=1e-10)
    np.testing.assert_allclose([c[k] for k in ("CY", "Cl", "Cn")], 0.0, atol=0.0)
    for sign in (+1, -1):
        lat = model.coefficients(np.radians(ALPHA_LAT), sign * D(9.0))
        np.testing.assert_allclose(lat["CY"], sign * np.array(CY9), atol=1e-10)
        np.testing.assert_allclose(lat["Cl"], sign * np.array(CL9), atol=1e-10)
        np.testing.assert_allclose(lat["Cn"], sign * np.array(CN9), atol=1e-10)


def test_lateral_secant_slope_is_linear_in_beta(model):
    a = np.radians([0.0, 20.0, 45.0])
    for beta_deg in (-30.0, -4.5, 3.0, 18.0):
        c = model.coefficients(a, D(beta_deg))
        k = beta_deg / 9.0
        np.testing.assert_allclose(c["CY"], k * np.array([CY9[0], CY9[2], CY9[4]]), atol=1e-10)
        np.testing.assert_allclose(c["Cn"], k * np.array([CN9[0], CN9[2], CN9[4]]), atol=1e-10)
    # longitudinal coefficients do not depend on beta
    np.testing.assert_allclose(
        model.coefficients(a, D(20.0))["CL"], model.coefficients(a, 0.0)["CL"], atol=0
    )


def test_sine_beta_law(model):
    m = dataclasses.replace(model, beta_law="sine")
    c9 = m.coefficients(0.0, D(9.0))
    c90 = m.coefficients(0.0, D(90.0))
    assert float(c9["CY"]) == pytest.approx(CY9[0], abs=1e-10)
    assert float(c90["CY"]) == pytest.approx(CY9[0] / math.sin(D(9.0)), rel=1e-9)


# --------------------------------------------------------------------------- geometry


def brief_angles(X):
    """alpha, beta from v_ac = diag(-1, 1, -1) R^T (-V, 0, 0), as the project contract says."""
    R = rot_zyx_np(X[3:6])
    v_ac = np.diag([-1.0, 1.0, -1.0]) @ R.T @ np.array([-V, 0.0, 0.0])
    return math.atan2(v_ac[2], v_ac[0]), math.asin(v_ac[1] / V)


def test_pitch_is_angle_of_attack(model):
    for theta in np.linspace(-89.5, 89.5, 359):
        a, b = model.angles(pose(pitch=D(theta)))
        assert a == pytest.approx(D(theta), abs=1e-12)
        assert b == pytest.approx(0.0, abs=1e-12)
        # the nose (a_1 = (-0.7675, 0, 0)) is up for theta > 0
        nose = rot_zyx_np(np.array([0.0, D(theta), 0.0])) @ np.array([-0.7675, 0.0, 0.0])
        assert np.sign(nose[2]) == np.sign(theta)


def test_yaw_is_sideslip_with_positive_sign(model):
    for theta, psi in [(0.0, 10.0), (0.0, -25.0), (30.0, 15.0), (-40.0, 60.0)]:
        a, b = model.angles(pose(pitch=D(theta), yaw=D(psi)))
        assert a == pytest.approx(D(theta), abs=1e-12)
        assert b == pytest.approx(D(psi), abs=1e-12)
    # positive yaw: wind from the starboard side, side force to port (-y of the fixed frame)
    w = model.wrench(pose(yaw=D(10.0)), V)
    assert w[1] == pytest.approx(qS(model) * CY9[0] * 10.0 / 9.0, rel=1e-9)
    assert w[1] < 0


def test_angles_match_contract_formula_on_random_poses(model):
    rng = np.random.default_rng(1)
    X = np.column_stack(
        [
            rng.normal(size=(200, 3)),
            rng.uniform(-np.pi, np.pi, 200),
            rng.uniform(-1.5, 1.5, 200),
            rng.uniform(-1.5, 1.5, 200),
        ]
    )
    alpha, beta = model.angles(X)
    ref = np.array([brief_angles(x) for x in X])
    np.testing.assert_allclose(alpha, ref[:, 0], atol=1e-12)
    np.testing.assert_allclose(beta, ref[:, 1], atol=1e-10)


# --------------------------------------------------------------------------- wrench


@pytest.mark.parametrize("i", range(len(ALPHA)))
def test_pitch_wrench_by_hand(model, i):
    # lift perpendicular to the wind (up, +z), drag along the wind (+x), nose-up Cm about +y
    theta = ALPHA[i]
    w = model.wrench(pose(pitch=D(theta)), V)
    q = 0.5 * RHO * V**2 * model.area
    expected = [q * CD[i], 0.0, q * CL[i], 0.0, q * model.chord * CM[i], 0.0]
    np.testing.assert_allclose(w, expected, atol=1e-9)


def test_wrench_matches_wind_axes_geometry(model):
    """F = qS (CD e_x + CL L + CY (L x e_x)), M = qS (b Cl x_ac + c Cm y_ac + b Cn z_ac)."""
    rng = np.random.default_rng(2)
    ex = np.array([1.0, 0.0, 0.0])
    for _ in range(100):
        X = pose(rng.uniform(-np.pi, np.pi), rng.uniform(-1.4, 1.4), rng.uniform(-1.4, 1.4))
        R = rot_zyx_np(X[3:])
        alpha, beta = brief_angles(X)
        c = {k: float(v) for k, v in model.coefficients(alpha, beta).items()}
        # lift: perpendicular to the wind and to the wing (y_b), on the side of the model's "up"
        lift = np.cross(ex, R[:, 1])
        lift /= np.linalg.norm(lift)
        lift *= np.sign(lift @ R[:, 2])
        side = np.cross(lift, ex)
        x_ac, y_ac, z_ac = -R[:, 0], R[:, 1], -R[:, 2]
        q = qS(model)
        F = q * (c["CD"] * ex + c["CL"] * lift + c["CY"] * side)
        M = q * (
            model.span * c["Cl"] * x_ac + model.chord * c["Cm"] * y_ac + model.span * c["Cn"] * z_ac
        )
        np.testing.assert_allclose(model.wrench(X, V), np.r_[F, M], atol=1e-9)


def test_position_does_not_matter_and_batch_equals_single(model):
    rng = np.random.default_rng(3)
    X = np.column_stack([rng.normal(size=(50, 3)), rng.uniform(-1.2, 1.2, size=(50, 3))])
    Vs = rng.uniform(0.0, 40.0, 50)
    W = model.wrench(X, Vs)
    single = np.array([model.wrench(x, v) for x, v in zip(X, Vs, strict=True)])
    np.testing.assert_allclose(W, single, atol=1e-12)
    X2 = X.copy()
    X2[:, :3] = 0.0
    np.testing.assert_allclose(model.wrench(X2, Vs), W, atol=1e-12)


def test_wrench_scales_with_v_squared_and_density(model):
    X = pose(0.3, D(35.0), D(-12.0))
    w1 = model.wrench(X, 10.0)
    np.testing.assert_allclose(model.wrench(X, 20.0), 4.0 * w1, rtol=1e-12)
    np.testing.assert_allclose(model.wrench(X, 0.0), 0.0, atol=0.0)
    thin = dataclasses.replace(model, air_density=RHO / 2)
    np.testing.assert_allclose(thin.wrench(X, 10.0), 0.5 * w1, rtol=1e-12)


def test_moment_reference_shift(model):
    r = np.array([0.05, -0.02, 0.01])
    shifted = dataclasses.replace(model, moment_reference=r)
    rng = np.random.default_rng(4)
    for _ in range(20):
        X = pose(*rng.uniform(-1.2, 1.2, 3), p=rng.normal(size=3))
        w, w2 = model.wrench(X, V), shifted.wrench(X, V)
        rF = rot_zyx_np(X[3:]) @ r
        np.testing.assert_allclose(w2[:3], w[:3], atol=1e-12)
        np.testing.assert_allclose(w2[3:], w[3:] + np.cross(rF, w[:3]), atol=1e-12)


# --------------------------------------------------------------------------- extrapolation


def test_continuity_at_table_ends(model):
    for end in (60.0, -20.0):
        lo = model.coefficients(D(end - 1e-7), 0.1)
        hi = model.coefficients(D(end + 1e-7), 0.1)
        for k in lo:
            assert abs(hi[k] - lo[k]) <= 1e-6 * max(abs(lo[k]), 1e-3), k


def test_normal_force_level_60_to_90(model):
    a = np.radians(np.linspace(60.0, 90.0, 301))
    c = model.coefficients(a, 0.0)
    cn = c["CL"] * np.cos(a) + c["CD"] * np.sin(a)
    assert cn.min() >= 1.9 and cn.max() <= 2.5
    # negative side keeps the same plate level, by the documented assumption
    a = np.radians(np.linspace(-90.0, -75.0, 151))
    c = model.coefficients(a, 0.0)
    cn = c["CL"] * np.cos(a) + c["CD"] * np.sin(a)
    assert -2.5 <= cn.min() and cn.max() <= -1.9


def test_extrapolated_samples_follow_viterna_corrigan(model):
    """At 65, 70, ..., 90 deg (and -25, ..., -90) the values are Viterna-Corrigan's."""
    for a0, cl0, cd0, cm0, degs in (
        (60.0, 1.310, 1.795, -0.533, [65.0, 70.0, 80.0, 90.0]),
        (-20.0, -0.997, 0.441, 0.097, [-30.0, -45.0, -60.0, -90.0]),
    ):
        r0, cdmax = D(a0), 2.2
        a2 = (cl0 - cdmax * math.sin(r0) * math.cos(r0)) * math.sin(r0) / math.cos(r0) ** 2
        b2 = (cd0 - cdmax * math.sin(r0) ** 2) / math.cos(r0)
        cn0 = cl0 * math.cos(r0) + cd0 * math.sin(r0)
        for deg in degs:
            a = D(deg)
            cl = cdmax / 2 * math.sin(2 * a) + a2 * math.cos(a) ** 2 / math.sin(a)
            cd = cdmax * math.sin(a) ** 2 + b2 * math.cos(a)
            cn = cl * math.cos(a) + cd * math.sin(a)
            c = model.coefficients(a, 0.0)
            assert float(c["CL"]) == pytest.approx(cl, abs=1e-9)
            assert float(c["CD"]) == pytest.approx(cd, abs=1e-9)
            assert float(c["Cm"]) == pytest.approx(cm0 * cn / cn0, abs=1e-9)
    # documented table: CN(70) = 2.213, CN(90) = CD(90) = 2.2, CL(90) = 0
    c = model.coefficients(np.radians([70.0, 90.0]), 0.0)
    assert c["CL"][0] * math.cos(D(70)) + c["CD"][0] * math.sin(D(70)) == pytest.approx(
        2.213, abs=1e-3
    )
    assert c["CD"][1] == pytest.approx(2.2, abs=1e-12)
    assert c["CL"][1] == pytest.approx(0.0, abs=1e-12)


# --------------------------------------------------------------------------- smoothness


def test_finite_value_and_jacobian_on_dense_grid(model):
    f = model.casadi_function()
    Xs, Vs = ca.SX.sym("X", 6), ca.SX.sym("V")
    w_s = f(Xs, ca.SX.zeros(6), Vs)
    jac = ca.Function("j", [Xs, Vs], [w_s, ca.jacobian(w_s, Xs)])
    al, be = np.meshgrid(np.linspace(-90, 90, 181), np.linspace(-30, 30, 61))
    n = al.size
    for roll in (0.0, 0.7):
        X = np.zeros((6, n))
        X[2], X[3], X[4], X[5] = 1.0, roll, np.radians(al.ravel()), np.radians(be.ravel())
        w, J = jac.map(n)(X, V)
        assert np.all(np.isfinite(np.array(w))) and np.all(np.isfinite(np.array(J)))
    # roll = 0: alpha and beta are the grid itself; the force balance in x is qS CD
    w = np.array(jac.map(n)(np.vstack([np.zeros((3, n)), np.zeros(n), X[4], X[5]]), V)[0])
    cd = model.coefficients(X[4], X[5])["CD"]
    np.testing.assert_allclose(w[0], qS(model) * cd, atol=1e-9)


def test_second_derivatives_finite(model):
    f = model.casadi_function()
    Xs = ca.SX.sym("X", 6)
    lam = ca.DM(np.arange(1.0, 7.0))
    H = ca.Function("h", [Xs], [ca.hessian(ca.dot(lam, f(Xs, ca.SX.zeros(6), V)), Xs)[0]])
    al, be = np.meshgrid(np.linspace(-90, 90, 61), np.linspace(-30, 30, 13))
    X = np.zeros((6, al.size))
    X[3], X[4], X[5] = 0.3, np.radians(al.ravel()), np.radians(be.ravel())
    Hv = np.array(H.map(al.size)(X))
    assert np.all(np.isfinite(Hv))


def test_jacobian_matches_finite_differences(model):
    f = model.casadi_function()
    Xs = ca.SX.sym("X", 6)
    J = ca.Function("J", [Xs], [ca.jacobian(f(Xs, ca.SX.zeros(6), V), Xs)])
    rng = np.random.default_rng(5)
    h = 1e-6
    for _ in range(30):
        X = pose(rng.uniform(-1.5, 1.5), rng.uniform(-1.5, 1.5), rng.uniform(-0.5, 0.5))
        Jfd = np.column_stack(
            [(model.wrench(X + h * e, V) - model.wrench(X - h * e, V)) / (2 * h) for e in np.eye(6)]
        )
        np.testing.assert_allclose(np.array(J(X)), Jfd, rtol=1e-5, atol=1e-6)


def test_callable_with_sx_mx_and_map(model):
    f = model.casadi_function()
    assert f is model.casadi_function()  # cached
    rng = np.random.default_rng(6)
    X = np.column_stack([rng.normal(size=(7, 3)), rng.uniform(-1.2, 1.2, size=(7, 3))])
    ref = model.wrench(X, V)
    for sym in (ca.SX, ca.MX):
        Xs, Vs = sym.sym("X", 6, 7), sym.sym("V", 1, 7)
        g = ca.Function("g", [Xs, Vs], [f.map(7)(Xs, sym.zeros(6, 7), Vs)])
        np.testing.assert_allclose(np.array(g(X.T, np.full((1, 7), V))).T, ref, atol=1e-12)
        # an MX objective through the function: gradient equals the sum of the jacobians
        x1 = sym.sym("x", 6)
        grad = ca.Function("gr", [x1], [ca.gradient(ca.sum1(f(x1, sym.zeros(6), V)), x1)])
        Jfd = np.array(
            [
                (model.wrench(X[0] + 1e-6 * e, V) - model.wrench(X[0] - 1e-6 * e, V)).sum() / 2e-6
                for e in np.eye(6)
            ]
        )
        np.testing.assert_allclose(np.array(grad(X[0])).ravel(), Jfd, rtol=1e-5, atol=1e-6)


def test_bad_inputs_raise(model):
    with pytest.raises(InputError):
        model.wrench([0, 0, 1, np.nan, 0, 0], V)
    with pytest.raises(InputError):
        model.wrench(np.zeros(5), V)
    with pytest.raises(InputError):
        model.wrench(np.zeros(6), -1.0)
    with pytest.raises(InputError):
        model.wrench(np.zeros((3, 6)), [1.0, 2.0])


# --------------------------------------------------------------------------- data files


def test_scale_change_in_a_user_file(model, tmp_path):
    text = default_data_file().read_text().replace("scale = 40.0", "scale = 20.0")
    path = tmp_path / "f15_1to20.toml"
    path.write_text(text)
    m20 = AeroModel.from_file(path)
    assert m20.area == pytest.approx(4 * model.area, rel=1e-12)
    X = pose(0.2, D(25.0), D(7.0))
    w40, w20 = model.wrench(X, V), m20.wrench(X, V)
    np.testing.assert_allclose(w20[:3], 4 * w40[:3], rtol=1e-12)
    np.testing.assert_allclose(w20[3:], 8 * w40[3:], rtol=1e-12)


def _edit(tmp_path: Path, old: str, new: str) -> Path:
    text = default_data_file().read_text()
    assert old in text, old
    path = tmp_path / "bad.toml"
    path.write_text(text.replace(old, new, 1))
    return path


BAD = [
    ("density_kg_m3 = 1.225", "", "air.density_kg_m3", "missing key"),
    ("beta_deg = 9.0", "beta_deg = 9.0\nbeta_dge = 9.0", "lateral.beta_dge", "unknown key"),
    ("[air]", "[aire]\nx = 1\n[air]", "aire", "unknown key"),
    (
        "alpha_deg = [-20.0, -10.0, 0.0",
        "alpha_deg = [-20.0, 0.0, -10.0",
        "longitudinal.alpha_deg",
        "strictly increasing",
    ),
    (
        "alpha_deg = [0.0, 10.0, 20.0, 30.0, 45.0, 60.0]",
        "alpha_deg = [0.0, 10.0, 20.0, 30.0, 45.0]",
        "lateral.CY",
        "unequal length",
    ),
    ("CD = [0.441,", "CD = [nan,", "longitudinal.CD", "finite"),
    ("Cn = [0.0237,", "Cn = [inf,", "lateral.Cn", "finite"),
    (
        "area_full_m2 = 56.49",
        "area_full_m2 = 0.0",
        "reference.area_full_m2",
        "reference area must be positive",
    ),
    (
        "area_full_m2 = 56.49",
        "area_full_m2 = -5.0",
        "reference.area_full_m2",
        "reference area must be positive",
    ),
    ("scale = 40.0", "scale = 0", "reference.scale", "must be > 0"),
    # issue 11: sizes full / scale^2 that divide by zero or overflow
    ("scale = 40.0", "scale = 1e-300", "reference.scale", "must lie within 1e-06 to 1e+06"),
    ("scale = 40.0", "scale = 1e200", "reference.scale", "must lie within 1e-06 to 1e+06"),
    ('beta_law = "linear"', 'beta_law = "cubic"', "lateral.beta_law", "unknown law"),
    (
        'method = "viterna-corrigan"',
        'method = "lindenburg"',
        "extrapolation.method",
        "unknown method",
    ),
    ("beta_deg = 9.0", "beta_deg = 0.0", "lateral.beta_deg", "non-zero"),
    (
        "moment_reference_m = [0.0, 0.0, 0.0]",
        "moment_reference_m = [0.0, 0.0]",
        "reference.moment_reference_m",
        "must have 3 entries",
    ),
    ("CL = [-0.997,", 'CL = ["x",', "longitudinal.CL", "entry 'x' is not a number"),
    (
        "alpha_deg = [-20.0, -10.0, 0.0",
        "alpha_deg = [-95.0, -10.0, 0.0",
        "longitudinal.alpha_deg",
        "strictly between -90 and 90",
    ),
    (
        "cd_max_positive = 2.2",
        "cd_max_positive = -1.0",
        "extrapolation.cd_max_positive",
        "positive",
    ),
    ("[longitudinal]", "[longitudinal\n", "<file>", "not valid TOML"),
]


@pytest.mark.parametrize(("old", "new", "field", "reason"), BAD)
def test_bad_file_names_file_field_reason(tmp_path, old, new, field, reason):
    path = _edit(tmp_path, old, new)
    with pytest.raises(AeroDataError) as info:
        AeroModel.from_file(path)
    err = info.value
    assert err.field == field
    assert reason in err.reason
    assert str(path) in str(err) and field in str(err)
    assert isinstance(err, ValueError)


def test_missing_file(tmp_path):
    with pytest.raises(AeroDataError, match="cannot be read"):
        AeroModel.from_file(tmp_path / "nope.toml")


def test_batched_wrench_reuses_one_map_and_matches_single_poses():
    m = AeroModel.from_file()
    rng = np.random.default_rng(3)
    X = np.zeros((5, 6))
    X[:, 2] = 1.0
    X[:, 3:] = np.deg2rad(rng.uniform(-60, 60, (5, 3)))
    w1 = m.wrench(X, 28.8)
    w2 = m.wrench(X + 0.0, 28.8)
    np.testing.assert_array_equal(w1, w2)
    assert list(m._maps) == [("aero_wrench", 5)]  # built once for this batch size
    for k in range(5):
        np.testing.assert_allclose(w1[k], m.wrench(X[k], 28.8), rtol=1e-13, atol=1e-12)
