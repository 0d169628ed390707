"""The boundary checks of the public entry points: messages name the parameter, what came, what is allowed."""

from pathlib import Path

import numpy as np
import pytest

from youbot_env.core.validate import choice, integer, number, output_path


@pytest.mark.parametrize(
    ("value", "kind", "message"),
    [
        (float("nan"), ValueError, "dt must be a finite number in (0, inf), got nan"),
        (0.0, ValueError, "dt must be a finite number in (0, inf), got 0.0"),
        ("0.01", TypeError, "dt must be a real number in (0, inf), got '0.01' (str)"),
        (True, TypeError, "dt must be a real number in (0, inf), got True (bool)"),
        (np.zeros(2), TypeError, "dt must be a real number in (0, inf), got array([0., 0.]) (ndarray)"),
    ],
)
def test_number_refuses_with_the_parameter_and_the_range(value: object, kind: type, message: str) -> None:
    with pytest.raises(kind) as err:
        number(value, "dt", low=0.0, open_low=True)
    assert str(err.value) == message


def test_number_accepts_numpy_scalars_and_closed_bounds() -> None:
    assert number(np.float32(0.5), "x", low=0.0, high=0.5) == 0.5
    with pytest.raises(ValueError, match=r"x must be a finite number in \[0, 0.5\], got 0.6"):
        number(0.6, "x", low=0.0, high=0.5)


def test_integer_refuses_floats_bools_and_out_of_range() -> None:
    assert integer(np.int64(3), "episodes", low=1) == 3
    with pytest.raises(TypeError, match=r"episodes must be an integer in \[1, inf\), got 1.5 \(float\)"):
        integer(1.5, "episodes", low=1)
    with pytest.raises(TypeError, match=r"got False \(bool\)"):
        integer(False, "episodes", low=1)
    with pytest.raises(ValueError, match=r"episodes must be an integer in \[1, inf\), got 0"):
        integer(0, "episodes", low=1)


def test_choice_lists_what_is_allowed() -> None:
    assert choice("sac", "algo", ("sac", "ppo")) == "sac"
    with pytest.raises(ValueError, match=r"algo must be one of \['sac', 'ppo'\], got 'dqn'"):
        choice("dqn", "algo", ("sac", "ppo"))
    with pytest.raises(TypeError, match=r"algo must be one of \['sac', 'ppo'\], got 3 \(int\)"):
        choice(3, "algo", ("sac", "ppo"))


def test_output_path_refuses_folders_and_paths_under_a_file(tmp_path: Path) -> None:
    assert output_path(tmp_path / "new" / "deeper" / "a.csv", "out") == tmp_path / "new" / "deeper" / "a.csv"
    with pytest.raises(ValueError, match="out must be a file path, got the folder"):
        output_path(tmp_path, "out")
    blocker = tmp_path / "file.txt"
    blocker.write_text("x")
    with pytest.raises(ValueError, match="is not a writable folder"):
        output_path(blocker / "a.csv", "out")
    with pytest.raises(TypeError, match=r"out must be a file path, got 3 \(int\)"):
        output_path(3, "out")


def _message(call, kind: type) -> str:
    with pytest.raises(kind) as err:
        call()
    return str(err.value)


def test_array_refuses_what_is_not_real_numbers_and_returns_float64_views() -> None:
    from youbot_env.core.validate import array

    a = np.zeros((2, 12))
    assert array(a, "config", (12,)) is a  # no copy on the common path
    assert array([1, 2, 3], "v", (3,), batch=False).dtype == np.float64
    assert _message(lambda: array(None, "v", (3,)), TypeError) == (
        "v must be real numbers with shape (..., 3), got None (NoneType)"
    )
    assert _message(lambda: array([[1.0], [1.0, 2.0]], "v", (3,)), ValueError) == (
        "v must be real numbers with shape (..., 3), got a ragged or malformed list"
    )
    assert _message(lambda: array(np.zeros((1, 3)), "v", (3,), batch=False), ValueError) == (
        "v must have shape (3,), got (1, 3)"
    )


def test_transform_and_rotation_state_the_tolerance() -> None:
    from youbot_env.core.validate import POSE_TOL, rotation, transform

    T = np.eye(4)
    T[1, 2] = 2e-6
    assert _message(lambda: transform(T, "X"), ValueError) == (
        "X must be in SE(3) (rotation orthonormal within 1e-06), got max |R^T R - I| = 2.00e-06"
    )
    assert transform(T, "X", tol=1e-5) is not None and POSE_TOL == 1e-6
    assert _message(lambda: rotation(np.diag([1.0, -1.0, 1.0]), "R"), ValueError) == (
        "R must be in SO(3) (det +1), got det -1 (a reflection)"
    )
    assert transform(np.zeros((0, 4, 4)), "X").shape == (0, 4, 4)  # an empty batch is fine


def test_limit_limits_instance_and_flags() -> None:
    from youbot_env.core.validate import flags, instance, limit, limits

    assert limit(np.inf, "speed_limit") == np.inf
    assert _message(lambda: limit(0, "speed_limit"), ValueError) == (
        "speed_limit must be a number in (0, inf] (inf: no limit), got 0"
    )
    assert _message(lambda: limits(np.ones(8), "speed_limit", 9), ValueError) == (
        "speed_limit must be a number or have shape (9,), got shape (8,)"
    )
    assert limits(np.array(2.0), "speed_limit", 9) == 2.0
    assert (
        _message(lambda: instance(1, "task", (str, Path)), TypeError) == "task must be a str or Path, got int"
    )
    np.testing.assert_array_equal(flags([0, 1], "locked", (2,)), [False, True])
    assert _message(lambda: flags(["a", "b"], "locked", (2,)), TypeError) == (
        "locked must be bools with shape (..., 2), got <U1 entries"
    )
