"""Soak of the batched engine: 1e7 lane-steps of the perturbed vector env, every step checked.

``YoubotPickAndPlaceVectorEnv(N, config=PERTURBED)`` (the settings of
``YoubotPickAndPlacePerturbed-v0``, with ``obs_dtype="float64"`` by default so that the 1e-9
tolerance applies to the observation too) is reset with ``--seed`` and stepped ``--steps`` times
with uniform random actions in [-1, 1] from ``numpy.random.default_rng(seed)``; Gymnasium's
autoreset (NEXT_STEP) restarts every lane whose episode ended (random episodes end after
~800-1100 steps). After the reset and after every step, over the whole batch (numpy, no loop
over lanes):

- finite: the observation, the reward and the engine's true and believed configurations;
- in bounds: every observation entry within the bounds of ``single_observation_space``
  (``engine.OBS_LOW`` / ``OBS_HIGH`` in the observation dtype: what ``Box.contains`` tests);
- SE(3), for the poses in the observation (``engine.OBS_INDEX``: X, X_d and X_d,next as a
  row-major rotation and a position) and the frames the engine holds (``engine.cube.T_sc``,
  the true cube in {s}; ``engine.cube.T_ec``, the cube in {e} while grasped; ``engine.T_sg``,
  the goal; ``kinematics.ee_pose(engine.q_true)``, the true end-effector pose):
  max-abs of R^T R - I and |det R - 1| <= tol (1e-9; 1e-6 for the rounding of
  ``--obs-dtype float32`` observations), and the bottom row of the 4x4 frames exactly 0 0 0 1;
- orthonormal axes: the true cube and goal x and y axes in {e} of the observation (``cube_R``,
  ``goal_R``): max-abs of the 2x2 Gram matrix minus I <= tol (z = x cross y, so det is +1).

Random actions never close the gripper on the cube (``engine.cube.T_ec`` stays the identity):
``--policy pi`` steps ``agents.FeedforwardPIPolicy`` instead, which grasps, carries and places
it (PI episodes last ~2700 steps, so run it with ``--lanes 2048 --steps 5000``). The table
counts the lane-steps with the cube grasped.

The first failure prints its check, step, lane and value and exits 1. Resident memory (VmRSS
of /proc/self/status) is read every ``--rss-every`` steps: the table gives it at the start
(after imports and the kernel load, before the N-lane env is built), after the warm-up
(``--warmup`` steps, default half the run, which holds the first wave of autoresets), its peak
and at the end; memory is flat when end - after-warm-up is below ``--rss-bound`` MB (5 by
default), else the script exits 1 after the table. The wall time is that of the stepping loop
with the checks (and the policy; the kernels are loaded before it, on a 4-lane env); the env's
own share (``step`` calls only) is given beside it. The load average before and after is
printed, since on a shared machine other processes slow every rate.

Usage::

    python benchmarks/soak.py               # 4096 lanes x 2500 steps = 1.02e7 lane-steps (~2 min)
    python benchmarks/soak.py --steps 50    # a smoke test
    python benchmarks/soak.py --policy pi --lanes 2048 --steps 5000    # grasps too (~4 min)
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from agents.feedforward_pi import FeedforwardPIPolicy
from youbot_env.core.kinematics import ee_pose
from youbot_env.envs.vector_env import YoubotPickAndPlaceVectorEnv
from youbot_env.sim.config import PERTURBED
from youbot_env.sim.engine import OBS_FIELDS, OBS_INDEX

Array = NDArray[np.float64]

TOL = 1e-9
"""SE(3) tolerance of float64 frames (the engine's state, and float64 observations)."""
TOL_FLOAT32 = 1e-6
"""SE(3) tolerance of float32 observations (~8 float32 epsilons: each entry is rounded)."""
OBS_LABELS = tuple(f"{f.name}[{label}]" for f in OBS_FIELDS for label in f.labels)
BOTTOM = np.array([0.0, 0.0, 0.0, 1.0])


class SoakFailure(Exception):
    """A check failed: the message names the check, step, lane and value."""


@dataclass
class Record:
    """The worst value of one check over the run, and where it was seen."""

    tol: float
    worst: float = 0.0
    step: int = -1
    lane: int = -1
    passed: int = 0


@dataclass
class Stats:
    """Every check's record, by name, in the order first seen."""

    records: dict[str, Record] = field(default_factory=dict)

    def check(self, step: int, name: str, dev: Array, tol: float, what: Callable[[int], str]) -> None:
        """Record the per-lane deviations ``dev`` (N,) of check ``name``; raise on one above ``tol``.

        Args:
            step: the step (0: the reset).
            name: the check's name.
            dev: (N,) deviation of each lane (NaN counts as a failure).
            tol: largest deviation allowed.
            what: the failing lane's value in words, for the message.

        Raises:
            SoakFailure: a lane's deviation is above ``tol`` or not finite.
        """
        rec = self.records.setdefault(name, Record(tol))
        bad = np.flatnonzero(~(dev <= tol))
        if bad.size:
            lane = int(bad[0])
            value = float(dev[lane])
            raise SoakFailure(
                f"FAIL {name}: step {step}, lane {lane}: deviation {value!r} > {tol:g} ({what(lane)})"
            )
        lane = int(np.argmax(dev))
        if dev[lane] > rec.worst:
            rec.worst, rec.step, rec.lane = float(dev[lane]), step, lane
        rec.passed += dev.size


def rss_mb() -> float:
    """This process's resident memory (VmRSS), MB."""
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    raise RuntimeError("no VmRSS in /proc/self/status")


def load() -> str:
    """The 1-, 5- and 15-minute load averages and the core count."""
    return "load average " + ", ".join(f"{v:.2f}" for v in os.getloadavg()) + f" on {os.cpu_count()} cores"


def rotation_errors(R: Array) -> tuple[Array, Array]:
    """Per-lane max-abs of R^T R - I and |det R - 1| of (N, 3, 3) rotations.

    det R is the triple product r1 . (r2 x r3) of the rows (equal to ``np.linalg.det`` within
    a few 1e-16, and 3x faster on a batch).
    """
    gram = np.matmul(R.transpose(0, 2, 1), R)
    det = (R[:, 0] * np.cross(R[:, 1], R[:, 2])).sum(axis=1)
    return np.abs(gram - np.eye(3)).max(axis=(1, 2)), np.abs(det - 1.0)


def axes_error(axes: Array) -> Array:
    """Per-lane max-abs of the Gram matrix of (N, 6) x, y axes minus I (2x2)."""
    x, y = axes[:, :3], axes[:, 3:]
    gram = np.stack([(x * x).sum(1) - 1.0, (y * y).sum(1) - 1.0, (x * y).sum(1)], axis=1)
    return np.abs(gram).max(axis=1)


def check_finite(
    stats: Stats, step: int, name: str, a: NDArray[np.floating], labels: tuple[str, ...]
) -> None:
    """Check that every entry of the (N, d) array ``a`` is finite; a failure names the entry."""
    bad = ~np.isfinite(a)

    def what(lane: int) -> str:
        j = int(np.flatnonzero(bad[lane])[0])
        return f"{labels[j]} = {float(a[lane, j])!r}"

    stats.check(step, f"finite: {name}", bad.sum(axis=1).astype(np.float64), 0.0, what)


def check_frame(stats: Stats, step: int, name: str, T: Array) -> None:
    """SE(3) checks of (N, 4, 4) float64 frames: rotation (tol ``TOL``), bottom row 0 0 0 1 exactly."""
    orth, det = rotation_errors(T[:, :3, :3])

    def show(lane: int) -> str:
        return f"{name} = {T[lane].tolist()}"

    stats.check(step, f"SE(3) R^T R - I: {name}", orth, TOL, show)
    stats.check(step, f"SE(3) det R - 1: {name}", det, TOL, show)
    stats.check(step, f"SE(3) bottom row: {name}", np.abs(T[:, 3] - BOTTOM).max(axis=1), 0.0, show)


def check_obs(stats: Stats, step: int, obs: NDArray[np.floating], space: spaces.Box, tol: float) -> None:
    """Space bounds and SE(3) checks of the observation's poses (X, X_d, X_d,next) and cube / goal axes."""
    low, high = space.low, space.high
    out = np.maximum(low - obs, obs - high).max(axis=1)

    def outside(lane: int) -> str:
        j = int(np.argmax(np.maximum(low - obs[lane], obs[lane] - high)))
        return f"{OBS_LABELS[j]} = {float(obs[lane, j])!r} not in [{low[j]}, {high[j]}]"

    stats.check(step, "obs within the observation space", np.maximum(out, 0.0), 0.0, outside)
    x = obs.astype(np.float64)
    for pose in ("X", "X_d", "X_d_next"):
        R = x[:, OBS_INDEX[f"{pose}_R"]].reshape(-1, 3, 3)
        orth, det = rotation_errors(R)

        def show(lane: int, R: Array = R, pose: str = pose) -> str:
            return f"obs {pose}_R = {R[lane].tolist()}"

        stats.check(step, f"SE(3) R^T R - I: obs {pose}", orth, tol, show)
        stats.check(step, f"SE(3) det R - 1: obs {pose}", det, tol, show)
    for block in ("cube_R", "goal_R"):
        axes = x[:, OBS_INDEX[block]]

        def show_axes(lane: int, axes: Array = axes, block: str = block) -> str:
            return f"obs {block} = {axes[lane].tolist()}"

        stats.check(step, f"axes Gram - I: obs {block}", axes_error(axes), tol, show_axes)


def check_step(
    stats: Stats,
    step: int,
    obs: NDArray[np.floating],
    reward: Array,
    envs: YoubotPickAndPlaceVectorEnv,
    tol: float,
) -> None:
    """Every check of one step (``step`` 0: the reset) over the whole batch."""
    engine = envs.engine
    check_finite(stats, step, "observation", obs, OBS_LABELS)
    check_finite(stats, step, "reward", reward[:, None], ("reward",))
    check_finite(stats, step, "engine.q_true", engine.q_true, tuple(f"q[{j}]" for j in range(12)))
    check_finite(stats, step, "engine.q_bel", engine.q_bel, tuple(f"q[{j}]" for j in range(12)))
    check_obs(stats, step, obs, envs.single_observation_space, tol)
    cube = engine.cube
    check_frame(stats, step, "engine.cube.T_sc", cube.T_sc)
    check_frame(stats, step, "engine.cube.T_ec", cube.T_ec)
    check_frame(stats, step, "engine.T_sg", engine.T_sg)
    check_frame(stats, step, "ee_pose(engine.q_true)", ee_pose(engine.q_true))


def load_kernels(obs_dtype: str, policy: str) -> None:
    """Make the first call of every kernel the soak uses (compile or load from the cache)."""
    envs = YoubotPickAndPlaceVectorEnv(4, config=PERTURBED, obs_dtype=obs_dtype)
    obs, _ = envs.reset(seed=0)
    if policy == "pi":
        FeedforwardPIPolicy(envs).predict(obs)
    envs.step(np.zeros((4, envs.config.action_dim), dtype=np.float32))
    ee_pose(envs.engine.q_true)
    envs.close()


@dataclass
class Run:
    """What the stepping loop measured (RSS in MB)."""

    lanes: int
    steps: int
    warmup: int
    policy: str
    obs_dtype: str
    ended: int = 0
    grasped: int = 0
    wall: float = 0.0
    env_time: float = 0.0
    rss_start: float = 0.0
    rss_reset: float = 0.0
    rss_warm: float = 0.0
    rss_peak: float = 0.0
    rss_end: float = 0.0


def soak(args: argparse.Namespace, stats: Stats) -> Run:
    """Reset, then step ``args.steps`` times with random actions, checking every step.

    Raises:
        SoakFailure: the first failed check.
    """
    warmup = min(max(args.warmup or args.steps // 2, 1), args.steps)
    run = Run(args.lanes, args.steps, warmup, args.policy, args.obs_dtype)
    tol = TOL if args.obs_dtype == "float64" else TOL_FLOAT32
    run.rss_start = rss_mb()
    envs = YoubotPickAndPlaceVectorEnv(args.lanes, config=PERTURBED, obs_dtype=args.obs_dtype)
    rng = np.random.default_rng(args.seed)
    shape = (args.lanes, envs.config.action_dim)
    pi = FeedforwardPIPolicy(envs) if args.policy == "pi" else None
    obs, _ = envs.reset(seed=args.seed)
    check_step(stats, 0, obs, np.zeros(args.lanes), envs, tol)
    run.rss_reset = rss_mb()
    t0 = time.perf_counter()
    for step in range(1, args.steps + 1):
        actions = rng.uniform(-1.0, 1.0, shape).astype(np.float32) if pi is None else pi.predict(obs)[0]
        t_env = time.perf_counter()
        obs, reward, terminated, truncated, info = envs.step(actions)
        run.env_time += time.perf_counter() - t_env
        run.ended += int(np.count_nonzero(terminated | truncated))
        run.grasped += int(np.count_nonzero(info["grasped"]))
        check_step(stats, step, obs, reward, envs, tol)
        if step == run.warmup:
            run.rss_warm = run.rss_peak = rss_mb()
        elif step > run.warmup and (step % args.rss_every == 0 or step == args.steps):
            run.rss_peak = max(run.rss_peak, rss_mb())
        if step % max(args.steps // 10, 1) == 0:
            rate = args.lanes * step / (time.perf_counter() - t0)
            print(
                f"  step {step}: {rate:,.0f} lane-steps/s, {run.ended} ended, RSS {rss_mb():.1f} MB",
                flush=True,
            )
    run.wall = time.perf_counter() - t0
    run.rss_end = rss_mb()
    envs.close()
    return run


def table(head: tuple[str, ...], rows: list[tuple[str, ...]]) -> str:
    """A Markdown table, the first column left-aligned, the others right-aligned."""
    widths = [max(len(r[i]) for r in (head, *rows)) for i in range(len(head))]

    def line(cells: tuple[str, ...]) -> str:
        pairs = enumerate(zip(cells, widths, strict=True))
        return "| " + " | ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in pairs) + " |"

    return "\n".join([line(head), "|" + "|".join("-" * (w + 2) for w in widths) + "|", *map(line, rows)])


def check_rows(stats: Stats) -> list[tuple[str, ...]]:
    """One row per check: tolerance, worst value, where, lane-steps passed."""
    return [
        (name, f"{r.tol:g}", f"{r.worst:.3g}", f"{r.step}/{r.lane}" if r.step >= 0 else "-", f"{r.passed:,}")
        for name, r in stats.records.items()
    ]


def summary_rows(run: Run, stats: Stats, rss_bound: float, loads: tuple[str, str]) -> list[tuple[str, ...]]:
    """The soak's figures, one per row."""
    lane_steps = run.lanes * run.steps
    frames = {k: r for k, r in stats.records.items() if k.startswith(("SE(3) R", "SE(3) det", "axes"))}
    worst = max(frames, key=lambda k: frames[k].worst)
    growth = run.rss_end - run.rss_warm
    verdict = "flat" if growth < rss_bound else "NOT flat"
    checks = f"{len(stats.records)} checks x {run.steps + 1} steps (reset + steps) x {run.lanes} lanes"
    rate = f"{lane_steps / run.wall:,.0f} (env.step alone {lane_steps / run.env_time:,.0f})"
    deviation = f"{frames[worst].worst:.3g} ({worst}; tolerance {frames[worst].tol:g})"
    flat = f"{growth:+.2f} MB ({100 * growth / run.rss_warm:+.2f} %): {verdict} (bound {rss_bound:g} MB)"
    return [
        ("lane-steps", f"{run.lanes} lanes x {run.steps} steps = {lane_steps:,} ({lane_steps:.3g})"),
        ("actions, observations", f"{run.policy}, {run.obs_dtype}"),
        ("episodes ended (terminated or truncated)", f"{run.ended:,}"),
        ("lane-steps with the cube grasped (T_ec in use)", f"{run.grasped:,}"),
        ("wall time, stepping + checks", f"{run.wall:.1f} s (env.step alone {run.env_time:.1f} s)"),
        ("lane-steps/s, with checks", rate),
        ("checks passed", f"{sum(r.passed for r in stats.records.values()):,} = {checks}"),
        ("max SE(3) / axes deviation seen", deviation),
        ("RSS start (kernels loaded, no env)", f"{run.rss_start:.1f} MB"),
        ("RSS after the N-lane reset", f"{run.rss_reset:.1f} MB"),
        (f"RSS after warm-up (step {run.warmup})", f"{run.rss_warm:.1f} MB"),
        ("RSS peak after warm-up", f"{run.rss_peak:.1f} MB ({run.rss_peak - run.rss_warm:+.2f} MB)"),
        ("RSS end", f"{run.rss_end:.1f} MB"),
        ("RSS growth after warm-up", flat),
        ("load before", loads[0]),
        ("load after", loads[1]),
    ]


def main() -> int:
    """Run the soak and print its tables; the exit status is 0 when every check held."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--lanes", type=int, default=4096, help="N, the vector env's lanes (default 4096)")
    parser.add_argument("--steps", type=int, default=2500, help="steps of the batch (default 2500)")
    parser.add_argument(
        "--seed", type=int, default=0, help="reset seed and action generator seed (default 0)"
    )
    parser.add_argument("--policy", choices=("random", "pi"), default="random", help="default random")
    parser.add_argument(
        "--obs-dtype", choices=("float64", "float32"), default="float64", help="default float64"
    )
    parser.add_argument(
        "--warmup", type=int, default=None, help="steps before the warm RSS (default steps // 2)"
    )
    parser.add_argument("--rss-every", type=int, default=50, help="read VmRSS every K steps (default 50)")
    parser.add_argument(
        "--rss-bound", type=float, default=5.0, help="flat: RSS growth after warm-up below (MB)"
    )
    args = parser.parse_args()
    if args.lanes < 1 or args.steps < 1 or args.rss_every < 1:
        parser.error("--lanes, --steps and --rss-every must be >= 1")
    before = load()
    print(f"before: {before}")
    t_start = time.perf_counter()
    stats = Stats()
    try:
        load_kernels(args.obs_dtype, args.policy)
        run = soak(args, stats)
    except SoakFailure as exc:
        print(exc)
        return 1
    after = load()
    print(table(("check", "tolerance", "max seen", "at step/lane", "lane-steps passed"), check_rows(stats)))
    print()
    rows = summary_rows(run, stats, args.rss_bound, (before, after))
    print(table(("soak", "result"), rows))
    print(f"\nafter: {after}; total {time.perf_counter() - t_start:.0f} s")
    return 0 if run.rss_end - run.rss_warm < args.rss_bound else 1


if __name__ == "__main__":
    sys.exit(main())
