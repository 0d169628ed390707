"""Fused numba kernels of the batched engine and the batched PI policy.

The kinematics, SE(3) and control math are those of :mod:`youbot_env.core._kernels` (the one
implementation); this module strings their lane functions together so that a whole engine step,
or a whole PI prediction, is one compiled pass over the lanes with no Python in between:

- ``step_span``: actions -> commanded speeds -> lag and noise (:mod:`youbot_env.sim.perturb`'s
  models) -> NextState with joint stops -> true chassis -> cube (follow, capture, release, the
  model of ``cube.step_cube``) -> X_err and integral (as ``feedback_control_lane``) -> success,
  failure, reward -> observation, for lanes ``i0 <= n < i1``; ``twist_span`` first solves a
  ``"twist"`` action for speeds (``twist_to_speeds``).
- ``observe_span``: the observation of given lanes (at reset: after measuring X_err from a zero
  integral; otherwise of the stored state, which changes nothing).
- ``pi_span``: observation -> X, X_d, X_d,next -> ``feedback_control_lane`` -> J_e ->
  ``twist_to_speeds_lane`` -> normalised action: the floating-point operations of
  ``control.feedback_control`` followed by ``control.twist_to_speeds``.
- ``rows_prep``, ``rows_exp_span``, ``rows_store``: reference rows from a lane's plan, around the
  two numpy operations (``trajectory._polynomial`` and the 4 x 4 products) that the engine keeps
  numpy's so that every row is ``reference_trajectory``'s bit for bit.
- small drivers (``hash_normal_all``, ``actuate_all``, ``ground_all``, ``dense_terms_all``,
  ``previous_integral_all``) through which :mod:`youbot_env.sim.perturb`, :mod:`youbot_env.sim.rewards`
  and the PI policy run the very lane functions the step kernel inlines.

The span kernels are compiled without numba's runtime (``_span``), take their scratch from the
caller and release the GIL; :func:`run` splits a large batch into contiguous chunks over
``_kernels.N_THREADS`` threads (NUMBA_NUM_THREADS), one scratch set per thread. Every lane is
computed by the same lane function on its own data, so results depend neither on N nor on the
split.

State layout. The engine keeps each lane's float state in one row of an ``(N, F_SIZE)`` array
(``F_*`` offsets: configurations, speeds, integral, cube frames, ...), its integers in an
``(N, I_SIZE)`` int64 array (``I_*``: step counters, reference segment ends, flags), its noise key
in an ``(N,)`` uint64 array and a window of reference rows in an ``(N, W, 12)`` array (rows
``base .. base + W - 1`` of its reference, each the top three rows of the pose, row-major). The
settings shared by all lanes are one float vector (``C_*`` offsets). Row ``r`` of a reference is
in segment ``s`` = the number of segment ends (cumulative step counts) below ``r``; its gripper
flag is ``trajectory.SEGMENT_GRIPPER[s]``.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np
from numba import njit

from youbot_env.core import _kernels as K
from youbot_env.core._kernels import (
    G_SIZE,
    S_DT,
    S_ILIMIT,
    S_LOWER,
    S_METHOD,
    S_PASSES,
    S_RCOND,
    S_SIZE,
    S_SPEED,
    S_UPPER,
    _ee_from_arm,
    _mul44,
    arm_fk_lane,
    exp6_lane,
    feedback_control_lane,
    jacobian_lane,
    log6_lane,
    next_state_lane,
    odometry_lane,
    trans_inv_lane,
    twist_to_speeds_lane,
)
from youbot_env.core.params import CUBE_SIDE
from youbot_env.core.trajectory import HOLD_SEGMENTS, SEGMENT_GRIPPER

_jit = njit(cache=True, fastmath=False, error_model="numpy", nogil=True)
_ijit = njit(cache=True, fastmath=False, error_model="numpy", nogil=True, inline="always")
_span = njit(cache=True, fastmath=False, error_model="numpy", nogil=True, _nrt=False)
"""For the span kernels: no numba runtime, so no reference counting of array views.

