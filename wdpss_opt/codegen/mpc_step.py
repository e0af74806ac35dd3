"""The whole MPC step in C: measured pose, rate and load in, winch forces out.

What is generated. :class:`wdpss_opt.control.mpc.MPC` does per control period (``MPC._step``):
the grid index ``j = min(round(t / dt), K - H - 1)``, the deviation ``dx_0`` from the reference
(angles wrapped), the forward dynamics and tensions at the measured state under ``u_ref,j``
(exact first stage), every ``lin_every`` periods (or after a jump back) the Jacobians of the
window and the constraint matrix values on OSQP's fixed pattern, the bounds (reference defects,
exact first stage, tension rows), OSQP's update, warm start (previous solution shifted) and
solve, then the exact tension check of ``du_0`` and, where it fails, the projection onto the
tension limits; when OSQP does not solve the QP, its last iterate (or the LQR law) projected.
:func:`write_mpc_step` writes all of it as C over one static workspace:

* ``mpc_step_model.c/.h``: CasADi's code of the MPC's own Functions (``_functions(robot,
  attitude)``: ``lin``, ``eval``, ``tu``, ``error``, ``defect``) as ``wdpss_mpc_<name>``, so
  either attitude chart (``euler``, ``so3``) plugs in;
* ``osqp/``: OSQP's generated solver of the MPC's QP, by the functions of
  :mod:`wdpss_opt.codegen.mpc_qp` (same settings, same workspace as ``mpc_qp/``); or, for an
  MPC with ``qp="riccati"``, ``mpc_lqp.c/.h`` instead (hand-written, static memory: the
  Riccati recursion + primal-dual active set of :mod:`wdpss_opt.control.lqp`, same working-set
  rule, order and cap; no OSQP code is generated or linked);
* ``mpc_step.c/.h``: the step (template ``mpc_step.c``), ``mpc_step_config.h`` /
  ``mpc_step_data.c``: sizes and the MPC's constants (dt, tightened limits, LQR gain, the COO
  to CSC permutation of A's values);
* ``reference.bin``: the reference table the MPC holds after ``reset``, one row per grid point
  ``k`` (time ``k dt``): ``X_ref``, ``Xd_ref``, ``u_ref``, ``w_ref`` (:func:`reference_table`).
  The C holds a pointer to the table (``mpc_step_init``) and evaluates the CasADi functions on
  its rows as it needs them, with small caches keyed by the grid index (one evaluation of the
  reference per period, one Jacobian per ``lin_every`` periods): the same numbers Python
  computes for the whole run at reset;
* ``mpc_step_driver.c``: records ``t, X, Xd, w`` on standard input, ``rc, qp_status,
  iterations, refreshed, bad_field, grid_index, step_ns, tau`` on standard output, flushed per
  record, so the simulator can close the loop through a pipe.

Running it. :class:`CMpcController` is a controller (the :class:`~wdpss_opt.control.base.
Controller` protocol) whose step goes through the driver's pipe: ``simulate(plant,
CMpcController(result), reference)`` runs the closed loop against the Python plant.
:func:`simulate_mpc_step` runs a tracking problem's closed loop so;
:func:`run_mpc_step` runs a batch of records in one go (replays, benchmarks).
"""

from __future__ import annotations

import math
import subprocess
import tempfile
import weakref
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from ..control import lqp
from ..control.base import Controller
from ..control.mpc import MPC, _functions
from ..errors import InputError
from ..signals import ControllerStatus
from .build import build
from .common import CodegenError, geometry_digest, template, write_files
from .ctext import c_array, comment_safe
from .functions import dense_copy
from .mpc_qp import _osqp_sources, _render_makefile, check_horizon

__all__ = [
    "CMpcController",
    "MpcStepResult",
    "StepRun",
    "generate_mpc_step",
    "reference_table",
    "run_mpc_step",
    "simulate_mpc_step",
    "write_mpc_step",
]

