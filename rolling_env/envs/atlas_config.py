"""The validated configuration of an atlas env (``geometry="atlas"``, the v2 ids).

:func:`resolve_atlas_object` turns the ``object`` argument into an
:class:`~rolling_env.atlas.Atlas` (the one place objects are resolved; built-in objects and
scans through :func:`~rolling_env.geometry.atlas_cache.resolve_atlas`);
:func:`atlas_geometry` derives, once per atlas and
memoised, what the engine needs: the packed charts, a closed mesh of the atlas
(:func:`~rolling_env.geometry.atlas_geodesic.pair_mesh`, :data:`PAIR_VERTICES` vertices),
its all-pairs geodesic tables
(:func:`~rolling_env.geometry.atlas_geodesic.build_atlas_geodesics`: the distance and log
map between any two contacts), the object's centre and size, and the area sampler of starts
and goals. :func:`make_atlas_configs` validates the
env arguments (:class:`~rolling_env.envs.arguments.EnvArguments`, one definition) and
refuses those the atlas engine does not implement yet. No Gymnasium here.
"""

from __future__ import annotations

import functools
import math
import os
import weakref
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rolling_env.atlas import Atlas, RadialChart, TubeChart
from rolling_env.atlas import capsule_atlas as _capsule_atlas
from rolling_env.atlas import ellipsoid_atlas as _ellipsoid_atlas
from rolling_env.atlas import torus_atlas as _torus_atlas
from rolling_env.catalog import BUILTIN_OBJECTS
from rolling_env.envs import atlas_kernels as ak
from rolling_env.envs.arguments import EnvArguments
from rolling_env.envs.config import (
    SAMPLE_MAX_ABS_U_S,
    SINGULARITY_MARGIN,
    ArgumentsView,
    _arguments,
    task_consts,
)
from rolling_env.errors import EnvConfigurationError
from rolling_env.geometry.atlas_geodesic import (
    AtlasGeodesics,
    GeodesicTables,
    build_atlas_geodesics,
    pair_mesh,
)
from rolling_env.geometry.atlas_mesh import AtlasMesh
from rolling_env.kinematics.atlas_kernels import PackedAtlas, pack_atlas

FloatArray = NDArray[np.float64]

MM = 1e-3
ANALYTIC_OBJECTS: dict[str, Any] = {
    "ellipsoid": lambda: _ellipsoid_atlas((22 * MM, 22 * MM, 35 * MM)),
    "capsule": lambda: _capsule_atlas(16 * MM, 30 * MM, centre=(0.0, 0.0, -15 * MM)),
    "torus": lambda: _torus_atlas(35 * MM, 14 * MM),
}
"""The analytic test objects by name (metres): an ellipsoid of semi-axes 22, 22, 35 mm
(long axis z), a capsule of radius 16 mm with a 30 mm cylinder, centred, and a torus of ring
radius 35 mm and tube radius 14 mm (its inner equator's curvature -1/21 mm keeps the 10 mm
sphere's margin at 0.52)."""
PAIR_VERTICES = 2000
"""Vertex budget of the mesh of the all-pairs geodesic tables (:func:`pair_mesh`; 6 V^2
bytes: 23 MB). Measured (2 cores, load 3): 2.4 - 2.9 s to build on the test objects and
the egg, against 5.9 - 6.2 s (52 MB) at the module's default 3000; the egg's and capsule's
edges are about 2 mm (the old 2 mm env mesh had 1988 vertices on the egg), so its flat
faces deviate from the surface by about ``kappa h^2 / 8`` (0.025 mm at kappa = 50 1/m),
far below the 5 mm tolerance."""
GEODESIC_RINGS = 3
"""Stencil of the geodesic graph (the 3-ring). Measured on a 30 mm sphere at 2000 vertices
(vertex pairs off the cut locus against great circles): 3 rings median +0.004 %, p99
0.09 %, max 0.37 % in 2.8 s; the module's default 5 rings halves the errors in twice the
build time (5.2 s)."""
SIZE_MARGIN = 1.02
"""The object's size is this times the largest distance of a mesh vertex from its centre
(points between vertices may lie a little farther out)."""

