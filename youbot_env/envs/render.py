"""Headless pygame drawing of the pick-and-place scene, and a window for ``render_mode="human"``.

``Renderer`` draws each frame off-screen (no display, no ``pygame.init()``) as a
``(height, width, 3)`` uint8 array; ``HumanWindow`` shows such frames. pygame is imported only
when one of them is built. The camera is a fixed oblique orthographic 3/4 view
(``AZIMUTH_DEG``, ``ELEVATION_DEG``): a point p in {s} (m) lands on pixel ``P @ p + offset``.
Surfaces are painted back to front: floor and grid, shadows, goal, then the chassis, arm,
gripper and cube sorted by depth along the view direction, then the reference triad and text.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable
from functools import partial
from types import ModuleType
from typing import Any

import numpy as np
from gymnasium import logger as gym_logger
from gymnasium.error import DependencyNotInstalled
from numpy.typing import NDArray

from youbot_env.core import validate as checks
from youbot_env.core.kinematics import arm_points, base_pose, ee_pose
from youbot_env.core.params import CUBE_SIDE, GEOMETRY, N_CONFIG, WHEELS, YoubotGeometry
from youbot_env.sim.config import MAX_RENDER_SIZE, MIN_RENDER_SIZE

Array = NDArray[np.float64]
Color = tuple[int, int, int]

AZIMUTH_DEG: float = -115.0
"""Camera azimuth about the {s} z axis from +x, deg: on the -y side, so the capstone's drive along
+x and the arm's reach are seen from the side and the goal at (0, -1) is in front."""
ELEVATION_DEG: float = 35.0
"""Camera elevation above the floor, deg."""

# Drawing-only sizes, m (KUKA youBot data sheet; our choice where it gives none). The kinematic
# constants (wheel positions, heights, arm screws) come from params.GEOMETRY.
CHASSIS_LENGTH = 0.58
CHASSIS_WIDTH = 0.38
CHASSIS_THICKNESS = 0.10
WHEEL_WIDTH = 0.06
LINK_WIDTHS = (0.06, 0.05, 0.045, 0.035)  # arm base turret, upper arm, forearm, wrist
FINGER_WIDTH = 0.014
FINGER_TIP = 0.015  # fingertips beyond {e}'s origin along e_z
FINGER_ROOT = 0.04  # palm behind {e}'s origin along -e_z
FINGER_HALF_GAP_OPEN = 0.045
FINGER_HALF_GAP_CLOSED = CUBE_SIDE / 2 + FINGER_WIDTH / 2  # fingers touch the cube's sides
TRIAD_LENGTH = 0.08
GRID_STEP = 0.5
GOAL_SCALE = 1.6  # goal square / cube side, so a cube placed on the goal leaves the outline visible
GOAL_MIN_PX = 16.0  # and at least this wide when zoomed out
FIT_MARGIN_XY = 0.45  # set_view keeps this much floor around each point (about the robot's half-diagonal)
FIT_HEIGHT = 0.6  # and this much room above it (the arm's reach)
WHEEL_SEGMENTS = 16

FLOOR: Color = (238, 236, 230)
GRID: Color = (214, 210, 201)
GRID_MAJOR: Color = (196, 191, 181)
SHADOW: Color = (206, 203, 196)
GOAL_FILL: Color = (206, 233, 206)
GOAL_EDGE: Color = (46, 150, 78)
CHASSIS: Color = (98, 110, 128)
CHASSIS_EDGE: Color = (40, 46, 58)
WHEEL_OUTER: Color = (58, 58, 64)
WHEEL_INNER: Color = (30, 30, 34)
WHEEL_SPOKE: Color = (150, 150, 158)
LINK: Color = (236, 128, 28)
LINK_EDGE: Color = (92, 46, 8)
JOINT: Color = (40, 42, 50)
FINGER: Color = (60, 62, 72)
CUBE: Color = (52, 112, 214)
CUBE_EDGE: Color = (20, 42, 96)
TEXT: Color = (40, 40, 48)
AXIS_COLORS: tuple[Color, Color, Color] = ((222, 40, 40), (30, 170, 60), (40, 80, 230))

