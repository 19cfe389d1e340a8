"""The one success test at any tolerances (tasks.within_tolerances) and the tolerance tiers."""

from __future__ import annotations

import numpy as np
import pytest

from rolling_env.envs.arguments import TOLERANCE_TIERS, EnvArguments, tier_tolerances
from rolling_env.envs.tasks import TASKS, GoalSpace, ObjectMetric, within_tolerances
from rolling_env.errors import EnvConfigurationError
from rolling_env.surfaces import FourierSurface

TIGHT_M = (0.005, 0.003, 0.002)  # 5 mm, 0.3 rad and 0.2 rad on a 10 mm sphere


def test_within_tolerances_checks_exactly_the_task_terms():
    """Just inside every tolerance passes every task; pushing one term just outside fails
    exactly the tasks that use it; the spin is compared as the arc R_s * spin."""
    rs = 0.01
    inside = (0.0049, 0.0029, 0.19)
    for task in TASKS:
        assert within_tolerances(task, *inside, TIGHT_M, rs)
    outside = [
        ((0.0051, 0.0029, 0.19), ("object", "contacts", "full")),
        ((0.0049, 0.0031, 0.19), ("contacts", "full")),
        ((0.0049, 0.0029, 0.21), ("full",)),
    ]
    for distances, failing in outside:
        for task in TASKS:
            assert bool(within_tolerances(task, *distances, TIGHT_M, rs)) == (task not in failing)
    # a 20 mm sphere: 0.21 rad of spin is 4.2 mm > 2 mm; 0.09 rad is 1.8 mm
    assert not within_tolerances("full", 0.0, 0.0, 0.21, TIGHT_M, 0.02)
    assert within_tolerances("full", 0.0, 0.0, 0.09, TIGHT_M, 0.02)


def test_within_tolerances_broadcasts():
    d_obj = np.array([[0.001], [0.006]])
    d_sph = np.array([0.001, 0.004, 0.002])
    ok = within_tolerances("contacts", d_obj, d_sph, 0.0, TIGHT_M, 0.01)
    assert ok.shape == (2, 3)
    assert ok.tolist() == [[True, False, True], [False, False, False]]


def test_goal_space_success_is_within_tolerances_at_its_tolerances():
    """GoalSpace.success calls the one definition: same verdicts on random distances."""
    rng = np.random.default_rng(0)
    metric = ObjectMetric(FourierSurface.cylinder(0.02))
    distances = rng.uniform(0.0, 0.01, size=(3, 500))
    spin = rng.uniform(0.0, 0.5, size=500)
    for task in TASKS.values():
        goals = GoalSpace(task, metric, 0.01, (0.005, 0.003, 0.002))
        got = goals.success(distances[0], distances[1], spin)
        want = within_tolerances(task, distances[0], distances[1], spin, TIGHT_M, 0.01)
        np.testing.assert_array_equal(got, want)
        # and by hand, term by term
        hand = distances[0] <= 0.005
        if task.uses_sphere:
            hand &= distances[1] <= 0.003
        if task.uses_spin:
            hand &= 0.01 * spin <= 0.002
        np.testing.assert_array_equal(got, hand)


def test_tiers_are_env_arguments_in_metres():
    """tight = the v1 defaults, loose = 10 mm / 1 rad / 1 rad; both usable as env kwargs."""
    v1_defaults = EnvArguments(goal_tolerance=None)
    assert tier_tolerances("tight", 0.01) == pytest.approx(v1_defaults.term_tolerances())
    assert tier_tolerances("tight", 0.01) == pytest.approx(TIGHT_M)
    # the loose tier at R_s = 1 cm is v0's single 1 cm on every term
    assert tier_tolerances("loose", 0.01) == pytest.approx(EnvArguments().term_tolerances())
    assert tier_tolerances("loose", 0.02) == pytest.approx((0.01, 0.02, 0.02))
    for tier in TOLERANCE_TIERS.values():
        EnvArguments(**tier).validated()
    with pytest.raises(EnvConfigurationError, match=r"tier must be one of .*got 'medium'"):
        tier_tolerances("medium", 0.01)
