"""A plain ``modern_robotics`` implementation of the capstone step: test oracle and benchmark baseline.

This module exists ONLY so the tests have an independent reference to hold the fast, batched
kernels in :mod:`youbot_env.core.kinematics` and :mod:`youbot_env.core.se3` against, and so the benchmarks
have a textbook baseline to time. The package never uses it in the environment. It is written the
straightforward way, one configuration at a time, with loops and ``modern_robotics`` calls where
the textbook uses them (MR ch. 13 and the capstone wiki), and it does not validate its inputs.

Conventions (shared/capstone.md): a configuration is (12,) = (phi, x, y, J1..J5, W1..W4); controls
are (9,) = wheel speeds u1..u4 then joint speeds thetadot1..5. All geometry comes from
:data:`youbot_env.core.params.GEOMETRY`.
"""

from __future__ import annotations

import modern_robotics as mr
import numpy as np
from numpy.typing import NDArray

from youbot_env.core.params import GEOMETRY

Array = NDArray[np.float64]


def _F() -> Array:
    """Return F = pinv(H(0)) (3, 4) of MR eq. 13.33, built from the geometry constants."""
    r = GEOMETRY.wheel_radius
    lw = GEOMETRY.half_length + GEOMETRY.half_width
    return (r / 4.0) * np.array(
        [
            [-1.0 / lw, 1.0 / lw, 1.0 / lw, -1.0 / lw],
            [1.0, 1.0, 1.0, 1.0],
            [-1.0, 1.0, -1.0, 1.0],
        ]
    )


def _F6() -> Array:
    """Return F6 (6, 4): F padded to the body twist (0, 0, omega_bz, v_bx, v_by, 0)."""
    F = _F()
    return np.vstack([np.zeros((2, 4)), F, np.zeros((1, 4))])


def mr_next_state(config: Array, controls: Array, dt: float, speed_limit: float | Array) -> Array:
    """Advance one configuration one step, the textbook way (capstone Milestone 1, NextState).

    Each speed is clipped to +-limit in a loop, joints and wheels take an Euler step, and the
    chassis moves by the exact odometry of MR eq. 13.35, with the omega_bz = 0 case handled by an
    explicit branch, then rotated into {s} by phi.

    Args:
        config: (12,) (phi, x, y, J1..J5, W1..W4), rad / m.
        controls: (9,) wheel speeds u1..u4 then joint speeds thetadot1..5, rad/s.
        dt: step length, s.
        speed_limit: scalar or (9,) positive bound per control, rad/s.

    Returns:
        (12,) the configuration after ``dt``.
    """
    config = np.array(config, dtype=np.float64)
    controls = np.array(controls, dtype=np.float64)
    limits = np.broadcast_to(np.asarray(speed_limit, dtype=np.float64), controls.shape)
    speeds = np.zeros(9)
    for i in range(9):
        if controls[i] > limits[i]:
            speeds[i] = limits[i]
        elif controls[i] < -limits[i]:
            speeds[i] = -limits[i]
        else:
            speeds[i] = controls[i]
    wheel_speeds = speeds[:4]
    joint_speeds = speeds[4:]

    phi, x, y = config[0], config[1], config[2]
    arm = config[3:8]
    wheels = config[8:12]

    dtheta = wheel_speeds * dt
    Vb = _F() @ dtheta
    wbz, vbx, vby = Vb[0], Vb[1], Vb[2]
    if wbz == 0.0:
        dqb = np.array([0.0, vbx, vby])
    else:
        dqb = np.array(
            [
                wbz,
                (vbx * np.sin(wbz) + vby * (np.cos(wbz) - 1.0)) / wbz,
                (vby * np.sin(wbz) + vbx * (1.0 - np.cos(wbz))) / wbz,
            ]
        )
    rot = np.array([[1.0, 0.0, 0.0], [0.0, np.cos(phi), -np.sin(phi)], [0.0, np.sin(phi), np.cos(phi)]])
    dq = rot @ dqb

    new_config = np.zeros(12)
    new_config[0:3] = np.array([phi, x, y]) + dq
    new_config[3:8] = arm + joint_speeds * dt
    new_config[8:12] = wheels + dtheta
    return new_config


