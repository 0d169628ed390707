"""CPU time per lane of the FF+PI policy kernel, on one thread.

Run with ``NUMBA_NUM_THREADS=1`` so the process CPU time is the kernel's: ``FeedforwardPIPolicy.predict``
on N observations of a reset vector env, repeated, timed with ``time.process_time``; the best of
``--repeats`` rounds is printed in ns per lane for the speeds-mode env (feedback + J_e solve) and the
twist-mode env (feedback only). Compare two trees by alternating ``PYTHONPATH``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from agents import FeedforwardPIPolicy
from youbot_env.envs.vector_env import YoubotPickAndPlaceVectorEnv


def ns_per_lane(n: int, control_mode: str, calls: int, repeats: int) -> float:
    """Best-of-``repeats`` CPU ns per lane of ``calls`` predicts on n observations."""
    envs = YoubotPickAndPlaceVectorEnv(n, control_mode=control_mode)
    pi = FeedforwardPIPolicy(envs)
    obs, _ = envs.reset(seed=0)
    obs = np.ascontiguousarray(obs, dtype=np.float64)
    pi.predict(obs)  # first call: kernels loaded
    best = np.inf
    for _ in range(repeats):
        t0 = time.process_time()
        for _ in range(calls):
            pi.predict(obs)
        best = min(best, (time.process_time() - t0) / (calls * n))
    return best * 1e9


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=4096, help="lanes per call")
    parser.add_argument("--calls", type=int, default=40, help="calls per round")
    parser.add_argument("--repeats", type=int, default=5, help="rounds; the best is kept")
    args = parser.parse_args()
    for mode in ("speeds", "twist"):
        print(f"{mode:6s} {ns_per_lane(args.n, mode, args.calls, args.repeats):8.0f} ns/lane")


if __name__ == "__main__":
    main()
