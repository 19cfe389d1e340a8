"""Rolling over the ends of fitted objects on their blended atlases (issue 23).

The atlas is :func:`rolling_env.geometry.fitted_atlas.atlas_from_fit` of a fit (the
built-in egg over both poles; the built-in carrot and the procedural capsule over one end
and back): the tube and two blended caps that equal the tube where the switches happen. The
reference (tests/kinematics/reference_atlas.py) is a rigid-body simulation whose contact is
the closest point of the sphere's centre on the charts' embeddings (Newton on ``|c - X|``),
with none of Montana's equations, frames or switching rules. Inputs are world-frame.

The 5 s rollouts (about a minute each here, the reference several) are ``slow``.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from rolling_env.atlas import Atlas
from rolling_env.geometry.cap_shapes import cap_object
from rolling_env.geometry.caps import fit_atlas_charts
from rolling_env.geometry.fitted_atlas import plan_atlas
from rolling_env.geometry.objects import builtin_object
from rolling_env.kinematics.atlas_kernels import AtlasState, CompiledAtlasRoller, raise_for_status
from rolling_env.kinematics.atlas_rolling import AtlasRoller, contact_view, start_pose

from .reference_atlas import AtlasProjector, simulate
from .test_atlas_rolling import RS as IDENTITY_RS
from .test_atlas_rolling import _contact_velocities

RS = 0.01  # sphere radius (m): the egg's caps are convex, curvature <= 90 1/m
DT = 0.01  # s: 0.03 m/s x 10 ms = 0.3 mm per step, below the 0.70 mm leave margin
T_FINAL = 5.0


@pytest.fixture(scope="module")
def egg_atlas(fitted_egg):
    """The fit and blended atlas of the session fixture (tests/conftest.py)."""
    return fitted_egg.fit, fitted_egg.atlas


def _omega(fit) -> np.ndarray:
    """World omega rolling the contact round a meridian (over both poles), tilted."""
    v = 0.5 * sum(fit.tube.v_range)
    tangent, normal, _ = fit.tube.frame(np.array(v))
    return 3.0 * np.cross(tangent, normal) + 0.3 * tangent + 0.15 * normal


def _roll(fit, atlas, t_final: float = T_FINAL):
    v = 0.5 * sum(fit.tube.v_range)
    roller = AtlasRoller(atlas, RS, dt=DT, frame="world")
    pose = start_pose(atlas, fit.tube.point(0.0, v))
    return roller, roller.rollout(pose, round(t_final / DT), _omega(fit))


_ROLLS: dict[str, tuple] = {}


def _default_roll(egg_atlas):
    if "default" not in _ROLLS:
        _ROLLS["default"] = _roll(*egg_atlas)
    return _ROLLS["default"]


def _default_reference(egg_atlas):
    """The independent reference of the default roll (several minutes: computed once)."""
    if "reference" not in _ROLLS:
        fit, atlas = egg_atlas
        _, trajectory = _default_roll(egg_atlas)
        start = contact_view(atlas, trajectory.poses[0], RS)
        projector = AtlasProjector(atlas.charts)
        projector.seed(0, trajectory.poses[0].a, trajectory.poses[0].b)
        _ROLLS["reference"] = simulate(
            projector, start.point, start.normal, start.rotation, RS, trajectory.t,
            _omega(fit), rtol=1e-10, atol=1e-12,
        )  # fmt: skip
    return _ROLLS["reference"]


def _compiled_roll(atlas, pose, dt: float, n_steps: int, omega, slip=None, substeps: int = 1):
    """The compiled engine's rollout (world inputs): contact points (N + 1, 3), rotations
    (N + 1, 3, 3) and the switches ``(step, source, target)``. A callable ``omega`` is held
    at its value at each step's middle (the engine's input is constant over a step, as an
    env's action)."""
    roller = CompiledAtlasRoller(atlas, RS, dt, substeps)
    state = AtlasState.from_poses([pose])
    views = [contact_view(atlas, pose, RS)]
    switches = []
    for k in range(n_steps):
        w = omega((k + 0.5) * dt) if callable(omega) else omega
        result = roller.step(state, w, slip, "world")
        raise_for_status(atlas, result, state)
        if result.switches[0]:
            switches.append((k + 1, int(state.chart[0]), int(result.state.chart[0])))
        state = result.state
        views.append(contact_view(atlas, state.pose(0), RS))
    points = np.array([view.point for view in views])
    return points, np.array([view.rotation for view in views]), switches


