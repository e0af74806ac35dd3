"""What every part of code generation shares: its error, the template reader, the file writer,
the geometry digest and the problem-to-Robot conversion. It imports nothing else from codegen."""

from __future__ import annotations

import hashlib
import json
from importlib import resources
from pathlib import Path

from ..errors import WdpssError
from ..geometry import Geometry
from ..model import Robot

__all__ = ["CodegenError", "as_robot", "geometry_digest", "template", "write_files"]


class CodegenError(WdpssError):
    """Code generation or its build failed (unwritable folder, compiler error, ...)."""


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


def template(name: str) -> str:
    """The text of a shipped C template (``wdpss_opt/data/codegen/<name>``)."""
    return resources.files("wdpss_opt").joinpath("data", "codegen", name).read_text()


def write_files(folder: Path, texts: dict[str, str]) -> Path:
    """Write ``texts`` (relative name -> text, names may hold sub-folders) into ``folder``."""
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
