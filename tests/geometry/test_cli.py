"""The command line: ``rolling-env fit`` / ``python -m rolling_env fit``."""

from __future__ import annotations

import json

import pytest

from rolling_env.__main__ import main

pytest.importorskip("matplotlib")


def test_fit_prints_the_report_and_writes_a_figure(tmp_path, capsys):
    figure = tmp_path / "egg.png"
    status = main(
        ["fit", "egg", "--n-points", "3000", "--figure", str(figure), "--cache-dir", str(tmp_path)]
    )
    assert status == 0
    out = capsys.readouterr().out
    assert "fit report for egg" in out
    assert "principal-axis-fallback" in out
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert figure.stat().st_size > 50_000

    assert main(["fit", "egg", "--n-points", "3000", "--json", "--cache-dir", str(tmp_path)]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["skeleton_method"] == "principal-axis-fallback"


def test_errors_are_reported_not_raised(tmp_path, capsys):
    assert main(["fit", str(tmp_path / "missing.ply"), "--cache-dir", str(tmp_path)]) == 2
    assert "does not exist" in capsys.readouterr().err


@pytest.mark.fault
def test_fit_reads_random_shape_names(tmp_path, capsys):
    """``rolling-env fit random-3`` fits random shape 3 (issue 25: one name reader)."""
    assert main(["fit", "random-3", "--cache-dir", str(tmp_path), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["source"] == "random-3"
    assert main(["fit", "random-\u0663", "--cache-dir", str(tmp_path)]) != 0
    assert "ASCII digits" in capsys.readouterr().err
