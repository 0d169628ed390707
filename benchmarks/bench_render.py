"""Frames per second of the headless renderer on a moving robot.

Run: ``python benchmarks/bench_render.py [--frames 300]``. Prints one row per image size.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from numpy.typing import NDArray

from youbot_env.core.params import CUBE_GOAL, CUBE_INITIAL, T_SE_INITIAL_REFERENCE
from youbot_env.core.task import cube_pose
from youbot_env.envs.render import Renderer


def moving_configs(n: int) -> NDArray[np.float64]:
    """(n, 12) configurations: the chassis drives an arc while every joint and wheel turns."""
    t = np.linspace(0.0, 1.0, n)[:, None]
    start = np.array([-0.6, -0.2, 0.25, 0.0, -0.2, -0.7, -1.2, 0.0, 0.0, 0.0, 0.0, 0.0])
    sweep = np.array([1.2, 1.0, -0.8, 0.8, 0.6, -0.6, 0.5, 1.5, 20.0, 20.0, 20.0, 20.0])
    configs: NDArray[np.float64] = start + t * sweep + 0.1 * np.sin(6.0 * np.pi * t)
    return configs


def fps(width: int, height: int, frames: int) -> float:
    """Frames per second of ``Renderer.frame`` over ``frames`` distinct configurations."""
    renderer = Renderer(width, height)
    renderer.set_view(np.array([[-0.2, 0.25], CUBE_INITIAL[:2], CUBE_GOAL[:2]]))
    configs = moving_configs(frames)
    T_sc = cube_pose(*CUBE_INITIAL)
    renderer.frame(configs[0], 0.0, T_sc, CUBE_GOAL, T_SE_INITIAL_REFERENCE, "warm-up")
    start = time.perf_counter()
    for k, config in enumerate(configs):
        renderer.frame(config, k / frames, T_sc, CUBE_GOAL, T_SE_INITIAL_REFERENCE, f"step {k}")
    elapsed = time.perf_counter() - start
    renderer.close()
    return frames / elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--frames", type=int, default=300)
    args = parser.parse_args()
    print(f"{'size':>9} | {'frames':>6} | {'frames/s':>8} | {'ms/frame':>8}")
    print(f"{'-' * 9}-+-{'-' * 6}-+-{'-' * 8}-+-{'-' * 8}")
    for w, h in ((480, 480), (240, 240)):
        rate = fps(w, h, args.frames)
        print(f"{f'{w}x{h}':>9} | {args.frames:>6} | {rate:>8.0f} | {1000.0 / rate:>8.2f}")


if __name__ == "__main__":
    main()
