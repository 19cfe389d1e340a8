"""Rendering of the rolling contact: object, sphere, trajectory and goal.

``rgb_array`` frames come from the numpy renderer of :mod:`rolling_env.envs.raster` (no
display, no optional dependency: every install offers it); ``human`` shows the same frames in
a matplotlib window and needs matplotlib (the ``[render]`` extra, imported only here, when
the window opens) and a display. An env advertises in ``metadata["render_modes"]`` only the
modes that work here (:func:`available_render_modes`), so
``gymnasium.utils.env_checker.check_env`` passes on every install.

A batched env renders its first rows tiled into one frame (:func:`render_rows`), each tile
framed on its own row's object.

The v1 and v0 objects (tubes) are drawn from their (u, v) surface; a v2 object (an atlas,
:class:`~rolling_env.envs.atlas_config.AtlasConfig`) from its closed mesh
(:func:`object_mesh`: the tube, the caps and any loop), its markers from the rows' atlas
states ``[chart, a, b, q_w, q_x, q_y, q_z]`` (the chart's contact point and frame).
"""

from __future__ import annotations

import math
import os
import sys
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from rolling_env.envs.atlas_config import AtlasConfig
    from rolling_env.envs.engine import RollingContactEngine

from rolling_env import _optional
from rolling_env.envs import raster
from rolling_env.envs.arguments import RENDER_MODES
from rolling_env.errors import EnvConfigurationError
from rolling_env.kinematics.exact import contact_geometry
from rolling_env.kinematics.orientation import quaternion_to_rotation

FRAME_SIZE = (480, 480)  # pixels (width, height)
RENDER_ROWS = 16
"""Rows of a batched env that ``render()`` tiles into one frame by default."""
MIN_TILE = 96
"""Smallest tile side (pixels): more rows than fit 480 pixels at this size widen the frame."""
TILE_GAP = 2
"""Grey pixels between tiles."""
_CACHE_SIZE = 64
"""Object images kept (one per surface, sphere radius and frame size; 1.6 MB at 480 x 480,
0.1 MB a 118-pixel tile)."""


def display_available() -> bool:
    """Whether a window can be opened (a DISPLAY/Wayland on Linux; assumed elsewhere)."""
    if sys.platform.startswith("linux"):
        return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    return True


def available_render_modes() -> list[str]:
    """The render modes that work in this installation, in the order of ``RENDER_MODES``.

    ``rgb_array`` always (numpy only); ``human`` needs matplotlib (the ``[render]`` extra)
    and a display.
    """
    human = _optional.available("matplotlib") and display_available()
    return [mode for mode in RENDER_MODES if mode != "human" or human]


def check_render_mode(render_mode: str | None, available: list[str]) -> None:
    """Raise if ``render_mode`` (already validated as None or one of ``RENDER_MODES``) cannot
    work here.

    :param render_mode: the requested mode.
    :param available: :func:`available_render_modes`.
    :raises MissingDependencyError: ``human`` without matplotlib (names the ``[render]``
        extra).
    :raises EnvConfigurationError: ``human`` without a display.
    """
    if render_mode is None or render_mode in available:
        return
    # only "human" can be missing: it raises MissingDependencyError with the install command
    _optional.require("matplotlib", f"render_mode={render_mode!r} (a window)")
    raise EnvConfigurationError(
        "render_mode='human' needs a display (DISPLAY/WAYLAND_DISPLAY is not set); "
        "use render_mode='rgb_array' on a headless machine"
    )


def batch_render_modes(render_mode: str | None) -> list[str]:
    """The render modes of a batched env: ``rgb_array`` (its first rows tiled into one
    frame, :func:`render_rows`), on every install.

    :param render_mode: the batched env's configured mode (any mode draws ``rgb_array``).
    """
    del render_mode  # rgb_array needs nothing optional; a batched env opens no window
    return ["rgb_array"]


def check_render_rows(render_rows: Any) -> int:
    """Validate the number of rows a batched env tiles into its frame.

    :param render_rows: a positive int.
    :return: ``render_rows`` as an int.
    :raises EnvConfigurationError: not a positive integer.
    """
    if isinstance(render_rows, bool) or not isinstance(render_rows, (int, np.integer)):
        raise EnvConfigurationError(f"render_rows must be a positive int, got {render_rows!r}")
    if render_rows < 1:
        raise EnvConfigurationError(f"render_rows must be a positive int, got {render_rows}")
    return int(render_rows)


