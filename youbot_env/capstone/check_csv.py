"""``youbot check``: judge any Scene 6 CSV (this package's or anyone's) with the kinematic cube model.

Cube poses come from the command line, else from a JSON sidecar ``FILE.json`` next to
``FILE.csv`` (``RecordRollout`` writes one), else the capstone defaults. A row pair whose joint
or wheel angle changes faster than the speed limit fails the check; the report names the cause:
an all-zero row after the first (an array never filled), or the row that jumps, where and by how much.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from youbot_env.core import validate as checks
from youbot_env.core.csv_io import N_ROW_COLUMNS, gripper_column, read_rows
from youbot_env.core.cube import RolloutVerdict, replay
from youbot_env.core.params import ARM, CONFIG_COLUMNS, CUBE_GOAL, CUBE_INITIAL, DT, SPEED_LIMIT, WHEELS

SPEED_TOLERANCE: float = 1e-6
"""Relative slack on the speed limit, for the rounding of angles written to text."""
RATE_COLUMNS: tuple[str, ...] = CONFIG_COLUMNS[ARM] + CONFIG_COLUMNS[WHEELS]
"""The angles whose rates are checked, in the order of ``_changes``' columns."""
SHOWN: int = 5
"""Rows a finding lists before it says how many more there are."""


@dataclass(frozen=True)
class Jump:
    """A row whose joint or wheel angle moved further from the previous row than the speed limit allows.

    Attributes:
        row: 1-based row that jumps (from ``row - 1``).
        column: the angle that moved most, ``J1``..``J5`` or ``W1``..``W4``.
        change: its change from the previous row, rad (signed).
        rate: ``|change| / dt``, rad/s.
    """

    row: int
    column: str
    change: float
    rate: float