With the runtime, every view passed through the lane helpers' branches and loops keeps an
atomic incref/decref pair (about 60 % of a step). Without it a kernel cannot allocate: its
scratch comes from the caller (``run``), one float, int and bool buffer per thread.
"""

# --- shared settings vector (one per engine) --------------------------------------------------
C_GEO = 0  # (G_SIZE,) packed geometry (_kernels.pack_geometry)
C_SET = C_GEO + G_SIZE  # (S_SIZE,) packed twist_to_speeds / PI settings, integral limit included
C_KP = C_SET + S_SIZE  # (36,) Kp, row-major
C_KI = C_KP + 36  # (36,) Ki, row-major
C_TWIST = C_KI + 36  # (6,) twist-mode scale of a normalised action, rad/s x 3, m/s x 3
C_H0 = C_TWIST + 6  # (12,) H(0) (4, 3), row-major: planar twist -> wheel speeds
C_INV_LW = C_H0 + 12  # 1 / (l + w), 1/m
C_SPEED_NOISE = C_INV_LW + 1  # std of the multiplicative speed noise
C_CHASSIS_NOISE = C_SPEED_NOISE + 1  # std of the chassis twist noise, m/s
C_EXACT = C_CHASSIS_NOISE + 1  # 1: odometry is exact (believed == true configuration)
C_NOISE = C_EXACT + 1  # 1: per-step noise is drawn
C_TWIST_MODE = C_NOISE + 1  # 1: actions are twists, 0: speeds
C_DENSE = C_TWIST_MODE + 1  # 1: dense reward, 0: sparse
C_WEIGHTS = C_DENSE + 1  # (6,) reward weights, rewards.TERM_NAMES order
C_GRASP = C_WEIGHTS + 6  # (4,) GraspTolerance: position, centering, approach_angle, alignment
C_PLACE = C_GRASP + 4  # (3,) PlaceTolerance: position, yaw, max_drop_height
C_CONTACT_TOL = C_PLACE + 3  # engine.JOINT_CONTACT_TOL, rad
C_SIZE = C_CONTACT_TOL + 1

# --- one lane's float state, a row of (N, F_SIZE) ----------------------------------------------
F_Q_TRUE = 0  # (12,) true configuration
F_Q_BEL = 12  # (12,) believed configuration (odometry chassis)
F_U = 24  # (9,) actual speeds of the last step, rad/s
F_INTEGRAL = 33  # (6,) PI integral of the last observation
F_X_ERR = 39  # (6,) X_err of the last observation
F_T_SC = 45  # (16,) cube frame in {s}, row-major
F_T_EC = 61  # (16,) cube frame in {e} while grasped
F_T_SG = 77  # (16,) goal frame in {s}
F_GOAL = 93  # (3,) goal (x, y, theta)
F_DROP = 96  # height of the latest release above rest, m (NaN before any)
F_SLIP = 97  # (4,) wheel slip fractions
F_BETA = 101  # exp(-dt / tau) of the actuator lag
F_SIZE = 102

# --- one lane's integer state, a row of (N, I_SIZE) int64 --------------------------------------
I_STEPS = 0  # steps taken in the episode
I_LEN = 1  # reference rows L
I_MAX = 2  # step limit of the episode
I_BASE = 3  # reference row held in window row 0
I_GRASPED = 4  # 1: the cube is held
I_RELEASED = 5  # 1: the cube was let go properly since its last capture
I_CONTACTS = 6  # joint-limit contacts so far
I_EVENT = 7  # cube.CubeEvent of the last step
I_ENDS = 8  # (8,) last row of each segment (cumulative step counts)
I_SIZE = 16

# --- outputs of step_span ----------------------------------------------------------------------
T_REWARD = 0  # terms (7, N): the reward, then the six dense terms (rewards.TERM_NAMES order)
B_TERMINATED, B_TRUNCATED, B_SUCCESS, B_FAILURE, B_GRASPED, B_REFILL = range(6)  # flags (6, N)
B_SIZE = 6

# --- the observation layout (engine.OBS_FIELDS; tests/test_engine.py holds them equal) ----------
O_COS = 0
O_SIN = 1
O_XY = 2
O_ARM = 4
O_GRIP = 9
O_GRIP_NEXT = 10
O_X = 11  # X rotation (9) then position (3)
O_X_D = 23
O_X_D_NEXT = 35
O_X_ERR = 47
O_INTEGRAL = 53
O_CUBE = 59  # cube p (3), x axis (3), y axis (3); then the goal's from O_CUBE + 9
O_PROGRESS = 77
O_SEGMENT = 78
OBS_SIZE = 86

# --- batched PI policy settings vector ----------------------------------------------------------
P_SET = 0  # (S_SIZE,) packed settings (speed limit, joint limits, method, rcond, dt, ilim, solver)
P_KP = S_SIZE
P_KI = P_KP + 36
P_GEO = P_KI + 36
P_SCALE = P_GEO + G_SIZE  # (9,) action scale (twist mode: the first 6 entries)
P_TWIST = P_SCALE + 9  # 1: the policy outputs twists
P_SIZE = P_TWIST + 1

WINDOW_ROW = 12
"""Floats per reference row in the window: the top three rows of the pose, row-major."""

REST_HEIGHT = CUBE_SIDE / 2.0
_CLOSED = 0.5  # cube.GRIPPER_CLOSED
_EV_NONE, _EV_CAPTURED, _EV_CLOSED_ON_NOTHING, _EV_RELEASED, _EV_DROPPED = 0, 1, 2, 3, 4  # cube.CubeEvent
_QUARTER = np.pi / 2.0
_TWO_PI = 2.0 * np.pi
_SEG_GRIPPER = tuple(float(g) for g in SEGMENT_GRIPPER)
_N_SEG = len(SEGMENT_GRIPPER)
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
_TO_UNIT = 2.0**-53
N_NOISE = 12  # perturb.N_NOISE: 9 speed factors, then 3 chassis twist components
_ULP_STEPS = 8  # agents.feedforward_pi: most one-ulp corrections of the recovered integral
_TTS_SCRATCH = K._TTS_SCRATCH
_SPEEDS_SCRATCH = 54 + 54 + 6 + 5 + 54 + 16 * 3 + 9 + 36 + _TTS_SCRATCH
"""``_speeds_at`` scratch: J, Jf (6, 9), Vr, fixed, P (9, 6), T0e, A, B (4, 4), pts, Ad, tts."""


# --- per-step noise and actuators (perturb.py's models) -----------------------------------------


@_ijit
def _splitmix64(x):  # pragma: no cover - numba
    z = x + _GOLDEN
    z = (z ^ (z >> np.uint64(30))) * _MIX1
    z = (z ^ (z >> np.uint64(27))) * _MIX2
    return z ^ (z >> np.uint64(31))


@_ijit
def hash_uniform_lane(key, step, n, out):  # pragma: no cover - numba
    """Out[:n] = uniforms in (0, 1) of (key, step, component c): splitmix64, 53 bits each."""
    hi = np.uint64(step) << np.uint64(16)
    for c in range(n):
        h = _splitmix64(key ^ _splitmix64(hi | np.uint64(c)))
        out[c] = (np.float64(h >> np.uint64(11)) + 0.5) * _TO_UNIT


@_ijit
def hash_normal_lane(key, step, n, u, out):  # pragma: no cover - numba
    """Out[:n] = standard normals by Box-Muller on 2 ceil(n / 2) hash uniforms (u is scratch)."""
    m = (n + 1) // 2
    hash_uniform_lane(key, step, 2 * m, u)
    for c in range(m):
        r = np.sqrt(-2.0 * np.log(u[c]))
        t = _TWO_PI * u[m + c]
        out[c] = r * np.cos(t)
        if m + c < n:
            out[m + c] = r * np.sin(t)


@_ijit
def actuate_lane(u_prev, u_cmd, beta, speed_noise, normals, noisy, out):  # pragma: no cover - numba
    """Out (9,) = the lagged command u_cmd + beta (u_prev - u_cmd), times 1 + noise if ``noisy``."""
    for c in range(9):
        v = u_cmd[c] + beta * (u_prev[c] - u_cmd[c])
        if noisy:
            v = v * (1.0 + speed_noise * normals[c])
        out[c] = v


@_ijit
def ground_lane(wheels, slip, dt, chassis_noise, normals, noisy, H0, inv_lw, out):  # pragma: no cover
    """Out (4,) = wheel increments the floor sees: u (1 - s) dt, plus H(0) n dt if ``noisy``."""
    n0 = n1 = n2 = 0.0
    if noisy:
        n0 = normals[9] * (chassis_noise * inv_lw)
        n1 = normals[10] * (chassis_noise * 1.0)
        n2 = normals[11] * (chassis_noise * 1.0)
    for w in range(4):
        v = wheels[w] * (1.0 - slip[w]) * dt
        if noisy:
            v = v + (n0 * H0[3 * w] + n1 * H0[3 * w + 1] + n2 * H0[3 * w + 2]) * dt
        out[w] = v


# --- the cube (cube.py's model, per lane) -------------------------------------------------------


@_ijit
def _rest_yaw(T):  # pragma: no cover - numba
    """cube.rest_yaw of a (4, 4) frame: heading of the axis after the most vertical one."""
    up = 0
    best = abs(T[2, 0])
    if abs(T[2, 1]) > best:
        up = 1
        best = abs(T[2, 1])
    if abs(T[2, 2]) > best:
        up = 2
    ref = (up + 1) % 3
    return np.arctan2(T[1, ref], T[0, ref])


@_ijit
def _wrap(angle, period):  # pragma: no cover - numba
    """Angle mapped into [-period / 2, period / 2) (cube._wrap)."""
    return (angle + period / 2.0) % period - period / 2.0


@_ijit
def _grasp_within(T_se, T_sc, cfg):  # pragma: no cover - numba
    """cube.grasp_errors(T_se, T_sc).within(GraspTolerance) for one pose pair."""
    dx = T_sc[0, 3] - T_se[0, 3]
    dy = T_sc[1, 3] - T_se[1, 3]
    dz = T_sc[2, 3] - T_se[2, 3]
    p0 = T_se[0, 0] * dx + T_se[1, 0] * dy + T_se[2, 0] * dz
    p1 = T_se[0, 1] * dx + T_se[1, 1] * dy + T_se[2, 1] * dz
    p2 = T_se[0, 2] * dx + T_se[1, 2] * dy + T_se[2, 2] * dz
    tilt = np.arcsin(min(max(abs(T_se[2, 1]), 0.0), 1.0))
    skew = _wrap(np.arctan2(T_se[1, 1], T_se[0, 1]) - _rest_yaw(T_sc), _QUARTER)
    return (
        np.hypot(p0, p2) <= cfg[C_GRASP]
        and abs(p1) <= cfg[C_GRASP + 1]
        and tilt <= cfg[C_GRASP + 2]
        and abs(skew) <= cfg[C_GRASP + 3]
    )


@_ijit
def _place_within(T_sc, goal, cfg):  # pragma: no cover - numba
    """cube.place_errors(T_sc, goal).within(PlaceTolerance) for one cube."""
    dx = T_sc[0, 3] - goal[0]
    dy = T_sc[1, 3] - goal[1]
    dz = T_sc[2, 3] - REST_HEIGHT
    pos = np.sqrt(dx * dx + dy * dy + dz * dz)
    yaw = abs(_wrap(_rest_yaw(T_sc) - goal[2], _QUARTER))
    return pos <= cfg[C_PLACE] and yaw <= cfg[C_PLACE + 1]


@_ijit
def _rest_pose(T):  # pragma: no cover - numba
    """Overwrite T with cube.rest_pose(T): upright on the floor below, yaw rest_yaw(T)."""
    yaw = _rest_yaw(T)
    c, s = np.cos(yaw), np.sin(yaw)
    x, y = T[0, 3], T[1, 3]
    T[0, 0], T[0, 1], T[0, 2], T[0, 3] = c, -s, 0.0, x
    T[1, 0], T[1, 1], T[1, 2], T[1, 3] = s, c, 0.0, y
    T[2, 0], T[2, 1], T[2, 2], T[2, 3] = 0.0, 0.0, 1.0, REST_HEIGHT
    T[3, 0], T[3, 1], T[3, 2], T[3, 3] = 0.0, 0.0, 0.0, 1.0


@_ijit
def _cube_step(T_se, T_sc, T_ec, st, g_prev, g_now, cfg, A):  # pragma: no cover - numba
    """cube.step_cube for one lane: follow, then capture or release; returns the CubeEvent.

    T_sc, T_ec (4, 4) are updated in place, st is the lane's int state (grasped flag), A scratch.
    """
    held = st[I_GRASPED] != 0
    if held:
        _mul44(T_se, T_ec, A)
        for r in range(4):
            for c in range(4):
                T_sc[r, c] = A[r, c]
    was_closed = g_prev >= _CLOSED
    is_closed = g_now >= _CLOSED
    closing = (not was_closed) and is_closed and not held
    release = was_closed and (not is_closed) and held
    capture = closing and _grasp_within(T_se, T_sc, cfg)
    height = T_sc[2, 3] - REST_HEIGHT
    if release:
        _rest_pose(T_sc)
    if capture:
        trans_inv_lane(T_se, A)
        _mul44(A, T_sc, T_ec)
    st[I_GRASPED] = 1 if (held or capture) and not release else 0
    if capture:
        return _EV_CAPTURED, height
    if closing:
        return _EV_CLOSED_ON_NOTHING, height
    if release:
        return (_EV_DROPPED if height > cfg[C_PLACE + 2] else _EV_RELEASED), height
    return _EV_NONE, height


# --- reward (rewards.py's terms) --------------------------------------------------------------


@_ijit
def dense_terms_lane(X_err_true, captured, success, failure, contacts, a, d, w, out):  # pragma: no cover
    """Out[0:6] = rewards.dense_terms of one lane; w: the six weights; a[:d] the clipped action."""
    x = X_err_true
    e_w = np.sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2])
    e_v = np.sqrt(x[3] * x[3] + x[4] * x[4] + x[5] * x[5])
    sq = 0.0
    for c in range(d):
        sq += a[c] * a[c]
    out[0] = 0.0 - w[0] * (e_w + e_v)
    out[1] = w[1] * (1.0 if captured else 0.0)
    out[2] = w[2] * (1.0 if success else 0.0)
    out[3] = 0.0 - w[3] * (1.0 if failure else 0.0)
    out[4] = 0.0 - w[4] * np.float64(contacts)
    out[5] = 0.0 - w[5] * (sq / d)


# --- lane state in scratch, reference rows and the observation -----------------------------------
# The span kernels copy a lane's rows of f and it into scratch arrays whose views are made once per
# span, index the big arrays (window, outputs) directly and never slice inside the lane loop: a
# view made per lane (or passed on in a branch) makes numba keep its reference count, ~10-20 ns a
# view, which costs more than the arithmetic.


@_ijit
def _load_lane(f, it, n, fs, s):  # pragma: no cover - numba
    for k in range(F_SIZE):
        fs[k] = f[n, k]
    for k in range(I_SIZE):
        s[k] = it[n, k]


@_ijit
def _store_lane(fs, s, f, it, n):  # pragma: no cover - numba
    for k in range(F_SIZE):
        f[n, k] = fs[k]
    for k in range(I_SIZE):
        it[n, k] = s[k]


@_ijit
def _segment(row, s):  # pragma: no cover - numba
    """0-based reference segment of a row: the number of segment ends below it (s: int state)."""
    seg = 0
    for k in range(_N_SEG):
        if s[I_ENDS + k] < row:
            seg += 1
    return min(seg, _N_SEG - 1)


@_ijit
def _load_row(win, n, row, s, out):  # pragma: no cover - numba
    """Out (4, 4) = the reference pose of ``row`` from lane n's window."""
    k = row - s[I_BASE]
    for i in range(3):
        for j in range(4):
            out[i, j] = win[n, k, 4 * i + j]
    out[3, 0] = 0.0
    out[3, 1] = 0.0
    out[3, 2] = 0.0
    out[3, 3] = 1.0


