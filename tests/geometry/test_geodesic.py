"""Geodesic distances on the true surface X (rolling_env.geometry.geodesic).

The reference is independent of the implementation: exact polyhedral geodesics (MMP, the
``pygeodesic`` package) on a fine triangulation of X = ``surface.point``, and closed forms
on a cylinder, an elliptic prism (unrolled to the plane) and a sphere band (great circles).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from rolling_env.errors import GeodesicDomainError, GeometryError
from rolling_env.geometry import resolve_surface
from rolling_env.geometry.geodesic import (
    TABLE_NAME,
    GeodesicTable,
    build_geodesic_table,
    chart_mesh,
    geodesic_distance,
    geodesic_distance_kernel,
    surface_geodesic_table,
)
from rolling_env.surfaces import FourierSurface

REFERENCE_GRID = 96  # vertices round the section and along v of the reference mesh
V_MARGIN = 0.1  # the envs' default v_margin: starts and goals avoid the ends of v_range


@pytest.fixture(scope="module", params=["carrot", "banana", "egg"])
def builtin(request):
    surface = resolve_surface(request.param)
    return request.param, surface, build_geodesic_table(surface)


def env_like_vertices(surface, v_grid, rng, n: int):
    """Grid vertex (row, column) pairs drawn like the envs' starts and goals.

    As ``rolling_env.envs.core.sample_configurations``: u uniform, v uniform on the v-range
    less ``V_MARGIN`` at each end; snapped to the reference grid's vertices.
    """
    v_min, v_max = surface.v_range
    margin = V_MARGIN * (v_max - v_min)
    v = rng.uniform(v_min + margin, v_max - margin, n)
    rows = np.abs(v_grid[None, :] - v[:, None]).argmin(axis=1)
    return rows, rng.integers(0, REFERENCE_GRID, n)


def test_matches_exact_polyhedral_geodesics(builtin):
    """Within 2 % of MMP on a 96 x 96 triangulation: env-sampled long pairs, short pairs."""
    geodesic = pytest.importorskip("pygeodesic.geodesic")
    name, surface, table = builtin
    points, faces, u_grid, v_grid = chart_mesh(surface, REFERENCE_GRID, REFERENCE_GRID)
    solver = geodesic.PyGeodesicAlgorithmExact(points, faces)
    rng = np.random.default_rng(11)
    n = REFERENCE_GRID
    long_errors, short_errors, short_lengths = [], [], []
    for k, (row, col) in enumerate(zip(*env_like_vertices(surface, v_grid, rng, 5), strict=True)):
        source = np.array([row * n + col])
        if k == 0:  # all vertices from this source (the expensive call), env-like targets
            reference, _ = solver.geodesicDistances(source, None)
            rows, cols = env_like_vertices(surface, v_grid, rng, 1000)
        else:  # short pairs: vertices within a few mm (the goal tolerance is 10 mm)
            rows = np.clip(row + rng.integers(-8, 9, 200), 0, n - 1)
            cols = (col + rng.integers(-8, 9, 200)) % n
            # explicit targets: the solver stops once they are reached
            reference, _ = solver.geodesicDistances(source, rows * n + cols)
        if reference.size == n * n:
            reference = reference.reshape(n, n)[rows, cols]
        ours = geodesic_distance(table, u_grid[col], v_grid[row], u_grid[cols], v_grid[rows])
        keep = (reference > 0) & (reference < 1e10)
        error = ours[keep] / reference[keep] - 1.0
        if k == 0:
            long_errors.append(error)
        else:
            short_errors.append(error)
            short_lengths.append(reference[keep])
    long_errors = np.concatenate(long_errors)
    short_errors = np.concatenate(short_errors)
    lengths = np.concatenate(short_lengths)
    assert lengths.min() < 0.002 and np.median(lengths) < 0.01  # really short pairs
    assert np.max(np.abs(long_errors)) < 0.02, (name, long_errors.min(), long_errors.max())
    assert np.max(np.abs(short_errors)) < 0.02, (name, short_errors.min(), short_errors.max())
    assert np.median(np.abs(long_errors)) < 0.005


def test_cylinder_is_the_unrolled_straight_line():
    """On a cylinder of radius r: d = hypot(r |du|, alpha dv), |du| <= pi wrapped."""
    radius = 0.02
    surface = FourierSurface.cylinder(radius, length=0.1)
    table = build_geodesic_table(surface)
    rng = np.random.default_rng(0)
    u1, u2 = rng.uniform(-4.0, 4.0, (2, 3000))
    v1, v2 = rng.uniform(*surface.v_range, (2, 3000))
    du = np.abs(np.angle(np.exp(1j * (u2 - u1))))
    exact = np.hypot(radius * du, surface.alpha * (v2 - v1))
    error = geodesic_distance(table, u1, v1, u2, v2) / exact - 1.0
    assert np.max(np.abs(error)) < 0.01
    assert np.median(np.abs(error)) < 0.002
    # exactly half a turn apart (the wrap of du may land a hair beyond pi): both ways tie
    k = np.arange(160)
    u = 2.0 * np.pi * k / 160
    for other in (2.0 * np.pi * ((k + 80) % 160) / 160, u + np.pi, u - 3.0 * np.pi):
        half = geodesic_distance(table, u, 1.2, other, 1.9)
        exact = math.hypot(radius * np.pi, surface.alpha * 0.7)
        np.testing.assert_allclose(half, exact, rtol=0.01)
    # very short separations: the local metric of X
    short = geodesic_distance(table, 1.0, 1.5, 1.0 + 1e-4, 1.5 + 2e-4)
    assert short == pytest.approx(math.hypot(radius * 1e-4, surface.alpha * 2e-4), rel=1e-3)


def test_elliptic_prism_unrolls_to_the_plane():
    """A prism of elliptic-ish section unrolls isometrically to (arc length C(u), alpha v)."""
    surface = FourierSurface.extrusion(0.02, a=(0.0, 0.0), b=(0.0, 0.004), length=0.12)
    table = build_geodesic_table(surface)
    u = np.linspace(0.0, 2.0 * np.pi, 20001)
    r, r_u, _ = surface.radius_derivatives(u, 0.0 * u)
    speed = np.sqrt(r * r + r_u * r_u)
    arc = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.diff(u))])
    perimeter = arc[-1]
    rng = np.random.default_rng(1)
    u1, u2 = rng.uniform(0.0, 2.0 * np.pi, (2, 2000))
    v1, v2 = rng.uniform(*surface.v_range, (2, 2000))
    d_arc = np.abs(np.interp(u2, u, arc) - np.interp(u1, u, arc))
    exact = np.hypot(np.minimum(d_arc, perimeter - d_arc), surface.alpha * (v2 - v1))
    error = geodesic_distance(table, u1, v1, u2, v2) / exact - 1.0
    assert np.max(np.abs(error)) < 0.015
    assert np.median(np.abs(error)) < 0.003


def sphere_band(radius: float = 0.02, v_cut: float = 0.5) -> FourierSurface:
    """A sphere of ``radius`` about the skeleton's midpoint, v in [v_cut, pi - v_cut]."""
    alpha = 2.0 * radius / np.pi  # z = alpha v - radius runs over [-radius, radius]
    breaks = np.linspace(0.2, np.pi - 0.2, 121)
    spline = CubicSpline(breaks, np.sqrt(radius**2 - (alpha * breaks - radius) ** 2))
    return FourierSurface(breaks, spline.c[:, :, None], alpha, (v_cut, np.pi - v_cut))


