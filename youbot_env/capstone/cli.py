"""The ``youbot`` command: ``run`` the capstone cases, ``check`` a Scene 6 CSV.

``eval`` and ``train`` come from ``train.cli`` when installed. Bad input ends the program with
exit code 2 and one ``youbot: error: ...`` line before anything is simulated or compiled
(``capstone.arguments``); ``--video`` without imageio-ffmpeg is refused so, up front. The first
``run`` / ``check`` after an install says on stderr that it compiles the numba kernels
(``core.first_run``).
"""

from __future__ import annotations

import argparse
import gc
import json
import shlex
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from youbot_env import __version__
from youbot_env.capstone import arguments, video
from youbot_env.capstone.arguments import EXPECTED_ERRORS, OneLineParser, finite_float
from youbot_env.core import validate as checks
from youbot_env.core.cases import CASES, INITIAL_CONFIG, Case, get_case
from youbot_env.core.control import JOINT_LIMIT_METHODS, Controller
from youbot_env.core.params import DT, GRASP_PITCH, JOINT_LIMITS, SPEED_LIMIT, STANDOFF_HEIGHT, JointLimits
from youbot_env.core.task import Task, grasp_frames
from youbot_env.core.trajectory import METHODS, MIN_GRIPPER_TIME, TIME_SCALING_PEAK_RATE

if TYPE_CHECKING:
    from youbot_env.capstone.simulate import Rollout
    from youbot_env.core.cube import RolloutVerdict

Check = Callable[[Any, str], Any]
"""A ``--config`` value's check: (value, name for the message) -> the checked value."""


def _vector(n: int) -> Check:
    return lambda value, name: checks.as_array(value, name, (n,), batch=False)


def _above(low: float, *, open_low: bool = True, high: float | None = None) -> Check:
    return lambda value, name: checks.number(value, name, low=low, high=high, open_low=open_low)


def _one_of(allowed: Any) -> Check:
    return lambda value, name: checks.choice(value, name, allowed)


_CONFIG: dict[str, tuple[str, Check]] = {
    "initial_config": ("12 numbers (phi, x, y, J1..J5, W1..W4), rad / m", _vector(12)),
    "grasp_pitch": ("rotation of {e} about the cube's y axis at the grasp, rad",
                    lambda value, name: checks.number(value, name)),
    "standoff_height": ("standoff above the grasp, m", _above(0.0)),
    "trajectory_method": (" | ".join(METHODS), _one_of(METHODS)),
    "time_scaling": (" | ".join(TIME_SCALING_PEAK_RATE), _one_of(TIME_SCALING_PEAK_RATE)),
    "max_linear_speed": ("reference speed bound used to size segment durations, m/s", _above(0.0)),
    "max_angular_speed": ("reference rotation-rate bound used to size segment durations, rad/s", _above(0.0)),
    "min_duration": ("shortest motion segment, s", _above(0.0)),
    "gripper_time": (f"gripper open/close hold, s (>= {MIN_GRIPPER_TIME})",
                     _above(MIN_GRIPPER_TIME, open_low=False)),
    "joint_limits_lower": ("5 lower joint bounds, rad", _vector(5)),
    "joint_limits_upper": ("5 upper joint bounds, rad", _vector(5)),
    "rcond": ("relative pseudo-inverse cut-off", _above(0.0, high=1.0)),
}  # fmt: skip
"""Each ``--config`` key: its description and the check of its value (``Controller`` refuses rcond = 1)."""
CONFIG_KEYS: dict[str, str] = {key: text for key, (text, _) in _CONFIG.items()}
"""Keys accepted by ``youbot run --config FILE`` (YAML or JSON), beside the command-line ones."""


_XYT = ("X", "Y", "THETA")
"""Metavars of a cube pose on the command line."""


class _HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Shows ``(default: ...)`` except where there is no default value to show."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        if action.default is None or isinstance(action.default, bool):
            return action.help
        return super()._get_help_string(action)