@_ijit
def _ee(q, th, geo, X, T0e, pts, A, B):  # pragma: no cover - numba
    """X = ee_pose(q) (4, 4), as ``ee_pose_lane`` (arm_fk_lane, then _ee_from_arm); th (5,) scratch."""
    for j in range(5):
        th[j] = q[3 + j]
    arm_fk_lane(th, geo, T0e, pts)
    _ee_from_arm(q, geo, T0e, X, A, B)


@_ijit
def _put_pose(T, obs, n, off):  # pragma: no cover - numba
    """Rotation row-major then position of T into obs[n, off:off + 12]."""
    for i in range(3):
        for j in range(3):
            obs[n, off + 3 * i + j] = T[i, j]
        obs[n, off + 9 + i] = T[i, 3]


@_ijit
def _put_seen(Tinv, T, obs, n, off):  # pragma: no cover - numba
    """Frame T seen from Tinv (= T_se^-1): position, x axis, y axis into obs[n, off:off + 9].

    The entries of ``Tinv @ T`` it needs, each summed as ``_mul44`` sums it (so the same bits).
    """
    for i in range(3):
        for j, o in ((3, 0), (0, 3), (1, 6)):
            s = 0.0
            for k in range(4):
                s += Tinv[i, k] * T[k, j]
            obs[n, off + o + i] = s


