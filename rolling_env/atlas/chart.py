"""The interface of one chart of an atlas.

A chart is a smooth regular map ``X(a, b)`` from two coordinates to points of the object's
surface, with exact first and second derivatives (what the exact rolling model needs, the
same :class:`~rolling_env.surfaces.EmbeddingDerivatives` record as the tube surfaces) and
``X_a x X_b`` pointing out of the object. Each chart is trusted on a region of its domain
(:meth:`Chart.margin` > 0); neighbouring charts overlap, so a contact near one chart's edge
lies well inside another's, and :meth:`Chart.inverse` is the transition map into a chart
from a 3-D surface point.

Units: ``X`` and the margins in metres; the coordinates ``(a, b)`` are whatever the chart
kind states (radians for the tube, dimensionless for a radial chart).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rolling_env.surfaces import EmbeddingDerivatives

FloatArray = NDArray[np.float64]


@runtime_checkable
class Chart(Protocol):
    """One regular chart ``X(a, b)`` of an object's surface (see the module docstring)."""

    @property
    def name(self) -> str:
        """A short label of the chart, unique within its atlas (``"tube"``, ``"cap+"``)."""
        ...

    def embedding_derivatives(self, a: ArrayLike, b: ArrayLike) -> EmbeddingDerivatives:
        """``X, X_a, X_b, X_aa, X_ab, X_bb`` at broadcast ``a``, ``b``, each (..., 3)."""
        ...

    def margin(self, a: ArrayLike, b: ArrayLike) -> FloatArray:
        """How far ``(a, b)`` lies inside the chart's trusted region, (...), metres.

        Positive inside, zero on its edge, negative outside; approximately the distance on
        the surface to the edge, so that margins of different charts compare.
        """
        ...

    def inverse(self, points: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Coordinates ``(a, b)`` of surface points (..., 3) that lie in the chart's domain.

        For a point on the surface inside the trusted region, ``X(inverse(p)) = p`` to
        rounding; points off the surface map to a nearby chart point (each kind states how).
        """
        ...


@runtime_checkable
class HasWrap(Protocol):
    """A chart with periodic coordinates (a tube's ``u``, a loop's ``v``): ``wrap(a, b)``
    returns the canonical coordinates of the same points (checked explicitly with
    ``isinstance``; charts without it have no periodic coordinate)."""

    def wrap(self, a: ArrayLike, b: ArrayLike) -> tuple[FloatArray, FloatArray]: ...
