"""Boundary validation helpers: each raises an error (below) naming the parameter and what it allows.

Used by public functions, constructors, CLI parsing and readers; never inside inner loops. Every
helper takes ``name``, the parameter's name that starts its one-line messages. The array helpers
take ``last_dims``, the required trailing shape (``(12,)``, ``(4, 4)``), and ``batch``: whether
leading batch dimensions may come in front of it.

Raises (every helper):
    TypeError: ``x`` is not of the kind the helper takes (a real number, an integer, a string, a
        path, a bool, an array of real numbers, an instance of ``kind``). ``as_array``,
        ``positive`` and ``speed_bound`` convert what they can and raise ValueError instead.
    ValueError: the value is not allowed: a wrong or ragged shape, NaN or inf, out of range, not
        one of the choices, not in SE(3) / SO(3) within ``tol``, a path where no file can be written,
        batch shapes that do not broadcast.
"""

from __future__ import annotations

import numbers
import os
import tempfile
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray


def as_array(x: Any, name: str, last_dims: tuple[int, ...], *, batch: bool = True) -> NDArray[np.float64]:
    """Convert the array-like ``x`` to a finite float64 array whose trailing dimensions are ``last_dims``.

    Returns:
        The array (a float64 view or copy).
    """
    try:
        a = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        shape = _shape_text(last_dims, batch)
        raise ValueError(f"{name} must be numeric with shape {shape}, got {x!r}") from exc
    if not _has_shape(a, last_dims, batch):
        raise ValueError(f"{name} must have shape {_shape_text(last_dims, batch)}, got {a.shape}")
    return _finite(a, name)


def _finite(a: NDArray[Any], name: str) -> NDArray[Any]:
    """``a`` itself, or a ValueError naming the first NaN / inf and its index."""
    if not np.isfinite(a).all():
        bad = tuple(int(i) for i in np.argwhere(~np.isfinite(a))[0])
        raise ValueError(f"{name} must be finite, got {a[bad]} at index {bad}")
    return a


def _has_shape(a: NDArray[Any], last_dims: tuple[int, ...], batch: bool) -> bool:
    """Whether ``a``'s trailing dimensions are ``last_dims``, with leading ones only if ``batch``."""
    nd = len(last_dims)
    return a.shape[a.ndim - nd :] == last_dims and (a.ndim == nd or (batch and a.ndim > nd))


def _shape_text(last_dims: tuple[int, ...], batch: bool) -> str:
    if not last_dims:
        return "(...)" if batch else "()"
    inner = ", ".join(str(d) for d in last_dims)
    return f"(..., {inner})" if batch else f"({inner},)" if len(last_dims) == 1 else f"({inner})"


def positive(x: Any, name: str) -> float:
    """Return ``x`` as a float after checking it is finite and > 0."""
    try:
        v = float(x)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a number in (0, inf), got {x!r}") from exc
    if not np.isfinite(v) or v <= 0.0:
        raise ValueError(f"{name} must be a finite number in (0, inf), got {x!r}")
    return v


def speed_bound(x: Any, name: str = "speed_limit", n: int = 9) -> NDArray[np.float64] | float:
    """Validate a speed limit: a positive scalar, or ``n`` positive values (rad/s)."""
    if np.ndim(x) == 0:
        return positive(x, name)
    a = as_array(x, name, (n,), batch=False)
    if np.any(a <= 0):
        raise ValueError(f"{name} entries must lie in (0, inf), got {a}")
    return a


_EYE3 = np.eye(3)
_LAST_ROW = np.array([0.0, 0.0, 0.0, 1.0])


