"""Every env entry point refuses bad input with a message naming the argument, what came and what is allowed.

One parametrized test per class of bad input (issue 11, point 2): unknown names, the wrong kind
(``TypeError``), NaN / inf, out of range, the wrong shape (``ValueError``), for the settings
(``EnvConfig``, ``gym.make``, the vector env, ``gym.make_vec``), ``num_envs``, ``reset``'s seed
and options, ``step``'s actions (single and vector env) and the goal env's ``compute_reward``.
A refused step leaves the episode where it was.
"""

from __future__ import annotations

import re

import gymnasium as gym
import numpy as np
import pytest

from youbot_env.core.cases import INITIAL_CONFIG
from youbot_env.envs.env import YoubotPickAndPlaceEnv
from youbot_env.envs.vector_env import YoubotPickAndPlaceVectorEnv
from youbot_env.sim.config import EnvConfig

ENV_ID = "YoubotPickAndPlace-v0"
N = 2
"""Envs of the vector env under test."""


def _exact(message: str) -> str:
    """A ``match`` pattern for ``message`` from its start (``gym.make`` appends to a TypeError's)."""
    return "^" + re.escape(message)


def _each_constructor(kwargs: dict, exc: type[Exception], match: str) -> None:
    """Every way to pass settings refuses ``kwargs`` alike.

    ``gym.make`` handles ``max_episode_steps`` itself (its ``TimeLimit``), with Gymnasium's checks.
    """
    builders = [
        lambda: EnvConfig.from_mapping(kwargs),
        lambda: YoubotPickAndPlaceEnv(**kwargs),
        lambda: YoubotPickAndPlaceVectorEnv(N, **kwargs),
        lambda: gym.make_vec(ENV_ID, num_envs=N, vectorization_mode="vector_entry_point", **kwargs),
    ]
    if "max_episode_steps" not in kwargs:
        builders.append(lambda: gym.make(ENV_ID, **kwargs))
    for build in builders:
        with pytest.raises(exc, match=match):
            build()


