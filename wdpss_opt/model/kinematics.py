"""Kinematics in numbers: wire lengths and structure matrices of many poses (batched numpy), and
forward kinematics (the pose from measured wire lengths).

**Batched inverse kinematics** (:func:`lengths_and_structure_np`): the numpy form of
``core_terms``' lengths, unit vectors, joints and structure matrix
(``wdpss_opt/model/expressions.py``, the symbolic home of the formulas), operation for operation,
vectorised over poses in a component-major layout (every array ends in the pose axis, so each
numpy call runs over ``n N`` contiguous numbers). :meth:`Robot.call
<wdpss_opt.model.Robot.call>` evaluates these Functions through it for batches of at least
:data:`NUMPY_BATCH_MIN` poses; the tests hold it to the CasADi Functions to 1e-14 on random
poses.

Forward kinematics, two methods:

* **Closed form** for the WDPSS-8 topology (two joints each held by three wires whose bases are
  not collinear, plus wires to joints off the axis through them): trilateration of the nose and
  tail joints, each up to its mirror image in the plane of its three bases (the paper's four
  solutions), then the roll about the nose-tail axis from the other wires, whose squared lengths
  are linear in ``cos`` and ``sin`` of that roll. When those equations fix ``(cos, sin)`` only up
  to one linear relation (the paper rig: both wing wires share one base, so only the difference
  of their squared lengths carries roll), two roll branches appear. Derived for the stated
  geometry (docs/model.md), not transcribed from the paper's printed formulas (see ERRATA).
* **Numeric** least squares over all n lengths (Levenberg-Marquardt with the CasADi Jacobian), for
  any geometry and for noisy measurements.

Lengths in metres, poses ``X = (x, y, z, roll, pitch, yaw)`` in metres and radians.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import numpy as np

from ..errors import InputError, KinematicsError, TopologyError
from ..rotations import (
    _rot_rows,
    euler_zyx_from_matrix,
    rot_zyx_np,
    rotation_angle,
    skew_np,
    wrap_angles_np,
)
from .arrays import real_array

if TYPE_CHECKING:
    from .robot import Robot


NUMPY_BATCH_MIN = 64
"""Smallest batch :meth:`Robot.call <wdpss_opt.model.Robot.call>` evaluates with
:func:`lengths_and_structure_np` (below it a CasADi map is faster: each numpy call costs about
a microsecond whatever its size)."""


@dataclasses.dataclass(frozen=True)
class BatchKinematics:
    """Lengths, unit vectors, joints and structure matrices of N poses, component-major.

    Attributes (the pose index last):
        lengths: (n, N) wire lengths ``l_i``, m.
        A: (6, n, N) structure matrices: ``A[:3]`` the unit vectors ``u_i`` (from ``P_i``
            towards ``B_i``, dimensionless), ``A[3:]`` the moment rows ``(R a_i) x u_i`` (m);
            None when not asked for.
        joints: (3, n, N) model joints ``P_i`` in the fixed frame (m), or None when not asked
            for.
    """

    lengths: np.ndarray
    A: np.ndarray | None
    joints: np.ndarray | None


def lengths_and_structure_np(
    geometry, P: np.ndarray, structure: bool = True, joints: bool = False
) -> BatchKinematics:
    """Wire lengths and structure matrices of N poses ``P`` (N, 6) (m, rad), batched numpy.

    The same operations, in the same order, as ``core_terms`` in
    :mod:`wdpss_opt.model.expressions`: ``R`` from the shared rotation rows,
    ``r_i = R a_i``, ``d_i = B_i - (p + r_i)``, ``l_i = sqrt(d_x^2 + d_y^2 + d_z^2)``,
    ``u_i = d_i / l_i``, moment rows ``r_i x u_i`` (only ``R a_i`` may round differently: a
    matrix product). ``P`` is not checked (the caller does: :meth:`Robot.call
    <wdpss_opt.model.Robot.call>`); a wire of length zero gives NaN in its unit vector (no
    warning), an overflowing pose inf. ``structure=False``: lengths (and joints) only (``A`` is
    None). Returns fresh arrays (:class:`BatchKinematics`).
    """
    N = P.shape[0]
    base_t = geometry.base.T[:, :, None]  # (3, n, 1)
    att = np.ascontiguousarray(P[:, 3:].T)  # (3, N)
    c, s = np.cos(att), np.sin(att)
    R = np.array(_rot_rows(c[0], s[0], c[1], s[1], c[2], s[2]))  # (3, 3, N)
    r = geometry.attach @ R  # (3, n, N): r[k, i] = (R a_i)_k
    A = np.empty((6 if structure else 3, geometry.n_wires, N))
    d = A[:3]
    np.add(np.ascontiguousarray(P[:, :3].T)[:, None, :], r, out=d)  # P_i = p + R a_i
    P_i = d.copy() if joints else None
    np.subtract(base_t, d, out=d)  # d_i = B_i - P_i
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        ell = d[0] * d[0]
        tmp = d[1] * d[1]
        ell += tmp
        np.multiply(d[2], d[2], out=tmp)
        ell += tmp
        np.sqrt(ell, out=ell)
        if not structure:
            return BatchKinematics(ell, None, P_i)
        np.divide(d, ell, out=d)  # u_i, rows 0..2 of A
        u = d
        for k, (a, b) in enumerate(((1, 2), (2, 0), (0, 1))):  # r x u, as casadi.cross
            np.multiply(r[a], u[b], out=A[3 + k])
            np.multiply(r[b], u[a], out=tmp)
            A[3 + k] -= tmp
    return BatchKinematics(ell, A, P_i)


@dataclasses.dataclass(frozen=True)
class FKBranch:
    """One closed-form solution: pose, max length residual (m), and a label of its branch."""

    X: np.ndarray
    residual: float
    label: str


@dataclasses.dataclass(frozen=True)
class FKResult:
    """Result of :func:`fk`: the pose and how well it reproduces the lengths (m)."""

    X: np.ndarray
    residual_max: float
    residual_rms: float
    iterations: int
    converged: bool
    method: str
    branch: str = ""


@dataclasses.dataclass(frozen=True)
class _Topology:
    triples: tuple[tuple[int, int, int], tuple[int, int, int]]  # wires of nose and tail joints
    others: tuple[int, ...]  # wires that fix roll about the nose-tail axis


def closed_form_topology(robot: Robot) -> _Topology:
    """Find the two three-wire joints and the roll wires, or raise :class:`TopologyError`
    (found once per robot)."""

    def find() -> _Topology | TopologyError:
        try:
            return _find_topology(robot.geometry.base, robot.geometry.attach)
        except TopologyError as exc:
            return exc

    topo = robot.derived("fk_topology", find)
    if isinstance(topo, TopologyError):
        raise topo
    return topo


def _find_topology(base: np.ndarray, attach: np.ndarray) -> _Topology:
    n = len(attach)
    groups: dict[tuple, list[int]] = {}
    for i in range(n):
        groups.setdefault(tuple(np.round(attach[i], 12)), []).append(i)
    triples = []
    for wires in groups.values():
        if len(wires) >= 3:
            w = tuple(wires[:3])
            b = base[list(w)]
            if np.linalg.norm(np.cross(b[1] - b[0], b[2] - b[0])) > 1e-9:
                triples.append(w)
    if len(triples) < 2:
        raise TopologyError(
            "closed-form forward kinematics needs two joints each held by three wires with "
            "non-collinear bases; this geometry has "
            f"{len(triples)}: use method='numeric'"
        )
    triples = triples[:2]
    used = {i for t in triples for i in t}
    axis_a, axis_b = attach[triples[0][0]], attach[triples[1][0]]
    d = (axis_b - axis_a) / np.linalg.norm(axis_b - axis_a)
    others = tuple(
        i
        for i in range(n)
        if i not in used and np.linalg.norm(np.cross(attach[i] - axis_a, d)) > 1e-9
    )
    if not others:
        raise TopologyError("no wire reaches a joint off the nose-tail axis: roll is not fixed")
    return _Topology(tuple(triples), others)


def _trilaterate(centres: np.ndarray, radii: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Foot point, unit normal and signed height^2 of three-sphere intersection."""
    p1, p2, p3 = centres
    ex = (p2 - p1) / np.linalg.norm(p2 - p1)
    i = ex @ (p3 - p1)
    ey = p3 - p1 - i * ex
    ey /= np.linalg.norm(ey)
    ez = np.cross(ex, ey)
    dist = np.linalg.norm(p2 - p1)
    j = ey @ (p3 - p1)
    r1, r2, r3 = radii
    x = (r1**2 - r2**2 + dist**2) / (2 * dist)
    y = (r1**2 - r3**2 + i**2 + j**2) / (2 * j) - i * x / j
    return p1 + x * ex + y * ey, ez, r1**2 - x**2 - y**2


