"""The generated PD step against the step the aim of issue 15 was set on, timed in one run.

Issue 15 asks for "PD + exact tension step <= 1 us (2.5 us today)". The 2.5 us were measured on
this shared machine with the library of commit :data:`BASELINE_COMMIT` (19 700 instructions a
step). The machine's speed has moved since by more than the aim itself: on 2026-12-16 that very
library takes 6 to 10 us a step and a Python loop of 1e7 additions 2.4 to 3.7 s (1.3 s on a fast
day). A wall time read against a fixed number then measures the machine, not the code. So, as
every other speed figure of this project, the aim is also judged as a ratio against a baseline
timed in the same run: the baseline library is generated from that commit (``git archive``, its
own ``wdpss_opt`` imported in a subprocess), both libraries are built with the same flags and
timed by the same driver over the same records, alternating, and

    step at the issue's speed = ISSUE_US * (today's step / baseline step, same run).

The absolute wall time is reported beside it (``bench_codegen``'s row ``C PD step``).

Needs the repository's git history (a source checkout) and a C compiler; otherwise
:func:`compare` raises :class:`BaselineUnavailable` with the reason (the benchmark lists it under
``skipped``).

    python -m benchmarks.pd_baseline [--rounds 5]     (from the repository root; about 1 min)
"""

from __future__ import annotations

import argparse
import io
import os
import shutil
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
#: The tree issue 15 was written against (the parent of its first commit): its generated PD step
#: is the one the issue timed at ISSUE_US.
BASELINE_COMMIT = "b42369e9a32b4e626f33225745252afc73dd9969"
ISSUE_US = 2.5  # us per step of BASELINE_COMMIT's library, on the day issue 15 was written
AIM_US = 1.0  # us per step, issue 15

#: Wall time of wdpss_pd_step over the records: 7 runs of REPEATS passes each, ns per step
#: (median, fastest), and the sum of tau[0] (the same records give the same forces).
TIME_DRIVER = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "wdpss.h"
#define REPEATS 300
static int cmp(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}
int main(int argc, char **argv)
{
    static double d[1000 * 38];
    double zero[6] = {0.0}, tau[WDPSS_N_WIRES], sum = 0.0, ns[7];
    struct timespec t0, t1;
    int k, n, run, rep;
    FILE *f = argc > 1 ? fopen(argv[1], "rb") : NULL;
    if (f == NULL) {
        return 2;
    }
    n = (int)(fread(d, sizeof(double), 1000 * 38, f) / 38);
    fclose(f);
    for (run = 0; run < 7; ++run) {
        clock_gettime(CLOCK_MONOTONIC, &t0);
        for (rep = 0; rep < REPEATS; ++rep) {
            for (k = 0; k < n; ++k) {
                const double *r = d + 38 * k;
                wdpss_pd_step(r, r + 12, r + 26, r + 32, zero, tau, NULL, NULL, NULL);
                sum += tau[0];
            }
        }
        clock_gettime(CLOCK_MONOTONIC, &t1);
        ns[run] = ((t1.tv_sec - t0.tv_sec) * 1e9 + (t1.tv_nsec - t0.tv_nsec)) / (REPEATS * n);
    }
    qsort(ns, 7, sizeof ns[0], cmp);
    printf("%.1f %.1f %.17g\n", ns[3], ns[0], sum);
    return 0;
}
"""


class BaselineUnavailable(RuntimeError):
    """The baseline library cannot be made here (no git history, no compiler, ...)."""


def _run(cmd: list[str], what: str, **kw) -> subprocess.CompletedProcess:
    proc = subprocess.run(cmd, capture_output=True, check=False, **kw)
    if proc.returncode != 0:
        err = (
            proc.stderr.decode(errors="replace") if isinstance(proc.stderr, bytes) else proc.stderr
        )
        raise BaselineUnavailable(f"{what} failed: {(err or '').strip().splitlines()[-1:]}")
    return proc


def baseline_library(folder: Path, cflags: str = "-O2") -> Path:
    """The PD library of :data:`BASELINE_COMMIT` for the paper rig, built with ``cflags`` in
    ``folder/wdpss``: the commit's ``wdpss_opt`` and ``problems`` from ``git archive``, its own
    generator run in a subprocess (``PYTHONPATH`` puts its package first)."""
    if shutil.which("git") is None or shutil.which("cc") is None:
        raise BaselineUnavailable("git and a C compiler (cc) are needed")
    _run(["git", "-C", str(ROOT), "cat-file", "-e", BASELINE_COMMIT + "^{commit}"], "git")
    tree = _run(
        ["git", "-C", str(ROOT), "archive", BASELINE_COMMIT, "wdpss_opt", "problems"], "git archive"
    ).stdout
    src = folder / "src"
    with tarfile.open(fileobj=io.BytesIO(tree)) as tar:
        tar.extractall(src, filter="data")
    lib = folder / "wdpss"
    code = (
        "from pathlib import Path\n"
        "from wdpss_opt import Robot\n"
        "from wdpss_opt.codegen import build, generate\n"
        "robot = Robot.from_file('problems/wdpss8_paper.toml')\n"
        f"generate(robot, Path({str(lib)!r}))\n"
        f"build(Path({str(lib)!r}), ('libwdpss.a',), cflags={cflags!r})\n"
    )
    env = {**os.environ, "PYTHONPATH": str(src)}
    _run(
        [sys.executable, "-c", code],
        f"generating the library of {BASELINE_COMMIT[:7]}",
        cwd=src,
        env=env,
    )
    return lib


def time_driver(lib: Path, folder: Path, cflags: str = "-O2") -> Path:
    """:data:`TIME_DRIVER` built against ``lib`` (its ``libwdpss.a``) as ``folder/time``."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "time.c").write_text(TIME_DRIVER)
    exe = folder / "time"
    cc = ["cc", "-std=c99", *cflags.split(), "-o", str(exe), str(folder / "time.c"), f"-I{lib}"]
    _run([*cc, str(lib / "libwdpss.a"), "-lm"], "building the timing driver")
    return exe


