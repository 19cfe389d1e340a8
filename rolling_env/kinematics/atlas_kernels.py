"""One compiled engine for any chart: the exact model's pose rolled across an atlas (numba).

The compiled twin of :class:`~rolling_env.kinematics.atlas_rolling.AtlasRoller` (the numpy
reference, method ``"rk4"``), batched over rows:

- **state** :class:`AtlasState`: per row the contact's chart index, its coordinates
  ``(a, b)`` and the unit quaternion of ``A`` (sphere body -> the chart's contact frame);
- **charts** behind one interface (:mod:`.atlas_charts`: each chart a kind code and a
  float64 table, :func:`~.atlas_charts.chart_jet`, :func:`~.atlas_charts.chart_margin`,
  :func:`~.atlas_charts.chart_inverse`), packed once per atlas into a
  :class:`PackedAtlas`;
- **one step** (:meth:`CompiledAtlasRoller.step`): ``substeps`` classical RK4 substeps of
  the exact model's pose rates in the current chart (the rates are
  :func:`~.exact_kernels._pose_rates` of the chart jet's :func:`~.exact_kernels.jet_geometry`,
  the definitions the tube kernels use), after each substep the coordinates wrapped, the
  quaternion renormalised and the chart checked as :meth:`~rolling_env.atlas.Atlas.locate`
  does (stay while the margin exceeds ``leave_margin``; else the other chart with the
  largest margin, the 3-D point's transition reproduced to the atlas's ``tolerance``, which
  must exceed ``enter_margin``) and a switch re-expressed as
  :func:`~rolling_env.kinematics.atlas_rolling.switch_chart` (``A_B = R_z(-phi) A_A``).
  Inputs are in the current chart's contact frame (``frame="contact"``, slip (2,)) or in
  world coordinates (``"world"``, slip (3,)), as the reference's.

Each row gets a status (:mod:`.compiled_surface` codes): ``OK``; ``BAD_INPUT`` (a
non-finite input, a chart index out of range or a quaternion whose norm is off 1 by more
than 1e-6); ``NON_FINITE`` (a stage met ``det(I + R_s K) = 0``: singular); ``OUT_OF_RANGE``
(a substep ended outside its chart's domain: make ``dt`` smaller or ``leave_margin``
larger); :data:`OUTSIDE_ATLAS` (no chart holds the contact). A failing substep is first
retried as two halves, down to ``1 / 2**SUBSTEP_SPLITS`` of it, as the reference does (a
fast substep can step over a blended atlas's narrow overlap, or an RK4 stage evaluate a cap
beyond its domain). A failed row keeps the state it started the step with, so no NaN ever
leaves the kernel; :func:`raise_for_status` turns a status into the reference's exception.
Units: metres, radians, seconds.
"""

from __future__ import annotations

import math
from typing import Literal, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rolling_env.atlas import Atlas
from rolling_env.errors import KinematicsError, OutsideAtlasError, SingularityError
from rolling_env.kinematics.atlas_charts import (
    KIND_NAMES,
    chart_inverse,
    chart_jet,
    chart_margin,
    pack_chart,
    stays,
    wrap_coordinates,
)
from rolling_env.kinematics.atlas_rolling import SUBSTEP_SPLITS, AtlasPose
from rolling_env.kinematics.compiled_surface import (
    BAD_INPUT,
    NON_FINITE,
    OK,
    OUT_OF_RANGE,
    STEP_LIMIT,
    all_finite,
    kernel,
)
from rolling_env.kinematics.exact_kernels import _dot, _inline, _pose_rates, jet_geometry
from rolling_env.kinematics.validation import validate_sphere_radius, validate_timestep

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

OUTSIDE_ATLAS = STEP_LIMIT + 1
"""Status of a row whose contact no chart holds (the reference's OutsideAtlasError)."""
QUATERNION_TOLERANCE = 1e-6
"""Largest ``| |q| - 1 |`` of an input quaternion (the reference's check)."""

