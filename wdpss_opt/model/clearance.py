"""Clearances of a rig at a pose: wire to wire, wire to model shape, model shape to tunnel wall.

Conventions (``docs/interference.md``), all in metres:

- wire i is the segment from its base joint ``B_i`` to its model joint ``P_i = p + R a_i``, of
  radius ``d_i / 2`` (``[cable] diameter``);
- ``wire_wire[i, j]``: distance between the centrelines minus both radii; ``inf`` on the diagonal
  and for pairs that share a base or a model joint (they touch there by design; joints closer
  than ``joint_exclusion`` count as shared: two eyelets a millimetre apart);
- ``wire_shape[i, k]``: distance from wire i's centreline to the surface of shape k minus the
  wire's radius, over the wire without the ``joint_exclusion`` next to its model joint (``inf``
  when the wire is shorter than that). Negative inside a capsule or box (minus the depth of the
  deepest point); a mesh's distance is unsigned, so a wire cutting a mesh gives ``-radius``;
- ``shape_wall[k]``: distance from the farthest point of shape k to the tunnel wall, positive
  inside (no tunnel: not computed).

The formulas come from :mod:`wdpss_opt.distances`, written once for numpy and CasADi: the numpy
path (:func:`clearances`) is exact and batched over poses; :func:`clearance_function` builds the
same elementary clearances as one CasADi Function of the pose (meshes left out: a mesh distance
is not smooth), smooth wherever the closest points are unique, for the planner.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from ..distances import CASADI, NUMPY, Ops, segment_box, segment_segment, segment_triangles
from ..errors import InputError
from ..geometry import COORDINATE_MAX, Geometry
from ..rotations import rot_zyx_np, rot_zyx_sym
from ..shapes import Box, Capsule, Mesh
from .arrays import real_array

#: Poses per numpy chunk: bounds the temporaries to a few tens of MB.
CHUNK = 2048
#: Largest angle of a pose (rad) accepted: beyond it cos/sin lose all precision.
ANGLE_MAX = 1e6
#: The CasADi form's value for a wire shorter than the joint exclusion (numpy: inf), m.
SHORT_WIRE = 1e3
#: Joints closer than this are the same joint (m).
SAME_JOINT = 1e-9


@dataclass(frozen=True)
class Layout:
    """Which elementary clearances a geometry has, and their names (built once per geometry)."""

    pairs: np.ndarray  # (P, 2) wire pairs that share no joint, i < j
    radius: np.ndarray  # (n,) wire radii
    wire_names: tuple[str, ...]
    shape_names: tuple[str, ...]
    extreme: tuple  # every shape's extreme points (Q, 3), owner (Q,), radius (Q,)
    extreme_start: np.ndarray  # (m,) first point of each shape in ``extreme``
    # broad phase: each shape's centre (m, 3), its bounding radius (outer) and a radius whose
    # ball about the centre is inside the shape (inner; 0 for a mesh: no interior point known)
    centre: np.ndarray
    outer: np.ndarray
    inner: np.ndarray

    @classmethod
    def of(cls, g: Geometry) -> Layout:
        n = g.n_wires
        near = max(SAME_JOINT, g.interference.joint_exclusion)
        pairs = [
            (i, j)
            for i in range(n)
            for j in range(i + 1, n)
            if np.linalg.norm(g.base[i] - g.base[j]) > near
            and np.linalg.norm(g.attach[i] - g.attach[j]) > near
        ]
        ext = [s.extreme_points() for s in g.shapes]
        counts = [len(p) for p, _ in ext]
        pts = np.concatenate([p for p, _ in ext]) if ext else np.zeros((0, 3))
        owner = np.repeat(np.arange(len(ext)), counts)
        rad = np.repeat(np.array([r for _, r in ext], dtype=float), counts)
        return cls(
            np.array(pairs, dtype=int).reshape(-1, 2),
            0.5 * np.asarray(g.cable_diameter, dtype=float),
            tuple(g.wire_names),
            tuple(s.name for s in g.shapes),
            (pts, owner, rad),
            np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(int) if ext else np.zeros(0, int),
            *_spheres(g.shapes),
        )


def _spheres(shapes) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centre, outer and inner radius of every shape (see :class:`Layout`)."""
    c, outer, inner = [], [], []
    for s in shapes:
        if isinstance(s, Capsule):
            c.append(0.5 * (s.a + s.b))
            outer.append(0.5 * np.linalg.norm(s.b - s.a) + s.radius)
            inner.append(s.radius)
        elif isinstance(s, Box):
            c.append(s.center)
            outer.append(float(np.linalg.norm(s.half)))
            inner.append(float(s.half.min()))
        else:
            lo, hi = s.vertices.min(axis=0), s.vertices.max(axis=0)
            c.append(0.5 * (lo + hi))
            outer.append(float(np.linalg.norm(s.vertices - 0.5 * (lo + hi), axis=1).max()))
            inner.append(-np.inf)  # no upper bound from a mesh's centre
    return np.array(c).reshape(-1, 3), np.array(outer), np.array(inner)


