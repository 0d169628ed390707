"""The headless renderer: image contract, where things are drawn, determinism, the human window."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

pytest.importorskip("pygame")

from youbot_env.core.kinematics import arm_points
from youbot_env.core.params import CUBE_GOAL, CUBE_INITIAL, CUBE_SIDE, T_SE_INITIAL_REFERENCE
from youbot_env.core.task import cube_pose
from youbot_env.envs.render import HumanWindow, PygameNotInstalled, Renderer, _import_pygame

START = np.array([-0.6, -0.2, 0.25, 0.0, -0.2, -0.7, -1.2, 0.0, 0.0, 0.0, 0.0, 0.0])
SCENE_XY = np.array([START[1:3], CUBE_INITIAL[:2], CUBE_GOAL[:2]])


@pytest.fixture
def renderer():
    r = Renderer(480, 480)
    r.set_view(SCENE_XY)
    yield r
    r.close()


def draw(r: Renderer, config=START, gripper=0.0, cube=CUBE_INITIAL, goal=CUBE_GOAL, ref=None, text=None):
    return r.frame(config, gripper, cube_pose(*cube), goal, ref, text)


def changed(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N, 2) (column, row) pixel coordinates where the two images differ."""
    rows, cols = np.nonzero(np.any(a != b, axis=-1))
    return np.column_stack([cols, rows])


@pytest.mark.parametrize(("width", "height"), [(480, 480), (320, 240)])
def test_frame_shape_and_dtype(width, height):
    r = Renderer(width, height)
    img = draw(r)
    assert img.shape == (height, width, 3)
    assert img.dtype == np.uint8
    assert img.flags.c_contiguous and img.flags.writeable


def test_frame_is_not_blank(renderer):
    img = draw(renderer, ref=T_SE_INITIAL_REFERENCE)
    colours = np.unique(img.reshape(-1, 3), axis=0)
    assert len(colours) > 100
    # The floor dominates, but the robot, cube and goal take a visible share of the image.
    _, counts = np.unique(img.reshape(-1, 3), axis=0, return_counts=True)
    assert counts.max() < 0.97 * img.shape[0] * img.shape[1]


def test_project_default_view_centres_the_origin():
    r = Renderer(200, 100, view_center=(0.0, 0.0), view_span=2.0)
    np.testing.assert_allclose(r.project(np.zeros(3)), [100.0, 50.0])
    assert r.project(np.zeros((7, 3))).shape == (7, 2)
    # Orthographic: equal steps in {s} give equal steps in pixels; height moves a point up the image.
    p = r.project(np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 0, 1.0]]))
    np.testing.assert_allclose(p[2] - p[1], p[1] - p[0])
    assert p[3, 1] < p[0, 1]


def test_set_view_keeps_the_scene_in_the_image(renderer):
    for x, y in SCENE_XY:
        for z in (0.0, 0.5):
            u, v = renderer.project(np.array([x, y, z]))
            assert 0 < u < renderer.width and 0 < v < renderer.height
    assert renderer.scale > 480 / 4.0  # fitted tighter than a 4 m span: the scene fills the image


def test_cube_is_drawn_where_it_is(renderer):
    a, b = (0.9, -0.3, 0.0), (-0.5, -0.9, 0.4)  # far apart and clear of the robot
    img_a, img_b = draw(renderer, cube=a), draw(renderer, cube=b)
    diff = changed(img_a, img_b)
    assert len(diff) > 2 * (CUBE_SIDE * renderer.scale) ** 2 * 0.5
    centres = renderer.project(np.array([[a[0], a[1], CUBE_SIDE / 2], [b[0], b[1], CUBE_SIDE / 2]]))
    dist = np.linalg.norm(diff[:, None, :] - centres[None], axis=-1)  # (N, 2)
    radius = CUBE_SIDE * renderer.scale + 3.0  # half the cube's projected diagonal is less than one side
    assert np.all(dist.min(axis=1) < radius), "pixels changed away from both cube positions"
    assert np.sum(dist[:, 0] < radius) > 20 and np.sum(dist[:, 1] < radius) > 20


