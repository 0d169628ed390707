"""End-to-end tests of the ``youbot`` command (run, check) in temporary directories."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from youbot_env.capstone.cli import main
from youbot_env.capstone.simulate import pose_offset
from youbot_env.core.cases import CASES, INITIAL_CONFIG
from youbot_env.core.csv_io import read_configs, read_rows, write_configs
from youbot_env.core.params import T_SE_INITIAL_REFERENCE
from youbot_env.core.task import Task
from youbot_env.core.trajectory import reference_from_task


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[int, Path]]:
    out = {}
    for name in CASES:
        d = tmp_path_factory.mktemp(name)
        code = main(["run", name, "--out", str(d), "--no-plot" if name != "best" else "--k=1"])
        out[name] = (code, d)
    return out


@pytest.mark.parametrize("name", list(CASES))
def test_run_writes_every_deliverable_and_succeeds(runs, name):
    code, d = runs[name]
    assert code == 0, (d / f"log_{name}.txt").read_text()
    configs, gripper = read_configs(d / f"robot_config_{name}.csv")
    xerr = read_rows(d / f"xerr_{name}.csv", 6)
    ref = read_rows(d / f"reference_{name}.csv", 13)
    assert len(xerr) == len(configs) - 1
    assert len(ref) == len(configs)  # k = 1: one reference row per 0.01 s
    np.testing.assert_allclose(configs[0], INITIAL_CONFIG)
    assert not np.allclose(configs[-1], 0.0)  # the last row is a real state, not zeros
    assert set(np.unique(gripper)) == {0.0, 1.0}
    log = (d / f"log_{name}.txt").read_text()
    for key in ("command:", "Kp:", "Ki:", "joint_limit_method:", "success: True", "cube_initial:"):
        assert key in log
    if name == "best":
        assert (d / "xerr_best.png").stat().st_size > 10_000
    else:
        assert not (d / f"xerr_{name}.png").exists()


def test_initial_error_is_at_least_30_degrees_and_20_cm():
    angle, dist = pose_offset(INITIAL_CONFIG, T_SE_INITIAL_REFERENCE)
    assert np.degrees(angle) >= 30.0
    assert dist >= 0.2


def _xerr_and_segment1_end(d: Path, name: str) -> tuple[np.ndarray, np.ndarray, int]:
    case = CASES[name]
    traj = reference_from_task(
        Task(cube_initial=case.cube_initial, cube_goal=case.cube_goal), method=case.trajectory_method
    )
    seg1_end = int(np.flatnonzero(traj.segment == 0)[-1])
    xerr = read_rows(d / f"xerr_{name}.csv", 6)
    return xerr, np.linalg.norm(xerr, axis=1), seg1_end


def test_best_converges_early_without_overshoot(runs):
    _, d = runs["best"]
    xerr, e, seg1_end = _xerr_and_segment1_end(d, "best")
    first_small = int(np.argmax(e < 0.02 * e[0]))
    assert 0 < first_small < 0.25 * seg1_end  # error gone early in segment 1
    # No overshoot while converging: no component swings past zero by more than 5 % of its start.
    for j in range(6):
        if abs(xerr[0, j]) > 1e-2:
            assert np.min(np.sign(xerr[0, j]) * xerr[:first_small, j]) > -0.05 * abs(xerr[0, j])


def test_overshoot_overshoots_and_settles_within_segment1(runs):
    _, d = runs["overshoot"]
    xerr, e, seg1_end = _xerr_and_segment1_end(d, "overshoot")
    swings = [
        np.min(np.sign(xerr[0, j]) * xerr[:seg1_end, j]) / abs(xerr[0, j])
        for j in range(6)
        if abs(xerr[0, j]) > 1e-2
    ]
    assert min(swings) < -0.1  # some component swings past zero by > 10 % of its start
    assert e[seg1_end] < 0.1 * e[0]  # settled (to 10 % of the start) before the end of segment 1


def test_help_explains_every_option_with_units():
    out = subprocess.run(
        [sys.executable, "-m", "youbot_env.capstone.cli", "run", "--help"], capture_output=True, text=True
    )
    assert out.returncode == 0
    for opt in ("--cube-initial", "--cube-goal", "--kp", "--ki", "--no-joint-limits", "--joint-limit-method",
                "--k", "--speed-limit", "--no-plot", "--config", "rad/s", "(m)", "default"):  # fmt: skip
        assert opt in out.stdout, opt


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["run", "bestest"], "unknown case 'bestest'"),
        (["run", "best", "--k", "0"], "--k must be an integer >= 1"),
        (["run", "best", "--speed-limit", "-1"], "--speed-limit must be a finite number in (0, inf)"),
        (["run", "best", "--kp", "1", "2", "3"], "--kp takes 1 or 6 values"),
        (["run", "best", "--ki", "-1"], "--ki must be a finite number in [0, inf), got -1.0"),
        (["run", "best", "--cube-initial", "9", "0", "0"], "cube_initial is out of reach"),
        (["run", "best", "--cube-initial", "0", "-1", "0"], "overlap"),
        (["run", "best", "--config", "/nonexistent.yml"], "no such file"),
    ],
)
def test_bad_input_gives_one_clear_line_and_exit_2(argv, message, capsys, tmp_path):
    code = main([*argv, "--out", str(tmp_path)] if argv[0] == "run" and "--out" not in argv else argv)
    err = capsys.readouterr().err
    assert code == 2
    assert message in err
    assert "Traceback" not in err


def test_config_file_unknown_key_is_named(tmp_path, capsys):
    cfg = tmp_path / "c.yml"
    cfg.write_text("initial_config: [0,0,0,0,0,0,0,0,0,0,0,0]\nwheel_size: 3\n")
    assert main(["run", "best", "--config", str(cfg), "--out", str(tmp_path)]) == 2
    assert "unknown keys ['wheel_size']" in capsys.readouterr().err


def test_check_agrees_with_run_and_reads_sidecar(runs, tmp_path, capsys):
    _, d = runs["newTask"]
    start, goal = (list(map(str, p)) for p in (CASES["newTask"].cube_initial, CASES["newTask"].cube_goal))
    code = main(
        ["check", str(d / "robot_config_newTask.csv"), "--cube-initial", *start, "--cube-goal", *goal]
    )
    assert code == 0
    assert "SUCCESS" in capsys.readouterr().out
    # With the default (capstone) cube poses the same CSV picks up nothing.
    assert main(["check", str(d / "robot_config_newTask.csv")]) == 1
    # A sidecar gives the poses.
    csv = tmp_path / "ep.csv"
    csv.write_bytes((d / "robot_config_newTask.csv").read_bytes())
    (tmp_path / "ep.json").write_text(json.dumps({"cube_initial": CASES["newTask"].cube_initial,
                                                  "cube_goal": CASES["newTask"].cube_goal}))  # fmt: skip
    assert main(["check", str(csv), "--json", str(tmp_path / "v.json")]) == 0
    report = json.loads((tmp_path / "v.json").read_text())
    assert report["success"] is True and report["verdict"]["grasped"] is True


def test_check_reports_speed_violations_and_nonfinite_rows(runs, tmp_path, capsys):
    _, d = runs["best"]
    configs, grip = read_configs(d / "robot_config_best.csv")
    fast = configs.copy()
    fast[500:, 4] += 0.5  # a 50 rad/s jump of J2 into row 501
    write_configs(tmp_path / "fast.csv", fast, grip)
    assert main(["check", str(tmp_path / "fast.csv")]) == 1
    out = capsys.readouterr().out
    assert "speed limit 12.3 rad/s broken between 1 row pairs; worst 49." in out  # J2 moved a bit itself
    assert "rad/s into row 501" in out
    lines = (d / "robot_config_best.csv").read_text().splitlines()
    lines[9] = ",".join(["nan"] * 13)
    (tmp_path / "nan.csv").write_text("\n".join(lines) + "\n")
    assert main(["check", str(tmp_path / "nan.csv")]) == 1
    assert "non-finite values in 1 rows: 10" in capsys.readouterr().out


def test_check_malformed_csv_names_row_and_column(tmp_path, capsys):
    (tmp_path / "bad.csv").write_text("0,0,0,0,0,0,0,0,0,0,0,0,0\n0,0,abc,0,0,0,0,0,0,0,0,0,0\n")
    assert main(["check", str(tmp_path / "bad.csv")]) == 2
    assert "row 2, column 3: 'abc' is not a number" in capsys.readouterr().err
    (tmp_path / "short.csv").write_text("0,0,0\n")
    assert main(["check", str(tmp_path / "short.csv")]) == 2
    assert "row 1 has 3 columns, expected 13" in capsys.readouterr().err


# --- start-up: public import paths, env registration, the first run's compile notice --------------


def _python(code: str, *args: str, **env: str) -> str:
    """Stdout of ``python -c code *args`` in a fresh interpreter, with ``env`` added."""
    out = subprocess.run(
        [sys.executable, "-c", code, *args],
        capture_output=True,
        text=True,
        timeout=900,
        check=True,
        env={**os.environ, **env},
    )
    return out.stdout


@pytest.mark.slow
def test_public_import_paths_of_the_readme_keep_working():
    code = (
        "from youbot_env.kinematics import next_state, ee_pose, jacobian\n"
        "from youbot_env.control import feedback_control\n"
        "from youbot_env.wrappers import RecordRollout\n"
        "from youbot_env.task import Task\n"
        "from youbot_env.simulate import Controller, run_capstone\n"
        "from youbot_env.cases import INITIAL_CONFIG\n"
        "from youbot_env.env import YoubotPickAndPlaceEnv\n"
        "from youbot_env.vector_env import YoubotPickAndPlaceVectorEnv\n"
        "from youbot_env.sb3 import YoubotSB3VecEnv\n"
        "from agents import FeedforwardPIPolicy\n"
        "from youbot_env.core import kinematics, control\n"
        "print(next_state is kinematics.next_state, feedback_control is control.feedback_control)\n"
    )
    assert _python(code).split() == ["True", "True"]


def test_envs_are_registered_whichever_of_gymnasium_and_youbot_env_is_imported_first():
    for code in (
        "import youbot_env\nimport gymnasium as gym\n",
        "import gymnasium as gym\nimport youbot_env\n",
    ):
        code += "print(all(i in gym.registry for i in youbot_env.ENV_IDS))\n"
        assert _python(code).split() == ["True"]


_NOTICE = "compiles its numba kernels once"


@pytest.mark.slow
def test_compile_notice_shows_in_a_fresh_cache_dir_then_not_after_the_stamp(tmp_path):
    code = (
        "import sys\n"
        "from youbot_env.core.first_run import mark_compiled, notice_compile\n"
        "print(notice_compile('a test job', 12.0))\n"
        "if sys.argv[1] == 'mark':\n"
        "    mark_compiled('a test job')\n"
    )

    def run(*args: str) -> subprocess.CompletedProcess[str]:
        env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}
        return subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, env=env)

    first = run("no-mark")  # no stamp written: the next process says it again
    assert first.returncode == 0, first.stderr
    assert first.stdout.split() == ["True"]
    assert first.stderr == (
        "youbot-env: a test job compiles its numba kernels once (about 12 s on a 2-core machine); "
        "later runs load them from numba's cache\n"
    )
    assert run("mark").stderr.count(_NOTICE) == 1
    stamps = list(tmp_path.glob("youbot_env-kernels-a-test-job-*.stamp"))
    assert len(stamps) == 1 and json.loads(stamps[0].read_text())["what"] == "a test job"
    assert not list(tmp_path.glob(".*.tmp"))  # written through a temporary file and a rename
    second = run("mark")
    assert (second.stdout.split(), second.stderr) == (["False"], "")


@pytest.mark.slow
def test_youbot_run_says_it_compiles_on_its_first_run_only(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}  # numba's own default cache
    env["XDG_CACHE_HOME"] = str(tmp_path / "cache")  # where the stamp goes without NUMBA_CACHE_DIR
    cli = [sys.executable, "-m", "youbot_env.capstone.cli"]
    cmd = [*cli, "run", "best", "--no-plot", "--out", str(tmp_path)]
    first = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=900)
    second = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=900)
    assert first.returncode == second.returncode == 0, first.stderr + second.stderr
    assert first.stderr.startswith("youbot-env: youbot run " + _NOTICE)
    assert _NOTICE not in second.stderr
    assert list((tmp_path / "cache" / "youbot_env").glob("youbot_env-kernels-youbot-run-*.stamp"))
    assert "(control loop " in second.stdout and "(compile " not in second.stdout  # nothing compiled
    log = (tmp_path / "log_best.txt").read_text()
    assert "compile_time_s: 0.0\n" in log and "control_loop_s: " in log


def test_stamp_follows_the_kernel_sources(tmp_path, monkeypatch):
    from youbot_env.core import first_run

    src = tmp_path / "_kernels.py"
    src.write_text("x = 1\n")
    monkeypatch.setattr(first_run, "KERNEL_SOURCES", (src,))
    monkeypatch.setattr(first_run.numba.config, "CACHE_DIR", str(tmp_path))
    before = first_run.stamp_path("job")
    assert before.parent == tmp_path and not first_run.is_compiled("job")
    assert first_run.mark_compiled("job") == before and first_run.is_compiled("job")
    assert first_run.stamp_path("other job") != before
    src.write_text("x = 2\n")  # an edited kernel source is a new build: numba recompiles it
    assert first_run.stamp_path("job") != before and not first_run.is_compiled("job")


def test_compile_timer_counts_compiles_not_cached_calls():
    import numba

    from youbot_env.core.first_run import compile_timer

    add_one = numba.njit(lambda x: x + 1)
    with compile_timer() as first:
        assert add_one(1) == 2
    with compile_timer() as second:
        assert add_one(2) == 3
    assert first.seconds > 0.0
    assert second.seconds == 0.0


def test_run_summary_says_compile_apart_from_the_control_loop():
    from types import SimpleNamespace

    from youbot_env.capstone.cli import RunTiming, _summary

    v = SimpleNamespace(grasped=True, placed=True, success=True, reason="ok")
    results = {"steps": 2594, "final_xerr_norm": 3.1e-3}
    first = _summary("best", results, v, RunTiming(wall=21.5, compile=21.2, loop=0.0081), Path("out"))
    warm = _summary("best", results, v, RunTiming(wall=0.3, compile=0.0, loop=0.0081), Path("out"))
    assert first.endswith("; wall 21.50 s (compile 21.20 s, once; control loop 0.008 s); files in out")
    assert warm.endswith("; wall 0.30 s (control loop 0.008 s); files in out")


def test_the_console_script_runs_console_and_passes_the_exit_code(tmp_path: Path) -> None:
    """The installed ``youbot`` is ``cli.console`` (main, then gc.freeze for a quick exit)."""
    from importlib.metadata import entry_points

    assert [ep.value for ep in entry_points(group="console_scripts", name="youbot")] == [
        "youbot_env.capstone.cli:console"
    ]
    code = "import sys; from youbot_env.capstone.cli import console; sys.exit(console())"
    missing = tmp_path / "missing.csv"
    out = subprocess.run([sys.executable, "-c", code, "check", str(missing)], capture_output=True, text=True)
    assert out.returncode == 2
    assert out.stderr == f"youbot: error: [Errno 2] missing.csv: no such file: '{missing}'\n"


def test_a_diverging_run_says_so_and_writes_nothing(tmp_path, capsys):
    assert main(["run", "best", "--no-plot", "--kp", "1e308", "--out", str(tmp_path / "o")]) == 2
    assert capsys.readouterr().err == (
        "youbot: error: the control loop diverged: configuration 1 of 2429 is not finite "
        "(Kp or Ki too large?)\n"
    )
    assert not (tmp_path / "o").exists()