@_ijit
def _observe_lane(fs, s, T_se, X, Xd, Xdn, T_sc, T_sg, row, nrow, obs, n, A):  # pragma: no cover
    """Obs[n] (OBS_SIZE,) of the lane whose state is in fs, s (X_err and integral included)."""
    for k in range(O_SEGMENT, OBS_SIZE):
        obs[n, k] = 0.0  # every other entry is written below
    phi = fs[F_Q_BEL]
    obs[n, O_COS] = np.cos(phi)
    obs[n, O_SIN] = np.sin(phi)
    obs[n, O_XY] = fs[F_Q_BEL + 1]
    obs[n, O_XY + 1] = fs[F_Q_BEL + 2]
    for j in range(5):
        obs[n, O_ARM + j] = fs[F_Q_BEL + 3 + j]
    seg = _segment(row, s)
    obs[n, O_GRIP] = _SEG_GRIPPER[seg]
    obs[n, O_GRIP_NEXT] = _SEG_GRIPPER[_segment(nrow, s)]
    _put_pose(X, obs, n, O_X)
    _put_pose(Xd, obs, n, O_X_D)
    _put_pose(Xdn, obs, n, O_X_D_NEXT)
    for k in range(6):
        obs[n, O_X_ERR + k] = fs[F_X_ERR + k]
        obs[n, O_INTEGRAL + k] = fs[F_INTEGRAL + k]
    trans_inv_lane(T_se, A)
    _put_seen(A, T_sc, obs, n, O_CUBE)
    _put_seen(A, T_sg, obs, n, O_CUBE + 9)
    obs[n, O_PROGRESS] = min(np.float64(s[I_STEPS]) / np.float64(s[I_LEN] - 1), 1.0)
    obs[n, O_SEGMENT + seg] = 1.0


@_ijit
def _true_error(T_se, Xd, out, A, B):  # pragma: no cover - numba
    """Out (6,) = log6(T_se^-1 X_d), the error of the true end effector."""
    trans_inv_lane(T_se, A)
    _mul44(A, Xd, B)
    log6_lane(B, out)


@_ijit
def _measure(
    fs, s, win, n, row, nrow, integral, T_se, X, Xd, Xdn, xe, xt, st, exact, A, B
):  # pragma: no cover
    """X_err (into fs and xe) and the integral (in place) of the rows; xt = the true error.

    The first and the integral lines of ``feedback_control_lane``, the same operations (the
    engine needs neither V nor V_d: the policy computes those): X_err = log6(X^-1 X_d) and
    ``min(max(integral + X_err dt, -ilim), ilim)``. T_se and X (the believed pose) must be set;
    Xd, Xdn get the reference rows.
    """
    dt, ilim = st[S_DT], st[S_ILIMIT]
    _load_row(win, n, row, s, Xd)
    _load_row(win, n, nrow, s, Xdn)
    trans_inv_lane(X, A)
    _mul44(A, Xd, B)  # X^-1 X_d
    log6_lane(B, xe)
    for k in range(6):
        fs[F_X_ERR + k] = xe[k]
        integral[k] = min(max(integral[k] + xe[k] * dt, -ilim), ilim)
    if exact:
        for k in range(6):
            xt[k] = xe[k]
    else:
        _true_error(T_se, Xd, xt, A, B)


# --- the J_e solve shared by the twist mode and the PI policy ------------------------------------


@_jit
def _speeds_at(
    q, V, st, geo, speeds, blocked, J, Jf, Vr, fixed, P, T0e, A, B, pts, Ad, wt
):  # pragma: no cover
    """Speeds (9,) = control.twist_to_speeds(q, V, jacobian(q)) with the settings st.

    J, Jf (6, 9), Vr (6,), fixed (5,), P (9, 6), T0e, A, B (4, 4), pts (3, 3), Ad (6, 6) and wt
    (_kernels._TTS_SCRATCH,) are scratch. Not inlined: the twist-mode and PI kernels share one
    compiled copy of the J_e solve.
    """
    jacobian_lane(q, geo, J, T0e, pts, A, B, Ad)
    for j in range(5):
        blocked[j] = False  # control._locked_lanes: no locked joints
    twist_to_speeds_lane(
        q, V, J, st[S_DT], st, int(st[S_METHOD]), st[S_RCOND], int(st[S_PASSES]), speeds, blocked,
        Jf, Vr, fixed, P, wt,
    )  # fmt: skip


@_ijit
def _solver_views(wf):  # pragma: no cover - numba
    """Scratch of _speeds_at carved from wf[:_SOLVER]: J, Jf, Vr, fixed, P, T0e, A, B, pts, Ad, wt."""
    return (
        wf[0:54].reshape((6, 9)), wf[54:108].reshape((6, 9)), wf[108:114], wf[114:119],
        wf[119:173].reshape((9, 6)), wf[173:189].reshape((4, 4)), wf[189:205].reshape((4, 4)),
        wf[205:221].reshape((4, 4)), wf[221:230].reshape((3, 3)), wf[230:266].reshape((6, 6)),
        wf[266 : 266 + _TTS_SCRATCH],
    )  # fmt: skip


_SOLVER = 266 + _TTS_SCRATCH
"""Floats of _speeds_at's scratch."""


@_span
def twist_span(a, f, cfg, ucmd, wf, wi, wb, i0, i1):  # pragma: no cover - numba
    """``"twist"`` mode: ucmd[n] (9,) = the J_e solve of the clipped, scaled twist action a[n] (6,).

    ``control.twist_to_speeds`` at the believed configuration, clipped to the speed limit. A pass
    of its own: a non-inlined solve inside ``step_span``'s loop would slow every lane of the
    speeds mode too. wf, wi, wb: scratch (``TWIST_SCRATCH``).
    """
    J, Jf, Vr, fixed, P, T0e, A, B, pts, Ad, wt = _solver_views(wf)
    q, Vt, sp = wf[_SOLVER : _SOLVER + 12], wf[_SOLVER + 12 : _SOLVER + 18], wf[_SOLVER + 18 : _SOLVER + 27]
    blocked = wb[0:5]
    st = cfg[C_SET : C_SET + S_SIZE]
    geo = cfg[C_GEO : C_GEO + G_SIZE]
    for n in range(i0, i1):
        for k in range(12):
            q[k] = f[n, F_Q_BEL + k]
        for c in range(6):
            Vt[c] = min(max(a[n, c], -1.0), 1.0) * cfg[C_TWIST + c]
        _speeds_at(q, Vt, st, geo, sp, blocked, J, Jf, Vr, fixed, P, T0e, A, B, pts, Ad, wt)
        for c in range(9):
            ucmd[n, c] = min(max(sp[c], -st[S_SPEED + c]), st[S_SPEED + c])


