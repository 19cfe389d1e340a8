"""One closed triangle mesh of an atlas: each chart's own part, seams shared exactly.

Every chart of an :class:`~rolling_env.atlas.atlas.Atlas` keeps the part of the surface where
its margin is the largest (the seam between two neighbouring charts is where their margins are
equal), and the mesh samples each part in that chart's own coordinates:

- a :class:`~rolling_env.atlas.tube.TubeChart` is a structured grid of ``n_u`` columns (u
  uniform) by rows that run, per column, from its seam at the lower end of ``v`` to its seam at
  the upper end (found by bisection on ``margin_tube - margin_neighbour``), uniform in arc
  length; a periodic ``v`` closes the grid into a torus. A tube whose ends both meet an earlier
  tube (a loop split into two charts) takes that tube's seam vertices as its two end rows.
- a :class:`~rolling_env.atlas.radial.RadialChart` fills the seam loop of the tube it meets:
  rings of vertices at fractions of the loop's polar angle (gnomonic polar coordinates), about
  one ``spacing`` apart in 3-D, joined ring to ring by a loft (merge by azimuth) and a fan at
  the pole.

Seam vertices belong to both charts (the first chart that found the seam owns them), so the
mesh has no gap and no stitching triangles; faces are oriented outward by the charts' exact
normals. On the analytic atlases (:mod:`rolling_env.atlas.analytic`) the result is a closed
2-manifold: Euler characteristic 2 for the ellipsoid and the capsule, 0 for the torus
(:func:`euler_characteristic`, :func:`boundary_edges`). Every vertex is an exact surface point
of its chart; the flat triangles deviate from the surface by about ``kappa h^2 / 8`` (``kappa``
the largest curvature, ``h`` the spacing): :func:`mesh_deviation` measures it.

Units: metres; chart coordinates in the chart kind's unit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from rolling_env.atlas.atlas import Atlas
from rolling_env.atlas.chart import Chart, HasWrap
from rolling_env.atlas.radial import RadialChart
from rolling_env.atlas.tube import TubeChart, wrap_pi
from rolling_env.errors import AtlasError, MeshError
from rolling_env.geometry.mesh_geodesic import TriangleMesh

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

MAX_VERTICES = 2_000_000
"""Refuse spacings that would make more vertices than this (memory, not accuracy)."""
SEAM_BISECTIONS = 48
"""Bisection steps of a seam point (the bracket shrinks 2^-48: far below rounding of v)."""
MATCH_TOLERANCE = 1e-8
"""Largest ``|X_c(inverse_c(p)) - p|`` (metres) for a mesh vertex ``p`` to count as a point of
chart ``c``: the vertices are exact surface points, reproduced by an exact inverse to ~1e-15 m.
An atlas whose charts agree only to a fit's accuracy states that as its ``tolerance``, which
is used where larger (:func:`match_tolerance`)."""


def match_tolerance(atlas: Atlas) -> float:
    """How far (metres) a point of one chart may lie from another chart that holds it."""
    return max(MATCH_TOLERANCE, atlas.tolerance)


@dataclass(frozen=True)
class AtlasMesh:
    """A triangulation of an atlas, with each vertex's chart and coordinates.

    :ivar mesh: the :class:`~rolling_env.geometry.mesh_geodesic.TriangleMesh` (V vertices).
    :ivar chart: (V,) index of the chart that owns each vertex (in ``atlas.charts``).
    :ivar a: (V,) first coordinate of each vertex in its chart.
    :ivar b: (V,) second coordinate.
    :ivar normals: (V,) x 3 exact outward unit normals at the vertices.
    :ivar spacing: the requested vertex spacing (metres).
    """

    mesh: TriangleMesh
    chart: IntArray
    a: FloatArray
    b: FloatArray
    normals: FloatArray
    spacing: float


class _Builder:
    """Vertices and faces accumulated chart by chart."""

    def __init__(self) -> None:
        self.points: list[FloatArray] = []
        self.normals: list[FloatArray] = []
        self.chart: list[IntArray] = []
        self.a: list[FloatArray] = []
        self.b: list[FloatArray] = []
        self.faces: list[IntArray] = []
        self.count = 0

    def add(self, chart: int, source: Chart, a: FloatArray, b: FloatArray) -> IntArray:
        """Append vertices ``X(a, b)`` of chart ``chart``; their indices, shape of ``a``."""
        a, b = np.broadcast_arrays(np.asarray(a, float), np.asarray(b, float))
        jet = source.embedding_derivatives(a.ravel(), b.ravel())
        n = a.size
        if self.count + n > MAX_VERTICES:
            raise MeshError(f"the mesh would exceed {MAX_VERTICES} vertices; use a larger spacing")
        self.points.append(jet.x)
        self.normals.append(jet.normal())
        self.chart.append(np.full(n, chart, np.int64))
        self.a.append(a.ravel().copy())
        self.b.append(b.ravel().copy())
        index = np.arange(self.count, self.count + n, dtype=np.int64).reshape(a.shape)
        self.count += n
        return index

    def position(self, index: IntArray) -> FloatArray:
        return np.concatenate(self.points)[index]


def _chart_margins(chart: Chart, points: FloatArray, tolerance: float) -> FloatArray:
    """Margins (metres) of surface points (N, 3) in ``chart``; ``-inf`` where its inverse does
    not reproduce the point (not in the chart's domain)."""
    out = np.full(len(points), -np.inf)
    for start in range(0, len(points), 512):  # a tube's inverse compares with its whole grid
        block = points[start : start + 512]
        a, b = chart.inverse(block)
        if isinstance(chart, HasWrap):
            a, b = chart.wrap(a, b)
        ok = np.isfinite(a) & np.isfinite(b)
        if not ok.any():
            continue
        x = chart.embedding_derivatives(np.where(ok, a, 0.0), np.where(ok, b, 0.0)).x
        ok &= np.linalg.norm(x - block, axis=1) <= tolerance
        margin = np.asarray(chart.margin(np.where(ok, a, 0.0), np.where(ok, b, 0.0)), float)
        out[start : start + len(block)] = np.where(ok, margin, -np.inf)
    return out


def _seam(
    tube: TubeChart, other: Chart, u: FloatArray, v_end: float, v_inner: float, tolerance: float
) -> FloatArray:
    """Per column ``u`` (n,), the ``v`` between ``v_inner`` and ``v_end`` where the tube's
    margin equals ``other``'s (the crossing nearest ``v_end``)."""

    def excess(v: FloatArray) -> FloatArray:
        x = tube.embedding_derivatives(u, v).x
        return np.asarray(tube.margin(u, v), float) - _chart_margins(other, x, tolerance)

    outer = np.full_like(u, v_end)
    if np.any(excess(outer) >= 0.0):
        raise AtlasError(
            f"chart {other.name!r} does not overlap the end v = {v_end:.6g} of chart "
            f"{tube.name!r} around the whole section"
        )
    inner = np.full_like(u, v_end)
    found = np.zeros(u.shape, bool)
    for step in np.linspace(0.0, 1.0, 41)[1:]:  # walk inward to the first place the tube wins
        v = v_end + step * (v_inner - v_end)
        now = excess(np.full_like(u, v)) >= 0.0
        inner = np.where(~found & now, v, inner)
        outer = np.where(~found & ~now, v, outer)
        found |= now
        if found.all():
            break
    if not found.all():
        raise AtlasError(f"no seam between charts {tube.name!r} and {other.name!r}")
    for _ in range(SEAM_BISECTIONS):
        mid = 0.5 * (inner + outer)
        tube_wins = excess(mid) >= 0.0
        inner, outer = np.where(tube_wins, mid, inner), np.where(tube_wins, outer, mid)
    return 0.5 * (inner + outer)


def _column_length(tube: TubeChart, u: FloatArray, v0: FloatArray, v1: FloatArray) -> float:
    """Longest arc (metres) of the ``v`` lines at columns ``u`` (n,) from ``v0`` to ``v1``."""
    s = np.linspace(0.0, 1.0, 257)[:, None]
    x = tube.embedding_derivatives(np.broadcast_to(u, (257, len(u))), v0 + s * (v1 - v0)).x
    return float(np.max(np.sum(np.linalg.norm(np.diff(x, axis=0), axis=2), axis=0)))


def _arc_rows(
    tube: TubeChart, u: FloatArray, v0: FloatArray, v1: FloatArray, rows: int
) -> FloatArray:
    """(rows + 1, n) values of ``v`` per column from ``v0`` to ``v1``, uniform in arc length."""
    s = np.linspace(0.0, 1.0, 257)
    v = v0[None, :] + s[:, None] * (v1 - v0)[None, :]
    x = tube.embedding_derivatives(np.broadcast_to(u, v.shape), v).x
    arc = np.concatenate(
        [np.zeros((1, len(u))), np.cumsum(np.linalg.norm(np.diff(x, axis=0), axis=2), 0)]
    )
    target = np.linspace(0.0, 1.0, rows + 1)[:, None] * arc[-1][None, :]
    out = np.empty((rows + 1, len(u)))
    for j in range(len(u)):
        out[:, j] = np.interp(target[:, j], arc[:, j], v[:, j])
    return out


def _grid_faces(index: IntArray, points: FloatArray, periodic_rows: bool) -> IntArray:
    """Faces of a grid of vertex indices (rows, cols), columns periodic; each quad split along
    its shorter 3-D diagonal."""
    rows = index if not periodic_rows else np.vstack([index, index[:1]])
    a, b = rows[:-1], np.roll(rows[:-1], -1, axis=1)
    c, d = rows[1:], np.roll(rows[1:], -1, axis=1)
    a, b, c, d = (m.ravel() for m in (a, b, c, d))
    short = np.linalg.norm(points[a] - points[d], axis=1) <= np.linalg.norm(
        points[b] - points[c], axis=1
    )
    first = np.where(short[:, None], np.stack([a, b, d], 1), np.stack([a, b, c], 1))
    second = np.where(short[:, None], np.stack([a, d, c], 1), np.stack([b, d, c], 1))
    return np.concatenate([first, second])


def _loft(inner: IntArray, phi_in: FloatArray, outer: IntArray, phi_out: FloatArray) -> IntArray:
    """Triangles joining two closed loops around a pole, each sorted by azimuth (merge)."""
    n_in, n_out = len(inner), len(outer)
    t_in = np.concatenate([phi_in, [phi_in[0] + 2 * math.pi]])
    t_out = np.concatenate([phi_out, [phi_out[0] + 2 * math.pi]])
    if t_out[0] > t_in[0] + math.pi:
        t_out = t_out - 2 * math.pi
    faces = []
    i = j = 0
    while i < n_in or j < n_out:
        if j == n_out or (i < n_in and t_in[i + 1] <= t_out[j + 1]):
            faces.append((inner[i], inner[(i + 1) % n_in], outer[j % n_out]))
            i += 1
        else:
            faces.append((inner[i % n_in], outer[(j + 1) % n_out], outer[j]))
            j += 1
    return np.array(faces, np.int64)


def _sorted_loop(
    chart: RadialChart, loop: IntArray, points: FloatArray
) -> tuple[IntArray, FloatArray, FloatArray]:
    """A seam loop in a cap's polar coordinates: vertices sorted by azimuth, azimuths and polar
    angles; :class:`AtlasError` if the loop does not wind once around the cap's axis."""
    a, b = chart.inverse(points[loop])
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        raise AtlasError(f"the seam of cap {chart.name!r} reaches 90 degrees from its axis")
    phi = np.mod(np.arctan2(b, a), 2 * math.pi)
    order = np.argsort(phi)
    steps = np.diff(np.concatenate([order, order[:1]]))
    n = len(loop)
    if not (np.all(np.mod(steps, n) == 1) or np.all(np.mod(steps, n) == n - 1)):
        raise AtlasError(f"the seam of cap {chart.name!r} does not wind once around its axis")
    return loop[order], phi[order], np.arctan(np.hypot(a, b))[order]


def _cap(builder: _Builder, k: int, chart: RadialChart, loop: IntArray, spacing: float) -> IntArray:
    """Vertices (rings, a pole) and faces filling ``loop`` in the cap chart ``k``."""
    points = np.concatenate(builder.points)
    loop, phi, theta = _sorted_loop(chart, loop, points)
    pole = builder.add(k, chart, np.zeros(1), np.zeros(1))[0]
    top = builder.position(np.array([pole]))[0]
    rings = max(
        2, math.ceil(1.1 * float(np.max(np.linalg.norm(points[loop] - top, axis=1))) / spacing)
    )
    period_phi = np.concatenate([phi - 2 * math.pi, phi, phi + 2 * math.pi])
    period_theta = np.tile(theta, 3)
    faces: list[IntArray] = []
    previous: IntArray | None = None
    previous_phi = np.zeros(0)
    probe = np.linspace(0.0, 2 * math.pi, 65)[:-1]
    for ring in range(1, rings):
        s = ring / rings
        th = s * np.interp(probe, period_phi, period_theta)
        x = chart.embedding_derivatives(np.tan(th) * np.cos(probe), np.tan(th) * np.sin(probe)).x
        perimeter = float(np.sum(np.linalg.norm(x - np.roll(x, 1, axis=0), axis=1)))
        n = max(3, math.ceil(perimeter / spacing))
        az = np.mod(2 * math.pi * (np.arange(n) + 0.5 * (ring % 2)) / n, 2 * math.pi)
        az.sort()
        th = s * np.interp(az, period_phi, period_theta)
        index = builder.add(k, chart, np.tan(th) * np.cos(az), np.tan(th) * np.sin(az))
        if previous is None:
            faces.append(np.stack([np.full(n, pole), index, np.roll(index, -1)], 1))
        else:
            faces.append(_loft(previous, previous_phi, index, az))
        previous, previous_phi = index, az
    assert previous is not None
    faces.append(_loft(previous, previous_phi, loop, phi))
    return np.concatenate(faces)


def _neighbour(atlas: Atlas, k: int, point: FloatArray) -> int | None:
    """The other chart with the largest positive margin at ``point``, or None."""
    best, where = 0.0, None
    for i, chart in enumerate(atlas.charts):
        if i != k:
            m = float(_chart_margins(chart, point[None], match_tolerance(atlas))[0])
            if m > best:
                best, where = m, i
    return where


def atlas_mesh(atlas: Atlas, spacing: float) -> AtlasMesh:
    """The triangulation of ``atlas`` described in the module docstring.

    :param atlas: tube charts (open or periodic in ``v``) and radial caps; each cap meets one
        tube end, each open tube end meets one chart (or is a boundary of the surface).
    :param spacing: target distance between neighbouring vertices (metres).
    :raises MeshError: a bad spacing or too many vertices.
    :raises AtlasError: an atlas of another shape (a radial chart no tube meets, a tube that
        meets an earlier tube at one end only), or charts that do not overlap.
    """
    h = float(spacing)
    if not (math.isfinite(h) and h > 0.0):
        raise MeshError(f"spacing must be a positive length in metres, got {spacing!r}")
    builder = _Builder()
    faces: list[IntArray] = []
    loops: dict[int, list[tuple[int, IntArray]]] = {}  # chart -> (owner, seam vertices)
    tubes = [k for k, c in enumerate(atlas.charts) if isinstance(c, TubeChart)]
    for chart in atlas.charts:
        if not isinstance(chart, TubeChart | RadialChart):
            raise AtlasError(f"atlas_mesh takes tube and radial charts, got {type(chart)!r}")
    for k in tubes:
        chart = atlas.charts[k]
        assert isinstance(chart, TubeChart)
        given = loops.get(k, [])
        if given:
            faces.append(_tube_between(builder, k, chart, given, h))
            continue
        lo, hi = chart.trusted
        mid = 0.5 * (lo + hi)
        perimeters = [
            float(np.sum(np.linalg.norm(np.diff(chart.embedding_derivatives(
                np.linspace(-math.pi, math.pi, 65), np.full(65, v)).x, axis=0), axis=1)))
            for v in np.linspace(lo, hi, 9)
        ]  # fmt: skip
        n_u = max(8, math.ceil(max(perimeters) / h))
        u = np.linspace(-math.pi, math.pi, n_u, endpoint=False)
        if chart.periodic_v:
            v_min, v_max = chart.domain
            length = _column_length(chart, u, np.full_like(u, v_min), np.full_like(u, v_max))
            rows = max(4, math.ceil(length / h))
            v = np.linspace(v_min, v_max, rows, endpoint=False)
            index = builder.add(k, chart, u[None, :], v[:, None])
            faces.append(_grid_faces(index, np.concatenate(builder.points), True))
            continue
        ends = []
        neighbours = []
        for v_end in (lo, hi):
            point = chart.embedding_derivatives(0.0, v_end).x
            other = _neighbour(atlas, k, point)
            neighbours.append(other)
            if other is None:
                ends.append(np.full(n_u, v_end))
            else:
                ends.append(
                    _seam(chart, atlas.charts[other], u, v_end, mid, match_tolerance(atlas))
                )
        length = _column_length(chart, u, ends[0], ends[1])
        rows = max(2, math.ceil(length / h))
        v = _arc_rows(chart, u, ends[0], ends[1], rows)
        index = builder.add(k, chart, np.broadcast_to(u, v.shape), v)
        faces.append(_grid_faces(index, np.concatenate(builder.points), False))
        for end, other in zip((0, -1), neighbours, strict=True):
            if other is not None:
                loops.setdefault(other, []).append((k, index[end]))
    for k, chart in enumerate(atlas.charts):
        if isinstance(chart, RadialChart):
            given = loops.get(k, [])
            if len(given) != 1:
                raise AtlasError(
                    f"cap {chart.name!r} must meet exactly one tube end, meets {len(given)}"
                )
            faces.append(_cap(builder, k, chart, given[0][1], h))
    points = np.concatenate(builder.points)
    normals = np.concatenate(builder.normals)
    triangles = _orient(np.concatenate(faces), points, normals)
    return AtlasMesh(
        TriangleMesh(points, triangles),
        np.concatenate(builder.chart),
        np.concatenate(builder.a),
        np.concatenate(builder.b),
        normals,
        h,
    )


def _tube_between(
    builder: _Builder, k: int, chart: TubeChart, given: list[tuple[int, IntArray]], h: float
) -> IntArray:
    """A tube whose two ends are seams an earlier tube found: rows between the two loops."""
    if len(given) != 2 or len(given[0][1]) != len(given[1][1]):
        raise AtlasError(
            f"tube {chart.name!r} meets earlier tubes at {len(given)} end(s); atlas_mesh needs "
            "both ends (with equal vertex counts) or neither"
        )
    points = np.concatenate(builder.points)
    coords = []
    for _, loop in given:
        u, v = chart.inverse(points[loop])
        order = np.argsort(u)
        coords.append((loop[order], u[order], v[order]))
    (lo_idx, u0, v0), (hi_idx, u1, v1) = sorted(coords, key=lambda c: float(np.mean(c[2])))
    shift = int(np.argmin(np.abs(wrap_pi(u1 - u0[0]))))
    hi_idx, u1, v1 = np.roll(hi_idx, -shift), np.roll(u1, -shift), np.roll(v1, -shift)
    u1 = u0 + wrap_pi(u1 - u0)
    length = float(np.max(np.linalg.norm(points[hi_idx] - points[lo_idx], axis=1)))
    rows = max(2, math.ceil(1.2 * length / h))
    s = np.linspace(0.0, 1.0, rows + 1)[1:-1, None]
    inner = builder.add(k, chart, u0 + s * (u1 - u0), v0 + s * (v1 - v0))
    index = np.vstack([lo_idx[None, :], inner, hi_idx[None, :]])
    return _grid_faces(index, np.concatenate(builder.points), False)


def _orient(faces: IntArray, points: FloatArray, normals: FloatArray) -> IntArray:
    """Faces flipped where their normal opposes the vertices' mean exact normal."""
    p0, p1, p2 = (points[faces[:, i]] for i in range(3))
    n = np.cross(p1 - p0, p2 - p0)
    outward = normals[faces].sum(axis=1)
    flip = np.sum(n * outward, axis=1) < 0.0
    out = faces.copy()
    out[flip, 1], out[flip, 2] = faces[flip, 2], faces[flip, 1]
    return out


def edges(mesh: TriangleMesh) -> tuple[IntArray, IntArray]:
    """Unique undirected edges (E, 2) and how many faces use each (E,)."""
    f = mesh.faces
    pairs = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    unique, counts = np.unique(pairs, axis=0, return_counts=True)
    return unique, counts


def euler_characteristic(mesh: TriangleMesh) -> int:
    """``V - E + F`` (2 for a closed sphere-like surface, 0 for a torus)."""
    unique, _ = edges(mesh)
    used = len(np.unique(mesh.faces))
    return int(used - len(unique) + len(mesh.faces))


def boundary_edges(mesh: TriangleMesh) -> int:
    """Edges used by other than two faces (0 for a closed 2-manifold), plus directed edges used
    twice in the same direction (an inconsistently oriented pair)."""
    _, counts = edges(mesh)
    f = mesh.faces
    directed = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    _, twice = np.unique(directed, axis=0, return_counts=True)
    return int(np.sum(counts != 2) + np.sum(twice > 1))


def mesh_deviation(result: AtlasMesh, atlas: Atlas) -> float:
    """Largest distance (metres) from a face's centroid or edge midpoint to the surface,
    through the chart that owns the face's first vertex (closest point for a tube; the point on
    the ray from the centre for a radial chart, an upper bound on the closest distance)."""
    mesh = result.mesh
    f = mesh.faces
    p = mesh.vertices
    probes = np.concatenate([
        p[f].mean(axis=1), 0.5 * (p[f[:, 0]] + p[f[:, 1]]),
        0.5 * (p[f[:, 1]] + p[f[:, 2]]), 0.5 * (p[f[:, 2]] + p[f[:, 0]]),
    ])  # fmt: skip
    owner = np.tile(result.chart[f[:, 0]], 4)
    near_a, near_b = np.tile(result.a[f[:, 0]], 4), np.tile(result.b[f[:, 0]], 4)
    worst = 0.0
    for k, chart in enumerate(atlas.charts):
        mask = owner == k
        mine, guess_a, guess_b = probes[mask], near_a[mask], near_b[mask]
        for start in range(0, len(mine), 4096):
            block = mine[start : start + 4096]
            if isinstance(chart, TubeChart):  # Newton from the face's first vertex
                guess = (guess_a[start : start + 4096], guess_b[start : start + 4096])
                a, b = chart.inverse(block, guess=guess)
            else:
                a, b = chart.inverse(block)
            x = chart.embedding_derivatives(a, b).x
            worst = max(worst, float(np.max(np.linalg.norm(x - block, axis=1), initial=0.0)))
    return worst