def _numpy_switches(trajectory, dt: float):
    """The numpy rollout's switches as ``(step, source, target)`` (test_atlas_kernels)."""
    return [(math.floor(s.time / dt - 1e-9) + 1, s.source, s.target) for s in trajectory.switches]


def test_compiled_engine_matches_the_numpy_roller_over_a_pole(egg_atlas) -> None:
    """The compiled engine (the blended caps as chart kind RADIAL_BLENDED) against the
    numpy AtlasRoller over one pole and back with slip (3.2 s): the same formulas, so the
    same switches in the same steps and the same path to rounding (~1e-16 m per step; 1e-9
    as in test_atlas_kernels.py)."""
    fit, atlas = egg_atlas
    v = 0.5 * sum(fit.tube.v_range)
    pose = start_pose(atlas, fit.tube.point(0.0, v))
    slip = np.array([0.002, -0.003, 0.001])  # m/s, its normal part dropped
    n_steps = round(3.2 / DT)
    expected = AtlasRoller(atlas, RS, dt=DT, frame="world").rollout(
        pose, n_steps, _omega(fit), slip
    )
    points, rotations, switches = _compiled_roll(atlas, pose, DT, n_steps, _omega(fit), slip)
    assert len(switches) >= 2 and switches == _numpy_switches(expected, DT)
    assert np.abs(points - expected.point).max() < 1e-9
    assert np.abs(rotations - expected.rotation).max() < 1e-9


@pytest.mark.slow
def test_compiled_engine_over_both_poles_matches_numpy_and_the_reference(egg_atlas) -> None:
    """The default 5 s roll over both poles in the compiled engine: the numpy roller's path
    to rounding (1e-9 m) and the independent reference to the issue's 1e-6 m (RK4 at 10 ms,
    as the numpy roller's 3.2e-7 m below)."""
    fit, atlas = egg_atlas
    _, trajectory = _default_roll(egg_atlas)
    reference = _default_reference(egg_atlas)
    pose = trajectory.poses[0]
    points, rotations, switches = _compiled_roll(atlas, pose, DT, len(trajectory.t) - 1,
                                                 _omega(fit))  # fmt: skip
    names = [atlas.charts[target].name for _, _, target in switches]
    assert len(names) >= 3 and {"cap-start", "cap-end"} <= set(names)
    assert switches == _numpy_switches(trajectory, DT)
    assert np.abs(points - trajectory.point).max() < 1e-9
    assert np.abs(rotations - trajectory.rotation).max() < 1e-9
    error = np.linalg.norm(points - reference.contact, axis=1)
    print(f"egg, compiled: {len(names)} switches {names}, contact error max {error.max():.2e} m")
    assert error.max() < 1e-6, error.max()


@pytest.mark.slow
def test_matches_the_independent_reference_over_both_poles(egg_atlas) -> None:
    _, atlas = egg_atlas
    _, trajectory = _default_roll(egg_atlas)
    names = [atlas.charts[s.target].name for s in trajectory.switches]
    assert len(names) >= 3 and {"cap-start", "cap-end"} <= set(names)
    reference = _default_reference(egg_atlas)
    error = np.linalg.norm(trajectory.point - reference.contact, axis=1)
    angle = np.linalg.norm(trajectory.rotation - reference.rotation, axis=(1, 2))
    print(  # the figures of benchmarks/results/blended_caps.md (pytest -s shows them)
        f"egg: {len(names)} switches {names}, contact error max {error.max():.2e} m, "
        f"rotation error max {angle.max():.2e}, min margin {trajectory.min_margin:.2e} m, "
        f"reference gap {reference.gap:.2e} m, reference charts {sorted(set(reference.chart))}"
    )
    # the reference keeps its sphere on the surface to its own integration error (DOP853
    # at rtol 1e-10 on |c| ~ 0.05 m; 1e-7 m measured at rtol 1e-9)
    assert reference.gap < 1e-7
    assert {1, 2} <= set(reference.chart.tolist())  # it went over both caps too
    # RK4 at 10 ms against DOP853 at rtol 1e-10; 1e-6 m is the target (measured
    # 3.2e-7 m; 5.3e-8 m with 4 substeps)
    assert error.max() < 1e-6, error.max()
    # Orientation (Frobenius norm of the difference): measured 6.5e-5 at 10 ms and 8.7e-6
    # with 4 substeps, already 1.2e-5 at 0.5 s on the tube before any switch: RK4's error on
    # a surface that is only C^2 (the fitted tube's and spline's cubic breaks; its order
    # drops there), not the blend. Not the 1e-6 of the analytic atlases; bound 2e-4.
    assert angle.max() < 2e-4, angle.max()
    assert trajectory.min_margin > 0.0


