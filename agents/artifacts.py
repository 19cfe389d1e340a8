"""Where a run keeps its files, how they are written (atomically) and found again.

A run directory (default ``runs/<config>/<object>/seed<seed>/``) holds::

    config.yaml                      resolved configuration (what evaluate rebuilds the env from)
    final_model.zip (+ .json)        the trained model (metadata: algorithm, seed, env steps)
    final_model_vecnormalize.json    its observation statistics (if normalize is on), plain JSON
    final_model_vecnormalize.pkl     the same statistics in SB3's pickle format
    best_model.zip (+ _vecnormalize.json/.pkl, best_model.json with its score)
    checkpoints/rl_model_<N>_steps.zip, rl_model_vecnormalize_<N>_steps.json/.pkl,
        rl_model_replay_buffer_<N>_steps.pkl (off-policy), rl_model_<N>_steps.json (metadata,
        written last: its presence marks a complete checkpoint)
    evaluations.csv                  periodic evaluation (the learning curve)
    logs/                            SB3 progress.csv and TensorBoard events
    training_summary.json            status, env steps, wall time, steps per second
    eval_final.json / eval_final.md  final evaluation on every object
    learning_curve.png               held success of the periodic evaluations (needs matplotlib)
    .train.lock                      held while a training process writes here

Every artefact is written to a temporary file in the same directory and moved into place
with :func:`os.replace`, so a full disk or a crash never leaves a partial file under a valid
name; the previous version of the file stays intact.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import re
import shutil
import socket
import tempfile
import time
import warnings
import zipfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO, Any

import filelock
import numpy as np
import yaml
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.running_mean_std import RunningMeanStd
from stable_baselines3.common.vec_env import VecEnv, VecNormalize

from rolling_env.errors import (
    ArtifactWriteError,
    CheckpointError,
    ConfigError,
    RunDirectoryError,
    StatisticsFileError,
    UntrustedFileError,
)

CONFIG_FILE = "config.yaml"
FINAL_MODEL = "final_model.zip"
BEST_MODEL = "best_model.zip"
CHECKPOINT_DIR = "checkpoints"
CHECKPOINT_PREFIX = "rl_model"
EVALUATIONS_FILE = "evaluations.csv"
SUMMARY_FILE = "training_summary.json"
LOCK_FILE = ".train.lock"
_CHECKPOINT_PATTERN = re.compile(rf"^{CHECKPOINT_PREFIX}_(\d+)_steps\.zip$")
#: Files and folders whose presence means a directory already holds (part of) a run.
RUN_MARKERS = (CONFIG_FILE, FINAL_MODEL, BEST_MODEL, SUMMARY_FILE, EVALUATIONS_FILE, CHECKPOINT_DIR)
#: Everything ``--overwrite`` removes (only these: a run directory may hold the user's files).
_RUN_ARTIFACT_GLOBS = (
    CONFIG_FILE,
    "final_model*",
    "best_model*",
    SUMMARY_FILE,
    "evaluations*.csv",
    "eval_final.*",
    "learning_curve.png",
    CHECKPOINT_DIR,
    "logs",
)
VECNORMALIZE_FORMAT = "rolling-env-vecnormalize"

_UMASK = os.umask(0)
os.umask(_UMASK)


# ------------------------------------------------------------------------ atomic writes
def atomic_write(path: str | Path, write: Callable[[IO[bytes]], Any]) -> Path:
    """Write ``path`` through ``write(handle)`` on a temporary file, then rename it into place.

    The temporary file lives in the same directory (``os.replace`` is atomic there), is
    fsynced before the rename and removed on any error, so ``path`` is either its old
    content or the complete new one.

    :param path: destination file.
    :param write: called with a binary file handle open for writing.
    :raises ArtifactWriteError: on any OS error (full disk, permissions), naming the file.
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as exc:
        raise _write_error(path, exc) from exc
    try:
        with os.fdopen(fd, "wb") as handle:
            with contextlib.suppress(OSError):  # mkstemp's 0600 -> the usual umask mode
                os.fchmod(handle.fileno(), 0o666 & ~_UMASK)
            write(handle)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if isinstance(exc, OSError):
            raise _write_error(path, exc) from exc
        raise
    remove_stale_temporaries(path.parent, name=path.name, min_age_s=STALE_TEMPORARY_SECONDS)
    return path


