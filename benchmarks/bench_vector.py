"""Throughput of the pick-and-place simulation over whole episodes, against the modern_robotics step.

One run times, one after the other (one env-step = one env advanced by 0.01 s):

- ``modern_robotics``: ``oracle.mr_control_step`` (FK, feedback, pinv, NextState with the
  ``modern_robotics`` package) along the capstone reference, one call per step;
- the single env (``gym.make``) over 20,000 steps from a reset, reset whenever an episode
  ends, with random actions and with ``agents.FeedforwardPIPolicy``;
- ``YoubotPickAndPlaceVectorEnv`` at N = 4096 stepped from a reset through 3000 steps with
  Gymnasium's autoreset (random episodes last ~950 steps, PI episodes ~2700: every lane goes
  through at least one whole episode and a reset), random actions and the batched PI policy in
  the loop. The policy's time is part of the PI rate.

Each rate is the wall time of the whole loop (the first call of each kernel is made before, so
compilation is not in it). The table gives env-steps/s, the ratio to the modern_robotics step of
the same run and the target of issue 10; the machine's load average before and after is printed,
since other processes on a shared machine slow every rate.

Usage::

    python benchmarks/bench_vector.py            # the full run (about 2-4 minutes on 2 cores)
    python benchmarks/bench_vector.py --quick    # 300 vector steps, 2000 single steps: a smoke test
    python benchmarks/bench_vector.py --markdown # also write its section of docs/benchmarks.md
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from oracle import mr_control_step

from agents.feedforward_pi import FeedforwardPIPolicy
from youbot_env.core.cases import INITIAL_CONFIG
from youbot_env.core.control import Controller
from youbot_env.core.params import DT, SPEED_LIMIT
from youbot_env.core.task import Task
from youbot_env.core.trajectory import reference_from_task
from youbot_env.envs.vector_env import YoubotPickAndPlaceVectorEnv
from youbot_env.sim.engine import DEFAULT_KI, DEFAULT_KP

ENV_ID = "YoubotPickAndPlace-v0"
SEED = 0
N_VECTOR = 4096
TARGETS = {"vector random": 1e6, "vector pi": 3e5, "single pi": 1e4}
"""Issue 10's targets, env-steps/s; PI must also reach 1000x the modern_robotics step."""


def load() -> str:
    """The 1-minute load average and the core count."""
    return f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores"


def bench_mr(steps: int) -> float:
    """Control steps/s of the modern_robotics step along the capstone reference."""
    ref = reference_from_task(Task()).poses
    c = Controller.from_gains(DEFAULT_KP, DEFAULT_KI)
    q, integral = np.array(INITIAL_CONFIG, dtype=np.float64), np.zeros(6)
    t0 = time.perf_counter()
    for i in range(steps):
        q, _, integral = mr_control_step(q, ref[i], ref[i + 1], c.Kp, c.Ki, integral, DT, SPEED_LIMIT)
    return steps / (time.perf_counter() - t0)


def bench_single(policy: str, steps: int) -> tuple[float, int]:
    """(Env-steps/s, episodes ended) of ``gym.make`` over ``steps`` steps, resetting on episode end."""
    env = gym.make(ENV_ID)
    pi = FeedforwardPIPolicy(env)
    rng = np.random.default_rng(SEED)
    obs, _ = env.reset(seed=SEED)
    env.step(pi.predict(obs)[0])  # first calls: kernels loaded
    obs, _ = env.reset(seed=SEED)
    ended = 0
    t0 = time.perf_counter()
    for _ in range(steps):
        a = pi.predict(obs)[0] if policy == "pi" else rng.uniform(-1, 1, 9).astype(np.float32)
        obs, _, te, tr, _ = env.step(a)
        if te or tr:
            ended += 1
            obs, _ = env.reset()
    return steps / (time.perf_counter() - t0), ended


def bench_vector(n: int, policy: str, steps: int) -> tuple[float, int]:
    """(Env-steps/s, episodes ended) of the vector env over ``steps`` steps from a reset, autoreset on."""
    envs = YoubotPickAndPlaceVectorEnv(n)
    pi = FeedforwardPIPolicy(envs)
    rng = np.random.default_rng(SEED)
    obs, _ = envs.reset(seed=SEED)
    ended = 0
    t0 = time.perf_counter()
    for _ in range(steps):
        a = pi.predict(obs)[0] if policy == "pi" else rng.uniform(-1, 1, (n, 9))
        obs, _, te, tr, _ = envs.step(a)
        ended += int(np.count_nonzero(te | tr))
    return n * steps / (time.perf_counter() - t0), ended


