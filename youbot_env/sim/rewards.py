"""Reward terms of the pick-and-place env, as pure functions of batched arrays.

Two reward types share one set of events (capture, success, failure, joint-limit contact):

- ``"dense"``: the sum of the weighted terms of :func:`dense_terms`, each reported in ``info``
  under ``"reward_<name>"``::

      r = - w_tracking (|omega_err| + |v_err|)      true end-effector pose vs the reference
          + w_grasp [the gripper captured the cube this step]
          + w_place [success: the cube rests on its goal and the reference is done]
          - w_failure [closed on nothing, or dropped from height]
          - w_joint_limit (joints stopped at a bound this step)
          - w_action mean(a^2)                       the normalised action, in [-1, 1]^d

- ``"sparse"``: ``r = [success]``, 1 on the step that succeeds and 0 otherwise.

The goal-conditioned env uses :func:`goal_reward` instead, a function of the achieved and desired
cube poses only, so that hindsight relabelling (HER) can recompute it for any goal.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from youbot_env.core import validate as checks
from youbot_env.core.cube import PlaceTolerance
from youbot_env.core.params import CUBE_SIDE

Array = NDArray[np.float64]
RewardType = Literal["dense", "sparse"]
REWARD_TYPES: tuple[str, ...] = ("dense", "sparse")

GOAL_DIM: int = 5
"""Goal vector: cube centre (x, y, z) in {s}, m, then (cos 4 yaw, sin 4 yaw) (the cube's 90 deg symmetry)."""


@dataclass(frozen=True)
class RewardWeights:
    """Weights of the dense reward terms (all >= 0).

    Attributes:
        tracking: per rad + m of the true error twist, per step. An episode of ~2600 steps
            with the PI baseline's ~5 mm / 0.01 rad error costs about 40.
        grasp: bonus when the gripper captures the cube.
        place: bonus on success, larger than the whole tracking cost of a good episode.
        failure: penalty on closing on nothing or dropping the cube.
        joint_limit: penalty per arm joint stopped at a bound, per step.
        action: penalty per unit mean squared normalised action, per step.
    """

    tracking: float = 1.0
    grasp: float = 10.0
    place: float = 100.0
    failure: float = 50.0
    joint_limit: float = 0.1
    action: float = 0.01

    def __post_init__(self) -> None:
        for f in fields(self):
            weight = checks.number(getattr(self, f.name), f"reward_weights[{f.name!r}]", low=0.0)
            object.__setattr__(self, f.name, weight)

    @classmethod
    def from_mapping(cls, weights: Any) -> RewardWeights:
        """Build from None (the defaults), a ``RewardWeights`` or a mapping of some field names.

        Raises:
            TypeError: not a mapping, or a weight that is not a real number.
            ValueError: unknown names, or a weight that is NaN, inf or negative.
        """
        if weights is None:
            return cls()
        if isinstance(weights, cls):
            return weights
        if not isinstance(weights, Mapping):
            raise TypeError(
                f"reward_weights must be a mapping of term names to weights, got {weights!r} "
                f"({type(weights).__name__})"
            )
        unknown = sorted(str(k) for k in set(weights) - set(TERM_NAMES))
        if unknown:
            raise ValueError(f"unknown reward weight(s) {unknown}; allowed: {sorted(TERM_NAMES)}")
        return cls(**dict(weights))


TERM_NAMES: tuple[str, ...] = tuple(f.name for f in fields(RewardWeights))
"""Names of the dense terms, in ``info`` as ``"reward_<name>"``."""


def dense_terms(
    X_err_true: Array,
    captured: NDArray[np.bool_],
    success: NDArray[np.bool_],
    failure: NDArray[np.bool_],
    contacts: NDArray[np.integer],
    action: Array,
    weights: RewardWeights,
) -> dict[str, Array]:
    """The weighted dense terms, each (N,); their sum, in ``TERM_NAMES`` order, is the dense reward.

    The arithmetic is ``_engine_kernels.dense_terms_lane``, the one the engine's step kernel runs.

    Args:
        X_err_true: (N, 6) log(X_true^-1 X_d), the true end-effector error twist, rad and m.
        captured: (N,) the gripper captured the cube this step.
        success: (N,) the episode succeeded this step.
        failure: (N,) the gripper closed on nothing or dropped the cube this step.
        contacts: (N,) number of arm joints stopped at a bound this step.
        action: (N, d) the normalised action, in [-1, 1].
        weights: the term weights.

    Returns:
        {name: (N,) float64 signed contribution} for every name in ``TERM_NAMES``.

    Example:
        >>> t = dense_terms(np.zeros((1, 6)), np.array([True]), np.array([False]), np.array([False]),
        ...                 np.array([2]), np.zeros((1, 9)), RewardWeights())
        >>> float(t["grasp"][0]), float(t["joint_limit"][0])
        (10.0, -0.2)
    """
    from youbot_env.sim import _kernels as _engine_kernels  # the step kernel's lane function; imported here

    x = np.ascontiguousarray(X_err_true, dtype=np.float64)
    a = np.ascontiguousarray(action, dtype=np.float64)
    n = x.shape[0]
    out = np.empty((len(TERM_NAMES), n))
    w = np.array([getattr(weights, t) for t in TERM_NAMES])
    events = (np.ascontiguousarray(e, dtype=np.bool_) for e in (captured, success, failure))
    _engine_kernels.dense_terms_all(x, *events, np.ascontiguousarray(contacts, dtype=np.int64), a, w, out)
    return dict(zip(TERM_NAMES, out, strict=True))


def goal_vector(T_sc: Array, yaw: Array) -> Array:
    """The goal-space point of cube poses: centre (x, y, z), m, and (cos 4 yaw, sin 4 yaw).

    Args:
        T_sc: (N, 4, 4) cube frames in {s}.
        yaw: (N,) the cube's yaw (``cube.rest_yaw``), rad.

    Returns:
        (N, 5) goal vectors.
    """
    return np.concatenate([T_sc[:, :3, 3], np.cos(4.0 * yaw)[:, None], np.sin(4.0 * yaw)[:, None]], axis=1)


def goal_reward(achieved: Array, desired: Array, reward_type: RewardType, tol: PlaceTolerance) -> Array:
    """Reward of the goal-conditioned env, from the cube's achieved and desired goal vectors only.

    ``"sparse"`` (Fetch style): 0 when the cube centre is within ``tol.position`` of the desired
    centre (z included, so a cube lifted off the floor is not there) and its yaw modulo 90 deg
    within ``tol.yaw``, else -1. ``"dense"``: ``-(position error + (CUBE_SIDE / 2) yaw error)``,
    m: the yaw error counted as the displacement of a face centre it causes.

    Args:
        achieved: (..., 5) achieved goal vectors.
        desired: (..., 5) desired goal vectors.
        reward_type: ``"sparse"`` or ``"dense"``.
        tol: place tolerances.

    Returns:
        (...) float64 rewards.

    Raises:
        ValueError: goals that are not finite (..., 5) arrays, batches that do not broadcast, or
            an unknown ``reward_type`` (a TypeError when it is not a string).

    Example:
        >>> g = np.array([0.0, -1.0, 0.025, 1.0, 0.0])
        >>> tol = PlaceTolerance()
        >>> float(goal_reward(g, g, "sparse", tol)), float(goal_reward(g + 0.1, g, "sparse", tol))
        (0.0, -1.0)
    """
    checks.choice(reward_type, "reward_type", REWARD_TYPES)
    a = checks.as_array(achieved, "achieved_goal", (GOAL_DIM,))
    d = checks.as_array(desired, "desired_goal", (GOAL_DIM,))
    try:
        np.broadcast_shapes(a.shape, d.shape)
    except ValueError:
        raise ValueError(
            f"achieved_goal and desired_goal must have broadcastable shapes (..., {GOAL_DIM}), "
            f"got {a.shape} and {d.shape}"
        ) from None
    pos = np.linalg.norm(a[..., :3] - d[..., :3], axis=-1)
    # |yaw_a - yaw_d| modulo 90 deg, in [0, pi/4], from the unit vectors (cos 4 yaw, sin 4 yaw)
    cross = a[..., 4] * d[..., 3] - a[..., 3] * d[..., 4]
    dot = a[..., 3] * d[..., 3] + a[..., 4] * d[..., 4]
    yaw = np.abs(np.arctan2(cross, dot)) / 4.0
    if reward_type == "sparse":
        return np.where((pos > tol.position) | (yaw > tol.yaw), -1.0, 0.0)
    return -(pos + 0.5 * CUBE_SIDE * yaw)
