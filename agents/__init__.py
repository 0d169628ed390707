"""Policies for the youbot_env pick-and-place envs, scored by the same code as learned agents."""

from .camera_pi import CameraPIPolicy
from .feedforward_pi import FeedforwardPIPolicy
from .residual import ResidualPI, make_residual_env

HAND_POLICIES: dict[str, type] = {"pi": FeedforwardPIPolicy, "camera": CameraPIPolicy}
"""The hand-written policies by the name ``youbot eval/collect --policy`` gives them; each is built
on an env, vector env or engine (``cls(env)``) and scored like a learned agent."""

__all__ = ["HAND_POLICIES", "CameraPIPolicy", "FeedforwardPIPolicy", "ResidualPI", "make_residual_env"]
