"""The analytic closed atlases: exact derivatives, closed-form geometry, inverses, coverage."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from rolling_env.atlas import (
    Atlas,
    RadialChart,
    TubeChart,
    capsule_atlas,
    ellipsoid_atlas,
    torus_atlas,
)
from rolling_env.errors import AtlasError, SurfaceError
from rolling_env.kinematics.exact import contact_geometry

ROTATION = Rotation.from_euler("xyz", [0.3, -0.5, 0.8]).as_matrix()
CENTRE = np.array([0.01, 0.02, -0.01])
AXES = np.array([0.03, 0.025, 0.05])  # a triaxial ellipsoid, long axis c on local z
CAPSULE = (0.02, 0.05)  # r, L
TORUS = (0.05, 0.015)  # R, r


def _atlases() -> dict[str, Atlas]:
    return {
        "ellipsoid": ellipsoid_atlas(AXES, CENTRE, ROTATION),
        "spheroid": ellipsoid_atlas((0.03, 0.03, 0.06), CENTRE, ROTATION),
        "capsule": capsule_atlas(*CAPSULE, centre=CENTRE, rotation=ROTATION),
        "torus": torus_atlas(*TORUS, centre=CENTRE, rotation=ROTATION),
        "torus2": torus_atlas(*TORUS, centre=CENTRE, rotation=ROTATION, split=True),
    }


ATLASES = _atlases()


def _principal(geometry) -> np.ndarray:
    """Sorted eigenvalues (k_1, k_2) of the shape operator [[k_xx, k_xy], [k_xy, k_yy]]."""
    k_xx, k_xy, k_yy = np.moveaxis(geometry.shape, -1, 0)
    matrix = np.stack([np.stack([k_xx, k_xy], -1), np.stack([k_xy, k_yy], -1)], -2)
    return np.linalg.eigvalsh(matrix)


def _local(points: np.ndarray) -> np.ndarray:
    return (points - CENTRE) @ ROTATION  # world -> local (ROTATION is local -> world)


def _chart_samples(chart, rng: np.random.Generator, n: int = 40) -> tuple[np.ndarray, ...]:
    """Coordinates inside a chart's domain (a tube's v away from its ends by 0.05 rad)."""
    if isinstance(chart, TubeChart):
        lo, hi = chart.domain
        return rng.uniform(-math.pi, math.pi, n), rng.uniform(lo + 0.05, hi - 0.05, n)
    return tuple(rng.uniform(-1.5, 1.5, (2, n)))


@pytest.mark.parametrize("name", list(ATLASES))
def test_derivatives_match_finite_differences(name: str) -> None:
    rng = np.random.default_rng(3)
    h = 1e-5  # central differences: error ~ h^2 |X'''| ~ 1e-12 m for sizes ~ 0.05 m
    for chart in ATLASES[name].charts:
        a, b = _chart_samples(chart, rng)
        if name == "capsule" and isinstance(chart, TubeChart):
            # the capsule's second derivatives jump at its rims (v = 0, L/r): stay off them
            top = CAPSULE[1] / CAPSULE[0]
            b = b[(np.abs(b) > 2 * h) & (np.abs(b - top) > 2 * h)]
            a = a[: b.size]
        jet = chart.embedding_derivatives(a, b)

        def d(field: str, da: float, db: float, chart=chart, a=a, b=b):
            plus = getattr(chart.embedding_derivatives(a + da, b + db), field)
            minus = getattr(chart.embedding_derivatives(a - da, b - db), field)
            return (plus - minus) / (2 * h)

        np.testing.assert_allclose(jet.x_u, d("x", h, 0), atol=1e-9)
        np.testing.assert_allclose(jet.x_v, d("x", 0, h), atol=1e-9)
        np.testing.assert_allclose(jet.x_uu, d("x_u", h, 0), atol=1e-8)
        np.testing.assert_allclose(jet.x_uv, d("x_u", 0, h), atol=1e-8)
        np.testing.assert_allclose(jet.x_vv, d("x_v", 0, h), atol=1e-8)


def _ellipsoid_closed_form(points: np.ndarray, axes: np.ndarray):
    """Outward normal, Gaussian and mean curvature of ``sum x_i^2/a_i^2 = 1`` (local)."""
    grad = points / axes**2
    h = np.linalg.norm(grad, axis=-1)
    abc2 = np.prod(axes**2)
    gauss = 1.0 / (abc2 * h**4)
    mean = (np.sum(axes**2) - np.sum(points**2, -1)) / (2.0 * abc2 * h**3)
    return grad / h[:, None], gauss, mean


@pytest.mark.parametrize("name", ["ellipsoid", "spheroid"])
def test_ellipsoid_closed_form_geometry(name: str) -> None:
    atlas = ATLASES[name]
    axes = AXES if name == "ellipsoid" else np.array([0.03, 0.03, 0.06])
    rng = np.random.default_rng(4)
    for chart in atlas.charts:
        a, b = _chart_samples(chart, rng)
        geometry = contact_geometry(chart, a, b)
        local = _local(geometry.point)
        # on the surface, normal outward, curvatures the closed forms (all to rounding)
        np.testing.assert_allclose(np.sum(local**2 / axes**2, -1), 1.0, atol=1e-12)
        normal, gauss, mean = _ellipsoid_closed_form(local, axes)
        np.testing.assert_allclose(geometry.frame[..., 2, :] @ ROTATION, normal, atol=1e-11)
        k1, k2 = np.moveaxis(_principal(geometry), -1, 0)
        np.testing.assert_allclose(k1 * k2, gauss, rtol=1e-9)
        np.testing.assert_allclose(0.5 * (k1 + k2), mean, rtol=1e-9)


def test_capsule_closed_form_geometry() -> None:
    r, length = CAPSULE
    rng = np.random.default_rng(5)
    for chart in ATLASES["capsule"].charts:
        a, b = _chart_samples(chart, rng)
        geometry = contact_geometry(chart, a, b)
        local = _local(geometry.point)
        axis_point = np.stack([0 * a, 0 * a, np.clip(local[:, 2], 0.0, length)], -1)
        offset = local - axis_point
        np.testing.assert_allclose(np.linalg.norm(offset, axis=-1), r, atol=1e-13)
        np.testing.assert_allclose(geometry.frame[..., 2, :] @ ROTATION, offset / r, atol=1e-11)
        k = _principal(geometry)
        on_cylinder = (local[:, 2] > 1e-9) & (local[:, 2] < length - 1e-9)
        # cylinder: (0, 1/r); hemispheres: (1/r, 1/r)
        np.testing.assert_allclose(k[:, 1], 1.0 / r, rtol=1e-10)
        np.testing.assert_allclose(k[:, 0], np.where(on_cylinder, 0.0, 1.0 / r), atol=1e-8)


@pytest.mark.parametrize("name", ["torus", "torus2"])
def test_torus_closed_form_geometry(name: str) -> None:
    big, r = TORUS
    rng = np.random.default_rng(6)
    for chart in ATLASES[name].charts:
        a, b = _chart_samples(chart, rng)
        geometry = contact_geometry(chart, a, b)
        local = _local(geometry.point)
        rho = np.hypot(local[:, 0], local[:, 1])
        np.testing.assert_allclose(np.hypot(rho - big, local[:, 2]), r, atol=1e-13)
        # principal curvatures 1/r (around the tube) and cos(u)/(R + r cos u) (along it),
        # u the angle from the outer equator: cos u = (rho - R) / r
        cos_u = (rho - big) / r
        expected = np.sort(np.stack([np.full_like(rho, 1 / r), cos_u / (big + r * cos_u)], -1))
        np.testing.assert_allclose(_principal(geometry), expected, atol=1e-9)


@pytest.mark.parametrize("name", list(ATLASES))
def test_inverse_round_trips(name: str) -> None:
    rng = np.random.default_rng(7)
    for chart in ATLASES[name].charts:
        a, b = _chart_samples(chart, rng)
        points = chart.embedding_derivatives(a, b).x
        a2, b2 = chart.inverse(points)
        # the same points (coordinates may differ by a period): exact to rounding
        np.testing.assert_allclose(chart.embedding_derivatives(a2, b2).x, points, atol=1e-14)
        if isinstance(chart, RadialChart):
            np.testing.assert_allclose(np.stack([a2, b2]), np.stack([a, b]), atol=1e-12)
        else:
            np.testing.assert_allclose(
                np.stack(chart.wrap(a2, b2)), np.stack(chart.wrap(a, b)), atol=1e-12
            )


def _surface_points(name: str, rng: np.random.Generator, n: int = 400) -> np.ndarray:
    """Points spread over the whole closed surface, from its implicit description."""
    if name in ("ellipsoid", "spheroid"):
        axes = AXES if name == "ellipsoid" else np.array([0.03, 0.03, 0.06])
        d = rng.normal(size=(n, 3))
        local = d / np.sqrt(np.sum(d**2 / axes**2, -1))[:, None]
    elif name == "capsule":
        r, length = CAPSULE
        d = rng.normal(size=(n, 3))
        d /= np.linalg.norm(d, axis=-1, keepdims=True)
        z = rng.uniform(-r, length + r, n)  # axis point, clipped: caps and cylinder
        k = np.stack([0 * z, 0 * z, np.clip(z, 0.0, length)], -1)
        d[(z > 0) & (z < length), 2] = 0.0
        d /= np.linalg.norm(d, axis=-1, keepdims=True)
        d[:, 2] = np.where(z <= 0, -np.abs(d[:, 2]), np.where(z >= length, np.abs(d[:, 2]), 0.0))
        local = k + r * d
    else:
        big, r = TORUS
        u, v = rng.uniform(-math.pi, math.pi, (2, n))
        rho = big + r * np.cos(u)
        local = np.stack([rho * np.cos(v), rho * np.sin(v), r * np.sin(u)], -1)
    return CENTRE + local @ ROTATION.T


@pytest.mark.parametrize("name", list(ATLASES))
def test_every_point_is_well_inside_a_regular_chart(name: str) -> None:
    atlas = ATLASES[name]
    rng = np.random.default_rng(8)
    for point in _surface_points(name, rng, 60):
        where = atlas.locate(point)  # raises OutsideAtlasError if no chart holds it
        assert where.margin > atlas.enter_margin
        np.testing.assert_allclose(atlas.point(where), point, atol=1e-13)
        # every chart that trusts the point is regular there: |X_a x X_b| bounded away
        # from 0 relative to |X_a| |X_b| (no degenerate direction) and to the size^2
        for k, chart in enumerate(atlas.charts):
            held = atlas.coordinates(k, point)
            if held.margin > 0:
                jet = chart.embedding_derivatives(held.a, held.b)
                area = np.linalg.norm(np.cross(jet.x_u, jet.x_v))
                assert area > 0.3 * np.linalg.norm(jet.x_u) * np.linalg.norm(jet.x_v)
                assert area > 1e-2 * 0.015**2


def test_bad_analytic_parameters_are_named() -> None:
    with pytest.raises(AtlasError, match="cap_angle"):
        ellipsoid_atlas(AXES, tube_end=1.2, cap_angle=0.5)
    with pytest.raises(AtlasError, match="overlap"):
        capsule_atlas(0.02, 0.05, tube_end=0.2, cap_angle=0.3)
    with pytest.raises(AtlasError, match="trusted_half"):
        torus_atlas(0.05, 0.01, split=True, trusted_half=1.0)
    with pytest.raises(SurfaceError, match="semi_axes"):
        ellipsoid_atlas((0.03, -0.02, 0.05))
    with pytest.raises(SurfaceError, match="tube_radius"):
        torus_atlas(0.05, 0.06)
    with pytest.raises(SurfaceError, match="rotation"):
        capsule_atlas(0.02, 0.05, rotation=np.diag([1.0, 1.0, -1.0]))
