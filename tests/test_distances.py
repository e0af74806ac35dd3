"""Distance kernels (wdpss_opt.distances) against independent references.

Every value is checked against something computed another way: dense sampling with a
Lipschitz error bound, closed-form constructed cases, the other backend, finite differences.
"""

from __future__ import annotations

import ast
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from wdpss_opt import distances as dist_mod
from wdpss_opt.distances import (
    CASADI,
    NUMPY,
    point_box,
    segment_box,
    segment_segment,
    segment_segment_closest,
    segment_triangles,
    xyz,
)
from wdpss_opt.errors import InputError

ROUND = 1e-12  # round-off allowance of the exact kernels (m)


# --------------------------------------------------------------------------------------------
# random cases
# --------------------------------------------------------------------------------------------


def _unit(rng, n):
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def _segment_pairs(seed=0):
    """(p0, p1, q0, q1), each (n, 3): generic, near-parallel, parallel, collinear, crossing,
    short and zero-length pairs."""
    rng = np.random.default_rng(seed)
    cases = []
    n = 60
    cases.append([rng.normal(size=(n, 3)) for _ in range(4)])  # generic
    for k, noise in enumerate((0.0, 1e-9, 1e-6, 1e-3)):  # (near-)parallel, same/opposite sense
        m = 15
        p0 = rng.normal(size=(m, 3))
        d = rng.normal(size=(m, 3))
        lam = rng.uniform(0.2, 2.0, size=(m, 1)) * np.where(np.arange(m)[:, None] % 2, -1, 1)
        q0 = p0 + rng.normal(size=(m, 3)) * (0.3 if k else 1.0)
        q1 = q0 + lam * d + noise * rng.normal(size=(m, 3))
        cases.append([p0, p0 + d, q0, q1])
    m = 15  # collinear, overlapping or not
    p0 = rng.normal(size=(m, 3))
    d = rng.normal(size=(m, 3))
    t = rng.uniform(-2.0, 2.0, size=(m, 2))
    cases.append([p0, p0 + d, p0 + t[:, :1] * d, p0 + t[:, 1:] * d])
    m = 15  # crossing: q passes through a point of [p0, p1]
    p0 = rng.normal(size=(m, 3))
    p1 = rng.normal(size=(m, 3))
    x = p0 + rng.uniform(0, 1, size=(m, 1)) * (p1 - p0)
    e = rng.normal(size=(m, 3))
    u = rng.uniform(0, 1, size=(m, 1))
    cases.append([p0, p1, x - u * e, x + (1 - u) * e])
    m = 20  # short segments
    p0 = rng.normal(size=(m, 3))
    q0 = rng.normal(size=(m, 3))
    cases.append([p0, p0 + 1e-4 * rng.normal(size=(m, 3)), q0, q0 + rng.normal(size=(m, 3))])
    m = 30  # zero-length: p, q or both
    p0 = rng.normal(size=(m, 3))
    q0 = rng.normal(size=(m, 3))
    p1 = np.where(np.arange(m)[:, None] % 3 == 1, p0 + rng.normal(size=(m, 3)), p0)
    q1 = np.where(np.arange(m)[:, None] % 3 == 0, q0 + rng.normal(size=(m, 3)), q0)
    cases.append([p0, p1, q0, q1])
    return [np.concatenate(col) for col in zip(*cases, strict=True)]


