"""Rolling on the whole object: the exact model on an atlas of charts (numpy reference).

The exact model (:mod:`rolling_env.kinematics.exact`) needs only a regular chart around the
contact, so on an :class:`~rolling_env.atlas.Atlas` the sphere rolls in its pose form
within the current chart and moves to another chart between (sub)steps. The state is an
:class:`AtlasPose` ``(chart, a, b, q)``: the contact's chart and coordinates and the unit
quaternion of ``A`` (sphere body -> the chart's contact frame ``x_g = X_a / |X_a|``, ``z_g``
outward, ``y_g = z_g x x_g``). Its rate is the exact model's ``_pose_rates`` (one definition)
evaluated on the chart.

A switch from chart A to chart B (:func:`switch_chart`, decided by
:meth:`~rolling_env.atlas.Atlas.locate` with hysteresis) re-expresses the state at the same
contact: ``(a, b)`` by B's inverse of the 3-D point, and ``A_B = R_z(-phi) A_A`` where
``phi`` is the signed angle about the outward normal from A's ``x_g`` to B's. The contact
point, the normal, the sphere's world orientation ``F^T A`` (``F`` rows ``x_g, y_g, z_g``)
and its contact point in body coordinates ``-R_s A^T e_z`` do not change. In Montana's
contact coordinates (:func:`contact_coordinates`, the paper's ``(u_s, v_s, psi)`` read off
the pose by :func:`~rolling_env.kinematics.orientation.poses_to_states`) the switch keeps
``(u_s, v_s)`` and adds ``phi`` to ``psi``.

Inputs ``omega`` (3,) and ``slip`` are given either in the current chart's contact frame
(``frame="contact"``, as the rest of the package; they then jump by ``phi`` at a switch, as
the frame does) or in world coordinates (``frame="world"``: ``omega`` the object's angular
velocity relative to the sphere, ``slip`` (3,) the object's contact-point velocity relative
to the sphere's, its normal part dropped), which no switch affects. Units: metres, radians,
seconds.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Literal, NamedTuple, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.integrate import solve_ivp

from rolling_env.atlas import Atlas, Chart, ChartPoint, HasWrap
from rolling_env.errors import KinematicsError, OutsideAtlasError, SingularityError
from rolling_env.kinematics.adaptive import InputLike, _input_function
from rolling_env.kinematics.exact import ContactGeometry, _pose_rates, contact_geometry
from rolling_env.kinematics.orientation import (
    poses_to_states,
    quaternion_to_rotation,
    rotation_to_quaternion,
)
from rolling_env.kinematics.validation import (
    positive_number,
    validate_sphere_radius,
    validate_timestep,
)
from rolling_env.surfaces import EmbeddingDerivatives, ExactSurfaceLike

FloatArray = NDArray[np.float64]
InputFrame = Literal["contact", "world"]
METHODS = ("rk4", "RK45", "DOP853")
SUBSTEP_SPLITS = 6
"""A substep that fails (no chart holds its end, it left its chart's domain, or a stage was
singular) is retried as halves, at most this many times (down to 1/64 of it; the compiled
engine splits alike). Without a failure the path is unchanged."""


class _LeftDomain(KinematicsError):
    """A substep ended outside its chart's domain (retried as halves, else raised)."""


"""Integrators of a substep: classical RK4, or scipy ``solve_ivp`` with these methods."""


class AtlasPose(NamedTuple):
    """The rolling state on an atlas.

    :ivar chart: index of the contact's chart in ``atlas.charts``.
    :ivar a: first chart coordinate of the contact.
    :ivar b: second chart coordinate.
    :ivar quaternion: (4,) unit ``[w, x, y, z]`` of ``A``: sphere body -> the chart's
        contact frame ``(x_g, y_g, z_g)``.
    """

    chart: int
    a: float
    b: float
    quaternion: FloatArray


class Switch(NamedTuple):
    """One chart switch of a rollout.

    :ivar time: when it happened (s).
    :ivar source: the chart left (index).
    :ivar target: the chart entered (index).
    :ivar angle: ``phi``, the signed angle about the outward normal from the source chart's
        ``x_g`` to the target's (rad); ``psi`` grows by it.
    """

    time: float
    source: int
    target: int
    angle: float


