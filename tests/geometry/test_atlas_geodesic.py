"""Whole-surface distances and the log map (rolling_env/geometry/atlas_geodesic.py) against
exact geodesics: the sphere's great circles, the unrolled cylinder of a capsule, exact
polyhedral geodesics (MMP) on the same mesh, and chart switches."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rolling_env.atlas import capsule_atlas, ellipsoid_atlas
from rolling_env.errors import GeodesicDomainError, MeshError
from rolling_env.geometry.atlas_geodesic import (
    atlas_distance,
    atlas_log_map,
    build_atlas_geodesics,
)
from rolling_env.geometry.atlas_mesh import atlas_mesh
from rolling_env.kinematics.exact import contact_geometry

MM = 1e-3
RADIUS = 5 * MM
LENGTH = 10 * MM
SPACING = 0.3 * MM


def _wrap(angle):
    return (angle + math.pi) % (2 * math.pi) - math.pi


@pytest.fixture(scope="module")
def sphere():
    atlas = ellipsoid_atlas((RADIUS,) * 3)
    return atlas, build_atlas_geodesics(atlas, atlas_mesh(atlas, SPACING), 48)


@pytest.fixture(scope="module")
def capsule():
    atlas = capsule_atlas(RADIUS, LENGTH)
    return atlas, build_atlas_geodesics(atlas, atlas_mesh(atlas, SPACING), 64)


def _random_contacts(atlas, n, rng):
    """Contacts spread over every chart's trusted region: (chart, a, b) arrays."""
    charts, a, b = [], [], []
    for k, chart in enumerate(atlas.charts):
        if hasattr(chart, "trusted"):
            a.append(rng.uniform(-math.pi, math.pi, n))
            b.append(rng.uniform(*chart.trusted, n))
        else:
            rho = np.tan(rng.uniform(0.0, chart.max_angle, n))
            phi = rng.uniform(0.0, 2 * math.pi, n)
            a.append(rho * np.cos(phi))
            b.append(rho * np.sin(phi))
        charts.append(np.full(n, k))
    return np.concatenate(charts), np.concatenate(a), np.concatenate(b)


def _geometry_of(atlas, chart, a, b):
    """Point, frame, shape of each contact from its own chart (kinematics, independent)."""
    point, frame, shape = np.empty((len(a), 3)), np.empty((len(a), 3, 3)), np.empty((len(a), 3))
    for k in np.unique(chart):
        mine = chart == k
        g = contact_geometry(atlas.charts[k], a[mine], b[mine])
        point[mine], frame[mine], shape[mine] = g.point, g.frame, g.shape
    return point, frame, shape


def _log_in_3d(log, frame):
    return log[:, :1] * frame[:, 0] + log[:, 1:2] * frame[:, 1]


def test_sphere_distances_and_log_map_match_great_circles(sphere):
    atlas, geo = sphere
    rng = np.random.default_rng(0)
    chart, a, b = _random_contacts(atlas, 600, rng)
    site = rng.integers(0, len(geo.sites), len(chart))
    point, frame, shape = _geometry_of(atlas, chart, a, b)
    goal = geo.site_points[site]
    exact = RADIUS * np.arccos(np.clip(np.sum(point * goal, 1) / RADIUS**2, -1, 1))
    d = atlas_distance(geo, site, chart, a, b, point, frame[:, 2])
    # the 5-ring graph's stencil bias: measured median 0.06 %, max 0.5 % (benchmark); the
    # bounds leave room for other meshes, and 0.1 mm is 2 % of the 5 mm success tolerance
    assert np.median(np.abs(d - exact) / exact) < 2e-3
    assert np.abs(d - exact).max() < 0.1 * MM
    log = atlas_log_map(geo, site, chart, a, b, point, frame, shape)
    assert np.allclose(log[:, 2], d, rtol=0, atol=1e-12)  # the same distance definition
    assert np.allclose(np.hypot(log[:, 0], log[:, 1]), d, rtol=1e-12, atol=1e-15)
    # exact direction on a sphere: the chord's tangent projection
    chord = goal - point
    tx, ty = np.sum(chord * frame[:, 0], 1), np.sum(chord * frame[:, 1], 1)
    error = np.abs(_wrap(np.arctan2(log[:, 1], log[:, 0]) - np.arctan2(ty, tx)))
    away = exact < 0.9 * math.pi * RADIUS  # near the antipode every direction is nearly shortest
    # measured median 0.09 deg, max 1.2 deg (the gradient fit over a graph distance)
    assert np.degrees(np.median(error[away])) < 0.3
    assert np.degrees(error[away].max()) < 3.0


