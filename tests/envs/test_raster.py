"""The numpy renderer: against ray casting of a cylinder, framing, markers, tiles, results."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rolling_env.envs import RollingContactEnv, RollingContactVectorEnv, raster, rendering
from rolling_env.envs.rendering import render_row, render_rows, tile_layout
from rolling_env.errors import EnvConfigurationError
from rolling_env.surfaces import FourierSurface

from .conftest import convex_prism, peanut_prism, tapered_surface

RADIUS, LENGTH = 0.03, 0.15  # metres; the cylinder's z runs over [0, LENGTH] (v in [0, pi])


@pytest.fixture(scope="module")
def cylinder() -> tuple[FourierSurface, raster.ObjectImage]:
    surface = FourierSurface.cylinder(RADIUS, LENGTH)
    camera = raster.frame_camera(surface, 0.01, 480, 480)
    return surface, raster.ObjectImage.build(surface, camera)


def _ray_cast(camera: raster.Camera) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Independent reference: the nearest hit of each pixel centre's view ray with the open
    cylinder ``x^2 + y^2 = RADIUS^2``, ``0 <= z <= LENGTH`` (quadratic in the ray parameter).

    :return: hit mask (H, W), depth (H, W) (metres) and the outward unit normal (H, W, 3).
    """
    h, w = camera.height, camera.width
    right, up, toward = camera.axes
    cols = (np.arange(w) + 0.5 - 0.5 * w) / camera.scale
    rows = -(np.arange(h) + 0.5 - 0.5 * h) / camera.scale
    q0 = camera.centre + cols[None, :, None] * right + rows[:, None, None] * up  # depth 0
    d = -toward
    a = d[0] ** 2 + d[1] ** 2
    b = q0[..., 0] * d[0] + q0[..., 1] * d[1]
    c = q0[..., 0] ** 2 + q0[..., 1] ** 2 - RADIUS**2
    disc = b * b - a * c
    root = np.sqrt(np.maximum(disc, 0.0))
    depth = np.full((h, w), np.inf)
    for t in ((-b + root) / a, (-b - root) / a):  # the far root first, the near one wins
        z = q0[..., 2] + t * d[2]
        ok = (disc >= 0.0) & (z >= 0.0) & (z <= LENGTH)
        depth = np.where(ok, t, depth)
    hit = np.isfinite(depth)
    point = q0 + np.where(hit, depth, 0.0)[..., None] * d
    normal = np.stack([point[..., 0], point[..., 1], np.zeros((h, w))], -1) / RADIUS
    return hit, depth, normal


def test_camera_is_orthonormal_right_handed_and_centred(cylinder) -> None:
    _, obj = cylinder
    axes = obj.camera.axes
    np.testing.assert_allclose(axes @ axes.T, np.eye(3), atol=1e-12)  # rounding only
    assert np.linalg.det(axes) == pytest.approx(1.0, abs=1e-12)
    x, y, d = obj.camera.project(obj.camera.centre)
    assert (x, y, d) == pytest.approx((240.0, 240.0, 0.0), abs=1e-9)


