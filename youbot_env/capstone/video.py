"""MP4 videos of a run or of any Scene 6 CSV (``youbot run --video``, ``youbot check --video``).

Frames come from ``envs.render.Renderer``; the writer is the ffmpeg of the ``imageio-ffmpeg``
wheel (``pip install 'youbot-env[video]'``) through ``imageio_ffmpeg.write_frames``. A video
plays in real time: every ``frame_stride(dt)``-th row is drawn (rows 0, 4, 8, ... at 0.01 s,
25 fps). The cube is the kinematic cube model's (``core.cube.track_cube``, what ``youbot
check`` judges); each caption names the time, the segment (runs) or the gripper (CSVs), the
cube's state and, for a CSV, the verdict. ffmpeg writes a temporary file (``-f mp4``: its name
ends in ``.tmp``) renamed over the target only when finished (``core.atomic.atomic_path``).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from youbot_env.core import validate as checks
from youbot_env.core.atomic import atomic_path
from youbot_env.core.csv_io import gripper_column
from youbot_env.core.cube import (
    GRIPPER_CLOSED,
    CubeEvent,
    CubeTrack,
    PlaceTolerance,
    place_errors,
    track_cube,
)
from youbot_env.core.params import DT, N_CONFIG
from youbot_env.core.trajectory import SEGMENT_NAMES

if TYPE_CHECKING:
    from youbot_env.capstone.check_csv import CheckInput, CheckReport
    from youbot_env.capstone.simulate import Rollout
    from youbot_env.core.task import Task

Array = NDArray[np.float64]

VIDEO_FPS: float = 25.0
"""Frames per second of a video whose rows are 0.01 s apart (every 4th row is drawn)."""
VIDEO_SIZE: tuple[int, int] = (640, 480)
"""(width, height) of the frames, px; multiples of 16, so ffmpeg encodes them without rescaling."""
INSTALL_HINT: str = "pip install 'youbot-env[video]'"
"""How to install the writer (the ``video`` extra brings ``imageio-ffmpeg``)."""
CODEC: str = "libx264"
"""The H.264 encoder of imageio-ffmpeg's ffmpeg (MP4 files every player opens)."""
FFMPEG_OUTPUT: tuple[str, ...] = ("-f", "mp4", "-preset", "veryfast")
"""ffmpeg output options: the MP4 container and x264's ``veryfast`` preset (on these flat-shaded
frames no larger a file than ``medium``'s)."""
CUBE_STATES: tuple[str, ...] = ("resting", "grasped", "placed", "dropped")
"""What a caption says of the cube: on the floor off its goal, held, released on its goal (within
``PlaceTolerance``), fallen from above ``PlaceTolerance.max_drop_height``."""


class VideoWriterMissing(ImportError, ValueError):
    """imageio-ffmpeg (or its ffmpeg binary) is missing; a ``ValueError`` too, so ``youbot`` exits 2."""


def require_writer() -> str:
    """The path of imageio-ffmpeg's ffmpeg, checked before anything is simulated.

    Raises:
        VideoWriterMissing: imageio-ffmpeg or its ffmpeg is missing (the message names ``INSTALL_HINT``).
    """
    try:
        import imageio_ffmpeg
    except ImportError:
        raise VideoWriterMissing(
            f"--video needs imageio-ffmpeg, which is not installed: {INSTALL_HINT}"
        ) from None
    try:
        return str(imageio_ffmpeg.get_ffmpeg_exe())
    except RuntimeError as exc:
        raise VideoWriterMissing(f"--video: imageio-ffmpeg found no ffmpeg ({exc}); {INSTALL_HINT}") from None


def frame_stride(dt: float = DT) -> int:
    """Rows per frame for rows ``dt`` s apart: the whole number nearest 1 / (25 fps * dt), at least 1.

    Example:
        >>> frame_stride(0.01), frame_stride(0.02), frame_stride(0.1)
        (4, 2, 1)
    """
    dt = checks.positive(dt, "dt")
    return max(1, round(1.0 / (VIDEO_FPS * dt)))


