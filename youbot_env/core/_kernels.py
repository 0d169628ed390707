"""Numba kernels: the one implementation of the kinematics, SE(3), control, cube and reference math.

Each ``*_lane`` function computes one robot (one "lane") into caller-provided float64 buffers;
the ``*_all`` drivers loop over the lanes of C-contiguous ``(N, ...)`` arrays, and
``run_chunks`` splits a large batch into contiguous chunks of lanes over ``N_THREADS`` threads,
each computed by the same lane function, so the numbers do not depend on the split. The public
functions of :mod:`youbot_env.core` (se3, kinematics, control, cube, trajectory) validate,
reshape to ``(N, ...)`` and call these, and they document the math; the engine's kernels
(:mod:`youbot_env.sim._kernels`) call the lane functions. Nothing here validates its input.

Conventions of every kernel: ``geo`` is the ``(GEO.size,)`` packed geometry (``pack_geometry``,
from :data:`youbot_env.core.params.GEOMETRY`), ``bounds`` / ``settings`` the ``(SET.size,)``
packed settings (``control.Controller.settings``); q (>= 8,) or (12,) a configuration; T, X
(4, 4) poses in {s}; twists (6,) (omega; v); speeds (9,) rad/s, wheels then joints; arrays named
A, B, C, E, Ad and the ``*_WORK`` workspaces (records) are scratch. Every kernel is a ``numba.njit`` with
``JIT_OPTIONS``: IEEE arithmetic (no fastmath), numpy's error model (a division by zero gives
inf/nan) and ``cache=True``. Each lane keeps one array type (C-contiguous, writable float64), so
numba compiles one specialisation.
"""

from __future__ import annotations

import os
from collections import namedtuple
from functools import lru_cache
from typing import TYPE_CHECKING, Any

import numba
import numpy as np

from youbot_env.core.params import CUBE_SIDE

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence
    from concurrent.futures import ThreadPoolExecutor

JIT_OPTIONS: dict[str, Any] = {"cache": True, "fastmath": False, "error_model": "numpy", "nogil": True}
"""``numba.njit`` options of every kernel."""

_jit = numba.njit(**JIT_OPTIONS)

N_THREADS: int = int(numba.config.NUMBA_NUM_THREADS)
"""The threads ``run_chunks`` splits a large batch over (NUMBA_NUM_THREADS)."""

_SMALL = 1e-6
"""Angles below this use Taylor series instead of the closed-form ratios."""


