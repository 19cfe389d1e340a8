"""The env arguments are defined once: validation, the docstring table and the docs agree."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from rolling_env.envs import RollingContactEnv
from rolling_env.envs.arguments import EnvArguments, arguments_table
from rolling_env.errors import EnvConfigurationError, UnknownEnvArgumentError

from .conftest import convex_prism

DOCS = Path(__file__).resolve().parents[2] / "docs" / "environments.md"
BAD_VALUE = {
    "positive": -1.0,
    "non_negative": -0.5,
    "fraction": 0.7,
    "substeps": 0,
    "step_tolerance": 0.0,
    "bool": "yes",
    "max_goal_distance": 0.0,
    "goal_tolerance": -0.01,
    "angle": 0.0,
    "object_distance": "straight",
    "dense_scaling": "sum",
    "observation": "pixels",
    "geometry": "sphere",
    "reward_type": "shaped",
    "render_mode": "ascii",
    "task": "juggle",
    "model": "exact-someday",
    "backend": "cuda",
    "object": 42,
    "random_objects": 0,
    "random_seed": -1,
    "radius_range": (0.02, 0.01),
    "scale_range": (-1.0, 1.0),
    "levels": 0,
    "observation_noise": -0.1,
    "delay": -1,
    "slip_range": (0.0, 0.1),
}


def test_docstring_and_docs_show_the_generated_table() -> None:
    table = arguments_table()
    docstring = "\n".join(line.strip() for line in (RollingContactEnv.__doc__ or "").splitlines())
    assert table in docstring, "paste arguments_table() into RollingContactEnv's docstring"
    assert table in DOCS.read_text(), "paste arguments_table() into docs/environments.md"
    names = [f.name for f in dataclasses.fields(EnvArguments)]
    assert [row.split("|")[1].strip() for row in table.splitlines()[2:]] == names


@pytest.mark.parametrize("spec", dataclasses.fields(EnvArguments), ids=lambda f: f.name)
def test_every_argument_is_validated_by_its_field(spec: dataclasses.Field) -> None:
    """Each field's check rejects a bad value with a message naming the argument."""
    kwargs = {"object": convex_prism(), spec.name: BAD_VALUE[spec.metadata["check"]]}
    with pytest.raises(
        EnvConfigurationError, match=spec.name if spec.name != "object" else "object"
    ):
        RollingContactEnv(**kwargs)


def test_defaults_are_the_fields_defaults() -> None:
    env = RollingContactEnv(object=convex_prism())
    for spec in dataclasses.fields(EnvArguments):
        if spec.name not in ("object", "task"):
            assert getattr(env.config, spec.name) == spec.default, spec.name
    assert env.config.task.name == EnvArguments.task


def test_max_goal_distance_must_exceed_the_tolerance() -> None:
    with pytest.raises(EnvConfigurationError, match="max_goal_distance must be > goal_tolerance"):
        RollingContactEnv(object=convex_prism(), goal_tolerance=0.01, max_goal_distance=0.01)


def test_unknown_argument_is_named() -> None:
    with pytest.raises(EnvConfigurationError, match=r"unknown argument\(s\) \['radius'\]"):
        RollingContactEnv(object=convex_prism(), radius=0.01)


def test_unknown_argument_is_a_type_error_in_pythons_wording() -> None:
    """TorchRL's GymEnv passes frameskip and drops it on exactly this TypeError message."""
    with pytest.raises(TypeError, match="unexpected keyword argument 'frameskip'") as caught:
        RollingContactEnv(object=convex_prism(), frameskip=1)
    assert isinstance(caught.value, UnknownEnvArgumentError)
    with pytest.raises(UnknownEnvArgumentError) as caught:
        RollingContactEnv(object=convex_prism(), radius=0.01, frameskip=1)
    message = str(caught.value)
    assert "unexpected keyword argument 'frameskip'" in message
    assert "unexpected keyword argument 'radius'" in message
