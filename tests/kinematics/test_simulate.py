"""Smoke test of the Sec. IV reproduction command (short runs on the built-in objects)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rolling_env import simulate


@pytest.fixture(scope="module")
def egg():
    geometry = pytest.importorskip("rolling_env.geometry")
    return geometry.resolve_surface("egg")


def test_simulate_command_writes_figures_and_report(tmp_path: Path, egg) -> None:
    status = simulate.main(["--objects", "egg", "--t-final", "1.0", "--out", str(tmp_path)])
    assert status == 0
    for name in ("egg_paths.png", "states.png", "radius.png", "report.md", "report.json"):
        assert (tmp_path / name).stat().st_size > 0
    report = json.loads((tmp_path / "report.json").read_text())
    assert [r["run"] for r in report] == ["E-NS", "E-S"]
    for run in report:
        assert run["event"] is None and not run["singularity_met"]
        assert np.all(np.isfinite(run["final_state"]))
        assert run["total_variation_R_g_m"] >= abs(run["net_change_R_g_m"]) > 0.0
        assert np.isfinite(run["total_variation_R_g_per_slice_m"])
    np.testing.assert_allclose(report[0]["sphere_radius_m"], 0.1 * egg.alpha * np.pi)


def test_slip_lengthens_the_path_in_its_direction(egg) -> None:
    """The paper's observation: slip (v_x, v_y < 0) adds motion along u_g and v_g."""
    r_s = 0.1 * egg.alpha * np.pi
    rolling, slipping = (
        simulate.simulate_run("egg", egg, run, r_s, 2.0) for run in simulate.EXPERIMENTS["egg"]
    )

    def travel(result: simulate.RunResult) -> np.ndarray:
        return result.trajectory.states[-1, :2] - simulate.INITIAL_STATE[:2]

    assert np.all(np.abs(travel(slipping)) > np.abs(travel(rolling)))


def test_exact_model_run_follows_the_exact_rk4(egg) -> None:
    """``simulate_run(model="exact")`` integrates the exact model (adaptive RK45 vs the
    numpy reference's fixed-step RK4), not the paper's (which ends elsewhere)."""
    from rolling_env.kinematics import exact

    r_s = 0.1 * egg.alpha * np.pi
    run = simulate.EXPERIMENTS["egg"][0]
    result = simulate.simulate_run(
        "egg", egg, run, r_s, 0.5, rtol=1e-10, atol=1e-12, n_samples=3, model="exact"
    )
    state = np.asarray(simulate.INITIAL_STATE, dtype=np.float64)
    omega = np.asarray(run.omega, dtype=np.float64)
    for _ in range(250):
        state = exact.rk4_step(state, omega, egg, r_s, 0.002, backend="numpy")
    np.testing.assert_allclose(result.trajectory.states[-1], state, atol=1e-7)
    paper = simulate.simulate_run("egg", egg, run, r_s, 0.5, rtol=1e-9, atol=1e-11, n_samples=3)
    assert np.max(np.abs(paper.trajectory.states[-1] - state)) > 1e-4


def test_model_overlay_is_zero_on_a_prism_and_millimetres_on_the_egg(tmp_path: Path, egg) -> None:
    """The paper model is exact on a prism: the overlay's contact difference vanishes there
    (1e-8 m, the integrators' tolerance), while on the egg (meridian curvature the paper
    model ignores) it grows to millimetres; the command writes the figure and the table."""
    from rolling_env.surfaces import FourierSurface

    prism = FourierSurface.extrusion(0.02, b=(0.0, 0.004), length=0.17)
    run = simulate.OVERLAY_RUNS["egg"]
    on_prism = simulate.compare_models("prism", prism, run, 0.01, t_final=3.0, n_samples=61)
    assert on_prism.t[-1] == 3.0 and on_prism.events == (None, None)
    assert np.max(on_prism.difference) < 1e-8
    on_egg = simulate.compare_models("egg", egg, run, 0.01, t_final=5.0, n_samples=101)
    assert on_egg.t[-1] == 5.0
    assert 1e-3 < np.max(on_egg.difference) < 2e-2
    np.testing.assert_allclose(on_egg.contact_paper[0], on_egg.contact_exact[0], atol=1e-15)
    status = simulate.main(
        ["--objects", "egg", "--t-final", "1.0", "--overlay", "--out", str(tmp_path)]
    )
    assert status == 0
    assert (tmp_path / "model_overlay.png").stat().st_size > 0
    (summary,) = json.loads((tmp_path / "model_overlay.json").read_text())
    assert summary["run"] == "E-TV" and summary["sphere_radius_m"] == 0.01
    assert "Paper model vs exact model" in (tmp_path / "report.md").read_text()
