"""The MPC's two QP methods side by side on the paper sweep: OSQP (ADMM) and the exact Riccati +
active-set solver (``MPC(qp="riccati")``, :mod:`wdpss_opt.control.lqp`).

Closed loop of ``problems/track_paper.toml`` (its ``[mpc]`` options, H = 20, nominal plant,
1 kHz, RK4 x 4), started 1 cm / 1 deg off the reference, for ``--duration`` seconds, once per
method. Prints per method the largest and RMS tracking errors over the run's second half
(position mm, attitude mrad), the Python ``MPC.step`` time per period (median, mean, 95th
percentile: the simulator's ``controller_time``), the QP iterations per period (ADMM
iterations; Riccati passes) and the largest force difference between the two runs. With
``--figure PATH`` also a PNG of the Python step time and the iterations per period for both
methods (the figure of docs/tracking.md, "MPC QP by Riccati recursion")::

    python scripts/mpc_qp_methods.py                          # 2 s, about a minute here
    python scripts/mpc_qp_methods.py --figure docs/img/mpc_qp_methods.png
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from wdpss_opt.control.mpc import MPC
from wdpss_opt.studies import load_tracking
from wdpss_opt.studies.tracking import run as run_tracking

ROOT = Path(__file__).resolve().parent.parent
OFFSET = np.r_[0.01, -0.01, 0.005, np.radians([1.0, -1.0, 0.5])]
METHODS = ("osqp", "riccati")


class _Counting:
    """Forwards to an MPC and keeps its ``iterations`` after every step."""

    def __init__(self, inner: MPC) -> None:
        self.inner, self.name, self.iterations = inner, inner.name, []

    def reset(self, *args, **kw):
        self.inner.reset(*args, **kw)

    def step(self, t, X, Xd):
        tau = self.inner.step(t, X, Xd)
        self.iterations.append(self.inner.iterations)
        return tau

    @property
    def status(self):
        return self.inner.status


def run(duration: float) -> dict:
    """Both closed loops; per method the SimResult, iterations and error figures."""
    setup = load_tracking(ROOT / "problems" / "track_paper.toml")
    X0 = setup.reference.sample(0.0)[0] + OFFSET
    out = {}
    for qp in METHODS:
        ctrl = _Counting(MPC(**setup.options["mpc"], qp=qp))
        sim = run_tracking(setup, ctrl, duration=duration, X0=X0, Xd0=np.zeros(6), clearances=False)
        e = (sim.X - setup.reference.sample(sim.t)[0])[len(sim.t) // 2 :]
        ct = np.asarray(sim.controller_time) * 1e3
        out[qp] = {
            "sim": sim,
            "iterations": np.array(ctrl.iterations),
            "pos_max_mm": 1e3 * np.abs(e[:, :3]).max(),
            "pos_rms_mm": 1e3 * np.sqrt(np.mean(e[:, :3] ** 2)),
            "att_max_mrad": 1e3 * np.abs(e[:, 3:]).max(),
            "att_rms_mrad": 1e3 * np.sqrt(np.mean(e[:, 3:] ** 2)),
            "step_ms_median": float(np.median(ct)),
            "step_ms_mean": float(np.mean(ct)),
            "step_ms_p95": float(np.percentile(ct, 95)),
            "all_ok": bool(np.all(sim.status == "ok")),
        }
    out["force_difference_N"] = float(
        np.abs(out["osqp"]["sim"].tau - out["riccati"]["sim"].tau).max()
    )
    return out


def figure(res: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
    for qp, style in zip(METHODS, ("C0", "C3"), strict=True):
        r = res[qp]
        t = r["sim"].t
        a1.plot(t, np.asarray(r["sim"].controller_time) * 1e3, style, lw=0.6, label=qp)
        a2.plot(t, r["iterations"], style, lw=0.8, label=qp)
    a1.set_ylabel("Python MPC.step (ms)")
    a1.set_yscale("log")
    a1.legend(loc="upper right")
    a2.set_ylabel("iterations per period\n(ADMM; Riccati passes)")
    a2.set_yscale("log")
    a2.set_xlabel("time (s)")
    a1.set_title("MPC H = 20 on the paper sweep: OSQP against Riccati + active set")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=2.0, help="seconds of closed loop")
    ap.add_argument("--figure", type=Path, default=None, help="write the PNG here")
    args = ap.parse_args(argv)
    res = run(args.duration)
    keys = ("pos_max_mm", "pos_rms_mm", "att_max_mrad", "att_rms_mrad")
    keys += ("step_ms_median", "step_ms_mean", "step_ms_p95")
    print(f"{'':<10}" + "".join(f"{k:>16}" for k in (*keys, "iter mean/max", "all ok")))
    for qp in METHODS:
        r = res[qp]
        it = f"{r['iterations'].mean():.2f}/{r['iterations'].max()}"
        print(
            f"{qp:<10}" + "".join(f"{r[k]:>16.4g}" for k in keys) + f"{it:>16}{r['all_ok']!s:>16}"
        )
    print(f"largest force difference between the runs: {res['force_difference_N']:.3g} N")
    if args.figure is not None:
        figure(res, args.figure)
        print(f"wrote {args.figure}")


if __name__ == "__main__":
    main()
