"""Compiled (numba) evaluation of Fourier radius surfaces, shared by every compiled model.

A surface with the :class:`~rolling_env.surfaces.HasCoefficientTables` capability is passed
to the kernels as ``breaks`` (K + 1,) and ``table`` (K, 4, 2n + 1) (one interval
contiguous), packed with ``[alpha, R_s, dt, v_min, v_max]`` into one float64 array
(:func:`pack_surface`) so the entry kernels' argument count (numba's per-call dispatch
cost) stays small. :class:`SurfaceData` extracts and caches that once per surface.

Also here, because every compiled model shares them: the status codes of the entry kernels,
their input checks, and the layout of the *contact terms* ``[R, R_u, R_uu, sin u_g,
cos u_g]`` that the tracked pose steppers carry from one step to the next (the envs'
observation reads them).

Every entry kernel returns ``(status, row)``: status ``OK``, ``BAD_INPUT`` (a non-finite
input in row ``row``), ``OUT_OF_RANGE`` (``v_g`` of an input row outside
``[v_min, v_max]``) or ``NON_FINITE`` (the result of row ``row`` is not finite: a
singularity was hit).
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Callable
from typing import Any, TypeVar

import numba
import numpy as np
from numpy.typing import NDArray

from rolling_env.errors import KinematicsError
from rolling_env.surfaces import HasCoefficientTables, HasVRange, SurfaceLike

FloatArray = NDArray[np.float64]

OK, BAD_INPUT, OUT_OF_RANGE, NON_FINITE = 0, 1, 2, 3
STEP_LIMIT = 4
"""Status of a row whose error-controlled step (:mod:`.exact_adaptive`) could not meet its
tolerance within its maximum number of substeps."""

# Columns of the contact terms carried by the tracked pose steppers.
TERM_R, TERM_R_U, TERM_R_UU, TERM_SIN_U, TERM_COS_U, TERM_MARGIN, TERM_K_MAX = range(7)
TERM_GEOMETRY = 7
N_TERMS = 15
"""Columns of the contact terms: ``R, R_u, R_uu`` (m), ``sin u_g, cos u_g``, and
``TERM_MARGIN``: ``R_s k_min``, the smallest principal curvature of the model's contact
geometry in sphere units (``1 + R_s k_min`` is the model's singularity margin). Only models
whose margin is not the paper's ``1 + R_s k_nu`` (which the observation derives from
``R, R_u, R_uu``) fill it and the columns after it: the exact model, whose terms also hold
``TERM_K_MAX = R_s k_max`` (the larger principal curvature; the observation's curvature
features) and, in the 8 columns from ``TERM_GEOMETRY``, its contact geometry ``m11, m12,
m22, k_xx, k_xy, k_yy, c_u, c_v`` (exact.ContactGeometry), which the next step's first RK4
stage reuses. The paper kernels leave those columns unspecified."""

F = TypeVar("F", bound=Callable[..., Any])


def kernel(function: F) -> F:
    """Compile ``function`` with numba (cached on disk: docs/environments.md, first run).

    ``error_model="numpy"``: a division by zero yields inf/NaN (caught by the status
    checks) instead of raising ZeroDivisionError inside the kernel; ``contract``: fused
    multiply-adds allowed (the kinematics has no bitwise contract with other code).
    """
    jitted = numba.njit(cache=True, nogil=True, error_model="numpy", fastmath={"contract"})
    return jitted(function)  # type: ignore[return-value]  # a Dispatcher, called as F


@kernel
def radius_terms(
    u: float,
    v: float,
    breaks: FloatArray,
    table: FloatArray,
) -> tuple[float, float, float]:
    """R, R_u, R_uu at one (u, v); the interval index is clamped like FourierSurface's."""
    return radius_terms_sincos(math.sin(u), math.cos(u), v, breaks, table)


@kernel
def section_interval(
    v: float,
    breaks: FloatArray,
) -> int:
    """The largest k with ``breaks[k] <= v``, clamped to [0, K - 1] (FourierSurface's rule)."""
    # Fitted surfaces have uniform breaks: guess from the first spacing, search if wrong.
    last = breaks.shape[0] - 2
    guess = (v - breaks[0]) / (breaks[1] - breaks[0])
    lo = 0 if guess < 0.0 else (last if guess >= last else int(guess))
    if not ((lo == 0 or breaks[lo] <= v) and (lo == last or v < breaks[lo + 1])):
        lo, hi = 0, last + 1
        while hi - lo > 1:
            mid = (lo + hi) >> 1
            if breaks[mid] <= v:
                lo = mid
            else:
                hi = mid
    return lo


