"""youbot-env: the Modern Robotics mobile-manipulation capstone as tested software.

A kinematic KUKA youBot (mecanum chassis, 5R arm, gripper) picks a cube and places it
elsewhere by tracking an 8-segment end-effector reference with feedforward + PI control.

Layers (each imports only the ones before it):

- :mod:`youbot_env.core`: numpy + numba, no Gymnasium: the capstone's math and data.
- :mod:`youbot_env.sim`: the batched simulation engine (N lanes, one step kernel), its
  perturbations and rewards.
- :mod:`youbot_env.envs`: Gymnasium envs, vector env, wrappers, SB3 adapter, renderer.
- :mod:`youbot_env.capstone`: the ``youbot run`` / ``youbot check`` jobs and the ``youbot`` CLI.

Importing the package registers the Gymnasium ids ``ENV_IDS`` (nominal, perturbed, hard and
goal-conditioned; :mod:`youbot_env.envs.registration` says what each holds) as string entry points,
so the env modules are imported only by ``gym.make``; ``gym.make("youbot_env:YoubotPickAndPlace-v0")``
imports the package in a fresh process. ``DEFAULT_ID`` (the perturbed id) is the id training,
evaluation and the residual agents use when none is given.
"""

from __future__ import annotations

from youbot_env.envs.registration import DEFAULT_ID, ENV_IDS, register_envs

__version__ = "0.1.0"

register_envs()

__all__ = ["DEFAULT_ID", "ENV_IDS", "__version__"]
