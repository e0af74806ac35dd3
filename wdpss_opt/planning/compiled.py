"""C compilation of the per-interval functions, cached on disk between runs.

The interval functions (value, Jacobian, effort gradient, Lagrangian Hessian) do not depend on
the number of intervals, so one compilation serves every grid of a geometry, degree and scheme.
The shared library is named by a hash of the functions' serialised form and kept in
``$WDPSS_OPT_CACHE`` (default ``~/.cache/wdpss_opt``); later runs load it in milliseconds.

``compile``: True (compile now if not cached: 30 to 60 s once), False (never; CasADi's SX virtual
machine), None (default: ``$WDPSS_OPT_COMPILE`` = 1/0 if set, else use the cached library when
there is one and the SX functions otherwise, so that no call ever waits for a compiler unasked).
A failed compilation falls back to the SX functions, never to an error.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as ca

CFLAGS = ["-O1", "-fPIC", "-shared"]
LAST: dict = {"compiled": False, "compile_time": 0.0, "library": None}


def cache_dir() -> Path:
    return Path(os.environ.get("WDPSS_OPT_CACHE", Path.home() / ".cache" / "wdpss_opt"))


def _compiler() -> str | None:
    return shutil.which(os.environ.get("CC", "gcc")) or shutil.which("cc")


def maybe_compile(fns: dict[str, ca.Function], compile: bool | None) -> dict[str, ca.Function]:
    """The functions, from a compiled cached library where allowed (see module docstring)."""
    import time

    env = os.environ.get("WDPSS_OPT_COMPILE")
    if compile is None and env is not None:
        compile = env.strip() not in ("0", "false", "no", "")
    names = sorted(fns)
    digest = hashlib.sha256()
    for k in names:
        digest.update(fns[k].serialize().encode())
    digest.update(" ".join(CFLAGS).encode())
    lib = cache_dir() / f"interval_{digest.hexdigest()[:20]}.so"
    LAST.update(compiled=False, compile_time=0.0, library=None)
    if compile is False:
        return dict(fns)
    cc = _compiler()
    if not lib.exists():
        if cc is None or compile is None:
            return dict(fns)
        t0 = time.perf_counter()
        if not _build(fns, names, lib, cc):
            return dict(fns)
        LAST["compile_time"] = time.perf_counter() - t0
    try:
        out = {k: ca.external(fns[k].name(), str(lib)) for k in names}
    except RuntimeError:
        return dict(fns)
    LAST.update(compiled=True, library=str(lib))
    return out


def _build(fns: dict[str, ca.Function], names: list[str], lib: Path, cc: str) -> bool:
    lib.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="wdpss_cg_") as tmp:
        cg = ca.CodeGenerator("interval_fns.c", {"with_header": False})
        for k in names:
            cg.add(fns[k])
        cg.generate(tmp + os.sep)
        out = Path(tmp) / (lib.name + ".part")
        try:
            subprocess.run(
                [cc, *CFLAGS, str(Path(tmp) / "interval_fns.c"), "-o", str(out), "-lm"],
                check=True,
                capture_output=True,
                timeout=900,
            )
        except (OSError, subprocess.SubprocessError):
            return False
        os.replace(out, lib)  # atomic: concurrent workers never load a half-written file
    return True
