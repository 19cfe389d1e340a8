"""Matplotlib rendering of the rolling contact: object, sphere, trajectory and goal.

``rgb_array`` frames are drawn off-screen on matplotlib's Agg canvas (no display needed);
``human`` opens a pyplot window and needs a display. matplotlib (the ``[render]`` extra) is
imported only here, on the first ``render()`` call; an env advertises in
``metadata["render_modes"]`` only the modes that work here (:func:`available_render_modes`),
so ``gymnasium.utils.env_checker.check_env`` passes on the core install too.
"""

from __future__ import annotations

import math
import os
import sys
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from rolling_env.envs.engine import RollingContactEngine

from rolling_env import _optional
from rolling_env.envs.arguments import RENDER_MODES
from rolling_env.envs.config import RollingContactConfig
from rolling_env.errors import EnvConfigurationError

FRAME_SIZE = (480, 480)  # pixels (width, height)


def display_available() -> bool:
    """Whether a window can be opened (a DISPLAY/Wayland on Linux; assumed elsewhere)."""
    if sys.platform.startswith("linux"):
        return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    return True


def available_render_modes() -> list[str]:
    """The render modes that work in this installation, in the order of ``RENDER_MODES``.

    ``rgb_array`` needs matplotlib (the ``[render]`` extra); ``human`` also needs a display.
    None of them without matplotlib: the core install then renders nothing and says so.
    """
    if not _optional.available("matplotlib"):
        return []
    return [mode for mode in RENDER_MODES if mode != "human" or display_available()]


def check_render_mode(render_mode: str | None, available: list[str]) -> None:
    """Raise if ``render_mode`` (already validated as None or one of ``RENDER_MODES``) cannot
    work here.

    :param render_mode: the requested mode.
    :param available: :func:`available_render_modes`.
    :raises MissingDependencyError: matplotlib is missing (names the ``[render]`` extra).
    :raises EnvConfigurationError: ``human`` without a display.
    """
    if render_mode is None or render_mode in available:
        return
    if not available:  # raises MissingDependencyError with the install command
        _optional.require("matplotlib", f"render_mode={render_mode!r}")
    raise EnvConfigurationError(
        "render_mode='human' needs a display (DISPLAY/WAYLAND_DISPLAY is not set); "
        "use render_mode='rgb_array' on a headless machine"
    )


def batch_render_modes(render_mode: str | None) -> list[str]:
    """The render modes of a batched env here (``rgb_array`` of the first row, if matplotlib
    is installed), after checking that a requested ``rgb_array`` can work.

    :param render_mode: the batched env's configured mode.
    :raises MissingDependencyError: ``rgb_array`` requested without matplotlib.
    """
    modes = [mode for mode in available_render_modes() if mode == "rgb_array"]
    if render_mode == "rgb_array":
        check_render_mode(render_mode, modes)
    return modes


