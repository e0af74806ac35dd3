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
from pathlib import Path

import numpy as np

from ..errors import InputError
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
        """Read a plan written by :meth:`save` (``.npz`` or ``.json``)."""
        p = Path(path)
        try:
            if p.suffix == ".json":
                doc = json.loads(p.read_text())
                arr = {
                    k: np.asarray(doc[k], dtype=float)
                    for k in ("t", "X", "Xd", "tau", "tensions", "nodes")
                }
                return cls(
                    **arr,
                    geometry=doc["geometry"],
                    degree=int(doc["degree"]),
                    scheme=doc["scheme"],
                    stats=doc.get("stats", {}),
                    axis=int(doc.get("axis", 4)),
                    name=doc.get("name", ""),
                )
            with np.load(p, allow_pickle=False) as z:
                arr = {
                    k: np.asarray(z[k], dtype=float)
                    for k in ("t", "X", "Xd", "tau", "tensions", "nodes")
                }
                return cls(
                    **arr,
                    geometry=str(z["geometry"]),
                    degree=int(z["degree"]),
                    scheme=str(z["scheme"]),
                    stats=json.loads(str(z["stats"])),
                    axis=int(z["axis"]),
                    name=str(z["name"]),
                )
        except (OSError, KeyError, ValueError) as exc:
            raise InputError(f"{p}: not a plan file ({exc})") from None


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
