"""RollingContact: a sphere rolls (and may slip) on an object to a target contact (Box obs)."""

from __future__ import annotations

from rolling_env.envs.single_env import RollingContactSingleEnv


class RollingContactEnv(RollingContactSingleEnv):
    """
    ## Description

    A sphere of radius ``R_s`` (a robot fingertip) rolls, and with ``slip=True`` may slip,
    on an object whose surface was fitted from a point cloud (paper Sec. II-III). The agent
    commands the relative angular velocity (and slip velocity) at the contact and must move
    the contact from a random start to a random target configuration ("contact
    reconfiguration"). The dynamics are the corrected rolling kinematics of Eq. 11-12,
    integrated with ``substeps`` RK4 steps per ``control_dt`` on a unit-quaternion sphere
    orientation, so the sphere-chart poles ``cos u_s = 0`` are harmless.

    The configuration is ``x = [u_g, v_g, u_s, v_s, psi]``: ``(u_g, v_g)`` the contact on
    the object (section angle, skeleton parameter), ``(u_s, v_s)`` the contact on the sphere
    (latitude, longitude of Eq. 6) and ``psi`` the spin angle between the contact frames.

    ## Action Space

    ``Box(-1, 1, (3,), float32)``, or ``(5,)`` with ``slip=True``; values outside [-1, 1]
    are clipped, NaN/inf or a wrong shape raise :class:`EnvConfigurationError`.

    | Num | Action                                         | Scale               | Unit  |
    |-----|------------------------------------------------|---------------------|-------|
    | 0   | ``w_x``: relative angular velocity about x_g    | ``max_angular_speed``| rad/s |
    | 1   | ``w_y``: relative angular velocity about y_g    | ``max_angular_speed``| rad/s |
    | 2   | ``w_z``: spin about the normal z_g              | ``max_angular_speed``| rad/s |
    | 3   | ``v_x``: slip velocity along x_g (slip only)    | ``max_slip_speed``  | m/s   |
    | 4   | ``v_y``: slip velocity along y_g (slip only)    | ``max_slip_speed``  | m/s   |

    ``omega`` is the angular velocity of the object relative to the sphere in the object's
    contact frame ``(x_g, y_g, z_g)`` (``x_g`` around the section, ``y_g`` along the
    skeleton, ``z_g`` the outward normal): the sphere turns at
    ``-(w_x x_g + w_y y_g + w_z z_g)`` relative to the object. ``(v_x, v_y)`` is the velocity
    of the object's contact point relative to the sphere's. Rolling with ``w_x > 0`` moves
    the contact towards larger ``v_g`` (``v_g_dot = R_s w_x / alpha``); ``w_y > 0`` moves it
    towards smaller ``u_g``.

    ## Observation Space

    ``Box(-1, 1, (14 + goal_dim,), float32)``:

    | Num          | Observation                                              |
    |--------------|----------------------------------------------------------|
    | 0-11         | configuration and local geometry features (below)         |
    | 12 .. 11+g   | the goal encoding (``goal_dim`` g = 3 / 6 / 8 by ``task``) |
    | 12+g         | ``wrap(u_g* - u_g) / pi``                                 |
    | 13+g         | ``(v_g* - v_g) / (v_max - v_min)``                        |

    | Num | Feature                  | Meaning                                                  |
    |-----|--------------------------|----------------------------------------------------------|
    | 0-1 | ``cos u_g, sin u_g``     | section angle of the contact on the object                |
    | 2   | ``v_n``                  | ``v_g`` mapped from ``v_range`` to [-1, 1]                |
    | 3-5 | ``n_s``                  | unit contact point on the sphere (body frame, no poles)   |
    | 6-7 | ``cos psi, sin psi``     | spin angle                                               |
    | 8   | ``R_s / (R_s + R_g)``    | section radius relative to the sphere                     |
    | 9   | ``R_g,u / sqrt(S1)``     | slope of the section radius                              |
    | 10  | ``k / (1 + abs(k))``     | ``k = R_s k_nu``, section curvature in sphere units       |
    | 11  | ``R_s / (R_s + alpha)``  | skeleton scale relative to the sphere (constant)          |

    Goal encodings (see :mod:`rolling_env.envs.tasks`): ``object``:
    ``[cos u_g*, sin u_g*, v_n*]``; ``contacts`` adds ``n_s*``; ``full`` adds
    ``[cos psi*, sin psi*]``.

    ``observation="goal_frame"`` appends the goal errors in the contact frame ``(x_g,
    y_g)`` the action uses (``Box((14 + g + w,))``, ``w`` = 5 / 7 / 8 by task): the object
    error (the log map towards the goal contact along the shortest path, as long as
    ``distance_object``) and, with the sphere term, the sphere error (the great-circle log
    map, rotated into the same frame), each in tolerances and clipped in norm to 5; with
    spin, the spin error in a goal-centred frame (tolerances, clipped to [-5, 5]); then the
    shape operator ``k_xx, k_xy, k_yy`` in that frame (``R_s k``, squashed to [-1, 1]);
    docs/environments.md, "Goal-frame observation".

    ## Rewards

    With ``d`` the task distance (metres; :mod:`rolling_env.envs.tasks`: geodesic (v1) or
    chart metric (v0) on the object, great-circle on the sphere, ``R_s`` times the wrapped
    spin error) and ``d_max`` the largest task distance on this object:

    - ``dense``, ``dense_scaling="tolerance"`` (v1): ``r = -(sum_i d_i / t_i) / (sum_i s_i
      / t_i) - action_cost * mean(action**2)`` over the terms of the task, each in its
      tolerances ``t_i`` and the sum scaled by the ranges ``s = (L, pi R_s, pi)`` (``L``
      the object's surface length scale) to about [-1, 0]; ``"per_term"``: ``r = -(d_obj
      / L + d_sph / (pi R_s) + e_psi / pi) / n - action_cost * mean(action**2)``;
    - ``dense``, ``dense_scaling="total"`` (v0): ``r = -d / d_max - action_cost *
      mean(action**2)``, in about [-1, 0];
    - ``sparse``: ``r = -1`` until every task distance term is within its tolerance,
      then ``0``;
    - plus ``success_bonus`` (v1 1.0, v0 0) at every step within tolerance
      (``info["is_success"]``: that step's test, so success means holding the goal);
    - plus ``precision_bonus * mean_i (1 - d_i / t_i)`` (default 0) at every step within
      tolerance: graded by how deep inside each term's tolerance the contact is;
    - leaving the valid v-range or reaching the singularity ``D = 0`` subtracts
      ``off_surface_penalty`` (default 200, one full episode of the worst reward).

    ## Starting State and Goals

    Start and goal are drawn independently: ``u_g``, ``v_s``, ``psi`` uniform, ``v_g``
    uniform on the valid v-range less ``v_margin`` at each end, the sphere contact uniform
    by area on ``|u_s| <= 1.2`` rad, and contacts with ``1 + R_s k_nu < 0.25`` (near the
    singularity ``D = 0``) redrawn. ``max_goal_distance`` restricts goals to a task
    distance of the start. ``reset(options={"initial_state": x0, "goal": x*})`` sets either
    explicitly (5-vectors ``[u_g, v_g, u_s, v_s, psi]``).

    ## Episode End

    - Termination: the contact leaves ``surface.v_range`` (``info["left_surface"]``, the
      sphere rolled off the end of the object), or approaches ``D = 0`` (``1 + R_s k_nu <
      0.02``, ``info["singular"]``; the state never becomes NaN), or, with
      ``terminate_on_success=True`` (the "reach" option; default False), the goal is
      reached.
    - Truncation: 200 steps (``max_episode_steps`` of the registered ids; 10 s simulated).

    ## Arguments

    | Argument | Default (v0) | v1 | Unit | Allowed | Meaning |
    | --- | --- | --- | --- | --- | --- |
    | object | 'carrot' | = | - | name, file, surface, list, random[-N] | several: one per episode |
    | random_objects | 64 | = | - | 1..10000 | object='random': shapes in the bank |
    | random_seed | 0 | = | - | >= 0 | object='random': first shape seed |
    | sphere_radius | 0.01 | = | m | > 0 | R_s, the rolling sphere's radius |
    | slip | False | = | - | bool | add the slip velocities (v_x, v_y) |
    | task | 'contacts' | = | - | object, contacts, full | what the goal constrains |
    | reward_type | 'dense' | = | - | dense, sparse | reward shape |
    | goal_tolerance | 0.01 | None | m | None, > 0 | v0: one threshold, all terms; None: 3 below |
    | object_tolerance | 0.005 | = | m | > 0 | success radius on the object |
    | sphere_tolerance | 0.3 | = | rad | (0, pi] | success angle on the sphere |
    | spin_tolerance | 0.2 | = | rad | (0, pi] | success spin error |
    | object_distance | 'chart' | 'geodesic' | - | chart, geodesic | the object term's metric |
    | dense_scaling | 'total' | 'tolerance' | - | total, per_term, tolerance | dense term weights |
    | success_bonus | 0.0 | 1.0 | reward | >= 0 | added at every step within tolerance |
    | precision_bonus | 0.0 | = | reward | >= 0 | times mean(1 - d_i/t_i), within tolerance |
    | observation | 'default' | = | - | default, goal_frame | goal_frame: + action-frame errors |
    | control_dt | 0.05 | = | s | > 0 | simulated time per step |
    | substeps | 1 | = | - | 1..1000 | RK4 steps per control step |
    | step_tolerance | None | = | m | None, > 0 | adaptive steps (exact model): error per substep |
    | max_angular_speed | 5.0 | = | rad/s | > 0 | angular velocity of action 1.0 |
    | max_slip_speed | 0.05 | = | m/s | > 0 | slip velocity of action 1.0 |
    | action_cost | 0.0 | = | reward | >= 0 | dense-reward weight of mean(a**2) |
    | off_surface_penalty | 200.0 | = | reward | >= 0 | subtracted when the episode fails |
    | v_margin | 0.1 | = | - | [0, 0.5) | v-range fraction kept free at each end |
    | max_goal_distance | None | = | m | None, > tolerance | goals this close to the start |
    | terminate_on_success | False | = | - | bool | end at the goal (Box only) |
    | render_mode | None | = | - | None, rgb_array, human | Gymnasium render mode |
    | model | 'paper' | 'exact' | - | paper, exact | rolling model |
    | backend | 'auto' | = | - | auto, compiled, numpy | kinematics path |
    | geometry | 'tube' | = | - | tube, atlas | atlas: the whole closed surface (v2) |
    | sphere_radius_range | None | = | m | None, (lo, hi), 0 < lo <= hi | per-episode R_s (levels) |
    | object_scale_range | None | = | - | None, (lo, hi), 0 < lo <= hi | per-episode object scale |
    | randomisation_levels | 5 | = | - | 1..32 | precomputed values per range above |
    | observation_noise | 0.0 | = | obs | >= 0, {group: >= 0} | Gaussian std per step |
    | action_noise | 0.0 | = | rad/s | >= 0 | Gaussian std on omega per step |
    | max_action_delay | 0 | = | steps | 0..100 | per-episode delay drawn in 0..k |
    | slip_speed_range | None | = | m/s | None, (lo, hi), 0 < lo <= hi | slip: per-episode speed |

    ``model`` and ``backend`` choose the kinematics (docs/architecture.md, "Seams"); the
    class default is the paper's model on the compiled path, the v1 ids pass
    ``model="exact"``. With ``model="exact"`` the contact moves by exact rolling on the
    fitted 3-D surface X(u, v) (:mod:`rolling_env.kinematics.exact`), and the singularity
    margin (termination, start sampling) is ``min_i (1 + R_s k_i)`` over both principal
    curvatures of X instead of ``1 + R_s k_nu``; the observation layout is unchanged
    (features 8-10 stay the section's ``R``, slope and ``k_nu``).

    ``info`` on reset and step: ``is_success``, ``distance``, ``distance_object``,
    ``distance_sphere`` (metres), ``spin_error`` (radians), ``singular``,
    ``left_surface``, ``action_cost`` (numpy scalars: ``np.bool_`` flags, ``np.float64``
    values, as in Gymnasium-Robotics) and ``state`` (the chart state, (5,)); the batched
    envs give the same keys as numpy arrays (np.bool_, np.float64).

    Multi-object envs: ``object=[...]`` (objects drawn uniformly per episode) or
    ``object="random"`` (``random_objects`` seeded random shapes from ``random_seed``;
    the ids ``RollingContact-Random-v1``, ``RollingContactGoal-Random-v1``). Each reset
    draws the episode's object first (reset option ``object_index`` pins it); ``info``
    then also has ``object_index`` (into ``env.unwrapped.object_names``), which the goal
    variant's ``compute_reward`` needs; ``surface`` is the episode's object's
    (docs/environments.md, "Multi-object environments").

    Domain randomisation (all off by default; docs/environments.md, "Domain
    randomisation"): per episode, from the episode's generator, the sphere radius and the
    object scale (``sphere_radius_range``, ``object_scale_range``, each on
    ``randomisation_levels`` precomputed values), the action delay (``max_action_delay``)
    and the slip speed (``slip_speed_range``); per step, Gaussian ``action_noise`` (rad/s)
    and ``observation_noise`` (never on the goals). ``info`` then carries the episode's
    draws (``sphere_radius``, ``object_scale``, ``action_delay``, ``slip_speed``) and, with
    a radius or scale range, ``domain_index``, which the goal variant's ``compute_reward``
    needs.

    ```python
    >>> import gymnasium as gym, rolling_env
    >>> env = gym.make("RollingContact-Carrot-v1", task="object")
    >>> obs, info = env.reset(seed=0)
    ```

    ## Version History

    - v1: exact rolling on the fitted 3-D surface (``model="exact"``: skeleton bend, taper,
      meridian curvature and the connection term in the spin; singularity margin over both
      principal curvatures); the object distance is the geodesic on X
      (``object_distance="geodesic"``); separate tolerances (``goal_tolerance=None``:
      ``object_tolerance`` 5 mm, ``sphere_tolerance`` 0.3 rad, ``spin_tolerance`` 0.2 rad);
      the dense reward counts each term in its tolerances (``dense_scaling="tolerance"``)
      plus ``success_bonus=1.0`` per step within tolerance; success means holding (within
      tolerance at that step; episodes do not end on success). Observation and actions as
      v0.
      ``observation="goal_frame"`` and ``precision_bonus`` (issue 22) are arguments of both
      versions, off by default (the same numbers as before).
    - v0: the paper's local-slice model (``model="paper"``, corrected Eq. 11-13); kept
      unchanged for reproducing earlier results (configs/, RESULTS.md).
    """
