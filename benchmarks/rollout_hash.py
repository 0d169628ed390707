"""Fingerprints of seeded rollouts: one sha256 per case, to show a refactor changes no number.

Every registered id, the single env and the vector env (several lanes, autoreset), the
``"speeds"`` and ``"twist"`` control modes, random actions from a seeded generator and the PI
policy (``FeedforwardPIPolicy``, on one observation and on a batch), the core PI functions on a
batch, and the CSV files of ``youbot run best|overshoot|newTask``. Each case hashes the bytes of
its observations, rewards, terminated, truncated and the numeric ``info`` entries, in order.

Usage::

    python benchmarks/rollout_hash.py > before.txt   # edit ...
    python benchmarks/rollout_hash.py | diff before.txt -
"""

from __future__ import annotations

import hashlib
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import youbot_env  # noqa: F401  (registers the ids)
from agents.feedforward_pi import FeedforwardPIPolicy
from youbot_env.core import control
from youbot_env.core.cases import INITIAL_CONFIG
from youbot_env.core.task import Task
from youbot_env.core.trajectory import reference_from_task
from youbot_env.envs.registration import ENV_IDS, SPECS

STEPS = 3000
"""Steps of each rollout: a PI episode ends (placed) within it, then the env resets."""
VECTOR_LANES = 5
RANDOM_CAP = 150
"""max_episode_steps of the random-action rollouts, so that they truncate and reset often."""


class Digest:
    """A sha256 fed with arrays (dtype, shape and bytes) and the numeric entries of info dicts."""

    def __init__(self) -> None:
        self.h = hashlib.sha256()

    def add(self, *arrays: Any) -> None:
        for x in arrays:
            a = np.ascontiguousarray(x)
            self.h.update(f"{a.dtype}{a.shape}".encode())
            self.h.update(a.tobytes())

    def info(self, info: dict[str, Any]) -> None:
        for k in sorted(info):
            v = info[k]
            if isinstance(v, dict) or k.startswith("_") or k in ("final_obs", "final_info"):
                continue
            a = np.asarray(v)
            if a.dtype.kind in "biuf":
                self.h.update(k.encode())
                self.add(a)

    def hex(self) -> str:
        return self.h.hexdigest()


def obs_of(o: Any) -> Any:
    return o["observation"] if isinstance(o, dict) else o


def kwargs_of(mode: str, policy: str) -> dict[str, Any]:
    kwargs: dict[str, Any] = {"control_mode": mode}
    if policy == "random":
        kwargs["max_episode_steps"] = RANDOM_CAP
    if mode == "twist" and policy == "pi":
        kwargs["obs_dtype"] = "float64"
    return kwargs


def single(env_id: str, mode: str, policy: str) -> str:
    kwargs = kwargs_of(mode, policy)
    env = gym.make(env_id, **kwargs)
    pi = FeedforwardPIPolicy(env)
    rng = np.random.default_rng(7)
    d = Digest()
    obs, info = env.reset(seed=3)
    d.add(obs_of(obs))
    d.info(info)
    for _ in range(STEPS):
        a = (
            pi.predict(obs)[0]
            if policy == "pi"
            else rng.uniform(-1, 1, env.action_space.shape).astype(np.float32)
        )
        obs, r, te, tr, info = env.step(a)
        d.add(obs_of(obs), np.float64(r), te, tr)
        d.info(info)
        if te or tr:
            obs, info = env.reset()
            d.add(obs_of(obs))
    return d.hex()


def vector(env_id: str, mode: str, policy: str) -> str:
    kwargs = kwargs_of(mode, policy)
    envs = gym.make_vec(env_id, num_envs=VECTOR_LANES, vectorization_mode="vector_entry_point", **kwargs)
    pi = FeedforwardPIPolicy(envs)
    rng = np.random.default_rng(11)
    d = Digest()
    obs, info = envs.reset(seed=5)
    d.add(obs)
    d.info(info)
    for t in range(STEPS):
        a = pi.predict(obs)[0] if policy == "pi" else rng.uniform(-1, 1, envs.action_space.shape)
        if policy == "pi" and t % 3 == 0:  # some float32 observations too
            a = pi.predict(obs.astype(np.float32))[0]
        obs, r, te, tr, info = envs.step(a)
        d.add(obs, r, te, tr)
        d.info(info)
    if policy == "pi":  # the policy's other outputs on the last batch
        o = np.asarray(obs, dtype=np.float64)
        V = pi.twist(o)
        d.add(V, pi.speeds_of_twist(o, V), pi.speeds_of_twist(o, 0.3 * np.tanh(V)))
    return d.hex()


def core_pi() -> str:
    """control.pi_step / control_step / feedback_control / twist_to_speeds along the reference."""
    ref = reference_from_task(Task()).poses
    d = Digest()
    rng = np.random.default_rng(2)
    q = np.array(INITIAL_CONFIG, dtype=np.float64) + rng.normal(0, 0.05, (8, 12))
    integral = rng.normal(0, 0.01, (8, 6))
    for method in control.JOINT_LIMIT_METHODS:
        for i in (0, 400, 900, 1500):
            Xd, Xdn = np.broadcast_to(ref[i], (8, 4, 4)), np.broadcast_to(ref[i + 1], (8, 4, 4))
            step = control.pi_step(
                q, integral, Xd, Xdn, 0.01, 1.5 * np.eye(6), 0.2 * np.eye(6), method=method
            )
            d.add(*step)
    for name in ("best", "capstone"):
        c = (
            control.Controller.from_gains(2.0, 0.1)
            if name == "best"
            else control.Controller.capstone(2.0, 0.1)
        )
        s = control.control_step(q, integral, ref[300], ref[301], 0.01, c)
        d.add(s.controls, *s.control, s.blocked)
    return d.hex()


def youbot_run(case: str) -> str:
    d = Digest()
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run(
            [sys.executable, "-m", "youbot_env.capstone.cli", "run", case, "--out", tmp, "--no-plot"],
            check=True,
            capture_output=True,
        )
        for p in sorted(Path(tmp).rglob("*.csv")):
            d.h.update(p.relative_to(tmp).as_posix().encode())
            d.h.update(p.read_bytes())
    return d.hex()


def main() -> None:
    for env_id in ENV_IDS:
        for mode in ("speeds", "twist"):
            for policy in ("random", "pi"):
                print(f"single {env_id} {mode} {policy}: {single(env_id, mode, policy)}", flush=True)
                if SPECS[env_id]["vector"]:
                    print(f"vector {env_id} {mode} {policy}: {vector(env_id, mode, policy)}", flush=True)
    print(f"core pi_step / control_step: {core_pi()}", flush=True)
    for case in ("best", "overshoot", "newTask"):
        print(f"youbot run {case}: {youbot_run(case)}", flush=True)


if __name__ == "__main__":
    main()