STALE_TEMPORARY_SECONDS = 3600.0
"""Age after which a temporary file of :func:`atomic_write` (``.<name>.<8 chars>.tmp``) next
to the file it was writing counts as left by a killed process (a younger one may belong to
a write in progress in another process)."""

#: The temporary files of atomic writes.
_TEMPORARY = re.compile(r"^\.(?P<name>.+)\.[A-Za-z0-9_]{8}\.tmp$")


def remove_stale_temporaries(
    folder: str | Path, *, name: str | None = None, min_age_s: float = 0.0
) -> list[Path]:
    """Remove temporary files of this module's own pattern that a killed process left.

    :param folder: the directory to clean (not recursive).
    :param name: only the temporaries of this destination file name (None: all).
    :param min_age_s: keep temporaries younger than this (seconds); 0 removes all, which is
        safe only while the run directory's lock is held.
    :return: the files removed.
    """
    removed: list[Path] = []
    cutoff = time.time() - min_age_s
    with contextlib.suppress(OSError):
        for entry in Path(folder).iterdir():
            match = _TEMPORARY.match(entry.name)
            ours = match is not None and (name is None or match["name"] == name)
            if not ours or not entry.is_file():
                continue
            with contextlib.suppress(OSError):
                if min_age_s <= 0 or entry.stat().st_mtime < cutoff:
                    entry.unlink()
                    removed.append(entry)
    return removed


def _write_error(path: Path, exc: OSError) -> ArtifactWriteError:
    reason = exc.strerror or str(exc) or type(exc).__name__
    return ArtifactWriteError(
        f"could not write {str(path)!r}: {reason} (errno {exc.errno}); the previous version "
        f"of the file, if any, is unchanged"
    )


def atomic_write_text(path: str | Path, text: str) -> Path:
    """:func:`atomic_write` of a UTF-8 text."""
    return atomic_write(path, lambda handle: handle.write(text.encode("utf-8")))


def write_json(path: str | Path, payload: Any) -> Path:
    """Atomically write ``payload`` as indented JSON (NaN/inf refused: not valid JSON)."""
    return atomic_write_text(path, json.dumps(payload, indent=2, allow_nan=False) + "\n")


def read_json(path: str | Path) -> Any:
    """A JSON file, or :class:`CheckpointError` naming the file if it is unreadable."""
    path = Path(path)
    try:
        return json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise CheckpointError(f"{str(path)!r} is not a readable JSON file: {exc}") from exc


# ------------------------------------------------------------------ pickle and digests
DIGESTS_KEY = "sha256"
"""Key of a model's metadata (``<model>.json``) mapping the file names saved with it to
their SHA-256: loading a pickle-bearing file (SB3 zip, replay buffer) is allowed only when
its digest matches, or with an explicit trust flag."""


def file_sha256(path: str | Path) -> str:
    """SHA-256 (hex) of a file's bytes."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


PICKLE_RISK = (
    "loading it unpickles Python objects, which can run any code the file's author put in it"
)


def check_unpickle_allowed(path: str | Path, owner: str | Path, *, trust_pickle: bool) -> None:
    """Allow unpickling ``path`` only if ``owner``'s metadata records its SHA-256, or if
    ``trust_pickle``.

    :param path: the file that loading unpickles (a model zip, a replay buffer).
    :param owner: the model whose ``<model>.json`` records the digests (often ``path``).
    :param trust_pickle: the user said the file comes from a trusted source (``--trust-pickle``).
    :raises UntrustedFileError: no recorded digest, or a digest that differs.
    """
    path = Path(path)
    if trust_pickle:
        return
    meta = checkpoint_metadata(owner) or {}
    recorded = meta.get(DIGESTS_KEY)
    expected = recorded.get(path.name) if isinstance(recorded, dict) else None
    hint = "pass --trust-pickle (trust_pickle=True) only if the file comes from a source you trust"
    if not isinstance(expected, str):
        raise UntrustedFileError(
            f"refusing to load {str(path)!r}: {PICKLE_RISK}, and no SHA-256 recorded at save "
            f"time vouches for it (no {DIGESTS_KEY}.{path.name} in "
            f"{str(metadata_path_for(owner))!r}); {hint}"
        )
    if file_sha256(path) != expected:
        raise UntrustedFileError(
            f"refusing to load {str(path)!r}: its SHA-256 differs from the one recorded when it "
            f"was saved ({str(metadata_path_for(owner))!r}), so it was changed afterwards, and "
            f"{PICKLE_RISK}; {hint}"
        )


def warn_trusted_pickle(what: str) -> None:
    """The warning ``--trust-pickle`` prints: what it allows, and the risk."""
    warnings.warn(
        f"--trust-pickle: {what} may be unpickled without a verified digest; {PICKLE_RISK}. "
        f"Use it only for files from a source you trust",
        UserWarning,
        stacklevel=2,
    )


# ---------------------------------------------------------------------- file names
def stats_path_for(model_path: str | Path) -> Path:
    """The VecNormalize statistics file (SB3 pickle) that belongs to a saved model.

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


