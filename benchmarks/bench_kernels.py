"""Benchmark of the numba kernels: one control step, and batched lane-steps per second.

Prints a table of
- microseconds per single-lane step along the capstone run: ``control.pi_step`` +
  ``kinematics.next_state_unchecked`` (the package), ``simulate.control_step`` + NextState, the
  whole run in one ``_kernels.pi_rollout`` call (``simulate.run_capstone``, the CLI), and the
  modern_robotics reference ``oracle.mr_control_step`` (FKinBody / JacobianBody / MatrixLog6 /
  numpy pinv / NextState, no joint limits), with the speed-up;
- lane-steps per second at N = 1, 64, 1024, 4096, 16384 for ``next_state + ee_pose + log6`` of the
  pose error (random actions) and for ``pi_step + next_state`` (each lane tracking the capstone
  reference from its own start row), the latter both serial and split over threads.

Usage::

    python benchmarks/bench_kernels.py            # the tables
    python benchmarks/bench_kernels.py --compile  # youbot run best: cold compile, warm run

``--compile`` runs ``youbot run best --no-plot`` in a fresh process with an empty, then the filled,
``NUMBA_CACHE_DIR``, and prints wall and CPU seconds and each top-level kernel's compile CPU
seconds (numba's event API). On a shared machine compare CPU seconds, not wall.
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable

import numba
import numpy as np

from youbot_env.core import _kernels as _kernels
from youbot_env.core import cases, control, kinematics, se3
from youbot_env.core.control import Controller, control_step
from youbot_env.core.task import Task
from youbot_env.core.trajectory import reference_from_task

try:
    from oracle import mr_control_step
except ImportError:  # pragma: no cover - the oracle module is optional here
    import modern_robotics as mr

    from youbot_env.core.params import GEOMETRY

    def mr_control_step(config, Xd, Xd_next, Kp, Ki, integral, dt, speed_limit):  # type: ignore[no-redef]
        """The textbook capstone step with modern_robotics (inline fallback of oracle.mr_control_step)."""
        r, lw = GEOMETRY.wheel_radius, GEOMETRY.half_length + GEOMETRY.half_width
        F = (r / 4) * np.array([[-1 / lw, 1 / lw, 1 / lw, -1 / lw], [1, 1, 1, 1], [-1, 1, -1, 1]])
        F6 = np.vstack([np.zeros((2, 4)), F, np.zeros((1, 4))])
        B, M, T_b0 = GEOMETRY.B_list.T, GEOMETRY.M_0e, GEOMETRY.T_b0
        phi, x, y, theta = config[0], config[1], config[2], config[3:8]
        T_sb = np.array(
            [
                [np.cos(phi), -np.sin(phi), 0, x],
                [np.sin(phi), np.cos(phi), 0, y],
                [0, 0, 1, 0.0963],
                [0, 0, 0, 1],
            ]
        )
        T_0e = mr.FKinBody(M, B, theta)
        X = T_sb @ T_b0 @ T_0e
        Vd = mr.se3ToVec(mr.MatrixLog6(mr.TransInv(Xd) @ Xd_next)) / dt
        Xerr = mr.se3ToVec(mr.MatrixLog6(mr.TransInv(X) @ Xd))
        integral = integral + Xerr * dt
        V = mr.Adjoint(mr.TransInv(X) @ Xd) @ Vd + Kp @ Xerr + Ki @ integral
        Je = np.hstack([mr.Adjoint(mr.TransInv(T_0e) @ mr.TransInv(T_b0)) @ F6, mr.JacobianBody(B, theta)])
        u = np.clip(np.linalg.pinv(Je, rcond=1e-3) @ V, -speed_limit, speed_limit)
        q = config.copy()
        Vb = F @ (u[:4] * dt)
        wz, vx, vy = Vb
        if wz == 0:
            d = np.array([0.0, vx, vy])
        else:
            d = np.array(
                [
                    wz,
                    (vx * np.sin(wz) + vy * (np.cos(wz) - 1)) / wz,
                    (vy * np.sin(wz) + vx * (1 - np.cos(wz))) / wz,
                ]
            )
        c, s = np.cos(phi), np.sin(phi)
        q[:3] += [d[0], c * d[1] - s * d[2], s * d[1] + c * d[2]]
        q[3:8] += u[4:] * dt
        q[8:] += u[:4] * dt
        return q, Xerr, integral


DT = 0.01
SPEED_LIMIT = 12.3
LANES = (1, 64, 1024, 4096, 16384)
CONTROLLER = Controller.from_gains(4.0, 0.2, speed_limit=SPEED_LIMIT)
POSES = reference_from_task(Task()).poses


def _best_time(run: Callable[[], None], repeats: int = 5, min_time: float = 0.2) -> float:
    """Seconds per call: the best of ``repeats`` timings of a loop lasting at least ``min_time``."""
    run()
    calls = 1
    while True:
        start = time.perf_counter()
        for _ in range(calls):
            run()
        elapsed = time.perf_counter() - start
        if elapsed >= min_time:
            break
        calls *= 2
    best = elapsed / calls
    for _ in range(repeats - 1):
        start = time.perf_counter()
        for _ in range(calls):
            run()
        best = min(best, (time.perf_counter() - start) / calls)
    return best


def _along_the_run(
    step: Callable[[np.ndarray, np.ndarray, int], tuple[np.ndarray, np.ndarray]], rows: int = 600
):
    """A callable that runs ``rows`` capstone steps from the initial configuration (per-step cost)."""

    def run() -> None:
        q, integral = cases.INITIAL_CONFIG.copy(), np.zeros(6)
        for i in range(rows):
            q, integral = step(q, integral, i)

    return run, rows


def _rollout_us_per_step() -> float:
    """Microseconds per step of ``_kernels.pi_rollout`` over the whole capstone run (what the CLI runs)."""
    n = len(POSES)
    outs = np.empty((n, 12)), np.empty((n - 1, 6)), np.zeros((n - 1, 5), dtype=bool)
    settings, geo = CONTROLLER.settings(DT), kinematics.geometry_vector(kinematics.GEOMETRY)
    poses = np.ascontiguousarray(POSES)

    def run() -> None:
        _kernels.pi_rollout(cases.INITIAL_CONFIG, poses, CONTROLLER.Kp, CONTROLLER.Ki, settings, geo, *outs)

    return _best_time(run, repeats=3) / (n - 1) * 1e6


def single_lane_table() -> None:
    c = CONTROLLER
    lim = c.speed_limit

    def ours(
        q: np.ndarray, integral: np.ndarray, i: int, method: str = "directional"
    ) -> tuple[np.ndarray, np.ndarray]:
        r = control.pi_step(
            q, integral, POSES[i], POSES[i + 1], DT, c.Kp, c.Ki,
            limits=c.limits, method=method, speed_limit=lim, rcond=c.rcond,
        )  # fmt: skip
        return kinematics.next_state_unchecked(q, r.speeds, DT, lim), r.integral

    def ours_none(q: np.ndarray, integral: np.ndarray, i: int) -> tuple[np.ndarray, np.ndarray]:
        return ours(q, integral, i, "none")

    def via_control_step(q: np.ndarray, integral: np.ndarray, i: int) -> tuple[np.ndarray, np.ndarray]:
        r = control_step(q, integral, POSES[i], POSES[i + 1], DT, c)
        return kinematics.next_state_unchecked(q, r.controls, DT, lim), r.control.integral

    def reference(q: np.ndarray, integral: np.ndarray, i: int) -> tuple[np.ndarray, np.ndarray]:
        q1, _, integral1 = mr_control_step(q, POSES[i], POSES[i + 1], c.Kp, c.Ki, integral, DT, lim)
        return q1, integral1

    print("Single lane, us per control step along the first 600 rows of the capstone run (best of 5)")
    rows = []
    for name, step in (
        ("pi_step + next_state (directional limits)", ours),
        ("pi_step + next_state (no joint limits)", ours_none),
        ("simulate.control_step + next_state", via_control_step),
        ("oracle.mr_control_step (modern_robotics, no limits)", reference),
    ):
        run, n = _along_the_run(step, rows=600 if step is not reference else 100)
        rows.append((name, _best_time(run, repeats=3) / n * 1e6))
    rows.insert(-1, ("pi_rollout: the whole run, one call (run_capstone)", _rollout_us_per_step()))
    width = max(len(r[0]) for r in rows)
    mr_us = rows[-1][1]
    for name, us in rows:
        print(f"  {name:<{width}}  {us:9.2f} us   {mr_us / us:7.1f}x vs modern_robotics")
    print()


def _error_step(n: int, rng: np.random.Generator) -> Callable[[], None]:
    """next_state with random actions, then ee_pose and the log6 pose error to fixed goals."""
    q = cases.INITIAL_CONFIG + rng.normal(scale=0.1, size=(n, 12))
    goals = kinematics.ee_pose(q + rng.normal(scale=0.1, size=(n, 12)))
    actions = [rng.uniform(-SPEED_LIMIT, SPEED_LIMIT, size=(n, 9)) for _ in range(8)]
    state = {"q": q, "k": 0}

    def run() -> None:
        k = state["k"] = (state["k"] + 1) % len(actions)
        state["q"] = kinematics.next_state_unchecked(state["q"], actions[k], DT, SPEED_LIMIT)
        X = kinematics.ee_pose(state["q"])
        se3.log6(se3.trans_inv(X) @ goals)

    return run


def _recorded_run() -> tuple[np.ndarray, np.ndarray]:
    """(configs, integrals) of every row of one capstone run with CONTROLLER (the tracking states)."""
    c = CONTROLLER
    q, integral = cases.INITIAL_CONFIG.copy(), np.zeros(6)
    qs, integrals = [q], [integral]
    for i in range(len(POSES) - 1):
        r = control.pi_step(
            q, integral, POSES[i], POSES[i + 1], DT, c.Kp, c.Ki,
            limits=c.limits, method=c.method, speed_limit=c.speed_limit, rcond=c.rcond,
        )  # fmt: skip
        q, integral = kinematics.next_state_unchecked(q, r.speeds, DT, c.speed_limit), r.integral
        qs.append(q)
        integrals.append(integral)
    return np.array(qs), np.array(integrals)


RUN_CONFIGS, RUN_INTEGRALS = _recorded_run()


def _pi_step(n: int, rng: np.random.Generator, cold: bool = False) -> Callable[[], None]:
    """pi_step + next_state on n lanes, each tracking the capstone reference from its own row.

    By default every lane starts from the recorded run's state at its start row (desynchronised
    capstone runs, the vectorised env's steady state). ``cold``: every lane starts at the initial
    configuration instead, far from its reference row, so most steps hit the joint limits.
    """
    c = CONTROLLER
    start = rng.integers(0, len(POSES) - 400, size=n)
    q = (cases.INITIAL_CONFIG + rng.normal(scale=0.05, size=(n, 12))) if cold else RUN_CONFIGS[start]
    state = {"q": q, "i": np.zeros((n, 6)) if cold else RUN_INTEGRALS[start], "t": 0}

    def run() -> None:
        rows = start + state["t"] % 399
        state["t"] += 1
        r = control.pi_step(
            state["q"], state["i"], POSES[rows], POSES[rows + 1], DT, c.Kp, c.Ki,
            limits=c.limits, method=c.method, speed_limit=c.speed_limit, rcond=c.rcond,
        )  # fmt: skip
        state["q"] = kinematics.next_state_unchecked(state["q"], r.speeds, DT, c.speed_limit)
        state["i"] = r.integral

    return run


def _forced(threshold: int, make: Callable[[], Callable[[], None]], n: int) -> float:
    """Lane-steps per second with pi_step's thread threshold set to ``threshold``."""
    saved = _kernels.PARALLEL_MIN_LANES
    try:
        _kernels.PARALLEL_MIN_LANES = threshold
        return n / _best_time(make())
    finally:
        _kernels.PARALLEL_MIN_LANES = saved


