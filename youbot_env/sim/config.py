"""Every setting of the pick-and-place engine and envs, validated in one place (no Gymnasium here).

:class:`EnvConfig` holds every env keyword argument and :class:`EngineConfig` is derived from it;
``NOMINAL``, ``PERTURBED`` and ``HARD`` are the registered ids' settings.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, fields, replace
from functools import cached_property, partial
from operator import attrgetter
from typing import Any, ClassVar

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from youbot_env.core import validate as checks
from youbot_env.core.cases import CASES
from youbot_env.core.control import JOINT_LIMIT_METHODS, Controller, gain_matrix
from youbot_env.core.cube import GraspTolerance, PlaceTolerance
from youbot_env.core.params import ARM, JOINT_LIMITS, N_CONFIG, N_CONTROLS, SPEED_LIMIT, WORKSPACE_RADIUS
from youbot_env.core.task import MIN_CUBE_SEPARATION, Task, check_reach
from youbot_env.sim import perturb, rewards

Array = NDArray[np.float64]
_INF = float("inf")
_PI = float(np.pi)
CONTROL_MODES: tuple[str, ...] = ("speeds", "twist")

DEFAULT_KP: float = CASES["best"].kp
"""Proportional gain of the env's PI settings: the capstone ``best`` case's, 1/s."""
DEFAULT_KI: float = CASES["best"].ki
"""Integral gain of the env's PI settings: the capstone ``best`` case's, 1/s^2."""


def _real(value: Any, name: str, allowed: str) -> Any:
    """``value`` after checking it is a real number or an array-like of real numbers.

    Raises:
        TypeError: a string, a bool, None, or an array-like of anything but ints and floats
            (a ragged nesting passes: the shape check that follows names it).
    """
    try:
        kind = np.asarray(value).dtype.kind
    except (TypeError, ValueError):  # a ragged nesting: the caller's shape check says so
        return value
    if isinstance(value, (str, bytes, bool)) or kind not in "fiu":
        raise TypeError(f"{name} must be {allowed} of real numbers, got {value!r} ({type(value).__name__})")
    return value


def _pair(value: Any, name: str, *, lo: float = -_INF) -> tuple[float, float]:
    a = checks.as_array(_real(value, name, "(min, max)"), name, (2,), batch=False)
    if a[0] > a[1] or a[0] < lo:
        raise ValueError(f"{name} must be (min, max) with {lo:g} <= min <= max, got {tuple(a.tolist())}")
    return float(a[0]), float(a[1])


def _box(value: Any, name: str) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    a = _real(value, name, "((x, y, theta) low, (x, y, theta) high)")
    a = checks.as_array(a, name, (2, 3), batch=False)
    if np.any(a[0] > a[1]):
        raise ValueError(
            f"{name} must be ((x, y, theta) low, (x, y, theta) high) with low <= high, got {a.tolist()}"
        )
    far = float(np.hypot(np.abs(a[:, 0]).max(), np.abs(a[:, 1]).max()))
    if far > WORKSPACE_RADIUS:
        raise ValueError(
            f"{name} must keep the cube within |(x, y)| <= {WORKSPACE_RADIUS} m of the origin (the "
            f"workspace), but its (x, y) box reaches {far:.2f} m, got {a.tolist()}"
        )
    return (float(a[0, 0]), float(a[0, 1]), float(a[0, 2])), (float(a[1, 0]), float(a[1, 1]), float(a[1, 2]))


@dataclass(frozen=True)
class EpisodeRanges:
    """Where a random episode starts: cube poses and the robot's initial error.

    Attributes: the ``EnvConfig`` fields ``cube_initial_range``, ``cube_goal_range``,
    ``initial_error_angle`` and ``initial_error_distance``, in that order (units and docs there).
    The default initial error is the capstone's (>= 30 deg and >= 0.2 m).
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
        put = partial(object.__setattr__, self)
        put("cube_initial", _box(self.cube_initial, "cube_initial_range"))
        put("cube_goal", _box(self.cube_goal, "cube_goal_range"))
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
        put("initial_error_angle", angle)
        put("initial_error_distance", _pair(self.initial_error_distance, "initial_error_distance", lo=0.0))


MAX_STEPS: int = 10**9
"""Largest ``max_episode_steps`` and ``episode_margin`` (115 simulated days; int64 arithmetic stays exact)."""