@dataclass(frozen=True)
class Clearances:
    """Clearances at one pose (arrays without the leading N) or at N poses (leading N).

    Attributes (the three matrices are None in a ``minimum_only`` result):
        wire_wire: (N, n, n) symmetric, m; ``inf`` on the diagonal and for joint-sharing pairs.
        wire_shape: (N, n, m), m (m = number of shapes).
        shape_wall: (N, m), m, or None without a ``[tunnel]``.
        minimum: (N,) the smallest of all, m.
        wire_names, shape_names: labels of the rows and columns.
    """

    wire_wire: np.ndarray
    wire_shape: np.ndarray
    shape_wall: np.ndarray | None
    minimum: np.ndarray
    wire_names: tuple[str, ...]
    shape_names: tuple[str, ...]
    _which: np.ndarray

    @property
    def closest(self) -> str | list[str]:
        """What gives the minimum, e.g. ``"wire 4 (4 left-tail) - shape 'stabilator'"``."""
        labels = [self._label(int(k)) for k in np.atleast_1d(self._which)]
        return labels if np.ndim(self._which) else labels[0]

    def at(self, k: int) -> Clearances:
        """The one-pose result of pose ``k`` of a many-pose result."""
        if not np.ndim(self.minimum):
            raise InputError("Clearances.at: this is already a one-pose result")
        N = len(self.minimum)
        if isinstance(k, bool) or not isinstance(k, int | np.integer) or not -N <= k < N:
            raise InputError(
                f"Clearances.at: k must be an integer pose index within [0, {N}), got {k!r}"
            )

        def pick(a):
            return None if a is None else a[k]

        return Clearances(
            pick(self.wire_wire),
            pick(self.wire_shape),
            pick(self.shape_wall),
            self.minimum[k],
            self.wire_names,
            self.shape_names,
            self._which[k],
        )

    def smallest(self, k: int = 5) -> list[tuple[float, str]]:
        """The ``k`` smallest finite clearances of a one-pose result, with their labels."""
        if np.ndim(self.minimum):
            raise InputError("Clearances.smallest: take one pose first (result.at(k))")
        if self.wire_wire is None:
            raise InputError("Clearances.smallest: a minimum_only result has no matrices")
        if isinstance(k, bool) or not isinstance(k, int | np.integer) or k < 1:
            raise InputError(f"Clearances.smallest: k must be a whole number >= 1, got {k!r}")
        flat = [self.wire_wire.ravel(), self.wire_shape.ravel()]
        flat += [] if self.shape_wall is None else [self.shape_wall]
        allc = np.concatenate(flat)
        n = len(self.wire_names)
        upper = np.zeros(allc.shape, dtype=bool)
        upper[: n * n] = np.triu(np.ones((n, n), dtype=bool), 1).ravel()
        upper[n * n :] = True
        idx = [i for i in np.argsort(allc, kind="stable") if upper[i] and np.isfinite(allc[i])]
        return [(float(allc[i]), self._label(int(i))) for i in idx[:k]]

    def closest_at(self, idx) -> list[str]:
        """Labels of what gives the minimum at the poses ``idx`` (many-pose results)."""
        return [self._label(int(self._which[i])) for i in np.asarray(idx, dtype=int)]

    def _label(self, k: int) -> str:
        n, m = len(self.wire_names), len(self.shape_names)
        w = self.wire_names
        if k < n * n:
            i, j = divmod(k, n)
            return f"wire {i + 1} ({w[i]}) - wire {j + 1} ({w[j]})"
        k -= n * n
        if k < n * m:
            i, s = divmod(k, m)
            return f"wire {i + 1} ({w[i]}) - shape {self.shape_names[s]!r}"
        k -= n * m
        return f"shape {self.shape_names[k]!r} - tunnel wall"

    def ok(self, clearance_min: float) -> np.ndarray | bool:
        """True where every clearance is at least ``clearance_min`` (m)."""
        return self.minimum >= clearance_min


