"""What SB3's own callbacks would break if agents/callbacks.py used them (issue 26).

Usage (from the repository root; needs the [train] extra)::

    python benchmarks/check_sb3_callbacks.py --out benchmarks/results/sb3_callbacks.md

1. ``ProgressBarCallback``: constructed without ``rich`` installed (not in the lock).
2. ``CheckpointCallback``: a PPO checkpoint whose save fails half way (``OSError`` "no space
   left on device" raised by the second ``torch.save`` inside the model zip, after it wrote
   1000 bytes): what is left under the checkpoint's name, whether its zip passes the CRC
   check (what ``artifacts.check_model_file`` tests) and whether it loads.
3. ``EvalCallback``: read from the installed SB3's source: how it saves the best model, what
   "best" means and where the curve goes.
"""

from __future__ import annotations

import argparse
import datetime as dt
import inspect
import os
import tempfile
import zipfile
from pathlib import Path

import gymnasium as gym
import stable_baselines3
import torch
from stable_baselines3 import PPO
from stable_baselines3.common import save_util
from stable_baselines3.common.callbacks import (
    CheckpointCallback,
    EvalCallback,
    ProgressBarCallback,
)


def progress_bar() -> str:
    try:
        ProgressBarCallback()
    except ImportError as exc:
        return f"ImportError: {str(exc).split('.')[0]}"
    return "constructed"


def failing_checkpoint(folder: Path) -> list[str]:
    model = PPO("MlpPolicy", gym.make("CartPole-v1"), n_steps=64, batch_size=64, n_epochs=1)
    original, calls = save_util.th.save, [0]

    def save(obj, handle, *args, **kwargs):
        calls[0] += 1
        if calls[0] == 2:
            handle.write(b"x" * 1000)
            raise OSError(28, "No space left on device")
        return original(obj, handle, *args, **kwargs)

    save_util.th.save = save
    lines = []
    try:
        model.learn(64, callback=CheckpointCallback(save_freq=64, save_path=str(folder)))
    except OSError as exc:
        lines.append(f"`learn` raised `OSError: {exc.strerror}`")
    finally:
        save_util.th.save = original
    for path in sorted(folder.iterdir()):
        with zipfile.ZipFile(path) as archive:
            crc = "passes" if archive.testzip() is None else "fails"
            members = archive.namelist()
        try:
            PPO.load(path)
            loads = "loads"
        except Exception as exc:  # what a resume would meet
            loads = f"does not load ({type(exc).__name__})"
        lines.append(
            f"left `{path.name}` ({path.stat().st_size} bytes, members {members}): the CRC "
            f"check {crc}, it {loads}"
        )
    return lines


def eval_callback() -> str:
    source = inspect.getsource(EvalCallback._on_step)
    facts = [
        ("self.model.save(" in source, "saves the best model with `model.save` (not atomic)"),
        ("mean_reward > self.best_mean_reward" in source, "ranks by mean reward only"),
        ("np.savez(" in source, "writes the curve to `evaluations.npz`, not a CSV"),
        ("seed" not in source, "resets without a seed (not the same episodes each time)"),
    ]
    return "; ".join(text for found, text in facts if found) or "none of the four differences"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as folder:
        checkpoint = failing_checkpoint(Path(folder))
    text = "\n".join(
        [
            "# SB3's callbacks in place of agents/callbacks.py",
            "",
            "- command: `python benchmarks/check_sb3_callbacks.py`",
            f"- date: {dt.datetime.now(dt.UTC):%Y-%m-%d %H:%M} UTC",
            f"- load average: {' '.join(f'{x:.2f}' for x in os.getloadavg())}",
            "",
            f"1. `ProgressBarCallback()`: {progress_bar()}.",
            "2. `CheckpointCallback` with a save that fails half way: "
            + "; ".join(checkpoint)
            + ".",
            f"3. `EvalCallback._on_step` (SB3 {stable_baselines3.__version__}): {eval_callback()}.",
            "",
        ]
    )
    print(text)
    if args.out is not None:
        args.out.write_text(text)


if __name__ == "__main__":
    main()
