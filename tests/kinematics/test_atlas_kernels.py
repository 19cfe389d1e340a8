"""The compiled atlas engine (rolling_env.kinematics.atlas_kernels) against the numpy
AtlasRoller and against the independent closed-surface 3-D reference.

The numpy roller (method "rk4") evaluates the same formulas with numpy, so the two agree to
rounding (~1e-16 m per step), which grows along a 5 s rollout only as the dynamics amplify
it; 1e-9 m leaves orders of magnitude for that while any formula difference (a wrong term,
a frame mix-up at a switch) would show at 1e-6 m or more within one switch. The reference
(tests/kinematics/reference_closed.py) uses no chart at all.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from rolling_env.atlas import Atlas, RadialChart, TubeChart, torus_atlas
from rolling_env.errors import KinematicsError, OutsideAtlasError, SingularityError
from rolling_env.kinematics import atlas_charts
from rolling_env.kinematics.atlas_kernels import (
    BAD_INPUT,
    NON_FINITE,
    OK,
    OUT_OF_RANGE,
    OUTSIDE_ATLAS,
    AtlasState,
    CompiledAtlasRoller,
    raise_for_status,
)
from rolling_env.kinematics.atlas_rolling import AtlasRoller, contact_view, start_pose

from .reference_closed import simulate
from .test_atlas_rolling import CENTRE, ROTATION, RS, _case

T_FINAL = 5.0
SLIP_WORLD = np.array([0.004, -0.006, 0.003])  # m/s, its normal part dropped
SLIP_CONTACT = np.array([0.004, -0.006])
FIT_RS = 0.01


@pytest.fixture(scope="module")
def fitted():
    """The fitted atlas of the procedural "blunt" object (20k points, 0.5 mm noise): the
    tube of fit_atlas_charts plus its two spline caps."""
    from rolling_env.geometry.cap_shapes import cap_object
    from rolling_env.geometry.caps import fit_atlas_charts
    from rolling_env.geometry.fitted_atlas import unblended_atlas as atlas_from_fit

    points, _ = cap_object("blunt", n_points=20_000, seed=0)
    fit = fit_atlas_charts(points, source="blunt")
    # The tube and caps are separate fits (a fraction of a millimetre apart in their
    # overlap): transitions are accepted to 1 mm (atlas_from_fit's docstring).
    return atlas_from_fit(fit, tolerance=1e-3)


def _fitted_case(atlas: Atlas):
    """Start on the tube at 80 % of its trusted range, rolling along it at 6 rad/s (two
    crossings of the end caps and one of the tube in 5 s)."""
    tube = atlas.charts[0]
    lo, hi = tube.trusted
    point = tube.embedding_derivatives(0.3, lo + 0.8 * (hi - lo)).x
    pose = start_pose(atlas, point)
    frame = contact_view(atlas, pose, FIT_RS).frame
    return pose, frame.T @ np.array([6.0, 0.4, 0.5]), {"dt": 1e-2}


def _setup(name: str, fitted_atlas: Atlas | None):
    """(atlas, start pose, world omega, roller settings, sphere radius)."""
    if name == "fitted":
        assert fitted_atlas is not None
        pose, omega, settings = _fitted_case(fitted_atlas)
        return fitted_atlas, pose, omega, settings, FIT_RS
    atlas, _, omega, local, settings = _case(name)
    if name == "capsule":  # the numpy twin is RK4 (the reference test's DOP853 is not);
        # 1.5 times faster, for >= 3 switches in 5 s also with slip (0.09 m/s at most:
        # 0.9 mm per 10 ms substep against the 3 mm leave margin)
        omega, settings = 1.5 * omega, {"dt": 2e-2, "substeps": 2}
    pose = start_pose(atlas, CENTRE + ROTATION @ np.asarray(local, float))
    return atlas, pose, omega, settings, RS


def _compiled_rollout(roller, pose, n_steps, omega, slip, frame):
    state = AtlasState.from_poses([pose])
    poses, charts, switches = [pose], [pose.chart], []
    for k in range(n_steps):
        result = roller.step(state, omega, slip, frame)
        assert result.status[0] == OK, result.status
        state = result.state
        poses.append(state.pose(0))
        if result.switches[0]:
            assert result.switches[0] == 1  # at most one per step here (hysteresis)
            switches.append((k + 1, charts[-1], int(state.chart[0])))
        charts.append(int(state.chart[0]))
    return poses, switches


# Every atlas in both frames with and without slip; by default one case per analytic atlas
# and two on the fitted one cover each atlas, each frame and slip (the full 16 with -m slow:
# the numpy roller makes each case 3-16 s).
_DEFAULT_CASES = {
    ("ellipsoid", False, "world"),
    ("capsule", True, "contact"),
    ("torus", True, "world"),
    ("fitted", False, "contact"),
    ("fitted", True, "world"),
}
_ROLLER_CASES = [
    pytest.param(
        name, slipping, frame,
        marks=() if (name, slipping, frame) in _DEFAULT_CASES else pytest.mark.slow,
        id=f"{name}-{slipping}-{frame}",
    )
    for name in ("ellipsoid", "capsule", "torus", "fitted")
    for slipping in (False, True)
    for frame in ("world", "contact")
]  # fmt: skip


@pytest.mark.parametrize(("name", "slipping", "frame"), _ROLLER_CASES)
def test_compiled_matches_the_numpy_roller(name, slipping, frame, request) -> None:
    fitted_atlas = request.getfixturevalue("fitted") if name == "fitted" else None
    atlas, pose, omega, settings, rs = _setup(name, fitted_atlas)
    if frame == "contact":  # the start frame's components, then held in the contact frame
        omega = contact_view(atlas, pose, rs).frame @ omega
    slip = (SLIP_WORLD if frame == "world" else SLIP_CONTACT) if slipping else None
    reference = AtlasRoller(atlas, rs, frame=frame, **settings)
    n_steps = round(T_FINAL / reference.dt)
    expected = reference.rollout(pose, n_steps, omega, slip)
    roller = CompiledAtlasRoller(atlas, rs, **settings)
    poses, switches = _compiled_rollout(roller, pose, n_steps, omega, slip, frame)
    assert len(expected.switches) >= 3
    # the same switches in the same steps: a switch at substep j of step k (0-based) is
    # at (k + j / substeps) dt, j = 1..substeps; the compiled rollout counts it as k + 1
    assert switches == [
        (math.floor(s.time / reference.dt - 1e-9) + 1, s.source, s.target)
        for s in expected.switches
    ]
    points = np.array([contact_view(atlas, p, rs).point for p in poses])
    assert np.abs(points - expected.point).max() < 1e-9  # see the module docstring
    rotations = np.array([contact_view(atlas, p, rs).rotation for p in poses])
    assert np.abs(rotations - expected.rotation).max() < 1e-9


@pytest.mark.parametrize("name", ["ellipsoid", "capsule", "torus"])
def test_compiled_matches_the_closed_surface_reference(name: str) -> None:
    """Contact error < 1e-6 m over 5 s against the chart-free reference.

    The smooth surfaces take RK4's 10 ms. The capsule's curvature (so the rates) jumps at
    its rims, where RK4 is only first order: 6.7e-6 m at 1 ms substeps, 1.0e-6 m at
    0.25 ms, so it takes 50 us; and its path here crosses the rims transversally (the
    reference test's path grazes a rim, where the error of RK4 does not fall with h: its
    DOP853 resolves that)."""
    atlas, shape, omega, local, _ = _case(name)
    settings = {"dt": 1e-2}
    if name == "capsule":
        omega, settings = ROTATION @ [0.05, 3.0, 0.5], {"dt": 4e-2, "substeps": 800}
    roller = CompiledAtlasRoller(atlas, RS, **settings)
    pose = start_pose(atlas, CENTRE + ROTATION @ np.asarray(local, float))
    n_steps = round(T_FINAL / roller.dt)
    poses, switches = _compiled_rollout(roller, pose, n_steps, omega, None, "world")
    assert len(switches) >= 3
    start = contact_view(atlas, pose, RS)
    t = roller.dt * np.arange(n_steps + 1)
    ref = simulate(shape, start.point, start.normal, start.rotation, RS, t, lambda _: omega)
    points = np.array([contact_view(atlas, p, RS).point for p in poses])
    error = np.linalg.norm(points - ref.contact, axis=1)
    assert error.max() < 1e-6, error.max()


def test_rows_are_independent(fitted) -> None:
    """Row i of a batch is a single-row run of row i (rows in different charts, with
    different inputs, some switching in the step)."""
    rng = np.random.default_rng(4)
    atlas = fitted
    tube = atlas.charts[0]
    lo, hi = tube.trusted
    poses = []
    for i in range(24):  # near the tube's ends, so that rows switch within the steps
        end = rng.uniform(0.0, 0.08) if i % 2 else rng.uniform(0.92, 1.0)
        point = tube.embedding_derivatives(rng.uniform(-3, 3), lo + end * (hi - lo)).x
        pose = start_pose(atlas, point)
        q = rng.normal(size=4)
        poses.append(pose._replace(quaternion=q / np.linalg.norm(q)))
    state = AtlasState.from_poses(poses)
    omega = rng.uniform(-8.0, 8.0, (24, 3))
    slip = rng.uniform(-0.01, 0.01, (24, 3))
    roller = CompiledAtlasRoller(atlas, FIT_RS, 0.01)
    batch = state
    total = 0
    for _ in range(30):
        step = roller.step(batch, omega, slip, "world")
        singles = [
            roller.step(AtlasState.from_poses([batch.pose(i)]), omega[i], slip[i], "world")
            for i in range(24)
        ]
        for i, single in enumerate(singles):
            assert single.status[0] == step.status[i] == OK
            assert single.switches[0] == step.switches[i]
            assert single.state.chart[0] == step.state.chart[i]
            # the same arithmetic on the same numbers
            np.testing.assert_allclose(single.state.a[0], step.state.a[i], rtol=0, atol=1e-15)
            np.testing.assert_allclose(single.state.b[0], step.state.b[i], rtol=0, atol=1e-15)
            np.testing.assert_allclose(
                single.state.quaternion[0], step.state.quaternion[i], rtol=0, atol=1e-15
            )
        total += int(step.switches.sum())
        batch = step.state
    assert total >= 3  # switches happened within batched steps


def test_chart_kinds_match_the_numpy_charts(fitted, fitted_egg) -> None:
    """Jets, margins and inverses of every kind against the numpy charts: the same
    formulas, so rounding only (1e-12 of the object's size). The blended caps (the egg's
    atlas_from_fit) in more detail in test_blended_kind.py."""
    from rolling_env.atlas import capsule_atlas, ellipsoid_atlas

    atlases = [
        ellipsoid_atlas((0.03, 0.025, 0.05), CENTRE, ROTATION),
        capsule_atlas(0.02, 0.05, CENTRE, ROTATION),
        torus_atlas(0.05, 0.015, CENTRE, ROTATION, split=True),
        torus_atlas(0.05, 0.015, CENTRE, ROTATION),
        fitted,
        fitted_egg.atlas,
    ]
    rng = np.random.default_rng(0)
    seen = set()
    for atlas in atlases:
        for chart in atlas.charts:
            kind, table = atlas_charts.pack_chart(chart)
            seen.add(kind)
            for _ in range(12):
                if isinstance(chart, TubeChart):
                    lo, hi = chart.trusted
                    a, b = rng.uniform(-math.pi, math.pi), rng.uniform(lo, hi)
                else:
                    a, b = rng.uniform(-1.2, 1.2, 2)
                ref = chart.embedding_derivatives(a, b)
                jet = atlas_charts.chart_jet(kind, table, a, b)
                for got, want in zip(jet, ref, strict=True):
                    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
                margin = atlas_charts.chart_margin(kind, table, a, b)
                np.testing.assert_allclose(margin, chart.margin(a, b), rtol=1e-12, atol=1e-15)
                if float(chart.margin(a, b)) > 0:
                    back = atlas_charts.chart_inverse(kind, table, tuple(ref.x))
                    want_ab = chart.inverse(ref.x)
                    if isinstance(chart, TubeChart):
                        want_ab = chart.wrap(*want_ab)
                    np.testing.assert_allclose(back, np.ravel(want_ab), rtol=0, atol=1e-11)
    assert seen == set(atlas_charts.KIND_NAMES)


def _pose_at(atlas, point):
    return AtlasState.from_poses([start_pose(atlas, point)])


def test_bad_rows_get_a_status_and_keep_their_state() -> None:
    atlas = _case("ellipsoid")[0]
    roller = CompiledAtlasRoller(atlas, RS, 0.01)
    good = start_pose(atlas, CENTRE + ROTATION @ np.array([0.03, 0.0, 0.0]))
    rows = [good] * 4
    state = AtlasState.from_poses(rows)
    state.chart[1] = 7  # no such chart
    state.quaternion[2] *= 2.0  # not a unit quaternion
    omega = np.tile([0.0, 3.0, 0.0], (4, 1))
    omega[3, 1] = np.nan
    result = roller.step(state, omega, None, "world")
    assert result.status.tolist() == [OK, BAD_INPUT, BAD_INPUT, BAD_INPUT]
    for field in ("a", "b", "quaternion"):
        np.testing.assert_array_equal(getattr(result.state, field)[1:], getattr(state, field)[1:])
    assert np.all(np.isfinite(result.state.quaternion))
    with pytest.raises(KinematicsError, match="bad input in row 1"):
        raise_for_status(atlas, result, state)


def test_singular_contacts_leaving_the_domain_and_the_atlas_are_statuses() -> None:
    # the torus's inner equator with R_s = R - r: det(I + R_s K) = 0 (test_atlas_rolling)
    torus = torus_atlas(0.05, 0.015)
    inner = AtlasState(
        np.array([0]), np.array([math.pi]), np.array([0.3]), np.array([[1.0, 0, 0, 0]])
    )
    result = CompiledAtlasRoller(torus, 0.035, 0.01).step(inner, [0.0, 1.0, 0.0])
    assert result.status[0] == NON_FINITE and np.all(np.isfinite(result.state.a))
    with pytest.raises(SingularityError, match="singular"):
        raise_for_status(torus, result, inner)
    # a tube-only atlas: rolling towards a pole leaves it within 1 s
    full = _case("ellipsoid")[0]
    tube_only = Atlas(full.charts[:1], full.enter_margin, full.leave_margin)
    roller = CompiledAtlasRoller(tube_only, RS, 0.01)
    state = _pose_at(tube_only, CENTRE + ROTATION @ np.array([0.03, 0.0, 0.0]))
    omega = ROTATION @ [0.0, 3.0, 0.0]
    for _ in range(300):
        result = roller.step(state, omega, None, "world")
        if result.status[0] != OK:
            break
        state = result.state
    assert result.status[0] == OUTSIDE_ATLAS
    with pytest.raises(OutsideAtlasError, match="no chart holds"):
        raise_for_status(tube_only, result, state)
    # a step so long that even its 1/64 (SUBSTEP_SPLITS halvings) ends beyond the tube's
    # domain: 96 s / 64 = 1.5 s at about 0.06 m/s
    big = CompiledAtlasRoller(Atlas(full.charts[:1], full.enter_margin, 0.0), RS, 96.0)
    start = _pose_at(tube_only, CENTRE + ROTATION @ np.array([0.03, 0.0, 0.0]))
    result = big.step(start, omega, None, "world")
    assert result.status[0] == OUT_OF_RANGE
    with pytest.raises(KinematicsError, match="left the domain"):
        raise_for_status(tube_only, result, start)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"frame": "body"}, "frame"),
        ({"omega": np.zeros((3, 3))}, "omega"),
        ({"slip": np.zeros(3)}, "slip"),  # contact frame: (2,)
        ({"state": (0, 0.0, 0.0, np.zeros(4))}, "AtlasState"),
    ],
)
def test_bad_shapes_are_named(kwargs, match) -> None:
    atlas = _case("ellipsoid")[0]
    roller = CompiledAtlasRoller(atlas, RS, 0.01)
    args = {
        "state": _pose_at(atlas, CENTRE + ROTATION @ np.array([0.03, 0.0, 0.0])),
        "omega": np.zeros(3),
        "slip": None,
        "frame": "contact",
    }
    args.update(kwargs)
    with pytest.raises(KinematicsError, match=match):
        roller.step(**args)


def test_charts_without_a_compiled_kind_are_named() -> None:
    class Odd:
        def jet(self, a, b):
            zero = np.zeros(np.broadcast(a, b).shape)
            return zero + 0.02, zero, zero, zero, zero, zero

    chart = RadialChart(np.zeros(3), [0, 0, 1], Odd(), 1.0, name="odd")
    with pytest.raises(KinematicsError, match="no compiled chart kind"):
        CompiledAtlasRoller(Atlas([chart], 0.002, 0.001), RS, 0.01)


def test_the_margin_bound_decides_as_the_margin(fitted) -> None:
    """stays() skips the tube's arc-length integral where ``(v - v_lo) speed_min`` already
    exceeds the leave margin: its decision must be the exact margin's everywhere."""
    from rolling_env.atlas import capsule_atlas, ellipsoid_atlas

    rng = np.random.default_rng(2)
    for atlas in (ellipsoid_atlas((0.03, 0.025, 0.05)), capsule_atlas(0.02, 0.05), fitted):
        chart = atlas.charts[0]
        kind, table = atlas_charts.pack_chart(chart)
        lo, hi = chart.trusted
        for _ in range(300):
            u, v = rng.uniform(-math.pi, math.pi), rng.uniform(lo - 0.1, hi + 0.1)
            leave = rng.choice([atlas.leave_margin, atlas.enter_margin, 0.0])
            stay, _ = atlas_charts.stays(kind, table, u, v, leave)
            assert stay == (float(chart.margin(u, v)) > leave)