def batched_table() -> None:
    rng = np.random.default_rng(0)
    print(f"Batched lane-steps per second (numba {numba.__version__}, {_kernels.N_THREADS} threads)")
    columns = ("next_state+ee_pose+log6", "pi_step+next_state", "(serial)", "(threads)", "cold starts")
    widths = (24, 19, 9, 9, 11)
    print(f"  {'N':>6}" + "".join(f"  {c:>{w}}" for c, w in zip(columns, widths, strict=True)))
    for n in LANES:
        err = n / _best_time(_error_step(n, rng))
        pi = n / _best_time(_pi_step(n, rng))
        serial = _forced(1 << 62, lambda n=n: _pi_step(n, rng), n)
        threads = _forced(2, lambda n=n: _pi_step(n, rng), n) if n >= 2 else float("nan")
        cold = n / _best_time(_pi_step(n, rng, cold=True))
        print(f"  {n:>6}  {err:>24,.0f}  {pi:>19,.0f}  {serial:>9,.0f}  {threads:>9,.0f}  {cold:>11,.0f}")
    print(
        f"  pi_step: desynchronised capstone runs; threads from N >= {_kernels.PARALLEL_MIN_LANES} "
        "('serial' / 'threads' force one or the other); 'cold starts': every lane at the initial\n"
        "  configuration on a random reference row (large errors, joints at their limits most steps)"
    )
    print()