TWIST_SCRATCH = (_SOLVER + 27, 0, 5)
"""(float, int, bool) scratch sizes of twist_span."""


# --- the engine step -----------------------------------------------------------------------------


@_ijit
def _clamp(qf, qb, st, cfg, stopped):  # pragma: no cover - numba
    """Qb = qf with the arm joints stopped at their bounds (control.clamp_to_limits); returns contacts.

    A contact is a joint whose command overshot its bound by more than C_CONTACT_TOL.
    """
    contacts = 0
    for k in range(12):
        qb[k] = qf[k]
    for j in range(5):
        th = qf[3 + j]
        clipped = min(max(th, st[S_LOWER + j]), st[S_UPPER + j])
        stopped[j] = clipped != th
        qb[3 + j] = clipped
        if stopped[j] and abs(th - clipped) > cfg[C_CONTACT_TOL]:
            contacts += 1
    return contacts


@_ijit
def _move(
    q_true, q_bel, u_act, slip, beta, s, key, cfg, st, limit, geo, H0, ucmd, v, stopped
):  # pragma: no cover
    """Lag, noise, NextState with joint stops and the true chassis of one lane; returns contacts.

    Updates the configurations, the actual speeds and the step counter; v is a tuple of scratch
    vectors (normals, uniforms, u, qf, qb, inc), each >= 12 long, made once per span.
    """
    normals, uniforms, u, qf, qb, inc = v
    dt = st[S_DT]
    noisy = cfg[C_NOISE] > 0.0
    if noisy:
        hash_normal_lane(key, s[I_STEPS], N_NOISE, uniforms, normals)
    actuate_lane(u_act, ucmd, beta, cfg[C_SPEED_NOISE], normals, noisy and cfg[C_SPEED_NOISE] > 0.0, u)
    for c in range(9):
        u[c] = min(max(u[c], -limit[c]), limit[c])
    next_state_lane(q_bel, u, dt, limit, geo, qf)
    contacts = _clamp(qf, qb, st, cfg, stopped)
    if cfg[C_EXACT] > 0.0:
        for k in range(3):
            qf[k] = qb[k]
    else:  # the floor sees slipped, noisy wheels; the odometry integrates the encoders
        chassis_noisy = noisy and cfg[C_CHASSIS_NOISE] > 0.0
        ground_lane(u, slip, dt, cfg[C_CHASSIS_NOISE], normals, chassis_noisy, H0, cfg[C_INV_LW], inc)
        odometry_lane(q_true, inc, geo, qf)  # the old true chassis -> qf[0:3]
    for k in range(3):
        q_true[k] = qf[k]
    for k in range(3, 12):
        q_true[k] = qb[k]
    for k in range(12):
        q_bel[k] = qb[k]
    for j in range(5):
        if stopped[j]:
            u[4 + j] = 0.0  # a joint stopped at its bound has stopped
    for c in range(9):
        u_act[c] = u[c]
    s[I_STEPS] += 1
    return contacts


@_ijit
def _outcome(
    s, goal, cfg, w6, ev, contacts, T_sc, xt, ac, d, n, terms, flags, counts, event, t6
):  # pragma: no cover
    """Success, failure, termination, truncation and reward of lane n after its step."""
    t = s[I_STEPS]
    captured = ev == _EV_CAPTURED
    failure = ev in (_EV_CLOSED_ON_NOTHING, _EV_DROPPED)
    if captured:
        s[I_RELEASED] = 0
    elif ev == _EV_RELEASED:
        s[I_RELEASED] = 1
    grasped = s[I_GRASPED] != 0
    success = t >= s[I_LEN] - 1 and not grasped and s[I_RELEASED] != 0
    success = success and _place_within(T_sc, goal, cfg)
    terminated = success or failure
    s[I_CONTACTS] += contacts
    if cfg[C_DENSE] > 0.0:
        dense_terms_lane(xt, captured, success, failure, contacts, ac, d, w6, t6)
        r = 0.0
        for k in range(6):
            terms[1 + k, n] = t6[k]
            r = r + t6[k]  # rewards.total: the terms added in TERM_NAMES order
        terms[T_REWARD, n] = r
    else:
        terms[T_REWARD, n] = 1.0 if success else 0.0
    flags[B_TERMINATED, n] = terminated
    flags[B_TRUNCATED, n] = (not terminated) and t >= s[I_MAX]
    flags[B_SUCCESS, n] = success
    flags[B_FAILURE, n] = failure
    flags[B_GRASPED, n] = grasped
    counts[0, n] = contacts
    counts[1, n] = s[I_CONTACTS]
    event[n] = ev


