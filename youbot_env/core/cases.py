"""The capstone deliverables as named cases: ``best``, ``overshoot`` and ``newTask``.

Each case fixes the cube poses, the gains and the robot's initial configuration. The initial
configuration puts the gripper about 46 deg and 0.27 m away from the reference's first pose, so
the controller visibly removes the error in segment 1 (the capstone asks for >= 30 deg and
>= 0.2 m; ``tests/test_cases.py`` checks it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from youbot_env.core import validate as checks
from youbot_env.core.params import CUBE_GOAL, CUBE_INITIAL

INITIAL_CONFIG: NDArray[np.float64] = np.array(
    [-0.6, -0.2, 0.25, 0.0, -0.2, -0.7, -1.2, 0.0, 0.0, 0.0, 0.0, 0.0]
)
"""(12,) the robot's first configuration in every case: (phi, x, y, J1..J5, W1..W4)."""


@dataclass(frozen=True)
class Case:
    """A named capstone run.

    Attributes:
        name: case name used on the command line and in output file names.
        cube_initial: (x, y, theta) of the cube's start, m, m, rad.
        cube_goal: (x, y, theta) of the cube's goal, m, m, rad.
        kp: proportional gain, the same on all six twist components, 1/s.
        ki: integral gain, 1/s^2.
        description: one line for ``--help`` and the log.
    """

    name: str
    cube_initial: tuple[float, float, float]
    cube_goal: tuple[float, float, float]
    kp: float
    ki: float
    description: str

    def __post_init__(self) -> None:
        """Check the fields: strings, (3,) finite poses, gains >= 0; TypeError or ValueError."""
        checks.instance(self.name, "name", str)
        checks.instance(self.description, "description", str)
        for field in ("cube_initial", "cube_goal"):
            pose = checks.array(getattr(self, field), field, (3,), batch=False)
            object.__setattr__(self, field, tuple(float(v) for v in pose))
        checks.number(self.kp, "kp", low=0.0)
        checks.number(self.ki, "ki", low=0.0)


CASES: dict[str, Case] = {
    c.name: c
    for c in (
        Case(
            "best",
            CUBE_INITIAL,
            CUBE_GOAL,
            4.0,
            0.2,
            "well tuned FF+PI: no overshoot, error gone early in segment 1",
        ),
        Case(
            "overshoot",
            CUBE_INITIAL,
            CUBE_GOAL,
            2.0,
            6.0,
            "PI with a large integral gain: overshoot and oscillation, settled by the end of segment 1",
        ),
        Case("newTask", (-0.5, 1.0, 0.5), (1.0, -0.5, -0.8), 4.0, 0.2, "the best gains on other cube poses"),
    )
}
"""The three capstone deliverables by name."""


def get_case(name: str) -> Case:
    """Look up a case by name.

    Raises:
        TypeError: ``name`` is not a string.
        ValueError: unknown name; the message lists the known ones.
    """
    checks.instance(name, "name", str)
    try:
        return CASES[name]
    except KeyError:
        raise ValueError(f"unknown case {name!r}; choose one of {', '.join(CASES)}") from None


__all__ = ["CASES", "INITIAL_CONFIG", "Case", "get_case"]
