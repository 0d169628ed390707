"""Task-space feedforward + PI control and the twist-to-speeds solve with joint limits.

The controller of capstone Milestone 3 (MR eq. 11.16 in the end-effector frame):

    X_err = log(X^-1 X_d),  V_d = log(X_d^-1 X_d,next) / dt,
    V = [Ad(X^-1 X_d)] V_d + Kp X_err + Ki * integral(X_err dt),

then speeds = pinv(J_e) V, wheels first. Joint limits are handled by zeroing the J_e column of a
joint and solving again (capstone wiki), with three selectable methods:

- ``"directional"`` (default): a joint is blocked only while the command would carry it past a
  bound *and* moves it outward; it then travels exactly to the bound and the rest of the twist is
  re-solved without it. A joint on or past a bound whose command points back inside is free, so
  the arm never locks.
- ``"seed"``: the original capstone-report method, reproduced on purpose: predict the next state,
  zero the column of every joint that would be outside its bounds (whatever the direction), solve
  again, up to 10 passes. A joint that is outside its bounds can never move again: its predicted
  state is always outside, its column always zero ("locked at the limit").
- ``"none"``: no joint limits.

All functions accept leading batch dimensions, broadcast against each other; gains, limits and
the speed limit are shared across the batch. The math lives in the numba kernels of
:mod:`youbot_env.core._kernels`; the functions here validate (once per call, on the whole batch)
and reshape.

Raises (every public function and class):
    TypeError: None, strings, bools or objects for numbers; ``limits``, ``solver`` or ``controller``
        not of their classes; ``Solver.scale_speeds`` not a bool.
    ValueError: a shape other than documented (``pinv``: J of >= 2 dimensions; ``pi_rollout``:
        poses (N >= 2, 4, 4)), NaN or inf; a pose not in SE(3) within ``validate.POSE_TOL`` = 1e-6
        (rotation orthonormal, det +1, last row 0 0 0 1); gains not a scalar, 6 values or 6x6, or
        with a negative diagonal; ``dt`` <= 0; speed and integral limits outside (0, inf] (a
        ``Controller``'s speed limit finite); ``rcond`` outside [0, 1] (a ``Controller``'s in
        (0, 1)); ``max_passes`` not an int >= 1; ``method`` not in ``JOINT_LIMIT_METHODS``;
        ``Solver.wheel_weight`` <= 0, ``posture_gain`` < 0. The message names the argument, what it
        got and what is allowed.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from functools import lru_cache
from typing import Any, Literal, NamedTuple, get_args

import numpy as np
from numpy.typing import NDArray

from youbot_env.core import _kernels as K
from youbot_env.core import validate as checks
from youbot_env.core.kinematics import geometry_vector
from youbot_env.core.params import (
    ARM,
    GEOMETRY,
    JOINT_LIMITS,
    N_ARM,
    N_CONFIG,
    N_CONTROLS,
    SPEED_LIMIT,
    JointLimits,
)

Array = NDArray[np.float64]

JointLimitMethod = Literal["directional", "seed", "none"]
JOINT_LIMIT_METHODS: tuple[str, ...] = get_args(JointLimitMethod)
_METHOD_CODE = {"directional": K.METHOD_DIRECTIONAL, "seed": K.METHOD_SEED, "none": K.METHOD_NONE}

PINV_RCOND: float = 1e-3
"""Relative pseudo-inverse cut-off: singular values below ``PINV_RCOND * sigma_max`` count as zero.