def _count(value: Any, name: str, minimum: int, maximum: int = MAX_STEPS) -> int:
    """``value`` as an int in [minimum, maximum] (TypeError for a non-integer, ValueError out of range)."""
    return checks.integer(value, name, low=minimum, high=maximum)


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
        TypeError: not a mapping, or a value that is not numbers (a string, None, ...).
        ValueError: an unknown key, a wrong shape, a non-finite value, a cube or the chassis
            out of the workspace, overlapping cubes or arm joints outside ``JOINT_LIMITS``.
    """
    if options is None:
        return {}
    if not isinstance(options, Mapping):
        raise TypeError(f"options must be a dict or None, got {options!r} ({type(options).__name__})")
    unknown = sorted(str(k) for k in set(options) - set(OPTION_KEYS))
    if unknown:
        raise ValueError(f"unknown reset option(s) {unknown}; allowed: {list(OPTION_KEYS)}")
    out: dict[str, Any] = {}
    for key in ("cube_initial", "cube_goal"):
        if key in options:
            a = checks.as_array(_real(options[key], key, "(x, y, theta)"), key, (3,), batch=False)
            check_reach(key, a)
            out[key] = (float(a[0]), float(a[1]), float(a[2]))
    if "cube_initial" in out and "cube_goal" in out:
        Task(cube_initial=out["cube_initial"], cube_goal=out["cube_goal"])  # overlap check
    if "initial_config" in options:
        q = _real(options["initial_config"], "initial_config", "(12,) (phi, x, y, J1..J5, W1..W4)")
        q = checks.as_array(q, "initial_config", (N_CONFIG,), batch=False).copy()
        r = float(np.hypot(q[1], q[2]))
        if r > WORKSPACE_RADIUS:
            raise ValueError(
                f"initial_config puts the chassis out of the workspace: (x, y) is {r:.2f} m from the "
                f"origin; allowed |(x, y)| <= {WORKSPACE_RADIUS} m"
            )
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


OBS_DTYPES: tuple[str, ...] = ("float32", "float64")
"""Observation dtypes the envs offer."""
MIN_RENDER_SIZE: int = 16
"""Smallest frame width and height, px."""
MAX_RENDER_SIZE: int = 4096
"""Largest frame width and height, px (a 4096 x 4096 frame is 50 MB)."""
_RANGES = EpisodeRanges()
_RANGE_FIELDS = ("cube_initial_range", "cube_goal_range", "initial_error_angle", "initial_error_distance")
"""The ``EnvConfig`` names of ``EpisodeRanges``'s fields, in its order."""
_PERTURBATION_FIELDS: tuple[str, ...] = tuple(f.name for f in fields(perturb.Perturbation))


def _setting(default: Any, unit: str, doc: str) -> Any:
    """A field of ``EnvConfig``: its default, its unit and its one-line description (metadata)."""
    return field(default=default, metadata={"unit": unit, "doc": doc})


def _gain(value: Any, name: str) -> Any:
    gain_matrix(_real(value, name, "a scalar, 6 values or a 6x6 matrix"), name)  # the controller's check
    return _plain(value)


def _plain(value: Any) -> Any:
    """A scalar as a float, an array-like as nested tuples of floats (hashable, readable, picklable)."""
    a = np.asarray(value, dtype=np.float64)
    return float(a) if a.ndim == 0 else tuple(_plain(v) for v in a)