def test_sphere_band_great_circles():
    """On a sphere band (curved, not developable): great-circle arcs inside the band."""
    radius = 0.02
    surface = sphere_band(radius)
    table = build_geodesic_table(surface)
    rng = np.random.default_rng(2)
    u1, u2 = rng.uniform(-np.pi, np.pi, (2, 3000))
    v1, v2 = rng.uniform(*surface.v_range, (2, 3000))
    p, q = surface.point(u1, v1), surface.point(u2, v2)
    centre = np.array([0.0, 0.0, radius])
    a, b = (p - centre) / radius, (q - centre) / radius
    angle = np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, axis=-1))
    # keep pairs whose great circle stays inside the band (max |z| along the arc)
    s = np.linspace(0.0, 1.0, 64)[:, None]
    with np.errstate(invalid="ignore", divide="ignore"):
        arc = (np.sin((1 - s) * angle) * a[..., 2] + np.sin(s * angle) * b[..., 2]) / np.sin(angle)
    z_limit = 0.999 * (surface.alpha * surface.v_range[1] - radius) / radius  # band edge
    inside = (np.nanmax(np.abs(arc), axis=0) < z_limit) & (angle > 1e-3)
    assert inside.sum() > 1000
    error = geodesic_distance(table, u1, v1, u2, v2)[inside] / (radius * angle[inside]) - 1.0
    assert np.max(np.abs(error)) < 0.015
    assert np.median(np.abs(error)) < 0.004


