"""Shared fixtures of the env tests: small analytic surfaces (no fitting needed)."""

from __future__ import annotations

import numpy as np
import pytest

from rolling_env.surfaces import FourierSurface


def convex_prism() -> FourierSurface:
    """A convex, non-circular prism (metres): 15 cm long, ~2 cm radius."""
    return FourierSurface.extrusion(
        0.02, a=[0.002, 0.001], b=[0.001], length=0.15, v_range=(0.2, 2.9)
    )


def peanut_prism() -> FourierSurface:
    """A prism with concave flanks (curvature radius ~1.3 cm there)."""
    return FourierSurface.extrusion(0.02, b=[0.0, 0.006], length=0.12, v_range=(0.1, 3.0))


def tapered_surface() -> FourierSurface:
    """A section that varies along v (a cone-like taper with an elliptic section)."""
    n = 2
    coefficients = np.zeros((4, 1, 2 * n + 1))
    coefficients[3, 0, 0] = 0.025  # a_0 at v = 0
    coefficients[2, 0, 0] = -0.004  # d a_0 / dv
    coefficients[3, 0, 1 + n + 1] = 0.003  # b_2: elliptic section
    return FourierSurface(np.array([0.0, np.pi]), coefficients, alpha=0.05, v_range=(0.1, 3.0))


@pytest.fixture
def prism() -> FourierSurface:
    return convex_prism()


@pytest.fixture
def peanut() -> FourierSurface:
    return peanut_prism()


@pytest.fixture
def taper() -> FourierSurface:
    return tapered_surface()
