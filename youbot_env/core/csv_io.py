r"""CSV files of the capstone: robot configurations (Scene 6), references (Scene 8) and X_err.

Every file is plain comma-separated numbers, one row per 0.01 s step (or per reference row), no
header, as CoppeliaSim's scenes read them (shared/capstone.md):

- configurations, 13 columns: phi, x, y (rad, m, m), J1..J5, W1..W4 (rad), gripper (0 open, 1 closed);
- reference, 13 columns: r11, r12, r13, r21, r22, r23, r31, r32, r33, px, py, pz (m), gripper;
- X_err, 6 columns: the error twist (omega; v) at each step, rad and m.

Writers take the target ``path`` and ``fmt``, the ``%`` format of one number (the default ``%.17g``
round-trips every float64 exactly), and return the path written. They are atomic
(``atomic.atomic_path``): they write a temporary file beside the target, creating missing folders,
and ``os.replace`` it over the target, so a failed or interrupted write leaves any previous file
intact. Readers are strict and say which row and column is wrong (1-based, as an editor shows
them); their ``name`` labels the messages (the file name by default).

Raises (every function):
    FileNotFoundError: a reader's ``path`` does not exist (the message holds the path).
    TypeError: a writer's ``fmt`` is not a string.
    ValueError: a writer's array of the wrong shape or with NaN / inf, or a ``fmt`` that does not
        format one number (without commas or line ends); a reader's ``path`` that is a folder or
        not UTF-8 text (a binary file), an empty file, or a row with the wrong number of columns,
        a token that is not a number or a nan / inf (the message names the 1-based row and
        column) or a rotation not in SO(3) within ``tol``; in either, a gripper flag other than 0 or 1.

Example:
    >>> import tempfile, pathlib
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "xerr.csv"
    >>> _ = write_xerr(path, np.array([[0.0, 0.171, 0.0, 0.08, 0.0, 0.107]]))
    >>> path.read_text()
    '0,0.17100000000000001,0,0.080000000000000002,0,0.107\n'
    >>> read_xerr(path)
    array([[0.   , 0.171, 0.   , 0.08 , 0.   , 0.107]])
"""

from __future__ import annotations

import errno
import math
import os
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from youbot_env.core import validate as checks
from youbot_env.core.atomic import atomic_path
from youbot_env.core.params import N_CONFIG

if TYPE_CHECKING:
    from youbot_env.core.trajectory import Trajectory

Array = NDArray[np.float64]
PathLike = str | os.PathLike[str]

N_ROW_COLUMNS: int = N_CONFIG + 1
"""Columns of a Scene 6 configuration row and of a Scene 8 reference row (13)."""
N_XERR_COLUMNS: int = 6
"""Columns of an X_err row (6)."""
DEFAULT_FMT: str = "%.17g"
"""17 significant digits: enough for every float64 to be read back bit for bit."""


def _matrix(x: Any, ncols: int, name: str) -> Array:
    """``x`` as a finite (N, ncols) float64 array with N >= 1."""
    a = checks.as_array(x, name, (ncols,))
    if a.ndim != 2 or a.shape[0] == 0:
        raise ValueError(f"{name} must have shape (N, {ncols}) with N >= 1, got {a.shape}")
    return a


_CHUNK_ROWS = 4096
"""Rows formatted per ``%`` call by ``_formatted`` (bounds the size of one temporary string)."""


def _formatted(a: Array, fmt: str) -> Iterator[str]:
    """The CSV text of (N, C) rows, chunk by chunk: ``np.savetxt(fmt=fmt, delimiter=",")``'s text.

    One ``%`` call formats a whole chunk (one row template repeated), which is what savetxt does
    row by row, without its per-row Python overhead; the numbers are the same Python floats.
    """
    row = ",".join([fmt] * a.shape[1]) + "\n"
    for i in range(0, a.shape[0], _CHUNK_ROWS):
        chunk = a[i : i + _CHUNK_ROWS]
        yield (row * chunk.shape[0]) % tuple(chunk.ravel().tolist())