def test_object_image_matches_ray_casting(cylinder) -> None:
    _, obj = cylinder
    cam = obj.camera
    hit, depth, normal = _ray_cast(cam)
    drawn = np.isfinite(obj.depth)
    # silhouettes may differ by a pixel (a splat lands anywhere in its pixel): every
    # disagreement must touch the reference silhouette
    windows = np.lib.stride_tricks.sliding_window_view(np.pad(hit, 1, mode="edge"), (3, 3))
    edge = windows.any(axis=(2, 3)) != windows.all(axis=(2, 3))
    assert np.all(edge[drawn != hit])

    # so may the inner silhouettes (the rim of an open end before the far wall): pixels
    # whose 3 x 3 neighbourhood jumps in depth by more than a smooth slope allows
    def window(fill: float) -> np.ndarray:
        values = np.pad(np.where(hit, depth, fill), 1, mode="edge")
        return np.lib.stride_tricks.sliding_window_view(values, (3, 3))

    jump = window(-np.inf).max(axis=(2, 3)) - window(np.inf).min(axis=(2, 3)) > 10 / cam.scale
    assert drawn.sum() > 0.2 * drawn.size
    # depth: a sample sits within sqrt(2)/2 px of its pixel centre, and across the image the
    # depth changes by tan(theta)/scale per pixel, <= 3.2/scale where |n . toward| >= 0.3
    facing = np.abs(normal @ cam.axes[2])
    interior = hit & drawn & ~edge & ~jump & (facing >= 0.3)
    assert interior.sum() > 0.1 * drawn.size
    np.testing.assert_allclose(obj.depth[interior], depth[interior], atol=3.0 / cam.scale)
    # Lambert shading of the (camera-facing) normal; the normal turns by at most
    # 0.71 px / (R scale) across a pixel: < 1 level, plus rounding
    n_cam = normal[interior] @ cam.axes.T
    n_cam = np.where(n_cam[:, 2:3] < 0.0, -n_cam, n_cam)
    lambert = np.clip(n_cam @ raster.LIGHT, 0.0, 1.0)
    expected = (
        255.0 * raster.OBJECT_COLOUR * (raster.AMBIENT + (1 - raster.AMBIENT) * lambert)[:, None]
    )
    np.testing.assert_allclose(obj.colour[interior].astype(float), expected, atol=3.0)
    assert np.all(obj.colour[~drawn] == raster.BACKGROUND)
    assert not np.isnan(obj.depth).any()


@pytest.mark.parametrize("make", [convex_prism, peanut_prism, tapered_surface])
def test_the_object_fills_the_frame(make) -> None:
    surface = make()
    for size in ((480, 480), (118, 118), (320, 200)):
        obj = raster.ObjectImage.build(surface, raster.frame_camera(surface, 0.01, *size))
        hit = np.isfinite(obj.depth)
        cols, rows = np.flatnonzero(hit.any(axis=0)), np.flatnonzero(hit.any(axis=1))
        width, height = (np.ptp(cols) + 1) / size[0], (np.ptp(rows) + 1) / size[1]
        # FILL of the frame minus at most PAD a side for the sphere, minus a pixel a side
        least = raster.FILL / (1 + 2 * raster.PAD) - 2.0 / min(size)
        assert max(width, height) >= least >= 0.5
        # centred: the margins either side agree to a pixel
        assert abs(cols[0] - (size[0] - 1 - cols[-1])) <= 2
        assert abs(rows[0] - (size[1] - 1 - rows[-1])) <= 2


def _front_u(obj: raster.ObjectImage, sign: float) -> float:
    """The u whose outward cylinder normal (cos u, sin u, 0) faces the camera (sign +1) or
    faces away (-1)."""
    toward = obj.camera.axes[2]
    return math.atan2(sign * toward[1], sign * toward[0])


def test_sphere_and_goal_pixels_lie_where_their_points_project(cylinder) -> None:
    surface, obj = cylinder
    r = 0.01
    u = _front_u(obj, 1.0)
    v = math.pi / 2
    contact = surface.point(u, v)
    centre = contact + r * surface.normal(u, v)
    goal = surface.point(u, v + 0.8)
    frame = raster.draw_frame(obj, contact, centre, r, goal, np.empty((0, 3)))
    x, y, _ = obj.camera.project(centre)
    i, j = int(y), int(x)
    # the sphere's centre pixel: its normal faces the camera, Lambert-shaded at LIGHT's z,
    # blended over the object with SPHERE_ALPHA (rounding: 1 level; the pixel centre is
    # within 0.71 px of the projected centre: < 1 level)
    shade = 255.0 * raster.SPHERE_COLOUR * (raster.AMBIENT + (1 - raster.AMBIENT) * raster.LIGHT[2])
    expected = raster.SPHERE_ALPHA * shade + (1 - raster.SPHERE_ALPHA) * obj.colour[i, j]
    np.testing.assert_allclose(frame[i, j].astype(float), expected, atol=2.0)
    x, y, _ = obj.camera.project(goal)
    assert np.all(frame[int(y), int(x)] == raster.GOAL_COLOUR)
    # a pixel just outside the sphere's disc and away from the goal is the object's
    x, y, _ = obj.camera.project(centre)
    ring = r * obj.camera.scale + 3
    assert np.all(frame[int(y), int(x + ring)] == obj.colour[int(y), int(x + ring)])


