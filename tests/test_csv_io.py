import io
import os
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from youbot_env.core import csv_io
from youbot_env.core.csv_io import (
    read_configs,
    read_reference,
    read_rows,
    read_xerr,
    write_configs,
    write_reference,
    write_rows,
    write_xerr,
)
from youbot_env.core.task import Task
from youbot_env.core.trajectory import reference_from_task

finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
matrices = st.tuples(st.integers(1, 12), st.integers(1, 14)).flatmap(
    lambda shape: arrays(np.float64, shape, elements=finite)
)


@pytest.fixture(scope="module")
def traj():
    return reference_from_task(Task())


def write_text(tmp_path, text, name="robot_config.csv"):
    path = tmp_path / name
    path.write_text(text)
    return path


def config_rows(n=3, gripper=0.0):
    rows = np.arange(n * 13, dtype=float).reshape(n, 13) / 7.0
    rows[:, 12] = gripper
    return rows


# ----- round trips --------------------------------------------------------------------------


@settings(deadline=None, max_examples=60)
@given(rows=matrices)
def test_rows_round_trip_exactly(tmp_path_factory, rows):
    path = tmp_path_factory.mktemp("rt") / "rows.csv"
    write_rows(path, rows)
    back = read_rows(path, rows.shape[1], "rows.csv")
    assert back.shape == rows.shape
    np.testing.assert_array_equal(back, rows)  # %.17g: bit for bit (also -0.0 == 0.0)
    assert np.array_equal(np.signbit(back), np.signbit(rows))


@settings(deadline=None, max_examples=30)
@given(
    configs=arrays(np.float64, st.tuples(st.integers(1, 20), st.just(12)), elements=finite),
    data=st.data(),
)
def test_configs_round_trip(tmp_path_factory, configs, data):
    gripper = data.draw(arrays(np.float64, (len(configs),), elements=st.sampled_from([0.0, 1.0])))
    path = tmp_path_factory.mktemp("cfg") / "robot_config.csv"
    write_configs(path, configs, gripper)
    q, g = read_configs(path)
    np.testing.assert_array_equal(q, configs)
    np.testing.assert_array_equal(g, gripper)


def test_reference_round_trip(tmp_path, traj):
    path = write_reference(tmp_path / "ref.csv", traj)
    poses, gripper = read_reference(path)
    np.testing.assert_array_equal(poses, traj.poses)
    np.testing.assert_array_equal(gripper, traj.gripper)
    np.testing.assert_array_equal(read_rows(path, 13, "ref.csv"), traj.rows())


def test_xerr_round_trip(tmp_path):
    xerr = np.random.default_rng(0).normal(size=(50, 6))
    path = write_xerr(tmp_path / "xerr.csv", xerr)
    np.testing.assert_array_equal(read_xerr(path), xerr)


def test_file_layout(tmp_path):
    path = write_configs(tmp_path / "a" / "b" / "robot_config.csv", np.zeros((2, 12)), [0, 1])
    assert path.parent.is_dir()  # parents created
    text = path.read_text()
    assert text == "0,0,0,0,0,0,0,0,0,0,0,0,0\n0,0,0,0,0,0,0,0,0,0,0,0,1\n"  # no header, 13 columns
    path = write_rows(tmp_path / "fmt.csv", [[0.5, 1.0 / 3.0]], fmt="%.3f")
    assert path.read_text() == "0.500,0.333\n"


# ----- the reader's leniency and strictness -------------------------------------------------


def test_reader_accepts_spaces_crlf_and_trailing_blank_lines(tmp_path):
    path = tmp_path / "x.csv"
    path.write_bytes(b" 1, 2.5 ,-3e-2\r\n4,5,6\r\n\r\n\n")
    np.testing.assert_array_equal(read_rows(path, 3, "x.csv"), [[1, 2.5, -0.03], [4, 5, 6]])


def test_reader_uses_file_name_by_default(tmp_path):
    path = write_text(tmp_path, "1,2\n", name="thing.csv")
    with pytest.raises(ValueError, match=r"^thing\.csv: row 1 has 2 columns, expected 3$"):
        read_rows(path, 3)


def test_wrong_column_count(tmp_path):
    rows = config_rows(20)
    text = "\n".join(",".join(repr(float(v)) for v in (r if i != 16 else r[:12])) for i, r in enumerate(rows))
    path = write_text(tmp_path, text + "\n")
    with pytest.raises(ValueError, match=r"^robot_config\.csv: row 17 has 12 columns, expected 13$"):
        read_configs(path)


