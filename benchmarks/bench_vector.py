"""Throughput of the pick-and-place simulation, from the modern_robotics reference to SB3 training.

Prints one table of env-steps/s (one env-step = one env advanced by 0.01 s), each rate the best
of a few repeats, with its ratio to the modern_robotics reference step measured in the same run
(the machine is shared, so absolute rates move with its load; the ratios much less):

- ``modern_robotics`` reference: ``oracle.mr_control_step`` (FK, feedback, pinv,
  NextState with the ``modern_robotics`` package), one call per step;
- the single env (``gym.make``), random actions and the feedforward + PI policy in the loop;
- ``YoubotPickAndPlaceVectorEnv`` at N = 1, 64, 1024, 4096, 16384, random actions and the batched
  ``FeedforwardPIPolicy.predict`` in the loop, timed over a window that starts after a reset;
  the ``+ resets`` column is the random rate once every lane also resets once per episode
  (random episodes end when the gripper closes on nothing, ~950 steps), measured directly at
  N = 4096 over 1000 steps (a whole episode of every lane) and estimated elsewhere from the
  measured reset cost per lane;
- SB3: ``VecEnv.step`` and ``PPO.learn`` throughput on the native ``YoubotSB3VecEnv`` vs a
  ``DummyVecEnv`` of single envs, 16 envs;
- the headless renderer's frames/s (``benchmarks/bench_render.py``).

Then the memory of N = 65,536 lanes: the bytes of the engine's arrays and the growth of the
process's resident set after building, resetting and stepping them.

Usage::

    python benchmarks/bench_vector.py            # everything (about 2-4 minutes)
    python benchmarks/bench_vector.py --quick    # shorter windows, a smaller SB3 run
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path

import gymnasium as gym
import numpy as np
from oracle import mr_control_step

from agents.feedforward_pi import FeedforwardPIPolicy
from youbot_env.core.cases import INITIAL_CONFIG
from youbot_env.core.control import Controller
from youbot_env.core.params import DT, SPEED_LIMIT
from youbot_env.core.task import Task
from youbot_env.core.trajectory import reference_from_task
from youbot_env.envs.vector_env import YoubotPickAndPlaceVectorEnv
from youbot_env.sim.engine import DEFAULT_KI, DEFAULT_KP, Engine

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_render import fps as render_fps

ENV_ID = "YoubotPickAndPlace-v0"
SIZES = (1, 64, 1024, 4096, 16384)
SEED = 0
REPEATS = 3


def best_rate(run: Callable[[], float], repeats: int = REPEATS) -> float:
    """The best of ``repeats`` rates returned by ``run`` (each a fresh timing)."""
    return max(run() for _ in range(repeats))


def bench_mr(steps: int) -> float:
    """Control steps/s of the modern_robotics reference implementation along the capstone reference."""
    ref = reference_from_task(Task()).poses
    c = Controller.from_gains(DEFAULT_KP, DEFAULT_KI)
    q, integral = np.array(INITIAL_CONFIG, dtype=np.float64), np.zeros(6)
    t0 = time.perf_counter()
    for i in range(steps):
        q, _, integral = mr_control_step(q, ref[i], ref[i + 1], c.Kp, c.Ki, integral, DT, SPEED_LIMIT)
    return steps / (time.perf_counter() - t0)


def bench_single(policy: str, steps: int) -> float:
    env = gym.make(ENV_ID)
    pi = FeedforwardPIPolicy(env)
    rng = np.random.default_rng(SEED)
    obs, _ = env.reset(seed=SEED)
    env.step(env.action_space.sample())  # warm-up (numba dispatch)
    obs, _ = env.reset(seed=SEED)
    t0 = time.perf_counter()
    for _ in range(steps):
        a = pi.predict(obs)[0] if policy == "pi" else rng.uniform(-1, 1, 9).astype(np.float32)
        obs, _, te, tr, _ = env.step(a)
        if te or tr:
            obs, _ = env.reset()
    return steps / (time.perf_counter() - t0)


def bench_vector(n: int, policy: str, steps: int) -> float:
    """Env-steps/s of the vector env over ``steps`` steps after a reset (float32 observations)."""
    envs = YoubotPickAndPlaceVectorEnv(n)
    pi = FeedforwardPIPolicy(envs)
    rng = np.random.default_rng(SEED)
    obs, _ = envs.reset(seed=SEED)
    obs, *_ = envs.step(pi.predict(obs)[0])  # warm-up
    t0 = time.perf_counter()
    for _ in range(steps):
        a = pi.predict(obs)[0] if policy == "pi" else rng.uniform(-1, 1, (n, 9))
        obs, *_ = envs.step(a)
    return n * steps / (time.perf_counter() - t0)


def reset_cost(n: int) -> float:
    """Seconds per lane of resetting n lanes at once (episode draws, planning, windows, observation)."""
    envs = YoubotPickAndPlaceVectorEnv(n)
    envs.reset(seed=SEED)
    t0 = time.perf_counter()
    envs.reset()
    return (time.perf_counter() - t0) / n


def random_episode_length(n: int = 256) -> float:
    """Mean length of random-action episodes (they end when the gripper closes on nothing)."""
    engine = Engine(n)
    engine.reset_lanes(np.arange(n), [np.random.default_rng(s) for s in range(n)])
    rng = np.random.default_rng(SEED)
    length = np.zeros(n)
    done = np.zeros(n, dtype=bool)
    while not done.all():
        res = engine.step(rng.uniform(-1, 1, (n, 9)))
        new = (res.terminated | res.truncated) & ~done
        length[new] = engine.steps[new]
        done |= new
    return float(length.mean())


def bench_sb3_step(kind: str, n: int, steps: int) -> float:
    from stable_baselines3.common.vec_env import DummyVecEnv

    from youbot_env.envs.sb3 import YoubotSB3VecEnv

    venv = YoubotSB3VecEnv(n) if kind == "native" else DummyVecEnv([lambda: gym.make(ENV_ID)] * n)
    venv.seed(SEED)
    venv.reset()
    rng = np.random.default_rng(SEED)
    venv.step(rng.uniform(-1, 1, (n, 9)).astype(np.float32))
    t0 = time.perf_counter()
    for _ in range(steps):
        venv.step(rng.uniform(-1, 1, (n, 9)).astype(np.float32))
    rate = n * steps / (time.perf_counter() - t0)
    venv.close()
    return rate


def bench_sb3_learn(kind: str, n: int, timesteps: int) -> float:
    """Env-steps/s of ``PPO.learn`` (rollouts and updates, CPU torch) on n envs."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv

    from youbot_env.envs.sb3 import YoubotSB3VecEnv

    torch.set_num_threads(1)
    venv = YoubotSB3VecEnv(n) if kind == "native" else DummyVecEnv([lambda: gym.make(ENV_ID)] * n)
    model = PPO("MlpPolicy", venv, n_steps=128, batch_size=512, n_epochs=2, seed=SEED, device="cpu")
    model.learn(total_timesteps=n * 128)  # warm-up: one rollout and update
    t0 = time.perf_counter()
    model.learn(total_timesteps=timesteps, reset_num_timesteps=False)
    rate = timesteps / (time.perf_counter() - t0)
    venv.close()
    return rate