def is_atlas(config: Any) -> bool:
    """Whether ``config`` is a v2 (atlas) configuration (imported lazily: the tube envs
    need none of the atlas modules)."""
    from rolling_env.envs.atlas_config import AtlasConfig

    return isinstance(config, AtlasConfig)


def object_mesh(config: AtlasConfig) -> raster.ClosedMesh:
    """The closed mesh that draws a v2 object: the atlas mesh of its geometry
    (:attr:`~rolling_env.envs.atlas_config.AtlasGeometry.mesh`, about 2000 vertices of
    about 2 mm edges on the built-in objects, with the exact outward normals at the
    vertices; its flat triangles deviate from the surface by hundredths of a millimetre)."""
    mesh = config.geometry.mesh
    return raster.ClosedMesh(mesh.mesh.vertices, mesh.mesh.faces, mesh.normals)


_IMAGES: dict[tuple[int, float, int, int], tuple[Any, raster.ObjectImage]] = {}


def object_image(config: Any, size: tuple[int, int]) -> raster.ObjectImage:
    """The shaded object of ``config`` framed for ``size`` (width, height) pixels, built once
    per surface, sphere radius and size (a bounded cache; the surface is kept with its image,
    so its ``id`` is not reused while cached). A v2 (atlas) object is drawn from its closed
    mesh (:func:`object_mesh`)."""
    surface = config.surface
    key = (id(surface), float(config.sphere_radius), int(size[0]), int(size[1]))
    hit = _IMAGES.get(key)
    if hit is not None:
        return hit[1]
    drawn = object_mesh(config) if is_atlas(config) else surface
    camera = raster.frame_camera(drawn, config.sphere_radius, key[2], key[3])
    image = raster.ObjectImage.build(drawn, camera)
    if len(_IMAGES) >= _CACHE_SIZE:
        del _IMAGES[next(iter(_IMAGES))]
    _IMAGES[key] = (surface, image)
    return image


def trajectory_entry(config: Any, pose: Any) -> tuple[float, ...]:
    """What a single env keeps of its contact for drawing the trajectory: ``(u_g, v_g)``
    (``v_g`` clipped to the valid range) of a tube pose, ``(chart, a, b)`` of an atlas
    state."""
    if is_atlas(config):
        chart, a, b = (float(x) for x in pose[:3])
        return chart, a, b
    u, v = (float(x) for x in pose[:2])
    v_min, v_max = config.v_range
    return u, min(max(v, v_min), v_max)


class _Markers(NamedTuple):
    """What moves in the frames of n rows on one object (metres; rotations body -> world)."""

    contacts: NDArray[np.float64]  # (n, 3)
    centres: NDArray[np.float64]  # (n, 3) sphere centres
    rotations: NDArray[np.float64]  # (n, 3, 3) sphere orientations
    goals: NDArray[np.float64]  # (n, 3) goal contacts
    path: NDArray[np.float64]  # (K, 3) trajectory


def _marker_points(config: Any, poses: Any, goal_states: Any, trajectory: Any = ()) -> _Markers:
    """The moving parts of n rows' frames, from one surface evaluation of points and one of
    the contact frames.

    The pose quaternion is the rotation ``A`` from sphere-body to contact-frame coordinates
    (:mod:`rolling_env.kinematics.orientation`); the world orientation is ``F^T A`` with the
    rows ``F = (x_g, y_g, z_g)`` of the exact model's contact frame
    (:func:`rolling_env.kinematics.exact.contact_geometry`: ``x_g`` along ``X_u``, ``z_g`` the
    outward normal). That is the frame of the v1 (exact) model; the paper model's frame of
    the local straight slice differs from it where the skeleton bends, which only turns the
    drawn ball a little there.

    :param poses: (n, 6) ``[u_g, v_g, q_w, q_x, q_y, q_z]`` (``v_g`` clipped to the range).
    :param goal_states: (n, >= 2) ``[u_g, v_g, ...]`` of the goals.
    :param trajectory: (K, 2) contact coordinates ``(u_g, v_g)`` (K may be 0).

    A v2 (atlas) configuration's rows are atlas states instead (:func:`_atlas_markers`).
    """
    if is_atlas(config):
        return _atlas_markers(config, poses, goal_states, trajectory)
    surface = config.surface
    poses = np.asarray(poses, np.float64).reshape(-1, 6)
    goals = np.asarray(goal_states, np.float64).reshape(-1, np.shape(goal_states)[-1])
    n = len(poses)
    u, v = poses[:, 0], np.clip(poses[:, 1], *config.v_range)
    geometry = contact_geometry(surface, u, v)
    contacts = geometry.point
    centres = contacts + config.sphere_radius * geometry.frame[:, 2]
    rotations = np.swapaxes(geometry.frame, -1, -2) @ quaternion_to_rotation(poses[:, 2:])
    coords = np.asarray(trajectory, np.float64).reshape(-1, 2)
    points = surface.point(
        np.concatenate([goals[:, 0], coords[:, 0]]), np.concatenate([goals[:, 1], coords[:, 1]])
    )
    return _Markers(contacts, centres, rotations, points[:n], points[n:])