__all__ = [
    "BAD_INPUT",
    "NON_FINITE",
    "OK",
    "OUTSIDE_ATLAS",
    "OUT_OF_RANGE",
    "AtlasState",
    "AtlasStep",
    "CompiledAtlasRoller",
    "PackedAtlas",
    "pack_atlas",
    "raise_for_status",
]


class PackedAtlas(NamedTuple):
    """An :class:`~rolling_env.atlas.Atlas` as the kernels read it.

    :ivar kinds: (C,) int64 kind codes (:mod:`.atlas_charts`).
    :ivar starts: (C + 1,) int64: chart ``i``'s table is ``data[starts[i]:starts[i + 1]]``.
    :ivar data: the tables, concatenated (float64).
    :ivar margins: ``[enter_margin, leave_margin, tolerance]`` (metres).
    """

    kinds: IntArray
    starts: IntArray
    data: FloatArray
    margins: FloatArray


class AtlasState(NamedTuple):
    """The batched rolling state on an atlas (one row per contact).

    :ivar chart: (B,) int64 index of each contact's chart in ``atlas.charts``.
    :ivar a: (B,) first chart coordinate; :ivar b: (B,) second.
    :ivar quaternion: (B, 4) unit ``[w, x, y, z]`` of ``A`` (sphere body -> the chart's
        contact frame).
    """

    chart: IntArray
    a: FloatArray
    b: FloatArray
    quaternion: FloatArray

    @classmethod
    def from_poses(cls, poses: list[AtlasPose]) -> AtlasState:
        """The rows of reference :class:`~.atlas_rolling.AtlasPose` s."""
        return cls(
            np.array([p.chart for p in poses], dtype=np.int64),
            np.array([p.a for p in poses], dtype=np.float64),
            np.array([p.b for p in poses], dtype=np.float64),
            np.array([p.quaternion for p in poses], dtype=np.float64).reshape(-1, 4),
        )

    def pose(self, row: int) -> AtlasPose:
        """Row ``row`` as a reference :class:`~.atlas_rolling.AtlasPose`."""
        return AtlasPose(
            int(self.chart[row]), float(self.a[row]), float(self.b[row]),
            self.quaternion[row].copy(),
        )  # fmt: skip

    def copy(self) -> AtlasState:
        """A deep copy."""
        return AtlasState(self.chart.copy(), self.a.copy(), self.b.copy(), self.quaternion.copy())


class AtlasStep(NamedTuple):
    """The outcome of one batched step.

    :ivar state: the new :class:`AtlasState` (a failed row keeps its old state).
    :ivar status: (B,) int8 status codes (module docstring).
    :ivar switches: (B,) int64 chart switches made by each row in the step.
    """

    state: AtlasState
    status: NDArray[np.int8]
    switches: IntArray


def pack_atlas(atlas: Atlas) -> PackedAtlas:
    """The :class:`PackedAtlas` of ``atlas`` (every chart through
    :func:`~.atlas_charts.pack_chart`).

    :raises KinematicsError: not an Atlas, or a chart without a compiled kind.
    """
    if not isinstance(atlas, Atlas):
        raise KinematicsError(f"atlas must be a rolling_env.atlas.Atlas, got {type(atlas)!r}")
    packed = [pack_chart(chart) for chart in atlas.charts]
    sizes = [table.size for _, table in packed]
    return PackedAtlas(
        kinds=np.array([kind for kind, _ in packed], dtype=np.int64),
        starts=np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64),
        data=np.ascontiguousarray(np.concatenate([table for _, table in packed]), np.float64),
        margins=np.array([atlas.enter_margin, atlas.leave_margin, atlas.tolerance]),
    )


