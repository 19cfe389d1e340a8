"""Lazy imports of heavy or optional dependencies, with errors that say what to install."""

from __future__ import annotations

import importlib
from types import ModuleType

from rolling_env.errors import MissingDependencyError

_HINTS = {
    "open3d": (
        "pip install open3d; on Debian/Ubuntu open3d also needs the system library "
        "libusb-1.0-0 (apt-get install -y libusb-1.0-0)"
    ),
    "robust_laplacian": "pip install robust-laplacian",
    "matplotlib": "pip install matplotlib",
    "torch": "pip install -c constraints.txt torch (the constraint keeps the CPU wheel)",
}


def require(module: str, purpose: str) -> ModuleType:
    """Import ``module`` or raise :class:`MissingDependencyError` naming the fix.

    :param module: importable module name, e.g. ``"open3d"``.
    :param purpose: what the caller needs it for, used in the message.
    :return: the imported module.
    """
    try:
        return importlib.import_module(module)
    except (ImportError, OSError) as exc:  # open3d raises OSError when libusb is missing
        hint = _HINTS.get(module, f"pip install {module}")
        raise MissingDependencyError(
            f"{purpose} needs the package {module!r}, which cannot be imported ({exc}). "
            f"Install it with: {hint}"
        ) from exc


def require_open3d(purpose: str) -> ModuleType:
    """Import open3d or raise :class:`MissingDependencyError` with the libusb hint."""
    return require("open3d", purpose)
