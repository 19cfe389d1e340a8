"""The fitted surfaces shipped as package data (rolling_env/geometry/shipped.py).

They stand in for fits, so they are checked against fresh fits, and their keys against the
current pipeline: a failure here after a change to the fitting code, the built-in objects or
the random shapes means ``python scripts/ship_surfaces.py`` must be rerun.
"""

from __future__ import annotations

import numpy as np
import pytest

import rolling_env.geometry.cache as cache_module
from rolling_env.catalog import BUILTIN_OBJECTS, random_shape_seed
from rolling_env.errors import FitQualityError
from rolling_env.geometry import FittedSurface, resolve_surface
from rolling_env.geometry import shipped as shipped_module
from rolling_env.geometry.cache import ALGORITHM_VERSION, input_points
from rolling_env.geometry.cleaning import as_points
from rolling_env.geometry.fit import fit_options, fit_surface
from rolling_env.geometry.fitted_surface import FORMAT_VERSION
from rolling_env.geometry.random_shapes import random_shape
from rolling_env.geometry.shipped import (
    DATA_DIR,
    FINGERPRINT_ATOL,
    find_entry,
    manifest,
    options_digest,
    shipped_surface,
)

MAX_SHIPPED_BYTES = 5_000_000
"""The package data budget (issue 21: the shipped surfaces stay small)."""

RADIUS_ATOL = 1e-6
"""Metres. A fresh fit on another CPU or BLAS differs from the shipped one by rounding in
the least-squares solves (relative 1e-12 times their conditioning); the fit's own residual
is ~1e-4 m (benchmarks/results/geometry.md), so 1 um is 1 % of it: any real change of the
pipeline moves the radius by far more, rounding by far less."""


def _points(source: str) -> np.ndarray:
    """The cloud resolve_surface fits for a built-in name or a random shape's name."""
    seed = random_shape_seed(source)
    if seed is None:
        return input_points(source)[0]
    cloud = as_points(random_shape(seed).points, nonfinite=fit_options()["nonfinite"])
    return input_points(cloud)[0]


def _refuse_fitting(monkeypatch: pytest.MonkeyPatch) -> None:
    def refuse(*args: object, **kwargs: object) -> None:
        raise AssertionError("a shipped surface must not be fitted")

    monkeypatch.setattr(cache_module, "fit_surface", refuse)


def test_the_shipped_data_are_current_and_small() -> None:
    data = manifest()
    assert data["algorithm"] == ALGORITHM_VERSION, "rerun scripts/ship_surfaces.py"
    assert data["format"] == FORMAT_VERSION, "rerun scripts/ship_surfaces.py"
    digest = options_digest(fit_options())
    assert all(e["options"] == digest for e in data["entries"] + data["rejected"])
    sources = [e["source"] for e in data["entries"]]
    assert sources[:3] == list(BUILTIN_OBJECTS)
    assert len(sources) == 3 + 64  # the built-ins and RollingContact-Random-v1's bank
    size = sum(p.stat().st_size for p in DATA_DIR.iterdir())
    assert size < MAX_SHIPPED_BYTES
    assert {p.name for p in DATA_DIR.glob("*.npz")} == {e["file"] for e in data["entries"]}


@pytest.mark.parametrize("kind", ["entries", "rejected"])
def test_every_record_matches_the_cloud_the_pipeline_fits_today(kind: str) -> None:
    """The fingerprints are those of today's built-in objects and random shapes: a change
    of the objects, the scan sampler or the shape distribution is caught here."""
    for record in manifest()[kind]:
        found = find_entry(_points(record["source"]), fit_options(), kind)
        assert found is not None and found["source"] == record["source"], record["source"]


def _assert_same_surface(fresh: FittedSurface, shipped: FittedSurface) -> None:
    np.testing.assert_allclose(shipped.alpha, fresh.alpha, rtol=1e-9)  # rounding only
    np.testing.assert_allclose(shipped.v_range, fresh.v_range, rtol=0, atol=1e-9)
    u = np.linspace(-np.pi, np.pi, 97)[None, :]
    v = np.linspace(*fresh.v_range, 61)[:, None]
    np.testing.assert_allclose(shipped.radius(u, v), fresh.radius(u, v), rtol=0, atol=RADIUS_ATOL)
    np.testing.assert_allclose(
        shipped.point(u, v), fresh.point(u, v), rtol=0, atol=RADIUS_ATOL
    )  # the skeleton too


