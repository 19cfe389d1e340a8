"""Rendering: headless rgb_array frames, human mode, RecordVideo."""

from __future__ import annotations

import importlib.util
import math
import pickle
import time

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from scipy import ndimage

import rolling_env  # noqa: F401 - registers the ids
from rolling_env import _optional
from rolling_env.envs import RollingContactEnv, RollingContactVectorEnv, raster, rendering
from rolling_env.envs.rendering import display_available
from rolling_env.errors import EnvConfigurationError, MissingDependencyError
from rolling_env.kinematics.atlas_rolling import AtlasPose, contact_view
from rolling_env.surfaces import FourierSurface


def test_rgb_array_frames_show_the_motion(prism: FourierSurface) -> None:
    env = RollingContactEnv(object=prism, task="contacts", render_mode="rgb_array")
    env.reset(seed=0, options={"initial_state": [0.0, 1.0, 0.0, 0.0, 0.0]})
    first = env.render()
    assert first.shape == (480, 480, 3) and first.dtype == np.uint8
    assert first.std() > 1.0  # not a blank canvas
    for _ in range(10):
        env.step(np.array([1.0, 1.0, 0.0], np.float32))
    second = env.render()
    assert second.shape == first.shape and np.any(second != first)
    assert env.metadata["render_fps"] == 20
    env.close()


def test_render_without_mode_warns_and_returns_none(prism: FourierSurface) -> None:
    env = RollingContactEnv(object=prism)
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.render() is None


@pytest.mark.skipif(display_available(), reason="a display is available here")
def test_human_mode_without_display_is_a_clear_error(prism: FourierSurface) -> None:
    with pytest.raises(EnvConfigurationError, match="needs a display"):
        RollingContactEnv(object=prism, render_mode="human")
    assert "human" not in RollingContactEnv(object=prism).metadata["render_modes"]


def test_batched_env_tiles_its_rows_in_one_frame(prism: FourierSurface) -> None:
    # was test_batched_env_renders_its_first_row ((480, 480, 3) of row 0): the batched env
    # now tiles its first render_rows rows (here both) side by side
    vec = RollingContactVectorEnv(2, object=prism, render_mode="rgb_array")
    vec.reset(seed=0)
    (frame,) = vec.render()
    assert frame.shape == (238, 2 * 238 + 2, 3) and frame.dtype == np.uint8


@pytest.mark.skipif(importlib.util.find_spec("moviepy") is None, reason="RecordVideo needs moviepy")
def test_record_video_writes_a_file(tmp_path) -> None:
    env = gym.wrappers.RecordVideo(
        gym.make("RollingContact-Egg-v0", render_mode="rgb_array", task="object"),
        str(tmp_path / "videos"),
        episode_trigger=lambda episode: episode == 0,
        disable_logger=True,
    )
    env.reset(seed=0)
    for _ in range(10):
        env.step(env.action_space.sample())
    env.close()
    videos = list((tmp_path / "videos").glob("*.mp4"))
    assert videos and videos[0].stat().st_size > 1000


#: every registered id: the two variants x (v0, v1) x (default, carrot, banana, egg) + Random-v1
ALL_IDS = sorted(i for i in gym.registry if i.startswith("RollingContact"))


def _make_checked(env_id: str) -> gym.Env:
    # a 2-shape bank keeps the Random ids quick (the 64-shape default fits 64 surfaces)
    extra = {"random_objects": 2} if "-Random-" in env_id else {}
    return gym.make(env_id, **extra)


def test_every_id_family_is_checked() -> None:
    """ALL_IDS (read from the registry) holds every family: both variants, both versions,
    the default and the three objects, and the random banks."""
    families = {
        f"{variant}-{obj}{version}"
        for variant in ("RollingContact", "RollingContactGoal")
        for version in ("v0", "v1")
        for obj in ("", "Carrot-", "Banana-", "Egg-")
    } | {"RollingContact-Random-v1", "RollingContactGoal-Random-v1"}
    assert families <= set(ALL_IDS)


@pytest.mark.parametrize("env_id", ALL_IDS)
@pytest.mark.usefixtures("without_matplotlib")
def test_check_env_passes_without_matplotlib(monkeypatch: pytest.MonkeyPatch, env_id: str) -> None:
    """The core install (no [render] extra) offers rgb_array (numpy only) and no window, and
    Gymnasium's check_env (which renders in every advertised mode) passes on every id.
    (Before the numpy renderer the core install advertised no mode: ``[]``.)"""
    assert not _optional.available("matplotlib")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    env = _make_checked(env_id)
    # the v2 ids (the atlas engine) render their closed object too (they advertised no mode
    # before its renderer: ``[] if env_id.endswith("-v2")``)
    assert env.metadata["render_modes"] == ["rgb_array"]
    check_env(env.unwrapped)
    env.close()