class ContactView(NamedTuple):
    """The chart-free (world) view of an :class:`AtlasPose`.

    :ivar point: (3,) the contact point on the object (metres).
    :ivar normal: (3,) the outward unit normal there.
    :ivar frame: (3, 3) rows ``x_g, y_g, z_g`` of the current chart (world coordinates).
    :ivar rotation: (3, 3) the sphere's orientation, body -> world (``frame.T @ A``).
    :ivar sphere_point: (3,) the contact point on the sphere in body coordinates (metres).
    :ivar centre: (3,) the sphere's centre, ``point + R_s normal`` (metres).
    """

    point: FloatArray
    normal: FloatArray
    frame: FloatArray
    rotation: FloatArray
    sphere_point: FloatArray
    centre: FloatArray


class AtlasTrajectory(NamedTuple):
    """A rollout on an atlas, sampled at the step boundaries.

    :ivar t: (N,) times (s).
    :ivar poses: the N :class:`AtlasPose`.
    :ivar point: (N, 3) contact points on the object (metres).
    :ivar rotation: (N, 3, 3) sphere orientations, body -> world.
    :ivar sphere_point: (N, 3) contact points on the sphere, body coordinates (metres).
    :ivar switches: the chart switches, in order.
    :ivar min_margin: the smallest margin a substep ended at in its chart (metres): below
        ``leave_margin`` only by what one substep travels.
    """

    t: FloatArray
    poses: list[AtlasPose]
    point: FloatArray
    rotation: FloatArray
    sphere_point: FloatArray
    switches: list[Switch]
    min_margin: float


def _chart_surface(chart: Chart | _LastJet) -> ExactSurfaceLike:
    # cast: the exact model's geometry and rates call only embedding_derivatives, which
    # every Chart has; its annotation names the tube protocol (alpha, radius) it was
    # written for.
    return cast(ExactSurfaceLike, chart)


class _LastJet:
    """A chart that remembers its last ``embedding_derivatives`` at scalar coordinates, so
    that the world-frame inputs' contact frame and the rates at one point evaluate the
    embedding once."""

    __slots__ = ("chart", "jet", "key")

    def __init__(self, chart: Chart) -> None:
        self.chart = chart
        self.key: tuple[float, float] | None = None
        self.jet: EmbeddingDerivatives | None = None

    def embedding_derivatives(self, a: ArrayLike, b: ArrayLike) -> EmbeddingDerivatives:
        key = (float(a), float(b))  # type: ignore[arg-type]  # scalars only, see callers
        if key != self.key or self.jet is None:
            self.key, self.jet = key, self.chart.embedding_derivatives(a, b)
        return self.jet


def _geometry(atlas: Atlas, chart: int, a: float, b: float) -> ContactGeometry:
    return contact_geometry(_chart_surface(atlas.charts[chart]), a, b)


def _validate_pose(atlas: Atlas, pose: AtlasPose) -> AtlasPose:
    if not isinstance(pose, AtlasPose):
        raise KinematicsError(f"pose must be an AtlasPose, got {type(pose).__name__}")
    if not (0 <= int(pose.chart) < len(atlas.charts)):
        raise KinematicsError(
            f"pose.chart must index one of {len(atlas.charts)} charts, got {pose.chart!r}"
        )
    q = np.asarray(pose.quaternion, dtype=float)
    if not (math.isfinite(pose.a) and math.isfinite(pose.b)) or q.shape != (4,):
        raise KinematicsError(f"pose needs finite a, b and a (4,) quaternion, got {pose!r}")
    norm = float(np.linalg.norm(q))
    if not (math.isfinite(norm) and abs(norm - 1.0) <= 1e-6):
        raise KinematicsError(f"pose.quaternion must be a unit quaternion, got norm {norm!r}")
    return AtlasPose(int(pose.chart), float(pose.a), float(pose.b), q / norm)


def start_pose(atlas: Atlas, point: ArrayLike, rotation: ArrayLike | None = None) -> AtlasPose:
    """An :class:`AtlasPose` at the surface point (3,) in its best chart.

    :param point: a point of the surface (metres).
    :param rotation: (3, 3) the sphere's orientation, body -> world (default: the one whose
        body axes are the chart's contact frame, ``A = I``).
    :raises OutsideAtlasError: no chart holds the point.
    """
    where = atlas.locate(np.asarray(point, dtype=float))
    if rotation is None:
        return AtlasPose(where.chart, where.a, where.b, np.array([1.0, 0.0, 0.0, 0.0]))
    frame = _geometry(atlas, where.chart, where.a, where.b).frame
    return AtlasPose(
        where.chart, where.a, where.b, rotation_to_quaternion(frame @ np.asarray(rotation, float))
    )