class ContactRenderer:
    """Draws frames of one rolling contact.

    :param config: the env configuration (surface, sphere radius).
    :param human: open a window (pyplot) instead of an off-screen canvas.
    :param n_u: surface mesh resolution around the section.
    :param n_v: surface mesh resolution along the skeleton.
    """

    def __init__(
        self, config: RollingContactConfig, human: bool = False, n_u: int = 36, n_v: int = 30
    ) -> None:
        _optional.require("matplotlib", "rendering a rolling-contact env")
        self.config = config
        self.human = human
        width, height = FRAME_SIZE
        if human:
            if not display_available():
                raise EnvConfigurationError(
                    "render_mode='human' needs a display (DISPLAY is not set); use "
                    "render_mode='rgb_array' on a headless machine"
                )
            import matplotlib.pyplot as plt

            plt.ion()
            self.figure = plt.figure(figsize=(width / 100, height / 100), dpi=100)
        else:
            from matplotlib.backends.backend_agg import FigureCanvasAgg
            from matplotlib.figure import Figure

            self.figure = Figure(figsize=(width / 100, height / 100), dpi=100)
            FigureCanvasAgg(self.figure)
        self.axes = self.figure.add_subplot(projection="3d")
        self.figure.subplots_adjust(left=0.0, right=1.0, bottom=0.0, top=0.95)
        surface = config.surface
        v_min, v_max = config.v_range
        u = np.linspace(-math.pi, math.pi, n_u)
        v = np.linspace(v_min, v_max, n_v)
        grid = surface.point(u[None, :], v[:, None])  # (n_v, n_u, 3)
        ax = self.axes
        ax.plot_surface(
            grid[..., 0], grid[..., 1], grid[..., 2], color="#d9a066", alpha=0.35, linewidth=0
        )
        lo, hi = grid.reshape(-1, 3).min(axis=0), grid.reshape(-1, 3).max(axis=0)
        centre = 0.5 * (lo + hi)
        half = 0.4 * float(np.max(hi - lo)) + config.sphere_radius
        ax.set_xlim(centre[0] - half, centre[0] + half)
        ax.set_ylim(centre[1] - half, centre[1] + half)
        ax.set_zlim(centre[2] - half, centre[2] + half)
        ax.set_box_aspect((1, 1, 1))
        ax.set_axis_off()
        (self._path,) = ax.plot([], [], [], color="#1f77b4", linewidth=1.5)
        (self._contact,) = ax.plot([], [], [], "o", color="#1f77b4", markersize=4)
        (self._goal,) = ax.plot([], [], [], "*", color="#d62728", markersize=12)
        self._sphere: Any = None
        phi, theta = np.meshgrid(np.linspace(0, math.pi, 10), np.linspace(0, 2 * math.pi, 16))
        self._unit_sphere = np.stack(
            [np.sin(phi) * np.cos(theta), np.sin(phi) * np.sin(theta), np.cos(phi)], axis=-1
        )
        self._title = ax.set_title("", fontsize=8)

    def draw(
        self,
        pose: Any,
        goal_state: NDArray[np.float64],
        trajectory: list[tuple[float, float]],
        human: bool = False,
    ) -> NDArray[np.uint8] | None:
        """Draw the current frame; return it as (H, W, 3) uint8 unless ``human``."""
        cfg = self.config
        surface = cfg.surface
        u, v = float(pose[0]), float(np.clip(pose[1], *cfg.v_range))
        contact = surface.point(u, v)
        normal = surface.normal(u, v)
        centre = contact + cfg.sphere_radius * normal
        if trajectory:
            path = surface.point(*np.asarray(trajectory).T)
            self._path.set_data_3d(path[:, 0], path[:, 1], path[:, 2])
        self._contact.set_data_3d([contact[0]], [contact[1]], [contact[2]])
        goal = surface.point(goal_state[0], goal_state[1])
        self._goal.set_data_3d([goal[0]], [goal[1]], [goal[2]])
        if self._sphere is not None:
            self._sphere.remove()
        ball = centre + cfg.sphere_radius * self._unit_sphere
        self._sphere = self.axes.plot_wireframe(
            ball[..., 0], ball[..., 1], ball[..., 2], color="#555555", linewidth=0.4
        )
        self._title.set_text(f"{cfg.object_name}: u_g={u:+.2f}, v_g={v:.2f}")
        if human:
            import matplotlib.pyplot as plt

            self.figure.canvas.draw_idle()
            plt.pause(1e-3)
            return None
        self.figure.canvas.draw()
        frame = np.asarray(self.figure.canvas.buffer_rgba())  # type: ignore[attr-defined]
        return frame[..., :3].copy()

    def close(self) -> None:
        """Close the window (human mode) and free the figure."""
        if self.human:
            import matplotlib.pyplot as plt

            plt.close(self.figure)
        self.figure = None  # type: ignore[assignment]


_RENDERERS: dict[int, ContactRenderer] = {}


def render_row(engine: RollingContactEngine, row: int) -> NDArray[np.uint8] | None:
    """An rgb_array frame of one row of a batched engine (no trajectory is kept there), on
    the row's object (a multi-object engine's rows roll on different surfaces)."""
    config = engine.configs[int(engine.surface_index[row])]
    renderer = _RENDERERS.get(id(config))
    if renderer is None:
        renderer = _RENDERERS[id(config)] = ContactRenderer(config)
    return renderer.draw(engine.poses[row], engine.goal_states[row], [])
