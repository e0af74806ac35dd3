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
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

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


def digest(F: ca.Function, keep, recipe: str) -> str:
    """Hash (20 hex digits) of the interval function's C code, the rows given curvature, the
    source of the recipe that differentiates it, the compiler flags and CasADi's version.

    The C code, not ``F.serialize()``: serialising also writes the derivative functions CasADi
    caches inside F's B-spline nodes once anything differentiated them, so the same F would
    hash differently before and after a first solve."""
    cg = ca.CodeGenerator("interval.c", {"with_header": False})
    cg.add(F)
    h = hashlib.sha256()
    for part in (cg.dump(), np.asarray(keep, bool).tobytes(), recipe, " ".join(CFLAGS)):
        h.update(part if isinstance(part, bytes) else part.encode())
    h.update(ca.__version__.encode())
    return h.hexdigest()[:20]


def shipped_library(dig: str) -> Path:
    """Where the shipped library of functions with hash ``dig`` is (whether it exists or not)."""
    return SHIPPED_DIR / f"interval_{dig}-{platform_tag()}.so"


def _compiler() -> str | None:
    return shutil.which(os.environ.get("CC", "gcc")) or shutil.which("cc")


NAMES = {"F": "interval", "jac": "interval_jac", "grad": "interval_grad", "hess": "interval_hess"}


def _load(lib: Path) -> tuple[dict[str, ca.Function], dict[str, np.ndarray]] | None:
    """The library's functions and the derivative patterns saved beside it, or None."""
    try:
        with np.load(lib.with_suffix(".npz")) as z:
            patterns = {k: z[k].astype(np.int64) for k in z.files}
        return {k: ca.external(name, str(lib)) for k, name in NAMES.items()}, patterns
    except (OSError, RuntimeError, ValueError, KeyError):
        return None


def maybe_compile(
    F: ca.Function,
    keep,
    make: Callable[[], tuple[dict[str, ca.Function], dict[str, np.ndarray]]],
    recipe: str,
    compile: bool | None,
) -> tuple[dict[str, ca.Function], dict[str, np.ndarray], KernelInfo]:
    """The interval functions and their patterns: from a shipped or cached library where
    allowed (see the module docstring), else ``make()`` (SX), compiled first if asked."""
    env = os.environ.get("WDPSS_OPT_COMPILE")
    if compile is None and env is not None:
        compile = env.strip() not in ("0", "false", "no", "")
    dig = digest(F, keep, recipe)
    if compile is not False:
        for lib, source in (
            (shipped_library(dig), "shipped"),
            (cache_dir() / f"interval_{dig}.so", "cache"),
        ):
            if lib.exists() and (found := _load(lib)) is not None:
                return found[0], found[1], KernelInfo(source, 0.0, str(lib), dig)
    fns, patterns = make()
    cc = _compiler()
    if not compile or cc is None:
        return dict(fns), patterns, KernelInfo(digest=dig)
    lib = cache_dir() / f"interval_{dig}.so"
    t0 = time.perf_counter()
    if not _build(fns, lib, cc, patterns) or (found := _load(lib)) is None:
        return dict(fns), patterns, KernelInfo(digest=dig)
    return found[0], found[1], KernelInfo("compiled", time.perf_counter() - t0, str(lib), dig)


def _build(
    fns: dict[str, ca.Function], lib: Path, cc: str, patterns: dict[str, np.ndarray]
) -> bool:
    lib.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="wdpss_cg_") as tmp:
        cg = ca.CodeGenerator("interval_fns.c", {"with_header": False})
        for k in sorted(fns):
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
        side = Path(tmp) / "patterns.npz"
        np.savez(side, **patterns)
        # atomic: concurrent workers never load a half-written file; the patterns go first
        os.replace(side, lib.with_suffix(".npz"))
        os.replace(out, lib)
    return True
