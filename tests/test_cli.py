"""End-to-end tests of the ``youbot`` command (run, check) in temporary directories."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from youbot_env.cases import CASES, INITIAL_CONFIG
from youbot_env.cli import main
from youbot_env.csv_io import read_configs, read_rows, write_configs
from youbot_env.params import T_SE_INITIAL_REFERENCE
from youbot_env.simulate import pose_offset
from youbot_env.task import Task
from youbot_env.trajectory import reference_from_task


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
    traj = reference_from_task(Task(cube_initial=case.cube_initial, cube_goal=case.cube_goal))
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
        [sys.executable, "-m", "youbot_env.cli", "run", "--help"], capture_output=True, text=True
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
        (["run", "best", "--kp", "nan"], "Kp must be finite"),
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


# --- start-up: what the CLI imports, lazy env registration, ahead-of-time kernels -----------------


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


def test_cli_modules_import_neither_numba_nor_gymnasium_nor_matplotlib():
    code = (
        "import sys\n"
        "import youbot_env.cli, youbot_env.simulate, youbot_env.check, youbot_env.csv_io, youbot_env.report\n"
        "print(sorted(m for m in ('numba', 'llvmlite', 'gymnasium', 'matplotlib') if m in sys.modules))\n"
    )
    assert _python(code).split() == ["[]"]


def test_envs_are_registered_whichever_of_gymnasium_and_youbot_env_is_imported_first():
    later = (
        "import importlib.util, sys, youbot_env\n"
        "assert 'gymnasium' not in sys.modules\n"
        "assert importlib.util.find_spec('gymnasium') is not None  # a look-up only, no import\n"
        "import gymnasium as gym\n"
        "print(all(i in gym.registry for i in youbot_env.ENV_IDS))\n"
        "print(gym.__spec__.loader is gym.__loader__, type(gym.__loader__).__name__)\n"
        "print(any(getattr(f, 'youbot_env_hook', False) for f in sys.meta_path))\n"
        "env = gym.make_vec('YoubotPickAndPlace-v0', num_envs=2, vectorization_mode='vector_entry_point')\n"
        "print(type(env.unwrapped).__name__)\n"
    )
    expected = ["True", "True", "SourceFileLoader", "False", "YoubotPickAndPlaceVectorEnv"]
    assert _python(later).split() == expected
    first = "import gymnasium as gym, youbot_env\nprint(all(i in gym.registry for i in youbot_env.ENV_IDS))\n"
    assert _python(first).split() == ["True"]


def _aot_build_or_skip() -> Path:
    from youbot_env import _aot

    path = _aot.artefact_path()
    if not path.is_file() and not _aot.build_in_subprocess(path):
        note = path.with_name(path.name + ".failed")
        why = note.read_text()[-500:] if note.exists() else ""
        pytest.skip(f"no ahead-of-time build on this machine: {why}")
    return path


def _deliverables(d: Path) -> dict[str, str]:
    files = {p.name: p.read_text() for p in sorted(d.iterdir())}
    for name, text in files.items():  # the log's command line and wall time differ between runs
        if name.startswith("log_"):
            files[name] = "\n".join(
                line for line in text.splitlines() if not line.startswith(("command:", "wall_time_s:"))
            )
    return files


def test_run_on_aot_kernels_never_imports_numba_and_writes_the_jit_files(tmp_path):
    _aot_build_or_skip()
    main_then_report = (
        "import sys\nfrom youbot_env.cli import main\n"
        "code = main(sys.argv[1:])\n"
        "print(code, 'numba' in sys.modules)\n"
    )
    aot, jit = tmp_path / "aot", tmp_path / "jit"
    run = ["run", "newTask", "--no-plot", "--out"]
    assert _python(main_then_report, *run, str(aot)).split()[-2:] == ["0", "False"]
    assert _python(main_then_report, *run, str(jit), YOUBOT_AOT="0").split()[-2:] == ["0", "True"]
    assert _deliverables(aot) == _deliverables(jit)
    poses = ["--cube-initial", "-0.5", "1.0", "0.5", "--cube-goal", "1.0", "-0.5", "-0.8"]
    check = ["check", str(aot / "robot_config_newTask.csv"), *poses]
    assert _python(main_then_report, *check).split()[-2:] == ["0", "False"]


def test_a_failed_aot_build_falls_back_to_the_jit_and_is_not_retried(tmp_path, monkeypatch):
    from youbot_env import _aot, _kernels

    calls = []

    def failing_run(*args, **kwargs):
        calls.append(args)
        return subprocess.CompletedProcess(args, 1, "", "error: no C compiler")

    monkeypatch.setattr(_aot, "cache_dir", lambda: tmp_path)
    monkeypatch.setattr(_kernels, "is_materialized", lambda: False)
    monkeypatch.setattr(subprocess, "run", failing_run)
    assert _aot.enable() is False
    assert _aot.enable() is False
    assert len(calls) == 1  # the failure is remembered for this build key
    (note,) = tmp_path.glob("*.failed")
    assert "no C compiler" in note.read_text()
    monkeypatch.setenv("YOUBOT_AOT", "0")
    assert _aot.enable() is False


@pytest.mark.parametrize(
    ("argv", "preset", "expected"),
    [
        (["run", "best"], None, "1"),
        (["check", "x.csv"], None, "1"),
        (["train"], None, "None"),
        (["run"], "3", "3"),
    ],
)
def test_run_and_check_start_numpy_with_one_openblas_thread(argv, preset, expected):
    code = f"import os, sys\nsys.argv = ['youbot', *{argv!r}]\nimport youbot_env.cli\n"
    code += "print(os.environ.get('OPENBLAS_NUM_THREADS'))\n"
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    if preset is not None:
        env["OPENBLAS_NUM_THREADS"] = preset
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env)
    assert out.stdout.split() == [expected]