def stats_json_path_for(stats_path: str | Path) -> Path:
    """The pickle-free JSON twin of a ``*_vecnormalize*.pkl`` statistics file."""
    return Path(stats_path).with_suffix(".json")


def replay_buffer_path_for(model_path: str | Path) -> Path:
    """The replay buffer saved with an SB3 checkpoint (may not exist)."""
    model_path = Path(model_path)
    match = _CHECKPOINT_PATTERN.match(model_path.name)
    if match:
        return model_path.with_name(f"{CHECKPOINT_PREFIX}_replay_buffer_{match.group(1)}_steps.pkl")
    return model_path.with_name(f"{model_path.stem}_replay_buffer.pkl")


def metadata_path_for(model_path: str | Path) -> Path:
    """``<model>.json``: env steps, algorithm, seed, wall time (checkpoints), score (best)."""
    return Path(model_path).with_suffix(".json")


def checkpoint_path(run_dir: str | Path, env_steps: int) -> Path:
    """``run_dir/checkpoints/rl_model_<env_steps>_steps.zip``."""
    return Path(run_dir) / CHECKPOINT_DIR / f"{CHECKPOINT_PREFIX}_{int(env_steps)}_steps.zip"


def run_dir_for(model_path: str | Path) -> Path:
    """The run directory of a model file (its folder, or the parent of ``checkpoints/``)."""
    folder = Path(model_path).resolve().parent
    return folder.parent if folder.name == CHECKPOINT_DIR else folder


# ------------------------------------------------------------------ VecNormalize stats
def _rms_to_dict(rms: RunningMeanStd) -> dict[str, Any]:
    return {
        "mean": np.asarray(rms.mean, np.float64).tolist(),
        "var": np.asarray(rms.var, np.float64).tolist(),
        "count": float(rms.count),
    }


def vecnormalize_to_dict(venv: VecNormalize) -> dict[str, Any]:
    """Settings and running statistics of a VecNormalize wrapper as plain JSON data."""
    obs_rms: Any = None
    if venv.norm_obs:
        if isinstance(venv.obs_rms, dict):
            obs_rms = {key: _rms_to_dict(rms) for key, rms in venv.obs_rms.items()}
        else:
            obs_rms = _rms_to_dict(venv.obs_rms)
    return {
        "format": VECNORMALIZE_FORMAT,
        "version": 1,
        "norm_obs": bool(venv.norm_obs),
        "norm_reward": bool(venv.norm_reward),
        "clip_obs": float(venv.clip_obs),
        "clip_reward": float(venv.clip_reward),
        "gamma": float(venv.gamma),
        "epsilon": float(venv.epsilon),
        "norm_obs_keys": list(venv.norm_obs_keys) if venv.norm_obs_keys is not None else None,
        "obs_rms": obs_rms,
        "ret_rms": _rms_to_dict(venv.ret_rms),
    }


def _rms_from_dict(data: Any, shape: tuple[int, ...], where: str) -> RunningMeanStd:
    try:
        mean = np.asarray(data["mean"], dtype=np.float64)
        var = np.asarray(data["var"], dtype=np.float64)
        count = float(data["count"])
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(f"{where} is malformed: {exc!r}") from exc
    if mean.shape != shape or var.shape != shape:
        raise ConfigError(
            f"the observation statistics {where} have shape {list(mean.shape)} but this env's "
            f"observations have shape {list(shape)}: they do not fit this env; evaluate the "
            f"model on the env variant it was trained on (same id, task and slip setting)"
        )
    if not (np.isfinite(mean).all() and np.isfinite(var).all() and (var >= 0).all()):
        raise CheckpointError(f"{where} holds non-finite or negative statistics")
    if not (math.isfinite(count) and count > 0):
        raise CheckpointError(f"{where} holds an invalid sample count {count}")
    rms = RunningMeanStd(shape=shape)
    rms.mean, rms.var, rms.count = mean, var, count
    return rms


