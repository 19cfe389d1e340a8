"""The v2 envs: the sphere rolls anywhere on the closed surface of the object (an atlas).

Thin classes over the atlas engine (:mod:`rolling_env.envs.atlas_engine`, chosen by the
``geometry="atlas"`` argument the v2 ids set): the single env's code is the v1 classes',
only the documentation (the v2 observation, goals and episode ends) is theirs.
"""

from __future__ import annotations

from rolling_env.envs.rolling_contact import RollingContactEnv
from rolling_env.envs.rolling_contact_goal import RollingContactGoalEnv


class RollingContactAtlasEnv(RollingContactEnv):
    """
    ## Description

    The sphere of :class:`~rolling_env.envs.RollingContactEnv` rolls anywhere on the closed
    surface of the object: the tube, its ends (caps, poles, tips) and loops, an atlas of
    overlapping charts (:class:`~rolling_env.atlas.Atlas`). The contact moves by exact
    rolling (v1's model) in the current chart, and switches chart with hysteresis near a
    chart's edge (the 3-D contact, normal and sphere orientation carried across;
    :mod:`rolling_env.kinematics.atlas_kernels`). ``object``: an
    :class:`~rolling_env.atlas.Atlas`, an analytic test shape (``"ellipsoid"``,
    ``"capsule"``, ``"torus"``), a built-in object (``"egg"``, ``"carrot"``,
    ``"banana"``: the shipped blended atlas), or a scan's file or (N, 3) array of points
    (metres), fitted and cached by :func:`~rolling_env.geometry.atlas_cache.resolve_atlas`.
    Ids: ``RollingContact-v2`` (the egg),
    ``RollingContact-{Egg,Carrot,Banana}-v2``.

    ## Action Space

    As v1: ``Box(-1, 1, (3,))`` (``(5,)`` with ``slip=True``), the relative angular (and
    slip) velocity in the current chart's contact frame ``(x_g, y_g, z_g)`` (``z_g`` the
    outward normal), scaled by ``max_angular_speed`` (``max_slip_speed``). The frame is the
    chart's: at a chart switch it turns about the normal by the switch angle (the
    goal-frame errors below are in the same frame, so they turn with it).

    ## Observation Space

    ``Box((22 + g + w,), float32)``: 22 features, the desired-goal encoding (g = 3 / 6 /
    12 for ``task`` object / contacts / full) and the goal-frame block (w = 5 / 7 / 8). The
    bounds are [-1, 1] except the goal-frame errors, [-5, 5]. "Chart-free" values are
    continuous across chart switches.

    | Num | Observation (chart-free unless marked) |
    |-----|----------------------------------------|
    | 0-2 | contact point ``(p - c) / size`` (``c``, ``size``: bounding-box centre, radius) |
    | 3-5 | outward normal at the contact (object frame) |
    | 6-8 | ``n_s``: unit contact point on the sphere (body frame) |
    | 9-14 | first two columns of ``R = F^T A``: the sphere's orientation (body -> object) |
    | 15-16 | ``cos psi, sin psi``: the paper's spin angle (chart frame: jumps at a switch) |
    | 17-18 | principal curvatures ``k_1 <= k_2``, ``R_s k / (1 + abs(R_s k))`` |
    | 19 | chart index ``2 chart / (C - 1) - 1`` (chart) |
    | 20-21 | chart coordinates ``(a, b)`` scaled to [-1, 1] (chart) |
    | 22 .. 21+g | the desired goal encoding (below) |
    | 22+g, 23+g | object error: atlas log map to the goal in ``(x_g, y_g)`` (action frame) |
    | +2 (contacts, full) | sphere error: great-circle log map in ``(x_g, y_g)`` (action frame) |
    | +1 (full) | spin error (below) |
    | last 3 | shape operator ``k_xx, k_xy, k_yy`` in ``(x_g, y_g)`` (action frame) |

    The goal-frame block has v1's units and bounds: errors in tolerances, 2-vectors
    clipped in norm to 5, the spin to [-5, 5], the shape operator ``R_s k`` squashed to
    [-1, 1]; the object error is as long as ``distance_object``.

    Goal encodings (achieved and desired, chart-free): the contact point ``(p - c) / size``
    (3); with the sphere term ``n_s`` (3); with spin the first two columns of ``R`` (6).

    **Spin error** (full task; ``info["spin_error"]`` is its size): chart-free, a unit
    tangent ``e`` at the goal's sphere contact is carried on the sphere to the current one
    and turned into the object frame by ``R``; its goal image ``R* e`` is carried over the
    object from the goal's normal to the current one by the smallest rotation of the
    normals; the error is the angle between the two about the normal (independent of ``e``;
    at the goal contacts it is the spin against the goal's, measured in the goal's chart
    frame carried to the contact). :func:`rolling_env.envs.atlas_kernels.spin_error`.

    For recomputing the goal-frame block of a stored observation for another goal (HER):
    features 0-14 and 19-21 hold the contact (point, chart and its coordinates, from which
    the frame and shape operator follow), the sphere contact and the orientation ``R``
    (``A = F R``), which with the goal's encoding is all the block needs
    (:func:`rolling_env.envs.atlas_kernels.observe_atlas`); ``relabel_observations``
    recomputes it from them
    (:meth:`rolling_env.envs.atlas_engine.AtlasEngine.relabel_observations`).

    ## Rewards

    As v1 (dense, ``dense_scaling="tolerance"``, ``success_bonus`` 1.0 per step within
    tolerance, ``off_surface_penalty`` when the episode fails), plus ``precision_bonus``
    1.0 times ``mean_i (1 - d_i / t_i)`` within tolerance. The object term ``d_obj`` is the
    geodesic distance over the whole surface between the contact and the goal contact
    (:mod:`rolling_env.geometry.atlas_geodesic`: all-pairs tables over a mesh of the atlas
    of about 2000 vertices, looked up at both contacts in their charts; the same value from
    any chart holding a contact), ``L`` the largest tabulated distance (the mesh's
    diameter).

    ## Starting State and Goals

    Start and goal contacts sampled alike, uniform by area over the whole closed surface
    (caps included), each redrawn where ``min_i (1 + R_s k_i) < 0.25``; sphere contacts
    and spins as v1. Reset options ``initial_state`` and ``goal``: state vectors ``[chart,
    a, b, q_w, q_x, q_y, q_z]``, any contact inside its chart's trusted region and away
    from the singularity (``min_i (1 + R_s k_i) > 0.02``); a bad chart index or
    coordinates outside the chart raise ``EnvConfigurationError`` naming the value.

    ## Episode End

    - Termination: the singularity (``min_i (1 + R_s k_i) < 0.02`` or a non-finite step,
      ``info["singular"]``); ``info["left_surface"]`` only where no chart holds the contact
      (an atlas with a boundary) or a substep left its chart; with
      ``terminate_on_success=True``, the goal.
    - Truncation: 200 steps.

    ``info``: v1's keys, ``state`` (7,) ``[chart, a, b, q_w, q_x, q_y, q_z]`` and
    ``chart_switches`` (switches made in the step).

    ## Arguments

    As :class:`~rolling_env.envs.RollingContactEnv`; the v2 ids set ``geometry="atlas"``,
    ``model="exact"``, ``object_distance="geodesic"``, ``goal_tolerance=None``,
    ``dense_scaling="tolerance"``, ``success_bonus=1.0``, ``observation="goal_frame"``,
    ``precision_bonus=1.0``. Not available with ``geometry="atlas"`` yet (refused by name):
    multi-object envs, domain randomisation, ``step_tolerance``, ``max_goal_distance``
    (:data:`rolling_env.envs.atlas_config.UNSUPPORTED`).

    ## Rendering

    As v1 (:mod:`rolling_env.envs.rendering`): ``render_mode="rgb_array"`` on every install
    (``"human"`` with matplotlib and a display), the closed object drawn from its atlas
    mesh (tube, caps and loops; :func:`~rolling_env.envs.rendering.object_mesh`), the
    sphere, contact and trajectory from the chart states, a batched env's first
    ``render_rows`` rows tiled.

    ## Version History

    - v2: the whole closed surface as an atlas of charts (ends, caps, poles, loops; no
      ``left_surface`` on a closed object), chart-free observation (contact point, normal,
      sphere orientation, curvatures) with the goal-frame block and the precision bonus as
      defaults, whole-surface geodesic distances between any two contacts, starts and goals
      uniform by area over the whole surface. Rendering (the closed object) came later
      without a version change: frames read the state only.
    - v1, v0: :class:`~rolling_env.envs.RollingContactEnv` (unchanged).
    """