@_span
def step_span(
    a, ucmd_in, f, it, key, win, cfg, obs, xerr, terms, flags, counts, event, wf, wi, wb, i0, i1
):  # pragma: no cover
    """Advance lanes i0 <= n < i1 by one step (engine module docstring); returns lanes to refill.

    Args:
        a: (N, d) actions (finite; clipped to [-1, 1] here).
        ucmd_in: (N, 9) ``"twist"`` mode: the commanded speeds from ``twist_span``; else unused.
        f: (N, F_SIZE) the lanes' float state (updated).
        it: (N, I_SIZE) their int state (updated).
        key: (N,) uint64 noise keys.
        win: (N, W, 12) reference windows (read; refills are the caller's, see B_REFILL).
        cfg: (C_SIZE,) settings.
        obs: (N, OBS_SIZE) observations out, float64 or float32 (rounded as astype rounds).
        xerr: (2, N, 6) believed and true X_err out.
        terms: (7, N) reward, then the six dense terms, out.
        flags: (6, N) bool terminated, truncated, success, failure, grasped, refill out.
        counts: (2, N) int joint-limit contacts this step and in total, out.
        event: (N,) int8 cube events out.
        wf: float scratch (``STEP_SCRATCH``).
        wi: int64 scratch.
        wb: bool scratch.
        i0: first lane.
        i1: one past the last lane.
    """
    fs, s = wf[0:F_SIZE], wi[0:I_SIZE]
    q_true, q_bel, u_act = fs[F_Q_TRUE : F_Q_TRUE + 12], fs[F_Q_BEL : F_Q_BEL + 12], fs[F_U : F_U + 9]
    integral, goal, slip = fs[F_INTEGRAL : F_INTEGRAL + 6], fs[F_GOAL : F_GOAL + 3], fs[F_SLIP : F_SLIP + 4]
    T_sc, T_ec = fs[F_T_SC : F_T_SC + 16].reshape((4, 4)), fs[F_T_EC : F_T_EC + 16].reshape((4, 4))
    T_sg = fs[F_T_SG : F_T_SG + 16].reshape((4, 4))
    m = wf[F_SIZE : F_SIZE + 112].reshape((7, 4, 4))
    X, T_se, Xd, Xdn, T0e, A, B = m[0], m[1], m[2], m[3], m[4], m[5], m[6]
    pts = wf[F_SIZE + 112 : F_SIZE + 121].reshape((3, 3))
    vm = wf[F_SIZE + 121 : F_SIZE + 265].reshape((12, 12))
    v = (vm[0], vm[1], vm[2], vm[3], vm[4], vm[5])
    ac, ucmd, xe, xt, t6, th = vm[6], vm[7], vm[8], vm[9], vm[10], vm[11]
    stopped = wb[0:5]
    geo, st = cfg[C_GEO : C_GEO + G_SIZE], cfg[C_SET : C_SET + S_SIZE]
    limit = st[S_SPEED : S_SPEED + 9]
    H0, w6 = cfg[C_H0 : C_H0 + 12], cfg[C_WEIGHTS : C_WEIGHTS + 6]
    twist, exact = cfg[C_TWIST_MODE] > 0.0, cfg[C_EXACT] > 0.0
    d, n_win = a.shape[1], win.shape[1]
    todo = 0
    for n in range(i0, i1):
        _load_lane(f, it, n, fs, s)
        for c in range(d):
            ac[c] = min(max(a[n, c], -1.0), 1.0)
        for c in range(9):
            ucmd[c] = ucmd_in[n, c] if twist else ac[c] * st[S_SPEED + c]
        contacts = _move(
            q_true, q_bel, u_act, slip, fs[F_BETA], s, key[n], cfg, st, limit, geo, H0, ucmd, v, stopped
        )
        t, L = s[I_STEPS], s[I_LEN]
        row = min(t, L - 1)
        nrow = min(row + 1, L - 1)
        # the cube follows the true gripper, with the gripper flags of rows t - 1 and t
        _ee(q_true, th, geo, T_se, T0e, pts, A, B)
        g_prev = _SEG_GRIPPER[_segment(max(row - 1, 0), s)]
        ev, height = _cube_step(T_se, T_sc, T_ec, s, g_prev, _SEG_GRIPPER[_segment(row, s)], cfg, A)
        if ev in (_EV_RELEASED, _EV_DROPPED):
            fs[F_DROP] = height
        s[I_EVENT] = ev
        # X_err and the integral of row t, from the believed pose
        if exact:
            for i in range(4):
                for j in range(4):
                    X[i, j] = T_se[i, j]
        else:
            _ee(q_bel, th, geo, X, T0e, pts, A, B)
        _measure(fs, s, win, n, row, nrow, integral, T_se, X, Xd, Xdn, xe, xt, st, exact, A, B)
        for k in range(6):
            xerr[0, n, k] = xe[k]
            xerr[1, n, k] = xt[k]
        _outcome(s, goal, cfg, w6, ev, contacts, T_sc, xt, ac, d, n, terms, flags, counts, event, t6)
        _observe_lane(fs, s, T_se, X, Xd, Xdn, T_sc, T_sg, row, nrow, obs, n, A)
        # the next step needs rows t + 1 and t + 2 in the window
        refill = min(t + 2, L - 1) > s[I_BASE] + n_win - 1
        flags[B_REFILL, n] = refill
        todo += 1 if refill else 0
        _store_lane(fs, s, f, it, n)
    return todo


STEP_SCRATCH = (F_SIZE + 265, I_SIZE, 5)
"""(float, int, bool) scratch sizes of step_span."""


@_span
def observe_span(lanes, measure, f, it, win, cfg, obs, xerr, wf, wi, wb, i0, i1):  # pragma: no cover - numba
    """Observations of lanes[i0:i1] into obs[i0:i1], X_err (believed, true) into xerr[:, i0:i1].

    With ``measure`` (a reset), X_err and the integral are first measured from a zero integral
    (as ``feedback_control_lane`` does) and stored; otherwise the stored ones are used and nothing
    changes. wf, wi, wb: scratch (``OBSERVE_SCRATCH``).
    """
    fs, s = wf[0:F_SIZE], wi[0:I_SIZE]
    q_true, q_bel, integral = (
        fs[F_Q_TRUE : F_Q_TRUE + 12],
        fs[F_Q_BEL : F_Q_BEL + 12],
        fs[F_INTEGRAL : F_INTEGRAL + 6],
    )
    T_sc, T_sg = fs[F_T_SC : F_T_SC + 16].reshape((4, 4)), fs[F_T_SG : F_T_SG + 16].reshape((4, 4))
    m = wf[F_SIZE : F_SIZE + 112].reshape((7, 4, 4))
    X, T_se, Xd, Xdn, T0e, A, B = m[0], m[1], m[2], m[3], m[4], m[5], m[6]
    pts = wf[F_SIZE + 112 : F_SIZE + 121].reshape((3, 3))
    xe, xt, th = (
        wf[F_SIZE + 121 : F_SIZE + 127],
        wf[F_SIZE + 127 : F_SIZE + 133],
        wf[F_SIZE + 133 : F_SIZE + 138],
    )
    geo, st = cfg[C_GEO : C_GEO + G_SIZE], cfg[C_SET : C_SET + S_SIZE]
    exact = cfg[C_EXACT] > 0.0
    for p in range(i0, i1):
        n = lanes[p]
        _load_lane(f, it, n, fs, s)
        L = s[I_LEN]
        row = min(s[I_STEPS], L - 1)
        nrow = min(row + 1, L - 1)
        _ee(q_true, th, geo, T_se, T0e, pts, A, B)
        _ee(q_bel, th, geo, X, T0e, pts, A, B)
        if measure:
            for k in range(6):
                integral[k] = 0.0
            _measure(fs, s, win, n, row, nrow, integral, T_se, X, Xd, Xdn, xe, xt, st, exact, A, B)
        else:
            _load_row(win, n, row, s, Xd)
            _load_row(win, n, nrow, s, Xdn)
            for k in range(6):
                xe[k] = fs[F_X_ERR + k]
            if exact:
                for k in range(6):
                    xt[k] = xe[k]
            else:
                _true_error(T_se, Xd, xt, A, B)
        for k in range(6):
            xerr[0, p, k] = xe[k]
            xerr[1, p, k] = xt[k]
        _observe_lane(fs, s, T_se, X, Xd, Xdn, T_sc, T_sg, row, nrow, obs, p, A)
        _store_lane(fs, s, f, it, n)


OBSERVE_SCRATCH = (F_SIZE + 138, I_SIZE, 0)
"""(float, int, bool) scratch sizes of observe_span."""


# --- the batched PI policy -----------------------------------------------------------------------


@_ijit
def previous_integral_lane(integral, X_err, dt, out):  # pragma: no cover - numba
    """Out = p with p + X_err dt == integral exactly, entry by entry (1-D arrays of one length).

    ``integral - X_err dt`` may miss by an ulp; p is nudged an ulp at a time (at most 8 times)
    until the sum reproduces ``integral`` (agents.feedforward_pi.previous_integral).
    """
    for k in range(integral.shape[0]):
        e = X_err[k] * dt
        p = integral[k] - e
        for _ in range(_ULP_STEPS):
            s = p + e
            if s == integral[k]:
                break
            p = np.nextafter(p, np.inf if s < integral[k] else -np.inf)
        out[k] = p


@_jit
def previous_integral_all(integral, X_err, dt, out):  # pragma: no cover - numba
    """previous_integral_lane over flat (M,) arrays."""
    previous_integral_lane(integral, X_err, dt, out)


