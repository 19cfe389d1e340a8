"""An independent, coordinate-free 3-D rigid-body model of a sphere rolling on a surface.

Nothing here uses the paper's Eq. 7-13 or rolling_env.kinematics: the surface is a symbolic
parametrisation ``p(u, v)`` in 3-D (sympy derives its Jacobians), the sphere is a rigid body
with a rotation matrix, and the contact follows from rigid-body velocity kinematics:

- the sphere's centre is ``c = p + R_s n`` (``n`` the outward unit normal at the contact);
- the sphere spins at ``w_sph = -(w_x x_g + w_y y_g + w_z z_g)`` (world frame);
- the sphere's material point at the contact moves at ``c_dot - R_s w_sph x n``, which is
  ``-(v_x x_g + v_y y_g)`` (the object's contact point moves at ``(v_x, v_y)`` relative to the
  sphere's), so ``c_dot = R_s w_sph x n - (v_x x_g + v_y y_g)``;
- ``c_dot = (J_p + R_s J_n) [u_dot, v_dot]`` is solved in the tangent plane, and
  ``Rot_dot = [w_sph]_x Rot``.

``(u_s, v_s, psi)`` are read off the 3-D state with the chart of Eq. 6 and the definition
``x_s = cos(psi) x_g - sin(psi) y_g`` of Montana's reflection ``R_psi``.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import sympy as sp
from scipy.integrate import solve_ivp

u_sym, v_sym = sp.symbols("u v", real=True)


class ReferenceSurface:
    """A parametrised surface ``p(u, v)`` with symbolic first and second derivatives.

    :param point: sympy 3-vector expression in ``u_sym`` and ``v_sym`` (metres).
    """

    def __init__(self, point: sp.Matrix) -> None:
        p = sp.Matrix(point)
        derivatives = [
            p,
            p.diff(u_sym),
            p.diff(v_sym),
            p.diff(u_sym, 2),
            p.diff(u_sym, v_sym),
            p.diff(v_sym, 2),
        ]
        self._fn = sp.lambdify((u_sym, v_sym), sp.Matrix.hstack(*derivatives), "numpy")

    @classmethod
    def extrusion(cls, radius: sp.Expr, alpha: float) -> ReferenceSurface:
        """Prism ``[R(u) cos u, R(u) sin u, alpha v]`` for a sympy expression ``R(u)``."""
        return cls(sp.Matrix([radius * sp.cos(u_sym), radius * sp.sin(u_sym), alpha * v_sym]))

    def geometry(self, u: float, v: float) -> dict[str, np.ndarray]:
        """Point, tangent frame, unit normal and the normal's Jacobian at (u, v)."""
        m = np.asarray(self._fn(u, v), dtype=float)
        p, p_u, p_v, p_uu, p_uv, p_vv = (m[:, k] for k in range(6))
        cross = np.cross(p_u, p_v)
        norm = np.linalg.norm(cross)
        n = cross / norm

        def normal_derivative(d_cross: np.ndarray) -> np.ndarray:
            return (d_cross - n * (n @ d_cross)) / norm

        n_u = normal_derivative(np.cross(p_uu, p_v) + np.cross(p_u, p_uv))
        n_v = normal_derivative(np.cross(p_uv, p_v) + np.cross(p_u, p_vv))
        x_g = p_u / np.linalg.norm(p_u)
        y_g = p_v / np.linalg.norm(p_v)
        return {
            "p": p,
            "p_u": p_u,
            "p_v": p_v,
            "n": n,
            "n_u": n_u,
            "n_v": n_v,
            "x_g": x_g,
            "y_g": y_g,
            "z_g": np.cross(x_g, y_g),
        }


def sphere_body_frame(u_s: float, v_s: float) -> np.ndarray:
    """Columns x_s, y_s, z_s of the sphere chart (Eq. 6) in body coordinates."""
    f_u = np.array([-np.sin(u_s) * np.cos(v_s), np.sin(u_s) * np.sin(v_s), np.cos(u_s)])
    f_v = np.array([-np.sin(v_s), -np.cos(v_s), 0.0])
    return np.column_stack([f_u, f_v, np.cross(f_u, f_v)])


def initial_rotation(surface: ReferenceSurface, state: np.ndarray) -> np.ndarray:
    """Sphere rotation (body -> world) realising chart state ``[u_g, v_g, u_s, v_s, psi]``."""
    u_g, v_g, u_s, v_s, psi = state
    g = surface.geometry(u_g, v_g)
    world = np.column_stack(
        [
            np.cos(psi) * g["x_g"] - np.sin(psi) * g["y_g"],
            -np.sin(psi) * g["x_g"] - np.cos(psi) * g["y_g"],
            -g["n"],
        ]
    )
    return world @ sphere_body_frame(u_s, v_s).T


def read_chart(surface: ReferenceSurface, u: float, v: float, rotation: np.ndarray, r_s: float):
    """``(u_s, v_s, psi)`` of the 3-D configuration."""
    g = surface.geometry(u, v)
    contact_body = rotation.T @ (-r_s * g["n"]) / r_s
    u_s = np.arcsin(np.clip(contact_body[2], -1.0, 1.0))
    v_s = np.arctan2(-contact_body[1], contact_body[0])
    x_s = rotation @ sphere_body_frame(u_s, v_s)[:, 0]
    psi = np.arctan2(-(x_s @ g["y_g"]), x_s @ g["x_g"])
    return u_s, v_s, psi


def _hat(w: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def simulate_reference(
    surface: ReferenceSurface,
    state0: np.ndarray,
    r_s: float,
    t_eval: np.ndarray,
    omega: Callable[[float], np.ndarray],
    slip: Callable[[float], np.ndarray] | None = None,
    rtol: float = 1e-12,
    atol: float = 1e-13,
) -> np.ndarray:
    """Chart states (N, 5) of the 3-D rigid-body model at ``t_eval`` (DOP853, tight)."""

    def rhs(t: float, y: np.ndarray) -> np.ndarray:
        u, v = y[0], y[1]
        rotation = y[2:].reshape(3, 3)
        g = surface.geometry(u, v)
        w = omega(t)
        w_sphere = -(w[0] * g["x_g"] + w[1] * g["y_g"] + w[2] * g["z_g"])
        c_dot = r_s * np.cross(w_sphere, g["n"])
        if slip is not None:
            s = slip(t)
            c_dot = c_dot - (s[0] * g["x_g"] + s[1] * g["y_g"])
        jac = np.column_stack([g["p_u"] + r_s * g["n_u"], g["p_v"] + r_s * g["n_v"]])
        uv_dot = np.linalg.lstsq(jac, c_dot, rcond=None)[0]
        return np.concatenate([uv_dot, (_hat(w_sphere) @ rotation).ravel()])

    y0 = np.concatenate([state0[:2], initial_rotation(surface, state0).ravel()])
    sol = solve_ivp(
        rhs, (t_eval[0], t_eval[-1]), y0, method="DOP853", t_eval=t_eval, rtol=rtol, atol=atol
    )
    assert sol.success, sol.message
    out = np.empty((len(t_eval), 5))
    for k, y in enumerate(sol.y.T):
        rotation = y[2:].reshape(3, 3)
        out[k] = [y[0], y[1], *read_chart(surface, y[0], y[1], rotation, r_s)]
    return out