# ----------------------------------------------------------------------------- kernels
@_inline
def _rate(kind, table, y, w, s, world, rs):
    """``d/dt (a, b, q)`` at ``y`` in chart ``(kind, table)`` (AtlasRoller._rate): world
    inputs are taken to the contact frame at ``y`` first."""
    _, x_u, x_v, x_uu, x_uv, x_vv = chart_jet(kind, table, y[0], y[1])
    g = jet_geometry(x_u, x_v, x_uu, x_uv, x_vv)
    if world:
        x_g, y_g, z_g = g[8], g[9], g[10]
        w_x, w_y, w_z = _dot(x_g, w), _dot(y_g, w), _dot(z_g, w)
        v_x, v_y = _dot(x_g, s), _dot(y_g, s)
    else:
        w_x, w_y, w_z = w
        v_x, v_y = s[0], s[1]
    geometry = (g[0], g[1], g[2], g[3], g[4], g[5], g[6], g[7])
    return _pose_rates(geometry, y[2], y[3], y[4], y[5], w_x, w_y, w_z, v_x, v_y, rs)


@_inline
def _rk4(kind, table, y, w, s, world, rs, h):
    """One classical RK4 substep of ``y`` (6-tuple) as AtlasRoller._substep (``rk4``);
    returns ``(ok, y)``, ``ok`` False at a non-finite stage. The stages run in one loop
    (one inlined call site of the chart)."""
    g = 0.5 * h
    k1 = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    k2 = k1
    k3 = k1
    z = y
    for stage in range(4):
        k = _rate(kind, table, z, w, s, world, rs)
        if not all_finite(k):
            return False, y
        if stage == 0:
            k1 = k
        elif stage == 1:
            k2 = k
        elif stage == 2:
            k3 = k
        else:
            sixth = h / 6.0
            out = (
                y[0] + sixth * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k[0]),
                y[1] + sixth * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k[1]),
                y[2] + sixth * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k[2]),
                y[3] + sixth * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k[3]),
                y[4] + sixth * (k1[4] + 2.0 * k2[4] + 2.0 * k3[4] + k[4]),
                y[5] + sixth * (k1[5] + 2.0 * k2[5] + 2.0 * k3[5] + k[5]),
            )
            return all_finite(out), out
        f = h if stage == 2 else g
        z = (
            y[0] + f * k[0], y[1] + f * k[1], y[2] + f * k[2], y[3] + f * k[3],
            y[4] + f * k[4], y[5] + f * k[5],
        )  # fmt: skip
    return False, y


@kernel
def _locate(atlas, current, a, b, point):
    """Atlas.best over the charts but ``current``: ``(chart, a, b, margin)`` of the one
    where ``point`` has the largest margin (the first of equals; ``-inf`` where the chart's
    transition misses the point by more than the tolerance)."""
    return locate_within(atlas, current, a, b, point, atlas[3][2])


@kernel
def locate_within(atlas, current, a, b, point, tolerance):
    """:func:`_locate` with the tolerance (metres) by which a chart's inverse may miss the
    point given, not the atlas's: a point known to a looser precision (a float32 goal
    encoding, a few nanometres off the surface) is located the same way."""
    kinds, starts, data, _ = atlas
    best, best_a, best_b, best_margin = -1, math.nan, math.nan, -math.inf
    for c in range(kinds.shape[0]):
        if c == current:
            continue
        table = data[starts[c] : starts[c + 1]]
        ta, tb = chart_inverse(kinds[c], table, point)
        margin = -math.inf
        if math.isfinite(ta) and math.isfinite(tb):
            x = chart_jet(kinds[c], table, ta, tb)[0]
            d = (x[0] - point[0], x[1] - point[1], x[2] - point[2])
            if math.sqrt(_dot(d, d)) <= tolerance:
                margin = chart_margin(kinds[c], table, ta, tb)
        if best < 0 or margin > best_margin:
            best, best_a, best_b, best_margin = c, ta, tb, margin
    return best, best_a, best_b, best_margin


