"""An atlas: overlapping charts of one closed surface, and switching between them.

A contact lives in one chart at a time (:class:`ChartPoint`: the chart's index and the
contact's coordinates in it). :meth:`Atlas.locate` decides, with hysteresis, whether it
moves to another chart:

- stay in the current chart while the contact's margin there exceeds ``leave_margin``;
- otherwise move to the chart where the point has the largest margin, which must exceed
  ``enter_margin`` (> ``leave_margin``), else :class:`~rolling_env.errors.OutsideAtlasError`.

So a path along an overlap does not chatter: after a switch the contact is at least
``enter_margin`` inside its new chart and leaves it only ``enter_margin - leave_margin``
later. The transition map into a chart is that chart's inverse of the 3-D point, accepted
only where it reproduces the point to ``tolerance`` (so a chart whose inverse lands
elsewhere, e.g. the far side of the object, does not hold the point).

Margins are metres on the surface (see :meth:`~rolling_env.atlas.chart.Chart.margin`); the
overlap of two neighbouring charts must be wider than ``enter_margin + leave_margin``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rolling_env.atlas.chart import Chart, HasWrap
from rolling_env.errors import AtlasError, OutsideAtlasError

FloatArray = NDArray[np.float64]

TRANSITION_TOLERANCE = 1e-9
"""Default largest ``|X_target(inverse(p)) - p|`` (metres) of an accepted transition: exact
charts reproduce a point to ~1e-15 m, so this only rejects a wrong branch of an inverse."""


class ChartPoint(NamedTuple):
    """Where a surface point lies in an atlas.

    :ivar chart: index of the chart in :attr:`Atlas.charts`.
    :ivar a: first chart coordinate (the chart kind's unit).
    :ivar b: second chart coordinate.
    :ivar margin: the point's margin in that chart (metres, > 0 inside its trusted region).
    """

    chart: int
    a: float
    b: float
    margin: float


class Atlas:
    """Charts of one closed surface with hysteresis switching (see the module docstring).

    :param charts: the charts (:class:`~rolling_env.atlas.chart.Chart`), names unique.
    :param enter_margin: a switch goes only to a chart where the point's margin exceeds
        this (metres, > ``leave_margin``).
    :param leave_margin: a contact stays in its chart while its margin exceeds this
        (metres, >= 0).
    :param tolerance: largest distance (metres) between a point and its image under a
        transition for the transition to count (:data:`TRANSITION_TOLERANCE`).
    :raises AtlasError: no charts, a non-chart, duplicate names or bad margins.
    """

    def __init__(
        self,
        charts: Sequence[Chart],
        enter_margin: float,
        leave_margin: float,
        tolerance: float = TRANSITION_TOLERANCE,
    ) -> None:
        charts = tuple(charts)
        if not charts:
            raise AtlasError("an atlas needs at least one chart, got none")
        for chart in charts:
            if not isinstance(chart, Chart):
                raise AtlasError(
                    f"not a Chart (name, embedding_derivatives, margin, inverse): {chart!r}"
                )
        names = [chart.name for chart in charts]
        if len(set(names)) != len(names):
            raise AtlasError(f"chart names must be unique within an atlas, got {names!r}")
        enter, leave, tol = float(enter_margin), float(leave_margin), float(tolerance)
        if not (math.isfinite(enter) and math.isfinite(leave) and 0.0 <= leave < enter):
            raise AtlasError(
                "margins must satisfy 0 <= leave_margin < enter_margin (metres), got "
                f"enter_margin={enter_margin!r}, leave_margin={leave_margin!r}"
            )
        if not (math.isfinite(tol) and tol > 0.0):
            raise AtlasError(f"tolerance must be a positive length in metres, got {tolerance!r}")
        self.charts: tuple[Chart, ...] = charts
        self.enter_margin, self.leave_margin, self.tolerance = enter, leave, tol

    def with_margins(self, enter_margin: float, leave_margin: float) -> Atlas:
        """The same charts with other hysteresis margins (metres)."""
        return Atlas(self.charts, enter_margin, leave_margin, self.tolerance)

    def index(self, name: str) -> int:
        """Index of the chart called ``name``.

        :raises AtlasError: no such chart (the message lists the names).
        """
        for i, chart in enumerate(self.charts):
            if chart.name == name:
                return i
        raise AtlasError(f"no chart {name!r} in the atlas; charts: {[c.name for c in self.charts]}")

    def point(self, where: ChartPoint) -> FloatArray:
        """The 3-D point (3,) of chart coordinates (metres)."""
        return self.charts[where.chart].embedding_derivatives(where.a, where.b).x

    def coordinates(self, chart: int, point: ArrayLike) -> ChartPoint:
        """The transition map into chart ``chart``: its coordinates of the surface point
        (3,), canonical (wrapped) where the chart is periodic.

        The margin is ``-inf`` where the chart's inverse does not reproduce the point to
        :attr:`tolerance` (the point is not in that chart's domain).
        """
        p = np.asarray(point, dtype=float)
        target = self.charts[chart]
        a, b = target.inverse(p)
        if isinstance(target, HasWrap):
            a, b = target.wrap(a, b)
        a_f, b_f = float(a), float(b)
        if not (math.isfinite(a_f) and math.isfinite(b_f)):
            return ChartPoint(chart, a_f, b_f, -math.inf)
        miss = float(np.linalg.norm(target.embedding_derivatives(a_f, b_f).x - p))
        margin = float(target.margin(a_f, b_f)) if miss <= self.tolerance else -math.inf
        return ChartPoint(chart, a_f, b_f, margin)

    def best(self, point: ArrayLike, exclude: int | None = None) -> ChartPoint:
        """The chart where ``point`` (3,) has the largest margin (``exclude`` left out)."""
        candidates = [self.coordinates(i, point) for i in range(len(self.charts)) if i != exclude]
        if not candidates:
            return ChartPoint(-1, math.nan, math.nan, -math.inf)
        return max(candidates, key=lambda c: c.margin)

    def locate(self, point: ArrayLike | None, current: ChartPoint | None = None) -> ChartPoint:
        """The chart a contact at ``point`` (3,) is in, with hysteresis.

        :param point: the contact (metres); with ``current`` it must be ``point(current)``
            or None (then computed from ``current`` only if the contact leaves).
        :param current: the contact's chart coordinates now, or None to place a new contact
            (then the best chart, whose margin must exceed ``enter_margin``); its margin is
            used as given unless it is NaN (then evaluated).
        :return: ``current`` (margin refreshed) while its margin exceeds ``leave_margin``,
            else the best other chart.
        :raises OutsideAtlasError: no chart holds the point with a margin above
            ``enter_margin``.
        """
        if current is not None:
            here = self.charts[current.chart]
            a, b = current.a, current.b
            if isinstance(here, HasWrap):
                a, b = (float(c) for c in here.wrap(a, b))
            margin = current.margin if not math.isnan(current.margin) else here.margin(a, b)
            stay = ChartPoint(current.chart, a, b, float(margin))
            if stay.margin > self.leave_margin:
                return stay
            if point is None:
                point = self.point(stay)
        if point is None:
            raise AtlasError("locate needs a point or the current chart coordinates")
        best = self.best(point, exclude=None if current is None else current.chart)
        if best.margin > self.enter_margin:
            return best
        raise OutsideAtlasError(
            f"no chart holds the point {np.asarray(point).tolist()} with a margin above "
            f"enter_margin={self.enter_margin} m (best: "
            f"{self.charts[best.chart].name if best.chart >= 0 else None!r}, "
            f"margin {best.margin} m); the charts do not overlap enough there"
        )