def vecnormalize_from_dict(data: Any, venv: VecEnv, where: str) -> VecNormalize:
    """Rebuild a VecNormalize around ``venv`` from :func:`vecnormalize_to_dict` data.

    :raises ConfigError: if the statistics do not fit ``venv``'s observations.
    :raises CheckpointError: if the data is malformed.
    """
    if not isinstance(data, dict) or data.get("format") != VECNORMALIZE_FORMAT:
        raise CheckpointError(f"{where} is not a {VECNORMALIZE_FORMAT} statistics file")
    from .schemas import check_vecnormalize  # types and ranges (pydantic)

    check_vecnormalize(data, where, StatisticsFileError)
    try:
        wrapped = VecNormalize(
            venv,
            norm_obs=bool(data["norm_obs"]),
            norm_reward=bool(data["norm_reward"]),
            clip_obs=float(data["clip_obs"]),
            clip_reward=float(data["clip_reward"]),
            gamma=float(data["gamma"]),
            epsilon=float(data["epsilon"]),
            norm_obs_keys=data["norm_obs_keys"],
        )
    except (KeyError, TypeError) as exc:
        raise CheckpointError(f"{where} is malformed: {exc!r}") from exc
    except ValueError as exc:  # VecNormalize's own check of the observation space
        raise ConfigError(
            f"the observation statistics {where} do not fit this env ({exc}); evaluate the "
            f"model on the env variant it was trained on (same id, task and slip setting)"
        ) from exc
    if wrapped.norm_obs:
        space = venv.observation_space
        obs_rms = data["obs_rms"]
        if isinstance(wrapped.obs_rms, dict):
            if not isinstance(obs_rms, dict) or set(obs_rms) != set(wrapped.obs_rms):
                raise ConfigError(
                    f"the observation statistics {where} do not fit this env (keys "
                    f"{sorted(obs_rms) if isinstance(obs_rms, dict) else obs_rms!r} vs "
                    f"{sorted(wrapped.obs_rms)})"
                )
            wrapped.obs_rms = {
                key: _rms_from_dict(obs_rms[key], tuple(space[key].shape), where)  # type: ignore[index]
                for key in obs_rms
            }
        else:
            wrapped.obs_rms = _rms_from_dict(obs_rms, tuple(space.shape), where)
    wrapped.ret_rms = _rms_from_dict(data["ret_rms"], (), where)
    return wrapped


def save_vecnormalize(venv: VecNormalize, stats_path: str | Path) -> Path:
    """Write the statistics as SB3's pickle (``stats_path``) and as pickle-free JSON."""
    stats_path = Path(stats_path)
    write_json(stats_json_path_for(stats_path), vecnormalize_to_dict(venv))
    import pickle

    return atomic_write(stats_path, lambda handle: pickle.dump(venv, handle))


# ---------------------------------------------------------------- models and configs
def save_model(
    model: BaseAlgorithm,
    path: str | Path,
    *,
    replay_buffer: bool = False,
    metadata: dict[str, Any] | None = None,
) -> Path:
    """Save ``model`` to ``path`` (a .zip) with its VecNormalize statistics, all atomically.

    :param replay_buffer: also save the replay buffer (off-policy checkpoints).
    :param metadata: written last to ``<path>.json`` with the SHA-256 of every file saved
        (:data:`DIGESTS_KEY`); its presence marks a complete save.
    """
    path = Path(path)
    written: list[Path] = []
    venv = model.get_vec_normalize_env()
    if isinstance(venv, VecNormalize):
        written.append(save_vecnormalize(venv, stats_path_for(path)))
    if replay_buffer and getattr(model, "replay_buffer", None) is not None:
        written.append(
            atomic_write(replay_buffer_path_for(path), model.save_replay_buffer)  # type: ignore[attr-defined]
        )
    written.append(atomic_write(path, lambda handle: model.save(handle)))  # type: ignore[arg-type]
    digests = {p.name: file_sha256(p) for p in written}
    write_json(metadata_path_for(path), {**(metadata or {}), DIGESTS_KEY: digests})
    return path


def save_config(config_dict: dict[str, Any], run_dir: str | Path) -> Path:
    """Write the resolved configuration to ``run_dir/config.yaml`` (atomically)."""
    return atomic_write_text(
        Path(run_dir) / CONFIG_FILE, yaml.safe_dump(config_dict, sort_keys=False)
    )