@kernel
def _switch(atlas, source, a, b, target, ta, tb, q):
    """switch_chart: the quaternion re-expressed in the target chart's frame, and phi."""
    kinds, starts, data, _ = atlas
    x_a = jet_frame(kinds[source], data[starts[source] : starts[source + 1]], a, b)
    x_b = jet_frame(kinds[target], data[starts[target] : starts[target + 1]], ta, tb)
    phi = math.atan2(_dot(x_b[0], x_a[1]), _dot(x_b[0], x_a[0]))
    c, s = math.cos(-0.5 * phi), math.sin(-0.5 * phi)
    w, x, y, z = q
    q0, q1, q2, q3 = c * w - s * z, c * x - s * y, c * y + s * x, c * z + s * w
    norm = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
    return (q0 / norm, q1 / norm, q2 / norm, q3 / norm), phi


@kernel
def jet_frame(kind, table, a, b):
    """The frame rows ``x_g, y_g, z_g`` of a chart at ``(a, b)`` (jet_geometry's)."""
    _, x_u, x_v, x_uu, x_uv, x_vv = chart_jet(kind, table, a, b)
    g = jet_geometry(x_u, x_v, x_uu, x_uv, x_vv)
    return g[8], g[9], g[10]


@_inline
def _check_row(atlas, state, omega, slip, r):
    """The row's status before stepping and its normalised quaternion."""
    chart, a, b, quat = state
    q = (quat[r, 0], quat[r, 1], quat[r, 2], quat[r, 3])
    iw = r if omega.shape[0] > 1 else 0
    iv = r if slip.shape[0] > 1 else 0
    ok = 0 <= chart[r] < atlas[0].shape[0] and math.isfinite(a[r]) and math.isfinite(b[r])
    for j in range(3):
        ok = ok and math.isfinite(omega[iw, j])
    for j in range(slip.shape[1]):
        ok = ok and math.isfinite(slip[iv, j])
    norm = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    ok = ok and abs(norm - 1.0) <= QUATERNION_TOLERANCE
    if not ok:
        return BAD_INPUT, q
    return OK, (q[0] / norm, q[1] / norm, q[2] / norm, q[3] / norm)


@kernel
def _advance(atlas, c, y, w, s, world, rs, h, enter, leave):
    """AtlasRoller._advance: one RK4 substep of ``h`` s in chart ``c``, then the chart
    check; ``(status, chart, y, switches made)`` (``y`` unchanged unless OK)."""
    kinds, starts, data, _ = atlas
    table = data[starts[c] : starts[c + 1]]
    ok, z = _rk4(kinds[c], table, y, w, s, world, rs, h)
    if not ok:
        return NON_FINITE, c, y, 0
    a, b = wrap_coordinates(kinds[c], table, z[0], z[1])
    norm = math.sqrt(z[2] * z[2] + z[3] * z[3] + z[4] * z[4] + z[5] * z[5])
    q = (z[2] / norm, z[3] / norm, z[4] / norm, z[5] / norm)
    stay, margin = stays(kinds[c], table, a, b, leave)
    if stay:
        return OK, c, (a, b, q[0], q[1], q[2], q[3]), 0
    if margin == -math.inf:
        return OUT_OF_RANGE, c, y, 0
    point = chart_jet(kinds[c], table, a, b)[0]
    target, ta, tb, best = _locate(atlas, c, a, b, point)
    if not best > enter:
        return OUTSIDE_ATLAS, c, y, 0
    q, _ = _switch(atlas, c, a, b, target, ta, tb, q)
    return OK, target, (ta, tb, q[0], q[1], q[2], q[3]), 1