def test_moving_the_arm_changes_pixels_near_the_arm(renderer):
    bent = START.copy()
    bent[4] += 0.5  # J2
    diff = changed(draw(renderer), draw(renderer, config=bent))
    assert len(diff) > 100
    near = np.vstack([renderer.project(arm_points(START)), renderer.project(arm_points(bent))])
    reach = 0.35 * renderer.scale  # the wrist, gripper and shadows lie within this of a joint
    assert np.all(np.linalg.norm(diff[:, None, :] - near[None], axis=-1).min(axis=1) < reach)


def test_gripper_wheels_triad_and_goal_change_pixels(renderer):
    base = draw(renderer)
    assert len(changed(base, draw(renderer, gripper=1.0))) > 0
    turned = START.copy()
    turned[8:] += 1.0
    assert len(changed(base, draw(renderer, config=turned))) > 0
    assert len(changed(base, draw(renderer, goal=None))) > 0
    with_ref = draw(renderer, ref=T_SE_INITIAL_REFERENCE)
    assert len(changed(base, with_ref)) > 0
    for colour in ((222, 40, 40), (30, 170, 60), (40, 80, 230)):  # the triad's x, y, z axes
        assert np.any(np.all(with_ref == colour, axis=-1))


def test_text_is_drawn_top_left_if_fonts_work(renderer):
    base = draw(renderer)
    diff = changed(base, draw(renderer, text="t = 1.23 s"))
    if len(diff) == 0:
        pytest.skip("pygame.font is unavailable here; text is skipped silently")
    assert diff[:, 0].max() < renderer.width / 2 and diff[:, 1].max() < renderer.height / 6


def test_frame_is_a_fresh_copy(renderer):
    first = draw(renderer)
    keep = first.copy()
    first[:] = 0
    second = draw(renderer)
    np.testing.assert_array_equal(second, keep)
    assert not np.shares_memory(first, second)


def test_frames_are_deterministic(renderer):
    other = Renderer(480, 480)
    other.set_view(SCENE_XY)
    args = {"gripper": 0.3, "ref": T_SE_INITIAL_REFERENCE, "text": "hello"}
    a = draw(renderer, **args)
    np.testing.assert_array_equal(a, draw(renderer, **args))
    np.testing.assert_array_equal(a, draw(other, **args))


def test_cube_behind_the_chassis_is_hidden_by_it():
    r = Renderer(480, 480, view_center=(0.0, 0.0), view_span=1.5)
    config = np.zeros(12)
    # The camera is on the -y side: a cube just past the chassis' +y face (y = 0.19 m) sits low
    # enough behind the 0.146 m-high deck to be covered completely.
    hidden = r.frame(config, 0.0, cube_pose(-0.05, 0.225, 0.0), None)
    absent = r.frame(config, 0.0, cube_pose(3.0, 3.0, 0.0), None)
    assert len(changed(hidden, absent)) == 0
    seen = r.frame(config, 0.0, cube_pose(-0.05, -0.3, 0.0), None)  # the near side: in plain view
    assert len(changed(seen, absent)) > 50


@pytest.mark.parametrize(
    "bad",
    [
        {"config": np.zeros(8)},
        {"T_sc": np.eye(3)},
    ],
)
def test_frame_rejects_bad_shapes(renderer, bad):
    kwargs = {"config": START, "gripper": 0.0, "T_sc": cube_pose(1, 0, 0), "goal": CUBE_GOAL, **bad}
    with pytest.raises(ValueError, match="must have shape"):
        renderer.frame(**kwargs)


