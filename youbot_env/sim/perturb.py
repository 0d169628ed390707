"""Physical perturbations a feedback controller working from odometry cannot fully remove.

No Gymnasium: these functions take ``(N, ...)`` lane arrays, and their arithmetic is the lane
functions of :mod:`youbot_env.sim._kernels` the engine's step kernel runs, so the two cannot
drift apart. Every perturbation has a magnitude in :class:`Perturbation`; all zero
(``NOMINAL``) is the capstone's ideal kinematic robot.

Randomness has two sources, so that lane i with seed s behaves exactly like a single env with
seed s, whatever the number of lanes:

- Per episode, at reset, a lane's own ``np.random.Generator`` draws the episode parameters
  (:func:`sample_episode`): slip factors, the lag time constant, the believed-cube offset and an
  integer ``noise_key``.
- Per step, noise is a counter-based hash of (noise_key, step index, component)
  (:func:`hash_uniform`, :func:`hash_normal`): no generator state advances during an episode,
  so lanes never share or reorder draws.

The models, each with its ``PERTURBED`` magnitude and why that size:

- ``wheel_slip`` (0.02): each wheel transmits only (1 - s_i) of its rotation to the floor, with
  s_i ~ U(0, wheel_slip) drawn per wheel and per episode. The true chassis twist is
  F (u * (1 - s)); the odometry integrates the wheel encoders, which see the full rotation u.
  Unequal slips also turn and side-shift the chassis. Mecanum rollers on a lab floor slip a few
  percent; up to 2 % over the ~2.5 m the chassis drives per episode leaves centimetres of
  odometry drift, the size of the grasp and place tolerances (0.01-0.02 m).
- ``chassis_noise`` (0.005): per step, the true planar body twist gets N(0, chassis_noise) m/s on
  v_bx and v_by and N(0, chassis_noise / (l + w)) rad/s on omega_bz: roller bumps and floor
  unevenness the encoders do not see. White noise, so the heading random-walks by ~0.004 rad
  over a 10 s approach, ~4 mm at the gripper.
- ``actuator_lag`` (0.05): every wheel and joint follows its commanded speed through a
  first-order lag u <- u_cmd + beta (u - u_cmd), beta = exp(-dt / tau), with one
  tau ~ U(0, actuator_lag) s per episode. 50 ms is a typical velocity-loop time constant for the
  youBot's motor controllers. The encoders measure the lagged motion, so feedback sees it; it
  costs tracking accuracy, not odometry.
- ``speed_noise`` (0.02): per step, each actual speed is multiplied by 1 + N(0, speed_noise):
  motor current ripple and encoder quantisation, 2 % of the commanded speed.
- ``cube_position_error`` (0.006): the cube's true start is offset from the believed one by
  N(0, cube_position_error) m in x and y; the reference is planned for the believed pose. 6 mm is
  the error of a table-mounted camera or of a cube placed by hand on a mark. Against the 0.01 m
  centring tolerance of the grasp it makes some grasps fail unless the wrist camera's view is used.
- ``cube_yaw_error`` (0.05): the same for the start yaw, N(0, cube_yaw_error) rad (3 deg).

Every error these leave the PI baseline, which trusts odometry and the believed cube, stays
within what the observation's wrist-camera entries (the true cube and goal in {e}) reveal.

``HARD`` (``YoubotPickAndPlaceHard-v0``) adds a limited wrist camera and hidden dynamics that
depend on the state. Their per-episode parameters come from the hash at step ``EPISODE_STEP``
(:func:`sample_episode`), not from the lane's generator, so the other ids draw what they did.

- ``slip_gain``: the wheel slip grows with speed, s_i + k abs(u_i) / u_max_i, k ~ U(0, slip_gain)
  per episode, so odometry drifts most on the fast carry.
- ``grasp_friction``: the cube slides along the finger pads (x_e; the fingers close along y_e, the
  palm stops it along z_e) when the gripper accelerates beyond what friction holds: a Coulomb law
  on the x_e rate of the low-pass filtered (``GRASP_FILTER``) true gripper velocity, with a
  reserve ~ U(1, 2) x grasp_friction m/s^2 per episode (0: a rigid grasp).
- ``camera_half_angle``, ``camera_range``: an object is seen only within this angle of the
  approach axis z_e (rad) and at a distance from {e}'s origin within (min, max) m (a lens's
  minimum focus distance: the cube in the last centimetres of the descent).
- ``camera_occlusion``: the grasped cube is hidden by the fingers.
- ``camera_latency``: frames arrive L ~ U{0, ..., camera_latency} steps late (per episode).
- ``camera_dropout``: a frame is dropped with probability p ~ U(0, camera_dropout) (per episode),
  by the hash uniform of component ``DROP_COMPONENT``.

A frame not seen or dropped reads as all zeros in the observation's ``cube_*`` / ``goal_*``
entries (``Engine.camera_truth`` gives the unmasked ones). ``HARD``'s magnitudes are set so that
what a camera policy lacks is information: the cube leaves the view in the last 0.1 m of the
descent, its frames late and dropped (``benchmarks/hard_calibration.py`` compares a hand policy
with a memory of the last frame against the same policy on ``Engine.camera_truth``). The
latency, fixed within an episode, is identifiable from the frames
(``agents.CameraIdentifyPIPolicy``).

Example:
    >>> u = hash_uniform(np.array([7], dtype=np.uint64), np.array([0]), 3)
    >>> u.shape, bool(np.all((u > 0) & (u < 1)))
    ((1, 3), True)
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from functools import cached_property, partial
from typing import Any

import numpy as np
from numpy.typing import NDArray

from youbot_env.core import validate as checks
from youbot_env.core.params import DT, GEOMETRY, N_CONTROLS, N_WHEELS, YoubotGeometry

Array = NDArray[np.float64]
U64 = NDArray[np.uint64]

N_NOISE: int = N_CONTROLS + 3
"""Normal draws per lane and step: 9 speed-noise factors, then 3 chassis-twist components."""
CAMERA_LATENCY_CAP: int = 50
"""Largest ``camera_latency``, steps (0.5 s): the engine keeps this many past camera frames at most."""
DROP_COMPONENT: int = 32
"""Hash component of the per-step frame-drop uniform (the noise normals use components 0-11)."""
EPISODE_STEP: int = -1
"""Hash step index of the per-episode difficulty draws (:func:`sample_episode`): no step uses it."""
GRASP_FILTER: float = 0.1
"""Time constant of the low-pass filter on the gripper velocity whose rate drives the grasp slip, s.

