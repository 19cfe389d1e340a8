"""Object sets: a local folder of scanned meshes (YCB, Google Scanned Objects, your own) with a
fixed train/test split, so that one policy can be trained on some real objects and evaluated
on others it has never seen.

A set is a folder. Each object is either a mesh or point file directly in it (named by its
stem) or a sub-folder (named by the folder) holding the object's mesh in one of the layouts
of :data:`LAYOUTS` (checked in that order: the YCB download's ``google_16k``, ``poisson`` and
``tsdf`` meshes, Google Scanned Objects' ``meshes/model.obj``, the
pybullet-object-models ``textured_simple_reoriented.obj``), or else its only readable file.

The split is fixed per object name, not per folder listing, so adding objects to a set never
moves an existing one between train and test: an object is in the test split when the first
8 bytes of the SHA-256 of its name, read as a fraction of 2^64, are below ``test_fraction``
(default 0.25). A ``split.json`` in the folder (``{"train": [...], "test": [...]}``, listing
every object once) replaces that rule.

In an env, ``object="set:<folder>"`` (all objects), ``"set:<folder>@train"`` or
``"set:<folder>@test"`` names the set's objects, one per episode as for any list of
objects.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rolling_env.catalog import SPLITS, parse_set_name
from rolling_env.errors import ObjectSetError
from rolling_env.geometry.io import SUFFIXES

DEFAULT_TEST_FRACTION = 0.25

SPLIT_FILE = "split.json"

LAYOUTS = (
    "google_16k/textured.obj",
    "google_16k/nontextured.ply",
    "google_16k/nontextured.stl",
    "poisson/textured.obj",
    "poisson/nontextured.ply",
    "tsdf/textured.obj",
    "tsdf/nontextured.ply",
    "meshes/model.obj",
    "textured_simple_reoriented.obj",
)
"""Where an object's mesh lies inside its sub-folder, in the order they are tried."""


@dataclass(frozen=True)
class SetObject:
    """One object of an :class:`ObjectSet`.

    :ivar name: the object's name (its file stem or sub-folder name).
    :ivar path: the mesh or point file.
    :ivar split: ``"train"`` or ``"test"``.
    """

    name: str
    path: Path
    split: str


@dataclass(frozen=True)
class ObjectSet:
    """The objects of a set folder and their split (:func:`read_object_set`).

    :ivar folder: the set's folder.
    :ivar objects: every object, sorted by name.
    :ivar split_rule: ``"hash <test_fraction>"`` or ``"split.json"``.
    """

    folder: Path
    objects: tuple[SetObject, ...]
    split_rule: str

    def select(self, split: str = "all") -> tuple[SetObject, ...]:
        """The objects of ``split`` (``"train"``, ``"test"`` or ``"all"``), sorted by name.

        :raises ObjectSetError: an unknown split, or an empty selection.
        """
        _check_split(split)
        chosen = tuple(o for o in self.objects if split == "all" or o.split == split)
        if not chosen:
            raise ObjectSetError(
                f"the {split!r} split of the object set {str(self.folder)!r} is empty "
                f"({len(self.objects)} objects, split by {self.split_rule}); add objects or a "
                f"{SPLIT_FILE}"
            )
        return chosen

    def paths(self, split: str = "all") -> list[str]:
        """The files of ``split``'s objects, for ``object=`` (a list of objects)."""
        return [str(o.path) for o in self.select(split)]


def _check_split(split: Any) -> None:
    if split not in SPLITS:
        raise ObjectSetError(f"an object set's split must be one of {SPLITS}, got {split!r}")


def hash_split(name: str, test_fraction: float = DEFAULT_TEST_FRACTION) -> str:
    """``"test"`` if the SHA-256 of ``name`` puts it in the first ``test_fraction`` of
    names, else ``"train"`` (the same answer for a name in every set, folder order and
    machine)."""
    digest = hashlib.sha256(name.encode("utf-8")).digest()
    return "test" if int.from_bytes(digest[:8], "big") / 2.0**64 < test_fraction else "train"


def _readable(path: Path) -> bool:
    return path.is_file() and path.suffix.lower() in SUFFIXES