@pytest.mark.usefixtures("without_matplotlib")
def test_without_matplotlib_human_mode_names_the_extra(
    monkeypatch: pytest.MonkeyPatch, prism: FourierSurface
) -> None:
    # was test_without_matplotlib_a_render_mode_names_the_extra: rgb_array no longer needs
    # matplotlib, so only the window (human, even with a display) names the [render] extra
    monkeypatch.setenv("DISPLAY", ":0")
    with pytest.raises(MissingDependencyError, match=r"rolling-env\[render\]"):
        RollingContactEnv(object=prism, render_mode="human")
    assert RollingContactEnv(object=prism).metadata["render_modes"] == ["rgb_array"]
    frame = RollingContactEnv(object=prism, render_mode="rgb_array")
    frame.reset(seed=0)
    assert frame.render().shape == (480, 480, 3)
    vec = RollingContactVectorEnv(2, object=prism, render_mode="rgb_array")
    assert vec.metadata["render_modes"] == ["rgb_array"]
    vec.reset(seed=0)
    assert vec.render()[0].ndim == 3


@pytest.mark.parametrize("env_id", ["RollingContact-Egg-v1", "RollingContactGoal-Random-v1"])
def test_check_env_renders_where_matplotlib_is_installed(
    monkeypatch: pytest.MonkeyPatch, env_id: str
) -> None:
    pytest.importorskip("matplotlib")
    monkeypatch.delenv("DISPLAY", raising=False)  # headless: rgb_array only, no window
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    env = _make_checked(env_id)
    # the v2 ids (the atlas engine) render their closed object too (they advertised no mode
    # before its renderer: ``[] if env_id.endswith("-v2")``)
    assert env.metadata["render_modes"] == ["rgb_array"]
    check_env(env.unwrapped)  # renders a frame in rgb_array and checks it
    env.close()


# ----------------------------------------------------------------------------- v2 (atlas)
def _mesh_silhouette(mesh: raster.ClosedMesh, camera: raster.Camera) -> np.ndarray:
    """(H, W) bool: the pixels whose centre lies inside a projected triangle of ``mesh``
    (every triangle, front or back: the reference the splatted image must cover)."""
    x, y, _ = camera.project(mesh.points)
    inside = np.zeros((camera.height, camera.width), bool)
    for tri in np.asarray(mesh.faces):
        tx, ty = x[tri], y[tri]
        j0, j1 = max(0, int(np.floor(tx.min()))), min(camera.width, int(np.ceil(tx.max())) + 1)
        i0, i1 = max(0, int(np.floor(ty.min()))), min(camera.height, int(np.ceil(ty.max())) + 1)
        if j0 >= j1 or i0 >= i1:
            continue
        yy, xx = np.mgrid[i0:i1, j0:j1] + 0.5
        side = [
            (tx[(k + 1) % 3] - tx[k]) * (yy - ty[k]) - (ty[(k + 1) % 3] - ty[k]) * (xx - tx[k])
            for k in range(3)
        ]
        inside[i0:i1, j0:j1] |= np.all([s >= 0 for s in side], axis=0) | np.all(
            [s <= 0 for s in side], axis=0
        )
    return inside


def _assert_matches_mesh(obj: raster.ObjectImage, mesh: raster.ClosedMesh) -> np.ndarray:
    """The object's pixels cover the mesh's projection (no pinhole) and reach at most one
    pixel beyond it or its vertices' pixels (a sliver triangle at a tip, as the carrot's,
    holds no pixel centre); returns the object's (H, W) mask."""
    drawn = np.isfinite(obj.depth)
    reference = _mesh_silhouette(mesh, obj.camera)
    assert reference.sum() > 1000
    assert not (reference & ~drawn).any()  # every pixel inside the projection is drawn
    cam = obj.camera
    x, y, _ = cam.project(mesh.points)
    ix, iy = np.floor(x).astype(int), np.floor(y).astype(int)
    ok = (ix >= 0) & (ix < cam.width) & (iy >= 0) & (iy < cam.height)
    near = reference.copy()
    near[iy[ok], ix[ok]] = True
    assert not (drawn & ~ndimage.binary_dilation(near, np.ones((3, 3), bool))).any()
    return drawn


