"""The triangulation of an atlas (rolling_env/geometry/atlas_mesh.py): closed, manifold,
outward, on the surface, against the analytic shapes' own geometry."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rolling_env.atlas import capsule_atlas, ellipsoid_atlas, torus_atlas
from rolling_env.errors import MeshError
from rolling_env.geometry.atlas_mesh import (
    atlas_mesh,
    boundary_edges,
    euler_characteristic,
    mesh_deviation,
)

MM = 1e-3
SPACING = 0.4 * MM  # ~3-5k vertices on these 5-10 mm objects: fast, and kappa h^2 / 8 ~ 4 um

ATLASES = {
    "sphere": (lambda: ellipsoid_atlas((5 * MM, 5 * MM, 5 * MM)), 2),
    "ellipsoid": (lambda: ellipsoid_atlas((4 * MM, 5 * MM, 8 * MM)), 2),
    "capsule": (lambda: capsule_atlas(4 * MM, 10 * MM), 2),
    "torus": (lambda: torus_atlas(8 * MM, 3 * MM), 0),
    "torus_split": (lambda: torus_atlas(8 * MM, 3 * MM, split=True), 0),
}
COARSE = {"torus_split": 0.6 * MM}  # its seams invert a tube chart by Newton: slower to build


@pytest.fixture(scope="module", params=sorted(ATLASES))
def case(request):
    make, chi = ATLASES[request.param]
    atlas = make()
    return request.param, atlas, atlas_mesh(atlas, COARSE.get(request.param, SPACING)), chi


def test_closed_manifold_with_the_right_euler_characteristic(case):
    _, _, result, chi = case
    assert boundary_edges(result.mesh) == 0  # every edge in two faces, opposite directions
    assert euler_characteristic(result.mesh) == chi


def test_vertices_are_chart_points_and_faces_point_outward(case):
    _, atlas, result, _ = case
    for k, chart in enumerate(atlas.charts):
        mine = result.chart == k
        x = chart.embedding_derivatives(result.a[mine], result.b[mine]).x
        # the stored coordinates reproduce the vertex (one evaluation: rounding only)
        assert np.abs(x - result.mesh.vertices[mine]).max() < 1e-12
    p = result.mesh.vertices[result.mesh.faces]
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    outward = result.normals[result.mesh.faces].sum(axis=1)
    cos = np.sum(n * outward, 1) / np.linalg.norm(n, axis=1) / np.linalg.norm(outward, axis=1)
    # flat faces of edge h on curvature k tilt by about k h from the vertex normals: < 0.2 rad
    assert cos.min() > math.cos(0.2)


def test_sphere_mesh_lies_on_the_sphere_within_its_deviation():
    radius = 5 * MM
    atlas = ellipsoid_atlas((radius,) * 3)
    result = atlas_mesh(atlas, SPACING)
    v, f = result.mesh.vertices, result.mesh.faces
    assert np.abs(np.linalg.norm(v, axis=1) - radius).max() < 1e-15 * 1e3
    probes = np.concatenate([v[f].mean(1), 0.5 * (v[f[:, 0]] + v[f[:, 1]])])
    exact = float(np.max(radius - np.linalg.norm(probes, axis=1)))
    deviation = mesh_deviation(result, atlas)
    # on a sphere both the tube's closest point and the caps' ray hit the radial point, so
    # mesh_deviation is the exact radial gap (its probes include every edge midpoint)
    assert deviation >= exact - 1e-12
    assert deviation < 0.05 * MM
    area = float(result.mesh.face_areas(v, f).sum())
    # inscribed flat faces lose area ~ (h / R)^2 / 12 ~ 0.05 % relatively; 0.5 % allowed
    assert abs(area / (4 * math.pi * radius**2) - 1) < 5e-3


def test_mesh_is_within_the_tolerance_of_the_surface(case):
    _, atlas, result, _ = case
    assert mesh_deviation(result, atlas) < 0.05 * MM


@pytest.mark.parametrize("spacing", [0.0, -1.0, math.nan, math.inf])
def test_bad_spacing_is_refused(spacing):
    with pytest.raises(MeshError, match="spacing"):
        atlas_mesh(ellipsoid_atlas((5 * MM,) * 3), spacing)
