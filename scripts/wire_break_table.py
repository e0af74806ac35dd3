"""Every wire of the paper rig breaking at the worst point of the sweep: outcome, peak
excursion, peak tension and detection delay, for the MPC and CTC (``docs/tracking.md``, "A wire
breaks"), and the figure ``docs/img/wire_break.png``.

Worst point of wire i: the time where its planned tension along the sweep peaks (the tension
distribution of the reference's inverse dynamics, limits tightened by the controllers' 0.5 N
margin, sampled every 10 ms): the most load the other wires must take over when it goes. Each
run starts ``LEAD`` s before that point on the reference (``Shifted``, the plant on the
reference there) and lasts until ``AFTER`` s past the fault or the end of the sweep, whichever
comes first (or until it diverges).

Usage: ``python scripts/wire_break_table.py [--workers 2] [--controllers mpc ctc]
[--figure docs/img/wire_break.png]``; prints the Markdown table.
"""

from __future__ import annotations

import argparse
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
FILE = ROOT / "problems" / "track_paper.toml"
#: s of sweep simulated before the fault, and after it (at most)
LEAD, AFTER = 0.1, 0.3


def worst_points(setup) -> list[tuple[float, float]]:
    """Per wire: (time s, planned tension N) where its planned tension peaks."""
    from wdpss_opt.control.base import law_functions
    from wdpss_opt.control.ctc import reference_actuation_many

    m, ref = setup.plant, setup.reference
    tt = np.arange(0.0, ref.duration, 0.01)
    U, _ = reference_actuation_many(m, ref, tt, margin=0.5)
    Xr, Xdr, Xddr, _ = ref.sample(tt)
    fn = law_functions(m)["ref_inverse"].map(tt.size, "serial")
    _, f_act, _ = (np.asarray(o.full()) for o in fn(Xr.T, Xdr.T, Xddr.T, np.zeros((6, tt.size))))
    T = U + f_act.T  # tensions = tau + f_act
    return [(float(tt[np.argmax(T[:, i])]), float(T[:, i].max())) for i in range(m.n_wires)]


def one_run(args: tuple[int, float, str, bool]) -> dict:
    """Wire (0-based) breaking at time t_w (s) of the sweep, one controller."""
    from wdpss_opt.control.faults import FaultMonitor
    from wdpss_opt.control.reference import Shifted
    from wdpss_opt.control.registry import make_controller
    from wdpss_opt.sim import WireFault, simulate
    from wdpss_opt.studies.campaigns import fault_outcomes
    from wdpss_opt.studies.tracking import load_tracking

    wire, t_w, name, keep = args
    setup = load_tracking(FILE)
    start = max(t_w - LEAD, 0.0)
    ref = Shifted(setup.reference, start)
    t_f = t_w - start
    T = min(ref.duration + 2.0 / setup.rate, t_f + AFTER)
    ctrl = make_controller(name, setup.options[name])
    ctrl.fault_monitor = FaultMonitor("auto")
    c0 = time.perf_counter()
    res = simulate(
        setup.plant, ctrl, ref, T, rate=setup.rate, substeps=setup.substeps, clearances=False,
        faults=[WireFault(wire, t_f, "break")],
    )  # fmt: skip
    row = fault_outcomes(res, ref)[0]
    row.update(controller=name, sweep_time=t_w, start=start, wall_s=time.perf_counter() - c0)
    row["attack_deg"] = float(np.degrees(setup.reference.sample(t_w)[0][4]))
    if keep:
        row["trace"] = {
            "t": (res.t + start).tolist(),
            "err": np.degrees(res.orientation_error()).tolist(),
            "tensions": res.tensions.tolist(),
        }
    return row


def figure(row: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tr = row["trace"]
    t = np.asarray(tr["t"])
    fig, (a, b) = plt.subplots(2, 1, figsize=(7, 5.5), sharex=True)
    a.plot(t, tr["err"], "k")
    a.set_ylabel("attitude error (deg, SO(3))")
    a.set_title(
        f"wire {row['wire']} breaks at {row['sweep_time']:.2f} s ({row['controller']}): "
        f"{row['outcome']}"
    )
    ten = np.asarray(tr["tensions"])
    for i in range(ten.shape[1]):
        b.plot(t, ten[:, i], label=f"wire {i + 1}", lw=1.8 if i + 1 == row["wire"] else 0.9)
    b.axhline(1.0, color="0.5", ls=":", lw=0.8)
    b.axhline(200.0, color="0.5", ls=":", lw=0.8)
    b.set_ylabel("plant tension (N)")
    b.set_xlabel("sweep time (s)")
    b.legend(ncol=4, fontsize=7)
    for ax in (a, b):
        ax.axvline(row["sweep_time"], color="r", lw=0.8)
        ax.axvline(row["detected_at"] + row["start"], color="b", lw=0.8, ls="--")
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main(argv: list[str] | None = None) -> int:
    from wdpss_opt.studies.tracking import load_tracking

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--controllers", nargs="+", default=["mpc", "ctc"])
    ap.add_argument("--figure", default=str(ROOT / "docs" / "img" / "wire_break.png"))
    ap.add_argument("--figure-wire", type=int, default=1, help="1-based wire of the figure")
    a = ap.parse_args(argv)
    setup = load_tracking(FILE)
    worst = worst_points(setup)
    jobs = [
        (i, worst[i][0], name, name == a.controllers[0] and i + 1 == a.figure_wire)
        for name in a.controllers
        for i in range(setup.plant.n_wires)
    ]
    c0 = time.perf_counter()
    rows = []
    with ProcessPoolExecutor(max(a.workers, 1)) as ex:
        for r in ex.map(one_run, jobs):  # in order; progress on stderr
            rows.append(r)
            print(
                f"[{len(rows)}/{len(jobs)}] {r['controller']} wire {r['wire']}: {r['outcome']} "
                f"({r['wall_s']:.0f} s)",
                file=sys.stderr,
                flush=True,
            )
    print("| wire | worst point: time, attack angle, planned tension | controller | outcome | "
          "detection delay | peak excursion | peak tension | why |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        i = r["wire"] - 1
        delay = "not detected" if r["delay_ms"] is None else f"{r['delay_ms']:.0f} ms"
        print(
            f"| {r['wire']} | {r['sweep_time']:.2f} s, {r['attack_deg']:.1f} deg, "
            f"{worst[i][1]:.1f} N | {r['controller']} | {r['outcome']} | {delay} | "
            f"{r['peak_position_mm']:.2f} mm, {r['peak_angle_deg']:.2f} deg | "
            f"{r['peak_tension']:.1f} N | {r['reason']} |"
        )
    print(f"\n{len(rows)} runs in {time.perf_counter() - c0:.0f} s ({a.workers} workers)")
    for r in rows:
        if "trace" in r:
            figure(r, Path(a.figure))
            print(f"figure: {a.figure}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