RECORD_IN = 19  # t, X[6], Xd[6], w[6]
OUT_HEADER = 7  # rc, qp_status, iterations, refreshed, bad_field, grid_index, step_ns
FIELDS = {1: "t", 2: "X", 3: "Xd", 4: "w"}
RC_STATUS = {
    0: ControllerStatus.OK,
    1: ControllerStatus.QP_NOT_SOLVED,
    2: ControllerStatus.PROJECTION_FAILED,
}
BAD_INPUT, EVAL_ERROR = -1, -2
_FUNCS = tuple((k, "wdpss_mpc_" + k) for k in ("lin", "eval", "tu", "error", "defect"))


# ------------------------------------------------------------------------------ what the MPC holds
def reference_table(mpc: MPC) -> np.ndarray:
    """The reference table of a reset MPC, (K, 12 + n + 6): per grid point ``k`` (time
    ``k dt``) ``X_ref``, ``Xd_ref``, ``u_ref`` (the MPC's reference actuation) and ``w_ref``,
    the load the MPC believes in at the reference, evaluated as ``MPC._linearise`` does."""
    if getattr(mpc, "model", None) is None or getattr(mpc, "_Xr", None) is None:
        raise CodegenError("mpc_step: the MPC holds no reference (reset it first)")
    Xr, Xdr, U = mpc._Xr, mpc._Xdr, mpc._U
    tk = np.arange(Xr.shape[0]) * mpc.dt
    W = np.array([mpc._load(float(t), x, xd) for t, x, xd in zip(tk, Xr, Xdr, strict=True)])
    return np.ascontiguousarray(np.hstack([Xr, Xdr, U, W]), dtype=np.float64)


def _step_functions(mpc: MPC) -> list[ca.Function]:
    """The MPC's own Functions (its attitude chart's ``lin``, ``eval``, ``tu``, ``error``,
    ``defect``) under C names ``wdpss_mpc_<key>``."""
    fns = getattr(mpc, "_fns", None) or _functions(mpc.model, getattr(mpc, "attitude", "euler"))
    missing = [key for key, _ in _FUNCS if key not in fns]
    if missing:
        raise CodegenError(f"mpc_step: the MPC's functions lack {missing}")
    return [dense_copy(fns[key], name) for key, name in _FUNCS]


# ------------------------------------------------------------------------------ generation
@dataclass(frozen=True)
class MpcStepResult:
    """What :func:`write_mpc_step` wrote: folder, file names, sizes, the MPC's period."""

    folder: Path
    files: tuple[str, ...]
    horizon: int
    n_wires: int
    n: int
    m: int
    n_grid: int
    dt: float
    digest: str
    settings: dict[str, Any]

    @property
    def driver(self) -> Path:
        return self.folder / "mpc_step_driver"

    @property
    def table(self) -> Path:
        return self.folder / "reference.bin"

    @property
    def record_out(self) -> int:
        return OUT_HEADER + self.n_wires


def _int_array(values: np.ndarray) -> str:
    body = ", ".join(str(int(v)) for v in np.asarray(values).ravel())
    lines, cur = [], "   "
    for piece in body.split(" "):
        if len(cur) + len(piece) + 1 > 100:
            lines.append(cur)
            cur = "   "
        cur += " " + piece
    return "{\n" + "\n".join(lines + [cur]) + "\n}"


def lqp_defines() -> list[str]:
    """The ``MPC_LQP_*`` constants mpc_lqp.c needs, from :mod:`wdpss_opt.control.lqp` (their
    one home): Tu's condition-number cap, the KKT tolerance, the cycle check's history and
    the primal-dual passes before single pivots."""
    return [
        f"#define MPC_LQP_TU_COND_MAX {float(lqp.TU_COND_MAX)!r}  /* 1-norm cond(Tu) cap */",
        f"#define MPC_LQP_KKT_TOL {float(lqp.KKT_TOL)!r}  /* relative KKT tolerance */",
        f"#define MPC_LQP_HISTORY {int(lqp.HISTORY)}  /* working sets for the cycle check */",
        f"#define MPC_LQP_PDAS_PASSES {int(lqp.PDAS_PASSES)}  /* then single pivots */",
    ]


