"""Branched objects (issue 24): test shapes, skeleton decomposition, per-branch tubes and
the representation choice."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from rolling_env.errors import GeometryError, UnknownObjectError
from rolling_env.geometry.branch_fit import branch_accuracy, fit_branches, junction_stop
from rolling_env.geometry.branch_shapes import (
    BranchedShape,
    BranchTruth,
    Limb,
    branched_object,
    make_shape,
)
from rolling_env.geometry.branching import decompose, tidy_edges
from rolling_env.geometry.cap_shapes import cap_object
from rolling_env.geometry.cleaning import clean_points
from rolling_env.geometry.objects import builtin_object, procedural_object
from rolling_env.geometry.representation import choose_representation
from rolling_env.geometry.skeleton import Skeleton, extract_skeleton

from .shapes import closed_torus, open_cone

N = 10_000


def _decompose(points):
    cloud, _ = clean_points(points)
    return decompose(extract_skeleton(cloud, raise_branching=False), cloud)


# --- test shapes -------------------------------------------------------------------


def test_samples_lie_on_the_surface_with_the_cone_normal():
    obj = branched_object("t", "dome", n_points=4000, noise=0.0, outlier_fraction=0.0)
    p, n = obj.surface_points, obj.normals
    # Newton on f converges quadratically: the residual is rounding (~1e-17 m).
    assert np.max(np.abs(obj.truth.shape.f(p))) < 1e-12
    # On the bar's side away from the stem (y > 0) and the ends, the surface is the round
    # cone's tangent cone: normal = cos(b) radial + sin(b) x, sin(b) = (r_a - r_b) / L.
    side = (np.abs(p[:, 0]) > 0.03) & (np.abs(p[:, 0]) < 0.07) & (p[:, 1] > 0.005)
    assert side.sum() > 200
    sin_b = (0.014 - 0.012) / 0.18
    radial = p[side] * [0.0, 1.0, 1.0]
    radial /= np.linalg.norm(radial, axis=1, keepdims=True)
    expected = math.sqrt(1 - sin_b**2) * radial + sin_b * np.array([1.0, 0.0, 0.0])
    # Central differences of a C^2 function with a 1e-7 m step: ~1e-9 rounding.
    assert np.max(np.linalg.norm(n[side] - expected, axis=1)) < 1e-6


def test_distance_is_exact_along_the_normal():
    obj = branched_object("y", "lid", n_points=3000, noise=0.0, outlier_fraction=0.0)
    rng = np.random.default_rng(3)
    h = rng.uniform(-0.002, 0.002, len(obj.surface_points))
    q = obj.surface_points + h[:, None] * obj.normals
    # Offsets along the normal below every radius of curvature (>= 2 mm fillets reach the
    # focal distance only beyond 2 mm on their concave side) keep the foot point.
    d = obj.truth.distance(q)
    assert np.max(np.abs(d - np.abs(h))) < 1e-8


def test_area_and_area_uniform_sampling_of_a_capsule():
    r, length = 0.02, 0.1
    shape = BranchedShape("capsule", (Limb((0, 0, 0), (length, 0, 0), r, r),), (), (), 1)
    truth = BranchTruth(shape)
    exact = 2 * math.pi * r * length + 4 * math.pi * r**2
    # Monte Carlo over the shell: ~0.5 % standard error at the default sample size.
    assert truth.area() == pytest.approx(exact, rel=0.02)
    points = truth.sample(20_000, np.random.default_rng(0))
    on_side = np.mean((points[:, 0] > 0) & (points[:, 0] < length))
    share = 2 * math.pi * r * length / exact
    # Binomial: 4 standard deviations of a fraction of 20k samples.
    assert abs(on_side - share) < 4 * math.sqrt(share * (1 - share) / 20_000)


def test_scan_options_and_bad_input():
    plain = branched_object("fork", "dome", n_points=3000, noise=0.0, outlier_fraction=0.0)
    holed = branched_object("fork", "dome", n_points=3000, missing_patch=True)
    assert len(plain.points) == 3000
    assert len(holed.surface_points) < len(plain.surface_points)
    with pytest.raises(UnknownObjectError, match="'x'"):
        make_shape("x")
    with pytest.raises(GeometryError, match="ends"):
        make_shape("y", ends="flat")
    with pytest.raises(GeometryError, match="noise"):
        branched_object("y", noise=-1.0)


# --- decomposition -------------------------------------------------------------------


@pytest.mark.parametrize("name", ["y", "t", "fork", "nozzle"])
@pytest.mark.parametrize("noisy", [False, True], ids=["0.5mm", "1mm+patches"])
def test_branches_and_junctions_found(name, noisy):
    obj = branched_object(
        name, "mixed", seed=1, n_points=N, noise=0.001 if noisy else 0.0005, missing_patch=noisy
    )
    d = _decompose(obj.points)
    shape = obj.truth.shape
    assert len(d.branches) == shape.n_branches, d.summary()
    assert len(d.junctions) == len(shape.junctions), d.summary()
    truth = np.array(shape.junctions)
    for junction in d.junctions:
        # Within about one junction radius on these inputs (measured here: up to 0.97 radii,
        # the oblique fork with 1 mm noise; the benchmark saw 1.8 at 20k points): the hub's
        # blend spreads the contracted points, and the axes' meeting point does no better.
        error = np.min(np.linalg.norm(truth - junction.position, axis=1))
        assert error < 1.25 * junction.radius, (error, junction.radius)
    for branch in d.branches:
        assert branch.path.shape[0] >= 2 and branch.length > 0


def test_the_short_real_branch_is_kept():
    """The nozzle stands 25 mm out of a 22 mm tube (the mustard bottle's side branch)."""
    d = _decompose(branched_object("nozzle", "dome", seed=2, n_points=N).points)
    assert len(d.junctions) == 1
    nozzle = min(d.branches, key=lambda b: b.radius)
    # Its radius reads high (the hub's points reach its inner vertices), but it is the
    # thinnest branch by far and its leaf lies at the nozzle's end (tip at z = 47 mm less
    # the contraction's shortening of about one radius).
    assert nozzle.radius < 0.6 * max(b.radius for b in d.branches)
    tip = nozzle.path[0] if nozzle.ends[0] == "leaf" else nozzle.path[-1]
    assert np.linalg.norm(tip - [0.02, 0.0, 0.042]) < 0.008


@pytest.mark.parametrize(
    "label",
    ["carrot", "egg", "can_r1 1mm+patches", "capsule", "open cone", "bottle"],
)
def test_no_false_branch(label):
    if label in ("carrot", "egg"):
        points = builtin_object(label, n_points=N).points
    elif label == "can_r1 1mm+patches":
        # At seed 1 the skeleton has a 57 mm spur into a lid's rim (a BranchingError in
        # the single-tube fit): it must be pruned.
        points = cap_object("can_r1", seed=1, noise=0.001, missing_patch=True)[0]
    elif label == "open cone":
        points = open_cone()
    elif label == "bottle":
        points = procedural_object("bottle", n_points=N)[0]
    else:
        points = cap_object(label, n_points=N)[0]
    d = _decompose(points)
    assert (len(d.branches), len(d.junctions)) == (1, 0), d.summary()


def _tube_cloud(rng, start, end, radius, n):
    start, end = np.asarray(start, float), np.asarray(end, float)
    axis = (end - start) / np.linalg.norm(end - start)
    side = np.cross(axis, [0, 0, 1.0] if abs(axis[2]) < 0.9 else [1.0, 0, 0])
    side /= np.linalg.norm(side)
    other = np.cross(axis, side)
    t = rng.uniform(0, 1, n)[:, None]
    th = rng.uniform(0, 2 * np.pi, n)[:, None]
    return start + t * (end - start) + radius * (np.cos(th) * side + np.sin(th) * other)


def _hand_skeleton(vertices, edges):
    vertices = np.asarray(vertices, float)
    return Skeleton(
        path=vertices[:2],
        method="laplacian-contraction",
        contracted=vertices,
        vertices=vertices,
        edges=np.asarray(edges, dtype=np.int64),
        iterations=1,
    )


def test_pruning_rule_on_a_hand_made_tree():
    """A spur that stays inside the tube is pruned; one that leaves it is kept."""
    rng = np.random.default_rng(0)
    axis = [[x, 0.0, 0.0] for x in np.linspace(0.0, 0.2, 21)]  # 10 mm apart, radius 20 mm
    cloud = _tube_cloud(rng, (0, 0, 0), (0.2, 0, 0), 0.02, 20_000)
    # Spur of 12 mm towards the wall from x = 0.1: its tip stays 8 mm inside the tube.
    inside = [*axis, [0.1, 0.006, 0.0], [0.1, 0.012, 0.0]]
    edges = [[i, i + 1] for i in range(20)] + [[10, 21], [21, 22]]
    d = decompose(_hand_skeleton(inside, edges), cloud)
    assert (len(d.branches), len(d.junctions), len(d.pruned)) == (1, 0, 1)
    # The same spur continued 60 mm out through a 6 mm tube: a real branch.
    out = [*inside, *[[0.1, y, 0.0] for y in np.linspace(0.02, 0.06, 5)]]
    edges += [[22, 23]] + [[23 + i, 24 + i] for i in range(4)]
    cloud = np.concatenate(
        [
            cloud[np.abs(cloud[:, 0] - 0.1) > 0.006],
            _tube_cloud(rng, (0.1, 0.02, 0), (0.1, 0.066, 0), 0.006, 3000),
        ]
    )
    d = decompose(_hand_skeleton(out, edges), cloud)
    assert (len(d.branches), len(d.junctions), len(d.pruned)) == (3, 1, 0)
    assert np.linalg.norm(d.junctions[0].position - [0.1, 0.0, 0.0]) < 0.005


def test_tidy_edges_replaces_a_shortcut():
    vertices = np.array([[x, 0.0, 0.0] for x in np.linspace(0, 0.1, 11)])
    chain = [[i, i + 1] for i in range(10)]
    # Drop 4-5 and join 0-9 instead: a tree with one long shortcut.
    edges = np.array([e for e in chain if e != [4, 5]] + [[0, 9]])
    tidy = {tuple(sorted(e)) for e in tidy_edges(vertices, edges).tolist()}
    assert tidy == {tuple(e) for e in chain}


# --- per-branch tubes ----------------------------------------------------------------


@pytest.mark.parametrize("cos_theta", [0.9, 0.5, 0.0, -0.5, -0.95])
def test_junction_stop_against_brute_force(cos_theta):
    """The cross-section disc of branch i at the stop just misses branch k's tube."""
    r_i, r_k = 0.012, 0.008
    stop = junction_stop(r_i, r_k, cos_theta)
    d_k = np.array([cos_theta, math.sqrt(1 - cos_theta**2), 0.0])
    rng = np.random.default_rng(1)

    def closest_gap(s: float) -> float:
        # Disc points at distance s along d_i, against the tube along d_k from the
        # junction, flat at the junction (t >= 0 only: what lies behind it is the hub).
        rho = r_i * np.sqrt(rng.uniform(0, 1, 200_000))
        phi = rng.uniform(0, 2 * np.pi, 200_000)
        disc = np.stack([np.full_like(rho, s), rho * np.cos(phi), rho * np.sin(phi)], axis=1)
        t = disc @ d_k
        ahead = t >= 0
        if not np.any(ahead):
            return math.inf
        gap = np.linalg.norm(disc[ahead] - t[ahead, None] * d_k, axis=1) - r_k
        return float(np.min(gap))

    # 2 % either side of the stop: the disc just clears the tube, or just meets it.
    assert closest_gap(1.02 * stop + 1e-5) > 0
    if cos_theta < 0.99:
        assert closest_gap(0.98 * stop - 1e-5) < 0 or stop < 1e-4


@pytest.fixture(scope="module")
def t_fit():
    obj = branched_object("t", "mixed", seed=1, n_points=20_000)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fit = fit_branches(obj.points)
    return obj, fit


def test_branch_tubes_accuracy_and_junction_gap(t_fit):
    obj, fit = t_fit
    acc = branch_accuracy(fit, obj.truth, n_samples=10_000)
    assert len(fit.tubes) == 3 and all(t.surface is not None for t in fit.tubes)
    assert [row.name for row in acc.charts] == ["tube-0", "tube-1", "tube-2"]
    for row in acc.charts:
        # The targets for the fitted area (0.5 mm noise).
        assert row.mean < 3e-4 and row.p95 < 1e-3 and row.area > 0
    # The tubes alone leave the junction and the ends uncovered.
    assert fit.junction_points.sum() > 100
    assert 0.6 < acc.coverage < 0.99
    junction = fit.decomposition.junctions[0]
    for tube in fit.tubes:
        samples = tube.surface.sample(32, 32).reshape(-1, 3)
        # No tube reaches into the junction ball of one junction radius.
        assert np.min(np.linalg.norm(samples - junction.position, axis=1)) > junction.radius


# --- representation ------------------------------------------------------------------


@pytest.mark.parametrize(
    ("label", "expected"),
    [
        ("y", "branched"),
        ("carrot", "tube+caps"),
        ("box", "compact"),
        ("torus", "loop"),
        ("long cone", "tube+caps"),
    ],
)
def test_representation_kinds(label, expected):
    if label == "y":
        points = branched_object("y", "lid", n_points=N).points
    elif label == "carrot":
        points = builtin_object("carrot", n_points=N).points
    elif label == "box":
        points = procedural_object("box", n_points=N)[0]
    elif label == "torus":
        points = closed_torus()
    else:
        cone = BranchedShape("cone", (Limb((0, 0, 0), (0.15, 0, 0), 0.025, 0.006),), (), (), 1)
        points = BranchTruth(cone).sample(N, np.random.default_rng(0))
    rep = choose_representation(points)
    assert rep.kind == expected, rep.reason
    assert rep.reason and not rep.overridden


def test_open_cone_is_not_branched():
    assert choose_representation(open_cone()).kind != "branched"


def test_representation_override_and_bad_kind():
    points = builtin_object("carrot", n_points=N).points
    rep = choose_representation(points, kind="tube")
    assert rep.kind == "tube" and rep.automatic == "tube+caps" and rep.overridden
    assert "chosen by the caller" in rep.reason
    with pytest.raises(GeometryError, match="'blob'"):
        choose_representation(points, kind="blob")