The finger pads' compliance: it keeps the step-to-step chassis noise (a velocity jitter of
``chassis_noise`` m/s, ~0.7 m/s^2 as a raw difference) from reading as acceleration.
"""
_PI, _INF = float(np.pi), float("inf")


@dataclass(frozen=True)
class Perturbation:
    """Magnitudes of the perturbations, one field per entry of the module's lists; zero switches one off.

    Each field's unit and one-line description are those of the ``EnvConfig`` field of its name
    (``sim.config``, the env's Arguments table).
    """

    wheel_slip: float = 0.0
    chassis_noise: float = 0.0
    actuator_lag: float = 0.0
    speed_noise: float = 0.0
    cube_position_error: float = 0.0
    cube_yaw_error: float = 0.0
    slip_gain: float = 0.0
    grasp_friction: float = 0.0
    camera_half_angle: float = _PI
    camera_range: tuple[float, float] = (0.0, _INF)
    camera_occlusion: bool = False
    camera_latency: int = 0
    camera_dropout: float = 0.0

    def __post_init__(self) -> None:
        put = partial(object.__setattr__, self)
        for name in _MAGNITUDES:
            put(name, checks.number(getattr(self, name), name, low=0.0))
        if self.wheel_slip >= 1.0:
            raise ValueError(f"wheel_slip must be a finite number in [0, 1), got {self.wheel_slip!r}")
        if self.wheel_slip + self.slip_gain >= 1.0:
            raise ValueError(
                f"wheel_slip + slip_gain must be < 1 (a wheel slipping fully), got {self.wheel_slip!r} "
                f"+ {self.slip_gain!r}"
            )
        half = checks.number(self.camera_half_angle, "camera_half_angle", low=0.0, high=_PI, open_low=True)
        put("camera_half_angle", half)
        lo, hi = (float(v) for v in np.asarray(self.camera_range, dtype=np.float64).reshape(2))
        if not (0.0 <= lo <= hi) or np.isnan(hi):
            raise ValueError(
                "camera_range must be (min, max) m with 0 <= min <= max (max may be inf), "
                f"got {self.camera_range!r}"
            )
        put("camera_range", (lo, hi))
        put("camera_occlusion", checks.boolean(self.camera_occlusion, "camera_occlusion"))
        latency = checks.integer(self.camera_latency, "camera_latency", low=0, high=CAMERA_LATENCY_CAP)
        put("camera_latency", latency)
        put("camera_dropout", checks.number(self.camera_dropout, "camera_dropout", low=0.0, high=1.0))

    @cached_property  # read at every lane's reset (sample_episode); fields() costs ~13 us a call
    def camera(self) -> bool:
        """True when the wrist camera is limited: a ``camera_*`` field is not its default (no limit)."""
        return any(getattr(self, f.name) != f.default for f in fields(self) if f.name in _CAMERA)

    @property
    def odometry_exact(self) -> bool:
        """True when the odometry equals the true chassis pose (no slip, no chassis noise)."""
        return self.wheel_slip == 0.0 and self.chassis_noise == 0.0 and self.slip_gain == 0.0

    @property
    def per_step_noise(self) -> bool:
        """True when any per-step noise is drawn."""
        return self.chassis_noise > 0.0 or self.speed_noise > 0.0


_CAMERA = tuple(f.name for f in fields(Perturbation) if f.name.startswith("camera_"))
"""The camera's fields, each with its own check; the others are plain magnitudes (finite, >= 0)."""
_MAGNITUDES = tuple(f.name for f in fields(Perturbation) if f.name not in _CAMERA)

NOMINAL = Perturbation()
"""No perturbation: the capstone's ideal kinematic youBot."""

PERTURBED = Perturbation(
    wheel_slip=0.02,
    chassis_noise=0.005,
    actuator_lag=0.05,
    speed_noise=0.02,
    cube_position_error=0.006,
    cube_yaw_error=0.05,
)
"""The magnitudes of ``YoubotPickAndPlacePerturbed-v0`` (the module docstring says why)."""

HARD = replace(
    PERTURBED,
    slip_gain=0.1,
    grasp_friction=0.1,
    camera_half_angle=float(np.radians(35.0)),
    camera_range=(0.1, 1.0),
    camera_occlusion=True,
    camera_latency=25,
    camera_dropout=0.5,
)
"""The magnitudes of ``YoubotPickAndPlaceHard-v0``: ``PERTURBED`` plus the camera's limits and the
hidden state-dependent dynamics (module docstring); the one place to tune them."""


@dataclass(frozen=True)
class EpisodeDraw:
    """One lane's episode parameters, drawn at reset.

    Attributes:
        slip: (4,) per-wheel slip fractions s_i.
        lag_beta: exp(-dt / tau) of the first-order speed lag, 0 without lag.
        cube_offset: (3,) true minus believed cube start (x, y, theta), m, m, rad.
        noise_key: the integer key of the lane's per-step noise.
        latency: the camera's latency, steps.
        dropout: the camera's frame-drop probability.
        slip_gain: k of the speed-dependent wheel slip.
        friction: the grasp's friction reserve, m/s^2 (0: a rigid grasp).
    """

    slip: Array
    lag_beta: float
    cube_offset: Array
    noise_key: int
    latency: int = 0
    dropout: float = 0.0
    slip_gain: float = 0.0
    friction: float = 0.0


def sample_episode(p: Perturbation, rng: np.random.Generator, dt: float = DT) -> EpisodeDraw:
    """Draw one episode's perturbation parameters from ``rng`` (always the same 7 draws).

    The number and order of draws does not depend on the magnitudes, so switching one
    perturbation off leaves every other draw of a seeded episode unchanged. ``HARD``'s
    parameters are hash uniforms 0-3 of the noise key at step ``EPISODE_STEP``.

    Args:
        p: the magnitudes.
        rng: the lane's generator.
        dt: control period, s.

    Returns:
        The episode's parameters.
    """
    slip = rng.random(N_WHEELS) * p.wheel_slip  # rng.uniform(0, 1, n) bit for bit: 0 + 1 * x is x
    tau = rng.random() * p.actuator_lag
    offset = rng.standard_normal(3) * np.array(
        [p.cube_position_error, p.cube_position_error, p.cube_yaw_error]
    )
    key = int(rng.integers(0, 2**63, dtype=np.int64))
    beta = float(np.exp(-dt / tau)) if tau > 0.0 else 0.0
    draw = EpisodeDraw(slip=slip, lag_beta=beta, cube_offset=offset, noise_key=key)
    if not (p.camera or p.slip_gain or p.grasp_friction):
        return draw
    u = hash_uniform(np.array([key], dtype=np.uint64), np.array([EPISODE_STEP]), 4)[0]
    return replace(
        draw,
        latency=min(int(u[0] * (p.camera_latency + 1)), p.camera_latency),
        dropout=float(u[1] * p.camera_dropout),
        slip_gain=float(u[2] * p.slip_gain),
        friction=float(p.grasp_friction * (1.0 + u[3])),
    )


def _kernels() -> Any:
    """The kernels module, imported on first use (importing this module stays numba-free)."""
    from youbot_env.sim import _kernels as _engine_kernels

    return _engine_kernels


def hash_uniform(key: U64, step: NDArray[np.integer], n: int) -> Array:
    """Counter-based uniforms in (0, 1): a hash of (key, step, component).

    splitmix64 of ``key ^ splitmix64((step << 16) | component)``, its top 53 bits mapped to
    ``(h + 0.5) 2^-53`` (``_engine_kernels.hash_uniform_lane``).

    Args:
        key: (N,) uint64 per-lane noise keys.
        step: (N,) int step index of each lane (>= 0).
        n: number of components per lane.

    Returns:
        (N, n) float64 uniforms in the open interval (0, 1), 53 random bits each.
    """
    return _hash("hash_uniform_all", key, step, n)


def hash_normal(key: U64, step: NDArray[np.integer], n: int) -> Array:
    """(N, n) counter-based standard normals by Box-Muller on ``hash_uniform`` pairs (same Args).

    The first ceil(n / 2) uniforms give the radii, the next ceil(n / 2) the angles; the normals
    are the cosines, then the sines (``_engine_kernels.hash_normal_lane``).
    """
    return _hash("hash_normal_all", key, step, n)


def _hash(kernel: str, key: U64, step: NDArray[np.integer], n: int) -> Array:
    """(N, n) draws of the kernel ``kernel`` for lanes' keys and steps."""
    k = np.ascontiguousarray(key, dtype=np.uint64).reshape(-1)
    s = np.ascontiguousarray(np.broadcast_to(np.asarray(step, dtype=np.int64), k.shape))
    out = np.empty((len(k), n))
    getattr(_kernels(), kernel)(k, s, out)
    return out


def _f64(a: Any, shape: tuple[int, ...]) -> Array:
    return np.ascontiguousarray(np.broadcast_to(np.asarray(a, dtype=np.float64), shape))


def actuate(u_prev: Array, u_cmd: Array, lag_beta: Array, speed_noise: float, normals: Array | None) -> Array:
    """Actual wheel and joint speeds: the first-order lag of the command, times the speed noise.

    The module's ``actuator_lag`` and ``speed_noise`` models (``_engine_kernels.actuate_lane``); with
    ``lag_beta = 0`` and no noise this returns ``u_cmd`` bit for bit (u_cmd + 0 * (...)).

    Args:
        u_prev: (N, 9) actual speeds of the previous step, rad/s.
        u_cmd: (N, 9) commanded speeds, rad/s.
        lag_beta: (N,) exp(-dt / tau) per lane.
        speed_noise: std of the multiplicative noise.
        normals: (N, >= 9) standard normals (the first 9 are used), or None for no noise.

    Returns:
        (N, 9) actual speeds, rad/s (not yet speed-limited).
    """
    cmd = np.asarray(u_cmd, dtype=np.float64)
    shape = cmd.shape
    noisy = normals is not None and speed_noise > 0.0
    z = _f64(normals, (shape[0], np.shape(normals)[1])) if normals is not None else np.zeros(shape)
    out = np.empty(shape)
    _kernels().actuate_all(
        _f64(u_prev, shape), _f64(cmd, shape), _f64(lag_beta, shape[:1]), float(speed_noise), z, noisy, out
    )
    return out


def ground_increments(
    wheel_speeds: Array,
    slip: Array,
    dt: float,
    chassis_noise: float,
    normals: Array | None,
    geometry: YoubotGeometry = GEOMETRY,
) -> Array:
    """Wheel-angle increments as the floor sees them: slip removed, chassis-twist noise added.

    ``u (1 - s) dt`` plus ``H(0) n dt`` for the module's chassis-noise twist n (omega, vx, vy): ``F``
    of the result is the slipped twist plus n exactly, F H(0) = I (``_engine_kernels.ground_lane``).

    Args:
        wheel_speeds: (N, 4) actual wheel speeds, rad/s.
        slip: (N, 4) per-wheel slip fractions.
        dt: step, s.
        chassis_noise: std of the twist noise, m/s.
        normals: (N, 12) standard normals (the last 3 are used), or None.
        geometry: robot constants (F, H(0), l + w).

    Returns:
        (N, 4) effective wheel increments, rad, for ``kinematics.odometry``.
    """
    u = np.asarray(wheel_speeds, dtype=np.float64)
    shape = u.shape
    noisy = normals is not None and chassis_noise > 0.0
    z = _f64(normals, (shape[0], N_NOISE)) if normals is not None else np.zeros((shape[0], N_NOISE))
    H0 = np.ascontiguousarray(geometry.H0, dtype=np.float64).reshape(-1)
    inv_lw = 1.0 / (geometry.half_length + geometry.half_width)
    out = np.empty(shape)
    _kernels().ground_all(
        _f64(u, shape), _f64(slip, shape), float(dt), float(chassis_noise), z, noisy, H0, inv_lw, out
    )
    return out
