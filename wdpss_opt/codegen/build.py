"""Build a generated folder with the system C compiler, and run its binaries on numpy data."""

from __future__ import annotations

import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .common import CodegenError

DEFAULT_CFLAGS = "-O2 -Wall -Wextra"


@dataclass(frozen=True)
class BuildLog:
    """Compiler output of one build: the command and everything it printed."""

    command: tuple[str, ...]
    output: str

    @property
    def warnings(self) -> list[str]:
        return [line for line in self.output.splitlines() if "warning:" in line]


def build(
    folder: str | Path,
    targets: tuple[str, ...] = ("all",),
    *,
    cflags: str = DEFAULT_CFLAGS,
    cc: str = "cc",
) -> BuildLog:
    """Run ``make`` in ``folder`` for ``targets``; raise CodegenError with the compiler output."""
    folder = Path(folder)
    make = shutil.which("make")
    if make is None or shutil.which(cc) is None:
        raise CodegenError(f"building {folder} needs 'make' and the C compiler '{cc}' on PATH")
    if not (folder / "Makefile").is_file():
        raise CodegenError(f"{folder}: no Makefile (generate the folder first)")
    cmd = (make, "-s", "-C", str(folder), f"CC={cc}", f"CFLAGS={cflags}", *targets)
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    output = proc.stdout + proc.stderr
    if proc.returncode != 0:
        raise CodegenError(f"{folder}: build failed (make {' '.join(targets)}):\n{output}")
    return BuildLog(cmd, output)


def run_binary(
    exe: str | Path, function: str, inputs: np.ndarray, n_out: int
) -> tuple[np.ndarray, str]:
    """Run ``wdpss_eval``-style ``exe function`` on rows of ``inputs``.

    Returns the (N, 1 + n_out) outputs (column 0: each record's return code, the rest the
    outputs, see ``wdpss_eval.c``) and the program's standard error text.
    """
    data = np.ascontiguousarray(np.atleast_2d(inputs), dtype=np.float64)
    proc = subprocess.run(
        [str(exe), function], input=data.tobytes(), capture_output=True, check=False
    )
    if proc.returncode != 0:
        raise CodegenError(f"{exe} {function} failed: {proc.stderr.decode(errors='replace')}")
    out = np.frombuffer(proc.stdout, dtype=np.float64)
    return out.reshape(data.shape[0], 1 + n_out), proc.stderr.decode(errors="replace")