def _check_fmt(fmt: Any) -> None:
    """TypeError / ValueError unless ``fmt`` is a ``%`` format of exactly one number."""
    if not isinstance(fmt, str):
        raise TypeError(f"fmt must be a % format of one number such as '%.17g', got {fmt!r}")
    try:
        text = fmt % 0.5
    except (TypeError, ValueError):
        text = ""
    if not text or "," in text or "\n" in text:
        raise ValueError(f"fmt must be a % format of one number such as '%.17g', got {fmt!r}")


def write_rows(path: PathLike, rows: Array, *, fmt: str = DEFAULT_FMT) -> Path:
    """Write ``rows``, (N, C) finite numbers with N, C >= 1, as a header-less CSV (module docstring)."""
    try:
        a = np.asarray(rows, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"rows must have shape (N, C) of numbers, got a {type(rows).__name__}") from None
    if a.ndim != 2 or a.shape[0] == 0 or a.shape[1] == 0:
        raise ValueError(f"rows must have shape (N, C) with N, C >= 1, got {a.shape}")
    a = _matrix(a, a.shape[1], "rows")
    _check_fmt(fmt)
    with atomic_path(path) as tmp, open(tmp, "w", encoding="utf-8", newline="") as f:
        f.writelines(_formatted(a, fmt))  # atomic_path syncs the file to disk when it is closed
    return Path(path)


def write_configs(path: PathLike, configs: Array, gripper: Array, *, fmt: str = DEFAULT_FMT) -> Path:
    """Write a Scene 6 CSV of (N, 12) ``configs`` and (N,) 0 / 1 ``gripper`` flags (module docstring)."""
    q = _matrix(configs, N_CONFIG, "configs")
    g = checks.as_array(gripper, "gripper", (len(q),), batch=False)
    bad = np.flatnonzero((g != 0.0) & (g != 1.0))
    if bad.size:
        raise ValueError(f"gripper must be 0 or 1, got {float(g[bad[0]])!r} at index {int(bad[0])}")
    return write_rows(path, np.hstack([q, g[:, None]]), fmt=fmt)


def write_reference(path: PathLike, traj: Trajectory, *, fmt: str = DEFAULT_FMT) -> Path:
    """Write a Scene 8 CSV of the reference ``traj``, one row per ``traj.dt`` (``Trajectory.rows``)."""
    return write_rows(path, traj.rows(), fmt=fmt)


def write_xerr(path: PathLike, xerr: Array, *, fmt: str = DEFAULT_FMT) -> Path:
    """Write the X_err log of ``xerr``, (N, 6) error twists (omega; v), one per row (module docstring)."""
    return write_rows(path, _matrix(xerr, N_XERR_COLUMNS, "xerr"), fmt=fmt)


def _parse_number(token: str, row: int, col: int, label: str, allow_nonfinite: bool = False) -> float:
    text = token.strip()
    try:
        if "_" in text:  # float() accepts "1_000"; a CSV number never has one
            raise ValueError(text)
        value = float(text)
    except ValueError:
        raise ValueError(f"{label}: row {row}, column {col}: {text!r} is not a number") from None
    if not math.isfinite(value) and not allow_nonfinite:
        kind = "nan" if math.isnan(value) else "inf"
        raise ValueError(f"{label}: row {row}, column {col} is {kind} (must be finite)")
    return value


