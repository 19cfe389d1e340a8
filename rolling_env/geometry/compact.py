"""A compact star-shaped body as an atlas of six radial charts (issue 24).

A box with rounded edges, a short can or a fruit has no curve skeleton, so it cannot be a
tube. Seen from a centre ``c`` from which it is star-shaped, its surface is ``X(d) = c +
r(d) d`` over the sphere of directions ``d``. :func:`fit_compact` fits it in four steps:

1. **Centre** (:func:`find_centre`): start at the centroid of the convex hull (robust to
   the scan's density and holes), orient point normals away from it, then move ``c`` to
   maximise the 1 % quantile of ``cos`` of the angle between each ray ``p - c`` and the
   point's normal (Nelder-Mead): the centre from which the surface is seen most head-on.
2. **Cube-sphere faces**: six :class:`~rolling_env.atlas.radial.RadialChart` with the
   axes ``+-f_i`` of the cloud's principal frame. Each face ``f`` has its own gnomonic
   coordinates ``alpha_f = (w . e1_f) / (w . t_f)``, ``beta_f = (w . e2_f) / (w . t_f)``
   (functions of any ``w`` along ``d``); a face owns the square ``|alpha|, |beta| <= 1``.
3. **One radius for all faces** (:class:`BlendedRadius`): on each face a penalised tensor
   B-spline ``S_f(alpha, beta)`` (:func:`~.cap_spline.fit_spline_radius`) is fitted to
   the points of its square widened to ``blend_outer`` (plus ``fit_pad``), and

       r(w) = sum_f phi_f(w) S_f(alpha_f, beta_f) / sum_f phi_f(w),
       phi_f = h(alpha_f) h(beta_f)  (w . t_f > 0),

   with ``h`` the C^2 quintic step from 1 at ``|x| <= blend_inner`` to 0 at ``|x| >=
   blend_outer``. As ``blend_inner >= 1`` the owner of every direction has weight 1, so
   the denominator is >= 1. ``r`` is one C^2 function of the direction, homogeneous of
   degree 0 in ``w``; every chart evaluates the same ``r`` (:class:`FaceRadius`: ``r(a, b)
   = r(t + a e1 + b e2)``, ``r_a = grad r . e1``, ``r_ab = e1^T H e2``), so two charts
   give the same point, normal and curvature at a shared direction: transitions are exact.
   The gradient and Hessian in ``w`` follow from the chain rule through the projective maps
   ``alpha_f(w)`` (``grad alpha = (e1 - alpha t) / (w . t)``, ``H alpha = -(grad alpha
   t^T + t grad alpha^T) / (w . t)``) and the quotient rule.
4. **Checks** (:func:`compact_quality`): the body must be star-shaped from ``c``: the
   fitted surface's normal makes less than ``max_graze_deg`` with the ray everywhere, and
   the points do not lie on two layers along the same rays (a bowl, an undercut); and the
   fit must explain the points (the neighbour-averaged residual's p95, noise removed as in
   the cap gate, at most ``max_error_p95``). A failure raises
   :class:`~rolling_env.errors.NotStarShapedError` or
   :class:`~rolling_env.errors.FitQualityError` naming the measured figures.

The sphere rolls over the rounded edges: the most concave principal curvature of the fit
is reported (``max_sphere_radius``: the largest ``R_s`` with ``1 + R_s k > 0`` over the
fitted surface; infinite on a convex fit).

Lengths in metres, angles in degrees where the name says ``_deg``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import minimize
from scipy.spatial import ConvexHull, QhullError, cKDTree

from rolling_env.atlas.atlas import Atlas
from rolling_env.atlas.radial import RadialChart
from rolling_env.errors import (
    DegenerateCloudError,
    FitQualityError,
    GeometryError,
    NotStarShapedError,
)
from rolling_env.geometry.cap_quality import SMOOTHING_NEIGHBOURS, layers
from rolling_env.geometry.cap_spline import SplineRadius, fit_spline_radius
from rolling_env.geometry.cleaning import clean_points, estimate_noise

FloatArray = NDArray[np.float64]

COMPACT_OPTIONS: dict[str, Any] = {
    "blend_inner": 1.0,
    "blend_outer": 1.35,
    "fit_pad": 0.12,
    "max_angle_deg": 63.0,
    "spline_bases": None,
    "smoothing": None,
    "max_graze_deg": 80.0,
    "max_layered": 0.01,
    "max_error_p95": 1e-3,
    "centre_quantile": 0.01,
    "enter_margin": 0.05,
    "leave_margin": 0.02,
    "grid": 41,
}
"""Options of :func:`fit_compact`: the blend bounds (gnomonic half-widths of a face's own
square and of its blend), ``fit_pad`` (extra half-width of the points fitted per face),
the charts' trusted cone ``max_angle_deg`` (the cube corners lie at 54.7 degrees from
three axes, so every direction is at least 8 degrees inside some chart), ``spline_bases``
(None: :func:`face_bases`), ``smoothing`` (None: each face's relative spline smoothing
chosen on held-out points, the most accurate; a fixed value from
:data:`~.cap_spline.LAMBDA_LADDER` trades accuracy for a smoother surface that admits a
larger sphere, see ``benchmarks/results/compact.md``), the star-shapedness gates
``max_graze_deg`` (the shared gelatin box's scanned edges, about 0.7 mm radius, are met
at up to 75 degrees where the spline rounds them; a closed hollow bowl layers long
before) and ``max_layered`` (fraction of the points on two layers), the accuracy gate
``max_error_p95`` (metres), the quantile of the centre search, the hysteresis margins as
fractions of the smallest radius, and the grid per face side of the checks."""


def face_bases(n_points: int) -> int:
    """Spline bases per axis of a face fitted to ``n_points`` points: about 1.5 points per
    basis, between 24 and 90 (at 20k points about 65: knots 1.4 mm apart at 45 mm, fine
    enough for a 2 mm edge; see ``benchmarks/results/compact.md``)."""
    return int(np.clip(round(math.sqrt(n_points / 1.5)), 24, 90))


def _step(x: FloatArray, inner: float, outer: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``h(x)``, ``h'``, ``h''``: 1 for ``|x| <= inner``, 0 for ``|x| >= outer``, the C^2
    quintic ``1 - (10 s^3 - 15 s^4 + 6 s^5)`` of ``s = (|x| - inner) / (outer - inner)``."""
    width = outer - inner
    s = np.clip((np.abs(x) - inner) / width, 0.0, 1.0)
    sign = np.sign(x)
    h = 1.0 - s**3 * (10.0 - 15.0 * s + 6.0 * s * s)
    dh = -30.0 * s * s * (1.0 - s) ** 2 / width * sign
    ddh = -60.0 * s * (1.0 - s) * (1.0 - 2.0 * s) / width**2
    return h, dh, ddh


