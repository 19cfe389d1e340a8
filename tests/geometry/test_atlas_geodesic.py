"""Whole-surface distances and the log map between any two contacts
(rolling_env.geometry.atlas_geodesic) against exact geodesics: the sphere's great circles, the
unrolled cylinder of a capsule, exact polyhedral geodesics (MMP) on a fine mesh of the same
atlas; symmetry, p = q, chart switches at either end, refused input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rolling_env.atlas import capsule_atlas, ellipsoid_atlas, torus_atlas
from rolling_env.errors import GeodesicDomainError, MeshError
from rolling_env.geometry.atlas_geodesic import (
    Contacts,
    atlas_distance,
    atlas_distance_kernel,
    atlas_log_map,
    build_atlas_geodesics,
    pair_mesh,
)
from rolling_env.geometry.atlas_mesh import atlas_mesh
from rolling_env.kinematics.exact import contact_geometry

MM = 1e-3
RADIUS = 5 * MM
LENGTH = 10 * MM
VERTICES = 1200  # small tables (seconds to build); the accuracy scales with the mean edge


def _wrap(angle):
    return (angle + math.pi) % (2 * math.pi) - math.pi


@pytest.fixture(scope="module")
def sphere():
    atlas = ellipsoid_atlas((RADIUS,) * 3)
    return atlas, build_atlas_geodesics(atlas, pair_mesh(atlas, VERTICES))


@pytest.fixture(scope="module")
def capsule():
    atlas = capsule_atlas(RADIUS, LENGTH)
    return atlas, build_atlas_geodesics(atlas, pair_mesh(atlas, VERTICES))


def _geometry(atlas, chart, a, b):
    """Contacts with point, frame, shape from their own charts (kinematics, independent)."""
    chart = np.asarray(chart)
    point, frame, shape = np.empty((len(a), 3)), np.empty((len(a), 3, 3)), np.empty((len(a), 3))
    for k in np.unique(chart):
        mine = chart == k
        g = contact_geometry(atlas.charts[k], a[mine], b[mine])
        point[mine], frame[mine], shape[mine] = g.point, g.frame, g.shape
    return Contacts(chart, a, b, point, frame=frame, shape=shape)


def _random_contacts(atlas, n, rng):
    """Contacts spread over every chart's trusted region, shuffled."""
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
    chart, a, b = (np.concatenate(x) for x in (charts, a, b))
    order = rng.permutation(len(a))
    return _geometry(atlas, chart[order], a[order], b[order])


def _in_chart(atlas, contacts, k):
    """The same points re-expressed in chart ``k`` (atlas inverse)."""
    coords = [atlas.coordinates(k, x) for x in np.asarray(contacts.point)]
    a, b = np.array([c.a for c in coords]), np.array([c.b for c in coords])
    return _geometry(atlas, np.full(len(a), k), a, b), np.array([c.margin for c in coords])


def _take(contacts, index):
    """The rows ``index`` of ``contacts`` (every array field)."""
    return Contacts(
        *(None if x is None else np.asarray(x)[index] for x in (
            contacts.chart, contacts.a, contacts.b, contacts.point, contacts.normal,
            contacts.frame, contacts.shape,
        ))
    )  # fmt: skip


def _log_in_3d(log, frame):
    return log[:, :1] * frame[:, 0] + log[:, 1:2] * frame[:, 1]


def test_sphere_distances_and_log_map_match_great_circles(sphere):
    atlas, geo = sphere
    rng = np.random.default_rng(0)
    p, q = _random_contacts(atlas, 600, rng), _random_contacts(atlas, 600, rng)
    pp, qp = np.asarray(p.point), np.asarray(q.point)
    exact = RADIUS * np.arccos(np.clip(np.sum(pp * qp, 1) / RADIUS**2, -1, 1))
    log = atlas_log_map(geo, p, q)
    d = atlas_distance(geo, p, q)
    assert np.allclose(log[:, 2], d, rtol=0, atol=1e-15)  # one distance definition
    assert np.allclose(np.hypot(log[:, 0], log[:, 1]), d, rtol=1e-12, atol=1e-15)
    rel = np.abs(d - exact) / exact
    far = exact > 2 * MM
    off_cut = far & (math.pi * RADIUS - exact > 2 * geo.info["mean_edge"])
    # measured at 1200 vertices (0.56 mm edges, h / R = 0.11): median 0.05 %, max 0.42 % off
    # the cut locus (errors scale with h / R; benchmarks/results/atlas_geodesic.md at 3000)
    assert np.median(rel[far]) < 1e-3
    assert rel[off_cut].max() < 6e-3
    # at the antipode (the cut locus) the table interpolates across a kink: measured 0.53 h
    assert np.abs(d - exact).max() < 0.7 * geo.info["mean_edge"]
    frame = np.asarray(p.frame)
    chord = qp - pp  # on a sphere the geodesic leaves along the chord's tangent projection
    tx, ty = np.sum(chord * frame[:, 0], 1), np.sum(chord * frame[:, 1], 1)
    error = np.abs(_wrap(np.arctan2(log[:, 1], log[:, 0]) - np.arctan2(ty, tx)))
    away = exact < 0.9 * math.pi * RADIUS  # near the antipode every direction is nearly shortest
    # measured median 0.05 deg, max 1.4 deg (the 2-ring gradient fit of the table)
    assert np.degrees(np.median(error[away])) < 0.2
    assert np.degrees(error[away].max()) < 2.5