@kernel
def atlas_rk4(atlas, state, omega, slip, world, rs, dt, substeps, out, status, switches):
    """One step of every row of ``state`` (module docstring) into ``out`` (may alias).

    :param atlas: a :class:`PackedAtlas`; ``state``, ``out``: :class:`AtlasState` of B rows.
    :param omega: (B|1, 3) rad/s; ``slip``: (B|1, 2) contact-frame or (B|1, 3) world m/s.
    :param world: inputs in world coordinates (else the current chart's contact frame).
    :param rs: sphere radius (m); ``dt``: step (s), ``substeps`` RK4 substeps of it.
    :param status: (B,) int8 out; ``switches``: (B,) int64 out.
    :return: the number of rows that failed.
    """
    margins = atlas[3]
    enter, leave = margins[0], margins[1]
    units = 1 << SUBSTEP_SPLITS
    chart_in, a_in, b_in, q_in = state
    chart_out, a_out, b_out, q_out = out
    h = dt / substeps
    n_failed = 0
    for r in range(chart_in.shape[0]):
        code, q = _check_row(atlas, state, omega, slip, r)
        c = chart_in[r]
        iw = r if omega.shape[0] > 1 else 0
        iv = r if slip.shape[0] > 1 else 0
        w = (omega[iw, 0], omega[iw, 1], omega[iw, 2])
        s = (slip[iv, 0], slip[iv, 1], slip[iv, 2] if slip.shape[1] > 2 else 0.0)
        y = (a_in[r], b_in[r], q[0], q[1], q[2], q[3])
        made = 0
        for _ in range(substeps):
            # as AtlasRoller._step: a substep that leaves every chart is retried as halves
            done, piece = 0, units
            while code == OK and done < units:
                sub, c_new, y_new, switched = _advance(
                    atlas, c, y, w, s, world, rs, h * (piece / units), enter, leave
                )
                if sub == OK:
                    c, y = c_new, y_new
                    done += piece
                    made += switched
                elif piece > 1:  # any failure: a stage may have left the chart's domain
                    piece //= 2
                else:
                    code = sub
        status[r] = code
        if code != OK:
            n_failed += 1
            chart_out[r], a_out[r], b_out[r] = chart_in[r], a_in[r], b_in[r]
            for j in range(4):
                q_out[r, j] = q_in[r, j]
            switches[r] = 0
            continue
        chart_out[r], a_out[r], b_out[r] = c, y[0], y[1]
        for j in range(4):
            q_out[r, j] = y[2 + j]
        switches[r] = made
    return n_failed


# ----------------------------------------------------------------------------- Python side
InputFrame = Literal["contact", "world"]


def _batch_input(value: ArrayLike | None, width: int, what: str, rows: int) -> FloatArray:
    if value is None:
        return np.zeros((1, width))
    x = np.asarray(value, dtype=np.float64)
    if x.ndim == 1:
        x = x[None]
    if x.ndim != 2 or x.shape[1] != width or x.shape[0] not in (1, rows):
        raise KinematicsError(
            f"{what} must have shape ({width},), (1, {width}) or ({rows}, {width}), got "
            f"{np.shape(value)}"
        )
    return np.ascontiguousarray(x)


def _validate_state(state: AtlasState) -> AtlasState:
    if not isinstance(state, AtlasState):
        raise KinematicsError(f"state must be an AtlasState, got {type(state).__name__}")
    chart = np.ascontiguousarray(state.chart, dtype=np.int64)
    a = np.ascontiguousarray(state.a, dtype=np.float64)
    b = np.ascontiguousarray(state.b, dtype=np.float64)
    q = np.ascontiguousarray(state.quaternion, dtype=np.float64)
    rows = chart.shape[0] if chart.ndim == 1 else -1
    if rows < 0 or a.shape != (rows,) or b.shape != (rows,) or q.shape != (rows, 4):
        raise KinematicsError(
            "state must hold chart (B,), a (B,), b (B,) and quaternion (B, 4), got shapes "
            f"{chart.shape}, {a.shape}, {b.shape}, {q.shape}"
        )
    return AtlasState(chart, a, b, q)


