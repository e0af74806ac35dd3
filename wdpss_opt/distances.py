"""Exact distance kernels between wire segments and model primitives, one formula for two backends.

Backends
--------
Every kernel is written once against a tiny namespace of elementwise functions, :class:`Ops`,
and runs on either backend:

* :data:`NUMPY` -- batched evaluation. A point is a 3-tuple of components ``(x, y, z)``, each an
  ndarray (or float); the components of all the arguments only need to broadcast together,
  e.g. ``(N, P)`` arrays for N poses times P wire/primitive pairs. Results have the broadcast
  shape. Pass separate component arrays (``xyz`` splits an ``(..., 3)`` array into strided
  views; contiguous components are faster).
* :data:`CASADI` -- symbolic evaluation for a planner's smooth constraints. Each component is a
  casadi ``SX``/``MX`` (scalar or column vector, operated on elementwise), and the kernels
  return an expression of the same kind, to be wrapped in a ``casadi.Function`` or used in an
  ``Opti`` problem and differentiated by AD.

Beware that a ``(3, N)`` ndarray also unpacks as a 3-tuple (its rows), while an ``(N, 3)``
array must be split with :func:`xyz` first.

No division can produce inf/NaN in either backend, even in a branch that is not selected
(casadi evaluates both branches of ``if_else`` and AD differentiates through them): every
denominator is bounded away from zero (an ``fmax`` floor, or a sum of floored weights), and
distances come out of :attr:`Ops.sqrt0`, a square root whose casadi version has a finite (zero)
derivative at 0.

Units and signs
---------------
All lengths are metres. :func:`segment_segment` and :func:`segment_triangles` are unsigned
(>= 0, 0 when the two sets touch or cross). :func:`point_box` and :func:`segment_box` are signed:
positive = clearance (Euclidean distance to the box), negative = minus the penetration depth
(minus the distance from the deepest point to the nearest face). Wires are treated as their
centrelines: subtract the wire radius (and any margin) from the result to get a clearance.

Smoothness (Danskin)
--------------------
A segment-segment or segment-box distance is the value of a convex minimisation over the
segment parameter(s) (for the squared distance a convex QP). By Danskin's theorem it is
differentiable wherever the minimiser is unique (and the distance is > 0), with gradient equal
to the partial gradient at the fixed minimiser. The kernels compute that minimiser in closed
form (clamped, or as the active piece of a max), so at such generic points casadi's AD
gradient of the kernel is the true gradient. An unsigned distance has no gradient where it is
exactly 0 (the Euclidean norm has a cone point there): the casadi kernels then return the
subgradient 0, never NaN. Where minimisers or active pieces tie (parallel segments with
overlapping projections, a segment parallel to a box face, ...) AD returns the gradient of one
of the tied pieces.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from .errors import InputError

__all__ = [
    "CASADI",
    "NUMPY",
    "Ops",
    "point_box",
    "segment_box",
    "segment_segment",
    "segment_segment_closest",
    "segment_triangles",
    "xyz",
]

Component = Any  # np.ndarray | float | casadi.SX | casadi.MX
Vec3 = tuple[Component, Component, Component]

# Squared length below which a segment counts as a point (1e-12 m).
_EPS_LEN2 = 1e-24
# Direction component below which a segment counts as not moving along that box axis (m).
_EPS_LEN = 1e-12
# a*e - b^2 below this fraction of a*e (sin^2 of the angle) counts as parallel.
_EPS_PARALLEL = 1e-12
# Absolute floor of denominators that are exactly 0 only together with their numerators.
_TINY = 1e-300


@dataclass(frozen=True)
class Ops:
    """Elementwise functions the kernels are written in; one instance per backend.

    ``where(cond, a, b)`` selects elementwise (both operands are evaluated in either backend),
    ``clip(x, lo, hi) = fmin(fmax(x, lo), hi)``, ``copysign(a, b)`` = ``|a|`` with the sign of
    ``b`` (``-0.0`` counts as negative, so ``copysign(1, b)`` is never 0), and ``sqrt0`` is a
    square root of a non-negative argument whose derivative at exactly 0 is 0 instead of inf
    (numpy computes no derivatives, so there it is ``np.sqrt``).
    """

    name: str
    fmin: Callable[[Any, Any], Any]
    fmax: Callable[[Any, Any], Any]
    sqrt: Callable[[Any], Any]
    sqrt0: Callable[[Any], Any]
    fabs: Callable[[Any], Any]
    copysign: Callable[[Any, Any], Any]
    where: Callable[[Any, Any, Any], Any]
    clip: Callable[[Any, Any, Any], Any]

    def __repr__(self) -> str:
        return f"Ops({self.name})"


def _is_scalar(x: Any) -> bool:
    return isinstance(x, (float, int))


# NumPy's maximum/minimum take a slow loop when one operand is a scalar, clip with two scalar
# bounds a fast one, and clip with array bounds a slow one: dispatch to the fast variant.
def _np_fmax(a: Any, b: Any) -> Any:
    if _is_scalar(b):
        return np.clip(a, b, np.inf)
    if _is_scalar(a):
        return np.clip(b, a, np.inf)
    return np.maximum(a, b)


def _np_fmin(a: Any, b: Any) -> Any:
    if _is_scalar(b):
        return np.clip(a, -np.inf, b)
    if _is_scalar(a):
        return np.clip(b, -np.inf, a)
    return np.minimum(a, b)


def _np_clip(x: Any, lo: Any, hi: Any) -> Any:
    if _is_scalar(lo) and _is_scalar(hi):
        return np.clip(x, lo, hi)
    return _np_fmin(_np_fmax(x, lo), hi)


def _ca_sqrt0(x: Any) -> Any:
    pos = x > 0
    return ca.if_else(pos, ca.sqrt(ca.if_else(pos, x, 1.0)), 0.0)


def _ca_clip(x: Any, lo: Any, hi: Any) -> Any:
    return ca.fmin(ca.fmax(x, lo), hi)


NUMPY = Ops(
    name="numpy",
    fmin=_np_fmin,
    fmax=_np_fmax,
    sqrt=np.sqrt,
    sqrt0=np.sqrt,
    fabs=np.abs,
    copysign=np.copysign,
    where=np.where,
    clip=_np_clip,
)

CASADI = Ops(
    name="casadi",
    fmin=ca.fmin,
    fmax=ca.fmax,
    sqrt=ca.sqrt,
    sqrt0=_ca_sqrt0,
    fabs=ca.fabs,
    copysign=ca.copysign,
    where=ca.if_else,
    clip=_ca_clip,
)

# NumPy evaluation runs on blocks of this many elements: the temporaries (96 kB each) stay in
# cache and below glibc's mmap threshold (128 kB), so they are neither page-faulted in afresh
# nor evicted; 2-3x faster than whole (10 000 x 40) arrays.
_BLOCK = 12000


def _run(kernel: Callable[..., Any], vecs: tuple[Vec3, ...], ops: Ops) -> Any:
    """``kernel(*vecs, ops=ops)``; with NUMPY on large inputs, block by block.

    NumPy components are made float arrays (0-d ones plain floats, for the fast scalar loops);
    above two blocks they are broadcast to the common shape, flattened and fed to the kernel a
    block at a time (a loop over blocks of elements, not over poses).
    """
    if ops is not NUMPY:
        return kernel(*vecs, ops=ops)
    comps = [np.asarray(c, dtype=float) for v in vecs for c in v]
    shape = np.broadcast_shapes(*(c.shape for c in comps))
    size = int(np.prod(shape))

    def call(parts: list[Any]) -> Any:
        return kernel(*(tuple(parts[3 * k : 3 * k + 3]) for k in range(len(vecs))), ops=ops)

    if size <= 2 * _BLOCK:
        return call([float(c) if c.ndim == 0 else c for c in comps])
    flat = [float(c) if c.ndim == 0 else np.broadcast_to(c, shape).reshape(-1) for c in comps]
    blocks = [
        call([c if isinstance(c, float) else c[i : i + _BLOCK] for c in flat])
        for i in range(0, size, _BLOCK)
    ]
    if isinstance(blocks[0], tuple):
        return tuple(np.concatenate(col).reshape(shape) for col in zip(*blocks, strict=True))
    return np.concatenate(blocks).reshape(shape)


def xyz(points: Any) -> Vec3:
    """Split an ``(..., 3)`` array (or sequence of 3 numbers) into its component tuple."""
    a = np.asarray(points, dtype=float)
    if a.shape[-1:] != (3,):
        raise InputError(f"points must have a last axis of length 3, got shape {a.shape}")
    return a[..., 0], a[..., 1], a[..., 2]


# --------------------------------------------------------------------------------------------
# segment - segment
# --------------------------------------------------------------------------------------------


def _segment_segment(p0: Vec3, p1: Vec3, q0: Vec3, q1: Vec3, *, ops: Ops) -> tuple[Any, Any, Any]:
    f_max, clip = ops.fmax, ops.clip
    d1x, d1y, d1z = p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2]
    d2x, d2y, d2z = q1[0] - q0[0], q1[1] - q0[1], q1[2] - q0[2]
    rx, ry, rz = p0[0] - q0[0], p0[1] - q0[1], p0[2] - q0[2]
    a = d1x * d1x + d1y * d1y + d1z * d1z
    e = d2x * d2x + d2y * d2y + d2z * d2z
    b = d1x * d2x + d1y * d2y + d1z * d2z
    c = d1x * rx + d1y * ry + d1z * rz
    f = d2x * rx + d2y * ry + d2z * rz
    ae = a * e
    # Line-line minimiser, clamped. Parallel (or a point): the numerator is ~0 too and any
    # clamped value in [0, 1] is a valid start; the floor only keeps the quotient finite.
    den = f_max(ae - b * b, ae * _EPS_PARALLEL + _TINY)
    s = clip((b * f - c * e) / den, 0.0, 1.0)
    t = clip((b * s + f) / f_max(e, _EPS_LEN2), 0.0, 1.0)
    s = clip((b * t - c) / f_max(a, _EPS_LEN2), 0.0, 1.0)
    wx = rx + s * d1x - t * d2x
    wy = ry + s * d1y - t * d2y
    wz = rz + s * d1z - t * d2z
    return ops.sqrt0(wx * wx + wy * wy + wz * wz), s, t


def segment_segment_closest(
    p0: Vec3, p1: Vec3, q0: Vec3, q1: Vec3, *, ops: Ops = NUMPY
) -> tuple[Any, Any, Any]:
    """Distance between the closed segments [p0, p1] and [q0, q1], and the closest parameters.

    Returns ``(dist, s, t)`` with ``dist = |p(s) - q(t)|``, ``p(s) = p0 + s (p1 - p0)``,
    ``q(t) = q0 + t (q1 - q0)``, ``s, t`` in [0, 1]. Clamped closest-point algorithm in the
    spirit of Ericson, *Real-Time Collision Detection*, 5.1.9, written branch-free: start from
    the clamped minimiser ``s0`` of the two lines, then ``t = clamp(argmin_t |p(s0) - q(t)|)``
    and ``s = clamp(argmin_s |p(s) - q(t)|)``. This is exact for crossing, skew, parallel and
    collinear segments (for parallel ones any ``s0`` in [0, 1] works: the two projections
    realise the gap of the two intervals) and for zero-length segments (a point, below
    1e-12 m). Where the minimiser is not unique (parallel overlapping segments) ``(s, t)`` is one
    of the minimisers.
    """
    return _run(_segment_segment, (p0, p1, q0, q1), ops)


def segment_segment(p0: Vec3, p1: Vec3, q0: Vec3, q1: Vec3, *, ops: Ops = NUMPY) -> Any:
    """Distance (m, >= 0) between the closed segments [p0, p1] and [q0, q1].

    Centreline distance: 0 when the segments cross or touch. Exact, including parallel,
    collinear and zero-length segments; see :func:`segment_segment_closest` (which also returns
    the closest-point parameters) for the algorithm and the module docstring for the
    differentiability remark.
    """
    return _run(lambda *v, ops: _segment_segment(*v, ops=ops)[0], (p0, p1, q0, q1), ops)


# --------------------------------------------------------------------------------------------
# point / segment - axis-aligned box centred at the origin
# --------------------------------------------------------------------------------------------


def _point_box(q: Vec3, half: Vec3, *, ops: Ops) -> Any:
    f_max = ops.fmax
    ux = ops.fabs(q[0]) - half[0]
    uy = ops.fabs(q[1]) - half[1]
    uz = ops.fabs(q[2]) - half[2]
    ox, oy, oz = f_max(ux, 0.0), f_max(uy, 0.0), f_max(uz, 0.0)
    inside = ops.fmin(f_max(f_max(ux, uy), uz), 0.0)
    return ops.sqrt0(ox * ox + oy * oy + oz * oz) + inside


def point_box(q: Vec3, half: Vec3, *, ops: Ops = NUMPY) -> Any:
    """Signed distance (m) from the point q to the box [-hx, hx] x [-hy, hy] x [-hz, hz].

    ``half = (hx, hy, hz)`` (floats or arrays broadcasting with q, >= 0). Outside: Euclidean
    distance to the box; inside: minus the distance to the nearest face,
    ``max_k(|q_k| - h_k)``; 0 on the surface.
    """
    return _run(_point_box, (q, half), ops)


def _segment_box(p0: Vec3, p1: Vec3, half: Vec3, *, ops: Ops) -> Any:
    f_min, f_max, clip = ops.fmin, ops.fmax, ops.clip
    eps = _EPS_LEN
    # Per axis, reflected so the segment moves towards +: P = sign(d) p, g = |d|.
    g, c, e, a, b, w, ps, hs = [], [], [], [], [], [], [], []
    for k in range(3):
        dk = p1[k] - p0[k]
        gk = ops.fabs(dk)
        pk = ops.copysign(1.0, dk) * p0[k]
        hk = half[k]
        ck = pk - hk  # I_k(0), increasing line I_k(s) = g s + c
        ek = -hk - pk  # D_k(0), decreasing line D_k(s) = -g s + e
        go = f_max(gk, eps)
        ginv = 1.0 / go
        g.append(gk)
        c.append(ck)
        e.append(ek)
        a.append(ek * ginv)  # slab interval of axis k: [a_k, b_k]
        b.append((hk - pk) * ginv)
        w.append(go * go)
        ps.append(pk)
        hs.append(hk)

    # ---- inside value: 1-D LP min_s max_k(|q_k(s)| - h_k) -----------------------------------
    m = f_max(f_max(c[0], c[1]), c[2])
    m = f_max(m, f_max(f_max(e[0] - g[0], e[1] - g[1]), e[2] - g[2]))  # D_k(1)
    m = f_max(m, -f_min(f_min(hs[0], hs[1]), hs[2]))
    for i, j in ((0, 1), (0, 2), (1, 2)):
        rden = 1.0 / f_max(g[i] + g[j], eps)
        vij = c[i] + g[i] * rden * (e[j] - c[i])
        vji = c[j] + g[j] * rden * (e[i] - c[j])
        m = f_max(m, f_max(vij, vji))

    # ---- outside distance: minimise sum_k w_k dist(s, [a_k, b_k])^2 ------------------------
    a_max = f_max(f_max(a[0], a[1]), a[2])
    b_min = f_min(f_min(b[0], b[1]), b[2])
    w_a = w[0] * (a[0] >= a_max) + w[1] * (a[1] >= a_max) + w[2] * (a[2] >= a_max)
    w_b = w[0] * (b[0] <= b_min) + w[1] * (b[1] <= b_min) + w[2] * (b[2] <= b_min)
    s0 = (w_a * a_max + w_b * b_min) / (w_a + w_b)
    num = w[0] * clip(s0, a[0], b[0]) + w[1] * clip(s0, a[1], b[1]) + w[2] * clip(s0, a[2], b[2])
    s = clip(num / (w[0] + w[1] + w[2]), 0.0, 1.0)
    out2 = 0.0
    for k in range(3):
        uk = f_max(ops.fabs(ps[k] + s * g[k]) - hs[k], 0.0)
        out2 = out2 + uk * uk
    # m if the segment reaches into the box, else the outside distance (an arithmetic select:
    # np.where is slow, and the mask carries no derivative)
    return m + (m > 0.0) * (ops.sqrt0(out2) - m)


def segment_box(p0: Vec3, p1: Vec3, half: Vec3, *, ops: Ops = NUMPY) -> Any:
    """Signed distance (m) from the segment [p0, p1] to the box [-h, h]^3 centred at the origin.

    ``min over s in [0, 1]`` of :func:`point_box` at ``q(s) = p0 + s (p1 - p0)``, the segment
    being given in the box frame. Positive = clearance, negative = minus the depth of the
    deepest point of the segment (e.g. a segment along x through the centre of the box gives
    ``-min(hy, hz)`` if ``hx`` is not smaller), 0 when it touches.

    Exact and closed-form (no iteration), in two parts, both convex problems in ``s``. Axis by
    axis the segment is first reflected so that it moves towards +: ``g_k = |d_k|``,
    ``P_k = sign(d_k) p0_k``; then ``I_k(s) = g_k s + c_k`` and ``D_k(s) = -g_k s + e_k`` are
    the increasing and decreasing ones of ``+-q_k(s) - h_k`` (``c_k = P_k - h_k``,
    ``e_k = -P_k - h_k``).

    * Inside value ``m = min_s max_k(|q_k(s)| - h_k)``, a 1-D linear program in ``(s, m)``:
      ``m`` is feasible iff every lower bound on ``s`` is below every upper bound, so ``m`` is
      the largest of the bounds that each pair of constraints implies: ``I_k(0)``, ``D_k(1)``,
      ``-h_k`` (where ``I_k`` and ``D_k`` cross, ``q_k = 0``) and, for ``i != j``, the value
      where ``I_i`` and ``D_j`` cross. ``m > 0`` iff the segment misses the box.
    * Outside distance: the squared distance to the box along the line is
      ``F(s) = sum_k w_k dist(s, [a_k, b_k])^2`` with ``w_k = g_k^2`` and ``[a_k, b_k]`` the
      parameter interval inside the slab ``|q_k| <= h_k``. With ``B = min b_k`` and
      ``A = max a_k``: if ``A > B`` the minimiser over the line lies in ``[B, A]``, where the
      axes attaining B and A are active throughout and the third one is active on at most one
      side; so the vertex ``s0`` of the first two quadratics, followed by one fixed-point step
      of ``F' = 0``, ``s = sum_k w_k clip(s0, a_k, b_k) / sum_k w_k``, is the exact minimiser
      (the third axis adds ``w (s - a)^2`` or ``w (s - b)^2`` only if ``s0`` is outside its
      slab, and then so is ``s``). If ``A <= B`` the same two steps stay at ``s0`` in
      ``[A, B]``, where ``F = 0``. Convexity gives the minimiser on [0, 1] by clamping.

    Combined: the outside distance if ``m > 0``, else ``m``. Along an axis where the segment
    moves by less than 1e-12 m the outside part treats it as moving by 1e-12 m (error below
    ~4e-12 m; exactly axis-aligned segments are exact); a zero-length segment gives
    :func:`point_box` of the point.
    """
    return _run(_segment_box, (p0, p1, half), ops)


# --------------------------------------------------------------------------------------------
# segments - triangle mesh (numpy only)
# --------------------------------------------------------------------------------------------


def segment_triangles(p0: Any, p1: Any, triangles: Any) -> np.ndarray:
    """Distance (m, >= 0) from each segment [p0[k], p1[k]] to the nearest triangle (numpy only).

    ``p0``, ``p1``: ``(K, 3)``; ``triangles``: ``(T, 3, 3)`` (triangle, vertex, xyz). Returns
    ``(K,)``: 0 where the segment touches or cuts a triangle, ``inf`` if ``T == 0``.

    Exact. If a segment misses a triangle, some closest pair has a segment endpoint or a point
    of a triangle edge (were both relative-interior points, the segment would be parallel to
    the plane and could slide to one of them), so the distance is the least of the 3
    segment-edge distances and, for each endpoint whose projection falls inside the triangle,
    its height over the plane (an endpoint projecting outside is closest to an edge, which the
    segment-edge distances already bound). A crossing is an endpoint pair on both sides of the
    plane whose crossing point is inside (0). Degenerate triangles (zero area, or the sine of
    an angle below ~1e-9) are treated as their three edges. Segments x triangles are processed
    in blocks of ~12 000 pairs, so temporaries stay at a few MB whatever K and T.
    """
    p0 = np.asarray(p0, dtype=float)
    p1 = np.asarray(p1, dtype=float)
    tri = np.asarray(triangles, dtype=float)
    if p0.ndim != 2 or p0.shape[1] != 3 or p1.shape != p0.shape:
        raise InputError(f"p0 and p1 must both be (K, 3) arrays, got {p0.shape} and {p1.shape}")
    if tri.ndim != 3 or tri.shape[1:] != (3, 3):
        raise InputError(f"triangles must be a (T, 3, 3) array, got shape {tri.shape}")
    n_seg, n_tri = p0.shape[0], tri.shape[0]
    out = np.full(n_seg, np.inf)
    if n_seg == 0 or n_tri == 0:
        return out

    # Per-triangle data, (T,) component arrays.
    v = [tuple(np.ascontiguousarray(tri[:, i, k]) for k in range(3)) for i in range(3)]
    edges = [tuple(v[(i + 1) % 3][k] - v[i][k] for k in range(3)) for i in range(3)]
    e2 = tuple(v[2][k] - v[0][k] for k in range(3))
    n = _cross(edges[0], e2)
    nn = _dot(n, n)
    flat = ~(nn > 1e-18 * _dot(edges[0], edges[0]) * _dot(e2, e2)) | ~(nn > 0.0)
    inv_norm = 1.0 / np.sqrt(np.where(flat, 1.0, nn))
    nhat = tuple(n[k] * inv_norm for k in range(3))
    plane_off = _dot(nhat, v[0])
    # Edge functions: (x - v_i) . (n x E_i) >= 0 for all i  <=>  x projects into the triangle.
    edge_n = [_cross(n, edges[i]) for i in range(3)]
    edge_off = [_dot(edge_n[i], v[i]) for i in range(3)]

    cols = min(n_tri, _BLOCK)
    rows = max(1, _BLOCK // cols)
    for r0 in range(0, n_seg, rows):
        r1 = min(n_seg, r0 + rows)
        a0 = tuple(p0[r0:r1, k, None] for k in range(3))
        a1 = tuple(p1[r0:r1, k, None] for k in range(3))
        best = out[r0:r1]
        for t0 in range(0, n_tri, cols):
            sl = slice(t0, min(n_tri, t0 + cols))
            dist = _segment_triangle_block(
                a0,
                a1,
                [tuple(x[sl] for x in vi) for vi in v],
                flat[sl],
                tuple(x[sl] for x in nhat),
                plane_off[sl],
                [tuple(x[sl] for x in en) for en in edge_n],
                [x[sl] for x in edge_off],
            )
            np.minimum(best, dist.min(axis=1), out=best)
    return out


def _segment_triangle_block(a0, a1, v, flat, nhat, plane_off, edge_n, edge_off) -> np.ndarray:
    """(K, T) distances of the segments (K, 1) components to the triangles (T,) components."""
    dist = _segment_segment(a0, a1, v[0], v[1], ops=NUMPY)[0]
    np.minimum(dist, _segment_segment(a0, a1, v[1], v[2], ops=NUMPY)[0], out=dist)
    np.minimum(dist, _segment_segment(a0, a1, v[2], v[0], ops=NUMPY)[0], out=dist)
    h0 = _dot(a0, nhat) - plane_off  # signed heights of the endpoints over the plane
    h1 = _dot(a1, nhat) - plane_off
    alpha = [_dot(a0, edge_n[i]) - edge_off[i] for i in range(3)]
    beta = [_dot(a1, edge_n[i]) - edge_off[i] for i in range(3)]
    solid = ~flat
    in0 = solid & (alpha[0] >= 0.0) & (alpha[1] >= 0.0) & (alpha[2] >= 0.0)
    in1 = solid & (beta[0] >= 0.0) & (beta[1] >= 0.0) & (beta[2] >= 0.0)
    np.minimum(dist, np.where(in0, np.abs(h0), np.inf), out=dist)
    np.minimum(dist, np.where(in1, np.abs(h1), np.inf), out=dist)
    # Crossing of the plane at x = a0 + t (a1 - a0), t = h0 / (h0 - h1), inside the triangle.
    dh = h0 - h1
    crosses = solid & (h0 * h1 <= 0.0) & (dh != 0.0)
    t = h0 / np.where(crosses, dh, 1.0)
    hit = crosses
    for i in range(3):
        hit &= alpha[i] + t * (beta[i] - alpha[i]) >= 0.0
    dist[hit] = 0.0
    return dist


def _dot(u: Vec3, v: Vec3) -> Any:
    return u[0] * v[0] + u[1] * v[1] + u[2] * v[2]


def _cross(u: Vec3, v: Vec3) -> Vec3:
    return (
        u[1] * v[2] - u[2] * v[1],
        u[2] * v[0] - u[0] * v[2],
        u[0] * v[1] - u[1] * v[0],
    )
