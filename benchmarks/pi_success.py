"""PI baseline success rates on held-out seeds, nominal and perturbed (batched engine lanes).

Each lane of one ``Engine`` is exactly the single env with that seed (tests/test_engine.py), so
this measures what ``gym.make(id)`` + ``FeedforwardPIPolicy`` gives, 200 episodes at once.

Usage: ``python benchmarks/pi_success.py [--first 1000] [--episodes 200]``
"""

from __future__ import annotations

import argparse
import time

from agents.feedforward_pi import success_rate
from youbot_env.sim.config import PERTURBED
from youbot_env.sim.engine import EngineConfig


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--first", type=int, default=1000, help="first seed")
    p.add_argument("--episodes", type=int, default=200, help="number of seeds")
    a = p.parse_args()
    seeds = range(a.first, a.first + a.episodes)
    print(f"{'env':34s} {'success':>9s} {'seconds':>8s}  seeds {a.first}..{a.first + a.episodes - 1}")
    for name, cfg in (
        ("YoubotPickAndPlace-v0", EngineConfig()),
        ("YoubotPickAndPlacePerturbed-v0", PERTURBED.engine_config()),
    ):
        t = time.perf_counter()
        rate, _ = success_rate(cfg, seeds)
        print(f"{name:34s} {rate:9.1%} {time.perf_counter() - t:8.1f}")


if __name__ == "__main__":
    main()