@kernel
def radius_terms_sincos(
    sin_u: float,
    cos_u: float,
    v: float,
    breaks: FloatArray,
    table: FloatArray,
) -> tuple[float, float, float]:
    """:func:`radius_terms` for a caller that already has ``sin u`` and ``cos u``."""
    lo = section_interval(v, breaks)
    c = table[lo]
    x = v - breaks[lo]
    n = (c.shape[1] - 1) // 2
    r = ((c[0, 0] * x + c[1, 0]) * x + c[2, 0]) * x + c[3, 0]
    r_u = 0.0
    r_uu = 0.0
    # sin(iu), cos(iu) by the Chebyshev recurrence f_(i+1) = 2 cos(u) f_i - f_(i-1)
    two_c1 = 2.0 * cos_u
    s_prev, s = 0.0, sin_u
    co_prev, co = 1.0, 0.5 * two_c1
    for i in range(1, n + 1):
        a = ((c[0, i] * x + c[1, i]) * x + c[2, i]) * x + c[3, i]
        b = ((c[0, n + i] * x + c[1, n + i]) * x + c[2, n + i]) * x + c[3, n + i]
        term = a * s + b * co
        r += term
        r_u += i * (a * co - b * s)
        r_uu -= i * i * term
        s_prev, s = s, two_c1 * s - s_prev
        co_prev, co = co, two_c1 * co - co_prev
    return r, r_u, r_uu