@dataclass(frozen=True)
class EnvConfig:
    """Every keyword argument of the pick-and-place envs: one frozen, validated record.

    ``YoubotPickAndPlaceEnv(**kwargs)``, ``gym.make(id, **kwargs)``, the vector env and the SB3
    adapter build one with :meth:`from_mapping`, which also validates a YAML ``env_kwargs``
    mapping the same way; :meth:`engine_config` turns it into the engine's settings. Each field's
    default, unit and description (``dataclasses.fields(EnvConfig)[i].metadata``) are the env
    docstring's Arguments table (:func:`arguments_table`). Values are validated and normalised
    at construction (array-likes become tuples of floats), so equal settings compare equal.

    >>> cfg = EnvConfig.from_mapping({"reward_weights": {"joint_limit": 1.0}}, base=PERTURBED)
    >>> cfg.reward_weights["joint_limit"], cfg.wheel_slip, cfg.engine_config().action_dim
    (1.0, 0.02, 9)
    >>> EnvConfig(kp=[4.0] * 6).overrides()
    {'kp': (4.0, 4.0, 4.0, 4.0, 4.0, 4.0)}

    Raises:
        TypeError: a value of the wrong kind (a string for a number, a float for an int, ...).
        ValueError: a bad value (NaN, inf, out of range, a wrong shape, an unknown name);
            every message names the field, what came and what is allowed.
    """

    control_mode: str = _setting(
        "speeds", "-", '``"speeds"``: 9 wheel and joint speeds; ``"twist"``: a 6-D body twist of {e}'
    )
    reward_type: str = _setting("dense", "-", '``"dense"`` (weighted terms) or ``"sparse"`` (1 on success)')
    reward_weights: Mapping[str, float] | None = _setting(
        None, "-", "dense weights by term name (``rewards.TERM_NAMES``); None: ``rewards.RewardWeights()``"
    )
    kp: float | tuple[float, ...] = _setting(
        DEFAULT_KP,
        "1/s",
        "PI proportional gain read by the PI policy: scalar, (6,) or 6x6 (capstone ``best``)",
    )
    ki: float | tuple[float, ...] = _setting(DEFAULT_KI, "1/s^2", "PI integral gain read by the PI policy")
    speed_limit: float | tuple[float, ...] = _setting(
        SPEED_LIMIT, "rad/s", "wheel and joint speed bound, scalar or (9,); action 1 in speeds mode"
    )
    joint_limit_method: str = _setting(
        Controller.method,
        "-",
        "J_e solve of the twist mode and the PI policy: " + ", ".join(JOINT_LIMIT_METHODS),
    )
    max_angular_speed: float = _setting(1.0, "rad/s", "twist mode: angular speed of action 1")
    max_linear_speed: float = _setting(0.5, "m/s", "twist mode: linear speed of action 1")
    cube_initial_range: tuple[tuple[float, float, float], tuple[float, float, float]] = _setting(
        _RANGES.cube_initial, "m, m, rad", "low and high (x, y, theta) of the random true cube start"
    )
    cube_goal_range: tuple[tuple[float, float, float], tuple[float, float, float]] = _setting(
        _RANGES.cube_goal, "m, m, rad", "low and high (x, y, theta) of the random cube goal"
    )
    initial_error_angle: tuple[float, float] = _setting(
        _RANGES.initial_error_angle, "rad", "min, max angle of the first gripper pose from the reference's"
    )
    initial_error_distance: tuple[float, float] = _setting(
        _RANGES.initial_error_distance,
        "m",
        "min, max distance of the first gripper pose from the reference's",
    )
    wheel_slip: float = _setting(0.0, "-", "largest per-wheel slip fraction, in [0, 1) (``perturb``)")
    chassis_noise: float = _setting(0.0, "m/s", "std of the per-step chassis twist noise")
    actuator_lag: float = _setting(0.0, "s", "largest first-order speed-loop time constant")
    speed_noise: float = _setting(0.0, "-", "std of the per-step multiplicative speed noise")
    cube_position_error: float = _setting(0.0, "m", "std of the believed-vs-true cube start x and y")
    cube_yaw_error: float = _setting(0.0, "rad", "std of the believed-vs-true cube start yaw")
    slip_gain: float = _setting(
        0.0, "-", "largest k of the wheel slip that grows with speed, s_i + k abs(u_i) / u_max (``perturb``)"
    )
    grasp_friction: float = _setting(
        0.0, "m/s^2", "grasp friction reserve, drawn U(1, 2) x this; the cube slides beyond it; 0: rigid"
    )
    camera_half_angle: float = _setting(
        _PI, "rad", "half-angle of the wrist camera's view cone about z_e, in (0, pi]; pi: no limit"
    )
    camera_range: tuple[float, float] = _setting(
        (0.0, _INF), "m", "(min, max) distance from {e} at which the camera sees an object"
    )
    camera_occlusion: bool = _setting(False, "-", "the camera does not see the cube while it is grasped")
    camera_latency: int = _setting(
        0, "steps", "largest camera latency, drawn U{0..this} per episode; <= ``perturb.CAMERA_LATENCY_CAP``"
    )
    camera_dropout: float = _setting(
        0.0, "-", "largest frame-drop probability, drawn U(0, this) per episode, in [0, 1]"
    )
    max_episode_steps: int | None = _setting(
        None, "steps", "cap on the step limit, as Gymnasium's ``TimeLimit`` (see Episode End); None: none"
    )
    episode_margin: int = _setting(
        100, "steps", "the env's own limit: truncated this many steps after the reference's last row"
    )
    obs_dtype: str = _setting(
        "float32", "-", '``"float32"``, or ``"float64"`` (the PI policy then reproduces ``run_capstone``)'
    )
    render_width: int = _setting(480, "px", "frame width")
    render_height: int = _setting(480, "px", "frame height")

    def __post_init__(self) -> None:
        put = partial(object.__setattr__, self)
        checks.choice(self.control_mode, "control_mode", CONTROL_MODES)
        checks.choice(self.reward_type, "reward_type", rewards.REWARD_TYPES)
        checks.choice(self.joint_limit_method, "joint_limit_method", JOINT_LIMIT_METHODS)
        checks.choice(self.obs_dtype, "obs_dtype", OBS_DTYPES)
        put("kp", _gain(self.kp, "kp"))
        put("ki", _gain(self.ki, "ki"))
        limit = _real(self.speed_limit, "speed_limit", "a scalar or 9 values")
        put("speed_limit", _plain(checks.speed_bound(limit, "speed_limit")))
        for name in ("max_angular_speed", "max_linear_speed"):
            put(name, checks.number(getattr(self, name), name, low=0.0, open_low=True))
        for name, f in zip(_RANGE_FIELDS, fields(EpisodeRanges), strict=True):
            put(name, getattr(self.ranges, f.name))  # validated and normalised there
        for name in _PERTURBATION_FIELDS:
            put(name, getattr(self.perturbation, name))
        if self.reward_weights is not None:
            put("reward_weights", asdict(rewards.RewardWeights.from_mapping(self.reward_weights)))
        if self.max_episode_steps is not None:
            put("max_episode_steps", _count(self.max_episode_steps, "max_episode_steps", 1))
        put("episode_margin", _count(self.episode_margin, "episode_margin", 0))
        put("render_width", _count(self.render_width, "render_width", MIN_RENDER_SIZE, MAX_RENDER_SIZE))
        put("render_height", _count(self.render_height, "render_height", MIN_RENDER_SIZE, MAX_RENDER_SIZE))

    @classmethod
    def from_mapping(
        cls, values: Mapping[str, Any] | None = None, base: EnvConfig | None = None
    ) -> EnvConfig:
        """The config of keyword arguments (a YAML ``env_kwargs`` mapping reads the same).

        Args:
            values: field name -> value; None or {}: ``base`` itself.
            base: the config the values override; None: the defaults.

        Raises:
            TypeError: a name that is not a field (the allowed names are listed), ``values`` not a
                mapping, ``base`` not an ``EnvConfig``, or a value of the wrong kind.
            ValueError: a bad value.
        """
        if base is not None and not isinstance(base, EnvConfig):
            raise TypeError(f"config must be an EnvConfig or None, got {base!r} ({type(base).__name__})")
        if values is None:
            values = {}
        if not isinstance(values, Mapping):
            raise TypeError(
                "env arguments must be a mapping of names to values, "
                f"got {values!r} ({type(values).__name__})"
            )
        unknown = sorted(str(k) for k in set(values) - set(FIELD_NAMES))
        if unknown:
            raise TypeError(f"unknown env argument(s) {unknown}; allowed: {list(FIELD_NAMES)}")
        if base is None:
            return cls(**values)
        return replace(base, **values) if values else base

    def overrides(self) -> dict[str, Any]:
        """The fields that differ from the defaults, in field order (e.g. a registered id's kwargs)."""
        return {f.name: getattr(self, f.name) for f in fields(self) if getattr(self, f.name) != f.default}

    @cached_property
    def controller(self) -> Controller:
        """The PI settings: ``kp``, ``ki``, ``joint_limit_method``, ``speed_limit``."""
        return Controller.from_gains(
            self.kp, self.ki, method=self.joint_limit_method, speed_limit=self.speed_limit
        )  # type: ignore[arg-type]

    @cached_property
    def perturbation(self) -> perturb.Perturbation:
        """The perturbation magnitudes: the fields of ``perturb.Perturbation``."""
        return perturb.Perturbation(**{name: getattr(self, name) for name in _PERTURBATION_FIELDS})

    @cached_property
    def ranges(self) -> EpisodeRanges:
        """Where random episodes start: the two cube ranges and the initial-error ranges."""
        return EpisodeRanges(*(getattr(self, name) for name in _RANGE_FIELDS))

    def engine_config(self) -> EngineConfig:
        """The engine's settings: the objects derived from these fields."""
        return EngineConfig(self)


