"""A small numpy software renderer for the rolling contact (no matplotlib, no OpenGL).

The object does not move in the world (the sphere rolls on it), so the expensive part is
done once per (surface, frame size) in :class:`ObjectImage`: the surface is sampled densely
enough that neighbouring samples project less than :data:`SAMPLE_SPACING` pixels apart,
splatted into a z-buffer (the nearest sample of each pixel wins) and Lambert-shaded. A frame
(:func:`draw_frame`) then copies that image and draws the few moving things with depth tests
against the object's depth: the contact trajectory (lines), the contact (a dot), the sphere
(an exact impostor: the orthographic projection of a sphere is a disc whose depth and normal
are known per pixel; its body orientation shown as a darker half and a band) and the goal
(a marker, drawn as a ring where the object hides it). The object's image samples a tube
surface on a base grid evaluated exactly and refined by bilinear interpolation (cells of a
few pixels), so building it takes a few thousand surface evaluations; a closed object (the
v2 atlases: tube, caps, loops) is drawn from a closed triangle mesh (:class:`ClosedMesh`),
each front-facing triangle sampled on a barycentric lattice as finely.

The camera (:func:`frame_camera`) is orthographic, looks at the object from 25 degrees
above its plane of largest extent and 20 degrees along its longest axis (so the ends
show), and is scaled so that the object's projected bounding box, padded by the sphere's
diameter (around a tube at most :data:`PAD` of the object's extent a side), fills
:data:`FILL` of the frame.
No antialiasing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from rolling_env.surfaces import EmbeddedSurfaceLike

FloatArray = NDArray[np.float64]
Image = NDArray[np.uint8]

BASE_SPACING = 4.0
"""Projected size (pixels) of the base grid's cells, where the surface is evaluated."""
SAMPLE_SPACING = 0.6
"""Largest projected distance (pixels) between neighbouring surface samples: below 1/sqrt(2)
every pixel inside the object's silhouette holds a sample of the front-most sheet."""
MAX_SAMPLES = 4_000_000
"""Cap on dense samples of one object image (set-up time); a denser need is sampled at
this count and its pinholes filled from the neighbours."""
FILL = 0.92
"""Fraction of the frame's width or height that the padded object spans."""
PAD = 0.06
"""Largest padding a side (fraction of the object's extent) left for the sphere."""
ELEVATION = math.radians(25.0)
YAW = math.radians(20.0)
LIGHT = np.array([-0.35, 0.55, 0.76])  # camera coordinates (right, up, toward the viewer)
LIGHT = LIGHT / np.linalg.norm(LIGHT)
AMBIENT = 0.3
BACKGROUND = np.array([255, 255, 255], np.uint8)
OBJECT_COLOUR = np.array([0xD9, 0xA0, 0x66], np.float64) / 255.0
SPHERE_COLOUR = np.array([0.62, 0.64, 0.68])
SPHERE_ALPHA = 0.8
"""Opacity of the sphere (the trajectory and contact under it stay faintly visible)."""
SPHERE_SHADOW = 0.7
"""Brightness of the sphere's body half ``z_body < 0`` (the rolling cue)."""
SPHERE_BAND = 0.06
"""Half-width (unit-sphere coordinates) of the dark band on the body great circle x = 0."""
PATH_COLOUR = np.array([0x1F, 0x77, 0xB4], np.uint8)
GOAL_COLOUR = np.array([0xD6, 0x27, 0x28], np.uint8)
GOAL_EDGE = np.array([0x70, 0x10, 0x10], np.uint8)
DEPTH_BIAS = 0.02
"""Depth slack (fraction of the object's extent) within which a point on the surface counts
as visible: the trajectory and goal lie on the sampled surface and must not z-fight it."""


