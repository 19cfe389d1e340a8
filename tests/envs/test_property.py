"""Property test: 10^5 random steps never give non-finite or out-of-space values.

Uses the batched env (its rows are the single env exactly, see test_batched.py) so that
10^5 env-steps over many configurations fit in a few seconds.
"""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rolling_env.envs import RollingContactVectorEnv
from rolling_env.surfaces import FourierSurface

from .conftest import convex_prism, peanut_prism, tapered_surface

SURFACES = {
    "prism": convex_prism(),
    "peanut": peanut_prism(),
    "taper": tapered_surface(),
    "thin_cylinder": FourierSurface.cylinder(0.004, 0.1),
}
BATCH, STEPS, EXAMPLES = 256, 20, 20  # 20 x 256 x 20 = 102,400 env-steps


@settings(
    max_examples=EXAMPLES,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(
    surface=st.sampled_from(sorted(SURFACES)),
    sphere_radius=st.sampled_from([0.002, 0.01, 0.0195, 0.05]),
    task=st.sampled_from(["object", "contacts", "full"]),
    slip=st.booleans(),
    goal_conditioned=st.booleans(),
    reward_type=st.sampled_from(["dense", "sparse"]),
    action_mode=st.sampled_from(["uniform", "bang_bang", "tiny", "constant"]),
    substeps=st.integers(1, 4),
    control_dt=st.sampled_from([0.01, 0.05, 0.2]),
    seed=st.integers(0, 2**16),
)
def test_random_steps_stay_finite_and_in_the_observation_space(
    surface: str,
    sphere_radius: float,
    task: str,
    slip: bool,
    goal_conditioned: bool,
    reward_type: str,
    action_mode: str,
    substeps: int,
    control_dt: float,
    seed: int,
) -> None:
    vec = RollingContactVectorEnv(
        BATCH,
        goal_conditioned=goal_conditioned,
        seed=seed,
        max_episode_steps=15,
        object=SURFACES[surface],
        sphere_radius=sphere_radius,
        task=task,
        slip=slip,
        reward_type=reward_type,
        substeps=substeps,
        control_dt=control_dt,
    )
    space = vec.single_observation_space
    rng = np.random.default_rng(seed)
    dim = vec.single_action_space.shape[0]
    constant = rng.uniform(-1, 1, (BATCH, dim))
    obs, _ = vec.reset(seed=seed)
    for _ in range(STEPS):
        if action_mode == "uniform":
            actions = rng.uniform(-1, 1, (BATCH, dim))
        elif action_mode == "bang_bang":
            actions = rng.choice([-1.0, 1.0], (BATCH, dim))
        elif action_mode == "tiny":
            actions = rng.uniform(-1e-6, 1e-6, (BATCH, dim))
        else:
            actions = constant
        obs, rewards, terminated, truncated, info = vec.step(actions.astype(np.float32))
        assert np.all(np.isfinite(rewards))
        for key in ("distance", "distance_object", "distance_sphere", "spin_error"):
            assert np.all(np.isfinite(info[key])) and np.all(info[key] >= 0)
        assert np.all(np.isfinite(info["state"]))
        parts = obs.values() if goal_conditioned else [obs]
        for part in parts:
            assert part.dtype == np.float32
            assert np.all(np.isfinite(part)) and np.all(np.abs(part) <= 1.0)
        if goal_conditioned:
            assert all(
                {key: value[i] for key, value in obs.items()} in space for i in range(0, BATCH, 37)
            )
        assert not np.any(terminated & truncated)
