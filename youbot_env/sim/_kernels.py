"""Fused numba kernels of the batched engine and the batched PI policy.

They string the lane functions of :mod:`youbot_env.core._kernels` (the one implementation of the
math) together, so that a whole engine step (``step_span``), a twist action's solve
(``twist_span``) or a PI prediction (``pi_span``, through ``core._kernels.pi_lane``) is one
compiled pass over a chunk of lanes ``i0 <= n < i1`` (the last two arguments, for
``core._kernels.run_chunks``); each lane is computed by the same code on its own data, so results
depend neither on N nor on the split. The ``*_all`` drivers let :mod:`~youbot_env.sim.perturb`
and :mod:`~youbot_env.sim.rewards` run the very lane functions the step kernel calls.

Each packed vector is declared once as a structured dtype (``SETTINGS``, ``FLOAT_STATE``,
``INT_STATE``, ``POLICY_SETTINGS``; the observation's from ``observation.OBS_FIELDS``), indexed
through the derived offsets ``CFG``, ``FS``, ``IS``, ``OBS``, ``POL``. Shared arguments: ``f``
(N, FS.size) and ``it`` (N, IS.size) the lanes' state, ``fs``, ``s`` one lane's rows of them;
``cfg`` (CFG.size,) the settings; ``wp`` (N, 9, 4, 4), ``tw`` (N, 8, 6) the reference plans;
``key`` (N,) uint64 noise keys. A chunk makes its working arrays once and copies a lane's rows
in and out (``_copy_lane``): a view of a shared array shares its reference count with the other
thread. No ``reshape``, no array assignment (either compiles numba's shape-error path) and no
helper called with a literal integer (numba compiles one copy per value).

numba's cache keys each kernel on its own file: after editing :mod:`youbot_env.core._kernels`
alone, clear the ``__pycache__`` folders (or set a fresh ``NUMBA_CACHE_DIR``).
"""

from __future__ import annotations

from collections import namedtuple

import numpy as np
from numba import njit

from youbot_env.core import _kernels as K
from youbot_env.core.trajectory import SEGMENT_GRIPPER
from youbot_env.sim.observation import OBS_DIM, OBS_INDEX
from youbot_env.sim.perturb import DROP_COMPONENT, N_NOISE

_jit = njit(**K.JIT_OPTIONS)

_F8, _I8 = np.float64, np.int64
SETTINGS = np.dtype(
    [
        ("geo", _F8, K.GEO.size),  # the packed geometry (core._kernels.GEOMETRY_LAYOUT)
        ("settings", _F8, K.SET.size),  # J_e solve and integral clip (core._kernels.SETTINGS_LAYOUT)
        ("Kp", _F8, (6, 6)),  # PI gains, 1/s
        ("Ki", _F8, (6, 6)),  # 1/s^2
        ("twist", _F8, 6),  # twist-mode scale of a normalised action, rad/s x 3, m/s x 3
        ("H0", _F8, (4, 3)),  # H(0): planar twist -> wheel speeds
        ("inv_lw", _F8),  # 1 / (l + w), 1/m
        ("speed_noise", _F8),  # std of the multiplicative speed noise
        ("chassis_noise", _F8),  # std of the chassis twist noise, m/s
        ("exact", _F8),  # 1: odometry is exact (believed == true configuration)
        ("noise", _F8),  # 1: per-step noise is drawn
        ("twist_mode", _F8),  # 1: actions are twists, 0: speeds
        ("dense", _F8),  # 1: dense reward, 0: sparse
        ("weights", _F8, 6),  # reward weights, rewards.TERM_NAMES order
        ("grasp", _F8, 4),  # GraspTolerance: position, centering, approach_angle, alignment
        ("place", _F8, 3),  # PlaceTolerance: position, yaw, max_drop_height
        ("contact_tol", _F8),  # engine.JOINT_CONTACT_TOL, rad
        ("cartesian", _F8),  # 1: the references are Cartesian motions, 0: screw motions
        ("quintic", _F8),  # 1: quintic time scaling, 0: cubic
        ("camera", _F8),  # 1: the wrist camera is limited (_camera runs)
        ("cam_cos", _F8),  # cos of the view cone's half-angle
        ("cam_range", _F8, 2),  # min, max distance seen, m
        ("occlusion", _F8),  # 1: the grasped cube is hidden
        ("grasp_slip", _F8),  # 1: the grasp slips
        ("grasp_alpha", _F8),  # 1 - exp(-dt / perturb.GRASP_FILTER) of the velocity filter
    ]
)
"""The settings shared by all lanes of an engine, one float64 vector."""
CFG = K.offsets("EngineSettingsOffsets", SETTINGS)

