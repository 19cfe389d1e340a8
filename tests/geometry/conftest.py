"""Shared, session-scoped fits for the geometry tests (kept small for the test budget)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rolling_env.geometry import fit_surface
from rolling_env.geometry.objects import BuiltinObject, TubeShape, builtin_object

N_POINTS = 10_000
YCB_BANANA = (
    Path(__file__).resolve().parents[2].parent
    / "shared"
    / "data"
    / "ycb_banana"
    / "banana_scan.obj"
)


def elliptic_radius(a: float, b: float):
    """Polar radius of an ellipse with semi-axes a (theta = 0) and b, for TubeShape."""

    def radius(s: np.ndarray, theta: np.ndarray) -> np.ndarray:
        return a * b / np.sqrt((b * np.cos(theta)) ** 2 + (a * np.sin(theta)) ** 2) + 0.0 * s

    return radius


CYLINDER = TubeShape("cylinder", 0.2, np.inf, lambda s, th: 0.02 + 0.0 * s * th)
ELLIPTIC_CYLINDER = TubeShape("elliptic", 0.2, np.inf, elliptic_radius(0.025, 0.015))
TORUS_SEGMENT = TubeShape("torus", 0.25, 0.12, elliptic_radius(0.02, 0.014))


@pytest.fixture(scope="session")
def builtin_fits() -> dict[str, tuple[BuiltinObject, object]]:
    """Each built-in object (0.5 mm noise, outliers, uneven density) and its fitted surface."""
    fits = {}
    for name in ("carrot", "banana", "egg"):
        obj = builtin_object(name, n_points=N_POINTS)
        fits[name] = (obj, fit_surface(obj.points, source=name))
    return fits


@pytest.fixture(scope="session")
def banana_fit(builtin_fits):
    return builtin_fits["banana"]


def surface_mesh(surface, n_u: int = 128, n_v: int = 128) -> tuple[np.ndarray, np.ndarray]:
    """Triangle mesh (vertices, triangles) of a fitted surface over its valid v range."""
    vertices = surface.sample(n_u, n_v).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(n_v - 1), np.arange(n_u), indexing="ij")
    j1 = (j + 1) % n_u
    a, b, c, d = i * n_u + j, i * n_u + j1, (i + 1) * n_u + j, (i + 1) * n_u + j1
    triangles = np.concatenate([np.stack([a, c, d], -1), np.stack([a, d, b], -1)]).reshape(-1, 3)
    return vertices, triangles