def test_bad_constructor_and_view_arguments():
    with pytest.raises(ValueError, match=r"width must be an integer in \[16, 4096\], got 8"):
        Renderer(8, 480)
    with pytest.raises(TypeError, match=r"height must be an integer in \[16, 4096\], got 48.5 \(float\)"):
        Renderer(64, 48.5)
    with pytest.raises(ValueError, match=r"view_span must be a finite number in \(0, inf\), got 0.0"):
        Renderer(view_span=0.0)
    with pytest.raises(ValueError, match=r"view_center must be finite, got nan"):
        Renderer(view_center=(np.nan, 0.0))
    with pytest.raises(ValueError, match="points_xy"):
        Renderer().set_view(np.zeros((3, 3)))


def test_missing_pygame_raises_an_import_error_naming_the_fix(monkeypatch):
    monkeypatch.setitem(sys.modules, "pygame", None)
    with pytest.raises(ImportError, match="pip install pygame") as info:
        _import_pygame()
    assert isinstance(info.value, PygameNotInstalled)


def run_python(code: str, **env_changes: str | None) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY", "SDL_VIDEODRIVER")}
    env.update({k: v for k, v in env_changes.items() if v is not None})
    env["PYGAME_HIDE_SUPPORT_PROMPT"] = "1"
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)], env=env, capture_output=True, text=True, timeout=120
    )


def test_importing_the_module_does_not_import_pygame():
    out = run_python("import sys, youbot_env.envs.render; print('pygame' in sys.modules)")
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"


HUMAN_WINDOW_HEADLESS = """
    import warnings
    import numpy as np
    from youbot_env.envs.render import HumanWindow, Renderer
    from youbot_env.core.task import cube_pose
    frame = Renderer(64, 48).frame(np.zeros(12), 0.0, cube_pose(1, 0, 0), (0, -1, 0))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        window = HumanWindow(64, 48, fps=1000)
        window.show(frame)
        window.show(frame[::2, ::2])
        print(len(caught))  # nothing yet: the env warns at its first step
        window.warn_unseen()
        window.warn_unseen()
        window.close()
    print(window.on_display)
    for w in caught:
        print(w.category.__name__, w.message)
"""

NO_DISPLAY = (
    'UserWarning \x1b[33mWARN: render_mode="human": no display is available ({where}; {sdl}), so the '
    'frames are drawn off-screen and not shown; use render_mode="rgb_array" to get them\x1b[0m'
)


@pytest.mark.parametrize(
    ("driver", "on_display", "where", "sdl"),
    [
        pytest.param(
            None,
            "True",
            "DISPLAY and WAYLAND_DISPLAY are not set",
            "SDL video driver 'offscreen'",
            marks=pytest.mark.skipif(sys.platform != "linux", reason="Linux needs DISPLAY"),
        ),
        (
            "youbot_no_such_driver",
            "False",
            "SDL_VIDEODRIVER='youbot_no_such_driver'",
            "SDL says: youbot_no_such_driver not available",
        ),
    ],
)
def test_human_window_without_display_draws_off_screen_with_one_warning(driver, on_display, where, sdl):
    out = run_python(HUMAN_WINDOW_HEADLESS, SDL_VIDEODRIVER=driver)
    assert out.returncode == 0, out.stderr
    assert out.stdout.splitlines() == ["0", on_display, NO_DISPLAY.format(where=where, sdl=sdl)]


def test_human_window_runs_on_the_dummy_driver():
    out = run_python(
        """
        import numpy as np
        from youbot_env.envs.render import HumanWindow, Renderer
        from youbot_env.core.task import cube_pose
        frame = Renderer(64, 48).frame(np.zeros(12), 0.0, cube_pose(1, 0, 0), (0, -1, 0))
        window = HumanWindow(64, 48, fps=1000)
        window.show(frame)
        window.show(frame[::2, ::2])  # another size is scaled to the window
        window.close()
        window.close()
        print("ok")
        """,
        SDL_VIDEODRIVER="dummy",
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"


def test_human_window_rejects_bad_arguments():
    with pytest.raises(ValueError, match=r"fps must be an integer in \[1, inf\), got 0"):
        HumanWindow(64, 48, fps=0)
    with pytest.raises(TypeError, match=r"width must be an integer in \[1, inf\), got '64' \(str\)"):
        HumanWindow("64", 48, fps=30)