def _object_file(folder: Path) -> Path:
    """The mesh of an object sub-folder (see :data:`LAYOUTS`)."""
    for layout in LAYOUTS:
        if (folder / layout).is_file():
            return folder / layout
    candidates = sorted(p for p in folder.iterdir() if _readable(p))
    if len(candidates) == 1:
        return candidates[0]
    if not candidates:
        raise ObjectSetError(
            f"the object folder {str(folder)!r} holds no readable file (none of the layouts "
            f"{', '.join(LAYOUTS[:3])}, ... and no {', '.join(SUFFIXES)} file in it)"
        )
    raise ObjectSetError(
        f"the object folder {str(folder)!r} holds {len(candidates)} readable files "
        f"({', '.join(p.name for p in candidates)}) and none of the known layouts: keep one, "
        "or make each a folder of its own"
    )


def read_object_set(
    folder: str | os.PathLike[str], test_fraction: float = DEFAULT_TEST_FRACTION
) -> ObjectSet:
    """The objects of a set folder and their train/test split (see the module docstring).

    :param folder: the set's folder.
    :param test_fraction: share of names in the test split, in [0, 1] (unused with a
        ``split.json``).
    :raises ObjectSetError: no such folder, no objects, two objects of one name, an
        ambiguous object folder, a bad ``test_fraction`` or a ``split.json`` that does not
        list every object exactly once.
    """
    root = Path(os.fspath(folder)).expanduser()
    if not root.is_dir():
        raise ObjectSetError(f"an object set is a folder; {str(root)!r} is not one")
    if not (isinstance(test_fraction, (int, float)) and 0.0 <= float(test_fraction) <= 1.0):
        raise ObjectSetError(f"test_fraction must be a number in [0, 1], got {test_fraction!r}")
    found: dict[str, Path] = {}
    for entry in sorted(root.iterdir()):
        if entry.name.startswith(".") or entry.name == SPLIT_FILE:
            continue
        if entry.is_dir():
            name, path = entry.name, _object_file(entry)
        elif _readable(entry):
            name, path = entry.stem, entry
        else:
            continue
        if name in found:
            raise ObjectSetError(
                f"two objects named {name!r} in the set {str(root)!r}: {str(found[name])!r} "
                f"and {str(path)!r}"
            )
        found[name] = path
    if not found:
        raise ObjectSetError(
            f"the object set {str(root)!r} holds no objects (sub-folders with a mesh, or "
            f"{', '.join(SUFFIXES)} files)"
        )
    split_file = root / SPLIT_FILE
    if split_file.is_file():
        splits, rule = _read_split_file(split_file, set(found)), SPLIT_FILE
    else:
        splits = {name: hash_split(name, float(test_fraction)) for name in found}
        rule = f"hash {float(test_fraction):g}"
    objects = tuple(SetObject(name, found[name], splits[name]) for name in sorted(found))
    return ObjectSet(folder=root, objects=objects, split_rule=rule)


def _read_split_file(path: Path, names: set[str]) -> dict[str, str]:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise ObjectSetError(f"cannot read {str(path)!r} as JSON: {exc}") from None
    if not isinstance(data, dict) or set(data) - {"train", "test"}:
        raise ObjectSetError(
            f"{str(path)!r} must be an object with the keys 'train' and 'test' (lists of "
            f"object names), got {data!r:.200}"
        )
    splits: dict[str, str] = {}
    for split in ("train", "test"):
        listed = data.get(split, [])
        if not isinstance(listed, list) or not all(isinstance(n, str) for n in listed):
            raise ObjectSetError(f"{str(path)!r}: {split!r} must be a list of names")
        for name in listed:
            if name in splits:
                raise ObjectSetError(f"{str(path)!r} lists {name!r} twice")
            splits[name] = split
    unknown, missing = sorted(set(splits) - names), sorted(names - set(splits))
    if unknown or missing:
        raise ObjectSetError(
            f"{str(path)!r} must list every object of the set once: "
            + "; ".join(
                part
                for part in (
                    f"not in the set: {unknown}" if unknown else "",
                    f"not listed: {missing}" if missing else "",
                )
                if part
            )
        )
    return splits


def set_objects(source: str) -> list[tuple[str, str]]:
    """``(name, file)`` of every object an object-set name selects, sorted by name.

    :param source: ``"set:<folder>[@split]"``.
    :raises ObjectSetError: not a set name, or any error of :func:`read_object_set` /
        :meth:`ObjectSet.select`.
    """
    try:
        parsed = parse_set_name(source)
    except ValueError as exc:
        raise ObjectSetError(str(exc)) from None
    if parsed is None:
        raise ObjectSetError(f"not an object-set name ('set:<folder>[@split]'): {source!r}")
    folder, split = parsed
    return [(o.name, str(o.path)) for o in read_object_set(folder).select(split)]
