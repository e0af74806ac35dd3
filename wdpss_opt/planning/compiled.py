"""C compilation of the per-interval functions: shipped with the package, or cached on disk.

The interval functions (value, Jacobian, effort gradient, Lagrangian Hessian) do not depend on
the number of intervals, so one compilation serves every grid of a geometry, degree and scheme.
A shared library is named by a hash of the functions' serialised form (:func:`digest`), so a
library can only ever be loaded for exactly the functions it was built from.

Where a library comes from, first match wins:

1. **Shipped** (``wdpss_opt/data/kernels/``, package data): built by
   ``python scripts/build_kernels.py`` for the shapes of the shipped scenarios (the README's main
   job among them) on the platform in its name; ``kernels.json`` lists them. The first run of a
   fresh install therefore evaluates compiled derivatives without any compile step. A shipped
   library whose hash no longer matches (the model or CasADi changed) is simply not found;
   ``tests/test_planning_kernels.py`` fails when that happens on the CasADi version that built
   them, so they are rebuilt rather than silently left unused.
2. **Cached** in ``$WDPSS_OPT_CACHE`` (default ``~/.cache/wdpss_opt``), written by an earlier
   ``compile=True``.
3. **Compiled now** when ``compile=True`` (30 to 60 s once, then cached).

``compile``: True (compile now if neither shipped nor cached), False (never load or compile:
CasADi's SX virtual machine), None (default: ``$WDPSS_OPT_COMPILE`` = 1/0 if set, else a shipped
or cached library when there is one and the SX functions otherwise, so that no call ever waits
for a compiler unasked). A failed compilation or load falls back to the SX functions, never to
an error. What happened is returned with the functions (:class:`KernelInfo`).
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sysconfig
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import casadi as ca

CFLAGS = ["-O1", "-fPIC", "-shared"]
SHIPPED_DIR = Path(__file__).resolve().parent.parent / "data" / "kernels"
MANIFEST = "kernels.json"


@dataclass(frozen=True)
class KernelInfo:
    """How the interval functions are evaluated: ``source`` is "shipped", "cache", "compiled"
    (now, taking ``compile_time`` s) or "sx" (CasADi's virtual machine); ``library`` the path."""

    source: str = "sx"
    compile_time: float = 0.0
    library: str | None = None
    digest: str = ""

    @property
    def compiled(self) -> bool:
        return self.source != "sx"


def cache_dir() -> Path:
    return Path(os.environ.get("WDPSS_OPT_CACHE", Path.home() / ".cache" / "wdpss_opt"))


def platform_tag() -> str:
    """The platform a shipped library is built for (``sysconfig.get_platform()``, e.g.
    ``linux-x86_64``), part of its file name."""
    return sysconfig.get_platform().replace(".", "_")


def digest(fns: dict[str, ca.Function]) -> str:
    """Hash of the functions' serialised form and the compiler flags (20 hex digits)."""
    h = hashlib.sha256()
    for k in sorted(fns):
        h.update(fns[k].serialize().encode())
    h.update(" ".join(CFLAGS).encode())
    return h.hexdigest()[:20]


def shipped_library(dig: str) -> Path:
    """Where the shipped library of functions with hash ``dig`` is (whether it exists or not)."""
    return SHIPPED_DIR / f"interval_{dig}-{platform_tag()}.so"


def _compiler() -> str | None:
    return shutil.which(os.environ.get("CC", "gcc")) or shutil.which("cc")


def _load(fns: dict[str, ca.Function], lib: Path) -> dict[str, ca.Function] | None:
    try:
        return {k: ca.external(fns[k].name(), str(lib)) for k in sorted(fns)}
    except RuntimeError:
        return None


def maybe_compile(
    fns: dict[str, ca.Function], compile: bool | None
) -> tuple[dict[str, ca.Function], KernelInfo]:
    """The functions, from a shipped, cached or new library where allowed (see the module
    docstring), and how they are evaluated."""
    env = os.environ.get("WDPSS_OPT_COMPILE")
    if compile is None and env is not None:
        compile = env.strip() not in ("0", "false", "no", "")
    dig = digest(fns)
    if compile is False:
        return dict(fns), KernelInfo(digest=dig)
    shipped = shipped_library(dig)
    if shipped.exists() and (out := _load(fns, shipped)) is not None:
        return out, KernelInfo("shipped", 0.0, str(shipped), dig)
    lib = cache_dir() / f"interval_{dig}.so"
    source, compile_time = "cache", 0.0
    if not lib.exists():
        cc = _compiler()
        if cc is None or compile is None:
            return dict(fns), KernelInfo(digest=dig)
        t0 = time.perf_counter()
        if not _build(fns, sorted(fns), lib, cc):
            return dict(fns), KernelInfo(digest=dig)
        source, compile_time = "compiled", time.perf_counter() - t0
    out = _load(fns, lib)
    if out is None:
        return dict(fns), KernelInfo(digest=dig)
    return out, KernelInfo(source, compile_time, str(lib), dig)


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