class CompiledAtlasRoller:
    """The batched compiled step on an atlas (the twin of ``AtlasRoller(method="rk4")``).

    :param atlas: the :class:`~rolling_env.atlas.Atlas` (packed once here).
    :param sphere_radius: ``R_s`` (metres, > 0).
    :param dt: step (s), made of ``substeps`` RK4 substeps (each must travel less than
        ``atlas.leave_margin``).
    :raises KinematicsError: a bad radius or step, or a chart without a compiled kind.
    """

    def __init__(self, atlas: Atlas, sphere_radius: float, dt: float, substeps: int = 1) -> None:
        self.packed = pack_atlas(atlas)
        self.atlas = atlas
        self.sphere_radius = validate_sphere_radius(sphere_radius)
        self.dt, self.substeps = validate_timestep(dt, substeps)

    def step(
        self,
        state: AtlasState,
        omega: ArrayLike,
        slip: ArrayLike | None = None,
        frame: InputFrame = "contact",
        out: AtlasState | None = None,
    ) -> AtlasStep:
        """One step of every row.

        :param state: the :class:`AtlasState` (B rows).
        :param omega: (3,), (1, 3) or (B, 3) rad/s in ``frame``.
        :param slip: None, or (2,)/(B, 2) contact-frame or (3,)/(B, 3) world m/s.
        :param frame: ``"contact"`` or ``"world"``.
        :param out: where to write the new state (may be ``state``); a new one by default.
        :return: the :class:`AtlasStep` (rows that failed keep their state; see status).
        :raises KinematicsError: a bad frame, state layout or input shape (per-row bad
            values are a status, not an exception).
        """
        if frame not in ("contact", "world"):
            raise KinematicsError(f"frame must be 'contact' or 'world', got {frame!r}")
        state = _validate_state(state)
        rows = state.chart.shape[0]
        w = _batch_input(omega, 3, "omega", rows)
        s = _batch_input(slip, 3 if frame == "world" else 2, "slip", rows)
        if out is None:
            out = AtlasState(
                np.empty(rows, np.int64), np.empty(rows), np.empty(rows), np.empty((rows, 4))
            )
        else:
            out = _validate_state(out)
        status = np.empty(rows, np.int8)
        switches = np.empty(rows, np.int64)
        atlas_rk4(
            self.packed, state, w, s, frame == "world", self.sphere_radius, self.dt,
            self.substeps, out, status, switches,
        )  # fmt: skip
        return AtlasStep(out, status, switches)


def raise_for_status(atlas: Atlas, result: AtlasStep, state: AtlasState) -> None:
    """Raise the reference's exception for the first failed row of ``result``.

    :param state: the state the step started from (for the message).
    :raises SingularityError: ``NON_FINITE``; :raises OutsideAtlasError: ``OUTSIDE_ATLAS``;
        :raises KinematicsError: ``BAD_INPUT``, ``OUT_OF_RANGE``.
    """
    failed = np.flatnonzero(result.status != OK)
    if failed.size == 0:
        return
    r = int(failed[0])
    code, chart = int(result.status[r]), int(state.chart[r])
    name = atlas.charts[chart].name if 0 <= chart < len(atlas.charts) else None
    kind = None
    if name is not None:
        kind = KIND_NAMES.get(pack_chart(atlas.charts[chart])[0])
    where = (
        f"row {r} (chart {name!r}, {kind}, (a, b) = ({state.a[r]}, {state.b[r]}); "
        f"{failed.size} row(s) failed)"
    )
    if code == NON_FINITE:
        raise SingularityError(f"the exact model is singular (det(I + R_s K) = 0) in {where}")
    if code == OUTSIDE_ATLAS:
        raise OutsideAtlasError(
            f"no chart holds the contact with a margin above enter_margin: {where}"
        )
    if code == OUT_OF_RANGE:
        raise KinematicsError(
            f"a substep left the domain of its chart in {where}: make dt smaller or the "
            "atlas's leave_margin larger"
        )
    raise KinematicsError(
        f"bad input in {where}: non-finite values, a chart index outside "
        f"[0, {len(atlas.charts)}) or a quaternion whose norm is not 1"
    )