FLOAT_STATE = np.dtype(
    [
        ("q_true", _F8, 12),  # true configuration
        ("q_bel", _F8, 12),  # believed configuration (odometry chassis)
        ("u", _F8, 9),  # actual speeds of the last step, rad/s
        ("integral", _F8, 6),  # PI integral of the last observation
        ("X_err", _F8, 6),  # X_err of the last observation
        ("T_sc", _F8, (4, 4)),  # cube frame in {s}
        ("T_ec", _F8, (4, 4)),  # cube frame in {e} while grasped
        ("T_sg", _F8, (4, 4)),  # goal frame in {s}
        ("goal", _F8, 3),  # goal (x, y, theta)
        ("drop", _F8),  # height of the latest release above rest, m (NaN before any)
        ("slip", _F8, 4),  # wheel slip fractions
        ("beta", _F8),  # exp(-dt / tau) of the actuator lag
        ("dropout", _F8),  # the episode's frame-drop probability
        ("slip_gain", _F8),  # the episode's k of the speed-dependent slip
        ("friction", _F8),  # the episode's grasp friction reserve, m/s^2
        ("p_prev", _F8, 3),  # true gripper position of the last step, m ({s})
        ("v_f", _F8, 3),  # its filtered velocity, m/s ({s})
        ("v_rel", _F8),  # the grasped cube's sliding speed along x_e in the fingers, m/s
        ("X_d", _F8, (4, 4)),  # reference pose of the last observation's row
        ("X_d_next", _F8, (4, 4)),  # reference pose of the row after it
    ]
)
"""One lane's float state, a row of the engine's (N, FS.size) array."""
FS = K.offsets("FloatStateOffsets", FLOAT_STATE)
if (FS.T_ec, FS.T_sg, FS.X_d_next, FS.size) != (FS.T_sc + 16, FS.T_ec + 16, FS.X_d + 16, FS.X_d + 32):
    raise RuntimeError("_copy_lane copies the frames as blocks T_sc, T_ec, T_sg and X_d, X_d,next (last)")

INT_STATE = np.dtype(
    [
        ("steps", _I8),  # steps taken in the episode
        ("rows", _I8),  # reference rows L
        ("max_steps", _I8),  # step limit of the episode
        ("grasped", _I8),  # 1: the cube is held
        ("released", _I8),  # 1: the cube was let go properly since its last capture
        ("contacts", _I8),  # joint-limit contacts so far
        ("event", _I8),  # cube.CubeEvent of the last step
        ("latency", _I8),  # the episode's camera latency, steps
        ("ends", _I8, 8),  # last row of each segment (cumulative row counts)
    ]
)
"""One lane's integer state, a row of the engine's (N, IS.size) int64 array."""
IS = K.offsets("IntStateOffsets", INT_STATE)

# --- outputs of step_span ----------------------------------------------------------------------
T_REWARD = 0  # terms (7, N): the reward, then the six dense terms (rewards.TERM_NAMES order)
B_TERMINATED, B_TRUNCATED, B_SUCCESS, B_FAILURE, B_GRASPED = range(5)  # flags (5, N)
B_SIZE = 5

OBS = namedtuple("ObservationOffsets", (*OBS_INDEX, "size"))(*(s.start for s in OBS_INDEX.values()), OBS_DIM)
"""Where each ``observation.OBS_FIELDS`` block starts in the flat observation, plus its ``size``."""
_POSE_BLOCKS = ((OBS.X_R, OBS.X_p), (OBS.X_d_R, OBS.X_d_p), (OBS.X_d_next_R, OBS.X_d_next_p))
_SEEN_BLOCKS = ((OBS.cube_p, OBS.cube_R), (OBS.goal_p, OBS.goal_R))

POLICY_SETTINGS = np.dtype(
    [
        ("settings", _F8, K.SET.size),  # the J_e solve's, as SETTINGS' ``settings``
        ("Kp", _F8, (6, 6)),
        ("Ki", _F8, (6, 6)),
        ("geo", _F8, K.GEO.size),
        ("scale", _F8, 9),  # action scale (twist mode: the first 6 entries)
        ("twist", _F8),  # 1: the policy outputs twists
    ]
)
"""The batched PI policy's settings, one float64 vector."""
POL = K.offsets("PolicyOffsets", POLICY_SETTINGS)

_SEG_GRIPPER = tuple(float(g) for g in SEGMENT_GRIPPER)
_N_SEG = len(SEGMENT_GRIPPER)
_TWO_PI = 2.0 * np.pi
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
_TO_UNIT = 2.0**-53
_ULP_STEPS = 8  # agents.feedforward_pi: most one-ulp corrections of the recovered integral


# --- per-step noise and actuators (perturb.py's models) -----------------------------------------


@_jit
def _splitmix64(x):  # pragma: no cover - numba
    z = x + _GOLDEN
    z = (z ^ (z >> np.uint64(30))) * _MIX1
    z = (z ^ (z >> np.uint64(27))) * _MIX2
    return z ^ (z >> np.uint64(31))


