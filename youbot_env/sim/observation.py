"""The flat observation of the pick-and-place envs, block by block: the one declaration of its layout.

``OBS_FIELDS`` names each block with its labels, frame, unit and bounds; the observation space,
``OBS_INDEX``, the env docstring's table and the step kernel's offsets
(:data:`youbot_env.sim._kernels.OBS`) are all built from it.
"""

from __future__ import annotations

from collections.abc import Sequence
from itertools import accumulate
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from youbot_env.core.params import JOINT_LIMITS
from youbot_env.core.trajectory import SEGMENT_NAMES

Array = NDArray[np.float64]


class ObsField(NamedTuple):
    """One block of the flat observation.

    Attributes:
        name: key in ``OBS_INDEX``.
        labels: one label per entry, as the docstring table shows it.
        frame: frame the entries are expressed in ("-" when none applies).
        unit: unit of the entries.
        low: lower bound of each entry (a float, or one per entry).
        high: upper bound of each entry.
        description: what the block holds.
    """

    name: str
    labels: tuple[str, ...]
    frame: str
    unit: str
    low: float | tuple[float, ...]
    high: float | tuple[float, ...]
    description: str


def _labels(prefix: str, names: Sequence[str]) -> tuple[str, ...]:
    return tuple(f"{prefix}{n}" for n in names)


_R9 = ("r11", "r12", "r13", "r21", "r22", "r23", "r31", "r32", "r33")
_XYZ = ("x", "y", "z")
_AXES = ("x_x", "x_y", "x_z", "y_x", "y_y", "y_z")
_INF = float("inf")
_PI = float(np.pi)
_JOINT_BOUNDS = tuple(tuple(float(v) for v in b) for b in (JOINT_LIMITS.lower, JOINT_LIMITS.upper))
_SEGMENTS = tuple(f"segment {i + 1} ({n})" for i, n in enumerate(SEGMENT_NAMES))

OBS_FIELDS: tuple[ObsField, ...] = (
    ObsField("cos_phi", ("cos phi",), "{s}", "-", -1.0, 1.0, "cos of the believed (odometry) heading"),
    ObsField("sin_phi", ("sin phi",), "{s}", "-", -1.0, 1.0, "sin of the believed chassis heading"),
    ObsField("chassis_xy", ("x", "y"), "{s}", "m", -_INF, _INF, "believed (odometry) chassis position"),
    ObsField("arm", _labels("J", "12345"), "-", "rad", *_JOINT_BOUNDS, "arm joint angles (exact encoders)"),
    ObsField("gripper", ("gripper",), "-", "-", 0.0, 1.0, "gripper state at t, 0 open / 1 closed"),
    ObsField("gripper_next", ("gripper next",), "-", "-", 0.0, 1.0, "reference gripper flag at t + 1"),
    ObsField("X_R", _labels("X ", _R9), "{s}", "-", -1.0, 1.0, "believed T_se rotation, row-major"),
    ObsField("X_p", _labels("X p", _XYZ), "{s}", "m", -_INF, _INF, "believed T_se position"),
    ObsField("X_d_R", _labels("X_d ", _R9), "{s}", "-", -1.0, 1.0, "reference pose at t, rotation"),
    ObsField("X_d_p", _labels("X_d p", _XYZ), "{s}", "m", -_INF, _INF, "reference pose at t, position"),
    ObsField("X_d_next_R", _labels("X_d,next ", _R9), "{s}", "-", -1.0, 1.0, "X_d at t + 1, rotation"),
    ObsField("X_d_next_p", _labels("X_d,next p", _XYZ), "{s}", "m", -_INF, _INF, "X_d at t + 1, position"),
    ObsField("X_err_w", _labels("X_err w", _XYZ), "{e}", "rad", -_PI, _PI, "log(X^-1 X_d), angular part"),
    ObsField("X_err_v", _labels("X_err v", _XYZ), "{e}", "m", -_INF, _INF, "log(X^-1 X_d), linear part"),
    ObsField("integral_w", _labels("int w", _XYZ), "{e}", "rad s", -_INF, _INF, "sum of X_err dt, angular"),
    ObsField("integral_v", _labels("int v", _XYZ), "{e}", "m s", -_INF, _INF, "sum of X_err dt, linear"),
    ObsField("cube_p", _labels("cube p", _XYZ), "{e}", "m", -_INF, _INF, "TRUE cube centre in {e} (camera)"),
    ObsField("cube_R", _labels("cube R ", _AXES), "{e}", "-", -1.0, 1.0, "TRUE cube x and y axes in {e}"),
    ObsField("goal_p", _labels("goal p", _XYZ), "{e}", "m", -_INF, _INF, "TRUE goal centre in {e} (camera)"),
    ObsField("goal_R", _labels("goal R ", _AXES), "{e}", "-", -1.0, 1.0, "TRUE goal x and y axes in {e}"),
    ObsField("progress", ("t / T",), "-", "-", 0.0, 1.0, "time over the reference's duration, capped at 1"),
    ObsField("segment", _SEGMENTS, "-", "-", 0.0, 1.0, "one-hot reference segment of row t"),
)
"""The observation layout, block by block; the space, ``OBS_INDEX`` and the docs are built from it."""


_ENDS = tuple(accumulate(len(f.labels) for f in OBS_FIELDS))
OBS_INDEX: dict[str, slice] = {
    f.name: slice(end - len(f.labels), end) for f, end in zip(OBS_FIELDS, _ENDS, strict=True)
}
"""Slice of each ``OBS_FIELDS`` block in the flat observation."""
OBS_DIM: int = _ENDS[-1]
"""Length of the flat observation."""


def _bounds(which: str) -> Array:
    return np.concatenate(
        [np.broadcast_to(np.asarray(getattr(f, which), dtype=np.float64), len(f.labels)) for f in OBS_FIELDS]
    )


OBS_LOW: Array = _bounds("low")
"""(OBS_DIM,) lower bounds of the observation."""
OBS_HIGH: Array = _bounds("high")
"""(OBS_DIM,) upper bounds of the observation."""