def test_not_a_number(tmp_path):
    lines = ["1,2,3"] * 4 + ["1,2,abc"]
    path = write_text(tmp_path, "\n".join(lines))
    with pytest.raises(ValueError, match=r"^rows\.csv: row 5, column 3: 'abc' is not a number$"):
        read_rows(path, 3, "rows.csv")


@pytest.mark.parametrize("token", ["", " ", "1_000", "0x10", "1e", "--1"])
def test_not_a_number_variants(tmp_path, token):
    path = write_text(tmp_path, f"1,{token}\n")
    with pytest.raises(ValueError, match=r"row 1, column 2: .* is not a number"):
        read_rows(path, 2, "x.csv")


def test_header_is_rejected(tmp_path):
    path = write_text(tmp_path, "phi,x,y\n1,2,3\n")
    with pytest.raises(ValueError, match=r"row 1, column 1: 'phi' is not a number"):
        read_rows(path, 3, "x.csv")


@pytest.mark.parametrize(
    ("token", "kind"), [("nan", "nan"), ("NaN", "nan"), ("inf", "inf"), ("-Infinity", "inf")]
)
def test_non_finite(tmp_path, token, kind):
    lines = ["1,2"] * 8 + [f"3,{token}"]
    path = write_text(tmp_path, "\n".join(lines))
    with pytest.raises(ValueError, match=rf"^x\.csv: row 9, column 2 is {kind} \(must be finite\)$"):
        read_rows(path, 2, "x.csv")


@pytest.mark.parametrize("text", ["", "\n", "  \n\n"])
def test_empty_file(tmp_path, text):
    path = write_text(tmp_path, text)
    with pytest.raises(ValueError, match=r"^robot_config\.csv: file is empty"):
        read_configs(path)


def test_blank_line_inside(tmp_path):
    path = write_text(tmp_path, "1,2\n\n3,4\n")
    with pytest.raises(ValueError, match=r"x\.csv: row 2 is empty, expected 2 columns"):
        read_rows(path, 2, "x.csv")


def test_missing_file(tmp_path):
    path = tmp_path / "nope" / "robot_config.csv"
    with pytest.raises(FileNotFoundError, match=r"robot_config\.csv: no such file") as info:
        read_configs(path)
    assert info.value.filename == str(path)
    assert str(path) in str(info.value)


def test_bad_gripper_value(tmp_path):
    rows = config_rows(6, gripper=1.0)
    rows[3, 12] = 0.5
    path = write_rows(tmp_path / "robot_config.csv", rows)
    with pytest.raises(
        ValueError, match=r"robot_config\.csv: row 4, column 13 \(gripper\) is 0\.5, expected 0 or 1"
    ):
        read_configs(path)
    with pytest.raises(ValueError, match=r"row 4, column 13 \(gripper\)"):
        read_reference(write_reference_rows(tmp_path, rows[:, 12]))


def write_reference_rows(tmp_path, gripper):
    n = len(gripper)
    rows = np.zeros((n, 13))
    rows[:, [0, 4, 8]] = 1.0
    rows[:, 12] = gripper
    return write_rows(tmp_path / "ref.csv", rows)


def test_reference_rotation_is_checked(tmp_path):
    path = write_reference_rows(tmp_path, np.zeros(5))
    rows = read_rows(path, 13)
    rows[2, 0] = 2.0
    write_rows(path, rows)
    with pytest.raises(ValueError, match=r"ref\.csv: row 3: r11\.\.r33 is not a rotation"):
        read_reference(path)


# ----- writer validation --------------------------------------------------------------------


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (
            lambda p: write_configs(p, np.zeros((3, 11)), np.zeros(3)),
            r"configs must have shape \(\.\.\., 12\)",
        ),
        (lambda p: write_configs(p, np.zeros((3, 12)), np.zeros(2)), r"gripper must have shape \(3,\)"),
        (
            lambda p: write_configs(p, np.zeros((3, 12)), [0, 1, 2]),
            r"gripper must be 0 or 1, got 2\.0 at index 2",
        ),
        (
            lambda p: write_configs(p, np.zeros((0, 12)), np.zeros(0)),
            r"configs must have shape \(N, 12\) with N >= 1",
        ),
        (lambda p: write_xerr(p, np.zeros((3, 5))), r"xerr must have shape \(\.\.\., 6\)"),
        (lambda p: write_xerr(p, np.full((1, 6), np.nan)), r"xerr must be finite"),
        (lambda p: write_rows(p, np.zeros(3)), r"rows must have shape \(N, C\)"),
        (lambda p: write_rows(p, [[1.0, np.inf]]), r"rows must be finite"),
    ],
)
def test_writers_validate(tmp_path, call, match):
    path = tmp_path / "out.csv"
    with pytest.raises(ValueError, match=match):
        call(path)
    assert not path.exists()
    assert os.listdir(tmp_path) == []


