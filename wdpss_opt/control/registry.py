"""The controllers by name: the one table that files, the CLI and the studies read.

Each entry: the class, the options a tracking file may set for it, and a one-line description.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ..errors import InputError
from .base import Controller, ControllerOptionError
from .ctc import ComputedTorque, FeedForward
from .mpc import MPC
from .paper_pd import PaperPD
from .pdqp import PDQP

__all__ = ["CONTROLLERS", "ControllerEntry", "make_controller"]


@dataclass(frozen=True)
class ControllerEntry:
    """One controller: class, allowed options, description (for ``--help``)."""

    cls: type[Controller]
    options: frozenset[str]
    description: str


#: Controller names (CLI and files) -> entries, in the order the CLI lists them.
CONTROLLERS: dict[str, ControllerEntry] = {
    "paper-pd": ControllerEntry(
        PaperPD, frozenset({"kp", "kv", "margin"}), "the paper's PD law (Eq. 7)"
    ),
    "pd-qp": ControllerEntry(
        PDQP,
        frozenset({"kp", "kv", "margin", "backend"}),
        "PD + gravity + QP tension distribution",
    ),
    "ctc": ControllerEntry(
        ComputedTorque,
        frozenset({"wn", "zeta", "kp", "kv", "margin", "backend"}),
        "computed torque on SO(3)",
    ),
    "mpc": ControllerEntry(
        MPC,
        frozenset(
            {"horizon", "q", "r", "margin", "eps", "max_iter", "lin_every", "attitude", "qp"}
        ),
        "linear time-varying MPC, tension limits hard",
    ),
    "feed-forward": ControllerEntry(FeedForward, frozenset(), "open-loop inverse dynamics"),
}


def make_controller(name: str, options: dict[str, Any] | None = None) -> Controller:
    """A controller by name ("paper-pd", "pd-qp", "ctc", "mpc", "feed-forward") with options."""
    if name not in CONTROLLERS:
        raise InputError(f"unknown controller {name!r}; valid: {', '.join(CONTROLLERS)}")
    entry = CONTROLLERS[name]
    opts = dict(options or {})
    bad = sorted(set(opts) - entry.options)
    if bad:
        raise InputError(
            f"controller {name}: unknown option {bad[0]!r} "
            f"(valid: {', '.join(sorted(entry.options))})"
        )
    try:
        return entry.cls(**opts)
    except ControllerOptionError:
        raise
    except InputError as exc:
        raise InputError(f"controller {name}: {exc}") from None
    except (TypeError, ValueError) as exc:  # an option of a type numpy cannot read
        raise InputError(f"controller {name}: {exc}") from None