@dataclass(frozen=True)
class EngineConfig:
    """The settings of an engine, derived from the env's: one ``EnvConfig`` and what follows from it.

    Nothing here is a setting of its own. ``env`` holds every value (validated there); the
    attributes are the objects the engine and the PI policy use, built from it.

    >>> EngineConfig(EnvConfig(control_mode="twist")).action_scale.tolist()
    [1.0, 1.0, 1.0, 0.5, 0.5, 0.5]

    Attributes:
        env: the env settings (default: the nominal id's).
        controller, control_mode, perturbation, ranges, reward_type: ``env``'s (``EnvConfig``).
    """

    env: EnvConfig = field(default_factory=lambda: NOMINAL)
    controller = property(attrgetter("env.controller"))
    control_mode = property(attrgetter("env.control_mode"))
    perturbation = property(attrgetter("env.perturbation"))
    ranges = property(attrgetter("env.ranges"))
    reward_type = property(attrgetter("env.reward_type"))

    def __post_init__(self) -> None:
        checks.instance(self.env, "env", EnvConfig)

    @cached_property
    def reward_weights(self) -> rewards.RewardWeights:
        """The weights of the dense terms."""
        return rewards.RewardWeights.from_mapping(self.env.reward_weights)

    grasp_tolerance: ClassVar[GraspTolerance] = GraspTolerance()
    """The cube model's capture tolerances (the capstone's; not an env argument)."""
    place_tolerance: ClassVar[PlaceTolerance] = PlaceTolerance()
    """The cube model's place tolerances (the capstone's; not an env argument)."""

    def episode_limit(self, reference_rows: npt.ArrayLike) -> NDArray[np.int64]:
        """Step limit of episodes whose references have ``reference_rows`` rows.

        rows - 1 + ``episode_margin``, capped at ``max_episode_steps`` (the env docstring's
        Episode End says why).

        Args:
            reference_rows: (k,) row counts of the episodes' references.

        Returns:
            (k,) int64 step limits.
        """
        own = np.asarray(reference_rows, dtype=np.int64) - 1 + self.env.episode_margin
        cap = self.env.max_episode_steps
        return own if cap is None else np.minimum(own, cap)

    @property
    def action_dim(self) -> int:
        """9 in ``"speeds"`` mode, 6 in ``"twist"`` mode."""
        return N_CONTROLS if self.control_mode == "speeds" else 6

    @property
    def twist_scale(self) -> Array:
        """(6,) twist-mode scale (rad/s x 3, m/s x 3): action 1 means this twist component."""
        return np.repeat([self.env.max_angular_speed, self.env.max_linear_speed], 3)

    @property
    def action_scale(self) -> Array:
        """(action_dim,) physical value of action +1 in each component (rad/s, or the twist scale)."""
        if self.control_mode == "twist":
            return self.twist_scale
        return np.broadcast_to(self.controller.speed_limit, (N_CONTROLS,)).astype(np.float64)


