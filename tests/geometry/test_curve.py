"""Arc-length skeleton curve and its rotation-minimising frame."""

from __future__ import annotations

import numpy as np
import pytest

from rolling_env.errors import SkeletonError
from rolling_env.geometry.curve import SkeletonCurve, build_curve, rotation_minimising_normals


def _helix(n: int = 400, radius: float = 0.03, pitch: float = 0.02, turns: float = 1.0):
    c = np.hypot(radius, pitch / (2 * np.pi))
    t = np.linspace(0.0, turns * 2 * np.pi * c, n)  # arc length
    phi = t / c
    positions = np.stack([radius * np.cos(phi), radius * np.sin(phi), pitch / (2 * np.pi) * phi], 1)
    tangents = (
        np.stack(
            [-radius * np.sin(phi), radius * np.cos(phi), np.full_like(phi, pitch / (2 * np.pi))], 1
        )
        / c
    )
    return t, positions, tangents


def test_rotation_minimising_frame_on_a_helix():
    t, positions, tangents = _helix()
    first = np.cross(tangents[0], [0.0, 0.0, 1.0])
    first /= np.linalg.norm(first)
    normals = rotation_minimising_normals(positions, tangents, first)
    curve = SkeletonCurve(t, positions, normals)
    probe = np.linspace(0.0, t[-1], 97)
    tangent, normal, binormal = curve.frame(probe)
    np.testing.assert_allclose(np.sum(tangent * normal, 1), 0.0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(binormal, axis=1), 1.0, atol=1e-12)
    # Rotation-minimising: N' has no component along B (no twist about the tangent).
    h = 1e-5
    _, n_plus, _ = curve.frame(probe[1:-1] + h)
    _, n_minus, _ = curve.frame(probe[1:-1] - h)
    twist = np.sum((n_plus - n_minus) / (2 * h) * binormal[1:-1], axis=1)
    curvature = np.linalg.norm(curve.curvature_vector(probe), axis=1)
    assert np.max(np.abs(twist)) < 1e-3 * curvature.max()
    # The helix's Frenet frame twists by its torsion; the RMF must not follow it.
    torsion = (0.02 / (2 * np.pi)) / (0.03**2 + (0.02 / (2 * np.pi)) ** 2)
    assert torsion > 100 * np.max(np.abs(twist))


def test_build_curve_is_arc_length_and_spans_the_cloud():
    rng = np.random.default_rng(0)
    s = np.linspace(0, 0.2, 30)
    path = np.stack([s, 0.1 * (s - 0.1) ** 2, np.zeros_like(s)], 1)[3:-3]  # stops short
    theta = rng.uniform(0, 2 * np.pi, 5000)
    along = rng.uniform(0, 0.2, 5000)
    cloud = np.stack(
        [along, 0.1 * (along - 0.1) ** 2 + 0.01 * np.cos(theta), 0.01 * np.sin(theta)], 1
    )
    curve = build_curve(path, cloud)
    probe = np.linspace(0, curve.length, 200)
    speed = np.linalg.norm(curve.position(probe, 1), axis=1)
    np.testing.assert_allclose(speed, 1.0, atol=2e-3)
    ends = curve.position(np.array([0.0, curve.length]))
    assert ends[0, 0] == pytest.approx(0.0, abs=0.002)
    assert ends[1, 0] == pytest.approx(0.2, abs=0.002)


def test_project_recovers_tube_coordinates():
    t, positions, tangents = _helix(turns=0.5)
    first = np.cross(tangents[0], [0.0, 0.0, 1.0])
    curve = SkeletonCurve(
        t,
        positions,
        rotation_minimising_normals(positions, tangents, first / np.linalg.norm(first)),
    )
    rng = np.random.default_rng(1)
    t_true = rng.uniform(0.1 * t[-1], 0.9 * t[-1], 300)
    u_true = rng.uniform(-np.pi, np.pi, 300)
    rho_true = rng.uniform(0.001, 0.008, 300)
    _, normal, binormal = curve.frame(t_true)
    points = curve.position(t_true) + rho_true[:, None] * (
        np.cos(u_true)[:, None] * normal + np.sin(u_true)[:, None] * binormal
    )
    t_fit, u_fit, rho_fit = curve.project(points)
    np.testing.assert_allclose(t_fit, t_true, atol=1e-8)
    np.testing.assert_allclose(np.angle(np.exp(1j * (u_fit - u_true))), 0.0, atol=1e-7)
    np.testing.assert_allclose(rho_fit, rho_true, atol=1e-9)


def test_degenerate_path():
    with pytest.raises(SkeletonError, match="distinct"):
        build_curve(np.zeros((4, 3)), np.random.default_rng(0).normal(size=(100, 3)))