UNSUPPORTED: dict[str, str] = {
    "random_objects": "one object per env",
    "random_seed": "one object per env",
    "object_distance": "the atlas geodesic is the object distance",
    "step_tolerance": "fixed RK4 substeps",
    "model": "the exact model",
    "backend": "the compiled kernels",
    "v_margin": "no v-range on an atlas",
    "max_goal_distance": "goals uniform by area over the whole surface",
    "sphere_radius_range": "no domain randomisation yet",
    "object_scale_range": "no domain randomisation yet",
    "randomisation_levels": "no domain randomisation yet",
    "observation_noise": "no domain randomisation yet",
    "action_noise": "no domain randomisation yet",
    "max_action_delay": "no domain randomisation yet",
    "slip_speed_range": "no domain randomisation yet",
}
"""Arguments the atlas engine does not implement: each must keep the value the v2 ids give
(the field default, or ``model="exact"``, ``object_distance="geodesic"``), else
:class:`EnvConfigurationError` names it and why."""
ATLAS_VALUES = {"model": "exact", "object_distance": "geodesic"}


# ----------------------------------------------------------------------------- objects
_ATLASES: dict[str, Atlas] = {}


def fitted_atlas(name: str) -> Atlas:
    """The built-in object ``name`` as its fitted atlas of blended charts (tube and caps
    blended into each other: :func:`~rolling_env.geometry.atlas_cache.resolve_atlas`, which
    loads the package's shipped fit in milliseconds), memoised in the process."""
    if name not in _ATLASES:
        from rolling_env.geometry.atlas_cache import resolve_atlas

        _ATLASES[name] = resolve_atlas(name)
    return _ATLASES[name]


def resolve_atlas_object(obj: Any) -> tuple[Atlas, str]:
    """The ``object`` argument of an atlas env as ``(atlas, display name)``: an
    :class:`~rolling_env.atlas.Atlas` as is, an analytic test object by name
    (:data:`ANALYTIC_OBJECTS`), a built-in object (:func:`fitted_atlas`), or a scan: a
    point-cloud or mesh file, or an (N, 3) array in metres, fitted as a blended atlas by
    :func:`~rolling_env.geometry.atlas_cache.resolve_atlas` (cached on disk; a file is
    resolved once per process).

    :raises EnvConfigurationError: an object of another type, or several objects (the atlas
        engine takes one per env).
    :raises GeometryError: (subclasses) a file or array that cannot be read or fitted.
    """
    if isinstance(obj, Atlas):
        return obj, "atlas"
    if isinstance(obj, str) and obj in ANALYTIC_OBJECTS:
        if obj not in _ATLASES:
            _ATLASES[obj] = ANALYTIC_OBJECTS[obj]()
        return _ATLASES[obj], obj
    if isinstance(obj, str) and obj in BUILTIN_OBJECTS:
        return fitted_atlas(obj), obj
    from rolling_env.geometry.atlas_cache import resolve_atlas

    if isinstance(obj, str | os.PathLike):
        path = Path(obj).expanduser().resolve()
        key = f"file:{path}"
        if key not in _ATLASES:
            _ATLASES[key] = resolve_atlas(path)
        return _ATLASES[key], path.stem
    if isinstance(obj, np.ndarray) and obj.ndim == 2 and obj.shape[-1] == 3:
        return resolve_atlas(obj), "points"
    raise EnvConfigurationError(
        "object of an atlas env (geometry='atlas', the v2 ids) must be a rolling_env.atlas."
        f"Atlas, one of {sorted(ANALYTIC_OBJECTS)}, a built-in object {list(BUILTIN_OBJECTS)}, "
        f"a scan's file path or an (N, 3) array of points, got {obj!r}"
    )


