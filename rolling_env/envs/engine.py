"""The rolling-contact engine: B episodes in arrays, stepped by compiled kernels.

:class:`RollingContactEngine` is the one implementation of an environment step under every
env of the package (the single Box and goal envs are B = 1 clients, the Gymnasium
``VectorEnv`` and the SB3 ``VecEnv`` are thin adapters). It owns

- reset sampling (ahead-sampled pools for batches; one episode at a time from a given
  generator, as a single env or a row with its own seed does) and reset options;
- the step: action checks and scaling (:func:`.kernels.prepare_actions`), the kinematics'
  tracked pose RK4 (:class:`~rolling_env.kinematics.PoseRK4`, model and backend from the
  arguments), then one compiled pass (:func:`.kernels.observe`) for observation,
  distances, reward, termination and truncation;
- the info schema (:data:`INFO_FIELDS`), the observations (Box or Dict layout),
  ``compute_reward`` (the goal variant's reward, the same compiled code as the step's) and
  ``relabel_observations`` (HER: the goal-frame block towards another goal, likewise);
- autoreset, in both Gymnasium 1.x conventions (``NEXT_STEP``, ``SAME_STEP``) or none.

Row ``i`` reset from a generator seeded with ``s`` is exactly the single env's
``reset(seed=s)``, and stepping it with the same actions gives the same numbers.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode
from numpy.typing import ArrayLike, NDArray

from rolling_env._compile_note import note_compiling
from rolling_env.envs import kernels
from rolling_env.envs.config import RollingContactConfig, make_configs, make_consts
from rolling_env.envs.engine_base import (  # noqa: F401 - coerce_actions, row_dicts re-exported
    EngineBase,
    coerce_actions,
    row_dicts,
)
from rolling_env.envs.kernels import N_FEATURES
from rolling_env.envs.randomisation import (
    Randomisation,
    Variants,
    add_noise,
    apply_actions,
    noise_std,
    variant_configs,
)
from rolling_env.envs.sampling import sample_configurations, sample_goals, validate_configuration
from rolling_env.envs.tasks import sphere_point
from rolling_env.errors import EnvConfigurationError
from rolling_env.kinematics import N_TERMS, PoseRK4, states_to_poses
from rolling_env.kinematics.compiled_surface import surface_data, surface_tables
from rolling_env.kinematics.surface_bank import stack_packed

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
Rows = NDArray[np.intp]
TWO_PI = 2.0 * math.pi
SAMPLE_CHUNK = 1024
"""Episodes (start + goal) sampled ahead at a time by batched engines."""
SAMPLE_CHUNK_PER_OBJECT = 256
"""A multi-object engine samples at least this many episodes per object at a time (each
object's sampling pass has a fixed cost, as the one-surface pool's)."""
RESET_OPTION_KEYS = ("initial_state", "goal", "object_index")
INFO_FIELDS: tuple[tuple[str, int, type], ...] = (
    ("is_success", kernels.X_SUCCESS, np.bool_),
    ("distance", kernels.X_DISTANCE, np.float64),
    ("distance_object", kernels.X_D_OBJ, np.float64),
    ("distance_sphere", kernels.X_D_SPH, np.float64),
    ("spin_error", kernels.X_SPIN, np.float64),
    ("singular", kernels.X_SINGULAR, np.bool_),
    ("left_surface", kernels.X_LEFT, np.bool_),
    ("action_cost", kernels.X_COST, np.float64),
)
"""The info schema: key, kernel column, dtype (metres for distances, radians for the spin
error); every info also has ``state``, the chart state ``[u_g, v_g, u_s, v_s, psi]``, and
with ``step_tolerance`` ``step_status`` and ``substeps``
(:attr:`RollingContactEngine.step_status`)."""
INFO_KEYS = tuple(key for key, _, _ in INFO_FIELDS)
_INFO_PLAN = tuple((key, column, dtype is np.bool_) for key, column, dtype in INFO_FIELDS)


def goal_frame_width(config: RollingContactConfig) -> int:
    """Columns of the goal-frame block of ``config``'s observation (0 unless
    ``observation="goal_frame"``; :func:`.kernels.goal_frame_width`)."""
    if config.arguments.observation != "goal_frame":
        return 0
    task = config.task
    return kernels.goal_frame_width(task.uses_sphere, task.uses_spin)


def goal_frame_bounds(config: RollingContactConfig) -> tuple[FloatArray, FloatArray]:
    """Bounds ``(low, high)`` of the goal-frame block: +-``GOAL_FRAME_CLIP`` for the error
    components (clipped in norm, so each component too), +-1 for the squashed curvatures."""
    width = goal_frame_width(config)
    high = np.full(width, kernels.GOAL_FRAME_CLIP)
    high[width - kernels.N_CURVATURE :] = 1.0
    return -high, high


def observation_space(config: RollingContactConfig, goal_conditioned: bool) -> spaces.Space[Any]:
    """The single-env observation space: Box (14 + g,) or the HER Dict layout; with
    ``observation="goal_frame"`` the goal-frame block follows (Box: after the 14 + g
    values; Dict: after the 12 features of ``observation``)."""
    g = config.task.goal_dim
    low_frame, high_frame = goal_frame_bounds(config)
    if goal_conditioned:
        goal_box = spaces.Box(-1.0, 1.0, (g,), np.float32)
        low = np.concatenate([-np.ones(N_FEATURES), low_frame]).astype(np.float32)
        return spaces.Dict(
            {
                "observation": spaces.Box(low, -low, dtype=np.float32),
                "achieved_goal": goal_box,
                "desired_goal": goal_box,
            }
        )
    if low_frame.size == 0:
        return spaces.Box(-1.0, 1.0, (N_FEATURES + g + 2,), np.float32)
    high = np.concatenate([np.ones(N_FEATURES + g + 2), high_frame]).astype(np.float32)
    return spaces.Box(-high, high, dtype=np.float32)


def _info_values(info: Any, key: str, shape: tuple[int, ...]) -> FloatArray:
    """``info[key]`` as a float array of ``shape``: ``info`` None, one dict (scalars or
    arrays), or a sequence/array of dicts (as SB3's HerReplayBuffer passes)."""
    if info is None:
        return np.zeros(shape)
    if isinstance(info, dict):
        return np.broadcast_to(np.asarray(info.get(key, 0.0), dtype=np.float64), shape)
    items = np.asarray(info, dtype=object)
    values = np.array(
        [float(item.get(key, 0.0)) if isinstance(item, dict) else 0.0 for item in items.ravel()]
    ).reshape(items.shape)
    return np.broadcast_to(values, shape)


def failed_flags(achieved_goal: Any, desired_goal: Any, info: Any) -> BoolArray:
    """``compute_terminated``: where ``info`` flags leaving the surface or the singularity."""
    shape = np.broadcast_shapes(np.shape(achieved_goal)[:-1], np.shape(desired_goal)[:-1])
    flags: BoolArray = (_info_values(info, "left_surface", shape) > 0) | (
        _info_values(info, "singular", shape) > 0
    )
    return flags


def never_truncated(achieved_goal: Any, desired_goal: Any, info: Any) -> BoolArray:
    """``compute_truncated``: all false (the step's time limit truncates, not the goals)."""
    shape = np.broadcast_shapes(np.shape(achieved_goal)[:-1], np.shape(desired_goal)[:-1])
    return np.zeros(shape, dtype=bool)


def observation_row(observations: Any, row: int) -> Any:
    """A copy of row ``row`` of batched observations (an array or a dict of arrays)."""
    if isinstance(observations, dict):
        return {key: value[row].copy() for key, value in observations.items()}
    return observations[row].copy()


def _nothing() -> None:
    """The observation call of a multi-object engine, whose fused step already observed."""


def _stacked(arrays: list[Any], what: str) -> NDArray[Any]:
    """Per-surface tables of one shape stacked along a new first axis (the bank kernels')."""
    shapes = {np.shape(a) for a in arrays}
    if len(shapes) != 1:
        raise EnvConfigurationError(
            f"the objects' {what} tables differ in shape ({sorted(shapes)}); a multi-object "
            "env needs them tabulated on one grid"
        )
    return np.ascontiguousarray(np.stack(arrays))


class RollingContactEngine(EngineBase):
    """``num_envs`` rolling-contact episodes stepped together, on one surface or a bank.

    With K > 1 configurations (a multi-object env: ``object=[...]`` or ``"random"``) each
    row rolls on one surface of the bank, ``surface_index[b]``, drawn uniformly at each
    reset of the row from the generator that samples its episode (or pinned by the reset
    option ``object_index``); the compiled step, observation and ``compute_reward`` stay one
    call over the batch (the ``*_bank`` kernels: every row gets exactly the numbers of a
    one-surface engine on its surface). K = 1 is the one-surface engine, unchanged.

    :param config: the validated configuration (:func:`~.config.make_config`), or the
        configurations of the bank (:func:`~.config.make_configs`; the same arguments,
        one surface each).
    :param num_envs: batch size B (>= 1).
    :param goal_conditioned: Dict observations and the goal variant's reward.
    :param autoreset_mode: ``AutoresetMode.NEXT_STEP``, ``SAME_STEP`` or None (the caller
        resets, as a single env's user does).
    :param max_episode_steps: truncation length, or None (no truncation: a single env's
        ``TimeLimit`` wrapper does it).
    :param terminate_on_success: Box variant only: the episode ends at the goal.
    :param seed: seed of the ahead-sampled episode pool.
    """

    _rk4: Callable[[], Any]
    _observe_all: Callable[[], Any]
    step_status: NDArray[np.int8] | None = None
    """With ``step_tolerance``: each row's outcome of its last step (``compiled_surface``
    ``OK``, ``NON_FINITE``, ``STEP_LIMIT``; info key ``step_status``), else None."""
    step_substeps: NDArray[np.int64] | None = None
    """With ``step_tolerance``: each row's accepted substeps in its last step (info key
    ``substeps``), else None."""

    def __init__(
        self,
        config: RollingContactConfig | Sequence[RollingContactConfig],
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
        configs = (config,) if isinstance(config, RollingContactConfig) else tuple(config)
        if not configs:
            raise EnvConfigurationError("a multi-object engine needs at least one object")
        # domain randomisation (randomisation.py): with a radius or scale range the bank is
        # the precomputed variant set (object x scale x radius), else the objects themselves
        self.object_configs: tuple[RollingContactConfig, ...] = configs
        self.randomisation = Randomisation.of(configs[0].arguments)
        self._variants: Variants | None = None
        if self.randomisation.geometric:
            self._variants = variant_configs(configs, self.randomisation)
            configs = self._variants.configs
        self.configs: tuple[RollingContactConfig, ...] = configs
        self.n_objects = len(configs)
        self.config = cfg = configs[0]
        n = self.num_envs
        self.stepper = PoseRK4(
            cfg.surface,
            cfg.sphere_radius,
            cfg.control_dt,
            cfg.substeps,
            backend=cfg.backend,
            model=cfg.model,
            step_tolerance=cfg.step_tolerance,
        )
        self.compiled = self.stepper.compiled
        model_kernels = self.stepper.model.compiled
        if self.compiled and model_kernels is not None:  # a line before a first compilation
            adaptive = self.stepper.step_tolerance is not None
            note_compiling(
                self.stepper._adaptive.pose_dopri_rows if adaptive
                else model_kernels.pose_rk4_tracked,
                model_kernels.contact_terms, kernels.observe,
                what=f"the kernels of the {cfg.model!r} model and the env",
            )  # fmt: skip
        if cfg.step_tolerance is not None:
            if len(configs) > 1:
                raise EnvConfigurationError(
                    "step_tolerance is not available for multi-object envs yet (got "
                    f"{len(configs)} objects); use one object or fixed substeps"
                )
            self.step_status = np.zeros(n, dtype=np.int8)
            self.step_substeps = np.zeros(n, dtype=np.int64)
        self.surface_index = np.zeros(n, dtype=np.int64)  # the surface of each row
        self.steppers: tuple[PoseRK4, ...] = (self.stepper,)
        if self.n_objects > 1:
            self._build_bank()
        tables = surface_tables(cfg.surface) if self.compiled else None
        # placeholders when the observation gets clamped terms from the numpy path
        self._tables = tables if tables is not None else (np.zeros(2), np.zeros((1, 4, 1)))
        self.single_action_space = spaces.Box(-1.0, 1.0, (cfg.action_dim,), np.float32)
        self.single_observation_space = observation_space(cfg, self.goal_conditioned)

        g = cfg.task.goal_dim
        frame = goal_frame_width(cfg)
        self.obs_dim = N_FEATURES + g + 2 + frame
        # the goal-frame errors keep the units the engine was built with (set_tolerances)
        self._observation_tolerances = cfg.arguments.term_tolerances()
        self.poses = np.zeros((n, 6))
        self.poses[:, 1] = np.mean(cfg.v_range)
        self.poses[:, 2] = 1.0
        self.terms = np.zeros((n, N_TERMS))  # R, R_u, R_uu, sin u_g, cos u_g of each pose
        self.goals = np.zeros((n, kernels.N_GOAL))  # the G_* columns
        self.goal_codes = np.zeros((n, g))
        self.elapsed = np.zeros(n, dtype=np.int64)
        self.block = np.zeros((n, kernels.row_width(g) + frame))  # each env's observation row
        self.extras = np.zeros((kernels.N_EXTRAS, n))  # the X_* quantities, one row each
        self.angle_args = np.zeros((6, n))
        self._actions = np.zeros((n, cfg.action_dim))
        self._omega = np.zeros((n, 3))
        self._slip = np.zeros((n, 2) if cfg.slip else (1, 2))
        self._cost = np.zeros(n)
        self._failed = np.zeros(n, dtype=bool)
        achieved = list(cfg.task.achieved_columns)
        block = range(N_FEATURES + g + 2, N_FEATURES + g + 2 + frame)  # after the Box row
        features = [*range(N_FEATURES), *block]
        self._gather = np.array([*features, *achieved, *range(N_FEATURES, N_FEATURES + g)])
        self._splits = (len(features), len(features) + g)
        self._init_randomisation()
        self._update_consts()

    def _init_randomisation(self) -> None:
        """The per-row state of the domain randomisation (nothing is drawn while it is off;
        randomisation.py)."""
        dr = self.randomisation
        n = self.num_envs
        self._dr_acts = dr.acts
        self._dr_info = dr.info_keys()
        self._every = np.arange(n)
        self._action_noise = np.zeros((n, 3))
        self._row_noise: list[np.random.Generator] | None = None  # per-row step noise
        self._delay = np.zeros(n, dtype=np.int64)
        self._history = np.zeros((n, dr.max_delay + 1, self.config.action_dim))
        self._slip_speed = np.full(n, float(self.config.max_slip_speed))
        self._obs_noise: FloatArray | None = None
        self._units_bank = (
            None
            if self._variants is None
            else [c.arguments.term_tolerances() for c in self.configs]
        )
        if dr.observes:
            cfg = self.config
            std = noise_std(dr.noise, self.goal_conditioned, cfg.task.goal_dim,
                            goal_frame_width(cfg))  # fmt: skip
            space = self.single_observation_space
            box = space["observation"] if isinstance(space, spaces.Dict) else space
            assert isinstance(box, spaces.Box)
            self._noise_std = std
            self._noise_low = np.asarray(box.low, dtype=np.float64)
            self._noise_high = np.asarray(box.high, dtype=np.float64)
            self._obs_noise = np.zeros((n, std.size))

    def _build_bank(self) -> None:
        """The per-surface steppers and the stacked tables of a multi-object engine."""
        cfg = self.config
        others = [
            PoseRK4(c.surface, c.sphere_radius, cfg.control_dt, cfg.substeps,
                    backend=cfg.backend, model=cfg.model)
            for c in self.configs[1:]
        ]  # fmt: skip
        self.steppers = (self.stepper, *others)
        if not all(s.compiled for s in self.steppers):
            raise EnvConfigurationError(
                f"a multi-object env ({self.n_objects} objects) steps through the compiled "
                f"kernels; backend={cfg.backend!r} with model={cfg.model!r} does not reach "
                "them on every object (use backend='auto' with FourierSurfaces)"
            )
        self._model_bank = stack_packed([s.packed_surface for s in self.steppers])
        radius = [
            surface_data(c.surface).kernel_params(c.sphere_radius, cfg.control_dt)
            for c in self.configs
        ]
        tables = [c.distance_tables for c in self.configs]
        self._banks = (
            stack_packed(radius),
            _stacked([t[0] for t in tables], "arc-length"),
            _stacked([t[1] for t in tables], "perimeter"),
            _stacked([t[2][0] for t in tables], "geodesic"),
            _stacked([t[2][1] for t in tables], "geodesic metric"),
            _stacked([t[2][2] for t in tables], "geodesic parameter"),
        )

    @classmethod
    def make_configs(cls, **env_kwargs: Any) -> tuple[RollingContactConfig, ...]:
        """The configurations of the env keyword arguments (:func:`~.config.make_configs`)."""
        return make_configs(**env_kwargs)

    @property
    def object_names(self) -> tuple[str, ...]:
        """Display names of the objects (index = ``info["object_index"]``; without geometry
        randomisation also that of ``surface_index``)."""
        return tuple(c.object_name for c in self.object_configs)

    @property
    def object_count(self) -> int:
        """Number of objects (the bank holds more configurations with a radius or scale
        range: the variants)."""
        return len(self.object_configs)

    def object_indices(self, rows: Any = slice(None)) -> NDArray[np.int64]:
        """The objects (into :attr:`object_names`) of ``rows``' episodes (a new array)."""
        index = self.surface_index[rows]
        if self._variants is None:
            return np.array(index, dtype=np.int64)
        return self._variants.object_of[index]

    @property
    def _bank_key(self) -> str:
        """The info key ``compute_reward`` reads a pair's bank configuration from."""
        return "object_index" if self._variants is None else "domain_index"

    # ------------------------------------------------------------------ settings
    def _update_consts(self) -> None:
        # an engine pickled before the goal-frame observation has no stored units: its own
        units = getattr(self, "_observation_tolerances", None)
        bank_units = getattr(self, "_units_bank", None)  # the variants': each its own
        self.consts = make_consts(
            self.config,
            goal_reward=self.goal_conditioned,
            terminate_on_success=self._terminate_on_success,
            max_episode_steps=self._max_episode_steps,
            clamp_terms=self.compiled,
            observation_tolerances=units,
        )
        if self.n_objects > 1:
            self._consts_bank = np.stack(
                [
                    make_consts(
                        c,
                        goal_reward=self.goal_conditioned,
                        terminate_on_success=self._terminate_on_success,
                        max_episode_steps=self._max_episode_steps,
                        observation_tolerances=units if bank_units is None else bank_units[k],
                    )
                    for k, c in enumerate(self.configs)
                ]
            )
        self._bind()

    def set_tolerances(self, **tolerances: Any) -> None:
        """Change the success tolerances of every row (a tolerance curriculum's setter):
        ``goal_tolerance``, ``object_tolerance``, ``sphere_tolerance``, ``spin_tolerance``
        as the env arguments of those names (validated the same way). Success, the reward
        and ``compute_reward`` use them from the next step on; the goal-frame errors keep
        the units the engine was built with (its constructed tolerances), so the
        observation keeps its meaning; the running episodes continue.

        :raises EnvConfigurationError: another argument, or a value it refuses.
        """
        from rolling_env.envs.config import with_tolerances

        self.configs = tuple(with_tolerances(c, **tolerances) for c in self.configs)
        self.config = self.configs[0]
        self.object_configs = tuple(with_tolerances(c, **tolerances) for c in self.object_configs)
        self._update_consts()

    def _bind(self) -> None:
        """The hot-loop kernel calls over all rows with their arguments bound (views, built
        once; again after unpickling, which copies views)."""
        if self.n_objects > 1:
            compiled = self.stepper.model.compiled
            assert compiled is not None  # _build_bank checked it
            # the RK4 and the observation pass fused per surface group (one gather, the
            # group's tables loaded once): advance() then has no separate observe call
            self._rk4 = functools.partial(
                kernels.bank_advance(compiled.pose_rk4_tracked), self.poses, self._omega,
                self._slip, self._model_bank, self.surface_index, self.stepper.substeps,
                self.terms, self.goals, self.goal_codes, self._cost, self._failed,
                self.elapsed, *self._banks, self._consts_bank, self.block, self.extras,
                self.angle_args,
            )  # fmt: skip
            self._observe_all = _nothing
        else:
            self._rk4 = self.stepper.tracked_step(
                self.poses, self._omega, self._slip, self.terms, self.poses, self._failed,
                self.step_status, self.step_substeps,
            )  # fmt: skip
        arc, perimeter, geodesic = self.config.distance_tables
        if self.n_objects == 1:
            self._observe_all = functools.partial(
                kernels.observe, self.poses, self.terms, self.goals, self.goal_codes,
                self._cost, self._failed, self.elapsed, True, *self._tables, arc, perimeter,
                geodesic, self.consts, self.block, self.extras, self.angle_args,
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
        if "randomisation" not in state:  # pickled before domain randomisation: all off
            self.object_configs = self.configs
            self.randomisation = Randomisation.of(self.config.arguments)
            self._variants = None
            self._init_randomisation()
        self._bind()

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
            ``np_random``); otherwise from the rows' own generators (:meth:`seed_rows`) or
            the ahead-sampled pool.
        :param options: ``{"initial_state": x0, "goal": x*}``, each a chart state (5,) or
            one per row (len(rows), 5), checked as :func:`.sampling.validate_configuration`.
        """
        if rows is None:  # a full reset: no autoreset pending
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
        pinned = self._option_index(options.get("object_index"), rows.size)
        generators: list[np.random.Generator] | None = None
        if rng is not None:
            generators = [rng] * rows.size
        elif self.row_rngs is not None:
            generators = [self.row_rngs[i] for i in rows.tolist()]
        if pinned is not None and self._variants is not None:  # the object's variant
            per = self._variants.per_object
            extra = (
                [g.integers(per) for g in generators]
                if generators is not None
                else self.rng.integers(per, size=rows.size)
            )
            pinned = pinned * per + np.asarray(extra, dtype=np.int64)
        given = options.get("initial_state") is not None or options.get("goal") is not None
        if generators is None and pinned is None and not given:
            episodes = self._draw(rows.size)
        else:
            # the surface first (a K = 1 engine draws nothing), then start and goal
            if pinned is not None:
                index = pinned
            elif self.n_objects == 1:
                index = np.zeros(rows.size, dtype=np.int64)
            elif generators is not None:
                index = np.array([g.integers(self.n_objects) for g in generators], np.int64)
            else:
                index = self.rng.integers(self.n_objects, size=rows.size).astype(np.int64)
            starts = self._option_states(options.get("initial_state"), "initial_state", index)
            goals = self._option_states(options.get("goal"), "goal", index)
            if generators is not None:  # one episode at a time, as a single env samples
                start_rows, goal_rows = [], []
                for i, generator in enumerate(generators):
                    c = self.configs[index[i]]
                    start = (
                        starts[i : i + 1]
                        if starts is not None
                        else sample_configurations(c, generator, 1)
                    )
                    goal = (
                        goals[i : i + 1] if goals is not None else sample_goals(c, generator, start)
                    )
                    start_rows.append(start)
                    goal_rows.append(goal)
                starts, goals = np.concatenate(start_rows), np.concatenate(goal_rows)
            else:
                starts, goals = self._sample(index, self.rng, starts, goals)
            episodes = (*self._episodes(starts, goals, index), index)
        (
            self.poses[rows], self.terms[rows], self.goals[rows], self.goal_codes[rows],
            self.surface_index[rows],
        ) = episodes  # fmt: skip
        self.elapsed[rows] = 0
        self._cost[rows] = 0.0
        self._failed[rows] = False
        if self.step_status is not None and self.step_substeps is not None:
            self.step_status[rows], self.step_substeps[rows] = 0, 0
        self._observe(rows, stepped=False)
        if self.randomisation.active:
            self._randomise_episodes(rows, generators)

    # ------------------------------------------------------------------ randomisation
    def _randomise_episodes(self, rows: Rows, generators: list[np.random.Generator] | None) -> None:
        """The per-episode draws of ``rows`` (delay, slip speed; the variant was drawn with
        the episode) from their generators (else the pooled one), then the reset
        observation's noise."""
        dr = self.randomisation
        if generators is not None:  # the step noise of these rows follows them too
            if self._row_noise is None:
                self._row_noise = [self.rng] * self.num_envs
            for i, row in enumerate(rows.tolist()):
                self._row_noise[row] = generators[i]
        if dr.max_delay > 0:
            self._history[rows] = 0.0
        if generators is None:
            if dr.max_delay > 0:
                self._delay[rows] = self.rng.integers(dr.max_delay + 1, size=rows.size)
            if dr.slip_range is not None:
                self._slip_speed[rows] = self.rng.uniform(*dr.slip_range, size=rows.size)
        else:  # row by row, in the order a single env draws
            for i, row in enumerate(rows.tolist()):
                if dr.max_delay > 0:
                    self._delay[row] = generators[i].integers(dr.max_delay + 1)
                if dr.slip_range is not None:
                    self._slip_speed[row] = generators[i].uniform(*dr.slip_range)
        self._draw_observation_noise(rows)

    def _normal(self, rows: Rows, width: int, dtype: type = np.float64) -> NDArray[Any]:
        """Standard normal draws (rows.size, width) of ``dtype``: each row from its own
        generator when it has one (a single env's, a seeded row's), else all from the
        pooled generator."""
        generators = self._row_noise
        if generators is None:
            return self.rng.standard_normal((rows.size, width), dtype=dtype)
        if rows.size == 1:  # a single env
            return generators[int(rows[0])].standard_normal((1, width), dtype=dtype)
        out: NDArray[Any] = np.empty((rows.size, width), dtype=dtype)
        for i, row in enumerate(rows.tolist()):
            out[i] = generators[row].standard_normal(width, dtype=dtype)
        return out

    def _live_rows(self) -> Rows:
        """The rows whose step counts: all but those a ``NEXT_STEP`` autoreset resets after
        this step (their step is discarded, so they draw no noise: a seeded row's draws
        stay those of a single env with its seed)."""
        if self._autoreset_rows.size == 0:
            return self._every
        live = np.ones(self.num_envs, dtype=bool)
        live[self._autoreset_rows] = False
        return np.flatnonzero(live)

    def _draw_observation_noise(self, rows: Rows) -> None:
        """This step's observation noise of ``rows`` (nothing without observation noise)."""
        if self._obs_noise is None:
            return
        # float32 draws (twice as fast): the observation the noise goes into is float32
        draws = self._normal(rows, self._noise_std.size, np.float32)
        draws *= self._noise_std
        if rows is self._every:
            self._obs_noise[:] = draws
        else:
            self._obs_noise[rows] = draws

    def _randomise_actions(self) -> None:
        """The applied velocities from the commanded (clipped) actions: delayed by each
        row's delay, the angular velocity plus Gaussian noise clipped to
        ``+-max_angular_speed``, the slip velocity at each row's slip speed."""
        dr = self.randomisation
        if dr.action_noise > 0.0:
            live = self._live_rows()
            draws = self._normal(live, 3)
            draws *= dr.action_noise
            if live is self._every:
                self._action_noise[:] = draws
            else:
                self._action_noise[live] = draws
        apply_actions(
            self._actions, self._history, self.elapsed, self._delay, self._action_noise,
            float(self.config.max_angular_speed), self._slip_speed, self._omega, self._slip,
        )  # fmt: skip

    def _noisy(self, values: NDArray[np.float32], rows: Any) -> NDArray[np.float32]:
        """Observation ``values`` of ``rows`` plus their noise, clipped to the bounds."""
        assert self._obs_noise is not None
        noise = self._obs_noise[rows]
        out = np.empty_like(values)
        add_noise(values.reshape(-1, noise.shape[-1]), noise.reshape(-1, noise.shape[-1]),
                  self._noise_low, self._noise_high, out.reshape(-1, noise.shape[-1]))  # fmt: skip
        return out

    def _randomisation_info(self, rows: Any) -> dict[str, Any]:
        """The episode draws of ``rows`` for ``info`` (randomisation.INFO_KEYS)."""
        out: dict[str, Any] = {}
        index = self.surface_index[rows]
        for key in self._dr_info:
            if key == "domain_index":
                value: Any = np.array(index, dtype=np.int64)
            elif key == "sphere_radius":
                assert self._variants is not None
                value = self._variants.radius_of[index]
            elif key == "object_scale":
                assert self._variants is not None
                value = self._variants.scale_of[index]
            elif key == "action_delay":
                value = np.array(self._delay[rows])
            else:
                value = np.array(self._slip_speed[rows])
            out[key] = value
        return out

    def _option_index(self, value: Any, count: int) -> NDArray[np.int64] | None:
        """The reset option ``object_index``: one bank index for every row, or one per row."""
        if value is None:
            return None
        k = self.object_count
        index = np.asarray(value)
        if index.shape not in ((), (count,)) or not (
            index.dtype.kind in "iu" and np.all((index >= 0) & (index < k))
        ):
            raise EnvConfigurationError(
                f"options['object_index'] must be an integer in [0, {k - 1}] (the objects "
                f"{list(self.object_names)}) or {count} of them, got {value!r}"
            )
        return np.broadcast_to(index, (count,)).astype(np.int64)

    def _option_states(self, value: Any, name: str, index: NDArray[np.int64]) -> FloatArray | None:
        """A reset option as (count, 5) checked states: one state for every row, or one
        per row; each checked on its row's surface ``configs[index[i]]``."""
        if value is None:
            return None
        count = index.size
        try:
            shape = np.shape(value)
        except ValueError:  # ragged: validate_configuration names the problem
            shape = ()
        if len(shape) == 2 and shape == (count, 5) and count > 1:
            return np.stack(
                [
                    validate_configuration(row, name, self.configs[k])
                    for row, k in zip(value, index.tolist(), strict=True)
                ]
            )
        if len(shape) == 2 and count > 1:
            raise EnvConfigurationError(
                f"options[{name!r}] must have shape (5,) or ({count}, 5), got shape {shape}"
            )
        if shape == (1, 5):
            value = value[0]
        if self.n_objects == 1:
            state = validate_configuration(value, name, self.config)
            return np.repeat(state[None], count, axis=0)
        return np.stack([validate_configuration(value, name, self.configs[k]) for k in index])

    def _groups(self, index: NDArray[np.int64]) -> list[tuple[int, NDArray[np.intp]]]:
        """``(surface, rows)`` for every surface of the bank that ``index`` uses."""
        if self.n_objects == 1:
            return [(0, np.arange(index.size))]
        return [(int(k), np.flatnonzero(index == k)) for k in np.unique(index)]

    def _sample(
        self,
        index: NDArray[np.int64],
        rng: np.random.Generator,
        starts: FloatArray | None = None,
        goals: FloatArray | None = None,
    ) -> tuple[FloatArray, FloatArray]:
        """Starts and goals (n, 5) of rows on surfaces ``index``, sampled in bulk per surface
        from ``rng`` where not given."""
        out_starts = np.empty((index.size, 5)) if starts is None else starts
        out_goals = np.empty((index.size, 5)) if goals is None else goals
        for k, rows in self._groups(index):
            c = self.configs[k]
            if starts is None:
                out_starts[rows] = sample_configurations(c, rng, rows.size)
            if goals is None:
                out_goals[rows] = sample_goals(c, rng, out_starts[rows])
        return out_starts, out_goals

    def _episodes(
        self, starts: FloatArray, goals: FloatArray, index: NDArray[np.int64]
    ) -> tuple[FloatArray, ...]:
        """Start poses, their contact terms, goal rows and goal encodings of (n, 5) states
        on the surfaces ``index``."""
        poses = states_to_poses(starts)
        poses[:, 0] = (poses[:, 0] + math.pi) % TWO_PI - math.pi
        terms = np.empty((starts.shape[0], N_TERMS))
        goal_rows = np.empty((goals.shape[0], kernels.N_GOAL))
        goal_rows[:, :5] = goals
        goal_rows[:, kernels.G_NX : kernels.G_NZ + 1] = sphere_point(goals[:, 2], goals[:, 3])
        goal_rows[:, kernels.G_COS] = np.cos(goals[:, 4])
        goal_rows[:, kernels.G_SIN] = np.sin(goals[:, 4])
        if self.n_objects == 1:
            self.stepper.contact_terms(poses, terms)
            return poses, terms, goal_rows, self.config.goals.encode(goals)
        codes = np.empty((goals.shape[0], self.config.task.goal_dim))
        for k, rows in self._groups(index):
            part = np.empty((rows.size, N_TERMS))
            self.steppers[k].contact_terms(poses[rows], part)
            terms[rows] = part
            codes[rows] = self.configs[k].goals.encode(goals[rows])
        return poses, terms, goal_rows, codes

    def _draw(self, count: int) -> tuple[NDArray[Any], ...]:
        """The next ``count`` pooled episodes (as :meth:`_episodes`, then the surface index).

        Starts and goals are sampled ahead in bulk, at least :data:`SAMPLE_CHUNK` at a time:
        an autoreset of a few rows then costs a few array copies instead of a sampling pass.
        """
        pool, used = (None, 0) if self._pool is None else self._pool
        if pool is None or used + count > pool[0].shape[0]:
            left = None if pool is None else tuple(a[used:] for a in pool)
            size = max(count, SAMPLE_CHUNK, self.num_envs)
            if self.n_objects > 1:  # sampling is per surface: amortise its fixed cost too
                size = max(size, SAMPLE_CHUNK_PER_OBJECT * self.n_objects)
            if self.n_objects == 1:  # no draw of the surface: the one-surface engine's pool
                index = np.zeros(size, dtype=np.int64)
            else:
                index = self.rng.integers(self.n_objects, size=size).astype(np.int64)
            starts, goals = self._sample(index, self.rng)
            fresh = (*self._episodes(starts, goals, index), index)
            pool = fresh if left is None else tuple(map(np.concatenate, zip(left, fresh)))
            used = 0
        self._pool = (pool, used + count)
        return tuple(a[used : used + count] for a in pool)

    # ------------------------------------------------------------------ step
    def _after_actions(self) -> None:
        """The domain randomisation's applied velocities (delay, noise, slip speed)."""
        if self._dr_acts:
            self._randomise_actions()

    def advance(self) -> None:
        """Step every row with the actions of :meth:`set_actions` (no autoreset): the
        single envs' step, whose caller resets."""
        self._rk4()
        if self.compiled:
            self._observe_all()
        else:
            self._observe(slice(None), stepped=True)
        if self._obs_noise is not None:
            self._draw_observation_noise(self._live_rows())

    def _observe(self, rows: Any, stepped: bool) -> None:
        """Run :func:`.kernels.observe` on ``rows`` (indices or the full slice)."""
        every = isinstance(rows, slice)
        terms = self.terms[rows]
        if not self.compiled:  # the kernel has no tables: pass terms at the clamped v_g
            v = self.poses[rows, 1]
            v_min, v_max = self.config.v_range
            outside = np.flatnonzero((v < v_min) | (v > v_max))
            if outside.size:
                terms = terms.copy()
                clamped = self.poses[rows][outside]
                clamped[:, 1] = np.clip(clamped[:, 1], v_min, v_max)
                fixed = np.empty((outside.size, N_TERMS))
                self.stepper.contact_terms(clamped, fixed)
                terms[outside] = fixed
        out = self.block if every else np.empty((rows.size, self.block.shape[1]))
        extras = self.extras if every else np.empty((kernels.N_EXTRAS, rows.size))
        angle_args = self.angle_args if every else np.empty((6, rows.size))
        elapsed = self.elapsed if every else self.elapsed[rows]
        if self.n_objects > 1:
            kernels.observe_bank(
                self.poses[rows], terms, self.goals[rows], self.goal_codes[rows],
                self._cost[rows], self._failed[rows], elapsed, stepped,
                self.surface_index[rows], *self._banks, self._consts_bank, out, extras,
                angle_args,
            )  # fmt: skip
        else:
            arc, perimeter, geodesic = self.config.distance_tables
            kernels.observe(
                self.poses[rows], terms, self.goals[rows], self.goal_codes[rows],
                self._cost[rows], self._failed[rows], elapsed, stepped, *self._tables, arc,
                perimeter, geodesic, self.consts, out, extras, angle_args,
            )  # fmt: skip
        if not every:
            self.block[rows] = out
            self.extras[:, rows] = extras
            self.angle_args[:, rows] = angle_args
            self.elapsed[rows] = elapsed
        if not stepped:  # a reset is no step: no reward, no episode end
            self.extras[kernels.X_REWARD : kernels.X_TRUNCATED + 1, rows] = 0.0

    # ------------------------------------------------------------------ outputs
    def observations(self, rows: Any = slice(None)) -> Any:
        """Observations of ``rows`` (float32, fresh arrays): (n, 14 + g) or the Dict."""
        if self.goal_conditioned:
            values = self.block[rows][:, self._gather].astype(np.float32)
            i, j = self._splits
            features = values[:, :i]
            return {
                "observation": features if self._obs_noise is None else self._noisy(features, rows),
                "achieved_goal": values[:, i:j],
                "desired_goal": values[:, j:],
            }
        box = self.block[rows, : self.obs_dim].astype(np.float32)
        return box if self._obs_noise is None else self._noisy(box, rows)

    def observation(self, row: int = 0) -> Any:
        """The observation of one row (the single envs' step)."""
        if self.goal_conditioned:
            values = self.block[row, self._gather].astype(np.float32)
            i, j = self._splits
            features = values[:i]
            return {
                "observation": features if self._obs_noise is None else self._noisy(features, row),
                "achieved_goal": values[i:j],
                "desired_goal": values[j:],
            }
        box = self.block[row, : self.obs_dim].astype(np.float32)
        return box if self._obs_noise is None else self._noisy(box, row)

    def states(self, rows: Any = slice(None)) -> FloatArray:
        """Chart states ``[u_g, v_g, u_s, v_s, psi]`` of ``rows`` (a new (n, 5) array)."""
        poses = self.poses[rows]
        states = np.empty((poses.shape[0], 5))
        states[:, :2] = poses[:, :2]
        states[:, 2:] = np.arctan2(self.angle_args[0::2, rows], self.angle_args[1::2, rows]).T
        return states

    def infos(self, rows: Any = slice(None)) -> dict[str, Any]:
        """The info of ``rows`` as a dict of numpy arrays (:data:`INFO_FIELDS` + ``state``)."""
        extras = self.extras[:, rows]
        info: dict[str, Any] = {
            key: (extras[column] > 0.0) if dtype is np.bool_ else extras[column].copy()
            for key, column, dtype in INFO_FIELDS
        }
        info["state"] = self.states(rows)
        if self.object_count > 1:
            info["object_index"] = self.object_indices(rows)
        if self._dr_info:
            info.update(self._randomisation_info(rows))
        if self.step_status is not None and self.step_substeps is not None:
            info["step_status"] = self.step_status[rows].copy()
            info["substeps"] = self.step_substeps[rows].copy()
        return info

    def info(self, row: int = 0) -> dict[str, Any]:
        """The info of one row (a single env's): numpy scalars (``np.bool_``, ``np.float64``,
        as Gymnasium-Robotics returns and TorchRL's info reader expects), ``state`` (5,)."""
        extras = self._extras_row if row == 0 else self.extras[:, row]
        # indexing a float64 row gives np.float64 scalars (copies), comparing them np.bool_
        info: dict[str, Any] = {
            key: extras[column] > 0.0 if boolean else extras[column]
            for key, column, boolean in _INFO_PLAN
        }
        info["state"] = self.state(row)
        if self.object_count > 1:
            info["object_index"] = self.object_indices(row)[()]  # np.int64
        if self._dr_info:
            info.update({k: v[()] for k, v in self._randomisation_info(row).items()})
        if self.step_status is not None and self.step_substeps is not None:
            info["step_status"] = self.step_status[row]  # np.int8 (compiled_surface codes)
            info["substeps"] = self.step_substeps[row]  # np.int64
        return info

    def state(self, row: int = 0) -> FloatArray:
        """The chart state of one row (a new (5,) array; :meth:`states` for one row)."""
        u, v = self.poses[row, :2].tolist()
        y_u, x_u, y_v, x_v, y_psi, x_psi = self.angle_args[:, row].tolist()
        return np.array(
            (u, v, math.atan2(y_u, x_u), math.atan2(y_v, x_v), math.atan2(y_psi, x_psi))
        )

    @property
    def goal_states(self) -> FloatArray:
        """Goal chart states (B, 5) (a view)."""
        return self.goals[:, :5]

    # ------------------------------------------------------------------ rewards
    def compute_reward(self, achieved_goal: ArrayLike, desired_goal: ArrayLike, info: Any) -> Any:
        """The goal variant's reward of goal encodings of any leading shape (HER).

        ``info``: None, a dict (scalars or arrays) or a sequence/array of dicts. The step
        reward of a goal-conditioned engine is this function of its float32 observation, bit
        for bit. Returns a float for one pair of goals, else an array of the leading shape.
        """
        goals = self.config.goals
        g = goals.goal_dim
        a = np.asarray(achieved_goal, dtype=np.float64)
        d = np.asarray(desired_goal, dtype=np.float64)
        if a.ndim == 0 or d.ndim == 0 or a.shape[-1] != g or d.shape[-1] != g:
            raise EnvConfigurationError(
                f"goals must have last dimension {g} for task {goals.task.name!r}, got "
                f"shapes {a.shape} and {d.shape}"
            )
        if not (np.isfinite(a).all() and np.isfinite(d).all()):
            raise EnvConfigurationError("achieved_goal and desired_goal must be finite")
        shape = np.broadcast_shapes(a.shape[:-1], d.shape[:-1])
        a2 = np.ascontiguousarray(np.broadcast_to(a, (*shape, g)).reshape(-1, g))
        d2 = np.ascontiguousarray(np.broadcast_to(d, (*shape, g)).reshape(-1, g))
        cost = np.ascontiguousarray(_info_values(info, "action_cost", shape), dtype=np.float64)
        failed = failed_flags(a, d, info).astype(np.float64)
        out = np.empty(a2.shape[0])
        if self.n_objects > 1:
            kernels.goal_rewards_bank(
                a2, d2, cost.reshape(-1), np.ascontiguousarray(failed).reshape(-1),
                self._object_index(info, shape), *self._banks[1:], self._consts_bank, out,
            )  # fmt: skip
            return out.item() if shape == () else out.reshape(shape)
        kernels.goal_rewards(
            a2, d2, cost.reshape(-1), np.ascontiguousarray(failed).reshape(-1),
            *self.config.distance_tables, self.consts, out,
        )  # fmt: skip
        return out.item() if shape == () else out.reshape(shape)

    def relabel_observations(
        self, observation: ArrayLike, desired_goal: ArrayLike, info: Any = None
    ) -> NDArray[np.float32]:
        """Stored ``observation`` values (..., 12 + w) with their goal-frame block recomputed
        towards ``desired_goal`` (..., g): what the step would have observed in the same
        configuration with that goal (HER relabelling; float32, a new array).

        The configuration comes from the stored features themselves: ``(u_g, v_g)`` from
        features 0-2, ``n_s`` from 3-5 and ``psi`` from 6-7 (they fix the orientation), by
        :func:`.kernels.decode_states`; the block is the step's compiled code
        (:func:`.kernels.goal_frame_rows`, :func:`.kernels.goal_frame_features`) on the
        contact terms of that configuration. It equals the step's block up to the float32
        rounding of the stored features and goal; features 0-11 are returned unchanged.
        With observation noise the block is computed from the noisy features and carries
        no noise of its own. Without ``observation="goal_frame"`` the observation is
        returned as is (a float32 copy). A multi-object env needs ``info`` (as
        :meth:`compute_reward`: a dict or one dict per row with ``object_index``).

        :raises EnvConfigurationError: a Box (not goal-conditioned) engine; shapes that
            do not fit the layout; non-finite values; a task with the spin term but not the
            sphere term (its goal encoding does not fix the goal's sphere chart).
        """
        if not self.goal_conditioned:
            raise EnvConfigurationError(
                "relabel_observations is for the goal-conditioned (Dict) variant; this "
                "engine has Box observations"
            )
        cfg = self.config
        g, frame = cfg.task.goal_dim, goal_frame_width(cfg)
        width = N_FEATURES + frame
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
        out = np.array(obs, dtype=np.float32)  # a new C-contiguous array
        if frame == 0:
            return out
        if cfg.task.uses_spin and not cfg.task.uses_sphere:
            raise EnvConfigurationError(
                f"relabel_observations cannot rebuild the spin error of task "
                f"{cfg.task.name!r}: its goal has no sphere point"
            )
        if not (np.isfinite(obs).all() and np.isfinite(goals).all()):
            raise EnvConfigurationError("observation and desired_goal must be finite")
        rows = out.reshape(-1, width)
        features = np.ascontiguousarray(rows[:, :N_FEATURES], dtype=np.float64)
        codes = np.ascontiguousarray(goals.reshape(-1, g), dtype=np.float64)
        if self.n_objects > 1:
            index = self._object_index(info, obs.shape[:-1])
        else:
            index = np.zeros(rows.shape[0], dtype=np.int64)
        block = np.empty((rows.shape[0], frame))
        for k, part in self._groups(index):
            consts = self.consts if self.n_objects == 1 else self._consts_bank[k]
            states = np.empty((part.size, 5))
            kernels.decode_states(features[part], consts, states)
            poses = states_to_poses(states)
            terms = np.empty((part.size, N_TERMS))
            self.steppers[k].contact_terms(poses, terms)
            chunk = np.empty((part.size, frame))
            arc, perimeter, geodesic = self.configs[k].distance_tables
            kernels.goal_frame_rows(
                poses, terms, codes[part], arc, perimeter, geodesic, consts, chunk
            )
            block[part] = chunk
        rows[:, N_FEATURES:] = block
        return out

    def _object_index(self, info: Any, shape: tuple[int, ...]) -> NDArray[np.int64]:
        """The bank index of goals of ``shape`` from ``info["object_index"]`` (a dict or a
        sequence of dicts, as :func:`_info_values`): the goal encoding is the same layout
        on every object, the distance is the row's object's, so a multi-object env's
        ``compute_reward`` needs the index that its infos carry."""
        key = self._bank_key
        what = (
            f"a multi-object env ({self.n_objects} objects)"
            if self._variants is None
            else f"an env with sphere radius or object scale randomisation ({self.n_objects} "
            "variants)"
        )
        items = [info] if isinstance(info, dict) else np.asarray(info, dtype=object).ravel()
        if info is None or not all(isinstance(item, dict) and key in item for item in items):
            raise EnvConfigurationError(
                f"compute_reward of {what} needs info[{key!r}] for every goal pair (the step "
                "infos carry it; the distance depends on the object); with "
                "Stable-Baselines3's HerReplayBuffer pass "
                "replay_buffer_kwargs={'copy_info_dict': True}"
            )
        values = _info_values(info, key, shape).reshape(-1)
        index = values.astype(np.int64)
        if not np.all((index == values) & (index >= 0) & (index < self.n_objects)):
            raise EnvConfigurationError(
                f"info[{key!r}] must be integers in [0, {self.n_objects - 1}], got "
                f"{values.tolist()}"
            )
        return np.ascontiguousarray(index)

    def goal_distances(
        self, achieved_goal: ArrayLike, desired_goal: ArrayLike, object_index: Any = 0
    ) -> tuple[FloatArray, BoolArray]:
        """Task distance (metres) and success of goal encodings (..., goal_dim) on the
        bank's object(s) ``object_index`` (an int or an array of the leading shape; with a
        radius or scale range the bank's variants, ``info["domain_index"]``)."""
        goals = self.config.goals
        a, d = goals.check_goals(achieved_goal, desired_goal)
        shape = np.broadcast_shapes(a.shape[:-1], d.shape[:-1])
        g = goals.goal_dim
        a2 = np.ascontiguousarray(np.broadcast_to(a, (*shape, g)).reshape(-1, g))
        d2 = np.ascontiguousarray(np.broadcast_to(d, (*shape, g)).reshape(-1, g))
        out = np.empty((a2.shape[0], 5))
        if self.n_objects > 1:
            index = self._object_index({self._bank_key: object_index}, shape)
            consts = np.stack([c.kernel_consts for c in self.configs])
            kernels.goal_distances_bank(a2, d2, index, *self._banks[1:], consts, out)
        else:
            kernels.goal_distances(
                a2, d2, *self.config.distance_tables, self.config.kernel_consts, out
            )
        return out[:, 0].reshape(shape), (out[:, 4] > 0.0).reshape(shape)