def test_sphere_near_the_goal_is_exact(sphere):
    atlas, geo = sphere
    rng = np.random.default_rng(1)
    site = rng.integers(0, len(geo.sites), 200)
    centre = geo.site_points[site] / RADIUS
    # points at geodesic distance 0.2..0.8 near_radius from their site (exp map on the sphere)
    helper = np.cross(centre, rng.normal(size=(len(site), 3)))
    helper /= np.linalg.norm(helper, axis=1, keepdims=True)
    theta = rng.uniform(0.2, 0.8, len(site)) * geo.near_radius / RADIUS
    unit = np.cos(theta)[:, None] * centre + np.sin(theta)[:, None] * helper
    chart = np.array([atlas.locate(RADIUS * p).chart for p in unit])
    coords = [atlas.coordinates(c, RADIUS * p) for c, p in zip(chart, unit, strict=True)]
    a, b = np.array([c.a for c in coords]), np.array([c.b for c in coords])
    point, frame, shape = _geometry_of(atlas, chart, a, b)
    log = atlas_log_map(geo, site, chart, a, b, point, frame, shape)
    # the normal-section arc is exact on a circle: only rounding remains (1e-12 m)
    assert np.abs(log[:, 2] - RADIUS * theta).max() < 1e-12
    chord = geo.site_points[site] - point
    tx, ty = np.sum(chord * frame[:, 0], 1), np.sum(chord * frame[:, 1], 1)
    assert np.abs(_wrap(np.arctan2(log[:, 1], log[:, 0]) - np.arctan2(ty, tx))).max() < 1e-9


def _cylinder_sites(geo):
    top = LENGTH / RADIUS
    return np.flatnonzero(
        (geo.site_chart == 0) & (geo.site_b > 0.1 * top) & (geo.site_b < 0.9 * top)
    )


def test_capsule_cylinder_side_matches_the_unrolled_plane(capsule):
    atlas, geo = capsule
    rng = np.random.default_rng(2)
    sites = _cylinder_sites(geo)
    assert len(sites) >= 8
    site = rng.choice(sites, 800)
    u = rng.uniform(-math.pi, math.pi, len(site))
    v = rng.uniform(0.1, 0.9, len(site)) * LENGTH / RADIUS
    chart = np.zeros(len(site), np.int64)
    point, frame, shape = _geometry_of(atlas, chart, u, v)
    du = _wrap(geo.site_a[site] - u)
    dz = RADIUS * (geo.site_b[site] - v)  # the tube's v is the axial length / r here
    plane = np.stack([RADIUS * du, dz], 1)  # x_g along X_u (around), y_g along the axis
    exact = np.hypot(plane[:, 0], plane[:, 1])
    log = atlas_log_map(geo, site, chart, u, v, point, frame, shape)
    assert np.abs(log[:, 2] - exact).max() < 0.1 * MM
    assert np.median(np.abs(log[:, 2] - exact) / np.maximum(exact, 1e-9)) < 2e-3
    # directions: away from the cut line du = pi (both ways round are shortest there)
    away = np.abs(du) < 0.85 * math.pi
    error = np.abs(_wrap(np.arctan2(log[:, 1], log[:, 0]) - np.arctan2(plane[:, 1], plane[:, 0])))
    assert np.degrees(np.median(error[away])) < 0.3
    assert np.degrees(error[away].max()) < 3.0


def test_capsule_near_the_goal_uses_the_corrected_chord(capsule):
    atlas, geo = capsule
    rng = np.random.default_rng(3)
    site = rng.choice(_cylinder_sites(geo), 200)
    step = rng.uniform(0.3, 0.8, len(site)) * geo.near_radius
    angle = rng.uniform(-math.pi, math.pi, len(site))
    # the contact at the unrolled offset -step (cos, sin) from the site: the site is at +step
    u = geo.site_a[site] - step * np.cos(angle) / RADIUS
    v = geo.site_b[site] - step * np.sin(angle) / RADIUS
    chart = np.zeros(len(site), np.int64)
    point, frame, shape = _geometry_of(atlas, chart, u, v)
    log = atlas_log_map(geo, site, chart, u, v, point, frame, shape)
    corrected = np.abs(_wrap(np.arctan2(log[:, 1], log[:, 0]) - angle))
    plain = atlas_log_map(geo, site, chart, u, v, point, frame, np.zeros_like(shape))
    uncorrected = np.abs(_wrap(np.arctan2(plain[:, 1], plain[:, 0]) - angle))
    # the chord's projection errs by ~ (k d)^2 sin(2 angle) / 12 rad (k d < 0.3 here); the
    # third-order term removes it, the
    # fourth-order rest is ~ (k d)^3: measured below 1e-4 rad at d < 1 mm, k = 1/5 mm
    assert uncorrected.max() > 1e-3
    assert corrected.max() < 0.1 * uncorrected.max()
    # the normal-section arc on a helix: exact to O(c^4) ~ 1e-3 of c (k c ~ 0.2)
    assert np.abs(log[:, 2] - step).max() < 2e-3 * geo.near_radius


