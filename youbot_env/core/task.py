"""The pick-and-place task: cube poses, grasp frames and their validation.

A cube pose is given as (x, y, theta) on the floor: position of its centre in {s} (m) and yaw
about z (rad). ``T_sc`` is its (4, 4) frame, centre at z = CUBE_SIDE / 2.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from youbot_env.core import _kernels as K
from youbot_env.core import validate as checks
from youbot_env.core.params import (
    CUBE_GOAL,
    CUBE_INITIAL,
    CUBE_SIDE,
    GRASP_PITCH,
    STANDOFF_HEIGHT,
    T_SE_INITIAL_REFERENCE,
    WORKSPACE_RADIUS,
)

Array = NDArray[np.float64]

MIN_CUBE_SEPARATION: float = 2.0 * CUBE_SIDE
"""Start and goal centres closer than this (m) would make the cubes overlap (or nearly)."""


def cube_pose(x: float, y: float, theta: float) -> Array:
    """Frame of a cube resting on the floor.

    Args:
        x: centre x in {s}, m.
        y: centre y in {s}, m.
        theta: yaw about the {s} z axis, rad.

    Returns:
        (4, 4) T_sc with the centre at z = CUBE_SIDE / 2.

    Raises:
        TypeError: an argument that is not a real number.
        ValueError: NaN or inf.

    Example:
        >>> cube_pose(1.0, 0.0, 0.0)[:3, 3]
        array([1.   , 0.   , 0.025])
    """
    xyt = [[checks.number(v, n) for v, n in ((x, "x"), (y, "y"), (theta, "theta"))]]
    out = np.empty((1, 4, 4))
    K.floor_frames_all(np.array(xyt, dtype=np.float64), out)  # the cube model's frame
    return out[0]


def grasp_frames(pitch: float = GRASP_PITCH, standoff_height: float = STANDOFF_HEIGHT) -> tuple[Array, Array]:
    """Gripper frames relative to the cube: T_ce,grasp and T_ce,standoff.

    {e} is turned by ``pitch`` about the cube's y axis, so its z axis (the approach direction)
    points down and forward and its y axis (the fingers' closing direction) is the cube's y axis.

    Args:
        pitch: rotation about the cube's y axis, rad; pi points the gripper straight down,
            3 pi / 4 tilts it 45 deg.
        standoff_height: height of the standoff above the grasp along the cube z axis, m (> 0).

    Returns:
        (T_ce_grasp, T_ce_standoff), each (4, 4), {e} in the cube frame {c}.

    Raises:
        TypeError: an argument that is not a real number.
        ValueError: a non-finite pitch, a standoff height <= 0 or non-finite.
    """
    pitch = checks.number(pitch, "pitch")
    standoff_height = checks.number(standoff_height, "standoff_height", low=0.0, open_low=True)
    c, s = np.cos(pitch), np.sin(pitch)
    grasp = np.array([[c, 0.0, s, 0.0], [0.0, 1.0, 0.0, 0.0], [-s, 0.0, c, 0.0], [0.0, 0.0, 0.0, 1.0]])
    standoff = grasp.copy()
    standoff[2, 3] = standoff_height
    return grasp, standoff


def check_reach(name: str, xyt: NDArray[np.float64]) -> None:
    """Check that the cube centre (x, y, theta) ``xyt`` (3,) lies within WORKSPACE_RADIUS of the origin.

    Raises:
        ValueError: out of reach (the message names ``name`` and the distance).
    """
    r = float(np.hypot(xyt[0], xyt[1]))
    if r > WORKSPACE_RADIUS:
        raise ValueError(
            f"{name} is out of reach: its centre is {r:.3g} m from the origin; "
            f"allowed |(x, y)| <= {WORKSPACE_RADIUS} m"
        )


def check_tasks(starts: Array, goals: Array) -> None:
    """The workspace rule of a task, for k (start, goal) pairs at once (``Task`` runs it for one).

    A cube centre must lie within WORKSPACE_RADIUS of the origin, and the start and goal centres
    at least MIN_CUBE_SEPARATION apart. Checked in that order (start, goal, separation) for
    each pair, first pair first.

    Args:
        starts: (k, 3) or (3,) cube starts (x, y, theta), m, m, rad.
        goals: the cube goals (x, y, theta), the same shape.

    Raises:
        TypeError: non-numeric inputs.
        ValueError: not finite, shapes other than (k, 3) / (3,) or not the same; then the first
            pair that breaks the rule, with its numbers.
    """
    s, g = checks.array(starts, "starts", (3,)), checks.array(goals, "goals", (3,))
    if s.shape != g.shape or s.ndim > 2:
        raise ValueError(f"starts and goals must both be (k, 3) or (3,), got {s.shape} and {g.shape}")
    s, g = s.reshape(-1, 3), g.reshape(-1, 3)
    far = np.maximum(np.hypot(s[:, 0], s[:, 1]), np.hypot(g[:, 0], g[:, 1])) > WORKSPACE_RADIUS
    gap = np.hypot(s[:, 0] - g[:, 0], s[:, 1] - g[:, 1])
    bad = np.flatnonzero(far | (gap < MIN_CUBE_SEPARATION))
    if not bad.size:
        return
    i = bad[0]
    check_reach("cube_initial", s[i])
    check_reach("cube_goal", g[i])
    raise ValueError(
        f"cube_initial and cube_goal overlap: centres {gap[i]:.3f} m apart, need >= {MIN_CUBE_SEPARATION} m"
    )


@dataclass(frozen=True)
class Task:
    """One pick-and-place task, validated on construction.

    Attributes:
        cube_initial: (x, y, theta) of the cube's start, m, m, rad.
        cube_goal: (x, y, theta) of the cube's goal, m, m, rad.
        T_se_initial: (4, 4) first pose of the reference trajectory, {e} in {s}.
        T_ce_grasp: (4, 4) {e} in {c} at the grasp.
        T_ce_standoff: (4, 4) {e} in {c} at the standoff above the grasp.

    Raises:
        TypeError: a field that is not real numbers (None, strings, bools, objects).
        ValueError: a wrong shape, NaN or inf, the rule of ``check_tasks`` broken, or a frame not in
            SE(3) within ``validate.POSE_TOL``.
    """

    cube_initial: tuple[float, float, float] = CUBE_INITIAL
    cube_goal: tuple[float, float, float] = CUBE_GOAL
    T_se_initial: Array = field(default_factory=lambda: T_SE_INITIAL_REFERENCE.copy())
    T_ce_grasp: Array = field(default_factory=lambda: grasp_frames()[0])
    T_ce_standoff: Array = field(default_factory=lambda: grasp_frames()[1])

    def __post_init__(self) -> None:
        for name in ("cube_initial", "cube_goal"):
            xyt = checks.array(getattr(self, name), name, (3,), batch=False)
            object.__setattr__(self, name, tuple(float(v) for v in xyt))
        check_tasks(np.array([self.cube_initial]), np.array([self.cube_goal]))
        for name in ("T_se_initial", "T_ce_grasp", "T_ce_standoff"):
            object.__setattr__(self, name, checks.transform(getattr(self, name), name, batch=False))

    @property
    def T_sc_initial(self) -> Array:
        """(4, 4) the cube's start frame in {s}."""
        return cube_pose(*self.cube_initial)

    @property
    def T_sc_final(self) -> Array:
        """(4, 4) the cube's goal frame in {s}."""
        return cube_pose(*self.cube_goal)


__all__ = ["MIN_CUBE_SEPARATION", "Task", "check_reach", "check_tasks", "cube_pose", "grasp_frames"]
