"""``wdpss-opt codegen <problem> -o <folder>``: write (and optionally build) the rig's C library."""

from __future__ import annotations

import argparse

from ..codegen import build, generate, pd_function
from ..codegen.common import CodegenError, as_robot
from ..codegen.pd import DEFAULT_KP, DEFAULT_KV


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("codegen", help="generate the C library (model, tension solver, PD step)")
    p.add_argument("problem", help="geometry TOML file, e.g. problems/wdpss8_paper.toml")
    p.add_argument("-o", "--output", required=True, help="output folder (created if needed)")
    p.add_argument(
        "--kp",
        type=float,
        nargs="+",
        metavar="K",
        default=list(DEFAULT_KP),
        help="PD stiffness: 1, 2 (translation N/m, rotation N m/rad) or 6 diagonal "
        "values, compiled in; default %(default)s",
    )
    p.add_argument(
        "--kv",
        type=float,
        nargs="+",
        metavar="K",
        default=list(DEFAULT_KV),
        help="PD damping: 1, 2 (N s/m, N m s/rad) or 6 diagonal values; default %(default)s",
    )
    p.add_argument("--no-pd", action="store_true", help="leave the PD step out")
    p.add_argument(
        "--mpc-horizon",
        type=int,
        metavar="H",
        default=None,
        help="also write the MPC's QP (horizon H) as OSQP's generated solver in OUTPUT/mpc_qp",
    )
    p.add_argument(
        "--mpc-rate",
        type=float,
        metavar="HZ",
        default=1000.0,
        help="control rate of that MPC (Hz); default %(default)s",
    )
    p.add_argument(
        "--mpc-step",
        metavar="TRACKING",
        default=None,
        help="also write the whole MPC step in C for a tracking problem with an [mpc] table "
        "(e.g. problems/track_paper.toml: its reference, rate and options; horizon from "
        "--mpc-horizon if given) in OUTPUT/mpc_step",
    )
    p.add_argument(
        "--aero",
        nargs="?",
        const="",
        default=None,
        metavar="FILE",
        help="also write wdpss_aero_wrench(X, Xd, V): the aerodynamic wrench of an aero file "
        "(default: the shipped F-15 data)",
    )
    p.add_argument("--build", action="store_true", help="also compile it (make, system cc)")
    p.add_argument("--quiet", action="store_true", help="print nothing on success")
    p.set_defaults(func=run)


def _aero(path: str | None):
    """The aero model ``--aero`` names: None (not asked), the shipped data ("") or a file."""
    if path is None:
        return None
    if path == "":
        return True
    from ..aero import AeroModel

    return AeroModel.from_file(path)


def _tracking(path: str | None, robot):
    """The tracking setup ``--mpc-step`` names (None: not asked), checked against the rig
    before anything is written."""
    if path is None:
        return None
    from ..codegen.common import geometry_digest
    from ..studies import load_tracking

    setup = load_tracking(path)
    if geometry_digest(setup.controller_model().geometry) != geometry_digest(robot.geometry):
        raise CodegenError(
            f"--mpc-step {path}: its controller model is not the rig of the problem file "
            "(geometry digests differ): give the tracking problem's geometry"
        )
    return setup


def run(args: argparse.Namespace) -> int:
    if not str(args.output).strip():
        raise CodegenError("-o/--output: an empty folder name (give a folder, e.g. build/wdpss8)")
    robot = as_robot(args.problem)
    tracking = _tracking(args.mpc_step, robot)
    pd = False if args.no_pd else pd_function(robot, args.kp, args.kv)
    result = generate(
        robot,
        args.output,
        pd=pd,
        mpc_horizon=args.mpc_horizon,
        mpc_rate=args.mpc_rate,
        aero=_aero(args.aero),
    )
    mpc = result.mpc_qp
    step = None
    if tracking is not None:
        from ..codegen.mpc_step import generate_mpc_step

        step = generate_mpc_step(tracking, result.folder / "mpc_step", args.mpc_horizon)
    if args.build:
        logs = [build(result.folder)] + ([build(mpc.folder)] if mpc is not None else [])
        logs += [build(step.folder)] if step is not None else []
        for log in logs:
            for line in log.warnings:
                print(line)
    if not args.quiet:
        print(f"wrote {len(result.files)} files to {result.folder}: {', '.join(result.files)}")
        names = ["wdpss_" + f.key for f in result.functions] + ["wdpss_distribute"]
        if result.pd is not None:
            names.append("wdpss_pd_step")
        print("functions: " + ", ".join(names))
        if mpc is not None:
            print(
                f"MPC QP (horizon {mpc.horizon}: {mpc.n} variables, {mpc.m} rows): "
                f"{len(mpc.files)} files in {mpc.folder}"
            )
        if step is not None:
            print(
                f"MPC step (horizon {step.horizon}, {step.n_grid} reference points): "
                f"{len(step.files)} files in {step.folder}"
            )
        if args.build:
            print(f"built {result.folder / 'example'} and {result.folder / 'libwdpss.a'}")
            if mpc is not None:
                print(f"built {mpc.driver} and {mpc.folder / 'libmpcqp.a'}")
            if step is not None:
                print(f"built {step.driver} and {step.folder / 'libmpcstep.a'}")
    return 0