@_jit
def _hash_unit(key, step, c):  # pragma: no cover - numba
    """The uniform in (0, 1) of (key, step, component c): splitmix64, 53 bits."""
    h = _splitmix64(key ^ _splitmix64((np.uint64(step) << np.uint64(16)) | np.uint64(c)))
    return (np.float64(h >> np.uint64(11)) + 0.5) * _TO_UNIT


@_jit
def hash_uniform_lane(key, step, n, out):  # pragma: no cover - numba
    """Out[:n] = uniforms in (0, 1) of (key, step, component c), c < n."""
    for c in range(n):
        out[c] = _hash_unit(key, step, c)


@_jit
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


@_jit
def actuate_lane(u_prev, u_cmd, beta, speed_noise, normals, noisy, out):  # pragma: no cover - numba
    """Out (9,) = the lagged command u_cmd + beta (u_prev - u_cmd), times 1 + noise if ``noisy``."""
    for c in range(9):
        v = u_cmd[c] + beta * (u_prev[c] - u_cmd[c])
        if noisy:
            v = v * (1.0 + speed_noise * normals[c])
        out[c] = v


@_jit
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


# --- reward (rewards.py's terms) --------------------------------------------------------------


@_jit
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


# --- a lane's working arrays (made once per chunk; see the module docstring) --------------------


_M44 = (FS.T_sc, FS.T_ec, FS.T_sg, FS.X_d, FS.X_d_next)
"""Offsets of the five 4x4 frames of the float state that the chunk keeps as (5, 4, 4) ``m44``."""


@_jit
def _copy_lane(f, it, n, fs, s, m44, load):  # pragma: no cover - numba
    """Lane n's state rows into fs, s and its five frames into m44 (``load``), or back (not ``load``)."""
    for k0, k1 in ((0, FS.T_sc), (FS.T_sg + 16, FS.X_d)):  # the entries before and after the frames
        for k in range(k0, k1):
            if load:
                fs[k] = f[n, k]
            else:
                f[n, k] = fs[k]
    for g in range(5):
        off = _M44[g]
        for i in range(4):
            for j in range(4):
                if load:
                    m44[g, i, j] = f[n, off + 4 * i + j]
                else:
                    f[n, off + 4 * i + j] = m44[g, i, j]
    for k in range(IS.size):
        if load:
            s[k] = it[n, k]
        else:
            it[n, k] = s[k]


@_jit
def _segment(row, s):  # pragma: no cover - numba
    """0-based reference segment of a row: the number of segment ends below it (s: int state)."""
    seg = 0
    for k in range(_N_SEG):
        if s[IS.ends + k] < row:
            seg += 1
    return min(seg, _N_SEG - 1)


@_jit
def _rows(s):  # pragma: no cover - numba
    """(row, next row) of a lane's observation: min(t, L - 1), min(t + 1, L - 1)."""
    L = s[IS.rows]
    row = min(s[IS.steps], L - 1)
    return row, min(row + 1, L - 1)


@_jit
def _put_poses(X, Xd, Xdn, ob):  # pragma: no cover - numba
    """Rotation (row-major) and position of X, X_d, X_d,next into their observation blocks."""
    for p, T in enumerate((X, Xd, Xdn)):
        at_R, at_p = _POSE_BLOCKS[p]
        for i in range(3):
            for j in range(3):
                ob[at_R + 3 * i + j] = T[i, j]
            ob[at_p + i] = T[i, 3]


@_jit
def _put_seen(Tinv, T_sc, T_sg, ob):  # pragma: no cover - numba
    """The cube and the goal seen from Tinv = T_se^-1 (each entry summed as ``mul44`` sums it): p, x, y."""
    for p, T in enumerate((T_sc, T_sg)):
        at_p, at_R = _SEEN_BLOCKS[p]
        for i in range(3):
            for j, at in ((3, at_p), (0, at_R), (1, at_R + 3)):
                acc = 0.0
                for k in range(4):
                    acc += Tinv[i, k] * T[k, j]
                ob[at + i] = acc