def test_log_map_is_the_same_3d_vector_from_both_charts(capsule):
    atlas, geo = capsule
    rng = np.random.default_rng(4)
    # points in the overlap of the tube and the upper cap (both trust them)
    n = 300
    top = LENGTH / RADIUS
    u = rng.uniform(-math.pi, math.pi, n)
    v = top + rng.uniform(0.5, 0.9, n)  # 0.5..0.9 rad into the hemisphere (overlap 0.37..1.0)
    tube = np.zeros(n, np.int64)
    point, frame, shape = _geometry_of(atlas, tube, u, v)
    cap = atlas.index("cap+")
    coords = [atlas.coordinates(cap, p) for p in point]
    assert min(c.margin for c in coords) > 0 and atlas.charts[0].margin(u, v).min() > 0
    ca, cb = np.array([c.a for c in coords]), np.array([c.b for c in coords])
    capc = np.full(n, cap)
    c_point, c_frame, c_shape = _geometry_of(atlas, capc, ca, cb)
    assert np.abs(c_point - point).max() < 1e-12
    site = rng.integers(0, len(geo.sites), n)
    from_tube = atlas_log_map(geo, site, tube, u, v, point, frame, shape)
    from_cap = atlas_log_map(geo, site, capc, ca, cb, c_point, c_frame, c_shape)
    # both charts pick the face under the 3-D point and weigh by its projection: the same
    # distance to rounding; the frames differ, the 3-D vectors agree (gradient term 3-D)
    assert np.abs(from_tube[:, 2] - from_cap[:, 2]).max() < 1e-12
    gap = np.linalg.norm(_log_in_3d(from_tube, frame) - _log_in_3d(from_cap, c_frame), axis=1)
    assert np.max(gap / np.maximum(from_tube[:, 2], 1e-9)) < 1e-9


def test_graph_distances_against_exact_polyhedral_geodesics():
    geodesic = pytest.importorskip("pygeodesic.geodesic")
    atlas = ellipsoid_atlas((4 * MM, 5 * MM, 7 * MM))
    result = atlas_mesh(atlas, 0.4 * MM)
    geo = build_atlas_geodesics(atlas, result, 2)
    solver = geodesic.PyGeodesicAlgorithmExact(result.mesh.vertices, result.mesh.faces)
    for k, source in enumerate(geo.sites):
        exact, _ = solver.geodesicDistances(np.array([source]), None)
        far = exact > 2 * MM
        error = geo.distances[k][far] / exact[far] - 1
        # the graph path is at most 1 / cos(half the stencil's angular gap) longer (< 1 %)
        # and its chords may be shorter than the flat faces' paths by rounding only
        assert error.min() > -1e-3
        assert np.median(error) < 3e-3 and error.max() < 1e-2


def test_bad_queries_are_refused(sphere):
    atlas, geo = sphere
    p, n = np.array([0, 0, RADIUS]), np.array([0, 0, 1.0])
    with pytest.raises(GeodesicDomainError, match="site"):
        atlas_distance(geo, len(geo.sites), 0, 0.0, 1.0, p, n)
    with pytest.raises(GeodesicDomainError, match="chart"):
        atlas_distance(geo, 0, 7, 0.0, 1.0, p, n)
    with pytest.raises(GeodesicDomainError, match="finite"):
        atlas_distance(geo, 0, 0, math.nan, 1.0, p, n)
    with pytest.raises(MeshError, match="rings"):
        build_atlas_geodesics(atlas, atlas_mesh(atlas, 1 * MM), 4, rings=1)
    with pytest.raises(MeshError, match="count"):
        build_atlas_geodesics(atlas, atlas_mesh(atlas, 1 * MM), 0)


