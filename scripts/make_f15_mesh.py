"""Build the F-15-like scale-model surface mesh ``problems/meshes/f15_like.stl``.

Regenerates the shipped file (deterministic: same bytes on every run):
``python scripts/make_f15_mesh.py [--out PATH] [--preview PNG]``.

Frame and units: the rig's body frame, metres. Origin at the fuselage midpoint; x_b from the nose
(x = -0.7675, the flow comes from -x) to the tail (x = +0.7675); y_b to the right wing (wing-tip
wire joints at y = -/+0.6488); z_b up (the fins point to +z). The four wire joints (nose tip, tail
tip, the two wing tips) lie on the surface: the nose and tail are the apexes of the body of
revolution, the wing-tip joints are mid-thickness points of the wings' tip faces.

The mesh is the concatenation of closed, outward-oriented pieces (fuselage, two wings, two
stabilators, two fins) that overlap where they meet; no boolean union is made.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import trimesh
from scipy.interpolate import PchipInterpolator

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "problems" / "meshes" / "f15_like.stl"

HALF_LENGTH = 0.7675  # nose and tail joints at x = -/+HALF_LENGTH
HALF_SPAN = 0.6488  # wing-tip joints at y = -/+HALF_SPAN
JOINTS = np.array(
    [[-HALF_LENGTH, 0, 0], [HALF_LENGTH, 0, 0], [0, -HALF_SPAN, 0], [0, HALF_SPAN, 0]], float
)

#: Fuselage radius profile (x, r); smoothed by a monotone (PCHIP) interpolant between these.
PROFILE = np.array(
    [
        [-0.7675, 0.0],
        [-0.75, 0.008],
        [-0.62, 0.03],
        [-0.45, 0.05],
        [-0.20, 0.06],
        [0.45, 0.06],
        [0.62, 0.04],
        [0.75, 0.008],
        [0.7675, 0.0],
    ]
)
SEGMENTS = 24  # around the fuselage
MAX_STEP = 0.05  # largest axial spacing between fuselage rings [m]

#: Plate chords ((root x_le, root x_te), (tip x_le, tip x_te)) [m]
Chords = tuple[tuple[float, float], tuple[float, float]]
WING: Chords = ((-0.15, 0.25), (-0.05, 0.08))  # root |y| = 0.05, tip |y| = HALF_SPAN
STABILATOR: Chords = ((0.38, 0.56), (0.46, 0.54))  # root |y| = 0.05, tip |y| = 0.24
#: Fin: exposed root chord (0.45, 0.68) at z = 0.04, tip (0.58, 0.68) at z = 0.24; the root is
#: carried down to z = 0 along the leading edge (slope 0.65) so that it is buried in the fuselage.
FIN: Chords = ((0.45 - 0.65 * 0.04, 0.68), (0.58, 0.68))
FIN_Y = 0.045  # fin planes y = -/+FIN_Y: on the fuselage (radius 0.06), not beside it

Mesh = tuple[np.ndarray, np.ndarray]  # (vertices (n, 3), faces (m, 3))


def fuselage() -> Mesh:
    """Body of revolution about x, closed by the nose and tail apex vertices."""
    xs = [PROFILE[0, 0]]
    for x0, x1 in zip(PROFILE[:-1, 0], PROFILE[1:, 0], strict=True):
        n = max(1, int(np.ceil((x1 - x0) / MAX_STEP)))
        xs.extend(np.linspace(x0, x1, n + 1)[1:])
    x = np.array(xs)[1:-1]  # ring stations; the apexes are single vertices
    r = PchipInterpolator(PROFILE[:, 0], PROFILE[:, 1])(x)
    t = 2 * np.pi * np.arange(SEGMENTS) / SEGMENTS
    rings = np.stack(
        [np.repeat(x, SEGMENTS), np.outer(r, np.cos(t)).ravel(), np.outer(r, np.sin(t)).ravel()],
        axis=1,
    )
    nose, tail = 0, 1 + len(rings)
    verts = np.vstack([[PROFILE[0, 0], 0, 0], rings, [PROFILE[-1, 0], 0, 0]])
    j = np.arange(SEGMENTS)
    k = (j + 1) % SEGMENTS
    faces = [np.stack([np.full(SEGMENTS, nose), 1 + k, 1 + j], axis=1)]
    for i in range(len(x) - 1):
        a, b = 1 + i * SEGMENTS, 1 + (i + 1) * SEGMENTS
        faces += [np.stack([a + j, a + k, b + k], 1), np.stack([a + j, b + k, b + j], 1)]
    last = 1 + (len(x) - 1) * SEGMENTS
    faces.append(np.stack([np.full(SEGMENTS, tail), last + j, last + k], axis=1))
    return verts, np.vstack(faces)


def plate(span: int, root: float, tip: float, chords: Chords, t: float, at: float = 0.0) -> Mesh:
    """Flat tapered plate of thickness ``t``: spans axis ``span`` (1 = y, 2 = z) from ``root`` to
    ``tip``; ``chords`` = ((root x_le, x_te), (tip x_le, x_te)); mid-plane at ``at`` along the
    third axis. A closed prism: the mid-plane quad extruded by -/+ t/2."""
    normal = 3 - span  # z for a y-spanning plate, y for a z-spanning one
    quad = np.zeros((4, 3))
    quad[:, 0] = [chords[0][0], chords[0][1], chords[1][1], chords[1][0]]
    quad[:, span] = [root, root, tip, tip]
    quad[:, normal] = at
    offset = 0.5 * t * np.eye(3)[normal]
    verts = np.vstack([quad - offset, quad + offset])
    faces = np.array(
        [[0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7]]
        + [[i, (i + 1) % 4, (i + 1) % 4 + 4] for i in range(4)]
        + [[i, (i + 1) % 4 + 4, i + 4] for i in range(4)]
    )
    if trimesh.Trimesh(verts, faces, process=False).volume < 0:  # quad ran clockwise
        faces = faces[:, ::-1]
    return verts, faces


def pieces() -> dict[str, Mesh]:
    """The named closed components of the model."""
    out = {"fuselage": fuselage()}
    for side, s in (("right", 1), ("left", -1)):
        out[f"wing_{side}"] = plate(1, s * 0.05, s * HALF_SPAN, WING, 0.010)
        out[f"stabilator_{side}"] = plate(1, s * 0.05, s * 0.24, STABILATOR, 0.008)
        out[f"fin_{side}"] = plate(2, 0.0, 0.24, FIN, 0.008, at=s * FIN_Y)
    return out


def check(parts: dict[str, Mesh]) -> trimesh.Trimesh:
    """Assemble the parts, fail loudly unless every check holds; return the mesh."""
    for name, (v, f) in parts.items():
        m = trimesh.Trimesh(v, f, process=False)
        if not (m.is_watertight and m.is_winding_consistent and m.volume > 0):
            raise SystemExit(f"{name}: not a closed, outward-oriented surface")
        if m.area_faces.min() < 1e-10:
            raise SystemExit(f"{name}: degenerate triangle")
    mesh = trimesh.util.concatenate(
        [trimesh.Trimesh(v, f, process=False) for v, f in parts.values()]
    )
    if not mesh.is_watertight:
        raise SystemExit("assembled mesh is not watertight")
    (x0, y0, _), (x1, y1, _) = mesh.bounds
    if x0 < -HALF_LENGTH - 1e-12 or x1 > HALF_LENGTH + 1e-12 or max(-y0, y1) > HALF_SPAN + 1e-9:
        raise SystemExit(f"bounds {mesh.bounds.tolist()} exceed the model's box")
    return mesh


def joint_distances(mesh: trimesh.Trimesh) -> np.ndarray:
    """Distance [m] from each wire joint to the surface (brute force over all triangles)."""
    tris = mesh.triangles
    out = []
    for p in JOINTS:
        q = trimesh.triangles.closest_point(tris, np.tile(p, (len(tris), 1)))
        out.append(np.min(np.linalg.norm(q - p, axis=1)))
    return np.array(out)


def preview(mesh: trimesh.Trimesh, path: Path) -> None:
    """Top, side and oblique views of the mesh (matplotlib, Agg), shaded by face normal."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    light = np.array([-0.4, -0.3, 0.85])
    light /= np.linalg.norm(light)
    shade = 0.35 + 0.6 * np.abs(mesh.face_normals @ light)
    fig = plt.figure(figsize=(15, 5))
    views = (
        ("top (nose left)", 90, -90),
        ("side (from -y)", 0, -90),
        ("oblique", 25, -130),
    )
    for i, (title, elev, azim) in enumerate(views):
        ax = fig.add_subplot(1, 3, i + 1, projection="3d")
        ax.add_collection3d(
            Poly3DCollection(
                mesh.triangles, facecolors=np.outer(shade, [0.75, 0.8, 0.9]), linewidths=0.1
            )
        )
        ax.set(xlim=(-0.8, 0.8), ylim=(-0.7, 0.7), zlim=(-0.3, 0.3), title=title)
        ax.set(xlabel="x_b", ylabel="y_b", zlabel="z_b")
        ax.set_box_aspect((1.6, 1.4, 0.6))
        ax.view_init(elev=elev, azim=azim)
        ax.set_proj_type("ortho")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=OUT, help="STL path (binary)")
    ap.add_argument("--preview", type=Path, help="also write a PNG preview here")
    args = ap.parse_args()
    mesh = check(pieces())
    dist = joint_distances(mesh)
    if dist.max() > 1e-3:
        raise SystemExit(f"wire joints off the surface: {dist.tolist()} m")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    mesh.export(args.out, file_type="stl")
    back = trimesh.load_mesh(args.out)  # as a reader sees it: vertices merged by position
    if not (back.is_watertight and len(back.faces) == len(mesh.faces)):
        raise SystemExit(f"{args.out}: the written STL does not read back closed")
    print(f"wrote {args.out} ({args.out.stat().st_size} bytes)")
    print(f"faces {len(mesh.faces)}, vertices {len(mesh.vertices)}, volume {mesh.volume:.6e} m^3")
    lo, hi = np.round(mesh.bounds, 6).tolist()
    print(f"bounds min {lo} max {hi}")
    for p, d in zip(JOINTS, dist, strict=True):
        print(f"joint {p.tolist()}: {d:.2e} m from the surface")
    if args.preview:
        preview(mesh, args.preview)
        print(f"preview {args.preview}")


if __name__ == "__main__":
    main()