def video_fps(dt: float = DT) -> float:
    """Frames per second of a real-time video of rows ``dt`` s apart: 1 / (``frame_stride(dt)`` dt).

    Example:
        >>> video_fps(0.01), video_fps(0.03)
        (25.0, 33.333333333333336)
    """
    return 1.0 / (frame_stride(dt) * dt)


def frame_count(rows: int, dt: float = DT) -> int:
    """Frames of a video of ``rows`` rows: rows 0, stride, 2 stride, ... (ceil(rows / stride)).

    Example:
        >>> frame_count(2601), frame_count(4)
        (651, 1)
    """
    return len(range(0, rows, frame_stride(dt)))


def cube_states(track: CubeTrack, goal: Any, place_tol: PlaceTolerance | None = None) -> list[str]:
    """The cube's state after each row, one of ``CUBE_STATES``.

    Args:
        track: the cube model through the rollout (``core.cube.track_cube``).
        goal: (3,) the cube's goal (x, y, theta), m, m, rad.
        place_tol: what counts as on the goal, ``PlaceTolerance()`` by default.

    Returns:
        One state per row.
    """
    tol = PlaceTolerance() if place_tol is None else place_tol
    n = len(track.grasped)
    ended = np.full(n, "", dtype=object)  # how the latest hold had ended by each row ("" while none has)
    for row, event, _ in track.events:
        if event == CubeEvent.CAPTURED:
            ended[row:] = ""
        elif event in (CubeEvent.RELEASED, CubeEvent.DROPPED):
            ended[row:] = "released" if event == CubeEvent.RELEASED else "dropped"
    on_goal = np.asarray(place_errors(track.T_sc, goal).within(tol)).reshape(n)
    state = np.full(n, "resting", dtype=object)
    state[(ended == "released") & on_goal] = "placed"
    state[ended == "dropped"] = "dropped"
    state[track.grasped] = "grasped"
    return [str(s) for s in state]


@dataclass(frozen=True)
class Clip:
    """What a video shows, one entry per row ``dt`` apart.

    Attributes:
        configs: (N, 12) robot configurations (phi, x, y, J1..J5, W1..W4), rad / m.
        gripper: (N,) gripper, 0 open .. 1 closed.
        cube: (N, 4, 4) cube frames in {s} (``CubeTrack.T_sc``).
        goal: (x, y, theta) of the cube's goal, m, m, rad.
        caption: row -> the caption of its frame (one string; a line break starts a second line).
        references: (N, 4, 4) reference end-effector poses drawn as a triad, or None.
        dt: seconds between rows.
    """

    configs: Array
    gripper: Array
    cube: Array
    goal: tuple[float, float, float]
    caption: Callable[[int], str]
    references: Array | None = None
    dt: float = DT


def _frames(clip: Clip, size: tuple[int, int]) -> Iterator[NDArray[np.uint8]]:
    """The clip's frames, drawn by one ``Renderer`` whose view holds the robot's and cube's paths."""
    from youbot_env.envs.render import Renderer

    rows = range(0, len(clip.configs), frame_stride(clip.dt))
    renderer = Renderer(*size)
    try:
        renderer.set_view(np.vstack([clip.configs[rows, 1:3], clip.cube[rows, :2, 3], [clip.goal[:2]]]))
        for r in rows:
            ref = None if clip.references is None else clip.references[r]
            yield renderer.frame(
                clip.configs[r], float(clip.gripper[r]), clip.cube[r], clip.goal, ref, clip.caption(r)
            )
    finally:
        renderer.close()


