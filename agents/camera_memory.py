"""The camera baseline with a memory of the last frame, and its privileged oracle.

``CameraMemoryPIPolicy`` is ``CameraPIPolicy`` where a camera frame that did not arrive (entries
all zero: dropped, out of view, the cube hidden in the fingers) is replaced by the last one that
did, carried forward by odometry:

- the goal, and the cube while the gripper is open, rest on the floor, so their last frame
  ``T_e,c`` seen from the believed gripper pose ``X_cap`` of its capture becomes the believed
  pose ``S = X_cap T_e,c`` in {s}, and is seen at step t as ``X_t^-1 S``;
- while the gripper is closed the cube moves with {e}: its last frame in {e} is kept as is.
  When the gripper closes the carried floor estimate becomes that frame (``X_t^-1 S``); when
  it opens, the held frame becomes the floor estimate again (``S = X_t T_e,c``).

``latency`` (steps) compensates a camera delay: a frame delivered at t is taken as captured at
t - latency, so ``X_cap`` is the believed pose of that step (from the policy's own history
of the observations' X), and arrived floor frames are replaced by their carried estimate too.
With ``latency=0`` arrived frames pass bit for bit: while every frame arrives the policy is
``CameraPIPolicy`` bit for bit (tests/test_camera_memory.py). Before any frame of an episode
the estimates are the believed ones (no correction).

The memory is per lane and per episode: a lane whose engine counts 0 steps has just been reset
and starts empty, so ``predict`` must be called once per step with the observations of all the
engine's lanes (as ``youbot eval`` and ``youbot collect`` do).

``CameraIdentifyPIPolicy`` also identifies each episode's latency from the frames.
``OraclePIPolicy`` (PRIVILEGED) is the camera hand policy on the true current frames: a bound on
what the hand policy does when nothing is hidden from it, not a deployable baseline.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from youbot_env.core import validate as checks
from youbot_env.core.se3 import trans_inv
from youbot_env.sim.engine import OBS_INDEX

from .camera_pi import CameraPIPolicy
from .residual import T_EC_GRASP, frame_arrived, frame_of

Array = NDArray[np.float64]

MEMORY_GAINS: tuple[float, float] = (4.0, 4.0)
"""(gain_w, gain_v), 1/s, of ``CameraMemoryPIPolicy``, chosen with ``MEMORY_LATENCY``."""
MEMORY_LATENCY: int = 16
"""The latency compensation of ``CameraMemoryPIPolicy``, steps, chosen on the hard id's training seeds
0-199 (never the held-out 1000+) by ``python benchmarks/camera_gains.py --env YoubotPickAndPlaceHard-v0
--memory --gains-w 0 4 --gains-v 3 4 --latency 8 12 16 20 --markdown`` (docs/benchmarks.md; the id's
latency is U{0..25} steps). On an id whose frames arrive at once the compensation has nothing to undo and
costs: there ``latency=0`` with ``DEFAULT_GAINS`` is the camera policy itself."""
IDENTIFY_CANDIDATES: tuple[int, ...] = tuple(range(26))
"""The latencies ``CameraIdentifyPIPolicy`` chooses from, steps (the hard id's are U{0..25})."""
IDENTIFY_SMOOTHING: float = 0.05
"""Weight of a new frame's displacement in ``CameraIdentifyPIPolicy``'s mean, chosen on the hard id's
training seeds 0-199 by ``python benchmarks/camera_gains.py --env YoubotPickAndPlaceHard-v0 --identify
--gains-w 4 --gains-v 4 --latency 16 --smoothing 0.05 0.1 0.2 --markdown`` (docs/benchmarks.md: the
latency is identified whatever the smoothing; a tie goes to the smaller)."""
IDENTIFY_MIN_FRAMES: int = 4
"""Floor frames of the cube before ``CameraIdentifyPIPolicy`` uses the latency it identified."""
IX = OBS_INDEX
CAMERA = slice(OBS_INDEX["cube_p"].start, OBS_INDEX["goal_R"].stop)
"""The 18 camera entries (cube p, x and y axes, then the goal's) of the flat observation."""


class CameraMemoryPIPolicy(CameraPIPolicy):
    """``CameraPIPolicy`` with the last camera frame carried forward by odometry (module docstring).

    Args:
        env, gain_w, gain_v: as ``CameraPIPolicy``.
        latency: the camera delay compensated, steps of 0.01 s, int >= 0.

    Raises:
        TypeError, ValueError: as ``CameraPIPolicy``; a latency that is not an int >= 0.
    """

    def __init__(
        self,
        env: Any,
        gain_w: float = MEMORY_GAINS[0],
        gain_v: float = MEMORY_GAINS[1],
        latency: int = MEMORY_LATENCY,
    ) -> None:
        super().__init__(env, gain_w, gain_v)
        self.latency = checks.integer(latency, "latency", low=0)
        self.compensates = self.latency > 0  # arrived floor frames are re-seen from their capture pose
        self._history = np.tile(np.eye(4), (self.n, latency + 1, 1, 1))  # believed X, newest last
        self._floor = {"cube": np.tile(np.eye(4), (self.n, 1, 1)), "goal": np.tile(np.eye(4), (self.n, 1, 1))}
        self._held_cube = np.tile(T_EC_GRASP, (self.n, 1, 1))
        self._held = np.zeros(self.n, dtype=bool)

    def seen(
        self, obs: NDArray[Any], T_sc: Array, T_sg: Array, start: NDArray[np.bool_] | None = None
    ) -> Array:
        """(n, D) float64 observations with each missing frame replaced by its carried estimate.

        Updates the memory (call once per step). Args as ``CameraPIPolicy.seen``.
        """
        o = np.array(obs, dtype=np.float64)
        X = frame_of(o, "X")
        if start is None:
            start = np.concatenate([np.asarray(e.steps) for e in self.engines]) == 0
        held = o[:, IX["gripper"]][:, 0] > 0.5
        h = self._history
        h[:, :-1] = h[:, 1:]
        h[:, -1] = X
        if start.any():  # a new episode: the believed frames, a history at rest
            h[start] = X[start, None]
            self._floor["cube"][start], self._floor["goal"][start] = T_sc[start], T_sg[start]
            self._held_cube[start], self._held[start] = T_EC_GRASP, False
            self.restart(start)
        X_inv = trans_inv(X)
        closed, opened = held & ~self._held, ~held & self._held
        self._held_cube[closed] = X_inv[closed] @ self._floor["cube"][closed]
        self._floor["cube"][opened] = X[opened] @ self._held_cube[opened]
        self._held = held
        X_cap = self.capture_pose(o, held)
        for block in ("cube", "goal"):
            arrived = frame_arrived(o, block)
            T = frame_of(o, block)
            on_floor = arrived & ~held if block == "cube" else arrived
            self._floor[block][on_floor] = X_cap[on_floor] @ T[on_floor]
            estimate = X_inv @ self._floor[block]
            if block == "cube":
                in_hand = arrived & held
                self._held_cube[in_hand] = T[in_hand]
                estimate[held] = self._held_cube[held]
            put = ~arrived | (on_floor if self.compensates else False)  # the estimate's camera entries
            o[put, IX[f"{block}_p"]] = estimate[put, :3, 3]
            o[put, IX[f"{block}_R"]] = np.concatenate([estimate[put, :3, 0], estimate[put, :3, 1]], axis=1)
        return o

    def restart(self, lanes: NDArray[np.bool_]) -> None:
        """Forget what the ``lanes`` learnt of their episode (nothing here: the latency is fixed)."""

    def capture_pose(self, obs: Array, held: NDArray[np.bool_]) -> Array:
        """(n, 4, 4) the believed gripper pose ``latency`` steps ago, when the delivered frames were taken."""
        return self._history[:, -1 - self.latency]


class CameraIdentifyPIPolicy(CameraMemoryPIPolicy):
    """``CameraMemoryPIPolicy`` that identifies each episode's camera latency from the frames.

    The cube rests on the floor until the grasp, so under the true latency L every frame that
    arrives, seen from the believed gripper pose L steps back, puts it at the same place in {s};
    under a wrong one the place moves with the gripper. For each candidate the policy keeps the
    cube's floor estimate of the last arrived frame and an exponential mean (``smoothing``) of how
    far each new frame moves it, m; from ``min_frames`` floor frames of the episode on it
    compensates the candidate whose estimate moved least (before, ``latency``).

    Args:
        env, gain_w, gain_v: as ``CameraPIPolicy``.
        latency: the compensation before the identification, steps, one of ``candidates``.
        candidates: the latencies considered, steps, ints >= 0.
        smoothing: weight of a new frame's displacement in the mean, in (0, 1].
        min_frames: floor frames of the cube before the identified latency is used, >= 1.

    Raises:
        TypeError, ValueError: as ``CameraMemoryPIPolicy``; candidates that are not ints >= 0
            or do not hold ``latency``, a smoothing outside (0, 1], a min_frames < 1.
    """

    def __init__(
        self,
        env: Any,
        gain_w: float = MEMORY_GAINS[0],
        gain_v: float = MEMORY_GAINS[1],
        latency: int = MEMORY_LATENCY,
        candidates: tuple[int, ...] = IDENTIFY_CANDIDATES,
        smoothing: float = IDENTIFY_SMOOTHING,
        min_frames: int = IDENTIFY_MIN_FRAMES,
    ) -> None:
        latency = checks.integer(latency, "latency", low=0)
        c = np.array([checks.integer(v, "candidates", low=0) for v in candidates], dtype=np.int64)
        if latency not in c:
            raise ValueError(f"latency must be one of candidates {c.tolist()}, got {latency!r}")
        super().__init__(env, gain_w, gain_v, int(c.max()))  # a history as long as the largest
        self.latency, self.candidates = latency, c
        self.compensates = True  # the identified latency, 0 included (to rounding)
        self.smoothing = checks.number(smoothing, "smoothing", low=0.0, high=1.0, open_low=True)
        self.min_frames = checks.integer(min_frames, "min_frames", low=1)
        self._where = np.zeros((self.n, len(c), 3))  # the cube's floor estimate of each candidate, {s}
        self._moved = np.zeros((self.n, len(c)))  # mean displacement of that estimate per frame, m
        self._frames = np.zeros(self.n, dtype=np.int64)  # floor frames of the cube this episode

    def restart(self, lanes: NDArray[np.bool_]) -> None:
        """A new episode: nothing identified yet."""
        self._moved[lanes], self._frames[lanes] = 0.0, 0

    def identified(self) -> NDArray[np.int64]:
        """(n,) the latency each lane compensates now, steps."""
        sure = self._frames >= self.min_frames
        return np.where(sure, self.candidates[np.argmin(self._moved, axis=1)], self.latency)

    def capture_pose(self, obs: Array, held: NDArray[np.bool_]) -> Array:
        """(n, 4, 4) the believed gripper pose ``identified()`` steps ago, after scoring the candidates."""
        lanes = frame_arrived(obs, "cube") & ~held
        if lanes.any():
            p_ec = obs[lanes, IX["cube_p"]]
            X = self._history[lanes][:, -1 - self.candidates]  # (k, candidates, 4, 4)
            p_sc = X[..., :3, :3] @ p_ec[:, None, :, None] + X[..., :3, 3:]
            where = p_sc[..., 0]
            step = np.linalg.norm(where - self._where[lanes], axis=2)
            again = (self._frames[lanes] > 0)[:, None]
            moved = self._moved[lanes]
            self._moved[lanes] = np.where(again, moved + self.smoothing * (step - moved), moved)
            self._where[lanes], self._frames[lanes] = where, self._frames[lanes] + 1
        return self._history[np.arange(self.n), -1 - self.identified()]


class OraclePIPolicy(CameraPIPolicy):
    """PRIVILEGED: the camera hand policy on the true current frames (``Engine.camera_truth``).

    No latency, dropout or occlusion. Args and raises as ``CameraPIPolicy``; the engines must have
    ``camera_truth``.
    """

    def seen(
        self, obs: NDArray[Any], T_sc: Array, T_sg: Array, start: NDArray[np.bool_] | None = None
    ) -> Array:
        """(n, D) float64 observations whose 18 camera entries are the engines' true current ones."""
        o = np.array(obs, dtype=np.float64)
        o[:, CAMERA] = np.concatenate([np.asarray(e.camera_truth(), dtype=np.float64) for e in self.engines])
        return o


__all__ = [
    "CAMERA",
    "IDENTIFY_CANDIDATES",
    "MEMORY_GAINS",
    "MEMORY_LATENCY",
    "CameraIdentifyPIPolicy",
    "CameraMemoryPIPolicy",
    "OraclePIPolicy",
]