# ----- atomicity ----------------------------------------------------------------------------


def test_failed_write_leaves_original_and_no_temp_file(tmp_path, monkeypatch):
    path = write_xerr(tmp_path / "xerr.csv", np.ones((2, 6)))
    original = path.read_bytes()

    def broken_formatted(rows, fmt):
        yield "0.5,0.5,0.5\n"  # half a file, then a crash
        raise RuntimeError("disk on fire")

    monkeypatch.setattr(csv_io, "_formatted", broken_formatted)
    with pytest.raises(RuntimeError, match="disk on fire"):
        write_xerr(path, np.zeros((100, 6)))
    assert path.read_bytes() == original
    assert os.listdir(tmp_path) == ["xerr.csv"]


def test_failed_first_write_creates_nothing(tmp_path, monkeypatch):
    def broken_replace(src, dst):
        raise OSError("replace failed")

    monkeypatch.setattr(csv_io.os, "replace", broken_replace)
    with pytest.raises(OSError, match="replace failed"):
        write_rows(tmp_path / "new.csv", np.zeros((2, 2)))
    assert os.listdir(tmp_path) == []


def test_overwrite_replaces_whole_file(tmp_path):
    path = write_rows(tmp_path / "x.csv", np.ones((10, 3)))
    write_rows(path, np.zeros((1, 3)))
    assert path.read_text() == "0,0,0\n"
    assert os.listdir(tmp_path) == ["x.csv"]


# ----- the text is np.savetxt's ---------------------------------------------------------------


@pytest.mark.parametrize("fmt", [csv_io.DEFAULT_FMT, "%.6f", "%.3e", "%g"])
@pytest.mark.parametrize("shape", [(1, 1), (3, 13), (csv_io._CHUNK_ROWS + 5, 6)])
def test_text_equals_np_savetxt(tmp_path, rng, fmt, shape):
    rows = rng.normal(size=shape) * 10.0 ** rng.integers(-20, 20, size=shape)
    special = np.array([-0.0, 0.0, 1.0, 5e-324, -1e308, 0.1, 1.0 / 3.0, 123456789.0])[: rows.size]
    rows.flat[: len(special)] = special  # signed zero, subnormal, huge, inexact decimals
    path = write_rows(tmp_path / "rows.csv", rows, fmt=fmt)
    expected = io.StringIO()
    np.savetxt(expected, rows, fmt=fmt, delimiter=",")
    assert path.read_text() == expected.getvalue()


def test_folder_and_binary_file_are_named(tmp_path):
    (tmp_path / "d.csv").mkdir()
    with pytest.raises(ValueError, match=r"^d\.csv: is a folder, expected a CSV file of 13 columns$"):
        read_rows(tmp_path / "d.csv", 13)
    (tmp_path / "b.csv").write_bytes(b"0,1\n\xff\xfe,2\n")
    with pytest.raises(
        ValueError, match=r"^b\.csv: not a text CSV \(byte 4 is not UTF-8\), expected rows of 2"
    ):
        read_rows(tmp_path / "b.csv", 2)
    with pytest.raises(ValueError, match=r"ncols must be an integer in \[1, inf\), got 0"):
        read_rows(tmp_path / "b.csv", 0)


@pytest.mark.parametrize("fmt", ["abc", "%d,%d", "%s\n", ""])
def test_writer_refuses_a_format_that_is_not_one_number(tmp_path, fmt):
    message = f"fmt must be a % format of one number such as '%.17g', got {fmt!r}"
    with pytest.raises(ValueError, match=re.escape(message)):
        write_rows(tmp_path / "x.csv", np.ones((1, 2)), fmt=fmt)
    assert os.listdir(tmp_path) == []