def test_hidden_sphere_goal_and_path_leave_the_object_visible(cylinder) -> None:
    surface, obj = cylinder
    r = 0.01
    u = _front_u(obj, -1.0)  # the far side: the cylinder hides everything drawn there
    v = math.pi / 2
    contact = surface.point(u, v)
    centre = contact + r * surface.normal(u, v)
    goal = surface.point(u, v + 0.8)
    path = surface.point(np.full(20, u), np.linspace(v - 0.5, v + 0.5, 20))
    frame = raster.draw_frame(obj, contact, centre, r, goal, path)
    x, y, _ = obj.camera.project(centre)
    assert np.all(frame[int(y), int(x)] == obj.colour[int(y), int(x)])
    x, y, _ = obj.camera.project(path)
    assert np.all(frame[y.astype(int), x.astype(int)] == obj.colour[y.astype(int), x.astype(int)])
    x, y, _ = obj.camera.project(goal)  # a hidden goal: a ring with a background centre
    assert np.all(frame[int(y), int(x)] == raster.BACKGROUND)
    unit = max(1.6, 480 / 160.0)
    assert np.all(frame[int(y), int(x + 2.5 * unit - 0.5)] == raster.GOAL_EDGE)


def test_a_visible_path_is_drawn_along_its_projection(cylinder) -> None:
    surface, obj = cylinder
    u = _front_u(obj, 1.0)
    path = surface.point(np.full(30, u), np.linspace(0.5, 2.5, 30))
    far = surface.point(u, 1.5) + 0.5 * surface.normal(u, 1.5)  # the sphere out of the way
    frame = raster.draw_frame(obj, path[0], far, 0.001, surface.point(u, 0.2), path)
    x, y, _ = obj.camera.project(0.5 * (path[10] + path[11]))  # a point between samples
    assert np.all(frame[int(y), int(x)] == raster.PATH_COLOUR)


def test_tiled_frame_layout_and_rows(prism: FourierSurface) -> None:
    vec = RollingContactVectorEnv(20, object=prism, render_mode="rgb_array", task="full")
    vec.reset(seed=3)
    (frame,) = vec.render()
    columns, side = tile_layout(16)
    assert (columns, side) == (4, 118)
    gap = rendering.TILE_GAP
    assert frame.shape == (4 * side + 3 * gap, 4 * side + 3 * gap, 3)
    tiles = []
    for k in range(16):
        i, j = divmod(k, columns)
        tile = frame[i * (side + gap) : i * (side + gap) + side, j * (side + gap) :][:, :side]
        np.testing.assert_array_equal(tile, render_row(vec.engine, k, (side, side)))
        tiles.append(tile)
    assert np.all(frame[side : side + gap] == 160)  # the grey gap between tile rows
    assert len({t.tobytes() for t in tiles}) == 16  # every row's sphere and goal differ
    vec.render_rows = 5
    (five,) = vec.render()
    assert five.shape == (2 * 158 + 2, 3 * 158 + 4, 3)  # 3 columns, the 6th slot grey
    assert np.all(five[160:, 320:] == 160)
    assert render_rows(vec.engine, 1).shape == (480, 480, 3)