def _config_header(mpc: MPC, qp, n_grid: int, settings: dict[str, Any]) -> str:
    g = mpc.model.geometry
    n = qp.n_wires
    keys = ", ".join(f"{k} {settings[k]!r}" for k in sorted(settings) if k != "verbose")
    return "\n".join(
        [
            "/* mpc_step_config.h: sizes and constants of the MPC this step was generated from",
            f" * (wdpss_opt.codegen.mpc_step; rig '{comment_safe(g.name)}', digest "
            f"{geometry_digest(g)}). OSQP settings: {comment_safe(keys)}. */",
            "#ifndef MPC_STEP_CONFIG_H",
            "#define MPC_STEP_CONFIG_H",
            "",
            f"#define MPC_STEP_N_WIRES {n}",
            f"#define MPC_STEP_HORIZON {qp.horizon}",
            f"#define MPC_STEP_N {qp.n}          /* QP variables */",
            f"#define MPC_STEP_M {qp.m}          /* QP rows */",
            f"#define MPC_STEP_NNZ_A {qp.A.nnz}",
            f"#define MPC_STEP_DU0 {qp.du0}        /* index of du_0 in z */",
            f"#define MPC_STEP_LIN_EVERY {mpc.lin_every}",
            f"#define MPC_STEP_QP_RICCATI {int(_riccati(mpc))}  /* 1: mpc_lqp.c, 0: OSQP */",
            f"#define MPC_STEP_MAX_ITER {int(mpc.max_iter)}  /* the MPC's iteration cap */",
            f"#define MPC_STEP_N_GRID {n_grid}    /* rows of the reference table */",
            f"#define MPC_STEP_REF_COLS {12 + n + 6}  /* X_ref, Xd_ref, u_ref, w_ref */",
            f"#define MPC_STEP_RECORD_IN {RECORD_IN}",
            f"#define MPC_STEP_OUT_HEADER {OUT_HEADER}",
            f"#define MPC_STEP_RECORD_OUT ({OUT_HEADER} + MPC_STEP_N_WIRES)",
            *lqp_defines(),
            "",
            "extern const double mpc_step_dt;                     /* control period, s */",
            "extern const double mpc_step_lo[MPC_STEP_N_WIRES];   /* t_min + margin, N */",
            "extern const double mpc_step_hi[MPC_STEP_N_WIRES];   /* t_max - margin, N */",
            "extern const double mpc_step_K_lqr[MPC_STEP_N_WIRES * 12]; /* row-major n x 12 */",
            "extern const int mpc_step_perm[MPC_STEP_NNZ_A];      /* Ax[p] = coo[perm[p]] */",
            "extern const double mpc_step_qdiag[12];              /* state weights */",
            "extern const double mpc_step_r;                      /* input weight, 1/N^2 */",
            "extern const double mpc_step_P_term[144];            /* terminal cost, 12 x 12 */",
            "",
            "#endif",
            "",
        ]
    )


def _data_source(mpc: MPC, qp) -> str:
    return "\n".join(
        [
            "/* mpc_step_data.c: constants of the MPC (wdpss_opt.codegen.mpc_step). */",
            '#include "mpc_step_config.h"',
            "",
            f"const double mpc_step_dt = {float(mpc.dt)!r};",
            f"const double mpc_step_lo[MPC_STEP_N_WIRES] = {c_array(mpc._lo)};",
            f"const double mpc_step_hi[MPC_STEP_N_WIRES] = {c_array(mpc._hi)};",
            f"const double mpc_step_K_lqr[MPC_STEP_N_WIRES * 12] = {c_array(mpc._K_lqr)};",
            f"const int mpc_step_perm[MPC_STEP_NNZ_A] = {_int_array(qp.perm)};",
            f"const double mpc_step_qdiag[12] = {c_array(mpc.qdiag)};",
            f"const double mpc_step_r = {float(mpc.r)!r};",
            f"const double mpc_step_P_term[144] = {c_array(mpc._P_term)};",
            "",
        ]
    )