def _rss() -> int:
    """Resident set size of this process, bytes."""
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def memory(n: int = 65536) -> str:
    """The bytes of an n-lane engine's arrays, and the RSS growth to build, reset and step it."""
    before = _rss()
    engine = Engine(n)
    engine.reset_lanes(np.arange(n), [np.random.default_rng(s) for s in range(n)])
    a = np.zeros((n, 9))
    for _ in range(3):
        res = engine.step(a)
    state = sum(v.nbytes for v in vars(engine).values() if isinstance(v, np.ndarray))
    grown = _rss() - before
    out = sum(v.nbytes for v in (res.obs, *res.info.values()))
    return (
        f"memory at N = {n:,}: engine state {state / 2**20:.0f} MiB ({state / n / 1024:.1f} kB a lane); "
        f"RSS growth after building, resetting and 3 steps {grown / 2**20:.0f} MiB "
        f"(it includes one step's outputs, {out / 2**20:.0f} MiB)"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="shorter windows, a smaller SB3 run")
    args = parser.parse_args()
    budget = 2e5 if args.quick else 1e6
    t_start = time.perf_counter()
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores\n")

    mr = best_rate(lambda: bench_mr(100 if args.quick else 300))
    rows: list[tuple[str, str, float | None, float | None, float | None]] = [
        ("modern_robotics reference step", "1", None, mr, None),
    ]
    single = 1000 if args.quick else 3000
    rows.append(
        ("gym.make single env", "1", best_rate(lambda: bench_single("random", single)),
         best_rate(lambda: bench_single("pi", single)), None)
    )  # fmt: skip
    ep_len = random_episode_length()
    per_lane = reset_cost(1024)
    for n in SIZES:
        steps = int(np.clip(budget // n, 20, 2000))
        rnd = best_rate(lambda n=n, s=steps: bench_vector(n, "random", s))
        pi = best_rate(lambda n=n, s=steps: bench_vector(n, "pi", max(s // 2, 10)))
        if n == 4096 and not args.quick:  # directly: a whole random episode of every lane, resets included
            with_resets = best_rate(lambda: bench_vector(4096, "random", 1000), repeats=2)
        else:
            with_resets = 1.0 / (1.0 / rnd + per_lane / ep_len)
        rows.append((f"vector env ({steps} steps)", str(n), rnd, pi, with_resets))
    sb3_n = 16
    for kind, label in (("dummy", "SB3 DummyVecEnv"), ("native", "SB3 YoubotSB3VecEnv")):
        rate = best_rate(lambda k=kind: bench_sb3_step(k, sb3_n, 200 if args.quick else 500))
        rows.append((f"{label} step", str(sb3_n), rate, None, None))
    for kind, label in (("dummy", "SB3 DummyVecEnv"), ("native", "SB3 YoubotSB3VecEnv")):
        rate = bench_sb3_learn(kind, sb3_n, sb3_n * 128 * (2 if args.quick else 4))
        rows.append((f"{label} PPO.learn", str(sb3_n), rate, None, None))
    frames = render_fps(480, 480, 100 if args.quick else 300)

    widths = (32, 5, 14, 9, 12, 9, 15)
    head = ("runner", "N", "random steps/s", "x MR", "PI steps/s", "x MR", "random + resets")

    def line(cells: tuple[str, ...]) -> str:
        first = f"{cells[0]:<{widths[0]}}"
        return (
            "| "
            + " | ".join([first] + [f"{c:>{w}}" for c, w in zip(cells[1:], widths[1:], strict=True)])
            + " |"
        )

    def num(v: float | None) -> str:
        return "-" if v is None else f"{v:,.0f}"

    def ratio(v: float | None) -> str:
        return "-" if v is None else f"{v / mr:,.0f}x"

    print(line(head))
    print("|" + "|".join("-" * (w + 2) for w in widths) + "|")
    for name, n, rnd, pi, res in rows:
        print(line((name, n, num(rnd), ratio(rnd), num(pi), ratio(pi), num(res))))
    print(line(("render 480x480 (frames/s)", "1", num(frames), "-", "-", "-", "-")))
    print(
        f"\nreset: {per_lane * 1e6:.0f} us per lane (1024 at once); random episodes last {ep_len:.0f} steps; "
        f"the '+ resets' column is measured at N = 4096, estimated from these elsewhere"
    )
    print(memory())
    print(f"total {time.perf_counter() - t_start:.0f} s, load average {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