def _atlas_markers(
    config: AtlasConfig, poses: Any, goal_states: Any, trajectory: Any = ()
) -> _Markers:
    """:func:`_marker_points` of a v2 (atlas) object, from one evaluation of the charts'
    contact points and frames.

    The quaternion is ``A``, sphere body -> the chart's contact frame, whose rows ``F =
    (x_g, y_g, z_g)`` (``z_g`` the outward normal) are the chart's at ``(a, b)``
    (:func:`rolling_env.envs.atlas_config.contact_frames`); the world orientation is
    ``F^T A`` (:func:`rolling_env.kinematics.atlas_rolling.contact_view`).

    :param poses: (n, 7) atlas states ``[chart, a, b, q_w, q_x, q_y, q_z]``.
    :param goal_states: (n, 7) the goals' atlas states.
    :param trajectory: (K, 3) contacts ``(chart, a, b)`` (K may be 0).
    """
    from rolling_env.envs.atlas_config import contact_frames

    poses = np.asarray(poses, np.float64).reshape(-1, 7)
    goals = np.asarray(goal_states, np.float64).reshape(-1, np.shape(goal_states)[-1])
    coords = np.asarray(trajectory, np.float64).reshape(-1, 3)
    n, m = len(poses), len(goals)
    rows = np.concatenate([poses[:, :3], goals[:, :3], coords])
    points, frames, _ = contact_frames(
        config, np.rint(rows[:, 0]).astype(np.int64), rows[:, 1], rows[:, 2]
    )
    contacts, frame = points[:n], frames[:n]
    centres = contacts + config.sphere_radius * frame[:, 2]
    rotations = np.swapaxes(frame, -1, -2) @ quaternion_to_rotation(poses[:, 3:])
    return _Markers(contacts, centres, rotations, points[n : n + m], points[n + m :])


def contact_frame(
    config: Any,
    pose: Any,
    goal_state: Any,
    trajectory: Any = (),
    size: tuple[int, int] = FRAME_SIZE,
) -> NDArray[np.uint8]:
    """One rgb_array frame of a rolling contact.

    :param config: the configuration (surface, sphere radius) of the row's object.
    :param pose: ``[u_g, v_g, q_w, q_x, q_y, q_z]`` (``v_g`` is clipped to the valid range
        for drawing; the quaternion turns the drawn ball); on a v2 (atlas) object the state
        ``[chart, a, b, q_w, q_x, q_y, q_z]``.
    :param goal_state: ``[u_g, v_g, ...]`` of the goal (v2: its state).
    :param trajectory: (K, 2) contact coordinates ``(u_g, v_g)`` so far (K may be 0; v2:
        (K, 3) ``(chart, a, b)``, :func:`trajectory_entry`).
    :param size: (width, height) pixels.
    :return: (height, width, 3) uint8.
    """
    m = _marker_points(config, pose, goal_state, trajectory)
    return raster.draw_frame(
        object_image(config, size),
        m.contacts[0],
        m.centres[0],
        config.sphere_radius,
        m.goals[0],
        m.path,
        m.rotations[0],
    )


