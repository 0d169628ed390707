"""``youbot check``: judge any Scene 6 CSV with the kinematic cube model.

The CSV may come from this package (``youbot run``, ``RecordRollout``) or from anyone's
capstone solution. Cube poses come from the command line, else from a JSON sidecar
``FILE.json`` next to ``FILE.csv`` (``RecordRollout`` writes one), else the capstone defaults.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from youbot_env.core import validate as checks
from youbot_env.core.csv_io import N_ROW_COLUMNS, gripper_column, read_rows
from youbot_env.core.cube import RolloutVerdict, replay
from youbot_env.core.params import ARM, CUBE_GOAL, CUBE_INITIAL, DT, SPEED_LIMIT, WHEELS

SPEED_TOLERANCE: float = 1e-6
"""Relative slack on the speed limit, for the rounding of angles written to text."""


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
        speed_violations: number of row pairs whose joint or wheel rate exceeds the speed limit.
        worst_speed: the largest joint or wheel rate seen, rad/s, and its 1-based row.
        verdict: the cube model's verdict (None when non-finite rows prevent a replay).
        success: the cube was placed and the rollout is finite and within the speed limit.
    """

    file: str
    rows: int
    cube_initial: tuple[float, float, float]
    cube_goal: tuple[float, float, float]
    cube_source: str
    nonfinite_rows: tuple[int, ...]
    speed_violations: int
    worst_speed: tuple[float, int]
    speed_limit: float
    verdict: RolloutVerdict | None
    success: bool

    def text(self) -> str:
        """Human-readable report, one finding per line."""
        lines = [
            f"{self.file}: {self.rows} rows; "
            f"cube {self.cube_initial} -> {self.cube_goal} ({self.cube_source})"
        ]
        if self.nonfinite_rows:
            shown = ", ".join(str(r) for r in self.nonfinite_rows[:10])
            more = " ..." if len(self.nonfinite_rows) > 10 else ""
            lines.append(f"non-finite values in {len(self.nonfinite_rows)} rows: {shown}{more}")
        speed, row = self.worst_speed
        if self.speed_violations:
            lines.append(
                f"speed limit {self.speed_limit:g} rad/s broken between {self.speed_violations} row pairs; "
                f"worst {speed:.3f} rad/s into row {row}"
            )
        else:
            lines.append(f"speeds within {self.speed_limit:g} rad/s (max {speed:.3f} rad/s)")
        if self.verdict is not None:
            v = self.verdict
            lines.append(f"grasped: {'yes' if v.grasped else 'no'}; placed: {'yes' if v.placed else 'no'}")
            lines.append(v.reason)
        lines.append("SUCCESS" if self.success else "FAILURE")
        return "\n".join(lines)

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready dict of the report."""
        d = asdict(self)
        return json.loads(json.dumps(d, default=float))


def _cube_poses(
    path: Path, cube_initial: Any, cube_goal: Any
) -> tuple[tuple[float, float, float], tuple[float, float, float], str]:
    sidecar = path.with_suffix(".json")
    source = "defaults"
    start, goal = CUBE_INITIAL, CUBE_GOAL
    if sidecar.is_file() and (cube_initial is None or cube_goal is None):
        try:
            meta = json.loads(sidecar.read_text())
            start, goal = tuple(meta["cube_initial"]), tuple(meta["cube_goal"])
        except (ValueError, KeyError, TypeError) as exc:
            raise ValueError(
                f"{sidecar}: expected JSON with 'cube_initial' and 'cube_goal' (x, y, theta)"
            ) from exc
        source = str(sidecar)
    if cube_initial is not None:
        start, source = cube_initial, "command line"
    if cube_goal is not None:
        goal, source = cube_goal, "command line"
    a = checks.as_array(start, "cube_initial", (3,), batch=False)
    b = checks.as_array(goal, "cube_goal", (3,), batch=False)
    return (float(a[0]), float(a[1]), float(a[2])), (float(b[0]), float(b[1]), float(b[2])), source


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
        speed_limit: rad/s bound on every joint and wheel rate between rows.
        dt: time between rows, s.

    Returns:
        The CheckReport.

    Raises:
        FileNotFoundError: no such CSV.
        ValueError: malformed CSV (the message names row and column), bad cube poses.
    """
    path = Path(path)
    rows = read_rows(path, N_ROW_COLUMNS, allow_nonfinite=True)
    start, goal, source = _cube_poses(path, cube_initial, cube_goal)
    finite = np.isfinite(rows).all(axis=1)
    nonfinite = tuple(int(i) + 1 for i in np.flatnonzero(~finite))
    angles = np.concatenate([rows[:, ARM], rows[:, WHEELS]], axis=1)
    rates = np.abs(np.diff(angles, axis=0)) / dt if len(rows) > 1 else np.zeros((0, 9))
    rates = np.where(np.isfinite(rates), rates, 0.0)
    per_row = rates.max(axis=1, initial=0.0) if len(rates) else np.zeros(0)
    violations = int(np.sum(per_row > speed_limit * (1.0 + SPEED_TOLERANCE)))
    worst_i = int(np.argmax(per_row)) if len(per_row) else 0
    worst = (float(per_row[worst_i]) if len(per_row) else 0.0, worst_i + 2)
    verdict = None
    if not nonfinite:
        grip = gripper_column(rows, path.name)
        verdict = replay(rows[:, :12], grip, start, goal)
    success = verdict is not None and verdict.success and violations == 0
    return CheckReport(
        file=str(path),
        rows=len(rows),
        cube_initial=start,
        cube_goal=goal,
        cube_source=source,
        nonfinite_rows=nonfinite,
        speed_violations=violations,
        worst_speed=worst,
        speed_limit=float(speed_limit),
        verdict=verdict,
        success=success,
    )
