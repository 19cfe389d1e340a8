"""Speed of rendering (issue 26): the numpy renderer against the old matplotlib one.

Measured in one process, interleaved, median of the repeats (so machine load affects both
alike; the ratios are the figures to compare):

- a single ``rgb_array`` frame of ``RollingContact-Carrot-v1`` with a 200-contact trajectory
  (steady state: the object image is cached), new vs the old matplotlib 3-D frame
  (:class:`MatplotlibRenderer`, the code of ``rolling_env/envs/rendering.py`` before issue
  26, kept here as the baseline);
- the 16-tile frame of a batched env (``render()`` of ``make_vec``, 16 rows; one object, and
  the three built-ins as one multi-object bank), new vs 16 old matplotlib frames (what the
  old SB3 ``get_images`` drew per row) tiled;
- the set-up of the first frame (the object image, once per surface and frame size);
- a 200-step episode with a frame per step (steps + frames, no video encoding);
- the v2 rows (the closed object drawn from its atlas mesh, ``RollingContact-v2``: the
  egg): a single frame with a 200-contact trajectory, 16 rows tiled and their first frames
  (no matplotlib baseline: the old renderer drew tubes only).

Targets: single frame <= 20 ms, 16-tile frame < 0.1 s.

Usage::

    python benchmarks/bench_render.py --output benchmarks/results/render.md
"""

from __future__ import annotations

import argparse
import datetime
import math
import os
import platform
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
from machine import cpu_model  # benchmarks/ is the script's folder

import rolling_env  # noqa: F401 - registers the ids
from rolling_env.envs import raster, rendering


class MatplotlibRenderer:
    """The matplotlib 3-D renderer of ``rolling_env/envs/rendering.py`` before issue 26
    (Agg canvas, 480 x 480), the baseline of this benchmark."""

    def __init__(self, config: Any, n_u: int = 36, n_v: int = 30) -> None:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        self.config = config
        self.figure = Figure(figsize=(4.8, 4.8), dpi=100)
        FigureCanvasAgg(self.figure)
        self.axes = self.figure.add_subplot(projection="3d")
        self.figure.subplots_adjust(left=0.0, right=1.0, bottom=0.0, top=0.95)
        surface = config.surface
        v_min, v_max = config.v_range
        u = np.linspace(-math.pi, math.pi, n_u)
        v = np.linspace(v_min, v_max, n_v)
        grid = surface.point(u[None, :], v[:, None])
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

    def draw(self, pose: Any, goal_state: Any, trajectory: list[tuple[float, float]]) -> Any:
        cfg = self.config
        surface = cfg.surface
        u, v = float(pose[0]), float(np.clip(pose[1], *cfg.v_range))
        contact = surface.point(u, v)
        centre = contact + cfg.sphere_radius * surface.normal(u, v)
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
        self.figure.canvas.draw()
        return np.asarray(self.figure.canvas.buffer_rgba())[..., :3].copy()


NOTES = [
    "The matplotlib column is the renderer before issue 26 (`MatplotlibRenderer` in the",
    "script) drawing the same states; its 16-row case is 16 such frames tiled, what the old",
    "SB3 `get_images` drew (the Gymnasium vector env showed row 0 only). The numpy frame's",
    "time goes mostly to the surface evaluations (contact, normal, goal and the 200 trajectory",
    "points, every frame) and to drawing the trajectory; the episode row includes the steps.",
]


def _time(call: Callable[[], Any]) -> float:
    start = time.perf_counter()
    call()
    return time.perf_counter() - start


def _machine() -> str:
    return f"{cpu_model()}, {os.cpu_count()} cores, Python {platform.python_version()}"


def _uptime() -> str:
    try:
        return subprocess.run(
            ["uptime"], capture_output=True, text=True, check=False
        ).stdout.strip()
    except OSError:
        return "load average: " + ", ".join(f"{x:.2f}" for x in os.getloadavg())


