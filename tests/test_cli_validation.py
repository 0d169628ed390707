"""Bad input to every ``youbot`` command: exit code 2, one line on stderr naming the cause, no traceback.

Each case runs the real command in a subprocess, one per class of bad input (numbers, names,
input files, config files, output places); each is refused before anything is simulated or
compiled, so a case takes about a second. ``{d}`` in an argument is the folder of prepared files.
"""

from __future__ import annotations

import json
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from youbot_env.capstone.cli import main
from youbot_env.core.csv_io import read_rows, write_rows

CLI = [sys.executable, "-m", "youbot_env.capstone.cli"]
ROW = ",".join(["0"] * 13)
FILES: dict[str, bytes] = {
    "regular": b"x",
    "empty.csv": b"",
    "text.csv": b"hello world\nfoo bar\n",
    "short.csv": b"0,0,0\n",
    "ragged.csv": f"{ROW}\n{ROW[:-2]}\n".encode(),
    "word.csv": f"{ROW}\n0,0,abc,0,0,0,0,0,0,0,0,0,0\n".encode(),
    "grip.csv": f"{ROW}\n{ROW[:-1]}0.5\n".encode(),
    "binary.csv": bytes(range(128, 256)) * 3,
    "ok.csv": f"{ROW}\n{ROW}\n".encode(),
    "ok.json": b"{not json",  # the garbled sidecar of ok.csv
    "empty.yml": b"\n",
    "garbled.yml": b"a: [1, 2\n",
    "garbled.json": b"{bad json",
    "binary.yml": bytes(range(128, 256)),
    "list.yml": b"- 1\n- 2\n",
    "unknown.yml": b"wheel_size: 3\n",
    "gripper.yml": b"gripper_time: 0.1\n",
    "scaling.yml": b"time_scaling: septic\n",
    "initial.yml": b"initial_config: [1, 2]\n",
    "pitch.yml": b"grasp_pitch: abc\n",
    "nan.yml": b"min_duration: .nan\n",
    "reward.yml": b"residual_reward: foo\n",
    "notzip/model.zip": b"not a zip",
    "notzip/model.json": b"{}",
    "garbledside/model.json": b"{garbled",
    "noscale/model.json": json.dumps({"algo": "ppo", "space": "twist"}).encode(),
    "badenv/model.json": json.dumps(
        {"algo": "ppo", "residual_scale": 0.2, "space": "twist", "env_kwargs": {"wheel_slip": -1}}
    ).encode(),
    "envkw.yml": b"env_kwargs: {foo: 1}\n",
    "intkey.yml": b"1: 2\n",
    "pose.csv": f"{ROW}\n{ROW}\n".encode(),
    "pose.json": b'{"cube_initial": [1, 2], "cube_goal": [0, -1, 0]}',
}