@dataclass(frozen=True)
class Camera:
    """Orthographic camera: pixel ``x = cx + scale * (p - centre) . right``, ``y = cy - scale
    * (p - centre) . up`` (rows grow downwards), depth ``-(p - centre) . toward`` (metres,
    larger is farther).

    :ivar axes: (3, 3) rows ``right, up, toward`` (orthonormal, right-handed).
    :ivar centre: (3,) world point (metres) at the frame's centre.
    :ivar scale: pixels per metre.
    :ivar width: frame width (pixels).
    :ivar height: frame height (pixels).
    """

    axes: FloatArray
    centre: FloatArray
    scale: float
    width: int
    height: int

    def project(self, points: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Pixel coordinates and depth of world points.

        :param points: (..., 3) metres.
        :return: ``x`` (column), ``y`` (row), ``depth`` (metres), each (...); pixel ``(i, j)``
            covers ``j <= x < j + 1``, ``i <= y < i + 1``.
        """
        c = (np.asarray(points, np.float64) - self.centre) @ self.axes.T
        x = 0.5 * self.width + self.scale * c[..., 0]
        y = 0.5 * self.height - self.scale * c[..., 1]
        return x, y, -c[..., 2]


def _principal_axes(points: FloatArray) -> FloatArray:
    """Rows: the principal axes of ``points`` (N, 3), longest first, each signed so that its
    largest component is positive (deterministic), completed to a right-handed frame."""
    centred = points - points.mean(axis=0)
    _, _, vt = np.linalg.svd(centred, full_matrices=False)
    a1, a2 = vt[0], vt[1]
    a1 = a1 * np.sign(a1[np.argmax(np.abs(a1))])
    a2 = a2 * np.sign(a2[np.argmax(np.abs(a2))])
    return np.stack([a1, a2, np.cross(a1, a2)])


def surface_grid(surface: EmbeddedSurfaceLike, n_u: int, n_v: int) -> tuple[FloatArray, FloatArray]:
    """Points and outward normals on an ``(n_v, n_u)`` grid over ``u in [-pi, pi)`` and the
    surface's v-range, each (n_v, n_u, 3)."""
    v_min, v_max = surface.v_range
    u = np.linspace(-math.pi, math.pi, n_u, endpoint=False)[None, :]
    v = np.linspace(v_min, v_max, n_v)[:, None]
    return surface.point(u, v), surface.normal(u, v)


@dataclass(frozen=True, eq=False)
class ClosedMesh:
    """A closed triangle mesh of an object (the v2 atlas objects): drawn by
    :meth:`ObjectImage.build` from its triangles' interpolated samples.

    :ivar points: (V, 3) vertices (metres).
    :ivar faces: (F, 3) vertex indices of the triangles.
    :ivar normals: (V, 3) outward unit normals at the vertices (interpolated over the
        triangles for the shading).
    """

    points: FloatArray
    faces: NDArray[np.int64]
    normals: FloatArray


Drawable = EmbeddedSurfaceLike | ClosedMesh
"""What :func:`frame_camera` frames and :meth:`ObjectImage.build` draws: a tube surface
(sampled on its (u, v) grid) or a closed mesh."""


def _object_points(obj: Drawable) -> FloatArray:
    """(N, 3) points spread over the object: a 48 x 48 grid of a surface, a mesh's vertices."""
    if isinstance(obj, ClosedMesh):
        return np.asarray(obj.points, np.float64)
    return surface_grid(obj, 48, 48)[0].reshape(-1, 3)


def frame_camera(obj: Drawable, sphere_radius: float, width: int, height: int) -> Camera:
    """The camera that frames ``obj`` (see the module doc).

    :param obj: the object: a tube surface or a :class:`ClosedMesh`.
    :param sphere_radius: metres (padding for the sphere: its diameter a side around a
        closed mesh, where the sphere reaches the ends; at most :data:`PAD` of the extent
        around a tube).
    :param width: frame width (pixels).
    :param height: frame height (pixels).
    """
    points = _object_points(obj)
    a1, a2, a3 = _principal_axes(points)
    toward = math.cos(ELEVATION) * a3 + math.sin(ELEVATION) * a2
    up = np.cross(toward, a1)
    right = math.cos(YAW) * a1 + math.sin(YAW) * toward
    toward = np.cross(right, up)
    axes = np.stack([right, up, toward])
    flat = points @ axes[:2].T
    lo, hi = flat.min(axis=0), flat.max(axis=0)
    extent = hi - lo
    pad = 2.0 * sphere_radius
    if not isinstance(obj, ClosedMesh):  # the sphere reaches no end of a tube: less padding
        pad = min(pad, PAD * float(extent.max()))
    scale = FILL * min(width / (extent[0] + 2 * pad), height / (extent[1] + 2 * pad))
    mid = 0.5 * (lo + hi)
    centre = mid[0] * right + mid[1] * up + float(points.mean(axis=0) @ toward) * toward
    return Camera(axes, centre, float(scale), width, height)


def _shade(normals: FloatArray, base: FloatArray) -> FloatArray:
    """Lambert shading (..., 3) in [0, 1] of camera-space unit normals (..., 3)."""
    lambert = np.clip(normals @ LIGHT, 0.0, 1.0)
    return base * (AMBIENT + (1.0 - AMBIENT) * lambert)[..., None]


@dataclass(frozen=True)
class ObjectImage:
    """The shaded object seen by a camera: the fixed part of every frame.

    :ivar camera: the camera.
    :ivar colour: (H, W, 3) uint8 image of the object on the background.
    :ivar depth: (H, W) float32 depth (metres, ``inf`` on the background; float32 halves the
        memory of a cached image, and its 1e-7 relative rounding is far below a pixel's depth
        step and the bias).
    :ivar bias: depth slack (metres) of surface points, :data:`DEPTH_BIAS` of the extent.
    """

    camera: Camera
    colour: Image
    depth: NDArray[np.float32]
    bias: float

    @classmethod
    def build(cls, obj: Drawable, camera: Camera) -> ObjectImage:
        """Sample, project, z-buffer and shade ``obj`` (see the module doc): a tube surface
        (:func:`_splat_surface`) or a closed mesh (:func:`_splat_mesh`)."""
        width, height = camera.width, camera.height
        flat_depth = np.full(width * height, np.inf)
        flat_colour = np.zeros((width * height, 3))
        if isinstance(obj, ClosedMesh):
            _splat_mesh(camera, obj, flat_depth, flat_colour)
            points = np.asarray(obj.points, np.float64)
        else:
            points = _splat_surface(camera, obj, flat_depth, flat_colour)
        depth = flat_depth.reshape(height, width)
        colour = flat_colour.reshape(height, width, 3)
        _fill_pinholes(depth, colour)
        depth32 = depth.astype(np.float32)
        image = np.empty((height, width, 3), np.uint8)
        image[:] = BACKGROUND
        hit = np.isfinite(depth)
        image[hit] = np.round(255.0 * colour[hit]).astype(np.uint8)
        extent = float(np.ptp(points.reshape(-1, 3) @ camera.axes.T, axis=0).max())
        return cls(camera, image, depth32, DEPTH_BIAS * extent)


def _splat_surface(
    camera: Camera, surface: EmbeddedSurfaceLike, depth: FloatArray, colour: FloatArray
) -> FloatArray:
    """Splat a tube surface into the flat ``depth`` and ``colour`` (in place).

    The surface is evaluated exactly on a base grid whose cells project about
    :data:`BASE_SPACING` pixels across; the dense samples are bilinear interpolations of its
    points and normals (a cell is a few pixels, so the interpolation's error is far below a
    pixel), which keeps the surface evaluations to a few thousand.

    :return: the (48, 48, 3) coarse grid of points (the object's extent).
    """
    coarse = 48
    points = surface_grid(surface, coarse, coarse)[0]
    step_u, step_v = _steps(camera, points)
    n_u = int(np.clip(math.ceil(coarse * step_u / BASE_SPACING), 24, 256))
    n_v = int(np.clip(math.ceil((coarse - 1) * step_v / BASE_SPACING) + 1, 12, 256))
    base, normals = surface_grid(surface, n_u, n_v)
    base = np.concatenate([base, base[:, :1]], axis=1)  # close the u-period
    normals = np.concatenate([normals, normals[:, :1]], axis=1)
    step_u, step_v = _steps(camera, base)
    k_u = max(1, math.ceil(step_u / SAMPLE_SPACING))
    k_v = max(1, math.ceil(step_v / SAMPLE_SPACING))
    while n_u * k_u * (n_v - 1) * k_v > MAX_SAMPLES and max(k_u, k_v) > 1:
        k_u, k_v = max(1, k_u - 1), max(1, k_v - 1)
    s = np.arange(k_u) / k_u
    t = np.arange(k_v + 1) / k_v
    for i in range(n_v - 1):  # the dense samples of one row of base cells at a time
        last = i == n_v - 2  # the final row also takes v = v_max
        tt = t if last else t[:-1]
        p = _bilinear(base[i : i + 2], s, tt)
        n = _bilinear(normals[i : i + 2], s, tt) @ camera.axes.T
        _splat(camera, p, n, depth, colour)
    return points


MESH_CHUNK = 1_000_000
"""Dense samples of a mesh splatted at a time (memory)."""
BACKFACE = 0.2
"""A triangle is culled when all its vertex normals point this far (cosine) away from the
camera: on a closed surface such a triangle is hidden behind the front sheet."""


def _lattice(k: int) -> FloatArray:
    """Barycentric weights (m, 3) of the level-``k`` lattice of a triangle (its corners,
    ``k`` samples along each edge): ``(k + 1)(k + 2) / 2`` points."""
    i, j = np.meshgrid(np.arange(k + 1), np.arange(k + 1), indexing="ij")
    keep = i + j <= k
    w1, w2 = i[keep] / k, j[keep] / k
    return np.stack([1.0 - w1 - w2, w1, w2], axis=-1)


def _splat_mesh(camera: Camera, mesh: ClosedMesh, depth: FloatArray, colour: FloatArray) -> None:
    """Splat a closed mesh into the flat ``depth`` and ``colour`` (in place).

    Each front-facing triangle (:data:`BACKFACE`) is sampled on a barycentric lattice whose
    projected spacing is at most :data:`SAMPLE_SPACING` pixels (so a pixel whose centre lies
    inside the projected mesh holds a sample: the silhouette has no pinholes), its points
    and normals interpolated linearly from the corners (a mesh of about 2 mm edges
    deviates from the surface by hundredths of a millimetre, below a pixel). More than
    :data:`MAX_SAMPLES` samples (a very large frame) are thinned as a surface's are.
    """
    points = np.asarray(mesh.points, np.float64)
    normals = np.asarray(mesh.normals, np.float64)
    faces = np.asarray(mesh.faces, np.int64)
    facing = normals @ camera.axes[2]
    faces = faces[(facing[faces] > -BACKFACE).any(axis=1)]
    x, y, _ = camera.project(points)
    xy = np.stack([x, y], axis=-1)[faces]  # (F, 3, 2)
    edge = np.linalg.norm(xy - np.roll(xy, 1, axis=1), axis=-1).max(axis=1)
    level = np.maximum(1, np.ceil(edge / SAMPLE_SPACING)).astype(np.int64)
    total = int(((level + 1) * (level + 2) // 2).sum())
    if total > MAX_SAMPLES:  # a coarser lattice; its pinholes are filled from the neighbours
        coarser = SAMPLE_SPACING * math.sqrt(total / MAX_SAMPLES)
        level = np.maximum(1, np.ceil(edge / coarser)).astype(np.int64)
    for k in np.unique(level).tolist():
        weights = _lattice(k)
        chosen = faces[level == k]
        step = max(1, MESH_CHUNK // len(weights))
        for start in range(0, len(chosen), step):
            tri = chosen[start : start + step]
            p = np.einsum("mj,fjc->fmc", weights, points[tri]).reshape(-1, 3)
            n = np.einsum("mj,fjc->fmc", weights, normals[tri]).reshape(-1, 3)
            _splat(camera, p, n @ camera.axes.T, depth, colour)


def _steps(camera: Camera, grid: FloatArray) -> tuple[float, float]:
    """Largest projected distances (pixels) between u- and v-neighbours of a (n_v, n_u, 3)
    grid (u-neighbours cyclic when the grid is not closed)."""
    x, y, _ = camera.project(grid)
    step_u = np.hypot(np.roll(x, -1, 1) - x, np.roll(y, -1, 1) - y).max()
    step_v = np.hypot(np.diff(x, axis=0), np.diff(y, axis=0)).max()
    return float(step_u), float(step_v)


def _bilinear(rows: FloatArray, s: FloatArray, t: FloatArray) -> FloatArray:
    """Samples (len(t) * (n - 1) * len(s), 3) of the bilinear patches between two grid rows
    ``rows`` (2, n, 3), at fractions ``s`` along u and ``t`` along v of each cell."""
    a, b = rows[:, :-1], rows[:, 1:]
    along = a[:, :, None] + s[None, None, :, None] * (b - a)[:, :, None]  # (2, n-1, ks, 3)
    along = along.reshape(2, -1, 3)
    dense = along[0][None] + t[:, None, None] * (along[1] - along[0])[None]
    return dense.reshape(-1, 3)


def _splat(
    camera: Camera, p: FloatArray, n: FloatArray, depth: FloatArray, colour: FloatArray
) -> None:
    """Z-buffer, in place, samples ``p`` (N, 3) with camera-space normals ``n`` (N, 3) into
    the flat ``depth`` (H W,) and ``colour`` (H W, 3) (the nearest sample of a pixel wins)."""
    width, height = camera.width, camera.height
    px, py, pd = camera.project(p)
    ix, iy = np.floor(px).astype(np.int64), np.floor(py).astype(np.int64)
    inside = (ix >= 0) & (ix < width) & (iy >= 0) & (iy < height)
    index, pd, n = (iy * width + ix)[inside], pd[inside], n[inside]
    np.minimum.at(depth, index, pd)
    won = pd == depth[index]  # ties paint the same pixel twice, harmlessly
    index, n = index[won], n[won]
    n = n / np.linalg.norm(n, axis=1, keepdims=True)
    n = np.where(n[:, 2:3] < 0.0, -n, n)  # the inner side of an open end faces us
    colour[index] = _shade(n, OBJECT_COLOUR)


def _fill_pinholes(depth: FloatArray, colour: FloatArray) -> None:
    """Fill, in place, empty pixels whose four neighbours are all object (a sampling gap)."""
    empty = ~np.isfinite(depth)
    inner = empty[1:-1, 1:-1]
    if not inner.any():
        return
    neighbours = [(slice(None, -2), slice(1, -1)), (slice(2, None), slice(1, -1))]
    neighbours += [(slice(1, -1), slice(None, -2)), (slice(1, -1), slice(2, None))]
    full = inner.copy()
    for s in neighbours:
        full &= np.isfinite(depth[s])
    if not full.any():
        return
    d = np.min([depth[s] for s in neighbours], axis=0)
    c = np.mean([colour[s] for s in neighbours], axis=0)
    depth[1:-1, 1:-1][full] = d[full]
    colour[1:-1, 1:-1][full] = c[full]


def _disc(image: Image, cx: float, cy: float, radius: float, colour: NDArray[np.uint8]) -> None:
    """Paint a filled disc (pixel centres within ``radius`` of ``(cx, cy)``)."""
    height, width = image.shape[:2]
    i0, i1 = max(0, int(cy - radius)), min(height, int(cy + radius) + 2)
    j0, j1 = max(0, int(cx - radius)), min(width, int(cx + radius) + 2)
    if i0 >= i1 or j0 >= j1:
        return
    yy, xx = np.mgrid[i0:i1, j0:j1]
    inside = (xx + 0.5 - cx) ** 2 + (yy + 0.5 - cy) ** 2 <= radius * radius
    image[i0:i1, j0:j1][inside] = colour


def _visible(obj: ObjectImage, x: FloatArray, y: FloatArray, d: FloatArray) -> NDArray[np.bool_]:
    """Which projected surface points (pixel ``x``, ``y``, depth ``d``) lie in the frame and
    in front of the object's depth (within its bias)."""
    cam = obj.camera
    ix, iy = np.floor(x).astype(np.int64), np.floor(y).astype(np.int64)
    inside = (ix >= 0) & (ix < cam.width) & (iy >= 0) & (iy < cam.height)
    ok = np.zeros(ix.shape, bool)
    ok[inside] = d[inside] <= obj.depth[iy[inside], ix[inside]] + obj.bias
    return ok


def _polyline(obj: ObjectImage, image: Image, path: FloatArray, width: int) -> None:
    """Draw the visible part of a 3-D polyline ``path`` (K, 3) of surface points."""
    if len(path) == 0:
        return
    x, y, d = obj.camera.project(path)
    if len(path) > 1:  # samples at most half a pixel apart along each segment
        seg = np.hypot(np.diff(x), np.diff(y))
        counts = np.minimum(np.ceil(2.0 * seg).astype(np.int64), 4096) + 1
        starts = np.repeat(np.arange(len(seg)), counts)
        t = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
        t = t / np.repeat(counts, counts)
        x = x[starts] + t * (x[starts + 1] - x[starts])
        y = y[starts] + t * (y[starts + 1] - y[starts])
        d = d[starts] + t * (d[starts + 1] - d[starts])
    ok = _visible(obj, x, y, d)
    cam = obj.camera
    for dy in range(width):
        for dx in range(width):
            ix = np.floor(x[ok]).astype(np.int64) + dx - width // 2
            iy = np.floor(y[ok]).astype(np.int64) + dy - width // 2
            keep = (ix >= 0) & (ix < cam.width) & (iy >= 0) & (iy < cam.height)
            image[iy[keep], ix[keep]] = PATH_COLOUR


def _sphere(
    obj: ObjectImage,
    image: Image,
    centre: FloatArray,
    radius: float,
    rotation: FloatArray | None = None,
) -> None:
    """Blend the shaded sphere over ``image`` where it is in front of the object; with a
    ``rotation`` (3, 3, sphere body -> world) its body half ``z_body < 0`` is drawn
    :data:`SPHERE_SHADOW` darker and a dark band marks its great circle ``x_body = 0``, so
    rolling shows."""
    cam = obj.camera
    x, y, d = (float(c) for c in cam.project(centre))
    r = radius * cam.scale
    if not r > 0.0:
        return
    i0, i1 = max(0, int(y - r)), min(cam.height, int(y + r) + 2)
    j0, j1 = max(0, int(x - r)), min(cam.width, int(x + r) + 2)
    if i0 >= i1 or j0 >= j1:
        return
    yy, xx = np.mgrid[i0:i1, j0:j1]
    nx, ny = (xx + 0.5 - x) / r, -(yy + 0.5 - y) / r
    rho2 = nx * nx + ny * ny
    nz = np.sqrt(np.clip(1.0 - rho2, 0.0, 1.0))
    front = d - radius * nz
    show = (rho2 <= 1.0) & (front < obj.depth[i0:i1, j0:j1])
    if not show.any():
        return
    normals = np.stack([nx[show], ny[show], nz[show]], axis=-1)
    shaded = 255.0 * _shade(normals, SPHERE_COLOUR)
    if rotation is not None:  # camera -> world -> body normals
        body = normals @ cam.axes @ np.asarray(rotation, np.float64)
        shaded[body[:, 2] < 0.0] *= SPHERE_SHADOW
        shaded[np.abs(body[:, 0]) < SPHERE_BAND] *= 0.5
    edge = rho2[show] > 0.9  # a darker rim outlines the sphere against the object
    shaded[edge] *= 0.6
    window = image[i0:i1, j0:j1]
    below = window[show].astype(np.float64)
    window[show] = np.round(SPHERE_ALPHA * shaded + (1 - SPHERE_ALPHA) * below).astype(np.uint8)


def draw_frame(
    obj: ObjectImage,
    contact: FloatArray,
    sphere_centre: FloatArray,
    sphere_radius: float,
    goal: FloatArray,
    path: FloatArray,
    sphere_rotation: FloatArray | None = None,
) -> Image:
    """One frame: the object, the trajectory, the contact, the sphere and the goal.

    :param obj: the object's image (:meth:`ObjectImage.build`).
    :param contact: (3,) contact point (metres).
    :param sphere_centre: (3,) sphere centre (metres).
    :param sphere_radius: metres.
    :param goal: (3,) goal contact point on the surface (metres).
    :param path: (K, 3) contact trajectory (K may be 0).
    :param sphere_rotation: (3, 3) the sphere's orientation (body -> world), drawn as a
        two-tone ball with a band; None: a plain ball.
    :return: (H, W, 3) uint8 frame.
    """
    image = obj.colour.copy()
    cam = obj.camera
    unit = max(1.6, min(cam.width, cam.height) / 160.0)  # marker sizes scale with the frame
    _polyline(obj, image, np.asarray(path, np.float64).reshape(-1, 3), max(1, round(unit)))
    x, y, d = (np.atleast_1d(c) for c in cam.project(contact))
    if _visible(obj, x, y, d)[0]:
        _disc(image, float(x[0]), float(y[0]), 1.2 * unit, PATH_COLOUR)
    _sphere(obj, image, np.asarray(sphere_centre, np.float64), sphere_radius, sphere_rotation)
    x, y, d = (np.atleast_1d(c) for c in cam.project(goal))
    outer = 2.5 * unit
    _disc(image, float(x[0]), float(y[0]), outer, GOAL_EDGE)
    inner = BACKGROUND if not _visible(obj, x, y, d)[0] else GOAL_COLOUR
    _disc(image, float(x[0]), float(y[0]), outer - max(1.0, 0.6 * unit), inner)
    return image


def tile(frames: list[Image], columns: int, gap: int = 2) -> Image:
    """Tile equally sized frames row-major into one image, ``gap`` grey pixels apart.

    :param frames: N (h, w, 3) uint8 frames.
    :param columns: tiles per row (the last row may be partly empty, left grey).
    :return: (rows h + (rows - 1) gap, columns w + (columns - 1) gap, 3) uint8.
    """
    h, w = frames[0].shape[:2]
    rows = -(-len(frames) // columns)
    out = np.full(
        (rows * h + (rows - 1) * gap, columns * w + (columns - 1) * gap, 3), 160, np.uint8
    )
    for k, frame in enumerate(frames):
        i, j = divmod(k, columns)
        out[i * (h + gap) : i * (h + gap) + h, j * (w + gap) : j * (w + gap) + w] = frame
    return out
