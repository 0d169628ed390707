"""The camera baselines' gains, chosen by a grid on training seeds (never the held-out 1000+).

Each (gain_w, gain_v) of the grid (and, with ``--memory``, each latency compensation of
``--latency``) runs ``agents.CameraPIPolicy`` (``--memory``: ``agents.CameraMemoryPIPolicy``)
on the same episodes of ``--env`` (``YoubotPickAndPlacePerturbed-v0`` by default), seeds
``--seed`` .. ``--seed + --episodes - 1`` (0-199 by default: seeds ``youbot train`` draws its
training episodes from; ``youbot eval`` and the sweeps score 1000+, ``train.train.EVAL_SEED_BASE``
its evaluations), as the lanes of one engine. The chosen row has the most successes; ties go
to the smaller mean grasp error (the seen cube's distance from the grasp point when the gripper
closed: what the correction is for), then to the smaller gains and latency. The chosen setting
then runs on the same seeds of the nominal id. They are written once, by hand, as
``agents.camera_pi.DEFAULT_GAINS`` (perturbed id) and ``agents.camera_memory.MEMORY_GAINS`` /
``MEMORY_LATENCY`` (``--memory`` on the hard id); ``--identify`` grids
``agents.CameraIdentifyPIPolicy`` (gains x latency before identification x ``--smoothing``),
whose defaults are ``agents.camera_memory.IDENTIFY_*``.

Usage: ``python benchmarks/camera_gains.py [--env ID] [--memory] [--seed 0] [--episodes 200]
[--gains-w 0 1 ...] [--gains-v 0 1 ...] [--latency 0 5 ...] [--markdown]`` (``--markdown``
writes its section of docs/benchmarks.md, one section per id and policy).
"""

from __future__ import annotations

import argparse
import itertools
import sys
import time
from typing import Any

from report import machine, update_section

from agents import CameraIdentifyPIPolicy, CameraMemoryPIPolicy, CameraPIPolicy
from train.envs import make_lanes
from train.evaluate import run_lanes
from train.stats import summarize

HELD_OUT: int = 1000
"""The first held-out seed (``youbot eval``'s and the sweeps' episodes): the grid stays below it."""
PERTURBED, NOMINAL = "YoubotPickAndPlacePerturbed-v0", "YoubotPickAndPlace-v0"
TITLE = "Camera baseline gains (training seeds)"
Setting = tuple[float, ...]
"""(gain_w, gain_v), (gain_w, gain_v, latency) of the memory policy, or (..., smoothing) of identify."""


def title(env_id: str, memory: bool, identify: bool = False) -> str:
    """The docs/benchmarks.md section of a grid: ``TITLE`` for the camera policy on the perturbed id."""
    if env_id == PERTURBED and not memory:
        return TITLE
    kind = "Camera identify" if identify else "Camera memory" if memory else "Camera"
    return f"{kind} baseline gains on {env_id} (training seeds)"


def score(env_id: str, setting: Setting, episodes: int, seed: int) -> dict[str, Any]:
    """The ``summarize`` document of the camera policy (memory: a 3-entry setting) from ``seed`` on."""
    envs = make_lanes(env_id, {}, episodes)
    try:
        if len(setting) == 4:
            gw, gv, lat, smooth = setting
            policy: Any = CameraIdentifyPIPolicy(envs, gw, gv, int(lat), smoothing=smooth)
        elif len(setting) == 3:
            policy = CameraMemoryPIPolicy(envs, setting[0], setting[1], int(setting[2]))
        else:
            policy = CameraPIPolicy(envs, *setting)
        stats = run_lanes(envs, policy, seed)
    finally:
        envs.close()
    return summarize(stats, f"camera {setting}", env_id, seed)


def choose(rows: list[tuple[Setting, dict[str, Any]]]) -> Setting:
    """The setting of the most successes, then the smallest mean grasp error, then the smallest gains."""

    def key(row: tuple[Setting, dict[str, Any]]) -> tuple[float, ...]:
        s, d = row
        grasp = d["mean_grasp_error"] if d["mean_grasp_error"] is not None else float("inf")
        return (-d["successes"], grasp, s[0] + s[1], s[0], *s[2:])

    return min(rows, key=key)[0]