def timed(exe: Path, records: Path) -> tuple[float, float, float]:
    """(median, fastest) ns per step and the checksum, from one run of a timing driver."""
    out = _run([str(exe), str(records)], f"running {exe.name}", text=True).stdout.split()
    return float(out[0]), float(out[1]), float(out[2])


def compare(rounds: int = 3, cflags: str = "-O2") -> dict:
    """Today's generated PD step and the baseline's, ``rounds`` alternating runs of the same
    driver on the benchmark's 1000 records (``bench_codegen._records``).

    Returns ns per step of both (median over the rounds of each run's median; fastest), the
    ratio baseline / today of the medians per round (their median is the one used), the step at
    the issue's speed ``ISSUE_US / ratio`` (us) and whether it is within ``AIM_US``."""
    from benchmarks.bench_codegen import GEOMETRY, _records, pd_step_instructions
    from wdpss_opt import Robot
    from wdpss_opt.codegen import build, generate

    robot = Robot.from_file(GEOMETRY)
    data = _records(robot, 1000)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        rec = tmp / "data.bin"
        rec.write_bytes(np.ascontiguousarray(data).tobytes())
        libs = {"baseline": baseline_library(tmp / "baseline", cflags), "today": tmp / "today"}
        generate(robot, libs["today"])
        build(libs["today"], ("libwdpss.a",), cflags=cflags)
        exes = {k: time_driver(lib, lib.parent / "driver", cflags) for k, lib in libs.items()}
        runs: dict[str, list] = {k: [] for k in libs}
        for _ in range(rounds):
            for k in libs:
                runs[k].append(timed(exes[k], rec))
        counts = {k: pd_step_instructions(robot, data, cflags, lib) for k, lib in libs.items()}
    ratios = [b[0] / t[0] for b, t in zip(runs["baseline"], runs["today"], strict=True)]
    ratio = float(np.median(ratios))
    res = {
        "baseline_commit": BASELINE_COMMIT,
        "cflags": cflags,
        "rounds": rounds,
        "ratios": ratios,
        "ratio": ratio,
        "issue_us": ISSUE_US,
        "at_issue_speed_us": ISSUE_US / ratio,
        "met": bool(ISSUE_US / ratio <= AIM_US),
        "same_forces": bool(np.isclose(runs["baseline"][0][2], runs["today"][0][2], rtol=1e-9)),
    }
    for k in libs:
        res[k + "_ns"] = float(np.median([r[0] for r in runs[k]]))
        res[k + "_fastest_ns"] = min(r[1] for r in runs[k])
        c = counts[k]
        res[k + "_instructions"] = c.get("instructions_per_step") if c else None
    return res


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--cflags", default="-O2")
    args = parser.parse_args(argv)
    try:
        res = compare(args.rounds, args.cflags)
    except BaselineUnavailable as exc:
        raise SystemExit(f"error: {exc}") from None
    load = Path("/proc/loadavg").read_text().split()[0] if Path("/proc/loadavg").exists() else "?"
    ratios = ", ".join(f"{r:.2f}" for r in res["ratios"])
    verdict = "met" if res["met"] else "NOT met"
    print(f"PD step, {args.cflags}, {args.rounds} alternating rounds (load {load}):")
    for name, key in ((f"baseline {res['baseline_commit'][:7]}", "baseline"), ("today", "today")):
        print(
            f"  {name:18s} {res[key + '_ns']:8.1f} ns median, "
            f"{res[key + '_fastest_ns']:8.1f} fastest"
        )
    print(f"  ratio per round: {ratios}; median {res['ratio']:.2f}")
    if res["baseline_instructions"] and res["today_instructions"]:
        print(
            f"  instructions a step (callgrind): baseline {res['baseline_instructions']:.0f}, "
            f"today {res['today_instructions']:.0f}"
        )
    print(
        f"  at the issue's speed ({ISSUE_US} us for the baseline): "
        f"{res['at_issue_speed_us']:.2f} us, aim <= {AIM_US} us {verdict}; "
        f"same forces: {res['same_forces']}"
    )


if __name__ == "__main__":
    main()