class ContactRenderer:
    """Draws frames of one rolling contact (a single env's renderer).

    :param config: the env configuration (surface, sphere radius).
    :param human: show the frames in a matplotlib window instead of returning them.
    :param size: (width, height) pixels.
    :raises MissingDependencyError: ``human`` without matplotlib.
    :raises EnvConfigurationError: ``human`` without a display.
    """

    def __init__(
        self, config: Any, human: bool = False, size: tuple[int, int] = FRAME_SIZE
    ) -> None:
        self.config = config
        self.human = human
        self.size = size
        self._figure: Any = None
        if human:
            plt = _optional.require("matplotlib.pyplot", "render_mode='human' (a window)")
            if not display_available():
                raise EnvConfigurationError(
                    "render_mode='human' needs a display (DISPLAY is not set); use "
                    "render_mode='rgb_array' on a headless machine"
                )
            plt.ion()
            width, height = size
            self._figure = plt.figure(figsize=(width / 100, height / 100), dpi=100)
            axes = self._figure.add_axes((0.0, 0.0, 1.0, 0.95))
            axes.set_axis_off()
            self._image = axes.imshow(np.zeros((height, width, 3), np.uint8))
            self._title = axes.set_title("", fontsize=8)

    def draw(
        self,
        pose: Any,
        goal_state: NDArray[np.float64],
        trajectory: list[tuple[float, ...]],
        human: bool = False,
    ) -> NDArray[np.uint8] | None:
        """Draw the current frame; return it as (H, W, 3) uint8 unless ``human`` (then it is
        shown in the window and None is returned)."""
        frame = contact_frame(self.config, pose, goal_state, trajectory, self.size)
        if not human:
            return frame
        import matplotlib.pyplot as plt

        name = self.config.object_name
        if is_atlas(self.config):
            title = f"{name}: chart {round(float(pose[0]))}, a={pose[1]:+.2f}, b={pose[2]:+.2f}"
        else:
            u, v = float(pose[0]), float(np.clip(pose[1], *self.config.v_range))
            title = f"{name}: u_g={u:+.2f}, v_g={v:.2f}"
        self._image.set_data(frame)
        self._title.set_text(title)
        self._figure.canvas.draw_idle()
        plt.pause(1e-3)
        return None

    def close(self) -> None:
        """Close the window (human mode)."""
        if self._figure is not None:
            import matplotlib.pyplot as plt

            plt.close(self._figure)
            self._figure = None


def render_row(
    engine: RollingContactEngine, row: int, size: tuple[int, int] = FRAME_SIZE
) -> NDArray[np.uint8]:
    """An rgb_array frame of one row of a batched engine (no trajectory is kept there), on
    the row's object (a multi-object engine's rows roll on different surfaces)."""
    config = engine.configs[int(engine.surface_index[row])]
    return contact_frame(config, engine.poses[row], engine.goal_states[row], (), size)


def tile_layout(count: int) -> tuple[int, int]:
    """``(columns, tile side in pixels)`` of ``count`` tiles: a near-square grid about
    :data:`FRAME_SIZE` wide, tiles at least :data:`MIN_TILE` pixels and of even side (video
    encoders want even frame sizes)."""
    columns = math.ceil(math.sqrt(count))
    side = (FRAME_SIZE[0] - (columns - 1) * TILE_GAP) // columns
    side = max(MIN_TILE, side - side % 2)
    return columns, side


def render_rows(engine: RollingContactEngine, count: int = RENDER_ROWS) -> NDArray[np.uint8]:
    """The first ``count`` rows of a batched engine (all if fewer) tiled row-major in one
    rgb_array frame (:func:`tile_layout`), each tile framed on its own row's object.

    :param engine: the batched engine.
    :param count: rows to show (positive).
    :return: (H, W, 3) uint8; one row gives the single env's 480 x 480 frame.
    """
    n = min(check_render_rows(count), engine.num_envs)
    columns, side = tile_layout(n)
    index = engine.surface_index[:n]
    frames: list[NDArray[np.uint8]] = [np.empty(0, np.uint8)] * n
    for k in np.unique(index).tolist():  # one surface evaluation per object
        rows = np.flatnonzero(index == k)
        config = engine.configs[k]
        m = _marker_points(config, engine.poses[rows], engine.goal_states[rows])
        obj = object_image(config, (side, side))
        for j, row in enumerate(rows.tolist()):
            frames[row] = raster.draw_frame(
                obj,
                m.contacts[j],
                m.centres[j],
                config.sphere_radius,
                m.goals[j],
                m.path,
                m.rotations[j],
            )
    return raster.tile(frames, columns, TILE_GAP)