def _so3_error(R: NDArray[np.float64], tol: float, name: str, *, of_pose: bool = False) -> str:
    """The message if the (..., 3, 3) ``R`` (a pose's rotation if ``of_pose``) is not in SO(3), else ""."""
    if R.size == 0:
        return ""
    group = "SE(3) (rotation " if of_pose else "SO(3) ("
    G = np.swapaxes(R, -1, -2) @ R
    G -= _EYE3
    err = float(np.abs(G).max())
    if err > tol:
        return f"{name} must be in {group}orthonormal within {tol:g}), got max |R^T R - I| = {err:.2e}"
    if (np.linalg.det(R) < 0).any():
        return f"{name} must be in {group}{'with ' if of_pose else ''}det +1), got det -1 (a reflection)"
    return ""


def _se3_error(T: NDArray[np.float64], tol: float, name: str) -> str:
    """``_so3_error`` of the rotation, then the message if the last row is not (0, 0, 0, 1), else ""."""
    message = _so3_error(T[..., :3, :3], tol, name, of_pose=True)
    if message or T.size == 0:
        return message
    err = float(np.abs(T[..., 3, :] - _LAST_ROW).max())
    if err > tol:
        return f"{name} must be in SE(3) (last row (0, 0, 0, 1) within {tol:g}), got {err:.2e} away from it"
    return ""


def number(
    x: Any, name: str, *, low: float | None = None, high: float | None = None, open_low: bool = False
) -> float:
    """``x`` as a float after checking it is a finite real in [low, high] ((low, high] if ``open_low``)."""
    allowed = _range_text(low, high, open_low)
    if isinstance(x, bool) or not isinstance(x, numbers.Real):
        raise TypeError(f"{name} must be a real number in {allowed}, got {x!r} ({type(x).__name__})")
    v = float(x)
    below = low is not None and (v <= low if open_low else v < low)
    if not np.isfinite(v) or below or (high is not None and v > high):
        raise ValueError(f"{name} must be a finite number in {allowed}, got {x!r}")
    return v


def integer(x: Any, name: str, *, low: int | None = None, high: int | None = None) -> int:
    """``x`` as an int after checking it is an integer (not a bool, not a float) in [low, high]."""
    allowed = _range_text(low, high, False)
    if isinstance(x, bool) or not isinstance(x, numbers.Integral):
        raise TypeError(f"{name} must be an integer in {allowed}, got {x!r} ({type(x).__name__})")
    v = int(x)
    if (low is not None and v < low) or (high is not None and v > high):
        raise ValueError(f"{name} must be an integer in {allowed}, got {v}")
    return v


def _range_text(low: float | None, high: float | None, open_low: bool) -> str:
    lo = "-inf" if low is None else str(low) if isinstance(low, int) else f"{low:g}"
    hi = "inf" if high is None else str(high) if isinstance(high, int) else f"{high:g}"
    return f"{'(' if open_low or low is None else '['}{lo}, {hi}{')' if high is None else ']'}"


def choice(x: Any, name: str, allowed: Iterable[str]) -> str:
    """``x`` after checking it is one of the strings ``allowed``."""
    options = list(allowed)
    if not isinstance(x, str):
        raise TypeError(f"{name} must be one of {options}, got {x!r} ({type(x).__name__})")
    if x not in options:
        raise ValueError(f"{name} must be one of {options}, got {x!r}")
    return x


def output_path(path: Any, name: str) -> Path:
    """``path`` as a Path after checking a file can be written there (its folder exists or can be made)."""
    if not isinstance(path, (str, os.PathLike)):
        raise TypeError(f"{name} must be a file path, got {path!r} ({type(path).__name__})")
    p = Path(path)
    if p.is_dir():
        raise ValueError(f"{name} must be a file path, got the folder {str(p)!r}")
    folder = next((a for a in (p.parent, *p.parent.parents) if a.exists()), Path("."))
    if not folder.is_dir():
        raise ValueError(f"{name}: cannot write {str(p)!r}: {str(folder)!r} is not a writable folder")
    can_create_in(folder, name)
    return p


def can_create_in(folder: Path, name: str) -> None:
    """Check that a file can be created in the existing ``folder``, by creating one (removed at once).

    A real probe: permission bits say nothing to root, and /proc or /sys refuse files whatever
    the bits say.
    """
    try:
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as exc:
        raise ValueError(f"{name}: cannot write under {str(folder)!r}: {exc.strerror or exc}") from None