_HEADLESS_DRIVERS = ("offscreen", "dummy")
"""SDL video drivers that open no visible window."""
_DISPLAY_VARIABLES = ("DISPLAY", "WAYLAND_DISPLAY", "SDL_VIDEODRIVER")
NO_DISPLAY_WARNING = (
    'render_mode="human": no display is available ({where}; {sdl}), so the frames are drawn '
    'off-screen and not shown; use render_mode="rgb_array" to get them'
)
"""The one warning of a ``HumanWindow`` that cannot show its frames (``{where}``, ``{sdl}`` filled in)."""
_LIGHT = np.array([0.35, -0.55, 1.0]) / np.linalg.norm([0.35, -0.55, 1.0])
_BOX_FACES = (  # corner indices (counter-clockwise seen from outside) and outward normal, in the box frame
    ((1, 3, 7, 5), (1.0, 0.0, 0.0)),
    ((0, 4, 6, 2), (-1.0, 0.0, 0.0)),
    ((2, 6, 7, 3), (0.0, 1.0, 0.0)),
    ((0, 1, 5, 4), (0.0, -1.0, 0.0)),
    ((4, 5, 7, 6), (0.0, 0.0, 1.0)),
    ((0, 2, 3, 1), (0.0, 0.0, -1.0)),
)
_BOX_NORMALS = np.array([n for _, n in _BOX_FACES])
_UNIT_BOX = np.array([[x, y, z] for z in (-0.5, 0.5) for y in (-0.5, 0.5) for x in (-0.5, 0.5)])
"""(8, 3) corners of the unit cube centred at the origin; corner i has bits (x, y, z) = i."""


def _import_pygame() -> ModuleType:
    """Import pygame quietly, or explain how to install it."""
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    try:
        import pygame
    except ImportError as exc:
        raise PygameNotInstalled("pygame is needed for rendering: pip install pygame") from exc
    return pygame


class PygameNotInstalled(DependencyNotInstalled, ImportError):
    """pygame is missing; catchable as ``ImportError`` or ``gymnasium.error.DependencyNotInstalled``."""


def _view_axes(azimuth_deg: float, elevation_deg: float) -> tuple[Array, Array, Array]:
    """Return the camera's (right, up, toward) unit vectors in {s}; ``toward`` points at the camera."""
    az, el = np.radians(azimuth_deg), np.radians(elevation_deg)
    toward = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    right = np.array([-np.sin(az), np.cos(az), 0.0])
    return right, np.cross(toward, right), toward


def _shade(color: Color, normal: Array) -> Color:
    """Lambert shading of a face with unit outward ``normal`` (3,) in {s}."""
    k = 0.62 + 0.38 * max(0.0, float(normal @ _LIGHT))
    return (int(color[0] * k), int(color[1] * k), int(color[2] * k))


def _pairs(pix: Array, idx: tuple[int, ...]) -> list[tuple[float, float]]:
    return [(float(pix[i, 0]), float(pix[i, 1])) for i in idx]


def _chassis_model(geometry: YoubotGeometry) -> tuple[Array, Array, Array]:
    """Points of the chassis in {b}: box corners (8, 3), wheel rims (4, 2, S, 3), wheel hubs (4, 2, 3).

    Wheel i (capstone order: front-left, front-right, rear-right, rear-left) turns about {b}'s y
    axis at (+-l, +-w, r - chassis_height); its two rims sit at +-WHEEL_WIDTH / 2 along y, the
    outer rim first.
    """
    box = _UNIT_BOX * (CHASSIS_LENGTH, CHASSIS_WIDTH, CHASSIS_THICKNESS)
    r, hl, hw = geometry.wheel_radius, geometry.half_length, geometry.half_width
    centres = np.array([[hl, hw], [hl, -hw], [-hl, -hw], [-hl, hw]])
    t = np.linspace(0.0, 2.0 * np.pi, WHEEL_SEGMENTS, endpoint=False)
    rims = np.empty((4, 2, WHEEL_SEGMENTS, 3))
    hubs = np.empty((4, 2, 3))
    for i, (cx, cy) in enumerate(centres):
        for j, dy in enumerate((0.5 * WHEEL_WIDTH, -0.5 * WHEEL_WIDTH)):
            y = cy + np.sign(cy) * dy
            hubs[i, j] = (cx, y, r - geometry.chassis_height)
            rims[i, j, :, 0] = cx + r * np.cos(t)
            rims[i, j, :, 1] = y
            rims[i, j, :, 2] = hubs[i, j, 2] + r * np.sin(t)
    return box, rims, hubs


