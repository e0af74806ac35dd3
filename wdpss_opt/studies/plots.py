"""Plots of tracking runs (matplotlib Figure objects via :mod:`wdpss_opt.plots`, no pyplot)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..plots import figure, save
from ..rotations import attack_angle
from ..sim import SimResult

__all__ = ["plot_run", "plot_errors", "plot_tensions", "plot_table1", "plot_curve"]


def plot_run(res: SimResult, path: str | Path, title: str = "") -> Path:
    """Attack angle and its error, and plant tensions with their limits, against time."""
    fig, ax = figure(3, 1, figsize=(8, 8), sharex=True)
    ax[0].plot(res.t, np.degrees(res.attack_angle()), label="plant")
    ax[0].plot(
        res.t,
        np.degrees(attack_angle(res.R_ref)),
        "--",
        label="reference",
    )
    ax[0].set_ylabel("attack angle (deg)")
    ax[0].legend()
    ax[1].plot(res.t, np.degrees(res.attack_error()))
    ax[1].set_ylabel("attack-angle error (deg)")
    _tension_axes(ax[2], res)
    ax[2].set_xlabel("time (s)")
    fig.suptitle(title or f"{res.controller}: slack events {res.slack_events}")
    fig.tight_layout()
    return save(fig, path)


def _tension_axes(ax, res: SimResult) -> None:
    for i in range(res.tensions.shape[1]):
        ax.plot(res.t, res.tensions[:, i], lw=1, label=f"wire {i + 1}")
    ax.axhline(float(np.min(res.t_min)), color="k", ls=":", lw=1)
    ax.axhline(float(np.max(res.t_max)), color="k", ls=":", lw=1)
    ax.set_ylabel("tension (N)")
    ax.legend(ncol=4, fontsize=7)
    if res.slack_events:
        for ts in res.slack_times:
            ax.axvline(ts, color="r", lw=0.5)


def plot_errors(results: dict[str, SimResult], path: str | Path, title: str = "") -> Path:
    """Attack-angle error (deg) against time, one line per controller, log scale of |e|."""
    fig, ax = figure(2, 1, figsize=(8, 6.5), sharex=True)
    for name, res in results.items():
        e = np.degrees(res.attack_error())
        ax[0].plot(res.t, e, lw=1, label=name)
        ax[1].semilogy(res.t, np.maximum(np.abs(e), 1e-9), lw=1, label=name)
    ax[0].set_ylabel("attack-angle error (deg)")
    ax[1].set_ylabel("|error| (deg)")
    ax[1].set_xlabel("time (s)")
    ax[0].legend()
    fig.suptitle(title)
    fig.tight_layout()
    return save(fig, path)


def plot_tensions(results: dict[str, SimResult], path: str | Path, title: str = "") -> Path:
    """Plant tensions against time with the limits, one panel per controller."""
    k = len(results)
    fig, ax = figure(k, 1, figsize=(8, 2.4 * k + 0.6), sharex=True, squeeze=False)
    for a, (name, res) in zip(ax[:, 0], results.items(), strict=True):
        _tension_axes(a, res)
        a.set_title(f"{name} (slack events: {res.slack_events})", fontsize=9)
    ax[-1, 0].set_xlabel("time (s)")
    fig.suptitle(title)
    fig.tight_layout()
    return save(fig, path)


def plot_table1(tab: Any, path: str | Path, title: str = "") -> Path:
    """Table 1 comparison: achieved minus desired attack angle at the 10 points."""
    fig, ax = figure(1, 2, figsize=(11, 4))
    e = tab.errors()
    x = np.arange(tab.beta_d.size)
    width = 0.8 / len(e)
    for i, (name, err) in enumerate(e.items()):
        ax[0].bar(x + (i - (len(e) - 1) / 2) * width, err, width, label=name)
        ax[1].semilogy(tab.beta_d, np.maximum(np.abs(err), 1e-6), "o-", label=name)
    ax[0].set_xticks(x, [f"{b:.0f}" for b in tab.beta_d])
    ax[0].set_xlabel("desired attack angle (deg)")
    ax[0].set_ylabel("achieved - desired (deg)")
    ax[0].legend(fontsize=8)
    ax[1].set_xlabel("desired attack angle (deg)")
    ax[1].set_ylabel("|error| (deg), log")
    fig.suptitle(title or "Table 1: the paper's PD result and this toolkit's controllers")
    fig.tight_layout()
    return save(fig, path)


def plot_curve(
    series: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray | None]],
    path: str | Path,
    xlabel: str,
    ylabel: str,
    title: str = "",
    logx: bool = True,
    hline: float | None = None,
) -> Path:
    """Curves ``name -> (x, y, yerr or None)`` on log-log axes (an error against a parameter)."""
    fig, ax = figure(figsize=(6.5, 4.5))
    for name, (x, y, yerr) in series.items():
        if yerr is None:
            ax.plot(x, y, "o-", label=name)
        else:
            ax.errorbar(x, y, yerr=yerr, fmt="o-", capsize=3, label=name)
    if hline is not None:
        ax.axhline(hline, color="k", ls=":", lw=1, label="paper (Table 1 mean)")
    if logx:
        ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    return save(fig, path)
