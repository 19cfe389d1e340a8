"""A fitted surface magnified by a factor: the object-scale domain randomisation.

Scaling an object by ``s`` (every point ``X -> s X``) keeps its chart ``(u, v)``: the
section radius, the skeleton length per radian of ``v`` and the skeleton curve all scale
by ``s``, the angles do not. So the scaled :class:`~rolling_env.surfaces.FourierSurface`
has the coefficients ``s c`` (the radius is linear in them), ``alpha -> s alpha`` and the
same v breaks; a :class:`~rolling_env.geometry.FittedSurface` also gets its skeleton curve
scaled (knots ``s t``, points ``s c(t)``, the same unit normals: a cubic spline through
scaled data is the scaled spline). Nothing is refitted.

Geodesic tables scale too: their ``rho = D^2 / Q - 1`` is a ratio of two squared lengths
(invariant) and their metric ``E, F, G`` is in m^2 (times ``s^2``), so every tabulated
distance is ``s`` times the original (:func:`scaled_geodesic_table`).
"""

from __future__ import annotations

import math

from rolling_env.errors import GeometryError
from rolling_env.geometry.curve import SkeletonCurve
from rolling_env.geometry.fitted_surface import FittedSurface
from rolling_env.geometry.geodesic import GeodesicTable
from rolling_env.surfaces import FourierSurface


def scale_surface(surface: FourierSurface, scale: float) -> FourierSurface:
    """``surface`` magnified by ``scale`` (a new surface; ``scale == 1`` returns it as is).

    :param surface: a :class:`FourierSurface` or :class:`FittedSurface` (other subclasses
        may change what the radius means and are refused).
    :param scale: the factor (finite, > 0).
    :raises GeometryError: a non-positive or non-finite scale, or another surface type.
    """
    s = float(scale)
    if not (math.isfinite(s) and s > 0.0):
        raise GeometryError(f"an object scale must be a finite number > 0, got {scale!r}")
    if s == 1.0:
        return surface
    if type(surface) is FourierSurface:
        return FourierSurface(
            surface.breaks, s * surface.coefficients, s * surface.alpha, surface.v_range
        )
    if type(surface) is FittedSurface:
        curve = surface.curve
        scaled_curve = SkeletonCurve(s * curve.t, s * curve.positions, curve.normals)
        scaled = FittedSurface(
            surface.breaks, s * surface.coefficients, s * surface.alpha, surface.v_range,
            scaled_curve, surface.report,
        )  # fmt: skip
        return scaled
    raise GeometryError(
        f"object scaling supports FourierSurface and FittedSurface, got {type(surface).__name__}"
    )


def scaled_geodesic_table(table: GeodesicTable, scale: float) -> GeodesicTable:
    """The geodesic table of the surface scaled by ``scale`` (see the module docstring):
    ``rho`` and ``params`` shared, the metric times ``scale**2``."""
    s = float(scale)
    return GeodesicTable(table.rho, table.metric * (s * s), table.params, dict(table.info))


def share_scaled_geodesic_table(
    original: FourierSurface, scaled: FourierSurface, scale: float
) -> None:
    """Give ``scaled`` (``original`` scaled by ``scale``) the scaled geodesic table of
    ``original`` (built or loaded once for it), so that
    :func:`~rolling_env.geometry.geodesic.surface_geodesic_table` of ``scaled`` returns it
    instead of building a table (about a second) per scale."""
    from rolling_env.geometry import geodesic

    table = geodesic.surface_geodesic_table(original)
    key = repr(sorted(geodesic._validate_options({}).items()))
    geodesic._MEMO[scaled] = (key, scaled_geodesic_table(table, scale))