def _model_sources(funcs: list[ca.Function]) -> dict[str, str]:
    """CasADi's C of the step's Functions: ``mpc_step_lin.c/.h`` (the Jacobians, one large
    function, its own file so that it can be compiled with its own flags, LIN_CFLAGS) and
    ``mpc_step_model.c/.h`` (the others)."""
    texts: dict[str, str] = {}
    lin = [f for f in funcs if f.name() == "wdpss_mpc_lin"]
    rest = [f for f in funcs if f.name() != "wdpss_mpc_lin"]
    for stem, group in (("mpc_step_lin", lin), ("mpc_step_model", rest)):
        cg = ca.CodeGenerator(stem + ".c", {"with_header": True})
        for f in group:
            cg.add(f)
        with tempfile.TemporaryDirectory() as tmp:
            cg.generate(tmp + "/")
            for name in (stem + ".c", stem + ".h"):
                texts[name] = (Path(tmp) / name).read_text()
    return texts


def write_mpc_step(
    mpc: MPC, folder: str | Path, *, settings: dict[str, Any] | None = None
) -> MpcStepResult:
    """Generate the whole step of a reset MPC into ``folder`` (see the module docstring).

    The generated step replays that MPC: its reference (``reference.bin``), its period, its
    QP (the OSQP workspace starts as its solver did at ``reset``). ``settings`` override OSQP
    settings baked into the workspace. Same MPC: byte-identical files.

    Raises:
        CodegenError: the MPC has not been reset, generation failed, or the folder cannot be
        written.
    """
    if getattr(mpc, "model", None) is None:
        raise CodegenError("write_mpc_step: the MPC holds no QP (reset it first)")
    qp = mpc.qp_data()
    if qp.horizon is None or qp.perm is None:
        raise CodegenError("write_mpc_step: the QP data is not an MPC's (no horizon)")
    table = reference_table(mpc)
    if table.shape[0] < qp.horizon + 2:
        raise CodegenError(f"write_mpc_step: a reference of {table.shape[0]} grid points")
    riccati = _riccati(mpc)
    if riccati and settings:
        raise CodegenError("write_mpc_step: OSQP settings given for an MPC with qp='riccati'")
    opts = {**qp.settings, **(settings or {}), "verbose": False}
    texts = {}
    if not riccati:
        texts = {"osqp/" + name: text for name, text in _osqp_sources(qp, opts).items()}
    texts.update(_model_sources(_step_functions(mpc)))
    texts["mpc_step_config.h"] = _config_header(mpc, qp, table.shape[0], opts)
    texts["mpc_step_data.c"] = _data_source(mpc, qp)
    names = ["mpc_step.c", "mpc_step.h", "mpc_linalg.h", "mpc_step_driver.c", "mpc_driver.h"]
    names.append("malloc_count.h")
    for name in names + (["mpc_lqp.c", "mpc_lqp.h"] if riccati else []):
        texts[name] = template(name)
    texts["Makefile"] = (
        _render_makefile(sorted(texts), "mpc_step.Makefile.in")
        .replace("@@LQP_OBJS@@", "mpc_lqp.o" if riccati else "")
        .replace("@@LQP_HEADERS@@", "mpc_lqp.h" if riccati else "")
    )
    texts["README.md"] = _readme(qp, mpc, table.shape[0])
    out = write_files(Path(folder), texts)
    try:
        (out / "reference.bin").write_bytes(table.tobytes())
    except OSError as exc:
        raise CodegenError(f"{out}: cannot write reference.bin ({exc.strerror or exc})") from None
    return MpcStepResult(
        out,
        tuple(sorted([*texts, "reference.bin"])),
        qp.horizon,
        qp.n_wires,
        qp.n,
        qp.m,
        table.shape[0],
        float(mpc.dt),
        geometry_digest(mpc.model.geometry),
        opts,
    )


