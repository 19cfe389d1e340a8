"""Bad input gets a specific project exception naming the problem and the value."""

from __future__ import annotations

import numpy as np
import pytest

from rolling_env.errors import (
    BranchingError,
    DegenerateCloudError,
    GeometryError,
    PointCloudError,
    PointCloudFileError,
    SectionError,
    UnknownObjectError,
)
from rolling_env.geometry import fit_surface, load_points
from rolling_env.geometry.objects import TubeShape, builtin_object, sample_shape


@pytest.fixture(scope="module")
def egg_points():
    return builtin_object("egg", n_points=3000).points


def test_empty_and_tiny_clouds():
    with pytest.raises(PointCloudError, match="empty"):
        fit_surface(np.zeros((0, 3)))
    with pytest.raises(PointCloudError, match=r"shape \(N, 3\)"):
        fit_surface(np.zeros((10, 2)))
    with pytest.raises(PointCloudError, match="12 point"):
        fit_surface(0.01 * np.random.default_rng(0).normal(size=(12, 3)))
    with pytest.raises(PointCloudError, match="float"):
        fit_surface([["a", "b", "c"]])


def test_non_finite_coordinates(egg_points):
    bad = egg_points.copy()
    bad[17] = [np.nan, 0.0, 0.0]
    bad[40, 2] = np.inf
    with pytest.raises(PointCloudError, match=r"2 non-finite row\(s\).*index 17"):
        fit_surface(bad)
    surface = fit_surface(bad, nonfinite="drop")
    assert surface.report.n_removed["non-finite"] == 2
    assert np.all(np.isfinite(surface.coefficients))
    with pytest.raises(PointCloudError, match="non-finite"):
        fit_surface(np.full((500, 3), np.nan), nonfinite="drop")


def test_coplanar_and_collinear():
    rng = np.random.default_rng(0)
    plane = np.column_stack([rng.uniform(size=(500, 2)) * 0.1, np.zeros(500)])
    with pytest.raises(DegenerateCloudError, match="coplanar"):
        fit_surface(plane)
    line = np.outer(rng.uniform(size=500), [0.1, 0.05, 0.02])
    with pytest.raises(DegenerateCloudError, match="collinear"):
        fit_surface(line)


@pytest.mark.parametrize(("scale", "size"), [(1e-4, r"\d\.\d+e-06 m"), (1e4, r"\d{3} m")])
def test_extreme_scales(egg_points, scale, size):
    with pytest.raises(DegenerateCloudError, match=rf"is {size} across.*must be in metres"):
        fit_surface(egg_points * scale)


def test_missing_unknown_and_unreadable_files(tmp_path):
    with pytest.raises(PointCloudFileError, match="does not exist"):
        load_points(tmp_path / "nothing.ply")
    with pytest.raises(UnknownObjectError, match="neither a built-in"):
        load_points("cucumber")
    text = tmp_path / "notes.txt"
    text.write_text("hello")
    with pytest.raises(PointCloudFileError, match=r"unsupported file type '\.txt'"):
        load_points(text)
    garbage = tmp_path / "garbage.ply"
    garbage.write_bytes(b"this is not a ply file\n")
    with pytest.raises(PointCloudFileError, match=r"garbage\.ply' is not a readable PLY file"):
        load_points(garbage)
    pickled = tmp_path / "object.npy"
    np.save(pickled, np.array([{"a": 1}], dtype=object), allow_pickle=True)
    with pytest.raises(PointCloudFileError, match="npy"):
        load_points(pickled)
    wrong = tmp_path / "wrong.npy"
    np.save(wrong, np.zeros((10, 2)))
    with pytest.raises(PointCloudFileError, match=r"\(10, 2\)"):
        load_points(wrong)
    with pytest.raises(PointCloudFileError, match="is not a file"):
        load_points(tmp_path)


def test_unknown_options(egg_points):
    with pytest.raises(GeometryError, match="'n_harmonics'"):
        fit_surface(egg_points, n_harmonics=5)
    with pytest.raises(GeometryError, match="n_min"):
        fit_surface(egg_points, n_min=5, n_max=3)
    with pytest.raises(GeometryError, match="'colour'"):
        load_points("egg", colour="red")


def test_section_not_star_shaped():
    # A thick-walled pipe: every ray from the axis crosses the inner and the outer wall.
    outer = sample_shape(
        TubeShape("o", 0.2, np.inf, lambda s, th: 0.02 + 0 * s * th),
        n_points=5000,
        noise=0.0,
        outlier_fraction=0.0,
    )
    inner = sample_shape(
        TubeShape("i", 0.2, np.inf, lambda s, th: 0.012 + 0 * s * th),
        n_points=3000,
        noise=0.0,
        outlier_fraction=0.0,
    )
    with pytest.raises(SectionError, match="star-shaped"):
        fit_surface(np.concatenate([outer, inner]))


def test_strongly_branched_shape():
    rng = np.random.default_rng(0)

    def tube(n, length, axis, side):
        t = rng.uniform(0.0, length, n)
        th = rng.uniform(0.0, 2 * np.pi, n)
        return t[:, None] * axis + 0.015 * (
            np.cos(th)[:, None] * side + np.sin(th)[:, None] * [0, 0, 1.0]
        )

    main = tube(8000, 0.2, np.array([1.0, 0, 0]), np.array([0, 1.0, 0])) - [0.1, 0, 0]
    branch = tube(4000, 0.1, np.array([0, 1.0, 0]), np.array([1.0, 0, 0]))
    main = main[~((np.abs(main[:, 0]) < 0.015) & (main[:, 1] > 0))]
    branch = branch[branch[:, 1] > 0.014]
    with pytest.raises(BranchingError, match=r"side branch of [0-9.]+ mm"):
        fit_surface(np.concatenate([main, branch]))


def test_holes_are_named_as_the_cause():
    # Half of a tube scanned (one view of a pipe): every section covers 50 % of the angles.
    points = sample_shape(
        TubeShape("half", 0.2, np.inf, lambda s, th: 0.02 + 0 * s * th),
        n_points=6000,
        noise=0.0002,
        outlier_fraction=0.0,
    )
    from rolling_env.errors import FitQualityError

    # A third of the tube seen: the fit would close the tube by guessing the rest.
    third = points[points[:, 1] > 0.01]
    with pytest.raises(FitQualityError, match=r"of the fitted surface has no input points.*holes"):
        fit_surface(third)
    # Sections covered below min_coverage everywhere: too few valid slices, holes named.
    with pytest.raises(SectionError, match=r"likely cause between t = .* holes in the scan"):
        fit_surface(third, min_coverage=0.9)
