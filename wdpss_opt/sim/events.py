"""Wire events in the plant: slack wires, and re-tension by an inelastic impulse.

A taut wire whose tension would fall below zero turns slack (a *slack event*, recorded with its
time); a slack wire whose gap ``lw - l`` closes turns taut again through an inelastic impulse
along the wire (a *re-tension*). :func:`resolve` makes the taut/slack mask of a
:class:`~wdpss_opt.sim.plant.Plant` consistent at its current state.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .plant import Plant

__all__ = ["ContactEvent", "SlackEvent", "contact_events", "resolve", "retension"]


@dataclass(frozen=True)
class SlackEvent:
    """A wire changing state in the plant: ``kind`` is "slack" or "retension"."""

    time: float
    wire: int  # 0-based
    kind: str
    tension: float  # the would-be tension (slack) or the impulse in N s (re-tension)


@dataclass(frozen=True)
class ContactEvent:
    """Interference along a run: from ``time`` (s) the clearance of ``pair`` (wire-wire,
    wire-shape or shape-wall, see :meth:`Robot.clearances`) is below zero; ``clearance`` is the
    smallest value (m) before it clears again at ``end`` (s; the run's end if it never does)."""

    time: float
    end: float
    pair: str
    clearance: float


def contact_events(t: np.ndarray, minimum: np.ndarray, closest: list[str]) -> list[ContactEvent]:
    """One event per stretch of periods whose smallest clearance is negative."""
    bad = minimum < 0.0
    events = []
    k, K = 0, len(t)
    while k < K:
        if not bad[k]:
            k += 1
            continue
        j = k
        while j < K and bad[j]:
            j += 1
        deepest = k + int(np.argmin(minimum[k:j]))
        end = float(t[j]) if j < K else float(t[-1])
        events.append(ContactEvent(float(t[k]), end, closest[deepest], float(minimum[deepest])))
        k = j
    return events


def resolve(plant: Plant, tau: np.ndarray, w_ext: np.ndarray) -> None:
    """Make the taut/slack mask consistent at the current state (events recorded).

    Slack wires whose gap has closed re-tension first (impulse). Then the complementarity
    problem of the wires that are taut or just touching (gap 0, same speed) is solved by
    Murty's least-index principal pivoting, which terminates because the map from wire
    forces to wire accelerations is positive definite: a taut wire needs ``t >= 0``, a wire
    that goes slack needs its would-be tension ``tau + m l_ddot + b l_dot <= 0`` (its drum
    then pays out faster than the joint moves away, so the gap opens).
    """
    if not plant.unilateral:
        return
    n = plant.n
    broken = getattr(plant, "broken", None)
    if np.any(plant.s == 0):
        gap = plant.x[18 : 18 + n] - plant.lengths_rates(plant.x)[0]
        closed = (plant.s == 0) & (gap < 0.0)
        if broken is not None:
            closed &= ~broken  # a broken wire never re-tensions
        for i in np.nonzero(closed)[0]:
            retension(plant, int(i), held=bool(plant.stuck[i]) if broken is not None else False)
    s0 = plant.s.copy()
    touching = np.zeros(n, dtype=bool)  # slackened at this instant (gap 0, speeds equal)
    for _ in range(4 * 2 ** min(n, 10)):
        t_all = plant.wire_forces(tau, w_ext, plant.s)
        viol = ((plant.s == 1) & (t_all < 0.0)) | (touching & (plant.s == 0) & (t_all > 0.0))
        if not np.any(viol):
            break
        i = int(np.argmax(viol))
        if plant.s[i] == 1:
            plant.s[i] = 0.0
            touching[i] = True
            plant.sync_drums(np.arange(n) == i)
        else:
            plant.s[i] = 1.0
    for i in np.nonzero((s0 == 1) & (plant.s == 0))[0]:
        t_all = plant.wire_forces(tau, w_ext, s0)
        plant.events.append(SlackEvent(plant.t, int(i), "slack", float(t_all[i])))


def retension(plant: Plant, i: int, held: bool = False) -> None:
    """Inelastic impulse that makes slack wire i taut again (drum and joint speeds match).

    ``held``: the drum is held (a stuck winch, :mod:`.faults`): infinite drum inertia, drum
    speed 0; the wire turns taut only if the impulse is positive (the joint moving away),
    else it stays slack."""
    x = plant.x
    n = plant.n
    _, _, Hf = plant.dyn(x[0:3], x[3:12], x[12:15], x[15:18], np.zeros(n), np.zeros(6), plant.s)
    H = Hf.reshape(6, 6, order="F")
    _, ld, Af = plant.lengths_rates(x)
    a = Af.reshape(6, n, order="F")[:, i].copy()
    Hia = np.linalg.solve(H, a)
    if held:
        impulse = ld[i] / (a @ Hia)
        if plant.unilateral and impulse < 0.0:
            return  # the joint approaches the held drum: the wire turns slack
        plant.x[12:18] += Hia * impulse
        plant.s[i] = 1.0
        plant.sync_drums(np.arange(n) == i)
        plant.events.append(SlackEvent(plant.t, i, "retension", float(impulse)))
        return
    lwd = x[18 + n + i]
    impulse = (ld[i] - lwd) / (1.0 / plant.robot.geometry.actuator_inertia[i] + a @ Hia)
    impulse = max(impulse, 0.0)
    plant.x[12:18] += Hia * impulse
    plant.s[i] = 1.0
    plant.sync_drums(np.arange(n) == i)
    plant.events.append(SlackEvent(plant.t, i, "retension", float(impulse)))
