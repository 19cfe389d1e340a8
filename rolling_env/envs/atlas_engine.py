"""The atlas engine: B rolling-contact episodes anywhere on the closed surface of an object.

:class:`AtlasEngine` is the engine of the v2 ids (``geometry="atlas"``): the object is an
:class:`~rolling_env.atlas.Atlas` (an analytic test shape or a fitted object,
:func:`~rolling_env.envs.atlas_config.resolve_atlas_object`), each row's state a named
record (:class:`~rolling_env.kinematics.atlas_kernels.AtlasState`: chart, ``(a, b)``, the
quaternion of ``A``, sphere body -> the chart's contact frame) plus its goal rows. A step is

- :func:`~rolling_env.envs.kernels.prepare_actions` (the tube engine's: actions in the
  current chart's contact frame, clipped and scaled; the action cost);
- :func:`~rolling_env.kinematics.atlas_kernels.atlas_rk4` (``substeps`` RK4 substeps of the
  exact model in the current chart, chart switches with hysteresis; the
  :class:`~rolling_env.kinematics.atlas_kernels.CompiledAtlasRoller`'s kernel);
- one compiled pass (:func:`~rolling_env.envs.atlas_kernels.observe_atlas`): observation,
  distances, success, reward, episode ends.

It presents the engines' public interface (:mod:`.engine_base`), so the single, goal, vector
and SB3 envs are the same thin views as over the tube engine. Starts and goal contacts are
sampled alike, uniform by area over the whole surface
(:func:`~rolling_env.envs.atlas_config.sample_contacts`), each with a sphere contact and
spin sampled as v1's; the object distance between any two contacts is the atlas geodesic
(:mod:`rolling_env.geometry.atlas_geodesic`). Row ``i`` reset from a generator seeded with
``s`` is exactly the single env's ``reset(seed=s)``.

State vectors (``info["state"]``, :meth:`AtlasEngine.state`, the reset options
``initial_state`` / ``goal``): ``[chart, a, b, q_w, q_x, q_y, q_z]`` (7,).
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode
from numpy.typing import ArrayLike, NDArray

from rolling_env.envs import atlas_kernels as ak
from rolling_env.envs import kernels
from rolling_env.envs.atlas_config import (
    AtlasConfig,
    contact_frames,
    make_atlas_config,
    sample_contacts,
    sample_sphere,
    with_atlas_tolerances,
)
from rolling_env.envs.config import SINGULARITY_STOP
from rolling_env.envs.engine import (
    INFO_FIELDS,
    SAMPLE_CHUNK,
    _info_values,
    failed_flags,
)
from rolling_env.envs.engine_base import EngineBase
from rolling_env.errors import EnvConfigurationError
from rolling_env.kinematics.atlas_kernels import (
    QUATERNION_TOLERANCE,
    AtlasState,
    CompiledAtlasRoller,
    atlas_rk4,
)
from rolling_env.kinematics.orientation import (
    chart_to_rotation,
    quaternion_to_rotation,
    rotation_to_quaternion,
)

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
Rows = NDArray[np.intp]
RESET_OPTION_KEYS = ("initial_state", "goal")
STATE_WIDTH = 7
"""``[chart, a, b, q_w, q_x, q_y, q_z]``."""


def goal_frame_width(config: AtlasConfig) -> int:
    """Columns of the goal-frame block (0 unless ``observation="goal_frame"``)."""
    if config.arguments.observation != "goal_frame":
        return 0
    task = config.task
    return kernels.goal_frame_width(task.uses_sphere, task.uses_spin)


def observation_space(config: AtlasConfig, goal_conditioned: bool) -> spaces.Space[Any]:
    """Box (22 + g + w,) or the Dict layout (``observation`` (22 + w,)): every feature and
    goal value in [-1, 1], the goal-frame errors in +-``GOAL_FRAME_CLIP``."""
    g = config.goal_dim
    width = goal_frame_width(config)
    frame = np.full(width, kernels.GOAL_FRAME_CLIP)
    if width:
        frame[width - kernels.N_CURVATURE :] = 1.0
    features = np.ones(ak.N_ATLAS_FEATURES)
    if goal_conditioned:
        goal_box = spaces.Box(-1.0, 1.0, (g,), np.float32)
        high = np.concatenate([features, frame]).astype(np.float32)
        return spaces.Dict(
            {
                "observation": spaces.Box(-high, high, dtype=np.float32),
                "achieved_goal": goal_box,
                "desired_goal": goal_box,
            }
        )
    high = np.concatenate([features, np.ones(g), frame]).astype(np.float32)
    return spaces.Box(-high, high, dtype=np.float32)


class AtlasEngine(EngineBase):
    """``num_envs`` rolling-contact episodes on the closed surface of one atlas object.

    :param config: the :class:`~rolling_env.envs.atlas_config.AtlasConfig` (or a
        one-element sequence of it, as :meth:`make_configs` gives).
    :param num_envs: batch size B (>= 1).
    :param goal_conditioned: Dict observations and the goal variant's reward.
    :param autoreset_mode: ``AutoresetMode.NEXT_STEP``, ``SAME_STEP`` or None.
    :param max_episode_steps: truncation length, or None.
    :param terminate_on_success: Box variant only: the episode ends at the goal.
    :param seed: seed of the ahead-sampled episode pool.
    """

    def __init__(
        self,
        config: AtlasConfig | Sequence[AtlasConfig],
        num_envs: int = 1,
        *,
        goal_conditioned: bool = False,
        autoreset_mode: AutoresetMode | None = None,
        max_episode_steps: int | None = None,
        terminate_on_success: bool = False,
        seed: int | None = None,
    ) -> None:
        self._init_episodes(
            num_envs, goal_conditioned, autoreset_mode, max_episode_steps,
            terminate_on_success, seed,
        )  # fmt: skip
        configs = (config,) if isinstance(config, AtlasConfig) else tuple(config)
        if len(configs) != 1:
            raise EnvConfigurationError(
                f"an atlas engine rolls on one object, got {len(configs)} configurations"
            )
        self.config = cfg = configs[0]
        self.configs = self.object_configs = configs
        n = self.num_envs
        geometry = cfg.geometry
        self.roller = CompiledAtlasRoller(
            geometry.atlas, cfg.sphere_radius, cfg.control_dt, cfg.substeps
        )
        self.single_action_space = spaces.Box(-1.0, 1.0, (cfg.action_dim,), np.float32)
        self.single_observation_space = observation_space(cfg, self.goal_conditioned)
        g = cfg.goal_dim
        frame = goal_frame_width(cfg)
        self.obs_dim = ak.N_ATLAS_FEATURES + g + frame
        self._observation_tolerances = cfg.arguments.term_tolerances()
        self.atlas_state = AtlasState(
            np.zeros(n, np.int64), np.zeros(n), np.zeros(n), np.tile([1.0, 0, 0, 0], (n, 1))
        )
        self.step_status = np.zeros(n, np.int8)
        self.chart_switches = np.zeros(n, np.int64)
        self.goals = np.zeros((n, ak.N_GOAL_ATLAS))
        self.goal_codes = np.zeros((n, g))
        self.goal_state_rows = np.zeros((n, STATE_WIDTH))
        self.elapsed = np.zeros(n, dtype=np.int64)
        self.block = np.zeros((n, self.obs_dim))
        self.extras = np.zeros((kernels.N_EXTRAS, n))
        self.surface_index = np.zeros(n, dtype=np.int64)
        self._actions = np.zeros((n, cfg.action_dim))
        self._omega = np.zeros((n, 3))
        self._slip = np.zeros((n, 2) if cfg.slip else (1, 2))
        self._cost = np.zeros(n)
        task = cfg.task
        achieved = [*range(ak.F_P, ak.F_P + 3)]
        if task.uses_sphere:
            achieved += [*range(ak.F_NS, ak.F_NS + 3)]
        if task.uses_spin:
            achieved += [*range(ak.F_R, ak.F_R + 6)]
        start = ak.N_ATLAS_FEATURES + g
        features = [*range(ak.N_ATLAS_FEATURES), *range(start, start + frame)]
        desired = [*range(ak.N_ATLAS_FEATURES, start)]
        self._gather = np.array([*features, *achieved, *desired])
        self._splits = (len(features), len(features) + g)
        self._update_consts()

    # ------------------------------------------------------------------ construction
    @classmethod
    def make_configs(cls, **env_kwargs: Any) -> tuple[AtlasConfig, ...]:
        """The one configuration of the env keyword arguments (:func:`make_atlas_config`)."""
        return (make_atlas_config(**env_kwargs),)

    @property
    def object_names(self) -> tuple[str, ...]:
        """The object's display name (one object)."""
        return (self.config.object_name,)

    @property
    def object_count(self) -> int:
        """1: an atlas engine rolls on one object."""
        return 1

    def object_indices(self, rows: Any = slice(None)) -> NDArray[np.int64]:
        """0 for every row of ``rows`` (one object)."""
        return np.array(self.surface_index[rows], dtype=np.int64)

    def _update_consts(self) -> None:
        self.consts = self.config.consts(
            goal_reward=self.goal_conditioned,
            terminate_on_success=self._terminate_on_success,
            max_episode_steps=self._max_episode_steps,
            observation_tolerances=self._observation_tolerances,
        )
        self.aconsts = self.config.aconsts
        self._bind()

    def set_tolerances(self, **tolerances: Any) -> None:
        """Change the success tolerances of every row (as the tube engine's
        ``set_tolerances``: the goal-frame units stay those the engine was built with)."""
        self.config = with_atlas_tolerances(self.config, **tolerances)
        self.configs = self.object_configs = (self.config,)
        self._update_consts()

    def _bind(self) -> None:
        """The hot-loop kernel calls with their arguments bound (again after unpickling)."""
        state, geometry = self.atlas_state, self.config.geometry
        self._rk4 = ak.bound(
            atlas_rk4, geometry.packed, state, self._omega, self._slip, False,
            self.roller.sphere_radius, self.roller.dt, self.roller.substeps, state,
            self.step_status, self.chart_switches,
        )  # fmt: skip
        self._observe_all = ak.bound(
            ak.observe_atlas, *state, self.step_status, self.goals, self.goal_codes,
            self._cost, self.elapsed, True, geometry.packed, geometry.geo,
            geometry.chart_scales, self.consts, self.aconsts, self.block, self.extras,
        )  # fmt: skip
        tail = (self._actions, self.consts, self._omega, self._slip, self._cost)
        self._prepare_batch = functools.partial(kernels.prepare_actions, *tail)
        self._prepare_one = functools.partial(kernels.prepare_action, *tail)
        self._extras_row = self.extras[:, 0]

    def __getstate__(self) -> dict[str, Any]:
        skip = ("_rk4", "_observe_all", "_prepare_batch", "_prepare_one", "_extras_row")
        return {k: v for k, v in self.__dict__.items() if k not in skip}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._bind()

    # ------------------------------------------------------------------ step
    def advance(self) -> None:
        """Step every row with the actions of :meth:`set_actions` (no autoreset)."""
        self._rk4()
        self._observe_all()

    def _observe(self, rows: Rows) -> None:
        """The observation pass of ``rows`` after a reset (no step: no reward, no end)."""
        s = self.atlas_state
        status = self.step_status[rows]
        elapsed = self.elapsed[rows]
        out = np.empty((rows.size, self.block.shape[1]))
        extras = np.empty((kernels.N_EXTRAS, rows.size))
        geometry = self.config.geometry
        ak.observe_atlas(
            s.chart[rows], s.a[rows], s.b[rows], s.quaternion[rows], status, self.goals[rows],
            self.goal_codes[rows], self._cost[rows], elapsed, False, geometry.packed,
            geometry.geo, geometry.chart_scales, self.consts, self.aconsts, out, extras,
        )  # fmt: skip
        self.block[rows] = out
        extras[kernels.X_REWARD : kernels.X_TRUNCATED + 1] = 0.0
        self.extras[:, rows] = extras

    # ------------------------------------------------------------------ reset
    def reset(
        self,
        rows: Rows | None = None,
        *,
        rng: np.random.Generator | None = None,
        options: dict[str, Any] | None = None,
    ) -> None:
        """Start new episodes in ``rows`` (all if None).

        :param rng: sample one episode at a time from this generator (a single env's
            ``np_random``); otherwise from the rows' own generators or the pool.
        :param options: ``{"initial_state": s0, "goal": s*}``, each a state vector
            ``[chart, a, b, q_w, q_x, q_y, q_z]`` (7,) or one per row (len(rows), 7): any
            contact inside its chart's trusted region, away from the singularity (the goal
            too: the distance is measured between any two contacts).
        """
        if rows is None:
            self._autoreset_rows = np.zeros(0, dtype=np.intp)
        rows = np.arange(self.num_envs) if rows is None else np.asarray(rows, dtype=np.intp)
        if rows.size == 0:
            return
        options = {} if options is None else options
        if not isinstance(options, dict):
            raise EnvConfigurationError(f"options must be a dict or None, got {options!r}")
        unknown = sorted(set(options) - set(RESET_OPTION_KEYS))
        if unknown:
            raise EnvConfigurationError(
                f"unknown reset option(s) {unknown}; allowed: {list(RESET_OPTION_KEYS)}"
            )
        starts = self._option_states(options.get("initial_state"), "initial_state", rows.size)
        goals = self._option_states(options.get("goal"), "goal", rows.size)
        generators: list[np.random.Generator] | None = None
        if rng is not None:
            generators = [rng] * rows.size
        elif self.row_rngs is not None:
            generators = [self.row_rngs[i] for i in rows.tolist()]
        if generators is None and starts is None and goals is None:
            start_rows, goal_rows = self._draw(rows.size)
        elif generators is not None:  # one episode at a time, as a single env samples
            pairs = [self._sample(1, gen) for gen in generators]
            start_rows = np.concatenate([p[0] for p in pairs])
            goal_rows = np.concatenate([p[1] for p in pairs])
        else:
            start_rows, goal_rows = self._sample(rows.size, self.rng)
        if starts is not None:
            start_rows = starts
        if goals is not None:
            goal_rows = goals
        self._set_episodes(rows, start_rows, goal_rows)

    def _sample(self, count: int, rng: np.random.Generator) -> tuple[FloatArray, FloatArray]:
        """Start and goal state vectors (count, 7), each a contact uniform by area over the
        whole surface (:func:`sample_contacts`) with its sphere contact and spin
        (:func:`sample_sphere`): the start's contact, sphere and spin, then the goal's, in
        this order from ``rng``."""
        cfg = self.config
        start, goal = np.empty((count, STATE_WIDTH)), np.empty((count, STATE_WIDTH))
        for out in (start, goal):
            chart, a, b = sample_contacts(cfg, rng, count)
            out[:, 0], out[:, 1], out[:, 2] = chart, a, b
            sphere = sample_sphere(rng, count)
            out[:, 3:] = rotation_to_quaternion(chart_to_rotation(*sphere.T))
        return start, goal

    def _draw(self, count: int) -> tuple[FloatArray, FloatArray]:
        """The next ``count`` pooled episodes (sampled ahead, at least SAMPLE_CHUNK)."""
        pool, used = (None, 0) if self._pool is None else self._pool
        if pool is None or used + count > pool[0].shape[0]:
            fresh = self._sample(max(count, SAMPLE_CHUNK, self.num_envs), self.rng)
            left = None if pool is None else (pool[0][used:], pool[1][used:])
            pool = fresh if left is None else (np.concatenate([left[0], fresh[0]]),
                                               np.concatenate([left[1], fresh[1]]))  # fmt: skip
            used = 0
        self._pool = (pool, used + count)
        return pool[0][used : used + count], pool[1][used : used + count]

    def _set_episodes(self, rows: Rows, starts: FloatArray, goals: FloatArray) -> None:
        """Write the start states and the goal rows of ``rows``, then observe them."""
        cfg = self.config
        geometry = cfg.geometry
        s = self.atlas_state
        s.chart[rows] = starts[:, 0].astype(np.int64)
        s.a[rows], s.b[rows] = starts[:, 1], starts[:, 2]
        s.quaternion[rows] = starts[:, 3:]
        chart = goals[:, 0].astype(np.int64)
        points, frames, _ = contact_frames(cfg, chart, goals[:, 1], goals[:, 2])
        rotation = quaternion_to_rotation(goals[:, 3:])  # A*: body -> goal contact frame
        orientation = np.einsum("nki,nkj->nij", frames, rotation)  # R* = F^T A*
        sphere = -rotation[:, 2, :]  # n_s* = -A*^T e_z
        out = np.empty((rows.size, ak.N_GOAL_ATLAS))
        out[:, ak.GA_CHART], out[:, ak.GA_A], out[:, ak.GA_B] = chart, goals[:, 1], goals[:, 2]
        out[:, ak.GA_P : ak.GA_P + 3] = points
        out[:, ak.GA_N : ak.GA_N + 3] = frames[:, 2]
        out[:, ak.GA_NS : ak.GA_NS + 3] = sphere
        out[:, ak.GA_R : ak.GA_R + 9] = orientation.reshape(-1, 9)
        self.goals[rows] = out
        self.goal_state_rows[rows] = goals
        codes = [np.clip((points - geometry.centre) / geometry.size, -1.0, 1.0)]
        if cfg.task.uses_sphere:
            codes.append(sphere)
        if cfg.task.uses_spin:
            codes.append(np.concatenate([orientation[:, :, 0], orientation[:, :, 1]], axis=1))
        self.goal_codes[rows] = np.concatenate(codes, axis=1)
        self.elapsed[rows] = 0
        self._cost[rows] = 0.0
        self.step_status[rows] = 0
        self.chart_switches[rows] = 0
        self._observe(rows)

    def _option_states(self, value: Any, name: str, count: int) -> FloatArray | None:
        """A reset option as (count, 7) checked state vectors."""
        if value is None:
            return None
        array = np.asarray(value, dtype=np.float64) if _is_real(value) else None
        if array is None or array.shape not in ((STATE_WIDTH,), (count, STATE_WIDTH)):
            raise EnvConfigurationError(
                f"options[{name!r}] must be a state [chart, a, b, q_w, q_x, q_y, q_z] (7,) or "
                f"one per row ({count}, 7), got {value!r}"
            )
        states = np.broadcast_to(array, (count, STATE_WIDTH)).copy()
        charts = len(self.config.atlas.charts)
        chart = states[:, 0]
        ok_chart = (chart == np.round(chart)) & (chart >= 0) & (chart < charts)
        norm = np.linalg.norm(states[:, 3:], axis=1)
        good = ok_chart & np.all(np.isfinite(states), axis=1)
        good &= np.abs(norm - 1.0) <= QUATERNION_TOLERANCE
        if not np.all(good):
            bad = states[np.flatnonzero(~good)[0]]
            raise EnvConfigurationError(
                f"options[{name!r}]: the chart must be an index in [0, {charts - 1}], a and b "
                f"finite and the quaternion of norm 1, got {bad.tolist()}"
            )
        cfg = self.config
        inside = np.array(
            [float(cfg.atlas.charts[int(c)].margin(a, b)) for c, a, b in states[:, :3]]
        )
        if not np.all(inside > 0.0):
            row = int(np.flatnonzero(~(inside > 0.0))[0])
            raise EnvConfigurationError(
                f"options[{name!r}]: the contact must lie inside its chart's trusted region "
                f"(margin > 0), got chart {int(chart[row])} at (a, b) = "
                f"({states[row, 1]!r}, {states[row, 2]!r}) with margin {inside[row]:.3g} "
                f"(state {states[row].tolist()})"
            )
        _, _, margin = contact_frames(cfg, chart.astype(np.int64), states[:, 1], states[:, 2])
        if not np.all(margin > SINGULARITY_STOP):
            row = int(np.flatnonzero(~(margin > SINGULARITY_STOP))[0])
            raise EnvConfigurationError(
                f"options[{name!r}]: the contact must lie away from the singularity "
                f"(min_i (1 + R_s k_i) > {SINGULARITY_STOP}), got {margin[row]:.3g} at "
                f"{states[row].tolist()}"
            )
        states[:, 3:] /= norm[:, None]
        return states

    # ------------------------------------------------------------------ outputs
    def observations(self, rows: Any = slice(None)) -> Any:
        """Observations of ``rows`` (float32, fresh arrays): (n, 22 + g + w) or the Dict."""
        if self.goal_conditioned:
            values = self.block[rows][:, self._gather].astype(np.float32)
            i, j = self._splits
            return {
                "observation": values[:, :i],
                "achieved_goal": values[:, i:j],
                "desired_goal": values[:, j:],
            }
        return self.block[rows].astype(np.float32)

    def observation(self, row: int = 0) -> Any:
        """The observation of one row."""
        if self.goal_conditioned:
            values = self.block[row, self._gather].astype(np.float32)
            i, j = self._splits
            return {
                "observation": values[:i],
                "achieved_goal": values[i:j],
                "desired_goal": values[j:],
            }
        return self.block[row].astype(np.float32)

    def states(self, rows: Any = slice(None)) -> FloatArray:
        """State vectors ``[chart, a, b, q_w, q_x, q_y, q_z]`` of ``rows`` (n, 7)."""
        s = self.atlas_state
        chart = s.chart[rows]
        out = np.empty((np.size(chart), STATE_WIDTH))
        out[:, 0], out[:, 1], out[:, 2] = chart, s.a[rows], s.b[rows]
        out[:, 3:] = s.quaternion[rows]
        return out

    def state(self, row: int = 0) -> FloatArray:
        """The state vector of one row (7,)."""
        s = self.atlas_state
        return np.array((float(s.chart[row]), s.a[row], s.b[row], *s.quaternion[row].tolist()))

    @property
    def poses(self) -> FloatArray:
        """The state vectors of every row (B, 7) (a new array)."""
        return self.states()

    @property
    def goal_states(self) -> FloatArray:
        """Goal state vectors (B, 7) (a view)."""
        return self.goal_state_rows

    def infos(self, rows: Any = slice(None)) -> dict[str, Any]:
        """The info of ``rows`` as a dict of numpy arrays: the tube engine's keys, ``state``
        (n, 7) and ``chart_switches`` (n,) (switches made in the step)."""
        extras = self.extras[:, rows]
        info: dict[str, Any] = {
            key: (extras[column] > 0.0) if dtype is np.bool_ else extras[column].copy()
            for key, column, dtype in INFO_FIELDS
        }
        info["state"] = self.states(rows)
        info["chart_switches"] = self.chart_switches[rows].copy()
        return info

    def info(self, row: int = 0) -> dict[str, Any]:
        """The info of one row: numpy scalars, ``state`` (7,), ``chart_switches``."""
        extras = self._extras_row if row == 0 else self.extras[:, row]
        info: dict[str, Any] = {
            key: extras[column] > 0.0 if dtype is np.bool_ else extras[column]
            for key, column, dtype in INFO_FIELDS
        }
        info["state"] = self.state(row)
        info["chart_switches"] = self.chart_switches[row]
        return info

    # ------------------------------------------------------------------ rewards
    def _pairs(self, achieved_goal: ArrayLike, desired_goal: ArrayLike) -> tuple[Any, ...]:
        g = self.config.goal_dim
        a = np.asarray(achieved_goal, dtype=np.float64)
        d = np.asarray(desired_goal, dtype=np.float64)
        if a.ndim == 0 or d.ndim == 0 or a.shape[-1] != g or d.shape[-1] != g:
            raise EnvConfigurationError(
                f"goals must have last dimension {g} for task {self.config.task.name!r}, got "
                f"shapes {a.shape} and {d.shape}"
            )
        if not (np.isfinite(a).all() and np.isfinite(d).all()):
            raise EnvConfigurationError("achieved_goal and desired_goal must be finite")
        shape = np.broadcast_shapes(a.shape[:-1], d.shape[:-1])
        a2 = np.ascontiguousarray(np.broadcast_to(a, (*shape, g)).reshape(-1, g))
        d2 = np.ascontiguousarray(np.broadcast_to(d, (*shape, g)).reshape(-1, g))
        return shape, a2, d2

    def compute_reward(self, achieved_goal: ArrayLike, desired_goal: ArrayLike, info: Any) -> Any:
        """The goal variant's reward of goal encodings of any leading shape (HER): the step
        reward of a goal-conditioned engine is this function of its float32 observation,
        bit for bit (:func:`~rolling_env.envs.atlas_kernels.encoded_terms`)."""
        shape, a2, d2 = self._pairs(achieved_goal, desired_goal)
        cost = np.ascontiguousarray(_info_values(info, "action_cost", shape), dtype=np.float64)
        failed = failed_flags(achieved_goal, desired_goal, info).astype(np.float64)
        out = np.empty(a2.shape[0])
        located = np.empty(a2.shape[0], np.bool_)
        geometry = self.config.geometry
        ak.encoded_rewards(
            a2, d2, cost.reshape(-1), np.ascontiguousarray(failed).reshape(-1),
            geometry.packed, geometry.geo, self.consts, self.aconsts, out, located,
        )  # fmt: skip
        self._check_located(located, a2, d2)
        return out.item() if shape == () else out.reshape(shape)

    def goal_distances(
        self, achieved_goal: ArrayLike, desired_goal: ArrayLike, object_index: Any = 0
    ) -> tuple[FloatArray, BoolArray]:
        """Task distance (metres) and success of goal encodings (..., goal_dim)."""
        shape, a2, d2 = self._pairs(achieved_goal, desired_goal)
        out = np.empty((a2.shape[0], 6))
        geometry = self.config.geometry
        ak.encoded_distances(a2, d2, geometry.packed, geometry.geo, self.consts, self.aconsts, out)
        self._check_located(out[:, 5] > 0.0, a2, d2)
        return out[:, 0].reshape(shape), (out[:, 4] > 0.0).reshape(shape)

    def relabel_observations(
        self, observation: ArrayLike, desired_goal: ArrayLike, info: Any = None
    ) -> NDArray[np.float32]:
        """Stored ``observation`` values (..., 22 + w) with their goal-frame block recomputed
        towards ``desired_goal`` (..., g): what the step would have observed in the same
        configuration with that goal (HER relabelling; float32, a new array; the contract
        of the tube engine's
        :meth:`~rolling_env.envs.engine.RollingContactEngine.relabel_observations`).

        The configuration comes from the stored features themselves
        (:func:`~rolling_env.envs.atlas_kernels.decode_configuration`): the chart from
        feature 19 (exact), its coordinates ``(a, b)`` from features 20-21 used directly
        (``a0 + a_half f``; where one is clipped at +-1, the chart's inverse of the stored
        point, features 0-2), and ``A = F R`` from the chart's frame ``F`` there and ``R``
        (features 9-14, orthonormalised). The chart is the step's own (not re-located: the
        block is in that chart's contact frame). The goal's point is located on the atlas
        as ``compute_reward`` locates it, its ``n_s`` and ``R`` decoded as there
        (:func:`~rolling_env.envs.atlas_kernels.decode_goal_row`). The block is the step's
        compiled code (:func:`~rolling_env.envs.atlas_kernels.goal_frame_block`, the one
        definition :func:`~rolling_env.envs.atlas_kernels.observe_atlas` writes). Precision:
        float32 keeps ``2^-24`` of each stored value, i.e. ``(a, b)`` to ``2^-24`` of the
        chart's scale (2e-7 rad on a tube chart, a few nanometres on the object), ``R`` and
        the goal's point, ``n_s`` and ``R`` to about 1e-7; the block's errors are in
        millimetre tolerances, so the relabelled block equals the step's to a few 1e-6 of
        its units (measured 5e-6 at worst, the spin error: tests/envs/test_atlas_relabel.py).
        Features 0-21 are returned unchanged. Without ``observation="goal_frame"`` the
        observation is returned as is (a float32 copy). ``info`` is not read (one object).

        :raises EnvConfigurationError: a Box (not goal-conditioned) engine; shapes that do
            not fit the layout; non-finite values; a desired goal whose point no chart of
            the atlas holds (not an encoding of this object; the first such row is named).
        """
        if not self.goal_conditioned:
            raise EnvConfigurationError(
                "relabel_observations is for the goal-conditioned (Dict) variant; this "
                "engine has Box observations"
            )
        cfg = self.config
        g, frame = cfg.goal_dim, goal_frame_width(cfg)
        n_features = ak.N_ATLAS_FEATURES
        width = n_features + frame
        obs = np.asarray(observation)
        goals = np.asarray(desired_goal)
        if (
            obs.ndim == 0 or goals.ndim == 0 or obs.shape[-1] != width
            or goals.shape[-1] != g or obs.shape[:-1] != goals.shape[:-1]
        ):  # fmt: skip
            raise EnvConfigurationError(
                f"relabel_observations needs observations (..., {width}) and desired goals "
                f"(..., {g}) with the same leading shape, got {obs.shape} and {goals.shape}"
            )
        if not (_is_real(obs) and _is_real(goals)):
            raise EnvConfigurationError("observation and desired_goal must be real arrays")
        out = np.array(obs, dtype=np.float32)  # a new C-contiguous array
        if frame == 0:
            return out
        if not (np.isfinite(obs).all() and np.isfinite(goals).all()):
            raise EnvConfigurationError("observation and desired_goal must be finite")
        rows = out.reshape(-1, width)
        features = np.ascontiguousarray(rows[:, :n_features], dtype=np.float64)
        codes = np.ascontiguousarray(goals.reshape(-1, g), dtype=np.float64)
        block = np.empty((rows.shape[0], frame))
        located = np.empty(rows.shape[0], np.bool_)
        geometry = cfg.geometry
        ak.relabel_atlas(
            features, codes, geometry.packed, geometry.geo, geometry.chart_scales,
            self.consts, self.aconsts, block, located,
        )  # fmt: skip
        if not np.all(located):
            row = int(np.flatnonzero(~located)[0])
            raise EnvConfigurationError(
                f"desired goals must be points on the object's surface (p - c) / size; row "
                f"{row} (desired {codes[row, :3].tolist()}) has a point that no chart of the "
                "atlas holds"
            )
        rows[:, n_features:] = block
        return out

    def _check_located(self, located: BoolArray, achieved: FloatArray, desired: FloatArray) -> None:
        """Refuse goal encodings whose point is on no chart of the object (not an encoding
        this env made: its object distance is undefined), naming the first such row."""
        if np.all(located):
            return
        row = int(np.flatnonzero(~located)[0])
        raise EnvConfigurationError(
            f"goal encodings must be points on the object's surface (p - c) / size; row {row} "
            f"(achieved {achieved[row, :3].tolist()}, desired {desired[row, :3].tolist()}) "
            "has a point that no chart of the atlas holds"
        )


def _is_real(value: Any) -> bool:
    try:
        return np.asarray(value).dtype.kind in "fiu"
    except (TypeError, ValueError):
        return False
