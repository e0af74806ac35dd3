"""Validating readers for the project's TOML files (geometry, scenario, aero data, tracking).

Every check raises the file's error class (a :class:`~wdpss_opt.errors.FileFieldError`) with
the file, the dotted field name and the reason, so a typo or a bad number is never ignored.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Iterable
from pathlib import Path
from typing import Any, NoReturn

import numpy as np

from .errors import FileFieldError


def frozen(a: Any) -> np.ndarray:
    """A read-only float copy of ``a``."""
    out = np.array(a, dtype=float)
    out.setflags(write=False)
    return out


def read_toml(path: str | Path, error: type[FileFieldError] = FileFieldError) -> dict:
    """Parse a TOML file; unreadable or invalid files raise ``error(path, "<file>", reason)``."""
    path = Path(path)
    if path.is_dir():
        raise error(path, "<file>", "is a folder, not a file")
    try:
        text = path.read_bytes().decode("utf-8")
    except OSError as exc:
        raise error(path, "<file>", f"cannot be read ({exc.strerror})") from None
    except UnicodeDecodeError:
        raise error(path, "<file>", "not UTF-8 text") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(path, "<file>", f"is not valid TOML ({exc})") from None


class Fields:
    """Checks on the values of one parsed file, raising ``error(source, field, reason)``."""

    def __init__(self, source: str | Path, error: type[FileFieldError] = FileFieldError):
        self.source = str(source)
        self.error = error

    def fail(self, field: str, reason: str) -> NoReturn:
        raise self.error(self.source, field, reason)

    @staticmethod
    def join(where: str, key: str) -> str:
        return f"{where}.{key}" if where else key

    def keys(
        self, where: str, table: Any, allowed: Iterable[str], required: Iterable[str] = ()
    ) -> dict:
        """``table`` must be a table with only ``allowed`` keys and every ``required`` one."""
        allowed, required = set(allowed), set(required)
        if not isinstance(table, dict):
            self.fail(where or "<top level>", "must be a table")
        unknown = sorted(set(table) - allowed)
        if unknown:
            self.fail(
                self.join(where, unknown[0]), f"unknown key (allowed: {', '.join(sorted(allowed))})"
            )
        missing = sorted(required - set(table))
        if missing:
            self.fail(self.join(where, missing[0]), "missing key")
        return table

    def number(
        self,
        field: str,
        value: Any,
        lo: float | None = None,
        hi: float | None = None,
        strict_lo: bool = False,
    ) -> float:
        """A finite number, optionally ``>= lo`` (``> lo`` if ``strict_lo``) and ``<= hi``."""
        if isinstance(value, bool) or not isinstance(value, int | float):
            self.fail(field, f"must be a number, got {value!r}")
        v = float(value)
        if not math.isfinite(v):
            self.fail(field, f"must be finite, got {value!r}")
        if lo is not None and (v < lo or (strict_lo and v == lo)):
            self.fail(field, f"must be {'>' if strict_lo else '>='} {lo:g}, got {v:g}")
        if hi is not None and v > hi:
            self.fail(field, f"must be <= {hi:g}, got {v:g}")
        return v

    def integer(self, field: str, value: Any, lo: int | None = None) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            self.fail(field, f"must be an integer, got {value!r}")
        if lo is not None and value < lo:
            self.fail(field, f"must be >= {lo}, got {value}")
        return int(value)

    def vector(self, field: str, value: Any, n: int | None = None) -> np.ndarray:
        """A list of finite numbers (of length ``n`` if given)."""
        if isinstance(value, bool) or not isinstance(value, list | tuple):
            self.fail(field, f"must be a list of {n or ''} numbers".replace("  ", " "))
        if n is not None and len(value) != n:
            self.fail(field, f"must have {n} entries, has {len(value)}")
        out = []
        for v in value:
            if isinstance(v, bool) or not isinstance(v, int | float):
                self.fail(field, f"entry {v!r} is not a number")
            if not math.isfinite(v):
                self.fail(field, f"entry {v!r} is not finite")
            out.append(float(v))
        return np.array(out)

    def per_item(self, field: str, value: Any, n: int) -> np.ndarray:
        """A scalar applied to all ``n`` items, or a list of ``n`` values."""
        if isinstance(value, list | tuple):
            return self.vector(field, value, n)
        return np.full(n, self.number(field, value))

    def choice(self, field: str, value: Any, options: Iterable[str]) -> str:
        options = tuple(options)
        if value not in options:
            self.fail(field, f"must be one of {', '.join(options)}, got {value!r}")
        return value

    def string(self, field: str, value: Any) -> str:
        if not isinstance(value, str):
            self.fail(field, f"must be a string, got {value!r}")
        return value

    def flag(self, field: str, value: Any, default: bool = False) -> bool:
        if value is None:
            return default
        if not isinstance(value, bool):
            self.fail(field, f"must be true or false, got {value!r}")
        return value