@dataclass(frozen=True)
class CheckReport:
    """What ``check_file`` found.

    Attributes:
        file: the CSV checked.
        rows: number of rows.
        cube_initial: (x, y, theta) used for the cube's start, m, m, rad.
        cube_goal: (x, y, theta) used for the goal.
        cube_source: where the cube poses came from ("command line", the sidecar path, "defaults").
        nonfinite_rows: 1-based rows holding nan or inf.
        zero_rows: 1-based rows after the first whose 13 values are all 0 (an array never filled).
        speed_violations: number of row pairs whose joint or wheel rate exceeds the speed limit.
        worst_speed: the largest joint or wheel rate seen, rad/s, and its 1-based row.
        jumps: the rows breaking the speed limit other than into or out of a zero row, row order.
        speed_limit: the bound checked, rad/s.
        dt: time between rows, s.
        verdict: the cube model's verdict (None when non-finite rows prevent a replay).
        success: the cube was placed and the rollout is finite and within the speed limit.
    """

    file: str
    rows: int
    cube_initial: tuple[float, float, float]
    cube_goal: tuple[float, float, float]
    cube_source: str
    nonfinite_rows: tuple[int, ...]
    zero_rows: tuple[int, ...]
    speed_violations: int
    worst_speed: tuple[float, int]
    jumps: tuple[Jump, ...]
    speed_limit: float
    dt: float
    verdict: RolloutVerdict | None
    success: bool

    def text(self) -> str:
        """Human-readable report, one finding per line."""
        lines = [
            f"{self.file}: {self.rows} rows; "
            f"cube {self.cube_initial} -> {self.cube_goal} ({self.cube_source})"
        ]
        if self.nonfinite_rows:
            lines.append(
                f"non-finite values in {len(self.nonfinite_rows)} rows: {_listed(self.nonfinite_rows)}"
            )
        if self.zero_rows:
            n, why = len(self.zero_rows), "a preallocated array never filled?"
            lines.append(
                f"row {self.zero_rows[0]} is all zeros ({why})"
                if n == 1
                else f"rows {_spans(self.zero_rows)} are all zeros ({n} rows; {why})"
            )
        speed, row = self.worst_speed
        if self.speed_violations:
            lines.append(
                f"speed limit {self.speed_limit:g} rad/s broken between {self.speed_violations} row pairs; "
                f"worst {speed:.3f} rad/s into row {row}"
            )
        else:
            lines.append(f"speeds within {self.speed_limit:g} rad/s (max {speed:.3f} rad/s)")
        lines.extend(self._jump_lines())
        if self.verdict is not None:
            v = self.verdict
            lines.append(f"grasped: {'yes' if v.grasped else 'no'}; placed: {'yes' if v.placed else 'no'}")
            lines.append(v.reason)
        lines.append("SUCCESS" if self.success else "FAILURE")
        return "\n".join(lines)

    def _jump_lines(self) -> list[str]:
        """One line per jump (up to ``SHOWN``, then how many more)."""
        step = self.speed_limit * self.dt
        lines = [
            f"row {j.row} jumps from row {j.row - 1} by {j.change:+.4g} rad in {j.column} "
            f"({j.rate:.4g} rad/s; the limit allows {step:.4g} rad per {self.dt:g} s row)"
            for j in self.jumps[:SHOWN]
        ]
        if len(self.jumps) > SHOWN:
            lines.append(f"... and {len(self.jumps) - SHOWN} more rows that jump")
        return lines

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready dict of the report."""
        return json.loads(json.dumps(asdict(self), default=float))


def _listed(rows: tuple[int, ...]) -> str:
    more = " ..." if len(rows) > 10 else ""
    return ", ".join(str(r) for r in rows[:10]) + more


def _spans(rows: tuple[int, ...]) -> str:
    """Sorted 1-based rows as runs: ``1400-1500, 1600`` (the first ``SHOWN`` runs, then ``...``)."""
    a = np.asarray(rows)
    starts = np.flatnonzero(np.diff(a, prepend=a[0] - 2) != 1)
    ends = np.append(starts[1:], len(a)) - 1
    runs = [f"{a[i]}" if i == j else f"{a[i]}-{a[j]}" for i, j in zip(starts, ends, strict=True)]
    return ", ".join(runs[:SHOWN]) + (", ..." if len(runs) > SHOWN else "")


def _cube_poses(
    path: Path, cube_initial: Any, cube_goal: Any
) -> tuple[tuple[float, float, float], tuple[float, float, float], str]:
    sidecar = path.with_suffix(".json")
    start, goal, source = CUBE_INITIAL, CUBE_GOAL, "defaults"
    if sidecar.is_file() and (cube_initial is None or cube_goal is None):
        try:
            meta = json.loads(sidecar.read_text())
            start, goal = tuple(meta["cube_initial"]), tuple(meta["cube_goal"])
        except (ValueError, KeyError, TypeError, RecursionError):  # RecursionError: nested too deeply
            raise ValueError(
                f"{sidecar}: expected JSON with 'cube_initial' and 'cube_goal' (x, y, theta)"
            ) from None
        source = str(sidecar)
    if cube_initial is not None or cube_goal is not None:
        source = "command line"
    prefix = f"{sidecar}: " if source != "defaults" else ""  # a pose not from the command line: the sidecar's

    def pose(given: Any, default: Any, name: str) -> tuple[float, float, float]:
        named = name if given is not None else prefix + name
        x, y, theta = checks.as_array(default if given is None else given, named, (3,), batch=False)
        return float(x), float(y), float(theta)

    return pose(cube_initial, start, "cube_initial"), pose(cube_goal, goal, "cube_goal"), source


@dataclass(frozen=True)
class CheckInput:
    """A Scene 6 CSV read and its cube poses resolved: everything ``judge`` needs, checked.

    Attributes:
        file: the CSV's path.
        rows: (N, 13) its numbers (nan / inf kept, ``judge`` reports them).
        cube_initial, cube_goal, cube_source: as in ``CheckReport``.
    """

    file: Path
    rows: NDArray[np.float64]
    cube_initial: tuple[float, float, float]
    cube_goal: tuple[float, float, float]
    cube_source: str


def read_input(path: str | Path, *, cube_initial: Any = None, cube_goal: Any = None) -> CheckInput:
    """Read a Scene 6 CSV and resolve its cube poses (arguments as ``check_file``).

    Raises:
        FileNotFoundError: no such CSV.
        ValueError: malformed CSV (the message names row and column), bad cube poses or sidecar.
    """
    path = Path(path)
    rows = read_rows(path, N_ROW_COLUMNS, allow_nonfinite=True)
    start, goal, source = _cube_poses(path, cube_initial, cube_goal)
    if np.isfinite(rows).all():
        gripper_column(rows, path.name)  # checked here, before anything is replayed
    return CheckInput(path, rows, start, goal, source)


def _changes(rows: NDArray[np.float64]) -> NDArray[np.float64]:
    """(N - 1, 9) signed change of J1..J5, W1..W4 from each row to the next, rad (non-finite: 0)."""
    angles = np.concatenate([rows[:, ARM], rows[:, WHEELS]], axis=1)
    change = np.diff(angles, axis=0) if len(rows) > 1 else np.zeros((0, 9))
    return np.where(np.isfinite(change), change, 0.0)


def _jumps(
    change: NDArray[np.float64], broken: NDArray[np.bool_], zero: NDArray[np.bool_], dt: float
) -> tuple[Jump, ...]:
    """The rows (1-based) breaking the limit that do not jump into or out of an all-zero row."""
    own = broken & ~zero[1:] & ~zero[:-1]
    out = []
    for i in np.flatnonzero(own):
        c = int(np.argmax(np.abs(change[i])))
        out.append(Jump(int(i) + 2, RATE_COLUMNS[c], float(change[i, c]), abs(float(change[i, c])) / dt))
    return tuple(out)


def judge(data: CheckInput, *, speed_limit: float = SPEED_LIMIT, dt: float = DT) -> CheckReport:
    """Check the speeds of a read CSV and replay it through the cube model (see ``check_file``).

    Raises:
        ValueError: ``speed_limit`` or ``dt`` is not a finite number > 0.
    """
    speed_limit, dt = checks.positive(speed_limit, "speed_limit"), checks.positive(dt, "dt")
    rows = data.rows
    finite = np.isfinite(rows).all(axis=1)
    nonfinite = tuple(int(i) + 1 for i in np.flatnonzero(~finite))
    zero = np.all(rows == 0.0, axis=1)
    zero[0] = False  # row 1 may be the zero configuration
    change = _changes(rows)
    with np.errstate(over="ignore"):  # a tiny dt: an infinite rate, which breaks the limit
        per_row = np.abs(change).max(axis=1, initial=0.0) / dt
    broken = per_row > speed_limit * (1.0 + SPEED_TOLERANCE)
    worst_i = int(np.argmax(per_row)) if len(per_row) else 0
    worst = (float(per_row[worst_i]) if len(per_row) else 0.0, worst_i + 2)
    gripper = None if nonfinite else gripper_column(rows, data.file.name)
    verdict = None if nonfinite else replay(rows[:, :12], gripper, data.cube_initial, data.cube_goal)
    violations = int(broken.sum())
    return CheckReport(
        file=str(data.file),
        rows=len(rows),
        cube_initial=data.cube_initial,
        cube_goal=data.cube_goal,
        cube_source=data.cube_source,
        nonfinite_rows=nonfinite,
        zero_rows=tuple(int(i) + 1 for i in np.flatnonzero(zero)),
        speed_violations=violations,
        worst_speed=worst,
        jumps=_jumps(change, broken, zero, dt),
        speed_limit=float(speed_limit),
        dt=float(dt),
        verdict=verdict,
        success=verdict is not None and verdict.success and violations == 0,
    )


def check_file(
    path: str | Path,
    *,
    cube_initial: Any = None,
    cube_goal: Any = None,
    speed_limit: float = SPEED_LIMIT,
    dt: float = DT,
) -> CheckReport:
    """Replay a Scene 6 CSV through the cube model and check its speeds.

    Args:
        path: 13-column Scene 6 CSV, one row per ``dt``.
        cube_initial: (x, y, theta) of the cube's start; default from the sidecar or capstone.
        cube_goal: (x, y, theta) of the goal; default from the sidecar or capstone.
        speed_limit: rad/s bound on every joint and wheel rate between rows (> 0).
        dt: time between rows, s (> 0).

    Returns:
        The CheckReport.

    Raises:
        FileNotFoundError: no such CSV.
        ValueError: malformed CSV (the message names row and column), bad cube poses, a speed
            limit or ``dt`` that is not a finite number > 0.
    """
    data = read_input(path, cube_initial=cube_initial, cube_goal=cube_goal)
    return judge(data, speed_limit=speed_limit, dt=dt)