def warm_up() -> None:
    """Make the first call of every kernel the timed loops use (compile or load from the cache)."""
    for policy in ("random", "pi"):
        bench_vector(4, policy, 3)
        bench_single(policy, 3)
    bench_mr(2)


NOTES = """\
One env-step is one env advanced by 0.01 s. Each rate is the wall time of a whole loop after the
first call of every kernel (no compilation in it); the PI rates include the policy's time. The
engine step is one fused kernel over the lanes (``sim._kernels.step_span``), the PI policy
another (``pi_span``), both split over the threads for large N; the PI rate is bound by the J_e
solve of every lane and step (``core._kernels.pi_lane``). Other processes on a shared machine
slow every rate: the load average before and after is given."""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="300 vector steps and 2000 single steps")
    parser.add_argument("--markdown", action="store_true", help="also write the table to docs/benchmarks.md")
    args = parser.parse_args()
    vec_steps, single_steps, mr_steps = (300, 2000, 200) if args.quick else (3000, 20000, 1000)
    before = load()
    t_start = time.perf_counter()
    warm_up()
    mr = bench_mr(mr_steps)
    rows: list[tuple[str, int, int, float, int | None, str]] = [
        ("modern_robotics step (oracle)", 1, mr_steps, mr, None, "-")
    ]
    for policy in ("random", "pi"):
        rate, ended = bench_single(policy, single_steps)
        rows.append((f"gym.make, {policy}", 1, single_steps, rate, ended, _target(f"single {policy}", rate)))
    for policy in ("random", "pi"):
        rate, ended = bench_vector(N_VECTOR, policy, vec_steps)
        rows.append(
            (f"vector env, {policy}", N_VECTOR, vec_steps, rate, ended, _target(f"vector {policy}", rate))
        )
    head = ("runner", "N", "steps", "env-steps/s", "x MR", "episodes ended", "target")
    cells = [
        (name, str(n), str(steps), f"{rate:,.0f}", f"{rate / mr:,.0f}x", "-" if e is None else str(e), target)
        for name, n, steps, rate, e, target in rows
    ]
    widths = [max(len(c[i]) for c in (head, *cells)) for i in range(len(head))]
    table = [_line(head, widths), "|" + "|".join("-" * (w + 2) for w in widths) + "|"]
    table += [_line(c, widths) for c in cells]
    pi_ratio = rows[-1][3] / mr
    met = "met" if pi_ratio >= 1000 else "NOT met"
    summary = f"vector PI / modern_robotics = {pi_ratio:,.0f}x (target >= 1000x: {met})"
    after = f"{load()}; total {time.perf_counter() - t_start:.0f} s"
    print(f"before: {before}", *table, "", summary, f"after: {after}", sep="\n")
    if args.markdown:
        from report import machine, update_section

        command = "python benchmarks/bench_vector.py" + (" --quick" if args.quick else "")
        body = "\n".join(
            [
                f"`{command}`, {machine()}; before: {before}, after: {after}.",
                "",
                *table,
                "",
                summary,
                "",
                NOTES,
            ]
        )
        print(f"wrote {update_section('Whole episodes: bench_vector.py', body)}")


def _line(cells: tuple[str, ...], widths: list[int]) -> str:
    """One Markdown table row, the first column left-aligned and the others right-aligned."""
    padded = (
        f"{c:<{w}}" if i == 0 else f"{c:>{w}}" for i, (c, w) in enumerate(zip(cells, widths, strict=True))
    )
    return "| " + " | ".join(padded) + " |"


def _target(key: str, rate: float) -> str:
    """'>= X: met' or '>= X: NOT met' for runs with a target, else '-'."""
    goal = TARGETS.get(key)
    if goal is None:
        return "-"
    return f">= {goal:,.0f}: {'met' if rate >= goal else 'NOT met'}"


if __name__ == "__main__":
    main()