# --------------------------------------------------------------------- the one formula
def _wire_segments(ops: Ops, p, R, g: Geometry):
    """Wires in the body frame: base ends and checked ends (joint exclusion removed), lengths.

    ``p`` (3 components), ``R`` (3 x 3 nested components) of the pose; the wire index runs along
    the components' last axis (numpy) or the column (CasADi).
    """
    B, a = g.base, g.attach
    d = [B[:, k] - p[k] for k in range(3)]
    base = [R[0][k] * d[0] + R[1][k] * d[1] + R[2][k] * d[2] for k in range(3)]  # R^T (B - p)
    rel = [base[k] - a[:, k] for k in range(3)]
    length = ops.sqrt(rel[0] * rel[0] + rel[1] * rel[1] + rel[2] * rel[2])
    scale = g.interference.joint_exclusion / ops.fmax(length, 1e-300)
    end = tuple(a[:, k] + scale * rel[k] for k in range(3))
    return tuple(base), end, length


def _capsule_clearance(ops: Ops, base, end, cap: dict, wire_radius):
    """Wire-capsule clearances: centreline to axis distance minus both radii.

    ``cap``: components ``a``, ``b`` and ``radius`` of one capsule (floats) or of several
    (arrays broadcasting against the wire components), as :func:`_capsule_params` gives them.
    """
    d = segment_segment(base, end, cap["a"], cap["b"], ops=ops)
    return d - cap["radius"] - wire_radius


def _box_clearance(ops: Ops, base, end, box: dict, wire_radius):
    """Wire-box clearances: signed distance of the centreline to the box minus the wire radius
    (``box``: ``center``, ``rot`` (box axes in the body frame, nested), ``half``)."""

    def local(pt):
        q = [pt[k] - box["center"][k] for k in range(3)]
        r = box["rot"]
        return tuple(r[0][k] * q[0] + r[1][k] * q[1] + r[2][k] * q[2] for k in range(3))

    return segment_box(local(base), local(end), box["half"], ops=ops) - wire_radius


def _capsule_params(c: Capsule) -> dict:
    """A capsule's parameters as floats."""
    return {"a": tuple(c.a.tolist()), "b": tuple(c.b.tolist()), "radius": c.radius}


def _box_params(b: Box) -> dict:
    """A box's parameters as floats."""
    return {"center": b.center.tolist(), "rot": b.rotation.tolist(), "half": tuple(b.half)}


def _fixed(p, R, pts: np.ndarray) -> tuple:
    """Body-frame points (k, 3) in the fixed frame: p + R pts (components over k)."""
    return tuple(
        p[i] + R[i][0] * pts[:, 0] + R[i][1] * pts[:, 1] + R[i][2] * pts[:, 2] for i in range(3)
    )


def _wall(ops: Ops, tunnel, pts) -> Any:
    """Distance to the wall of points given by components, positive inside."""
    if tunnel.kind == "cylinder":
        q = [pts[k] - tunnel.axis_point[k] for k in range(3)]
        e = tunnel.axis_direction
        along = q[0] * e[0] + q[1] * e[1] + q[2] * e[2]
        r2 = q[0] * q[0] + q[1] * q[1] + q[2] * q[2] - along * along
        return 0.5 * tunnel.diameter - ops.sqrt0(ops.fmax(r2, 0.0))
    out = None
    for k in range(3):
        dk = 0.5 * tunnel.size[k] - ops.fabs(pts[k] - tunnel.center[k])
        out = dk if out is None else ops.fmin(out, dk)
    return out


_KINDS = {
    "capsule": (Capsule, _capsule_params, _capsule_clearance),
    "box": (Box, _box_params, _box_clearance),
}


# --------------------------------------------------------------------- numpy, batched
def _pose_parts(X: np.ndarray):
    R = rot_zyx_np(X[:, 3:])
    p = tuple(X[:, k, None] for k in range(3))
    Rc = [[R[:, i, j, None] for j in range(3)] for i in range(3)]
    return p, Rc


