"""Two-roll planner: near-goal steering of both contacts (and the spin) by re-planned rolls.

Used by :func:`agents.scripted.scripted_omega` once both contacts are near their goals;
pure model-based, from the true state and goal.

Geometry (the tangent-plane model of the contact)
-------------------------------------------------
In metric units a roll moves the object contact by ``a`` (in ``(x_g, y_g)``) and the
sphere contact by ``b = R_psi a`` (in the sphere chart's ``(e_u, e_v)``, tested against
the Eq. 12 vector fields in tests/agents/test_agents_scripted.py). With complex numbers
``A = a_x + i a_y``, ``R_psi a`` is ``conj(A) e^{-i psi}``, so with the object error
``E_1 = e_obj`` and ``E_2 = conj(e_sph)`` a sequence of rolls ``A_k`` at spins ``psi_k``
reaches both contact goals when

    sum_k A_k = E_1,        sum_k A_k z_k = E_2,        z_k = e^{i psi_k}.

A roll at fixed psi leaves the *mismatch* ``z E_1 - E_2`` unchanged: only spinning (``w_z``,
drilling about the normal, which moves psi and nothing else) changes it. That is the
nonholonomy of the contacts task (the brackets ``[g1, g3]``, ``[g2, g3]`` of Eq. 13), and
it is why a pursuit that closes both distances at once has to keep turning: its speed is
limited by the spin rate, which makes its final approach slow (geometric, a few per cent
per step). Two rolls with a spin between them solve the equations exactly for any
``z_1 != z_2``:

    A_1 = (E_2 - z_2 E_1) / (z_1 - z_2),        A_2 = (z_1 E_1 - E_2) / (z_1 - z_2).

The plan "spin to psi_1, roll A_1, spin to psi_2, roll A_2 (full task: spin to the goal
psi)" takes the time ``T = sum |spin| / w_max + sum |A_k| / v_max(A_k)`` (``v_max`` from the
joint saturation of ``(w_x, w_y)``). The planner minimises ``T`` over ``psi_1, psi_2`` on a
fixed grid of angles plus the current psi (so rolling on is always a candidate), the psi of
a single straight roll, and the goal psi; plans whose first roll would leave the object's
v-range are excluded. It executes the first part of the best plan for one control step and
re-plans at the next. Because the tail of a plan is itself a plan of the same family
(grid angles stay grid angles), the optimal time-to-go of the model falls by one control
step per step: the model's plan converges in finite time. The model's error over a roll of
length ``L`` at distance ``d`` from the goal is ``O(d L)`` on the object (the error's scale
``sqrt(S1)`` is taken at the contact) and ``O(d^2 L)`` on the sphere (the great-circle log
map), both tested against the kinematics; it shrinks with the distance and re-planning
corrects it. Far from the goal the flat model is poor on a 1 cm sphere, so
:func:`agents.scripted.scripted_omega` uses its pursuit there and this planner only within
``ControllerGains.plan_distance``.

Frame. The sphere error and psi are taken in the sphere chart whose pole axis is the goal's
own north direction (:func:`agents.scripted.goal_sphere_frame`): it puts the goal on that
chart's equator, so near the goal the frame is well conditioned (the chart of Eq. 6 turns
arbitrarily fast near its poles ``u_s = +-pi/2``, and a plan made in it chases the frame).
While rolling, the spin in that chart is held (:func:`agents.scripted.goal_frame_hold_spin`,
from the kinematics' vector fields), so the plan's psi stays what it planned. Degenerate
pairs (``psi_1`` within ``min_spin`` of ``psi_2``, where the rolls grow like
``1 / |z_1 - z_2|``) are excluded; single rolls at a candidate psi count when the sphere
error they leave is below ``one_roll_residual``; parts shorter than ``eps_roll`` /
``eps_spin`` count as done (a roll of a few micrometres is not worth a step).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from rolling_env.kinematics import wrap_angle

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]
BoolArray = NDArray[np.bool_]


@dataclass(frozen=True)
class TwoRollPlan:
    """Best plan of each row, all arrays (B,).

    :param psi_1: spin before the first roll (rad).
    :param roll_1: first roll, complex ``a_x + i a_y`` (metres, object frame).
    :param psi_2: spin before the second roll (rad).
    :param roll_2: second roll (metres).
    :param time: the plan's duration in the model (seconds); inf if no plan is feasible.
    """

    psi_1: FloatArray
    roll_1: ComplexArray
    psi_2: FloatArray
    roll_2: ComplexArray
    time: FloatArray


def roll_speed_limit(
    roll: ComplexArray, p: FloatArray, sphere_radius: float, w_max: float
) -> FloatArray:
    """Largest speed (m/s) of a roll in the direction of ``roll`` under ``|w_x|, |w_y| <= w_max``.

    From ``a = R_s (-p w_y, w_x)``: ``w_x = a_y / R_s`` and ``w_y = -a_x / (R_s p)``.

    :param roll: (..., ) complex direction (any length > 0).
    :param p: (..., ) ``S1^(3/2) / D = 1 / (1 + R_s k_nu)`` at the contact.
    """
    length = np.maximum(np.abs(roll), 1e-300)
    peak = np.maximum(np.abs(roll.imag), np.abs(roll.real) / p) / length
    return sphere_radius * w_max / np.maximum(peak, 1e-12)


def plan_two_rolls(
    e_obj: FloatArray,
    e_sph: FloatArray,
    psi: FloatArray,
    p: FloatArray,
    *,
    sphere_radius: float,
    max_angular_speed: float,
    goal_psi: FloatArray | None = None,
    v_room: tuple[FloatArray, FloatArray] | None = None,
    alpha: float = 1.0,
    n_angles: int = 24,
    min_spin: float = 0.05,
    one_roll_residual: float = 0.0,
) -> TwoRollPlan:
    """The minimum-time two-roll plan of the tangent-plane model, for each row.

    :param e_obj: (B, 2) object error ``(sqrt(S1) wrap(du), alpha dv)`` (metres).
    :param e_sph: (B, 2) sphere error in ``(e_u, e_v)`` (metres, great-circle vector).
    :param psi: (B,) current spin (rad).
    :param p: (B,) ``1 / (1 + R_s k_nu)`` at the contact.
    :param sphere_radius: ``R_s`` (metres).
    :param max_angular_speed: limit of each angular-velocity component (rad/s).
    :param goal_psi: (B,) goal spin (full task: the final spin enters the time), or None.
    :param v_room: ``(below, above)`` (B,) each: how far ``v_g`` may move down and up (rad)
        in the first roll; None: unlimited.
    :param alpha: the surface's ``alpha`` (metres per radian of ``v``).
    :param n_angles: grid of spin angles (``2 pi k / n_angles``).
    :param min_spin: smallest spin between the two rolls (rad): below it the rolls grow
        like ``1 / |z_1 - z_2|`` and carry no useful information.
    :param one_roll_residual: single rolls ``A = E_1`` at a candidate psi are plans too
        when the sphere error they leave, ``|z E_1 - E_2|``, is at most this (metres).
    """
    w_max = float(max_angular_speed)
    e1 = e_obj[:, 0] + 1j * e_obj[:, 1]
    e2 = e_sph[:, 0] - 1j * e_sph[:, 1]
    grid = np.broadcast_to(2.0 * np.pi * np.arange(n_angles) / n_angles, (psi.size, n_angles))
    # the spin of one straight roll that moves both contacts along their errors
    straight = np.angle(e2) - np.angle(e1)
    extra = [psi, straight] + ([goal_psi] if goal_psi is not None else [])
    candidates = np.concatenate([np.stack(extra, axis=-1), grid], axis=-1)  # (B, K)
    psi_1 = candidates[:, :, None]  # (B, K, 1)
    psi_2 = candidates[:, None, :]  # (B, 1, K)
    z_1, z_2 = np.exp(1j * psi_1), np.exp(1j * psi_2)
    gap = z_1 - z_2
    usable = np.abs(gap) >= 2.0 * np.sin(0.5 * min_spin)
    safe_gap = np.where(usable, gap, 1.0)
    roll_1: ComplexArray = np.asarray(
        (e2[:, None, None] - z_2 * e1[:, None, None]) / safe_gap, dtype=np.complex128
    )
    roll_2: ComplexArray = np.asarray(
        (z_1 * e1[:, None, None] - e2[:, None, None]) / safe_gap, dtype=np.complex128
    )
    # the diagonal psi_1 = psi_2: one roll A_1 = E_1, a plan if it leaves a small enough error
    diagonal = np.arange(candidates.shape[1])
    one_roll = np.abs(z_1[:, :, 0] * e1[:, None] - e2[:, None]) <= one_roll_residual
    usable[:, diagonal, diagonal] = one_roll
    roll_1[:, diagonal, diagonal] = np.where(one_roll, e1[:, None], 0.0)
    roll_2[:, diagonal, diagonal] = 0.0
    pp = p[:, None, None]
    rs = float(sphere_radius)
    time = (
        np.abs(wrap_angle(psi_1 - psi[:, None, None])) / w_max
        + np.abs(roll_1) / roll_speed_limit(roll_1, pp, rs, w_max)
        + np.abs(wrap_angle(psi_2 - psi_1)) / w_max
        + np.abs(roll_2) / roll_speed_limit(roll_2, pp, rs, w_max)
    )
    if goal_psi is not None:
        time = time + np.abs(wrap_angle(goal_psi[:, None, None] - psi_2)) / w_max
    feasible = usable
    if v_room is not None:
        dv = roll_1.imag / float(alpha)
        below, above = v_room
        feasible = feasible & (dv >= -below[:, None, None]) & (dv <= above[:, None, None])
    time = np.where(feasible, time, np.inf)
    flat = time.reshape(psi.size, -1)
    best = np.argmin(flat, axis=-1)
    rows = np.arange(psi.size)
    i_1, i_2 = np.divmod(best, candidates.shape[1])
    return TwoRollPlan(
        psi_1=candidates[rows, i_1],
        roll_1=roll_1[rows, i_1, i_2],
        psi_2=candidates[rows, i_2],
        roll_2=roll_2[rows, i_1, i_2],
        time=flat[rows, best],
    )


def rolling_rates(
    velocity: FloatArray, p: FloatArray, sphere_radius: float, max_angular_speed: float
) -> FloatArray:
    """``(w_x, w_y)`` (B, 2) that roll the object contact at metric ``velocity`` (B, 2), m/s.

    Inverts ``a = R_s (-p w_y, w_x)`` and saturates both components jointly at
    ``max_angular_speed``, which keeps the direction of the roll.
    """
    rates = np.empty_like(velocity)
    rates[:, 0] = velocity[:, 1] / sphere_radius
    rates[:, 1] = -velocity[:, 0] / (sphere_radius * p)
    peak = np.max(np.abs(rates), axis=-1)
    rates *= np.minimum(1.0, max_angular_speed / np.maximum(peak, 1e-12))[:, None]
    return rates


def first_part_omega(
    plan: TwoRollPlan,
    psi: FloatArray,
    p: FloatArray,
    *,
    sphere_radius: float,
    max_angular_speed: float,
    control_dt: float,
    goal_psi: FloatArray | None = None,
    hold_spin: Callable[[NDArray[np.intp], FloatArray], FloatArray] | None = None,
    roll_gain: float = 1.0,
    eps_roll: float = 1e-5,
    eps_spin: float = 1e-4,
) -> FloatArray:
    """Angular velocities (B, 3) of the first part of each row's plan (:func:`plan_two_rolls`).

    The parts, in order: spin to ``psi_1``; roll ``A_1``; spin to ``psi_2``; roll ``A_2``;
    (full task) spin to ``goal_psi``. A part shorter than ``eps_roll`` (metres) or
    ``eps_spin`` (rad) counts as done. A spin is deadbeat (``w_z = angle / control_dt``,
    saturated at ``max_angular_speed``); a roll moves ``roll_gain`` times the rest of its
    length per step at most, with ``w_z = hold_spin(rows, rates)`` (the spin that keeps the
    planning psi constant while rolling at ``rates = (w_x, w_y)``; None: ``w_z = 0``). Rows
    without a feasible plan (time inf) get zeros.

    :param psi: (B,) the spin the plan was made from; :param p: (B,) as in the plan.
    :param control_dt: the control period (s).
    """
    w_max = float(max_angular_speed)
    spins = [wrap_angle(plan.psi_1 - psi), wrap_angle(plan.psi_2 - plan.psi_1)]
    rolls = [plan.roll_1, plan.roll_2]
    final_spin = wrap_angle(goal_psi - plan.psi_2) if goal_psi is not None else np.zeros_like(psi)
    omega = np.zeros((psi.size, 3))
    todo = np.isfinite(plan.time)
    for spin, roll in zip(spins, rolls):
        spinning = todo & (np.abs(spin) > eps_spin)
        omega[spinning, 2] = np.clip(spin[spinning] / control_dt, -w_max, w_max)
        todo &= ~spinning
        rolling = todo & (np.abs(roll) > eps_roll)
        velocity = roll_gain * np.stack([roll.real, roll.imag], axis=-1)[rolling] / control_dt
        omega[rolling, :2] = rolling_rates(velocity, p[rolling], sphere_radius, w_max)
        if hold_spin is not None:
            hold = hold_spin(np.flatnonzero(rolling), omega[rolling, :2])
            omega[rolling, 2] = np.clip(hold, -w_max, w_max)
        todo &= ~rolling
    spinning = todo & (np.abs(final_spin) > eps_spin)
    omega[spinning, 2] = np.clip(final_spin[spinning] / control_dt, -w_max, w_max)
    return omega
