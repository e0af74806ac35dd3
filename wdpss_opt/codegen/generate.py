"""Write the C library folder of one rig: CasADi-generated model code, solver, example, Makefile.

Generation is deterministic: the files depend only on the geometry (and the PD gains), never on
the time, the folder or the file the geometry came from, so the same geometry gives
byte-identical files.
"""

from __future__ import annotations

import hashlib
import json
import re
import tempfile
import textwrap
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from ..errors import TopologyError, WdpssError
from ..geometry import Geometry
from ..model import Robot
from .functions import CFunction, Port, model_functions

TENSION_TOL = "1e-11"
RANK_TOL = "1e-10"
STATIC_FILES = ("wdpss_tension.c", "example.c", "wdpss_eval.c", "malloc_count.h", "Makefile")


class CodegenError(WdpssError):
    """Code generation or its build failed (unwritable folder, compiler error, ...)."""


@dataclass(frozen=True)
class CodegenResult:
    """What :func:`generate` wrote: the folder, the file names and the generated functions."""

    folder: Path
    files: tuple[str, ...]
    functions: tuple[CFunction, ...]
    pd: CFunction | None
    mpc_qp: Any = None  # MpcQpResult of the sub-folder mpc_qp/, when asked for


def as_robot(problem: Robot | Geometry | str | Path) -> Robot:
    """A Robot from a Robot, a Geometry or a geometry file path (validated on the way)."""
    if isinstance(problem, Robot):
        return problem
    if isinstance(problem, Geometry):
        return Robot(problem)
    return Robot.from_file(problem)


