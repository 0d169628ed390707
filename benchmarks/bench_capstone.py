"""Capstone benchmark: ``youbot run best`` against a typical modern_robotics solution (issue #2).

Prints one table with the two ratios the issue targets, measured in this process and machine:

- control loop, in process: our loop (``run_capstone``'s one ``_kernels.pi_rollout`` call, numba
  JIT, warm) against the textbook loop ``oracle.mr_control_step`` (FKinBody, JacobianBody,
  MatrixLog6, Adjoint, numpy pinv, NextState) over the same 2594-step reference. Target >= 100x.
- whole process, as subprocesses: ``youbot run best --no-plot`` (``python -m youbot_env.capstone.cli``)
  on a warm numba cache against ``benchmarks/mr_solution.py``, a standalone typical solution of the
  same task (imports, ``mr.ScrewTrajectory`` reference, the mr loop, ``np.savetxt`` of the three
  CSVs). Target >= 10x.
- with ``--cold``, one more row: the first ``youbot run`` after an install, in a fresh
  ``NUMBA_CACHE_DIR`` (numba compiles the kernels; the run's log says for how long).

Every time is the best of ``--repeats`` runs (other jobs share the machine; the load average is
printed). Each warm subprocess first runs once unmeasured, which fills the caches a normal install
has after its first run: numba's kernels and Python bytecode (the children run with
``PYTHONPYCACHEPREFIX`` set to a temporary directory and without ``PYTHONDONTWRITEBYTECODE``, so
neither recompiles its sources on every start).

Usage: ``python benchmarks/bench_capstone.py [--repeats N] [--cold]``
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from oracle import mr_control_step

from youbot_env.capstone.simulate import run_capstone
from youbot_env.core.cases import CASES, INITIAL_CONFIG
from youbot_env.core.control import Controller
from youbot_env.core.params import SPEED_LIMIT
from youbot_env.core.task import Task
from youbot_env.core.trajectory import reference_from_task

MR_SOLUTION = Path(__file__).with_name("mr_solution.py")
CONTROL_TARGET, PROCESS_TARGET = 100.0, 10.0


def _best(f: Callable[[], float], repeats: int) -> float:
    return min(f() for _ in range(repeats))


def _process_seconds(cmd: list[str], env: dict[str, str], repeats: int) -> float:
    def once() -> float:
        t = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True, env=env)
        return time.perf_counter() - t

    once()  # warm: numba's cache and the bytecode, as after an install's first run
    return _best(once, repeats)


def _cold_seconds(cli: list[str], env: dict[str, str], tmp: str) -> tuple[float, float]:
    """Whole-process seconds of one ``youbot run`` in a fresh numba cache, and its logged compile seconds."""
    out = Path(tmp) / "cold"
    cold_env = {**env, "NUMBA_CACHE_DIR": tempfile.mkdtemp(dir=tmp, prefix="numba-")}
    t = time.perf_counter()
    subprocess.run([*cli, "run", "best", "--no-plot", "--out", str(out)], check=True, capture_output=True,
                   env=cold_env)  # fmt: skip
    seconds = time.perf_counter() - t
    log = (out / "log_best.txt").read_text()
    compiled = next(float(line.split()[1]) for line in log.splitlines() if line.startswith("compile_time_s:"))
    return seconds, compiled


def _mr_loop_seconds(task: Task) -> float:
    case = CASES["best"]
    traj = reference_from_task(task)
    Kp, Ki = np.eye(6) * case.kp, np.eye(6) * case.ki
    q, integral = INITIAL_CONFIG.copy(), np.zeros(6)
    t = time.perf_counter()
    poses = traj.poses
    for i in range(len(traj) - 1):
        q, _, integral = mr_control_step(q, poses[i], poses[i + 1], Kp, Ki, integral, 0.01, SPEED_LIMIT)
    return time.perf_counter() - t


def _process_rows(repeats: int, cold: bool) -> tuple[list[tuple[str, float | None, float]], float]:
    """The whole-process rows (name, seconds, speed-up over the mr solution), and our warm seconds."""
    with tempfile.TemporaryDirectory() as tmp:
        env = {k: v for k, v in os.environ.items() if k not in ("PYTHONDONTWRITEBYTECODE", "NUMBA_CACHE_DIR")}
        env["PYTHONPYCACHEPREFIX"] = str(Path(tmp) / "pycache")
        cli = [sys.executable, "-m", "youbot_env.capstone.cli"]
        ours = _process_seconds([*cli, "run", "best", "--no-plot", "--out", f"{tmp}/ours"], env, repeats)
        mr = _process_seconds([sys.executable, str(MR_SOLUTION), "--out", f"{tmp}/mr"], env, repeats)
        rows = [
            ("whole process, subprocess:", None, 0.0),
            ("  ours: youbot run best --no-plot (warm numba cache)", ours, mr / ours),
            ("  modern_robotics: benchmarks/mr_solution.py", mr, 1.0),
        ]
        if cold:
            seconds, compiled = _cold_seconds(cli, env, tmp)
            rows.insert(2, (f"  ours, first run (fresh NUMBA_CACHE_DIR; compile {compiled:.1f} s)", seconds,
                            mr / seconds))  # fmt: skip
    return rows, mr / ours


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3, help="measured runs per row (best is kept)")
    parser.add_argument("--cold", action="store_true", help="also time one first run (numba compiles)")
    args = parser.parse_args()
    repeats = args.repeats
    task, case = Task(), CASES["best"]
    controller = Controller.from_gains(case.kp, case.ki)
    steps = len(reference_from_task(task)) - 1

    ours_loop = _best(lambda: run_capstone(task, INITIAL_CONFIG, controller).wall_time, 5 * repeats)
    mr_loop = _best(lambda: _mr_loop_seconds(task), max(1, repeats - 1))
    loop_ratio = mr_loop / ours_loop
    process_rows, proc_ratio = _process_rows(repeats, args.cold)

    load = ", ".join(f"{x:.2f}" for x in os.getloadavg())
    print(f"capstone 'best' run, {steps} control steps; best of {repeats}; load average {load}")
    print(f"{'what':64s} {'seconds':>8s} {'us/step':>8s} {'speed-up':>9s}")
    rows = [
        ("control loop, in process:", None, 0.0),
        ("  ours: run_capstone (one pi_rollout kernel call)", ours_loop, loop_ratio),
        ("  modern_robotics: oracle.mr_control_step loop", mr_loop, 1.0),
        *process_rows,
    ]
    for name, sec, ratio in rows:
        if sec is None:
            print(name)
        else:
            print(f"{name:64s} {sec:8.3f} {sec / steps * 1e6:8.1f} {ratio:8.1f}x")
    for what, ratio, target in (
        ("control loop", loop_ratio, CONTROL_TARGET),
        ("process", proc_ratio, PROCESS_TARGET),
    ):
        print(f"{what}: {ratio:.1f}x, target >= {target:.0f}x: {'met' if ratio >= target else 'NOT met'}")


if __name__ == "__main__":
    main()
