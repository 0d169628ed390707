"""A kinematic model of the cube: captured by a closing gripper, carried rigidly, dropped to the floor.

Frames (MR notation, ``T_ab`` is {b} in {a}): {s} space, {e} the end effector (``kinematics.ee_pose``),
{c} the cube: origin at its centre, z up when it rests on the floor, where ``task.cube_pose(x, y, theta)``
puts the centre at z = REST_HEIGHT = CUBE_SIDE / 2 = 0.025 m. At the nominal grasp
``T_ce = task.grasp_frames()[0]`` (3 pi / 4 about the cube's y axis) {e}'s origin is the cube centre,
e_y (the direction in which the fingers close) is the cube's y axis and e_z (the approach) points
down and forward.

The model has three rules. Each row is one 0.01 s step of a Scene 6 rollout.

1. **Capture.** When the gripper goes from open to closed (its value crosses GRIPPER_CLOSED = 0.5;
   0 -> 1 in a Scene 6 CSV) and all four ``grasp_errors`` are within ``GraspTolerance``, the cube
   is captured and keeps the relative pose ``T_ec = T_se^-1 T_sc`` it had then (it is not snapped
   to the nominal grasp). Otherwise the gripper "closed on nothing": the cube stays and the reason
   is recorded with numbers.
2. **Carry.** While the cube is grasped, ``T_sc = T_se T_ec`` at every row, a rigid attachment.
3. **Release.** When the gripper opens, the cube falls straight down to ``rest_pose``: centre (x, y)
   kept, z = REST_HEIGHT, yaw ``rest_yaw``. The height it fell from (centre above REST_HEIGHT) is
   recorded; above ``PlaceTolerance.max_drop_height`` the cube counts as dropped, not placed.

Within a row the cube follows first, then is captured or released, so a release uses the pose at
the release row. A close while holding, or an open with nothing held, changes nothing. Before the
first row the gripper counts as open. The model leaves out contact (the robot passes through a
cube it does not hold, a cube released below rest rises to the floor, a fall never bounces or tips
it) and self-centring (a captured cube keeps its offset in the hand).

Tolerances: our choices (the capstone judges by eye in CoppeliaSim); ``test_cube.py`` holds the
number on each line below to the dataclass default.

GraspTolerance.position 0.02 m: the finger pads press on the two 0.05 m faces. A centre within
    0.02 m of {e}'s origin, across the fingers, keeps the pad centre >= 5 mm inside the face edge
    (half-side 0.025 m), so the pads grip a face, not an edge or corner.
GraspTolerance.centering 0.01 m: the youBot gripper strokes about 20 mm (10 mm per finger);
    mounted for a 5 cm object it opens to about 0.07 m, (0.07 - 0.05) / 2 = 0.01 m each side. A
    cube further off-centre along e_y is struck by a fingertip; within that the fingers centre it.
GraspTolerance.approach_angle 0.2618 rad (15 deg): a squeeze at angle a to a face normal holds while
    tan a < mu; a pad on a plastic cube has mu ~ 0.3, atan(0.3) = 16.7 deg.
GraspTolerance.alignment 0.2618 rad (15 deg): a cube turned b about z spans 0.05 (cos b + sin b)
    across the fingers: 0.061 m at 15 deg, within the 0.07 m opening (the fingers square it up),
    but 0.068 m at 30 deg, which leaves no room for any centring error.
PlaceTolerance.position 0.02 m: 40 % of the cube side, as for the grasp. It separates a placement
    from a miss without asking for more precision than a kinematic model has.
PlaceTolerance.yaw 0.1745 rad (10 deg): resting yaw against goal yaw. A cube 10 deg off still reads
    as "placed square" at a glance.
PlaceTolerance.max_drop_height 0.03 m: a cube let go 3 cm above rest (over half its side) lands at
    sqrt(2 g h) = 0.77 m/s or faster and may bounce or tip, so this model can no longer predict
    where it rests. The nominal release is at 0 m; 3 cm allows for tracking error.

Yaw and alignment errors are taken modulo 90 deg (the cube's symmetry): 89 deg off counts as 1 deg.

Every public function checks its arguments once per call, on the whole batch, and takes optional
leading batch dimensions, so ``step_cube`` steps one env or a batch with the same code. ``rest_yaw``
checks only the shape and finiteness of its poses: the engine reads it at every step
(``Engine.achieved_goal``).

Raises (every public function):
    TypeError: None, strings, bools or objects for numbers, or a tolerance or state of a wrong class.
    ValueError: a pose not in SE(3) within ``validate.POSE_TOL`` = 1e-6 (``validate.transform``;
        for ``step_cube`` also ``state.T_sc`` and ``state.T_ec``), NaN or inf, a shape other than
        documented (``track_cube``: N >= 1), gripper values outside [0, 1], tolerance fields <= 0
        or above their maxima (Attributes), batch shapes that do not broadcast.

Example:
    >>> from youbot_env.core.task import cube_pose, grasp_frames
    >>> T_sc = cube_pose(1.0, 0.0, 0.0)
    >>> capture_check(T_sc @ grasp_frames()[0], T_sc)[0]
    True
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from enum import IntEnum
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from youbot_env.core import _kernels as K
from youbot_env.core import validate as checks
from youbot_env.core.kinematics import ee_pose
from youbot_env.core.params import GEOMETRY, N_CONFIG, YoubotGeometry

Array = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

REST_HEIGHT: float = K.REST_HEIGHT
"""Height of the centre of a cube resting on the floor, m (CUBE_SIDE / 2)."""

GRIPPER_CLOSED: float = K.GRIPPER_CLOSED
"""A gripper value >= this counts as closed (Scene 6 CSVs use 0 open, 1 closed)."""


class CubeEvent(IntEnum):
    """What one step did to the cube (stored as int8 in ``CubeState.event``)."""

    NONE = K.EV_NONE  # nothing changed state: the cube rests or is carried
    CAPTURED = K.EV_CAPTURED  # the gripper closed and captured the cube
    CLOSED_ON_NOTHING = K.EV_CLOSED_ON_NOTHING  # the gripper closed, the cube not within GraspTolerance
    RELEASED = K.EV_RELEASED  # the gripper opened, the cube settled from within max_drop_height
    DROPPED = K.EV_DROPPED  # the gripper opened, the cube fell from more than max_drop_height


_QUARTER = "pi/4 rad (errors are modulo 90 deg)"


def _check_fields(tol: Any, **maxima: tuple[float, str]) -> None:
    """Every field of a tolerance a real number > 0, and at most ``maxima[name]`` = (bound, its text)."""
    for f in fields(tol):
        name, value = f"{type(tol).__name__}.{f.name}", getattr(tol, f.name)
        checks.number(value, name, low=0.0, open_low=True)
        bound, text = maxima.get(f.name, (np.inf, ""))
        if value > bound:
            raise ValueError(f"{name} must be <= {text}, got {value}")


@dataclass(frozen=True)
class GraspTolerance:
    """How far the cube may be from the nominal grasp when the gripper closes (see module table).

    Attributes:
        position: m, the largest ``GraspErrors.position``.
        centering: m, the largest ``GraspErrors.centering``.
        approach_angle: rad, the largest ``GraspErrors.tilt``, <= pi/2.
        alignment: rad, the largest ``GraspErrors.alignment``, <= pi/4.
    """

    position: float = 0.02
    centering: float = 0.01
    approach_angle: float = math.radians(15.0)
    alignment: float = math.radians(15.0)

    def __post_init__(self) -> None:
        _check_fields(self, approach_angle=(np.pi / 2, "pi/2 rad"), alignment=(np.pi / 4, _QUARTER))


@dataclass(frozen=True)
class PlaceTolerance:
    """How close the resting cube must be to its goal, and how low it must be let go (see module table).

    Attributes:
        position: m, the largest ``PlaceErrors.position``.
        yaw: rad, the largest ``PlaceErrors.yaw``, <= pi/4.
        max_drop_height: m, a cube released with its centre higher than REST_HEIGHT plus this
            counts as dropped.
    """

    position: float = 0.02
    yaw: float = math.radians(10.0)
    max_drop_height: float = 0.03

    def __post_init__(self) -> None:
        _check_fields(self, yaw=(np.pi / 4, _QUARTER))


def _mm(length: float) -> str:
    """Format a length in m to the millimetre, without printing -0.000 for rounding noise."""
    return f"{round(length, 3) + 0.0:.3f}"


def _floor_frame(x: Any, y: Any, yaw: Any) -> Array:
    """(..., 4, 4) upright cube frames resting on the floor (``_kernels.floor_frame``), x, y m, yaw rad."""
    x, y, yaw = np.broadcast_arrays(*(np.asarray(v, dtype=np.float64) for v in (x, y, yaw)))
    xyt = np.stack([x.reshape(-1), y.reshape(-1), yaw.reshape(-1)], axis=-1)
    out = np.empty((len(xyt), 4, 4))
    K.floor_frames_all(xyt, out)
    return out.reshape((*x.shape, 4, 4))


def _lanes(a: Any, batch: tuple[int, ...], inner: tuple[int, ...]) -> Array:
    """``a`` broadcast to (*batch, *inner) as a new writable (numba's one array type) (N, *inner) float64."""
    full = np.broadcast_to(np.asarray(a, dtype=np.float64), (*batch, *inner))
    return np.array(full, order="C").reshape((-1, *inner))


def _cube_numbers(T_sc: Any, T_se: Any = None, goal: Any = None) -> tuple[Array, Array, Array, Array]:
    """Grasp (..., 4), place (..., 2) errors, rest yaw (...,) and rest pose (``_kernels.cube_errors_all``)."""
    T_se = T_sc if T_se is None else T_se  # the grasp errors are only meaningful with T_se given
    goal = np.zeros(3) if goal is None else goal  # and the place errors with a goal
    batch = np.broadcast_shapes(np.shape(T_sc)[:-2], np.shape(T_se)[:-2], np.shape(goal)[:-1])
    sc, se, g = _lanes(T_sc, batch, (4, 4)), _lanes(T_se, batch, (4, 4)), _lanes(goal, batch, (3,))
    n = len(sc)
    grasp, place, yaw, rest = np.empty((n, 4)), np.empty((n, 2)), np.empty(n), np.empty((n, 4, 4))
    K.cube_errors_all(se, sc, g, grasp, place, yaw, rest)
    return tuple(a.reshape((*batch, *a.shape[1:])) for a in (grasp, place, yaw, rest))


def rest_yaw(T_sc: Array) -> Array | float:
    """Yaw the cube rests at once it settles on its face nearest the floor.

    The cube axis closest to vertical (largest |z component|: x, y or z) becomes the vertical one.
    The yaw is the heading of the horizontal projection of the next axis in cyclic order
    (x -> y -> z -> x). For the usual nearly-upright cube that is its x axis:
    yaw = atan2(R[1, 0], R[0, 0]).

    Args:
        T_sc: (..., 4, 4) cube frame in {s} (shape and finiteness checked, not SE(3)).

    Returns:
        Yaw in (-pi, pi], rad: a float for one pose, (...,) for a batch.

    Example:
        >>> from youbot_env.core.task import cube_pose
        >>> round(rest_yaw(cube_pose(0.0, 0.0, 0.3)), 6)
        0.3
    """
    yaw = _cube_numbers(checks.array(T_sc, "T_sc", (4, 4)))[2]
    return float(yaw) if np.ndim(yaw) == 0 else yaw


def rest_pose(T_sc: Array) -> Array:
    """Pose the cube settles at when released from ``T_sc``: straight down onto the floor.

    Args:
        T_sc: (..., 4, 4) cube frame in {s} at release.

    Returns:
        (..., 4, 4) upright frame: centre (x, y) kept, z = REST_HEIGHT, yaw ``rest_yaw(T_sc)``.
    """
    return _cube_numbers(checks.transform(T_sc, "T_sc"))[3]


def planar_pose(T_sc: Array) -> Array:
    """Floor coordinates (x, y, theta) of a cube frame: centre x, y and ``rest_yaw``.

    Args:
        T_sc: (..., 4, 4) cube frame in {s}.

    Returns:
        (..., 3) x (m), y (m), yaw in (-pi, pi] (rad).
    """
    T_sc = checks.transform(T_sc, "T_sc")
    return np.stack([T_sc[..., 0, 3], T_sc[..., 1, 3], _cube_numbers(T_sc)[2]], axis=-1)


class _Errors:
    """``within`` and ``failures`` of an error record, read off its ``_limits`` table."""

    _tolerance: ClassVar[type]
    _limits: ClassVar[tuple[tuple[str, str, bool, str], ...]]
    """(error field, tolerance field, shown in degrees, failure text with {error} and {limit})."""

    def within(self, tol: Any) -> BoolArray:
        """(...,) True where every error is within ``tol`` (TypeError unless of the record's class)."""
        checks.instance(tol, "tol", self._tolerance)
        return np.logical_and.reduce([getattr(self, e) <= getattr(tol, t) for e, t, _, _ in self._limits])

    def failures(self, tol: Any) -> list[str]:
        """Describe, with numbers, each error that exceeds ``tol``. Only for a single record."""
        checks.instance(tol, "tol", self._tolerance)
        out = []
        for e, t, degrees, text in self._limits:
            error, limit = getattr(self, e), getattr(tol, t)
            if error > limit:
                shown = (np.degrees(error), math.degrees(limit)) if degrees else (float(error), limit)
                out.append(text.format(*shown))
        return out


@dataclass(frozen=True, eq=False)
class GraspErrors(_Errors):
    """How far the cube is from the nominal grasp. Each field is (...,), one value per pose pair.

    Attributes:
        position: m, cube centre from {e}'s origin in {e}'s x-z plane, perpendicular to the closing
            axis e_y (across the fingers).
        centering: m, |cube centre offset along e_y|.
        tilt: rad, angle of e_y out of the horizontal plane, in [0, pi/2].
        alignment: rad, angle in the horizontal plane between e_y and the nearest cube face
            normal (cube +-x or +-y), in [0, pi/4] (modulo 90 deg).
    """

    position: Array
    centering: Array
    tilt: Array
    alignment: Array

    _tolerance = GraspTolerance
    _limits = (
        ("position", "position", False, "cube centre {:.3f} m from the gripper (max {:g})"),
        ("centering", "centering", False, "cube centre {:.3f} m off-centre between the fingers (max {:g})"),
        ("tilt", "approach_angle", True, "closing axis tilted {:.1f} deg out of horizontal (max {:.1f})"),
        ("alignment", "alignment", True, "fingers {:.1f} deg askew to the cube faces (max {:.1f})"),
    )


def grasp_errors(T_se: Array, T_sc: Array) -> GraspErrors:
    """Measure the cube against the gripper: the quantities ``GraspTolerance`` bounds.

    Args:
        T_se: (..., 4, 4) end-effector frame in {s}.
        T_sc: (..., 4, 4) cube frame in {s}.

    Returns:
        The four errors, each (...,). All are 0 at the nominal grasp ``T_se = T_sc T_ce,grasp``.
    """
    T_se, T_sc = checks.transforms(T_se=T_se, T_sc=T_sc)
    checks.batch_shapes(T_se=T_se.shape[:-2], T_sc=T_sc.shape[:-2])
    e = _cube_numbers(T_sc, T_se=T_se)[0]
    return GraspErrors(*(e[..., i][()] for i in range(4)))  # the kernel's order is the fields'


def capture_check(T_se: Array, T_sc: Array, tol: GraspTolerance | None = None) -> tuple[bool, str]:
    """Decide whether a gripper closing at ``T_se`` captures a cube at ``T_sc``.

    Args:
        T_se: (4, 4) end-effector frame in {s}.
        T_sc: (4, 4) cube frame in {s}.
        tol: grasp tolerances, ``GraspTolerance()`` by default.

    Returns:
        (captured, reason). The reason gives every error with its number, e.g. "cube centre
        0.030 m from the gripper (max 0.02)". Several failures are joined by "; ".
    """
    tol = _tolerance(tol, "tol", GraspTolerance)
    errors = grasp_errors(
        checks.transform(T_se, "T_se", batch=False), checks.transform(T_sc, "T_sc", batch=False)
    )
    bad = errors.failures(tol)
    return not bad, "; ".join(bad) or (
        f"captured: cube centre {float(errors.position):.3f} m from the gripper, "
        f"{float(errors.centering):.3f} m off-centre, closing axis tilted {np.degrees(errors.tilt):.1f} deg, "
        f"{np.degrees(errors.alignment):.1f} deg askew"
    )


@dataclass(frozen=True, eq=False)
class PlaceErrors(_Errors):
    """How far a resting cube is from its goal. Each field is (...,).

    Attributes:
        position: m, distance between the cube centre and the goal centre (z = REST_HEIGHT).
        yaw: rad, |rest_yaw - goal yaw| modulo 90 deg, in [0, pi/4].
    """

    position: Array
    yaw: Array

    _tolerance = PlaceTolerance
    _limits = (
        ("position", "position", False, "cube rests {:.3f} m from the goal (max {:g})"),
        ("yaw", "yaw", True, "cube yaw {:.1f} deg off the goal modulo 90 deg (max {:.1f})"),
    )


def place_errors(T_sc: Array, goal: Any) -> PlaceErrors:
    """Compare cube frames with goal floor poses.

    Args:
        T_sc: (..., 4, 4) cube frame in {s}, normally a resting one.
        goal: (..., 3) goal (x, y, theta), m, m, rad.

    Returns:
        The position and yaw errors, each (...,).
    """
    T_sc, goal = checks.transform(T_sc, "T_sc"), checks.array(goal, "goal", (3,))
    checks.batch_shapes(T_sc=T_sc.shape[:-2], goal=goal.shape[:-1])
    e = _cube_numbers(T_sc, goal=goal)[1]
    return PlaceErrors(position=e[..., 0][()], yaw=e[..., 1][()])


def _placed_text(errors: PlaceErrors, subject: str) -> str:
    """The sentence "<subject> rests ... from the goal": a single cube's two errors with numbers."""
    position, yaw = float(errors.position), np.degrees(errors.yaw)
    return f"{subject} rests {position:.3f} m and {yaw:.1f} deg (modulo 90 deg) from the goal"


def place_check(T_sc_rest: Array, goal: Any, tol: PlaceTolerance | None = None) -> tuple[bool, str]:
    """Decide whether a resting cube is on its goal.

    Args:
        T_sc_rest: (4, 4) cube frame in {s}, normally ``rest_pose`` of the release pose.
        goal: (3,) goal (x, y, theta), m, m, rad.
        tol: place tolerances, ``PlaceTolerance()`` by default. Its ``max_drop_height`` is
            ``replay``'s business, not this function's.

    Returns:
        (placed, reason). The reason gives both errors with their numbers.

    Example:
        >>> from youbot_env.core.task import cube_pose
        >>> place_check(cube_pose(0.0, -1.0, np.radians(-89.0)), (0.0, -1.0, 0.0))
        (True, 'cube rests 0.000 m and 1.0 deg (modulo 90 deg) from the goal')
    """
    tol = _tolerance(tol, "tol", PlaceTolerance)
    T_sc_rest = checks.transform(T_sc_rest, "T_sc_rest", batch=False)
    errors = place_errors(T_sc_rest, checks.array(goal, "goal", (3,), batch=False))
    bad = errors.failures(tol)
    return not bad, "; ".join(bad) or _placed_text(errors, "cube")


def _tolerance(tol: Any, name: str, kind: type) -> Any:
    """``tol``, or ``kind()`` for None, after checking it is a ``kind``."""
    return kind() if tol is None else checks.instance(tol, name, kind)


@dataclass(frozen=True, eq=False)
class CubeState:
    """The cube's state, for one env (no leading dimensions) or a batch (leading shape ``B``).

    Build one with ``CubeState.at_rest`` and advance it with ``step_cube``, which returns a new
    state (a state is never mutated).

    Attributes:
        T_sc: (*B, 4, 4) cube frame in {s}.
        grasped: (*B,) bool, the cube is held by the gripper.
        T_ec: (*B, 4, 4) cube frame in {e} while grasped (identity before the first capture).
        event: (*B,) int8 ``CubeEvent`` of the step that produced this state.
        drop_height: (*B,) m, height of the centre above REST_HEIGHT at the latest release (NaN
            before any release; negative if it was let go below the floor level).
        note: a single env's last event in words with numbers ("" if nothing happened; always ""
            for a batch).
    """

    T_sc: Array
    grasped: BoolArray
    T_ec: Array
    event: NDArray[np.int8]
    drop_height: Array
    note: str = field(default="")

    @classmethod
    def at_rest(cls, x: Any, y: Any, theta: Any) -> CubeState:
        """Return a cube resting on the floor, not grasped.

        Args:
            x: centre x in {s}, m; a float, or (*B,) for a batch (broadcast with y, theta).
            y: centre y in {s}, m.
            theta: yaw about z, rad.
        """
        x, y, theta = (checks.array(v, n, ()) for v, n in ((x, "x"), (y, "y"), (theta, "theta")))
        checks.batch_shapes(x=x.shape, y=y.shape, theta=theta.shape)
        T_sc = _floor_frame(x, y, theta)
        shape = T_sc.shape[:-2]
        return cls(
            T_sc=T_sc,
            grasped=np.zeros(shape, dtype=bool),
            T_ec=np.broadcast_to(np.eye(4), (*shape, 4, 4)).copy(),
            event=np.zeros(shape, dtype=np.int8),
            drop_height=np.full(shape, np.nan),
        )


def _drop_limit(dropped: bool, place_tol: PlaceTolerance) -> str:
    """The clause " (max <max_drop_height>)" after a drop, "" otherwise."""
    return f" (max {place_tol.max_drop_height:g})" if dropped else ""


def _note(
    event: int, T_se: Array, T_sc: Array, height: float, grasp_tol: GraspTolerance, place_tol: PlaceTolerance
) -> str:
    """Describe a single env's step event in words, with numbers (T_se, T_sc (4, 4) after the step)."""
    if event in (CubeEvent.CAPTURED, CubeEvent.CLOSED_ON_NOTHING):
        errors = grasp_errors(T_se, T_sc)
        if event == CubeEvent.CAPTURED:
            return f"captured (cube centre {float(errors.position):.3f} m from the gripper)"
        return "closed on nothing: " + "; ".join(errors.failures(grasp_tol))
    if event in (CubeEvent.RELEASED, CubeEvent.DROPPED):
        x, y, yaw = planar_pose(T_sc)
        dropped = event == CubeEvent.DROPPED
        return (
            f"{'dropped' if dropped else 'released'} {_mm(height)} m above its resting height"
            f"{_drop_limit(dropped, place_tol)}; it rests at "
            f"({x:.3f}, {y:.3f}) m, yaw {np.degrees(yaw):.1f} deg"
        )
    return ""


def _released(event: Array) -> BoolArray:
    """Where ``event`` is a release or a drop."""
    return (event == CubeEvent.RELEASED) | (event == CubeEvent.DROPPED)


def step_cube(
    state: CubeState,
    T_se: Array,
    gripper_prev: Any,
    gripper_now: Any,
    grasp_tol: GraspTolerance | None = None,
    place_tol: PlaceTolerance | None = None,
) -> CubeState:
    """Advance the cube by one row by the module's three rules (``_kernels.cube_step``, as the engine).

    Args:
        state: the cube before this row; one env or a batch of shape ``B``.
        T_se: (*B, 4, 4) end-effector frame in {s} at this row.
        gripper_prev: (*B,) gripper value at the previous row (0 open, 1 closed).
        gripper_now: (*B,) gripper value at this row.
        grasp_tol: capture tolerances, ``GraspTolerance()`` by default.
        place_tol: tolerances giving ``max_drop_height``, ``PlaceTolerance()`` by default.

    Returns:
        The new state. For one env its ``note`` describes the event.
    """
    grasp_tol, place_tol, gtol, drop = _step_tolerances(grasp_tol, place_tol)
    checks.instance(state, "state", CubeState)
    checks.transform(state.T_sc, "state.T_sc")
    checks.transform(state.T_ec, "state.T_ec")
    T_se = checks.transform(T_se, "T_se")
    gripper_prev, gripper_now = _gripper(gripper_prev, "gripper_prev"), _gripper(gripper_now, "gripper_now")
    batch = checks.batch_shapes(
        state=state.grasped.shape,
        T_se=T_se.shape[:-2],
        gripper_prev=gripper_prev.shape,
        gripper_now=gripper_now.shape,
    )
    T_sc, T_ec = _lanes(state.T_sc, batch, (4, 4)), _lanes(state.T_ec, batch, (4, 4))
    held = np.broadcast_to(np.asarray(state.grasped, dtype=bool), batch).reshape(-1).copy()
    event, height = np.empty(len(held), dtype=np.int8), np.empty(len(held))
    g_prev, g_now = _lanes(gripper_prev, batch, ()), _lanes(gripper_now, batch, ())
    K.cube_step_all(_lanes(T_se, batch, (4, 4)), T_sc, T_ec, held, g_prev, g_now, gtol, drop, event, height)
    event, height, T_sc = event.reshape(batch), height.reshape(batch), T_sc.reshape((*batch, 4, 4))
    note = "" if batch else _note(int(event), T_se, T_sc, float(height), grasp_tol, place_tol)
    return CubeState(
        T_sc=T_sc,
        grasped=held.reshape(batch),
        T_ec=T_ec.reshape((*batch, 4, 4)),
        event=event,
        drop_height=np.where(_released(event), height, state.drop_height),
        note=note,
    )


def _step_tolerances(grasp_tol: Any, place_tol: Any) -> tuple[GraspTolerance, PlaceTolerance, Array, float]:
    """Both tolerances (defaults for None), the (4,) grasp ones in the kernels' order, the drop height."""
    grasp_tol = _tolerance(grasp_tol, "grasp_tol", GraspTolerance)
    place_tol = _tolerance(place_tol, "place_tol", PlaceTolerance)
    gtol = np.array([getattr(grasp_tol, f.name) for f in fields(grasp_tol)])
    return grasp_tol, place_tol, gtol, float(place_tol.max_drop_height)


@dataclass(frozen=True, eq=False)
class CubeTrack:
    """The cube through a whole rollout, one entry per row.

    Attributes:
        T_sc: (N, 4, 4) cube frame in {s} after each row.
        grasped: (N,) bool, the cube is held after the row.
        events: (row, CubeEvent, note) for every row whose event is not NONE, in order.
        final: the state after the last row.
    """

    T_sc: Array
    grasped: BoolArray
    events: tuple[tuple[int, CubeEvent, str], ...]
    final: CubeState


def _gripper(gripper: Any, name: str, shape: tuple[int, ...] | None = None) -> Array:
    """Gripper values checked: finite real numbers in [0, 1] (0 open, 1 closed), of ``shape`` if given."""
    g = checks.array(gripper, name, () if shape is None else shape, batch=shape is None)
    if np.any((g < 0.0) | (g > 1.0)):
        raise ValueError(f"{name} values must lie in [0, 1] (0 open, 1 closed), got {np.unique(g)}")
    return g


def track_cube(
    configs: Any,
    gripper: Any,
    cube_initial: Any,
    grasp_tol: GraspTolerance | None = None,
    place_tol: PlaceTolerance | None = None,
    geometry: YoubotGeometry = GEOMETRY,
) -> CubeTrack:
    """The cube through every row of a Scene 6 rollout: ``step_cube`` on each row, bit for bit.

    One kernel call (``_kernels.cube_track``) for all rows; each event's words are composed afterwards.

    Args:
        configs: (N, 12) robot configurations (phi, x, y, J1..J5, W1..W4), one per 0.01 s row.
        gripper: (N,) gripper column, 0 open and 1 closed.
        cube_initial: (3,) the cube's start (x, y, theta), m, m, rad, resting on the floor.
        grasp_tol: capture tolerances, ``GraspTolerance()`` by default.
        place_tol: drop-height tolerance, ``PlaceTolerance()`` by default.
        geometry: robot constants for ``ee_pose``.

    Returns:
        The cube pose and grasp flag after each row, and the rows where something happened.
    """
    grasp_tol, place_tol, gtol, drop = _step_tolerances(grasp_tol, place_tol)
    configs = checks.array(configs, "configs", (N_CONFIG,))
    if configs.ndim != 2 or len(configs) == 0:
        raise ValueError(f"configs must have shape (N, {N_CONFIG}) with N >= 1, got {configs.shape}")
    gripper = _gripper(gripper, "gripper", (len(configs),))
    start = checks.array(cube_initial, "cube_initial", (3,), batch=False)
    T_se = np.ascontiguousarray(ee_pose(configs, geometry))  # every row at once
    n = len(configs)
    T_sc, T_ec = _floor_frame(*start), np.eye(4)
    poses, grasped = np.empty((n, 4, 4)), np.empty(n, dtype=bool)
    event, height = np.empty(n, dtype=np.int8), np.empty(n)
    K.cube_track(
        T_se, _lanes(gripper, (n,), ()), T_sc, T_ec, False, gtol, drop, poses, grasped, event, height
    )
    rows = np.flatnonzero(event != CubeEvent.NONE)
    notes = [_note(int(event[r]), T_se[r], poses[r], float(height[r]), grasp_tol, place_tol) for r in rows]
    events = tuple((int(r), CubeEvent(int(event[r])), note) for r, note in zip(rows, notes, strict=True))
    releases = np.flatnonzero(_released(event))
    final = CubeState(
        T_sc=T_sc,
        grasped=np.array(grasped[-1]),
        T_ec=T_ec,
        event=np.array(event[-1]),
        drop_height=np.array(height[releases[-1]] if releases.size else np.nan),
        note=events[-1][2] if events and events[-1][0] == n - 1 else "",
    )
    return CubeTrack(T_sc=poses, grasped=grasped, events=events, final=final)


@dataclass(frozen=True)
class RolloutVerdict:
    """What the cube model says about a whole rollout.

    Attributes:
        grasped: the cube was captured at least once.
        placed: the cube ends resting on the floor (not in the gripper), within
            ``PlaceTolerance`` position and yaw of its goal.
        success: placed, and let go by the robot (released, not dropped from above
            ``max_drop_height``).
        grasp_row: row of the latest capture, or None if the cube was never captured.
        release_row: row where the latest capture ended (release or drop), or None if the cube
            is still held at the end (or was never captured).
        final_cube: (x, y, theta) of the cube after the last row (``planar_pose``), m, m, rad.
        reason: one or more sentences saying what happened and, on failure, why, with numbers.
        drop_height: m, height the cube was let go from at ``release_row`` (None if not).
        position_error: m, final centre vs goal centre.
        yaw_error: rad, final yaw vs goal yaw modulo 90 deg.
        events: (row, note) for every capture, closing on nothing, release and drop, in order.
    """

    grasped: bool
    placed: bool
    success: bool
    grasp_row: int | None
    release_row: int | None
    final_cube: tuple[float, float, float]
    reason: str
    drop_height: float | None = None
    position_error: float = float("nan")
    yaw_error: float = float("nan")
    events: tuple[tuple[int, str], ...] = ()


def _missed_text(events: tuple[tuple[int, CubeEvent, str], ...], after: int | None) -> str:
    """Describe the closes on nothing that happened after row ``after`` (all if None)."""
    rows = [r for r, e, _ in events if e == CubeEvent.CLOSED_ON_NOTHING and (after is None or r > after)]
    if not rows:
        return ""
    listed = ", ".join(str(r) for r in rows)
    return f" The gripper also closed on nothing at row{'s' if len(rows) > 1 else ''} {listed}."


def _reason(
    track: CubeTrack,
    grasp_row: int | None,
    release_row: int | None,
    placed: bool,
    place_text: str,
    place_tol: PlaceTolerance,
) -> str:
    """Compose the verdict's human sentence from the track."""
    misses = [(r, n) for r, e, n in track.events if e == CubeEvent.CLOSED_ON_NOTHING]
    if grasp_row is None:
        if not misses:
            return "Failure: the gripper never closed, so the cube was never picked up."
        row, note = misses[0]
        later = _missed_text(track.events, row)
        return f"Failure: at row {row} the gripper {note}; the cube was never picked up.{later}"
    if release_row is None:
        height = float(track.final.T_sc[2, 3]) - REST_HEIGHT
        return (
            f"Failure: the cube was grasped at row {grasp_row} but never released; it ends in the "
            f"gripper {_mm(height)} m above its resting height." + _missed_text(track.events, grasp_row)
        )
    drop = float(track.final.drop_height)
    dropped = drop > place_tol.max_drop_height
    success = placed and not dropped
    how = f"dropped at row {release_row} from" if dropped else f"released at row {release_row}"
    limit = _drop_limit(dropped, place_tol)
    later = _missed_text(track.events, release_row)
    return (
        f"{'Success' if success else 'Failure'}: the cube was grasped at row {grasp_row} and {how} "
        f"{_mm(drop)} m above its resting height{limit}; {place_text}.{later}"
    )


def replay(
    configs: Any,
    gripper: Any,
    cube_initial: Any,
    cube_goal: Any,
    grasp_tol: GraspTolerance | None = None,
    place_tol: PlaceTolerance | None = None,
    geometry: YoubotGeometry = GEOMETRY,
) -> RolloutVerdict:
    """Judge a Scene 6 rollout: was the cube grasped, placed on its goal and let go properly?

    Runs ``track_cube`` and judges the cube's final pose. A close on nothing after a release is
    only noted, a cube still in the gripper at the end is not placed, and a dropped cube is no
    success even when it lands on the goal.

    Args:
        configs: (N, 12) robot configurations, one per 0.01 s row (a Scene 6 CSV without its
            last column).
        gripper: (N,) the Scene 6 gripper column, 0 open and 1 closed.
        cube_initial: (3,) the cube's start (x, y, theta), m, m, rad.
        cube_goal: (3,) the cube's goal (x, y, theta), m, m, rad.
        grasp_tol: capture tolerances, ``GraspTolerance()`` by default.
        place_tol: place tolerances, ``PlaceTolerance()`` by default.
        geometry: robot constants for ``ee_pose``.

    Returns:
        The verdict, with row numbers, the final cube pose and a reason sentence.
    """
    place_tol = _tolerance(place_tol, "place_tol", PlaceTolerance)
    goal = checks.array(cube_goal, "cube_goal", (3,), batch=False)
    track = track_cube(configs, gripper, cube_initial, grasp_tol, place_tol, geometry)
    final = track.final
    grasp_row = release_row = None  # the latest capture and the release or drop that ended it
    for row, event, _ in track.events:
        if event == CubeEvent.CAPTURED:
            grasp_row, release_row = row, None
        elif event in (CubeEvent.RELEASED, CubeEvent.DROPPED):
            release_row = row
    errors = place_errors(final.T_sc, goal)
    placed = not final.grasped and bool(errors.within(place_tol))
    place_text = "; ".join(errors.failures(place_tol)) or _placed_text(errors, "it")
    drop = None if release_row is None else float(final.drop_height)
    success = placed and drop is not None and drop <= place_tol.max_drop_height
    return RolloutVerdict(
        grasped=grasp_row is not None,
        placed=placed,
        success=success,
        grasp_row=grasp_row,
        release_row=release_row,
        final_cube=tuple(float(v) for v in planar_pose(final.T_sc)),
        reason=_reason(track, grasp_row, release_row, placed, place_text, place_tol),
        drop_height=drop,
        position_error=float(errors.position),
        yaw_error=float(errors.yaw),
        events=tuple((row, note) for row, _, note in track.events),
    )