class RollingContactAtlasGoalEnv(RollingContactGoalEnv):
    """
    ## Description

    The goal-conditioned (Dict, HER) variant of
    :class:`~rolling_env.envs.atlas_env.RollingContactAtlasEnv` (ids
    ``RollingContactGoal-v2``, ``RollingContactGoal-{Egg,Carrot,Banana}-v2``).

    ## Observation Space

    | Key | Shape | Content |
    |-----|-------|---------|
    | ``observation`` | ``(22 + w,)`` | features 0-21 and the goal-frame block of the Box variant |
    | ``achieved_goal`` | ``(g,)`` | goal encoding of the current configuration |
    | ``desired_goal`` | ``(g,)`` | goal encoding of the target |

    ## Rewards

    ``compute_reward(achieved_goal, desired_goal, info)`` on any leading shape: the step
    reward is exactly ``compute_reward`` of the step's float32 goals. The achieved and the
    desired contact are located on the atlas from their points alike, and the object term
    is the whole-surface geodesic between them
    (:func:`rolling_env.envs.atlas_kernels.pair_distance`), so a relabelled goal anywhere on
    the surface gets the same geodesic as an env reset with that goal. An encoding whose
    point no chart holds (not one of this object's) raises ``EnvConfigurationError``.

    ``relabel_observations(observation, desired_goal, info=None)`` (HER with the goal-frame
    observation, :class:`agents.her.GoalFrameHerReplayBuffer`): stored observations with
    their goal-frame block recomputed towards another desired goal by the step's own
    compiled code (:func:`rolling_env.envs.atlas_kernels.goal_frame_block`), from the
    configuration the stored features carry (the chart, its coordinates and ``R``); equal
    to the block of an env reset there with that goal up to float32 storage (a few 1e-6 of
    the block's units; tests/envs/test_atlas_relabel.py).

    ## Version History

    v2 as :class:`~rolling_env.envs.atlas_env.RollingContactAtlasEnv`; v1, v0 unchanged.
    """
