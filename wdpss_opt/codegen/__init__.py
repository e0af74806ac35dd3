"""C code generation for the rig's real-time controller.

``generate(problem, folder)`` writes a self-contained C99 library (only libm): CasADi-generated
wire lengths, structure matrix, length Jacobian, gravity wrench, forward dynamics and the paper's
PD step, an exact tension-distribution solver, ``example.c``, a batch evaluator and a Makefile.
``build(folder)`` compiles it with the system compiler. See ``docs/codegen.md``.
"""

from __future__ import annotations

from .build import build, run_binary
from .common import CodegenError, geometry_digest
from .functions import CFunction, Port, model_functions
from .generate import CodegenResult, generate
from .pd import DEFAULT_KP, DEFAULT_KV, pd_function

__all__ = [
    "DEFAULT_KP",
    "DEFAULT_KV",
    "CFunction",
    "CodegenError",
    "CodegenResult",
    "Port",
    "build",
    "generate",
    "geometry_digest",
    "model_functions",
    "pd_function",
    "run_binary",
]