def _v2(env_id: str = "RollingContact-Egg-v2", **kwargs: object) -> gym.Env:
    return gym.make(env_id, render_mode="rgb_array", **kwargs)


@pytest.mark.parametrize("name", ["egg", "banana", "carrot", "torus"])
def test_v2_object_image_is_the_whole_closed_mesh(name: str) -> None:
    """The framed image of a v2 object is the projection of its closed mesh (caps and all,
    the banana's concave side, the torus's hole), pixel for pixel up to the edge."""
    env = _v2("RollingContact-v2", object=name)
    config = env.unwrapped.config
    mesh = rendering.object_mesh(config)
    obj = rendering.object_image(config, rendering.FRAME_SIZE)
    drawn = _assert_matches_mesh(obj, mesh)
    # framed: the object and the sphere's diameter around it fit the frame
    ys, xs = np.nonzero(drawn)
    pad = 2 * config.sphere_radius * obj.camera.scale
    assert xs.min() > pad - 2 and xs.max() < 480 - pad + 2
    assert ys.min() > pad - 2 and ys.max() < 480 - pad + 2
    if name == "torus":  # seen from 25 degrees above its plane: the hole shows
        assert (ndimage.binary_fill_holes(drawn) & ~drawn).sum() > 100
    else:
        assert (ndimage.binary_fill_holes(drawn) == drawn).all()


def test_v2_egg_seen_along_its_axis_shows_a_cap() -> None:
    """Looking down the egg's long axis, the image is a full disc: the cap closes the tube
    (a tube alone would show a ring with the background through its hole)."""
    env = _v2()
    config = env.unwrapped.config
    mesh = rendering.object_mesh(config)
    points = mesh.points
    axis = np.argmax(np.ptp(points, axis=0))  # the egg's long axis (x)
    toward = np.eye(3)[axis]
    right = np.eye(3)[(axis + 1) % 3]
    axes = np.stack([right, np.cross(toward, right), toward])
    centre = 0.5 * (points.min(axis=0) + points.max(axis=0))
    width = float(np.ptp(points @ axes[:2].T, axis=0).max())
    camera = raster.Camera(axes, centre, 400.0 / width, 480, 480)
    obj = raster.ObjectImage.build(mesh, camera)
    drawn = _assert_matches_mesh(obj, mesh)
    assert drawn[240, 240] and (ndimage.binary_fill_holes(drawn) == drawn).all()
    radius = 0.5 * width * camera.scale
    assert drawn.sum() == pytest.approx(math.pi * radius**2, rel=0.05)
    # the front-most sheet is the near cap: its depth at the centre is the nearest point's
    front = float((-(points - centre) @ toward).min())
    assert obj.depth[240, 240] == pytest.approx(front, abs=2e-3 * width)


def test_v2_mesh_samples_are_capped(monkeypatch: pytest.MonkeyPatch) -> None:
    """Above MAX_SAMPLES the lattice is coarser and the pinholes are filled: the image
    still covers the mesh's projection but for a few pixels."""
    config = _v2().unwrapped.config
    mesh = rendering.object_mesh(config)
    camera = raster.frame_camera(mesh, config.sphere_radius, 480, 480)
    full = np.isfinite(raster.ObjectImage.build(mesh, camera).depth)
    monkeypatch.setattr(raster, "MAX_SAMPLES", 250_000)  # about 0.9 pixels apart
    thin = np.isfinite(raster.ObjectImage.build(mesh, camera).depth)
    assert (thin ^ full).sum() < 0.01 * full.sum()


