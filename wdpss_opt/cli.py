"""Command-line entry point ``wdpss-opt``.

Each sub-command lives in its own module under :mod:`wdpss_opt.commands` and provides
``register(subparsers)``, which adds its parser and sets ``func`` to a callable taking the parsed
arguments and returning an exit code. Errors raised on purpose (:class:`WdpssError`) are printed
as one line ``error: ...`` with exit code 2, never as a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import sys

from .errors import WdpssError

_COMMANDS = ("info", "view", "modes", "workspace", "plan", "track", "identify", "codegen", "bench")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="wdpss-opt",
        description="Model, plan and control wire-driven parallel support systems (WDPSS).",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in _COMMANDS:
        module = f"wdpss_opt.commands.{name}"
        if importlib.util.find_spec(module) is not None:
            importlib.import_module(module).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except WdpssError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
