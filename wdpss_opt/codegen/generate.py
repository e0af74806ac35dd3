"""Write the C library folder of one rig: CasADi-generated model code, solver, example, Makefile.

Generation is deterministic: the files depend only on the geometry (and the PD gains), never on
the time, the folder or the file the geometry came from, so the same geometry gives
byte-identical files.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import casadi as ca

from ..errors import TopologyError
from ..geometry import Geometry
from ..model import Robot
from .common import CodegenError, as_robot, geometry_digest, template, write_files
from .ctext import (
    c_array,
    c_string,
    comment_safe,
    function_doc,
    prototype,
    work_sizes,
    wrapper_source,
)
from .functions import CFunction, aero_function, model_functions
from .mpc_qp import MpcQpResult, check_horizon, generate_mpc_qp
from .pd import pd_function, pd_header, pd_source

__all__ = ["CodegenError", "CodegenResult", "as_robot", "generate", "geometry_digest"]

TENSION_TOL = "1e-11"
RANK_TOL = "1e-10"
STATIC_FILES = ("wdpss_tension.c", "example.c", "wdpss_eval.c", "malloc_count.h", "Makefile")


@dataclass(frozen=True)
class CodegenResult:
    """What :func:`generate` wrote: the folder, the file names and the generated functions."""

    folder: Path
    files: tuple[str, ...]
    functions: tuple[CFunction, ...]
    pd: CFunction | None
    mpc_qp: MpcQpResult | None = None  # the sub-folder mpc_qp/, when asked for


def generate(
    problem: Robot | Geometry | str | Path,
    folder: str | Path,
    *,
    pd: CFunction | None | bool = True,
    mpc_horizon: int | None = None,
    mpc_rate: float = 1000.0,
    aero: Any = None,
) -> CodegenResult:
    """Generate the C library of a rig into ``folder`` (created if needed).

    Args:
        problem: the rig (Robot, Geometry or geometry TOML path).
        folder: output folder; existing files of the same names are overwritten, others kept.
        pd: ``True`` (default) adds the paper's PD step with default gains
            (:func:`wdpss_opt.codegen.pd.pd_function`), ``False``/``None`` leaves it out, or pass
            a :class:`CFunction` built by :func:`wdpss_opt.codegen.pd.pd_function`.
        mpc_horizon: if given, also the MPC's QP with this horizon as OSQP's generated solver,
            in the sub-folder ``mpc_qp/`` (:func:`wdpss_opt.codegen.mpc_qp.generate_mpc_qp`,
            control rate ``mpc_rate`` Hz); its own Makefile builds it.
        aero: an :class:`~wdpss_opt.aero.AeroModel` (or ``True``: the shipped F-15 data) adds
            ``wdpss_aero_wrench(X, Xd, V, w_aero)`` (and ``WDPSS_HAS_AERO`` in the header).

    Returns:
        A :class:`CodegenResult`.

    Raises:
        GeometryError: the geometry file is invalid. TopologyError: not 8 wires (the C tension
        solver handles redundancy 2). CodegenError: the folder cannot be written.
        InputError: a bad ``mpc_horizon`` or ``mpc_rate``.
    """
    robot = as_robot(problem)
    if mpc_horizon is not None:
        check_horizon(mpc_horizon, mpc_rate)
    if robot.n_wires != 8:
        raise TopologyError(
            f"C code generation needs 8 wires (redundancy 2, the exact polygon tension solver); "
            f"geometry '{robot.geometry.name}' has {robot.n_wires}"
        )
    if pd is True:
        pd = pd_function(robot)
    pd = pd or None
    funcs = tuple(model_functions(robot))
    if aero is True:
        from ..loads import default_aero

        aero = default_aero()
    if aero is not None:
        funcs += (aero_function(aero),)
    texts = _casadi_sources(funcs + ((pd,) if pd else ()))
    sizes = work_sizes(texts["wdpss_model.h"])
    texts["wdpss.h"] = render_header(robot, funcs, pd, sizes)
    texts["wdpss.c"] = render_wrappers(robot, funcs, pd)
    for name in STATIC_FILES:
        texts[name] = template(name)
    texts["README.md"] = render_readme(robot, funcs, pd)
    out = write_files(Path(folder), texts)
    mpc = None
    if mpc_horizon is not None:
        mpc = generate_mpc_qp(robot, out / "mpc_qp", mpc_horizon, rate=mpc_rate)
    return CodegenResult(out, tuple(sorted(texts)), funcs, pd, mpc)


# --------------------------------------------------------------------------- C text
def _casadi_sources(funcs: tuple[CFunction, ...]) -> dict[str, str]:
    """CasADi's C code of every function in one file pair wdpss_model.c / .h."""
    cg = ca.CodeGenerator("wdpss_model.c", {"with_header": True})
    for f in funcs:
        cg.add(f.function)
    with tempfile.TemporaryDirectory() as tmp:
        cg.generate(tmp + "/")
        return {name: (Path(tmp) / name).read_text() for name in ("wdpss_model.c", "wdpss_model.h")}