def _riccati(mpc: MPC) -> bool:
    """True when the MPC solves its QP by the Riccati + active-set method (``qp="riccati"``)."""
    return getattr(mpc, "qp", "osqp") == "riccati"


def _readme(qp, mpc: MPC, n_grid: int) -> str:
    g = mpc.model.geometry
    return "\n".join(
        [
            f"# The whole MPC step in C (horizon {qp.horizon}, {1 / mpc.dt:g} Hz)",
            "",
            f"Generated by `wdpss_opt.codegen.mpc_step` for the rig `{geometry_digest(g)}`; "
            "regenerate rather than edit.",
            "",
            "- `mpc_step.h`: the API (`mpc_step_init`, `mpc_step`), codes, the table layout.",
            "- `mpc_linalg.h`: the inverse and Cholesky solve the step and the QP solver share.",
            "- `mpc_step.c`: the step; `mpc_step_model.c`: CasADi's linearisation code; "
            + (
                "`mpc_lqp.c`: the exact Riccati + active-set QP solver (static memory)."
                if _riccati(mpc)
                else "`osqp/`: OSQP's generated solver (static workspace)."
            ),
            f"- `reference.bin`: the reference table ({n_grid} x {12 + qp.n_wires + 6} doubles).",
            "- `mpc_step_driver.c`: records `t, X, Xd, w` in, `rc, ..., tau` out (a pipe); "
            "`mpc_driver.h` what it shares with the QP's driver.",
            "",
            "Build with `make` (C99, libm). Nothing allocates memory at run time.",
            "",
        ]
    )


def generate_mpc_step(
    tracking: Any,
    folder: str | Path,
    horizon: int | None = None,
    *,
    settings: dict[str, Any] | None = None,
) -> MpcStepResult:
    """The whole MPC step for a tracking problem (a file, e.g. ``problems/track_paper.toml``,
    or a loaded :class:`~wdpss_opt.studies.tracking.TrackingSetup`): its
    ``[mpc]`` options (``horizon`` overriding the file's), reset on the controller's model,
    reference, rate and load as :func:`wdpss_opt.studies.tracking.run` does, then written by
    :func:`write_mpc_step`.

    Raises:
        ScenarioError: a bad tracking file. InputError: a bad horizon. CodegenError: as
        :func:`write_mpc_step`.
    """
    from ..studies import load_tracking

    setup = tracking if hasattr(tracking, "reference") else load_tracking(tracking)
    opts = dict(setup.options.get("mpc", {}))
    if horizon is not None:
        opts["horizon"] = horizon
    check_horizon(int(opts.get("horizon", 20)) if horizon is None else horizon, setup.rate)
    mpc = MPC(**opts)
    mpc.reset(setup.controller_model(), setup.reference, 1.0 / setup.rate, setup.loads()[1])
    return write_mpc_step(mpc, folder, settings=settings)


# ------------------------------------------------------------------------------ running
@dataclass(frozen=True)
class StepRun:
    """The driver's answers, one row per record."""

    rc: np.ndarray
    qp_status: np.ndarray
    iterations: np.ndarray
    refreshed: np.ndarray
    bad_field: np.ndarray
    grid_index: np.ndarray
    step_ns: np.ndarray
    tau: np.ndarray
    stderr: str


def _driver_cmd(res: MpcStepResult, eps: float | None, max_iter: int | None) -> list[str]:
    cmd = [str(res.driver)]
    if eps is not None:
        cmd += ["-e", repr(float(eps))]
    if max_iter is not None:
        cmd += ["-n", str(int(max_iter))]
    return cmd + [str(res.table)]