def test_tiles_show_each_rows_own_object() -> None:
    vec = RollingContactVectorEnv(
        8, object=[convex_prism(), peanut_prism()], render_mode="rgb_array", seed=0
    )
    vec.reset(seed=0)
    index = vec.engine.surface_index
    assert {0, 1} <= set(index.tolist())
    engine = vec.engine
    for row in range(8):  # a row's object image is its own surface's
        config = engine.configs[int(index[row])]
        obj = rendering.object_image(config, (158, 158))
        drawn = render_row(engine, row, (158, 158))
        untouched = np.all(drawn == obj.colour, axis=-1)
        assert untouched.mean() > 0.9  # only the markers and the sphere differ


def test_render_rows_is_checked(prism: FourierSurface) -> None:
    for bad in (0, -2, 1.5, True, "4"):
        with pytest.raises(EnvConfigurationError, match="render_rows must be a positive int"):
            RollingContactVectorEnv(2, object=prism, render_rows=bad)


def test_rendering_changes_no_result(prism: FourierSurface) -> None:
    # rendering reads the state only: the same seeds and actions give bit-identical
    # outputs with and without it (same process and code path, so exact equality is fair)
    plain = RollingContactVectorEnv(6, object=prism, task="full", seed=1)
    drawn = RollingContactVectorEnv(6, object=prism, task="full", seed=1, render_mode="rgb_array")
    actions = np.random.default_rng(0).uniform(-1, 1, (60, 6, 3)).astype(np.float32)
    a, b = plain.reset(seed=5), drawn.reset(seed=5)
    np.testing.assert_array_equal(a[0], b[0])
    for step in actions:
        drawn.render()
        out_a, out_b = plain.step(step), drawn.step(step)
        for x, y in zip(out_a[:4], out_b[:4], strict=True):
            np.testing.assert_array_equal(x, y)
    single = [RollingContactEnv(object=prism, render_mode=m) for m in (None, "rgb_array")]
    first = [env.reset(seed=2)[0] for env in single]
    np.testing.assert_array_equal(*first)
    for step in actions[:30, 0]:
        single[1].render()
        out = [env.step(step) for env in single]
        np.testing.assert_array_equal(out[0][0], out[1][0])
        assert out[0][1:4] == out[1][1:4]


def test_frames_are_deterministic(prism: FourierSurface) -> None:
    env = RollingContactEnv(object=prism, render_mode="rgb_array")
    env.reset(seed=0)
    for _ in range(5):
        env.step(np.array([0.5, 1.0, 0.0], np.float32))
    first = env.render()
    rendering._IMAGES.clear()  # rebuild the object image from scratch
    again = RollingContactEnv(object=prism, render_mode="rgb_array")
    again.reset(seed=0)
    for _ in range(5):
        again.step(np.array([0.5, 1.0, 0.0], np.float32))
    np.testing.assert_array_equal(first, again.render())


@pytest.mark.filterwarnings("ignore:FigureCanvasAgg is non-interactive")
def test_human_mode_shows_the_rgb_frame_in_a_window(
    monkeypatch: pytest.MonkeyPatch, prism: FourierSurface
) -> None:
    matplotlib = pytest.importorskip("matplotlib")
    matplotlib.use("Agg")  # a canvas without a screen; the code path is the window's
    monkeypatch.setenv("DISPLAY", ":0")
    env = RollingContactEnv(object=prism, render_mode="human")
    assert env.metadata["render_modes"] == ["human", "rgb_array"]
    env.reset(seed=0)  # draws into the window
    assert env.render() is None
    shown = env._renderer._image.get_array()
    cfg = env.episode_config
    expected = rendering.contact_frame(
        cfg, env.engine.poses[0], env.engine.goal_states[0], list(env._trajectory)
    )
    np.testing.assert_array_equal(np.asarray(shown), expected)
    env.close()