@pytest.fixture(scope="module")
def fitted_egg():
    """The built-in egg's fitted tube and caps as an atlas, built here minimally (the fitted
    charts agree only to the fit's accuracy, so the atlas states a 0.5 mm tolerance)."""
    from rolling_env.atlas import Atlas, TubeChart
    from rolling_env.geometry.caps import fit_atlas_charts
    from rolling_env.geometry.objects import builtin_object

    fit = fit_atlas_charts(builtin_object("egg", n_points=20_000).points, source="egg")
    radius = min(cap.stop_radius for cap in fit.caps)
    charts = [TubeChart(fit.tube, name="tube"), *(cap.chart for cap in fit.caps)]
    atlas = Atlas(charts, 0.1 * radius, 0.03 * radius, tolerance=0.5 * MM)
    result = atlas_mesh(atlas, 1.0 * MM)
    return atlas, result, build_atlas_geodesics(atlas, result, 8)


def test_fitted_egg_is_closed_and_its_distances_match_mmp(fitted_egg):
    from rolling_env.geometry.atlas_mesh import boundary_edges, euler_characteristic

    _, result, geo = fitted_egg
    assert boundary_edges(result.mesh) == 0 and euler_characteristic(result.mesh) == 2
    geodesic = pytest.importorskip("pygeodesic.geodesic")
    solver = geodesic.PyGeodesicAlgorithmExact(result.mesh.vertices, result.mesh.faces)
    exact, _ = solver.geodesicDistances(np.array([geo.sites[0]]), None)
    far = exact > 5 * MM
    error = geo.distances[0][far] / exact[far] - 1
    # the stencil bias as on the analytic shapes (a coarser mesh, so 1.5 % at most)
    assert error.min() > -1e-3 and np.median(error) < 3e-3 and error.max() < 1.5e-2


def test_fitted_egg_switch_moves_the_distance_by_the_charts_gap_only(fitted_egg):
    atlas, _, geo = fitted_egg
    rng = np.random.default_rng(5)
    tube = atlas.charts[0]
    lo, hi = tube.trusted
    n = 100
    u = rng.uniform(-math.pi, math.pi, n)
    v = np.where(rng.random(n) < 0.5, lo + 0.02 * (hi - lo), hi - 0.02 * (hi - lo))
    chart = np.zeros(n, np.int64)
    point, frame, shape = _geometry_of(atlas, chart, u, v)
    other = [atlas.best(p, exclude=0) for p in point]
    assert min(o.margin for o in other) > 0  # inside a cap too: the overlap
    oc = np.array([o.chart for o in other])
    oa, ob = np.array([o.a for o in other]), np.array([o.b for o in other])
    o_point, o_frame, o_shape = _geometry_of(atlas, oc, oa, ob)
    gap = np.linalg.norm(o_point - point, axis=1)  # the two fitted charts' disagreement
    site = rng.integers(0, len(geo.sites), n)
    here = atlas_log_map(geo, site, chart, u, v, point, frame, shape)
    there = atlas_log_map(geo, site, oc, oa, ob, o_point, o_frame, o_shape)
    # a distance moves at most by how far its end moves (plus the PL table's slope > 1 by
    # its stencil bias, 1 %)
    assert np.all(np.abs(here[:, 2] - there[:, 2]) <= 1.01 * gap + 1e-9)


@pytest.mark.parametrize("split", [False, True])
def test_torus_lookup_at_vertices_returns_the_table_from_every_chart(split):
    """Periodic coordinates (u, and v of a one-chart torus) wrap in the locator: at a mesh
    vertex, seen from every chart that holds it, the lookup is that vertex's table value."""
    from rolling_env.atlas import torus_atlas

    atlas = torus_atlas(8 * MM, 3 * MM, split=split)
    result = atlas_mesh(atlas, 0.6 * MM)
    geo = build_atlas_geodesics(atlas, result, 6)
    rng = np.random.default_rng(6)
    vertex = rng.choice(len(result.mesh.vertices), 400, replace=False)
    site = rng.integers(0, len(geo.sites), len(vertex))
    table = geo.distances[site, vertex].astype(float)
    far = table > 2.5 * geo.near_radius  # beyond the near-goal blend
    checked = 0
    for k in range(len(atlas.charts)):
        coords = [atlas.coordinates(k, p) for p in result.mesh.vertices[vertex]]
        held = np.array([c.margin > 0 for c in coords]) & far
        a = np.array([c.a for c in coords])[held]
        b = np.array([c.b for c in coords])[held]
        chart = np.full(len(a), k)
        point, frame, _ = _geometry_of(atlas, chart, a, b)
        d = atlas_distance(geo, site[held], chart, a, b, point, frame[:, 2])
        # weights (1, 0, 0) at a vertex: the stored float32 value, exactly
        assert np.abs(d - table[held]).max() < 1e-12
        checked += len(a)
    assert checked >= len(vertex) * far.mean()  # every far vertex seen from some chart