# --- the settings ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"kd": 1.0}, r"^unknown env argument\(s\) \['kd'\]; allowed: \['control_mode', 'reward_type', "),
        ({"control_mode": "foo"}, _exact("control_mode must be one of ['speeds', 'twist'], got 'foo'")),
        ({"reward_type": "shaped"}, _exact("reward_type must be one of ['dense', 'sparse'], got 'shaped'")),
        (
            {"joint_limit_method": "clip"},
            r"^joint_limit_method must be one of \['directional', .*got 'clip'$",
        ),
        ({"obs_dtype": "float16"}, _exact("obs_dtype must be one of ['float32', 'float64'], got 'float16'")),
        (
            {"reward_weights": {"speed": 1.0}},
            r"^unknown reward weight\(s\) \['speed'\]; allowed: \['action', ",
        ),
    ],
)
def test_unknown_names(kwargs, match):
    exc = TypeError if "kd" in kwargs else ValueError  # an unknown keyword is a TypeError, as in Python
    _each_constructor(kwargs, exc, match)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"control_mode": 3}, _exact("control_mode must be one of ['speeds', 'twist'], got 3 (int)")),
        ({"kp": "4"}, _exact("kp must be a scalar, 6 values or a 6x6 matrix of real numbers, got '4' (str)")),
        (
            {"ki": None},
            _exact("ki must be a scalar, 6 values or a 6x6 matrix of real numbers, got None (NoneType)"),
        ),
        (
            {"speed_limit": True},
            _exact("speed_limit must be a scalar or 9 values of real numbers, got True (bool)"),
        ),
        (
            {"max_linear_speed": "0.5"},
            _exact("max_linear_speed must be a real number in (0, inf), got '0.5' (str)"),
        ),
        ({"wheel_slip": True}, _exact("wheel_slip must be a real number in [0, inf), got True (bool)")),
        (
            {"reward_weights": [1, 2]},
            r"^reward_weights must be a mapping of term names to weights, got \[1, 2\]",
        ),
        (
            {"reward_weights": {"grasp": "10"}},
            r"^reward_weights\['grasp'\] must be a real number in \[0, inf\)",
        ),
        (
            {"cube_initial_range": "box"},
            r"^cube_initial_range must be \(\(x, y, theta\) low, .* got 'box' \(str\)",
        ),
        (
            {"max_episode_steps": 2.5},
            _exact("max_episode_steps must be an integer in [1, 1000000000], got 2.5 (float)"),
        ),
        ({"render_width": 64.0}, _exact("render_width must be an integer in [16, 4096], got 64.0 (float)")),
        ({"obs_dtype": np.float32}, r"^obs_dtype must be one of \['float32', 'float64'\], got <class"),
    ],
)
def test_settings_of_the_wrong_kind(kwargs, match):
    _each_constructor(kwargs, TypeError, match)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"kp": np.nan}, _exact("kp must be finite, got nan at index (0, 0)")),
        ({"ki": [0.1] * 5 + [np.inf]}, _exact("ki must be finite, got inf at index (5")),
        ({"speed_limit": np.nan}, _exact("speed_limit must be a finite number in (0, inf), got nan")),
        (
            {"max_angular_speed": np.inf},
            _exact("max_angular_speed must be a finite number in (0, inf), got inf"),
        ),
        ({"chassis_noise": np.nan}, _exact("chassis_noise must be a finite number in [0, inf), got nan")),
        (
            {"reward_weights": {"grasp": -np.inf}},
            r"^reward_weights\['grasp'\] must be a finite number in \[0, inf\)",
        ),
        (
            {"cube_goal_range": ((np.nan, 0, 0), (1, 1, 1))},
            _exact("cube_goal_range must be finite, got nan at index (0, 0)"),
        ),
        (
            {"initial_error_angle": (0.5, np.inf)},
            _exact("initial_error_angle must be finite, got inf at index (1,)"),
        ),
    ],
)
def test_settings_not_finite(kwargs, match):
    _each_constructor(kwargs, ValueError, match)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"ki": -1.0}, r"^ki diagonal entries must be >= 0, got \[-1\."),
        ({"speed_limit": 0}, _exact("speed_limit must be a finite number in (0, inf), got 0")),
        ({"speed_limit": [5.0] * 8 + [-1.0]}, r"^speed_limit entries must lie in \(0, inf\), got \["),
        ({"max_linear_speed": -1}, _exact("max_linear_speed must be a finite number in (0, inf), got -1")),
        ({"speed_noise": -0.1}, _exact("speed_noise must be a finite number in [0, inf), got -0.1")),
        ({"wheel_slip": 1.5}, _exact("wheel_slip must be a finite number in [0, 1), got 1.5")),
        (
            {"wheel_slip": 0.5, "slip_gain": 0.5},
            _exact("wheel_slip + slip_gain must be < 1 (a wheel slipping fully), got 0.5 + 0.5"),
        ),
        (
            {"camera_half_angle": 0.0},
            _exact("camera_half_angle must be a finite number in (0, 3.14159], got 0.0"),
        ),
        ({"camera_range": (0.5, 0.1)}, r"^camera_range must be \(min, max\) m with 0 <= min <= max"),
        ({"camera_latency": 51}, _exact("camera_latency must be an integer in [0, 50], got 51")),
        ({"camera_dropout": 1.5}, _exact("camera_dropout must be a finite number in [0, 1], got 1.5")),
        ({"max_episode_steps": 0}, _exact("max_episode_steps must be an integer in [1, 1000000000], got 0")),
        ({"max_episode_steps": 10**20}, r"^max_episode_steps must be an integer in \[1, 1000000000\], got 1"),
        ({"episode_margin": -1}, _exact("episode_margin must be an integer in [0, 1000000000], got -1")),
        ({"render_width": 8}, _exact("render_width must be an integer in [16, 4096], got 8")),
        ({"render_height": 10_000}, _exact("render_height must be an integer in [16, 4096], got 10000")),
        (
            {"cube_initial_range": ((4.0, 4.0, 0.0), (5.0, 5.0, 0.0))},
            r"^cube_initial_range must keep the cube within \|\(x, y\)\| <= 5.0 m of the origin \(the "
            r"workspace\), but its \(x, y\) box reaches 7.07 m",
        ),
        (
            {"initial_error_angle": (0.0, 4.0)},
            _exact("initial_error_angle must lie within [0, pi] rad, got (0.0, 4.0)"),
        ),
        (
            {"initial_error_distance": (-1, 1)},
            _exact("initial_error_distance must be (min, max) with 0 <= min <= max, got (-1.0, 1.0)"),
        ),
        (
            {"cube_goal_range": ((0.5, -0.5, 0), (1.5, 0.5, 0))},
            r"^cube_initial_range and cube_goal_range must keep",
        ),
    ],
)
def test_settings_out_of_range(kwargs, match):
    _each_constructor(kwargs, ValueError, match)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"kp": (1.0, 2.0)}, _exact("kp must be a scalar, 6 values or a 6x6 matrix, got shape (2,)")),
        ({"speed_limit": (1, 2, 3)}, _exact("speed_limit must have shape (9,), got (3,)")),
        ({"cube_goal_range": ((0, 0, 0), (1, 1))}, r"^cube_goal_range must be numeric with shape \(2, 3\)"),
        (
            {"initial_error_distance": (1, 2, 3)},
            _exact("initial_error_distance must have shape (2,), got (3,)"),
        ),
    ],
)
def test_settings_of_the_wrong_shape(kwargs, match):
    _each_constructor(kwargs, ValueError, match)


