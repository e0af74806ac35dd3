"""The paper's Table 1: achieved attack angle at its 10 desired angles, for several runs."""

from __future__ import annotations

import dataclasses
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError
from ..sim import SimResult

__all__ = ["Table1", "paper_table1", "table1"]


def paper_table1(path: str | Path | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The paper's Table 1: desired and measured attack angles (deg), from a CSV file (default:
    the copy shipped with the package, ``wdpss_opt/data/table1_paper.csv``)."""
    if path is None:
        text = resources.files("wdpss_opt").joinpath("data/table1_paper.csv").read_text()
    else:
        text = Path(path).read_text()
    rows = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    vals = np.array([[float(x) for x in ln.split(",")] for ln in rows[1:]])
    return vals[:, 0], vals[:, 1]


@dataclasses.dataclass
class Table1:
    """Desired and achieved attack angle (deg) at the paper's 10 points for several runs."""

    beta_d: np.ndarray
    times: np.ndarray
    rows: dict[str, np.ndarray]  # name -> achieved attack angle (deg) at the points
    paper: np.ndarray

    def errors(self) -> dict[str, np.ndarray]:
        out = {"paper": self.paper - self.beta_d}
        out.update({k: v - self.beta_d for k, v in self.rows.items()})
        return out

    def format(self, digits: int = 4) -> str:
        """Table 1's layout: one column per point, one row per controller, with error stats."""
        head = f"{'':<14}" + "".join(f"{i + 1:>9}" for i in range(self.beta_d.size))
        head += f"{'mean|e|':>10}{'max|e|':>9}"
        lines = [head, f"{'beta_d (deg)':<14}" + "".join(f"{b:>9.0f}" for b in self.beta_d)]
        e = self.errors()
        for name, vals in [("paper", self.paper)] + list(self.rows.items()):
            fmt = ".0f" if name == "paper" else f".{digits}f"
            line = f"{name:<14}" + "".join(f"{v:>9{fmt}}" for v in vals)
            ab = np.abs(e[name])
            line += f"{ab.mean():>10.{digits}f}{ab.max():>9.{digits}f}"
            lines.append(line)
        return "\n".join(lines)


def table1(
    results: dict[str, SimResult], reference: Any, beta_d_deg: np.ndarray | None = None
) -> Table1:
    """Achieved attack angle where the reference passes the paper's 10 desired angles.

    The plant's attack angle (:func:`wdpss_opt.rotations.attack_angle`) is interpolated linearly
    between control periods at the time the reference attack angle equals each beta_d.
    """
    bd, paper = paper_table1()
    if beta_d_deg is not None:
        bd = np.asarray(beta_d_deg, dtype=float)
    if not hasattr(reference, "time_of"):
        raise InputError("table1: the reference must be a Ramp (it needs time_of)")
    times = np.minimum(reference.time_of(np.radians(bd)), reference.duration)
    rows = {}
    for name, res in results.items():
        if res.t[-1] < times.max() - 1e-9:
            raise InputError(
                f"table1: run {name!r} ends at {res.t[-1]:.3f} s, before the last "
                f"point at {times.max():.3f} s"
            )
        alpha = np.unwrap(res.attack_angle())
        rows[name] = np.degrees(np.interp(times, res.t, alpha))
    return Table1(bd, times, rows, paper)
