"""Atlas switching: hysteresis, the transition map, coverage errors and bad atlases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rolling_env.atlas import Atlas, ChartPoint, capsule_atlas, ellipsoid_atlas
from rolling_env.errors import AtlasError, OutsideAtlasError

R = 0.02  # capsule radius (m)


def _meridian_point(atlas: Atlas, v: float) -> np.ndarray:
    """A point of the capsule on the meridian u = 0 at tube coordinate v."""
    return atlas.charts[0].embedding_derivatives(0.0, v).x


def test_hysteresis_stays_then_moves_to_the_best_chart() -> None:
    atlas = capsule_atlas(R, 0.05, enter_margin=0.1 * R, leave_margin=0.03 * R)
    tube = atlas.index("tube")
    # v = -0.9: tube margin r (1.0 - 0.9) = 0.1 r > leave -> stays in the tube
    here = atlas.coordinates(tube, _meridian_point(atlas, -0.9))
    assert atlas.locate(None, here).chart == tube
    np.testing.assert_allclose(atlas.locate(None, here).margin, 0.1 * R, rtol=1e-12)
    # v = -0.98: tube margin 0.02 r < leave -> moves to the lower cap, whose margin there is
    # r (1.2 - (pi/2 - 0.98)) = 0.61 r > enter
    p = _meridian_point(atlas, -0.98)
    moved = atlas.locate(p, atlas.coordinates(tube, p))
    assert atlas.charts[moved.chart].name == "cap-"
    np.testing.assert_allclose(moved.margin, R * (1.2 - (math.pi / 2 - 0.98)), rtol=1e-12)
    np.testing.assert_allclose(atlas.point(moved), p, atol=1e-15)
    # back in the tube's trusted region, the cap keeps the contact until its own edge
    p = _meridian_point(atlas, -0.5)
    cap_here = atlas.coordinates(moved.chart, p)
    assert atlas.locate(p, cap_here).chart == moved.chart
    # without a current chart: the best one (the tube has margin 0.5 r, the cap 0.13 r)
    assert atlas.locate(p).chart == tube


def test_a_point_no_chart_holds_is_a_named_error() -> None:
    full = ellipsoid_atlas((0.03, 0.03, 0.05))
    tube_only = Atlas(full.charts[:1], full.enter_margin, full.leave_margin)
    pole = np.array([0.0, 0.0, -0.05])
    assert full.charts[full.locate(pole).chart].name == "cap-"
    with pytest.raises(OutsideAtlasError, match="no chart holds the point"):
        tube_only.locate(pole)


def test_a_wrong_branch_of_an_inverse_does_not_hold_the_point() -> None:
    atlas = capsule_atlas(R, 0.05)
    # the lower cap's gnomonic inverse of a point on the upper hemisphere is behind its
    # centre (non-finite): margin -inf, not a chart point
    top = np.array([0.0, 0.0, 0.05 + R])
    assert atlas.coordinates(atlas.index("cap-"), top).margin == -math.inf
    assert atlas.coordinates(atlas.index("cap+"), top).margin > 0


def test_with_margins_and_index() -> None:
    atlas = capsule_atlas(R, 0.05)
    other = atlas.with_margins(0.2 * R, 0.0)
    assert other.charts == atlas.charts and other.enter_margin == 0.2 * R
    assert atlas.index("cap+") == 2
    with pytest.raises(AtlasError, match="no chart 'lid'"):
        atlas.index("lid")


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda c: Atlas([], 0.1, 0.0), "at least one chart"),
        (lambda c: Atlas([c[0], c[0]], 0.1, 0.0), "unique"),
        (lambda c: Atlas([c[0], "cap"], 0.1, 0.0), "not a Chart"),
        (lambda c: Atlas(c, 0.1, 0.1), "leave_margin < enter_margin"),
        (lambda c: Atlas(c, 0.1, -0.01), "leave_margin < enter_margin"),
        (lambda c: Atlas(c, 0.1, 0.0, tolerance=0.0), "tolerance"),
    ],
)
def test_bad_atlases_are_named(make, match) -> None:
    charts = capsule_atlas(R, 0.05).charts
    with pytest.raises(AtlasError, match=match):
        make(charts)


def test_chart_point_is_a_named_record() -> None:
    where = capsule_atlas(R, 0.05).locate(np.array([R, 0.0, 0.025]))
    assert isinstance(where, ChartPoint) and where._fields == ("chart", "a", "b", "margin")