def test_sphere_near_pairs_are_the_exact_arc(sphere):
    atlas, geo = sphere
    rng = np.random.default_rng(1)
    p = _random_contacts(atlas, 70, rng)
    centre = np.asarray(p.point) / RADIUS
    # q at geodesic distance 0.2..0.8 near_radius from p (exp map on the sphere)
    helper = np.cross(centre, rng.normal(size=centre.shape))
    helper /= np.linalg.norm(helper, axis=1, keepdims=True)
    theta = rng.uniform(0.2, 0.8, len(centre)) * geo.near_radius / RADIUS
    unit = np.cos(theta)[:, None] * centre + np.sin(theta)[:, None] * helper
    located = [atlas.locate(RADIUS * x) for x in unit]
    q = _geometry(
        atlas,
        np.array([c.chart for c in located]),
        np.array([c.a for c in located]),
        np.array([c.b for c in located]),
    )
    log = atlas_log_map(geo, p, q)
    # the normal-section arc is exact on a circle: only rounding remains (1e-12 m)
    assert np.abs(log[:, 2] - RADIUS * theta).max() < 1e-12
    frame = np.asarray(p.frame)
    chord = np.asarray(q.point) - np.asarray(p.point)
    tx, ty = np.sum(chord * frame[:, 0], 1), np.sum(chord * frame[:, 1], 1)
    assert np.abs(_wrap(np.arctan2(log[:, 1], log[:, 0]) - np.arctan2(ty, tx))).max() < 1e-9


def test_symmetric_zero_at_the_same_point_and_finite(capsule):
    atlas, geo = capsule
    rng = np.random.default_rng(2)
    p, q = _random_contacts(atlas, 300, rng), _random_contacts(atlas, 300, rng)
    # the table's sum is ordered so that swapping the ends only reorders commuting pairs,
    # the local arc negates both factors of each product, the table is exactly symmetric:
    # the same bits both ways (not just to a tolerance)
    assert np.array_equal(atlas_distance(geo, p, q), atlas_distance(geo, q, p))
    assert np.all(atlas_distance(geo, p, p) == 0.0)
    same = atlas_log_map(geo, p, p)
    assert np.all(same == 0.0)
    # antipodal-ish and near pairs included: never NaN
    both = atlas_log_map(geo, p, q)
    assert np.all(np.isfinite(both)) and np.all(both[:, 2] > 0)


def test_capsule_cylinder_side_matches_the_unrolled_plane(capsule):
    atlas, geo = capsule
    rng = np.random.default_rng(3)
    n, top = 800, LENGTH / RADIUS
    u1, u2 = rng.uniform(-math.pi, math.pi, (2, n))
    v1, v2 = rng.uniform(0.1, 0.9, (2, n)) * top
    tube = np.zeros(n, np.int64)
    p, q = _geometry(atlas, tube, u1, v1), _geometry(atlas, tube, u2, v2)
    du = _wrap(u2 - u1)
    plane = np.stack([RADIUS * du, RADIUS * (v2 - v1)], 1)  # x_g around, y_g along the axis
    exact = np.hypot(plane[:, 0], plane[:, 1])
    log = atlas_log_map(geo, p, q)
    rel = np.abs(log[:, 2] - exact) / exact
    far = exact > 2 * MM
    off_cut = far & (RADIUS * (math.pi - np.abs(du)) > 2 * geo.info["mean_edge"])
    # measured at 1200 vertices (0.86 mm edges): median 0.03 %, max 0.29 % off the cut line
    # du = pi, 0.32 h on it
    assert np.median(rel[far]) < 1e-3
    assert rel[off_cut].max() < 5e-3
    assert np.abs(log[:, 2] - exact).max() < 0.5 * geo.info["mean_edge"]
    away = np.abs(du) < 0.85 * math.pi
    error = np.abs(_wrap(np.arctan2(log[:, 1], log[:, 0]) - np.arctan2(plane[:, 1], plane[:, 0])))
    # measured median 0.22 deg, max 0.88 deg
    assert np.degrees(np.median(error[away & far])) < 0.5
    assert np.degrees(error[away & far].max()) < 1.5


