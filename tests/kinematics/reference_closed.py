"""An independent 3-D simulation of a sphere rolling on a closed analytic surface, no charts.

The pattern of :mod:`tests.kinematics.reference_3d` (sphere centre ``c`` and rotation ``Q``,
body -> world, as a rigid body), with the contact found by an *independent closest-point
projection* of ``c`` onto the closed surface written from its implicit description only:

- capsule (segment of the axis from 0 to L, radius r): the nearest axis point ``k`` and
  ``p = k + r (c - k) / |c - k|`` (closed form);
- torus (ring R, tube r): the nearest ring point ``k = R (c_x, c_y, 0) / |(c_x, c_y)|`` and
  ``p = k + r (c - k) / |c - k|`` (closed form);
- ellipsoid ``sum x_i^2 / a_i^2 = 1``: ``p_i = c_i a_i^2 / (a_i^2 + mu)`` with the Lagrange
  multiplier ``mu > 0`` the root of ``sum a_i^2 c_i^2 / (a_i^2 + mu)^2 = 1`` (a 1-D root
  solve, :func:`scipy.optimize.brentq` to machine precision).

The normal is ``n = (c - p) / |c - p|``. Inputs are in world coordinates (no contact frame
is needed): the sphere spins at ``w_sph = -omega``, its centre moves at ``c_dot = R_s w_sph x
n - (s - (s . n) n)`` (``s`` the object's contact-point velocity relative to the sphere's)
and ``Q_dot = [w_sph]_x Q``. Nothing from rolling_env is used but the shapes' parameters.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

Vector = np.ndarray


@dataclass
class Shape:
    """A closed analytic surface placed by ``centre`` and ``rotation`` (local -> world)."""

    kind: str  # "ellipsoid", "capsule" or "torus"
    params: tuple[float, ...]  # (a, b, c) | (r, L) | (R, r)
    centre: Vector
    rotation: Vector

    def project(self, c: Vector) -> Vector:
        """The closest surface point to the outside point ``c`` (world, metres)."""
        local = self.rotation.T @ (c - self.centre)
        if self.kind == "ellipsoid":
            axes = np.asarray(self.params)
            sq = axes**2

            def g(mu: float) -> float:
                return float(np.sum(sq * local**2 / (sq + mu) ** 2) - 1.0)

            hi = float(np.linalg.norm(local) * axes.max()) + 1e-12  # g(hi) < 0
            mu = brentq(g, 0.0, hi, xtol=1e-30, rtol=4 * np.finfo(float).eps, maxiter=500)
            p = local * sq / (sq + mu)
        elif self.kind == "capsule":
            r, length = self.params
            k = np.array([0.0, 0.0, np.clip(local[2], 0.0, length)])
            p = k + r * (local - k) / np.linalg.norm(local - k)
        elif self.kind == "torus":
            big, r = self.params
            k = big * np.array([local[0], local[1], 0.0]) / np.hypot(local[0], local[1])
            p = k + r * (local - k) / np.linalg.norm(local - k)
        else:  # pragma: no cover
            raise ValueError(self.kind)
        return self.centre + self.rotation @ p


def _hat(w: Vector) -> Vector:
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


@dataclass
class Reference:
    contact: np.ndarray  # (N, 3) m
    rotation: np.ndarray  # (N, 3, 3) body -> world
    gap: float  # max | |c - p| - R_s | (m): the simulation's own check


def simulate(
    shape: Shape,
    contact0: Vector,
    normal0: Vector,
    rotation0: Vector,
    sphere_radius: float,
    t_eval: np.ndarray,
    omega: Callable[[float], Vector],
    slip: Callable[[float], Vector] | None = None,
    rtol: float = 1e-11,
    atol: float = 1e-13,
) -> Reference:
    """Roll from the contact ``contact0`` (normal ``normal0``) with the sphere at
    ``rotation0`` (body -> world); world inputs; sampled at ``t_eval``."""

    def rhs(t: float, y: Vector) -> Vector:
        c = y[:3]
        n = c - shape.project(c)
        n /= np.linalg.norm(n)
        w_sphere = -np.asarray(omega(t))
        c_dot = sphere_radius * np.cross(w_sphere, n)
        if slip is not None:
            s = np.asarray(slip(t))
            c_dot = c_dot - (s - (s @ n) * n)
        return np.concatenate([c_dot, (_hat(w_sphere) @ y[3:].reshape(3, 3)).ravel()])

    y0 = np.concatenate([contact0 + sphere_radius * normal0, np.asarray(rotation0).ravel()])
    sol = solve_ivp(
        rhs, (t_eval[0], t_eval[-1]), y0, method="DOP853", t_eval=t_eval, rtol=rtol, atol=atol
    )
    assert sol.success, sol.message
    contacts = np.array([shape.project(c) for c in sol.y[:3].T])
    gap = float(np.max(np.abs(np.linalg.norm(sol.y[:3].T - contacts, axis=1) - sphere_radius)))
    return Reference(contacts, sol.y[3:].T.reshape(-1, 3, 3), gap)