def test_metric_properties(builtin):
    """d(a, a) = 0, symmetry, triangle inequality on random triples, finite everywhere."""
    _, surface, table = builtin
    rng = np.random.default_rng(3)
    v_min, v_max = surface.v_range
    n = 4000
    u = rng.uniform(-10.0, 10.0, (3, n))
    v = rng.uniform(v_min, v_max, (3, n))
    v[:, :50] = v_min  # the ends of the range are valid
    v[:, 50:100] = v_max
    assert np.all(geodesic_distance(table, u[0], v[0], u[0], v[0]) == 0.0)
    assert np.all(geodesic_distance(table, u[0], v[0], u[0] + 2.0 * np.pi, v[0]) < 1e-9)
    ab = geodesic_distance(table, u[0], v[0], u[1], v[1])
    ba = geodesic_distance(table, u[1], v[1], u[0], v[0])
    bc = geodesic_distance(table, u[1], v[1], u[2], v[2])
    ac = geodesic_distance(table, u[0], v[0], u[2], v[2])
    assert np.all(np.isfinite(ab)) and np.all(ab > 0.0)
    np.testing.assert_allclose(ab, ba, rtol=1e-6, atol=1e-12)
    # The table is an approximation within 2 %: allow that much slack, no more (measured:
    # up to 1.6 % on the carrot, with the v-range ends included).
    slack = ac - (ab + bc)
    assert np.max(slack / (ab + bc)) < 0.02


def test_out_of_range_and_non_finite_inputs_raise_named_errors(builtin):
    _, surface, table = builtin
    v_min, v_max = surface.v_range
    with pytest.raises(GeodesicDomainError, match=r"v2 = [0-9.]+ is outside .*\[0\.[0-9]+, "):
        geodesic_distance(table, 0.0, v_min, 0.0, v_max + 0.1)
    with pytest.raises(GeodesicDomainError, match="u1 must be finite, got nan at index 1"):
        geodesic_distance(table, [0.0, np.nan], v_min, 0.0, v_min)
    with pytest.raises(GeodesicDomainError, match="v1 must be finite, got inf"):
        geodesic_distance(table, 0.0, np.inf, 0.0, v_min)
    # The compiled kernel (callers validate first) clamps v and wraps u, and reads no
    # table entry out of bounds, whatever it is given: finite, never NaN.
    bad = (-9.0, 9.0, np.nan, np.inf, -np.inf, 1e300, -1e300)
    for u1, v1, u2, v2 in [(0.0, -9.0, 1.0, 9.0), *((x, 1.0, 0.5, x) for x in bad)]:
        d = geodesic_distance_kernel(table.rho, table.metric, table.params, u1, v1, u2, v2)
        assert math.isfinite(d) and d >= 0.0


def test_kernel_inside_another_numba_kernel_matches_numpy(builtin):
    numba = pytest.importorskip("numba")
    _, surface, table = builtin

    @numba.njit(cache=False)
    def total_distance(rho, metric, params, states, goal_u, goal_v):
        acc = 0.0
        for n in range(states.shape[0]):
            acc += geodesic_distance_kernel(
                rho, metric, params, states[n, 0], states[n, 1], goal_u, goal_v
            )
        return acc

    rng = np.random.default_rng(4)
    states = np.stack([rng.uniform(-np.pi, np.pi, 64), rng.uniform(*surface.v_range, 64)], 1)
    goal = (0.3, 0.5 * sum(surface.v_range))
    expected = geodesic_distance(table, states[:, 0], states[:, 1], *goal).sum()
    got = total_distance(table.rho, table.metric, table.params, states, *goal)
    assert got == pytest.approx(expected, rel=1e-12)


