"""The planned sweep: arrays on the collocation grid, polynomial sampling, saving and loading.

Array conventions (SI units; angles in rad):

* ``t`` (K+1,): interval boundaries, s, from 0.
* ``X``, ``Xd`` (K+1, 6): pose and pose rate at the boundaries.
* ``tau`` (K, n): actuator forces, N, constant on each interval.
* ``tensions`` (K+1, n): wire tensions, N; row k < K is at the start of interval k (just after
  tau switches to ``tau[k]``), row K at the end of the sweep.
* ``nodes`` (K, d+1, 12): the collocation polynomials' node values ``(X, Xd)`` at
  ``node_tau`` (d+1,) of the unit interval; ``sample`` interpolates them.

The ``.npz`` file holds these arrays plus ``geometry`` (the geometry file's path, a string), and
``scheme``/``degree``; the ``.json`` file holds the same as lists plus ``stats``, so a plan can be
re-simulated without the toolkit: integrate ``tau[k]`` over ``[t[k], t[k+1]]`` from ``X[k], Xd[k]``.
"""

from __future__ import annotations

import dataclasses
import json
import zipfile
from pathlib import Path
from typing import NoReturn

import numpy as np

from ..errors import InputError, PlanFileError
from .collocation import basis


@dataclasses.dataclass(frozen=True, eq=False)
class Plan:
    """A planned sweep (see the module docstring for the arrays)."""

    t: np.ndarray
    X: np.ndarray
    Xd: np.ndarray
    tau: np.ndarray
    tensions: np.ndarray
    geometry: str
    nodes: np.ndarray
    degree: int
    scheme: str
    stats: dict = dataclasses.field(default_factory=dict)
    axis: int = 4
    name: str = ""

    @property
    def duration(self) -> float:
        """Duration of the sweep, s."""
        return float(self.t[-1])

    @property
    def K(self) -> int:
        return self.tau.shape[0]

    @property
    def angle(self) -> np.ndarray:
        """Swept angle at the boundaries, rad (K+1,)."""
        return self.X[:, self.axis]

    def sample(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Evaluate the collocation polynomials at times ``t`` (s; scalar or (N,)).

        Returns ``(X, Xd, Xdd, tau)`` with shapes (N, 6), (N, 6), (N, 6), (N, n) (or (6,)... for a
        scalar). ``Xdd`` is the time derivative of the ``Xd`` polynomial. At a boundary the
        interval that starts there is used (tau of the later interval); ``t`` beyond the ends is an
        error, never extrapolated.
        """
        tt = np.asarray(t, dtype=float)
        scalar = tt.ndim == 0
        tt = np.atleast_1d(tt)
        eps = 1e-9 * max(1.0, self.duration)
        if np.any(tt < -eps) or np.any(tt > self.duration + eps):
            raise InputError(f"Plan.sample: times must lie in [0, {self.duration:g}] s")
        k = np.clip(np.searchsorted(self.t, tt, side="right") - 1, 0, self.K - 1)
        h = self.t[k + 1] - self.t[k]
        s = np.clip((tt - self.t[k]) / h, 0.0, 1.0)
        coef = basis(self.degree, self.scheme)  # (d+1, d+1): L_r in increasing powers
        powers = np.arange(self.degree + 1)
        S = s[:, None] ** powers  # (N, d+1)
        dS = np.zeros_like(S)
        dS[:, 1:] = powers[1:] * s[:, None] ** powers[:-1]
        L, dL = S @ coef.T, dS @ coef.T
        Z = np.einsum("nr,nrc->nc", L, self.nodes[k])
        dZ = np.einsum("nr,nrc->nc", dL, self.nodes[k]) / h[:, None]
        X, Xd, Xdd, tau = Z[:, :6], Z[:, 6:], dZ[:, 6:], self.tau[k]
        if scalar:
            return X[0], Xd[0], Xdd[0], tau[0]
        return X, Xd, Xdd, tau

    # ------------------------------------------------------------------ files
    def arrays(self) -> dict[str, np.ndarray]:
        return {
            "t": self.t,
            "X": self.X,
            "Xd": self.Xd,
            "tau": self.tau,
            "tensions": self.tensions,
            "nodes": self.nodes,
        }

    def save(self, path: str | Path) -> Path:
        """Write ``<path>.npz`` or ``<path>.json`` (by suffix; other suffixes get ``.npz``)."""
        p = Path(path)
        meta = {
            "geometry": self.geometry,
            "degree": self.degree,
            "scheme": self.scheme,
            "axis": self.axis,
            "name": self.name,
        }
        if p.suffix == ".json":
            doc = {k: v.tolist() for k, v in self.arrays().items()}
            doc.update(meta, stats=_jsonable(self.stats))
            p.write_text(json.dumps(doc, indent=1))
            return p
        if p.suffix != ".npz":
            p = p.with_suffix(".npz")
        np.savez(
            p,
            **self.arrays(),
            geometry=np.array(self.geometry),
            degree=np.array(self.degree),
            scheme=np.array(self.scheme),
            axis=np.array(self.axis),
            name=np.array(self.name),
            stats=np.array(json.dumps(_jsonable(self.stats))),
        )
        return p

    @classmethod
    def load(cls, path: str | Path) -> Plan:
        """Read a plan written by :meth:`save` (``.npz`` or ``.json``).

        Everything is checked here, not in :meth:`sample`: a file that cannot be read, is
        truncated or is not a plan, arrays of the wrong shape or with non-finite numbers, times
        that do not increase from 0, or a degree / scheme / axis the sampler does not know raise
        :class:`~wdpss_opt.errors.PlanFileError` naming the file and the field.
        """
        p = Path(path)
        if p.is_dir():
            raise PlanFileError(p, "<file>", "is a folder, not a plan file")
        try:
            if p.suffix == ".json":
                doc = json.loads(p.read_bytes().decode("utf-8"))
            else:
                z = np.load(p, allow_pickle=False)
                if not isinstance(z, np.lib.npyio.NpzFile):
                    raise PlanFileError(p, "<file>", "is a single array, not a plan (.npz) file")
                with z:
                    doc = {k: z[k] for k in z.files}
        except OSError as exc:
            reason = exc.strerror or str(exc)
            raise PlanFileError(p, "<file>", f"cannot be read ({reason})") from None
        except UnicodeDecodeError:
            raise PlanFileError(p, "<file>", "not UTF-8 text") from None
        except (ValueError, EOFError, zipfile.BadZipFile, KeyError) as exc:
            raise PlanFileError(p, "<file>", f"not a plan file ({exc})") from None
        return _from_doc(cls, p, doc)


_ARRAYS = ("t", "X", "Xd", "tau", "tensions", "nodes")


def _from_doc(cls, p: Path, doc) -> Plan:
    """Validate the parsed contents of a plan file (a dict from JSON or from an npz)."""

    def fail(field: str, reason: str) -> NoReturn:
        raise PlanFileError(p, field, reason)

    if not isinstance(doc, dict):
        fail("<top level>", f"must be a table of arrays, got {type(doc).__name__}")
    missing = [k for k in (*_ARRAYS, "geometry", "degree", "scheme") if k not in doc]
    if missing:
        fail(missing[0], "missing key")
    arr = {}
    for k in _ARRAYS:
        try:
            a = np.asarray(doc[k], dtype=float)
        except (TypeError, ValueError):
            fail(k, "must be an array of numbers")
        if not np.all(np.isfinite(a)):
            fail(k, "contains non-finite numbers")
        arr[k] = a

    def scalar(key: str, kind: type, default=None):
        v = doc.get(key, default)
        if isinstance(v, np.ndarray):
            if v.ndim != 0:
                fail(key, f"must be a single {kind.__name__}")
            v = v.item()
        if kind is int and (isinstance(v, bool) or not isinstance(v, int)):
            fail(key, f"must be an integer, got {v!r}")
        if kind is str and not isinstance(v, str):
            fail(key, f"must be a string, got {v!r}")
        return v

    degree, scheme = scalar("degree", int), scalar("scheme", str)
    axis, geometry = scalar("axis", int, 4), scalar("geometry", str)
    name = scalar("name", str, "")
    if not 1 <= degree <= 9:
        fail("degree", f"must be 1 to 9, got {degree}")
    if scheme not in ("radau", "legendre"):
        fail("scheme", f"must be radau or legendre, got {scheme!r}")
    if axis not in (3, 4, 5):
        fail("axis", f"must be 3, 4 or 5 (roll, pitch, yaw), got {axis}")
    tau = arr["tau"]
    if tau.ndim != 2 or tau.shape[0] < 1 or tau.shape[1] < 1:
        fail("tau", f"must have shape (K, n) with K, n >= 1, got {tau.shape}")
    K, n = tau.shape
    for k, shape in (
        ("t", (K + 1,)),
        ("X", (K + 1, 6)),
        ("Xd", (K + 1, 6)),
        ("tensions", (K + 1, n)),
        ("nodes", (K, degree + 1, 12)),
    ):
        if arr[k].shape != shape:
            fail(
                k,
                f"must have shape {shape} (K = {K}, n = {n}, degree {degree}), got {arr[k].shape}",
            )
    t = arr["t"]
    if t[0] != 0.0 or np.any(np.diff(t) <= 0):
        fail("t", "must start at 0 and increase strictly")
    stats = doc.get("stats", {})
    if isinstance(stats, np.ndarray):
        try:
            stats = json.loads(str(stats))
        except ValueError:
            fail("stats", "is not JSON")
    if not isinstance(stats, dict):
        fail("stats", "must be a table")
    return cls(
        **arr, geometry=geometry, degree=degree, scheme=scheme, stats=stats, axis=axis, name=name
    )


def _jsonable(d):
    if isinstance(d, dict):
        return {str(k): _jsonable(v) for k, v in d.items()}
    if isinstance(d, list | tuple):
        return [_jsonable(v) for v in d]
    if isinstance(d, np.generic):
        return d.item()
    if isinstance(d, np.ndarray):
        return d.tolist()
    return d