POSE_TOL: float = 1e-6
"""Default tolerance of the SE(3) / SO(3) checks: max |R^T R - I| and max |last row - (0, 0, 0, 1)|."""

_REAL_KINDS = frozenset("iuf")  # numpy dtype kinds of real numbers (bool, complex, str, object are not)


def _real(x: Any, name: str, what: str) -> NDArray[Any]:
    """``x`` as an ndarray of real numbers (any shape), or a TypeError naming ``name``."""
    if isinstance(x, np.ndarray):
        a = x
    else:
        try:
            a = np.asarray(x)
        except (TypeError, ValueError) as exc:  # ragged nesting and the like
            raise ValueError(f"{name} must be {what}, got a ragged or malformed {type(x).__name__}") from exc
    if a.dtype.kind not in _REAL_KINDS:
        got = f"{x!r} ({type(x).__name__})" if a.ndim == 0 else f"a {type(x).__name__} of {a.dtype} entries"
        raise TypeError(f"{name} must be {what}, got {got}")
    return a


def array(x: Any, name: str, last_dims: tuple[int, ...], *, batch: bool = True) -> NDArray[np.float64]:
    """``as_array`` after checking that ``x`` holds real numbers (not bools, strings, None, objects).

    Returns:
        The finite float64 array (``x`` itself when it is one already).
    """
    common = type(x) is np.ndarray and x.dtype == np.float64  # the common case, in few numpy calls
    if common and _has_shape(x, last_dims, batch) and np.isfinite(x).all():
        return x
    return _finite(_shaped(x, name, last_dims, batch), name)


def rows(x: Any, name: str, width: int) -> NDArray[Any]:
    """``x`` checked as an (n, width) array of finite real numbers, its dtype kept (an array is not copied).

    The per-step check of batched observations and actions: a few numpy calls on the whole batch.
    """
    a = _real(x, name, f"real numbers with shape (n, {width})")
    if a.ndim != 2 or a.shape[1] != width:
        raise ValueError(f"{name} must have shape (n, {width}), got {a.shape}")
    return _finite(a, name)


def transform(T: Any, name: str, *, batch: bool = True, tol: float = POSE_TOL) -> NDArray[np.float64]:
    """Check that ``T`` is a (..., 4, 4) element of SE(3) within ``tol`` (``POSE_TOL``) and det R = +1.

    One vectorised check for the whole batch; the message states the tolerance.
    """
    a = array(T, name, (4, 4), batch=batch)
    message = _se3_error(a, tol, name)
    if message:
        raise ValueError(message)
    return a


def transforms(*, tol: float = POSE_TOL, **poses: Any) -> tuple[NDArray[np.float64], ...]:
    """``transform`` of several named (..., 4, 4) poses, with one finiteness and SE(3) test for all.

    Each pose's kind and shape are checked alone, their values together; only when that fails is
    each pose tested alone, in argument order, so the message names the first bad one.

    Returns:
        The checked float64 arrays, in argument order.
    """
    arrays = tuple(_shaped(T, name, (4, 4)) for name, T in poses.items())
    stacked = np.concatenate([a.reshape(-1, 16) for a in arrays])
    if not np.isfinite(stacked).all() or _se3_error(stacked.reshape(-1, 4, 4), tol, "poses"):
        for (name, _), a in zip(poses.items(), arrays, strict=True):
            transform(a, name, tol=tol)
    return arrays


def _shaped(x: Any, name: str, last_dims: tuple[int, ...], batch: bool = True) -> NDArray[np.float64]:
    """``x`` as a float64 array of real numbers with trailing dims ``last_dims`` (finiteness unchecked)."""
    shape = _shape_text(last_dims, batch)
    a = _real(x, name, f"real numbers with shape {shape}")
    if not _has_shape(a, last_dims, batch):
        raise ValueError(f"{name} must have shape {shape}, got {a.shape}")
    return np.asarray(a, dtype=np.float64)


