"""Train and evaluate Stable-Baselines3 baselines on the rolling-contact environments.

A front end of :mod:`agents.cli` for a clone of the repository; installed, the same commands
are ``rolling-env train ...``, ``rolling-env evaluate ...`` and ``rolling-env sweep ...``::

    python train.py --config configs/ppo.yaml --object carrot --seed 0
    python train.py --config configs/quickstart.yaml            # ~2 minutes on 2 cores
    python train.py evaluate --model runs/ppo/carrot/seed0/final_model.zip --n-episodes 100
    python train.py evaluate --scripted --config configs/ppo.yaml --env-kwarg task=contacts
    python train.py sweep --config configs/sweeps/baselines.yaml [--address HOST:PORT]

See docs/training.md for the configuration format and the run-directory layout.
"""

from __future__ import annotations

from agents.cli import main, run_evaluate, run_train, with_overrides

__all__ = ["main", "run_evaluate", "run_train", "with_overrides"]

if __name__ == "__main__":
    raise SystemExit(main())
