"""Mesh geodesics (rolling_env.geometry.mesh_geodesic) against analytic and exact references.

References: the polyhedral cylinder is developable, so its geodesics are straight segments of
the unrolled strip (an analytic formula for both distance and log map); on the carrot, exact
polyhedral geodesics (MMP, pygeodesic) and the independent geodesic table of
rolling_env.geometry.geodesic.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from rolling_env.errors import MeshError
from rolling_env.geometry import resolve_surface
from rolling_env.geometry.geodesic import build_geodesic_table, geodesic_distance
from rolling_env.geometry.mesh_geodesic import (
    SITE_TOLERANCE,
    MeshGeodesics,
    SurfacePoints,
    TriangleMesh,
    chart_grid_mesh,
    distances,
    insert_sites,
    log_map,
)

pytest.importorskip("potpourri3d")
pytest.importorskip("pygeodesic")

RADIUS = 0.02  # m
PITCH = 0.02  # m of height per radian of v
N_U, N_V = 48, 49


class Cylinder:
    """X(u, v) = (R cos u, R sin u, PITCH v) for v in [0, 3]: affine in v, a circle in u."""

    v_range = (0.0, 3.0)

    def point(self, u, v):
        u, v = np.broadcast_arrays(u, v)
        return np.stack([RADIUS * np.cos(u), RADIUS * np.sin(u), PITCH * v], axis=-1)


def _cylinder_pairs(n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    u, v = rng.uniform(0.0, 2 * np.pi, n + 1), rng.uniform(0.3, 2.7, n + 1)
    mesh, locator = chart_grid_mesh(Cylinder(), N_U, N_V)
    points = locator.locate(u, v)
    source = SurfacePoints(points.face[:1], points.barycentric[:1])
    targets = SurfacePoints(points.face[1:], points.barycentric[1:])
    du = np.angle(np.exp(1j * (u[1:] - u[0])))  # the shorter way round, in (-pi, pi]
    # the polygon's side is 2 R sin(pi / N_U) per u step: the unrolled strip is that much
    # narrower than the smooth cylinder's
    width = RADIUS * math.sin(math.pi / N_U) / (math.pi / N_U)
    return mesh, source, targets, u[0], width * du, PITCH * (v[1:] - v[0])


def test_exact_distances_on_a_cylinder_are_those_of_the_unrolled_strip():
    mesh, source, targets, _, across, along = _cylinder_pairs(60)
    exact = distances(mesh, source, targets, method="exact")[0]
    # MMP is exact on a polyhedron and the strip is flat: only rounding remains
    np.testing.assert_allclose(exact, np.hypot(across, along), rtol=1e-9)


def test_heat_distances_on_a_cylinder_are_within_the_heat_methods_smoothing():
    mesh, source, targets, _, across, along = _cylinder_pairs(60)
    heat = distances(mesh, source, targets, method="heat")[0]
    error = np.abs(heat / np.hypot(across, along) - 1.0)
    # the heat method smooths the distance at scale sqrt(t) = h (one edge, 2.6 mm here):
    # a few per cent near the source, ~1-2 % further out (measured max 6.9 % at 1.6 mm and
    # median 2.2 % on this cylinder); an error of 10 % would be a wrong mesh or solver setup
    assert np.median(error) < 0.04 and error.max() < 0.10, (np.median(error), error.max())


def test_log_map_on_a_cylinder_is_the_offset_in_the_unrolled_strip():
    mesh, source, targets, u0, across, along = _cylinder_pairs(60)
    inside = np.abs(across) < 0.8 * math.pi * RADIUS  # short of the cut locus (du = pi)
    vectors = log_map(mesh, source, targets)
    assert vectors.shape == (len(targets), 3)
    # the source's tangent plane is its flat face: across the strip is the face's chord
    # direction, perpendicular to the column's mid-angle
    mid = (math.floor(u0 / (2 * math.pi / N_U)) + 0.5) * (2 * math.pi / N_U)
    chord, axis = np.array([-math.sin(mid), math.cos(mid), 0.0]), np.array([0.0, 0.0, 1.0])
    expected = across[:, None] * chord + along[:, None] * axis
    # the affine log map is exact on a flat (unrolled) mesh up to its solves: most rows
    # 1e-14 relative, the worst 8e-5 here; 1e-3 still fails a frame turned by 0.06 degrees
    # or a wrong length scale
    error = np.linalg.norm(vectors - expected, axis=1) / np.linalg.norm(expected, axis=1)
    assert error[inside].max() < 1e-3, error[inside].max()


@pytest.fixture(scope="module")
def carrot_mesh():
    surface = resolve_surface("carrot")
    mesh, locator = chart_grid_mesh(surface, 64, 64)
    return surface, mesh, locator


def test_exact_distances_agree_with_the_geodesic_table_on_the_carrot(carrot_mesh):
    surface, mesh, locator = carrot_mesh
    rng = np.random.default_rng(3)
    v_min, v_max = surface.v_range
    margin = 0.1 * (v_max - v_min)
    u, v = rng.uniform(0, 2 * np.pi, 41), rng.uniform(v_min + margin, v_max - margin, 41)
    points = locator.locate(u, v)
    first = SurfacePoints(points.face[:1], points.barycentric[:1])
    rest = SurfacePoints(points.face[1:], points.barycentric[1:])
    exact = distances(mesh, first, rest, method="exact")[0]
    table = geodesic_distance(build_geodesic_table(surface), u[0], v[0], u[1:], v[1:])
    # two independent methods: the table is within 1.1 % of MMP on a fine mesh
    # (benchmarks/results/geodesic.md); this 64 x 64 mesh's chords add < 0.1 % (measured
    # here: 0.57 % at most)
    np.testing.assert_allclose(exact, table, rtol=0.015)
    # symmetric: the distances from the last point back to the first
    last = SurfacePoints(points.face[-1:], points.barycentric[-1:])
    back = distances(mesh, last, first, method="exact")[0, 0]
    assert back == pytest.approx(exact[-1], rel=1e-9)


def test_heat_distances_against_exact_mmp_on_the_carrot(carrot_mesh):
    surface, mesh, locator = carrot_mesh
    rng = np.random.default_rng(4)
    v_min, v_max = surface.v_range
    u, v = rng.uniform(0, 2 * np.pi, 101), rng.uniform(v_min + 0.3, v_max - 0.3, 101)
    points = locator.locate(u, v)
    source = SurfacePoints(points.face[:1], points.barycentric[:1])
    targets = SurfacePoints(points.face[1:], points.barycentric[1:])
    exact = distances(mesh, source, targets, method="exact")[0]
    heat = distances(mesh, source, targets, method="heat")[0]
    error = np.abs(heat / exact - 1.0)
    # as on the cylinder: the heat method's smoothing at the edge scale (measured here: median
    # 1.6 %, max 7.7 %, near the source); benchmarks/results/mesh_geodesic.md has the
    # built-ins on a finer mesh
    assert np.median(error) < 0.05 and error.max() < 0.15, (np.median(error), error.max())


def test_log_map_lengths_are_mmp_distances_near_the_source_on_the_carrot(carrot_mesh):
    surface, mesh, locator = carrot_mesh
    rng = np.random.default_rng(5)
    v_min, v_max = surface.v_range
    u0, v0 = 1.0, (v_min + v_max) / 2
    step_u, step_v = 2 * np.pi / 64, (v_max - v_min) / 63
    # within 6 grid steps (up to 15 mm here): well inside the injectivity radius
    u = u0 + step_u * rng.uniform(-6, 6, 60)
    v = v0 + step_v * rng.uniform(-6, 6, 60)
    source, targets = locator.locate(u0, v0), locator.locate(u, v)
    exact = distances(mesh, source, targets, method="exact")[0]
    lengths = np.linalg.norm(log_map(mesh, source, targets), axis=1)
    # measured -0.08 % .. +0.15 % on this mesh (0.06 % at most on the 160 x 160 meshes of
    # benchmarks/results/mesh_geodesic.md); 0.5 % fails a log map scaled by a wrong metric
    np.testing.assert_allclose(lengths, exact, rtol=5e-3)


# ------------------------------------------------------------------------ sites and locator
def test_inserting_sites_keeps_the_surface_and_the_original_vertices():
    mesh, locator = chart_grid_mesh(Cylinder(), N_U, N_V)
    rng = np.random.default_rng(1)
    points = locator.locate(rng.uniform(0, 7, 30), rng.uniform(0, 3, 30))
    refined, sites = insert_sites(mesh, points)
    np.testing.assert_array_equal(refined.vertices[: len(mesh.vertices)], mesh.vertices)
    area = TriangleMesh.face_areas
    # a face split at an inner point keeps its area: the total changes by rounding only
    assert area(refined.vertices, refined.faces).sum() == pytest.approx(
        area(mesh.vertices, mesh.faces).sum(), rel=1e-12
    )
    # each site is where its point is, up to the move off an edge (SITE_TOLERANCE of a face)
    edge = 2 * RADIUS * math.sin(math.pi / N_U) + PITCH * 3 / (N_V - 1)
    gap = np.linalg.norm(refined.vertices[sites] - mesh.position(points), axis=1)
    assert gap.max() <= 2 * SITE_TOLERANCE * edge


def test_sites_at_vertices_and_repeated_points_add_no_vertex():
    mesh, _ = chart_grid_mesh(Cylinder(), N_U, N_V)
    corner = SurfacePoints(np.array([5, 5]), np.array([[1.0, 0.0, 0.0], [1.0, 0.0, 0.0]]))
    refined, sites = insert_sites(mesh, corner)
    assert len(refined.vertices) == len(mesh.vertices)
    assert sites.tolist() == [mesh.faces[5, 0]] * 2
    inner = SurfacePoints(np.array([7, 7]), np.full((2, 3), 1.0 / 3.0))
    refined, sites = insert_sites(mesh, inner)
    assert len(refined.vertices) == len(mesh.vertices) + 1 and sites[0] == sites[1]


def test_the_locator_maps_the_chart_onto_the_grid_mesh():
    mesh, locator = chart_grid_mesh(Cylinder(), N_U, N_V)
    u = np.linspace(0, 2 * np.pi, N_U, endpoint=False)
    v = np.linspace(0, 3, N_V)
    grid = locator.locate(u[None, :], v[:, None])
    np.testing.assert_allclose(mesh.position(grid), mesh.vertices, atol=1e-15)
    rng = np.random.default_rng(2)
    uu, vv = rng.uniform(-10, 10, 200), rng.uniform(0, 3, 200)
    # the height is affine in v, so the piecewise-affine mesh point has exactly that height;
    # u is periodic
    np.testing.assert_allclose(mesh.position(locator.locate(uu, vv))[:, 2], PITCH * vv)
    np.testing.assert_allclose(
        mesh.position(locator.locate(uu + 2 * np.pi, vv)),
        mesh.position(locator.locate(uu, vv)),
        atol=1e-15,
    )


# ------------------------------------------------------------------------ errors
def test_bad_input_is_a_mesh_error_naming_it():
    mesh, locator = chart_grid_mesh(Cylinder(), N_U, N_V)
    with pytest.raises(MeshError, match="face index 99 is outside the 3 vertices"):
        TriangleMesh(np.eye(3), np.array([[0, 1, 99]]))
    with pytest.raises(MeshError, match="vertices must be finite, got nan"):
        TriangleMesh(np.array([[0, 0, 0], [1, 0, 0], [np.nan, 1, 0]]), np.array([[0, 1, 2]]))
    with pytest.raises(MeshError, match="faces must be finite, got nan"):
        TriangleMesh(np.eye(3), np.array([[0.0, 1.0, np.nan]]))
    with pytest.raises(MeshError, match="vertices must be an array of numbers"):
        TriangleMesh([["a", "b", "c"]], np.array([[0, 1, 2]]))
    with pytest.raises(MeshError, match="face 0 is degenerate"):
        TriangleMesh(np.zeros((3, 3)), np.array([[0, 1, 2]]))
    with pytest.raises(MeshError, match=r"integers n_u >= 3 and n_v >= 2, got 2 x 10\.0"):
        chart_grid_mesh(Cylinder(), 2, 10.0)  # type: ignore[arg-type]
    with pytest.raises(MeshError, match="sum to 1"):
        SurfacePoints(np.array([0]), np.array([[0.5, 0.2, 0.2]]))
    with pytest.raises(MeshError, match=r"v = 3\.5 is outside the mesh's v range"):
        locator.locate(0.0, 3.5)
    with pytest.raises(MeshError, match="face 100000 is outside the mesh's"):
        insert_sites(mesh, SurfacePoints(np.array([100_000]), np.array([[1.0, 0.0, 0.0]])))
    with pytest.raises(MeshError, match="method must be one of"):
        MeshGeodesics(mesh, method="dijkstra")  # type: ignore[arg-type]
    with pytest.raises(MeshError, match="source vertex -1 is outside"):
        MeshGeodesics(mesh, method="exact").distances(-1)
    two = locator.locate([0.0, 1.0], [1.0, 1.0])
    with pytest.raises(MeshError, match="one source point, got 2"):
        log_map(mesh, two, two)