@kernel
def unpack(
    surf: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``(breaks, table, params)`` views of a packed surface (see :func:`pack_surface`)."""
    k = int(surf[5])
    m = int(surf[6])
    breaks = surf[7 : 8 + k]
    table = surf[8 + k : 8 + k + 4 * k * m].reshape((k, 4, m))
    return breaks, table, surf[:5]


def pack_surface(
    breaks: np.ndarray, table: np.ndarray, alpha: float, sphere_radius: float, dt: float,
    v_range: tuple[float, float],
) -> np.ndarray:  # fmt: skip
    """One float64 array ``[alpha, R_s, dt, v_min, v_max, K, 2n + 1, breaks, table]``.

    Packing keeps the kernels' argument count (and numba's per-call dispatch cost) small.
    """
    k, _, m = table.shape
    head = [alpha, sphere_radius, dt, v_range[0], v_range[1], k, m]
    return np.concatenate([np.asarray(head, np.float64), breaks, table.ravel()])


@kernel
def contact_terms(
    poses: FloatArray,
    surf: FloatArray,
    out: FloatArray,
) -> None:
    """Contact terms of poses (B, 6) into out (B, 5): ``R, R_u, R_uu, sin u_g, cos u_g``."""
    breaks, table, _ = unpack(surf)
    for b in range(poses.shape[0]):
        sin_u, cos_u = math.sin(poses[b, 0]), math.cos(poses[b, 0])
        r, r_u, r_uu = radius_terms_sincos(sin_u, cos_u, poses[b, 1], breaks, table)
        out[b, TERM_R], out[b, TERM_R_U], out[b, TERM_R_UU] = r, r_u, r_uu
        out[b, TERM_SIN_U], out[b, TERM_COS_U] = sin_u, cos_u


@kernel
def check_inputs(
    states: FloatArray,
    omega: FloatArray,
    slip: FloatArray,
    b: int,
    params: FloatArray,
    check_range: bool,
) -> int:
    ok = True
    for j in range(states.shape[1]):
        ok = ok and math.isfinite(states[b, j])
    ib = b if omega.shape[0] > 1 else 0
    for j in range(3):
        ok = ok and math.isfinite(omega[ib, j])
    ib = b if slip.shape[0] > 1 else 0
    for j in range(2):
        ok = ok and math.isfinite(slip[ib, j])
    if not ok:
        return BAD_INPUT
    if check_range and not (params[3] <= states[b, 1] <= params[4]):
        return OUT_OF_RANGE
    return OK


@kernel
def all_finite(values: Any) -> bool:
    for value in values:  # noqa: SIM110 (numba cannot compile all() of a generator)
        if not math.isfinite(value):
            return False
    return True


@kernel
def check_one(
    x: FloatArray,
    omega: FloatArray,
    slip: FloatArray,
    params: FloatArray,
    check_range: bool,
) -> int:
    if not (all_finite(x) and all_finite(omega) and all_finite(slip)):
        return BAD_INPUT
    if check_range and not (params[3] <= x[1] <= params[4]):
        return OUT_OF_RANGE
    return OK


BACKENDS = ("auto", "compiled", "numpy")
"""``auto``: compiled where the surface has coefficient tables; ``compiled``: required (an
error otherwise); ``numpy``: the readable reference path."""


def surface_tables(surface: SurfaceLike) -> tuple[FloatArray, FloatArray] | None:
    """``(breaks, table)`` of a surface with the coefficient-table capability, else None.

    The capability is explicit (:class:`~rolling_env.surfaces.HasCoefficientTables`): a
    surface offers the tables the compiled kernels evaluate, or returns None.
    """
    if not isinstance(surface, HasCoefficientTables):
        return None
    tables = surface.coefficient_tables()
    if tables is None:
        return None
    breaks, table = tables
    return (
        np.ascontiguousarray(breaks, dtype=np.float64),
        np.ascontiguousarray(table, dtype=np.float64),
    )


def use_compiled(has_tables: bool, backend: str) -> bool:
    """Resolve ``backend`` (one of :data:`BACKENDS`) for a surface with or without tables."""
    if backend == "auto":
        return has_tables
    if backend == "compiled":
        if not has_tables:
            raise KinematicsError(
                "backend='compiled' needs a surface with coefficient tables (a FourierSurface: "
                "coefficient_tables() not None); use backend='auto' or 'numpy'"
            )
        return True
    if backend == "numpy":
        return False
    raise KinematicsError(f"backend must be one of {BACKENDS}, got {backend!r}")


class SurfaceData:
    """What the kernels need from a surface, extracted once per surface object.

    The coefficient tables are copied on first use: a surface whose arrays are modified in
    place afterwards is not seen by the compiled path (surfaces are treated as immutable).
    """

    __slots__ = ("__weakref__", "alpha", "breaks", "packed", "table", "v_range")

    def __init__(self, surface: SurfaceLike) -> None:
        from rolling_env.kinematics.validation import validate_surface

        self.alpha = validate_surface(surface)
        self.v_range: tuple[float, float] = (
            (float(surface.v_range[0]), float(surface.v_range[1]))
            if isinstance(surface, HasVRange)
            else (-math.inf, math.inf)
        )
        tables = surface_tables(surface)
        self.breaks: FloatArray | None = None if tables is None else tables[0]
        self.table: FloatArray | None = None if tables is None else tables[1]
        self.packed: dict[tuple[float, float], FloatArray] = {}

    @property
    def has_tables(self) -> bool:
        """Whether the compiled kernels can evaluate this surface."""
        return self.table is not None

    def kernel_params(self, sphere_radius: float, dt: float) -> FloatArray:
        """The packed surface of :func:`pack_surface` for ``(R_s, dt)``."""
        if self.breaks is None or self.table is None:
            raise KinematicsError("this surface has no coefficient tables (use backend='numpy')")
        key = (sphere_radius, dt)
        packed = self.packed.get(key)
        if packed is None:
            if len(self.packed) >= 32:  # many (R_s, dt) pairs: bound the memory
                self.packed.clear()
            packed = pack_surface(
                self.breaks, self.table, self.alpha, sphere_radius, dt, self.v_range
            )
            self.packed[key] = packed
        return packed


_SURFACE_CACHE: weakref.WeakKeyDictionary[Any, SurfaceData] = weakref.WeakKeyDictionary()


def surface_data(surface: SurfaceLike) -> SurfaceData:
    """The cached :class:`SurfaceData` of ``surface`` (built on first use)."""
    try:
        return _SURFACE_CACHE[surface]
    except KeyError:
        data = SurfaceData(surface)
        _SURFACE_CACHE[surface] = data
        return data
    except TypeError:  # not weak-referenceable or unhashable: no caching
        return SurfaceData(surface)
