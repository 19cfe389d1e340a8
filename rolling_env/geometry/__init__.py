"""Point cloud -> curve skeleton -> Fourier-series surface (paper Sec. II, Eq. 1-5).

Public entry points:

- :func:`load_points` - an (N, 3) cloud in metres from a built-in object or a file;
- :func:`fit_surface` - the whole pipeline, returning a :class:`FittedSurface`;
- :func:`resolve_surface` - the same through the on-disk cache (name, file, array or
  surface in, surface out).

This package knows nothing of Gymnasium or of the rolling kinematics.
"""

from __future__ import annotations

from rolling_env.geometry.cache import default_cache_dir, resolve_surface
from rolling_env.geometry.fit import DEFAULT_OPTIONS, fit_surface
from rolling_env.geometry.fitted_surface import FittedSurface
from rolling_env.geometry.io import load_points
from rolling_env.geometry.objects import BUILTIN_NAMES, builtin_object
from rolling_env.geometry.report import FitReport

__all__ = [
    "BUILTIN_NAMES",
    "DEFAULT_OPTIONS",
    "FitReport",
    "FittedSurface",
    "builtin_object",
    "default_cache_dir",
    "fit_surface",
    "load_points",
    "resolve_surface",
]
