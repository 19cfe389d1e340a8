"""Per-section Fourier fit (Eq. 3-4, eta = 1) and the corrected derivatives of Eq. 5."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rolling_env.errors import SectionError
from rolling_env.geometry.fourier import angular_coverage, evaluate, fit_section, fourier_basis, pad


def _random_section(seed: int, n: int, m: int = 400):
    rng = np.random.default_rng(seed)
    a0 = rng.uniform(0.005, 0.05)
    harmonics = (
        rng.normal(scale=0.03 * a0, size=2 * n)
        / np.repeat(np.arange(1, n + 1), 2)[np.r_[0 : 2 * n : 2, 1 : 2 * n : 2]]
    )
    coefficients = np.concatenate([[a0], harmonics])
    u = rng.uniform(-np.pi, np.pi, m)
    return coefficients, u, evaluate(coefficients, u)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(3, 8))
def test_exact_series_is_recovered(seed, n):
    coefficients, u, rho = _random_section(seed, n)
    fit = fit_section(u, rho, n_min=3, n_max=8, epsilon=1e-9, ridge=0.0)
    np.testing.assert_allclose(fit.coefficients, pad(coefficients, 8), atol=1e-9 * coefficients[0])
    assert fit.rel_rmse < 1e-9


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), scale=st.floats(1e-3, 1e3), shift=st.floats(-np.pi, np.pi))
def test_fit_is_scale_and_rotation_covariant(seed, scale, shift):
    coefficients, u, rho = _random_section(seed, 4)
    noisy = rho + np.random.default_rng(seed).normal(scale=0.01 * coefficients[0], size=rho.shape)
    base = fit_section(u, noisy)
    scaled = fit_section(u, scale * noisy)
    assert scaled.n == base.n
    np.testing.assert_allclose(
        scaled.coefficients, scale * base.coefficients, rtol=1e-7, atol=1e-12 * scale
    )
    # Rotating the section by `shift` rotates the fitted curve: R'(u) = R(u - shift).
    rotated = fit_section(u + shift, noisy, n_min=base.n, n_max=base.n)
    probe = np.linspace(-np.pi, np.pi, 50)
    base_n = fit_section(u, noisy, n_min=base.n, n_max=base.n)
    np.testing.assert_allclose(
        evaluate(rotated.coefficients, probe + shift),
        evaluate(base_n.coefficients, probe),
        rtol=1e-7,
    )


def test_noise_does_not_buy_harmonics():
    rng = np.random.default_rng(0)
    u = rng.uniform(-np.pi, np.pi, 300)
    rho = 0.02 + 0.002 * np.cos(2 * u) + rng.normal(scale=0.0005, size=u.size)
    assert fit_section(u, rho).n == 3
    rich = 0.02 + 0.002 * np.cos(2 * u) + 0.001 * np.sin(7 * u)
    assert fit_section(u, rich).n == 7


def test_partial_section_stays_sensible():
    rng = np.random.default_rng(1)
    u = rng.uniform(-np.pi, np.pi, 600)
    u = u[np.abs(u - 1.0) > 0.7]  # a 80-degree gap, as left by a single-view scan
    rho = 0.02 + 0.001 * np.cos(2 * u) + rng.normal(scale=0.0003, size=u.size)
    fit = fit_section(u, rho)
    probe = np.linspace(0.3, 1.7, 30)
    truth = 0.02 + 0.001 * np.cos(2 * probe)
    assert np.max(np.abs(evaluate(fit.coefficients, probe) - truth)) < 0.001
    assert angular_coverage(u) == pytest.approx(1 - 80 / 360, abs=0.04)


def test_local_linear_trend_removes_taper_bias():
    # Points spread unevenly along the skeleton (denser ahead of the slice) on a tapering
    # section: a plain fit is biased towards the ahead radius, the local-linear one is not.
    rng = np.random.default_rng(2)
    u = rng.uniform(-np.pi, np.pi, 2000)
    dt = rng.uniform(-0.002, 0.006, u.size)
    rho = (0.02 + 0.4 * dt) * (1 + 0.05 * np.cos(3 * u))
    plain = fit_section(u, rho, epsilon=1e-6)
    local = fit_section(u, rho, offset=dt, epsilon=1e-6, ridge=0.0)
    assert abs(plain.coefficients[0] - 0.02) > 1e-4
    assert local.coefficients[0] == pytest.approx(0.02, rel=1e-9)
    assert local.slope[0] == pytest.approx(0.4, rel=1e-7)
    assert local.coefficients[1 + 8 + 2] == pytest.approx(0.02 * 0.05, rel=1e-7)


def test_basis_layout():
    basis = fourier_basis(np.array([0.3]), 2)
    np.testing.assert_allclose(basis[0], [1, np.sin(0.3), np.sin(0.6), np.cos(0.3), np.cos(0.6)])


def test_bad_sections():
    with pytest.raises(SectionError, match="points"):
        fit_section(np.zeros(5), np.ones(5))
    with pytest.raises(SectionError, match="finite"):
        fit_section(np.r_[np.nan, np.zeros(40)], np.ones(41))
    u = np.linspace(-np.pi, np.pi, 100)
    with pytest.raises(SectionError, match="non-positive"):
        fit_section(u, -np.ones(100))
