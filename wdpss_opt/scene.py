"""3-D pictures of the rig: wires, the model's shape, the test section; the closest pair in red.

:func:`draw_rig` draws one pose on a 3-D axes, :func:`plot_rig` writes it to a file, and
:func:`animate` writes a sequence of poses (e.g. a planned sweep sampled in time) as a GIF
(Pillow, always available) or an MP4 (needs ``ffmpeg`` on the PATH). Figures never touch pyplot
(:mod:`wdpss_opt.plots`). Frames are fixed frame, metres; the wind blows along +x.
"""

from __future__ import annotations

import shutil
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from .errors import InputError
from .model import Robot
from .rotations import rot_zyx_np
from .shapes import Box, Capsule, Mesh

#: Resolution of animation frames (dots per inch of a 6 x 5.6 inch frame): a 110-frame GIF of
#: the paper sweep is about 2 MB.
DPI = 64
#: Triangles drawn per mesh at most (a picture, not the interference check).
MESH_FACES_DRAWN = 4000
_SHAPE_COLOR = "0.62"
_HIT = "red"


def _capsule_surface(c: Capsule, p: np.ndarray, R: np.ndarray, n: int = 16):
    """(x, y, z) grids of a capsule's surface in the fixed frame (a sphere swept a -> b)."""
    axis = c.b - c.a
    L = float(np.linalg.norm(axis))
    e = axis / L if L > 0 else np.array([1.0, 0.0, 0.0])
    u = np.cross(e, [0.0, 0.0, 1.0] if abs(e[2]) < 0.9 else [1.0, 0.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(e, u)
    th = np.linspace(-np.pi / 2, np.pi / 2, n)  # profile: half circle at a, then at b
    along = np.where(th < 0, 0.0, L) + c.radius * np.sin(th)
    rad = c.radius * np.cos(th)
    phi = np.linspace(0, 2 * np.pi, n)
    ring = np.cos(phi)[None, :, None] * u + np.sin(phi)[None, :, None] * v  # (1, n, 3)
    pts = c.a + along[:, None, None] * e + rad[:, None, None] * ring  # (n, n, 3) body frame
    w = p + pts @ R.T
    return w[..., 0], w[..., 1], w[..., 2]


def _box_faces(b: Box, p: np.ndarray, R: np.ndarray) -> np.ndarray:
    C = p + b.corners() @ R.T  # corners ordered by (i, j, k) sign bits
    quads = [[0, 1, 3, 2], [4, 5, 7, 6], [0, 1, 5, 4], [2, 3, 7, 6], [0, 2, 6, 4], [1, 3, 7, 5]]
    return C[np.array(quads)]


def _mesh_faces(m: Mesh, p: np.ndarray, R: np.ndarray) -> np.ndarray:
    tri = m.triangles
    if len(tri) > MESH_FACES_DRAWN:
        tri = tri[:: int(np.ceil(len(tri) / MESH_FACES_DRAWN))]
    return p + tri @ R.T


def _tunnel(ax, robot: Robot, span: float) -> None:
    t = robot.geometry.tunnel
    if t is None:
        return
    if t.kind == "cylinder":
        e = t.axis_direction
        u = np.cross(e, [0.0, 0.0, 1.0] if abs(e[2]) < 0.9 else [1.0, 0.0, 0.0])
        u /= np.linalg.norm(u)
        v = np.cross(e, u)
        phi = np.linspace(0, 2 * np.pi, 49)
        for s in (-span, span):
            ring = (
                t.axis_point
                + s * e
                + 0.5 * t.diameter * (np.outer(np.cos(phi), u) + np.outer(np.sin(phi), v))
            )
            ax.plot(*ring.T, color="0.8", lw=0.8)
        for a in np.linspace(0, 2 * np.pi, 8, endpoint=False):
            q = t.axis_point + 0.5 * t.diameter * (np.cos(a) * u + np.sin(a) * v)
            ax.plot(*np.array([q - span * e, q + span * e]).T, color="0.85", lw=0.6)
    else:
        c, h = t.center, 0.5 * t.size
        for dy in (-1, 1):
            for dz in (-1, 1):
                q = c + np.array([0.0, dy * h[1], dz * h[2]])
                ax.plot(*np.array([q - [h[0], 0, 0], q + [h[0], 0, 0]]).T, color="0.85", lw=0.6)


def draw_rig(ax, robot: Robot, X, *, title: str | None = None, clearance: Any = None) -> Any:
    """Draw the rig at pose ``X`` (6,) on a 3-D axes; the pair that gives the smallest clearance
    is red. Returns the :class:`~wdpss_opt.model.clearance.Clearances` at X."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    X = np.asarray(X, dtype=float)
    if X.shape != (6,):
        raise InputError(f"draw_rig: X must have shape (6,), got {X.shape}")
    g = robot.geometry
    c = clearance if clearance is not None else robot.clearances(X)
    label = c.closest
    p, R = X[:3], rot_zyx_np(X[3:])
    P = robot.joints(X).T  # (n, 3)
    for i in range(g.n_wires):
        hit = f"wire {i + 1} (" in label
        ax.plot(
            *np.array([g.base[i], P[i]]).T,
            color=_HIT if hit else "C0",
            lw=2.0 if hit else 1.0,
        )
    for s in g.shapes:
        color = _HIT if f"shape {s.name!r}" in label else _SHAPE_COLOR
        if isinstance(s, Capsule):
            ax.plot_surface(*_capsule_surface(s, p, R), color=color, linewidth=0, alpha=0.9)
        else:
            faces = _box_faces(s, p, R) if isinstance(s, Box) else _mesh_faces(s, p, R)
            ax.add_collection3d(
                Poly3DCollection(faces, facecolor=color, edgecolor="0.3", lw=0.2, alpha=0.9)
            )
    ax.scatter(*g.base.T, color="k", s=12)
    lo, hi = np.minimum(g.base.min(0), P.min(0)), np.maximum(g.base.max(0), P.max(0))
    mid, half = 0.5 * (lo + hi), 0.5 * float(np.max(hi - lo)) + 0.05
    _tunnel(ax, robot, half)
    ax.set_xlim(mid[0] - half, mid[0] + half)
    ax.set_ylim(mid[1] - half, mid[1] + half)
    ax.set_zlim(mid[2] - half, mid[2] + half)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x (m), wind")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    att = np.degrees(X[3:])
    head = title or f"roll {att[0]:+.1f}, pitch {att[1]:+.1f}, yaw {att[2]:+.1f} deg"
    ax.set_title(f"{head}\nsmallest clearance {1e3 * c.minimum:.1f} mm: {label}", fontsize=8)
    return c


def plot_rig(robot: Robot, X, path: str | Path, *, title: str | None = None) -> Path:
    """Write a 3-D picture of the rig at pose ``X`` (see :func:`draw_rig`)."""
    from .plots import blank, save

    fig = blank(figsize=(7, 6.5))
    ax = fig.add_subplot(projection="3d")
    ax.view_init(elev=18, azim=-60)
    draw_rig(ax, robot, X, title=title)
    return save(fig, path)


def animate(
    robot: Robot,
    times: np.ndarray,
    poses: np.ndarray,
    path: str | Path,
    *,
    fps: int = 10,
    title: str = "",
    progress: bool | None = None,
) -> Path:
    """Write the poses ``(N, 6)`` at ``times`` (s) as an animation: ``.gif`` (Pillow) or
    ``.mp4`` (ffmpeg); one frame per pose, played at ``fps``."""
    from matplotlib.animation import FFMpegWriter, FuncAnimation, PillowWriter

    from .plots import blank

    path = Path(path)
    poses = np.asarray(poses, dtype=float)
    times = np.asarray(times, dtype=float)
    if poses.ndim != 2 or poses.shape[1] != 6 or len(times) != len(poses) or len(poses) < 1:
        raise InputError("animate: poses must be (N, 6) with one time per pose")
    suffix = path.suffix.lower()
    if suffix not in (".gif", ".mp4"):
        raise InputError(f"animate: {path}: write a .gif or an .mp4")
    if suffix == ".mp4" and shutil.which("ffmpeg") is None:
        raise InputError(f"animate: {path}: MP4 needs ffmpeg on the PATH; write a .gif instead")
    c_all = robot.clearances(poses)
    fig = blank(figsize=(6, 5.6), layout=None)
    ax = fig.add_subplot(projection="3d")
    bar = _bar(len(poses), progress)

    def frame(k: int) -> None:
        ax.clear()
        ax.view_init(elev=18, azim=-60)
        ck = c_all.at(k)
        draw_rig(ax, robot, poses[k], title=f"{title} t = {times[k]:.2f} s".strip(), clearance=ck)
        bar(1)

    anim = FuncAnimation(fig, frame, frames=len(poses), interval=1000 / fps)
    writer = PillowWriter(fps=fps) if suffix == ".gif" else FFMpegWriter(fps=fps)
    path.parent.mkdir(parents=True, exist_ok=True)
    anim.save(str(path), writer=writer, dpi=DPI)
    bar(None)
    return path


def _bar(total: int, progress: bool | None) -> Callable[[int | None], None]:
    if progress is None:
        progress = sys.stderr.isatty()
    if not progress:
        return lambda n: None
    from tqdm import tqdm

    t = tqdm(total=total, desc="frames", unit="frame", leave=False)
    return lambda n: t.close() if n is None else t.update(n)
