"""An interactive viewer of a rollout and of the object's fit (``rolling-env view``).

A :class:`Rollout` is one episode of a single env: the poses and goals of every step, with
the rewards, recorded from a policy (:func:`record_rollout`: random actions, zero actions
or the scripted controller of the baselines) or read from a saved ``.npz``
(:func:`load_rollout`; :meth:`Rollout.save` writes one). :class:`ViewerScene` lays out a
matplotlib figure: the rollout's frames (the numpy renderer of
:mod:`rolling_env.envs.rendering`, with the trajectory so far) under a step slider and a
play/pause button, and beside it the fit: the scan's points over the fitted surface, seen by
the same camera. The scene is built on any matplotlib figure, so it is tested headless
(an Agg figure, the slider moved by code); :func:`show` opens it in a window.

matplotlib is the ``[render]`` extra; the scripted policy needs the ``[train]`` extra (the
baselines package).
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rolling_env import _optional
from rolling_env.envs.config import RollingContactConfig
from rolling_env.envs.rendering import FRAME_SIZE, contact_frame, display_available, object_image
from rolling_env.errors import EnvConfigurationError

FloatArray = NDArray[np.float64]
POLICIES = ("random", "zero", "scripted")
FIT_POINTS = 5000
"""Scan points drawn over the fitted surface (a seeded subsample)."""
POINT_COLOUR = np.array([0x2C, 0x2C, 0x54], np.uint8)


@dataclass
class Rollout:
    """One recorded episode.

    :ivar env_id: the Gymnasium id it ran on.
    :ivar env_kwargs: the ``gymnasium.make`` keyword arguments (JSON-serialisable).
    :ivar object_index: the episode's object in a multi-object env's bank (0 otherwise).
    :ivar poses: (T + 1, 6) ``[u_g, v_g, q_w, q_x, q_y, q_z]`` after reset and each step.
    :ivar goal_states: (T + 1, 5) goal chart states.
    :ivar rewards: (T,) step rewards.
    :ivar successes: (T + 1,) ``info["is_success"]``.
    """

    env_id: str
    env_kwargs: dict[str, Any]
    object_index: int
    poses: FloatArray
    goal_states: FloatArray
    rewards: FloatArray
    successes: NDArray[np.bool_]
    _config: RollingContactConfig | None = field(default=None, repr=False, compare=False)

    @property
    def steps(self) -> int:
        """Steps T of the episode."""
        return len(self.rewards)

    @property
    def config(self) -> RollingContactConfig:
        """The episode object's configuration (the env is rebuilt from its id once)."""
        if self._config is None:
            env = _make(self.env_id, self.env_kwargs)
            self._config = env.unwrapped.configs[self.object_index]
            env.close()
        return self._config

    def frame(self, step: int, size: tuple[int, int] = FRAME_SIZE) -> NDArray[np.uint8]:
        """The rgb_array frame after ``step`` steps, with the trajectory up to it.

        :param step: 0 (after reset) ... T.
        :raises EnvConfigurationError: ``step`` outside [0, T].
        """
        if not 0 <= step <= self.steps:
            raise EnvConfigurationError(f"step must lie in [0, {self.steps}], got {step}")
        config = self.config
        trajectory = self.poses[: step + 1, :2].copy()
        trajectory[:, 1] = np.clip(trajectory[:, 1], *config.v_range)
        return contact_frame(config, self.poses[step], self.goal_states[step], trajectory, size)

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the rollout as ``.npz`` (arrays, and the id and kwargs as JSON)."""
        target = Path(path)
        with open(target, "wb") as out:
            np.savez(
                out,
                poses=self.poses,
                goal_states=self.goal_states,
                rewards=self.rewards,
                successes=self.successes,
                meta=np.array(
                    json.dumps(
                        {
                            "env_id": self.env_id,
                            "env_kwargs": self.env_kwargs,
                            "object_index": self.object_index,
                        }
                    )
                ),
            )
        return target


def _make(env_id: str, env_kwargs: dict[str, Any]) -> Any:
    import gymnasium as gym

    import rolling_env  # noqa: F401 - registers the ids

    if not env_id.startswith("RollingContact") or env_id not in gym.registry:
        raise EnvConfigurationError(
            f"the viewer shows RollingContact envs, got env id {env_id!r}; registered: "
            f"{sorted(i for i in gym.registry if i.startswith('RollingContact'))[:4]} ..."
        )
    geometry = env_kwargs.get("geometry", gym.registry[env_id].kwargs.get("geometry", "tube"))
    if geometry == "atlas":  # poses are (chart, a, b, q): the viewer's frames take (u, v, q)
        raise EnvConfigurationError(
            f"the viewer shows the tube ids (-v0, -v1) yet, got {env_id!r} (geometry='atlas'); "
            f'render its frames with gym.make({env_id!r}, render_mode="rgb_array")'
        )
    return gym.make(env_id, render_mode="rgb_array", **env_kwargs)


def load_rollout(path: str | os.PathLike[str]) -> Rollout:
    """Read a rollout written by :meth:`Rollout.save`.

    :raises EnvConfigurationError: the file is missing or is not such a rollout.
    """
    try:
        with np.load(path, allow_pickle=False) as data:
            meta = json.loads(str(data["meta"]))
            rollout = Rollout(
                env_id=str(meta["env_id"]),
                env_kwargs=dict(meta["env_kwargs"]),
                object_index=int(meta["object_index"]),
                poses=np.asarray(data["poses"], np.float64),
                goal_states=np.asarray(data["goal_states"], np.float64),
                rewards=np.asarray(data["rewards"], np.float64),
                successes=np.asarray(data["successes"], bool),
            )
    except (OSError, KeyError, ValueError, TypeError) as exc:
        raise EnvConfigurationError(
            f"cannot read a rollout from {os.fspath(path)!r} ({type(exc).__name__}: {exc}); "
            "write one with `rolling-env view --save-trajectory FILE.npz`"
        ) from exc
    t = len(rollout.rewards)
    shapes = (rollout.poses.shape, rollout.goal_states.shape, rollout.successes.shape)
    if shapes != ((t + 1, 6), (t + 1, 5), (t + 1,)) or not np.all(np.isfinite(rollout.poses)):
        raise EnvConfigurationError(
            f"{os.fspath(path)!r} is not a rollout: poses, goal_states, successes of shapes "
            f"{shapes} for {t} rewards (expected (T + 1, 6), (T + 1, 5), (T + 1,), finite)"
        )
    return rollout


def _policy(name: str, env: Any) -> Callable[[], NDArray[np.float32]]:
    """The action source: ``random`` (the action space, seeded by the env's reset),
    ``zero`` or ``scripted`` (the baselines' model-based controller)."""
    base = env.unwrapped
    if name == "random":
        return lambda: np.asarray(env.action_space.sample(), np.float32)
    if name == "zero":
        return lambda: np.zeros(env.action_space.shape, np.float32)
    if name != "scripted":
        raise EnvConfigurationError(f"policy must be one of {list(POLICIES)}, got {name!r}")
    import importlib

    from rolling_env.__main__ import baselines_package

    _optional.require_extra("train", "the scripted policy of `rolling-env view`")
    scripted = importlib.import_module(f"{baselines_package()}.scripted")
    # the single env's engine is a batched engine of one row: the controller reads it as such
    controller = scripted.ScriptedController.for_vec_env(base)
    return lambda: controller.predict(None)[0][0]


def record_rollout(
    env_id: str = "RollingContact-Carrot-v1",
    policy: str = "random",
    steps: int = 200,
    seed: int = 0,
    **env_kwargs: Any,
) -> Rollout:
    """Run one episode of ``env_id`` (at most ``steps`` steps, less if it ends) and record it.

    :param env_id: a registered ``RollingContact*`` id.
    :param policy: one of :data:`POLICIES`.
    :param steps: step limit (positive).
    :param seed: the reset seed (and the random policy's).
    :param env_kwargs: ``gymnasium.make`` keyword arguments (``object``, ``task``, ...).
    """
    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 1:
        raise EnvConfigurationError(f"steps must be a positive int, got {steps!r}")
    if policy not in POLICIES:
        raise EnvConfigurationError(f"policy must be one of {list(POLICIES)}, got {policy!r}")
    env = _make(env_id, env_kwargs)
    base = env.unwrapped
    _, info = env.reset(seed=seed)
    env.action_space.seed(seed)
    act = _policy(policy, env)
    poses, goals = [base.pose], [base.goal_state]
    rewards: list[float] = []
    successes = [bool(info["is_success"])]
    for _ in range(steps):
        _, reward, terminated, truncated, info = env.step(act())
        poses.append(base.pose)
        goals.append(base.goal_state)
        rewards.append(float(reward))
        successes.append(bool(info["is_success"]))
        if terminated or truncated:
            break
    rollout = Rollout(
        env_id,
        dict(env_kwargs),
        base.object_index,
        np.array(poses),
        np.array(goals),
        np.array(rewards),
        np.array(successes),
        _config=base.episode_config,
    )
    env.close()
    return rollout


def fit_image(
    config: RollingContactConfig, points: FloatArray, size: tuple[int, int] = FRAME_SIZE
) -> NDArray[np.uint8]:
    """The fitted surface with the scan's points over it (those the surface does not hide),
    seen by the frames' camera.

    :param points: (N, 3) scan points (metres); :data:`FIT_POINTS` of them are drawn.
    """
    obj = object_image(config, size)
    image = obj.colour.copy()
    points = np.asarray(points, np.float64).reshape(-1, 3)
    if len(points) > FIT_POINTS:
        points = points[np.random.default_rng(0).choice(len(points), FIT_POINTS, replace=False)]
    x, y, d = obj.camera.project(points)
    ix, iy = np.floor(x).astype(np.int64), np.floor(y).astype(np.int64)
    inside = (ix >= 0) & (ix < obj.camera.width) & (iy >= 0) & (iy < obj.camera.height)
    ix, iy, d = ix[inside], iy[inside], d[inside]
    shown = d <= obj.depth[iy, ix] + obj.bias
    image[iy[shown], ix[shown]] = POINT_COLOUR
    return image


def scan_points(config: RollingContactConfig) -> FloatArray | None:
    """The point cloud the object was fitted to, if its name says how to get it (built-in
    objects, ``random-<seed>``, files); None otherwise (an analytic surface)."""
    from rolling_env.errors import RollingEnvError
    from rolling_env.geometry.cache import input_points
    from rolling_env.geometry.names import object_name

    name = config.object_name
    if object_name(name) is None and not os.path.isfile(name):
        return None
    try:
        return input_points(name)[0]
    except (RollingEnvError, OSError):
        return None


class ViewerScene:
    """The viewer's figure: frame + step slider + play button, and the fit panel.

    :param rollout: the episode shown.
    :param figure: a matplotlib ``Figure`` (a pyplot window's, or an Agg one headless).
    :param points: the scan points of the fit panel (None: no fit panel).
    """

    def __init__(self, rollout: Rollout, figure: Any, points: FloatArray | None = None) -> None:
        from matplotlib.widgets import Button, Slider

        self.rollout = rollout
        self.figure = figure
        self.step = 0
        self.playing = False
        panels = 2 if points is not None else 1
        frame_axes = figure.add_axes((0.02, 0.16, 0.96 / panels - 0.02, 0.76))
        frame_axes.set_axis_off()
        self.image = frame_axes.imshow(rollout.frame(0))
        self.title = frame_axes.set_title("", fontsize=8)
        self.fit_axes = None
        if points is not None:
            self.fit_axes = figure.add_axes((0.5, 0.16, 0.48, 0.76))
            self.fit_axes.set_axis_off()
            self.fit_axes.imshow(fit_image(rollout.config, points))
            self.fit_axes.set_title(
                f"fit of {rollout.config.object_name}: scan points over the surface", fontsize=9
            )
        slider_axes = figure.add_axes((0.12, 0.06, 0.62, 0.04))
        self.slider = Slider(
            slider_axes, "step", 0, rollout.steps, valinit=0, valstep=1, valfmt="%d"
        )
        self.slider.on_changed(lambda value: self.show(int(value)))
        button_axes = figure.add_axes((0.8, 0.05, 0.12, 0.06))
        self.button = Button(button_axes, "play")
        self.button.on_clicked(lambda _event: self.toggle())
        self.show(0)

    def show(self, step: int) -> None:
        """Draw the frame after ``step`` steps and its caption."""
        rollout = self.rollout
        self.step = step
        self.image.set_data(rollout.frame(step))
        reward = rollout.rewards[step - 1] if step > 0 else 0.0
        u, v = rollout.poses[step, :2]
        done = " (success)" if rollout.successes[step] else ""
        self.title.set_text(
            f"{rollout.env_id} [{rollout.config.object_name}]\nstep {step}/{rollout.steps}: "
            f"u_g={u:+.2f}, v_g={v:.2f}, reward {reward:+.3f}{done}"
        )
        self.figure.canvas.draw_idle()

    def toggle(self) -> None:
        """Start or stop playing (one step per timer tick, from the slider's step)."""
        self.playing = not self.playing
        self.button.label.set_text("pause" if self.playing else "play")

    def tick(self) -> None:
        """Advance one step while playing (wraps to 0 after the last)."""
        if self.playing:
            self.slider.set_val((self.step + 1) % (self.rollout.steps + 1))


def build_figure(rollout: Rollout, with_fit: bool = True, window: bool = False) -> ViewerScene:
    """The scene on a new figure: a pyplot window's (``window``) or an off-screen Agg one.

    :raises MissingDependencyError: matplotlib is missing (the ``[render]`` extra).
    """
    _optional.require("matplotlib", "`rolling-env view`")
    points = scan_points(rollout.config) if with_fit else None
    size = (12.0 if points is not None else 6.5, 7.0)
    if window:
        import matplotlib.pyplot as plt

        figure = plt.figure(figsize=size)
    else:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        figure = Figure(figsize=size)
        FigureCanvasAgg(figure)
    return ViewerScene(rollout, figure, points)


def show(rollout: Rollout, with_fit: bool = True, fps: float = 20.0) -> bool:
    """Open the viewer in a window and block until it is closed.

    :return: False (and nothing opened) without a display.
    """
    if not display_available():
        return False
    import matplotlib.pyplot as plt

    scene = build_figure(rollout, with_fit, window=True)
    timer = scene.figure.canvas.new_timer(interval=max(1, int(1000 / fps)))
    timer.add_callback(scene.tick)
    timer.start()
    plt.show()
    return True


__all__ = [
    "POLICIES",
    "Rollout",
    "ViewerScene",
    "build_figure",
    "fit_image",
    "load_rollout",
    "record_rollout",
    "scan_points",
    "show",
]
