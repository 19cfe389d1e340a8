"""Rolling on an atlas against the independent closed-surface 3-D reference, and the switch.

The reference (tests/kinematics/reference_closed.py) uses no chart at all: the sphere is a
rigid body whose contact is the closed-form (capsule, torus) or 1-D root-solve (ellipsoid)
closest point of its centre. Inputs are given in world coordinates so that they do not
depend on which chart the model is in.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from rolling_env.atlas import Atlas, capsule_atlas, ellipsoid_atlas, torus_atlas
from rolling_env.errors import KinematicsError, OutsideAtlasError
from rolling_env.kinematics import exact
from rolling_env.kinematics.atlas_rolling import (
    AtlasPose,
    AtlasRoller,
    contact_coordinates,
    contact_view,
    start_pose,
    switch_chart,
)
from rolling_env.kinematics.orientation import wrap_angle
from rolling_env.surfaces import FourierSurface

from .reference_closed import Shape, simulate

ROTATION = Rotation.from_euler("xyz", [0.3, -0.5, 0.8]).as_matrix()
CENTRE = np.array([0.01, 0.02, -0.01])
RS = 0.02  # sphere radius (m)
T_FINAL = 5.0  # s
AXES = (0.03, 0.025, 0.05)


def _case(name: str, **margins):
    """(atlas, reference shape, world omega, start point, roller settings) of a case.

    omega is mostly about one axis, so the contact runs round a meridian (over both poles
    or caps) or round the torus's loop, with a tilt and a spin so that it is not planar.
    The steps are short against the leave margins (0.75 mm, 1.6 mm and 0.45 mm): at most
    0.06 m/s x 10 ms = 0.6 mm on the ellipsoid, 1.2 mm (20 ms) on the capsule; 0.16 m/s x
    5 ms = 0.8 mm on the torus, whose margins are metres along v lines of radius >= 0.065 m.
    """
    if name == "ellipsoid":
        atlas = ellipsoid_atlas(AXES, CENTRE, ROTATION, **margins)
        shape = Shape("ellipsoid", AXES, CENTRE, ROTATION)
        return atlas, shape, ROTATION @ [0.3, 3.0, 0.4], [AXES[0], 0, 0], {"dt": 1e-2}
    if name == "capsule":
        margins = {"enter_margin": 0.006, "leave_margin": 0.003, **margins}
        atlas = capsule_atlas(0.02, 0.05, CENTRE, ROTATION, **margins)
        shape = Shape("capsule", (0.02, 0.05), CENTRE, ROTATION)
        # the capsule's curvature jumps at its rims: an adaptive method resolves the kink
        settings = {"dt": 4e-2, "method": "DOP853", "rtol": 1e-9, "atol": 1e-11}
        return atlas, shape, ROTATION @ [0.2, 3.0, 0.5], [0.02, 0, 0.025], settings
    margins = {"enter_margin": 0.005, "leave_margin": 0.002, **margins}
    atlas = torus_atlas(0.05, 0.015, CENTRE, ROTATION, split=True, trusted_half=1.7, **margins)
    shape = Shape("torus", (0.05, 0.015), CENTRE, ROTATION)
    return atlas, shape, ROTATION @ [1.5, 0.0, 8.0], [0.065, 0, 0], {"dt": 1e-2}


def _roll(name: str, slip=None, **margins):
    atlas, shape, omega, local, settings = _case(name, **margins)
    roller = AtlasRoller(atlas, RS, frame="world", **settings)
    pose = start_pose(atlas, CENTRE + ROTATION @ np.asarray(local, float))
    n_steps = round(T_FINAL / roller.dt)
    trajectory = roller.rollout(pose, n_steps, omega, slip)
    return atlas, shape, omega, roller, trajectory


_ROLLS: dict[str, tuple] = {}


@pytest.fixture
def rolls():
    """The three no-slip rollouts, each made once on first use (about 5 s each)."""

    class Lazy(dict):
        def __missing__(self, name: str):
            if name not in _ROLLS:
                _ROLLS[name] = _roll(name)
            return _ROLLS[name]

    return Lazy()


@pytest.mark.parametrize("name", ["ellipsoid", "capsule", "torus"])
def test_matches_the_closed_surface_reference(rolls, name: str) -> None:
    atlas, shape, omega, _, trajectory = rolls[name]
    start = contact_view(atlas, trajectory.poses[0], RS)
    ref = simulate(
        shape, start.point, start.normal, start.rotation, RS, trajectory.t, lambda t: omega
    )
    assert ref.gap < 1e-10  # the reference keeps its own contact (sphere touches surface)
    assert len(trajectory.switches) >= 3
    visited = {atlas.charts[s.target].name for s in trajectory.switches}
    assert len(visited) >= 2 if name == "torus" else visited == {"tube", "cap-", "cap+"}
    # both are integrated to ~1e-11 (RK4 h^4 / DOP853 rtol 1e-10 vs DOP853 1e-11): the
    # 1e-6 m bound leaves room for a rate error of 2e-7 m/s, far below any formula slip
    error = np.linalg.norm(trajectory.point - ref.contact, axis=1)
    assert error.max() < 1e-6, error.max()
    # orientation: RK4 at 10 ms leaves ~4e-7 on the torus (spin 8 rad/s), ~1e-8 elsewhere
    angle = np.linalg.norm(trajectory.rotation - ref.rotation, axis=(1, 2))
    assert angle.max() < 1e-6, angle.max()
    # substeps never ended outside their chart's trusted region
    assert trajectory.min_margin > 0.0


@pytest.mark.parametrize("name", ["ellipsoid", "torus"])
def test_no_slip_identity_across_switches(rolls, name: str) -> None:
    """Without slip the contact moves at the same velocity on the object and on the sphere
    (the sphere's body-frame contact velocity mapped to the world), before and after every
    switch, in both charts of the switch."""
    atlas, _, omega, roller, trajectory = rolls[name]
    for switch in trajectory.switches:
        k = round(switch.time / roller.dt)
        for pose in (trajectory.poses[k - 1], trajectory.poses[k], trajectory.poses[k + 1]):
            on_object, on_sphere = _contact_velocities(atlas, roller, pose, omega, None)
            np.testing.assert_allclose(on_sphere, on_object, atol=1e-14)  # ~0.06 m/s


def _contact_velocities(atlas: Atlas, roller: AtlasRoller, pose: AtlasPose, omega, slip):
    """World velocities of the contact point on the object and on the sphere, from the rates.

    Object: ``X_a a_dot + X_b b_dot``. Sphere: its body-frame contact ``p_s = -R_s A^T e_z``
    moves at ``R_s A^T (w_A x e_z)`` with ``w_A = 2 vec(q_dot q*)`` (``A_dot = [w_A]_x A``),
    mapped to the world by the sphere's orientation ``F^T A``: ``R_s F^T (w_A x e_z)``.
    """
    rate = roller.rate(pose, omega, slip)
    jet = atlas.charts[pose.chart].embedding_derivatives(pose.a, pose.b)
    on_object = jet.x_u * rate[0] + jet.x_v * rate[1]
    w, x, y, z = pose.quaternion
    dw, dx, dy, dz = rate[2:]
    # vector part of q_dot * conj(q)
    w_a = 2 * np.array(
        [
            -dw * x + dx * w - dy * z + dz * y,
            -dw * y + dx * z + dy * w - dz * x,
            -dw * z - dx * y + dy * x + dz * w,
        ]
    )
    frame = contact_view(atlas, pose, RS).frame
    on_sphere = RS * frame.T @ np.cross(w_a, [0.0, 0.0, 1.0])
    return on_object, on_sphere


def test_slip_matches_the_reference_and_the_velocity_identity() -> None:
    slip = np.array([0.004, -0.006, 0.003])  # world, m/s; its normal part is dropped
    atlas, shape, omega, roller, trajectory = _roll("ellipsoid", slip=slip)
    assert len(trajectory.switches) >= 3
    start = contact_view(atlas, trajectory.poses[0], RS)
    ref = simulate(
        shape, start.point, start.normal, start.rotation, RS, trajectory.t,
        lambda t: omega, lambda t: slip,
    )  # fmt: skip
    error = np.linalg.norm(trajectory.point - ref.contact, axis=1)
    assert error.max() < 1e-6, error.max()
    # the sphere's contact moves at the object's plus the tangential slip
    for switch in trajectory.switches:
        k = round(switch.time / roller.dt)
        for pose in (trajectory.poses[k - 1], trajectory.poses[k]):
            on_object, on_sphere = _contact_velocities(atlas, roller, pose, omega, slip)
            normal = contact_view(atlas, pose, RS).normal
            tangential = slip - (slip @ normal) * normal
            np.testing.assert_allclose(on_sphere - on_object, tangential, atol=1e-14)


def test_the_path_does_not_depend_on_where_the_switch_happens(rolls) -> None:
    """Other hysteresis margins move every switch, not the 3-D path."""
    trajectory = rolls["ellipsoid"][-1]
    scale = min(AXES)
    # defaults (0.1, 0.03) x scale; here the contact leaves 5.5 mm (0.09 s) earlier
    _, _, _, _, other = _roll("ellipsoid", enter_margin=0.4 * scale, leave_margin=0.25 * scale)
    times = [s.time for s in trajectory.switches]
    other_times = [s.time for s in other.switches]
    assert len(times) >= 3 and len(other_times) >= 3
    assert min(abs(a - b) for a, b in zip(times, other_times, strict=False)) > 0.05  # moved
    # both integrate the same path to ~1e-10 m (RK4 at 10 ms on smooth charts)
    assert np.abs(other.point - trajectory.point).max() < 1e-9
    # orientations: each run's RK4 error against the reference is ~4e-9 at 10 ms
    assert np.abs(other.rotation - trajectory.rotation).max() < 1e-8
    assert np.abs(other.sphere_point - trajectory.sphere_point).max() < 1e-9


def _overlap_points(atlas: Atlas, rng: np.random.Generator, n: int):
    """Surface points where two charts both have positive margins (pairs of chart points)."""
    found = []
    tube = atlas.charts[0]
    lo, hi = tube.trusted
    while len(found) < n:
        v = rng.uniform(lo, hi)
        point = tube.embedding_derivatives(rng.uniform(-math.pi, math.pi), v).x
        held = [atlas.coordinates(k, point) for k in range(len(atlas.charts))]
        held = [h for h in held if h.margin > 0]
        if len(held) >= 2:
            found.append((held[0], held[1]))
    return found


@pytest.mark.parametrize("name", ["ellipsoid", "capsule", "torus"])
def test_a_switch_changes_no_physical_quantity(name: str) -> None:
    atlas = _case(name)[0]
    rng = np.random.default_rng(11)
    for source, target in _overlap_points(atlas, rng, 8):
        q = rng.normal(size=4)
        pose = AtlasPose(source.chart, source.a, source.b, q / np.linalg.norm(q))
        moved, phi = switch_chart(atlas, pose, target)
        before, after = contact_view(atlas, pose, RS), contact_view(atlas, moved, RS)
        for field in ("point", "normal", "rotation", "sphere_point", "centre"):
            np.testing.assert_allclose(getattr(after, field), getattr(before, field), atol=1e-14)
        if name != "torus":  # the torus's two tubes share their frames by construction
            assert abs(phi) > 1e-3  # the charts' frames really differ here
        # Montana's coordinates: the sphere's contact (u_s, v_s) stays, psi turns by phi
        u_s, v_s, psi = contact_coordinates(pose)
        u_s2, v_s2, psi2 = contact_coordinates(moved)
        np.testing.assert_allclose([u_s2, v_s2], [u_s, v_s], atol=1e-12)
        np.testing.assert_allclose(wrap_angle(psi2 - psi - phi), 0.0, atol=1e-12)


def test_contact_frame_inputs_on_one_chart_are_the_exact_model() -> None:
    """An atlas of one tube over a FourierSurface steps exactly like the exact model's RK4."""
    from rolling_env.atlas import TubeChart

    surface = FourierSurface.extrusion(0.02, a=[0.003], b=[0.002], length=0.12)
    atlas = Atlas([TubeChart(surface, trusted=(0.3, math.pi - 0.3))], 0.004, 0.001)
    roller = AtlasRoller(atlas, RS, 0.01, substeps=2)
    omega, slip = np.array([0.4, -1.5, 0.7]), np.array([0.002, -0.001])
    pose = AtlasPose(
        0, 0.1, 1.2, np.array([0.9, 0.1, -0.3, 0.2]) / np.linalg.norm([0.9, 0.1, -0.3, 0.2])
    )
    trajectory = roller.rollout(pose, 40, omega, slip)
    poses = np.array([pose.a, pose.b, *pose.quaternion])
    for _ in range(40):
        poses = exact.rk4_step_pose(poses, omega, surface, RS, 0.01, 2, slip, backend="numpy")
    last = trajectory.poses[-1]
    # the same arithmetic up to the renormalisation order and u wrapping: rounding only
    np.testing.assert_allclose([wrap_angle(last.a - poses[0]), last.b - poses[1]], 0.0, atol=1e-12)
    np.testing.assert_allclose(last.quaternion, poses[2:], atol=1e-12)
    assert trajectory.switches == []


def test_rolling_off_the_atlas_is_a_named_error() -> None:
    full = ellipsoid_atlas(AXES)
    tube_only = Atlas(full.charts[:1], full.enter_margin, full.leave_margin)
    roller = AtlasRoller(tube_only, RS, 0.01, frame="world")
    pose = start_pose(tube_only, [AXES[0], 0.0, 0.0])
    with pytest.raises(OutsideAtlasError, match="no chart holds"):
        roller.rollout(pose, 300, [0.0, 3.0, 0.0])  # rolls towards a pole within 1 s
    # a step so long that even its 1/64 (SUBSTEP_SPLITS halvings: 1.5 s, about 0.09 m at
    # 0.06 m/s) ends beyond the tube's domain (v > pi - 0.15) before any check
    big = AtlasRoller(Atlas(full.charts[:1], full.enter_margin, 0.0), RS, 96.0, frame="world")
    with pytest.raises(KinematicsError, match="left the domain"):
        big.step(pose, [0.0, 3.0, 0.0])


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"method": "euler"}, "method"),
        ({"frame": "body"}, "frame"),
        ({"dt": 0.0}, "dt"),
        ({"sphere_radius": -1.0}, "sphere_radius"),
    ],
)
def test_bad_roller_arguments_are_named(kwargs, match) -> None:
    args = {"atlas": ellipsoid_atlas(AXES), "sphere_radius": RS, "dt": 0.01}
    args.update(kwargs)
    with pytest.raises(KinematicsError, match=match):
        AtlasRoller(**args)


