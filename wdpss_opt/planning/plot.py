"""Plot of a plan: attitude, tensions with their limits, actuator forces, against time."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .result import Plan


def plot_plan(
    plan: Plan, path: str | Path, tension_limits: tuple | None = None, title: str | None = None
) -> Path:
    """Write a three-panel figure (PNG/PDF/SVG by suffix) and return its path.

    Panels: roll, pitch and yaw (deg) sampled on the collocation polynomials; tensions (N) at the
    check points with the limits drawn (``tension_limits`` = (min, max), default from the plan's
    geometry file); actuator forces tau (N), piecewise constant.
    """
    from ..plots import colors as palette
    from ..plots import figure, save

    if tension_limits is None:
        tension_limits = _limits(plan)
    ts = np.linspace(0.0, plan.duration, max(400, 8 * plan.K))
    X = plan.sample(ts)[0]
    fig, axes = figure(3, 1, figsize=(8, 8.5), sharex=True)
    for j, name in zip((3, 4, 5), ("roll", "pitch", "yaw"), strict=True):
        axes[0].plot(ts, np.degrees(X[:, j]), label=name)
    axes[0].set_ylabel("attitude (deg)")
    axes[0].legend(loc="best", fontsize=8)
    n = plan.tau.shape[1]
    colors = palette(n)
    for i in range(n):
        axes[1].plot(plan.t, plan.tensions[:, i], color=colors[i], lw=1.2, label=f"{i + 1}")
        axes[2].step(
            plan.t,
            np.append(plan.tau[:, i], plan.tau[-1, i]),
            where="post",
            color=colors[i],
            lw=1.0,
        )
    for v in tension_limits:
        axes[1].axhline(v, color="k", ls="--", lw=0.8)
    axes[1].set_ylabel("tension (N)")
    axes[1].legend(loc="best", ncol=4, fontsize=7, title="wire", title_fontsize=7)
    axes[2].set_ylabel("actuator force tau (N)")
    axes[2].set_xlabel("time (s)")
    st = plan.stats
    axes[0].set_title(
        title
        or f"{plan.name or 'plan'}: {plan.duration:.2f} s, tensions "
        f"{plan.tensions.min():.1f}..{plan.tensions.max():.1f} N, solved in "
        f"{st.get('solve_time', float('nan')):.2f} s",
        fontsize=9,
    )
    for a in axes:
        a.grid(alpha=0.3)
    fig.tight_layout()
    return save(fig, path)


def _limits(plan: Plan) -> tuple:
    try:
        from ..geometry import Geometry

        g = Geometry.from_file(plan.geometry)
        return float(g.tension_min.min()), float(g.tension_max.max())
    except Exception:  # noqa: BLE001 - a plan whose geometry file moved still plots
        return ()
