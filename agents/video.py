"""Recording evaluation episodes as videos (``render_mode="rgb_array"``).

Frames are written with imageio: MP4 when the ``imageio-ffmpeg`` plugin is installed,
otherwise an animated GIF (Pillow), so recording never needs a display or extra packages.
"""

from __future__ import annotations

import importlib.util
import os
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
from stable_baselines3.common.vec_env import VecEnv

from .config import ExperimentConfig
from .evaluation import Policy


def video_suffix() -> str:
    """``.mp4`` if imageio can write it here, else ``.gif``."""
    return ".mp4" if importlib.util.find_spec("imageio_ffmpeg") is not None else ".gif"


def record_episode(policy: Policy, venv: VecEnv, *, seed: int, max_frames: int = 1000) -> list:
    """Frames (H x W x 3 uint8) of one deterministic episode in env 0 of ``venv``."""
    venv.seed(seed)
    observation = venv.reset()
    frames = [venv.render()]
    episode_start = np.ones(venv.num_envs, dtype=bool)
    for _ in range(max_frames):
        action, _ = policy.predict(observation, episode_start=episode_start, deterministic=True)
        observation, _, dones, _ = venv.step(action)
        if dones[0]:
            break
        frames.append(venv.render())
        episode_start = dones
    return [np.asarray(f, dtype=np.uint8) for f in frames if f is not None]


def record_videos(
    make_policy: Callable[[VecEnv], Policy],
    config: ExperimentConfig,
    objects: Sequence[str | None],
    output_dir: str | Path,
    *,
    seed: int,
    stats_path: str | Path | None = None,
    trust_pickle: bool = False,
) -> list[Path]:
    """Record one episode per object to ``output_dir/video_<object><suffix>``.

    :param trust_pickle: read VecNormalize statistics from their pickle if the JSON is missing.
    :return: the written files.
    """
    import imageio.v2 as imageio

    from .training import make_eval_env

    output_dir = Path(output_dir)
    output_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for object_name in objects:
        venv = make_eval_env(
            config,
            object_name,
            n_envs=1,
            seed=seed,
            stats_path=stats_path,
            render_mode="rgb_array",
            trust_pickle=trust_pickle,
        )
        try:
            frames = record_episode(make_policy(venv), venv, seed=seed)
            render_fps = venv.metadata.get("render_fps")
            fps = 20  # when the env declares no (or a zero) render_fps
            if isinstance(render_fps, (int, float, np.integer, np.floating)) and render_fps:
                fps = int(render_fps)
        finally:
            venv.close()
        from .config import object_label

        path = output_dir / f"video_{object_label(object_name, config.env_id)}{video_suffix()}"
        # written under a temporary name with the same suffix (imageio picks the format
        # from it), then renamed: never a partial video under the final name
        tmp = path.with_name(f".{path.stem}.tmp{path.suffix}")
        try:
            if path.suffix == ".gif":
                imageio.mimsave(tmp, frames, duration=1000 / fps, loop=0)
            else:
                imageio.mimsave(tmp, frames, fps=fps)
            os.replace(tmp, path)
        finally:
            tmp.unlink(missing_ok=True)
        written.append(path)
    return written