def test_capsule_near_the_goal_uses_the_corrected_chord(capsule):
    atlas, geo = capsule
    rng = np.random.default_rng(4)
    n, top = 200, LENGTH / RADIUS
    u_q = rng.uniform(-math.pi, math.pi, n)
    v_q = rng.uniform(0.3, 0.7, n) * top
    step = rng.uniform(0.3, 0.8, n) * geo.near_radius
    angle = rng.uniform(-math.pi, math.pi, n)
    # p at the unrolled offset -step (cos, sin) from q: the log points at angle, length step
    u = u_q - step * np.cos(angle) / RADIUS
    v = v_q - step * np.sin(angle) / RADIUS
    tube = np.zeros(n, np.int64)
    p, q = _geometry(atlas, tube, u, v), _geometry(atlas, tube, u_q, v_q)
    log = atlas_log_map(geo, p, q)
    corrected = np.abs(_wrap(np.arctan2(log[:, 1], log[:, 0]) - angle))
    flat = Contacts(p.chart, p.a, p.b, p.point, frame=p.frame, shape=np.zeros((n, 3)))
    plain = atlas_log_map(geo, flat, q)
    uncorrected = np.abs(_wrap(np.arctan2(plain[:, 1], plain[:, 0]) - angle))
    # the chord's projection errs by ~ (k d)^2 sin(2 angle) / 12 rad; the third-order term
    # removes it, the fourth-order rest is ~ (k d)^3
    assert uncorrected.max() > 1e-3
    assert corrected.max() < 0.1 * uncorrected.max()
    # the normal-section arc on a helix: exact to O(c^4) ~ 1e-3 of c (k c < 0.5)
    assert np.abs(log[:, 2] - step).max() < 3e-3 * geo.near_radius


def test_a_chart_switch_at_either_end_keeps_distance_and_3d_log(capsule):
    atlas, geo = capsule
    rng = np.random.default_rng(5)
    n, top = 300, LENGTH / RADIUS
    u = rng.uniform(-math.pi, math.pi, n)
    v = top + rng.uniform(0.5, 0.9, n)  # 0.5..0.9 rad into the hemisphere: tube/cap overlap
    tube = _geometry(atlas, np.zeros(n, np.int64), u, v)
    cap, margin = _in_chart(atlas, tube, atlas.index("cap+"))
    assert margin.min() > 0 and atlas.charts[0].margin(u, v).min() > 0
    assert np.abs(np.asarray(cap.point) - np.asarray(tube.point)).max() < 1e-12
    other = _random_contacts(atlas, 100, rng)
    other = _take(other, slice(0, n))
    # both charts pick the face under the 3-D point and weigh by its projection: the same
    # distance to rounding, as base point and as goal; the frames differ, the 3-D vectors agree
    for a_end, b_end in ((tube, cap), (cap, tube)):
        assert (
            np.abs(atlas_distance(geo, a_end, other) - atlas_distance(geo, b_end, other)).max()
            < 1e-12
        )
        assert (
            np.abs(atlas_distance(geo, other, a_end) - atlas_distance(geo, other, b_end)).max()
            < 1e-12
        )
    from_tube = atlas_log_map(geo, tube, other)
    from_cap = atlas_log_map(geo, cap, other)
    gap = np.linalg.norm(
        _log_in_3d(from_tube, np.asarray(tube.frame)) - _log_in_3d(from_cap, np.asarray(cap.frame)),
        axis=1,
    )
    assert np.max(gap / np.maximum(from_tube[:, 2], 1e-9)) < 1e-9
    to_tube = atlas_log_map(geo, other, tube)
    to_cap = atlas_log_map(geo, other, cap)
    assert np.abs(to_tube - to_cap).max() < 1e-12


def test_the_compiled_kernel_is_the_numpy_entry(capsule):
    """Other compiled code calls the kernel with the tables tuple: the same value."""
    atlas, geo = capsule
    rng = np.random.default_rng(6)
    p, q = _random_contacts(atlas, 10, rng), _random_contacts(atlas, 10, rng)
    d = atlas_distance(geo, p, q)
    tables = geo.tables()
    for k in range(len(d)):
        pk = [np.asarray(x)[k] for x in (p.chart, p.a, p.b, p.point)]
        qk = [np.asarray(x)[k] for x in (q.chart, q.a, q.b, q.point)]
        value = atlas_distance_kernel(
            int(pk[0]), float(pk[1]), float(pk[2]), pk[3], np.asarray(p.frame)[k, 2],
            int(qk[0]), float(qk[1]), float(qk[2]), qk[3], np.asarray(q.frame)[k, 2], tables,
        )  # fmt: skip
        assert value == d[k]


