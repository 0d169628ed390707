"""Checks of the ``youbot`` commands' arguments, shared by ``run``, ``check``, ``eval`` and ``train``.

Each command checks its whole command line before it simulates or compiles anything; a bad
argument ends it with exit code 2 and one line: argparse's errors through ``OneLineParser``
(``youbot run: error: argument --kp: ...``), the others as ``youbot: error: ...`` (``main``
catches ``EXPECTED_ERRORS`` and prints ``one_line(exc)``).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any, NoReturn

import yaml

from youbot_env.core import validate as checks

EXPECTED_ERRORS: tuple[type[Exception], ...] = (ValueError, TypeError, OSError, yaml.YAMLError, MemoryError)
"""What bad input raises (OSError: files; MemoryError: a batch too large to allocate); other
exceptions are programming errors and keep their traceback."""


MAX_MAPPING_CHARS: int = 1_000_000
"""The longest settings file ``read_mapping`` parses (PyYAML reads ~1 MB/s in pure Python)."""
MAX_FLOW_DEPTH: int = 64
"""The deepest ``[``/``{`` nesting ``read_mapping`` parses (PyYAML's scanner slows quadratically with it)."""


def one_line(exc: BaseException) -> str:
    """``exc``'s message on one line (YAML's errors span several), ``out of memory`` said for MemoryError."""
    text = " ".join(str(exc).split()) or type(exc).__name__
    return f"out of memory: {text}" if isinstance(exc, MemoryError) else text


class OneLineParser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are one line: ``PROG: error: MESSAGE (see PROG --help)``."""

    def error(self, message: str) -> NoReturn:
        """Print the error on one line to stderr and exit with code 2 (argparse's code)."""
        self.exit(2, f"{self.prog}: error: {' '.join(message.split())} (see {self.prog} --help)\n")


def finite_float(text: str) -> float:
    """An argparse ``type``: ``text`` as a finite number (NaN, inf and non-numbers are refused).

    Raises:
        argparse.ArgumentTypeError: ``text`` is not a finite number (argparse names the flag).
    """
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
    return value


def writable_file(path: Path | None, flag: str) -> Path | None:
    """``path`` after checking a file can be written there (``core.validate.output_path`` probes its folder).

    Raises:
        ValueError: ``path`` is a folder, lies under a regular file, or its folder refuses files.
    """
    if path is None:
        return None
    return checks.output_path(path, flag)


def writable_folder(path: Path | None, flag: str) -> Path | None:
    """``path`` after checking it is, or can be made, a folder that takes files.

    Raises:
        ValueError: ``path`` is a regular file or lies under one, or its folder refuses files.
    """
    if path is None:
        return None
    p = Path(path)
    above = next((a for a in (p, *p.parents) if a.exists()), Path("."))
    if not above.is_dir():
        what = "is a file" if above == p else f"lies under the file {str(above)!r}"
        raise ValueError(f"{flag} must be a folder, got {str(p)!r}, which {what}")
    checks.can_create_in(above, flag)
    return p


def input_file(path: Path, flag: str) -> Path:
    """``path`` after checking it is an existing regular file.

    Raises:
        FileNotFoundError: nothing there.
        ValueError: a folder (or another non-file) there.
    """
    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(f"{flag}: no such file: {str(p)!r}")
    if not p.is_file():
        raise ValueError(f"{flag} must be a file, got the folder {str(p)!r}")
    return p


def read_mapping(path: Path, flag: str) -> dict[str, Any]:
    """The mapping in a YAML or JSON (``.json``) file given by ``flag``.

    Raises:
        FileNotFoundError: no such file.
        ValueError: a folder, an empty file, bytes that are not UTF-8 text, a file over
            ``MAX_MAPPING_CHARS`` or ``MAX_FLOW_DEPTH``, a syntax error, or a document that is not
            a mapping with string keys; the message names ``flag`` and the file.
    """
    p = input_file(path, flag)
    try:
        text = p.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise ValueError(f"{flag} {p}: not a text file (bytes that are not UTF-8)") from None
    if not text.strip():
        raise ValueError(f"{flag} {p}: file is empty, expected a mapping of keys to values")
    if len(text) > MAX_MAPPING_CHARS or _flow_depth(text) > MAX_FLOW_DEPTH:
        raise ValueError(
            f"{flag} {p}: over {MAX_MAPPING_CHARS} characters or {MAX_FLOW_DEPTH} levels of [ and {{ "
            "(a settings file is neither)"
        )
    try:
        data = json.loads(text) if p.suffix == ".json" else yaml.safe_load(text)
    except (ValueError, yaml.YAMLError, RecursionError) as exc:  # RecursionError: nested too deeply to parse
        kind = "JSON" if p.suffix == ".json" else "YAML"
        raise ValueError(f"{flag} {p}: not valid {kind}: {_syntax_error(exc)}") from None
    if not isinstance(data, dict):
        raise ValueError(f"{flag} {p}: expected a mapping of keys to values, got {type(data).__name__}")
    names = [k for k in data if not isinstance(k, str)]
    if names:
        raise ValueError(f"{flag} {p}: keys must be names, got {names[0]!r} ({type(names[0]).__name__})")
    return data


def _flow_depth(text: str) -> int:
    """The deepest nesting of ``[``/``{`` in ``text`` (brackets in quotes count too)."""
    depth = deepest = 0
    for ch in text:
        if ch in "[{":
            depth += 1
            deepest = max(deepest, depth)
        elif ch in "]}":
            depth -= 1
    return deepest


def _syntax_error(exc: Exception) -> str:
    """A JSON or YAML syntax error in short: YAML's as ``line L, column C: PROBLEM``."""
    if isinstance(exc, RecursionError):
        return "nested too deeply"
    if isinstance(exc, yaml.MarkedYAMLError) and exc.problem_mark is not None:
        mark = exc.problem_mark
        return f"line {mark.line + 1}, column {mark.column + 1}: {exc.problem}"
    return one_line(exc)


def fail(prog: str, exc: BaseException) -> int:
    """Print ``prog: error: MESSAGE`` for a bad-input exception on stderr; return exit code 2."""
    print(f"{prog}: error: {one_line(exc)}", file=sys.stderr)
    return 2


__all__ = [
    "EXPECTED_ERRORS",
    "MAX_FLOW_DEPTH",
    "MAX_MAPPING_CHARS",
    "OneLineParser",
    "fail",
    "finite_float",
    "input_file",
    "one_line",
    "read_mapping",
    "writable_file",
    "writable_folder",
]
