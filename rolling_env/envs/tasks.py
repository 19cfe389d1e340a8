"""Contact-reconfiguration tasks: goal layouts, goal encodings and physical distances.

A *configuration* of the rolling contact is the kinematic state
``x = [u_g, v_g, u_s, v_s, psi]``. A task says which *terms* of it the goal constrains; each
term has a fixed encoding in [-1, 1] without chart singularities, and the goal vector is
the concatenation of the task's terms in the task's order (its *layout*, data that the
compiled kernels receive as slot offsets):

==========  ===================================================  =====  ================
term        encoding                                              width  feature columns
==========  ===================================================  =====  ================
``object``  ``cos u_g, sin u_g, v_n``                             3      0-2
``sphere``  ``n_s`` (unit contact point on the sphere)            3      3-5
``spin``    ``cos psi, sin psi``                                  2      6-7
==========  ===================================================  =====  ================

Registered tasks: ``object`` (object), ``contacts`` (object + sphere, goal_dim 6) and
``full`` (object + sphere + spin, goal_dim 8). Any other combination is one :class:`Task`
value, e.g. :data:`OBJECT_AND_SPIN` (object + spin, goal_dim 5, not registered).

``v_n = 2 (v_g - v_min) / (v_max - v_min) - 1`` and
``n_s = [cos u_s cos v_s, -cos u_s sin v_s, sin u_s]`` (the sphere chart of Eq. 6 divided
by R_s), which is regular at the chart poles ``u_s = +-pi/2``.

Distances (metres), all computed from encodings alone, so HER can relabel goals:

- **object**, ``object_distance="geodesic"`` (v1): the geodesic distance on the fitted
  surface X(u, v), from the surface's table
  (:func:`rolling_env.geometry.geodesic.geodesic_distance`; within 2 % of an exact
  polyhedral geodesic, docs/geometry.md "Geodesic distances").
- **object**, ``object_distance="chart"`` (v0): the surface metric of the paper's chart,
  ``ds^2 = S1 du^2 + alpha^2 dv^2``
  (``M_g`` of Eq. 8). With the cross-section arc length
  ``C(u, v) = int_0^u sqrt(S1(u', v)) du'`` and perimeter ``P(v) = C(2 pi, v)``, tabulated
  once per surface,

      d_obj = sqrt(ds_u^2 + (alpha dv)^2),  ds_u = min(|dC|, P - |dC|) at v_mid,

  where ``dC = C(u_2, v_mid) - C(u_1, v_mid)``, ``v_mid = (v_1 + v_2) / 2``. This is the
  exact geodesic distance on any prism (a developable surface unrolls isometrically to the
  plane (C, alpha v)) and a first-order approximation where the section varies along v.
- **sphere**: great-circle distance ``d_sph = R_s atan2(|n_1 x n_2|, n_1 . n_2)``.
- **spin**: wrapped angle ``e_psi = |atan2(sin(psi_1 - psi_2), cos(psi_1 - psi_2))|`` in
  radians, in [0, pi]; it enters the total as the arc length ``R_s e_psi``.

The task distance is the sum of the terms the task uses, and a goal counts as reached when
every used term is within its tolerance: ``d_obj <= tol_object``, ``d_sph <= tol_sphere``,
``R_s e_psi <= tol_spin`` (metres; v0: all three are ``goal_tolerance``; v1:
``object_tolerance``, ``R_s sphere_tolerance``, ``R_s spin_tolerance``). The compiled
kernels of :mod:`rolling_env.envs.kernels` are what the envs run; :class:`GoalSpace`'s
numpy :meth:`~GoalSpace.distances` is the readable reference the tests hold them to.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rolling_env.errors import EnvConfigurationError
from rolling_env.geometry.geodesic import GeodesicTable, geodesic_distance
from rolling_env.surfaces import FourierSurface

FloatArray = NDArray[np.float64]

TWO_PI = 2.0 * math.pi
TERMS = ("object", "sphere", "spin")
"""Goal terms, in the order of their slots in the kernels' layout array."""
TERM_WIDTH = {"object": 3, "sphere": 3, "spin": 2}
"""Length of each term's encoding."""
TERM_FEATURES = {"object": (0, 1, 2), "sphere": (3, 4, 5), "spin": (6, 7)}
"""Observation feature columns that hold each term's encoding of the current configuration."""


