"""Every setting of the pick-and-place engine and envs, validated in one place (no Gymnasium here).

:class:`EngineConfig` holds what is fixed for the life of an engine, :class:`EpisodeRanges` where
random episodes start, :func:`validate_options` checks ``reset(options=...)``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from youbot_env.core import validate as checks
from youbot_env.core.cases import CASES
from youbot_env.core.control import Controller
from youbot_env.core.cube import GraspTolerance, PlaceTolerance
from youbot_env.core.params import ARM, JOINT_LIMITS, N_CONFIG, N_CONTROLS, WORKSPACE_RADIUS
from youbot_env.core.task import MIN_CUBE_SEPARATION, Task
from youbot_env.sim import perturb, rewards

Array = NDArray[np.float64]
_INF = float("inf")
_PI = float(np.pi)
ControlMode = Literal["speeds", "twist"]
CONTROL_MODES: tuple[str, ...] = ("speeds", "twist")

DEFAULT_KP: float = CASES["best"].kp
"""Proportional gain of the env's PI settings: the capstone ``best`` case's, 1/s."""
DEFAULT_KI: float = CASES["best"].ki
"""Integral gain of the env's PI settings: the capstone ``best`` case's, 1/s^2."""

# --- configuration ------------------------------------------------------------------------


def _pair(value: Any, name: str, *, lo: float = -_INF) -> tuple[float, float]:
    a = checks.as_array(value, name, (2,), batch=False)
    if a[0] > a[1] or a[0] < lo:
        raise ValueError(f"{name} must be (min, max) with {lo:g} <= min <= max, got {tuple(a)}")
    return float(a[0]), float(a[1])


def _box(value: Any, name: str) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    a = checks.as_array(value, name, (2, 3), batch=False)
    if np.any(a[0] > a[1]):
        raise ValueError(
            f"{name} must be ((x, y, theta) low, (x, y, theta) high) with low <= high, got {a.tolist()}"
        )
    return (float(a[0, 0]), float(a[0, 1]), float(a[0, 2])), (float(a[1, 0]), float(a[1, 1]), float(a[1, 2]))


@dataclass(frozen=True)
class EpisodeRanges:
    """Where a random episode starts: cube poses and the robot's initial error.

    Attributes:
        cube_initial: ((x, y, theta) low, (x, y, theta) high) of the true cube start, m, m, rad.
        cube_goal: the same for the cube goal.
        initial_error_angle: (min, max) rotation angle between the robot's first gripper pose and
            the reference's first pose, rad (the capstone asks for >= 30 deg).
        initial_error_distance: (min, max) distance between their origins, m (capstone: >= 0.2).
    """

    cube_initial: tuple[tuple[float, float, float], tuple[float, float, float]] = (
        (0.75, -0.25, -_PI / 4),
        (1.25, 0.25, _PI / 4),
    )
    cube_goal: tuple[tuple[float, float, float], tuple[float, float, float]] = (
        (-0.25, -1.25, -_PI / 2 - _PI / 4),
        (0.25, -0.75, -_PI / 2 + _PI / 4),
    )
    initial_error_angle: tuple[float, float] = (float(np.radians(30.0)), float(np.radians(60.0)))
    initial_error_distance: tuple[float, float] = (0.2, 0.4)

    def __post_init__(self) -> None:
        object.__setattr__(self, "cube_initial", _box(self.cube_initial, "cube_initial_range"))
        object.__setattr__(self, "cube_goal", _box(self.cube_goal, "cube_goal_range"))
        (a_lo, a_hi), (b_lo, b_hi) = (np.asarray(b)[:, :2] for b in (self.cube_initial, self.cube_goal))
        gap = float(np.linalg.norm(np.maximum(0.0, np.maximum(a_lo - b_hi, b_lo - a_hi))))
        if gap < MIN_CUBE_SEPARATION:
            raise ValueError(
                f"cube_initial_range and cube_goal_range must keep start and goal >= {MIN_CUBE_SEPARATION} m "
                f"apart (the cubes would overlap), but their (x, y) boxes come within {gap:.3f} m"
            )
        angle = _pair(self.initial_error_angle, "initial_error_angle", lo=0.0)
        if angle[1] > _PI:
            raise ValueError(f"initial_error_angle must lie within [0, pi] rad, got {angle}")
        object.__setattr__(self, "initial_error_angle", angle)
        object.__setattr__(
            self,
            "initial_error_distance",
            _pair(self.initial_error_distance, "initial_error_distance", lo=0.0),
        )


@dataclass(frozen=True)
class EngineConfig:
    """Everything fixed for the life of an engine (one value for all lanes).

    Attributes:
        controller: the PI settings: gains, joint-limit method and limits, speed limit, rcond.
            The env does not run it; the PI policy and the ``"twist"`` mode read it.
        control_mode: ``"speeds"`` (9 normalised wheel and joint speeds) or ``"twist"`` (a
            normalised body twist of {e}).
        max_angular_speed: twist-mode scale of the angular part, rad/s.
        max_linear_speed: twist-mode scale of the linear part, m/s.
        perturbation: the perturbation magnitudes.
        ranges: where random episodes start.
        reward_type: ``"dense"`` or ``"sparse"``.
        reward_weights: weights of the dense terms.
        max_episode_steps: cap on every episode's step limit, or None (see ``episode_limit``).
        episode_margin: steps allowed after the reference ends (see ``episode_limit``).
        grasp_tolerance: the cube model's capture tolerances.
        place_tolerance: the cube model's place tolerances.
    """

    controller: Controller = field(default_factory=lambda: Controller.from_gains(DEFAULT_KP, DEFAULT_KI))
    control_mode: ControlMode = "speeds"
    max_angular_speed: float = 1.0
    max_linear_speed: float = 0.5
    perturbation: perturb.Perturbation = perturb.NOMINAL
    ranges: EpisodeRanges = field(default_factory=EpisodeRanges)
    reward_type: rewards.RewardType = "dense"
    reward_weights: rewards.RewardWeights = field(default_factory=rewards.RewardWeights)
    max_episode_steps: int | None = None
    episode_margin: int = 100
    grasp_tolerance: GraspTolerance = field(default_factory=GraspTolerance)
    place_tolerance: PlaceTolerance = field(default_factory=PlaceTolerance)

    def __post_init__(self) -> None:
        if self.control_mode not in CONTROL_MODES:
            raise ValueError(f"control_mode must be one of {CONTROL_MODES}, got {self.control_mode!r}")
        if self.reward_type not in rewards.REWARD_TYPES:
            raise ValueError(f"reward_type must be one of {rewards.REWARD_TYPES}, got {self.reward_type!r}")
        object.__setattr__(
            self, "max_angular_speed", checks.positive(self.max_angular_speed, "max_angular_speed")
        )
        object.__setattr__(
            self, "max_linear_speed", checks.positive(self.max_linear_speed, "max_linear_speed")
        )
        if self.max_episode_steps is not None:
            object.__setattr__(
                self, "max_episode_steps", _count(self.max_episode_steps, "max_episode_steps", 1)
            )
        object.__setattr__(self, "episode_margin", _count(self.episode_margin, "episode_margin", 0))

    def episode_limit(self, reference_rows: npt.ArrayLike) -> NDArray[np.int64]:
        """Step limit of episodes whose references have ``reference_rows`` rows.

        The env's own limit is the step after which the reference has run ``episode_margin``
        steps past its last row: rows - 1 + ``episode_margin``. ``max_episode_steps`` caps it, so
        the episode is truncated at the step Gymnasium's ``TimeLimit(max_episode_steps)`` over
        the uncapped env would truncate it.

        Args:
            reference_rows: (k,) row counts of the episodes' references.

        Returns:
            (k,) int64 step limits.
        """
        own = np.asarray(reference_rows, dtype=np.int64) - 1 + self.episode_margin
        return own if self.max_episode_steps is None else np.minimum(own, self.max_episode_steps)

    @property
    def action_dim(self) -> int:
        """9 in ``"speeds"`` mode, 6 in ``"twist"`` mode."""
        return N_CONTROLS if self.control_mode == "speeds" else 6

    @property
    def speed_vector(self) -> Array:
        """(9,) the speed limit of each wheel and joint, rad/s."""
        return np.array(
            np.broadcast_to(np.asarray(self.controller.speed_limit, dtype=np.float64), (N_CONTROLS,))
        )

    @property
    def twist_scale(self) -> Array:
        """(6,) twist-mode scale (rad/s x 3, m/s x 3): action 1 means this twist component."""
        return np.repeat([self.max_angular_speed, self.max_linear_speed], 3)

    @property
    def action_scale(self) -> Array:
        """(action_dim,) physical value of action +1 in each component."""
        return self.speed_vector if self.control_mode == "speeds" else self.twist_scale


def _count(value: Any, name: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"{name} must be an int >= {minimum}, got {value!r}")
    return int(value)


OPTION_KEYS: tuple[str, ...] = ("cube_initial", "cube_goal", "initial_config")
"""Keys ``reset(options=...)`` accepts."""


def validate_options(options: Mapping[str, Any] | None) -> dict[str, Any]:
    """Check ``reset`` options and convert them to float arrays.

    Args:
        options: None, or a mapping with any of ``cube_initial`` (x, y, theta), ``cube_goal``
            (x, y, theta) (m, m, rad) and ``initial_config`` (12,) (phi, x, y, J1..J5, W1..W4).

    Returns:
        {key: validated value}.

    Raises:
        ValueError: not a mapping, an unknown key, a wrong shape, a non-finite value, a cube out
            of the workspace or arm joints outside ``JOINT_LIMITS``.
    """
    if options is None:
        return {}
    if not isinstance(options, Mapping):
        raise ValueError(f"options must be a dict or None, got {type(options).__name__}")
    unknown = sorted(set(options) - set(OPTION_KEYS))
    if unknown:
        raise ValueError(f"unknown reset option(s) {unknown}; allowed: {list(OPTION_KEYS)}")
    out: dict[str, Any] = {}
    for key in ("cube_initial", "cube_goal"):
        if key in options:
            a = checks.as_array(options[key], key, (3,), batch=False)
            r = float(np.hypot(a[0], a[1]))
            if r > WORKSPACE_RADIUS:
                raise ValueError(
                    f"{key} is out of reach: its centre is {r:.2f} m from the origin; "
                    f"allowed |(x, y)| <= {WORKSPACE_RADIUS} m"
                )
            out[key] = (float(a[0]), float(a[1]), float(a[2]))
    if "cube_initial" in out and "cube_goal" in out:
        Task(cube_initial=out["cube_initial"], cube_goal=out["cube_goal"])  # overlap check
    if "initial_config" in options:
        q = checks.as_array(options["initial_config"], "initial_config", (N_CONFIG,), batch=False).copy()
        theta = q[ARM]
        bad = (theta < JOINT_LIMITS.lower) | (theta > JOINT_LIMITS.upper)
        if np.any(bad):
            j = int(np.flatnonzero(bad)[0])
            raise ValueError(
                f"initial_config J{j + 1} = {theta[j]:.4f} rad is outside its joint limits "
                f"[{JOINT_LIMITS.lower[j]}, {JOINT_LIMITS.upper[j]}]"
            )
        out["initial_config"] = q
    return out


__all__ = [
    "CONTROL_MODES",
    "DEFAULT_KI",
    "DEFAULT_KP",
    "OPTION_KEYS",
    "ControlMode",
    "EngineConfig",
    "EpisodeRanges",
    "validate_options",
]
