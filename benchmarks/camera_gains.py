"""The camera baseline's gains, chosen by a grid on training seeds (never the held-out 1000+).

Each (gain_w, gain_v) of the grid runs ``agents.CameraPIPolicy`` on the same episodes of
``YoubotPickAndPlacePerturbed-v0``, seeds ``--seed`` .. ``--seed + --episodes - 1`` (0-199 by
default: seeds ``youbot train`` draws its training episodes from; ``youbot eval`` and the sweeps
score 1000+, ``train.train.EVAL_SEED_BASE`` its evaluations), as the lanes of one engine. The
chosen gains are the row with the most successes; ties go to the smaller mean grasp error (the
seen cube's distance from the grasp point when the gripper closed: what the correction is for),
then to the smaller gains. The chosen gains then run on the same seeds of the nominal id. They
are written once, by hand, as ``agents.camera_pi.DEFAULT_GAINS``.

Usage: ``python benchmarks/camera_gains.py [--seed 0] [--episodes 200] [--gains-w 0 1 ...]
[--gains-v 0 1 ...] [--markdown]`` (``--markdown`` writes its section of docs/benchmarks.md).
"""

from __future__ import annotations

import argparse
import itertools
import sys
import time
from typing import Any

from report import machine, update_section

from agents import CameraPIPolicy
from train.envs import make_lanes
from train.evaluate import run_lanes
from train.stats import summarize

HELD_OUT: int = 1000
"""The first held-out seed (``youbot eval``'s and the sweeps' episodes): the grid stays below it."""
PERTURBED, NOMINAL = "YoubotPickAndPlacePerturbed-v0", "YoubotPickAndPlace-v0"
TITLE = "Camera baseline gains (training seeds)"


def score(env_id: str, gains: tuple[float, float], episodes: int, seed: int) -> dict[str, Any]:
    """The ``summarize`` document of the camera policy with ``gains`` on ``episodes`` lanes from ``seed``."""
    envs = make_lanes(env_id, {}, episodes)
    try:
        stats = run_lanes(envs, CameraPIPolicy(envs, *gains), seed)
    finally:
        envs.close()
    return summarize(stats, f"camera {gains}", env_id, seed)


def choose(rows: list[tuple[tuple[float, float], dict[str, Any]]]) -> tuple[float, float]:
    """The gains of the most successes, then the smallest mean grasp error, then the smallest gains."""

    def key(row: tuple[tuple[float, float], dict[str, Any]]) -> tuple[float, ...]:
        (gw, gv), d = row
        grasp = d["mean_grasp_error"] if d["mean_grasp_error"] is not None else float("inf")
        return (-d["successes"], grasp, gw + gv, gw)

    return min(rows, key=key)[0]


def table(rows: list[tuple[tuple[float, float], dict[str, Any]]], chosen: tuple[float, float]) -> str:
    """A Markdown table of the grid, the chosen row marked."""
    lines = [
        "| gain_w (1/s) | gain_v (1/s) | successes | 95 % Wilson | mean grasp error (mm) "
        "| contacts / 1k steps | mean length |",
        "|---|---|---|---|---|---|---|",
    ]
    for gains, d in rows:
        lo, hi = d["success_ci95"]
        grasp = "-" if d["mean_grasp_error"] is None else f"{1e3 * d['mean_grasp_error']:.2f}"
        mark = " (chosen)" if gains == chosen else ""
        lines.append(
            f"| {gains[0]:g}{mark} | {gains[1]:g} | {d['successes']}/{d['episodes']} | [{lo:.3f}, {hi:.3f}] "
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
    p.add_argument("--markdown", action="store_true", help="write the section of docs/benchmarks.md")
    a = p.parse_args()
    if a.seed < 0 or a.episodes < 1 or a.seed + a.episodes > HELD_OUT:
        sys.exit(f"--seed and --episodes must keep the seeds in 0..{HELD_OUT - 1} (held out: {HELD_OUT}+)")
    start = time.perf_counter()
    rows = [(g, score(PERTURBED, g, a.episodes, a.seed)) for g in itertools.product(a.gains_w, a.gains_v)]
    chosen = choose(rows)
    nominal = score(NOMINAL, chosen, a.episodes, a.seed)
    seeds = f"seeds {a.seed}-{a.seed + a.episodes - 1}"
    command = " ".join(["python benchmarks/camera_gains.py", *sys.argv[1:]])
    body = "\n\n".join(
        [
            f"`{command}` ({machine()}; {time.perf_counter() - start:.0f} s).",
            f"`CameraPIPolicy` on {PERTURBED}, {seeds} (training seeds; the held-out ones are "
            f"{HELD_OUT}+). Chosen: the most successes, then the smallest mean grasp error.",
            table(rows, chosen),
            f"Chosen gains {chosen} on {NOMINAL}, the same seeds: "
            f"{nominal['successes']}/{nominal['episodes']}.",
        ]
    )
    print(body)
    if a.markdown:
        print(f"wrote {update_section(TITLE, body)}")


if __name__ == "__main__":
    main()
