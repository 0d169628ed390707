import errno
import os
import resource
import shutil
import stat
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest

from youbot_env.core.atomic import WriteError, atomic_path, atomic_write_text, remove_temporaries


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


def test_the_data_is_synced_before_the_rename_and_the_folder_after(tmp_path, monkeypatch):
    """A power loss cannot leave the new name without its data, nor lose the rename once written."""
    events: list[tuple[str, int]] = []
    real_fsync, real_replace = os.fsync, os.replace

    def spy_fsync(fd: int) -> None:
        info = os.fstat(fd)
        events.append(("fsync dir" if stat.S_ISDIR(info.st_mode) else "fsync file", info.st_ino))
        real_fsync(fd)

    def spy_replace(src, dst) -> None:
        events.append(("replace", os.stat(src).st_ino))
        real_replace(src, dst)

    monkeypatch.setattr(os, "fsync", spy_fsync)
    monkeypatch.setattr(os, "replace", spy_replace)
    for write in (
        lambda p: atomic_write_text(p, "text\n"),
        lambda p: _write_through_path(p, b"bytes\n"),
    ):
        events.clear()
        target = tmp_path / "sub" / "out.csv"
        write(target)
        file_ino, dir_ino = target.stat().st_ino, target.parent.stat().st_ino
        assert events == [("fsync file", file_ino), ("replace", file_ino), ("fsync dir", dir_ino)]


def _write_through_path(path: Path, data: bytes) -> None:
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:  # written by a library, never synced by it
        fh.write(data)


def test_remove_temporaries_removes_what_a_killed_writer_left_and_nothing_else(tmp_path):
    atomic_write_text(tmp_path / "kept.json", "{}\n")
    (tmp_path / ".hidden").write_text("not ours")
    with pytest.raises(KeyboardInterrupt), atomic_path(tmp_path / "a.csv") as tmp:
        left = tmp.with_name(tmp.name.replace("a.csv", "b.csv"))  # a second writer, killed: its file stays
        left.write_text("half")
        raise KeyboardInterrupt
    assert remove_temporaries(tmp_path) == [left]
    assert sorted(p.name for p in tmp_path.iterdir()) == [".hidden", "kept.json"]


def test_a_write_error_names_the_file_and_leaves_nothing(tmp_path: Path) -> None:
    """A folder that went away while the file was written, and a file where a folder should be."""
    target = tmp_path / "sub" / "out.csv"
    with pytest.raises(WriteError) as err, atomic_path(target) as tmp:
        tmp.write_text("half")
        shutil.rmtree(target.parent)
    assert str(err.value) == f"cannot write {target}: No such file or directory (ENOENT)"
    assert err.value.errno == errno.ENOENT and not target.parent.exists()
    (tmp_path / "file").write_text("x")
    for under_file in (tmp_path / "file" / "b.json", tmp_path / "file" / "a" / "b.json"):
        with pytest.raises(WriteError) as err:
            atomic_write_text(under_file, "{}")
        assert str(err.value) == f"cannot write {under_file}: Not a directory (ENOTDIR)"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


def _limited(limit: int) -> Callable[[], None]:
    def preexec() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    return preexec


@pytest.mark.parametrize(
    ("argv", "limit", "written"),
    [
        (["run", "best", "--no-plot"], 400 * 1024, "robot_config_best.csv"),  # `ulimit -f 400`
        (["eval", "--policy", "pi", "--episodes", "1", "--max-episode-steps", "20", "--json"], 100, "e.json"),
    ],
)
def test_a_file_size_limit_is_one_line_naming_the_file(
    tmp_path: Path, argv: list[str], limit: int, written: str
) -> None:
    """The kernel's RLIMIT_FSIZE (EFBIG on the write that crosses it): one line, no partial file."""

    def command(out: Path) -> list[str]:
        place = ["--out", str(out)] if argv[0] == "run" else [str(out / written)]
        return [sys.executable, "-m", "youbot_env.capstone.cli", *argv, *place]

    # First unlimited, so that numba's kernel cache is written (a cold cache's files are large).
    subprocess.run(command(tmp_path / "warm"), capture_output=True, check=True, timeout=300)
    out = tmp_path / "out"
    cmd = command(out)
    proc = subprocess.run(cmd, preexec_fn=_limited(limit), capture_output=True, text=True, timeout=300)
    errors = [ln for ln in proc.stderr.splitlines() if ln.startswith("youbot: error")]
    assert proc.returncode == 2
    assert errors == [f"youbot: error: cannot write {out / written}: File too large (EFBIG)"], proc.stderr
    assert "Traceback" not in proc.stderr
    assert not out.exists() or list(out.iterdir()) == []  # no partial file, no temporary


def test_a_full_disk_is_one_line_naming_the_file(tmp_path: Path) -> None:
    """ENOSPC from a real 300 kB tmpfs (mounted where the test may: root, mounts allowed)."""
    disk = tmp_path / "disk"
    disk.mkdir()
    mount = ["mount", "-t", "tmpfs", "-o", "size=300k", "tmpfs", str(disk)]
    if os.geteuid() != 0 or subprocess.run(mount, capture_output=True).returncode:
        pytest.skip("needs root and the right to mount a tmpfs")
    try:
        out = disk / "run"
        cmd = [sys.executable, "-m", "youbot_env.capstone.cli", "run", "best", "--no-plot", "--out", str(out)]
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
        assert proc.returncode == 2
        message = f"cannot write {out / 'robot_config_best.csv'}: No space left on device (ENOSPC)"
        assert proc.stderr.splitlines()[-1] == f"youbot: error: {message}"
        assert list(out.iterdir()) == []  # no partial file, no temporary
    finally:
        subprocess.run(["umount", str(disk)], check=True)


@pytest.mark.slow
def test_youbot_train_under_a_file_size_limit_names_the_checkpoint_and_leaves_none_half_written(
    tmp_path: Path,
) -> None:
    pytest.importorskip("stable_baselines3")
    config = tmp_path / "tiny.yml"
    config.write_text(
        "learning_starts: 50\nbatch_size: 16\nbuffer_size: 1000\npolicy_kwargs: {net_arch: [8]}\n"
    )
    out = tmp_path / "run"
    argv = [sys.executable, "-m", "youbot_env.capstone.cli", "train", "--algo", "sac", "--timesteps", "100"]
    argv += ["--n-envs", "1", "--eval-freq", "100", "--eval-episodes", "1", "--checkpoint-freq", "50"]
    argv += ["--max-episode-steps", "50", "--config", str(config), "--no-progress-bar", "--out"]
    # First unlimited, so that numba's kernel cache is written (a cold cache's files are large).
    subprocess.run([*argv, str(tmp_path / "warm")], capture_output=True, check=True, timeout=300)
    argv.append(str(out))
    proc = subprocess.run(argv, preexec_fn=_limited(30_000), capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2
    model = out / "checkpoints" / "000000050" / "model.zip"
    assert proc.stderr.splitlines()[-1] == f"youbot: error: cannot write {model}: File too large (EFBIG)"
    assert list((out / "checkpoints").iterdir()) == [] and remove_temporaries(out) == []