@_ijit
def _obs_pose(o, n, off, T):  # pragma: no cover - numba
    """T (4, 4) from a rotation (row-major) and position block o[n, off:off + 12]."""
    for i in range(3):
        for j in range(3):
            T[i, j] = o[n, off + 3 * i + j]
        T[i, 3] = o[n, off + 9 + i]
    T[3, 0] = 0.0
    T[3, 1] = 0.0
    T[3, 2] = 0.0
    T[3, 3] = 1.0


PI_ACTION, PI_TWIST, PI_SPEEDS = 0, 1, 2
"""pi_span's outputs: the normalised action, the PI twist V, or the speeds of given twists."""


@_span
def pi_span(o, pcfg, mode, V_in, out, wf, wi, wb, i0, i1):  # pragma: no cover - numba
    """The FF+PI command of observations o[i0:i1] (N, OBS_SIZE) float64 into out.

    ``feedback_control`` on the observed X, X_d, X_d,next and the recovered previous integral
    gives the twist V; (speeds mode) ``twist_to_speeds`` on J_e at the observed arm joints gives
    the speeds; the action is the command divided by the action scale, clipped to [-1, 1].

    Args:
        o: (N, OBS_SIZE) observations.
        pcfg: (P_SIZE,) settings.
        mode: PI_ACTION (out (N, d) actions), PI_TWIST (out (N, 6) the twists V) or PI_SPEEDS
            (out (N, 9) the speeds of the twists V_in, rad/s, unclipped).
        V_in: (N, 6) twists for PI_SPEEDS (else unused).
        out: the result.
        wf: float scratch (``PI_SCRATCH``).
        wi: int scratch (unused).
        wb: bool scratch.
        i0: first lane.
        i1: one past the last lane.
    """
    J, Jf, Vr, fixed, P, T0e, A, B, pts, Ad, wt = _solver_views(wf)
    m = wf[_SOLVER : _SOLVER + 64].reshape((4, 4, 4))
    X, Xd, Xdn, C = m[0], m[1], m[2], m[3]
    vec = wf[_SOLVER + 64 : _SOLVER + 100].reshape((6, 6))
    integ, xe, prev, V, X_err, V_d = vec[0], vec[1], vec[2], vec[3], vec[4], vec[5]
    q, speeds = wf[_SOLVER + 100 : _SOLVER + 112], wf[_SOLVER + 112 : _SOLVER + 121]
    blocked = wb[0:5]
    st = pcfg[P_SET : P_SET + S_SIZE]
    Kp = pcfg[P_KP : P_KP + 36].reshape((6, 6))
    Ki = pcfg[P_KI : P_KI + 36].reshape((6, 6))
    geo = pcfg[P_GEO : P_GEO + G_SIZE]
    twist = pcfg[P_TWIST] > 0.0
    dt, ilim = st[S_DT], st[S_ILIMIT]
    d = out.shape[1]
    for k in range(12):
        q[k] = 0.0  # chassis and wheels enter neither J_e nor the joint limits
    for n in range(i0, i1):
        if mode == PI_SPEEDS:
            for k in range(6):
                V[k] = V_in[n, k]
        else:
            _obs_pose(o, n, O_X, X)
            _obs_pose(o, n, O_X_D, Xd)
            _obs_pose(o, n, O_X_D_NEXT, Xdn)
            for k in range(6):
                integ[k] = o[n, O_INTEGRAL + k]
                xe[k] = o[n, O_X_ERR + k]
            previous_integral_lane(integ, xe, dt, prev)
            feedback_control_lane(X, Xd, Xdn, Kp, Ki, prev, dt, ilim, V, X_err, integ, V_d, A, B, C, Ad)
        if mode == PI_TWIST:
            for k in range(6):
                out[n, k] = V[k]
            continue
        cmd = V
        if mode == PI_SPEEDS or not twist:
            for j in range(5):
                q[3 + j] = o[n, O_ARM + j]
            _speeds_at(q, V, st, geo, speeds, blocked, J, Jf, Vr, fixed, P, T0e, A, B, pts, Ad, wt)
            cmd = speeds
        for c in range(d):
            out[n, c] = cmd[c] if mode == PI_SPEEDS else min(max(cmd[c] / pcfg[P_SCALE + c], -1.0), 1.0)


PI_SCRATCH = (_SOLVER + 121, 0, 5)
"""(float, int, bool) scratch sizes of pi_span."""


# --- reference rows from a lane's plan -------------------------------------------------------------
# trajectory.reference_trajectory's rows, element by element: row 0 is the first waypoint, a hold
# segment's rows and a segment's last row its end waypoint, and row j of a motion segment of n rows
# W_i @ exp6(s(j / n) V_i). The time scaling s and the 4 x 4 products stay numpy's (the engine's
# caller), exactly the operations reference_trajectory runs; the rest is bookkeeping and exp6_lane.

_HOLD_SEG = tuple(i in HOLD_SEGMENTS for i in range(_N_SEG))


@_span
def rows_prep(lanes, dlanes, rows, it, seg_steps, wp, dst, u, mlane, mseg, ma, mp):  # pragma: no cover
    """Reference rows of lanes (k,) at rows (k, m) into dst[dlanes[a], p] (12 floats, row-major).

    Rows past the end hold the last one. Copies (row 0, hold segments, segment ends) are written
    at once; a motion row is listed instead: u = j / n, its lane, segment and destination (a, p).
    Returns the number M of motion rows listed.
    """
    M = 0
    for a in range(lanes.shape[0]):
        n, d = lanes[a], dlanes[a]
        L = it[n, I_LEN]
        for p in range(rows.shape[1]):
            r = min(rows[a, p], L - 1)
            seg = 0
            for k in range(_N_SEG):
                if it[n, I_ENDS + k] < r:
                    seg += 1
            seg = min(seg, _N_SEG - 1)
            n_seg = seg_steps[n, seg]
            j = r - (it[n, I_ENDS + seg] - n_seg)
            if r > 0 and j < n_seg and not _HOLD_SEG[seg]:
                u[M] = np.float64(j) / np.float64(n_seg)
                mlane[M], mseg[M], ma[M], mp[M] = n, seg, d, p
                M += 1
            else:
                w = 0 if r == 0 else seg + 1
                for i in range(3):
                    for c in range(4):
                        dst[d, p, 4 * i + c] = wp[n, w, i, c]
    return M


@_span
def rows_exp_span(s, mlane, mseg, wp, twists, W, E, wf, wi, wb, i0, i1):  # pragma: no cover - numba
    """For motion rows i0 <= m < i1: W[m] = the segment's start waypoint, E[m] = exp6(s[m] V)."""
    tw = wf[0:6]
    for m in range(i0, i1):
        n, g = mlane[m], mseg[m]
        for c in range(6):
            tw[c] = s[m] * twists[n, g, c]
        exp6_lane(tw, E[m])
        for i in range(4):
            for c in range(4):
                W[m, i, c] = wp[n, g, i, c]


ROWS_EXP_SCRATCH = (6, 0, 0)
"""(float, int, bool) scratch sizes of rows_exp_span."""