def read_run_config(model_path: str | Path) -> tuple[dict[str, Any], Path]:
    """The raw configuration saved in the run directory of a model file.

    :raises ConfigError: if the model or the config.yaml next to it is missing or unreadable.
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
    try:
        return yaml.safe_load(config_path.read_text()), config_path
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise ConfigError(f"{str(config_path)!r} is not a readable YAML file: {exc}") from exc


# --------------------------------------------------------------------- checkpoints
def check_model_file(path: str | Path) -> Path:
    """``path`` if it is a complete SB3 model archive (zip with ``data``, CRCs correct).

    :raises CheckpointError: naming the file, for a missing, truncated or corrupt archive.
    """
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"model file {str(path)!r} does not exist")
    try:
        with zipfile.ZipFile(path) as archive:
            if "data" not in archive.namelist():
                raise CheckpointError(
                    f"{str(path)!r} is a zip file but not a Stable-Baselines3 model (no 'data')"
                )
            bad = archive.testzip()
    except (zipfile.BadZipFile, OSError, EOFError) as exc:
        raise CheckpointError(
            f"{str(path)!r} is not a complete Stable-Baselines3 model file (truncated or "
            f"corrupt: {exc})"
        ) from exc
    if bad is not None:
        raise CheckpointError(f"{str(path)!r} is corrupt (bad CRC in member {bad!r})")
    return path


def checkpoint_metadata(path: str | Path) -> dict[str, Any] | None:
    """The metadata written with a checkpoint or model, or None if absent or unreadable."""
    meta = metadata_path_for(path)
    if not meta.is_file():
        return None
    try:
        data = read_json(meta)
    except CheckpointError:
        return None
    return data if isinstance(data, dict) else None


def latest_checkpoint(run_dir: str | Path) -> Path | None:
    """The usable checkpoint with the most env steps in ``run_dir/checkpoints``, or None.

    A checkpoint is usable if its zip is complete and, in runs written by this version
    (any checkpoint has a ``.json`` metadata file), its metadata exists: the metadata is
    written last, so a checkpoint interrupted half way is skipped. Skipped files are named
    in a warning.
    """
    folder = Path(run_dir) / CHECKPOINT_DIR
    found = sorted(
        (
            (int(m.group(1)), p)
            for p in folder.glob(f"{CHECKPOINT_PREFIX}_*_steps.zip")
            if (m := _CHECKPOINT_PATTERN.match(p.name))
        ),
        reverse=True,
    )
    with_metadata = any(metadata_path_for(p).is_file() for _, p in found)
    for _, path in found:
        try:
            check_model_file(path)
        except CheckpointError as exc:
            warnings.warn(f"skipping checkpoint: {exc}", stacklevel=2)
            continue
        if with_metadata and checkpoint_metadata(path) is None:
            warnings.warn(
                f"skipping checkpoint {str(path)!r}: its metadata file is missing or unreadable "
                f"(the save did not complete)",
                stacklevel=2,
            )
            continue
        return path
    return None


# --------------------------------------------------------------------- run directories
def run_state(run_dir: str | Path) -> str:
    """``"absent"``, ``"empty"`` (no run files), ``"finished"`` or ``"unfinished"``."""
    run_dir = Path(run_dir)
    if not run_dir.exists():
        return "absent"
    if not run_dir.is_dir():
        raise RunDirectoryError(f"run directory {str(run_dir)!r} is a file, not a directory")
    if not any((run_dir / name).exists() for name in RUN_MARKERS):
        return "empty"
    summary = run_dir / SUMMARY_FILE
    if summary.is_file():
        with contextlib.suppress(CheckpointError):
            data = read_json(summary)
            if isinstance(data, dict) and data.get("status", "finished") == "finished":
                return "finished"
    return "unfinished"


def clear_run_artifacts(run_dir: str | Path) -> list[Path]:
    """Remove the files a training run writes (nothing else) from ``run_dir``."""
    removed = []
    for pattern in _RUN_ARTIFACT_GLOBS:
        for path in sorted(Path(run_dir).glob(pattern)):
            if path.is_dir() and not path.is_symlink():
                shutil.rmtree(path)
            else:
                path.unlink()
            removed.append(path)
    return removed


def suffixed_run_dir(run_dir: str | Path) -> Path:
    """The first of ``run_dir-2``, ``run_dir-3``, ... that holds no run."""
    run_dir = Path(run_dir)
    for index in range(2, 10_000):
        candidate = run_dir.with_name(f"{run_dir.name}-{index}")
        if run_state(candidate) in ("absent", "empty") and not (candidate / LOCK_FILE).exists():
            return candidate
    raise RunDirectoryError(f"no free suffixed run directory next to {str(run_dir)!r}")


class RunLock:
    """An exclusive lock of ``run_dir/.train.lock`` (:mod:`filelock`: ``flock`` on the file).

    The holder writes its pid, host and start time into the file, which names it in the error
    a second process gets. The operating system drops the lock when its process dies, so a
    lock file left by a killed process of this host holds no lock: it is taken over with a
    warning naming that process. One written on another host is never taken over (a network
    filesystem may not share ``flock`` between hosts). The file is removed on release.
    """

    def __init__(self, run_dir: str | Path) -> None:
        self.path = Path(run_dir) / LOCK_FILE
        self._lock = filelock.FileLock(
            self.path, timeout=0, fallback_to_soft=False, on_acquired=self._take
        )

    def _take(self, fd: int) -> None:
        """Called by filelock with the locked file: warn about a stale holder, record us."""
        holder = _json_dict(os.pread(fd, 4096, 0))
        if holder and holder.get("host") != socket.gethostname():
            raise self._in_use(
                holder,
                "a lock of another host is never taken over: delete the "
                "lock file if that process is gone",
            )
        if holder:
            warnings.warn(
                f"removing stale lock {str(self.path)!r} of process {holder.get('pid')} "
                f"(no longer running)",
                stacklevel=2,
            )
        payload = {
            "pid": os.getpid(),
            "host": socket.gethostname(),
            "started_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        }
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps(payload).encode(), 0)

    def acquire(self) -> RunLock:
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._lock.acquire()
        except filelock.Timeout:
            holder: dict[str, Any] = {}
            with contextlib.suppress(OSError):
                holder = _json_dict(self.path.read_bytes())
            raise self._in_use(
                holder, "wait for it to finish or choose another --run-dir"
            ) from None
        except OSError as exc:
            raise RunDirectoryError(
                f"cannot lock run directory {str(self.path.parent)!r} (lock file "
                f"{str(self.path)!r}): {exc.strerror or exc}"
            ) from exc
        return self

    def _in_use(self, holder: dict[str, Any], advice: str) -> RunDirectoryError:
        who = (
            f"process {holder.get('pid')} on {holder.get('host')} since {holder.get('started_utc')}"
            if holder
            else "another process"
        )
        return RunDirectoryError(
            f"run directory {str(self.path.parent)!r} is in use by {who} (lock file "
            f"{str(self.path)!r}); {advice}"
        )

    def release(self) -> None:
        if self._lock.is_locked:
            # unlinked while still held: filelock makes a waiter that opened this file retry
            with contextlib.suppress(FileNotFoundError):
                self.path.unlink()
            self._lock.release()

    def __enter__(self) -> RunLock:
        return self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()


def _json_dict(data: bytes) -> dict[str, Any]:
    """A JSON object's content, or {} for anything else (empty, partial, not JSON)."""
    try:
        value = json.loads(data)
    except ValueError:
        return {}
    return value if isinstance(value, dict) else {}


@contextlib.contextmanager
def locked(run_dir: str | Path) -> Iterator[RunLock]:
    """Hold :class:`RunLock` of ``run_dir`` for the duration of the block."""
    lock = RunLock(run_dir).acquire()
    try:
        yield lock
    finally:
        lock.release()


# ------------------------------------------------------------------ output file names
_SAFE_NAME = re.compile(r"[^A-Za-z0-9._-]+")


def safe_file_stem(stem: str, what: str = "--stem") -> str:
    """``stem`` if it is a plain file name (no directory part), else :class:`ConfigError`."""
    if (
        not isinstance(stem, str)
        or not stem
        or stem in (".", "..")
        or "/" in stem
        or "\\" in stem
        or os.sep in stem
        or "\0" in stem
        or stem.startswith(".")
    ):
        raise ConfigError(
            f"{what} must be a plain file name without a directory part (letters, digits, "
            f"'.', '_', '-'; not starting with '.'), got {stem!r}"
        )
    return stem


def file_label(name: str) -> str:
    """A name usable as one path component (unsafe characters become '_')."""
    label = _SAFE_NAME.sub("_", str(name)).strip("._") or "object"
    return label