def rotation(R: Any, name: str, *, batch: bool = True, tol: float = POSE_TOL) -> NDArray[np.float64]:
    """Check that ``R`` is a (..., 3, 3) rotation: max |R^T R - I| <= ``tol`` (default 1e-6), det R = +1."""
    a = array(R, name, (3, 3), batch=batch)
    message = _so3_error(a, tol, name)
    if message:
        raise ValueError(message)
    return a


def limit(x: Any, name: str) -> float:
    """``x`` as a float after checking it is a real number in (0, inf] (inf: no limit)."""
    allowed = "(0, inf] (inf: no limit)"
    if isinstance(x, bool) or not isinstance(x, numbers.Real):
        raise TypeError(f"{name} must be a real number in {allowed}, got {x!r} ({type(x).__name__})")
    v = float(x)
    if not v > 0.0:  # NaN fails too
        raise ValueError(f"{name} must be a number in {allowed}, got {x!r}")
    return v


def limits(x: Any, name: str, n: int) -> float | NDArray[np.float64]:
    """A scalar ``limit`` or ``n`` values each in (0, inf] (a per-entry bound, inf: none)."""
    if isinstance(x, (numbers.Real, bool)) or x is None or isinstance(x, str):
        return limit(x, name)
    a = _real(x, name, f"a number or {n} numbers in (0, inf]")
    if a.ndim == 0:
        return limit(a.item(), name)
    if a.shape != (n,):
        raise ValueError(f"{name} must be a number or have shape ({n},), got shape {a.shape}")
    a = a.astype(np.float64)
    if not np.all(a > 0.0):  # NaN fails too
        raise ValueError(f"{name} entries must lie in (0, inf] (inf: no limit), got {a}")
    return a


def instance(x: Any, name: str, kind: type | tuple[type, ...]) -> Any:
    """``x`` after checking ``isinstance(x, kind)``."""
    if not isinstance(x, kind):
        kinds = kind if isinstance(kind, tuple) else (kind,)
        expected = " or ".join(dict.fromkeys(k.__name__ for k in kinds))
        article = "an" if expected[0] in "AEIOUaeiou" else "a"
        raise TypeError(f"{name} must be {article} {expected}, got {type(x).__name__}")
    return x


def boolean(x: Any, name: str) -> bool:
    """``x`` as a bool after checking that it is one (Python's or NumPy's)."""
    if not isinstance(x, (bool, np.bool_)):
        raise TypeError(f"{name} must be a bool, got {x!r}")
    return bool(x)


def flags(x: Any, name: str, last_dims: tuple[int, ...]) -> NDArray[np.bool_]:
    """``x`` as a bool array of shape (..., *last_dims) (bools, or 0/1 integers)."""
    a = x if isinstance(x, np.ndarray) else np.asarray(x)
    what = f"bools with shape {_shape_text(last_dims, True)}"
    if a.dtype.kind not in "biu":
        raise TypeError(f"{name} must be {what}, got {a.dtype} entries")
    if not _has_shape(a, last_dims, True):
        raise ValueError(f"{name} must have shape {_shape_text(last_dims, True)}, got {a.shape}")
    if a.dtype.kind != "b" and np.any((a != 0) & (a != 1)):
        raise ValueError(f"{name} must be {what} (or 0/1), got {np.unique(a)}")
    return a.astype(np.bool_, copy=False)


def batch_shapes(**shapes: tuple[int, ...]) -> tuple[int, ...]:
    """The broadcast of the named batch shapes (leading dimensions), or a ValueError naming them all."""
    first, *rest = shapes.values()
    if all(shape == first for shape in rest):  # the usual call, without np.broadcast_shapes' overhead
        return tuple(first)
    try:
        return np.broadcast_shapes(*shapes.values())
    except ValueError:
        got = ", ".join(f"{k} {v}" for k, v in shapes.items())
        raise ValueError(f"the batch shapes must broadcast against each other, got {got}") from None