def _box_cases(seed=1):
    """(p0, p1, half), each (n, 3): generic, through the box, just missing it (near a face, an
    edge or a corner, with the exact clearance), inside, axis-aligned, zero-length."""
    rng = np.random.default_rng(seed)
    out = []
    n = 40
    half = rng.uniform(0.05, 1.0, size=(n, 3))
    out.append((rng.normal(size=(n, 3)) * 1.5, rng.normal(size=(n, 3)) * 1.5, half))
    n = 40  # through: a chord of the box extended on both sides
    half = rng.uniform(0.05, 1.0, size=(n, 3))
    c = rng.uniform(-1, 1, size=(n, 3)) * half
    d = _unit(rng, n) * rng.uniform(1.0, 3.0, size=(n, 1))
    u = rng.uniform(0.0, 1.0, size=(n, 1))
    out.append((c - u * d, c + (1 - u) * d, half))
    n = 40  # inside entirely
    half = rng.uniform(0.05, 1.0, size=(n, 3))
    out.append((rng.uniform(-1, 1, (n, 3)) * half, rng.uniform(-1, 1, (n, 3)) * half, half))
    n = 30  # axis-aligned
    half = rng.uniform(0.05, 1.0, size=(n, 3))
    p0 = rng.normal(size=(n, 3))
    p1 = p0.copy()
    axis = np.arange(n) % 3
    p1[np.arange(n), axis] += rng.normal(size=n) * 3
    out.append((p0, p1, half))
    n = 20  # zero-length
    half = rng.uniform(0.05, 1.0, size=(n, 3))
    p0 = rng.normal(size=(n, 3)) * 0.8
    out.append((p0, p0.copy(), half))
    p0, p1, half, _ = _just_missing(rng, 60)
    out.append((p0, p1, half))
    return [np.concatenate(col) for col in zip(*out, strict=True)]


def _just_missing(rng, n):
    """Segments in the plane u.x = u.v + gap (u the outward normal of a face, an edge or a
    corner v) through the point v + gap u: they miss the box by exactly `gap`."""
    half = rng.uniform(0.05, 1.0, size=(n, 3))
    sign = rng.choice([-1.0, 1.0], size=(n, 3))
    kind = np.arange(n) % 3  # 0: face, 1: edge, 2: corner
    mask = np.ones((n, 3))
    mask[kind == 0, 1:] = 0.0
    mask[kind == 1, 2] = 0.0
    for i in range(n):  # shuffle which axes are involved
        mask[i] = rng.permutation(mask[i])
    u = sign * mask
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    # a point of the face / edge / corner: free coordinates anywhere inside
    v = np.where(mask > 0, sign * half, rng.uniform(-0.9, 0.9, (n, 3)) * half)
    gap = 10.0 ** rng.uniform(-6, -2, size=(n, 1))
    t = rng.normal(size=(n, 3))
    t -= np.sum(t * u, axis=1, keepdims=True) * u  # tangent to the separating plane
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    x = v + gap * u
    a = rng.uniform(0.1, 2.0, size=(n, 1))
    return x - a * t, x + rng.uniform(0.1, 2.0, size=(n, 1)) * t, half, gap[:, 0]


def _sample(p0, p1, m):
    """(n, m, 3) points evenly spaced along each segment (n, 3)."""
    s = np.linspace(0.0, 1.0, m)
    return p0[:, None, :] + s[None, :, None] * (p1 - p0)[:, None, :]


# --------------------------------------------------------------------------------------------
# segment - segment
# --------------------------------------------------------------------------------------------


def test_segment_segment_against_dense_sampling():
    p0, p1, q0, q1 = _segment_pairs()
    assert len(p0) >= 200
    exact = segment_segment(xyz(p0), xyz(p1), xyz(q0), xyz(q1))
    m = 400
    brute = np.empty(len(p0))
    for i in range(0, len(p0), 8):
        a = _sample(p0[i : i + 8], p1[i : i + 8], m)
        b = _sample(q0[i : i + 8], q1[i : i + 8], m)
        d2 = np.zeros((len(a), m, m))
        for k in range(3):
            d2 += (a[:, :, None, k] - b[:, None, :, k]) ** 2
        brute[i : i + 8] = np.sqrt(d2.min(axis=(1, 2)))
    bound = (np.linalg.norm(p1 - p0, axis=1) + np.linalg.norm(q1 - q0, axis=1)) / (2 * (m - 1))
    assert np.all(exact >= 0.0)
    assert np.all(exact <= brute + ROUND)
    assert np.all(brute - exact <= bound + ROUND)