@pytest.fixture(scope="module")
def d(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder of the prepared files (FILES), a folder ``folder.csv`` and two zips that are not models."""
    root = tmp_path_factory.mktemp("bad")
    for name, data in FILES.items():
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        (root / name).write_bytes(data)
    (root / "folder.csv").mkdir()
    for folder in ("plainzip", "garbledside", "noscale", "badenv"):
        (root / folder).mkdir(exist_ok=True)
        with zipfile.ZipFile(root / folder / "model.zip", "w") as z:  # a zip, but no SB3 model
            z.writestr("data" if folder != "plainzip" else "a.txt", "{}")
            if folder != "plainzip":
                z.writestr("policy.pth", b"")
    (root / "plainzip" / "model.json").write_text("{}")
    return root


def _run(argv: list[str], d: Path) -> subprocess.CompletedProcess[str]:
    args = [a.replace("{d}", str(d)) for a in argv]
    return subprocess.run([*CLI, *args], capture_output=True, text=True, timeout=300, cwd=d)


def _refused(argv: list[str], d: Path, message: str) -> None:
    out = _run(argv, d)
    assert "Traceback" not in out.stderr, out.stderr
    assert out.returncode == 2, out.stderr
    assert len(out.stderr.splitlines()) == 1, out.stderr
    assert message.replace("{d}", str(d)) in out.stderr, out.stderr
    assert out.stdout == ""


R = "run best --no-plot --out {d}/out"
E = "eval --episodes 1"
T = "train --algo sac --out {d}/run"
CASES: list[tuple[str, str, str]] = [  # (id, command line, what stderr says)
    # numbers in flags: text, nan, inf, negative, zero, not an integer, a wrong count of values
    ("text", f"{R} --kp abc", "youbot run: error: argument --kp: must be a finite number, got 'abc'"),
    ("nan", f"{R} --kp nan", "argument --kp: must be a finite number, got 'nan'"),
    ("inf", f"{R} --cube-initial inf 0 0", "argument --cube-initial: must be a finite number, got 'inf'"),
    ("negative", f"{R} --ki -1", "youbot: error: --ki must be a finite number in [0, inf), got -1.0"),
    ("zero", f"{R} --speed-limit 0", "--speed-limit must be a finite number in (0, inf), got 0.0"),
    ("not an int", f"{R} --k 1.5", "argument --k: invalid int value: '1.5'"),
    ("5 gains", f"{R} --kp 1 2 3 4 5", "--kp takes 1 or 6 values, got 5"),
    ("2 of 3", f"{R} --cube-goal 1 2", "argument --cube-goal: expected 3 arguments"),
    ("eval zero", "eval --policy pi --episodes 0", "--episodes must be an integer >= 1, got 0"),
    ("negative seed", f"{E} --policy pi --seed -1", "--seed must be an integer in [0, inf), got -1"),
    ("large seed", f"{T} --seed 4294967296", "--seed must be an integer in [0, 2**32 - 1], got 4294967296"),
    (
        "train nan",
        f"{T} --residual-scale nan",
        "argument --residual-scale: must be a finite number, got 'nan'",
    ),
    # unknown names
    ("case", "run bestest", "unknown case 'bestest'; choose one of best, overshoot, newTask"),
    ("method", f"{R} --joint-limit-method clamp", "--joint-limit-method: invalid choice: 'clamp'"),
    ("flag", f"{R} --kpp 1", "youbot: error: unrecognized arguments: --kpp 1"),
    ("algo", "train --algo a2c --out {d}/run", "argument --algo: invalid choice: 'a2c' (choose from"),
    ("env", f"{E} --policy pi --env Nope-v0", "--env: unknown env id 'Nope-v0'"),
    (
        "foreign env",
        f"{E} --policy pi --env CartPole-v1",
        "--env must be a youbot env id (YoubotPickAndPlace",
    ),
    ("no model", f"{E} --policy {{d}}/no.zip", "youbot: error: no such model file: {d}/no.zip"),
    (
        "not a zip",
        f"{E} --policy {{d}}/notzip/model.zip",
        "model.zip: not a model zip written by youbot train",
    ),
    (
        "zip no model",
        f"{E} --policy {{d}}/plainzip/model.zip",
        "model.zip: not a model zip written by youbot",
    ),
    ("garbled sidecar", f"{E} --policy {{d}}/garbledside/model.zip", "its model.json is not a JSON mapping"),
    ("bad sidecar", f"{E} --policy {{d}}/noscale/model.zip", "and space: 'residual_scale' is missing"),
    ("no policy", E, "give --policy {pi,camera,PATH.zip} or --compare POLICY [POLICY ...]"),
    (
        "two policies",
        f"{E} --policy pi --compare pi",
        "argument --compare: not allowed with argument --policy",
    ),
    ("compare no out", f"{E} --compare pi pi", "--compare needs --out FILE.png"),
    (
        "sidecar env",
        f"{E} --policy {{d}}/badenv/model.zip",
        "env_kwargs: wheel_slip must be a finite number in [0,",
    ),
    (
        "train env",
        f"{T} --config {{d}}/envkw.yml",
        "env_kwargs: unknown env argument(s) ['foo']; allowed: ['",
    ),
    (
        "train goal env",
        f"{T} --env YoubotPickAndPlaceGoal-v0",
        "a residual agent acts on the flat observations of",
    ),
    # CSV files
    ("csv missing", "check {d}/no.csv", "youbot: error: [Errno 2] no.csv: no such file: '{d}/no.csv'"),
    ("csv folder", "check {d}/folder.csv", "folder.csv: is a folder, expected a CSV file of 13 columns"),
    ("csv empty", "check {d}/empty.csv", "empty.csv: file is empty, expected rows of 13 comma-separated"),
    ("csv text", "check {d}/text.csv", "text.csv: row 1 has 1 columns, expected 13"),
    ("csv columns", "check {d}/short.csv", "short.csv: row 1 has 3 columns, expected 13"),
    ("csv ragged", "check {d}/ragged.csv", "ragged.csv: row 2 has 12 columns, expected 13"),
    ("csv word", "check {d}/word.csv", "word.csv: row 2, column 3: 'abc' is not a number"),
    ("csv binary", "check {d}/binary.csv", "binary.csv: not a text CSV (byte 0 is not UTF-8), expected rows"),
    ("csv gripper", "check {d}/grip.csv", "grip.csv: row 2, column 13 (gripper) is 0.5, expected 0 or 1"),
    ("csv sidecar", "check {d}/ok.csv", "ok.json: expected JSON with 'cube_initial' and 'cube_goal'"),
    ("csv sidecar pose", "check {d}/pose.csv", "pose.json: cube_initial must have shape (3,), got (2,)"),
    # YAML / JSON config files
    ("config folder", f"{R} --config {{d}}/folder.csv", "--config must be a file, got the folder"),
    ("config empty", f"{R} --config {{d}}/empty.yml", "empty.yml: file is empty, expected a mapping"),
    ("config yaml", f"{T} --config {{d}}/garbled.yml", "garbled.yml: not valid YAML: line 2, column 1"),
    ("config json", f"{R} --config {{d}}/garbled.json", "garbled.json: not valid JSON: Expecting"),
    ("config binary", f"{R} --config {{d}}/binary.yml", "binary.yml: not a text file (bytes that are not"),
    (
        "config list",
        f"{R} --config {{d}}/list.yml",
        "list.yml: expected a mapping of keys to values, got list",
    ),
    ("config key", f"{R} --config {{d}}/unknown.yml", "unknown keys ['wheel_size']; allowed: ['grasp"),
    (
        "config range",
        f"{R} --config {{d}}/gripper.yml",
        "gripper_time must be a finite number in [0.625, inf)",
    ),
    ("config shape", f"{R} --config {{d}}/initial.yml", "initial_config must have shape (12,), got (2,)"),
    ("config kind", f"{R} --config {{d}}/pitch.yml", "grasp_pitch must be a real number in (-inf, inf)"),
    (
        "config nan",
        f"{R} --config {{d}}/nan.yml",
        "min_duration must be a finite number in (0, inf), got nan",
    ),
    ("config name", f"{T} --config {{d}}/reward.yml", "residual_space / residual_reward: reward must be"),
    ("config keys", f"{R} --config {{d}}/intkey.yml", "intkey.yml: keys must be names, got 1 (int)"),
    # unwritable output places (root writes anywhere chmod allows: a file's path, /proc)
    ("out file", "run best --out {d}/regular/o", "--out must be a folder, got '{d}/regular/o', which lies"),
    ("out proc", "run best --out /proc/youbot-out", "--out: cannot write under '/proc'"),
    ("json proc", "check {d}/word.csv --json /proc/v.json", "--json: cannot write under '/proc'"),
    ("png file", f"{E} --compare pi --out {{d}}/regular/c.png", "--out: cannot write '{d}/regular/c.png'"),
]


REAL_PROCESS: frozenset[str] = frozenset(
    {"text", "nan", "inf", "negative", "zero", "5 gains", "case", "foreign env", "not a zip", "csv missing",
     "csv folder", "csv empty", "csv binary", "config yaml", "config key", "out proc", "png file"}
)  # fmt: skip
"""One case per class runs the installed command in a subprocess (~1 s each: numba's import); all
cases run through ``main`` in this process too."""


@pytest.mark.slow
@pytest.mark.parametrize(("line", "message"), [c[1:] for c in CASES if c[0] in REAL_PROCESS],
                         ids=[c[0] for c in CASES if c[0] in REAL_PROCESS])  # fmt: skip
def test_bad_input_in_a_real_process_is_one_line_exit_2_and_no_traceback(
    d: Path, line: str, message: str
) -> None:
    _refused(line.split(), d, message)


@pytest.mark.parametrize(("line", "message"), [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_bad_input_is_one_line_and_exit_2(
    d: Path, line: str, message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = [a.replace("{d}", str(d)) for a in line.split()]
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's errors
        code = exc.code
    out, err = capsys.readouterr()
    assert (code, out) == (2, ""), err
    assert len(err.splitlines()) == 1, err
    assert message.replace("{d}", str(d)) in err


def test_unknown_sb3_hyperparameter_is_named_before_anything_is_written(
    d: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pytest.importorskip("stable_baselines3")
    assert main(f"{T} --config {d}/unknown.yml".replace("{d}", str(d)).split()) == 2
    err = capsys.readouterr().err
    assert err.startswith("youbot: error: unknown sac hyperparameters ['wheel_size']; allowed: the arguments")
    assert len(err.splitlines()) == 1
    assert not (d / "run").exists()


def test_a_model_on_the_goal_env_is_refused(capsys: pytest.CaptureFixture[str]) -> None:
    model = Path(__file__).parents[1] / "agents" / "models" / "ppo_perturbed" / "model.zip"
    assert main(["eval", "--policy", str(model), "--env", "YoubotPickAndPlaceGoal-v0"]) == 2
    assert capsys.readouterr().err == (
        "youbot: error: --env YoubotPickAndPlaceGoal-v0: a residual agent acts on the flat observations of "
        "['YoubotPickAndPlace-v0', 'YoubotPickAndPlacePerturbed-v0', 'YoubotPickAndPlaceHard-v0']\n"
    )


def test_no_help_has_a_doubled_percent() -> None:
    import argparse

    from youbot_env.capstone.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    # every command's help is read
    assert set(sub.choices) == {"run", "check", "eval", "train", "collect", "sweep"}
    for p in (parser, *sub.choices.values()):
        assert "%%" not in p.format_help(), p.prog
    assert "95 % Wilson interval" in " ".join(sub.choices["eval"].format_help().split())
    assert parser.parse_args(["train", "--out", "r"]).algo == "ppo"  # the default residual agent


# --- youbot check names the cause of a broken speed limit: rows never filled, and jumps ------------


@pytest.fixture(scope="module")
def best_rows(tmp_path_factory: pytest.TempPathFactory) -> np.ndarray:
    """The Scene 6 rows a real ``youbot run best`` writes (and ``youbot check``'s kernels compiled).

    The one ``youbot check`` of them here compiles check's kernels on a cold numba cache, so the
    tests' own checks run warm and their stderr holds no first-run notice, in any test order.
    """
    out = tmp_path_factory.mktemp("best")
    subprocess.run(
        [*CLI, "run", "best", "--no-plot", "--out", str(out)], check=True, capture_output=True, timeout=900
    )
    subprocess.run([*CLI, "check", str(out / "robot_config_best.csv")], capture_output=True, timeout=900)
    return read_rows(out / "robot_config_best.csv", 13)


def _check(rows: np.ndarray, path: Path) -> tuple[int, list[str], dict]:
    write_rows(path, rows)
    argv = [*CLI, "check", str(path), "--json", str(path.with_suffix(".v"))]
    out = subprocess.run(argv, capture_output=True, text=True, timeout=300)
    assert out.stderr == "", out.stderr
    return out.returncode, out.stdout.splitlines(), json.loads(path.with_suffix(".v").read_text())


def test_check_names_a_last_row_of_zeros(best_rows: np.ndarray, tmp_path: Path) -> None:
    rows = best_rows.copy()
    rows[-1] = 0.0  # a preallocated array whose last row was never filled
    code, lines, doc = _check(rows, tmp_path / "zero.csv")
    n = len(rows)
    assert code == 1 and lines[-1] == "FAILURE"
    assert lines[1] == f"row {n} is all zeros (a preallocated array never filled?)"
    assert lines[2].startswith("speed limit 12.3 rad/s broken between 1 row pairs; worst ")
    assert lines[2].endswith(f" rad/s into row {n}")
    assert not any("jumps" in line for line in lines)  # the zero row explains the broken limit
    assert doc["zero_rows"] == [n] and doc["jumps"] == [] and doc["success"] is False


def test_check_names_a_block_of_zero_rows(best_rows: np.ndarray, tmp_path: Path) -> None:
    rows = best_rows.copy()
    rows[-3:] = 0.0
    code, lines, _ = _check(rows, tmp_path / "zeros.csv")
    n = len(rows)
    assert code == 1
    assert lines[1] == f"rows {n - 2}-{n} are all zeros (3 rows; a preallocated array never filled?)"


def test_check_names_the_row_that_jumps_and_by_how_much(best_rows: np.ndarray, tmp_path: Path) -> None:
    rows = best_rows.copy()
    rows[700:, 9] -= 1.0  # W2 (column 10) jumps by -1 rad into row 701
    code, lines, doc = _check(rows, tmp_path / "jump.csv")
    change = rows[700, 9] - rows[699, 9]
    assert code == 1 and lines[-1] == "FAILURE"
    said = f"row 701 jumps from row 700 by {change:+.4g} rad in W2 ({abs(change) / 0.01:.4g} rad/s; "
    assert said + "the limit allows 0.123 rad per 0.01 s row)" in lines
    assert doc["jumps"] == [{"row": 701, "column": "W2", "change": change, "rate": abs(change) / 0.01}]
    assert doc["zero_rows"] == []