@pytest.mark.parametrize(
    ("build", "exc", "match"),
    [
        (lambda: YoubotPickAndPlaceEnv(render_mode="ascii"), ValueError, r"^render_mode must be one of \["),
        (
            lambda: YoubotPickAndPlaceEnv(render_mode=1),
            TypeError,
            r"^render_mode must be one of .*got 1 \(int\)$",
        ),
        (
            lambda: YoubotPickAndPlaceEnv(config={"kp": 1.0}),
            TypeError,
            r"^config must be an EnvConfig or None",
        ),
        (
            lambda: EnvConfig.from_mapping([("kp", 1.0)]),
            TypeError,
            r"^env arguments must be a mapping of names",
        ),
        (lambda: YoubotPickAndPlaceVectorEnv(N, render_mode="human"), ValueError, "render_mode must be None"),
        (
            lambda: YoubotPickAndPlaceVectorEnv(N, autoreset_mode="foo"),
            ValueError,
            r"^autoreset_mode must be one of",
        ),
        (
            lambda: YoubotPickAndPlaceVectorEnv(N, autoreset_mode=3),
            TypeError,
            r"^autoreset_mode must be .* \(int\)$",
        ),
    ],
)
def test_constructor_arguments(build, exc, match):
    with pytest.raises(exc, match=match):
        build()


@pytest.mark.parametrize(
    ("num_envs", "exc", "match"),
    [
        (0, ValueError, _exact("num_envs must be an integer in [1, inf), got 0")),
        (-3, ValueError, _exact("num_envs must be an integer in [1, inf), got -3")),
        (2.0, TypeError, _exact("num_envs must be an integer in [1, inf), got 2.0 (float)")),
        ("2", TypeError, _exact("num_envs must be an integer in [1, inf), got '2' (str)")),
        (True, TypeError, _exact("num_envs must be an integer in [1, inf), got True (bool)")),
        (None, TypeError, _exact("num_envs must be an integer in [1, inf), got None (NoneType)")),
    ],
)
def test_num_envs(num_envs, exc, match):
    with pytest.raises(exc, match=match):
        YoubotPickAndPlaceVectorEnv(num_envs)
    with pytest.raises(exc, match=match):
        gym.make_vec(ENV_ID, num_envs=num_envs, vectorization_mode="vector_entry_point")


# --- reset --------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("seed", "exc", "single", "vector"),
    [
        ("1", TypeError, "seed must be an integer in [0, inf), got '1' (str)", "got '1' (str)"),
        (1.5, TypeError, "seed must be an integer in [0, inf), got 1.5 (float)", "got 1.5 (float)"),
        (True, TypeError, "seed must be an integer in [0, inf), got True (bool)", "got True (bool)"),
        (
            -1,
            ValueError,
            "seed must be an integer in [0, inf), got -1",
            "seed must be an integer in [0, inf), got -1",
        ),
    ],
)
def test_bad_seeds(seed, exc, single, vector):
    env = gym.make(ENV_ID)
    with pytest.raises(exc, match=_exact(single)):
        env.reset(seed=seed)
    envs = YoubotPickAndPlaceVectorEnv(N)
    with pytest.raises(exc, match=re.escape(vector) + "$"):
        envs.reset(seed=seed)


@pytest.mark.parametrize(
    ("seed", "exc", "match"),
    [
        ([0, "a"], TypeError, _exact("seed[1] must be an integer in [0, inf), got 'a' (str)")),
        ([0, -1], ValueError, _exact("seed[1] must be an integer in [0, inf), got -1")),
        ([0], ValueError, _exact("seed must be None, an integer >= 0 or a list of 2 of them, got 1")),
        (
            {"a": 1},
            TypeError,
            r"^seed must be None, an integer >= 0 or a list of 2 of them, got \{'a': 1\} \(dict\)$",
        ),
    ],
)
def test_bad_seed_lists_of_the_vector_env(seed, exc, match):
    with pytest.raises(exc, match=match):
        YoubotPickAndPlaceVectorEnv(N).reset(seed=seed)


