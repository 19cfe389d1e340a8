"""Closest-point projection onto a fitted radial (compact) atlas, for the 3-D reference.

:func:`tests.kinematics.reference_closed.simulate` needs only ``shape.project(c)``: the
closest surface point to the sphere centre ``c``. Here the surface is a fitted compact
atlas (``X = c0 + r(d) d`` on six charts), and the projection minimises ``|X(a, b) - c|^2``
by Newton's method in the chart whose axis is nearest the direction of ``c`` (started at
the previous call's foot when it was in the same chart, else at the surface point on the
ray from the atlas's centre through ``c``). It uses the charts' embedding and its
derivatives (the surface itself) and nothing of the rolling model (no contact frame, no
shape operator, no Montana equations).

:class:`ExactProjection` wraps an exact shape's closed-form ``closest`` (the rounded box
of :mod:`rolling_env.geometry.compact_shapes`).
"""

from __future__ import annotations

import numpy as np


class AtlasProjection:
    """``project(c)``: the closest point of a radial atlas's surface to ``c`` (3,)."""

    def __init__(self, atlas, centre: np.ndarray) -> None:
        self.atlas = atlas
        self.centre = np.asarray(centre, dtype=float)
        self.axes = np.array([chart.frame[2] for chart in atlas.charts])
        self.last: tuple[int, float, float] | None = None

    def project(self, c: np.ndarray) -> np.ndarray:
        k = int(np.argmax(self.axes @ (c - self.centre)))
        chart = self.atlas.charts[k]
        if self.last is not None and self.last[0] == k:  # warm start: the previous foot
            a, b = self.last[1], self.last[2]
        else:
            a, b = (float(x) for x in chart.inverse(c))
        for _ in range(60):
            jet = chart.embedding_derivatives(a, b)
            diff = jet.x - c
            gradient = np.array([diff @ jet.x_u, diff @ jet.x_v])
            hessian = np.array(
                [
                    [jet.x_u @ jet.x_u + diff @ jet.x_uu, jet.x_u @ jet.x_v + diff @ jet.x_uv],
                    [jet.x_u @ jet.x_v + diff @ jet.x_uv, jet.x_v @ jet.x_v + diff @ jet.x_vv],
                ]
            )
            step = np.linalg.solve(hessian, gradient)
            size = float(np.abs(step).max())
            if size > 0.02:  # damped far from the foot (a warm start across an edge)
                step *= 0.02 / size
            a, b = a - step[0], b - step[1]
            if size < 1e-13:  # quadratic convergence: the next step ~1e-26
                break
        else:
            raise RuntimeError(f"the projection of {c} did not converge")
        self.last = (k, a, b)
        return chart.embedding_derivatives(a, b).x


class ExactProjection:
    """``project(c)`` of a shape with a closed-form ``closest(points) -> (point, normal)``."""

    def __init__(self, shape) -> None:
        self.shape = shape

    def project(self, c: np.ndarray) -> np.ndarray:
        return self.shape.closest(np.asarray(c, dtype=float)[None])[0][0]