def test_segment_segment_closest_parameters_realise_the_distance():
    p0, p1, q0, q1 = _segment_pairs(seed=5)
    d, s, t = segment_segment_closest(xyz(p0), xyz(p1), xyz(q0), xyz(q1))
    assert np.all((s >= 0) & (s <= 1) & (t >= 0) & (t <= 1))
    gap = (p0 + s[:, None] * (p1 - p0)) - (q0 + t[:, None] * (q1 - q0))
    np.testing.assert_allclose(np.linalg.norm(gap, axis=1), d, rtol=0, atol=1e-14)


def _one(v):
    """A point as a tuple of 1-element component arrays."""
    return tuple(np.asarray(v, dtype=float).reshape(3, 1))


def _ss(p0, p1, q0, q1):
    return float(segment_segment(_one(p0), _one(p1), _one(q0), _one(q1))[0])


def test_segment_segment_constructed_cases():
    # crossing at a point
    assert _ss((-1, 0, 0), (1, 0, 0), (0.3, -1, 0), (0.3, 2, 0)) <= 1e-15
    # skew, perpendicular, interior closest points
    got = _ss((-1, 0, 0), (1, 0, 0), (0.3, -1, 0.7), (0.3, 2, 0.7))
    assert got == pytest.approx(0.7, abs=1e-15)
    # parallel, overlapping projections: the offset
    assert _ss((0, 0, 0), (2, 0, 0), (1, 0.3, 0.4), (3, 0.3, 0.4)) == pytest.approx(0.5, abs=1e-15)
    # parallel, anti-parallel direction, projections apart by gap 1.5
    got = _ss((0, 0, 0), (2, 0, 0), (5.5, 0.3, 0.4), (3.5, 0.3, 0.4))
    assert got == pytest.approx(np.hypot(0.5, 1.5), abs=1e-15)
    # collinear disjoint: the gap; collinear overlapping: 0
    assert _ss((0, 0, 0), (1, 1, 1), (2, 2, 2), (3, 3, 3)) == pytest.approx(np.sqrt(3), abs=1e-15)
    assert _ss((0, 0, 0), (1, 1, 1), (0.5, 0.5, 0.5), (3, 3, 3)) <= 1e-15
    # a point (zero-length segment) vs a segment: perpendicular foot inside, and beyond an end
    assert _ss((0.5, 2, 0), (0.5, 2, 0), (0, 0, 0), (1, 0, 0)) == pytest.approx(2.0, abs=1e-15)
    assert _ss((0, 0, 0), (1, 0, 0), (4, 4, 0), (4, 4, 0)) == pytest.approx(5.0, abs=1e-15)
    assert _ss((1, 2, 3), (1, 2, 3), (1, 2, 5), (1, 2, 5)) == pytest.approx(2.0, abs=1e-15)
    # touching at an endpoint
    assert _ss((0, 0, 0), (1, 0, 0), (1, 0, 0), (1, 5, 3)) <= 1e-15


# --------------------------------------------------------------------------------------------
# point / segment - box
# --------------------------------------------------------------------------------------------


def test_point_box_against_independent_formula():
    rng = np.random.default_rng(2)
    n = 3000
    half = rng.uniform(0.05, 1.0, size=(n, 3))
    q = rng.uniform(-2.0, 2.0, size=(n, 3)) * half
    q[:300] = np.clip(q[:300], -half[:300], half[:300])  # on the surface (clipped) or inside
    got = point_box(xyz(q), xyz(half))
    clipped = np.clip(q, -half, half)
    outside = np.any(np.abs(q) > half, axis=1)
    ref = np.where(outside, np.linalg.norm(q - clipped, axis=1), -np.min(half - np.abs(q), axis=1))
    assert outside.sum() > 1000 and (~outside).sum() > 200
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-15)
    # exact surface points and the centre
    assert point_box((np.array([0.5]), 0.0, 0.0), (0.5, 0.2, 0.3))[0] == 0.0
    assert point_box((0.0, 0.0, 0.0), (0.5, 0.2, 0.3)) == pytest.approx(-0.2, abs=1e-16)


