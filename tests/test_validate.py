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