@_span
def rows_store(X, ma, mp, dst):  # pragma: no cover - numba
    """Dst[ma[m], mp[m]] = the top three rows of X[m] (4, 4), row-major."""
    for m in range(X.shape[0]):
        for i in range(3):
            for c in range(4):
                dst[ma[m], mp[m], 4 * i + c] = X[m, i, c]


# --- drivers for perturb.py and rewards.py -----------------------------------------------------


@_jit
def hash_normal_all(key, step, out):  # pragma: no cover - numba
    """Out (N, n) = hash_normal_lane of every lane."""
    n = out.shape[1]
    u = np.empty(n + 1)
    for i in range(key.shape[0]):
        hash_normal_lane(key[i], step[i], n, u, out[i])


@_jit
def hash_uniform_all(key, step, out):  # pragma: no cover - numba
    """Out (N, n) = hash_uniform_lane of every lane."""
    for i in range(key.shape[0]):
        hash_uniform_lane(key[i], step[i], out.shape[1], out[i])


@_jit
def actuate_all(u_prev, u_cmd, beta, speed_noise, normals, noisy, out):  # pragma: no cover - numba
    """Out (N, 9) = actuate_lane of every lane."""
    for i in range(u_prev.shape[0]):
        actuate_lane(u_prev[i], u_cmd[i], beta[i], speed_noise, normals[i], noisy, out[i])


@_jit
def ground_all(wheels, slip, dt, chassis_noise, normals, noisy, H0, inv_lw, out):  # pragma: no cover
    """Out (N, 4) = ground_lane of every lane."""
    for i in range(wheels.shape[0]):
        ground_lane(wheels[i], slip[i], dt, chassis_noise, normals[i], noisy, H0, inv_lw, out[i])


@_jit
def dense_terms_all(X_err_true, captured, success, failure, contacts, a, w, out):  # pragma: no cover
    """Out (6, N) = dense_terms_lane of every lane (contacts as float64)."""
    t = np.empty(6)
    d = a.shape[1]
    for i in range(X_err_true.shape[0]):
        dense_terms_lane(X_err_true[i], captured[i], success[i], failure[i], contacts[i], a[i], d, w, t)
        for k in range(6):
            out[k, i] = t[k]


# --- threads -----------------------------------------------------------------------------------

PARALLEL_MIN_LANES: int = 256
"""Batches at least this large run on ``_kernels.N_THREADS`` threads (a hand-off costs ~30 us)."""

_pool: ThreadPoolExecutor | None = None
_pool_pid = -1
_local = threading.local()


def _scratch(threads: int, sizes: tuple[int, int, int]) -> list[tuple[Any, Any, Any]]:
    """Per worker, (float, int, bool) scratch buffers of the calling thread, reused across calls."""
    cache = _local.__dict__.setdefault("scratch", {})
    key = (threads, sizes)
    bufs = cache.get(key)
    if bufs is None:
        nf, ni, nb = (max(v, 1) for v in sizes)
        wf, wi, wb = (_padded(threads, n, dt) for n, dt in ((nf, np.float64), (ni, np.int64), (nb, np.bool_)))
        bufs = [(wf[c], wi[c], wb[c]) for c in range(threads)]
        cache[key] = bufs
    return bufs


_LINE = 128
"""Bytes between two workers' scratch: two cache lines (the adjacent-line prefetcher pairs them)."""


def _padded(threads: int, n: int, dtype: Any) -> Any:
    """(threads, n) rows of ``dtype``, each starting on its own _LINE-aligned block.

    Workers write their scratch for every lane; rows that shared a cache line (the bool rows are
    5 bytes long) made the two threads' cores invalidate each other's copy of it all the time,
    which cost more than a third of a threaded step.
    """
    item = np.dtype(dtype).itemsize
    stride = -(-n * item // _LINE) * _LINE + _LINE  # whole lines, then one line of gap
    raw = np.zeros(threads * stride + _LINE, dtype=np.uint8)
    start = -raw.ctypes.data % _LINE
    block = raw[start : start + threads * stride].reshape(threads, stride)
    return block.view(dtype)[:, :n]


def run(kernel: Callable[..., Any], n: int, scratch: tuple[int, int, int], *args: Any) -> int:
    """``kernel(*args, wf, wi, wb, i0, i1)`` over lanes 0..n-1; threads for large n; sums the returns.

    Args:
        kernel: a span kernel of this module (GIL released).
        n: number of lanes.
        scratch: its (float, int, bool) scratch sizes (``STEP_SCRATCH``, ...); each worker gets
            its own buffers (cached per calling thread, so concurrent callers never share).
        *args: the kernel's arguments before the scratch.

    Returns:
        The sum of the kernel's return values over the chunks (0 for kernels returning None).
    """
    threads = K.N_THREADS if n >= PARALLEL_MIN_LANES else 1
    bufs = _scratch(threads, scratch)
    if threads < 2:
        return kernel(*args, *bufs[0], 0, n) or 0
    pool = _pool_for(threads)
    cuts = [n * c // threads for c in range(threads + 1)]
    futures = [pool.submit(kernel, *args, *bufs[c], cuts[c], cuts[c + 1]) for c in range(1, threads)]
    total = kernel(*args, *bufs[0], cuts[0], cuts[1]) or 0
    for fut in futures:
        total += fut.result() or 0
    return int(total)


def _pool_for(threads: int) -> ThreadPoolExecutor:
    global _pool, _pool_pid
    if _pool is None or _pool_pid != os.getpid():  # a forked child gets a pool without threads
        _pool = ThreadPoolExecutor(max_workers=threads - 1, thread_name_prefix="youbot-engine")
        _pool_pid = os.getpid()
    return _pool


def matmul(A: Any, B: Any) -> Any:
    """A @ B for (M, 4, 4) stacks, numpy's own products (BLAS per matrix), split over threads.

    Each matrix product is the same call whatever the split, so the result is ``A @ B`` exactly.
    """
    threads = K.N_THREADS
    M = A.shape[0]
    if M < 4 * PARALLEL_MIN_LANES or threads < 2:
        return A @ B
    out = np.empty_like(A)
    cuts = [M * c // threads for c in range(threads + 1)]
    pool = _pool_for(threads)
    futures = [
        pool.submit(np.matmul, A[cuts[c] : cuts[c + 1]], B[cuts[c] : cuts[c + 1]], out[cuts[c] : cuts[c + 1]])
        for c in range(1, threads)
    ]
    np.matmul(A[: cuts[1]], B[: cuts[1]], out[: cuts[1]])
    for fut in futures:
        fut.result()
    return out


__all__ = [
    "C_SIZE",
    "F_SIZE",
    "I_SIZE",
    "OBSERVE_SCRATCH",
    "OBS_SIZE",
    "PI_SCRATCH",
    "P_SIZE",
    "STEP_SCRATCH",
    "TWIST_SCRATCH",
    "WINDOW_ROW",
    "actuate_all",
    "dense_terms_all",
    "ground_all",
    "hash_normal_all",
    "hash_uniform_all",
    "observe_span",
    "pi_span",
    "previous_integral_all",
    "run",
    "step_span",
]