# ----------------------------------------------------------------------------- geometry
@dataclass(frozen=True, eq=False)
class AtlasGeometry:
    """What the engine derives from an atlas (memoised per atlas: :func:`atlas_geometry`).

    :ivar atlas: the :class:`~rolling_env.atlas.Atlas`; ``packed`` its compiled tables.
    :ivar mesh: its closed :class:`~rolling_env.geometry.atlas_mesh.AtlasMesh` (the
        :func:`pair_mesh` of :data:`PAIR_VERTICES`: the geodesic tables' and the samplers').
    :ivar geodesics: the all-pairs
        :class:`~rolling_env.geometry.atlas_geodesic.AtlasGeodesics` of that mesh.
    :ivar centre: (3,) the mesh's bounding-box centre (metres); ``size`` the object's radius
        about it (metres, :data:`SIZE_MARGIN`): the scale of the contact point features.
    :ivar face_cdf: (F,) cumulative face areas over the total (the sampler of starts and
        goals).
    :ivar length_scale: the largest distance of the all-pairs table (metres; the mesh's
        diameter, the longest geodesic between vertices): the dense reward's object range
        ``L``.
    :ivar chart_scales: (C, 4) ``a0, a_half, b0, b_half`` of each chart's coordinates.
    """

    atlas: Atlas
    packed: PackedAtlas
    mesh: AtlasMesh
    geodesics: AtlasGeodesics
    centre: FloatArray
    size: float
    face_cdf: FloatArray
    length_scale: float
    chart_scales: FloatArray

    @functools.cached_property
    def geo(self) -> GeodesicTables:
        """The geodesic tables, the lookup kernels' one ``tables`` argument
        (:meth:`~rolling_env.geometry.atlas_geodesic.AtlasGeodesics.tables`)."""
        return self.geodesics.tables()


def _chart_scales(atlas: Atlas) -> FloatArray:
    scales = np.zeros((len(atlas.charts), 4))
    for k, chart in enumerate(atlas.charts):
        if isinstance(chart, TubeChart):
            lo, hi = chart.domain
            scales[k] = (0.0, math.pi, 0.5 * (lo + hi), 0.5 * (hi - lo))
        elif isinstance(chart, RadialChart):
            reach = math.tan(min(chart.max_angle, 1.5))
            scales[k] = (0.0, reach, 0.0, reach)
        else:  # pragma: no cover - the compiled roller packs only these kinds
            scales[k] = (0.0, 1.0, 0.0, 1.0)
    return scales


_GEOMETRY: weakref.WeakKeyDictionary[Atlas, AtlasGeometry] = weakref.WeakKeyDictionary()


def atlas_geometry(atlas: Atlas) -> AtlasGeometry:
    """The :class:`AtlasGeometry` of ``atlas`` (built once per atlas object: the mesh of
    about :data:`PAIR_VERTICES` vertices and its all-pairs tables)."""
    cached = _GEOMETRY.get(atlas)
    if cached is not None:
        return cached
    packed = pack_atlas(atlas)
    mesh = pair_mesh(atlas, PAIR_VERTICES)
    geodesics = build_atlas_geodesics(atlas, mesh, rings=GEODESIC_RINGS)
    vertices = mesh.mesh.vertices
    centre = 0.5 * (vertices.min(axis=0) + vertices.max(axis=0))
    size = SIZE_MARGIN * float(np.linalg.norm(vertices - centre, axis=1).max())
    corners = vertices[mesh.mesh.faces]
    area = 0.5 * np.linalg.norm(
        np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]), axis=1
    )
    cdf = np.cumsum(area) / area.sum()
    geometry = AtlasGeometry(
        atlas=atlas,
        packed=packed,
        mesh=mesh,
        geodesics=geodesics,
        centre=centre,
        size=size,
        face_cdf=cdf,
        length_scale=float(geodesics.distances.max()),
        chart_scales=_chart_scales(atlas),
    )
    _GEOMETRY[atlas] = geometry
    return geometry