def test_segment_box_against_dense_sampling():
    p0, p1, half = _box_cases()
    assert len(p0) >= 200
    exact = segment_box(xyz(p0), xyz(p1), xyz(half))
    m = 4001
    pts = _sample(p0, p1, m)
    brute = point_box(xyz(pts), xyz(half[:, None, :])).min(axis=1)
    bound = np.linalg.norm(p1 - p0, axis=1) / (2 * (m - 1))  # point_box is 1-Lipschitz
    assert np.sum(exact < 0) > 60 and np.sum(exact > 0) > 60
    assert np.all(exact <= brute + ROUND)
    assert np.all(brute - exact <= bound + ROUND)


def test_segment_box_just_missing_has_the_constructed_clearance():
    rng = np.random.default_rng(3)
    p0, p1, half, gap = _just_missing(rng, 90)
    got = segment_box(xyz(p0), xyz(p1), xyz(half))
    np.testing.assert_allclose(got, gap, rtol=1e-9, atol=ROUND)


def _sb(p0, p1, half):
    return float(segment_box(_one(p0), _one(p1), tuple(half))[0])


def test_segment_box_constructed_cases():
    h = (1.0, 0.3, 0.5)
    # along x through the centre: the deepest point is the centre, depth min(hy, hz)
    assert _sb((-3, 0, 0), (3, 0, 0), h) == pytest.approx(-0.3, abs=1e-15)
    # along x, ending at the centre, and stopping short of it
    assert _sb((-3, 0, 0), (0, 0, 0), h) == pytest.approx(-0.3, abs=1e-15)
    assert _sb((-3, 0, 0), (-0.9, 0, 0), h) == pytest.approx(-0.1, abs=1e-15)
    # along x, off-centre in y: depth hy - |y|
    assert _sb((-3, 0.2, 0), (3, 0.2, 0), h) == pytest.approx(-0.1, abs=1e-15)
    # along z through the centre of a cube-ish box: -min(h)
    assert _sb((0, 0, -2), (0, 0, 2), h) == pytest.approx(-0.3, abs=1e-15)
    # diagonal chord through the centre (the centre is its deepest point)
    assert _sb((-2, -0.6, -1), (2, 0.6, 1), h) == pytest.approx(-0.3, abs=1e-15)
    # tangent to the face y = hy, and touching an edge / corner from outside
    assert abs(_sb((-3, 0.3, 0.1), (3, 0.3, 0.1), h)) <= 1e-15
    assert abs(_sb((1, 0.3, -2), (1, 0.3, 2), h)) <= 1e-15
    assert abs(_sb((1, 0.3, 0.5), (2, 1, 3), h)) <= 1e-15
    # parallel to z, passing the edge x = 1, y = 0.3 at (0.3, 0.4) from it
    assert _sb((1.3, 0.7, -2), (1.3, 0.7, 2), h) == pytest.approx(0.5, abs=1e-15)
    # corner region: in the plane normal to (1, 1, 1)/sqrt(3) at distance 0.1 beyond the corner
    u = np.ones(3) / np.sqrt(3)
    x = np.array(h) + 0.1 * u
    t = np.array([1.0, -1.0, 0.0]) / np.sqrt(2)
    assert _sb(x - 2 * t, x + 0.5 * t, h) == pytest.approx(0.1, abs=1e-15)
    # a segment ending short of the face: clearance to its endpoint
    assert _sb((-3, 0, 0), (-1.25, 0, 0), h) == pytest.approx(0.25, abs=1e-15)
    # zero-length segment = point_box; entirely inside
    assert _sb((0.9, 0.1, 0.0), (0.9, 0.1, 0.0), h) == pytest.approx(-0.1, abs=1e-15)
    assert _sb((0.5, 0.1, 0.1), (-0.5, -0.1, 0.2), h) == pytest.approx(-0.3, abs=1e-15)  # at y = 0