def table(rows: list[tuple[Setting, dict[str, Any]]], chosen: Setting) -> str:
    """A Markdown table of the grid, the chosen row marked."""
    extra = ["latency (steps) | ", "smoothing | "][: len(chosen) - 2]
    lines = [
        "| gain_w (1/s) | gain_v (1/s) | " + "".join(extra) + "successes "
        "| 95 % Wilson | mean grasp error (mm) | contacts / 1k steps | mean length |",
        "|---|---|---|---|---|---|---|" + "---|" * len(extra),
    ]
    for s, d in rows:
        lo, hi = d["success_ci95"]
        grasp = "-" if d["mean_grasp_error"] is None else f"{1e3 * d['mean_grasp_error']:.2f}"
        mark = " (chosen)" if s == chosen else ""
        cells = "".join(f" {v:g} |" for v in s[1:])
        lines.append(
            f"| {s[0]:g}{mark} |{cells} {d['successes']}/{d['episodes']} | [{lo:.3f}, {hi:.3f}] "
            f"| {grasp} | {d['joint_limit_contacts_per_1k_steps']:.3f} | {d['mean_episode_length']:.1f} |"
        )
    return "\n".join(lines)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seed", type=int, default=0, help="first training seed (default 0)")
    p.add_argument("--episodes", type=int, default=200, help="episodes per gain pair (default 200)")
    p.add_argument("--gains-w", type=float, nargs="+", default=[0.0, 4.0, 8.0], help="rotation gains")
    p.add_argument(
        "--gains-v",
        type=float,
        nargs="+",
        default=[0.0, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0],
        help="translation gains",
    )
    p.add_argument("--env", default=PERTURBED, help=f"env id (default {PERTURBED})")
    p.add_argument("--memory", action="store_true", help="grid CameraMemoryPIPolicy (gains x --latency)")
    p.add_argument("--identify", action="store_true", help="grid CameraIdentifyPIPolicy (x --smoothing)")
    p.add_argument("--latency", type=int, nargs="+", default=[0], help="latency compensations, steps")
    p.add_argument("--smoothing", type=float, nargs="+", default=[0.1], help="identify's smoothing")
    p.add_argument("--markdown", action="store_true", help="write the section of docs/benchmarks.md")
    a = p.parse_args()
    if a.seed < 0 or a.episodes < 1 or a.seed + a.episodes > HELD_OUT:
        sys.exit(f"--seed and --episodes must keep the seeds in 0..{HELD_OUT - 1} (held out: {HELD_OUT}+)")
    if min(a.latency) < 0:
        sys.exit(f"--latency must be integers >= 0, got {a.latency}")
    start = time.perf_counter()
    a.memory = a.memory or a.identify
    grid = itertools.product(
        a.gains_w, a.gains_v, *([a.latency] if a.memory else []), *([a.smoothing] if a.identify else [])
    )
    rows = [(g, score(a.env, g, a.episodes, a.seed)) for g in grid]
    chosen = choose(rows)
    nominal = score(NOMINAL, chosen, a.episodes, a.seed)
    seeds = f"seeds {a.seed}-{a.seed + a.episodes - 1}"
    command = " ".join(["python benchmarks/camera_gains.py", *sys.argv[1:]])
    name = (
        "CameraIdentifyPIPolicy" if a.identify else "CameraMemoryPIPolicy" if a.memory else "CameraPIPolicy"
    )
    body = "\n\n".join(
        [
            f"`{command}` ({machine()}; {time.perf_counter() - start:.0f} s).",
            f"`{name}` on {a.env}, {seeds} (training seeds; the held-out ones are "
            f"{HELD_OUT}+). Chosen: the most successes, then the smallest mean grasp error (read from "
            "the observation's cube entries when the gripper closes: 0 where the camera does not see "
            "the cube then, as on the hard id, whose camera has a minimum range).",
            table(rows, chosen),
            f"Chosen {chosen} on {NOMINAL}, the same seeds: {nominal['successes']}/{nominal['episodes']}.",
        ]
    )
    print(body)
    if a.markdown:
        print(f"wrote {update_section(title(a.env, a.memory, a.identify), body)}")


if __name__ == "__main__":
    main()
