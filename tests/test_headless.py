"""On a machine without a display: the API checkers, make_vec and render_mode="human" (issue 11).

Everything runs in one real subprocess whose environment has no ``DISPLAY``, ``WAYLAND_DISPLAY``
or ``SDL_VIDEODRIVER`` (no fake display: SDL finds none and pygame falls back to its off-screen
driver, as it does on a server). The child records every warning (``simplefilter("always")``)
and prints what it saw as JSON; the tests assert the exact warning lists.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import pytest

import youbot_env

pytest.importorskip("pygame")
pytestmark = pytest.mark.slow  # one real subprocess that checks every id

CHILD = """
    import json, warnings
    import gymnasium as gym
    import numpy as np
    import pygame
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env
    import youbot_env

    def messages(run):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            out = run()
        return [f"{w.category.__name__}: {w.message}" for w in caught], out

    out = {"gymnasium": {}, "sb3": {}, "make_vec": {}}
    for env_id in youbot_env.ENV_IDS:
        out["gymnasium"][env_id], _ = messages(lambda: check_env(gym.make(env_id).unwrapped))
        out["sb3"][env_id], _ = messages(lambda: sb3_check_env(gym.make(env_id).unwrapped, warn=True))
    for mode in ("sync", "async", "vector_entry_point"):
        def run():
            envs = gym.make_vec("YoubotPickAndPlace-v0", num_envs=2, vectorization_mode=mode)
            envs.reset(seed=0)
            obs, reward, *_ = envs.step(np.zeros((2, 9), dtype=np.float32))
            envs.close()
            return [list(obs.shape), list(reward.shape)]
        out["make_vec"][mode] = messages(run)

    def human():
        kwargs = {"render_width": 64, "render_height": 48}
        env = gym.make("YoubotPickAndPlace-v0", render_mode="human", **kwargs)
        twin = gym.make("YoubotPickAndPlace-v0", render_mode="rgb_array", **kwargs)
        env.reset(seed=3)
        twin.reset(seed=3)
        for _ in range(5):
            env.step(np.ones(9, dtype=np.float32))
            twin.step(np.ones(9, dtype=np.float32))
        shown = env.render()
        window = np.transpose(pygame.surfarray.array3d(pygame.display.get_surface()), (1, 0, 2))
        same = bool(np.array_equal(window, twin.render()))
        driver = pygame.display.get_driver()
        env.close()
        return [shown is None, same, driver, pygame.display.get_init()]

    out["human"] = messages(human)
    print(json.dumps(out))
"""


def _gym_warning(message: str) -> str:
    """A warning of ``gymnasium.logger.warn`` as the child prints it (category, yellow "WARN: ")."""
    return f"UserWarning: \x1b[33mWARN: {message}\x1b[0m"


BOX_NOTICES = [
    _gym_warning("A Box observation space minimum value is -infinity. This is probably too low."),
    _gym_warning("A Box observation space maximum value is infinity. This is probably too high."),
]
"""Gymnasium's notice about the observation Box's infinite bounds (positions have no bound)."""
NO_DISPLAY = _gym_warning(
    'render_mode="human": no display is available (DISPLAY and WAYLAND_DISPLAY are not set; SDL video '
    "driver 'offscreen'), so the frames are drawn off-screen and not shown; "
    'use render_mode="rgb_array" to get them'
)
"""The one warning of a human-mode env without a display."""


@pytest.fixture(scope="module")
def headless() -> dict:
    """What the child saw, run once for the module."""
    hidden = ("DISPLAY", "WAYLAND_DISPLAY", "SDL_VIDEODRIVER")
    env = {k: v for k, v in os.environ.items() if k not in hidden}
    out = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(CHILD)], env=env, capture_output=True, text=True, timeout=300
    )
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.splitlines()[-1])


@pytest.mark.skipif(sys.platform != "linux", reason="a Linux machine without DISPLAY has no display")
@pytest.mark.parametrize("env_id", youbot_env.ENV_IDS)
def test_gymnasium_check_env_passes_with_only_the_box_notice(headless, env_id):
    # check_env builds, resets and renders each render mode through the spec; "human" warns only
    # at a step (HumanWindow.warn_unseen), so the checker sees Gymnasium's own notices alone.
    boxes = 3 if env_id == "YoubotPickAndPlaceGoal-v0" else 1  # the Dict's observation and two goals
    assert headless["gymnasium"][env_id] == BOX_NOTICES * boxes


@pytest.mark.skipif(sys.platform != "linux", reason="a Linux machine without DISPLAY has no display")
@pytest.mark.parametrize("env_id", youbot_env.ENV_IDS)
def test_sb3_check_env_passes_without_a_warning(headless, env_id):
    assert headless["sb3"][env_id] == []


@pytest.mark.skipif(sys.platform != "linux", reason="a Linux machine without DISPLAY has no display")
@pytest.mark.parametrize("mode", ["sync", "async", "vector_entry_point"])
def test_make_vec_works_without_a_display(headless, mode):
    assert headless["make_vec"][mode] == [[], [[2, 86], [2]]]


@pytest.mark.skipif(sys.platform != "linux", reason="a Linux machine without DISPLAY has no display")
def test_human_mode_draws_off_screen_with_one_warning(headless):
    # render() returns None, the off-screen window holds the rgb_array frame of the same state,
    # and close() shuts pygame's display down.
    assert headless["human"] == [[NO_DISPLAY], [True, True, "offscreen", False]]