def _records(t: Any, X: Any, Xd: Any, w: Any = None) -> np.ndarray:
    t = np.atleast_1d(np.asarray(t, dtype=float))
    K = t.shape[0]
    cols = {"t": t.reshape(K, 1)}
    for name, v in (("X", X), ("Xd", Xd), ("w", np.zeros((K, 6)) if w is None else w)):
        a = np.asarray(v, dtype=float).reshape(-1, 6) if np.size(v) % 6 == 0 else None
        if a is None or a.shape[0] != K:
            raise InputError(f"mpc_step: {name} must have shape ({K}, 6), got {np.shape(v)}")
        cols[name] = a
    return np.ascontiguousarray(np.hstack([cols[k] for k in ("t", "X", "Xd", "w")]))


def _parse(out: np.ndarray, stderr: str) -> StepRun:
    cols = [out[:, k].copy() for k in range(OUT_HEADER)]
    return StepRun(*(c.astype(int) for c in cols[:6]), cols[6], out[:, OUT_HEADER:].copy(), stderr)


def _raise_bad(run: StepRun, records: np.ndarray) -> None:
    bad = np.nonzero(run.rc < 0)[0]
    if bad.size == 0:
        return
    k = int(bad[0])
    if run.rc[k] == BAD_INPUT:
        field = FIELDS.get(int(run.bad_field[k]), "?")
        sl = {"t": slice(0, 1), "X": slice(1, 7), "Xd": slice(7, 13), "w": slice(13, 19)}[field]
        raise InputError(
            f"mpc_step: record {k}: {field} = {records[k, sl].tolist()} refused (not finite, "
            "or a negative time)"
        )
    raise CodegenError(f"mpc_step: record {k}: the step failed (code {int(run.rc[k])})")


def run_mpc_step(
    res: MpcStepResult,
    t: Any,
    X: Any,
    Xd: Any,
    w: Any = None,
    *,
    eps: float | None = None,
    max_iter: int | None = None,
    check: bool = True,
) -> StepRun:
    """Run the built driver on a batch of records, one process (a fresh controller):
    ``t`` (K,), ``X``, ``Xd``, ``w`` (K, 6; ``w`` default zeros). ``eps`` / ``max_iter``
    override OSQP's settings. With ``check``, a record the C refuses raises InputError naming
    the field (and a failed evaluation CodegenError)."""
    if not res.driver.is_file():
        raise CodegenError(f"{res.driver}: not built (build(result.folder) first)")
    data = _records(t, X, Xd, w)
    proc = subprocess.run(
        _driver_cmd(res, eps, max_iter), input=data.tobytes(), capture_output=True, check=False
    )
    err = proc.stderr.decode(errors="replace")
    if proc.returncode != 0:
        raise CodegenError(f"{res.driver} failed (exit {proc.returncode}): {err.strip()}")
    out = np.frombuffer(proc.stdout, dtype=np.float64).reshape(data.shape[0], res.record_out)
    run = _parse(out, err)
    if check:
        _raise_bad(run, data)
    return run