def contact_view(atlas: Atlas, pose: AtlasPose, sphere_radius: float) -> ContactView:
    """The world view (:class:`ContactView`) of ``pose``."""
    rs = validate_sphere_radius(sphere_radius)
    pose = _validate_pose(atlas, pose)
    geometry = _geometry(atlas, pose.chart, pose.a, pose.b)
    frame = geometry.frame
    a_matrix = quaternion_to_rotation(pose.quaternion)
    normal = frame[2]
    return ContactView(
        point=geometry.point,
        normal=normal,
        frame=frame,
        rotation=frame.T @ a_matrix,
        sphere_point=-rs * a_matrix[2],  # -R_s A^T e_z
        centre=geometry.point + rs * normal,
    )


def contact_coordinates(pose: AtlasPose) -> tuple[float, float, float]:
    """Montana's (the paper's) sphere coordinates ``(u_s, v_s, psi)`` of ``pose`` in its
    chart (rad; ``v_s``, ``psi`` wrapped to (-pi, pi]), read off the quaternion."""
    state = poses_to_states(np.array([pose.a, pose.b, *pose.quaternion]))
    return float(state[2]), float(state[3]), float(state[4])


def frame_angle(source: ContactGeometry, target: ContactGeometry) -> float:
    """``phi``: the signed angle about the outward normal from ``source``'s ``x_g`` to
    ``target``'s at one contact (rad)."""
    x_a, y_a = source.frame[0], source.frame[1]
    x_b = target.frame[0]
    return math.atan2(float(x_b @ y_a), float(x_b @ x_a))


def switch_chart(atlas: Atlas, pose: AtlasPose, target: ChartPoint) -> tuple[AtlasPose, float]:
    """``pose`` re-expressed in the chart of ``target`` (the transition of its contact).

    :param target: the contact in the target chart (from :meth:`Atlas.locate` or
        :meth:`Atlas.coordinates`).
    :return: the new pose and ``phi`` (:func:`frame_angle`), rad.
    """
    source = _geometry(atlas, pose.chart, pose.a, pose.b)
    goal = _geometry(atlas, target.chart, target.a, target.b)
    phi = frame_angle(source, goal)
    # A_B = F_B F_A^T A_A = R_z(-phi) A_A: left-multiply by the quaternion of R_z(-phi).
    c, s = math.cos(-0.5 * phi), math.sin(-0.5 * phi)
    w, x, y, z = pose.quaternion
    q = np.array([c * w - s * z, c * x - s * y, c * y + s * x, c * z + s * w])
    return AtlasPose(target.chart, target.a, target.b, q / np.linalg.norm(q)), phi


