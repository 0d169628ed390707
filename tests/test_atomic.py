import os
import stat
from pathlib import Path

import pytest

from youbot_env.core.atomic import atomic_path, atomic_write_text


def test_a_failed_write_leaves_the_previous_file_and_no_temporary(tmp_path):
    target = tmp_path / "sub" / "log.txt"
    atomic_write_text(target, "first\n")
    with pytest.raises(RuntimeError, match="crash"), atomic_path(target) as tmp:
        tmp.write_text("half of the sec")
        raise RuntimeError("crash")
    assert target.read_text() == "first\n"
    assert sorted(p.name for p in target.parent.iterdir()) == ["log.txt"]


def test_atomic_write_text_replaces_the_file_with_exactly_the_text(tmp_path):
    target = tmp_path / "a.json"
    assert atomic_write_text(target, "x\r\n") == target
    atomic_write_text(target, "y\n")
    assert target.read_bytes() == b"y\n"


def test_an_atomic_file_gets_the_mode_open_would_give(tmp_path: Path) -> None:
    """mkstemp's 0600 does not leak into the result: the mode is 0666 less the umask, as open() gives."""
    mask = os.umask(0o022)
    os.umask(mask)
    plain = tmp_path / "plain.txt"
    plain.write_text("x")
    written = atomic_write_text(tmp_path / "atomic.txt", "x")
    assert stat.S_IMODE(written.stat().st_mode) == stat.S_IMODE(plain.stat().st_mode) == 0o666 & ~mask
