"""Where a run keeps its files, and saving a model together with its VecNormalize statistics.

A run directory (default ``runs/<config>/<object>/seed<seed>/``) holds::

    config.yaml                      resolved configuration (what evaluate rebuilds the env from)
    final_model.zip                  the trained model
    final_model_vecnormalize.pkl     its observation statistics (if normalize is on)
    best_model.zip (+ _vecnormalize) best periodic evaluation
    checkpoints/rl_model_<N>_steps.zip, rl_model_vecnormalize_<N>_steps.pkl, ...
    evaluations.csv                  periodic evaluation (the learning curve)
    logs/                            SB3 progress.csv and TensorBoard events
    training_summary.json            env steps, wall time, steps per second
    eval_final.json / eval_final.md  final evaluation on every object
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import yaml
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import VecNormalize

from rolling_env.errors import ConfigError

CONFIG_FILE = "config.yaml"
FINAL_MODEL = "final_model.zip"
BEST_MODEL = "best_model.zip"
CHECKPOINT_DIR = "checkpoints"
CHECKPOINT_PREFIX = "rl_model"
_CHECKPOINT_PATTERN = re.compile(rf"^{CHECKPOINT_PREFIX}_(\d+)_steps\.zip$")


def stats_path_for(model_path: str | Path) -> Path:
    """The VecNormalize statistics file that belongs to a saved model.

    ``final_model.zip`` -> ``final_model_vecnormalize.pkl``; SB3 checkpoints
    ``rl_model_<N>_steps.zip`` -> ``rl_model_vecnormalize_<N>_steps.pkl``.
    """
    model_path = Path(model_path)
    match = _CHECKPOINT_PATTERN.match(model_path.name)
    if match:
        name = f"{CHECKPOINT_PREFIX}_vecnormalize_{match.group(1)}_steps.pkl"
    else:
        name = f"{model_path.stem}_vecnormalize.pkl"
    return model_path.with_name(name)


def replay_buffer_path_for(model_path: str | Path) -> Path:
    """The replay buffer saved with an SB3 checkpoint (may not exist)."""
    model_path = Path(model_path)
    match = _CHECKPOINT_PATTERN.match(model_path.name)
    if match:
        return model_path.with_name(f"{CHECKPOINT_PREFIX}_replay_buffer_{match.group(1)}_steps.pkl")
    return model_path.with_name(f"{model_path.stem}_replay_buffer.pkl")


def run_dir_for(model_path: str | Path) -> Path:
    """The run directory of a model file (its folder, or the parent of ``checkpoints/``)."""
    folder = Path(model_path).resolve().parent
    return folder.parent if folder.name == CHECKPOINT_DIR else folder


def save_model(model: BaseAlgorithm, path: str | Path) -> Path:
    """Save ``model`` to ``path`` (a .zip) and its VecNormalize statistics next to it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    model.save(str(path))
    venv = model.get_vec_normalize_env()
    if isinstance(venv, VecNormalize):
        venv.save(str(stats_path_for(path)))
    return path


def save_config(config_dict: dict[str, Any], run_dir: str | Path) -> Path:
    """Write the resolved configuration to ``run_dir/config.yaml``."""
    path = Path(run_dir) / CONFIG_FILE
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(config_dict, sort_keys=False))
    return path


def read_run_config(model_path: str | Path) -> tuple[dict[str, Any], Path]:
    """The raw configuration saved in the run directory of a model file.

    :raises ConfigError: if the model or the config.yaml next to it is missing.
    """
    model_path = Path(model_path)
    if not model_path.is_file():
        raise ConfigError(f"model file {str(model_path)!r} does not exist")
    config_path = run_dir_for(model_path) / CONFIG_FILE
    if not config_path.is_file():
        raise ConfigError(
            f"no {CONFIG_FILE} found for model {str(model_path)!r} (looked for "
            f"{str(config_path)!r}); pass --config with the configuration it was trained with"
        )
    return yaml.safe_load(config_path.read_text()), config_path


def latest_checkpoint(run_dir: str | Path) -> Path | None:
    """The checkpoint with the most env steps in ``run_dir/checkpoints``, or None."""
    folder = Path(run_dir) / CHECKPOINT_DIR
    found = [
        (int(m.group(1)), p)
        for p in folder.glob(f"{CHECKPOINT_PREFIX}_*_steps.zip")
        if (m := _CHECKPOINT_PATTERN.match(p.name))
    ]
    return max(found)[1] if found else None
