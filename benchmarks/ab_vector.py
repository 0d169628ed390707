"""Vector-env throughput of two checkouts, interleaved block by block: is a refactor slower?

Run-to-run spread on a shared 2-core VM is about 30 %, far above the 5 % a refactor is held to, so
two ``bench_vector.py`` runs minutes apart cannot tell. Here one worker process per checkout (each
with its own ``PYTHONPATH``, kernels compiled or loaded before timing) times the same block of
``bench_vector.bench_vector`` at N = 4096, random actions and the PI policy, the two workers taking
turns (the order flips every round). Each round gives a paired ratio new/old; the table gives each
side's median rate and the median and quartiles of the paired ratios.

Usage::

    git worktree add --detach /tmp/old <rev>      # the code before
    python benchmarks/ab_vector.py /tmp/old .     # OLD NEW [--rounds 20]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
from pathlib import Path

WORKER = """\
import sys
sys.path.insert(0, "benchmarks")
import bench_vector
bench_vector.warm_up()
print("ready", flush=True)
for line in sys.stdin:
    policy, steps = line.split()
    print(bench_vector.bench_vector(4096, policy, int(steps))[0], flush=True)
"""
BLOCKS = (("random", 600), ("pi", 300))
"""(policy, steps) of one timed block; the PI block is shorter since PI steps cost about 2.5x."""


def start(tree: Path, worker: str = WORKER, args: tuple[str, ...] = (), **env_vars: str) -> subprocess.Popen:
    """A worker (script ``worker`` with ``args``) on checkout ``tree``, returned once it prints ``ready``.

    ``env_vars`` are set in its environment beside ``PYTHONPATH``.
    """
    env = dict(os.environ, PYTHONPATH=str(tree), **env_vars)
    pipes = {"stdin": subprocess.PIPE, "stdout": subprocess.PIPE}
    proc = subprocess.Popen([sys.executable, "-c", worker, *args], cwd=tree, env=env, text=True, **pipes)
    if proc.stdout.readline().strip() != "ready":
        raise SystemExit(f"the worker on {tree} failed before timing")
    return proc


def block(proc: subprocess.Popen, policy: str, steps: int) -> float:
    """Env-steps/s of one timed block in worker ``proc``."""
    proc.stdin.write(f"{policy} {steps}\n")
    proc.stdin.flush()
    return float(proc.stdout.readline())


def pair_args(doc: str, rounds: int, low: int, help_rounds: str) -> argparse.Namespace:
    """The command line ``OLD NEW [--rounds N]`` of an A/B script (``doc``: its module docstring).

    Refuses a ``--rounds`` below ``low`` and an OLD or NEW that is not a youbot-env checkout.
    """
    parser = argparse.ArgumentParser(description=doc.splitlines()[0])
    parser.add_argument("old", type=Path, help="the checkout before")
    parser.add_argument("new", type=Path, help="the checkout after")
    parser.add_argument("--rounds", type=int, default=rounds, help=help_rounds)
    args = parser.parse_args()
    if args.rounds < low:
        parser.error(f"--rounds must be an integer >= {low}, got {args.rounds}")
    for tree in (args.old, args.new):
        if not (tree / "benchmarks" / "bench_vector.py").is_file():
            parser.error(f"{tree} is not a youbot-env checkout (no benchmarks/bench_vector.py)")
    return args


def main() -> None:
    # two rounds at least: the quartiles of the paired ratios need two
    args = pair_args(__doc__, 20, 2, "paired rounds (default 20, about 4 min)")
    workers = {"old": start(args.old.resolve()), "new": start(args.new.resolve())}
    rates: dict[tuple[str, str], list[float]] = {(k, p): [] for k in workers for p, _ in BLOCKS}
    for r in range(args.rounds):
        for policy, steps in BLOCKS:
            for k in ("old", "new") if r % 2 == 0 else ("new", "old"):
                rates[(k, policy)].append(block(workers[k], policy, steps))
    print(f"old {args.old}, new {args.new}, {args.rounds} paired rounds, N = 4096")
    print("| policy | old median | new median | new/old: median ratio [quartiles] |")
    print("|---|---|---|---|")
    for policy, _ in BLOCKS:
        old, new = rates[("old", policy)], rates[("new", policy)]
        ratio = [b / a for a, b in zip(old, new, strict=True)]
        q1, _, q3 = statistics.quantiles(ratio, n=4)
        print(
            f"| {policy} | {statistics.median(old) / 1e3:.0f} k/s | {statistics.median(new) / 1e3:.0f} k/s "
            f"| {statistics.median(ratio):.3f} [{q1:.3f}, {q3:.3f}] |"
        )
    for proc in workers.values():
        proc.stdin.close()
        proc.wait()


if __name__ == "__main__":
    main()