@_jit
def _observe_lane(fs, s, T_se, X, Xd, Xdn, T_sc, T_sg, ob, A):  # pragma: no cover - numba
    """Ob (OBS.size,) = the observation of the lane whose state is in fs, s (X_err, integral included)."""
    row, nrow = _rows(s)
    for k in range(OBS.segment, OBS.size):
        ob[k] = 0.0  # every other entry is written below
    phi = fs[FS.q_bel]
    ob[OBS.cos_phi] = np.cos(phi)
    ob[OBS.sin_phi] = np.sin(phi)
    ob[OBS.chassis_xy] = fs[FS.q_bel + 1]
    ob[OBS.chassis_xy + 1] = fs[FS.q_bel + 2]
    for j in range(5):
        ob[OBS.arm + j] = fs[FS.q_bel + 3 + j]
    seg = _segment(row, s)
    ob[OBS.gripper] = _SEG_GRIPPER[seg]
    ob[OBS.gripper_next] = _SEG_GRIPPER[_segment(nrow, s)]
    _put_poses(X, Xd, Xdn, ob)
    for k in range(6):
        ob[OBS.X_err_w + k] = fs[FS.X_err + k]
        ob[OBS.integral_w + k] = fs[FS.integral + k]
    K.trans_inv_lane(T_se, A)
    _put_seen(A, T_sc, T_sg, ob)
    ob[OBS.progress] = min(np.float64(s[IS.steps]) / np.float64(s[IS.rows] - 1), 1.0)
    ob[OBS.segment + seg] = 1.0


@_jit
def _camera(fs, s, key, cfg, ob, cam, n):  # pragma: no cover - numba
    """The camera frame delivered now into ob's cube and goal blocks (with ``CFG.camera`` only).

    ``perturb``'s camera model: the frame captured now goes into slot t mod C of the lane's ring
    cam[n] (C, 18); the one delivered was captured ``latency`` steps ago (zeros before the episode
    has one, or dropped).
    """
    t = s[IS.steps]
    C = cam.shape[1]
    slot = t % C
    for o in range(2):
        at_p, at_R = _SEEN_BLOCKS[o]
        x, y, z = ob[at_p], ob[at_p + 1], ob[at_p + 2]
        d = np.sqrt(x * x + y * y + z * z)
        seen = z >= d * cfg[CFG.cam_cos] and cfg[CFG.cam_range] <= d <= cfg[CFG.cam_range + 1]
        if o == 0 and cfg[CFG.occlusion] > 0.0 and s[IS.grasped] != 0:
            seen = False
        for k in range(9):
            cam[n, slot, 9 * o + k] = (ob[at_p + k] if k < 3 else ob[at_R + k - 3]) if seen else 0.0
    lag = s[IS.latency]
    late = t < lag or (fs[FS.dropout] > 0.0 and _hash_unit(key, t, DROP_COMPONENT) < fs[FS.dropout])
    src = (t - lag) % C
    for o in range(2):
        at_p, at_R = _SEEN_BLOCKS[o]
        for k in range(9):
            v = 0.0 if late else cam[n, src, 9 * o + k]
            if k < 3:
                ob[at_p + k] = v
            else:
                ob[at_R + k - 3] = v


@_jit
def _grasp_slip(fs, s, cfg, dt, T_se, T_ec, fresh):  # pragma: no cover - numba
    """``perturb``'s grasp friction (run only with ``CFG.grasp_slip``): the held cube slides along x_e.

    Coulomb friction with reserve mu = fs[FS.friction] on a, the x_e rate of the filtered true
    gripper velocity: w = v_rel - a dt stops if |w| <= mu dt, else keeps w - mu dt sign(w).
    The cube's x_e in T_ec moves by v_rel dt; ``fresh`` (a reset) starts the filter from rest.
    """
    v_f = fs[FS.v_f : FS.v_f + 3]
    a_x = 0.0
    for i in range(3):
        v = 0.0 if fresh else (T_se[i, 3] - fs[FS.p_prev + i]) / dt
        dv = cfg[CFG.grasp_alpha] * (v - v_f[i])
        v_f[i] = v_f[i] + dv
        fs[FS.p_prev + i] = T_se[i, 3]
        a_x += T_se[i, 0] * (dv / dt)  # R^T a, its x entry
    if s[IS.grasped] == 0 or fresh:
        fs[FS.v_rel] = 0.0
        return
    w = fs[FS.v_rel] - a_x * dt
    mu = fs[FS.friction] * dt
    fs[FS.v_rel] = 0.0 if abs(w) <= mu else w - mu * np.sign(w)
    T_ec[0, 3] += fs[FS.v_rel] * dt


@_jit
def _put_row(ob, obs, n):  # pragma: no cover - numba
    """Obs[n] = ob, rounded to obs's dtype as ``astype`` rounds."""
    for k in range(OBS.size):
        obs[n, k] = ob[k]


@_jit
def _put_errors(T_se, Xd, xe, exact, xt, A, B, xerr, p):  # pragma: no cover - numba
    """Xerr[:, p] = X_err xe and xt = log6(T_se^-1 X_d), the true end effector's (xe if ``exact``)."""
    if exact:
        for k in range(6):
            xt[k] = xe[k]
    else:
        K.trans_inv_lane(T_se, A)
        K.mul44(A, Xd, B)
        K.log6_lane(B, xt)
    for k in range(6):
        xerr[0, p, k] = xe[k]
        xerr[1, p, k] = xt[k]


