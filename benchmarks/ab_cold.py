"""Cold starts of two checkouts, alternating: is a change slower to compile?

A cold start is a fresh process with an empty ``NUMBA_CACHE_DIR``, so every kernel it needs
compiles. Two jobs, each the README's command: ``gym.make`` + ``reset`` + ``step`` of the perturbed
id, and ``youbot run best --no-plot``. Each round runs each job once per checkout (``PYTHONPATH``
the checkout), the order flipping every round, and records wall and CPU (user + sys) seconds. The
table gives each side's median and the median paired CPU difference new - old. On a shared VM
compile times spread about +-1 s; compare CPU medians over several rounds.

Usage::

    git worktree add --detach /tmp/old <rev>     # the code before
    python benchmarks/ab_cold.py /tmp/old .      # OLD NEW [--rounds 4]
"""

from __future__ import annotations

import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from ab_vector import pair_args

JOBS = {
    "gym.make + reset + step": (
        "import gymnasium as gym, youbot_env; e = gym.make('YoubotPickAndPlacePerturbed-v0'); "
        "e.reset(seed=0); e.step(e.action_space.sample())"
    ),
    "youbot run best": (
        "import sys; from youbot_env.capstone.cli import main; "
        "main(['run', 'best', '--no-plot', '--out', sys.argv[1] + '/runs'])"
    ),
}


def cold(tree: Path, code: str) -> tuple[float, float]:
    """Wall and CPU seconds of ``python -c code DIR`` on checkout ``tree``, DIR its empty numba cache."""
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, PYTHONPATH=str(tree), NUMBA_CACHE_DIR=cache)
        before, t0 = resource.getrusage(resource.RUSAGE_CHILDREN), time.perf_counter()
        argv = [sys.executable, "-c", code, cache]  # the run job writes its CSVs into cache/runs
        subprocess.run(argv, cwd=tree, env=env, check=True, capture_output=True)
        wall, after = time.perf_counter() - t0, resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime


def main() -> None:
    args = pair_args(__doc__, 4, 1, "rounds (default 4, about 5 min)")
    trees = {"old": args.old.resolve(), "new": args.new.resolve()}
    times: dict[tuple[str, str], list[tuple[float, float]]] = {(k, j): [] for k in trees for j in JOBS}
    for r in range(args.rounds):
        for job, code in JOBS.items():
            for k in ("old", "new") if r % 2 == 0 else ("new", "old"):
                times[(k, job)].append(cold(trees[k], code))
        print(f"round {r + 1}/{args.rounds} done", file=sys.stderr, flush=True)
    print(f"old {args.old}, new {args.new}, {args.rounds} rounds, fresh NUMBA_CACHE_DIR each run")
    print("| job | old wall / CPU s (median) | new wall / CPU s (median) | new - old CPU s, median paired |")
    print("|---|---|---|---|")
    for job in JOBS:
        old, new = times[("old", job)], times[("new", job)]
        med = [statistics.median(t[i] for t in side) for side in (old, new) for i in (0, 1)]
        diff = statistics.median(n[1] - o[1] for o, n in zip(old, new, strict=True))
        print(f"| {job} | {med[0]:.1f} / {med[1]:.1f} | {med[2]:.1f} / {med[3]:.1f} | {diff:+.2f} |")


if __name__ == "__main__":
    main()