def read_rows(path: PathLike, ncols: int, name: str | None = None, *, allow_nonfinite: bool = False) -> Array:
    """Read a header-less CSV of numbers, strictly.

    Accepts comma-separated numbers with optional spaces around them, LF or CRLF line ends
    and blank lines at the very end only.

    Args:
        path: file to read.
        ncols: required number of columns of every row.
        name: label used in error messages; the file name by default.
        allow_nonfinite: keep nan / inf values instead of raising (``youbot check`` reports them).

    Returns:
        (N, ncols) float64 values, N >= 1.
    """
    checks.integer(ncols, "ncols", low=1)
    p = Path(path)
    label = name if name is not None else p.name
    try:
        text = p.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise FileNotFoundError(errno.ENOENT, f"{label}: no such file", str(p)) from None
    except IsADirectoryError:
        raise ValueError(f"{label}: is a folder, expected a CSV file of {ncols} columns") from None
    except UnicodeDecodeError as exc:
        raise ValueError(
            f"{label}: not a text CSV (byte {exc.start} is not UTF-8), expected rows of {ncols} numbers"
        ) from None
    lines = text.splitlines()
    while lines and not lines[-1].strip():
        lines.pop()
    if not lines:
        raise ValueError(f"{label}: file is empty, expected rows of {ncols} comma-separated numbers")
    out = np.empty((len(lines), ncols))
    for i, line in enumerate(lines, start=1):
        if not line.strip():
            raise ValueError(f"{label}: row {i} is empty, expected {ncols} columns")
        tokens = line.split(",")
        if len(tokens) != ncols:
            raise ValueError(f"{label}: row {i} has {len(tokens)} columns, expected {ncols}")
        out[i - 1] = [_parse_number(t, i, j, label, allow_nonfinite) for j, t in enumerate(tokens, start=1)]
    return out


def gripper_column(rows: Array, label: str) -> Array:
    """The last column of Scene 6 rows, checked to hold only 0 and 1 (the error names the row)."""
    g = rows[:, -1]
    bad = np.flatnonzero((g != 0.0) & (g != 1.0))
    if bad.size:
        i = int(bad[0])
        raise ValueError(
            f"{label}: row {i + 1}, column {rows.shape[1]} (gripper) is {float(g[i])!r}, expected 0 or 1"
        )
    return g.copy()


def read_configs(path: PathLike, name: str | None = None) -> tuple[Array, Array]:
    """Read the Scene 6 CSV ``path`` (errors labelled ``name``).

    Returns:
        (configs (N, 12), gripper (N,)): phi, x, y, J1..J5, W1..W4 and the 0 / 1 gripper flags.
    """
    label = name if name is not None else Path(path).name
    rows = read_rows(path, N_ROW_COLUMNS, label)
    return rows[:, :N_CONFIG].copy(), gripper_column(rows, label)


def read_reference(path: PathLike, name: str | None = None, *, tol: float = 1e-6) -> tuple[Array, Array]:
    """Read a Scene 8 CSV back into poses and gripper flags.

    Args:
        path: file to read.
        name: label used in error messages; the file name by default.
        tol: largest accepted |R^T R - I| entry of each rotation.

    Returns:
        (poses (N, 4, 4) T_se of {e} in {s}, gripper (N,) 0 / 1 flags).
    """
    tol = checks.positive(tol, "tol")
    label = name if name is not None else Path(path).name
    rows = read_rows(path, N_ROW_COLUMNS, label)
    n = len(rows)
    poses = np.zeros((n, 4, 4))
    poses[:, :3, :3] = rows[:, :9].reshape(n, 3, 3)
    poses[:, :3, 3] = rows[:, 9:12]
    poses[:, 3, 3] = 1.0
    R = poses[:, :3, :3]
    with np.errstate(over="ignore", invalid="ignore"):  # entries near 1e308 overflow: inf > tol, refused
        err = np.abs(np.swapaxes(R, -1, -2) @ R - np.eye(3)).max(axis=(-1, -2))
    bad = np.flatnonzero((err > tol) | (np.linalg.det(R) < 0))
    if bad.size:
        i = int(bad[0])
        raise ValueError(
            f"{label}: row {i + 1}: r11..r33 is not a rotation (max |R^T R - I| = {err[i]:.2e}, "
            f"det = {np.linalg.det(R[i]):.3f}; tol {tol:g})"
        )
    return poses, gripper_column(rows, label)


def read_xerr(path: PathLike, name: str | None = None) -> Array:
    """Read the X_err log ``path`` (errors labelled ``name``): (N, 6) error twists (omega; v)."""
    return read_rows(path, N_XERR_COLUMNS, name)
