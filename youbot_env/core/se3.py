"""Batched SE(3) helpers in closed form (MR ch. 3).

Every function accepts any number of leading batch dimensions: a pose is ``(..., 4, 4)``, a twist
``(..., 6)`` ordered (omega; v) as in Modern Robotics. They replace ``modern_robotics``'s
``TransInv``, ``Adjoint``, ``MatrixExp6`` / ``MatrixLog6`` and ``MatrixLog3`` in the hot loop (the
tests hold them to it over random inputs). The math is in the numba kernels of
:mod:`youbot_env.core._kernels`; these wrappers validate their input once for the whole batch
(``validate.array``, ``validate.transform``, ``validate.rotation``: poses and rotations within
``validate.POSE_TOL``) and reshape it to ``(N, ...)`` lanes. ``check=False`` skips the pose check,
which costs several times the math it guards, for inputs already checked.

Raises (every function):
    TypeError: an input that is not real numbers (None, strings, bools, objects).
    ValueError: a wrong shape, NaN or inf, a pose not in SE(3) or a rotation not in SO(3).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from youbot_env.core import _kernels as K
from youbot_env.core import validate as checks

Array = NDArray[np.float64]
Shape = tuple[int, ...]


def _run(kernel: Callable[[Array, Array], None], x: Array, dims: Shape, name: str, out_dims: Shape) -> Array:
    """``kernel(lanes, out)`` over the (N, *dims) lanes of ``x``; the (..., *out_dims) result."""
    a, batch = K.lanes(x, dims, name)
    out = np.empty((a.shape[0], *out_dims))
    kernel(a, out)
    return K.shaped(out, batch)


def hat3(w: Array) -> Array:
    """Skew-symmetric matrix of a 3-vector.

    Args:
        w: (..., 3).

    Returns:
        (..., 3, 3) [w] with [w] @ v == cross(w, v).
    """
    return _run(K.hat3_all, checks.array(w, "w", (3,)), (3,), "w", (3, 3))


def trans_inv(T: Array, *, check: bool = True) -> Array:
    """Inverse of a rigid transform: (R, p)^-1 = (R^T, -R^T p).

    Args:
        T: (..., 4, 4) pose in SE(3) (within 1e-6).
        check: validate ``T``; False for a float64 ``T`` already known to be a pose.

    Returns:
        (..., 4, 4) inverse pose.
    """
    return _run(K.trans_inv_all, checks.transform(T, "T") if check else T, (4, 4), "T", (4, 4))


def adjoint(T: Array) -> Array:
    """Adjoint representation [Ad_T] (MR eq. 3.83).

    Args:
        T: (..., 4, 4) pose T_ab in SE(3) (within 1e-6).

    Returns:
        (..., 6, 6) matrix mapping a twist in {b} to the same twist in {a}.
    """
    return _run(K.adjoint_all, checks.transform(T, "T"), (4, 4), "T", (6, 6))


def exp6(V: Array) -> Array:
    """Matrix exponential of a twist, e^[V] (MR eq. 3.88), for any twist magnitude.

    Args:
        V: (..., 6) twist (omega; v) times its duration (exponential coordinates).

    Returns:
        (..., 4, 4) pose.
    """
    return _run(K.exp6_all, checks.array(V, "V", (6,)), (6,), "V", (4, 4))


def log3(R: Array, *, check: bool = True) -> Array:
    """Exponential coordinates of a rotation, omega_hat * theta with theta in [0, pi] (MR 3.2.3.3).

    Near theta = pi (sin theta < 1e-4) the axis comes from the largest diagonal of
    (R + I) / (1 - cos theta) and its sign from the skew part of R.

    Args:
        R: (..., 3, 3) rotation matrix in SO(3) (within 1e-6).
        check: validate ``R``; False for a float64 ``R`` already known to be a rotation.

    Returns:
        (..., 3) rotation vector.
    """
    return _run(K.log3_all, checks.rotation(R, "R") if check else R, (3, 3), "R", (3,))


def log6(T: Array, *, check: bool = True) -> Array:
    """Exponential coordinates of a pose, the twist V with e^[V] = T (MR eq. 3.91-3.92).

    Args:
        T: (..., 4, 4) pose in SE(3) (within 1e-6).
        check: validate ``T``; False for a float64 ``T`` already known to be a pose.

    Returns:
        (..., 6) twist (omega; v), rotation angle in [0, pi].
    """
    return _run(K.log6_all, checks.transform(T, "T") if check else T, (4, 4), "T", (6,))


__all__ = ["adjoint", "exp6", "hat3", "log3", "log6", "trans_inv"]