def _mmp_check(atlas, geo, fine_spacing, sources, rng):
    """Relative errors of pair distances at fine-mesh vertices against MMP on the fine mesh
    (pairs farther than 2 mm)."""
    geodesic = pytest.importorskip("pygeodesic.geodesic")
    fine = atlas_mesh(atlas, fine_spacing)
    solver = geodesic.PyGeodesicAlgorithmExact(fine.mesh.vertices, fine.mesh.faces)
    q = _geometry(atlas, fine.chart, fine.a, fine.b)
    errors = []
    for s in rng.choice(len(fine.mesh.vertices), sources, replace=False):
        exact, _ = solver.geodesicDistances(np.array([s]), None)
        index = np.full(len(exact), s)
        p = _geometry(atlas, fine.chart[index], fine.a[index], fine.b[index])
        far = exact > 2 * MM
        errors.append(atlas_distance(geo, p, q)[far] / exact[far] - 1)
    return np.concatenate(errors)


@pytest.mark.parametrize("shape", ["ellipsoid", "capsule"])
def test_pairs_against_exact_polyhedral_geodesics(shape):
    if shape == "ellipsoid":
        atlas = ellipsoid_atlas((4 * MM, 5 * MM, 7 * MM))
    else:
        atlas = capsule_atlas(RADIUS, LENGTH)
    geo = build_atlas_geodesics(atlas, pair_mesh(atlas, VERTICES))
    error = _mmp_check(atlas, geo, 0.3 * MM, 2, np.random.default_rng(7))
    # measured at 1200 vertices (0.66 / 0.86 mm edges): median 0.03 / 0.09 %, p99 below
    # 0.5 %; the largest errors (-1.6 / -1.8 %) lie at the cut locus, where the table
    # interpolates across a kink of the distance (~h / 2). The fine mesh's own deviation
    # (~5 um) is below 0.05 % of these distances.
    assert np.median(np.abs(error)) < 2e-3
    assert np.percentile(np.abs(error), 99) < 1e-2
    assert np.abs(error).max() < 3e-2


@pytest.mark.parametrize("split", [False, True])
def test_torus_vertices_seen_from_every_chart(split):
    """Periodic coordinates (u, and v of a one-chart torus) wrap in the locator: at two mesh
    vertices, each seen from every chart that holds it, the distance is the table's value."""
    atlas = torus_atlas(8 * MM, 3 * MM, split=split)
    result = pair_mesh(atlas, 600)
    geo = build_atlas_geodesics(atlas, result)
    rng = np.random.default_rng(8)
    i, j = rng.choice(len(result.mesh.vertices), (2, 200))
    table = geo.distances[i, j].astype(float)
    far = table > 2.5 * geo.near_radius  # beyond the near-goal blend
    base = _geometry(atlas, result.chart[j], result.a[j], result.b[j])
    checked = 0
    for k in range(len(atlas.charts)):
        p, margin = _in_chart(atlas, _geometry(atlas, result.chart[i], result.a[i], result.b[i]), k)
        held = (margin > 0) & far
        if not held.any():
            continue
        d = atlas_distance(geo, _take(p, held), _take(base, held))
        # weights (1, 0, 0) at both ends: sqrt of the squared stored value, to rounding
        assert np.abs(d - table[held]).max() < 1e-15
        checked += int(held.sum())
    assert checked >= far.sum()  # every far pair seen from some chart


def test_torus_pairs_against_exact_polyhedral_geodesics():
    atlas = torus_atlas(8 * MM, 3 * MM)
    geo = build_atlas_geodesics(atlas, pair_mesh(atlas, VERTICES))
    error = _mmp_check(atlas, geo, 0.4 * MM, 2, np.random.default_rng(9))
    # a 3 mm tube at 1.05 mm edges (h k = 0.35, the coarsest case here): median 0.4 %, the
    # saddle-shaped inner side and the cut loci included. A shortcut across the hole would
    # be 20 % short (it was, before shortcuts were limited to a radius of curvature)
    assert np.median(np.abs(error)) < 1e-2
    assert np.percentile(np.abs(error), 99) < 3e-2
    assert np.abs(error).max() < 6e-2