# --------------------------------------------------------------------------------------------
# segments - triangles
# --------------------------------------------------------------------------------------------


def _point_segment_ref(x, a, b):
    """Distance from points x (..., 3) to the segment [a, b], by clamped projection."""
    d = b - a
    dd = d @ d
    s = np.clip(((x - a) @ d) / dd, 0.0, 1.0) if dd > 0 else np.zeros(x.shape[:-1])
    return np.linalg.norm(x - (a + s[..., None] * d), axis=-1)


def _point_triangle_ref(x, tri):
    """Distance from points x (M, 3) to one triangle (3, 3): plane projection if it falls
    inside (barycentric least squares), else the nearest of the three edges."""
    a, b, c = tri
    edges = np.min([_point_segment_ref(x, tri[i], tri[(i + 1) % 3]) for i in range(3)], axis=0)
    n = np.cross(b - a, c - a)
    if np.linalg.norm(n) < 1e-9 * np.linalg.norm(b - a) * np.linalg.norm(c - a) + 1e-300:
        return edges
    m = np.stack([b - a, c - a], axis=1)  # (3, 2)
    uv, *_ = np.linalg.lstsq(m, (x - a).T, rcond=None)
    inside = (uv[0] >= 0) & (uv[1] >= 0) & (uv[0] + uv[1] <= 1)
    height = np.abs((x - a) @ n) / np.linalg.norm(n)
    return np.where(inside, np.minimum(height, edges), edges)


def test_segment_triangles_against_sampling(monkeypatch):
    rng = np.random.default_rng(4)
    tri = rng.normal(size=(12, 3, 3))
    tri[0, 2] = tri[0, 0] + 0.4 * (tri[0, 1] - tri[0, 0])  # collinear vertices
    tri[1, 1:] = tri[1, 0]  # a point
    k = 40
    p0 = rng.normal(size=(k, 3)) * 1.5
    p1 = p0 + rng.normal(size=(k, 3)) * rng.choice([1.0, 0.1, 0.0], size=(k, 1))
    # segments cutting triangle 2 at an interior point, and lying in the plane of triangle 3
    bary = rng.dirichlet([1, 1, 1], size=8)
    x = bary @ tri[2]
    n2 = np.cross(tri[2, 1] - tri[2, 0], tri[2, 2] - tri[2, 0])
    p0[:4], p1[:4] = x[:4] - 0.3 * n2, x[:4] + 0.2 * n2
    x = bary @ tri[3]
    p0[4:8], p1[4:8] = x[4:], x[4:] + 0.5 * (tri[3, 1] - tri[3, 2])
    exact = segment_triangles(p0, p1, tri)
    m = 801
    pts = _sample(p0, p1, m).reshape(-1, 3)
    brute = np.min([_point_triangle_ref(pts, t) for t in tri], axis=0).reshape(k, m).min(axis=1)
    bound = np.linalg.norm(p1 - p0, axis=1) / (2 * (m - 1))
    assert np.all(exact[:8] <= 1e-12)  # cutting / coplanar-inside segments
    assert np.all(exact <= brute + ROUND)
    assert np.all(brute - exact <= bound + ROUND)
    # blocking over triangles and segments does not change anything
    monkeypatch.setattr(dist_mod, "_BLOCK", 7)
    np.testing.assert_array_equal(segment_triangles(p0, p1, tri), exact)


