"""Capstone constants and frozen parameter sets.

Every youBot number used anywhere in the package is defined here once (shared/capstone.md,
MR ch. 13 and the capstone wiki). Other modules import these objects; none retypes a number.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from youbot_env.core import validate as checks

DT: float = 0.01
"""Time step of every CSV row and of the simulation, s."""

SPEED_LIMIT: float = 12.3
"""Default elementwise wheel/joint speed bound applied inside ``next_state``, rad/s."""

CONFIG_COLUMNS: tuple[str, ...] = (
    "phi", "x", "y", "J1", "J2", "J3", "J4", "J5", "W1", "W2", "W3", "W4",
)  # fmt: skip
"""Names of the 12 robot-configuration entries (rad, m, m, rad x 5, rad x 4)."""

CONTROL_COLUMNS: tuple[str, ...] = (
    "u1", "u2", "u3", "u4", "thetadot1", "thetadot2", "thetadot3", "thetadot4", "thetadot5",
)  # fmt: skip
"""Names of the 9 controls: wheel speeds then arm-joint speeds (rad/s), Je's column order."""

N_CONFIG = len(CONFIG_COLUMNS)
N_CONTROLS = len(CONTROL_COLUMNS)
N_ARM = 5
N_WHEELS = 4
ARM = slice(3, 8)
"""Slice of the arm joints J1..J5 inside a (12,) configuration."""
WHEELS = slice(8, 12)
"""Slice of the wheel angles W1..W4 inside a (12,) configuration."""
CHASSIS = slice(0, 3)
"""Slice of the chassis pose (phi, x, y) inside a (12,) configuration."""


def _ro(a: NDArray[np.float64]) -> NDArray[np.float64]:
    a = np.array(a, dtype=np.float64)
    a.setflags(write=False)
    return a


def _translation(x: float, y: float, z: float) -> NDArray[np.float64]:
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return _ro(T)


@dataclass(frozen=True, eq=False)
class YoubotGeometry:
    """The youBot's kinematic constants (capstone wiki, shared/capstone.md).

    Attributes:
        wheel_radius: r, m.
        half_length: l, half the front-back wheel spacing, m.
        half_width: w, half the left-right wheel spacing, m.
        chassis_height: height of {b} above the floor, m.
        T_b0: (4, 4) pose of the arm base {0} in the chassis frame {b}.
        M_0e: (4, 4) pose of {e} in {0} at the arm's zero configuration.
        B_list: (5, 6) body screw axes (omega; v) of J1..J5 in {e}, one per row.

    Raises:
        TypeError: a field that is not real numbers.
        ValueError: a length that is not finite and > 0, T_b0 / M_0e not in SE(3) within 1e-6,
            B_list not (5, 6) finite numbers.
    """

    wheel_radius: float = 0.0475
    half_length: float = 0.235
    half_width: float = 0.15
    chassis_height: float = 0.0963
    T_b0: NDArray[np.float64] = field(default_factory=lambda: _translation(0.1662, 0.0, 0.0026))
    M_0e: NDArray[np.float64] = field(default_factory=lambda: _translation(0.033, 0.0, 0.6546))
    B_list: NDArray[np.float64] = field(
        default_factory=lambda: _ro(
            [
                [0, 0, 1, 0, 0.033, 0],
                [0, -1, 0, -0.5076, 0, 0],
                [0, -1, 0, -0.3526, 0, 0],
                [0, -1, 0, -0.2176, 0, 0],
                [0, 0, 1, 0, 0, 0],
            ]
        )
    )

    def __post_init__(self) -> None:
        for name in ("wheel_radius", "half_length", "half_width", "chassis_height"):
            checks.number(getattr(self, name), name, low=0.0, open_low=True)
        for name in ("T_b0", "M_0e"):
            object.__setattr__(self, name, _ro(checks.transform(getattr(self, name), name, batch=False)))
        object.__setattr__(self, "B_list", _ro(checks.array(self.B_list, "B_list", (5, 6), batch=False)))

    @property
    def F(self) -> NDArray[np.float64]:
        """(3, 4) pinv(H(0)): wheel speeds -> planar body twist (omega_bz, v_bx, v_by)."""
        k = 1.0 / (self.half_length + self.half_width)
        return (self.wheel_radius / 4.0) * np.array(
            [[-k, k, k, -k], [1.0, 1.0, 1.0, 1.0], [-1.0, 1.0, -1.0, 1.0]]
        )

    @property
    def H0(self) -> NDArray[np.float64]:
        """(4, 3) H(0): planar body twist (omega_bz, v_bx, v_by) -> wheel speeds, rad/s."""
        s = self.half_length + self.half_width
        return (1.0 / self.wheel_radius) * np.array(
            [[-s, 1.0, -1.0], [s, 1.0, 1.0], [s, 1.0, -1.0], [-s, 1.0, 1.0]]
        )

    @property
    def F6(self) -> NDArray[np.float64]:
        """(6, 4) F padded to a body twist (0, 0, omega_bz, v_bx, v_by, 0)."""
        F6 = np.zeros((6, 4))
        F6[2:5] = self.F
        return F6