@dataclass(frozen=True)
class Task:
    """Which terms of the configuration a goal constrains, and in which order.

    :param name: display name (``"object"``, ``"contacts"``, ``"full"``, ...).
    :param terms: non-empty tuple of distinct names from :data:`TERMS`; the goal vector is
        their encodings concatenated in this order.
    """

    name: str
    terms: tuple[str, ...]

    def __post_init__(self) -> None:
        unknown = [t for t in self.terms if t not in TERMS]
        if not self.terms or unknown or len(set(self.terms)) != len(self.terms):
            raise EnvConfigurationError(
                f"task terms must be a non-empty tuple of distinct names from {list(TERMS)}, "
                f"got {self.terms!r}"
            )

    @property
    def uses_object(self) -> bool:
        """The goal fixes the contact point on the object."""
        return "object" in self.terms

    @property
    def uses_sphere(self) -> bool:
        """The goal fixes the contact point on the sphere."""
        return "sphere" in self.terms

    @property
    def uses_spin(self) -> bool:
        """The goal fixes the spin angle psi."""
        return "spin" in self.terms

    @property
    def goal_dim(self) -> int:
        """Length of the goal encoding."""
        return sum(TERM_WIDTH[t] for t in self.terms)

    def slot(self, term: str) -> int:
        """Offset of ``term``'s encoding in the goal vector, or -1 if the task ignores it."""
        offset = 0
        for t in self.terms:
            if t == term:
                return offset
            offset += TERM_WIDTH[t]
        return -1

    @property
    def slots(self) -> tuple[int, int, int]:
        """Offsets of the object, sphere and spin encodings (-1: unused): the kernels' layout."""
        obj, sphere, spin = (self.slot(t) for t in TERMS)
        return obj, sphere, spin

    @property
    def achieved_columns(self) -> tuple[int, ...]:
        """Feature columns that form the achieved goal, in goal order."""
        return tuple(c for t in self.terms for c in TERM_FEATURES[t])


TASKS = {
    "object": Task("object", ("object",)),
    "contacts": Task("contacts", ("object", "sphere")),
    "full": Task("full", ("object", "sphere", "spin")),
}
OBJECT_AND_SPIN = Task("object+spin", ("object", "spin"))
"""A task that is not a prefix of the registered ones (kept unregistered; tests use it)."""


def get_task(task: str | Task) -> Task:
    """A :class:`Task` as is, or look one up by name; :class:`EnvConfigurationError` lists
    the choices."""
    if isinstance(task, Task):
        return task
    try:
        return TASKS[task]
    except (KeyError, TypeError):
        raise EnvConfigurationError(f"task must be one of {sorted(TASKS)}, got {task!r}") from None


def sphere_point(u_s: ArrayLike, v_s: ArrayLike) -> FloatArray:
    """Unit contact point on the sphere ``f_s(u_s, v_s) / R_s`` (Eq. 6), shape (..., 3)."""
    u_s = np.asarray(u_s, dtype=np.float64)
    v_s = np.asarray(v_s, dtype=np.float64)
    cos_u = np.cos(u_s)
    return np.stack([cos_u * np.cos(v_s), -cos_u * np.sin(v_s), np.sin(u_s)], axis=-1)


class ObjectMetric:
    """Tabulated cross-section arc length ``C(u, v)`` for the surface distance ``d_obj``.

    :param surface: the object surface (radius derivatives, ``alpha``, ``v_range``).
    :param n_u: grid intervals over one turn of u.
    :param n_v: grid intervals over the valid v-range.
    """

    def __init__(self, surface: FourierSurface, n_u: int = 256, n_v: int = 64) -> None:
        v_min, v_max = surface.v_range
        self.alpha = float(surface.alpha)
        self.v_min = float(v_min)
        self.v_max = float(v_max)
        self.n_u = int(n_u)
        self.n_v = int(n_v)
        self.h_u = TWO_PI / self.n_u
        self.h_v = (self.v_max - self.v_min) / self.n_v
        u = np.linspace(0.0, TWO_PI, self.n_u + 1)
        v = np.linspace(self.v_min, self.v_max, self.n_v + 1)
        r, r_u, _ = surface.radius_derivatives(u[None, :], v[:, None])
        speed = np.sqrt(r * r + r_u * r_u)  # |f_u| = sqrt(S1), shape (n_v+1, n_u+1)
        arc = np.zeros_like(speed)
        arc[:, 1:] = np.cumsum(0.5 * (speed[:, 1:] + speed[:, :-1]) * self.h_u, axis=1)
        self.arc_length: FloatArray = arc  # C(u_j, v_i)
        self.perimeter: FloatArray = arc[:, -1].copy()  # P(v_i)
        self.max_distance = float(
            math.hypot(0.5 * self.perimeter.max(), self.alpha * (self.v_max - self.v_min))
        )

    def distance(
        self, u_1: ArrayLike, v_1: ArrayLike, u_2: ArrayLike, v_2: ArrayLike
    ) -> FloatArray:
        """Surface distance (metres) between (u_1, v_1) and (u_2, v_2), broadcasting."""
        u_1, v_1, u_2, v_2 = np.broadcast_arrays(
            *(np.asarray(a, dtype=np.float64) for a in (u_1, v_1, u_2, v_2))
        )
        v_mid = np.clip(0.5 * (v_1 + v_2), self.v_min, self.v_max)
        tv = (v_mid - self.v_min) / self.h_v
        iv = np.minimum(tv.astype(np.intp), self.n_v - 1)
        fv = tv - iv
        arc_1 = self._arc(u_1, iv, fv)
        arc_2 = self._arc(u_2, iv, fv)
        perimeter = (1.0 - fv) * self.perimeter[iv] + fv * self.perimeter[iv + 1]
        d_arc = np.abs(arc_2 - arc_1)
        d_arc = np.minimum(d_arc, perimeter - d_arc)
        return np.hypot(d_arc, self.alpha * (v_2 - v_1))

    def _arc(self, u: FloatArray, iv: NDArray[np.intp], fv: FloatArray) -> FloatArray:
        tu = (u % TWO_PI) / self.h_u
        iu = np.minimum(tu.astype(np.intp), self.n_u - 1)
        fu = tu - iu
        c = self.arc_length
        low = (1.0 - fu) * c[iv, iu] + fu * c[iv, iu + 1]
        high = (1.0 - fu) * c[iv + 1, iu] + fu * c[iv + 1, iu + 1]
        return (1.0 - fv) * low + fv * high