def write_video(path: str | Path, clip: Clip, size: tuple[int, int] = VIDEO_SIZE) -> int:
    """Render ``clip`` into an H.264 MP4 at ``path`` (replaced once complete), in real time.

    Args:
        path: the MP4 to write.
        clip: what to show.
        size: (width, height) of the frames, px.

    Returns:
        The number of frames written, ``frame_count(len(clip.configs), clip.dt)``.

    Raises:
        VideoWriterMissing: imageio-ffmpeg is missing.
        ValueError: a clip of wrong shapes or non-finite numbers.
        OSError: ffmpeg failed or the file cannot be written.
    """
    require_writer()
    import imageio_ffmpeg

    n = len(checks.as_array(clip.configs, "configs", (N_CONFIG,)))
    if clip.gripper.shape != (n,) or clip.cube.shape != (n, 4, 4) or n == 0:
        raise ValueError(f"a clip needs N >= 1 rows of configs, gripper and cube poses, got {n} configs")
    count = 0
    with atomic_path(path) as tmp:
        writer = imageio_ffmpeg.write_frames(
            str(tmp), size, fps=video_fps(clip.dt), codec=CODEC, output_params=list(FFMPEG_OUTPUT)
        )
        writer.send(None)
        try:
            for frame in _frames(clip, size):
                writer.send(frame)
                count += 1
        finally:
            writer.close()
    return count


def run_clip(rollout: Rollout, task: Task, name: str) -> Clip:
    """The clip of a ``youbot run``: robot, cube model, reference triad; caption time, segment, cube.

    Args:
        rollout: the run (``simulate.run_capstone``), rows 0.01 s apart.
        task: its cube poses.
        name: the case, first word of the caption.
    """
    track = track_cube(rollout.configs, rollout.gripper, task.cube_initial)
    states = cube_states(track, task.cube_goal)
    k = max(1, round(DT / rollout.reference.dt))
    references = rollout.reference.poses[::k][: len(rollout.configs)]

    def caption(r: int) -> str:
        seg = int(rollout.segment[r])
        return f"{name}   t = {r * DT:5.2f} s   segment {seg + 1} ({SEGMENT_NAMES[seg]})\ncube {states[r]}"

    x, y, theta = (float(v) for v in task.cube_goal)
    return Clip(rollout.configs, rollout.gripper, track.T_sc, (x, y, theta), caption, references)


def verdict_caption(report: CheckReport) -> str:
    """The check's verdict in a few words: ``check: SUCCESS (grasped, placed)`` or why it failed."""
    v = report.verdict
    parts = ["non-finite rows"]
    if v is not None:
        parts = ["grasped" if v.grasped else "not grasped", "placed" if v.placed else "not placed"]
    if report.speed_violations:
        parts.append(f"speed limit broken in {report.speed_violations} row pairs")
    return f"check: {'SUCCESS' if report.success else 'FAILURE'} ({', '.join(parts)})"


def require_finite(data: CheckInput) -> None:
    """Check that every row of a read CSV can be drawn.

    Raises:
        ValueError: rows holding nan or inf (counted, the first named).
    """
    bad = np.flatnonzero(~np.isfinite(data.rows).all(axis=1))
    if bad.size:
        raise ValueError(
            f"--video: {data.file} has non-finite values in {bad.size} rows, first row {int(bad[0]) + 1}; "
            "nothing to draw there"
        )


def check_clip(data: CheckInput, report: CheckReport) -> Clip:
    """The clip of a ``youbot check``: the CSV's robot, the cube model; caption time, gripper, cube, verdict.

    Raises:
        ValueError: the CSV holds non-finite rows (nothing to draw there).
    """
    require_finite(data)
    rows = data.rows
    gripper = gripper_column(rows, data.file.name)
    track = track_cube(rows[:, :N_CONFIG], gripper, data.cube_initial)
    states = cube_states(track, data.cube_goal)
    verdict = verdict_caption(report)

    def caption(r: int) -> str:
        hand = "closed" if gripper[r] >= GRIPPER_CLOSED else "open"
        return f"{data.file.name}   t = {r * report.dt:5.2f} s   gripper {hand}\ncube {states[r]}   {verdict}"

    return Clip(rows[:, :N_CONFIG], gripper, track.T_sc, data.cube_goal, caption, dt=report.dt)


__all__ = [
    "CUBE_STATES",
    "INSTALL_HINT",
    "VIDEO_FPS",
    "VIDEO_SIZE",
    "Clip",
    "VideoWriterMissing",
    "check_clip",
    "cube_states",
    "frame_count",
    "frame_stride",
    "require_finite",
    "require_writer",
    "run_clip",
    "verdict_caption",
    "video_fps",
    "write_video",
]
