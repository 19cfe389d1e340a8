"""rolling_env: a sphere rolling, and possibly slipping, on an object known only as a point cloud.

The package has three layers with one-directional imports:

- :mod:`rolling_env.geometry`: point cloud -> curve skeleton -> Fourier-series surface
  (:func:`load_points`, :func:`fit_surface`, :class:`FittedSurface`);
- :mod:`rolling_env.kinematics`: rolling-contact kinematics over any such surface;
- :mod:`rolling_env.envs`: the Gymnasium environments, registered on import.

Heavy modules are imported on first use, so ``import rolling_env`` stays fast. Lengths are in
metres, angles in radians, time in seconds.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from rolling_env.envs.registration import register_envs
from rolling_env.errors import (
    GeometryError,
    KinematicsError,
    MissingDependencyError,
    RollingEnvError,
)

if TYPE_CHECKING:
    from rolling_env.geometry import FittedSurface, fit_surface, load_points

__version__ = "0.1.0"

_LAZY = {
    "load_points": "rolling_env.geometry",
    "fit_surface": "rolling_env.geometry",
    "FittedSurface": "rolling_env.geometry",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'rolling_env' has no attribute {name!r}")


register_envs()

__all__ = [
    "FittedSurface",
    "GeometryError",
    "KinematicsError",
    "MissingDependencyError",
    "RollingEnvError",
    "__version__",
    "fit_surface",
    "load_points",
    "register_envs",
]