class Renderer:
    """Off-screen renderer of the youBot scene with a fixed oblique orthographic camera.

    Args:
        width: image width, px, in [``sim.config.MIN_RENDER_SIZE``, ``MAX_RENDER_SIZE``] (16-4096).
        height: image height, px, in [16, 4096].
        view_center: (x, y) floor point in {s} shown at the image centre, m; None for the origin.
        view_span: floor distance shown across the smaller image side, m (> 0).
        geometry: robot constants (wheel positions, heights, arm).

    Raises:
        PygameNotInstalled: pygame is missing (an ``ImportError``).
        TypeError: a size that is not an integer, a span that is not a number.
        ValueError: a size out of range, a span <= 0, a view centre that is not 2 finite numbers.

    Example:
        >>> import pytest; _ = pytest.importorskip("pygame")
        >>> from youbot_env.core.task import cube_pose
        >>> r = Renderer(160, 120)
        >>> r.frame(np.zeros(12), 0.0, cube_pose(1.0, 0.0, 0.0), (0.0, -1.0, 0.0)).shape
        (120, 160, 3)
        >>> r.close()
    """

    def __init__(
        self,
        width: int = 480,
        height: int = 480,
        *,
        view_center: tuple[float, float] | None = None,
        view_span: float = 3.0,
        geometry: YoubotGeometry = GEOMETRY,
    ) -> None:
        self.width = checks.integer(width, "width", low=MIN_RENDER_SIZE, high=MAX_RENDER_SIZE)
        self.height = checks.integer(height, "height", low=MIN_RENDER_SIZE, high=MAX_RENDER_SIZE)
        view_span = checks.number(view_span, "view_span", low=0.0, open_low=True)
        center = (0.0, 0.0) if view_center is None else view_center
        center = checks.as_array(center, "view_center", (2,), batch=False)
        self._pg = _import_pygame()
        self._geometry = geometry
        self._right, self._up, self._toward = _view_axes(AZIMUTH_DEG, ELEVATION_DEG)
        self._box, self._rims, self._hubs = _chassis_model(geometry)
        self._surface = self._pg.Surface((self.width, self.height), 0, 32)
        self._background = self._pg.Surface((self.width, self.height), 0, 32)
        self._channels = self._channel_bytes()
        self._font: Any = None
        self._font_tried = False
        self._text_cache: tuple[str, list[Any]] | None = None
        self._set_camera(min(self.width, self.height) / float(view_span), np.array([*center, 0.0]))

    def _set_camera(self, scale: float, center: Array) -> None:
        """Map ``center`` (3,) in {s} to the image centre at ``scale`` px/m and redraw the floor."""
        self.scale = float(scale)
        self._P = self.scale * np.stack([self._right, -self._up])
        self._offset = np.array([self.width / 2.0, self.height / 2.0]) - self._P @ center
        self._draw_background()

    def project(self, points: Array) -> Array:
        """Project points of {s} to pixel coordinates.

        Args:
            points: (N, 3) or (3,) positions in {s}, m.

        Returns:
            (N, 2) or (2,) pixel (column, row) coordinates, float; row 0 is the image top.

        Example:
            >>> import pytest; _ = pytest.importorskip("pygame")
            >>> Renderer(100, 100).project(np.zeros(3))  # the default view centres the origin
            array([50., 50.])
        """
        return np.asarray(points, dtype=np.float64) @ self._P.T + self._offset

    def set_view(self, points_xy: Array) -> None:
        """Fit the camera on floor points, each padded by ``FIT_MARGIN_XY`` m and ``FIT_HEIGHT`` m up.

        Args:
            points_xy: (N, 2) floor points (x, y) in {s}, m, N >= 1.

        Raises:
            ValueError: wrong shape or non-finite values.
        """
        pts = np.asarray(points_xy, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) == 0 or not np.all(np.isfinite(pts)):
            raise ValueError(f"points_xy must be a finite (N, 2) array with N >= 1, got shape {pts.shape}")
        pad = np.array([[dx, dy, z] for dx in (-1, 1) for dy in (-1, 1) for z in (0.0, 1.0)])
        pad[:, :2] *= FIT_MARGIN_XY
        pad[:, 2] *= FIT_HEIGHT
        cloud = (np.column_stack([pts, np.zeros(len(pts))])[:, None, :] + pad).reshape(-1, 3)
        uv = cloud @ np.stack([self._right, self._up]).T
        lo, hi = uv.min(axis=0), uv.max(axis=0)
        scale = min(self.width / (hi[0] - lo[0]), self.height / (hi[1] - lo[1]))
        mid = 0.5 * (lo + hi)
        # The 3D point whose (right, up) coordinates are ``mid``: any point on that view ray works.
        self._set_camera(scale, mid[0] * self._right + mid[1] * self._up)

    def _floor_point(self, pixel: tuple[float, float]) -> Array:
        """Return the (x, y) floor point (z = 0) seen at ``pixel``."""
        return np.linalg.solve(self._P[:, :2], np.asarray(pixel, dtype=np.float64) - self._offset)

    def _draw_background(self) -> None:
        """Paint the floor with a GRID_STEP grid (whole metres darker) and a small {s} triad."""
        pg, bg = self._pg, self._background
        bg.fill(FLOOR)
        corners = [(0.0, 0.0), (self.width, 0.0), (0.0, self.height), (self.width, self.height)]
        xy = np.array([self._floor_point(c) for c in corners])
        (x0, y0), (x1, y1) = xy.min(axis=0), xy.max(axis=0)
        for axis, (a0, a1, b0, b1) in enumerate(((x0, x1, y0, y1), (y0, y1, x0, x1))):
            for k in range(int(np.ceil(a0 / GRID_STEP)), int(np.floor(a1 / GRID_STEP)) + 1):
                ends = np.array([[k * GRID_STEP, b0, 0.0], [k * GRID_STEP, b1, 0.0]])
                if axis == 1:
                    ends[:, :2] = ends[:, 1::-1]
                p = self.project(ends)
                color = GRID_MAJOR if k % 2 == 0 else GRID
                pg.draw.aaline(bg, color, tuple(p[0]), tuple(p[1]))
        origin = self.project(np.zeros(3))
        for axis in range(2):
            tip = self.project(np.eye(3)[axis] * 0.25)
            pg.draw.line(bg, AXIS_COLORS[axis], tuple(origin), tuple(tip), 2)

    def frame(
        self,
        config: Array,
        gripper: float,
        T_sc: Array,
        goal: tuple[float, float, float] | None,
        T_se_ref: Array | None = None,
        text: str | None = None,
    ) -> NDArray[np.uint8]:
        """Draw the scene and return it as an image.

        Args:
            config: (12,) robot configuration (phi, x, y, J1..J5, W1..W4), rad / m.
            gripper: 0 open .. 1 closed; the fingers' gap is interpolated in between.
            T_sc: (4, 4) cube pose, {c} in {s} (centre of the 5 cm cube).
            goal: (x, y, theta) of the cube's goal on the floor, m, m, rad; None draws no goal.
            T_se_ref: (4, 4) reference end-effector pose in {s}, drawn as an RGB triad; optional.
            text: lines drawn at the top-left (none if pygame has no font support).

        Returns:
            (height, width, 3) uint8 RGB image, a fresh array.

        Raises:
            ValueError: wrong shapes.
        """
        config = np.asarray(config, dtype=np.float64)
        T_sc = np.asarray(T_sc, dtype=np.float64)
        if config.shape != (N_CONFIG,):
            raise ValueError(f"config must have shape (12,), got {config.shape}")
        if T_sc.shape != (4, 4):
            raise ValueError(f"T_sc must have shape (4, 4), got {T_sc.shape}")
        surf = self._surface
        surf.blit(self._background, (0, 0))
        T_sb = base_pose(config, self._geometry)
        arm = arm_points(config, self._geometry)
        cube = T_sc[:3, :3] @ (_UNIT_BOX * CUBE_SIDE).T + T_sc[:3, 3:4]  # (3, 8) corners in {s}
        self._draw_shadows(T_sb, arm, cube.T)
        if goal is not None:
            self._draw_goal(goal)
        self._draw_bodies(config, float(gripper), T_sb, arm, T_sc, cube.T)
        if T_se_ref is not None:
            self._draw_triad(np.asarray(T_se_ref, dtype=np.float64))
        if text:
            self._draw_text(text)
        return self._pixels()

    def _draw_shadows(self, T_sb: Array, arm: Array, cube: Array) -> None:
        """Drop the chassis, arm and cube straight down onto the floor in a darker floor colour."""
        pg = self._pg
        flat = self._P[:, :2]
        box = (self._box[:4] @ T_sb[:3, :3].T + T_sb[:3, 3])[:, :2] * 1.04
        box -= T_sb[:2, 3] * 0.04  # 4 % larger about the chassis centre, like a soft penumbra
        pg.draw.polygon(self._surface, SHADOW, _pairs(box @ flat.T + self._offset, (0, 1, 3, 2)))
        shadow = arm[:, :2] @ flat.T + self._offset
        pg.draw.lines(self._surface, SHADOW, False, _pairs(shadow, (0, 1, 2, 3, 4)), self._px(0.03))
        if cube[:, 2].min() > 1e-3:  # a cube resting on the floor hides its own shadow
            pg.draw.polygon(self._surface, SHADOW, _pairs(cube[:, :2] @ flat.T + self._offset, (0, 1, 3, 2)))

    def _draw_goal(self, goal: tuple[float, float, float]) -> None:
        """Outline the cube's goal footprint on the floor, with a tick along the goal's x axis."""
        x, y, theta = (float(v) for v in goal)
        c, s = np.cos(theta), np.sin(theta)
        half = 0.5 * max(GOAL_SCALE * CUBE_SIDE, GOAL_MIN_PX / self.scale)
        local = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1], [0, 0], [1.8, 0]]) * half
        xy = local @ np.array([[c, s], [-s, c]]) + (x, y)
        pix = xy @ self._P[:, :2].T + self._offset
        square = _pairs(pix, (0, 1, 2, 3))
        pg = self._pg
        pg.draw.polygon(self._surface, GOAL_FILL, square)
        pg.draw.lines(self._surface, GOAL_EDGE, True, square, max(1, self._px(0.008)))
        pg.draw.line(self._surface, GOAL_EDGE, tuple(pix[4]), tuple(pix[5]), max(1, self._px(0.008)))

    def _px(self, metres: float) -> int:
        """A line width of ``metres`` at the current zoom, at least 2 px."""
        return max(2, round(metres * self.scale))

    def _draw_bodies(
        self, config: Array, gripper: float, T_sb: Array, arm: Array, T_sc: Array, cube: Array
    ) -> None:
        """Paint chassis, wheels, arm, gripper and cube back to front (depth along the view)."""
        toward = self._toward
        cube_depth = float(T_sc[:3, 3] @ toward)
        behind = cube_depth < float(T_sb[:3, 3] @ toward)
        cube_normals = _BOX_NORMALS @ T_sc[:3, :3].T
        draw_cube = partial(self._draw_faces, self.project(cube), cube_normals, CUBE, CUBE_EDGE)
        if behind:
            draw_cube()
        self._draw_chassis(config, T_sb)
        items = self._arm_items(config, gripper, T_sb, arm)
        if not behind:
            items.append((cube_depth, draw_cube))
        for _, draw in sorted(items, key=lambda item: item[0]):
            draw()

    def _draw_chassis(self, config: Array, T_sb: Array) -> None:
        """Box with its visible faces filled and outlined; wheels on the far side first."""
        R = T_sb[:3, :3]
        M, b = self._P @ R, self._P @ T_sb[:3, 3] + self._offset
        toward_b = R.T @ self._toward  # the view direction in {b}
        near = [i for i in range(4) if self._hubs[i, 0, 1] * toward_b[1] > 0.0]
        far = [i for i in range(4) if i not in near]
        for i in far:
            self._draw_wheel(i, M, b, toward_b, float(config[WHEELS][i]))
        self._draw_faces(self._box @ M.T + b, _BOX_NORMALS @ R.T, CHASSIS, CHASSIS_EDGE)
        for i in near:
            self._draw_wheel(i, M, b, toward_b, float(config[WHEELS][i]))

    def _draw_wheel(self, i: int, M: Array, b: Array, toward_b: Array, angle: float) -> None:
        """Wheel ``i`` as its two rims, farther first, and a spoke at wheel angle ``angle`` (rad).

        ``M`` (2, 3) and ``b`` (2,) map {b} to pixels; ``toward_b`` (3,) is the view direction in {b}.
        """
        pg, surf = self._pg, self._surface
        hubs = self._hubs[i]
        near = int(hubs[1] @ toward_b > hubs[0] @ toward_b)
        for j, color in ((1 - near, WHEEL_INNER), (near, WHEEL_OUTER)):
            pg.draw.polygon(surf, color, _pairs(self._rims[i, j] @ M.T + b, tuple(range(WHEEL_SEGMENTS))))
        r = 0.75 * self._geometry.wheel_radius
        c, s = np.cos(angle), np.sin(angle)
        # A positive wheel angle turns the wheel about {b}'s +y axis (it rolls the robot forward).
        e = (hubs[near] + np.array([[r * c, 0.0, -r * s], [-r * c, 0.0, r * s]])) @ M.T + b
        pg.draw.aaline(surf, WHEEL_SPOKE, tuple(e[0]), tuple(e[1]))

    def _arm_items(
        self, config: Array, gripper: float, T_sb: Array, arm: Array
    ) -> list[tuple[float, Callable[[], None]]]:
        """Depth-keyed drawing steps for the arm links, joints and gripper fingers."""
        T_se = ee_pose(config, self._geometry)
        palm = T_se[:3, 3] - FINGER_ROOT * T_se[:3, 2]
        chain = np.vstack([arm[:4], palm[None]])  # arm base, J2, J3, J4, palm
        # The arm base {0} sits inside the chassis box: start the drawn arm on the box's lid.
        chain[0, 2] = max(chain[0, 2], T_sb[2, 3] + 0.5 * CHASSIS_THICKNESS)
        return self._link_items(chain) + self._gripper_items(T_se, palm, gripper)

    def _link_items(self, chain: Array) -> list[tuple[float, Callable[[], None]]]:
        """Drawing steps for the 4 links through ``chain`` (5, 3), points in {s}."""
        pix = self.project(chain)
        depth = chain @ self._toward
        seg = 0.5 * (depth[:-1] + depth[1:])
        # Joint J2..J4 (chain index 1..3) is painted with the nearer of its two links, so it lies on both.
        owner = {j: j - 1 if seg[j - 1] >= seg[j] else j for j in (1, 2, 3)}
        joint_radius = 0.55 * self._px(max(LINK_WIDTHS)) + 1.0
        items: list[tuple[float, Callable[[], None]]] = []
        for k in range(4):
            joints = pix[[j for j in (1, 2, 3) if owner[j] == k]]
            color = JOINT if k == 0 else LINK
            width = self._px(LINK_WIDTHS[k])
            step = self._bar_step(pix[k], pix[k + 1], width, color, LINK_EDGE, joints, joint_radius)
            items.append((float(seg[k]), step))
        return items

    def _gripper_items(
        self, T_se: Array, palm: Array, gripper: float
    ) -> list[tuple[float, Callable[[], None]]]:
        """Drawing steps for the palm and the two fingers, which close along e_y as ``gripper`` -> 1."""
        closed = min(max(gripper, 0.0), 1.0)
        half = FINGER_HALF_GAP_OPEN + (FINGER_HALF_GAP_CLOSED - FINGER_HALF_GAP_OPEN) * closed
        y_e = half * T_se[:3, 1]
        tip = T_se[:3, 3] + FINGER_TIP * T_se[:3, 2]
        parts = np.array([[palm - y_e, palm + y_e], [palm - y_e, tip - y_e], [palm + y_e, tip + y_e]])
        pix = self.project(parts.reshape(-1, 3)).reshape(3, 2, 2)
        depth = parts.mean(axis=1) @ self._toward
        width = self._px(FINGER_WIDTH)
        return [(float(d), self._bar_step(a, b, width, FINGER)) for d, (a, b) in zip(depth, pix, strict=True)]

    def _bar_step(
        self,
        a: Array,
        b: Array,
        width: int,
        color: Color,
        outline: Color | None = None,
        joints: Array = (),
        joint_radius: float = 0.0,
    ) -> Callable[[], None]:
        """A drawing step: a round-capped bar from pixel ``a`` to ``b`` (outlined if given), its joints."""
        pg, surf = self._pg, self._surface
        pa, pb = (float(a[0]), float(a[1])), (float(b[0]), float(b[1]))

        def bar(c: Color, w: int, radius: float) -> None:
            pg.draw.line(surf, c, pa, pb, w)
            for p in (pa, pb):
                pg.draw.circle(surf, c, p, radius)

        def step() -> None:
            if outline is not None:
                bar(outline, width + 2, width / 2.0 + 1.0)
            bar(color, width, width / 2.0)
            for q in joints:
                pg.draw.circle(surf, JOINT, (float(q[0]), float(q[1])), joint_radius)

        return step

    def _draw_faces(self, pix: Array, normals: Array, color: Color, edge: Color) -> None:
        """A box's visible faces, shaded and outlined: ``pix`` (8, 2) corners, ``normals`` (6, 3) in {s}."""
        for (idx, _), n in zip(_BOX_FACES, normals, strict=True):
            if n @ self._toward > 0.0:  # back-face culling
                face = _pairs(pix, idx)
                self._pg.draw.polygon(self._surface, _shade(color, n), face)
                self._pg.draw.aalines(self._surface, edge, True, face)

    def _draw_triad(self, T: Array) -> None:
        """Axes of the pose ``T`` (4, 4) as x red, y green, z blue lines of TRIAD_LENGTH m."""
        pg, surf = self._pg, self._surface
        o = T[:3, 3]
        pts = np.vstack([o, o + TRIAD_LENGTH * T[:3, :3].T])
        pix = self.project(pts)
        width = max(2, self._px(0.01))
        origin = (float(pix[0, 0]), float(pix[0, 1]))
        for k in np.argsort(pts[1:] @ self._toward):  # the axis pointing away from the camera first
            pg.draw.line(surf, AXIS_COLORS[k], origin, (float(pix[k + 1, 0]), float(pix[k + 1, 1])), width)
        pg.draw.circle(surf, (30, 30, 30), origin, width * 0.8)

    def _draw_text(self, text: str) -> None:
        """Blit ``text``'s lines at the top-left if a font is available; otherwise do nothing."""
        font = self._get_font()
        if font is None:
            return
        if self._text_cache is None or self._text_cache[0] != text:
            self._text_cache = (text, [font.render(line, True, TEXT) for line in text.split("\n")])
        for i, image in enumerate(self._text_cache[1]):
            self._surface.blit(image, (6, 4 + i * font.get_linesize()))

    def _get_font(self) -> Any:
        """Return pygame's default font, initialising ``pygame.font`` once; None if it cannot be used."""
        if not self._font_tried:
            self._font_tried = True
            try:
                font = self._pg.font
                if not font.get_init():
                    font.init()
                if font.get_init():
                    self._font = font.Font(None, max(14, self.height // 24))
            except (self._pg.error, ImportError, NotImplementedError, OSError, AttributeError):
                self._font = None
        return self._font

    def _channel_bytes(self) -> tuple[int, int, int]:
        """Byte offsets of R, G, B inside one 32-bit pixel of the drawing surface."""
        shifts = self._surface.get_shifts()[:3]
        if sys.byteorder == "little":
            return (shifts[0] // 8, shifts[1] // 8, shifts[2] // 8)
        return (3 - shifts[0] // 8, 3 - shifts[1] // 8, 3 - shifts[2] // 8)

    def _pixels(self) -> NDArray[np.uint8]:
        """Copy the surface into a new (height, width, 3) RGB array (per channel from the raw buffer)."""
        surf = self._surface
        raw = np.frombuffer(surf.get_buffer().raw, dtype=np.uint8)
        raw = raw.reshape(self.height, surf.get_pitch() // 4, 4)[:, : self.width]
        out = np.empty((self.height, self.width, 3), dtype=np.uint8)
        for k, byte in enumerate(self._channels):
            out[..., k] = raw[..., byte]
        return out

    def close(self) -> None:
        """Release the font and cached text; the surfaces are freed with the object. Idempotent."""
        self._text_cache = None
        self._font = None


class HumanWindow:
    """A pygame window that shows rendered frames, for ``render_mode="human"``.

    Without a display it degrades as Gymnasium's pygame envs do: SDL's invisible "offscreen"
    driver, or a plain off-screen surface if SDL starts no video driver. Unlike them it says so:
    ``unseen`` holds the reason (``NO_DISPLAY_WARNING``) and :meth:`warn_unseen` logs it once;
    the env calls it at its first step (building, reset and render stay silent, as
    ``check_env`` does them). Nothing to say when ``SDL_VIDEODRIVER`` asks for "offscreen" or "dummy".

    Args:
        width: window width, px (>= 1).
        height: window height, px (>= 1).
        fps: frame rate that ``show`` holds to, frames/s (>= 1).

    Attributes:
        on_display: the frames go to SDL's display surface (a window, or the offscreen driver's).
        unseen: why nobody can see the frames (the warning), or None.

    Raises:
        PygameNotInstalled: pygame is missing.
        TypeError: a size or ``fps`` that is not an integer.
        ValueError: a size or ``fps`` < 1.
    """

    def __init__(self, width: int, height: int, fps: int) -> None:
        self.width = checks.integer(width, "width", low=1)
        self.height = checks.integer(height, "height", low=1)
        self.fps = checks.integer(fps, "fps", low=1)
        self._pg = pg = _import_pygame()
        self.on_display = False
        self.unseen: str | None = None
        self._screen = self._open_window()
        if self.on_display:
            pg.display.set_caption("youbot_env")
        self._clock = pg.time.Clock()
        self._open = True

    def _open_window(self) -> Any:
        """The surface ``show`` draws on: a display window, or an off-screen one (``unseen`` says why)."""
        pg = self._pg
        requested = [d.strip().lower() for d in os.environ.get("SDL_VIDEODRIVER", "").split(",")]
        try:
            pg.display.init()
            screen = pg.display.set_mode((self.width, self.height))
        except pg.error as exc:
            pg.display.quit()
            self.unseen = NO_DISPLAY_WARNING.format(where=_where(), sdl=f"SDL says: {exc}")
            return pg.Surface((self.width, self.height), 0, 32)
        self.on_display = True
        driver = pg.display.get_driver()
        if driver in _HEADLESS_DRIVERS and driver not in requested:
            self.unseen = NO_DISPLAY_WARNING.format(where=_where(), sdl=f"SDL video driver {driver!r}")
        return screen

    def warn_unseen(self) -> None:
        """Log ``unseen`` (through ``gymnasium.logger.warn``) if the frames cannot be seen; once."""
        if self.unseen is not None:
            gym_logger.warn(self.unseen)
            self.unseen = None

    def show(self, frame: NDArray[np.uint8]) -> None:
        """Blit a (height, width, 3) uint8 frame, pump window events and wait to hold ``fps``.

        A frame of another size is scaled to the window.
        """
        if not self._open:
            raise RuntimeError("HumanWindow.show() called after close()")
        pg = self._pg
        frame = np.ascontiguousarray(frame, dtype=np.uint8)
        if frame.ndim != 3 or frame.shape[2] != 3:
            raise ValueError(f"frame must have shape (height, width, 3), got {frame.shape}")
        image = pg.image.frombuffer(frame.tobytes(), (frame.shape[1], frame.shape[0]), "RGB")
        if image.get_size() != (self.width, self.height):
            image = pg.transform.smoothscale(image, (self.width, self.height))
        self._screen.blit(image, (0, 0))
        if self.on_display:
            pg.event.pump()
            pg.display.flip()
        self._clock.tick(self.fps)

    def close(self) -> None:
        """Close the window (shut pygame's display module down). Idempotent."""
        if self._open:
            self._open = False
            if self.on_display:
                self._pg.display.quit()


def _where() -> str:
    """Which display variables are set, for the no-display warning."""
    shown = [f"{k}={os.environ[k]!r}" for k in _DISPLAY_VARIABLES if os.environ.get(k)]
    return ", ".join(shown) if shown else "DISPLAY and WAYLAND_DISPLAY are not set"