# ----------------------------------------------------------------------------- config
@dataclass(frozen=True, eq=False)
class AtlasConfig(ArgumentsView):
    """Validated arguments of an atlas env and the object's :class:`AtlasGeometry`."""

    arguments: EnvArguments
    geometry: AtlasGeometry
    object_name: str

    @property
    def atlas(self) -> Atlas:
        """The object's atlas."""
        return self.geometry.atlas

    @property
    def surface(self) -> Atlas:
        """The object's surface: its atlas."""
        return self.geometry.atlas

    @property
    def goal_dim(self) -> int:
        """Width of a goal encoding: 3 (point), + 3 (sphere contact), + 6 (orientation)."""
        task = self.task
        return 3 + (3 if task.uses_sphere else 0) + (6 if task.uses_spin else 0)

    def consts(
        self,
        *,
        goal_reward: bool = False,
        terminate_on_success: bool = False,
        max_episode_steps: int | None = None,
        observation_tolerances: tuple[float, float, float] | None = None,
    ) -> FloatArray:
        """The kernels' ``consts`` (:func:`~rolling_env.envs.config.task_consts` with the
        atlas's length scale; the dense ``"total"`` scaling divides by it too)."""
        length = self.geometry.length_scale
        return task_consts(
            self.arguments,
            length_scale=length,
            distance_scale=length,
            goal_reward=goal_reward,
            terminate_on_success=terminate_on_success,
            max_episode_steps=max_episode_steps,
            observation_tolerances=observation_tolerances,
        )

    @functools.cached_property
    def aconsts(self) -> FloatArray:
        """The atlas kernels' ``A_*`` constants."""
        geometry = self.geometry
        out = np.zeros(ak.N_ATLAS_CONSTS)
        out[ak.A_CX : ak.A_CZ + 1] = geometry.centre
        out[ak.A_SIZE] = geometry.size
        out[ak.A_CHARTS] = len(geometry.atlas.charts)
        return out


def _check_supported(arguments: EnvArguments) -> None:
    defaults = {f.name: f.default for f in fields(EnvArguments)}
    for name, why in UNSUPPORTED.items():
        expected = ATLAS_VALUES.get(name, defaults[name])
        if getattr(arguments, name) != expected:
            raise EnvConfigurationError(
                f"{name}={getattr(arguments, name)!r} is not available with geometry='atlas' "
                f"(the v2 ids: {why}); leave it at {expected!r}"
            )
    if isinstance(arguments.object, tuple) or arguments.object == "random":
        raise EnvConfigurationError(
            "geometry='atlas' (the v2 ids) takes one object per env, got "
            f"object={arguments.object!r}"
        )


def make_atlas_config(**kwargs: Any) -> AtlasConfig:
    """Validate the env arguments of an atlas env (errors name the argument) and resolve
    its object (:func:`resolve_atlas_object`, :func:`atlas_geometry`)."""
    kwargs = {**ATLAS_VALUES, **kwargs, "geometry": "atlas"}
    arguments = _arguments(kwargs)
    _check_supported(arguments)
    atlas, name = resolve_atlas_object(arguments.object)
    return AtlasConfig(arguments=arguments, geometry=atlas_geometry(atlas), object_name=name)


def with_atlas_tolerances(config: AtlasConfig, **tolerances: Any) -> AtlasConfig:
    """The configuration with other success tolerances (the tolerance curriculum's setter;
    the rules of :func:`rolling_env.envs.config.with_tolerances`)."""
    from rolling_env.envs.config import TOLERANCE_ARGUMENTS

    unknown = sorted(set(tolerances) - set(TOLERANCE_ARGUMENTS))
    if unknown:
        raise EnvConfigurationError(
            f"set_tolerances changes only {list(TOLERANCE_ARGUMENTS)}, got {unknown}"
        )
    values = {f.name: getattr(config.arguments, f.name) for f in fields(EnvArguments)}
    values.update(tolerances)
    arguments = EnvArguments(**values).validated()
    return AtlasConfig(
        arguments=arguments, geometry=config.geometry, object_name=config.object_name
    )


# ----------------------------------------------------------------------------- sampling
SAMPLE_ATTEMPTS = 50
"""Rounds of redrawing near-singular contacts before giving up."""