``sigma_max`` of J_e is about 1, and the wheel columns give singular values of only 0.012-0.025,
so 1e-2 would silently drop the chassis (shared/capstone.md); 1e-3 keeps it and still discards
the exact zeros left by blocked joints and near-singular arm directions.
"""

MAX_PASSES: int = 10
"""Re-solves per step for joint limits (the capstone report's number)."""

NOMINAL_POSTURE: tuple[float, float, float, float, float] = (0.0, -0.9, -1.7, -0.14, 0.0)
"""Arm posture J1..J5 (rad) the improved controller's null-space term pulls towards.

It is the arm at the nominal grasp (gripper 22.5 deg from vertical at the cube centre, 0.025 m),
mid-range in every joint of the limit table, so the arm arrives at each grasp and release
with room to spare instead of drifting to a stretched or folded posture.
"""


class ControlOutput(NamedTuple):
    """Result of ``feedback_control``.

    Attributes:
        V: (..., 6) commanded body twist of {e} (omega; v), rad/s and m/s, in {e}.
        X_err: (..., 6) error twist log(X^-1 X_d) in {e}, rad and m.
        integral: (..., 6) the updated running integral of X_err, rad s and m s.
        V_d: (..., 6) feedforward reference twist in {e_d}, rad/s and m/s.
    """

    V: Array
    X_err: Array
    integral: Array
    V_d: Array


class SpeedsResult(NamedTuple):
    """Result of ``twist_to_speeds``.

    Attributes:
        speeds: (..., 9) wheel speeds u1..u4 then joint speeds, rad/s (not yet speed-limited).
        blocked: (..., 5) bool, the arm joints whose J_e column ended up zeroed this step.
        passes: number of solves used (1 when no joint limit was touched).
    """

    speeds: Array
    blocked: NDArray[np.bool_]
    passes: int


@dataclass(frozen=True)
class Solver:
    """How ``twist_to_speeds`` turns a twist into speeds, beyond the joint-limit method.

    ``PLAIN`` (the default) is the capstone's: speeds = pinv(J_e) V. ``IMPROVED`` adds three
    standard remedies for what the capstone report saw go wrong:

    - a weighted pseudo-inverse: the wheel columns count ``wheel_weight`` times, so the chassis,
      not a stretched or folded arm, takes the large motions (a wheel turn moves {e} only ~0.02 m
      per rad, which an unweighted minimum-norm solve treats as expensive);
    - a null-space term (I - J^+ J) z with z = -posture_gain (theta - posture) that pulls the arm
      towards ``posture`` without changing the end-effector twist;
    - ``scale_speeds``: when a speed exceeds its limit the whole vector is scaled down, which keeps
      the twist's direction (NextState's elementwise clip bends it), and the null-space term only
      gets what is left of the speed budget.

    Attributes:
        wheel_weight: weight of the wheel columns (1: plain pinv), > 0.
        posture_gain: null-space posture gain, 1/s (0: off), >= 0.
        posture: (5,) arm posture J1..J5 the null-space term pulls towards, rad.
        scale_speeds: scale the speed vector into the speed limit.
    """

    wheel_weight: float = 1.0
    posture_gain: float = 0.0
    posture: tuple[float, float, float, float, float] = NOMINAL_POSTURE
    scale_speeds: bool = False

    def __post_init__(self) -> None:
        checks.number(self.wheel_weight, "wheel_weight", low=0.0, open_low=True)
        checks.number(self.posture_gain, "posture_gain", low=0.0)
        checks.instance(self.scale_speeds, "scale_speeds", (bool, np.bool_))
        posture = checks.array(self.posture, "posture", (N_ARM,), batch=False)
        object.__setattr__(self, "posture", tuple(float(x) for x in posture))


PLAIN = Solver()
"""The capstone's solve: plain pinv(J_e), no posture term, no speed scaling."""
IMPROVED = Solver(wheel_weight=5.0, posture_gain=3.0, scale_speeds=True)
"""The default of ``simulate.Controller``: weighted pinv (wheels x5), posture pull 3/s, scaling."""


def gain_matrix(gain: object, name: str) -> Array:
    """Turn a scalar, 6 diagonal values or a 6x6 matrix into a (6, 6) gain matrix.

    Args:
        gain: scalar, (6,) diagonal or (6, 6) matrix, each entry finite and >= 0 on the diagonal.
        name: parameter name for error messages ("Kp", "Ki").

    Returns:
        (6, 6) float64 matrix, ordered (omega; v) like the twists.
    """
    plain = isinstance(gain, (int, float)) and not isinstance(gain, bool)
    a = np.float64(gain) if plain else checks.array(gain, name, ())
    if a.ndim == 0:
        a = np.full(6, float(a))
    if a.shape == (6,):
        a = np.diag(a)
    if a.shape != (6, 6):
        raise ValueError(f"{name} must be a scalar, 6 values or a 6x6 matrix, got shape {a.shape}")
    a = checks.as_array(a, name, (6, 6), batch=False)
    if np.any(np.diag(a) < 0):
        raise ValueError(f"{name} diagonal entries must be >= 0, got {np.diag(a)}")
    return a


class PIStep(NamedTuple):
    """Result of ``pi_step``.

    Attributes:
        speeds, blocked: as in ``SpeedsResult``.
        X_err, integral, V, V_d: as in ``ControlOutput``.
    """

    speeds: Array
    X_err: Array
    integral: Array
    V: Array
    V_d: Array
    blocked: NDArray[np.bool_]


def _gain(gain: Array, name: str) -> Array:
    """A (6, 6) gain as the C-contiguous writable float64 array the kernels take."""
    a = gain if type(gain) is np.ndarray and gain.dtype == np.float64 else np.asarray(gain, dtype=np.float64)
    if a.shape != (6, 6):
        raise ValueError(f"{name} must be a (6, 6) matrix (see gain_matrix), got shape {a.shape}")
    flags = a.flags
    if not (flags.c_contiguous and flags.writeable):
        a = np.array(a, order="C")
    return a


@lru_cache(maxsize=64)
def _packed_settings(
    limits: JointLimits,
    speed_limit: float | Array,
    dt: float,
    method: str,
    rcond: float,
    max_passes: int,
    solver: Solver,
    integral_limit: float,
) -> Array:
    """The packed (``_kernels.S.size``,) settings of checked arguments, ``_kernels.SETTINGS_LAYOUT``."""
    return K.pack(
        K.SETTINGS_LAYOUT,
        lower=limits.lower,
        upper=limits.upper,
        speed=K.speed_vector(speed_limit),
        dt=float(dt),
        rcond=float(rcond),
        method=_METHOD_CODE[method],
        passes=int(max_passes),
        weight=solver.wheel_weight,
        posture_gain=solver.posture_gain,
        posture=solver.posture,
        scale=float(solver.scale_speeds),
        ilimit=float(integral_limit),
    )


def feedback_control(
    X: Array,
    X_d: Array,
    X_d_next: Array,
    Kp: Array,
    Ki: Array,
    integral: Array,
    dt: float,
    integral_limit: float = np.inf,
) -> ControlOutput:
    """Feedforward plus PI task-space control (capstone Milestone 3, MR eq. 11.16).

    The default is the capstone's plain one on purpose (no anti-windup); ``Controller`` uses the improved one.

    Args:
        X: (..., 4, 4) current end-effector pose T_se.
        X_d: (..., 4, 4) reference pose now.
        X_d_next: (..., 4, 4) reference pose one step ``dt`` later.
        Kp: (6, 6) proportional gain, 1/s.
        Ki: (6, 6) integral gain, 1/s^2.
        integral: (..., 6) running integral of X_err before this step.
        dt: time step, s, > 0.
        integral_limit: the updated integral is clipped to +-integral_limit per component
            (anti-windup: a long blocked or saturated stretch cannot wind it up); inf: off; > 0.

    Returns:
        ControlOutput with the twist V in {e}, X_err, the updated integral and V_d.

    Example (Milestone 3, Kp = Ki = 0): V_d = (0, 0, 0, 20, 0, 10) and
    V = [Ad(X^-1 X_d)] V_d = (0, 0, 0, 21.409, 0, 6.455).
    """
    X, X_d, X_d_next = checks.transforms(X=X, X_d=X_d, X_d_next=X_d_next)
    integral = checks.array(integral, "integral", (6,))
    Kp, Ki = _gain_arg(Kp, "Kp"), _gain_arg(Ki, "Ki")
    dt = checks.number(dt, "dt", low=0.0, open_low=True)
    integral_limit = checks.limit(integral_limit, "integral_limit")
    checks.batch_shapes(
        X=X.shape[:-2], X_d=X_d.shape[:-2], X_d_next=X_d_next.shape[:-2], integral=integral.shape[:-1]
    )
    X_d_lanes, X_d_next_lanes = K.lanes(X_d, (4, 4), "X_d"), K.lanes(X_d_next, (4, 4), "X_d_next")
    V_d_batch = np.broadcast_shapes(X_d_lanes[1], X_d_next_lanes[1])  # V_d keeps this shape
    (X, X_d, X_d_next, integral), batch = K.broadcast_lanes(
        K.lanes(X, (4, 4), "X"), X_d_lanes, X_d_next_lanes, K.lanes(integral, (6,), "integral")
    )
    out = np.empty((4, X.shape[0], 6))
    K.feedback_control_all(X, X_d, X_d_next, Kp, Ki, integral, float(dt), float(integral_limit), out)
    V, X_err, integral_next, V_d = (K.shaped(o, batch) for o in out)
    lead = V_d.ndim - 1 - len(V_d_batch)  # undo the broadcast of V_d's batch dims up from V_d_batch
    if lead or V_d.shape[:-1] != V_d_batch:
        index = (0,) * lead + tuple(slice(None) if b != 1 else slice(0, 1) for b in V_d_batch)
        V_d = np.ascontiguousarray(V_d[index])
    return ControlOutput(V=V, X_err=X_err, integral=integral_next, V_d=V_d)


def _gain_arg(gain: Any, name: str) -> Array:
    """A gain argument checked as a finite (6, 6) real matrix, as ``_gain`` hands it to the kernels."""
    return _gain(checks.array(gain, name, (6, 6), batch=False), name)


def _solve_settings(
    dt: Any,
    limits: Any,
    method: Any,
    speed_limit: Any,
    rcond: Any,
    max_passes: Any,
    solver: Any,
    integral_limit: Any = np.inf,
) -> Array:
    """The shared arguments of ``twist_to_speeds`` and ``pi_step``, checked and packed (``_settings``)."""
    dt = checks.number(dt, "dt", low=0.0, open_low=True)
    limits = checks.instance(limits, "limits", JointLimits)
    method = checks.choice(method, "method", JOINT_LIMIT_METHODS)
    speed_limit = checks.limits(speed_limit, "speed_limit", N_CONTROLS)
    rcond = checks.number(rcond, "rcond", low=0.0, high=1.0)
    max_passes = checks.integer(max_passes, "max_passes", low=1)
    solver = checks.instance(solver, "solver", Solver)
    integral_limit = checks.limit(integral_limit, "integral_limit")
    args = (limits, speed_limit, dt, method, rcond, max_passes, solver, integral_limit)
    try:
        return _packed_settings(*args)
    except TypeError:  # an unhashable (array) speed limit: not cached
        return _packed_settings.__wrapped__(*args)


def pinv(J: Array, rcond: float = PINV_RCOND) -> Array:
    """Batched pseudo-inverse with the relative cut-off ``rcond`` (see ``PINV_RCOND``).

    Equals ``numpy.linalg.pinv(J, rcond=rcond)`` to rounding, rank-deficient matrices and zeroed
    columns included (``_kernels._pinv_body``).

    Args:
        J: (..., m, n) matrices, finite.
        rcond: singular values below ``rcond * sigma_max`` are treated as zero, in [0, 1].

    Returns:
        (..., n, m) Moore-Penrose pseudo-inverses.
    """
    a = checks.array(J, "J", ())
    rcond = checks.number(rcond, "rcond", low=0.0, high=1.0)
    if a.ndim < 2:
        raise ValueError(f"J must have shape (..., m, n), got {a.shape}")
    m, n = a.shape[-2:]
    wide = m <= n  # the kernel wants m <= n; pinv(J^T) = pinv(J)^T
    lanes, batch = K.lanes(a if wide else np.swapaxes(a, -1, -2), (m, n) if wide else (n, m), "J")
    out = np.empty((lanes.shape[0], lanes.shape[2], lanes.shape[1]))
    K.pinv_all(lanes, float(rcond), out)
    out = K.shaped(out, batch)
    return out if wide else np.swapaxes(out, -1, -2)


def twist_to_speeds(
    config: Array,
    V: Array,
    J_e: Array,
    dt: float,
    *,
    limits: JointLimits = JOINT_LIMITS,
    method: JointLimitMethod = "directional",
    speed_limit: float | Array = np.inf,
    rcond: float = PINV_RCOND,
    max_passes: int = MAX_PASSES,
    solver: Solver = PLAIN,
    locked: NDArray[np.bool_] | None = None,
) -> SpeedsResult:
    """Solve J_e speeds = V for wheel and joint speeds, honouring joint limits.

    Each pass solves with the columns of the blocked joints removed, predicts the joint angles
    after ``dt`` (with the speeds clipped to ``speed_limit`` as ``next_state`` will clip them),
    and blocks the joints the method says must not move (see the module docstring).
    The defaults are the capstone's plain ones on purpose; ``Controller`` uses the improved ones.

    Args:
        config: (..., 12) current configuration.
        V: (..., 6) commanded body twist of {e}.
        J_e: (..., 6, 9) Jacobian at ``config``.
        dt: step the speeds will be applied for, s.
        limits: joint bounds, rad.
        method: ``"directional"``, ``"seed"`` or ``"none"``.
        speed_limit: the elementwise bound ``next_state`` will apply, rad/s: a scalar or (9,)
            (the joints use entries 4..8).
        rcond: pseudo-inverse cut-off.
        max_passes: maximum number of solves per step.
        solver: weighted pinv / posture / speed-scaling options (``PLAIN`` or ``IMPROVED``).
        locked: (..., 5) bool, for ``"seed"`` only: the joints zeroed at earlier steps, which the
            seed method keeps zeroed (pass the previous step's ``blocked``).

    Returns:
        SpeedsResult(speeds (..., 9), blocked (..., 5), passes).
    """
    settings = _solve_settings(dt, limits, method, speed_limit, rcond, max_passes, solver)
    config, V = checks.array(config, "config", (N_CONFIG,)), checks.array(V, "V", (6,))
    J_e = checks.array(J_e, "J_e", (6, N_CONTROLS))
    checks.batch_shapes(config=config.shape[:-1], V=V.shape[:-1], J_e=J_e.shape[:-2])
    (q, V, J), batch = K.broadcast_lanes(
        K.lanes(config, (N_CONFIG,), "config"), K.lanes(V, (6,), "V"), K.lanes(J_e, (6, N_CONTROLS), "J_e")
    )
    n = q.shape[0]
    speeds = np.empty((n, N_CONTROLS))
    blocked = _locked_lanes(locked, n, method)
    passes = K.twist_to_speeds_all(q, V, J, settings, speeds, blocked)
    return SpeedsResult(K.shaped(speeds, batch), K.shaped(blocked, batch), int(passes))


def _locked_lanes(locked: Any, n: int, method: str) -> NDArray[np.bool_]:
    """``locked`` checked; the (n, 5) blocked buffer the kernels fill, for the seed starting as ``locked``."""
    locked = None if locked is None else checks.flags(locked, "locked", (N_ARM,))
    if locked is None or method != "seed":
        return np.zeros((n, N_ARM), dtype=np.bool_)
    return np.array(np.broadcast_to(locked.reshape(-1, N_ARM), (n, N_ARM)), order="C")


_PI_FIELDS = tuple((getattr(K.PI_OUT, f), K.PI_OUTPUT[f].shape[0]) for f in K.PI_OUTPUT.names)
"""(offset, width) of pi_step's outputs in its flat buffer, ``PIStep`` order."""


def pi_step(
    config: Array,
    integral: Array,
    X_d: Array,
    X_d_next: Array,
    dt: float,
    Kp: Array,
    Ki: Array,
    *,
    limits: JointLimits = JOINT_LIMITS,
    method: JointLimitMethod = "directional",
    speed_limit: float | Array = np.inf,
    rcond: float = PINV_RCOND,
    max_passes: int = MAX_PASSES,
    solver: Solver = PLAIN,
    integral_limit: float = np.inf,
    locked: NDArray[np.bool_] | None = None,
) -> PIStep:
    """One FF+PI control step, fused: X = ee_pose(config), feedback_control, J_e, twist_to_speeds.

    The same numbers as calling those four functions in turn (capstone geometry), in one kernel
    call for the whole batch.
    The defaults are the capstone's plain ones on purpose; ``Controller`` uses the improved ones.

    Args:
        config: (..., 12) current configuration.
        integral: (..., 6) running integral of X_err before this step.
        X_d: (..., 4, 4) reference pose now.
        X_d_next: (..., 4, 4) reference pose one step ``dt`` later.
        dt: control period, s.
        Kp: (6, 6) proportional gain, 1/s (build it with ``gain_matrix``).
        Ki: (6, 6) integral gain, 1/s^2.
        limits: joint bounds, rad.
        method: joint-limit method, ``"directional"``, ``"seed"`` or ``"none"``.
        speed_limit: the elementwise bound ``next_state`` will apply, rad/s: a scalar or (9,).
        rcond: pseudo-inverse cut-off.
        max_passes: maximum number of solves per step.
        solver: weighted pinv / posture / speed-scaling options (``PLAIN`` or ``IMPROVED``).
        integral_limit: clip of the updated integral per component (see ``feedback_control``).
        locked: (..., 5) bool, for ``"seed"`` only: the joints zeroed at earlier steps.

    Returns:
        PIStep(speeds, X_err, integral, V, V_d, blocked) in the broadcast batch shape of the inputs.
    """
    settings = _solve_settings(dt, limits, method, speed_limit, rcond, max_passes, solver, integral_limit)
    config, integral = checks.array(config, "config", (N_CONFIG,)), checks.array(integral, "integral", (6,))
    X_d, X_d_next = checks.transforms(X_d=X_d, X_d_next=X_d_next)
    Kp, Ki = _gain_arg(Kp, "Kp"), _gain_arg(Ki, "Ki")
    checks.batch_shapes(
        config=config.shape[:-1],
        integral=integral.shape[:-1],
        X_d=X_d.shape[:-2],
        X_d_next=X_d_next.shape[:-2],
    )
    inputs, batch = K.broadcast_lanes(
        K.lanes(config, (N_CONFIG,), "config"),
        K.lanes(integral, (6,), "integral"),
        K.lanes(X_d, (4, 4), "X_d"),
        K.lanes(X_d_next, (4, 4), "X_d_next"),
    )
    n = inputs[0].shape[0]
    buf = np.empty(K.PI_OUT.size * n)
    blocked = _locked_lanes(locked, n, method)
    K.run_chunks(K.pi_step_span, n, *inputs, Kp, Ki, settings, geometry_vector(GEOMETRY), buf, blocked)
    if not batch:  # one lane: the flat buffer's fields are already (9,) and (6,) slices
        return PIStep(*(buf[o : o + w] for o, w in _PI_FIELDS), blocked[0])
    outputs = (buf[o * n : (o + w) * n].reshape((*batch, w)) for o, w in _PI_FIELDS)
    return PIStep(*outputs, blocked.reshape((*batch, N_ARM)))


class PIRun(NamedTuple):
    """A whole FF+PI run (``pi_rollout``).

    Attributes:
        configs: (N, 12) configurations; configs[0] is the initial one.
        X_err: (N - 1, 6) error twist of each step.
        blocked: (N - 1, 5) bool, the joints whose J_e column was zeroed at each step.
        passes: the largest number of twist_to_speeds solves in a step.
    """

    configs: Array
    X_err: Array
    blocked: NDArray[np.bool_]
    passes: int


def pi_rollout(config0: Array, poses: Array, controller: Controller, dt: float) -> PIRun:
    """Track reference poses from config0: per step ``control_step``, then ``next_state``, in one call.

    Step i tracks poses[i] -> poses[i + 1] from configs[i] with the running integral (zero at
    the start; the seed method keeps the joints it locked) and writes configs[i + 1] by NextState
    with the controller's speed limit: the numbers of a Python loop of ``control_step`` and
    ``kinematics.next_state`` (the same lane functions, ``_kernels.pi_lane``), bit for bit.

    Args:
        config0: (12,) initial configuration.
        poses: (N, 4, 4) reference poses of {e} in {s}, one every ``dt``, N >= 2 (not re-checked
            for SE(3): a reference from ``trajectory`` is).
        controller: gains and joint-limit settings.
        dt: control period, s.
    """
    checks.instance(controller, "controller", Controller)
    q0 = np.array(checks.as_array(config0, "config0", (N_CONFIG,), batch=False), dtype=np.float64)
    T = np.ascontiguousarray(poses, dtype=np.float64)
    if T.ndim != 3 or T.shape[1:] != (4, 4) or len(T) < 2:
        raise ValueError(f"poses must have shape (N >= 2, 4, 4), got {T.shape}")
    n = len(T)
    configs, X_err = np.empty((n, N_CONFIG)), np.empty((n - 1, 6))
    blocked = np.zeros((n - 1, N_ARM), dtype=bool)
    Kp, Ki, settings = _gain(controller.Kp, "Kp"), _gain(controller.Ki, "Ki"), controller.settings(dt)
    passes = K.pi_rollout(q0, T, Kp, Ki, settings, geometry_vector(GEOMETRY), configs, X_err, blocked)
    return PIRun(configs, X_err, blocked, int(passes))


def clamp_to_limits(config: Array, limits: JointLimits = JOINT_LIMITS) -> tuple[Array, NDArray[np.bool_]]:
    """Stop arm joints at their bounds (the env's hard limit, whatever the policy commands).

    Args:
        config: (..., 12) configuration after a step.
        limits: joint bounds, rad.

    Returns:
        (config with J1..J5 clipped into [lower, upper], (..., 5) bool mask of joints that hit a bound).
    """
    config = checks.array(config, "config", (N_CONFIG,))
    checks.instance(limits, "limits", JointLimits)
    theta = config[..., ARM]
    clipped = np.clip(theta, limits.lower, limits.upper)
    contact = clipped != theta
    if not np.any(contact):
        return config, contact
    out = config.copy()
    out[..., ARM] = clipped
    return out, contact


INTEGRAL_LIMIT: float = 0.1
"""Default anti-windup clip of each X_err integral component (rad s, m s).

While a joint sits blocked at a bound the error cannot be removed and a plain integral winds
up; once free, the stored integral then drives an overshoot that takes seconds to unwind. 0.1
caps Ki * integral at 0.02 for the ``best`` gains and still lets ``overshoot``'s Ki = 6 swing.
"""


@dataclass(frozen=True)
class Controller:
    """Feedforward + PI controller settings.

    Attributes:
        Kp: (6, 6) proportional gain, 1/s (build from scalars with ``Controller.from_gains``).
        Ki: (6, 6) integral gain, 1/s^2.
        method: joint-limit method, ``"directional"`` (default), ``"seed"`` or ``"none"``.
        limits: arm joint bounds used by ``method``, rad.
        speed_limit: elementwise wheel/joint speed bound applied by NextState, rad/s.
        rcond: relative pseudo-inverse cut-off for the J_e solve.
        solver: ``control.IMPROVED`` (weighted pinv, posture pull, speed scaling; the default) or
            ``control.PLAIN`` (the capstone's plain pinv).
        integral_limit: anti-windup clip of each integral component (rad s, m s); inf: off.
    """

    Kp: Array = field(default_factory=lambda: gain_matrix(2.0, "Kp"))
    Ki: Array = field(default_factory=lambda: gain_matrix(0.0, "Ki"))
    method: JointLimitMethod = "directional"
    limits: JointLimits = JOINT_LIMITS
    speed_limit: float | Array = SPEED_LIMIT
    rcond: float = PINV_RCOND
    solver: Solver = IMPROVED
    integral_limit: float = INTEGRAL_LIMIT

    def __post_init__(self) -> None:
        object.__setattr__(self, "Kp", gain_matrix(self.Kp, "Kp"))
        object.__setattr__(self, "Ki", gain_matrix(self.Ki, "Ki"))
        checks.choice(self.method, "method", JOINT_LIMIT_METHODS)
        checks.instance(self.limits, "limits", JointLimits)
        limit = checks.limits(self.speed_limit, "speed_limit", N_CONTROLS)
        object.__setattr__(self, "speed_limit", checks.speed_bound(limit))
        rcond = checks.number(self.rcond, "rcond", low=0.0, high=1.0, open_low=True)
        if rcond >= 1.0:
            raise ValueError(f"rcond must lie in (0, 1), got {rcond}")
        checks.instance(self.solver, "solver", Solver)
        checks.limit(self.integral_limit, "integral_limit")

    @classmethod
    def from_gains(cls, kp: Any, ki: Any, **kwargs: Any) -> Controller:
        """Build from scalar / 6-value / 6x6 gains (see ``control.gain_matrix``)."""
        return cls(Kp=gain_matrix(kp, "Kp"), Ki=gain_matrix(ki, "Ki"), **kwargs)

    @classmethod
    def capstone(cls, kp: Any, ki: Any, method: JointLimitMethod = "seed", **kwargs: Any) -> Controller:
        """The capstone report's controller in full: plain pinv, no posture term, no anti-windup.

        With ``method="seed"`` this is the method whose arm locks at high gains.
        """
        kwargs.setdefault("solver", PLAIN)
        kwargs.setdefault("integral_limit", np.inf)
        return cls.from_gains(kp, ki, method=method, **kwargs)

    def settings(self, dt: float) -> Array:
        """(``_kernels.S.size``,) the kernels' packed settings for control period ``dt`` (s, > 0)."""
        return _solve_settings(
            dt,
            self.limits,
            self.method,
            self.speed_limit,
            self.rcond,
            MAX_PASSES,
            self.solver,
            self.integral_limit,
        )


@dataclass(frozen=True)
class ControlStep:
    """One control step.

    Attributes:
        controls: (..., 9) wheel then joint speeds, rad/s, before NextState's speed limit.
        control: the ControlOutput (V, X_err, integral, V_d).
        blocked: (..., 5) bool, joints whose J_e column was zeroed this step.
    """

    controls: Array
    control: ControlOutput
    blocked: NDArray[np.bool_]


def control_step(
    config: Array,
    integral: Array,
    X_d: Array,
    X_d_next: Array,
    dt: float,
    controller: Controller,
    locked: NDArray[np.bool_] | None = None,
) -> ControlStep:
    """FF+PI control of one step: X and J_e from ``config``, twist, speeds with joint limits.

    Args:
        config: (..., 12) current configuration.
        integral: (..., 6) running integral of X_err.
        X_d: (..., 4, 4) reference pose now.
        X_d_next: (..., 4, 4) reference pose at t + dt.
        dt: control period, s.
        controller: gains and joint-limit settings.
        locked: (..., 5) the previous step's ``blocked`` (used by the seed method only, whose
            zeroed columns stay zeroed).

    Returns:
        ControlStep with the speeds (..., 9), the ControlOutput and the blocked-joint mask.
    """
    checks.instance(controller, "controller", Controller)
    options = {f.name: getattr(controller, f.name) for f in fields(Controller)}  # each a pi_step keyword
    step = pi_step(config, integral, X_d, X_d_next, dt, locked=locked, **options)
    out = ControlOutput(V=step.V, X_err=step.X_err, integral=step.integral, V_d=step.V_d)
    return ControlStep(controls=step.speeds, control=out, blocked=step.blocked)


__all__ = [
    "IMPROVED",
    "INTEGRAL_LIMIT",
    "JOINT_LIMIT_METHODS",
    "MAX_PASSES",
    "NOMINAL_POSTURE",
    "PINV_RCOND",
    "PLAIN",
    "ControlOutput",
    "ControlStep",
    "Controller",
    "JointLimitMethod",
    "PIRun",
    "PIStep",
    "Solver",
    "SpeedsResult",
    "clamp_to_limits",
    "control_step",
    "feedback_control",
    "gain_matrix",
    "pi_rollout",
    "pi_step",
    "pinv",
    "twist_to_speeds",
]