def geometry_digest(g: Geometry) -> str:
    """SHA-256 (first 16 hex digits) of the geometry's numbers and name, not of its file."""
    data = {
        "name": g.name,
        "base": g.base.tolist(),
        "attach": g.attach.tolist(),
        "mass": g.mass,
        "inertia": g.inertia.tolist(),
        "com": g.com.tolist(),
        "gravity": g.gravity.tolist(),
        "actuator_inertia": g.actuator_inertia.tolist(),
        "actuator_damping": g.actuator_damping.tolist(),
        "tension_min": g.tension_min.tolist(),
        "tension_max": g.tension_max.tolist(),
        "home": g.home.tolist(),
    }
    text = json.dumps(data, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def generate(
    problem: Robot | Geometry | str | Path,
    folder: str | Path,
    *,
    pd: CFunction | None | bool = True,
    mpc_horizon: int | None = None,
    mpc_rate: float = 1000.0,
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

    Returns:
        A :class:`CodegenResult`.

    Raises:
        GeometryError: the geometry file is invalid. TopologyError: not 8 wires (the C tension
        solver handles redundancy 2). CodegenError: the folder cannot be written.
        InputError: a bad ``mpc_horizon`` or ``mpc_rate``.
    """
    robot = as_robot(problem)
    if mpc_horizon is not None:
        from .mpc_qp import check_horizon

        check_horizon(mpc_horizon, mpc_rate)
    if robot.n_wires != 8:
        raise TopologyError(
            f"C code generation needs 8 wires (redundancy 2, the exact polygon tension solver); "
            f"geometry '{robot.geometry.name}' has {robot.n_wires}"
        )
    if pd is True:
        from .pd import pd_function

        pd = pd_function(robot)
    pd = pd or None
    funcs = tuple(model_functions(robot))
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
        from .mpc_qp import generate_mpc_qp

        mpc = generate_mpc_qp(robot, out / "mpc_qp", mpc_horizon, rate=mpc_rate)
    return CodegenResult(out, tuple(sorted(texts)), funcs, pd, mpc)


# --------------------------------------------------------------------------- writing files
def template(name: str) -> str:
    """The text of a shipped C template (``wdpss_opt/data/codegen/<name>``)."""
    return resources.files("wdpss_opt").joinpath("data", "codegen", name).read_text()


def write_files(folder: Path, texts: dict[str, str]) -> Path:
    if folder.exists() and not folder.is_dir():
        raise CodegenError(f"{folder}: output folder is an existing file, not a folder")
    try:
        folder.mkdir(parents=True, exist_ok=True)
        for name in sorted(texts):  # names may hold sub-folders ("mpc_qp/src/x.c")
            path = folder / name
            path.parent.mkdir(parents=True, exist_ok=True)
            with open(path, "w", encoding="utf-8", newline="\n") as fh:
                fh.write(texts[name])
    except OSError as exc:
        raise CodegenError(
            f"{folder}: cannot write the generated files ({exc.strerror or exc})"
        ) from None
    return folder


def _casadi_sources(funcs: tuple[CFunction, ...]) -> dict[str, str]:
    """CasADi's C code of every function in one file pair wdpss_model.c / .h."""
    cg = ca.CodeGenerator("wdpss_model.c", {"with_header": True})
    for f in funcs:
        cg.add(f.function)
    with tempfile.TemporaryDirectory() as tmp:
        cg.generate(tmp + "/")
        return {name: (Path(tmp) / name).read_text() for name in ("wdpss_model.c", "wdpss_model.h")}


# --------------------------------------------------------------------------- C text helpers
def c_array(values) -> str:
    """C initialiser of doubles, exact (shortest round-trip repr), wrapped at 100 columns."""
    body = ", ".join(repr(float(v)) for v in np.asarray(values, float).ravel())
    if len(body) < 50:
        return "{" + body + "}"
    return (
        "{\n"
        + "\n".join(textwrap.wrap(body, 96, initial_indent="    ", subsequent_indent="    "))
        + "\n}"
    )


def _c_string(text: str) -> str:
    safe = "".join(c if 32 <= ord(c) < 127 else "?" for c in text)
    return safe.replace("\\", "\\\\").replace('"', '\\"')


def _comment_safe(text: str) -> str:
    return "".join(c if 32 <= ord(c) < 127 else "?" for c in text).replace("*/", "* /")


def _params(f: CFunction) -> str:
    ins = [f"const double {p.name}[{p.size}]" for p in f.inputs]
    outs = [f"double {p.name}[{p.size}]" for p in f.outputs]
    return ", ".join(ins + outs)


def _wrap(text: str, first: str, rest: str) -> list[str]:
    return textwrap.wrap(
        text, width=100, initial_indent=first, subsequent_indent=rest, break_on_hyphens=False
    )


def _port_lines(ports: tuple[Port, ...]) -> list[str]:
    out = []
    for p in ports:
        out += _wrap(f"{p.name:<7} [{p.shape_text}] ({p.unit}): {p.doc}", " *   ", " *" + 9 * " ")
    return out


def work_sizes(model_h: str) -> dict[str, dict[str, int]]:
    """``{c_name: {"SZ_ARG": .., "SZ_RES": .., "SZ_IW": .., "SZ_W": ..}}`` from wdpss_model.h."""
    sizes: dict[str, dict[str, int]] = {}
    for m in re.finditer(r"^#define (\w+)_(SZ_ARG|SZ_RES|SZ_IW|SZ_W) (\d+)$", model_h, re.M):
        sizes.setdefault(m.group(1), {})[m.group(2)] = int(m.group(3))
    return sizes


def function_doc(f: CFunction, simple_name: str, sizes: dict[str, int]) -> str:
    """Header block documenting one function: purpose, inputs, outputs, units, work sizes."""
    lines = _wrap(f.doc, f"/* {simple_name}: ", " * ") + [" * Inputs:"]
    lines += _port_lines(f.inputs)
    lines += [" * Outputs:"] + _port_lines(f.outputs)
    work = (
        f"Raw CasADi API {f.c_name}(arg, res, iw, w, mem), work vectors: sz_arg "
        f"{sizes['SZ_ARG']}, sz_res {sizes['SZ_RES']}, sz_iw {sizes['SZ_IW']}, sz_w "
        f"{sizes['SZ_W']}; the generated code keeps its {f.work_sizes()['sz_w']} "
        f"intermediate values in local variables on the stack "
        f"({f.function.n_instructions()} operations)."
    )
    lines += _wrap(work, " * ", " * ") + [" */"]
    return "\n".join(lines)


def _prototype(name: str, f: CFunction) -> str:
    params = _params(f).split(", ")
    head = f"int {name}("
    lines, cur = [], head
    for i, prm in enumerate(params):
        piece = prm + (", " if i < len(params) - 1 else ");")
        if len(cur) + len(piece.rstrip()) > 100 and cur.strip() != head.strip():
            lines.append(cur.rstrip())
            cur = " " * len(head)
        cur += piece
    lines.append(cur)
    return "\n".join(lines)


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
        api.append(_prototype(name, f) + "\n")
    pd_api = ""
    if pd is not None:
        from .pd import pd_header

        pd_api = pd_header(pd, sizes[pd.c_name])
    text = template("wdpss.h.in")
    repl = {
        "@@GEOMETRY_NAME@@": _comment_safe(g.name),
        "@@GEOMETRY_NAME_C@@": _c_string(g.name),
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


_WRAPPER_HEAD = """\
/* wdpss.c: simple API around the CasADi-generated model functions (generated; do not edit).
 * No function here allocates memory: work vectors are fixed-size locals. */
#include <math.h>
#include <stddef.h>

#include "wdpss.h"
#include "wdpss_model.h"

const double wdpss_tension_min[WDPSS_N_WIRES] = @@TMIN@@;
const double wdpss_tension_max[WDPSS_N_WIRES] = @@TMAX@@;
const double wdpss_home[6] = @@HOME@@;

static int finite_all(const double *x, int n)
{
    int i;
    for (i = 0; i < n; ++i) {
        if (!isfinite(x[i])) {
            return 0;
        }
    }
    return 1;
}

const char *wdpss_status_name(int status)
{
    switch (status) {
    case WDPSS_OK:
        return "ok";
    case WDPSS_INFEASIBLE:
        return "infeasible";
    case WDPSS_SINGULAR:
        return "singular";
    case WDPSS_BAD_INPUT:
        return "bad input";
    case WDPSS_EVAL_ERROR:
        return "evaluation error";
    default:
        return "unknown status";
    }
}
"""

_DISTRIBUTE = """
int wdpss_distribute(const double X[6], const double w_ext[6], double l[WDPSS_N_WIRES],
                     double t[WDPSS_N_WIRES], wdpss_qp_info *info)
{
    double l_local[WDPSS_N_WIRES], A[6 * WDPSS_N_WIRES], wg[6], b[6];
    int i, rc;
    if (info != NULL) {
        info->status = WDPSS_BAD_INPUT;
        info->wire = -1;
    }
    if (!finite_all(w_ext, 6)) {
        return WDPSS_BAD_INPUT;
    }
    rc = wdpss_lengths_and_structure(X, l != NULL ? l : l_local, A);
    if (rc == WDPSS_OK) {
        rc = wdpss_gravity_wrench(X, wg);
    }
    if (rc != WDPSS_OK) {
        if (info != NULL) {
            info->status = rc;
        }
        return rc;
    }
    for (i = 0; i < 6; ++i) {
        b[i] = -(wg[i] + w_ext[i]);
    }
    return wdpss_box_qp(A, b, wdpss_tension_min, wdpss_tension_max, NULL, NULL, t, info);
}
"""


def wrapper_source(f: CFunction, name: str) -> str:
    """C wrapper: stack work vectors, finite checks on inputs and outputs."""
    c = f.c_name
    lines = [
        _prototype(name, f)[:-1],
        "{",
        f"    const casadi_real *arg[{c}_SZ_ARG + 1];",
        f"    casadi_real *res[{c}_SZ_RES + 1];",
        f"    casadi_int iw[{c}_SZ_IW + 1];",
        f"    casadi_real w[{c}_SZ_W + 1];",
    ]
    lines += _condition(
        [f"!finite_all({p.name}, {p.size})" for p in f.inputs], "    if (", ") {"
    ) + ["        return WDPSS_BAD_INPUT;", "    }"]
    lines += [f"    arg[{i}] = {p.name};" for i, p in enumerate(f.inputs)]
    lines += [f"    res[{i}] = {p.name};" for i, p in enumerate(f.outputs)]
    lines += [
        f"    if ({c}(arg, res, iw, w, 0) != 0) {{",
        "        return WDPSS_EVAL_ERROR;",
        "    }",
    ]
    lines += _condition(
        [f"!finite_all({p.name}, {p.size})" for p in f.outputs],
        "    return (",
        ") ? WDPSS_EVAL_ERROR : WDPSS_OK;",
    ) + ["}", ""]
    return "\n".join(lines)


def _condition(terms: list[str], head: str, tail: str) -> list[str]:
    """``head term || term ... tail`` broken before ``||`` to stay within 100 columns."""
    lines, cur = [], head + terms[0]
    for term in terms[1:]:
        if len(cur) + len(term) + len(tail) + 4 > 100:
            lines.append(cur)
            cur = " " * 8 + "|| " + term
        else:
            cur += " || " + term
    return lines + [cur + tail]


def render_wrappers(robot: Robot, funcs: tuple[CFunction, ...], pd: CFunction | None) -> str:
    g = robot.geometry
    head = (
        _WRAPPER_HEAD.replace("@@TMIN@@", c_array(g.tension_min))
        .replace("@@TMAX@@", c_array(g.tension_max))
        .replace("@@HOME@@", c_array(g.home))
    )
    parts = [head] + [wrapper_source(f, "wdpss_" + f.key) for f in funcs] + [_DISTRIBUTE]
    if pd is not None:
        from .pd import pd_source

        parts.append(pd_source(pd))
    return "\n".join(parts)


def render_readme(robot: Robot, funcs: tuple[CFunction, ...], pd: CFunction | None) -> str:
    g = robot.geometry
    names = ["wdpss_" + f.key for f in funcs] + ["wdpss_box_qp", "wdpss_distribute"]
    if pd is not None:
        names.append("wdpss_pd_step")
    return "\n".join(
        [
            f'# C library of the rig "{_comment_safe(g.name)}"',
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