BAD_OPTIONS = [
    # unknown names
    ({"cube": (1, 0, 0)}, ValueError, r"^unknown reset option\(s\) \['cube'\]; allowed: \['cube_initial', "),
    # the wrong kind
    ("cube_initial", TypeError, _exact("options must be a dict or None, got 'cube_initial' (str)")),
    ([("cube_goal", (0, 0, 0))], TypeError, r"^options must be a dict or None, got \[.*\] \(list\)$"),
    (
        {"cube_initial": "here"},
        TypeError,
        _exact("cube_initial must be (x, y, theta) of real numbers, got 'here' (str)"),
    ),
    (
        {"cube_goal": None},
        TypeError,
        _exact("cube_goal must be (x, y, theta) of real numbers, got None (NoneType)"),
    ),
    (
        {"initial_config": [0] * 11 + ["a"]},
        TypeError,
        r"^initial_config must be \(12,\) .* of real numbers, got \[",
    ),
    # the wrong shape
    ({"cube_initial": (1, 0)}, ValueError, _exact("cube_initial must have shape (3,), got (2,)")),
    ({"initial_config": np.zeros(8)}, ValueError, _exact("initial_config must have shape (12,), got (8,)")),
    # NaN / inf
    ({"cube_goal": (np.nan, 0, 0)}, ValueError, _exact("cube_goal must be finite, got nan at index (0,)")),
    (
        {"initial_config": np.r_[INITIAL_CONFIG[:11], np.inf]},
        ValueError,
        r"^initial_config must be finite, got inf",
    ),
    # out of range: the workspace, the joint limits, overlapping cubes
    (
        {"cube_goal": (0, 7.0, 0)},
        ValueError,
        r"^cube_goal is out of reach: its centre is 7 m from the origin",
    ),
    (
        {"initial_config": np.r_[0.0, 9.0, 0.0, INITIAL_CONFIG[3:]]},
        ValueError,
        r"^initial_config puts the chassis out of the workspace: \(x, y\) is 9.00 m from the origin",
    ),
    (
        {"initial_config": np.r_[np.zeros(3), 0, 0, 0.5, -1, 0, np.zeros(4)]},
        ValueError,
        r"^initial_config J3 = 0.5000 rad is outside its joint limits",
    ),
    ({"cube_initial": (1, 0, 0), "cube_goal": (1.02, 0.0, 0)}, ValueError, "overlap"),
]


@pytest.mark.parametrize(("options", "exc", "match"), BAD_OPTIONS)
def test_bad_reset_options(options, exc, match):
    with pytest.raises(exc, match=match):
        gym.make(ENV_ID).reset(seed=0, options=options)
    with pytest.raises(exc, match=match):
        YoubotPickAndPlaceVectorEnv(N).reset(seed=0, options=options)


@pytest.mark.parametrize(
    ("mask", "match"),
    [
        (
            np.array([1, 0]),
            _exact("reset_mask must be a bool array of shape (2,), got dtype int64 shape (2,)"),
        ),
        (
            np.ones(3, dtype=bool),
            _exact("reset_mask must be a bool array of shape (2,), got dtype bool shape (3,)"),
        ),
        (np.zeros(2, dtype=bool), _exact("reset_mask selects no env to reset")),
    ],
)
def test_bad_reset_masks(mask, match):
    envs = YoubotPickAndPlaceVectorEnv(N)
    envs.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        envs.reset(options={"reset_mask": mask})


# --- step ---------------------------------------------------------------------------------------

BAD_ACTIONS = [
    # the wrong shape
    ("short", ValueError, "must have shape {shape}, got {short}"),
    ("batched", ValueError, "must have shape {shape}, got {batched}"),
    ("ragged", ValueError, "must have shape {shape}, got a ragged list"),
    # the wrong kind (dtype)
    ("fast", TypeError, "must be a real (float or int) array of shape {shape}, got dtype <U4 (str)"),
    (None, TypeError, "must be a real (float or int) array of shape {shape}, got dtype object (NoneType)"),
    ("strings", TypeError, "must be a real (float or int) array of shape {shape}, got dtype <U1 (ndarray)"),
    (
        "objects",
        TypeError,
        "must be a real (float or int) array of shape {shape}, got dtype object (ndarray)",
    ),
    ("bools", TypeError, "must be a real (float or int) array of shape {shape}, got dtype bool (ndarray)"),
    (
        "complex",
        TypeError,
        "must be a real (float or int) array of shape {shape}, got dtype complex128 (ndarray)",
    ),
    # NaN / inf
    ("nan", ValueError, "must be finite, got nan {where} 3"),
    ("-inf", ValueError, "must be finite, got -inf {where} 3"),
]