class GoalSpace:
    """Goal encodings and distances of one task on one surface and sphere.

    :param task: the task.
    :param metric: the object's :class:`ObjectMetric`.
    :param sphere_radius: R_s (metres).
    :param tolerance: success threshold (metres) on every term, or per term ``(object,
        sphere, spin)`` (the sphere on ``d_sph``, the spin on ``R_s e_psi``).
    :param geodesic: the surface's geodesic table: the object term is its geodesic distance
        (None: the chart metric of ``metric``).
    """

    def __init__(
        self,
        task: Task,
        metric: ObjectMetric,
        sphere_radius: float,
        tolerance: float | tuple[float, float, float],
        geodesic: GeodesicTable | None = None,
    ) -> None:
        self.task = task
        self.metric = metric
        self.geodesic = geodesic
        self.sphere_radius = float(sphere_radius)
        if isinstance(tolerance, tuple):
            tol_object, tol_sphere, tol_spin = (float(t) for t in tolerance)
        else:
            tol_object = tol_sphere = tol_spin = float(tolerance)
        self.tolerances = (tol_object, tol_sphere, tol_spin)
        self.goal_dim = task.goal_dim
        self.max_distance = (
            metric.max_distance * task.uses_object
            + math.pi * self.sphere_radius * task.uses_sphere
            + math.pi * self.sphere_radius * task.uses_spin
        )
        self._v_half_span = 0.5 * (metric.v_max - metric.v_min)

    def v_normalised(self, v_g: ArrayLike) -> FloatArray:
        """``v_n`` in [-1, 1] (clipped) from v_g."""
        v_n = (np.asarray(v_g, dtype=np.float64) - self.metric.v_min) / self._v_half_span - 1.0
        return np.clip(v_n, -1.0, 1.0)

    def encode(self, states: ArrayLike, sphere_points: ArrayLike | None = None) -> FloatArray:
        """Goal encoding of configurations, in the task's layout.

        :param states: shape (..., 5), ``[u_g, v_g, u_s, v_s, psi]``.
        :param sphere_points: optional shape (..., 3) unit contact points on the sphere;
            computed from u_s, v_s otherwise.
        :return: shape (..., goal_dim), float64 in [-1, 1].
        """
        states = np.asarray(states, dtype=np.float64)
        parts = []
        for term in self.task.terms:
            if term == "object":
                parts += [
                    np.cos(states[..., 0:1]),
                    np.sin(states[..., 0:1]),
                    self.v_normalised(states[..., 1:2]),
                ]
            elif term == "sphere":
                if sphere_points is None:
                    sphere_points = sphere_point(states[..., 2], states[..., 3])
                parts.append(np.clip(sphere_points, -1.0, 1.0))
            else:
                parts += [np.cos(states[..., 4:5]), np.sin(states[..., 4:5])]
        return np.concatenate(parts, axis=-1)

    def check_goals(self, achieved: ArrayLike, desired: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Both goal arrays as float64 with last dimension ``goal_dim``, or raise."""
        a = np.asarray(achieved, dtype=np.float64)
        d = np.asarray(desired, dtype=np.float64)
        if a.shape[-1:] != (self.goal_dim,) or d.shape[-1:] != (self.goal_dim,):
            raise EnvConfigurationError(
                f"goals must have last dimension {self.goal_dim} for task "
                f"{self.task.name!r}, got shapes {a.shape} and {d.shape}"
            )
        return a, d

    def distances(
        self, achieved: ArrayLike, desired: ArrayLike
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Distance terms between goal encodings of any broadcastable leading shape (numpy
        reference of the compiled :func:`rolling_env.envs.kernels.goal_distances`).

        :return: ``(distance, distance_object, distance_sphere, spin_error)``; the first
            three in metres, the spin error in radians; zeros for unused terms.
        """
        a, d = self.check_goals(achieved, desired)
        shape = np.broadcast_shapes(a.shape[:-1], d.shape[:-1])
        d_obj = np.zeros(shape)
        d_sph = np.zeros(shape)
        spin = np.zeros(shape)
        i = self.task.slot("object")
        if i >= 0:
            half = self._v_half_span
            v_a = self.metric.v_min + (a[..., i + 2] + 1.0) * half
            v_d = self.metric.v_min + (d[..., i + 2] + 1.0) * half
            u_a = np.arctan2(a[..., i + 1], a[..., i])
            u_d = np.arctan2(d[..., i + 1], d[..., i])
            d_obj = self.object_distance(u_a, v_a, u_d, v_d)
        i = self.task.slot("sphere")
        if i >= 0:
            ax, ay, az = a[..., i], a[..., i + 1], a[..., i + 2]
            bx, by, bz = d[..., i], d[..., i + 1], d[..., i + 2]
            cross = np.sqrt(
                (ay * bz - az * by) ** 2 + (az * bx - ax * bz) ** 2 + (ax * by - ay * bx) ** 2
            )
            d_sph = self.sphere_radius * np.arctan2(cross, ax * bx + ay * by + az * bz)
        i = self.task.slot("spin")
        if i >= 0:
            c_a, s_a, c_d, s_d = a[..., i], a[..., i + 1], d[..., i], d[..., i + 1]
            spin = np.abs(np.arctan2(s_a * c_d - c_a * s_d, c_a * c_d + s_a * s_d))
        total = d_obj + d_sph + self.sphere_radius * spin
        return total, d_obj, d_sph, spin

    def object_distance(
        self, u_1: ArrayLike, v_1: ArrayLike, u_2: ArrayLike, v_2: ArrayLike
    ) -> FloatArray:
        """The object term (metres): geodesic on X with a table, else the chart metric.

        v is clipped to the v-range first (decoding ``v_n`` may round a hair outside; the
        compiled kernel clamps the same way).
        """
        if self.geodesic is None:
            return self.metric.distance(u_1, v_1, u_2, v_2)
        low, high = self.metric.v_min, self.metric.v_max
        return geodesic_distance(
            self.geodesic, u_1, np.clip(v_1, low, high), u_2, np.clip(v_2, low, high)
        )

    def success(self, d_obj: ArrayLike, d_sph: ArrayLike, spin: ArrayLike) -> NDArray[np.bool_]:
        """Every used distance term within its tolerance (numpy reference;
        :func:`within_tolerances` at this goal space's tolerances)."""
        return within_tolerances(self.task, d_obj, d_sph, spin, self.tolerances, self.sphere_radius)


def within_tolerances(
    task: str | Task,
    d_obj: ArrayLike,
    d_sph: ArrayLike,
    spin_error: ArrayLike,
    term_tolerances_m: tuple[float, float, float],
    sphere_radius: float,
) -> NDArray[np.bool_]:
    """Whether every term the task uses is within its tolerance: the one success test.

    The per-term distances are those of the env's info (``distance_object``,
    ``distance_sphere``, ``spin_error``), so a recorded episode can be scored at any
    tolerances after the fact (:data:`rolling_env.envs.arguments.TOLERANCE_TIERS`).

    :param task: the task (or its name); unused terms are ignored.
    :param d_obj: object-contact distance, metres, any shape.
    :param d_sph: sphere-contact great-circle distance ``R_s * angle``, metres.
    :param spin_error: wrapped spin error, radians; compared as the arc ``R_s * spin_error``.
    :param term_tolerances_m: ``(object, sphere, spin)`` thresholds in metres
        (:meth:`~rolling_env.envs.arguments.EnvArguments.term_tolerances`).
    :param sphere_radius: R_s (metres).
    :return: boolean array of the broadcast shape of the distances.
    """
    task = get_task(task)
    tol_object, tol_sphere, tol_spin = term_tolerances_m
    d_obj, d_sph, spin_error = (np.asarray(x, dtype=np.float64) for x in (d_obj, d_sph, spin_error))
    ok = np.ones(np.broadcast_shapes(d_obj.shape, d_sph.shape, spin_error.shape), dtype=bool)
    if task.uses_object:
        ok = ok & (d_obj <= tol_object)
    if task.uses_sphere:
        ok = ok & (d_sph <= tol_sphere)
    if task.uses_spin:
        ok = ok & (float(sphere_radius) * spin_error <= tol_spin)
    return ok
