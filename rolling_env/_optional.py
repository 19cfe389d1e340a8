"""Lazy imports of optional dependencies, with errors that name the extra to install.

The core install (``pip install rolling-env``) holds the environments and the geometry
pipeline. Everything else is an extra of the ``rolling-env`` distribution, declared in
pyproject.toml; :data:`EXTRAS` mirrors that table for the modules the code imports, so a
missing module is reported as "install the ``[train]`` extra" rather than as a bare
``ModuleNotFoundError`` deep in a traceback.
"""

from __future__ import annotations

import importlib
from types import ModuleType

from rolling_env.errors import MissingDependencyError

#: extra of the rolling-env distribution -> modules it provides that the code imports.
#: tests/test_package.py checks this table against pyproject.toml's optional-dependencies.
EXTRAS: dict[str, tuple[str, ...]] = {
    "io": ("trimesh", "pypcd4"),
    "open3d": ("open3d",),
    "train": ("stable_baselines3", "torch", "tensorboard", "pydantic"),
    "render": ("matplotlib", "imageio", "moviepy"),
    "sweep": ("ray.tune",),
    "results": ("rliable",),
    "data": ("minari", "h5py"),
    "mesh": ("potpourri3d", "pygeodesic"),
}

#: core dependencies that are imported lazily (missing only in a broken install).
CORE_LAZY = ("robust_laplacian", "tqdm", "scipy", "numba", "yaml")

#: extra hints per module, appended to the message.
_NOTES = {
    "open3d": (
        "on Debian/Ubuntu open3d also needs the system library libusb-1.0-0 "
        "(apt-get install -y libusb-1.0-0)"
    ),
    "torch": (
        "from a clone, keep `-c constraints.txt` so pip takes the CPU torch wheel instead of "
        "a multi-GB CUDA build"
    ),
}


def extra_of(module: str) -> str | None:
    """The extra that provides ``module`` (or its top-level package), ``None`` if none does."""
    top = module.split(".", 1)[0]
    for extra, modules in EXTRAS.items():
        if module in modules or top in {m.split(".", 1)[0] for m in modules}:
            return extra
    return None


def install_hint(module: str) -> str:
    """The pip command(s) that provide ``module``, as shown in :class:`MissingDependencyError`."""
    extra = extra_of(module)
    distribution = module.split(".", 1)[0].replace("_", "-")
    if extra is not None:
        hint = (
            f'pip install "rolling-env[{extra}]" (from a clone: pip install -c constraints.txt '
            f'-e ".[{extra}]"; or just pip install {distribution})'
        )
    elif module.split(".", 1)[0] in CORE_LAZY:
        hint = (
            f"pip install {'pyyaml' if distribution == 'yaml' else distribution} "
            "(a core dependency of rolling-env: the install is incomplete; reinstall rolling-env)"
        )
    else:
        hint = f"pip install {distribution}"
    note = _NOTES.get(module.split(".", 1)[0])
    return f"{hint}; {note}" if note else hint


def require(module: str, purpose: str) -> ModuleType:
    """Import ``module`` or raise :class:`MissingDependencyError` naming the extra and the fix.

    :param module: importable module name, e.g. ``"open3d"``.
    :param purpose: what the caller needs it for, used in the message.
    :return: the imported module.
    :raises MissingDependencyError: the import fails (``ImportError``, or ``OSError`` as
        open3d raises when a system library is missing).
    """
    try:
        return importlib.import_module(module)
    except (ImportError, OSError) as exc:  # open3d raises OSError when libusb is missing
        extra = extra_of(module)
        provider = f" (the [{extra}] extra of rolling-env)" if extra else ""
        raise MissingDependencyError(
            f"{purpose} needs the package {module!r}{provider}, which cannot be imported "
            f"({exc}). Install it with: {install_hint(module)}"
        ) from exc


def available(module: str) -> bool:
    """Whether ``module`` can be imported here (:func:`require` would succeed).

    Used where a feature is offered only when its extra is installed, e.g. the render modes
    an env advertises in ``metadata["render_modes"]``.

    :param module: importable module name, e.g. ``"matplotlib"``.
    :return: True if the import succeeds.
    """
    try:
        require(module, "a check")
    except MissingDependencyError:
        return False
    return True


def require_extra(extra: str, purpose: str) -> dict[str, ModuleType]:
    """Import every module of ``extra`` (see :data:`EXTRAS`) or raise naming the extra.

    :param extra: an extra of the rolling-env distribution, e.g. ``"train"``.
    :param purpose: what the caller needs it for, used in the message.
    :return: module name -> imported module.
    :raises MissingDependencyError: a module of the extra cannot be imported.
    :raises KeyError: ``extra`` is not one of :data:`EXTRAS` (a programming error).
    """
    return {module: require(module, purpose) for module in EXTRAS[extra]}


def require_open3d(purpose: str) -> ModuleType:
    """Import open3d (the ``[open3d]`` extra: the interactive viewer, exact point-to-mesh
    distances, .fbx files) or raise :class:`MissingDependencyError` with the libusb hint."""
    return require("open3d", purpose)