def test_segment_triangles_constructed_cases():
    tri = np.array([[[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [0.0, 2.0, 0.0]]])
    p = np.array
    # cutting through the interior
    assert segment_triangles(p([[0.5, 0.5, -1.0]]), p([[0.5, 0.5, 1.0]]), tri)[0] == 0.0
    # parallel above at height 0.7, projecting inside
    got = segment_triangles(p([[0.2, 0.2, 0.7]]), p([[1.0, 0.5, 0.7]]), tri)[0]
    assert got == pytest.approx(0.7, abs=1e-15)
    # parallel above, projecting partly outside: still 0.7
    got = segment_triangles(p([[0.5, 0.5, 0.7]]), p([[5.0, 5.0, 0.7]]), tri)[0]
    assert got == pytest.approx(0.7, abs=1e-15)
    # pointing at the plane from above, stopping 0.25 short
    got = segment_triangles(p([[0.5, 0.5, 3.0]]), p([[0.5, 0.5, 0.25]]), tri)[0]
    assert got == pytest.approx(0.25, abs=1e-15)
    # crossing the plane outside the triangle, beside the hypotenuse x + y = 2
    got = segment_triangles(p([[1.5, 1.5, -1.0]]), p([[1.5, 1.5, 1.0]]), tri)[0]
    assert got == pytest.approx(np.sqrt(2) / 2, abs=1e-15)
    # in the plane, inside; two triangles: the nearest wins; no triangles: inf
    assert segment_triangles(p([[0.1, 0.1, 0.0]]), p([[0.3, 0.2, 0.0]]), tri)[0] == 0.0
    two = np.concatenate([tri, tri + p([0.0, 0.0, 0.5])])
    got = segment_triangles(p([[0.2, 0.2, 0.9]]), p([[0.3, 0.2, 0.9]]), two)[0]
    assert got == pytest.approx(0.4, abs=1e-15)
    none = np.zeros((0, 3, 3))
    assert segment_triangles(p([[0.0, 0.0, 0.0]]), p([[1.0, 0, 0]]), none)[0] == np.inf


def test_segment_triangles_rejects_bad_shapes():
    with pytest.raises(InputError, match=r"\(K, 3\)"):
        segment_triangles(np.zeros((2, 2)), np.zeros((2, 2)), np.zeros((1, 3, 3)))
    with pytest.raises(InputError, match=r"\(T, 3, 3\)"):
        segment_triangles(np.zeros((2, 3)), np.zeros((2, 3)), np.zeros((3, 3)))
    with pytest.raises(InputError, match="last axis"):
        xyz(np.zeros((4, 2)))


# --------------------------------------------------------------------------------------------
# backends: numpy blocks, casadi values, gradients, NaN safety
# --------------------------------------------------------------------------------------------


def test_numpy_blocks_and_broadcasting_give_the_same_numbers():
    rng = np.random.default_rng(6)
    n, p = 130, 200  # 26 000 elements: the blocked path
    a = tuple(rng.normal(size=(n, 1)) for _ in range(3))
    b = tuple(rng.normal(size=(n, 1)) for _ in range(3))
    c = tuple(rng.normal(size=(1, p)) for _ in range(3))
    d = tuple(rng.normal(size=(1, p)) for _ in range(3))
    half = (0.8, 0.3, 0.5)
    ss, s, t = segment_segment_closest(a, b, c, d)
    sb = segment_box(a, c, half)
    assert ss.shape == s.shape == t.shape == sb.shape == (n, p)
    np.testing.assert_array_equal(segment_segment(a, b, c, d), ss)
    for i in (0, 57, 129):  # row by row: small inputs, the direct path
        row = [tuple(x[i] for x in v) for v in (a, b)]
        got = segment_segment_closest(*row, c, d)
        for x, y in zip(got, (ss, s, t), strict=True):
            np.testing.assert_array_equal(x[0], y[i])
        np.testing.assert_array_equal(segment_box(row[0], c, half)[0], sb[i])


def _casadi_function(kind, mx=False):
    sym = ca.MX.sym if mx else ca.SX.sym
    x = sym("x", 12)
    h = sym("h", 3)
    pts = [tuple(x[3 * i + k] for k in range(3)) for i in range(4)]
    if kind == "ss":
        val = segment_segment(*pts, ops=CASADI)
    elif kind == "sb":
        val = segment_box(pts[0], pts[1], (h[0], h[1], h[2]), ops=CASADI)
    else:
        val = point_box(pts[0], (h[0], h[1], h[2]), ops=CASADI)
    return ca.Function(kind, [x, h], [val, ca.jacobian(val, x)])


def _numpy_value(kind, x, h):
    """The numpy kernel at stacked inputs x (n, 12), h (n, 3)."""
    pts = [xyz(x[:, 3 * i : 3 * i + 3]) for i in range(4)]
    if kind == "ss":
        return segment_segment(*pts)
    if kind == "sb":
        return segment_box(pts[0], pts[1], xyz(h))
    return point_box(pts[0], xyz(h))


def test_casadi_matches_numpy():
    p0, p1, q0, q1 = _segment_pairs(seed=7)
    x_ss = np.hstack([p0, p1, q0, q1])
    b0, b1, half = _box_cases(seed=8)
    x_sb = np.hstack([b0, b1, b0, b1])
    for kind, x, h in (
        ("ss", x_ss, np.ones((len(x_ss), 3))),
        ("sb", x_sb, half),
        ("pb", x_sb, half),
    ):
        f = _casadi_function(kind).map(len(x))
        val, jac = f(x.T, h.T)
        val = np.array(val).ravel()
        assert np.all(np.isfinite(np.array(jac)))
        np.testing.assert_allclose(val, _numpy_value(kind, x, h), rtol=0, atol=1e-12)
    # column-vector components (elementwise), numeric half
    cols = [ca.SX.sym(f"c{i}", 6) for i in range(12)]
    pts = [tuple(cols[3 * i : 3 * i + 3]) for i in range(4)]
    half0 = (0.8, 0.3, 0.5)
    f = ca.Function(
        "cols", cols, [segment_segment(*pts, ops=CASADI), segment_box(*pts[:2], half0, ops=CASADI)]
    )
    vals = list(x_sb[:6, :6].T) + list(x_ss[:6, 6:].T)
    got_ss, got_sb = (np.array(v).ravel() for v in f(*vals))
    num = [tuple(vals[3 * i : 3 * i + 3]) for i in range(4)]
    np.testing.assert_allclose(got_ss, segment_segment(*num), rtol=0, atol=1e-12)
    np.testing.assert_allclose(got_sb, segment_box(*num[:2], half0), rtol=0, atol=1e-12)
    # MX symbols work too
    f = _casadi_function("sb", mx=True)
    for i in range(0, len(x_sb), 37):
        val = float(f(x_sb[i], half[i])[0])
        ref = _numpy_value("sb", x_sb[i : i + 1], half[i : i + 1])[0]
        assert val == pytest.approx(ref, abs=1e-12)


def _fd_gradient(kind, x, h, step=1e-6):
    """Central differences of the numpy kernel, all 12 coordinates at once: (n, 12)."""
    n = len(x)
    eye = np.eye(12) * step
    xp = (x[:, None, :] + eye[None]).reshape(-1, 12)
    xm = (x[:, None, :] - eye[None]).reshape(-1, 12)
    hh = np.repeat(h, 12, axis=0)
    return ((_numpy_value(kind, xp, hh) - _numpy_value(kind, xm, hh)) / (2 * step)).reshape(n, 12)


def test_casadi_gradients_match_finite_differences():
    rng = np.random.default_rng(9)
    n = 50
    x_ss = rng.normal(size=(n, 12))
    half = rng.uniform(0.2, 1.0, size=(n, 3))
    x_sb = rng.normal(size=(n, 12)) * 1.2
    x_sb[: n // 2, 3:6] = -x_sb[: n // 2, 0:3] * rng.uniform(0.5, 1.5, size=(n // 2, 1))  # hits
    for kind, x, h in (("ss", x_ss, np.ones((n, 3))), ("sb", x_sb, half)):
        f = _casadi_function(kind).map(n)
        val, jac = f(x.T, h.T)
        val = np.array(val).ravel()
        jac = np.array(jac).reshape(n, 12)  # map stacks the (1, 12) rows side by side
        fd = _fd_gradient(kind, x, h)
        if kind == "ss":
            assert np.all(val > 1e-3)
        else:
            assert np.sum(val < -1e-3) >= 10 and np.sum(val > 1e-3) >= 10
        np.testing.assert_allclose(jac, fd, rtol=1e-6, atol=1e-6)
        assert np.max(np.abs(jac)) > 0.1


def test_no_nan_at_degenerate_inputs():
    rows_ss = [
        [0, 0, 0, 1, 0, 0, 0, 1, 0, 1, 1, 0],  # parallel, overlapping
        [0, 0, 0, 1, 0, 0, 2, 1, 0, 3, 1, 0],  # parallel, apart
        [0, 0, 0, 1, 1, 1, 2, 2, 2, 3, 3, 3],  # collinear
        [0, 0, 0, 1, 0, 0, 0.5, 0, 0, 2, 0, 0],  # collinear overlapping (distance 0)
        [0, 0, 0, 0, 0, 0, 1, 1, 1, 2, 0, 1],  # p zero-length
        [0, 0, 0, 0, 0, 0, 1, 1, 1, 1, 1, 1],  # both points
        [0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0],  # the same point
        [-1, 0, 0, 1, 0, 0, 0, -1, 0, 0, 1, 0],  # crossing (distance 0)
        [0, 0, 0, 1, 2, 3, 0, 0, 0, 1, 2, 3],  # identical segments
    ]
    rows_sb = [
        [0, 0, 0, 0, 0, 0],  # zero-length at the centre
        [2, 0, 0, 2, 0, 0],  # zero-length outside
        [-3, 0, 0, 3, 0, 0],  # axis-aligned through the centre
        [-3, 0.5, 0, 3, 0.5, 0],  # tangent to the face y = 0.5
        [1, 0.5, -2, 1, 0.5, 2],  # along an edge
        [1, 0.5, 0.5, 2, 2, 2],  # touching a corner
        [-3, 2, 0, 3, 2, 0],  # axis-aligned, missing
        [0.2, 0.1, 0.1, 0.2, 0.1, 0.1],  # zero-length inside
    ]
    h = np.array([1.0, 0.5, 0.5])
    for kind, rows in (("ss", rows_ss), ("sb", rows_sb)):
        x = np.array(rows, dtype=float)
        if kind == "sb":
            x = np.hstack([x, x])
        f = _casadi_function(kind)
        for xi in x:
            val, jac = f(xi, h)
            assert np.isfinite(float(val)) and np.all(np.isfinite(np.array(jac)))
        ref = _numpy_value(kind, x, np.tile(h, (len(x), 1)))
        assert np.all(np.isfinite(ref))
    np.testing.assert_allclose(
        _numpy_value("ss", np.array(rows_ss, float), np.ones((len(rows_ss), 3))),
        [1, np.sqrt(2), np.sqrt(3), 0, np.sqrt(3), np.sqrt(3), 0, 0, 0],
        atol=1e-15,
    )


def test_module_sits_at_the_bottom_import_layer():
    tree = ast.parse(Path(dist_mod.__file__).read_text())
    imported = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            imported |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            imported.add("." * node.level + (node.module or ""))
    package = {m for m in imported if m.startswith(".") or m.startswith("wdpss_opt")}
    assert package <= {".errors", "wdpss_opt.errors"}
    third_party = {m.split(".")[0] for m in imported if not m.startswith(".")}
    assert third_party <= {"__future__", "casadi", "numpy", "collections", "dataclasses", "typing"}
    assert NUMPY.name == "numpy" and CASADI.name == "casadi"
