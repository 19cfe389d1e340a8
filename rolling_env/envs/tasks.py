"""Contact-reconfiguration tasks: goal encodings and physical distances.

A *configuration* of the rolling contact is the kinematic state
``x = [u_g, v_g, u_s, v_s, psi]``. A task says which part of it the goal constrains and
encodes that part as a float vector in [-1, 1] without chart singularities:

============  ==================================================  =========
task          goal encoding                                       goal_dim
============  ==================================================  =========
``object``    ``cos u_g, sin u_g, v_n``                           3
``contacts``  ``+ n_s`` (unit contact point on the sphere, 3)     6
``full``      ``+ cos psi, sin psi``                              8
============  ==================================================  =========

with ``v_n = 2 (v_g - v_min) / (v_max - v_min) - 1`` and
``n_s = [cos u_s cos v_s, -cos u_s sin v_s, sin u_s]`` (the sphere chart of Eq. 6 divided
by R_s), which is regular at the chart poles ``u_s = +-pi/2``.

Distances (metres), all computed from encodings alone, so HER can relabel goals:

- **object**: the surface metric of the paper's chart, ``ds^2 = S1 du^2 + alpha^2 dv^2``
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
every used term (with the spin as ``R_s e_psi``) is at most the tolerance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rolling_env.errors import EnvConfigurationError

FloatArray = NDArray[np.float64]

TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class Task:
    """Which part of the configuration a goal constrains.

    :param name: ``"object"``, ``"contacts"`` or ``"full"``.
    :param uses_sphere: the goal fixes the contact point on the sphere.
    :param uses_spin: the goal fixes the spin angle psi.
    """

    name: str
    uses_sphere: bool
    uses_spin: bool

    @property
    def goal_dim(self) -> int:
        """Length of the goal encoding."""
        return 3 + 3 * self.uses_sphere + 2 * self.uses_spin


TASKS = {
    "object": Task("object", uses_sphere=False, uses_spin=False),
    "contacts": Task("contacts", uses_sphere=True, uses_spin=False),
    "full": Task("full", uses_sphere=True, uses_spin=True),
}


def get_task(name: str) -> Task:
    """Look up a task by name or raise :class:`EnvConfigurationError` listing the choices."""
    try:
        return TASKS[name]
    except (KeyError, TypeError):
        raise EnvConfigurationError(f"task must be one of {sorted(TASKS)}, got {name!r}") from None


def sphere_point(u_s: ArrayLike, v_s: ArrayLike) -> FloatArray:
    """Unit contact point on the sphere ``f_s(u_s, v_s) / R_s`` (Eq. 6), shape (..., 3)."""
    u_s = np.asarray(u_s, dtype=np.float64)
    v_s = np.asarray(v_s, dtype=np.float64)
    cos_u = np.cos(u_s)
    return np.stack([cos_u * np.cos(v_s), -cos_u * np.sin(v_s), np.sin(u_s)], axis=-1)


class ObjectMetric:
    """Tabulated cross-section arc length ``C(u, v)`` for the surface distance ``d_obj``.

    :param surface: anything with ``radius_derivatives(u, v)``, ``alpha`` and ``v_range``.
    :param n_u: grid intervals over one turn of u.
    :param n_v: grid intervals over the valid v-range.
    """

    def __init__(self, surface: object, n_u: int = 256, n_v: int = 64) -> None:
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
        self._arc_rows = arc.tolist()
        self._perimeter_list = self.perimeter.tolist()
        self.max_distance = float(
            math.hypot(0.5 * self.perimeter.max(), self.alpha * (self.v_max - self.v_min))
        )

    # ------------------------------------------------------------------ batched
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

    # ------------------------------------------------------------------ scalar
    def distance_scalar(self, u_1: float, v_1: float, u_2: float, v_2: float) -> float:
        """Plain-float version of :meth:`distance` (used by the single env's step)."""
        v_mid = 0.5 * (v_1 + v_2)
        v_mid = min(max(v_mid, self.v_min), self.v_max)
        tv = (v_mid - self.v_min) / self.h_v
        iv = min(int(tv), self.n_v - 1)
        fv = tv - iv
        low_row = self._arc_rows[iv]
        high_row = self._arc_rows[iv + 1]
        arcs = []
        for u in (u_1, u_2):
            tu = (u % TWO_PI) / self.h_u
            iu = min(int(tu), self.n_u - 1)
            fu = tu - iu
            low = (1.0 - fu) * low_row[iu] + fu * low_row[iu + 1]
            high = (1.0 - fu) * high_row[iu] + fu * high_row[iu + 1]
            arcs.append((1.0 - fv) * low + fv * high)
        perimeter = (1.0 - fv) * self._perimeter_list[iv] + fv * self._perimeter_list[iv + 1]
        d_arc = abs(arcs[1] - arcs[0])
        d_arc = min(d_arc, perimeter - d_arc)
        return math.hypot(d_arc, self.alpha * (v_2 - v_1))


class GoalSpace:
    """Goal encodings and distances of one task on one surface and sphere.

    :param task: the task.
    :param metric: the object's :class:`ObjectMetric`.
    :param sphere_radius: R_s (metres).
    :param tolerance: success threshold on every distance term (metres).
    """

    def __init__(
        self, task: Task, metric: ObjectMetric, sphere_radius: float, tolerance: float
    ) -> None:
        self.task = task
        self.metric = metric
        self.sphere_radius = float(sphere_radius)
        self.tolerance = float(tolerance)
        self.goal_dim = task.goal_dim
        self.max_distance = (
            metric.max_distance
            + math.pi * self.sphere_radius * task.uses_sphere
            + math.pi * self.sphere_radius * task.uses_spin
        )
        self._v_half_span = 0.5 * (metric.v_max - metric.v_min)

    def v_normalised(self, v_g: ArrayLike) -> FloatArray:
        """``v_n`` in [-1, 1] (clipped) from v_g."""
        v_n = (np.asarray(v_g, dtype=np.float64) - self.metric.v_min) / self._v_half_span - 1.0
        return np.clip(v_n, -1.0, 1.0)

    def encode(self, states: ArrayLike, sphere_points: ArrayLike | None = None) -> FloatArray:
        """Goal encoding of configurations.

        :param states: shape (..., 5), ``[u_g, v_g, u_s, v_s, psi]``.
        :param sphere_points: optional shape (..., 3) unit contact points on the sphere
            (read off the singularity-free orientation); computed from u_s, v_s otherwise.
        :return: shape (..., goal_dim), float64 in [-1, 1].
        """
        states = np.asarray(states, dtype=np.float64)
        parts = [
            np.cos(states[..., 0:1]),
            np.sin(states[..., 0:1]),
            self.v_normalised(states[..., 1:2]),
        ]
        if self.task.uses_sphere:
            if sphere_points is None:
                sphere_points = sphere_point(states[..., 2], states[..., 3])
            parts.append(np.clip(sphere_points, -1.0, 1.0))
        if self.task.uses_spin:
            parts += [np.cos(states[..., 4:5]), np.sin(states[..., 4:5])]
        return np.concatenate(parts, axis=-1)

    def distances(
        self, achieved: ArrayLike, desired: ArrayLike
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Distance terms between goal encodings of any broadcastable leading shape.

        :return: ``(distance, distance_object, distance_sphere, spin_error)``; the first
            three in metres, the spin error in radians; zeros for unused terms.
        """
        a = np.asarray(achieved, dtype=np.float64)
        d = np.asarray(desired, dtype=np.float64)
        if a.shape[-1:] != (self.goal_dim,) or d.shape[-1:] != (self.goal_dim,):
            raise EnvConfigurationError(
                f"goals must have last dimension {self.goal_dim} for task "
                f"{self.task.name!r}, got shapes {a.shape} and {d.shape}"
            )
        half = self._v_half_span
        v_a = self.metric.v_min + (a[..., 2] + 1.0) * half
        v_d = self.metric.v_min + (d[..., 2] + 1.0) * half
        d_obj = self.metric.distance(
            np.arctan2(a[..., 1], a[..., 0]), v_a, np.arctan2(d[..., 1], d[..., 0]), v_d
        )
        zero = np.zeros_like(d_obj)
        total = d_obj.copy()
        d_sph = zero
        spin = zero
        if self.task.uses_sphere:
            ax, ay, az = a[..., 3], a[..., 4], a[..., 5]
            bx, by, bz = d[..., 3], d[..., 4], d[..., 5]
            cross = np.sqrt(
                (ay * bz - az * by) ** 2 + (az * bx - ax * bz) ** 2 + (ax * by - ay * bx) ** 2
            )
            d_sph = self.sphere_radius * np.arctan2(cross, ax * bx + ay * by + az * bz)
            total = total + d_sph
        if self.task.uses_spin:
            c_a, s_a, c_d, s_d = a[..., 6], a[..., 7], d[..., 6], d[..., 7]
            spin = np.abs(np.arctan2(s_a * c_d - c_a * s_d, c_a * c_d + s_a * s_d))
            total = total + self.sphere_radius * spin
        return total, d_obj, d_sph, spin

    def success(self, d_obj: ArrayLike, d_sph: ArrayLike, spin: ArrayLike) -> NDArray[np.bool_]:
        """Every used distance term within the tolerance."""
        ok = np.asarray(d_obj) <= self.tolerance
        if self.task.uses_sphere:
            ok = ok & (np.asarray(d_sph) <= self.tolerance)
        if self.task.uses_spin:
            ok = ok & (self.sphere_radius * np.asarray(spin) <= self.tolerance)
        return ok

    # ------------------------------------------------------------------ scalar
    def distances_scalar(
        self,
        u_g: float,
        v_g: float,
        n_s: tuple[float, float, float],
        psi: float,
        goal: tuple[float, float, tuple[float, float, float], float],
    ) -> tuple[float, float, float, float]:
        """Plain-float :meth:`distances` between a configuration and a decoded goal.

        :param goal: ``(u_g, v_g, n_s, psi)`` of the goal.
        """
        gu, gv, gn, gpsi = goal
        d_obj = self.metric.distance_scalar(u_g, v_g, gu, gv)
        total = d_obj
        d_sph = 0.0
        spin = 0.0
        if self.task.uses_sphere:
            ax, ay, az = n_s
            bx, by, bz = gn
            cx = ay * bz - az * by
            cy = az * bx - ax * bz
            cz = ax * by - ay * bx
            d_sph = self.sphere_radius * math.atan2(
                math.sqrt(cx * cx + cy * cy + cz * cz), ax * bx + ay * by + az * bz
            )
            total += d_sph
        if self.task.uses_spin:
            delta = psi - gpsi
            spin = abs(math.atan2(math.sin(delta), math.cos(delta)))
            total += self.sphere_radius * spin
        return total, d_obj, d_sph, spin

    def success_scalar(self, d_obj: float, d_sph: float, spin: float) -> bool:
        """Plain-float :meth:`success`."""
        tol = self.tolerance
        return (
            d_obj <= tol
            and (not self.task.uses_sphere or d_sph <= tol)
            and (not self.task.uses_spin or self.sphere_radius * spin <= tol)
        )