def _episode(env_id: str, steps: int) -> tuple[gym.Env, list[tuple[float, float]]]:
    env = gym.make(env_id, render_mode="rgb_array", task="object")
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(steps):
        env.step(rng.uniform(-1, 1, 3).astype(np.float32))
    return env, list(env.unwrapped._trajectory)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=20, help="timed calls per case")
    parser.add_argument("--output", default=None, help="write the Markdown report here")
    args = parser.parse_args()
    load_before = _uptime()
    started = datetime.datetime.now(datetime.timezone.utc)
    env_id = "RollingContact-Carrot-v1"
    env, trajectory = _episode(env_id, 200)
    single = env.unwrapped
    config = single.episode_config
    pose, goal = single.engine.poses[0], single.engine.goal_states[0]

    rendering._IMAGES.clear()
    setup_single = _time(lambda: rendering.object_image(config, rendering.FRAME_SIZE))
    old = MatplotlibRenderer(config)
    old.draw(pose, goal, trajectory)  # warm-up (first draw lays out the figure)

    vectors = {
        "one object (carrot)": gym.make_vec(
            env_id, num_envs=16, vectorization_mode="vector_entry_point", render_mode="rgb_array"
        ),
        "three objects (carrot, banana, egg)": gym.make_vec(
            env_id,
            num_envs=16,
            vectorization_mode="vector_entry_point",
            render_mode="rgb_array",
            object=["carrot", "banana", "egg"],
        ),
    }
    v2_id = "RollingContact-v2"
    v2_env, _ = _episode(v2_id, 200)
    v2_single = v2_env.unwrapped
    v2_single.render()  # compiles the atlas contact-frame kernel outside the timing
    rendering._IMAGES.clear()
    setup_v2 = _time(v2_single.render)
    v2_vec = gym.make_vec(
        v2_id, num_envs=16, vectorization_mode="vector_entry_point", render_mode="rgb_array"
    )
    v2_vec.reset(seed=0)
    setup_v2_tiles = _time(v2_vec.render)

    setups: dict[str, float] = {}
    olds: dict[str, list[MatplotlibRenderer]] = {}
    for name, vec in vectors.items():
        vec.reset(seed=0)
        rendering._IMAGES.clear()
        setups[name] = _time(vec.render)
        engine = vec.unwrapped.engine
        by_config = {id(c): MatplotlibRenderer(c) for c in engine.configs}
        olds[name] = [by_config[id(engine.configs[int(k)])] for k in engine.surface_index[:16]]
        for renderer in set(olds[name]):
            renderer.draw(pose, goal, [])  # warm-up

    def old_tiles(name: str) -> np.ndarray:
        engine = vectors[name].unwrapped.engine
        frames = [
            olds[name][row].draw(engine.poses[row], engine.goal_states[row], [])
            for row in range(16)
        ]
        return raster.tile(frames, 4)

    times: dict[str, list[float]] = {"new single": [], "old single": [], "v2 single": []}
    times["v2 tiles"] = []
    for name in vectors:
        times[f"new tiles {name}"] = []
        times[f"old tiles {name}"] = []
    for _ in range(args.repeats):  # interleaved
        times["new single"].append(_time(single.render))
        times["old single"].append(_time(lambda: old.draw(pose, goal, trajectory)))
        for name, vec in vectors.items():
            times[f"new tiles {name}"].append(_time(vec.render))
            times[f"old tiles {name}"].append(_time(lambda name=name: old_tiles(name)))
        times["v2 single"].append(_time(v2_single.render))
        times["v2 tiles"].append(_time(v2_vec.render))
    median = {key: statistics.median(values) for key, values in times.items()}

    def episode(render: Callable[[], Any]) -> float:
        env.reset(seed=1)
        rng = np.random.default_rng(1)
        start = time.perf_counter()
        for _ in range(200):
            env.step(rng.uniform(-1, 1, 3).astype(np.float32))
            render()
        return time.perf_counter() - start

    episode_new = episode(single.render)
    episode_old = episode(lambda: old.draw(single.engine.poses[0], goal, single._trajectory))
    load_after = _uptime()

    output = f" --output {args.output}" if args.output else ""
    lines = [
        "# Rendering: numpy renderer vs the old matplotlib one (issue 26)",
        "",
        f"- command: `python benchmarks/bench_render.py{output}`",
        f"- date: {started:%Y-%m-%d %H:%M} UTC",
        f"- machine: {_machine()}",
        f"- load (`uptime`) before: {load_before}",
        f"- load (`uptime`) after: {load_after}",
        f"- {args.repeats} timed calls per case, interleaved, median; `{env_id}`, "
        "task object, 480 x 480 frames, 118 x 118 tiles",
        "",
        "| case | numpy renderer (ms) | matplotlib (ms) | speed-up | target |",
        "| --- | ---: | ---: | ---: | --- |",
        f"| single frame, 200-contact trajectory | {1e3 * median['new single']:.1f} | "
        f"{1e3 * median['old single']:.1f} | {median['old single'] / median['new single']:.0f}x "
        "| <= 20 ms |",
    ]
    for name in vectors:
        new, old_t = median[f"new tiles {name}"], median[f"old tiles {name}"]
        lines.append(
            f"| 16 rows tiled, {name} | {1e3 * new:.1f} | {1e3 * old_t:.1f} | "
            f"{old_t / new:.0f}x | < 100 ms |"
        )
    lines += [
        f"| 200-step episode, a frame per step (steps included) | {1e3 * episode_new:.0f} | "
        f"{1e3 * episode_old:.0f} | {episode_old / episode_new:.0f}x | |",
        f"| v2 (`{v2_id}`, the egg's closed mesh): single frame, 200-contact trajectory | "
        f"{1e3 * median['v2 single']:.1f} | - | - | <= 20 ms |",
        f"| v2: 16 rows tiled | {1e3 * median['v2 tiles']:.1f} | - | - | < 100 ms |",
        "",
        "First frame (the object image: surface sampled, z-buffered and shaded once per surface, "
        "sphere radius and frame size; cached afterwards):",
        "",
        f"- single env, 480 x 480: {1e3 * setup_single:.0f} ms",
    ]
    for name, seconds in setups.items():
        lines.append(f"- 16 rows tiled, {name}: {1e3 * seconds:.0f} ms (the first `render()`)")
    lines += [
        f"- v2 single env, 480 x 480 (the atlas mesh splatted): {1e3 * setup_v2:.0f} ms",
        f"- v2, 16 rows tiled: {1e3 * setup_v2_tiles:.0f} ms (the first `render()`)",
    ]
    lines += ["", *NOTES]
    report = "\n".join(lines) + "\n"
    print(report)
    if args.output:
        with open(args.output, "w") as out:
            out.write(report)
    env.close()
    v2_env.close()
    v2_vec.close()
    for vec in vectors.values():
        vec.close()
    sys.stdout.flush()


if __name__ == "__main__":
    main()