def _wire_wire(g: Geometry, lay: Layout, p, R) -> np.ndarray:
    """(N, n, n) wire-wire clearances, inf for joint-sharing pairs and the diagonal."""
    N, n = p[0].shape[0], g.n_wires
    ww = np.full((N, n, n), np.inf)
    if len(lay.pairs):
        i, j = lay.pairs[:, 0], lay.pairs[:, 1]
        P = _fixed(p, R, g.attach)  # (N, n) components
        d = segment_segment(
            tuple(g.base[i, k] for k in range(3)),
            tuple(P[k][:, i] for k in range(3)),
            tuple(g.base[j, k] for k in range(3)),
            tuple(P[k][:, j] for k in range(3)),
        )
        d = d - lay.radius[i] - lay.radius[j]
        ww[:, i, j] = d
        ww[:, j, i] = d
    return ww


def _shape_wall(g: Geometry, lay: Layout, p, R) -> np.ndarray:
    """(N, m) distance of each shape's farthest point to the tunnel wall."""
    pts, _, rad = lay.extreme
    d = _wall(NUMPY, g.tunnel, _fixed(p, R, pts)) - rad  # (N, points)
    return np.minimum.reduceat(d, lay.extreme_start, axis=1)


def _chunk(g: Geometry, lay: Layout, X: np.ndarray) -> dict[str, np.ndarray]:
    N, n, m = X.shape[0], g.n_wires, len(g.shapes)
    p, R = _pose_parts(X)
    ww = _wire_wire(g, lay, p, R)
    ws = np.full((N, n, m), np.inf)
    base, end, length = _wire_segments(NUMPY, p, R, g)
    short = length <= g.interference.joint_exclusion
    for k, s in enumerate(g.shapes):  # one shape at a time: (N, n) arrays stay in cache
        if not isinstance(s, Mesh):
            _, params, fn = _KINDS[s.kind]
            c = fn(NUMPY, base, end, params(s), lay.radius)
            ws[:, :, k] = np.where(short, np.inf, c)
    meshes = [(k, s) for k, s in enumerate(g.shapes) if isinstance(s, Mesh)]
    if meshes:
        seg0 = np.stack(base, axis=-1).reshape(-1, 3)
        seg1 = np.stack(end, axis=-1).reshape(-1, 3)
    for k, s in meshes:
        c = segment_triangles(seg0, seg1, s.triangles).reshape(N, n) - lay.radius
        ws[:, :, k] = np.where(short, np.inf, c)
    out = {"wire_wire": ww, "wire_shape": ws}
    if g.tunnel is not None and m:
        out["shape_wall"] = _shape_wall(g, lay, p, R)
    elif g.tunnel is not None:
        out["shape_wall"] = np.zeros((N, 0))
    return out


def _point_segment(c, p0, p1) -> np.ndarray:
    """Distance of body-frame points c (3 components) to the segments p0 -> p1 (components;
    all broadcast together)."""
    d = [p1[k] - p0[k] for k in range(3)]
    w = [c[k] - p0[k] for k in range(3)]
    dd = d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
    t = np.clip((w[0] * d[0] + w[1] * d[1] + w[2] * d[2]) / np.maximum(dd, 1e-300), 0.0, 1.0)
    e = [w[k] - t * d[k] for k in range(3)]
    return np.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])


