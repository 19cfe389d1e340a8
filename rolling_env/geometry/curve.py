"""Smooth arc-length skeleton curve with a rotation-minimising frame (paper Sec. II-B).

The ordered skeleton path is smoothed by cubic smoothing splines (GCV-chosen smoothing,
one per coordinate, over chord length), extended straight along its end tangents to the
object's extent, and re-parameterised by arc length ``t`` in [0, L_s] (metres). A
rotation-minimising frame (double reflection, Wang et al. 2008) carries the section axes
``N`` (u = 0) and ``B = T x N`` (u = pi/2) along the curve without twisting, so the polar
angle of every slice is measured from the same material direction.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import CubicSpline
from scipy.spatial import cKDTree

from rolling_env.errors import SkeletonError
from rolling_env.geometry.smoothing import smoothing_spline

FloatArray = NDArray[np.float64]


class SkeletonCurve:
    """Arc-length parameterised curve ``c(t)`` with frame ``(T, N, B)``, t in [0, length].

    :param t: node arc lengths (M,), strictly increasing from 0 (metres).
    :param positions: node positions (M, 3) (metres).
    :param normals: frame normals ``N`` at the nodes (M, 3), unit, orthogonal to the tangent.
    """

    def __init__(self, t: FloatArray, positions: FloatArray, normals: FloatArray) -> None:
        self.t = np.ascontiguousarray(t, dtype=np.float64)
        self.positions = np.ascontiguousarray(positions, dtype=np.float64)
        self.normals = np.ascontiguousarray(normals, dtype=np.float64)
        self.length = float(self.t[-1])
        self._position = CubicSpline(self.t, self.positions, axis=0)
        self._normal = CubicSpline(self.t, self.normals, axis=0)

    def position(self, t: ArrayLike, dt: int = 0) -> FloatArray:
        """``c(t)`` or its ``dt``-th derivative, shape (..., 3); t clamped to [0, length]."""
        t = np.clip(np.asarray(t, dtype=np.float64), 0.0, self.length)
        return self._position(t, dt)

    def frame(self, t: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Unit tangent ``T``, normal ``N`` and binormal ``B = T x N``, each (..., 3)."""
        t = np.clip(np.asarray(t, dtype=np.float64), 0.0, self.length)
        tangent = self._position(t, 1)
        tangent /= np.linalg.norm(tangent, axis=-1, keepdims=True)
        normal = self._normal(t)
        normal -= np.sum(normal * tangent, axis=-1, keepdims=True) * tangent
        normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
        return tangent, normal, np.cross(tangent, normal)

    def curvature_vector(self, t: FloatArray) -> FloatArray:
        """``dT/dt`` (1/metres), shape (..., 3)."""
        t = np.clip(np.asarray(t, dtype=np.float64), 0.0, self.length)
        d1, d2 = self._position(t, 1), self._position(t, 2)
        speed = np.linalg.norm(d1, axis=-1, keepdims=True)
        tangent = d1 / speed
        return (d2 - np.sum(d2 * tangent, axis=-1, keepdims=True) * tangent) / speed**2

    def frame_derivatives(self, t: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Exact t-derivatives (orders 0-2) of ``c``, ``N`` and ``B`` as :meth:`frame` builds them.

        ``T = c'/|c'|``, ``N = w/|w|`` with ``w = m - (m . T) T`` (``m`` the normal spline) and
        ``B = T x N``, differentiated analytically from the splines (no finite differences),
        so they are the derivatives of :meth:`position` and :meth:`frame` themselves (not
        of an ideal rotation-minimising frame). ``t`` is clamped to [0, length] as there.

        :param t: arc length (metres), any shape (...).
        :return: ``position``, ``normal``, ``binormal``, each (..., 3, 3): index ``[..., k, :]``
            is the k-th derivative in t (units m^(1-k) for position, m^-k for the frame).
        """
        t = np.clip(np.asarray(t, dtype=np.float64), 0.0, self.length)
        c = [self._position(t, k) for k in range(4)]
        m = [self._normal(t, k) for k in range(3)]
        tangent = _unit_jet(c[1], c[2], c[3])
        w = _reject_jet(m, tangent)
        normal = _unit_jet(*w)
        binormal = _cross_jet(tangent, normal)
        return np.stack(c[:3], axis=-2), np.stack(normal, axis=-2), np.stack(binormal, axis=-2)

    def spline_tables(self) -> tuple[FloatArray, FloatArray]:
        """Piecewise-cubic coefficients of the position and normal splines, for compiled code.

        :return: ``breaks`` (M,) in metres (``self.t``) and ``coefficients`` (4, M - 1, 6):
            ``coefficients[k, i, :3]`` (position) and ``[k, i, 3:]`` (normal spline ``m``)
            multiply ``(t - breaks[i]) ** (3 - k)`` (scipy's PPoly layout).
        """
        coefficients = np.concatenate([self._position.c, self._normal.c], axis=-1)
        return self.t.copy(), np.ascontiguousarray(coefficients, dtype=np.float64)

    def project(self, points: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Foot parameter and polar section coordinates of ``points`` (N, 3).

        :return: ``t`` (N,) of the closest curve point (metres, clamped to the ends), the
            polar angle ``u`` (N,) measured from ``N`` towards ``B`` (radians) and the
            distance ``rho`` (N,) from the curve in the normal plane (metres).
        """
        # Seed from nodes ~0.2 mm apart (at most 4096), then refine by Newton steps.
        n_seeds = int(np.clip(self.length / 2e-4, 256, 4096))
        dense_t = np.linspace(0.0, self.length, n_seeds)
        t = dense_t[cKDTree(self.position(dense_t)).query(points)[1]]
        for _ in range(2):  # Newton steps on (p - c(t)) . c'(t) = 0 (seeds are 0.2 mm apart)
            offset = points - self.position(t)
            d1, d2 = self.position(t, 1), self.position(t, 2)
            g = np.sum(offset * d1, axis=1)
            h = np.sum(d1 * d1, axis=1) - np.sum(offset * d2, axis=1)
            t = np.clip(t + g / np.where(h > 1e-12, h, 1.0), 0.0, self.length)
        offset = points - self.position(t)
        _, normal, binormal = self.frame(t)
        x = np.sum(offset * normal, axis=1)
        y = np.sum(offset * binormal, axis=1)
        return t, np.arctan2(y, x), np.hypot(x, y)

    def crop(self, t_start: float, t_end: float) -> SkeletonCurve:
        """The piece over [t_start, t_end], re-parameterised to start at t = 0."""
        t_start, t_end = max(0.0, float(t_start)), min(self.length, float(t_end))
        if not t_end > t_start:
            raise SkeletonError(f"cannot crop the skeleton curve to [{t_start}, {t_end}]")
        t = np.linspace(t_start, t_end, self.t.size)
        _, normal, _ = self.frame(t)
        return SkeletonCurve(t - t_start, self.position(t), normal)

    def arrays(self) -> dict[str, FloatArray]:
        """The node arrays, for saving (see :meth:`from_arrays`)."""
        return {"curve_t": self.t, "curve_positions": self.positions, "curve_normals": self.normals}

    @classmethod
    def from_arrays(cls, arrays: dict[str, FloatArray]) -> SkeletonCurve:
        """Inverse of :meth:`arrays`."""
        return cls(arrays["curve_t"], arrays["curve_positions"], arrays["curve_normals"])


def _dot(a: FloatArray, b: FloatArray) -> FloatArray:
    return np.sum(a * b, axis=-1, keepdims=True)


def _unit_jet(w: FloatArray, w1: FloatArray, w2: FloatArray) -> list[FloatArray]:
    """``n = w/|w|`` and its first two derivatives from those of ``w`` (each (..., 3))."""
    rho = np.sqrt(_dot(w, w))
    n = w / rho
    rho1 = _dot(n, w1)
    n1 = (w1 - n * rho1) / rho
    rho2 = _dot(n1, w1) + _dot(n, w2)
    n2 = (w2 - 2.0 * n1 * rho1 - n * rho2) / rho
    return [n, n1, n2]


def _reject_jet(m: list[FloatArray], tangent: list[FloatArray]) -> list[FloatArray]:
    """``w = m - (m . T) T`` and its first two derivatives."""
    (m0, m1, m2), (t0, t1, t2) = m, tangent
    p0 = _dot(m0, t0)
    p1 = _dot(m1, t0) + _dot(m0, t1)
    p2 = _dot(m2, t0) + 2.0 * _dot(m1, t1) + _dot(m0, t2)
    return [m0 - p0 * t0, m1 - p1 * t0 - p0 * t1, m2 - p2 * t0 - 2.0 * p1 * t1 - p0 * t2]


def _cross_jet(a: list[FloatArray], b: list[FloatArray]) -> list[FloatArray]:
    """``a x b`` and its first two derivatives."""
    return [
        np.cross(a[0], b[0]),
        np.cross(a[1], b[0]) + np.cross(a[0], b[1]),
        np.cross(a[2], b[0]) + 2.0 * np.cross(a[1], b[1]) + np.cross(a[0], b[2]),
    ]


def rotation_minimising_normals(
    positions: FloatArray, tangents: FloatArray, first_normal: FloatArray
) -> FloatArray:
    """Double-reflection rotation-minimising frame (Wang, Jüttler, Zheng & Liu 2008).

    :param positions: (M, 3) curve nodes; ``tangents`` (M, 3) unit tangents.
    :param first_normal: unit vector orthogonal to ``tangents[0]``.
    :return: normals (M, 3).
    """
    normals = np.empty_like(positions)
    normals[0] = first_normal
    for i in range(positions.shape[0] - 1):
        v1 = positions[i + 1] - positions[i]
        c1 = v1 @ v1
        r_l = normals[i] - (2.0 / c1) * (v1 @ normals[i]) * v1
        t_l = tangents[i] - (2.0 / c1) * (v1 @ tangents[i]) * v1
        v2 = tangents[i + 1] - t_l
        c2 = v2 @ v2
        r_next = r_l - (2.0 / c2) * (v2 @ r_l) * v2 if c2 > 1e-30 else r_l
        r_next -= (r_next @ tangents[i + 1]) * tangents[i + 1]
        normals[i + 1] = r_next / np.linalg.norm(r_next)
    return normals


def _reference_normal(
    curve_points: FloatArray, cloud: FloatArray, tangent: FloatArray
) -> FloatArray:
    """Pose-covariant u = 0 direction at the curve's start, orthogonal to ``tangent``.

    The bend direction of the curve (chord to mid-curve) where the curve is visibly bent,
    otherwise the cloud's second principal axis; the sign is fixed by the third moment of
    the cloud along it, so it moves with the object under rigid motions.
    """
    chord_mid = 0.5 * (curve_points[0] + curve_points[-1])
    sag = curve_points[len(curve_points) // 2] - chord_mid
    length = np.linalg.norm(curve_points[-1] - curve_points[0])
    candidate = sag - (sag @ tangent) * tangent
    if np.linalg.norm(candidate) > 0.02 * length:
        return candidate / np.linalg.norm(candidate)
    centred = cloud - cloud.mean(axis=0)
    _, _, axes = np.linalg.svd(centred[:: max(1, len(cloud) // 20000)], full_matrices=False)
    for axis in axes[1:]:
        candidate = axis - (axis @ tangent) * tangent
        if np.linalg.norm(candidate) > 0.3:
            break
    candidate /= np.linalg.norm(candidate)
    skew = np.mean((centred @ candidate) ** 3)
    return candidate if skew >= 0 else -candidate


def build_curve(
    path: FloatArray,
    cloud: FloatArray,
    n_nodes: int = 400,
    smoothing: float | None = None,
    trim: float = 0.0,
    tangent_span: float = 0.0,
) -> SkeletonCurve:
    """Smooth an ordered skeleton path into an arc-length curve spanning the whole object.

    :param path: ordered skeleton vertices (P, 3), P >= 2 (metres).
    :param cloud: the cleaned cloud (N, 3), used to extend the curve to the object's ends.
    :param n_nodes: number of arc-length nodes of the result.
    :param smoothing: smoothing-spline ``lam`` for the path scaled to unit length (None:
        generalised cross-validation per coordinate).
    :param trim: drop path vertices within ``trim`` section radii (median cloud-to-path
        distance) of either end before smoothing (0: keep all).
    :param tangent_span: the straight end extensions follow the chord over this many
        section radii at each end (0: the end tangent itself); a longer chord keeps a noisy
        end of the path from tilting a long extension.
    :raises SkeletonError: fewer than two distinct path vertices.
    """
    keep = np.concatenate([[True], np.linalg.norm(np.diff(path, axis=0), axis=1) > 0])
    # Section radii are medians: an even subset of a large cloud estimates them as well.
    probe = cloud[:: max(1, cloud.shape[0] // 20_000)]
    path = path[keep]
    if path.shape[0] < 2:
        raise SkeletonError(f"the skeleton path has {path.shape[0]} distinct vertex; need 2")
    chord = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    if trim > 0:
        # Contraction is unreliable within about one section radius of the ends (caps, open
        # boundaries): drop those vertices and let the straight extension cover the ends.
        radius = float(np.median(cKDTree(path).query(probe)[0]))
        inner = (chord >= trim * radius) & (chord <= chord[-1] - trim * radius)
        if np.count_nonzero(inner) >= max(5, path.shape[0] // 2):
            path = path[inner]
            chord = chord[inner] - chord[inner][0]
    s = np.linspace(0.0, chord[-1], 2000)
    if path.shape[0] >= 5:
        dense = smoothing_spline(chord, path, lam=smoothing)(s)
    else:
        dense = np.stack([np.interp(s, chord, path[:, k]) for k in range(3)], axis=1)

    # Extend straight along the end tangents to the farthest cloud point beyond each end
    # (within a few section radii of the tangent line).
    radius = float(np.median(cKDTree(dense).query(probe)[0]))
    pieces = [dense]
    span = int(np.clip(tangent_span * radius / max(chord[-1], 1e-12) * dense.shape[0], 5, 500))
    for end in (0, -1):
        inner = dense[span] if end == 0 else dense[-1 - span]
        outward = dense[end] - inner
        outward /= np.linalg.norm(outward)
        offset = cloud - dense[end]
        along = offset @ outward
        across = np.linalg.norm(offset - along[:, None] * outward, axis=1)
        beyond = along[(along > 0) & (across < 3.0 * radius)]
        reach = float(beyond.max()) if beyond.size else 0.0
        if reach > 0:
            steps = np.linspace(0.0, reach, max(2, int(np.ceil(reach / (chord[-1] / 2000))) + 1))[
                1:
            ]
            extension = dense[end] + steps[:, None] * outward
            pieces.insert(
                0 if end == 0 else len(pieces), extension[::-1] if end == 0 else extension
            )
    dense = np.concatenate(pieces)
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(dense, axis=0), axis=1))])
    t = np.linspace(0.0, arc[-1], n_nodes)
    positions = np.stack([np.interp(t, arc, dense[:, k]) for k in range(3)], axis=1)
    # One arc-length correction pass on the interpolating spline itself.
    interp = CubicSpline(t, positions, axis=0)
    fine = np.linspace(0.0, arc[-1], 8 * n_nodes)
    fine_arc = np.concatenate(
        [[0.0], np.cumsum(np.linalg.norm(np.diff(interp(fine), axis=0), axis=1))]
    )
    t = np.linspace(0.0, fine_arc[-1], n_nodes)
    positions = interp(np.interp(t, fine_arc, fine))
    tangents = CubicSpline(t, positions, axis=0)(t, 1)
    tangents /= np.linalg.norm(tangents, axis=1, keepdims=True)
    first = _reference_normal(positions, cloud, tangents[0])
    normals = rotation_minimising_normals(positions, tangents, first)
    return SkeletonCurve(t, positions, normals)