def offsets(name: str, layout: np.dtype) -> Any:
    """Where each field of a packed layout starts, as a namedtuple ``name`` of ints, plus ``size``.

    A layout is a structured dtype of all-float64 (or all-int64) fields held back to back, so
    ``v[offsets(...).field + k]`` is entry k of ``field`` (row-major); numba folds them to constants.
    """
    item = layout.fields[layout.names[0]][0].base.itemsize
    cls = namedtuple(name, (*layout.names, "size"))  # type: ignore[misc]
    return cls(*(layout.fields[f][1] // item for f in layout.names), layout.itemsize // item)


def pack(layout: np.dtype, **values: Any) -> np.ndarray:
    """A new packed vector of ``layout`` (float64 or int64) with the given fields set, the rest 0."""
    record = np.zeros(1, layout)
    for name, value in values.items():
        record[name] = value
    return record.view(layout.fields[layout.names[0]][0].base)


_F8 = np.float64
GEOMETRY_LAYOUT = np.dtype(
    [
        ("F", _F8, (3, 4)),  # F = pinv(H(0)): wheel speeds -> planar twist (omega_bz, v_bx, v_by)
        ("height", _F8),  # chassis height of {b} above the floor, m
        ("T_b0", _F8, (4, 4)),  # arm base {0} in {b}
        ("base", _F8, 2),  # x, y of the J1 axis in {0}, m
        ("dx", _F8, 4),  # planar x of the links J2<-J1, J3<-J2, J4<-J3, e<-J4 at zero, m
        ("dz", _F8, 4),  # their z, m
    ]
)
"""The robot constants the kernels read, one float64 vector (``pack_geometry``)."""
GEO = offsets("GeometryOffsets", GEOMETRY_LAYOUT)

SETTINGS_LAYOUT = np.dtype(
    [
        ("lower", _F8, 5),  # joint lower bounds, rad
        ("upper", _F8, 5),  # joint upper bounds, rad
        ("speed", _F8, 9),  # speed limit per control, rad/s
        ("dt", _F8),  # control period, s
        ("rcond", _F8),  # pseudo-inverse cut-off
        ("method", _F8),  # METHOD_* joint-limit method
        ("passes", _F8),  # most solves per step
        ("weight", _F8),  # wheel-column weight of the weighted pseudo-inverse (1: plain pinv)
        ("posture_gain", _F8),  # null-space posture gain, 1/s (0: none)
        ("posture", _F8, 5),  # the posture the null-space term pulls the arm towards, rad
        ("scale", _F8),  # 1: scale the whole speed vector into the limit (keeps the twist's direction)
        ("ilimit", _F8),  # bound on each component of the X_err integral (inf: none)
    ]
)
"""The settings of twist_to_speeds / pi_step, one float64 vector (``control.Controller.settings``)."""
SET = offsets("SettingsOffsets", SETTINGS_LAYOUT)

PI_OUTPUT = np.dtype(
    [("speeds", _F8, 9), ("X_err", _F8, 6), ("integral", _F8, 6), ("V", _F8, 6), ("V_d", _F8, 6)]
)
"""pi_step's outputs, a flat (PI_OUT.size * N,) buffer: field f is the (N, width) block at PI_OUT.f * N."""
PI_OUT = offsets("PiOutputOffsets", PI_OUTPUT)


METHOD_DIRECTIONAL, METHOD_SEED, METHOD_NONE = 0, 1, 2
"""``twist_to_speeds`` joint-limit methods as ints (control.JOINT_LIMIT_METHODS order)."""

PINV_MAX_SWEEPS = 40
"""Cap on one-sided Jacobi sweeps (6 to 8 suffice in double precision)."""
PINV_GRAM_MAX_R = 1e8
"""Largest condition bound tr(A) tr(A^-1) >= kappa(J)^2 for the Gram-matrix pinv (see _pinv_body)."""
_JACOBI_TOL = 1e-15
"""Rows count as orthogonal once |a_i . a_j| <= tol * |a_i| |a_j|."""


def pack_geometry(
    F: np.ndarray, chassis_height: float, T_b0: np.ndarray, base_axis: np.ndarray, links: np.ndarray
) -> np.ndarray:
    """The robot constants as the (GEO.size,) float64 vector the kernels read (``GEOMETRY_LAYOUT``).

    base_axis: (3,) a point of the J1 axis in {0} (z ignored); links: (4, 3) the link vectors
    J2<-J1, J3<-J2, J4<-J3, e<-J4 at the zero configuration, in {0}.
    """
    F, T_b0 = np.asarray(F, dtype=np.float64), np.asarray(T_b0, dtype=np.float64)
    return pack(
        GEOMETRY_LAYOUT,
        F=F,
        height=chassis_height,
        T_b0=T_b0,
        base=base_axis[:2],
        dx=links[:, 0],
        dz=links[:, 2],
    )


# --- small dense helpers ---------------------------------------------------------------------------


@_jit
def mul44(A, B, out):  # pragma: no cover - numba
    """Out = A @ B for (4, 4) arrays (out must not alias A or B)."""
    for i in range(4):
        for j in range(4):
            s = 0.0
            for k in range(4):
                s += A[i, k] * B[k, j]
            out[i, j] = s


@_jit
def _load44(v, off, out):  # pragma: no cover - numba
    """Copy a row-major (4, 4) matrix stored at v[off:off + 16] into out."""
    for i in range(4):
        for j in range(4):
            out[i, j] = v[off + 4 * i + j]


# --- SE(3) (MR ch. 3) ------------------------------------------------------------------------------


@_jit
def trans_inv_lane(T, out):  # pragma: no cover - numba
    """(R, p)^-1 = (R^T, -R^T p); T's last row is not read."""
    for i in range(3):
        for j in range(3):
            out[i, j] = T[j, i]
        out[i, 3] = -(T[0, i] * T[0, 3] + T[1, i] * T[1, 3] + T[2, i] * T[2, 3])
        out[3, i] = 0.0
    out[3, 3] = 1.0


@_jit
def adjoint_lane(T, out):  # pragma: no cover - numba
    """[Ad_T] (6, 6) = [[R, 0], [[p] R, R]] (MR eq. 3.83)."""
    px, py, pz = T[0, 3], T[1, 3], T[2, 3]
    for i in range(3):
        for j in range(3):
            r = T[i, j]
            out[i, j] = r
            out[i + 3, j + 3] = r
            out[i, j + 3] = 0.0
    for j in range(3):
        r0, r1, r2 = T[0, j], T[1, j], T[2, j]
        out[3, j] = -pz * r1 + py * r2
        out[4, j] = pz * r0 - px * r2
        out[5, j] = -py * r0 + px * r1


@_jit
def exp6_lane(V, out):  # pragma: no cover - numba
    """e^[V] (4, 4) of a twist (omega; v) (MR eq. 3.88): R = I + a W + b W^2, p = (I + b W + c W^2) v."""
    wx, wy, wz = V[0], V[1], V[2]
    theta = np.sqrt(wx * wx + wy * wy + wz * wz)
    t2 = theta * theta  # a, b, c = sin(t)/t, (1 - cos t)/t^2, (t - sin t)/t^3; Taylor below _SMALL
    if theta < _SMALL:
        a, b, c = 1.0 - t2 / 6.0, 0.5 - t2 / 24.0, 1.0 / 6.0 - t2 / 120.0
    else:
        sin_t = np.sin(theta)
        a, b, c = sin_t / theta, (1.0 - np.cos(theta)) / t2, (theta - sin_t) / (t2 * theta)
    # W = [w] and W^2 = w w^T - |w|^2 I, entry by entry.
    s00, s11, s22 = -(wy * wy + wz * wz), -(wx * wx + wz * wz), -(wx * wx + wy * wy)
    s01, s02, s12 = wx * wy, wx * wz, wy * wz
    out[0, 0], out[0, 1], out[0, 2] = 1.0 + b * s00, -a * wz + b * s01, a * wy + b * s02
    out[1, 0], out[1, 1], out[1, 2] = a * wz + b * s01, 1.0 + b * s11, -a * wx + b * s12
    out[2, 0], out[2, 1], out[2, 2] = -a * wy + b * s02, a * wx + b * s12, 1.0 + b * s22
    vx, vy, vz = V[3], V[4], V[5]
    out[0, 3] = (1.0 + c * s00) * vx + (-b * wz + c * s01) * vy + (b * wy + c * s02) * vz
    out[1, 3] = (b * wz + c * s01) * vx + (1.0 + c * s11) * vy + (-b * wx + c * s12) * vz
    out[2, 3] = (-b * wy + c * s02) * vx + (b * wx + c * s12) * vy + (1.0 + c * s22) * vz
    out[3, 0], out[3, 1], out[3, 2], out[3, 3] = 0.0, 0.0, 0.0, 1.0


@_jit
def log3_lane(R):  # pragma: no cover - numba
    """Rotation vector omega_hat * theta, theta in [0, pi], of R[:3, :3] (MR 3.2.3.3), as a tuple."""
    cos_t = min(max((R[0, 0] + R[1, 1] + R[2, 2] - 1.0) / 2.0, -1.0), 1.0)
    theta = np.arccos(cos_t)
    # vee = sin(theta) * omega_hat
    vx = 0.5 * (R[2, 1] - R[1, 2])
    vy = 0.5 * (R[0, 2] - R[2, 0])
    vz = 0.5 * (R[1, 0] - R[0, 1])
    sin_t = np.sin(theta)
    if sin_t < 1e-4 and theta > 1.0:
        # theta ~ pi: the axis from the largest diagonal of B = ((R + R^T) / 2 - cos I) / (1 - cos),
        # which is exactly omega omega^T (the skew part sin [omega] is left out), its sign from vee.
        d = 1.0 - cos_t
        b0, b1, b2 = (R[0, 0] - cos_t) / d, (R[1, 1] - cos_t) / d, (R[2, 2] - cos_t) / d
        k, bkk = 0, b0
        if b1 > bkk:
            k, bkk = 1, b1
        if b2 > bkk:
            k, bkk = 2, b2
        root = np.sqrt(max(bkk, 1e-300))
        ax = (0.5 * (R[0, k] + R[k, 0]) - (cos_t if k == 0 else 0.0)) / d / root
        ay = (0.5 * (R[1, k] + R[k, 1]) - (cos_t if k == 1 else 0.0)) / d / root
        az = (0.5 * (R[2, k] + R[k, 2]) - (cos_t if k == 2 else 0.0)) / d / root
        s = np.sign(ax * vx + ay * vy + az * vz)
        if s == 0.0:
            s = 1.0
        n = np.sqrt(ax * ax + ay * ay + az * az)
        return ax / n * s * theta, ay / n * s * theta, az / n * s * theta
    ratio = 1.0 + theta * theta / 6.0 if theta < _SMALL else theta / sin_t
    return vx * ratio, vy * ratio, vz * ratio


@_jit
def log6_lane(T, out):  # pragma: no cover - numba
    """Twist (omega; v) with e^[V] = T (MR eq. 3.91-3.92), rotation angle in [0, pi]."""
    wx, wy, wz = log3_lane(T)
    theta = np.sqrt(wx * wx + wy * wy + wz * wz)
    if theta < _SMALL:
        coef = 1.0 / 12.0
    else:
        half = 0.5 * theta
        coef = (1.0 - half / np.tan(half)) / (theta * theta)
    # G^-1 p = (I - W / 2 + coef W^2) p with W = [w] (MR 3.92 rewritten for w = omega_hat * theta).
    s00, s11, s22 = -(wy * wy + wz * wz), -(wx * wx + wz * wz), -(wx * wx + wy * wy)
    s01, s02, s12 = wx * wy, wx * wz, wy * wz
    px, py, pz = T[0, 3], T[1, 3], T[2, 3]
    out[0], out[1], out[2] = wx, wy, wz
    out[3] = (1.0 + coef * s00) * px + (0.5 * wz + coef * s01) * py + (-0.5 * wy + coef * s02) * pz
    out[4] = (-0.5 * wz + coef * s01) * px + (1.0 + coef * s11) * py + (0.5 * wx + coef * s12) * pz
    out[5] = (0.5 * wy + coef * s02) * px + (-0.5 * wx + coef * s12) * py + (1.0 + coef * s22) * pz


# --- chassis (MR ch. 13) ---------------------------------------------------------------------------


@_jit
def _planar_twist(geo, u0, u1, u2, u3):  # pragma: no cover - numba
    """(omega_bz, v_bx, v_by) = F u; pairwise sums, so symmetric wheel patterns cancel exactly."""
    f = GEO.F
    wz = (geo[f] * u0 + geo[f + 1] * u1) + (geo[f + 2] * u2 + geo[f + 3] * u3)
    vx = (geo[f + 4] * u0 + geo[f + 5] * u1) + (geo[f + 6] * u2 + geo[f + 7] * u3)
    vy = (geo[f + 8] * u0 + geo[f + 9] * u1) + (geo[f + 10] * u2 + geo[f + 11] * u3)
    return wz, vx, vy


@_jit
def _odometry(phi, x, y, wz, vx, vy):  # pragma: no cover - numba
    """Exact chassis update for a constant body twist over one step (MR eq. 13.35), as a tuple."""
    # sin(w)/w and (1 - cos w)/w = (w / 2) (sin(w/2) / (w/2))^2, both smooth through w = 0.
    if wz == 0.0:
        s1 = 1.0
        c1 = 0.0
    else:
        half = 0.5 * wz
        sh = np.sin(half) / half
        s1 = np.sin(wz) / wz
        c1 = 0.5 * wz * sh * sh
    dx_b = vx * s1 - vy * c1
    dy_b = vy * s1 + vx * c1
    c, s = np.cos(phi), np.sin(phi)
    return phi + wz, x + c * dx_b - s * dy_b, y + s * dx_b + c * dy_b


@_jit
def odometry_lane(chassis, inc, geo, out):  # pragma: no cover - numba
    """New (phi, x, y) after wheel-angle increments inc (4,)."""
    wz, vx, vy = _planar_twist(geo, inc[0], inc[1], inc[2], inc[3])
    out[0], out[1], out[2] = _odometry(chassis[0], chassis[1], chassis[2], wz, vx, vy)


@_jit
def next_state_lane(q, u, dt, speed, geo, out):  # pragma: no cover - numba
    """NextState: clip u to +-speed (9,), Euler for joints and wheels, exact odometry for the chassis."""
    for j in range(5):
        out[3 + j] = q[3 + j] + min(max(u[4 + j], -speed[4 + j]), speed[4 + j]) * dt
    i0 = min(max(u[0], -speed[0]), speed[0]) * dt
    i1 = min(max(u[1], -speed[1]), speed[1]) * dt
    i2 = min(max(u[2], -speed[2]), speed[2]) * dt
    i3 = min(max(u[3], -speed[3]), speed[3]) * dt
    out[8], out[9], out[10], out[11] = q[8] + i0, q[9] + i1, q[10] + i2, q[11] + i3
    wz, vx, vy = _planar_twist(geo, i0, i1, i2, i3)
    out[0], out[1], out[2] = _odometry(q[0], q[1], q[2], wz, vx, vy)


@_jit
def base_pose_lane(q, geo, out):  # pragma: no cover - numba
    """T_sb (4, 4) from (phi, x, y) = q[:3]."""
    c, s = np.cos(q[0]), np.sin(q[0])
    out[0, 0], out[0, 1], out[0, 2], out[0, 3] = c, -s, 0.0, q[1]
    out[1, 0], out[1, 1], out[1, 2], out[1, 3] = s, c, 0.0, q[2]
    out[2, 0], out[2, 1], out[2, 2], out[2, 3] = 0.0, 0.0, 1.0, geo[GEO.height]
    out[3, 0], out[3, 1], out[3, 2], out[3, 3] = 0.0, 0.0, 0.0, 1.0


# --- arm (closed form of FKinBody / JacobianBody for the z, -y, -y, -y, z layout) ----------------


@_jit
def arm_fk_lane(th, geo, T0e, pts):  # pragma: no cover - numba
    """T_0e (4, 4) and the J2, J3, J4 axis points pts (3, 3), in {0}, for arm angles th (5,)."""
    c1, s1 = np.cos(th[0]), np.sin(th[0])
    a1 = th[1]
    a2 = a1 + th[2]
    a3 = a2 + th[3]  # pitch after J2, J3, J4 (rotations about -y)
    ca = (1.0, np.cos(a1), np.cos(a2), np.cos(a3))
    sa = (0.0, np.sin(a1), np.sin(a2), np.sin(a3))
    bx, by = geo[GEO.base], geo[GEO.base + 1]
    # A link (dx, 0, dz) pitched by a about -y is (dx cos a - dz sin a, 0, dx sin a + dz cos a).
    px = 0.0
    pz = 0.0
    for k in range(4):
        dx, dz = geo[GEO.dx + k], geo[GEO.dz + k]
        px += dx * ca[k] - dz * sa[k]
        pz += dx * sa[k] + dz * ca[k]
        if k < 3:
            pts[k, 0] = bx + c1 * px
            pts[k, 1] = by + s1 * px
            pts[k, 2] = pz
    T0e[0, 3], T0e[1, 3], T0e[2, 3] = bx + c1 * px, by + s1 * px, pz
    c5, s5 = np.cos(th[4]), np.sin(th[4])
    cp, sp = ca[3], sa[3]
    # R_0e = Rz(t1) Ry(-a234) Rz(t5), expanded.
    T0e[0, 0], T0e[0, 1], T0e[0, 2] = c1 * cp * c5 - s1 * s5, -c1 * cp * s5 - s1 * c5, -c1 * sp
    T0e[1, 0], T0e[1, 1], T0e[1, 2] = s1 * cp * c5 + c1 * s5, -s1 * cp * s5 + c1 * c5, -s1 * sp
    T0e[2, 0], T0e[2, 1], T0e[2, 2] = sp * c5, -sp * s5, cp
    T0e[3, 0], T0e[3, 1], T0e[3, 2], T0e[3, 3] = 0.0, 0.0, 0.0, 1.0


@_jit
def ee_from_arm(q, geo, T0e, X, A, B):  # pragma: no cover - numba
    """X = T_sb T_b0 T_0e for a T0e already computed; A, B are scratch."""
    base_pose_lane(q, geo, A)
    _load44(geo, GEO.T_b0, X)
    mul44(A, X, B)  # T_s0
    mul44(B, T0e, X)


@_jit
def arm_jacobian_lane(th, T0e, pts, geo, J, col):  # pragma: no cover - numba
    """J_arm into J[:, col:col + 5].

    Column i is the J(i+1) screw axis in {e}: (R^T w_i; R^T (w_i x (p_e - q_i))).
    """
    c1, s1 = np.cos(th[0]), np.sin(th[0])
    pex, pey, pez = T0e[0, 3], T0e[1, 3], T0e[2, 3]
    for i in range(4):
        if i == 0:
            wx, wy, wz = 0.0, 0.0, 1.0
            qx, qy, qz = geo[GEO.base], geo[GEO.base + 1], 0.0
        else:
            wx, wy, wz = s1, -c1, 0.0  # Rz(t1) (0, -1, 0)
            qx, qy, qz = pts[i - 1, 0], pts[i - 1, 1], pts[i - 1, 2]
        dx, dy, dz = pex - qx, pey - qy, pez - qz
        vx = wy * dz - wz * dy
        vy = wz * dx - wx * dz
        vz = wx * dy - wy * dx
        for r in range(3):
            J[r, col + i] = T0e[0, r] * wx + T0e[1, r] * wy + T0e[2, r] * wz
            J[3 + r, col + i] = T0e[0, r] * vx + T0e[1, r] * vy + T0e[2, r] * vz
    for r in range(6):
        J[r, col + 4] = 0.0
    J[2, col + 4] = 1.0  # J5 turns about {e}'s own z axis


@_jit
def base_jacobian_lane(T0e, geo, J, A, B, Ad):  # pragma: no cover - numba
    """J_base = [Ad(T_0e^-1 T_b0^-1)] F6 into J[:, :4]; A, B (4, 4) and Ad (6, 6) are scratch."""
    _load44(geo, GEO.T_b0, A)
    mul44(A, T0e, B)  # T_be
    trans_inv_lane(B, A)  # T_eb
    adjoint_lane(A, Ad)
    # F6 column j is (0, 0, F[0, j], F[1, j], F[2, j], 0).
    for j in range(4):
        f0, f1, f2 = geo[GEO.F + j], geo[GEO.F + 4 + j], geo[GEO.F + 8 + j]
        for r in range(6):
            J[r, j] = Ad[r, 2] * f0 + Ad[r, 3] * f1 + Ad[r, 4] * f2


# --- control (capstone Milestone 3) ---------------------------------------------------------------


@_jit
def pose_error_lane(X, Xd, integral, dt, ilim, X_err, int_out, A, B):  # pragma: no cover - numba
    """X_err = log(X^-1 X_d) (6,) and int_out = integral + X_err dt, clipped to +-ilim per component.

    The measurement that opens ``feedback_control_lane``, alone for the engine's observation (which
    needs no twist); int_out may alias integral; A, B (4, 4) scratch, B left holding X^-1 X_d.
    """
    trans_inv_lane(X, A)
    mul44(A, Xd, B)  # X^-1 X_d
    log6_lane(B, X_err)
    for i in range(6):
        int_out[i] = min(max(integral[i] + X_err[i] * dt, -ilim), ilim)


@_jit
def feedback_control_lane(
    X, Xd, Xdn, Kp, Ki, integral, dt, ilim, V, X_err, int_out, V_d, ws
):  # pragma: no cover
    """``control.feedback_control`` of one lane into V, X_err, int_out (may alias integral), V_d.

    ilim clips the integral per component (inf: none); ws: a ``FEEDBACK_WORK`` record.
    """
    A, B, C, Ad = ws.A[:], ws.B[:], ws.C[:], ws.Ad[:]
    pose_error_lane(X, Xd, integral, dt, ilim, X_err, int_out, A, B)
    trans_inv_lane(Xd, A)
    mul44(A, Xdn, C)  # X_d^-1 X_d,next
    log6_lane(C, V_d)
    for i in range(6):
        V_d[i] = V_d[i] / dt
    adjoint_lane(B, Ad)
    for i in range(6):
        ff = 0.0
        p = 0.0
        k = 0.0
        for j in range(6):
            ff += Ad[i, j] * V_d[j]
            p += Kp[i, j] * X_err[j]
            k += Ki[i, j] * int_out[j]
        V[i] = ff + p + k


@_jit
def _gram_cholesky(J, G, m, n):  # pragma: no cover - numba
    """L with L L^T = J J^T into G's lower triangle; returns tr(J J^T), or -1 if not positive definite."""
    for i in range(m):
        for j in range(i + 1):
            s = 0.0
            for k in range(n):
                s += J[i, k] * J[j, k]
            G[i, j] = s
    trace = 0.0
    for i in range(m):
        trace += G[i, i]
    for j in range(m):
        d = G[j, j]
        for k in range(j):
            d -= G[j, k] * G[j, k]
        if not d > 0.0:
            return -1.0
        d = np.sqrt(d)
        G[j, j] = d
        for i in range(j + 1, m):
            s = G[i, j]
            for k in range(j):
                s -= G[i, k] * G[j, k]
            G[i, j] = s / d
    return trace


@_jit
def _lower_inverse(G, W, m):  # pragma: no cover - numba
    """W = L^-1 for the lower-triangular L in G; returns |L^-1|_F^2 = tr((L L^T)^-1)."""
    frob = 0.0
    for c in range(m):
        for i in range(m):
            if i < c:
                W[i, c] = 0.0
                continue
            s = 1.0 if i == c else 0.0
            for k in range(c, i):
                s -= G[i, k] * W[k, c]
            w = s / G[i, i]
            W[i, c] = w
            frob += w * w
    return frob


@_jit
def _gram_pinv(J, P, G, W, m, n):  # pragma: no cover - numba
    """P = J^T (J J^T)^-1 from W = L^-1, then one Newton-Schulz step P <- P (2I - J P) (see _pinv_body)."""
    for i in range(m):  # (J J^T)^-1 = W^T W into G
        for j in range(i, m):
            s = 0.0
            for k in range(j, m):
                s += W[k, i] * W[k, j]
            G[i, j] = s
            G[j, i] = s
    for a in range(n):
        for b in range(m):
            s = 0.0
            for k in range(m):
                s += J[k, a] * G[k, b]
            P[a, b] = s
    for i in range(m):  # G = 2I - J P
        for j in range(m):
            s = 2.0 if i == j else 0.0
            for k in range(n):
                s -= J[i, k] * P[k, j]
            G[i, j] = s
    for a in range(n):
        for b in range(m):
            W[0, b] = P[a, b]
        for b in range(m):
            s = 0.0
            for k in range(m):
                s += W[0, k] * G[k, b]
            P[a, b] = s


@_jit
def _jacobi_sweeps(A, Q, norms, tiny, m, n):  # pragma: no cover - numba
    """Rotate the rows of A (and Q alike) until they are mutually orthogonal (one-sided Jacobi).

    norms: the squared row norms, refreshed every sweep. A sweep whose largest |cos| between rows
    was below 1e-9 ends it: convergence is quadratic, so the rows are then orthogonal to ~1e-18.
    """
    for _ in range(PINV_MAX_SWEEPS):
        for i in range(m):
            s2 = 0.0
            for k in range(n):
                s2 += A[i, k] * A[i, k]
            norms[i] = s2
        worst = 0.0
        for i in range(m - 1):
            for j in range(i + 1, m):
                alpha, beta = norms[i], norms[j]
                gamma = 0.0
                for k in range(n):
                    gamma += A[i, k] * A[j, k]
                ab = alpha * beta
                if alpha <= tiny or beta <= tiny or gamma * gamma <= _JACOBI_TOL * _JACOBI_TOL * ab:
                    continue
                worst = max(worst, gamma * gamma / ab)
                zeta = (beta - alpha) / (2.0 * gamma)
                if abs(zeta) >= 1e8:  # what the formulas below give in floating point, with one division
                    t, c, s = 0.5 / zeta, 1.0, 0.5 / zeta
                else:
                    t = 1.0 if zeta == 0.0 else np.sign(zeta) / (abs(zeta) + np.sqrt(1.0 + zeta * zeta))
                    c = 1.0 / np.sqrt(1.0 + t * t)
                    s = c * t
                for k in range(n):
                    ai, aj = A[i, k], A[j, k]
                    A[i, k] = c * ai - s * aj
                    A[j, k] = s * ai + c * aj
                for k in range(m):
                    qi, qj = Q[i, k], Q[j, k]
                    Q[i, k] = c * qi - s * qj
                    Q[j, k] = s * qi + c * qj
                norms[i] = alpha - t * gamma
                norms[j] = beta + t * gamma
        if worst < 1e-18:
            return


@_jit
def _jacobi_pinv(A, Q, rcond, P, m, n):  # pragma: no cover - numba
    """P (n, m) = sum a_k^T q_k / sigma_k^2 over the rows a_k of A = Q J with sigma_k > rcond max(sigma)."""
    smax = 0.0
    for i in range(m):
        s2 = 0.0
        for k in range(n):
            s2 += A[i, k] * A[i, k]
        smax = max(smax, np.sqrt(s2))
    cutoff = rcond * smax
    for a in range(n):
        for b in range(m):
            P[a, b] = 0.0
    for i in range(m):
        s2 = 0.0
        for k in range(n):
            s2 += A[i, k] * A[i, k]
        if np.sqrt(s2) > cutoff:
            inv = 1.0 / s2
            for a in range(n):
                w = A[i, a] * inv
                for b in range(m):
                    P[a, b] += w * Q[i, b]


@_jit
def _pinv_body(J, rcond, P, A, QGW, norms, m, n):  # pragma: no cover - numba
    """Moore-Penrose pseudo-inverse P (n, m) of J (m, n), m <= n, with numpy's relative cut-off.

    The Gram route, P = J^T (J J^T)^-1 by Cholesky plus one Newton-Schulz step (which squares the
    relative error, leaving eps * kappa instead of eps * kappa^2), when its bound R = tr(A) tr(A^-1)
    >= kappa(J)^2 (A = J J^T) proves that no singular value is cut (R < 1 / rcond^2) and that the
    Newton step can remove the rounding (R <= PINV_GRAM_MAX_R): the usual J_e, at a third of
    Jacobi's cost. Otherwise one-sided Jacobi on J's rows (rank-deficient or ill-conditioned J, e.g.
    blocked joints): rotations Q orthogonalise them, so A = Q J = diag(sigma) U^T; rows below
    _JACOBI_TOL * |J|_F are rounding noise and are not rotated further. A (m, n), QGW (3, m, m)
    (Q, G, W) and norms (m,) are scratch; literal m, n let LLVM unroll the loops.
    """
    Q, G, W = QGW[0], QGW[1], QGW[2]
    # With A = J J^T = L L^T: lambda_max <= tr(A), lambda_min >= 1 / tr(A^-1) = 1 / |L^-1|_F^2,
    # and every pivot L_jj^2 >= lambda_min, so tr / L_jj^2 <= R rejects before inverting L.
    trace = _gram_cholesky(J, G, m, n)
    gram = trace >= 0.0
    for j in range(m):
        gram = gram and trace <= PINV_GRAM_MAX_R * G[j, j] * G[j, j]
    if gram:
        r = trace * _lower_inverse(G, W, m)
        if r <= PINV_GRAM_MAX_R and r * rcond * rcond < 1.0:
            _gram_pinv(J, P, G, W, m, n)
            return
    frob2 = 0.0
    for i in range(m):
        for k in range(n):
            A[i, k] = J[i, k]
            frob2 += J[i, k] * J[i, k]
        for k in range(m):
            Q[i, k] = 1.0 if i == k else 0.0
    _jacobi_sweeps(A, Q, norms, _JACOBI_TOL * _JACOBI_TOL * frob2, m, n)
    _jacobi_pinv(A, Q, rcond, P, m, n)


@_jit
def _block_new_joints(q, speeds, dt, bounds, method, blocked, fixed):  # pragma: no cover - numba
    """Block the joints the method says must not move; True if any joint was newly blocked.

    A directional block also sets the joint's imposed speed ``fixed``: to the bound, or 0 past it.
    """
    any_new = False
    for j in range(5):
        th = q[3 + j]
        lo, hi = bounds[SET.lower + j], bounds[SET.upper + j]
        lim = bounds[SET.speed + 4 + j]
        td = speeds[4 + j]
        pred = th + min(max(td, -lim), lim) * dt  # as next_state will clip and integrate
        if method == METHOD_SEED:
            violating = pred > hi or pred < lo
        else:
            violating = (pred > hi and td > 0.0) or (pred < lo and td < 0.0)
        if violating and not blocked[j]:
            blocked[j] = True
            any_new = True
            if method == METHOD_DIRECTIONAL:
                bound = hi if td > 0.0 else lo
                fixed[j] = (bound - th) / dt if lo <= th <= hi else 0.0
    return any_new


@_jit
def _free_columns(J, V, blocked, fixed, weight, Jf, Vr):  # pragma: no cover - numba
    """One pass's system: Jf = J, wheels times ``weight``, blocked columns 0; Vr = V - J_blocked fixed."""
    for r in range(6):
        for c in range(4):
            Jf[r, c] = J[r, c] * weight
        for j in range(5):
            Jf[r, 4 + j] = 0.0 if blocked[j] else J[r, 4 + j]
    for r in range(6):
        rest = V[r]
        for j in range(5):
            if blocked[j]:
                rest -= J[r, 4 + j] * fixed[j]
        Vr[r] = rest


@_jit
def _posture_step(q, bounds, blocked, Jf, P, post):  # pragma: no cover - numba
    """Null-space pull towards the posture: post[:9] = (I - P Jf) z, z = -k (theta - posture).

    Jf, P = pinv(Jf): the last (weighted) solve's, so the twist is unchanged; blocked joints get
    none of it. In the solve's weighted variables; post[9:15] is scratch.
    """
    gain = bounds[SET.posture_gain]
    for c in range(4):
        post[c] = 0.0
    for j in range(5):
        post[4 + j] = 0.0 if blocked[j] else -gain * (q[3 + j] - bounds[SET.posture + j])
    for r in range(6):
        s = 0.0
        for c in range(9):
            s += Jf[r, c] * post[c]
        post[9 + r] = s
    for c in range(9):
        s = 0.0
        for r in range(6):
            s += P[c, r] * post[9 + r]
        post[c] -= s


@_jit
def _fit_speed_limit(q, dt, bounds, speeds, post, use_post):  # pragma: no cover - numba
    """Scale the speeds into the limit (keeping their direction), else add what fits of ``post``.

    The posture term gets the largest factor in [0, 1] that keeps every speed within its limit
    and every joint that ends inside its bounds inside them.
    """
    worst = 0.0
    for c in range(9):
        worst = max(worst, abs(speeds[c]) / bounds[SET.speed + c])
    if worst > 1.0:
        for c in range(9):
            speeds[c] /= worst
        return
    if not use_post:
        return
    alpha = 1.0
    for c in range(9):
        lim, a, b = bounds[SET.speed + c], speeds[c], post[c]
        if b > 0.0:
            alpha = min(alpha, (lim - a) / b)
        elif b < 0.0:
            alpha = min(alpha, (-lim - a) / b)
    for j in range(5):
        a, b = speeds[4 + j], post[4 + j]
        lo, hi = bounds[SET.lower + j], bounds[SET.upper + j]
        end = q[3 + j] + a * dt
        if b > 0.0 and end <= hi:
            alpha = min(alpha, (hi - end) / (b * dt))
        elif b < 0.0 and end >= lo:
            alpha = min(alpha, (lo - end) / (b * dt))
    alpha = max(alpha, 0.0)
    for c in range(9):
        speeds[c] += alpha * post[c]


@_jit
def twist_to_speeds_lane(q, V, J, bounds, speeds, blocked, ws):  # pragma: no cover - numba
    """``control.twist_to_speeds`` of one lane (J: J_e (6, 9) at q); returns the passes.

    For METHOD_SEED, ``blocked`` (5,) comes in holding the joints locked at earlier steps.
    ws: a ``SOLVE_WORK`` record.
    """
    Jf, Vr, fixed, P = ws.Jf[:], ws.Vr[:], ws.fixed[:], ws.P[:]
    A, QGW, norms = ws.A[:], ws.QGW[:], ws.norms[:]
    dt, rcond, weight = bounds[SET.dt], bounds[SET.rcond], bounds[SET.weight]
    method, max_passes = int(bounds[SET.method]), int(bounds[SET.passes])
    for j in range(5):
        fixed[j] = 0.0
        if method != METHOD_SEED:
            blocked[j] = False
    passes = 0
    while True:  # solve; block the joints it drives past a limit; solve again with them fixed
        _free_columns(J, V, blocked, fixed, weight, Jf, Vr)
        _pinv_body(Jf, rcond, P, A, QGW, norms, 6, 9)
        for a in range(9):
            s = 0.0
            for b in range(6):
                s += P[a, b] * Vr[b]
            speeds[a] = s
        if passes > 0:
            for j in range(5):
                if blocked[j]:
                    speeds[4 + j] = fixed[j]
        passes += 1
        if method == METHOD_NONE or passes >= max_passes:
            break
        if not _block_new_joints(q, speeds, dt, bounds, method, blocked, fixed):
            break
    _finish_speeds(q, dt, bounds, blocked, Jf, P, speeds, ws.post[:])
    return passes


@_jit
def _finish_speeds(q, dt, bounds, blocked, Jf, P, speeds, post):  # pragma: no cover - numba
    """Wheel weight back in, then SET.posture_gain's null-space term and SET.scale's speed scaling."""
    weight = bounds[SET.weight]
    use_post = bounds[SET.posture_gain] > 0.0
    if use_post:
        _posture_step(q, bounds, blocked, Jf, P, post)
        for c in range(4):
            post[c] *= weight
    for c in range(4):
        speeds[c] *= weight
    if bounds[SET.scale] > 0.0:
        _fit_speed_limit(q, dt, bounds, speeds, post, use_post)
    elif use_post:
        for c in range(9):
            speeds[c] += post[c]


SOLVE_WORK = np.dtype(
    [("Jf", _F8, (6, 9)), ("Vr", _F8, 6), ("fixed", _F8, 5), ("P", _F8, (9, 6)), ("A", _F8, (6, 9)),
     ("QGW", _F8, (3, 6, 6)), ("norms", _F8, 6), ("post", _F8, 15)]
)  # fmt: skip
"""Scratch of ``twist_to_speeds_lane``: Jf, Vr, fixed, P; the pinv's A, QGW, norms; post."""
FEEDBACK_WORK = np.dtype([("A", _F8, (4, 4)), ("B", _F8, (4, 4)), ("C", _F8, (4, 4)), ("Ad", _F8, (6, 6))])
"""Scratch of ``feedback_control_lane`` and of the frames around it."""
PI_WORK = np.dtype(
    [("Kp", _F8, (6, 6)), ("Ki", _F8, (6, 6)), ("q", _F8, 12), ("X", _F8, (4, 4)), ("X_d", _F8, (4, 4)),
     ("X_d_next", _F8, (4, 4)), ("integral", _F8, 6), ("V", _F8, 6), ("X_err", _F8, 6),
     ("integral_next", _F8, 6), ("V_d", _F8, 6), ("speeds", _F8, 9),
     ("T0e", _F8, (4, 4)), ("pts", _F8, (3, 3)), ("J", _F8, (6, 9)), ("fb", FEEDBACK_WORK),
     ("solve", SOLVE_WORK), ("blocked", np.uint8, 5)]
)  # fmt: skip
"""One lane of ``pi_lane``: ``control.pi_step``'s arguments and outputs (integral_next the new
integral), blocked (uint8: records hold no bool), scratch. A workspace is a 1-element array made
once per chunk; lanes take its record ``buf[0]``, taken anew in each loop pass so that buf outlives
the record's views, which carry no reference count. A field goes to a function as ``w.X[:]``, a
plain C-contiguous view, so the callee compiles once for workspaces and other arrays. The uint8
``blocked`` comes last, so every float64 field is 8-byte aligned (misaligned, the solve ran ~10 %
slower)."""


@numba.njit(inline="always", **JIT_OPTIONS)
def feedback_work():  # pragma: no cover - numba
    """A new ``FEEDBACK_WORK`` workspace of zeros (see ``PI_WORK``)."""
    return np.zeros(1, dtype=FEEDBACK_WORK)


@numba.njit(inline="always", **JIT_OPTIONS)
def solve_work():  # pragma: no cover - numba
    """A new ``SOLVE_WORK`` workspace of zeros (see ``PI_WORK``)."""
    return np.zeros(1, dtype=SOLVE_WORK)


@numba.njit(inline="always", **JIT_OPTIONS)
def pi_work():  # pragma: no cover - numba
    """A new ``PI_WORK`` workspace of zeros (see ``PI_WORK``)."""
    return np.zeros(1, dtype=PI_WORK)


@_jit
def _gains_in(buf, Kp, Ki):  # pragma: no cover - numba
    """Buf (a ``PI_WORK`` workspace) with Kp, Ki (6, 6) copied into its gains."""
    for k in range(36):
        buf[0].Kp[k // 6, k % 6] = Kp[k // 6, k % 6]
        buf[0].Ki[k // 6, k % 6] = Ki[k // 6, k % 6]
    return buf


PI_FK, PI_FEEDBACK, PI_SOLVE = 0, 1, 2
"""The stages of ``pi_lane``: X = ee_pose(q); V = feedback_control; speeds = twist_to_speeds."""


@numba.njit(inline="always", **JIT_OPTIONS)
def pi_lane(bounds, geo, first, last, w):  # pragma: no cover - numba
    """The FF+PI chain (``control.pi_step``) of lane w (a ``PI_WORK``), stages ``first`` to ``last``.

    A chain that starts after ``PI_FK`` takes X (an observed pose) or V from w. The arm's forward
    kinematics is computed once, for X and J_e. Returns the solve's passes (0 if none).
    """
    q, X, T0e, pts, J, V, fb = w.q[:], w.X[:], w.T0e[:], w.pts[:], w.J[:], w.V[:], w.fb
    A, B, Ad = fb.A[:], fb.B[:], fb.Ad[:]
    th = q[3:8]
    if first == PI_FK or last == PI_SOLVE:
        arm_fk_lane(th, geo, T0e, pts)
    if first == PI_FK:
        ee_from_arm(q, geo, T0e, X, A, B)
    if first <= PI_FEEDBACK <= last:
        dt, ilim = bounds[SET.dt], bounds[SET.ilimit]
        X_d, X_d_next, integral, Kp, Ki = w.X_d[:], w.X_d_next[:], w.integral[:], w.Kp[:], w.Ki[:]
        X_err, integral_next, V_d = w.X_err[:], w.integral_next[:], w.V_d[:]
        feedback_control_lane(X, X_d, X_d_next, Kp, Ki, integral, dt, ilim, V, X_err, integral_next, V_d, fb)
    if last < PI_SOLVE:
        return 0
    base_jacobian_lane(T0e, geo, J, A, B, Ad)
    arm_jacobian_lane(th, T0e, pts, geo, J, 4)
    return twist_to_speeds_lane(q, V, J, bounds, w.speeds[:], w.blocked[:], w.solve)


# --- the cube (the model of youbot_env.core.cube, one lane) ----------------------------------------

REST_HEIGHT: float = CUBE_SIDE / 2.0
"""Height of the centre of a cube resting on the floor, m."""
GRIPPER_CLOSED: float = 0.5
"""A gripper value >= this counts as closed (Scene 6 CSVs use 0 open, 1 closed)."""
EV_NONE, EV_CAPTURED, EV_CLOSED_ON_NOTHING, EV_RELEASED, EV_DROPPED = 0, 1, 2, 3, 4
"""``cube.CubeEvent`` values, as returned by ``cube_step``."""
_QUARTER = np.pi / 2.0


@_jit
def rest_yaw(T):  # pragma: no cover - numba
    """Yaw (rad, (-pi, pi]) a (4, 4) cube frame rests at: heading of the axis after the most vertical."""
    up = 0
    best = abs(T[2, 0])
    if abs(T[2, 1]) > best:
        up = 1
        best = abs(T[2, 1])
    if abs(T[2, 2]) > best:
        up = 2
    ref = (up + 1) % 3
    return np.arctan2(T[1, ref], T[0, ref])


@_jit
def wrap(angle, period):  # pragma: no cover - numba
    """Angle mapped into [-period / 2, period / 2) (same units as period)."""
    return (angle + period / 2.0) % period - period / 2.0


@_jit
def grasp_errors_lane(T_se, T_sc):  # pragma: no cover - numba
    """``cube.grasp_errors`` of {e}, {c} in {s} as a tuple (position m, centering m, tilt, alignment rad)."""
    dx = T_sc[0, 3] - T_se[0, 3]
    dy = T_sc[1, 3] - T_se[1, 3]
    dz = T_sc[2, 3] - T_se[2, 3]
    p0 = T_se[0, 0] * dx + T_se[1, 0] * dy + T_se[2, 0] * dz
    p1 = T_se[0, 1] * dx + T_se[1, 1] * dy + T_se[2, 1] * dz
    p2 = T_se[0, 2] * dx + T_se[1, 2] * dy + T_se[2, 2] * dz
    tilt = np.arcsin(min(max(abs(T_se[2, 1]), 0.0), 1.0))
    skew = wrap(np.arctan2(T_se[1, 1], T_se[0, 1]) - rest_yaw(T_sc), _QUARTER)
    return np.hypot(p0, p2), abs(p1), tilt, abs(skew)


@_jit
def place_errors_lane(T_sc, goal):  # pragma: no cover - numba
    """``cube.place_errors`` of a cube frame against goal (x, y, theta), as a tuple (position m, yaw rad)."""
    dx = T_sc[0, 3] - goal[0]
    dy = T_sc[1, 3] - goal[1]
    dz = T_sc[2, 3] - REST_HEIGHT
    return np.sqrt(dx * dx + dy * dy + dz * dz), abs(wrap(rest_yaw(T_sc) - goal[2], _QUARTER))


@_jit
def place_within(T_sc, goal, tol):  # pragma: no cover - numba
    """True if both ``place_errors_lane`` errors are <= tol[0] (m), tol[1] (rad) (PlaceTolerance)."""
    pos, yaw = place_errors_lane(T_sc, goal)
    return pos <= tol[0] and yaw <= tol[1]


@_jit
def floor_frame(x, y, yaw, T):  # pragma: no cover - numba
    """T (4, 4) = an upright cube resting on the floor: centre (x, y, REST_HEIGHT) m, yaw rad."""
    c, s = np.cos(yaw), np.sin(yaw)
    T[0, 0], T[0, 1], T[0, 2], T[0, 3] = c, -s, 0.0, x
    T[1, 0], T[1, 1], T[1, 2], T[1, 3] = s, c, 0.0, y
    T[2, 0], T[2, 1], T[2, 2], T[2, 3] = 0.0, 0.0, 1.0, REST_HEIGHT
    T[3, 0], T[3, 1], T[3, 2], T[3, 3] = 0.0, 0.0, 0.0, 1.0


@_jit
def rest_pose(T):  # pragma: no cover - numba
    """Overwrite the (4, 4) cube frame T with its rest pose: upright on the floor below, rest_yaw(T)."""
    floor_frame(T[0, 3], T[1, 3], rest_yaw(T), T)


@_jit
def cube_step(T_se, T_sc, T_ec, held, g_prev, g_now, grasp_tol, max_drop, A):  # pragma: no cover
    """One row of ``cube.step_cube``; T_sc and T_ec (the cube in {e} while held) change in place.

    grasp_tol: (4,) the GraspTolerance fields; max_drop: PlaceTolerance.max_drop_height, m.
    Returns (event EV_*, height of the centre above REST_HEIGHT before any release (m), held after).
    """
    if held:
        mul44(T_se, T_ec, A)
        for r in range(4):
            for c in range(4):
                T_sc[r, c] = A[r, c]
    was_closed = g_prev >= GRIPPER_CLOSED
    is_closed = g_now >= GRIPPER_CLOSED
    closing = (not was_closed) and is_closed and not held
    release = was_closed and (not is_closed) and held
    capture = False
    if closing:  # GraspTolerance: every error within its bound
        pos, cen, tilt, align = grasp_errors_lane(T_se, T_sc)
        capture = (
            pos <= grasp_tol[0] and cen <= grasp_tol[1] and tilt <= grasp_tol[2] and align <= grasp_tol[3]
        )
    height = T_sc[2, 3] - REST_HEIGHT
    if release:
        rest_pose(T_sc)
    if capture:
        trans_inv_lane(T_se, A)
        mul44(A, T_sc, T_ec)
    now_held = (held or capture) and not release
    if capture:
        return EV_CAPTURED, height, now_held
    if closing:
        return EV_CLOSED_ON_NOTHING, height, now_held
    if release:
        return (EV_DROPPED if height > max_drop else EV_RELEASED), height, now_held
    return EV_NONE, height, now_held


# --- the reference trajectory (youbot_env.core.trajectory), one row ---------------------------------

N_SEGMENTS = 8
"""Segments of a pick-and-place reference (nine waypoints)."""
HOLD_SEGMENTS: tuple[int, ...] = (2, 6)
"""0-based segments that hold their pose while the gripper closes / opens."""


@_jit
def time_scaling_lane(u, quintic):  # pragma: no cover - numba
    """s(u) for u in [0, 1]: 10 u^3 - 15 u^4 + 6 u^5 (quintic) or 3 u^2 - 2 u^3, numpy's operations."""
    u = min(max(u, 0.0), 1.0)
    if quintic:
        return u**3.0 * (10.0 + u * (-15.0 + 6.0 * u))
    return u * u * (3.0 - 2.0 * u)


@_jit
def copy44(A, out):  # pragma: no cover - numba
    """Out (4, 4) = A, entry by entry (an array assignment compiles numba's shape-error path)."""
    for i in range(4):
        for j in range(4):
            out[i, j] = A[i, j]


@_jit
def reference_pose_lane(W, twists, ends, cartesian, quintic, t, out, E, tw):  # pragma: no cover - numba
    """Out (4, 4) = T_se at row t of a reference planned by ``trajectory.plan_references``.

    Row 0 is W[0]; row t of segment i (rows ends[i-1] + 1 .. ends[i], ends[-1] = 0) is, with
    n = ends[i] - ends[i-1], j = t - ends[i-1] and s = time scaling of j / n:
    W[i + 1] for j = n or a hold segment; screw: W[i] @ exp6(s V_i); Cartesian: rotation
    R_i @ exp3(s omega_i), position p_i + s (p_(i+1) - p_i). Rows past ends[7] hold the last one.
    W (9, 4, 4), twists (8, 6) (Cartesian: rotation vectors in [:3]) and ends (8,) int64: one
    ``ReferencePlan`` lane; cartesian, quintic: 1 or 0; E (4, 4), tw (6,) scratch.
    """
    r = min(max(t, 0), ends[N_SEGMENTS - 1])
    seg = 0
    for k in range(N_SEGMENTS):
        if ends[k] < r:
            seg += 1
    seg = min(seg, N_SEGMENTS - 1)
    start = ends[seg - 1] if seg > 0 else 0
    n = ends[seg] - start
    j = r - start
    if r == 0:
        copy44(W[0], out)
        return
    if j >= n or seg == HOLD_SEGMENTS[0] or seg == HOLD_SEGMENTS[1]:
        copy44(W[seg + 1], out)
        return
    s = time_scaling_lane(np.float64(j) / np.float64(n), quintic)
    for c in range(6):
        tw[c] = 0.0 if cartesian and c >= 3 else s * twists[seg, c]
    exp6_lane(tw, E)
    mul44(W[seg], E, out)  # Cartesian: E has no translation, so out[:3, :3] = R_i exp3(s omega_i)
    if cartesian:
        for i in range(3):
            out[i, 3] = W[seg, i, 3] + s * (W[seg + 1, i, 3] - W[seg, i, 3])
            out[3, i] = 0.0
        out[3, 3] = 1.0


# --- drivers ----------------------------------------------------------------------------------------


@_jit
def reference_rows_all(W, twists, ends, cartesian, quintic, out):  # pragma: no cover - numba
    """Out (N, 4, 4) = rows 0 .. N - 1 of one reference (``reference_pose_lane``'s arguments)."""
    E, tw = np.empty((4, 4)), np.empty(6)
    for t in range(out.shape[0]):
        reference_pose_lane(W, twists, ends, cartesian, quintic, t, out[t], E, tw)


@_jit
def screw_twists_all(W, out):  # pragma: no cover - numba
    """Out (N, k - 1, 6) = log6(W_i^-1 W_(i+1)) for each of the N chains of k poses W (N, k, 4, 4)."""
    A, B = np.empty((4, 4)), np.empty((4, 4))
    for c in range(W.shape[0]):
        for i in range(W.shape[1] - 1):
            trans_inv_lane(W[c, i], A)
            mul44(A, W[c, i + 1], B)
            log6_lane(B, out[c, i])


@_jit
def time_scaling_all(u, quintic, out):  # pragma: no cover - numba
    """Out (N,) = ``time_scaling_lane`` of u (N,) (quintic: 1 quintic, 0 cubic)."""
    for i in range(u.shape[0]):
        out[i] = time_scaling_lane(u[i], quintic)


@_jit
def cube_step_all(
    T_se, T_sc, T_ec, held, g_prev, g_now, grasp_tol, max_drop, event, height
):  # pragma: no cover
    """``cube_step`` of every lane: T_sc, T_ec, held in place; event (N,) int8, height (N,) m out."""
    A = np.empty((4, 4))
    for i in range(T_se.shape[0]):
        e, h, now = cube_step(T_se[i], T_sc[i], T_ec[i], held[i], g_prev[i], g_now[i], grasp_tol, max_drop, A)
        event[i], height[i], held[i] = e, h, now


@_jit
def cube_track(
    T_se, gripper, T_sc, T_ec, held, grasp_tol, max_drop, poses, grasped, event, height
):  # pragma: no cover
    """One cube through the N rows of a rollout (``cube.track_cube``; the gripper open before row 0).

    T_sc, T_ec, held: the start (T_sc, T_ec end as the final state); out per row: poses (N, 4, 4),
    grasped (N,) bool, event (N,) int8, height (N,) m.
    """
    A = np.empty((4, 4))
    prev = 0.0
    for r in range(T_se.shape[0]):
        e, h, held = cube_step(T_se[r], T_sc, T_ec, held, prev, gripper[r], grasp_tol, max_drop, A)
        copy44(T_sc, poses[r])
        grasped[r], event[r], height[r], prev = held, e, h, gripper[r]


@_jit
def cube_errors_all(T_se, T_sc, goal, grasp, place, yaw, rest):  # pragma: no cover - numba
    """Per lane: grasp (N, 4) ``grasp_errors_lane``, place (N, 2), yaw (N,) ``rest_yaw``, rest (N, 4, 4)."""
    for i in range(T_sc.shape[0]):
        grasp[i, 0], grasp[i, 1], grasp[i, 2], grasp[i, 3] = grasp_errors_lane(T_se[i], T_sc[i])
        place[i, 0], place[i, 1] = place_errors_lane(T_sc[i], goal[i])
        yaw[i] = rest_yaw(T_sc[i])
        floor_frame(T_sc[i, 0, 3], T_sc[i, 1, 3], yaw[i], rest[i])


@_jit
def floor_frames_all(xyt, out):  # pragma: no cover - numba
    """Out (N, 4, 4) = ``floor_frame`` of each row (x m, y m, yaw rad) of xyt (N, 3)."""
    for i in range(xyt.shape[0]):
        floor_frame(xyt[i, 0], xyt[i, 1], xyt[i, 2], out[i])


# ``*_all`` runs every lane; ``pi_step_span`` lanes i0 <= i < i1 (``run_chunks``). Python-facing
# drivers take few arguments: the dispatcher's cost grows with each one.


@_jit
def hat3_all(w, out):  # pragma: no cover - numba
    """Out (N, 3, 3) = [w] of 3-vectors w (N, 3)."""
    for i in range(w.shape[0]):
        x, y, z = w[i, 0], w[i, 1], w[i, 2]
        out[i, 0, 0], out[i, 0, 1], out[i, 0, 2] = 0.0, -z, y
        out[i, 1, 0], out[i, 1, 1], out[i, 1, 2] = z, 0.0, -x
        out[i, 2, 0], out[i, 2, 1], out[i, 2, 2] = -y, x, 0.0


@_jit
def trans_inv_all(T, out):  # pragma: no cover - numba
    for i in range(T.shape[0]):
        trans_inv_lane(T[i], out[i])


@_jit
def adjoint_all(T, out):  # pragma: no cover - numba
    for i in range(T.shape[0]):
        adjoint_lane(T[i], out[i])


@_jit
def exp6_all(V, out):  # pragma: no cover - numba
    for i in range(V.shape[0]):
        exp6_lane(V[i], out[i])


@_jit
def log3_all(R, out):  # pragma: no cover - numba
    for i in range(R.shape[0]):
        out[i, 0], out[i, 1], out[i, 2] = log3_lane(R[i])


@_jit
def log6_all(T, out):  # pragma: no cover - numba
    for i in range(T.shape[0]):
        log6_lane(T[i], out[i])


@_jit
def chassis_twist_all(u, geo, out):  # pragma: no cover - numba
    for i in range(u.shape[0]):
        out[i, 0], out[i, 1], out[i, 2] = _planar_twist(geo, u[i, 0], u[i, 1], u[i, 2], u[i, 3])


@_jit
def odometry_all(chassis, inc, geo, out):  # pragma: no cover - numba
    for i in range(chassis.shape[0]):
        odometry_lane(chassis[i], inc[i], geo, out[i])


@_jit
def next_state_all(q, u, speed_dt, geo, out):  # pragma: no cover - numba
    """speed_dt: (10,) the speed limit per control (9) then dt."""
    dt = speed_dt[9]
    for i in range(q.shape[0]):
        next_state_lane(q[i], u[i], dt, speed_dt, geo, out[i])


@_jit
def base_pose_all(q, geo, out):  # pragma: no cover - numba
    for i in range(q.shape[0]):
        base_pose_lane(q[i], geo, out[i])


@_jit
def arm_pose_all(th, geo, out):  # pragma: no cover - numba
    pts = np.empty((3, 3))
    for i in range(th.shape[0]):
        arm_fk_lane(th[i], geo, out[i], pts)


@_jit
def ee_pose_all(q, geo, out):  # pragma: no cover - numba
    """Out (N, 4, 4) = T_se = T_sb T_b0 T_0e of configurations q (N, >= 8)."""
    ws, T0e, pts = feedback_work(), np.empty((4, 4)), np.empty((3, 3))
    for i in range(q.shape[0]):
        arm_fk_lane(q[i, 3:8], geo, T0e, pts)
        ee_from_arm(q[i], geo, T0e, out[i], ws[0].A[:], ws[0].B[:])


@_jit
def arm_jacobian_all(th, geo, out):  # pragma: no cover - numba
    T0e, pts = np.empty((4, 4)), np.empty((3, 3))
    for i in range(th.shape[0]):
        arm_fk_lane(th[i], geo, T0e, pts)
        arm_jacobian_lane(th[i], T0e, pts, geo, out[i], 0)


@_jit
def base_jacobian_all(th, geo, out):  # pragma: no cover - numba
    ws, T0e, pts = feedback_work(), np.empty((4, 4)), np.empty((3, 3))
    for i in range(th.shape[0]):
        arm_fk_lane(th[i], geo, T0e, pts)
        base_jacobian_lane(T0e, geo, out[i], ws[0].A[:], ws[0].B[:], ws[0].Ad[:])


@_jit
def jacobian_all(q, geo, out):  # pragma: no cover - numba
    """Out (N, 6, 9) = J_e = [J_base | J_arm] at configurations q (N, >= 8)."""
    ws, T0e, pts = feedback_work(), np.empty((4, 4)), np.empty((3, 3))
    for i in range(q.shape[0]):
        arm_fk_lane(q[i, 3:8], geo, T0e, pts)
        base_jacobian_lane(T0e, geo, out[i], ws[0].A[:], ws[0].B[:], ws[0].Ad[:])
        arm_jacobian_lane(q[i, 3:8], T0e, pts, geo, out[i], 4)


@_jit
def arm_points_all(q, geo, out):  # pragma: no cover - numba
    """Out (N, 5, 3) = the arm base {0}, the J2, J3, J4 axes and {e}'s origin, in {s}."""
    ws, T0e, pts = feedback_work(), np.empty((4, 4)), np.empty((3, 3))
    _load44(geo, GEO.T_b0, ws[0].C[:])
    for i in range(q.shape[0]):
        A, B, T_b0 = ws[0].A[:], ws[0].B[:], ws[0].C[:]
        arm_fk_lane(q[i, 3:8], geo, T0e, pts)
        base_pose_lane(q[i], geo, A)
        mul44(A, T_b0, B)  # T_s0
        for m in range(5):
            if m == 0:
                lx, ly, lz = 0.0, 0.0, 0.0
            elif m < 4:
                lx, ly, lz = pts[m - 1, 0], pts[m - 1, 1], pts[m - 1, 2]
            else:
                lx, ly, lz = T0e[0, 3], T0e[1, 3], T0e[2, 3]
            for r in range(3):
                out[i, m, r] = B[r, 0] * lx + B[r, 1] * ly + B[r, 2] * lz + B[r, 3]


@_jit
def feedback_control_all(X, Xd, Xdn, Kp, Ki, integral, dt, ilim, out):  # pragma: no cover - numba
    """out: (4, N, 6) V, X_err, updated integral, V_d."""
    ws = feedback_work()
    for i in range(X.shape[0]):
        V, X_err, int_out, V_d = out[0, i], out[1, i], out[2, i], out[3, i]
        feedback_control_lane(
            X[i], Xd[i], Xdn[i], Kp, Ki, integral[i], dt, ilim, V, X_err, int_out, V_d, ws[0]
        )


@_jit
def pinv_all(J, rcond, out):  # pragma: no cover - numba
    """Pseudo-inverses of (N, m, n) matrices, m <= n, into out (N, n, m) (``_pinv_body``)."""
    m, n = J.shape[1], J.shape[2]
    A, QGW, norms = np.empty((m, n)), np.empty((3, m, m)), np.empty(m)
    for i in range(J.shape[0]):
        _pinv_body(J[i], rcond, out[i], A, QGW, norms, m, n)


@_jit
def twist_to_speeds_all(q, V, J, settings, speeds, blocked):  # pragma: no cover - numba
    """Returns the largest number of passes over the lanes (the batched loop's count)."""
    ws = solve_work()
    most = 1
    for i in range(q.shape[0]):
        most = max(most, twist_to_speeds_lane(q[i], V[i], J[i], settings, speeds[i], blocked[i], ws[0]))
    return most


@_jit
def pi_step_span(q, integral, Xd, Xdn, Kp, Ki, settings, geo, out, blocked, i0, i1):  # pragma: no cover
    """``pi_lane`` (every stage) of lanes i0 <= i < i1; returns the most passes.

    out: (PI_OUT.size * N,), field f the (N, width) block at PI_OUT.f * N; blocked (N, 5) in and out.
    """
    n = q.shape[0]
    buf = _gains_in(pi_work(), Kp, Ki)
    most = 1
    for i in range(i0, i1):
        w = buf[0]
        for c in range(12):
            w.q[c] = q[i, c]
        for c in range(6):
            w.integral[c] = integral[i, c]
        for k in range(16):
            w.X_d[k // 4, k % 4] = Xd[i, k // 4, k % 4]
            w.X_d_next[k // 4, k % 4] = Xdn[i, k // 4, k % 4]
        for j in range(5):
            w.blocked[j] = blocked[i, j]
        most = max(most, pi_lane(settings, geo, PI_FK, PI_SOLVE, w))
        for c in range(9):
            out[PI_OUT.speeds * n + 9 * i + c] = w.speeds[c]
        for c in range(6):
            out[PI_OUT.X_err * n + 6 * i + c] = w.X_err[c]
            out[PI_OUT.integral * n + 6 * i + c] = w.integral_next[c]
            out[PI_OUT.V * n + 6 * i + c] = w.V[c]
            out[PI_OUT.V_d * n + 6 * i + c] = w.V_d[c]
        for j in range(5):
            blocked[i, j] = w.blocked[j]
    return most


@_jit
def pi_rollout(config0, poses, Kp, Ki, settings, geo, configs, X_err, blocked):  # pragma: no cover - numba
    """``control.pi_rollout``: N - 1 ``pi_lane`` steps along poses (N, 4, 4), each then NextState.

    Out: configs (N, 12) from config0, X_err (N - 1, 6), blocked (N - 1, 5) bool per step (the
    seed method starts each step from the last one's). Returns the most passes.
    """
    buf = _gains_in(pi_work(), Kp, Ki)
    seed = int(settings[SET.method]) == METHOD_SEED
    dt, speed = settings[SET.dt], settings[SET.speed : SET.speed + 9]
    for c in range(12):
        configs[0, c] = config0[c]
    most = 1
    for i in range(poses.shape[0] - 1):
        w = buf[0]
        for c in range(12):
            w.q[c] = configs[i, c]
        for k in range(16):
            w.X_d[k // 4, k % 4] = poses[i, k // 4, k % 4]
            w.X_d_next[k // 4, k % 4] = poses[i + 1, k // 4, k % 4]
        if not seed:
            for j in range(5):
                w.blocked[j] = False
        most = max(most, pi_lane(settings, geo, PI_FK, PI_SOLVE, w))
        for c in range(6):
            X_err[i, c] = w.X_err[c]
            w.integral[c] = w.integral_next[c]
        for j in range(5):
            blocked[i, j] = w.blocked[j]
        next_state_lane(configs[i], w.speeds[:], dt, speed, geo, configs[i + 1])
    return most


# --- Python-side plumbing shared by the public wrappers -------------------------------------------

PARALLEL_MIN_LANES: int = 256
"""Batches at least this large are split over N_THREADS threads (``run_chunks``).

A hand-off costs more than it saves on smaller batches (``benchmarks/bench_kernels.py``); the
cheap kernels (next_state, ee_pose, log6, ...) stay serial.
"""

_pool: ThreadPoolExecutor | None = None
_pool_pid = -1


def n_chunks(n: int) -> int:
    """How many chunks ``run_chunks`` splits n lanes into: N_THREADS from PARALLEL_MIN_LANES, else 1."""
    return N_THREADS if n >= PARALLEL_MIN_LANES and N_THREADS > 1 else 1


def run_chunks(
    kernel: Callable[..., Any], n: int, *args: Any, extra: Sequence[tuple[Any, ...]] = ()
) -> list[Any]:
    """``kernel(*args, *extra[c], i0, i1)`` for contiguous chunks c of the lanes 0 .. n - 1.

    The ``n_chunks(n)`` chunks run on one shared thread pool (this thread takes chunk 0); the
    kernel must release the GIL (``nogil=True``) for them to overlap.

    Args:
        kernel: a compiled span kernel taking its lane range [i0, i1) last.
        n: number of lanes.
        *args: the kernel's leading arguments, shared by all chunks.
        extra: per-chunk arguments (``n_chunks(n)`` tuples, e.g. each worker's scratch), or ().

    Returns:
        The kernel's return value of each chunk, in chunk order.
    """
    chunks = n_chunks(n)
    per = list(extra) if extra else [()] * chunks
    if len(per) != chunks:
        raise ValueError(f"extra must hold n_chunks(n) = {chunks} tuples, got {len(per)}")
    if chunks == 1:
        return [kernel(*args, *per[0], 0, n)]
    cuts = [n * c // chunks for c in range(chunks + 1)]
    pool = _thread_pool(chunks - 1)
    futures = [pool.submit(kernel, *args, *per[c], cuts[c], cuts[c + 1]) for c in range(1, chunks)]
    return [kernel(*args, *per[0], cuts[0], cuts[1]), *(f.result() for f in futures)]


def _thread_pool(workers: int) -> ThreadPoolExecutor:
    """The process's pool of ``workers`` threads (re-created in a forked child, which has none)."""
    global _pool, _pool_pid
    if _pool is None or _pool_pid != os.getpid():
        from concurrent.futures import ThreadPoolExecutor

        _pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="youbot-kernels")
        _pool_pid = os.getpid()
    return _pool


_F64 = np.dtype(np.float64)


def lanes(x: object, inner: tuple[int, ...], name: str) -> tuple[np.ndarray, tuple[int, ...]]:
    """``x`` as a C-contiguous, writable float64 ``(N, *inner)`` array, plus its batch shape.

    Raises:
        ValueError: the trailing dimensions are not ``inner``.
    """
    a = x if type(x) is np.ndarray and x.dtype is _F64 else np.asarray(x, dtype=np.float64)
    shape = a.shape
    if shape == inner:  # one lane, the common case of the single env
        flags = a.flags
        return (a if flags.c_contiguous and flags.writeable else np.array(a))[None], ()
    nb = len(shape) - len(inner)
    if nb < 0 or shape[nb:] != inner:
        dims = ", ".join(str(d) for d in inner)
        raise ValueError(f"{name} must have shape (..., {dims}), got {shape}")
    batch = shape[:nb]
    if nb == 0:
        a = a[None]
    elif nb > 1:
        a = a.reshape((-1, *inner))
    flags = a.flags
    if not (flags.c_contiguous and flags.writeable):
        a = np.array(a, order="C")
    return a, batch


def config_lanes(x: object, min_len: int, name: str) -> tuple[np.ndarray, tuple[int, ...]]:
    """Like ``lanes`` for a configuration whose last dimension has at least ``min_len`` entries."""
    a = x if type(x) is np.ndarray and x.dtype is _F64 else np.asarray(x, dtype=np.float64)
    if a.ndim < 1 or a.shape[-1] < min_len:
        raise ValueError(f"{name} must have shape (..., >={min_len}), got {a.shape}")
    return lanes(a, a.shape[-1:], name)


def broadcast_lanes(*items: tuple[np.ndarray, tuple[int, ...]]) -> tuple[list[np.ndarray], tuple[int, ...]]:
    """Broadcast ``lanes`` results against each other's batch shapes; copies only when needed."""
    first = items[0][1]
    for _, b in items:
        if b != first:
            break
    else:
        return [a for a, _ in items], first
    return _broadcast(items)


def broadcast_pair(
    x: tuple[np.ndarray, tuple[int, ...]], y: tuple[np.ndarray, tuple[int, ...]]
) -> tuple[np.ndarray, np.ndarray, tuple[int, ...]]:
    """``broadcast_lanes`` for two inputs, with less overhead in the common equal-shape case."""
    if x[1] == y[1]:
        return x[0], y[0], x[1]
    (a, b), batch = _broadcast((x, y))
    return a, b, batch


def _broadcast(
    items: tuple[tuple[np.ndarray, tuple[int, ...]], ...],
) -> tuple[list[np.ndarray], tuple[int, ...]]:
    batch = np.broadcast_shapes(*(b for _, b in items))
    out = []
    for a, b in items:
        if b != batch:
            inner = a.shape[1:]
            a = np.ascontiguousarray(np.broadcast_to(a.reshape(b + inner), batch + inner)).reshape(
                (-1, *inner)
            )
        out.append(a)
    return out, batch


def speed_vector(speed_limit: object) -> np.ndarray:
    """A scalar or (9,) speed limit as a new (9,) float64 array (inf allowed)."""
    if isinstance(speed_limit, (int, float)):
        return np.full(9, float(speed_limit))
    return np.array(np.broadcast_to(np.asarray(speed_limit, dtype=np.float64), (9,)))


@lru_cache(maxsize=64)
def _speed_dt_scalar(speed_limit: float, dt: float) -> np.ndarray:
    return np.append(speed_vector(speed_limit), dt)


def speed_dt(speed_limit: object, dt: float) -> np.ndarray:
    """(10,) speed limit per control then dt, for ``next_state_*`` (cached for scalar limits)."""
    if isinstance(speed_limit, (int, float)):
        return _speed_dt_scalar(float(speed_limit), float(dt))
    return np.append(speed_vector(speed_limit), float(dt))


def shaped(out: np.ndarray, batch: tuple[int, ...]) -> np.ndarray:
    """An ``(N, ...)`` result in the caller's batch shape (a view)."""
    if len(batch) == 1:
        return out
    if not batch:
        return out[0]
    return out.reshape(batch + out.shape[1:])
