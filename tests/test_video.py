"""``youbot run CASE --video`` and ``youbot check FILE.csv --video OUT.mp4``: real MP4s, read back."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pygame")
pytest.importorskip("imageio_ffmpeg")

import imageio_ffmpeg

from youbot_env.capstone import video
from youbot_env.capstone.check_csv import check_file, read_input
from youbot_env.capstone.cli import main
from youbot_env.core.csv_io import read_configs, read_rows, write_configs
from youbot_env.core.cube import track_cube
from youbot_env.core.params import CUBE_GOAL, CUBE_INITIAL
from youbot_env.envs.render import Renderer

SHORT_RUN = "max_linear_speed: 0.8\nmax_angular_speed: 2.0\nmin_duration: 0.5\ngripper_time: 0.63\n"
"""A faster reference for ``best``: 906 rows (9.1 s) on its Cartesian reference, 958 on the screw
one, that still grasp and place the cube."""
CAPTION_ROWS = slice(0, 50)
"""Image rows that hold the two caption lines (the scene below them)."""


def read_video(path: Path) -> tuple[dict, np.ndarray]:
    """The metadata and the (F, H, W, 3) frames of an MP4, decoded by imageio-ffmpeg's ffmpeg."""
    frames = imageio_ffmpeg.read_frames(str(path))
    meta = next(frames)
    width, height = meta["size"]
    return meta, np.stack([np.frombuffer(f, np.uint8).reshape(height, width, 3) for f in frames])


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("run")
    (d / "short.yaml").write_text(SHORT_RUN)
    assert (
        main(["run", "best", "--out", str(d), "--no-plot", "--video", "--config", str(d / "short.yaml")]) == 0
    )
    return d


@pytest.fixture(scope="module")
def run_video(run_dir: Path) -> tuple[dict, np.ndarray]:
    return read_video(run_dir / "video_best.mp4")


def green(frames: np.ndarray) -> np.ndarray:
    """Every other row and column of the frames' green channel, as int16 (small enough to subtract)."""
    return frames[..., ::2, ::2, 1].astype(np.int16)


def assert_real_time_video(meta: dict, frames: np.ndarray, rows: int) -> None:
    """25 fps, 640 x 480, one frame per 4 rows (rows 0, 4, 8, ...), the scene changing as the robot moves."""
    assert meta["fps"] == 25.0
    assert meta["size"] == (640, 480) == video.VIDEO_SIZE
    assert len(frames) == math.ceil(rows / 4) == video.frame_count(rows)
    assert meta["duration"] == pytest.approx(len(frames) / 25.0, abs=0.01)
    scene = green(frames[:, CAPTION_ROWS.stop :])
    moving = (np.abs(np.diff(scene, axis=0)) > 40).sum(axis=(1, 2))  # pixels changed since the last frame
    assert np.mean(moving > 12) > 0.8  # the robot moves in most frames
    assert (np.abs(scene[0] - scene[-1]) > 40).sum() > 500  # and ends elsewhere


def test_run_video_is_real_time_and_shows_the_robot_moving(run_dir, run_video):
    configs, _ = read_configs(run_dir / "robot_config_best.csv")
    assert len(configs) == 906
    meta, frames = run_video
    assert_real_time_video(meta, frames, len(configs))
    assert len(frames) == 227
    assert not list(run_dir.glob(".*.tmp"))  # the temporary file was renamed


def test_the_caption_is_drawn_and_changes_with_the_time(run_video):
    _, frames = run_video
    caption = frames[:, CAPTION_ROWS, :320, 1].astype(np.int16)
    if (caption[0] < 100).sum() == 0:
        pytest.skip("pygame.font is unavailable here; captions are skipped silently")
    changed = (np.abs(np.diff(caption, axis=0)) > 60).sum(axis=(1, 2))
    assert np.mean(changed > 0) > 0.9  # "t = ..." changes every 0.04 s frame


def test_run_caption_names_time_segment_and_cube_state(run_dir):
    from youbot_env.capstone.simulate import run_capstone
    from youbot_env.core.cases import INITIAL_CONFIG, get_case
    from youbot_env.core.control import Controller
    from youbot_env.core.task import Task

    case = get_case("best")
    rollout = run_capstone(
        Task(cube_initial=case.cube_initial, cube_goal=case.cube_goal),
        INITIAL_CONFIG,
        Controller.from_gains(case.kp, case.ki),
        max_linear_speed=0.8,
        max_angular_speed=2.0,
        min_duration=0.5,
        gripper_time=0.63,
    )
    clip = video.run_clip(rollout, Task(cube_initial=case.cube_initial, cube_goal=case.cube_goal), "best")
    v = rollout.verdict
    assert v.success and len(rollout.configs) == 958
    assert clip.caption(0) == "best   t =  0.00 s   segment 1 (standoff)\ncube resting"
    assert clip.caption(v.grasp_row).endswith("segment 3 (close)\ncube grasped")
    assert clip.caption(v.grasp_row - 1).endswith("cube resting")
    assert clip.caption(v.release_row - 1).endswith("segment 6 (down)\ncube grasped")
    assert clip.caption(v.release_row).endswith("segment 7 (open)\ncube placed")
    assert clip.caption(len(rollout.configs) - 1).startswith("best   t =  9.57 s   segment 8 (up)")
    np.testing.assert_allclose(clip.references[-1], rollout.reference.poses[-1])