def _action(kind: str | None, shape: tuple[int, ...]) -> object:
    """The bad action ``kind`` for an action space of ``shape``."""
    if kind in (None, "fast"):
        return kind
    if kind == "ragged":
        return [[0.0] * 9, [0.0] * 8]
    if kind in ("short", "batched"):
        return np.zeros((*shape[:-1], 6) if kind == "short" else (3, *shape))
    if kind in ("nan", "-inf"):
        a = np.zeros(shape, dtype=np.float32)
        a[(-1, 3) if len(shape) == 2 else 3] = float(kind)
        return a
    dtype = {"strings": "<U1", "objects": object, "bools": bool, "complex": complex}[kind]
    return np.zeros(shape, dtype=dtype)


def _action_message(name: str, message: str, shape: tuple[int, ...]) -> str:
    where = "at index" if len(shape) == 1 else f"in env {shape[0] - 1} at index"
    return f"{name} " + message.format(shape=shape, short=(*shape[:-1], 6), batched=(3, *shape), where=where)


@pytest.mark.parametrize(("kind", "exc", "message"), BAD_ACTIONS)
def test_bad_actions_of_the_single_env(kind, exc, message):
    env = gym.make(ENV_ID).unwrapped
    env.reset(seed=0)
    with pytest.raises(exc, match=_exact(_action_message("action", message, (9,)))):
        env.step(_action(kind, (9,)))
    assert env.engine.steps[0] == 0  # refused before the engine stepped
    env.step(np.zeros(9))  # and the episode goes on


@pytest.mark.parametrize(("kind", "exc", "message"), BAD_ACTIONS)
def test_bad_actions_of_the_vector_env(kind, exc, message):
    envs = YoubotPickAndPlaceVectorEnv(N)
    envs.reset(seed=0)
    with pytest.raises(exc, match=_exact(_action_message("actions", message, (N, 9)))):
        envs.step(_action(kind, (N, 9)))
    np.testing.assert_array_equal(envs.engine.steps, [0, 0])


def test_valid_actions_of_every_real_dtype_step_alike():
    envs = [YoubotPickAndPlaceEnv() for _ in range(3)]
    for env in envs:
        env.reset(seed=0)
    steps = [env.step(a) for env, a in zip(envs, [np.ones(9), np.ones(9, np.float32), [1] * 9], strict=True)]
    for obs, *_ in steps[1:]:
        np.testing.assert_array_equal(obs, steps[0][0])


def test_the_sb3_adapter_refuses_bad_ids_and_actions():
    sb3 = pytest.importorskip("youbot_env.envs.sb3")
    with pytest.raises(TypeError, match=_exact("env_id must be a registered id (str), got 3 (int)")):
        sb3.YoubotSB3VecEnv(N, env_id=3)
    with pytest.raises(ValueError, match=_exact("env_id must be a registered id, got 'Nope-v0' (")):
        sb3.YoubotSB3VecEnv(N, env_id="Nope-v0")
    with pytest.raises(ValueError, match=_exact("num_envs must be an integer in [1, inf), got 0")):
        sb3.YoubotSB3VecEnv(0)
    venv = sb3.YoubotSB3VecEnv(N)
    venv.reset()
    venv.step_async(np.full((N, 9), np.nan))
    with pytest.raises(ValueError, match=_exact("actions must be finite, got nan in env 0 at index 0")):
        venv.step_wait()


# --- the goal env's reward -----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("achieved", "desired", "match"),
    [
        (np.zeros(4), np.zeros(5), _exact("achieved_goal must have shape (..., 5), got (4,)")),
        (np.zeros(5), np.full(5, np.nan), _exact("desired_goal must be finite, got nan at index (0,)")),
        (
            np.zeros((3, 5)),
            np.zeros((2, 5)),
            _exact(
                "achieved_goal and desired_goal must have broadcastable shapes (..., 5), "
                "got (3, 5) and (2, 5)"
            ),
        ),
        ("here", np.zeros(5), r"^achieved_goal must be numeric with shape \(\.\.\., 5\)"),
    ],
)
def test_bad_goals(achieved, desired, match):
    env = gym.make("YoubotPickAndPlaceGoal-v0").unwrapped
    with pytest.raises(ValueError, match=match):
        env.compute_reward(achieved, desired, None)