class CMpcController(Controller):
    """The generated MPC step as a controller: each ``step`` goes through the driver's pipe.

    ``simulate(plant, CMpcController(result), reference, ...)`` runs the closed loop against
    the Python plant. ``reset`` (called by ``simulate``) checks that the model, the period and
    the reference's length are those the step was generated for and starts a fresh driver
    process (a fresh controller: the OSQP workspace as generated); ``close()`` ends it (also
    when the object is collected). The load the controller believes in is evaluated here, at
    the measured state, and sent with the measurement. ``step_ns`` lists the C step's own
    times. Not for sharing between threads.
    """

    name = "mpc-c"

    def __init__(
        self, result: MpcStepResult, *, eps: float | None = None, max_iter: int | None = None
    ) -> None:
        super().__init__()
        if not result.driver.is_file():
            raise CodegenError(f"{result.driver}: not built (build(result.folder) first)")
        self.result, self.eps, self.max_iter = result, eps, max_iter
        self._proc: subprocess.Popen | None = None
        self._finalizer: Callable[[], Any] | None = None
        self.step_ns: list[float] = []
        self.iterations = 0

    def _setup(self) -> None:
        res = self.result
        if geometry_digest(self.model.geometry) != res.digest:
            raise InputError(f"{self.name}.reset: the model is not the rig the step was made for")
        if not math.isclose(self.dt, res.dt, rel_tol=0, abs_tol=1e-15):
            raise InputError(f"{self.name}.reset: dt {self.dt} s, the step was made for {res.dt}")
        K = int(np.ceil(self.reference.duration / self.dt)) + res.horizon + 2
        if K != res.n_grid:
            raise InputError(
                f"{self.name}.reset: a reference of {K} grid points; the step holds {res.n_grid}"
            )
        self.close()
        self._proc = subprocess.Popen(
            _driver_cmd(res, self.eps, self.max_iter),
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
        )
        self._finalizer = weakref.finalize(self, _end, self._proc)
        self.step_ns = []

    def _step(self, t: float, X: np.ndarray, Xd: np.ndarray) -> np.ndarray:
        proc = self._proc
        if proc is None or proc.poll() is not None:
            raise CodegenError(f"{self.name}: the driver is not running (reset first)")
        rec = np.r_[t, X, Xd, self._load(t, X, Xd)].astype(np.float64)
        proc.stdin.write(rec.tobytes())
        proc.stdin.flush()
        size = 8 * self.result.record_out
        raw = proc.stdout.read(size)
        if len(raw) != size:
            raise CodegenError(f"{self.name}: the driver stopped: {proc.stderr.read().decode()}")
        out = np.frombuffer(raw, dtype=np.float64).reshape(1, -1)
        run = _parse(out, "")
        _raise_bad(run, rec.reshape(1, -1))
        self.iterations = int(run.iterations[0])
        self.step_ns.append(float(run.step_ns[0]))
        self._x_ref = None
        status = RC_STATUS[int(run.rc[0])]
        self.set_status(status, "" if status is ControllerStatus.OK else f"mpc-c: {status.value}")
        return run.tau[0].copy()

    def close(self) -> None:
        """End the driver process (if running)."""
        if self._finalizer is not None:
            self._finalizer()
        self._proc = self._finalizer = None


def simulate_mpc_step(
    result: MpcStepResult,
    tracking: Any,
    duration: float | None = None,
    *,
    eps: float | None = None,
    max_iter: int | None = None,
    **overrides: Any,
):
    """The closed loop of a tracking problem (a file or a loaded setup) with the generated
    step as its controller, against the Python plant (:func:`wdpss_opt.sim.simulate` with the
    setup's plant, rate, substeps, controller model, sensor and loads, as
    :func:`wdpss_opt.studies.tracking.run` sets them; ``overrides`` go to ``simulate``, e.g.
    ``X0=``). Every period is one record through the driver's pipe. Returns the
    :class:`~wdpss_opt.sim.result.SimResult`; the driver process is ended afterwards."""
    from ..sim import simulate
    from ..studies import load_tracking

    setup = tracking if hasattr(tracking, "reference") else load_tracking(tracking)
    plant_load, ctrl_load = setup.loads()
    kw = {
        "rate": setup.rate,
        "substeps": setup.substeps,
        "controller_model": setup.controller_model(),
        "sensor": setup.sensor,
        "load": plant_load,
        "controller_load": ctrl_load,
        **overrides,
    }
    ctrl = CMpcController(result, eps=eps, max_iter=max_iter)
    try:
        return simulate(setup.plant, ctrl, setup.reference, duration, **kw)
    finally:
        ctrl.close()


def _end(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        try:
            proc.stdin.close()
            proc.wait(timeout=5)
        except (OSError, subprocess.TimeoutExpired):
            proc.kill()
            proc.wait()
    for fh in (proc.stdout, proc.stderr):
        if fh is not None:
            fh.close()


def build_mpc_step(res: MpcStepResult, cflags: str | None = None) -> None:
    """Build the generated folder (``make``; default flags of :func:`build`)."""
    if cflags is None:
        build(res.folder, ("all",))
    else:
        build(res.folder, ("all",), cflags=cflags)