def _T_sb(config: Array) -> Array:
    """Return the chassis pose T_sb(q) (4, 4) for a configuration whose first entries are (phi, x, y)."""
    phi, x, y = config[0], config[1], config[2]
    return np.array(
        [
            [np.cos(phi), -np.sin(phi), 0.0, x],
            [np.sin(phi), np.cos(phi), 0.0, y],
            [0.0, 0.0, 1.0, GEOMETRY.chassis_height],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def mr_ee_pose(config: Array) -> Array:
    """End-effector pose X = T_sb T_b0 FKinBody(M_0e, B_list, theta).

    Args:
        config: (12,) or (8,) configuration (phi, x, y, J1..J5[, W1..W4]).

    Returns:
        (4, 4) T_se, {e} in {s}.
    """
    config = np.asarray(config, dtype=np.float64)
    theta = config[3:8]
    T_0e = mr.FKinBody(np.array(GEOMETRY.M_0e), np.array(GEOMETRY.B_list).T, theta)
    return _T_sb(config) @ np.array(GEOMETRY.T_b0) @ T_0e


def mr_jacobian(config: Array) -> Array:
    """Mobile-manipulator Jacobian J_e = [J_base | J_arm] with ``modern_robotics`` (Milestone 3).

    Args:
        config: (12,) or (8,) configuration.

    Returns:
        (6, 9) J_e, columns u1..u4 then J1..J5.
    """
    config = np.asarray(config, dtype=np.float64)
    theta = config[3:8]
    B_list = np.array(GEOMETRY.B_list).T
    T_0e = mr.FKinBody(np.array(GEOMETRY.M_0e), B_list, theta)
    J_arm = mr.JacobianBody(B_list, theta)
    J_base = mr.Adjoint(mr.TransInv(T_0e) @ mr.TransInv(np.array(GEOMETRY.T_b0))) @ _F6()
    return np.hstack([J_base, J_arm])


def mr_feedback_control(
    X: Array, Xd: Array, Xd_next: Array, Kp: Array, Ki: Array, integral: Array, dt: float
) -> tuple[Array, Array, Array]:
    """Feedforward plus PI task-space control, the textbook way (MR eq. 11.16, Milestone 3).

    Args:
        X: (4, 4) current end-effector pose T_se.
        Xd: (4, 4) reference pose now.
        Xd_next: (4, 4) reference pose one step ahead.
        Kp: (6, 6) proportional gain.
        Ki: (6, 6) integral gain.
        integral: (6,) running integral of X_err before this step.
        dt: step length, s.

    Returns:
        ``(V, Xerr, integral_next)``: the commanded body twist (6,), the error twist (6,) and
        the updated integral (6,).
    """
    Vd = mr.se3ToVec(mr.MatrixLog6(mr.TransInv(Xd) @ Xd_next)) / dt
    Xerr = mr.se3ToVec(mr.MatrixLog6(mr.TransInv(X) @ Xd))
    integral_next = np.asarray(integral, dtype=np.float64) + Xerr * dt
    V = mr.Adjoint(mr.TransInv(X) @ Xd) @ Vd + Kp @ Xerr + Ki @ integral_next
    return V, Xerr, integral_next


def mr_control_step(
    config: Array,
    Xd: Array,
    Xd_next: Array,
    Kp: Array,
    Ki: Array,
    integral: Array,
    dt: float,
    speed_limit: float | Array,
) -> tuple[Array, Array, Array]:
    """One full capstone step: forward kinematics, feedback control, pseudo-inverse, NextState.

    No joint limits are applied.

    Args:
        config: (12,) current configuration.
        Xd: (4, 4) reference pose now.
        Xd_next: (4, 4) reference pose one step ahead.
        Kp: (6, 6) proportional gain.
        Ki: (6, 6) integral gain.
        integral: (6,) running integral of X_err.
        dt: step length, s.
        speed_limit: scalar or (9,) positive bound per control, rad/s.

    Returns:
        ``(new_config, Xerr, integral_next)``.
    """
    X = mr_ee_pose(config)
    V, Xerr, integral_next = mr_feedback_control(X, Xd, Xd_next, Kp, Ki, integral, dt)
    speeds = np.linalg.pinv(mr_jacobian(config), rcond=1e-3) @ V
    new_config = mr_next_state(config, speeds, dt, speed_limit)
    return new_config, Xerr, integral_next