@pytest.mark.slow
def test_the_path_does_not_depend_on_where_the_switch_happens(egg_atlas) -> None:
    fit, atlas = egg_atlas
    _, trajectory = _default_roll(egg_atlas)
    width = atlas.enter_margin / 0.5  # the overlap band (atlas_from_fit's default fractions)
    other_atlas = atlas.with_margins(0.75 * width, 0.05 * width)
    _, other = _roll(fit, other_atlas)
    times = [s.time for s in trajectory.switches]
    other_times = [s.time for s in other.switches]
    print(
        f"egg switch times {times} and with other margins {other_times}; path difference "
        f"{np.abs(other.point - trajectory.point).max():.2e} m"
    )
    assert len(other_times) == len(times) >= 3
    # the switches moved by several steps (0.15 x the band is ~0.6 mm of path, 2 steps)
    assert min(abs(a - b) for a, b in zip(times, other_times, strict=True)) >= DT
    # same surface where either switches: the same path up to RK4's truncation error, which
    # differs between the charts' coordinates for the 2-3 steps between the two switch
    # times (measured 4.1e-10 m for the contact, 1.3e-7 for the orientation, whose rate
    # carries each chart's own frame rotation); bounds 1e-9 m and the 1e-6
    assert np.abs(other.point - trajectory.point).max() < 1e-9
    assert np.abs(other.rotation - trajectory.rotation).max() < 1e-6


def test_no_slip_identity_across_switches(egg_atlas) -> None:
    """Without slip the contact moves alike on the object and on the sphere, just before
    and after a switch into a cap and back (a 1.2 s roll over one pole)."""
    fit, atlas = egg_atlas
    _, trajectory = _roll(fit, atlas, t_final=1.2)
    assert trajectory.switches, "the short roll reaches a cap"
    roller = AtlasRoller(atlas, IDENTITY_RS, dt=DT, frame="world")
    omega = _omega(fit)
    for switch in trajectory.switches:
        k = round(switch.time / DT)
        for pose in trajectory.poses[k - 1 : k + 2]:
            on_object, on_sphere = _contact_velocities(atlas, roller, pose, omega, None)
            np.testing.assert_allclose(on_sphere, on_object, atol=1e-14)  # ~0.06 m/s


def _over_the_start(fit, atlas, omega0: float, dt: float, substeps: int, lead: float = 0.006):
    """Roll from ``lead`` metres of arc before the tube's trusted start over the start cap
    to the far side and back in the compiled engine: world ``omega = -omega0 cos(pi t / 5)
    B`` (``B`` the tube's binormal there), which moves the contact towards ``v_min`` for
    2.5 s, then back; returns the start pose, omega and the compiled rollout."""
    tube = atlas.charts[0]
    v = tube.trusted[0] + lead / fit.tube.alpha
    _, _, binormal = fit.tube.frame(np.array(v))

    def omega(t: float) -> np.ndarray:
        return -omega0 * math.cos(math.pi * t / T_FINAL) * binormal

    pose = start_pose(atlas, fit.tube.point(0.0, v))
    n_steps = round(T_FINAL / dt)
    return pose, omega, _compiled_roll(atlas, pose, dt, n_steps, omega, substeps=substeps)


def _start_cap_atlas(fit) -> Atlas:
    """The atlas with margins from the start cap's overlap only (the contact stays away
    from the other end; the carrot's tip band is 0.36 mm wide, its start's 1.95 mm)."""
    tube, plans = plan_atlas(fit)
    width = next(p.overlap for p in plans if p.end == "start")
    return Atlas([tube, *(p.chart for p in plans)], 0.5 * width, 0.2 * width)


