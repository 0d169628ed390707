"""youBot kinematics in closed form: odometry, next state, forward kinematics, Jacobian.

Conventions (shared/capstone.md): a configuration is ``(..., 12)`` = (phi, x, y, J1..J5,
W1..W4) in rad, m, m, rad, rad; controls are ``(..., 9)`` = wheel speeds u1..u4 then joint
speeds thetadot1..5, rad/s, the column order of J_e = [J_base | J_arm]. Every function accepts
leading batch dimensions, so the single env, the batched env, the CLI and the tests all run the
same math. The math itself lives in the numba kernels of :mod:`youbot_env.core._kernels`; these
functions validate, reshape to ``(N, ...)`` lanes and call them. ``modern_robotics`` is not used
here; the tests use it as the oracle.

Every function but ``next_state_unchecked`` validates once per call, vectorised over the batch:
every array holds real finite numbers with exactly the documented trailing shape (a configuration
is exactly 12 entries, or exactly 8 where the wheels are not needed).

Raises (every function):
    TypeError: None, strings, bools or objects where numbers belong; a ``geometry`` that is not a
        ``YoubotGeometry``.
    ValueError: a wrong trailing shape, NaN or inf, batch shapes that do not broadcast, a ``dt`` or
        speed limit not finite and > 0, a geometry whose arm is not the youBot's z, -y, -y, -y, z
        joint layout.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from youbot_env.core import _kernels as K
from youbot_env.core import validate as checks
from youbot_env.core.params import GEOMETRY, N_ARM, N_CONFIG, N_CONTROLS, YoubotGeometry

Array = NDArray[np.float64]
Lanes = tuple[Array, tuple[int, ...]]
"""(N, ...) lanes of a batched input and its batch shape (``_kernels.lanes``)."""


def _checked_geo(geometry: object) -> Array:
    """``geometry_vector`` of ``geometry`` after checking it is a ``YoubotGeometry``."""
    return geometry_vector(checks.instance(geometry, "geometry", YoubotGeometry))


def _run(kernel: Callable[..., None], lanes: Lanes, geometry: object, dims: tuple[int, ...]) -> Array:
    """``kernel(lanes, geo, out)`` over the (N, ...) lanes of a checked input; (..., *dims) out."""
    a, batch = lanes
    out = np.empty((a.shape[0], *dims))
    kernel(a, _checked_geo(geometry), out)
    return K.shaped(out, batch)


def _theta(theta: object) -> Lanes:
    """(N, 5) lanes and the batch shape of checked (..., 5) arm joint angles."""
    return K.lanes(checks.array(theta, "theta", (N_ARM,)), (N_ARM,), "theta")


def _config_lanes(config: object, lengths: tuple[int, ...], width: int) -> Lanes:
    """(N, width) lanes and the batch shape of a checked configuration (last dim one of ``lengths``)."""
    a = checks.array(config, "config", ())
    if a.ndim < 1 or a.shape[-1] not in lengths:
        allowed = " or ".join(f"(..., {n})" for n in lengths)
        raise ValueError(f"config must have shape {allowed}, got {a.shape}")
    return K.config_lanes(a, width, "config")


@lru_cache(maxsize=8)
def geometry_vector(geometry: YoubotGeometry = GEOMETRY) -> Array:
    """(G_SIZE,) float64: the robot constants as the kernels' ``geo`` argument reads them.

    F, the chassis height, T_b0 and the arm's screw axes as a planar chain (a point on the J1 axis,
    then the links J2<-J1, J3<-J2, J4<-J3, e<-J4 at the zero config, in {0}), read off B_list and
    M_0e and packed once per geometry (cached; do not write to it).
    """
    B = geometry.B_list
    z, my = np.array([0.0, 0.0, 1.0]), np.array([0.0, -1.0, 0.0])
    if not (
        np.allclose(B[0, :3], z)
        and np.allclose(B[4, :3], z)
        and all(np.allclose(B[i, :3], my) for i in (1, 2, 3))
        and np.allclose(geometry.M_0e[:3, :3], np.eye(3))
        and np.allclose(B[4, 3:], 0.0)
    ):
        raise ValueError("the closed-form arm kinematics need the youBot's z, -y, -y, -y, z joint layout")
    p_e = geometry.M_0e[:3, 3]
    # A point on a body screw axis (omega; v) with |omega| = 1 is omega x v, expressed in {e}.
    points = np.array([p_e + np.cross(B[i, :3], B[i, 3:]) for i in range(4)])  # J1..J4, in {0}
    base = points[0].copy()
    base[2] = 0.0
    chain = np.vstack([points[1:], p_e])  # J2, J3, J4, e
    links = np.diff(np.vstack([base, chain]), axis=0)
    return K.pack_geometry(geometry.F, geometry.chassis_height, geometry.T_b0, base, links)


def chassis_twist(wheel_speeds: Array, geometry: YoubotGeometry = GEOMETRY) -> Array:
    """Planar body twist of the chassis produced by wheel speeds (MR eq. 13.33, V_b = F u).

    Args:
        wheel_speeds: (..., 4) u1..u4, rad/s (or wheel-angle increments, rad).
        geometry: robot constants.

    Returns:
        (..., 3) (omega_bz, v_bx, v_by) in {b}, rad/s and m/s (or rad and m for increments).

    Example:
        >>> chassis_twist(np.array([10.0, 10.0, 10.0, 10.0]))  # doctest: +NORMALIZE_WHITESPACE
        array([0.   , 0.475, 0.   ])
    """
    u = K.lanes(checks.array(wheel_speeds, "wheel_speeds", (4,)), (4,), "wheel_speeds")
    return _run(K.chassis_twist_all, u, geometry, (3,))


def odometry(chassis: Array, wheel_increments: Array, geometry: YoubotGeometry = GEOMETRY) -> Array:
    """Exact chassis odometry for a constant body twist over one step (MR eq. 13.35).

    Args:
        chassis: (..., 3) (phi, x, y) of {b} in {s}, rad and m.
        wheel_increments: (..., 4) wheel-angle changes over the step, rad.
        geometry: robot constants.

    Returns:
        (..., 3) the new (phi, x, y).
    """
    chassis = checks.array(chassis, "chassis", (3,))
    wheel_increments = checks.array(wheel_increments, "wheel_increments", (4,))
    checks.batch_shapes(chassis=chassis.shape[:-1], wheel_increments=wheel_increments.shape[:-1])
    geo = _checked_geo(geometry)
    c, inc, batch = K.broadcast_pair(
        K.lanes(chassis, (3,), "chassis"), K.lanes(wheel_increments, (4,), "wheel_increments")
    )
    out = np.empty((c.shape[0], 3))
    K.odometry_all(c, inc, geo, out)
    return K.shaped(out, batch)


def next_state(
    config: Array,
    controls: Array,
    dt: float = 0.01,
    speed_limit: float | Array = 12.3,
    geometry: YoubotGeometry = GEOMETRY,
) -> Array:
    """Advance the robot one step (capstone Milestone 1, NextState).

    Speeds are clipped elementwise to +-speed_limit first; then joints and wheels take an Euler
    step and the chassis the exact odometry of the wheel increments (MR eq. 13.35).

    Args:
        config: (..., 12) (phi, x, y, J1..J5, W1..W4), rad / m.
        controls: (..., 9) wheel speeds u1..u4 then joint speeds, rad/s.
        dt: step length, s, > 0.
        speed_limit: > 0, a scalar or (9,) bound per control, rad/s.
        geometry: robot constants.

    Returns:
        (..., 12) the configuration after ``dt``.

    Example:
        >>> q = np.zeros(12)
        >>> for _ in range(100):
        ...     q = next_state(q, np.r_[10.0, 10, 10, 10, 0, 0, 0, 0, 0], 0.01, 12.3)
        >>> round(float(q[1]), 4)
        0.475
    """
    config = checks.array(config, "config", (N_CONFIG,))
    controls = checks.array(controls, "controls", (N_CONTROLS,))
    checks.batch_shapes(config=config.shape[:-1], controls=controls.shape[:-1])
    dt = checks.number(dt, "dt", low=0.0, open_low=True)
    limit = checks.speed_bound(checks.limits(speed_limit, "speed_limit", N_CONTROLS))
    checks.instance(geometry, "geometry", YoubotGeometry)
    return next_state_unchecked(config, controls, dt, limit, geometry)


def next_state_unchecked(
    config: Array, controls: Array, dt: float, speed_limit: float | Array, geometry: YoubotGeometry = GEOMETRY
) -> Array:
    """``next_state`` without input validation, for inner loops whose inputs are already checked."""
    q, u, batch = K.broadcast_pair(
        K.lanes(config, (N_CONFIG,), "config"), K.lanes(controls, (N_CONTROLS,), "controls")
    )
    out = np.empty((q.shape[0], N_CONFIG))
    K.next_state_all(q, u, K.speed_dt(speed_limit, dt), geometry_vector(geometry), out)
    return out[0] if not batch else K.shaped(out, batch)


def base_pose(config: Array, geometry: YoubotGeometry = GEOMETRY) -> Array:
    """Chassis pose T_sb(q) (shared/capstone.md).

    Args:
        config: (..., 12), (..., 8) or (..., 3) configuration whose first entries are (phi, x, y).
        geometry: robot constants.

    Returns:
        (..., 4, 4) T_sb, {b} in {s}; {b} sits ``chassis_height`` above the floor.
    """
    return _run(K.base_pose_all, _config_lanes(config, (N_CONFIG, 8, 3), 3), geometry, (4, 4))


def arm_pose(theta: Array, geometry: YoubotGeometry = GEOMETRY) -> Array:
    """Forward kinematics of the arm, T_0e = FKinBody(M_0e, B_list, theta) in closed form.

    Args:
        theta: (..., 5) arm joint angles J1..J5, rad.
        geometry: robot constants.

    Returns:
        (..., 4, 4) T_0e, {e} in {0}.
    """
    return _run(K.arm_pose_all, _theta(theta), geometry, (4, 4))


def ee_pose(config: Array, geometry: YoubotGeometry = GEOMETRY) -> Array:
    """End-effector pose X = T_se = T_sb T_b0 T_0e.

    Args:
        config: (..., 12) or (..., 8) configuration (phi, x, y, J1..J5[, W1..W4]).
        geometry: robot constants.

    Returns:
        (..., 4, 4) T_se, {e} in {s}.

    Example:
        >>> np.round(ee_pose(np.zeros(12))[:3, 3], 4)  # zero config: T_sb T_b0 M_0e
        array([0.1992, 0.    , 0.7535])
    """
    return _run(K.ee_pose_all, _config_lanes(config, (N_CONFIG, 8), 8), geometry, (4, 4))


def arm_jacobian(theta: Array, geometry: YoubotGeometry = GEOMETRY) -> Array:
    """Body Jacobian of the arm, JacobianBody(B_list, theta) in closed form.

    Column i is the current J(i+1) screw axis expressed in {e}: (R^T w_i; R^T (w_i x (p_e - q_i))).

    Args:
        theta: (..., 5) arm joint angles, rad.
        geometry: robot constants.

    Returns:
        (..., 6, 5) J_arm; twist (omega; v) in {e} per unit joint speed.
    """
    return _run(K.arm_jacobian_all, _theta(theta), geometry, (6, N_ARM))


def base_jacobian(theta: Array, geometry: YoubotGeometry = GEOMETRY) -> Array:
    """Chassis part of the mobile-manipulator Jacobian, J_base = [Ad(T_0e^-1 T_b0^-1)] F6.

    Args:
        theta: (..., 5) arm joint angles, rad.
        geometry: robot constants.

    Returns:
        (..., 6, 4) twist in {e} per unit wheel speed.
    """
    return _run(K.base_jacobian_all, _theta(theta), geometry, (6, 4))


def jacobian(config: Array, geometry: YoubotGeometry = GEOMETRY) -> Array:
    """Mobile-manipulator Jacobian J_e = [J_base | J_arm] (capstone Milestone 3).

    Args:
        config: (..., 12) or (..., 8) configuration.
        geometry: robot constants.

    Returns:
        (..., 6, 9) J_e: body twist of {e} (omega; v) per unit control, columns u1..u4, J1..J5.
    """
    return _run(K.jacobian_all, _config_lanes(config, (N_CONFIG, 8), 8), geometry, (6, N_CONTROLS))


def arm_points(config: Array, geometry: YoubotGeometry = GEOMETRY) -> Array:
    """Positions of the arm's joints and gripper in {s}, for drawing.

    Args:
        config: (..., 12) or (..., 8) configuration.
        geometry: robot constants.

    Returns:
        (..., 5, 3) points in {s}, m: arm base {0}, J2, J3, J4 axes, and {e}'s origin.
    """
    return _run(K.arm_points_all, _config_lanes(config, (N_CONFIG, 8), 8), geometry, (5, 3))


__all__ = [
    "arm_jacobian",
    "arm_points",
    "arm_pose",
    "base_jacobian",
    "base_pose",
    "chassis_twist",
    "ee_pose",
    "geometry_vector",
    "jacobian",
    "next_state",
    "next_state_unchecked",
    "odometry",
]