def _chain(
    jet: tuple[FloatArray, ...], ga: FloatArray, gb: FloatArray, ha: FloatArray, hb: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Value (N,), gradient (N, 3) and Hessian (N, 3, 3) in ``w`` of ``F(alpha, beta)``
    from its jet ``F, F_a, F_b, F_aa, F_ab, F_bb`` and ``alpha``'s, ``beta``'s gradients
    ``ga``, ``gb`` (N, 3) and Hessians ``ha``, ``hb`` (N, 3, 3)."""
    f, fa, fb, faa, fab, fbb = jet
    grad = fa[:, None] * ga + fb[:, None] * gb
    outer_ab = ga[:, :, None] * gb[:, None, :]
    hess = (
        faa[:, None, None] * ga[:, :, None] * ga[:, None, :]
        + fab[:, None, None] * (outer_ab + outer_ab.transpose(0, 2, 1))
        + fbb[:, None, None] * gb[:, :, None] * gb[:, None, :]
        + fa[:, None, None] * ha
        + fb[:, None, None] * hb
    )
    return f, grad, hess


@dataclass(frozen=True)
class BlendedRadius:
    """``r(w)``: the face splines blended into one radius over all directions (module doc).

    :param frames: (F, 3, 3) rows ``e1, e2, t`` of each face.
    :param splines: one :class:`~.cap_spline.SplineRadius` per face, in its gnomonic
        coordinates (metres).
    :param inner, outer: the blend bounds (gnomonic half-widths).
    """

    frames: FloatArray
    splines: tuple[SplineRadius, ...]
    inner: float
    outer: float

    def evaluate(self, w: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``r`` (N,), its gradient (N, 3) and Hessian (N, 3, 3) in ``w`` at ``w`` (N, 3)
        (any non-zero vectors along the directions; metres, metres per unit of ``w``)."""
        w = np.atleast_2d(np.asarray(w, dtype=float))
        n = w.shape[0]
        num = [np.zeros(n), np.zeros((n, 3)), np.zeros((n, 3, 3))]
        den = [np.zeros(n), np.zeros((n, 3)), np.zeros((n, 3, 3))]
        local = np.einsum("nj,fij->fni", w, self.frames)  # (F, N, 3): each face's coordinates
        q = local[..., 2]
        positive = np.where(q > 0, q, 1.0)
        alpha, beta = local[..., 0] / positive, local[..., 1] / positive
        inside = (q > 0) & (np.abs(alpha) < self.outer) & (np.abs(beta) < self.outer)
        for f in np.flatnonzero(inside.any(axis=1)):
            e1, e2, t = self.frames[f]
            spline = self.splines[f]
            held = np.flatnonzero(inside[f])
            a, b, qq = alpha[f, held], beta[f, held], q[f, held]
            ga = (e1 - a[:, None] * t) / qq[:, None]
            gb = (e2 - b[:, None] * t) / qq[:, None]
            ha = -(ga[:, :, None] * t + t[:, None] * ga[:, None, :]) / qq[:, None, None]
            hb = -(gb[:, :, None] * t + t[:, None] * gb[:, None, :]) / qq[:, None, None]
            s, s_g, s_h = _chain(spline.jet(a, b), ga, gb, ha, hb)
            ua, dua, ddua = _step(a, self.inner, self.outer)
            ub, dub, ddub = _step(b, self.inner, self.outer)
            weight = (ua * ub, dua * ub, ua * dub, ddua * ub, dua * dub, ua * ddub)
            p, p_g, p_h = _chain(weight, ga, gb, ha, hb)
            cross = p_g[:, :, None] * s_g[:, None, :]
            num[0][held] += p * s
            num[1][held] += p[:, None] * s_g + s[:, None] * p_g
            num[2][held] += (
                p[:, None, None] * s_h + s[:, None, None] * p_h + cross + cross.transpose(0, 2, 1)
            )
            den[0][held] += p
            den[1][held] += p_g
            den[2][held] += p_h
        if np.any(den[0] <= 0.0):
            raise GeometryError("a direction is held by no face of the compact fit (zero weight)")
        d = den[0]
        r = num[0] / d
        grad = (num[1] - r[:, None] * den[1]) / d[:, None]
        cross = grad[:, :, None] * den[1][:, None, :]
        hess = (num[2] - r[:, None, None] * den[2] - cross - cross.transpose(0, 2, 1)) / d[
            :, None, None
        ]
        return r, grad, hess

    def radius(self, directions: ArrayLike) -> FloatArray:
        """``r`` (N,) along ``directions`` (N, 3) (metres)."""
        return self.evaluate(directions)[0]


class FaceRadius:
    """One chart's :class:`~rolling_env.atlas.radial.RadialFunction` of a
    :class:`BlendedRadius`: ``r(a, b) = r(w)`` with ``w = t + a e1 + b e2`` (bound to the
    chart's frame by :meth:`bind`)."""

    def __init__(self, blended: BlendedRadius | None = None) -> None:
        self.blended = blended
        self.frame: FloatArray | None = None

    def bind(self, frame: FloatArray, blended: BlendedRadius | None = None) -> None:
        """Use the chart frame ``frame`` (3, 3) (rows ``e1, e2, t``) and, if given, the
        blended radius."""
        self.frame = np.asarray(frame, dtype=float)
        if blended is not None:
            self.blended = blended

    def jet(
        self, a: FloatArray, b: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
        """``r, r_a, r_b, r_aa, r_ab, r_bb`` at broadcast ``a``, ``b`` (metres)."""
        if self.frame is None or self.blended is None:
            raise GeometryError("FaceRadius.jet before bind(frame, blended)")
        a, b = np.broadcast_arrays(np.asarray(a, dtype=float), np.asarray(b, dtype=float))
        shape = a.shape
        e1, e2, t = self.frame
        w = t + a.reshape(-1, 1) * e1 + b.reshape(-1, 1) * e2
        r, g, h = self.blended.evaluate(w)
        he1, he2 = h @ e1, h @ e2
        return (
            r.reshape(shape), (g @ e1).reshape(shape), (g @ e2).reshape(shape),
            (he1 @ e1).reshape(shape), (he1 @ e2).reshape(shape), (he2 @ e2).reshape(shape),
        )  # fmt: skip


@dataclass
class CompactQuality:
    """The fit's own measurements against its points (lengths in metres).

    :ivar noise: estimated sensor noise std; ``residual_rms``, ``residual_p95`` the raw
        point-to-surface distances.
    :ivar error_mean: mean |residual| averaged over 32 neighbours; ``error_p95`` its p95
        less the noise's share (as the cap gate, :mod:`.cap_quality`).
    :ivar max_graze_deg: the largest angle between a ray from the centre and the fitted
        surface's normal (over a grid of every face).
    :ivar layered: fraction of the points on two layers along the same rays.
    :ivar max_sphere_radius: the largest sphere radius with ``1 + R_s k > 0`` on the fit
        (``inf`` where the fit is convex everywhere); ``min_curvature`` the most concave
        principal curvature (1/m, negative where concave).
    :ivar max_curvature: the largest principal curvature (1/m): the sharpest rounded edge.
    """

    noise: float
    residual_rms: float
    residual_p95: float
    error_mean: float
    error_p95: float
    max_graze_deg: float
    layered: float
    min_curvature: float
    max_curvature: float
    max_sphere_radius: float


@dataclass
class CompactFit:
    """A compact body fitted as a radial atlas.

    :ivar atlas: the six-chart :class:`~rolling_env.atlas.Atlas` (names ``+x``, ``-x``,
        ``+y``, ... of the principal frame).
    :ivar centre: (3,) the centre (metres); ``frame`` (3, 3) rows the principal axes.
    :ivar radius: the :class:`BlendedRadius` every chart evaluates.
    :ivar smoothing: the relative spline smoothing chosen per face; ``bases`` per axis.
    :ivar quality: :class:`CompactQuality`; ``timings`` seconds per stage.
    :ivar centre_score: the 1 % quantile of ``cos`` (ray, point normal) at the centre.
    :ivar n_points: points fitted (after clean-up).
    """

    atlas: Atlas
    centre: FloatArray
    frame: FloatArray
    radius: BlendedRadius
    smoothing: list[float]
    bases: int
    quality: CompactQuality | None
    centre_score: float
    n_points: int
    timings: dict[str, float] = field(default_factory=dict)
    options: dict[str, Any] = field(default_factory=dict)

    def surface_points(self, directions: ArrayLike) -> FloatArray:
        """``c + r(d) d`` (N, 3) of unit ``directions`` (N, 3), metres."""
        d = np.asarray(directions, dtype=float)
        d = d / np.linalg.norm(d, axis=-1, keepdims=True)
        return self.centre + self.radius.radius(d)[:, None] * d

    def mesh(self, n: int = 120) -> tuple[FloatArray, NDArray[np.int64]]:
        """A triangulation of the fitted surface: each face's own square ``|a|, |b| <= 1``
        on an ``n`` x ``n`` grid (vertices (6 (n+1)^2, 3), faces (12 n^2, 3)); shared
        edges coincide to rounding, as all charts evaluate the same radius."""
        s = np.linspace(-1.0, 1.0, n + 1)
        a, b = np.meshgrid(s, s, indexing="ij")
        vertices, faces = [], []
        for k, chart in enumerate(self.atlas.charts):
            vertices.append(chart.embedding_derivatives(a.ravel(), b.ravel()).x)
            index = k * (n + 1) ** 2 + np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
            p, q, r, u = index[:-1, :-1], index[1:, :-1], index[:-1, 1:], index[1:, 1:]
            faces.append(
                np.concatenate([np.stack([p, q, u], -1), np.stack([p, u, r], -1)]).reshape(-1, 3)
            )
        return np.concatenate(vertices), np.concatenate(faces).astype(np.int64)


def hull_centroid(points: FloatArray) -> FloatArray:
    """The centroid (3,) of the convex hull's volume (metres).

    :raises DegenerateCloudError: the hull has no volume (a flat or collinear cloud).
    """
    try:
        hull = ConvexHull(points)
    except QhullError as exc:
        raise DegenerateCloudError(f"the cloud has no convex hull with volume: {exc}") from None
    apex = points[hull.vertices].mean(axis=0)
    tri = points[hull.simplices]
    volume = (
        np.abs(
            np.einsum("ij,ij->i", tri[:, 0] - apex, np.cross(tri[:, 1] - apex, tri[:, 2] - apex))
        )
        / 6.0
    )
    if volume.sum() <= 0.0:
        raise DegenerateCloudError("the cloud's convex hull has no volume")
    centres = (tri.sum(axis=1) + apex) / 4.0
    return np.asarray((volume[:, None] * centres).sum(axis=0) / volume.sum())


def find_centre(
    points: FloatArray, quantile: float = 0.01, n_probe: int = 5000, seed: int = 0
) -> tuple[FloatArray, float]:
    """The centre from which the cloud's surface is seen most head-on (module doc, step 1).

    :param points: (N, 3) metres; ``quantile`` of the ray-normal cosines maximised.
    :return: the centre (3,) and that quantile there.
    """
    start = hull_centroid(points)
    rng = np.random.default_rng(seed)
    probe = points[rng.choice(points.shape[0], min(n_probe, points.shape[0]), replace=False)]
    normals = _probe_normals(points, probe)
    flip = np.sum((probe - start) * normals, axis=1) < 0
    normals[flip] *= -1.0

    def score(c: FloatArray) -> float:
        ray = probe - c
        cos = np.sum(ray * normals, axis=1) / np.linalg.norm(ray, axis=1)
        return float(np.quantile(cos, quantile))

    scale = float(np.median(np.linalg.norm(probe - start, axis=1)))
    simplex = start + np.vstack([np.zeros(3), 0.2 * scale * np.eye(3)])
    result = minimize(
        lambda c: -score(c), start, method="Nelder-Mead",
        options={"initial_simplex": simplex, "xatol": 1e-4 * scale, "fatol": 1e-4, "maxiter": 300},
    )  # fmt: skip
    best = np.asarray(result.x, dtype=float)
    if score(best) < score(start):
        best = start
    return best, score(best)


def _probe_normals(points: FloatArray, probe: FloatArray, k: int = 24) -> FloatArray:
    """Unoriented PCA normals (M, 3) of ``probe`` points from their ``k`` cloud neighbours."""
    _, index = cKDTree(points).query(probe, k=min(k, points.shape[0]))
    patch = points[index]
    centred = patch - patch.mean(axis=1, keepdims=True)
    return np.linalg.eigh(np.einsum("nki,nkj->nij", centred, centred))[1][:, :, 0]


def principal_frame(points: FloatArray, centre: FloatArray) -> FloatArray:
    """Rows: the principal axes of the cloud about ``centre`` (right-handed, (3, 3))."""
    offset = points - centre
    vectors = np.linalg.eigh(offset.T @ offset)[1][:, ::-1].T.copy()
    if np.linalg.det(vectors) < 0:
        vectors[2] *= -1.0
    return np.asarray(vectors)


FACE_NAMES = ("+x", "-x", "+y", "-y", "+z", "-z")


def _face_charts(centre: FloatArray, frame: FloatArray, max_angle: float) -> list[RadialChart]:
    charts = []
    for k, name in enumerate(FACE_NAMES):
        axis = (1.0 if k % 2 == 0 else -1.0) * frame[k // 2]
        reference = frame[(k // 2 + 1) % 3]
        charts.append(RadialChart(centre, axis, FaceRadius(), max_angle, reference, name))
    return charts


def _gnomonic(frame: FloatArray, offset: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    local = offset @ frame.T
    z = local[:, 2]
    safe = np.where(z > 0, z, 1.0)
    return local[:, 0] / safe, local[:, 1] / safe, z


def fit_compact(
    points: ArrayLike,
    strict: bool = True,
    clean: bool = True,
    seed: int = 0,
    **options: Any,
) -> CompactFit:
    """Fit a star-shaped compact body as a six-chart radial atlas (module docstring).

    :param points: (N, 3) the cloud (metres).
    :param strict: raise on a failed check (else the fit is returned with its quality).
    :param clean: remove duplicates and statistical outliers first
        (:func:`~.cleaning.clean_points`).
    :param options: any of :data:`COMPACT_OPTIONS`.
    :return: the :class:`CompactFit` (``.atlas`` the charts).
    :raises PointCloudError: an unusable cloud (empty, non-finite).
    :raises DegenerateCloudError: a flat or collinear cloud.
    :raises NotStarShapedError: rays from the best centre graze or cross the surface twice.
    :raises FitQualityError: the fit does not explain the points (error p95).
    :raises GeometryError: an unknown option.
    """
    unknown = sorted(set(options) - set(COMPACT_OPTIONS))
    if unknown:
        raise GeometryError(
            f"unknown compact-fit options {unknown}; known: {sorted(COMPACT_OPTIONS)}"
        )
    opts = {**COMPACT_OPTIONS, **options}
    if not 1.0 <= opts["blend_inner"] < opts["blend_outer"]:
        raise GeometryError(
            "need 1 <= blend_inner < blend_outer (every direction owned by a face), got "
            f"{opts['blend_inner']!r}, {opts['blend_outer']!r}"
        )
    timings: dict[str, float] = {}
    start = time.perf_counter()
    if clean:
        cloud, _ = clean_points(points)
    else:
        cloud, _ = clean_points(points, outlier_neighbours=0)
    timings["clean"] = time.perf_counter() - start

    tick = time.perf_counter()
    centre, centre_score = find_centre(cloud, opts["centre_quantile"], seed=seed)
    frame = principal_frame(cloud, centre)
    timings["centre"] = time.perf_counter() - tick

    tick = time.perf_counter()
    max_angle = math.radians(float(opts["max_angle_deg"]))
    charts = _face_charts(centre, frame, max_angle)
    offset = cloud - centre
    distance = np.linalg.norm(offset, axis=1)
    reach = float(opts["blend_outer"]) + float(opts["fit_pad"])
    half_width = math.atan(reach) * 1.02
    per_face = []
    for chart in charts:
        a, b, z = _gnomonic(chart.frame, offset)
        mask = (z > 0) & (np.abs(a) <= reach) & (np.abs(b) <= reach)
        per_face.append((a[mask], b[mask], distance[mask]))
    counts = [len(f[0]) for f in per_face]
    if min(counts) < 64:
        empty = FACE_NAMES[int(np.argmin(counts))]
        raise NotStarShapedError(
            f"not star-shaped from its best centre ({', '.join(f'{x * 1e3:.1f}' for x in centre)})"
            f" mm: only {min(counts)} points (needs >= 64) in the directions of face {empty} "
            "of the principal frame: rays from the centre leave the object there without "
            "meeting its surface; likely cause: an opening (a bowl, a cup) or a scan that "
            "misses that whole side"
        )
    bases = int(opts["spline_bases"] or face_bases(int(np.median([len(f[0]) for f in per_face]))))
    splines, smoothing = [], []
    for k, (a, b, r) in enumerate(per_face):
        spline, lam = fit_spline_radius(
            a, b, r, half_width, bases, lam=opts["smoothing"], seed=seed + k
        )
        splines.append(spline)
        smoothing.append(lam)
    blended = BlendedRadius(
        np.stack([c.frame for c in charts]), tuple(splines),
        float(opts["blend_inner"]), float(opts["blend_outer"]),
    )  # fmt: skip
    for chart in charts:
        assert isinstance(chart.radius, FaceRadius)
        chart.radius.bind(chart.frame, blended)
    timings["spline"] = time.perf_counter() - tick

    scale = float(np.min(blended.radius(np.concatenate([frame, -frame]))))
    atlas = Atlas(charts, opts["enter_margin"] * scale, opts["leave_margin"] * scale)
    fit = CompactFit(
        atlas=atlas, centre=centre, frame=frame, radius=blended, smoothing=smoothing,
        bases=bases, quality=None, centre_score=centre_score, n_points=int(cloud.shape[0]),
        timings=timings, options=opts,
    )  # fmt: skip
    tick = time.perf_counter()
    fit.quality = compact_quality(fit, cloud, int(opts["grid"]))
    timings["quality"] = time.perf_counter() - tick
    timings["total"] = time.perf_counter() - start
    problem = check_compact(fit.quality, opts, centre)
    if problem and strict:
        kind = NotStarShapedError if problem.startswith("not star-shaped") else FitQualityError
        raise kind(problem, quality=fit.quality)
    return fit


def residuals(fit: CompactFit, points: FloatArray) -> FloatArray:
    """Signed first-order distances (N,) of ``points`` (N, 3) to the fit along the normal:
    ``(|p - c| - r(d)) |n . d|`` (metres, positive outside)."""
    offset = points - fit.centre
    distance = np.linalg.norm(offset, axis=1)
    d = offset / distance[:, None]
    r, grad, _ = fit.radius.evaluate(d)
    # the surface X = r(d) d over the unit sphere: its normal is along d - grad_S r / r,
    # with grad_S r the tangential gradient (grad r in w at |w| = 1 is tangential).
    tangential = grad - np.sum(grad * d, axis=1, keepdims=True) * d
    cos = 1.0 / np.sqrt(1.0 + np.sum(tangential**2, axis=1) / r**2)
    return (distance - r) * cos


def principal_curvatures(jet: Any) -> FloatArray:
    """Principal curvatures (..., 2) of a chart jet (1/m, positive where convex for the
    outward normal ``X_a x X_b``), ascending."""
    n = np.cross(jet.x_u, jet.x_v)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    e = np.sum(jet.x_u * jet.x_u, -1)
    f = np.sum(jet.x_u * jet.x_v, -1)
    g = np.sum(jet.x_v * jet.x_v, -1)
    l_, m, n_ = (-np.sum(x * n, -1) for x in (jet.x_uu, jet.x_uv, jet.x_vv))
    det = e * g - f * f
    mean = 0.5 * (e * n_ - 2 * f * m + g * l_) / det
    gauss = (l_ * n_ - m * m) / det
    root = np.sqrt(np.maximum(mean * mean - gauss, 0.0))
    return np.stack([mean - root, mean + root], axis=-1)


def compact_quality(fit: CompactFit, cloud: FloatArray, grid: int = 41) -> CompactQuality:
    """The fit's own measurements (:class:`CompactQuality`) against ``cloud`` (N, 3)."""
    res = residuals(fit, cloud)
    noise = estimate_noise(cloud)
    _, index = cKDTree(cloud).query(cloud, k=min(SMOOTHING_NEIGHBOURS, cloud.shape[0]))
    averaged = np.abs(res[index].mean(axis=1))
    rms = float(np.sqrt(np.mean(res**2)))
    share = 1.96 * rms / math.sqrt(index.shape[1])
    p95_avg = float(np.percentile(averaged, 95))
    error_p95 = math.sqrt(max(p95_avg**2 - share**2, 0.0))
    layered = layers(fit.atlas.charts[0], cloud, res, noise)[0]  # type: ignore[arg-type]
    s = np.linspace(-1.0, 1.0, grid)
    a, b = (x.ravel() for x in np.meshgrid(s, s, indexing="ij"))
    graze, kmin, kmax = 0.0, math.inf, -math.inf
    for chart in fit.atlas.charts:
        jet = chart.embedding_derivatives(a, b)
        normal = np.cross(jet.x_u, jet.x_v)
        normal /= np.linalg.norm(normal, axis=1, keepdims=True)
        ray = jet.x - fit.centre
        ray /= np.linalg.norm(ray, axis=1, keepdims=True)
        cos = np.clip(np.sum(normal * ray, axis=1), -1.0, 1.0)
        graze = max(graze, float(np.degrees(np.arccos(cos.min()))))
        k = principal_curvatures(jet)
        kmin, kmax = min(kmin, float(k.min())), max(kmax, float(k.max()))
    return CompactQuality(
        noise=noise, residual_rms=rms, residual_p95=float(np.percentile(np.abs(res), 95)),
        error_mean=float(averaged.mean()), error_p95=error_p95, max_graze_deg=graze,
        layered=layered, min_curvature=kmin, max_curvature=kmax,
        max_sphere_radius=math.inf if kmin >= 0 else -1.0 / kmin,
    )  # fmt: skip


def check_compact(quality: CompactQuality, opts: dict[str, Any], centre: FloatArray) -> str:
    """The first failed check as a message naming the figures ("" if all pass)."""
    where = f"({', '.join(f'{x * 1e3:.1f}' for x in centre)}) mm"
    if quality.layered > opts["max_layered"] or quality.max_graze_deg > opts["max_graze_deg"]:
        return (
            f"not star-shaped from its best centre {where}: {quality.layered:.1%} of the "
            f"points lie on two layers along the same rays (limit {opts['max_layered']:.1%}) "
            f"and the fitted surface meets a ray at up to {quality.max_graze_deg:.1f} deg "
            f"from its normal (limit {opts['max_graze_deg']:.0f} deg); likely cause: a "
            "cavity, an opening or an undercut (a bowl, a cup), which a radial atlas cannot "
            "describe"
        )
    if quality.error_p95 > opts["max_error_p95"]:
        return (
            f"the compact fit misses its points: error p95 {quality.error_p95 * 1e3:.2f} mm "
            f"(limit {opts['max_error_p95'] * 1e3:.2f} mm; noise {quality.noise * 1e3:.2f} "
            "mm); likely cause: detail finer than the face splines resolve, or a surface "
            "that is not star-shaped from the centre"
        )
    return ""