@pytest.mark.parametrize("source", ["carrot", "random-0"])
def test_a_fresh_fit_matches_the_shipped_surface(source: str) -> None:
    points = _points(source)
    shipped = shipped_surface(points, fit_options())
    assert shipped is not None
    _assert_same_surface(fit_surface(points, source=source), shipped)


def test_a_fresh_install_copies_the_shipped_surface_into_its_cache(tmp_path, monkeypatch):
    _refuse_fitting(monkeypatch)
    surface = resolve_surface("banana", cache_dir=tmp_path)
    (entry,) = tmp_path.glob("*.npz")
    assert surface.path == entry  # a geodesic table built later goes here, not into the package
    assert surface.report.source == "banana"
    reference = FittedSurface.load(DATA_DIR / "banana.npz")
    np.testing.assert_array_equal(surface.coefficients, reference.coefficients)
    assert resolve_surface("banana", cache_dir=tmp_path).path == entry  # now from the cache


def test_a_rejected_random_shape_is_not_refitted(tmp_path, monkeypatch):
    records = manifest()["rejected"]
    if not records:
        pytest.skip("no seed of the bank is rejected")
    _refuse_fitting(monkeypatch)
    seed = random_shape_seed(records[0]["source"])
    assert seed is not None
    with pytest.raises(FitQualityError, match=records[0]["error"][:40].replace("(", r"\(")):
        resolve_surface(random_shape(seed).points, cache_dir=tmp_path)


def test_a_rejected_record_is_what_a_fresh_fit_says() -> None:
    records = manifest()["rejected"]
    if not records:
        pytest.skip("no seed of the bank is rejected")
    source = records[0]["source"]
    with pytest.raises(FitQualityError) as caught:
        fit_surface(_points(source), source=source)
    # the verdict and its reason; the figures after it are printed to 0.01 mm, which another
    # CPU's rounding could flip in the last digit
    assert str(caught.value).split("(")[0] == records[0]["error"].split("(")[0]


def test_another_cloud_options_or_pipeline_version_is_not_served(monkeypatch):
    points = input_points("egg")[0]
    options = fit_options()
    assert find_entry(points, options) is not None
    # rounding-level differences (another CPU's sampler) still match ...
    assert find_entry(points * (1 + 1e-15), options) is not None
    # ... a moved point or a changed option does not
    moved = points.copy()
    moved[0, 0] += 10 * FINGERPRINT_ATOL
    assert find_entry(moved, options) is None
    assert find_entry(points, fit_options(n_slices=options["n_slices"] + 1)) is None
    assert find_entry(points[:-1], options) is None
    stale = dict(manifest(), algorithm="geometry-older")
    monkeypatch.setattr(shipped_module, "manifest", lambda: stale)
    assert find_entry(points, options) is None


def test_a_bank_of_geodesic_tables_says_what_it_builds(capsys: pytest.CaptureFixture[str]) -> None:
    """Several tables to build: one line on stderr first (the first Random-v1 make is not
    silent), then the same tables as one by one; tables already there: no word."""
    from rolling_env.geometry.geodesic import (
        build_geodesic_table,
        surface_geodesic_table,
        surface_geodesic_tables,
    )

    small = {"n_u": 8, "n_v": 4, "graph_nodes": 200, "metric_n_u": 16, "metric_n_v": 8}
    surfaces = []
    for name in BUILTIN_OBJECTS:
        surface = FittedSurface.load(DATA_DIR / f"{name}.npz")
        surface.path = None  # never write into the package data
        surfaces.append(surface)
    tables = surface_geodesic_tables(surfaces, **small)
    assert "building the geodesic tables of 3 surfaces" in capsys.readouterr().err
    for name, surface, table in zip(BUILTIN_OBJECTS, surfaces, tables):
        stored = surface_geodesic_table(surface, **small)  # attached to the surface, no rebuild
        np.testing.assert_array_equal(table.rho, stored.rho)
        # the bank builds its tables in threads: the same numbers as a serial build in this
        # process (same code on the same machine, so exactly)
        serial = build_geodesic_table(FittedSurface.load(DATA_DIR / f"{name}.npz"), **small)
        np.testing.assert_array_equal(table.rho, serial.rho)
    surface_geodesic_tables(surfaces, **small)
    assert capsys.readouterr().err == ""
