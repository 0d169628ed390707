"""The capstone deliverables as named cases: ``best``, ``overshoot`` and ``newTask``.

Each case fixes the cube poses, the gains and the robot's initial configuration, which puts the
gripper about 46 deg and 0.27 m away from the reference's first pose (the capstone asks for
>= 30 deg and >= 0.2 m), so the controller visibly removes the error in segment 1.

``best`` tracks the Cartesian reference (straight line, rotation decoupled), the others the screw
reference. From T_se_initial (0.5 m high, gripper horizontal) to the default cube's standoff the
screw motion is an arc that first rises to 0.535 m with the gripper nearly horizontal, out of the
arm's reach (0.534 - 0.2176 sin(pitch) m with J3 at its -0.2 bound) from t = 1.77 s to 5.36 s, by
up to 0.082 m: J3 and J4 stop at their bounds and the error climbs back to 0.082 m and 4.3 deg,
whatever the gains or the limit handling. The Cartesian path descends from the start and stays in
reach: below 0.005 m and 1 deg after t = 0.96 s, no joint at a bound (``tests/test_best.py``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from youbot_env.core import validate as checks
from youbot_env.core.params import CUBE_GOAL, CUBE_INITIAL
from youbot_env.core.trajectory import METHODS, Method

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
        trajectory_method: the reference's ``method``, ``"screw"`` or ``"cartesian"`` (see the
            module docstring).
    """

    name: str
    cube_initial: tuple[float, float, float]
    cube_goal: tuple[float, float, float]
    kp: float
    ki: float
    description: str
    trajectory_method: Method = "screw"

    def __post_init__(self) -> None:
        """Check the fields: strings, (3,) finite poses, gains >= 0, a method; TypeError or ValueError."""
        checks.instance(self.name, "name", str)
        checks.instance(self.description, "description", str)
        checks.choice(self.trajectory_method, "trajectory_method", METHODS)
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
            "well tuned FF+PI on the Cartesian reference: no overshoot, error gone early in segment 1",
            "cartesian",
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
