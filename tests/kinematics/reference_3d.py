"""An independent, coordinate-free 3-D simulation of a sphere rolling on ``X = surface.point``.

Nothing here uses rolling_env.kinematics or the surfaces' derivative methods: the only thing
taken from the implementation is the map ``X(u, v)`` itself (``surface.point``). The sphere
is a rigid body in space with centre ``c`` and rotation ``Q`` (body -> world); each
right-hand-side evaluation finds the contact by *closest-point projection* of ``c`` onto
``X`` (Newton on ``|X(u, v) - c|^2``, derivatives of ``X`` by central differences), takes the
outward normal as ``n = (c - p) / |c - p|`` and the documented frame ``x_g`` along ``X_u``
(orthogonalised against ``n``), ``y_g = n x x_g``. Then, from rigid-body kinematics:

- the sphere spins at ``w_sph = -(w_x x_g + w_y y_g + w_z n)``;
- its material point at the contact moves at ``c_dot - R_s w_sph x n``, which must equal
  ``-(v_x x_g + v_y y_g)`` (slip: the object's contact point moves at ``(v_x, v_y)``
  relative to the sphere's), so ``c_dot = R_s w_sph x n - (v_x x_g + v_y y_g)``;
- ``Q_dot = [w_sph]_x Q``.

The finite differences only define the contact frame (to ~1e-10 rad) and the Newton
iteration; the contact point itself is the exact foot point of ``c`` on ``X``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from .rigid_body_reference import sphere_body_frame

FD_STEP = 1e-5  # radians

_STENCIL = np.array(
    [[0, 0], [1, 0], [-1, 0], [0, 1], [0, -1], [1, 1], [1, -1], [-1, 1], [-1, -1]], float
)


@dataclass
class Contact:
    u: float
    v: float
    p: np.ndarray
    x_u: np.ndarray
    x_v: np.ndarray
    normal: np.ndarray  # from the surface derivatives (used only to set up and read out)


def probe(point: Callable, u: float, v: float, h: float = FD_STEP) -> tuple[np.ndarray, ...]:
    """``X`` and its first and second derivatives at (u, v) by central differences."""
    x = point(u + h * _STENCIL[:, 0], v + h * _STENCIL[:, 1])
    x0, up, um, vp, vm, pp, pm, mp, mm = x
    return (
        x0,
        (up - um) / (2 * h),
        (vp - vm) / (2 * h),
        (up - 2 * x0 + um) / h**2,
        (pp - pm - mp + mm) / (4 * h * h),
        (vp - 2 * x0 + vm) / h**2,
    )


def contact_at(point: Callable, u: float, v: float) -> Contact:
    x, x_u, x_v, *_ = probe(point, u, v)
    normal = np.cross(x_u, x_v)
    return Contact(u, v, x, x_u, x_v, normal / np.linalg.norm(normal))


def project(point: Callable, c: np.ndarray, u: float, v: float) -> Contact:
    """Closest point of ``X`` to ``c``, by Newton's method from ``(u, v)``."""
    # Finite-difference rounding (eps |X| / h ~ 1e-12 m/rad in X_u) leaves ~1e-11 rad of
    # noise in the solution, far below the 1e-6 tolerances it is used for.
    for _ in range(30):
        x, x_u, x_v, x_uu, x_uv, x_vv = probe(point, u, v)
        d = x - c
        grad = np.array([d @ x_u, d @ x_v])
        hess = np.array(
            [
                [x_u @ x_u + d @ x_uu, x_u @ x_v + d @ x_uv],
                [x_u @ x_v + d @ x_uv, x_v @ x_v + d @ x_vv],
            ]
        )
        step = np.linalg.solve(hess, -grad)
        if np.max(np.abs(step)) < 1e-7:
            # Newton converges quadratically: the next step would be O(|step|^2) < 1e-13
            # rad, so take this one to first order without another evaluation.
            du, dv = step
            x = x + du * x_u + dv * x_v
            x_u, x_v = x_u + du * x_uu + dv * x_uv, x_v + du * x_uv + dv * x_vv
            u, v = u + du, v + dv
            break
        u, v = u + step[0], v + step[1]
    else:  # pragma: no cover - a failure of the reference, not of the model
        raise RuntimeError(f"closest-point projection did not converge at c = {c}")
    normal = np.cross(x_u, x_v)
    return Contact(u, v, x, x_u, x_v, normal / np.linalg.norm(normal))