def _align(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """A rotation matrix taking unit vector a to unit vector b."""
    k = np.cross(a, b)
    c = float(a @ b)
    s = np.linalg.norm(k)
    if s < 1e-12:
        if c > 0:
            return np.eye(3)
        perp = np.cross(a, [1.0, 0, 0] if abs(a[0]) < 0.9 else [0, 1.0, 0])
        perp /= np.linalg.norm(perp)
        return 2 * np.outer(perp, perp) - np.eye(3)
    k = k / s
    K = skew_np(k)
    return np.eye(3) + s * K + (1 - c) * K @ K


MAX_LENGTH = 1e6
"""Longest wire length (m) forward kinematics accepts: the closed form squares lengths and
differences of squares (1e300 overflowed, "SVD did not converge"); no wind-tunnel rig has a
wire of a thousand kilometres."""


def _check_lengths(robot: Robot, lengths) -> np.ndarray:
    ell = real_array("lengths", lengths)
    if ell.shape != (robot.n_wires,):
        raise InputError(f"lengths: expected shape ({robot.n_wires},), got {ell.shape}")
    if not np.all(np.isfinite(ell)):
        raise KinematicsError(f"lengths contain non-finite values: {ell.tolist()}")
    if np.any(ell <= 0):
        bad = [i + 1 for i in np.nonzero(ell <= 0)[0]]
        raise KinematicsError(f"wire lengths must be positive; wires {bad} are not")
    if np.any(ell > MAX_LENGTH):
        i = int(np.argmax(ell))
        raise KinematicsError(
            f"wire {i + 1}: length {ell[i]:.3g} m is above {MAX_LENGTH:g} m, beyond any pose "
            "this rig can reach"
        )
    return ell


def _check_tol(tol) -> float:
    try:
        t = float(tol)
    except (TypeError, ValueError):
        raise InputError(f"tol: expected a positive number (m), got {tol!r}") from None
    if not (np.isfinite(t) and t > 0):
        raise InputError(f"tol: expected a finite positive RMS length residual (m), got {tol!r}")
    return t


def _inconsistent(rms: float, tol: float, method: str) -> KinematicsError:
    err = KinematicsError(
        f"lengths are inconsistent: the best pose ({method}) leaves an RMS length residual of "
        f"{rms * 1e3:.3g} mm (tolerance {tol * 1e3:.3g} mm); no pose produces them"
    )
    err.rms = rms
    err.tol = tol
    err.method = method
    return err


def _hint(name: str, X) -> np.ndarray:
    hint = np.array(real_array(name, X), dtype=float)
    if hint.shape != (6,) or not np.all(np.isfinite(hint)) or np.abs(hint).max() > 1e150:
        raise InputError(f"{name}: expected a finite pose of shape (6,), got {hint.tolist()}")
    return hint


def fk_all(robot: Robot, lengths) -> list[FKBranch]:
    """Every closed-form forward-kinematics branch, sorted by length residual.

    Raises :class:`TopologyError` if the geometry lacks the WDPSS-8 topology and
    :class:`KinematicsError` if no branch exists (lengths no pose can produce).
    """
    ell = _check_lengths(robot, lengths)
    topo = closed_form_topology(robot)
    g = robot.geometry
    joint_pts = []
    for triple in topo.triples:
        foot, normal, h2 = _trilaterate(g.base[list(triple)], ell[list(triple)])
        if h2 < 0:
            raise KinematicsError(
                f"wires {[i + 1 for i in triple]}: lengths {ell[list(triple)].round(6).tolist()} "
                "do not meet at one point (the three spheres do not intersect)"
            )
        h = np.sqrt(h2)
        joint_pts.append([(foot + h * normal, "+"), (foot - h * normal, "-")])
    n_b, t_b = g.attach[topo.triples[0][0]], g.attach[topo.triples[1][0]]
    d_b = (t_b - n_b) / np.linalg.norm(t_b - n_b)
    candidates: list[tuple[np.ndarray, str]] = []
    for N, sn in joint_pts[0]:
        for T, st in joint_pts[1]:
            if np.linalg.norm(T - N) < 1e-6 * np.linalg.norm(t_b - n_b):
                continue  # both joints mirrored onto one point: not a rigid-body pose
            d = (T - N) / np.linalg.norm(T - N)
            R0 = _align(d_b, d)
            for gamma, sr in _roll_solutions(g, topo.others, ell, N, d, R0, n_b):
                c, s = np.cos(gamma), np.sin(gamma)
                K = np.array([[0, -d[2], d[1]], [d[2], 0, -d[0]], [-d[1], d[0], 0]])
                Rot = np.eye(3) + s * K + (1 - c) * K @ K
                R = Rot @ R0
                X = np.concatenate([N - R @ n_b, euler_zyx_from_matrix(R)])
                candidates.append((X, f"nose {sn}, tail {st}, roll {sr}"))
    if not candidates:
        raise KinematicsError("no closed-form branch reproduces the roll wires' lengths")
    Xs = np.array([c[0] for c in candidates])
    res = np.abs(robot.lengths(Xs) - ell).max(axis=1)
    order = np.argsort(res, kind="stable")
    return [FKBranch(Xs[k], float(res[k]), candidates[k][1]) for k in order]


def _roll_solutions(g, others, ell, N, d, R0, n_b) -> list[tuple[float, str]]:
    """Roll angles about axis d (through N) that satisfy the roll wires' lengths."""
    rows, rhs = [], []
    for k in others:
        v = R0 @ (g.attach[k] - n_b)
        h = d * (d @ v)
        q = v - h
        s = np.cross(d, v)
        gk = g.base[k] - N - h
        rows.append([gk @ q, gk @ s])
        rhs.append(0.5 * (gk @ gk + q @ q - ell[k] ** 2))
    M, b = np.array(rows), np.array(rhs)
    U, sv, Vt = np.linalg.svd(M)
    if len(sv) >= 2 and sv[1] > 1e-8 * sv[0]:
        cs = np.linalg.lstsq(M, b, rcond=None)[0]
        return [(float(np.arctan2(cs[1], cs[0])), "unique")]
    # rank one: only the component along the leading row direction is fixed
    a_vec = Vt[0] * sv[0]
    k = U[:, 0] @ b
    rho = np.linalg.norm(a_vec)
    ratio = k / rho
    if abs(ratio) > 1 + 1e-9:
        return []
    base_angle = np.arctan2(a_vec[1], a_vec[0])
    delta = np.arccos(np.clip(ratio, -1.0, 1.0))
    return [(float(base_angle + delta), "a"), (float(base_angle - delta), "b")]


def _pose_distance(Xa: np.ndarray, Xb: np.ndarray) -> float:
    dang = wrap_angles_np(Xa[3:] - Xb[3:])
    Ra, Rb = rot_zyx_np(Xa[3:]), rot_zyx_np(Xb[3:])
    rot = float(rotation_angle(Ra.T @ Rb))
    return float(np.linalg.norm(Xa[:3] - Xb[:3]) + min(rot, np.linalg.norm(dang)))


def fk_numeric(robot: Robot, lengths, X0=None, tol: float = 1e-3, max_iter: int = 100) -> FKResult:
    """Least-squares pose over all n lengths (Levenberg-Marquardt, CasADi Jacobian).

    ``tol`` is the largest RMS length residual (m) accepted as consistent; larger raises
    :class:`KinematicsError`. Converged means the step fell below 1e-13 (relative).
    """
    ell = _check_lengths(robot, lengths)
    tol = _check_tol(tol)
    try:
        max_iter = int(max_iter)
    except (TypeError, ValueError, OverflowError):
        raise InputError(f"max_iter: expected a positive integer, got {max_iter!r}") from None
    if max_iter < 1:
        raise InputError(f"max_iter: expected a positive integer, got {max_iter!r}")
    f = robot.functions["lengths_and_jacobian"]
    X = _hint("X0", robot.home if X0 is None else X0)
    lam = 1e-6
    l_X, J = (np.asarray(v.full()) for v in f(X))
    r = l_X[:, 0] - ell
    cost = r @ r
    converged, it = False, 0
    for it in range(1, max_iter + 1):  # noqa: B007
        JtJ, g = J.T @ J, J.T @ r
        step = -np.linalg.solve(JtJ + lam * np.diag(np.diag(JtJ) + 1e-12), g)
        X_new = X + step
        l_new, J_new = (np.asarray(v.full()) for v in f(X_new))
        r_new = l_new[:, 0] - ell
        cost_new = r_new @ r_new
        if cost_new <= cost:
            X, r, J, cost = X_new, r_new, J_new, cost_new
            lam = max(lam / 10, 1e-12)
            if np.linalg.norm(step) < 1e-13 * (1 + np.linalg.norm(X)):
                converged = True
                break
        else:
            lam *= 10
            if lam > 1e8:
                converged = True  # no further descent possible: at a (local) minimum
                break
    rms = float(np.sqrt(cost / len(ell)))
    if not rms <= tol:
        raise _inconsistent(rms, tol, "numeric")
    X[3:] = wrap_angles_np(X[3:])
    return FKResult(X, float(np.abs(r).max()), rms, it, converged, "numeric")


def fk(robot: Robot, lengths, near=None, method: str = "auto", tol: float = 1e-3) -> FKResult:
    """Pose from wire lengths.

    Args:
        lengths: (n,) measured wire lengths, m.
        near: pose hint (6,); the closed-form branch nearest it is chosen (default: home).
        method: ``"closed"`` (closed form only), ``"numeric"`` (least squares from ``near``),
            or ``"auto"`` (closed form where the topology allows, polished by least squares over
            all n lengths; numeric otherwise).
        tol: largest RMS length residual (m) over all n lengths accepted as consistent
            (finite, > 0), for every method: a larger one raises :class:`KinematicsError`
            (its ``rms`` and ``tol`` attributes give both numbers).
    """
    if not isinstance(method, str) or method not in ("auto", "closed", "numeric"):
        raise InputError(f"method: {method!r} is not one of 'auto', 'closed', 'numeric'")
    tol = _check_tol(tol)
    hint = _hint("near", robot.home if near is None else near)
    if method == "numeric":
        return fk_numeric(robot, lengths, hint, tol=tol)
    try:
        branches = fk_all(robot, lengths)
    except (TopologyError, KinematicsError):
        if method == "closed":
            raise
        return fk_numeric(robot, lengths, hint, tol=tol)
    good = [b for b in branches if b.residual <= max(10 * tol, branches[0].residual * 1.5)]
    best = min(good, key=lambda b: _pose_distance(b.X, hint))
    if method == "closed":
        ell = _check_lengths(robot, lengths)
        r = robot.lengths(best.X) - ell
        rms = float(np.sqrt(np.mean(r**2)))
        if not rms <= tol:  # the closed form fits 6 of the n lengths: check all of them
            raise _inconsistent(rms, tol, "closed form")
        return FKResult(best.X, float(np.abs(r).max()), rms, 0, True, "closed", best.label)
    res = fk_numeric(robot, lengths, best.X, tol=tol)
    return dataclasses.replace(res, method="closed+numeric", branch=best.label)
