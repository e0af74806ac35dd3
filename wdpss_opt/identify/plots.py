"""The figures engineers look at after a forced-oscillation test.

* :func:`plot_hysteresis`: the moment coefficient against the angle, one panel per frequency:
  the wind-on samples (raw, and averaged in bins of the oscillation phase) and their
  first-harmonic loop (its area is the damping), the wind-off tare the same way, and the
  model's static curve (the loop's backbone).
* :func:`plot_derivatives`: each identified derivative against frequency with its 95 %
  interval, the truth (the describing-function value, solid) and the local slope (dashed).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from ..plots import figure, save
from .truth import DERIVATIVES, axis_poses, static_coefficient

__all__ = ["plot_derivatives", "plot_hysteresis"]

#: At most this many frequencies get a hysteresis panel (the first ones).
MAX_PANELS = 4
#: Phase bins per cycle of the averaged samples drawn over the raw ones.
PHASE_BINS = 36


def _binned(red: Any, frequency: float) -> tuple[np.ndarray, np.ndarray]:
    """The samples averaged in :data:`PHASE_BINS` bins of the oscillation phase (over all the
    analysed cycles): angle (deg) and coefficient, the loop with the noise averaged down."""
    phase = np.mod(red.t * frequency, 1.0)
    k = np.minimum((phase * PHASE_BINS).astype(int), PHASE_BINS - 1)
    n = np.bincount(k, minlength=PHASE_BINS)
    ok = n > 0
    th = np.bincount(k, np.degrees(red.angle), PHASE_BINS)[ok] / n[ok]
    C = np.bincount(k, red.coefficient, PHASE_BINS)[ok] / n[ok]
    return th, C


def _loop(red: Any, frequency: float) -> tuple[np.ndarray, np.ndarray]:
    """One cycle of the fitted angle (deg) and coefficient (first harmonics and mean)."""
    t = np.linspace(0.0, 1.0 / frequency, 241)
    th = red.motion(t)[:, red.index]
    c = red.moment.coef
    w = 2 * math.pi * frequency
    C = c[0, 0] + c[1, 0] * np.cos(w * t) + c[2, 0] * np.sin(w * t)
    return np.degrees(th), C


def plot_hysteresis(result: Any, path: str | Path, aero: Any = None) -> Path:
    """The hysteresis loops of an :class:`~wdpss_opt.identify.Identification` to ``path``.

    ``aero``: the :class:`~wdpss_opt.aero.AeroModel` whose static curve is drawn (default: the
    test's aero file).
    """
    from ..aero import AeroModel

    test = result.test
    aero = AeroModel.from_file(test.aero_file) if aero is None else aero
    coeff = DERIVATIVES[test.axis][4]
    rs = result.results[:MAX_PANELS]
    fig, axes = figure(1, len(rs), figsize=(4.2 * len(rs) + 0.6, 4.4), squeeze=False)
    for ax, r in zip(axes[0], rs, strict=True):
        span = []
        for red, col, lab in ((r.on, "C0", "wind on"), (r.tare, "0.4", "wind-off tare")):
            if red is None:
                continue
            ax.plot(np.degrees(red.angle), red.coefficient, ".", ms=1.5, color=col, alpha=0.2)
            binned = _binned(red, r.frequency)
            ax.plot(*binned, "o", ms=3.5, color=col, label=f"{lab}, binned")
            ax.plot(*_loop(red, r.frequency), color=col, lw=1.6, label=f"{lab}, first harmonic")
            span += [binned[1].min(), binned[1].max()]
        lo, hi = min(span), max(span)  # the binned loops, not the raw noise, set the scale
        ax.set_ylim(lo - 0.3 * (hi - lo), hi + 0.3 * (hi - lo))
        X0 = r.on.motion.coef[0]
        ang = np.linspace(r.mean - 1.2 * r.amplitude, r.mean + 1.2 * r.amplitude, 121)
        ax.plot(
            np.degrees(ang),
            static_coefficient(aero, axis_poses(X0, test.index, ang), test.axis),
            "k--",
            lw=1,
            label=f"model, static {coeff}",
        )
        ax.set_title(
            f"{r.frequency:g} Hz: {r.damping.name} {r.damping.estimate:.2f} "
            f"(truth {r.damping.truth:.2f})",
            fontsize=9,
        )
        ax.set_xlabel(f"{test.axis} angle (deg)")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel(f"{coeff} (about the moment reference, aircraft axes)")
    axes[0][0].legend(fontsize=7, loc="best")
    fig.suptitle(f"{test.name}: hysteresis loops", fontsize=10)
    fig.tight_layout()
    return save(fig, path)


def plot_derivatives(result: Any, path: str | Path) -> Path:
    """Each derivative against frequency with its 95 % interval, truth and local slope."""
    test = result.test
    f = np.array([r.frequency for r in result.results])
    fig, axes = figure(1, 2, figsize=(10, 4.2))
    for j, ax in enumerate(axes):
        ests = [(r.static, r.damping)[j] for r in result.results]
        est = np.array([e.estimate for e in ests])
        lo, hi = np.array([e.interval for e in ests]).T
        ax.errorbar(
            f, est, yerr=[est - lo, hi - est], fmt="o", capsize=4, color="C0",
            label="estimate, 95 % interval",
        )  # fmt: skip
        ax.plot(f, [e.truth for e in ests], "-", color="C3", label="truth (describing)")
        ax.plot(f, [e.truth_local for e in ests], "--", color="C3", lw=1, label="local slope")
        c = result.combined[j]
        clo, chi = c.interval
        ax.axhspan(clo, chi, color="C0", alpha=0.12, label="combined, 95 %")
        ax.set_xlabel("oscillation frequency (Hz)")
        ax.set_ylabel(f"{ests[0].name} (1/rad)")
        ax.grid(alpha=0.3)
        if f.size == 1:
            ax.set_xlim(f[0] - 1, f[0] + 1)
    axes[0].legend(fontsize=7, loc="best")
    fig.suptitle(
        f"{test.name}: {test.axis} {math.degrees(test.amplitude):g} deg amplitude, "
        f"{test.cycles} cycles, seed {result.seed}",
        fontsize=10,
    )
    fig.tight_layout()
    return save(fig, path)
