"""Instructions per generated PD step, whole and by function (callgrind).

Generates the paper rig's C library into a temporary folder (or ``--keep DIR``), builds it with
``CFLAGS`` (default ``-O2``), runs ``valgrind --tool=callgrind --toggle-collect=wdpss_pd_step``
on a loop calling ``wdpss_pd_step`` once for each of the 1000 states of
``benchmarks.bench_codegen`` (its records and its driver, the measurement the benchmark prints
as "PD step instructions") and prints the instructions per step, whole and by function
(exclusive cost, from ``callgrind_annotate``, divided by the number of steps), and the wall
time per step of the same loop without valgrind (median and fastest of 7 runs of 300 passes;
it depends on the machine's load, printed beside it).

    python -m scripts.pd_instructions [--cflags "-O2"] [--keep DIR]   (from the repository root)
"""

from __future__ import annotations

import argparse
import re
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from benchmarks.bench_codegen import _PD_COUNT_DRIVER, GEOMETRY, _records
from benchmarks.pd_baseline import TIME_DRIVER as _TIME_DRIVER
from wdpss_opt import Robot
from wdpss_opt.codegen import build, generate

N_STEPS = 1000


def measure(folder: Path, cflags: str) -> tuple[float, list[tuple[float, str]], str, tuple]:
    """Build in ``folder``, run callgrind and the timing loop: (instructions per step,
    [(per step, function)], the valgrind command, (median, fastest) ns per step)."""
    robot = Robot.from_file(GEOMETRY)
    lib = folder / "wdpss"
    generate(robot, lib)
    build(lib, ("libwdpss.a",), cflags=cflags)
    (folder / "drv.c").write_text(_PD_COUNT_DRIVER)
    exe, rec = folder / "drv", folder / "data.bin"
    rec.write_bytes(np.ascontiguousarray(_records(robot, N_STEPS)).tobytes())
    cc = ["cc", "-std=c99", *cflags.split(), "-g", "-o", str(exe), str(folder / "drv.c")]
    subprocess.run([*cc, f"-I{lib}", str(lib / "libwdpss.a"), "-lm"], check=True)
    out = folder / "callgrind.out"
    cmd = ["valgrind", "--tool=callgrind", "--toggle-collect=wdpss_pd_step"]
    cmd += [f"--callgrind-out-file={out}", str(exe), str(rec)]
    subprocess.run(cmd, check=True, capture_output=True)
    (folder / "time.c").write_text(_TIME_DRIVER)
    cc = ["cc", "-std=c99", *cflags.split(), "-o", str(folder / "time"), str(folder / "time.c")]
    subprocess.run([*cc, f"-I{lib}", str(lib / "libwdpss.a"), "-lm"], check=True)
    timed = subprocess.run([str(folder / "time"), str(rec)], check=True, capture_output=True)
    median, fastest = (float(v) for v in timed.stdout.split()[:2])
    text = out.read_text()
    total = next(int(ln.split()[1]) for ln in text.splitlines() if ln.startswith("summary:"))
    ann = subprocess.run(
        ["callgrind_annotate", "--threshold=100", str(out)],
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    rows = []
    for line in ann.split("file:function", 1)[-1].splitlines():
        m = re.match(r"\s*([\d,]+)\s+\(\s*[\d.]+%\)\s+(\S+)", line)
        if m:
            name = m.group(2).rsplit(":", 1)[-1]
            rows.append((int(m.group(1).replace(",", "")) / N_STEPS, name))
    return total / N_STEPS, rows, " ".join(cmd[:3]), (median, fastest)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cflags", default="-O2")
    parser.add_argument("--keep", type=Path, default=None, help="work in this folder, keep it")
    args = parser.parse_args()
    if args.keep is not None:
        args.keep.mkdir(parents=True, exist_ok=True)
        per_step, rows, cmd, ns = measure(args.keep, args.cflags)
    else:
        with tempfile.TemporaryDirectory() as tmp:
            per_step, rows, cmd, ns = measure(Path(tmp), args.cflags)
    print(f"{cmd} ... ({args.cflags}, {N_STEPS} steps)")
    print(f"PD step instructions per step: {per_step:.0f}")
    load = Path("/proc/loadavg").read_text().split()[0] if Path("/proc/loadavg").exists() else "?"
    print(f"PD step wall time: {ns[0]:.0f} ns median, {ns[1]:.0f} ns fastest (load {load})")
    print("by function (exclusive):")
    for cost, name in rows:
        if cost >= 5:
            print(f"  {cost:8.0f}  {name}")


if __name__ == "__main__":
    main()