def build_parser(*, plugins: bool = True) -> argparse.ArgumentParser:
    """The argument parser of ``youbot`` with its subcommands.

    Args:
        plugins: add ``eval`` / ``train`` from ``train.cli`` when installed (``main`` leaves them
            out when the command line starts with ``run`` or ``check``, which cannot reach them).
    """
    fmt = _HelpFormatter
    p = OneLineParser(
        prog="youbot",
        description="KUKA youBot mobile-manipulation capstone: run the cases, check CSVs, "
        "evaluate and train policies.",
        formatter_class=fmt,
    )
    p.add_argument("--version", action="version", version=f"youbot-env {__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    _add_run_parser(sub, fmt)
    _add_check_parser(sub, fmt)
    if plugins:
        _add_plugins(sub, fmt)
    return p


def _add_run_parser(sub: Any, fmt: type[argparse.HelpFormatter]) -> None:
    """Add ``youbot run`` and its options to the subparsers ``sub``."""
    r = sub.add_parser(
        "run",
        help="run a capstone case and write Scene 6 CSV, Xerr CSV/plot, reference and log",
        description="Plan the 8-segment reference, track it with feedforward + PI control "
        "and write the deliverables into --out. Cases: "
        + "; ".join(f"{c.name}: {c.description} (Kp={c.kp}, Ki={c.ki})" for c in CASES.values()),
        formatter_class=fmt,
    )
    r.add_argument("case", help=f"one of: {', '.join(CASES)}")
    r.add_argument("--out", type=Path, default=Path("runs"), help="output directory")
    _add_cube_poses(r, "default from the case", "default from the case")
    r.add_argument("--kp", nargs="+", type=finite_float, metavar="KP",
                   help="proportional gain, 1/s: one value for all six twist components or six "
                   "values (omega_x, omega_y, omega_z, v_x, v_y, v_z); default from the case")  # fmt: skip
    r.add_argument("--ki", nargs="+", type=finite_float, metavar="KI",
                   help="integral gain, 1/s^2: one or six values; default from the case")  # fmt: skip
    r.add_argument("--no-joint-limits", action="store_true", help="ignore the joint-limit table")
    r.add_argument("--joint-limit-method", choices=[m for m in JOINT_LIMIT_METHODS if m != "none"],
                   default=Controller.method,
                   help="directional: block a joint only while the command pushes it past a bound "
                   "(never locks); seed: the original capstone-report method (zero the column "
                   "of any joint predicted outside its bounds, re-solve up to 10 times)")  # fmt: skip
    r.add_argument("--controller", choices=["improved", "capstone"], default=None,
                   help="improved: weighted pinv (chassis favoured), null-space posture pull, uniform "
                   "speed scaling, integral clip; capstone: the report's plain pinv without them "
                   "(default: capstone with --joint-limit-method seed, improved otherwise)")  # fmt: skip
    r.add_argument("--k", type=int, default=1, help="control steps (and reference rows) per 0.01 s")
    r.add_argument("--speed-limit", type=finite_float, default=SPEED_LIMIT,
                   help="elementwise wheel and joint speed bound, rad/s")  # fmt: skip
    r.add_argument("--no-plot", action="store_true", help="skip the Xerr PNG")
    r.add_argument("--video", action="store_true",
                   help="also write video_CASE.mp4: the run in real time at 25 fps, caption time, "
                   "segment and cube state (needs pip install 'youbot-env[video]')")  # fmt: skip
    r.add_argument("--config", type=Path, metavar="FILE",
                   help="YAML/JSON file with any of: "
                   + "; ".join(f"{k}: {v}" for k, v in CONFIG_KEYS.items())
                   + "; command-line options win")  # fmt: skip
    r.set_defaults(func=cmd_run)


def _add_cube_poses(parser: argparse.ArgumentParser, initial: str, goal: str) -> None:
    """Add ``--cube-initial`` and ``--cube-goal``; ``initial`` / ``goal`` say their defaults."""
    for flag, what, default in (("--cube-initial", "start", initial), ("--cube-goal", "goal", goal)):
        parser.add_argument(flag, nargs=3, type=finite_float, metavar=_XYT,
                            help=f"cube {what} pose: x (m), y (m), yaw (rad); {default}")  # fmt: skip


def _add_check_parser(sub: Any, fmt: type[argparse.HelpFormatter]) -> None:
    """Add ``youbot check`` and its options to the subparsers ``sub``."""
    c = sub.add_parser(
        "check",
        help="replay a Scene 6 CSV through the cube model and judge grasp and place",
        description="Replay any 13-column Scene 6 CSV (phi, x, y, J1..J5, W1..W4, gripper; one "
        "row per 0.01 s) through the kinematic cube model. Prints grasped / placed and why it "
        "failed, speed-limit violations and non-finite rows. Exit 0 only on success. Cube "
        "poses default to a JSON sidecar FILE.json (written by RecordRollout) if present, "
        "else to the capstone defaults.",
        formatter_class=fmt,
    )
    c.add_argument("file", type=Path, help="Scene 6 CSV")
    sidecar = "default: the JSON sidecar, else the capstone's"
    _add_cube_poses(c, f"{sidecar} (1, 0, 0)", f"{sidecar} (0, -1, -pi/2)")
    c.add_argument("--speed-limit", type=finite_float, default=SPEED_LIMIT,
                   help="speed bound the CSV must respect between rows, rad/s")  # fmt: skip
    c.add_argument("--dt", type=finite_float, default=DT, help="time between rows, s")
    c.add_argument("--json", type=Path, metavar="FILE", help="also write the verdict as JSON")
    c.add_argument("--video", type=Path, metavar="OUT.mp4",
                   help="also render the CSV with the cube model's replay into OUT.mp4, real time, "
                   "the verdict in the caption (needs pip install 'youbot-env[video]')")  # fmt: skip
    c.set_defaults(func=cmd_check)


def _add_plugins(sub: Any, fmt: type[argparse.HelpFormatter]) -> None:
    """Add ``eval`` and ``train`` from ``train.cli`` when that package is importable."""
    try:
        from train import cli as train_cli
    except ImportError:
        return
    train_cli.add_subcommands(sub, fmt)


def _load_config(path: Path | None) -> dict[str, Any]:
    """The checked ``--config`` mapping (empty without ``--config``); errors name the file and key."""
    if path is None:
        return {}
    data = arguments.read_mapping(path, "--config")
    unknown = sorted(set(data) - set(CONFIG_KEYS))
    if unknown:
        raise ValueError(f"--config {path}: unknown keys {unknown}; allowed: {sorted(CONFIG_KEYS)}")
    return {key: _CONFIG[key][1](value, f"--config {path}: {key}") for key, value in data.items()}


def _gain(values: list[float] | None, default: float, name: str) -> Any:
    if values is None:
        return default
    if len(values) not in (1, 6):
        raise ValueError(f"{name} takes 1 or 6 values, got {len(values)}: {values}")
    for v in values:
        checks.number(v, name, low=0.0)
    return values[0] if len(values) == 1 else np.array(values)


@dataclass(frozen=True)
class RunSetup:
    """What ``youbot run`` simulates, built from the command line and ``--config``.

    Attributes:
        case: the capstone case (name, default cube poses and gains).
        task: cube poses and grasp frames.
        config0: (12,) initial configuration, rad / m.
        controller: gains, joint-limit method (``none`` with ``--no-joint-limits``) and limits.
        kind: ``improved`` or ``capstone`` controller.
        speed_limit: elementwise wheel and joint speed bound, rad/s.
        trajectory: keyword arguments for ``reference_trajectory`` taken from ``--config``.
    """

    case: Case
    task: Task
    config0: NDArray[np.float64]
    controller: Controller
    kind: str
    speed_limit: float
    trajectory: dict[str, Any]


@dataclass(frozen=True)
class RunTiming:
    """Seconds of one ``youbot run``.

    ``wall``: from the plan to the last file; ``compile``: numba's share of it (0.0 once cached);
    ``loop``: the control loop alone.
    """

    wall: float
    compile: float
    loop: float


COMPILE_SECONDS: dict[str, float] = {"youbot run": 18.0, "youbot check": 7.0}
"""Seconds each command's first run compiles its numba kernels, quoted by its notice (``core.first_run``):
the first process on an empty cache, 2 cores (``NUMBA_CACHE_DIR=$(mktemp -d) youbot run best --no-plot``)."""

_TRAJECTORY_KEYS: tuple[tuple[str, str], ...] = (
    ("method", "trajectory_method"),
    ("time_scaling", "time_scaling"),
    ("max_linear_speed", "max_linear_speed"),
    ("max_angular_speed", "max_angular_speed"),
    ("min_duration", "min_duration"),
    ("gripper_time", "gripper_time"),
)
"""(``reference_trajectory`` keyword, ``--config`` key) pairs."""


def cmd_run(args: argparse.Namespace) -> int:
    """``youbot run``: simulate a case and write its deliverables."""
    from youbot_env.capstone.report import format_log
    from youbot_env.capstone.simulate import pose_offset, run_capstone
    from youbot_env.core.atomic import atomic_write_text
    from youbot_env.core.first_run import compile_timer, mark_compiled, notice_compile

    setup = _setup_run(args)
    if args.video:
        video.require_writer()
    notice_compile("youbot run", COMPILE_SECONDS["youbot run"])
    start = time.perf_counter()
    with compile_timer() as compiled:
        rollout = run_capstone(setup.task, setup.config0, setup.controller, k=args.k, **setup.trajectory)
        offset = pose_offset(setup.config0, rollout.reference.poses[0])
    mark_compiled("youbot run")
    _write_deliverables(args.out, setup, rollout, plot=not args.no_plot)
    timing = RunTiming(time.perf_counter() - start, compiled.seconds, rollout.wall_time)
    results = _results(rollout, offset, timing)
    command = "youbot " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    log = format_log(command, _parameters(args, setup, rollout), results)
    atomic_write_text(args.out / f"log_{setup.case.name}.txt", log)
    print(_summary(setup.case.name, results, rollout.verdict, timing, args.out))
    if args.video:
        _write_video(
            args.out / f"video_{setup.case.name}.mp4", video.run_clip(rollout, setup.task, setup.case.name)
        )
    return 0 if rollout.verdict.success else 1


def _write_video(path: Path, clip: video.Clip) -> None:
    """Write ``clip`` to ``path`` and print one line: the file, its frames and the seconds it took."""
    start = time.perf_counter()
    frames = video.write_video(path, clip)
    fps = video.video_fps(clip.dt)
    print(f"{path}: {frames} frames at {fps:g} fps, rendered in {time.perf_counter() - start:.2f} s")


def _setup_run(args: argparse.Namespace) -> RunSetup:
    """Validate the command line and ``--config`` and build the task and controller."""
    case = get_case(args.case)
    arguments.writable_folder(args.out, "--out")
    cfg = _load_config(args.config)
    if not isinstance(args.k, int) or args.k < 1:
        raise ValueError(f"--k must be an integer >= 1, got {args.k}")
    speed_limit = checks.positive(args.speed_limit, "--speed-limit")
    config0 = checks.as_array(cfg.get("initial_config", INITIAL_CONFIG), "initial_config", (12,), batch=False)
    limits = JOINT_LIMITS
    if "joint_limits_lower" in cfg or "joint_limits_upper" in cfg:
        limits = JointLimits(
            np.asarray(cfg.get("joint_limits_lower", JOINT_LIMITS.lower), float),
            np.asarray(cfg.get("joint_limits_upper", JOINT_LIMITS.upper), float),
        )
    grasp, standoff = grasp_frames(
        float(cfg.get("grasp_pitch", GRASP_PITCH)), cfg.get("standoff_height", STANDOFF_HEIGHT)
    )
    task = Task(
        cube_initial=tuple(args.cube_initial) if args.cube_initial else case.cube_initial,
        cube_goal=tuple(args.cube_goal) if args.cube_goal else case.cube_goal,
        T_ce_grasp=grasp,
        T_ce_standoff=standoff,
    )
    method = "none" if args.no_joint_limits else args.joint_limit_method
    kind = args.controller or ("capstone" if method == "seed" else "improved")
    make = Controller.capstone if kind == "capstone" else Controller.from_gains
    controller = make(
        _gain(args.kp, case.kp, "--kp"),
        _gain(args.ki, case.ki, "--ki"),
        method=method,
        limits=limits,
        speed_limit=speed_limit,
        rcond=cfg.get("rcond", 1e-3),
    )
    trajectory = {"method": case.trajectory_method}  # the case's reference, then --config's keys
    trajectory.update({key: cfg[name] for key, name in _TRAJECTORY_KEYS if name in cfg})
    return RunSetup(case, task, config0, controller, kind, speed_limit, trajectory)


def _write_deliverables(out: Path, setup: RunSetup, rollout: Rollout, *, plot: bool) -> None:
    """Write the Scene 6, X_err and reference CSVs of a run into ``out``, and the X_err plot if ``plot``."""
    from youbot_env.capstone.report import plot_xerr
    from youbot_env.core.csv_io import write_configs, write_reference, write_xerr

    name, controller = setup.case.name, setup.controller
    write_configs(out / f"robot_config_{name}.csv", rollout.configs, rollout.gripper)
    write_xerr(out / f"xerr_{name}.csv", rollout.X_err)
    write_reference(out / f"reference_{name}.csv", rollout.reference)
    if plot:
        plot_xerr(out / f"xerr_{name}.png", rollout.X_err, DT, f"X_err, case {name} (Kp, Ki diag. "
                  f"{np.diag(controller.Kp).tolist()}, {np.diag(controller.Ki).tolist()})")  # fmt: skip


def _results(rollout: Rollout, offset: tuple[float, float], timing: RunTiming) -> dict[str, Any]:
    """The ``[results]`` section of the log: errors, verdict and the measured seconds."""
    v = rollout.verdict
    angle, dist = offset
    final_err = rollout.X_err[-1]
    later = rollout.X_err[rollout.segment[:-1] >= 1]  # after the first segment
    return {
        "steps": len(rollout.configs) - 1,
        "rows": len(rollout.configs),
        "initial_error_deg_m": f"{np.degrees(angle):.1f} deg, {dist:.3f} m",
        "final_xerr": final_err,
        "final_xerr_norm": float(np.linalg.norm(final_err)),
        "max_xerr_norm_after_segment1": float(np.linalg.norm(later, axis=1).max()) if len(later) else 0.0,
        "joint_limit_blocked_steps": int(np.any(rollout.blocked, axis=1).sum()),
        "grasped": v.grasped,
        "placed": v.placed,
        "success": v.success,
        "verdict": v.reason,
        "final_cube": tuple(round(x, 4) for x in v.final_cube),
        "wall_time_s": round(timing.wall, 3),
        "compile_time_s": round(timing.compile, 3),
        "control_loop_s": round(timing.loop, 4),
    }


def _parameters(args: argparse.Namespace, setup: RunSetup, rollout: Rollout) -> dict[str, Any]:
    """The ``[parameters]`` section of the log: everything the run was given."""
    task, controller = setup.task, setup.controller
    reference = rollout.reference
    return {
        "case": setup.case.name,
        "cube_initial": task.cube_initial,
        "cube_goal": task.cube_goal,
        "Kp": controller.Kp,
        "Ki": controller.Ki,
        "joint_limit_method": controller.method,
        "controller": setup.kind,
        "solver": controller.solver,
        "integral_limit": controller.integral_limit,
        "joint_limits_lower": controller.limits.lower,
        "joint_limits_upper": controller.limits.upper,
        "speed_limit": setup.speed_limit,
        "k": args.k,
        "initial_config": setup.config0,
        "T_ce_grasp": task.T_ce_grasp,
        "T_ce_standoff": task.T_ce_standoff,
        "trajectory": reference.describe() if hasattr(reference, "describe") else setup.trajectory,
        "segment_durations_s": reference.durations,
        "config_file": str(args.config) if args.config else None,
    }


def _summary(name: str, results: dict[str, Any], v: RolloutVerdict, timing: RunTiming, out: Path) -> str:
    """The one line ``youbot run`` prints: the verdict, then the measured seconds."""
    compiled = f"compile {timing.compile:.2f} s, once; " if timing.compile > 0 else ""
    return (
        f"{name}: {results['steps']} steps, final |Xerr| {results['final_xerr_norm']:.2e}, "
        f"{'grasped' if v.grasped else 'not grasped'}, {'placed' if v.placed else 'not placed'} "
        f"-> {'SUCCESS' if v.success else 'FAILURE'} ({v.reason}); wall {timing.wall:.2f} s "
        f"({compiled}control loop {timing.loop:.3f} s); files in {out}"
    )


def cmd_check(args: argparse.Namespace) -> int:
    """``youbot check``: judge any Scene 6 CSV with the cube model."""
    from youbot_env.capstone.check_csv import judge, read_input
    from youbot_env.core.first_run import mark_compiled, notice_compile

    speed_limit, dt = checks.positive(args.speed_limit, "--speed-limit"), checks.positive(args.dt, "--dt")
    arguments.writable_file(args.json, "--json")
    if args.video is not None:  # the writer is installed and the path a writable .mp4 file
        video.require_writer()
        if args.video.suffix.lower() != ".mp4":
            raise ValueError(f"--video must name an .mp4 file, got {str(args.video)!r}")
        arguments.writable_file(args.video, "--video")
    data = read_input(
        args.file,
        cube_initial=tuple(args.cube_initial) if args.cube_initial else None,
        cube_goal=tuple(args.cube_goal) if args.cube_goal else None,
    )
    if args.video is not None:
        video.require_finite(data)
    notice_compile("youbot check", COMPILE_SECONDS["youbot check"])
    report = judge(data, speed_limit=speed_limit, dt=dt)
    mark_compiled("youbot check")
    print(report.text())
    if args.json:
        from youbot_env.core.atomic import atomic_write_text

        atomic_write_text(args.json, json.dumps(report.as_dict(), indent=2) + "\n")
    if args.video is not None:
        _write_video(args.video, video.check_clip(data, report))
    return 0 if report.success else 1


_CORE_COMMANDS: tuple[str, ...] = ("run", "check")
"""The commands of this module (the rest come from ``train.cli``)."""


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``youbot`` console script; returns the exit code."""
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(plugins=not (argv and argv[0] in _CORE_COMMANDS))
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except EXPECTED_ERRORS as exc:
        return arguments.fail("youbot", exc)


def console() -> int:
    """The ``youbot`` command: :func:`main`, then ``gc.freeze()``.

    The interpreter's last collection then skips the some 10^5 objects numba and LLVM leave.
    """
    code = main()
    gc.freeze()
    return code


if __name__ == "__main__":
    raise SystemExit(console())
