"""Small pieces of C text the generators share: initialisers, comments, prototypes, wrappers.

Whole files and fixed blocks of C live in templates (``wdpss_opt/data/codegen/``); what is here
formats the parts that depend on the functions (their ports, sizes and names).
"""

from __future__ import annotations

import re
import textwrap

import numpy as np

from .functions import CFunction, Port

__all__ = [
    "c_array",
    "c_string",
    "comment_safe",
    "function_doc",
    "prototype",
    "work_sizes",
    "wrapper_source",
]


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


def c_string(text: str) -> str:
    """``text`` as the body of a C string literal (printable ASCII, escaped)."""
    safe = "".join(c if 32 <= ord(c) < 127 else "?" for c in text)
    return safe.replace("\\", "\\\\").replace('"', '\\"')


def comment_safe(text: str) -> str:
    """``text`` safe inside a C comment (printable ASCII, no ``*/``)."""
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


def prototype(name: str, f: CFunction) -> str:
    """``int name(const double in[..], ..., double out[..]);`` wrapped at 100 columns."""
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


def wrapper_source(f: CFunction, name: str) -> str:
    """C wrapper: stack work vectors, finite checks on inputs and outputs."""
    c = f.c_name
    lines = [
        prototype(name, f)[:-1],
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