def render_header(
    robot: Robot,
    funcs: tuple[CFunction, ...],
    pd: CFunction | None,
    sizes: dict[str, dict[str, int]],
) -> str:
    g = robot.geometry
    api = []
    for f in funcs:
        name = "wdpss_" + f.key
        api.append(function_doc(f, name, sizes[f.c_name]))
        api.append(prototype(name, f) + "\n")
        if f.key == "aero_wrench":
            api.append("#define WDPSS_HAS_AERO 1\n")
    pd_api = ""
    if pd is not None:
        pd_api = pd_header(pd, sizes[pd.c_name])
    text = template("wdpss.h.in")
    repl = {
        "@@GEOMETRY_NAME@@": comment_safe(g.name),
        "@@GEOMETRY_NAME_C@@": c_string(g.name),
        "@@GEOMETRY_DIGEST@@": geometry_digest(g),
        "@@N_WIRES@@": str(g.n_wires),
        "@@MODEL_API@@": "\n".join(api),
        "@@PD_API@@": pd_api,
        "@@TENSION_TOL@@": TENSION_TOL,
        "@@RANK_TOL@@": RANK_TOL,
    }
    for key, value in repl.items():
        text = text.replace(key, value)
    return text


def render_wrappers(robot: Robot, funcs: tuple[CFunction, ...], pd: CFunction | None) -> str:
    g = robot.geometry
    head = (
        template("wdpss.c.in")
        .replace("@@TMIN@@", c_array(g.tension_min))
        .replace("@@TMAX@@", c_array(g.tension_max))
        .replace("@@HOME@@", c_array(g.home))
    )
    parts = [head] + [wrapper_source(f, "wdpss_" + f.key) for f in funcs]
    parts.append(template("distribute.c.in"))
    if pd is not None:
        parts.append(pd_source(pd))
    return "\n".join(parts)


def render_readme(robot: Robot, funcs: tuple[CFunction, ...], pd: CFunction | None) -> str:
    g = robot.geometry
    names = ["wdpss_" + f.key for f in funcs] + ["wdpss_box_qp", "wdpss_distribute"]
    if pd is not None:
        names.append("wdpss_pd_step")
    return "\n".join(
        [
            f'# C library of the rig "{comment_safe(g.name)}"',
            "",
            f"Generated by `wdpss_opt.codegen` (geometry digest `{geometry_digest(g)}`); "
            "regenerate rather than edit.",
            "",
            "- `wdpss.h`: the API, with every function's inputs, outputs, units and work sizes.",
            "- `wdpss_model.c/.h`: CasADi-generated model code; `wdpss.c`: simple API around it.",
            "- `wdpss_tension.c`: exact tension distribution (null-space polygon, no iteration).",
            "- `example.c`: reads lines of 12 numbers (pose, extra wrench), prints length and "
            "tension per wire.",
            "- `wdpss_eval.c`: batch evaluator used to check a build against Python.",
            "- `malloc_count.h`: allocation counter for the test build of the evaluators.",
            "",
            "Build with `make` (any C99 compiler; only libm). No function allocates memory.",
            "",
            "Functions: " + ", ".join(f"`{n}`" for n in names) + ".",
            "",
        ]
    )