def _chunk_minimum(g: Geometry, lay: Layout, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The exact smallest clearance of each pose and its flat index (as in :func:`clearances`).

    Broad phase: wire-shape pairs whose lower bound (distance to the shape's bounding sphere)
    exceeds an upper bound of the pose's minimum (exact wire-wire and wall values; distance to
    a ball inside a shape) cannot give the minimum and are not computed exactly.
    """
    N, n, m = X.shape[0], g.n_wires, len(g.shapes)
    p, R = _pose_parts(X)
    ww = _wire_wire(g, lay, p, R).reshape(N, -1)
    best_i = np.argmin(ww, axis=1)
    best = ww[np.arange(N), best_i]
    if g.tunnel is not None and m:
        sw = _shape_wall(g, lay, p, R)
        k = np.argmin(sw, axis=1)
        v, idx = sw[np.arange(N), k], n * n + n * m + k
        better = (v < best) | ((v == best) & (idx < best_i))  # ties: the first, as argmin
        best = np.where(better, v, best)
        best_i = np.where(better, idx, best_i)
    if not m:
        return best, best_i
    base, end, length = _wire_segments(NUMPY, p, R, g)
    short = (length <= g.interference.joint_exclusion)[:, :, None]
    b3 = tuple(c[:, :, None] for c in base)
    e3 = tuple(c[:, :, None] for c in end)
    dc = _point_segment(lay.centre.T, b3, e3) - lay.radius[:, None]  # (N, n, m)
    lb = np.where(short, np.inf, dc - lay.outer)
    ub = dc - lay.inner
    bound = np.minimum(best, np.where(short, np.inf, ub).reshape(N, -1).min(axis=1))
    cand = lb <= bound[:, None, None]
    V = np.full((N, n, m), np.inf)
    for k, s in enumerate(g.shapes):
        rows, wires = np.nonzero(cand[:, :, k])
        if not rows.size:
            continue
        b = tuple(c[rows, wires] for c in base)
        e = tuple(c[rows, wires] for c in end)
        r = lay.radius[wires]
        if isinstance(s, Mesh):
            V[rows, wires, k] = segment_triangles(np.stack(b, -1), np.stack(e, -1), s.triangles) - r
        else:
            _, params, fn = _KINDS[s.kind]
            V[rows, wires, k] = fn(NUMPY, b, e, params(s), r)
    flat = V.reshape(N, -1)
    k = np.argmin(flat, axis=1)
    v, idx = flat[np.arange(N), k], n * n + k
    better = (v < best) | ((v == best) & (idx < best_i))  # ties: the first, as argmin
    best = np.where(better, v, best)
    best_i = np.where(better, idx, best_i)
    return best, best_i


def clearances(robot_or_geometry, X, *, minimum_only: bool = False) -> Clearances:
    """Exact clearances at one pose ``(6,)`` or many ``(N, 6)`` (see the module docstring).

    ``minimum_only``: only ``minimum`` and ``closest`` (the matrices are None), through a broad
    phase that skips the wire-shape pairs that cannot give the minimum: the same values,
    several times faster on the paper rig (``benchmarks/bench_interference.py``).
    """
    g = getattr(robot_or_geometry, "geometry", robot_or_geometry)
    lay = _layout(robot_or_geometry)
    Xa = real_array("X", X)
    single = Xa.ndim == 1
    Xb = np.atleast_2d(Xa)
    if Xb.ndim != 2 or Xb.shape[1] != 6:
        raise InputError(f"X: expected shape (6,) or (N, 6), got {Xa.shape}")
    bad = ~np.all(np.isfinite(Xb), axis=1) | np.any(np.abs(Xb[:, :3]) > COORDINATE_MAX, axis=1)
    bad |= np.any(np.abs(Xb[:, 3:]) > ANGLE_MAX, axis=1)
    if bad.any():
        k = int(np.argmax(bad))
        raise InputError(
            f"X: pose {k} {Xb[k].tolist()} is not finite or beyond +/-{COORDINATE_MAX:g} m / "
            f"+/-{ANGLE_MAX:g} rad"
        )
    if len(Xb) == 0:
        n, m = g.n_wires, len(g.shapes)
        empty = np.zeros(0)
        if minimum_only:
            return Clearances(None, None, None, empty, lay.wire_names, lay.shape_names, empty)
        sw = np.zeros((0, m)) if g.tunnel is not None else None
        return Clearances(
            np.zeros((0, n, n)), np.zeros((0, n, m)), sw, empty, lay.wire_names,
            lay.shape_names, np.zeros(0, dtype=int),
        )  # fmt: skip
    chunks = range(0, len(Xb), CHUNK)
    if minimum_only:
        got = [_chunk_minimum(g, lay, Xb[s : s + CHUNK]) for s in chunks]
        minimum = np.concatenate([v for v, _ in got])
        which = np.concatenate([i for _, i in got])
        if single:
            minimum, which = minimum[0], which[0]
        return Clearances(None, None, None, minimum, lay.wire_names, lay.shape_names, which)
    parts = [_chunk(g, lay, Xb[s : s + CHUNK]) for s in chunks]
    ww = np.concatenate([c["wire_wire"] for c in parts])
    ws = np.concatenate([c["wire_shape"] for c in parts])
    sw = np.concatenate([c["shape_wall"] for c in parts]) if g.tunnel is not None else None
    N = ww.shape[0]
    flat = [ww.reshape(N, -1), ws.reshape(N, -1)] + ([sw] if sw is not None else [])
    allc = np.concatenate(flat, axis=1)
    if allc.shape[1]:
        which = np.argmin(allc, axis=1)
        minimum = allc[np.arange(N), which]
    else:
        which, minimum = np.zeros(N, dtype=int), np.full(N, np.inf)
    if single:
        ww, ws, minimum, which = ww[0], ws[0], minimum[0], which[0]
        sw = None if sw is None else sw[0]
    return Clearances(ww, ws, sw, minimum, lay.wire_names, lay.shape_names, which)


def _layout(robot_or_geometry) -> Layout:
    derived = getattr(robot_or_geometry, "derived", None)
    g = getattr(robot_or_geometry, "geometry", robot_or_geometry)
    return derived("clearance_layout", lambda: Layout.of(g)) if derived else Layout.of(g)


# --------------------------------------------------------------------- CasADi form
@dataclass(frozen=True)
class ClearanceFunction:
    """``function(X) -> c``: every elementary clearance of the primitives as a column (m), with
    ``labels[k]`` naming entry k. Entries: joint-free wire pairs, wire x capsule/box, and (with a
    tunnel) each capsule end / box corner against the wall. Meshes are left out."""

    function: ca.Function
    labels: tuple[str, ...]

    def select(self, rows) -> ClearanceFunction:
        """The same clearances restricted to ``rows`` (indices into :attr:`labels`)."""
        rows = [int(i) for i in rows]
        X = ca.SX.sym("X", 6)
        c = self.function(X)[rows] if rows else ca.SX(0, 1)
        fn = ca.Function("clearances", [X], [c], ["X"], ["c"])
        return ClearanceFunction(fn, tuple(self.labels[i] for i in rows))


def build_clearance_function(g: Geometry) -> ClearanceFunction:
    """The smooth CasADi clearances of ``g`` (build once per geometry: ``robot.derived``)."""
    lay = Layout.of(g)
    X = ca.SX.sym("X", 6)
    Rs = rot_zyx_sym(X[3:])
    p = (X[0], X[1], X[2])
    R = [[Rs[i, j] for j in range(3)] for i in range(3)]
    terms: list = []
    labels: list[str] = []
    w = lay.wire_names
    if len(lay.pairs):
        i, j = lay.pairs[:, 0], lay.pairs[:, 1]
        P = _fixed(p, R, _Columns(g.attach))
        d = segment_segment(
            tuple(ca.DM(g.base[i, k]) for k in range(3)),
            tuple(P[k][i.tolist()] for k in range(3)),
            tuple(ca.DM(g.base[j, k]) for k in range(3)),
            tuple(P[k][j.tolist()] for k in range(3)),
            ops=CASADI,
        )
        terms.append(d - ca.DM(lay.radius[i] + lay.radius[j]))
        labels += [f"wire {i + 1} ({w[i]}) - wire {j + 1} ({w[j]})" for i, j in lay.pairs]
    base, end, length = _wire_segments(CASADI, p, R, _ColumnGeometry(g))
    checked = length > g.interference.joint_exclusion  # else nothing of the wire is checked
    for s in g.shapes:
        if isinstance(s, Mesh):
            continue
        _, params, fn = _KINDS[s.kind]
        c = fn(CASADI, base, end, params(s), ca.DM(lay.radius))
        terms.append(ca.if_else(checked, c, SHORT_WIRE))
        labels += [f"wire {i + 1} ({w[i]}) - shape {s.name!r}" for i in range(g.n_wires)]
    if g.tunnel is not None:
        for s in g.shapes:
            if isinstance(s, Mesh):
                continue
            pts, r = s.extreme_points()
            terms.append(_wall(CASADI, g.tunnel, _fixed(p, R, _Columns(pts))) - r)
            labels += [f"shape {s.name!r} point {k + 1} - tunnel wall" for k in range(len(pts))]
    c = ca.vertcat(*terms) if terms else ca.SX(0, 1)
    return ClearanceFunction(ca.Function("clearances", [X], [c], ["X"], ["c"]), tuple(labels))


class _ColumnGeometry:
    """The geometry's joints as CasADi columns (so the wire index runs down the column)."""

    def __init__(self, g: Geometry):
        self.base = _Columns(g.base)
        self.attach = _Columns(g.attach)
        self.interference = g.interference


class _Columns:
    def __init__(self, a: np.ndarray):
        self.a = a

    def __getitem__(self, key):
        return ca.DM(self.a[key])
