"""The closed surface of an object as an atlas of overlapping regular charts.

The paper's chart ``X(u, v) = C(v) + R(u, v) e(u, v)`` is a tube: it cannot describe an end
of the object (a tip, a pole, a lid), a junction or a compact body. Montana's contact
equations need only a regular chart around the current contact point, so the whole closed
surface is covered by several charts that overlap, as in any manifold atlas.

- :mod:`~rolling_env.atlas.chart`: the :class:`~rolling_env.atlas.chart.Chart` interface
  every chart kind implements (embedding with exact derivatives, trusted region, inverse).
- :mod:`~rolling_env.atlas.radial`: a radial chart ``X = c + r d`` over the directions ``d``
  around an axis (caps at the ends of a tube, faces of a compact body).
- :mod:`~rolling_env.atlas.tube`: :class:`~rolling_env.atlas.tube.TubeChart`, the paper's
  tube chart over an existing tube surface, trusted on a sub-interval of ``v`` or periodic
  in ``v`` for a closed skeleton loop.
- :mod:`~rolling_env.atlas.atlas`: :class:`~rolling_env.atlas.atlas.Atlas`, the charts of
  one surface with hysteresis switching and transition maps.
- :mod:`~rolling_env.atlas.analytic`: closed analytic atlases with exact geometry
  (ellipsoid, capsule, torus).

Rolling on an atlas is :mod:`rolling_env.kinematics.atlas_rolling`.

This package knows nothing of Gymnasium and nothing of the point-cloud fit: geometry builds
charts, kinematics rolls on them.
"""

from rolling_env.atlas.analytic import (
    CapsuleTube,
    ConstantRadius,
    EllipsoidTube,
    QuadricRadius,
    TorusTube,
    capsule_atlas,
    ellipsoid_atlas,
    torus_atlas,
)
from rolling_env.atlas.atlas import Atlas, ChartPoint
from rolling_env.atlas.chart import Chart, HasWrap
from rolling_env.atlas.radial import RadialChart, RadialFunction
from rolling_env.atlas.tube import TubeChart

__all__ = [
    "Atlas",
    "CapsuleTube",
    "Chart",
    "ChartPoint",
    "ConstantRadius",
    "EllipsoidTube",
    "HasWrap",
    "QuadricRadius",
    "RadialChart",
    "RadialFunction",
    "TorusTube",
    "TubeChart",
    "capsule_atlas",
    "ellipsoid_atlas",
    "torus_atlas",
]