def test_bad_input_is_refused_naming_the_value(sphere):
    atlas, geo = sphere
    g = contact_geometry(atlas.charts[0], np.array([0.3]), np.array([1.0]))
    good = Contacts(0, 0.3, 1.0, g.point[0], frame=g.frame[0], shape=g.shape[0])

    def with_(**change):
        fields = {k: getattr(good, k) for k in ("chart", "a", "b", "point", "frame", "shape")}
        return Contacts(**{**fields, **change})

    with pytest.raises(GeodesicDomainError, match=r"p\.chart .* got 7"):
        atlas_distance(geo, with_(chart=7), good)
    with pytest.raises(GeodesicDomainError, match=r"q\.a must be finite, got nan"):
        atlas_distance(geo, good, with_(a=math.nan))
    with pytest.raises(GeodesicDomainError, match=r"normal must be unit"):
        atlas_distance(geo, Contacts(0, 0.3, 1.0, g.point[0], normal=[0, 0, 2.0]), good)
    with pytest.raises(GeodesicDomainError, match=r"from the surface"):
        atlas_distance(geo, with_(point=g.point[0] * 3), good)
    with pytest.raises(GeodesicDomainError, match=r"frame and a shape"):
        atlas_log_map(geo, Contacts(0, 0.3, 1.0, g.point[0], normal=g.frame[0, 2]), good)
    with pytest.raises(GeodesicDomainError, match=r"broadcast"):
        atlas_distance(geo, with_(a=np.zeros(3)), with_(a=np.zeros(2)))
    with pytest.raises(GeodesicDomainError, match=r"Contacts"):
        atlas_distance(geo, (0, 0.3, 1.0), good)
    with pytest.raises(MeshError, match="rings"):
        build_atlas_geodesics(atlas, atlas_mesh(atlas, 1 * MM), rings=1)
    with pytest.raises(MeshError, match="vertices"):
        pair_mesh(atlas, 10)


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
    result = pair_mesh(atlas, 1000)
    return atlas, result, build_atlas_geodesics(atlas, result)


def test_fitted_egg_is_closed_and_its_distances_match_mmp(fitted_egg):
    from rolling_env.geometry.atlas_mesh import boundary_edges, euler_characteristic

    atlas, result, geo = fitted_egg
    assert boundary_edges(result.mesh) == 0 and euler_characteristic(result.mesh) == 2
    error = _mmp_check(atlas, geo, 1.0 * MM, 1, np.random.default_rng(10))
    # a 4 x 6 cm egg at 1000 vertices (3 mm edges), against MMP on a 1 mm mesh: measured
    # median 0.07 %, max 1.8 % (at the cut locus, as on the analytic shapes)
    assert np.median(np.abs(error)) < 2e-3
    assert np.percentile(np.abs(error), 99) < 1e-2
    assert np.abs(error).max() < 3e-2


def test_fitted_egg_switch_moves_the_distance_by_the_charts_gap_only(fitted_egg):
    atlas, _, geo = fitted_egg
    rng = np.random.default_rng(11)
    tube = atlas.charts[0]
    lo, hi = tube.trusted
    n = 100
    u = rng.uniform(-math.pi, math.pi, n)
    v = np.where(rng.random(n) < 0.5, lo + 0.02 * (hi - lo), hi - 0.02 * (hi - lo))
    here = _geometry(atlas, np.zeros(n, np.int64), u, v)
    other = [atlas.best(x, exclude=0) for x in np.asarray(here.point)]
    assert min(o.margin for o in other) > 0  # inside a cap too: the overlap
    there = _geometry(
        atlas,
        np.array([o.chart for o in other]),
        np.array([o.a for o in other]),
        np.array([o.b for o in other]),
    )
    gap = np.linalg.norm(np.asarray(there.point) - np.asarray(here.point), axis=1)
    goal = _random_contacts(atlas, 40, rng)
    goal = _take(goal, slice(0, n))
    d_here, d_there = atlas_distance(geo, here, goal), atlas_distance(geo, there, goal)
    # a distance moves at most by how far its end moves (the interpolated table's slope is 1
    # plus its error, a few %, on a 3 mm mesh) and, near the goal, by the change of the local
    # arc with the end's normal (the fitted charts' normals differ too): the arc's slope in
    # dn = (n_q - n_p).(q - p) is k c / 12 <= 0.1 for k c <= 1.2, and |delta dn| <= c
    # |delta n_p|, so at most 0.1 d |delta n_p|
    turn = np.linalg.norm(np.asarray(there.frame)[:, 2] - np.asarray(here.frame)[:, 2], axis=1)
    assert np.all(np.abs(d_here - d_there) <= 1.05 * gap + 0.1 * d_here * turn + 1e-9)