def sample_contacts(config: AtlasConfig, rng: np.random.Generator, count: int) -> tuple[Any, ...]:
    """``count`` object contacts uniform by area over the whole closed surface (the starts
    and the goals): a mesh face
    by area, a uniform point of it, projected on the surface by the chart of the face's
    first corner and located in the chart of largest margin;
    contacts with a curvature margin ``min_i (1 + R_s k_i)`` below ``SINGULARITY_MARGIN``
    (0.25, as v1) or inside no chart by ``enter_margin`` are redrawn.

    :return: ``(chart (n,), a (n,), b (n,))``.
    :raises EnvConfigurationError: too few acceptable contacts (an object the sphere does
        not fit on).
    """
    geometry = config.geometry
    faces = geometry.mesh.mesh.faces
    vertices = geometry.mesh.mesh.vertices
    rs = float(config.sphere_radius)
    enter = geometry.atlas.enter_margin
    chart = np.empty(count, np.int64)
    a, b = np.empty(count), np.empty(count)
    todo = np.arange(count)
    for _ in range(SAMPLE_ATTEMPTS):
        m = todo.size
        face = np.searchsorted(geometry.face_cdf, rng.random(m), side="right")
        face = np.minimum(face, len(faces) - 1)
        r1, r2 = np.sqrt(rng.random(m)), rng.random(m)
        corners = vertices[faces[face]]
        points = np.ascontiguousarray(
            (1 - r1)[:, None] * corners[:, 0]
            + (r1 * (1 - r2))[:, None] * corners[:, 1]
            + (r1 * r2)[:, None] * corners[:, 2]
        )
        c, ca, cb, margin = np.empty(m, np.int64), np.empty(m), np.empty(m), np.empty(m)
        hint = np.ascontiguousarray(geometry.mesh.chart[faces[face, 0]], np.int64)
        ak.project_points(geometry.packed, points, hint, c, ca, cb, margin)
        located = (c >= 0) & (margin > enter)
        curvature = np.full(m, -np.inf)
        if located.any():
            idx = np.flatnonzero(located)
            _, _, k_margin = contact_frames(config, c[idx], ca[idx], cb[idx])
            curvature[idx] = k_margin
        good = located & (curvature >= SINGULARITY_MARGIN) & np.isfinite(ca) & np.isfinite(cb)
        chart[todo[good]], a[todo[good]], b[todo[good]] = c[good], ca[good], cb[good]
        todo = todo[~good]
        if todo.size == 0:
            return chart, a, b
    raise EnvConfigurationError(
        f"could not sample {count} contacts on {config.object_name!r} with a curvature "
        f"margin >= {SINGULARITY_MARGIN} for sphere_radius={rs} (too large for the object?)"
    )


def contact_frames(
    config: AtlasConfig, chart: NDArray[np.int64], a: FloatArray, b: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Points (n, 3), frame rows (n, 3, 3) and curvature margins (n,) of contacts."""
    n = chart.size
    points, frames, margins = np.empty((n, 3)), np.empty((n, 3, 3)), np.empty(n)
    ak.contact_frames(
        config.geometry.packed, np.ascontiguousarray(chart, np.int64),
        np.ascontiguousarray(a, np.float64), np.ascontiguousarray(b, np.float64),
        float(config.sphere_radius), points, frames, margins,
    )  # fmt: skip
    return points, frames, margins


def sample_sphere(rng: np.random.Generator, count: int) -> FloatArray:
    """Sphere contacts and spins ``(u_s, v_s, psi)`` (n, 3) as v1 samples them: uniform by
    area on ``|u_s| <= 1.2`` rad, ``v_s`` and ``psi`` uniform."""
    out = np.empty((count, 3))
    sin_max = math.sin(SAMPLE_MAX_ABS_U_S)
    out[:, 0] = np.arcsin(rng.uniform(-sin_max, sin_max, count))
    out[:, 1] = rng.uniform(-math.pi, math.pi, count)
    out[:, 2] = rng.uniform(-math.pi, math.pi, count)
    return out