FIELD_NAMES: tuple[str, ...] = tuple(f.name for f in fields(EnvConfig))
"""The names ``EnvConfig`` (and so every env constructor and ``gym.make``) accepts, in table order."""
NOMINAL = EnvConfig()
"""The settings of ``YoubotPickAndPlace-v0``: the defaults."""
PERTURBED = EnvConfig(**asdict(perturb.PERTURBED))
"""The settings of ``YoubotPickAndPlacePerturbed-v0``: the defaults with ``perturb.PERTURBED``."""
HARD = EnvConfig(**asdict(perturb.HARD))
"""The settings of ``YoubotPickAndPlaceHard-v0``: the defaults with ``perturb.HARD``."""


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[str]], indent: str = "    ") -> str:
    """A Markdown table (as the env docstrings show them), each line prefixed with ``indent``."""
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(indent + line for line in lines)


ARGUMENT_COLUMNS: tuple[str, ...] = ("Parameter", "Type", "Default", "Unit", "Description")
"""The Arguments table's columns."""


def argument_row(name: str, type_: str, default: Any, unit: str, doc: str) -> tuple[str, ...]:
    """One row of the Arguments table, formatted as the table shows it (``X | Y`` types as ``X or Y``)."""
    return (f"``{name}``", type_.replace(" | ", " or "), f"``{default!r}``", unit, doc)


def arguments_table(leading: Sequence[tuple[str, ...]] = ()) -> str:
    """The Arguments table: the ``leading`` rows (``argument_row``), then one per ``EnvConfig`` field."""
    rows = [*leading]
    rows += [
        argument_row(f.name, str(f.type), f.default, f.metadata["unit"], f.metadata["doc"])
        for f in fields(EnvConfig)
    ]
    return markdown_table(ARGUMENT_COLUMNS, rows)