def test_bad_poses_and_inputs_are_named() -> None:
    atlas = ellipsoid_atlas(AXES)
    roller = AtlasRoller(atlas, RS, 0.01)
    good = start_pose(atlas, [AXES[0], 0.0, 0.0])
    with pytest.raises(KinematicsError, match="chart"):
        roller.step(good._replace(chart=7), [0.0, 1.0, 0.0])
    with pytest.raises(KinematicsError, match="unit quaternion"):
        roller.step(good._replace(quaternion=np.array([2.0, 0, 0, 0])), [0.0, 1.0, 0.0])
    with pytest.raises(KinematicsError, match="omega"):
        roller.step(good, [0.0, np.nan, 0.0])
    with pytest.raises(KinematicsError, match="slip"):
        roller.step(good, [0.0, 1.0, 0.0], slip=[0.0, 0.0, 0.0])  # contact frame: (2,)


def test_start_pose_takes_a_world_orientation() -> None:
    atlas = ellipsoid_atlas(AXES, CENTRE, ROTATION)
    point = CENTRE + ROTATION @ np.array([0.0, 0.0, AXES[2]])  # a pole: the cap holds it
    sphere = Rotation.from_euler("zyx", [0.4, 1.1, -0.7]).as_matrix()
    pose = start_pose(atlas, point, sphere)
    assert atlas.charts[pose.chart].name == "cap+"
    view = contact_view(atlas, pose, RS)
    np.testing.assert_allclose(view.point, point, atol=1e-15)
    np.testing.assert_allclose(view.rotation, sphere, atol=1e-14)
    np.testing.assert_allclose(view.centre, point + RS * ROTATION[:, 2], atol=1e-14)


def test_a_sphere_as_wide_as_the_torus_hole_is_singular_there() -> None:
    """On the inner equator of a torus (R, r) the curvatures are 1/r and -1/(R - r): a
    sphere of radius R - r makes det(I + R_s K) = 0, a named error, not NaN."""
    from rolling_env.errors import SingularityError

    atlas = torus_atlas(0.05, 0.015)
    roller = AtlasRoller(atlas, 0.035, 0.01)
    inner = AtlasPose(0, math.pi, 0.3, np.array([1.0, 0.0, 0.0, 0.0]))
    with pytest.raises(SingularityError, match="singular"):
        roller.rate(inner, [0.0, 1.0, 0.0])
    outer = inner._replace(a=0.0)
    assert np.all(np.isfinite(roller.rate(outer, [0.0, 1.0, 0.0])))