@_jit
def twist_span(a, f, cfg, ucmd, i0, i1):  # pragma: no cover - numba
    """``"twist"`` mode: ucmd[n] (9,) = ``pi_lane``'s solve of the scaled twist action a[n], clipped.

    A pass of its own, at the believed configuration, so the step kernel carries no solver.
    """
    buf = K.pi_work()
    st, geo = cfg[CFG.settings : CFG.settings + K.SET.size], cfg[CFG.geo : CFG.geo + K.GEO.size]
    for n in range(i0, i1):
        w = buf[0]
        for k in range(12):
            w.q[k] = f[n, FS.q_bel + k]
        for c in range(6):
            w.V[c] = min(max(a[n, c], -1.0), 1.0) * cfg[CFG.twist + c]
        for j in range(5):
            w.blocked[j] = False  # control._locked_lanes: no locked joints
        K.pi_lane(st, geo, K.PI_SOLVE, K.PI_SOLVE, w)
        for c in range(9):
            ucmd[n, c] = min(max(w.speeds[c], -st[K.SET.speed + c]), st[K.SET.speed + c])


# --- the engine step, named steps --------------------------------------------------------------


@_jit
def _command(a, ucmd_in, n, twist, limit, ac, ucmd):  # pragma: no cover - numba
    """Ac[:d] = the action of lane n clipped to [-1, 1]; ucmd (9,) = its commanded speeds, rad/s."""
    for c in range(a.shape[1]):
        ac[c] = min(max(a[n, c], -1.0), 1.0)
    for c in range(9):
        ucmd[c] = ucmd_in[n, c] if twist else ac[c] * limit[c]


@_jit
def _clamp(qf, qb, st, cfg, stopped):  # pragma: no cover - numba
    """Qb = qf with the arm joints stopped at their bounds (control.clamp_to_limits); returns contacts.

    A contact is a joint whose command overshot its bound by more than CFG.contact_tol.
    """
    contacts = 0
    for k in range(12):
        qb[k] = qf[k]
    for j in range(5):
        th = qf[3 + j]
        clipped = min(max(th, st[K.SET.lower + j]), st[K.SET.upper + j])
        stopped[j] = clipped != th
        qb[3 + j] = clipped
        if stopped[j] and abs(th - clipped) > cfg[CFG.contact_tol]:
            contacts += 1
    return contacts


@_jit
def _move(fs, s, key, q, cfg, st, geo, H0, limit, ucmd, w, stopped):  # pragma: no cover - numba
    """Lag, noise and speed limit, NextState with joint stops, the true chassis; returns contacts.

    q: the chunk's views (q_true, q_bel, u_act, slip, eff) of fs; w: scratch vectors.
    """
    q_true, q_bel, u_act, slip, eff = q
    normals, uniforms, u, qf, qb, inc = w
    dt = st[K.SET.dt]
    noisy = cfg[CFG.noise] > 0.0
    if noisy:
        hash_normal_lane(key, s[IS.steps], N_NOISE, uniforms, normals)
    actuate_lane(
        u_act, ucmd, fs[FS.beta], cfg[CFG.speed_noise], normals, noisy and cfg[CFG.speed_noise] > 0.0, u
    )
    for c in range(9):
        u[c] = min(max(u[c], -limit[c]), limit[c])
    K.next_state_lane(q_bel, u, dt, limit, geo, qf)
    contacts = _clamp(qf, qb, st, cfg, stopped)
    if cfg[CFG.exact] > 0.0:
        for k in range(3):
            qf[k] = qb[k]
    else:  # the floor sees slipped, noisy wheels; the odometry integrates the encoders
        noisy = noisy and cfg[CFG.chassis_noise] > 0.0
        gain = fs[FS.slip_gain]
        for c in range(4):  # slip grows with speed: s_i + k |u_i| / u_max (skipped without k)
            eff[c] = slip[c] + gain * abs(u[c]) / limit[c] if gain > 0.0 else slip[c]
        ground_lane(u, eff, dt, cfg[CFG.chassis_noise], normals, noisy, H0, cfg[CFG.inv_lw], inc)
        K.odometry_lane(q_true, inc, geo, qf)  # the old true chassis -> qf[0:3]
    for k in range(12):
        q_true[k] = qf[k] if k < 3 else qb[k]
        q_bel[k] = qb[k]
    for j in range(5):
        if stopped[j]:
            u[4 + j] = 0.0  # a joint stopped at its bound has stopped
    for c in range(9):
        u_act[c] = u[c]
    s[IS.steps] += 1
    return contacts