def frame_from(contact: Contact, normal: np.ndarray) -> np.ndarray:
    """Columns ``x_g, y_g, z_g`` for the outward unit ``normal`` at ``contact``."""
    x_g = contact.x_u - (contact.x_u @ normal) * normal
    x_g /= np.linalg.norm(x_g)
    return np.column_stack([x_g, np.cross(normal, x_g), normal])


def _hat(w: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def chart_rotation(frame: np.ndarray, u_s: float, v_s: float, psi: float) -> np.ndarray:
    """Sphere rotation (body -> world) of chart angles, given the contact frame (columns)."""
    x_g, y_g, z_g = frame.T
    world = np.column_stack(
        [
            np.cos(psi) * x_g - np.sin(psi) * y_g,
            -np.sin(psi) * x_g - np.cos(psi) * y_g,
            -z_g,
        ]
    )
    return world @ sphere_body_frame(u_s, v_s).T


def quaternion_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix of a unit quaternion ``[w, x, y, z]``."""
    w, x, y, z = q / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def model_configuration(surface, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Contact point and sphere rotation (body -> world) of a model chart state (5,) or pose
    (6,): the pose's quaternion maps body to ``(x_g, y_g, z_g)`` coordinates."""
    contact = contact_at(surface.point, x[0], x[1])
    frame = frame_from(contact, contact.normal)
    if x.shape == (5,):
        return contact.p, chart_rotation(frame, *x[2:])
    return contact.p, frame @ quaternion_matrix(x[2:])


@dataclass
class Reference:
    t: np.ndarray  # (N,) s
    contact: np.ndarray  # (N, 3) m
    rotation: np.ndarray  # (N, 3, 3) body -> world
    gap: float  # max | |c - p| - R_s | over the samples (m): the simulation's own check


def simulate(
    surface,
    state0: np.ndarray,
    sphere_radius: float,
    t_eval: np.ndarray,
    omega: Callable[[float], np.ndarray],
    slip: Callable[[float], np.ndarray] | None = None,
    rtol: float = 1e-10,
    atol: float = 1e-13,
) -> Reference:
    """3-D rigid-body rolling from chart state ``state0`` (5,), sampled at ``t_eval``."""
    point = surface.point
    start = contact_at(point, state0[0], state0[1])
    frame0 = frame_from(start, start.normal)
    c0 = start.p + sphere_radius * start.normal
    q0 = chart_rotation(frame0, *state0[2:])
    guess = [start.u, start.v]

    def locate(c: np.ndarray) -> tuple[Contact, np.ndarray]:
        contact = project(point, c, *guess)
        guess[:] = [contact.u, contact.v]
        offset = c - contact.p
        return contact, frame_from(contact, offset / np.linalg.norm(offset))

    def rhs(t: float, y: np.ndarray) -> np.ndarray:
        _, frame = locate(y[:3])
        w = omega(t)
        w_sphere = -(frame @ w)
        n = frame[:, 2]
        c_dot = sphere_radius * np.cross(w_sphere, n)
        if slip is not None:
            s = slip(t)
            c_dot = c_dot - (s[0] * frame[:, 0] + s[1] * frame[:, 1])
        return np.concatenate([c_dot, (_hat(w_sphere) @ y[3:].reshape(3, 3)).ravel()])

    # Integrate sample to sample so that each read-out projection starts next to its contact.
    y = np.concatenate([c0, q0.ravel()])
    contacts = np.empty((len(t_eval), 3))
    rotations = np.empty((len(t_eval), 3, 3))
    gap = 0.0
    for k, t in enumerate(t_eval):
        if k > 0:
            sol = solve_ivp(rhs, (t_eval[k - 1], t), y, method="DOP853", rtol=rtol, atol=atol)
            assert sol.success, sol.message
            y = sol.y[:, -1]
        contact, _ = locate(y[:3])
        contacts[k], rotations[k] = contact.p, y[3:].reshape(3, 3)
        gap = max(gap, abs(np.linalg.norm(y[:3] - contact.p) - sphere_radius))
    return Reference(np.asarray(t_eval), contacts, rotations, gap)


def rotation_angle(a: np.ndarray, b: np.ndarray) -> float:
    """Angle (rad) of the rotation ``a^T b``, well conditioned near 0."""
    return float(2.0 * np.arcsin(min(1.0, np.linalg.norm(a - b) / (2.0 * np.sqrt(2.0)))))