COMPILE_PROBE = """
import sys, time, resource
import numba.core.event as ev
top, depth = [], [0]
class Top(ev.Listener):  # CPU seconds of every top-level kernel compile (callees included)
    def on_start(self, event):
        depth[0] += 1
        if depth[0] == 1:
            self.t = time.process_time()
    def on_end(self, event):
        depth[0] -= 1
        if depth[0] == 0:
            top.append((event.data["dispatcher"].py_func.__name__, time.process_time() - self.t))
ev.register("numba:compile", Top())
from youbot_env.capstone.cli import main
main(["run", "best", "--no-plot", "--out", sys.argv[1]])
print("KERNELS", ";".join(f"{n}={t:.2f}" for n, t in top))
"""


def compile_table() -> None:
    """Cold and warm ``youbot run best`` as whole processes: wall and CPU s, and each kernel's compile."""
    print("youbot run best --no-plot, whole process (fresh NUMBA_CACHE_DIR, then the filled one)")
    with tempfile.TemporaryDirectory() as cache, tempfile.TemporaryDirectory() as out:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        for label in ("cold (compiles)", "warm (cache filled)"):
            before = resource.getrusage(resource.RUSAGE_CHILDREN)
            start = time.perf_counter()
            run = subprocess.run(
                [sys.executable, "-c", COMPILE_PROBE, out],
                env=env,
                capture_output=True,
                text=True,
                check=True,
            )
            wall = time.perf_counter() - start
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpu = after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime
            print(f"  {label:<22} {wall:6.2f} s wall, {cpu:6.2f} s CPU (load {os.getloadavg()[0]:.1f})")
            kernels = run.stdout.split("KERNELS ")[-1].strip()
            if kernels:
                print(f"    compile CPU s per top-level kernel: {kernels.replace(';', ', ')}")
    print()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--compile", action="store_true", help="only time youbot run's cold compile and warm run"
    )
    args = parser.parse_args()
    if args.compile:
        compile_table()
        return
    single_lane_table()
    batched_table()


if __name__ == "__main__":
    main()
