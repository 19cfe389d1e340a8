"""Analytic test surfaces for the exact model: a bent torus segment and a tapered cone."""

from __future__ import annotations

import numpy as np

from rolling_env.geometry import FittedSurface
from rolling_env.geometry.curve import SkeletonCurve
from rolling_env.surfaces import FourierSurface


def torus_segment(
    rho: float = 0.12, length: float = 0.2, a0: float = 0.02, b2: float = 0.0, nodes: int = 2001
) -> FittedSurface:
    """Section ``a0 + b2 cos 2u`` along the circular arc ``rho (1 - cos s, 0, sin s)``,
    ``s = t / rho``; ``N`` points to the arc's centre (u = 0 is the inner side)."""
    t = np.linspace(0.0, length, nodes)
    theta = t / rho
    positions = np.stack([rho * (1 - np.cos(theta)), 0 * t, rho * np.sin(theta)], axis=1)
    normals = np.stack([np.cos(theta), 0 * t, -np.sin(theta)], axis=1)
    coefficients = np.zeros((4, 1, 5))
    coefficients[3, 0, 0], coefficients[3, 0, 4] = a0, b2
    curve = SkeletonCurve(t, positions, normals)
    return FittedSurface([0.0, np.pi], coefficients, length / np.pi, (0.05, 3.09), curve)


def torus_derivatives(surface: FittedSurface, rho: float, a0: float, b2: float, u, v):
    """Analytic ``X_u, X_v, X_uu, X_uv, X_vv`` of :func:`torus_segment` (ideal circle)."""
    alpha = surface.alpha
    lam = alpha / rho  # d theta / dv
    theta = lam * v
    c, s = np.cos(theta)[..., None], np.sin(theta)[..., None]
    tangent = np.concatenate([s, 0 * s, c], axis=-1)
    normal = np.concatenate([c, 0 * c, -s], axis=-1)
    binormal = np.broadcast_to([0.0, 1.0, 0.0], tangent.shape)
    r = (a0 + b2 * np.cos(2 * u))[..., None]
    r_u = (-2 * b2 * np.sin(2 * u))[..., None]
    r_uu = (-4 * b2 * np.cos(2 * u))[..., None]
    cu, su = np.cos(u)[..., None], np.sin(u)[..., None]
    e, e_u = cu * normal + su * binormal, -su * normal + cu * binormal
    return (
        r_u * e + r * e_u,
        (alpha - lam * r * cu) * tangent,
        (r_uu - r) * e + 2 * r_u * e_u,
        -lam * (r_u * cu - r * su) * tangent,
        lam * (alpha - lam * r * cu) * normal,
    )


def cone(
    a: float = 0.012, b: float = 0.004, ellipticity: float = 0.002, length: float = 0.15
) -> FourierSurface:
    """Tapered section ``R = a + b v + ellipticity cos 2u`` on a straight skeleton."""
    coefficients = np.zeros((4, 1, 5))
    coefficients[2, 0, 0], coefficients[3, 0, 0] = b, a
    coefficients[3, 0, 4] = ellipticity
    return FourierSurface([0.0, np.pi], coefficients, length / np.pi, (0.1, 3.0))
