"""resolve_atlas: the fitted blended atlas through the on-disk cache and the shipped data.

A stored atlas is checked against the atlas it was made from on chart points and
derivatives (bitwise: the same numbers go through the same constructors), the shipped
built-in atlases against fresh fits (to rounding), and the cache's failure modes (a bad
entry, a bad option, a malformed array) for what they say.
"""

from __future__ import annotations

import numpy as np
import pytest

import rolling_env.geometry.atlas_cache as atlas_cache
from rolling_env.atlas import Atlas
from rolling_env.errors import GeometryError
from rolling_env.geometry.atlas_cache import (
    SHIPPED_DIR,
    complete_options,
    load_atlas,
    resolve_atlas,
    shipped_atlas,
)
from rolling_env.geometry.blended_cap import BlendedRadius
from rolling_env.geometry.cache import CacheWarning, input_points
from rolling_env.geometry.objects import builtin_object

SHIPPED_ATOL = 1e-6
"""Metres: a fresh fit on another CPU or BLAS differs from the shipped one by the rounding
of its least-squares solves (as tests/geometry/test_shipped.py's RADIUS_ATOL); the fit's
own error is ~1e-4 m, so any real change of the pipeline moves the charts by far more."""


def _grids(atlas: Atlas) -> list[tuple[np.ndarray, np.ndarray]]:
    """Chart coordinates covering each chart's trusted region (and, on the caps, the blend
    and the tube part beyond it)."""
    grids = []
    for chart in atlas.charts:
        if chart.name == "tube":
            lo, hi = chart.trusted
            u, v = np.meshgrid(np.linspace(-np.pi, np.pi, 25), np.linspace(lo, hi, 31))
            grids.append((u, v))
        else:
            theta = np.linspace(0.0, chart.max_angle, 21)[:, None]
            phi = np.linspace(0.0, 2.0 * np.pi, 24, endpoint=False)[None, :]
            grids.append((np.tan(theta) * np.cos(phi), np.tan(theta) * np.sin(phi)))
    return grids


def _assert_same_atlas(got: Atlas, expected: Atlas, atol: float = 0.0) -> None:
    assert [c.name for c in got.charts] == [c.name for c in expected.charts]
    np.testing.assert_allclose(
        [got.enter_margin, got.leave_margin, got.tolerance],
        [expected.enter_margin, expected.leave_margin, expected.tolerance],
        rtol=0.0 if atol == 0.0 else 1e-3,  # margins: a fraction of the overlap band's width
    )
    for (a, b), mine, theirs in zip(_grids(expected), got.charts, expected.charts, strict=True):
        jets = mine.embedding_derivatives(a, b), theirs.embedding_derivatives(a, b)
        size = float(np.max(np.abs(jets[1].x)))  # metres
        for x, y in zip(*jets, strict=True):
            assert np.all(np.isfinite(x))
            if atol == 0.0:
                np.testing.assert_array_equal(x, y)
            else:  # a derivative moves by about atol / size of its own size
                bound = atol * max(1.0, float(np.max(np.abs(y))) / size)
                np.testing.assert_allclose(x, y, rtol=0, atol=bound)


@pytest.fixture(scope="module")
def small_egg() -> np.ndarray:
    """An egg cloud that is not shipped (5,000 points, 0.5 mm noise): a real fit."""
    return builtin_object("egg", n_points=5_000).points


@pytest.fixture(scope="module")
def fitted_and_stored(tmp_path_factory, small_egg):
    directory = tmp_path_factory.mktemp("atlas-cache")
    fitted = resolve_atlas(small_egg, cache_dir=directory)
    return fitted, directory


def test_a_cached_atlas_rebuilds_to_the_same_charts(fitted_and_stored, small_egg, monkeypatch):
    fitted, directory = fitted_and_stored
    (entry,) = directory.glob("atlas-*.npz")

    def refuse(*args: object, **kwargs: object) -> None:
        raise AssertionError("a cached atlas must not be refitted")

    monkeypatch.setattr(atlas_cache, "fit_atlas_charts", refuse)
    loaded = resolve_atlas(small_egg, cache_dir=directory)
    assert loaded is not fitted
    _assert_same_atlas(loaded, fitted)
    assert loaded.charts[0].trusted == fitted.charts[0].trusted
    # The stored guess tables are the tables a rebuild computes (not stale numbers).
    for mine, theirs in zip(loaded.charts[1:], fitted.charts[1:], strict=True):
        r = mine.radius
        rebuilt = BlendedRadius(
            r.spline, r.tube, r.centre, r.frame, r.theta_a, r.theta_b, r.theta_domain, r.v_range
        )
        for x, y in zip(rebuilt.table, theirs.radius.table, strict=True):
            np.testing.assert_array_equal(x, y)
        assert mine.max_angle == theirs.max_angle
    assert load_atlas(entry).charts[1].radius.theta_b == fitted.charts[1].radius.theta_b