GEOMETRY = YoubotGeometry()
"""The capstone youBot."""


@dataclass(frozen=True, eq=False)
class JointLimits:
    """Bounds of the arm joints J1..J5, rad.

    J1, J2 and J5 keep the youBot's ranges (about +-168 deg, -64 / +89 deg and +-165 deg). J3 stays
    below -0.2 (capstone wiki): J3 = 0 lines up links 2 and 3, the arm's stretched singularity, and
    positive J3 bends the elbow back over the chassis; with J3 negative the arm never flips between
    elbow-up and elbow-down solutions. J4 = 0 (link 3 in line with the gripper) is not singular, so
    the wrist's upper bound is 1.0 rather than -0.2. The J3 bound costs reach (see ``GRASP_PITCH``).

    Attributes:
        lower: (5,) lower bounds, rad.
        upper: (5,) upper bounds, rad.
    """

    lower: NDArray[np.float64] = field(default_factory=lambda: _ro([-2.93, -1.117, -2.62, -1.78, -2.88]))
    upper: NDArray[np.float64] = field(default_factory=lambda: _ro([2.93, 1.553, -0.2, 1.0, 2.88]))

    def __post_init__(self) -> None:
        lower = _ro(checks.array(self.lower, "lower", (), batch=True))
        upper = _ro(checks.array(self.upper, "upper", (), batch=True))
        if lower.shape != (N_ARM,) or upper.shape != (N_ARM,):
            raise ValueError(
                f"joint limits must have shape (5,), got lower {lower.shape}, upper {upper.shape}"
            )
        if np.any(lower >= upper):
            raise ValueError(f"joint limits need lower < upper, got lower={lower}, upper={upper}")
        object.__setattr__(self, "lower", lower)
        object.__setattr__(self, "upper", upper)


JOINT_LIMITS = JointLimits()
"""The default joint-limit table."""

CUBE_SIDE: float = 0.05
"""Cube edge length, m; its centre rests at z = CUBE_SIDE / 2 on the floor."""

T_SE_INITIAL_REFERENCE: NDArray[np.float64] = _ro(
    [[0.0, 0.0, 1.0, 0.0], [0.0, 1.0, 0.0, 0.0], [-1.0, 0.0, 0.0, 0.5], [0.0, 0.0, 0.0, 1.0]]
)
"""(4, 4) the capstone's first reference pose T_se,initial."""

CUBE_INITIAL: tuple[float, float, float] = (1.0, 0.0, 0.0)
"""Capstone default cube start (x, y, theta): m, m, rad."""
CUBE_GOAL: tuple[float, float, float] = (0.0, -1.0, -np.pi / 2)
"""Capstone default cube goal (x, y, theta): m, m, rad."""

GRASP_PITCH: float = 7.0 * np.pi / 8.0
"""Rotation of {e} about the cube's y axis at the grasp, rad: the gripper points down, tilted 22.5 deg.

Within ``JointLimits`` the often used 3 pi / 4 (tilted 45 deg) gets no lower than about 0.08 m
above the floor, while 7 pi / 8 reaches the floor itself, 0.025 m below the cube centre. Pi
(straight down) makes the J5 axis parallel to J1 and the chassis yaw, a singularity of the 5R arm
that leaves no joint to roll the gripper about the arm's horizontal axis.
"""
STANDOFF_HEIGHT: float = 0.15
"""Height of the standoff pose above the grasp pose, along the cube's z axis, m."""

WORKSPACE_RADIUS: float = 5.0
"""Cube poses must lie within this distance of the {s} origin, m (the Scene 6 floor)."""
