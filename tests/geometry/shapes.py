"""Test shapes outside the method's scope (issue 16 item 10), sampled noise-free-ish.

Each returns points (N, 3) in metres with 0.3 mm noise; none has a single closed,
star-shaped tube as its surface, so a fit must refuse them (or gate them out).
"""

from __future__ import annotations

import numpy as np


def _capsule(rng, n, start, end, radius):
    """Points on the capsule around segment start-end (hemispherical ends), area-weighted."""
    start, end = np.asarray(start, float), np.asarray(end, float)
    axis = end - start
    length = float(np.linalg.norm(axis))
    axis /= length
    side = np.cross(axis, [0.0, 0.0, 1.0] if abs(axis[2]) < 0.9 else [1.0, 0.0, 0.0])
    side /= np.linalg.norm(side)
    other = np.cross(axis, side)
    lateral, spheres = 2 * np.pi * radius * length, 4 * np.pi * radius**2
    n_side = int(n * lateral / (lateral + spheres))
    t = rng.uniform(0, length, n_side)
    th = rng.uniform(0, 2 * np.pi, n_side)
    tube = (
        start
        + t[:, None] * axis
        + radius * (np.cos(th)[:, None] * side + np.sin(th)[:, None] * other)
    )
    d = rng.normal(size=(n - n_side, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    ends = np.where((d @ axis)[:, None] < 0, start, end) + radius * d
    return np.concatenate([tube, ends])


def _inside_capsule(points, start, end, radius):
    start, end = np.asarray(start, float), np.asarray(end, float)
    axis = end - start
    w = np.clip((points - start) @ axis / (axis @ axis), 0.0, 1.0)
    return np.linalg.norm(points - (start + w[:, None] * axis), axis=1) < radius - 1e-9


def l_tube(n: int = 12_000, seed: int = 0, noise: float = 0.0003) -> np.ndarray:
    """An L-shaped tube: 150 mm and 110 mm arms of 15 mm radius joined at a right angle."""
    rng = np.random.default_rng(seed)
    a = ((0.0, 0.0, 0.0), (0.15, 0.0, 0.0))
    b = ((0.15, 0.0, 0.0), (0.15, 0.11, 0.0))
    pa = _capsule(rng, int(n * 0.58), *a, 0.015)
    pb = _capsule(rng, n - pa.shape[0], *b, 0.015)
    points = np.concatenate(
        [pa[~_inside_capsule(pa, *b, 0.015)], pb[~_inside_capsule(pb, *a, 0.015)]]
    )
    return points + rng.normal(scale=noise, size=points.shape)


def closed_torus(n: int = 12_000, seed: int = 0, noise: float = 0.0003) -> np.ndarray:
    """A closed torus: centre-line radius 60 mm, tube radius 15 mm (area-uniform)."""
    rng = np.random.default_rng(seed)
    big, small = 0.06, 0.015
    phi = rng.uniform(0, 2 * np.pi, 4 * n)
    theta = rng.uniform(0, 2 * np.pi, 4 * n)
    # Rejection sampling by the area element (big + small cos theta).
    keep = rng.uniform(0, big + small, 4 * n) < big + small * np.cos(theta)
    phi, theta = phi[keep][:n], theta[keep][:n]
    ring = big + small * np.cos(theta)
    points = np.stack([ring * np.cos(phi), ring * np.sin(phi), small * np.sin(theta)], axis=1)
    return points + rng.normal(scale=noise, size=points.shape)


def open_cone(n: int = 12_000, seed: int = 0, noise: float = 0.0003) -> np.ndarray:
    """An open cone (a funnel shell): apex at x = 0, 45 mm radius at x = 90 mm, no base."""
    rng = np.random.default_rng(seed)
    height, radius = 0.09, 0.045
    x = height * np.sqrt(rng.uniform(0, 1, n))  # area grows linearly with x
    th = rng.uniform(0, 2 * np.pi, n)
    r = radius * x / height
    points = np.stack([x, r * np.cos(th), r * np.sin(th)], axis=1)
    return points + rng.normal(scale=noise, size=points.shape)


def open_cone_distance(points: np.ndarray, height: float = 0.09, radius: float = 0.045):
    """Exact distance (metres) from ``points`` (N, 3) to the :func:`open_cone` surface."""
    x = points[:, 0]
    r = np.hypot(points[:, 1], points[:, 2])
    generator = np.array([height, radius]) / np.hypot(height, radius)
    along = np.clip(x * generator[0] + r * generator[1], 0.0, np.hypot(height, radius))
    return np.hypot(x - along * generator[0], r - along * generator[1])