class _Fitted(Exception):
    """Raised by a stand-in fit: the call would have fitted."""


def _serve(monkeypatch: pytest.MonkeyPatch, atlas: Atlas | None) -> None:
    """Replace the fit by a stand-in returning ``atlas`` (None: raising :class:`_Fitted`)."""

    def fit(*args: object, **kwargs: object) -> None:
        if atlas is None:
            raise _Fitted

    monkeypatch.setattr(atlas_cache, "fit_atlas_charts", fit)
    monkeypatch.setattr(atlas_cache, "atlas_from_fit", lambda fit, **options: atlas)


def test_options_are_part_of_the_key(fitted_and_stored, small_egg, monkeypatch):
    _, directory = fitted_and_stored
    _serve(monkeypatch, None)
    assert resolve_atlas(small_egg, cache_dir=directory) is not None  # the entry
    for options in ({"enter_fraction": 0.4}, {"blend_deg": 10.0}, {"max_angle_deg": 70.0}):
        with pytest.raises(_Fitted):  # another entry: a fit
            resolve_atlas(small_egg, cache_dir=directory, **options)
    with pytest.raises(_Fitted):
        resolve_atlas(small_egg, cache_dir=directory, strict=False)
    with pytest.raises(_Fitted):  # another cloud
        resolve_atlas(small_egg[::-1], cache_dir=directory)


def test_a_bad_entry_is_refitted_with_a_warning_naming_the_file(
    tmp_path, fitted_and_stored, small_egg, monkeypatch
):
    fitted, directory = fitted_and_stored
    (stored,) = directory.glob("atlas-*.npz")
    entry = tmp_path / stored.name
    data = bytearray(stored.read_bytes())
    data[len(data) // 2] ^= 0xFF
    entry.write_bytes(bytes(data))
    _serve(monkeypatch, fitted)
    with pytest.warns(CacheWarning, match=entry.name):
        atlas = resolve_atlas(small_egg, cache_dir=tmp_path)
    assert atlas is fitted
    _assert_same_atlas(load_atlas(entry), fitted)  # replaced by a good one


def test_bad_options_and_arrays_are_named_before_any_fit(tmp_path, monkeypatch):
    monkeypatch.setattr(atlas_cache, "fit_atlas_charts", None)  # any fit would fail loudly
    with pytest.raises(GeometryError, match="'blend_degrees'"):
        resolve_atlas("egg", cache_dir=tmp_path, blend_degrees=10)
    with pytest.raises(GeometryError, match="'enter_fraction'"):
        resolve_atlas("egg", cache_dir=tmp_path, enter_fraction="half")
    with pytest.raises(GeometryError, match="stop_angle_deg"):
        resolve_atlas("egg", cache_dir=tmp_path, stop_angle_deg=95.0)
    with pytest.raises(GeometryError, match="shape"):
        resolve_atlas(np.zeros((10, 2)), cache_dir=tmp_path)
    assert list(tmp_path.iterdir()) == []


def test_an_atlas_passes_through(fitted_and_stored):
    fitted, _ = fitted_and_stored
    assert resolve_atlas(fitted) is fitted


def test_a_fit_prints_one_note_and_a_load_none(
    tmp_path, fitted_and_stored, small_egg, monkeypatch, capsys
):
    fitted, _ = fitted_and_stored
    _serve(monkeypatch, fitted)
    resolve_atlas(small_egg, cache_dir=tmp_path)
    note = capsys.readouterr().err.strip().splitlines()
    assert len(note) == 1 and "fitting the whole-object atlas" in note[0], note
    assert str(tmp_path) in note[0] and f"({small_egg.shape[0]} points" in note[0]
    resolve_atlas(small_egg, cache_dir=tmp_path)
    assert capsys.readouterr().err == ""


def test_the_builtins_are_served_from_the_shipped_data(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(atlas_cache, "fit_atlas_charts", None)  # must not fit
    atlas = resolve_atlas("carrot", cache_dir=tmp_path)
    assert [c.name for c in atlas.charts] == ["tube", "cap-start", "cap-end"]
    (entry,) = tmp_path.glob("atlas-*.npz")  # copied into the cache, with its tables
    _assert_same_atlas(load_atlas(entry), atlas)
    assert capsys.readouterr().err == ""


@pytest.mark.parametrize("source", ["carrot", "banana", "egg"])
def test_a_fresh_fit_matches_the_shipped_atlas(source: str) -> None:
    assert (SHIPPED_DIR / f"{source}.npz").is_file(), (
        "run python -m rolling_env.geometry.atlas_cache"
    )
    points = input_points(source)[0]
    shipped = shipped_atlas(points, complete_options(True, {}, {}, {}))
    assert shipped is not None, "the shipped atlases are stale: rerun the module as a script"
    fresh = resolve_atlas(points, use_cache=False)
    _assert_same_atlas(shipped, fresh, atol=SHIPPED_ATOL)