@_jit
def _cube(fs, s, cfg, grasp_tol, T_se, T_sc, T_ec, A):  # pragma: no cover - numba
    """The cube after the step (``cube_step``, gripper flags of rows t - 1 and t); returns the event.

    T_se is the true gripper pose; T_sc, T_ec (views of fs) are updated in place.
    """
    row = _rows(s)[0]
    g_prev = _SEG_GRIPPER[_segment(max(row - 1, 0), s)]
    g_now = _SEG_GRIPPER[_segment(row, s)]
    held = s[IS.grasped] != 0
    ev, height, now_held = K.cube_step(
        T_se, T_sc, T_ec, held, g_prev, g_now, grasp_tol, cfg[CFG.place + 2], A
    )
    s[IS.grasped] = 1 if now_held else 0
    if ev in (K.EV_RELEASED, K.EV_DROPPED):
        fs[FS.drop] = height
    s[IS.event] = ev
    return ev


@_jit
def _reference(wp, tw, n, s, ends, kind, fresh, Xd, Xdn, W, V, E, v):  # pragma: no cover - numba
    """Xd, Xdn = the reference poses of the lane's rows (``_rows``), from its plan copied into W, V.

    After a step (not ``fresh``) X_d is the stored X_d,next, bit for bit (its row is the previous
    step's next row), so one pose is computed per step.
    """
    for g in range(9):
        for i in range(4):
            for j in range(4):
                W[g, i, j] = wp[n, g, i, j]
    for g in range(8):
        for c in range(6):
            V[g, c] = tw[n, g, c]
    row, nrow = _rows(s)
    if fresh:
        K.reference_pose_lane(W, V, ends, kind[0], kind[1], row, Xd, E, v)
    else:
        for i in range(4):
            for j in range(4):
                Xd[i, j] = Xdn[i, j]
    K.reference_pose_lane(W, V, ends, kind[0], kind[1], nrow, Xdn, E, v)


@_jit
def _reward(cfg, w6, xt, captured, success, failure, contacts, ac, d, t7):  # pragma: no cover - numba
    """T7 = (reward, the six dense terms): their sum (``rewards``), or the sparse reward (terms 0)."""
    t6 = t7[1:7]
    if cfg[CFG.dense] > 0.0:
        dense_terms_lane(xt, captured, success, failure, contacts, ac, d, w6, t6)
        r = 0.0
        for k in range(6):
            r = r + t6[k]  # the reward: its terms added in rewards.TERM_NAMES order
        t7[T_REWARD] = r
    else:
        for k in range(6):
            t6[k] = 0.0
        t7[T_REWARD] = 1.0 if success else 0.0


@_jit
def _outcome(s, ev, contacts, placed, n, flags, counts, event):  # pragma: no cover - numba
    """Success, failure, termination and truncation of lane n after its step; returns success, failure.

    placed: the cube lies within the place tolerance of the goal.
    """
    t = s[IS.steps]
    failure = ev in (K.EV_CLOSED_ON_NOTHING, K.EV_DROPPED)
    if ev == K.EV_CAPTURED:
        s[IS.released] = 0
    elif ev == K.EV_RELEASED:
        s[IS.released] = 1
    grasped = s[IS.grasped] != 0
    success = t >= s[IS.rows] - 1 and not grasped and s[IS.released] != 0 and placed
    terminated = success or failure
    s[IS.contacts] += contacts
    flags[B_TERMINATED, n] = terminated
    flags[B_TRUNCATED, n] = (not terminated) and t >= s[IS.max_steps]
    flags[B_SUCCESS, n] = success
    flags[B_FAILURE, n] = failure
    flags[B_GRASPED, n] = grasped
    counts[0, n] = contacts
    counts[1, n] = s[IS.contacts]
    event[n] = ev
    return success, failure


STEP, RESET, OBSERVE = 0, 1, 2
"""step_span's modes: a step; the observation after a reset (reference poses and X_err measured
from a zero integral, stored); the observation of the stored state (nothing changes)."""


