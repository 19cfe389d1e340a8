"""Stable-Baselines3 baselines for the rolling-contact environments.

Configuration loading and validation (:mod:`agents.config`), model building with schedules,
action noise, VecNormalize and HER (:mod:`agents.models`, :mod:`agents.envs`), training with
checkpoints and periodic evaluation (:mod:`agents.training`), evaluation reports
(:mod:`agents.evaluation`), the scripted model-based controller (:mod:`agents.scripted`) and
its demonstrations as a Minari dataset (:mod:`agents.demonstrations`).
``train.py`` at the repository root is the command-line front end; see docs/training.md.
"""

from __future__ import annotations

from rolling_env._optional import require_extra

# A named error ("install the [train] extra") instead of a ModuleNotFoundError from deep inside.
require_extra("train", "the SB3 baselines (the agents package)")

from .config import ALGORITHMS, ExperimentConfig, load_config, parse_config  # noqa: E402
from .evaluation import RandomPolicy, run_episodes, summarize, write_report  # noqa: E402
from .models import build_model, load_model  # noqa: E402
from .scripted import ScriptedController, scripted_omega  # noqa: E402
from .training import TrainingInterrupted, evaluate_policy_on_objects, train  # noqa: E402

__all__ = [
    "ALGORITHMS",
    "ExperimentConfig",
    "RandomPolicy",
    "ScriptedController",
    "TrainingInterrupted",
    "build_model",
    "evaluate_policy_on_objects",
    "load_config",
    "load_model",
    "parse_config",
    "run_episodes",
    "scripted_omega",
    "summarize",
    "train",
    "write_report",
]
