"""Steady-state step cost of checkouts, interleaved in short blocks: which kernel change costs what.

``ab_vector.py`` times whole blocks from a reset on two threads, where machine noise spreads the
paired ratio over +-5 %. Here each checkout gets one single-threaded worker (``NUMBA_NUM_THREADS=1``,
its own ``PYTHONPATH``, kernels loaded before timing) stepping N = 2048 lanes of ``--env`` with random
actions or the batched PI policy (``--policy``), reset every 400 steps; the workers take turns timing
10-step blocks, the order flipping every round. Noise only adds time, so the table compares the
10th percentile of each checkout's block times (and the median of the per-block paired ratios) with
the first checkout's.

Usage::

    python benchmarks/ab_steady.py OLD NEW [MORE ...] [--env ID] [--policy random|pi] [--rounds 150]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from ab_vector import start

WORKER = """\
import sys, time
import gymnasium as gym
import numpy as np
import youbot_env  # noqa: F401  (registers the ids)
envs = gym.make_vec(sys.argv[1], num_envs=2048, vectorization_mode="vector_entry_point")
actions = np.random.default_rng(0).uniform(-1, 1, (50, 2048, *envs.single_action_space.shape))
pi = None
if sys.argv[2] == "pi":
    from agents import FeedforwardPIPolicy
    pi = FeedforwardPIPolicy(envs)
obs, k = envs.reset(seed=0)[0], 0
print("ready", flush=True)
for _ in sys.stdin:
    if k > 400:
        obs, k = envs.reset(seed=k)[0], 0
    start = time.perf_counter()
    for _ in range(10):
        obs, k = envs.step(actions[k % 50] if pi is None else pi.predict(obs)[0])[0], k + 1
    print((time.perf_counter() - start) * 100.0, flush=True)
"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("trees", type=Path, nargs="+", help="checkouts; the first is the baseline")
    parser.add_argument("--env", default="YoubotPickAndPlace-v0", help="env id (default the nominal)")
    parser.add_argument(
        "--policy", choices=("random", "pi"), default="random", help="actions (default random)"
    )
    parser.add_argument("--rounds", type=int, default=150, help="blocks per checkout (default 150)")
    a = parser.parse_args()
    if a.rounds < 1:
        parser.error(f"--rounds must be an integer >= 1, got {a.rounds}")
    procs = [start(t, WORKER, (a.env, a.policy), NUMBA_NUM_THREADS="1") for t in a.trees]
    ms = np.zeros((len(procs), a.rounds))
    for r in range(a.rounds):
        for i in range(len(procs)) if r % 2 == 0 else reversed(range(len(procs))):
            procs[i].stdin.write("go\n")
            procs[i].stdin.flush()
            ms[i, r] = float(procs[i].stdout.readline())
    for p in procs:
        p.stdin.close()
    p10 = np.percentile(ms, 10, axis=1)
    print(f"{a.env}, {a.policy}, N = 2048, one thread, {a.rounds} interleaved 10-step blocks each")
    print("| checkout | p10 ms/step | median ms/step | p10 / first | median paired ratio |")
    print("|---|---|---|---|---|")
    for i, tree in enumerate(a.trees):
        paired = np.median(ms[i] / ms[0])
        print(f"| {tree} | {p10[i]:.3f} | {np.median(ms[i]):.3f} | {p10[i] / p10[0]:.3f} | {paired:.3f} |")


if __name__ == "__main__":
    main()