@_jit
def step_span(
    lanes, mode, a, ucmd_in, f, it, key, wp, tw, cfg, cam, obs, xerr, terms, flags, counts, event, i0, i1
):  # pragma: no cover
    """Advance (``STEP``) or observe (``RESET``, ``OBSERVE``) lanes[p], i0 <= p < i1, as named steps.

    _command (actions -> commanded speeds) -> _move (lag, noise, NextState with joint stops, the
    true chassis) -> _cube (on the true gripper) -> _reference (X_d, X_d,next) -> X_err and the
    integral -> _outcome and _reward -> _observe_lane -> _camera. Row p of obs (k, OBS.size,
    float64 or float32) and xerr (2, k, 6: believed, true X_err) belongs to lane lanes[p]. Used by
    ``STEP`` only (else any arrays of their dtype and ndim): a (N, d) actions; ucmd_in (N, 9) the
    ``"twist"`` mode's speeds from ``twist_span``; out terms (7, N) reward and the dense terms,
    flags (5, N) bool ``B_*``, counts (2, N) contacts this step and in total, event (N,) int8.
    cam: (N, C, 18) the lanes' rings of past camera frames (``_camera``), or None for an id with
    neither the camera's limits nor a grasp slip: numba prunes a ``cam is not None`` branch from
    that specialisation, so the other ids never compile ``_camera`` and ``_grasp_slip``.
    """
    fs, s, m44 = np.zeros(FS.size), np.zeros(IS.size, dtype=np.int64), np.zeros((5, 4, 4))
    mats, pts = np.zeros((6, 4, 4)), np.zeros((3, 3))
    vecs, stopped = np.zeros((12, 12)), np.zeros(5, dtype=np.bool_)
    ob, W, V = np.zeros(OBS.size), np.zeros((9, 4, 4)), np.zeros((8, 6))
    q_true, q_bel = fs[FS.q_true : FS.q_true + 12], fs[FS.q_bel : FS.q_bel + 12]
    q = (q_true, q_bel, fs[FS.u : FS.u + 9], fs[FS.slip : FS.slip + 4], np.zeros(4))  # _move's views
    th_true, th_bel = fs[FS.q_true + 3 : FS.q_true + 8], fs[FS.q_bel + 3 : FS.q_bel + 8]
    goal = fs[FS.goal : FS.goal + 3]
    T_sc, T_ec, T_sg, Xd, Xdn = m44[0], m44[1], m44[2], m44[3], m44[4]  # _M44's order
    X, T_se, T0e, E, A, B = mats[0], mats[1], mats[2], mats[3], mats[4], mats[5]
    integral, x_err = fs[FS.integral : FS.integral + 6], fs[FS.X_err : FS.X_err + 6]
    w = (vecs[0], vecs[1], vecs[2], vecs[3], vecs[4], vecs[5])
    ac, ucmd, xe, xt, t7, v6 = vecs[6], vecs[7], vecs[8], vecs[9], vecs[10], vecs[11]
    geo, st = cfg[CFG.geo : CFG.geo + K.GEO.size], cfg[CFG.settings : CFG.settings + K.SET.size]
    limit, ends = st[K.SET.speed : K.SET.speed + 9], s[IS.ends : IS.ends + _N_SEG]
    H0, w6 = cfg[CFG.H0 : CFG.H0 + 12], cfg[CFG.weights : CFG.weights + 6]
    grasp_tol, place_tol = cfg[CFG.grasp : CFG.grasp + 4], cfg[CFG.place : CFG.place + 2]
    exact, twist, d = cfg[CFG.exact] > 0.0, cfg[CFG.twist_mode] > 0.0, a.shape[1]
    kind = (int(cfg[CFG.cartesian]), int(cfg[CFG.quintic]))  # reference_pose_lane's plan kind
    dt, ilim = st[K.SET.dt], st[K.SET.ilimit]
    ev, contacts = K.EV_NONE, 0
    camera, slips = cfg[CFG.camera] > 0.0, cfg[CFG.grasp_slip] > 0.0
    for p in range(i0, i1):
        n = lanes[p]
        _copy_lane(f, it, n, fs, s, m44, True)
        if mode == STEP:
            _command(a, ucmd_in, n, twist, limit, ac, ucmd)
            contacts = _move(fs, s, key[n], q, cfg, st, geo, H0, limit, ucmd, w, stopped)
        K.arm_fk_lane(th_true, geo, T0e, pts)  # the cube follows the TRUE gripper
        K.ee_from_arm(q_true, geo, T0e, T_se, A, B)
        if cam is not None and mode != OBSERVE and slips:
            _grasp_slip(fs, s, cfg, dt, T_se, T_ec, mode == RESET)
        if mode == STEP:
            ev = _cube(fs, s, cfg, grasp_tol, T_se, T_sc, T_ec, A)
        if exact:
            K.copy44(T_se, X)
        else:
            K.arm_fk_lane(th_bel, geo, T0e, pts)
            K.ee_from_arm(q_bel, geo, T0e, X, A, B)
        if mode == OBSERVE:  # the stored X_err
            for k in range(6):
                xe[k] = x_err[k]
        else:
            _reference(wp, tw, n, s, ends, kind, mode == RESET, Xd, Xdn, W, V, E, v6)
            if mode == RESET:
                integral[:] = 0.0
            K.pose_error_lane(X, Xd, integral, dt, ilim, xe, integral, A, B)  # the policy makes the twist
            for k in range(6):
                x_err[k] = xe[k]
        _put_errors(T_se, Xd, xe, exact, xt, A, B, xerr, p)
        if mode == STEP:
            placed = K.place_within(T_sc, goal, place_tol)
            success, failure = _outcome(s, ev, contacts, placed, n, flags, counts, event)
            _reward(cfg, w6, xt, ev == K.EV_CAPTURED, success, failure, contacts, ac, d, t7)
            for k in range(7):
                terms[k, n] = t7[k]
        _observe_lane(fs, s, T_se, X, Xd, Xdn, T_sc, T_sg, ob, A)
        if cam is not None and camera:
            _camera(fs, s, key[n], cfg, ob, cam, n)
        _put_row(ob, obs, p)
        _copy_lane(f, it, n, fs, s, m44, False)