@pytest.mark.slow
def test_check_video_of_a_run_csv_has_the_verdict_and_the_same_frames(run_dir, run_video, tmp_path):
    out = tmp_path / "check.mp4"
    csv = run_dir / "robot_config_best.csv"
    assert main(["check", str(csv), "--video", str(out)]) == 0
    meta, frames = read_video(out)
    rows = len(read_rows(csv, 13))
    assert_real_time_video(meta, frames, rows)
    # The same robot and cube as the run's video: the frames differ only in the caption and the
    # reference triad the run's video draws, a small part of the picture.
    scene_diff = (
        np.abs(green(frames[:, CAPTION_ROWS.stop :]) - green(run_video[1][:, CAPTION_ROWS.stop :])) > 60
    )
    assert scene_diff.mean() < 0.01
    data = read_input(csv)
    clip = video.check_clip(data, check_file(csv))
    assert clip.caption(0) == "robot_config_best.csv   t =  0.00 s   gripper open\ncube resting   " + (
        "check: SUCCESS (grasped, placed)"
    )


def test_check_caption_says_why_a_csv_fails(tmp_path):
    csv = tmp_path / "still.csv"
    configs = np.zeros((20, 12))
    write_configs(csv, configs, np.r_[np.zeros(10), np.ones(10)])
    report = check_file(csv)
    assert video.verdict_caption(report) == "check: FAILURE (not grasped, not placed)"
    clip = video.check_clip(read_input(csv), report)
    assert clip.caption(19).endswith(
        "gripper closed\ncube resting   check: FAILURE (not grasped, not placed)"
    )
    jumpy = tmp_path / "jumpy.csv"
    configs[10:, 3] = 1.0  # J1 jumps 1 rad in one row
    write_configs(jumpy, configs, np.zeros(20))
    assert video.verdict_caption(check_file(jumpy)) == (
        "check: FAILURE (not grasped, not placed, speed limit broken in 1 row pairs)"
    )


def test_cube_states_follow_the_cube_model(run_dir):
    configs, gripper = read_configs(run_dir / "robot_config_best.csv")
    track = track_cube(configs, gripper, CUBE_INITIAL)
    states = video.cube_states(track, CUBE_GOAL)
    v = check_file(run_dir / "robot_config_best.csv").verdict
    assert states[: v.grasp_row] == ["resting"] * v.grasp_row
    assert states[v.grasp_row : v.release_row] == ["grasped"] * (v.release_row - v.grasp_row)
    assert states[v.release_row :] == ["placed"] * (len(states) - v.release_row)
    elsewhere = video.cube_states(track, (2.0, 2.0, 0.0))  # the same release, off this goal
    assert elsewhere[-1] == "resting"


def test_a_video_that_fails_leaves_no_file_and_no_temporary(run_dir, tmp_path):
    data = read_input(run_dir / "robot_config_best.csv")
    clip = video.check_clip(data, check_file(data.file))

    def caption(row: int) -> str:
        if row >= 40:
            raise RuntimeError("stop")
        return "x"

    broken = video.Clip(clip.configs, clip.gripper, clip.cube, clip.goal, caption)
    with pytest.raises(RuntimeError, match="stop"):
        video.write_video(tmp_path / "v.mp4", broken)
    assert list(tmp_path.iterdir()) == []


def test_without_imageio_ffmpeg_video_fails_up_front_in_one_line(monkeypatch, capsys, tmp_path, run_dir):
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)  # import imageio_ffmpeg raises ImportError
    out = tmp_path / "out"
    assert main(["run", "best", "--out", str(out), "--video"]) == 2
    assert not out.exists() or not list(out.iterdir())  # nothing simulated, nothing written
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [
        "youbot: error: --video needs imageio-ffmpeg, which is not installed: pip install 'youbot-env[video]'"
    ]
    assert main(["check", str(run_dir / "robot_config_best.csv"), "--video", str(tmp_path / "c.mp4")]) == 2
    assert "pip install 'youbot-env[video]'" in capsys.readouterr().err
    assert not (tmp_path / "c.mp4").exists()


def test_check_video_refuses_bad_outputs_and_rows_it_cannot_draw(capsys, tmp_path, run_dir):
    csv = run_dir / "robot_config_best.csv"
    assert main(["check", str(csv), "--video", str(tmp_path / "v.avi")]) == 2
    assert "--video must name an .mp4 file" in capsys.readouterr().err
    bad = tmp_path / "nan.csv"
    bad.write_text(csv.read_text().replace("\n", "\nnan," + ",".join(["0"] * 12) + "\n", 1))
    assert main(["check", str(bad), "--video", str(tmp_path / "v.mp4")]) == 2
    err = capsys.readouterr()
    assert "non-finite values in 1 rows, first row 2" in err.err
    assert err.out == ""  # refused before the check ran
    assert not (tmp_path / "v.mp4").exists()


def test_renderer_draws_a_second_caption_line_below_the_first():
    r = Renderer(320, 240)
    draw = lambda text: r.frame(np.zeros(12), 0.0, np.eye(4), None, text=text)  # noqa: E731
    blank, one, two = draw(None), draw("first line"), draw("first line\nsecond line")
    first = np.flatnonzero(np.any(one != blank, axis=(1, 2)))
    if first.size == 0:
        pytest.skip("pygame.font is unavailable here; text is skipped silently")
    second = np.flatnonzero(np.any(two != one, axis=(1, 2)))
    assert second.size > 5 and second.min() > first.max() and second.max() < 2.5 * first.max()
    np.testing.assert_array_equal(two[: first.max() + 1], one[: first.max() + 1])