def test_broadcasting_and_shapes(builtin):
    _, surface, table = builtin
    v = np.linspace(*surface.v_range, 5)
    out = geodesic_distance(table, 0.0, v[:, None], np.linspace(0, 3, 4)[None, :], v[0])
    assert out.shape == (5, 4)
    scalar = geodesic_distance(table, 0.0, v[1], 1.0, v[2])
    assert scalar.shape == ()
    assert float(scalar) == geodesic_distance(table, [0.0], [v[1]], [1.0], [v[2]])[0]


def test_bad_options_are_named():
    surface = FourierSurface.cylinder(0.02, length=0.1)
    with pytest.raises(GeometryError, match=r"unknown geodesic table option\(s\) \['n_w'\]"):
        build_geodesic_table(surface, n_w=3)
    with pytest.raises(GeometryError, match="n_u must be a multiple of 4, got 10"):
        build_geodesic_table(surface, n_u=10)
    with pytest.raises(GeometryError, match="edge_radius must be in"):
        build_geodesic_table(surface, edge_radius=0.5)


def test_table_is_cached_with_the_fitted_surface(tmp_path, monkeypatch):
    """Built once, saved into the surface's file, loaded back without rebuilding."""
    from rolling_env.geometry import FittedSurface
    from rolling_env.geometry import geodesic as module

    surface = resolve_surface("egg")
    path = surface.save(tmp_path / "egg.npz")
    loaded = FittedSurface.load(path)
    small = {"n_u": 16, "n_v": 6, "graph_nodes": 300}  # a cheap table: this tests the caching
    # the shared fit cache may already carry the default-options table (the v1 envs build
    # it), never this one
    stored = loaded.attached_arrays(TABLE_NAME)
    assert stored is None or "('graph_nodes', 300)" not in str(stored["options"])
    table = surface_geodesic_table(loaded, **small)  # builds and writes back to loaded.path
    assert loaded.attached_arrays(TABLE_NAME) is not None

    def no_build(*args, **kwargs):
        raise AssertionError("the cached table should have been used")

    monkeypatch.setattr(module, "build_geodesic_table", no_build)
    again = surface_geodesic_table(FittedSurface.load(path), **small)
    assert isinstance(again, GeodesicTable)
    np.testing.assert_array_equal(again.rho, table.rho)
    np.testing.assert_array_equal(again.params, table.params)
    # other options are a different table: rebuilt (here: refused by the patched builder)
    with pytest.raises(AssertionError, match="cached table"):
        surface_geodesic_table(FittedSurface.load(path), **{**small, "n_v": 8})
    # a plain FourierSurface keeps its table in memory
    monkeypatch.undo()
    cylinder = FourierSurface.cylinder(0.02, length=0.1)
    assert surface_geodesic_table(cylinder, **small) is surface_geodesic_table(cylinder, **small)


@pytest.mark.parametrize("name", ["carrot", "banana", "egg", "prism"])
def test_chart_tangents_match_finite_differences_of_the_point(name):
    """X_u, X_v of the metric (analytic chain rule) against central differences of X."""
    from rolling_env.geometry.geodesic import _chart_tangents

    if name == "prism":
        surface = FourierSurface.extrusion(0.02, a=(0.001, 0.0), b=(0.0, 0.004), length=0.12)
    else:
        surface = resolve_surface(name)
    rng = np.random.default_rng(5)
    v_min, v_max = surface.v_range
    u = rng.uniform(-np.pi, np.pi, 300)
    v = rng.uniform(v_min + 0.01, v_max - 0.01, 300)
    x_u, x_v = _chart_tangents(surface, u, v)
    h = 1e-5
    fd_u = (surface.point(u + h, v) - surface.point(u - h, v)) / (2 * h)
    fd_v = (surface.point(u, v + h) - surface.point(u, v - h)) / (2 * h)
    scale = np.linalg.norm(fd_u, axis=-1).max()
    assert np.max(np.linalg.norm(x_u - fd_u, axis=-1)) < 1e-6 * scale
    scale = np.linalg.norm(fd_v, axis=-1).max()
    assert np.max(np.linalg.norm(x_v - fd_v, axis=-1)) < 1e-6 * scale
