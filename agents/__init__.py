"""Policies for the youbot_env pick-and-place envs, scored by the same code as learned agents."""

from .camera_memory import CameraIdentifyPIPolicy, CameraMemoryPIPolicy, OraclePIPolicy
from .camera_pi import CameraPIPolicy
from .feedforward_pi import FeedforwardPIPolicy
from .residual import ResidualPI, make_residual_env

HAND_POLICIES: dict[str, type] = {
    "pi": FeedforwardPIPolicy,
    "camera": CameraPIPolicy,
    "camera_memory": CameraMemoryPIPolicy,
    "camera_identify": CameraIdentifyPIPolicy,
    "oracle": OraclePIPolicy,
}
"""The hand-written policies by the name ``youbot eval/collect --policy`` gives them; each is built
on an env, vector env or engine (``cls(env)``) and scored like a learned agent. ``"oracle"`` is
privileged (the true camera frames, ``Engine.camera_truth``): a bound, not a baseline."""

__all__ = [
    "HAND_POLICIES",
    "CameraIdentifyPIPolicy",
    "CameraMemoryPIPolicy",
    "CameraPIPolicy",
    "FeedforwardPIPolicy",
    "OraclePIPolicy",
    "ResidualPI",
    "make_residual_env",
]