@_jit
def reference_rows(wp, tw, it, cfg, lanes, rows, out):  # pragma: no cover - numba
    """Out (k, 4, 4) = the reference pose of lanes[a] at rows[a] (clamped to its last row)."""
    E, v = np.zeros((4, 4)), np.zeros(6)
    ends = np.zeros(_N_SEG, dtype=np.int64)
    cartesian, quintic = int(cfg[CFG.cartesian]), int(cfg[CFG.quintic])
    for a in range(lanes.shape[0]):
        n = lanes[a]
        for k in range(_N_SEG):
            ends[k] = it[n, IS.ends + k]
        K.reference_pose_lane(wp[n], tw[n], ends, cartesian, quintic, rows[a], out[a], E, v)


# --- the batched PI policy -----------------------------------------------------------------------


@_jit
def previous_integral_lane(integral, X_err, dt, out):  # pragma: no cover - numba
    """Out = p with p + X_err dt == integral exactly, entry by entry (``policy.previous_integral``)."""
    for k in range(integral.shape[0]):
        e = X_err[k] * dt
        p = integral[k] - e
        for _ in range(_ULP_STEPS):
            acc = p + e
            if acc == integral[k]:
                break
            p = np.nextafter(p, np.inf if acc < integral[k] else -np.inf)
        out[k] = p


PI_ACTION, PI_TWIST, PI_SPEEDS = 0, 1, 2
"""pi_span's outputs: the normalised action, the PI twist V, or the speeds of given twists."""


@_jit
def _read_obs(o, n, X, Xd, Xdn, integ, xe):  # pragma: no cover - numba
    """X, X_d, X_d,next (4, 4), the integral and X_err (6,) of observation o[n] (``_put_poses`` reversed)."""
    for p, T in enumerate((X, Xd, Xdn)):
        at_R, at_p = _POSE_BLOCKS[p]
        for i in range(3):
            for j in range(3):
                T[i, j] = o[n, at_R + 3 * i + j]
            T[i, 3] = o[n, at_p + i]
        T[3, 0], T[3, 1], T[3, 2], T[3, 3] = 0.0, 0.0, 0.0, 1.0
    for k in range(6):
        integ[k] = o[n, OBS.integral_w + k]
        xe[k] = o[n, OBS.X_err_w + k]


@_jit
def pi_span(o, pcfg, mode, V_in, out, i0, i1):  # pragma: no cover - numba
    """The FF+PI command of observations o (N, OBS.size) float64, lanes i0 <= n < i1, into out.

    ``pi_lane`` from its feedback stage on the observed poses and the recovered previous
    integral. mode: PI_ACTION (out (N, d): the twist or speeds over the action scale, clipped to
    [-1, 1]), PI_TWIST (out (N, 6) the twists V) or PI_SPEEDS (out (N, 9) the unclipped speeds
    of the twists V_in (N, 6), rad/s, at the observed arm joints). pcfg: (POL.size,) settings.
    """
    buf = K.pi_work()
    integ, xe = np.zeros(6), np.zeros(6)
    st, geo = pcfg[POL.settings : POL.settings + K.SET.size], pcfg[POL.geo : POL.geo + K.GEO.size]
    for k in range(36):  # copies, not reshaped views (step_span)
        buf[0].Kp[k // 6, k % 6] = pcfg[POL.Kp + k]
        buf[0].Ki[k // 6, k % 6] = pcfg[POL.Ki + k]
    solve = mode == PI_SPEEDS or (mode == PI_ACTION and pcfg[POL.twist] == 0.0)
    first = K.PI_SOLVE if mode == PI_SPEEDS else K.PI_FEEDBACK
    last = K.PI_SOLVE if solve else K.PI_FEEDBACK
    for n in range(i0, i1):
        w = buf[0]
        if mode == PI_SPEEDS:
            for k in range(6):
                w.V[k] = V_in[n, k]
        else:
            _read_obs(o, n, w.X[:], w.X_d[:], w.X_d_next[:], integ, xe)
            previous_integral_lane(integ, xe, st[K.SET.dt], w.integral[:])
        if solve:  # chassis and wheels enter neither J_e nor the joint limits
            for j in range(5):
                w.q[3 + j] = o[n, OBS.arm + j]
                w.blocked[j] = False  # control._locked_lanes: no locked joints
        K.pi_lane(st, geo, first, last, w)
        for c in range(out.shape[1]):
            cmd = w.speeds[c] if solve else w.V[c]
            out[n, c] = cmd if mode != PI_ACTION else min(max(cmd / pcfg[POL.scale + c], -1.0), 1.0)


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