def test_sb3_vec_env_renders_its_first_rows_tiled(prism: FourierSurface) -> None:
    pytest.importorskip("stable_baselines3")
    from rolling_env.envs import RollingContactSB3VecEnv

    venv = RollingContactSB3VecEnv(6, object=prism, render_mode="rgb_array", render_rows=4)
    venv.reset()
    frame = venv.render()
    np.testing.assert_array_equal(frame, render_rows(venv.engine, 4))
    assert frame.shape == (2 * 238 + 2, 2 * 238 + 2, 3)
    images = venv.get_images()  # SB3's per-sub-env frames: all of them, full size
    assert len(images) == 6 and images[5].shape == (480, 480, 3)
    np.testing.assert_array_equal(images[5], render_row(venv.engine, 5))


def test_the_drawn_ball_turns_with_the_sphere_and_rolls_without_slipping(
    prism: FourierSurface,
) -> None:
    from rolling_env.envs.tasks import sphere_point

    env = RollingContactEnv(object=prism, task="full", model="exact")
    env.reset(seed=4)
    cfg = env.config
    radius = cfg.sphere_radius
    for _ in range(5):
        before = rendering._marker_points(cfg, env.pose, env.goal_state)
        state = env.state
        # the body point touching the object (sphere_point of the chart's u_s, v_s) points
        # from the centre along the inward normal of the object (surface.normal, not the
        # contact frame the rotation is built from); rounding only
        touching = before.rotations[0] @ sphere_point(state[2], state[3])
        np.testing.assert_allclose(touching, -prism.normal(state[0], state[1]), atol=1e-9)
        env.step(np.array([0.3, -0.2, 0.1], np.float32))
        after = rendering._marker_points(cfg, env.pose, env.goal_state)
        # pure rolling: that body point is at rest, so over a step it moves O(dt^2) (the
        # ball turns by ~0.1 rad: ~5 % of the centre's O(dt) move) where a wrong frame or
        # a transposed rotation would move it as far as the centre or more
        body = sphere_point(state[2], state[3])
        moved = (after.centres[0] + radius * after.rotations[0] @ body) - before.contacts[0]
        travel = np.linalg.norm(after.centres[0] - before.centres[0])
        assert travel > 1e-3 * radius
        assert np.linalg.norm(moved) < 0.15 * travel


def test_the_body_half_z_below_zero_is_darker(cylinder) -> None:
    surface, obj = cylinder
    r = 0.01
    u = _front_u(obj, 1.0)
    contact = surface.point(u, math.pi / 2)
    centre = contact + r * surface.normal(u, math.pi / 2)
    cam = obj.camera
    x, y, _ = cam.project(centre)
    i = int(y)
    # a pixel beside the band (body x = 0 runs through the centre: body x along the view's
    # right), its normal from the impostor's geometry (pixel centre relative to the disc)
    j = int(x) + int(np.ceil(2 * raster.SPHERE_BAND * r * cam.scale)) + 1
    n = np.array([j + 0.5 - x, -(i + 0.5 - y), 0.0]) / (r * cam.scale)
    n[2] = math.sqrt(1.0 - n[0] ** 2 - n[1] ** 2)
    lambert = np.clip(n @ raster.LIGHT, 0.0, 1.0)
    shade = 255.0 * raster.SPHERE_COLOUR * (raster.AMBIENT + (1 - raster.AMBIENT) * lambert)
    for sign, tone in ((1.0, 1.0), (-1.0, raster.SPHERE_SHADOW)):
        z = sign * cam.axes[2]  # body z toward (lit half) or away from the viewer (dark)
        rotation = np.stack([cam.axes[0], np.cross(z, cam.axes[0]), z], axis=1)  # body -> world
        frame = raster.draw_frame(obj, contact, centre, r, contact, np.empty((0, 3)), rotation)
        expected = raster.SPHERE_ALPHA * tone * shade + (1 - raster.SPHERE_ALPHA) * obj.colour[
            i, j
        ].astype(float)
        np.testing.assert_allclose(frame[i, j].astype(float), expected, atol=2.0)  # rounding
