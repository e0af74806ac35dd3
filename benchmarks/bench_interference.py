"""Clearances of the paper rig, many poses (issue 12 benchmark).

The rig of ``problems/wdpss8_paper.toml``: 8 wires of 1 mm, 12 shapes (7 capsules, 5 boxes) and
a 2 m round test section. Poses: home +- 0.1 m, +- 0.5 rad, uniform (seed 0); a few per cent
of them have a wire cutting the model (negative clearances).

Baseline (the peer): python-fcl (FCL), one pose at a time, the way a user of FCL writes it:
per pose the 12 model shapes (``fcl.Capsule`` / ``fcl.Box``) get their transform from the
pose, each wire is an ``fcl.Capsule`` of the wire's radius along it (FCL has no segment; its
length is set per pose), once without the ``joint_exclusion`` next to the model joint (against
the shapes) and once whole (against the other wires), and ``fcl.distance`` (signed distance on)
is called for every wire-shape pair and every joint-free wire pair. FCL has no "inside a
cylinder" query, so that row leaves out the shape-wall clearances (24 points against the wall;
a small part of the batched time, see the breakdown). Timed on a subset of the poses.

Rows (us per pose; ``ratio_to_baseline`` = baseline time / row time, i.e. the speed-up):

* ``robot.clearances`` one pose per call, and batched on all the poses (chunks of 2048);
* ``robot.clearances(X, minimum_only=True)`` batched (exact minimum and closest pair only),
  when the installed version has it;
* the smooth CasADi form ``robot.clearance_function().function.map(N)`` (SX virtual machine,
  serial), called on a (6, N) array, plus the minimum over its rows.

Correctness first: FCL and the numpy path agree on a few poses (per kind of pair, in
``extra["fcl_agreement"]``), the per-pose calls equal the batched one, the minimum_only minimum
equals the full one to 1e-12 and the CasADi minimum equals the numpy one to 1e-9.

``extra["breakdown_us_per_pose"]``: the kernels of :mod:`wdpss_opt.distances` called directly
on arrays of the sizes the batched path uses (wire pairs, wires x capsules, wires x boxes; the
inputs already in the body / box frames), and the rest of the batched time (pose transforms,
box frames, shape-wall, assembly, argmin).

    python -m benchmarks.bench_interference [--quick]
"""

from __future__ import annotations

import inspect
import sys
from pathlib import Path

import numpy as np

from benchmarks.common import machine, scaled, timeit
from wdpss_opt import Robot
from wdpss_opt.distances import segment_box, segment_segment
from wdpss_opt.rotations import rot_zyx_np
from wdpss_opt.shapes import Box, Capsule

ROOT = Path(__file__).resolve().parent.parent
GEOMETRY = ROOT / "problems" / "wdpss8_paper.toml"

FCL = "python-fcl, per pose (transforms + pairs)"
LOOP = "robot.clearances, one pose per call"
FULL = "robot.clearances, batched"
MIN_ONLY = "robot.clearances minimum_only, batched"
CASADI = "CasADi clearance_function map (SX VM)"
AIM_US = 5.0