def test_v2_frame_draws_the_contact_from_the_chart_state() -> None:
    """A v2 frame is (480, 480, 3) uint8; the sphere and contact come from the row's chart
    state (the world view of rolling_env.kinematics.atlas_rolling.contact_view), so moving
    the contact from the tube onto a cap moves the sphere there."""
    env = _v2(task="full")
    config = env.unwrapped.config
    atlas = config.atlas
    q = np.array([0.8, 0.2, -0.4, 0.4])
    q /= np.linalg.norm(q)
    frames, centres = [], []
    for state in ([0.0, 0.3, 1.5, *q], [1.0, 0.1, -0.05, *q]):  # the tube, then a cap
        env.reset(seed=0, options={"initial_state": state})
        pose = env.unwrapped.engine.state(0)
        goal = env.unwrapped.engine.goal_states[0]
        m = rendering._marker_points(config, pose, goal)
        view = contact_view(
            atlas, AtlasPose(int(pose[0]), pose[1], pose[2], pose[3:]), config.sphere_radius
        )
        np.testing.assert_allclose(m.contacts[0], view.point, atol=1e-9)
        np.testing.assert_allclose(m.centres[0], view.centre, atol=1e-9)
        np.testing.assert_allclose(m.rotations[0], view.rotation, atol=1e-9)
        frame = env.render()
        assert frame.shape == (480, 480, 3) and frame.dtype == np.uint8
        frames.append(frame)
        centres.append(m.centres[0])
    obj = rendering.object_image(config, rendering.FRAME_SIZE)
    (x0, x1), (y0, y1), _ = obj.camera.project(np.array(centres))
    assert math.hypot(x1 - x0, y1 - y0) > 40  # the sphere moved across the frame
    for frame, x, y in zip(frames, (x0, x1), (y0, y1), strict=True):
        pixel = frame[int(y), int(x)].astype(int)  # the grey sphere at its projected centre
        assert np.ptp(pixel) < 30 and 60 < pixel.mean() < 230
    assert not np.array_equal(frames[0], frames[1])


def test_v2_single_env_draws_its_trajectory() -> None:
    """The single v2 env keeps (chart, a, b) of its contacts and draws them as a path; its
    frames change as it rolls; it pickles."""
    env = _v2(task="object")
    env.reset(seed=2)
    first = env.render()
    for _ in range(25):
        env.step(np.array([1.0, 0.4, 0.0], np.float32))
    assert len(env.unwrapped._trajectory[0]) == 3
    frame = env.render()
    assert np.any(frame != first)
    path = np.all(frame == raster.PATH_COLOUR, axis=-1)
    assert path.sum() > 20
    clone = pickle.loads(pickle.dumps(env.unwrapped))
    np.testing.assert_array_equal(clone.render(), env.unwrapped.render())


def test_v2_batched_env_tiles_16_rows() -> None:
    vec = gym.make_vec(
        "RollingContact-Egg-v2",
        num_envs=16,
        vectorization_mode="vector_entry_point",
        render_mode="rgb_array",
    )
    assert vec.metadata["render_modes"] == ["rgb_array"]
    vec.reset(seed=0)
    (frame,) = vec.render()
    columns, side = rendering.tile_layout(16)
    assert (columns, side) == (4, 118)
    assert frame.shape == (4 * 118 + 6, 4 * 118 + 6, 3) and frame.dtype == np.uint8
    engine = vec.unwrapped.engine
    tiles = []
    for k in range(16):
        i, j = divmod(k, columns)
        tile = frame[i * 120 : i * 120 + 118, j * 120 : j * 120 + 118]
        np.testing.assert_array_equal(tile, rendering.render_row(engine, k, (side, side)))
        tiles.append(tile)
    assert len({t.tobytes() for t in tiles}) == 16  # every row its own contact and goal
    vec.close()


def test_v2_sb3_vec_env_renders() -> None:
    pytest.importorskip("stable_baselines3")
    from rolling_env.envs import RollingContactSB3VecEnv
    from rolling_env.envs.registration import ATLAS_VERSIONS

    venv = RollingContactSB3VecEnv(
        4, seed=0, render_mode="rgb_array", **{**ATLAS_VERSIONS["v2"], "object": "egg"}
    )
    assert "rgb_array" in venv.metadata["render_modes"]  # SB3 adds "human" (its window)
    venv.reset()
    assert venv.render().shape == (478, 478, 3)  # 2 x 2 tiles of 238 pixels
    assert len(venv.get_images()) == 4


@pytest.mark.parametrize("env_id", ["RollingContact-v2", "RollingContact-Banana-v2"])
def test_v2_frame_time(capsys: pytest.CaptureFixture[str], env_id: str) -> None:
    """Reported, not asserted: the first frame (building the object's image) and the next."""
    env = _v2(env_id)
    env.reset(seed=0)
    env.render()  # compiles the contact-frame kernel, if not yet
    rendering._IMAGES.clear()
    start = time.perf_counter()
    env.render()
    first = time.perf_counter() - start
    drawing = 0.0
    for _ in range(20):  # frames of a rolling contact (its trajectory grows)
        env.step(env.action_space.sample())
        start = time.perf_counter()
        env.render()
        drawing += time.perf_counter() - start
    per_frame = drawing / 20
    with capsys.disabled():
        print(f"\n{env_id}: first frame {first * 1e3:.0f} ms, then {per_frame * 1e3:.1f} ms")