class AtlasRoller:
    """The exact model's pose form integrated on an atlas, switching between substeps.

    :param atlas: the object's :class:`~rolling_env.atlas.Atlas`.
    :param sphere_radius: ``R_s`` (metres, > 0).
    :param dt: step length (s); a step is ``substeps`` substeps, and the chart is checked
        (:meth:`~rolling_env.atlas.Atlas.locate`) after each. A substep must travel less
        than ``atlas.leave_margin`` (it is evaluated in its chart throughout); one that leaves
        every chart (or fails otherwise) is retried as two halves, down to
        ``1 / 2**SUBSTEP_SPLITS`` of it.
    :param substeps: substeps per step (int >= 1).
    :param method: ``"rk4"`` (one classical RK4 step per substep) or a ``solve_ivp``
        method (``"RK45"``, ``"DOP853"``) with ``rtol``/``atol`` over each substep (adaptive
        steps resolve curvature jumps, e.g. a capsule's rims).
    :param frame: the frame of the inputs, ``"contact"`` (the current chart's) or
        ``"world"`` (see the module docstring).
    :raises KinematicsError: a bad radius, step, method or frame.
    """

    def __init__(
        self,
        atlas: Atlas,
        sphere_radius: float,
        dt: float,
        substeps: int = 1,
        method: str = "rk4",
        frame: InputFrame = "contact",
        rtol: float = 1e-10,
        atol: float = 1e-12,
    ) -> None:
        if not isinstance(atlas, Atlas):
            raise KinematicsError(
                f"atlas must be a rolling_env.atlas.Atlas, got {type(atlas).__name__}"
            )
        if method not in METHODS:
            raise KinematicsError(f"method must be one of {METHODS}, got {method!r}")
        if frame not in ("contact", "world"):
            raise KinematicsError(f"frame must be 'contact' or 'world', got {frame!r}")
        self.atlas = atlas
        self._memo = [_LastJet(chart) for chart in atlas.charts]
        self.sphere_radius = validate_sphere_radius(sphere_radius)
        self.dt, self.substeps = validate_timestep(dt, substeps)
        self.method, self.frame = method, frame
        self.rtol = positive_number(rtol, "rtol", "a positive relative tolerance")
        self.atol = positive_number(atol, "atol", "a positive absolute tolerance")

    def rate(self, pose: AtlasPose, omega: ArrayLike, slip: ArrayLike | None = None) -> FloatArray:
        """``d/dt [a, b, q_w, q_x, q_y, q_z]`` of ``pose`` in its chart, (6,).

        :param omega: (3,) rad/s in :attr:`frame`; :param slip: None, (2,) (contact frame)
            or (3,) (world), m/s.
        :raises SingularityError: ``det(I + R_s K) = 0`` at the contact.
        """
        pose = _validate_pose(self.atlas, pose)
        omega_f = _input_function(omega, 3, "omega")
        slip_f = _input_function(slip, 3 if self.frame == "world" else 2, "slip")
        y = np.array([pose.a, pose.b, *pose.quaternion])
        return self._rate(pose.chart, 0.0, y, omega_f, slip_f)

    def _rate(
        self,
        chart: int,
        t: float,
        y: FloatArray,
        omega: Callable[[float], FloatArray] | None,
        slip: Callable[[float], FloatArray] | None,
    ) -> FloatArray:
        w = np.zeros(3) if omega is None else omega(t)
        s = None if slip is None else slip(t)
        surface = _chart_surface(self._memo[chart])
        if self.frame == "world":
            frame = contact_geometry(surface, y[0], y[1]).frame
            w = frame @ w
            s = None if s is None else (frame @ s)[:2]
        with np.errstate(divide="ignore", invalid="ignore"):
            out = _pose_rates(y, w, s, surface, self.sphere_radius)
        if not np.all(np.isfinite(out)):
            raise SingularityError(
                f"the exact model is singular (det(I + R_s K) = 0) in chart "
                f"{self.atlas.charts[chart].name!r} at (a, b) = ({y[0]}, {y[1]})"
            )
        return out

    def _substep(
        self,
        chart: int,
        t: float,
        y: FloatArray,
        h: float,
        omega: Callable[[float], FloatArray] | None,
        slip: Callable[[float], FloatArray] | None,
    ) -> FloatArray:
        def f(time: float, state: FloatArray) -> FloatArray:
            return self._rate(chart, time, state, omega, slip)

        if self.method == "rk4":
            k1 = f(t, y)
            k2 = f(t + 0.5 * h, y + 0.5 * h * k1)
            k3 = f(t + 0.5 * h, y + 0.5 * h * k2)
            k4 = f(t + h, y + h * k3)
            return y + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        sol = solve_ivp(f, (t, t + h), y, method=self.method, rtol=self.rtol, atol=self.atol)
        if not sol.success:
            raise KinematicsError(f"solve_ivp failed in chart {chart}: {sol.message}")
        return np.asarray(sol.y[:, -1], dtype=float)

    def step(
        self,
        pose: AtlasPose,
        omega: InputLike,
        slip: InputLike = None,
        t: float = 0.0,
    ) -> tuple[AtlasPose, list[Switch], float]:
        """Advance ``pose`` by :attr:`dt` from time ``t`` (s).

        :param omega: (3,) or a callable of ``t`` (rad/s, in :attr:`frame`).
        :param slip: None, or (2,) contact-frame / (3,) world velocity, or a callable of ``t``.
        :return: the new pose, the switches made, and the smallest margin a substep ended at.
        :raises SingularityError: ``det(I + R_s K) = 0`` at a contact.
        :raises KinematicsError: a substep that left its chart's domain (make ``dt`` smaller
            or ``leave_margin`` larger).
        :raises OutsideAtlasError: no chart holds the contact.
        """
        pose = _validate_pose(self.atlas, pose)
        omega_f = _input_function(omega, 3, "omega")
        slip_f = _input_function(slip, 3 if self.frame == "world" else 2, "slip")
        return self._step(pose, omega_f, slip_f, float(t))

    def _step(
        self,
        pose: AtlasPose,
        omega: Callable[[float], FloatArray] | None,
        slip: Callable[[float], FloatArray] | None,
        t: float,
    ) -> tuple[AtlasPose, list[Switch], float]:
        h = self.dt / self.substeps
        units = 1 << SUBSTEP_SPLITS
        switches: list[Switch] = []
        lowest = math.inf
        for k in range(self.substeps):
            # A substep that fails (it stepped over the charts' overlap, past its chart's
            # domain, or a stage evaluated the chart beyond it) is retried as two halves, down
            # to 1 / 2**SUBSTEP_SPLITS of it: a blended atlas's overlap can be narrower than
            # a fast substep; a true singularity fails at every length.
            done, piece = 0, units
            while done < units:
                start, length = t + (k + done / units) * h, h * (piece / units)
                try:
                    pose, switch, margin = self._advance(pose, start, length, omega, slip)
                except (OutsideAtlasError, SingularityError, _LeftDomain):
                    if piece > 1:
                        piece //= 2
                        continue
                    raise
                done += piece
                lowest = min(lowest, margin)
                if switch is not None:
                    switches.append(switch)
        return pose, switches, lowest

    def _advance(
        self,
        pose: AtlasPose,
        t: float,
        h: float,
        omega: Callable[[float], FloatArray] | None,
        slip: Callable[[float], FloatArray] | None,
    ) -> tuple[AtlasPose, Switch | None, float]:
        """One RK4 substep of ``h`` s from ``t``, then the chart check: the new pose, the
        switch made (or None) and the margin it ended at in its old chart.

        :raises _LeftDomain: the substep ended outside its chart's domain.
        :raises OutsideAtlasError: no chart holds the contact.
        """
        atlas = self.atlas
        y = self._substep(
            pose.chart, t, np.array([pose.a, pose.b, *pose.quaternion]), h, omega, slip
        )
        chart = atlas.charts[pose.chart]
        a, b = float(y[0]), float(y[1])
        if isinstance(chart, HasWrap):
            a, b = (float(c) for c in chart.wrap(a, b))
        moved = AtlasPose(pose.chart, a, b, y[2:] / np.linalg.norm(y[2:]))
        margin = float(chart.margin(a, b))
        if not math.isfinite(margin) and margin < 0:
            raise _LeftDomain(
                f"a substep of {h} s left the domain of chart {chart.name!r} (at (a, b) = "
                f"({a}, {b})) and so did its halves down to 1/{1 << SUBSTEP_SPLITS}: make dt "
                "smaller or the atlas's leave_margin larger"
            )
        here = ChartPoint(moved.chart, a, b, margin)
        where = atlas.locate(None, here)  # the 3-D point is evaluated only on leaving
        if where.chart == moved.chart:
            return moved, None, margin
        moved, phi = switch_chart(atlas, moved, where)
        return moved, Switch(t + h, here.chart, where.chart, phi), margin

    def rollout(
        self, pose: AtlasPose, n_steps: int, omega: InputLike, slip: InputLike = None
    ) -> AtlasTrajectory:
        """``n_steps`` steps from ``pose`` at ``t = 0``, sampled at every step boundary.

        Arguments as :meth:`step`; returns an :class:`AtlasTrajectory` of ``n_steps + 1``
        samples.
        """
        pose = _validate_pose(self.atlas, pose)
        if int(n_steps) != n_steps or n_steps < 0:
            raise KinematicsError(f"n_steps must be an integer >= 0, got {n_steps!r}")
        omega_f = _input_function(omega, 3, "omega")
        slip_f = _input_function(slip, 3 if self.frame == "world" else 2, "slip")
        poses, switches, lowest = [pose], [], math.inf
        for k in range(int(n_steps)):
            pose, made, low = self._step(pose, omega_f, slip_f, k * self.dt)
            poses.append(pose)
            switches.extend(made)
            lowest = min(lowest, low)
        views = [contact_view(self.atlas, p, self.sphere_radius) for p in poses]
        return AtlasTrajectory(
            t=self.dt * np.arange(len(poses), dtype=np.float64),
            poses=poses,
            point=np.array([v.point for v in views]),
            rotation=np.array([v.rotation for v in views]),
            sphere_point=np.array([v.sphere_point for v in views]),
            switches=switches,
            min_margin=lowest,
        )