def poses(robot: Robot, n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return robot.home + np.hstack([rng.uniform(-0.1, 0.1, (n, 3)), rng.uniform(-0.5, 0.5, (n, 3))])


def has_minimum_only(robot: Robot) -> bool:
    return "minimum_only" in inspect.signature(robot.clearances).parameters


def _joint_free_pairs(g) -> list[tuple[int, int]]:
    n = g.n_wires
    return [
        (i, j)
        for i in range(n)
        for j in range(i + 1, n)
        if np.linalg.norm(g.base[i] - g.base[j]) > 1e-9
        and np.linalg.norm(g.attach[i] - g.attach[j]) > 1e-9
    ]


def _frames(u: np.ndarray) -> np.ndarray:
    """Rotations (k, 3, 3) whose third column is the unit vector u[k] (FCL capsules lie on z)."""
    helper = np.where(np.abs(u[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    v1 = np.cross(helper, u)
    v1 /= np.linalg.norm(v1, axis=1, keepdims=True)
    v2 = np.cross(u, v1)
    return np.stack([v1, v2, u], axis=2)


class FclRig:
    """The rig as FCL objects; :meth:`query` gives the clearances of one pose with FCL."""

    def __init__(self, g, fcl):
        self.fcl = fcl
        self.g = g
        n = g.n_wires
        self.radius = np.broadcast_to(0.5 * np.asarray(g.cable_diameter, dtype=float), (n,))
        self.exclusion = g.interference.joint_exclusion
        self.pairs = _joint_free_pairs(g)
        self.shapes, self.local = [], []  # FCL objects, their (rotation, centre) in the body
        for s in g.shapes:
            if isinstance(s, Capsule):
                axis = s.b - s.a
                length = float(np.linalg.norm(axis))
                geom = fcl.Capsule(s.radius, length)
                self.local.append((_frames((axis / length)[None])[0], 0.5 * (s.a + s.b)))
            elif isinstance(s, Box):
                geom = fcl.Box(*(float(v) for v in s.size))
                self.local.append((np.asarray(s.rotation), np.asarray(s.center)))
            else:
                raise TypeError(f"shape {s.name!r}: FCL baseline covers capsules and boxes")
            self.shapes.append(fcl.CollisionObject(geom, fcl.Transform()))
        self.checked = [fcl.Capsule(float(r), 1.0) for r in self.radius]
        self.whole = [fcl.Capsule(float(r), 1.0) for r in self.radius]
        self.checked_obj = [fcl.CollisionObject(c, fcl.Transform()) for c in self.checked]
        self.whole_obj = [fcl.CollisionObject(c, fcl.Transform()) for c in self.whole]
        # FCL's default request: closed-form capsule-capsule distance (signed); capsule-box by
        # GJK (-1 when they intersect). enable_signed_distance=True sends capsule pairs to GJK
        # as well (they lose the closed form: see extra["fcl_agreement_signed_request"]).
        self.request = fcl.DistanceRequest()

    def query(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Wire-wire (pairs,) and wire-shape (n, m) clearances at the pose X (6,), m."""
        fcl, g = self.fcl, self.g
        R = rot_zyx_np(X[3:])
        p = X[:3]
        for obj, (Rl, cl) in zip(self.shapes, self.local, strict=True):
            obj.setTransform(fcl.Transform(R @ Rl, p + R @ cl))
        P = p + g.attach @ R.T
        d = g.base - P
        length = np.linalg.norm(d, axis=1)
        u = d / length[:, None]
        E = P + self.exclusion * u
        F = _frames(u)
        for i in range(g.n_wires):
            self.checked[i].lz = float(length[i] - self.exclusion)
            self.checked_obj[i].setTransform(fcl.Transform(F[i], 0.5 * (g.base[i] + E[i])))
            self.whole[i].lz = float(length[i])
            self.whole_obj[i].setTransform(fcl.Transform(F[i], 0.5 * (g.base[i] + P[i])))
        req, dist = self.request, fcl.distance
        ws = np.array([[dist(w, s, req) for s in self.shapes] for w in self.checked_obj])
        wo = self.whole_obj
        ww = np.array([dist(wo[i], wo[j], req) for i, j in self.pairs])
        return ww, ws


def _fcl_agreement(rig: FclRig, robot: Robot, X: np.ndarray) -> tuple[dict, list]:
    """FCL against ``robot.clearances`` on the poses X, per kind of pair (m), and the wire-box
    pairs where they differ most: (fcl - ours, pose, wire, shape index)."""
    g = robot.geometry
    res = robot.clearances(X)
    i, j = np.array(rig.pairs).T
    cap = np.array([isinstance(s, Capsule) for s in g.shapes])
    diff = {"wire-wire": [], "wire-capsule": [], "wire-box": []}
    sign = {k: [] for k in diff}
    worst = []
    for k, x in enumerate(X):
        ww, ws = rig.query(x)
        ours = {
            "wire-wire": res.wire_wire[k, i, j],
            "wire-capsule": res.wire_shape[k][:, cap].ravel(),
            "wire-box": res.wire_shape[k][:, ~cap].ravel(),
        }
        theirs = {
            "wire-wire": ww,
            "wire-capsule": ws[:, cap].ravel(),
            "wire-box": ws[:, ~cap].ravel(),
        }
        for key in diff:
            diff[key].append(theirs[key] - ours[key])
            sign[key].append(ours[key] > 0)
        d = np.where(res.wire_shape[k] > 0, ws - res.wire_shape[k], 0.0)
        d[:, cap] = 0.0
        w, s = np.unravel_index(np.argmax(np.abs(d)), d.shape)
        worst.append((float(d[w, s]), k, int(w), int(s)))
    out = {}
    for key in diff:
        d, pos = np.concatenate(diff[key]), np.concatenate(sign[key])
        out[key] = {
            "pairs": int(d.size),
            "separated": int(pos.sum()),
            "max_abs_diff_separated_m": float(np.abs(d[pos]).max()) if pos.any() else 0.0,
            "min_diff_separated_m": float(d[pos].min()) if pos.any() else 0.0,
            "separated_differing_by_more_than_1e-6": int((np.abs(d[pos]) > 1e-6).sum()),
            "penetrating": int((~pos).sum()),
            "max_abs_diff_penetrating_m": float(np.abs(d[~pos]).max()) if (~pos).any() else 0.0,
        }
    return out, sorted(worst, key=lambda t: -abs(t[0]))


def _brute_wire_box(
    robot: Robot, X: np.ndarray, wire: int, shape: int, samples: int
) -> tuple[float, float]:
    """Wire-box clearance by dense sampling of the checked wire with the point-to-box formula
    (fixed frame, independent of wdpss_opt.distances), and the sample spacing: an upper bound,
    within half a spacing of the exact value."""
    g = robot.geometry
    box = g.shapes[shape]
    R, p = rot_zyx_np(X[3:]), X[:3]
    P = p + R @ g.attach[wire]
    u = (g.base[wire] - P) / np.linalg.norm(g.base[wire] - P)
    E = P + g.interference.joint_exclusion * u
    pts = E + np.linspace(0.0, 1.0, samples)[:, None] * (g.base[wire] - E)
    q = np.abs((pts - (p + R @ box.center)) @ (R @ box.rotation)) - box.half
    dist = np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)
    radius = 0.5 * np.broadcast_to(g.cable_diameter, (g.n_wires,))[wire]
    return float(dist.min() - radius), float(np.linalg.norm(g.base[wire] - E)) / (samples - 1)


def _breakdown(robot: Robot, X: np.ndarray, repeats: int) -> dict:
    """Seconds of the distance kernels on the batched path's array sizes, over the poses X."""
    g = robot.geometry
    N = len(X)
    R = rot_zyx_np(X[:, 3:])  # (N, 3, 3)
    p = X[:, :3]
    pairs = np.array(_joint_free_pairs(g))
    i, j = pairs[:, 0], pairs[:, 1]
    P = p[:, None, :] + np.einsum("nij,wj->nwi", R, g.attach)  # (N, n, 3) fixed frame
    ww = (
        tuple(g.base[i, k] for k in range(3)),
        tuple(P[:, i, k] for k in range(3)),
        tuple(g.base[j, k] for k in range(3)),
        tuple(P[:, j, k] for k in range(3)),
    )
    base = np.einsum("nji,nwj->nwi", R, g.base[None] - p[:, None, :])  # R^T (B - p), body frame
    rel = base - g.attach
    length = np.linalg.norm(rel, axis=2, keepdims=True)
    end = g.attach + g.interference.joint_exclusion / length * rel
    b3 = tuple(base[:, :, None, k] for k in range(3))  # (N, n, 1)
    e3 = tuple(end[:, :, None, k] for k in range(3))
    caps = [s for s in g.shapes if isinstance(s, Capsule)]
    boxes = [s for s in g.shapes if isinstance(s, Box)]
    ca_ = tuple(np.array([c.a[k] for c in caps]) for k in range(3))
    cb_ = tuple(np.array([c.b[k] for c in caps]) for k in range(3))
    C = np.array([b.center for b in boxes])
    Rb = np.array([b.rotation for b in boxes])
    half = tuple(np.array([b.half[k] for b in boxes]) for k in range(3))
    # the wires in each box's frame: (N, n, boxes) components
    bl = np.einsum("bji,nwbj->nwbi", Rb, base[:, :, None, :] - C)
    el = np.einsum("bji,nwbj->nwbi", Rb, end[:, :, None, :] - C)
    bl3 = tuple(bl[..., k] for k in range(3))
    el3 = tuple(el[..., k] for k in range(3))
    times = {
        f"wire-wire: segment_segment, N x {len(pairs)} pairs": timeit(
            lambda: segment_segment(*ww), repeats
        ),
        f"wire-capsule: segment_segment, N x {g.n_wires} x {len(caps)}": timeit(
            lambda: segment_segment(b3, e3, ca_, cb_), repeats
        ),
        f"wire-box: segment_box, N x {g.n_wires} x {len(boxes)}": timeit(
            lambda: segment_box(bl3, el3, half), repeats
        ),
    }
    return {k: t["median"] * 1e6 / N for k, t in times.items()}


def _fcl_call_times(rig: FclRig, X: np.ndarray, calls: int = 2000) -> dict:
    """Microseconds of one ``fcl.distance`` call from Python, per kind of pair, at the pose X."""
    rig.query(X)
    dist, req = rig.fcl.distance, rig.request
    cap = next(k for k, s in enumerate(rig.g.shapes) if isinstance(s, Capsule))
    box = next(k for k, s in enumerate(rig.g.shapes) if isinstance(s, Box))
    i, j = rig.pairs[0]
    cases = {
        "wire-capsule": (rig.checked_obj[0], rig.shapes[cap]),
        "wire-box": (rig.checked_obj[0], rig.shapes[box]),
        "wire-wire": (rig.whole_obj[i], rig.whole_obj[j]),
    }
    out = {}
    for name, (a, b) in cases.items():
        t = timeit(lambda a=a, b=b: [dist(a, b, req) for _ in range(calls)], 3)
        out[name] = t["median"] * 1e6 / calls
    return out


def _fcl_rig(robot: Robot):
    try:
        import fcl
    except ImportError as exc:
        return None, f"python-fcl: not importable ({exc}); pip install python-fcl"
    return FclRig(robot.geometry, fcl), fcl.__version__


def run(quick: bool = False) -> dict:
    robot = Robot.from_file(GEOMETRY)
    g = robot.geometry
    n = 2_000 if quick else 10_000
    n_fcl = 100 if quick else 1_000  # FCL and the one-pose calls: a subset (per-pose figures)
    repeats = 3 if quick else 7
    X = poses(robot, n)
    P = X.T.copy()
    min_only = has_minimum_only(robot)
    rig, fcl_status = _fcl_rig(robot)

    # ---- correctness first --------------------------------------------------------------
    full = robot.clearances(X)
    one = [robot.clearances(x) for x in X[:50]]
    for key in ("minimum", "wire_wire", "wire_shape", "shape_wall"):
        got = np.stack([getattr(c, key) for c in one])
        np.testing.assert_allclose(got, getattr(full, key)[:50], rtol=0, atol=1e-12)
    cf = robot.clearance_function()
    fmap = cf.function.map(n)
    c_min = np.asarray(fmap(P)).min(axis=0)
    assert np.abs(c_min - full.minimum).max() < 1e-9, np.abs(c_min - full.minimum).max()
    extra = {
        "machine": machine(),
        "poses": n,
        "poses_fcl_and_one_pose_rows": n_fcl,
        "penetrating_poses_fraction": float((full.minimum < 0).mean()),
        "wire_pairs_joint_free": len(_joint_free_pairs(g)),
        "casadi_n_instructions": cf.function.n_instructions(),
        "casadi_clearances": len(cf.labels),
        "minimum_only": "available" if min_only else "not in this version (row left out)",
    }
    if min_only:
        mo = robot.clearances(X, minimum_only=True)
        gap = np.abs(np.asarray(mo.minimum) - full.minimum).max()
        assert gap <= 1e-12, gap
        extra["minimum_only_closest_agrees_fraction"] = float(
            np.mean(np.array(mo.closest) == np.array(full.closest))
        )
    if rig is not None:
        agree, worst = _fcl_agreement(rig, robot, X[: 10 if quick else 40])
        extra["fcl_agreement"] = agree
        # FCL's capsule-capsule distance is closed form: equal to ours (penetrating too)
        for key in ("wire-wire", "wire-capsule"):
            a = agree[key]
            assert max(a["max_abs_diff_separated_m"], a["max_abs_diff_penetrating_m"]) < 1e-9, a
        # capsule-box goes through GJK, whose witness points give an upper bound: FCL >= ours.
        # Where they differ most, dense sampling (an upper bound within half a spacing of the
        # exact value) sides with ours.
        assert agree["wire-box"]["min_diff_separated_m"] > -1e-12, agree["wire-box"]
        samples = 100_001 if quick else 400_001
        checks = []
        for d, k, w, b in worst[:3]:
            ours = float(full.wire_shape[k, w, b])
            brute, spacing = _brute_wire_box(robot, X[k], w, b, samples)
            assert -1e-12 <= brute - ours <= spacing, (brute, ours)
            checks.append(
                {
                    "pair": f"pose {k}, wire {w + 1} ({g.wire_names[w]}) - "
                    f"shape {g.shapes[b].name!r}",
                    "ours_m": ours,
                    "fcl_m": ours + d,
                    "dense_sampling_m": brute,
                }
            )
        extra["fcl_wire_box_worst_pairs"] = checks
        signed = FclRig(g, rig.fcl)
        signed.request = rig.fcl.DistanceRequest(enable_signed_distance=True)
        extra["fcl_agreement_signed_request"] = _fcl_agreement(signed, robot, X[:10])[0]
        extra["peer"] = {"python-fcl": fcl_status}

    # ---- timing -------------------------------------------------------------------------
    rows = {}
    skipped = []
    sub = X[:n_fcl]
    if rig is not None:
        t = timeit(lambda: [rig.query(x) for x in sub], max(1, repeats // 2))
        rows[FCL] = scaled(t, n_fcl / 1e6)
        extra["fcl_one_distance_call_us"] = _fcl_call_times(rig, X[0])
    else:
        skipped.append(fcl_status)
    t = timeit(lambda: [robot.clearances(x) for x in sub], max(1, repeats // 2))
    rows[LOOP] = scaled(t, n_fcl / 1e6)
    rows[FULL] = scaled(timeit(lambda: robot.clearances(X), repeats), n / 1e6)
    if min_only:
        t = timeit(lambda: robot.clearances(X, minimum_only=True), repeats)
        rows[MIN_ONLY] = scaled(t, n / 1e6)
    t = timeit(lambda: np.asarray(fmap(P)).min(axis=0), repeats)
    rows[CASADI] = scaled(t, n / 1e6)
    baseline = FCL if rig is not None else LOOP
    base = rows[baseline]["median"]
    for r in rows.values():
        r["ratio_to_baseline"] = base / r["median"]

    parts = _breakdown(robot, X, repeats)
    parts["rest: pose transforms, box frames, shape-wall, assembly, argmin"] = rows[FULL][
        "median"
    ] - sum(parts.values())
    extra["breakdown_us_per_pose"] = parts
    extra["breakdown_note"] = (
        f"kernels of wdpss_opt.distances on the batched path's array sizes, {n} poses; "
        f"rest = '{FULL}' median minus the kernels"
    )

    sizes = [10, 100, 1000, n]
    rs = 2 if quick else repeats
    series = {"robot.clearances": []} | ({"minimum_only": []} if min_only else {})
    series["CasADi map"] = []
    for k in sizes:
        Xk = X[:k]
        series["robot.clearances"].append(timeit(lambda Xk=Xk: robot.clearances(Xk), rs))
        if min_only:
            series["minimum_only"].append(
                timeit(lambda Xk=Xk: robot.clearances(Xk, minimum_only=True), rs)
            )
        fk, Pk = cf.function.map(k), Xk.T.copy()
        series["CasADi map"].append(timeit(lambda fk=fk, Pk=Pk: np.asarray(fk(Pk)).min(axis=0), rs))
    series = {name: [t["median"] for t in ts] for name, ts in series.items()}

    aims = {
        f"batched clearances <= {AIM_US:g} us per pose": {
            "target": AIM_US,
            "value": rows[FULL]["median"],
            "met": bool(rows[FULL]["median"] <= AIM_US),
        }
    }
    if min_only:
        aims[f"batched clearances, minimum_only <= {AIM_US:g} us per pose"] = {
            "target": AIM_US,
            "value": rows[MIN_ONLY]["median"],
            "met": bool(rows[MIN_ONLY]["median"] <= AIM_US),
        }
    return {
        "name": "interference",
        "title": f"Clearances of the paper rig (8 wires, 7 capsules, 5 boxes, tunnel), {n} poses",
        "machine": extra["machine"],
        "unit": "us per pose",
        "rows": rows,
        "baseline": baseline,
        "aims": aims,
        "scaling": {
            "cost vs poses": {
                "x": sizes,
                "y": series,
                "xlabel": "poses",
                "ylabel": "total time (s)",
            }
        },
        "extra": extra,
        "skipped": skipped,
    }


def main(argv: list[str]) -> None:
    from benchmarks.suite import table

    res = run(quick="--quick" in argv)
    print(table({"machine": res["machine"], "benchmarks": {"interference": res}}))
    ex = res["extra"]
    print(f"poses {ex['poses']} (FCL and one-pose rows: {ex['poses_fcl_and_one_pose_rows']})")
    print("breakdown (us per pose):")
    for k, v in ex["breakdown_us_per_pose"].items():
        print(f"  {k:<66}{v:>8.2f}")
    keys = [k for k in ex if k.startswith(("fcl", "peer", "minimum_only", "penetrating"))]
    for key in keys:
        if key in ex:
            print(f"{key}: {ex[key]}")
    for case in res["skipped"]:
        print(f"skipped: {case}")


if __name__ == "__main__":
    main(sys.argv[1:])
