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


def _named_command(argv: list[str] | None) -> str | None:
    """The sub-command ``argv`` names first (None: none, an option first, or not a command)."""
    if argv and argv[0] in _COMMANDS:
        return argv[0]
    return None


def build_parser(argv: list[str] | None = None) -> argparse.ArgumentParser:
    """The parser; with ``argv`` naming a sub-command, only that command's module is imported
    and registered (each module imports what its command needs: the solvers, the controllers,
    the code generator; importing all of them costs about a second on every call). Without
    one (``--help``, a typo) every command is registered, so the listing and the error name
    them all."""
    parser = argparse.ArgumentParser(
        prog="wdpss-opt",
        description="Model, plan and control wire-driven parallel support systems (WDPSS).",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    named = _named_command(argv)
    for name in _COMMANDS if named is None else (named,):
        module = f"wdpss_opt.commands.{name}"
        if importlib.util.find_spec(module) is not None:
            importlib.import_module(module).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(argv)
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except WdpssError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
