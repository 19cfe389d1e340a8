"""The curvature of the fitted atlas's caps against the exact built-in objects.

The atlas is rolled on, so its second derivatives matter, not only its distance to the
truth: a concave dent sharper than the sphere (principal curvature below ``-1 / R_s``) is a
singular place for it. Checked against the exact surfaces' curvature (finite differences of
their parametric form at the closest point: :func:`~.cap_quality.shape_principal_curvatures`),
on the shipped atlases, which tests/geometry/test_atlas_cache.py holds equal to fresh fits.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from rolling_env.geometry.atlas_cache import resolve_atlas
from rolling_env.geometry.cap_quality import closest_shape_parameters, shape_principal_curvatures
from rolling_env.geometry.objects import SHAPES
from rolling_env.kinematics.exact import contact_geometry

SPHERE_RADIUS = 0.01
"""Metres: the envs' default sphere; it follows a concave curvature down to ``-1 / R_s``."""


def _principal(chart, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    k = contact_geometry(chart, a, b).shape  # (k_xx, k_xy, k_yy), positive where convex
    return np.linalg.eigvalsh(np.stack([k[..., :2], k[..., 1:]], -2))


def _cap_curvatures(source: str, chart_name: str, tmp_path) -> tuple[np.ndarray, np.ndarray]:
    atlas = resolve_atlas(source, cache_dir=tmp_path)
    chart = atlas.charts[atlas.index(chart_name)]
    theta = np.radians(np.linspace(0.5, math.degrees(chart.max_angle), 40))[:, None]
    phi = np.linspace(0.0, 2.0 * math.pi, 36, endpoint=False)[None, :]
    a, b = (np.tan(theta) * np.cos(phi)).ravel(), (np.tan(theta) * np.sin(phi)).ravel()
    shape = SHAPES[source]
    s, t = closest_shape_parameters(shape, chart.embedding_derivatives(a, b).x)
    return _principal(chart, a, b), shape_principal_curvatures(shape, s, t)


def test_the_egg_caps_curvature_is_the_eggs(tmp_path) -> None:
    for name in ("cap-start", "cap-end"):
        fitted, true = _cap_curvatures("egg", name, tmp_path)
        # The egg's principal curvatures are 25-50 1/m; the caps follow them to 4-9 1/m
        # (benchmarks/results/atlas_fit.md). 15 1/m is a 1.5 mm change of a 10 mm sphere's
        # contact radius of curvature; the best held-out spline alone left 19-34 1/m.
        assert np.abs(fitted - true).max() < 15.0, name


@pytest.mark.parametrize(
    ("source", "name"),
    [
        ("egg", "cap-start"),
        ("egg", "cap-end"),
        ("banana", "cap-start"),
        ("banana", "cap-end"),
        ("carrot", "cap-start"),
        pytest.param(
            "carrot",
            "cap-end",
            marks=pytest.mark.xfail(
                strict=True,
                reason="the carrot's thin end: a 20 mm cone of 0.5-2 mm radius under 0.5 mm "
                "noise, seen by a radial chart whose rays graze it; dents of -700 1/m remain "
                "(benchmarks/results/atlas_fit.md)",
            ),
        ),
    ],
)
def test_no_cap_has_a_dent_the_sphere_cannot_follow(source: str, name: str, tmp_path) -> None:
    fitted, true = _cap_curvatures(source, name, tmp_path)
    assert true[:, 0].min() > -1.0 / SPHERE_RADIUS  # the truth has none
    assert fitted[:, 0].min() > -1.0 / SPHERE_RADIUS, f"{fitted[:, 0].min():.0f} 1/m"