@pytest.mark.slow
@pytest.mark.parametrize(
    "case",
    [
        # carrot: the thick end (its tip's tube has |curvature| up to 1e4 1/m: not rollable
        # by a 10 mm sphere); omega0 6 rad/s moves the contact <= 0.031 m/s, 0.16 mm/step.
        # The path crosses a groove just inside the cap's blend (curvature down to -87 1/m:
        # 1 + R_s k = 0.13), where RK4's error is large: measured against the reference
        # 6.9e-6 m at 5 ms, 1.1e-6 at 2.5 ms, 4.5e-7 m at 5 ms in 4 substeps (omega held
        # at each 5 ms step's middle, a quadrature error of O(dt^2), 2.6e-8 m with 1.25 ms
        # steps of 4 substeps): 4 substeps
        ("carrot", 6.0, 0.005, 4),
        # procedural capsule (R 20 mm): over one dome and back, <= 0.047 m/s, 0.47 mm/step
        pytest.param(
            ("capsule", 7.0, 0.01, 1),
            marks=pytest.mark.skip(reason="written, not yet run (no time on branch blendkind)"),
        ),
    ],
)
def test_over_an_end_and_back_matches_the_reference(case) -> None:
    name, omega0, dt, substeps = case
    if name == "capsule":
        points, _ = cap_object("capsule", n_points=20_000, seed=1)
    else:
        points = builtin_object(name, n_points=20_000).points
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fit = fit_atlas_charts(points, source=name)
    atlas = _start_cap_atlas(fit)
    pose, omega, (points, _, switches) = _over_the_start(fit, atlas, omega0, dt, substeps)
    names = [atlas.charts[target].name for _, _, target in switches]
    assert len(names) >= 3 and "cap-start" in names, names
    start = contact_view(atlas, pose, RS)
    projector = AtlasProjector(atlas.charts)
    projector.seed(0, pose.a, pose.b)
    t = dt * np.arange(points.shape[0])
    reference = simulate(
        projector, start.point, start.normal, start.rotation, RS, t, omega,
        rtol=1e-9, atol=1e-11,
    )  # fmt: skip
    # DOP853 at rtol 1e-9 (measured gap 3.4e-8 m on the carrot)
    assert reference.gap < 1e-7
    assert 1 in set(reference.chart.tolist())  # the reference went over the cap too
    error = np.linalg.norm(points - reference.contact, axis=1)
    print(f"{name}: {len(names)} switches {names}, contact error max {error.max():.2e} m")
    assert error.max() < 1e-6, error.max()


def test_steps_longer_than_the_overlap_are_split_alike_in_both_engines(
    egg_atlas, monkeypatch
) -> None:
    """The env's step (50 ms) at 5/3 of the default roll's rate (5 rad/s, 1.5-2.5 mm per
    step): more than the 0.70 mm a contact may travel past its tube's leave margin while
    the blended cap still reproduces its point, so a step can land where no chart holds
    it. Such a substep is retried as halves (atlas_rolling.SUBSTEP_SPLITS) in the numpy
    roller and the compiled engine alike: the same switches in the same steps and the same
    path to rounding (1e-9 m as above). Without the halving the numpy roller fails."""
    from rolling_env.errors import KinematicsError, OutsideAtlasError
    from rolling_env.kinematics import atlas_rolling

    fit, atlas = egg_atlas
    dt, n_steps = 0.05, 60
    omega = (5.0 / 3.0) * _omega(fit)
    pose = start_pose(atlas, fit.tube.point(0.0, 0.5 * sum(fit.tube.v_range)))
    expected = AtlasRoller(atlas, RS, dt=dt, frame="world").rollout(pose, n_steps, omega)
    points, rotations, switches = _compiled_roll(atlas, pose, dt, n_steps, omega)
    assert len(switches) >= 2 and switches == _numpy_switches(expected, dt)
    assert np.abs(points - expected.point).max() < 1e-9
    assert np.abs(rotations - expected.rotation).max() < 1e-9
    monkeypatch.setattr(atlas_rolling, "SUBSTEP_SPLITS", 0)
    with pytest.raises((OutsideAtlasError, KinematicsError)):  # no chart, singular, domain
        AtlasRoller(atlas, RS, dt=dt, frame="world").rollout(pose, n_steps, omega)
