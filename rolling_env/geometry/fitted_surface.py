"""The fitted surface: Fourier radius sections along a curved skeleton (paper Eq. 3, 6)."""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import os
import tempfile
import types
import typing
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rolling_env.errors import GeometryError, PointCloudFileError, SurfaceFileError
from rolling_env.geometry.cleaning import MAX_EXTENT, MIN_EXTENT
from rolling_env.geometry.curve import SkeletonCurve
from rolling_env.geometry.report import FitReport
from rolling_env.surfaces import FourierSurface, radius_extremes

FloatArray = NDArray[np.float64]

FORMAT_VERSION = 1
ATTACHED_PREFIX = "attached__"
"""Key prefix of attached arrays in a saved surface (``attached__<name>__<key>``); files
without them (older writers) load unchanged, and older readers ignore them."""

DIGEST_MEMBER = f"{ATTACHED_PREFIX}integrity__sha256"
"""Member holding the SHA-256 of every other member (names, dtypes, shapes, bytes), written
by :meth:`FittedSurface.save` and checked by :meth:`FittedSurface.load`. It is an attached
array, so files without it (older writers) still load, and older readers ignore it."""


def content_digest(arrays: dict[str, typing.Any]) -> str:
    """SHA-256 of a saved surface's members (all but :data:`DIGEST_MEMBER`), in name order.

    :param arrays: member name -> array (as written by :meth:`FittedSurface.save`).
    """
    digest = hashlib.sha256()
    for name in sorted(arrays):
        if name == DIGEST_MEMBER:
            continue
        array = np.ascontiguousarray(np.asarray(arrays[name]))
        digest.update(f"{name}:{array.dtype.str}:{array.shape};".encode())
        digest.update(array.tobytes())
    return digest.hexdigest()


# The process umask, read once at import (os.umask can only be read by setting it), so that
# saved files get the usual permissions rather than mkstemp's owner-only 0600.
_UMASK = os.umask(0o022)
os.umask(_UMASK)


class FittedSurface(FourierSurface):
    """A :class:`~rolling_env.surfaces.FourierSurface` bent along a skeleton curve.

    The radius ``R(u, v)`` (``radius``, ``radius_derivatives``, ``curvature``,
    ``fourier_coefficients``) is inherited unchanged: the kinematics see the paper's local
    chart ``f_g = [R cos u, R sin u, alpha v]``. :meth:`point` and :meth:`normal` place the
    sections on the real skeleton: ``p(u, v) = c(t) + R(u, v) (cos u N(t) + sin u B(t))``
    with ``t = alpha v`` and ``(T, N, B)`` the rotation-minimising frame.

    Parameters ``breaks``, ``coefficients``, ``alpha``, ``v_range``: as in
    :class:`FourierSurface`.
    :param curve: the arc-length skeleton curve, of length ``alpha * pi``.
    :param report: the :class:`FitReport` of the fit.
    """

    def __init__(
        self,
        breaks: ArrayLike,
        coefficients: ArrayLike,
        alpha: float,
        v_range: tuple[float, float],
        curve: SkeletonCurve,
        report: FitReport | None = None,
    ) -> None:
        super().__init__(breaks, coefficients, alpha, v_range)
        self.curve = curve
        self.report = report if report is not None else FitReport()
        self.path: Path | None = None
        """The file this surface was last saved to or loaded from (None: never)."""
        self._attached: dict[str, dict[str, np.ndarray]] = {}
        self.content_verified = False
        """True if this surface was loaded from a file whose content digest matched."""

    # ------------------------------------------------------------------ attached tables
    def attach_arrays(self, name: str, arrays: dict[str, np.ndarray]) -> None:
        """Attach named arrays (e.g. a precomputed distance table) saved with the surface.

        :param name: a short identifier (letters, digits, ``_``; no ``__``).
        :param arrays: plain numeric or string arrays (no objects: the file is pickle-free).
        """
        if not name.replace("_", "").isalnum() or "__" in name:
            raise GeometryError(f"attached-array name must be alphanumeric, got {name!r}")
        self._attached[name] = {key: np.asarray(value) for key, value in arrays.items()}

    def attached_arrays(self, name: str) -> dict[str, np.ndarray] | None:
        """The arrays attached under ``name`` (by :meth:`attach_arrays` or a loaded file)."""
        return self._attached.get(name)

    @property
    def skeleton_length(self) -> float:
        """Arc length ``L_s`` of the skeleton curve (metres); ``alpha = L_s / pi``."""
        return self.alpha * np.pi

    def axis_point(self, v: ArrayLike) -> FloatArray:
        """Skeleton curve point ``c(alpha v)`` (metres), shape (..., 3)."""
        return self.curve.position(self.alpha * np.asarray(v, dtype=np.float64))

    def frame(self, v: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Rotation-minimising frame ``(T, N, B)`` at ``v``, each (..., 3)."""
        return self.curve.frame(self.alpha * np.asarray(v, dtype=np.float64))

    def point(self, u: ArrayLike, v: ArrayLike) -> FloatArray:
        """3-D surface point (metres) of shape (..., 3) on the skeleton-guided surface."""
        u, v = np.broadcast_arrays(np.asarray(u, np.float64), np.asarray(v, np.float64))
        t = self.alpha * v
        _, normal, binormal = self.curve.frame(t)
        r = self.radius(u, v)[..., None]
        direction = np.cos(u)[..., None] * normal + np.sin(u)[..., None] * binormal
        return self.curve.position(t) + r * direction

    def normal(self, u: ArrayLike, v: ArrayLike) -> FloatArray:
        """Outward unit normal ``p_u x p_v / |p_u x p_v|`` of :meth:`point`, shape (..., 3).

        Uses the frame's derivatives ``N' = -(k . N) T`` and ``B' = -(k . B) T`` (``k`` the
        curvature vector), exact for a rotation-minimising frame.
        """
        u, v = np.broadcast_arrays(np.asarray(u, np.float64), np.asarray(v, np.float64))
        t = self.alpha * v
        tangent, normal, binormal = self.curve.frame(t)
        kappa = self.curve.curvature_vector(t)
        r, r_u, _ = self.radius_derivatives(u, v)
        r_v = self.radius(u, v, dv=1)
        cos_u, sin_u = np.cos(u)[..., None], np.sin(u)[..., None]
        e = cos_u * normal + sin_u * binormal
        e_u = -sin_u * normal + cos_u * binormal
        p_u = r_u[..., None] * e + r[..., None] * e_u
        stretch = 1.0 - r * np.sum(kappa * e, axis=-1)
        p_v = self.alpha * stretch[..., None] * tangent + r_v[..., None] * e
        n = np.cross(p_u, p_v)
        return n / np.linalg.norm(n, axis=-1, keepdims=True)

    def skeleton_jet(self, v: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``C``, ``N``, ``B`` and their first two v-derivatives, each (..., 3, 3).

        The exact derivatives of the curve and frame that :meth:`point` uses
        (:meth:`SkeletonCurve.frame_derivatives`), converted from t to ``v = t / alpha``.
        :meth:`embedding_derivatives` (inherited) assembles ``X`` and its derivatives.
        """
        v = np.asarray(v, dtype=np.float64)
        scale = (self.alpha ** np.arange(3.0))[:, None]  # d^k/dv^k = alpha^k d^k/dt^k
        return tuple(jet * scale for jet in self.curve.frame_derivatives(self.alpha * v))  # type: ignore[return-value]

    def skeleton_tables(self) -> tuple[FloatArray, FloatArray]:
        """The curve's position and normal splines in v (see FourierSurface.skeleton_tables)."""
        breaks, coefficients = self.curve.spline_tables()
        powers = self.alpha ** np.arange(3.0, -1.0, -1.0)  # (t - t_i)^p = alpha^p (v - v_i)^p
        table = np.transpose(coefficients * powers[:, None, None], (1, 0, 2))
        return breaks / self.alpha, np.ascontiguousarray(table)

    def sample(self, n_u: int = 64, n_v: int = 64) -> FloatArray:
        """Surface points on an (n_v, n_u) grid over ``v_range`` and u in [-pi, pi)."""
        u = np.linspace(-np.pi, np.pi, n_u, endpoint=False)
        v = np.linspace(*self.v_range, n_v)
        return self.point(u[None, :], v[:, None])

    # ------------------------------------------------------------------ persistence
    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the surface to ``path`` (.npz, no pickle) atomically. Returns the path written.

        The data go to a temporary file in the same directory, which replaces ``path`` only
        once complete (``os.replace``): a reader never sees a partial file, and on any
        failure (a full disk, an interrupt) the temporary file is removed and an existing
        ``path`` is left as it was.

        :raises OSError: the directory cannot be created or written.
        """
        path = Path(path)
        if path.suffix != ".npz":
            path = (
                path.with_suffix(path.suffix + ".npz") if path.suffix else path.with_suffix(".npz")
            )
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays: dict[str, typing.Any] = {
            "format_version": np.array(FORMAT_VERSION),
            "breaks": self.breaks,
            "coefficients": self.coefficients,
            "alpha": np.array(self.alpha),
            "v_range": np.array(self.v_range),
            "report": np.array(self.report.to_json()),
            **self.curve.arrays(),
            **{
                f"{ATTACHED_PREFIX}{name}__{key}": value
                for name, attached in self._attached.items()
                for key, value in attached.items()
            },
        }
        arrays[DIGEST_MEMBER] = np.array(content_digest(arrays))
        # Hidden and not *.npz, so a half-written file never looks like an entry.
        descriptor, tmp_name = tempfile.mkstemp(
            prefix=f".{path.name}.", suffix=".tmp", dir=path.parent
        )
        try:
            with os.fdopen(descriptor, "wb") as handle:
                np.savez(handle, **arrays)
                handle.flush()
                os.fsync(handle.fileno())
            os.chmod(tmp_name, 0o666 & ~_UMASK)
            os.replace(tmp_name, path)  # atomic: a concurrent reader never sees a partial file
        except BaseException:
            with contextlib.suppress(OSError):
                os.unlink(tmp_name)
            raise
        self.path = path
        return path

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> FittedSurface:
        """Read a surface written by :meth:`save`, checking that it is whole and sane.

        A file written with a content digest (:data:`DIGEST_MEMBER`) must match it
        (``content_verified`` is then True); older files without one load unverified.

        :raises PointCloudFileError: no file at ``path``.
        :raises SurfaceFileError: the file is unreadable (truncated, corrupt, not an .npz),
            has other members or another format version, a report that does not match
            :class:`FitReport`'s fields and types, or a surface that is not physical
            (non-positive or sign-changing radius, non-finite values, sizes outside
            1 mm - 100 m, a radius larger than the object's length, or lengths that disagree
            between the surface, its curve and its report).
        """
        path = Path(path)
        if not path.is_file():
            raise PointCloudFileError(f"no fitted-surface file at {str(path)!r}")
        data = _read_members(path)
        try:
            report = _checked_report(str(data["report"]))
            curve = SkeletonCurve.from_arrays(_checked_curve(data))
            surface = cls(
                data["breaks"],
                data["coefficients"],
                float(data["alpha"]),
                (float(data["v_range"][0]), float(data["v_range"][1])),
                curve,
                report,
            )
            _check_consistent(surface)
        except GeometryError as exc:
            raise SurfaceFileError(f"{str(path)!r} is not a usable fitted surface: {exc}") from exc
        recorded = data.get(DIGEST_MEMBER)
        if recorded is not None:
            if recorded.shape != () or str(recorded) != content_digest(data):
                raise SurfaceFileError(
                    f"{str(path)!r} is not a usable fitted surface: its content does not match "
                    "the SHA-256 recorded when it was written (the file was changed afterwards)"
                )
            surface.content_verified = True
        for key, value in data.items():
            if key == DIGEST_MEMBER:
                continue
            if key.startswith(ATTACHED_PREFIX):
                name, _, item = key[len(ATTACHED_PREFIX) :].partition("__")
                surface._attached.setdefault(name, {})[item] = value
        surface.path = path
        return surface


SAVED_MEMBERS = frozenset(
    {"format_version", "breaks", "coefficients", "alpha", "v_range", "report"}
    | {"curve_t", "curve_positions", "curve_normals"}
)
"""The arrays of a fitted-surface .npz (see :meth:`FittedSurface.save`)."""

_MEMBER_NDIM = {"alpha": 0, "report": 0, "breaks": 1, "v_range": 1, "coefficients": 3}
_MEMBER_NDIM |= {"curve_t": 1, "curve_positions": 2, "curve_normals": 2}


def _read_members(path: Path) -> dict[str, np.ndarray]:
    """All arrays of the .npz at ``path``, with their names, kinds and ranks checked.

    :raises SurfaceFileError: naming the file and the cause.
    """
    try:
        with np.load(path, allow_pickle=False) as archive:
            names = {name for name in archive.files if not name.startswith(ATTACHED_PREFIX)}
            if names != SAVED_MEMBERS:
                problems = []
                if SAVED_MEMBERS - names:
                    problems.append(f"missing {', '.join(sorted(SAVED_MEMBERS - names))}")
                if names - SAVED_MEMBERS:
                    problems.append(f"unexpected {', '.join(sorted(names - SAVED_MEMBERS))}")
                raise SurfaceFileError(
                    f"{str(path)!r} is not a fitted-surface file: {'; '.join(problems)}"
                )
            data = {name: archive[name] for name in sorted(archive.files)}
    except SurfaceFileError:
        raise
    except Exception as exc:  # any failure to parse an untrusted file
        # (BadZipFile, EOFError, zlib.error, ValueError, OSError, ...) means "unreadable".
        raise SurfaceFileError(
            f"{str(path)!r} is not a readable fitted-surface file ({type(exc).__name__}: {exc})"
        ) from exc
    version = data["format_version"]
    if version.shape != () or not np.issubdtype(version.dtype, np.integer):
        raise SurfaceFileError(f"{str(path)!r} has no integer format_version")
    if int(version) != FORMAT_VERSION:
        raise SurfaceFileError(
            f"{str(path)!r} has fitted-surface format {int(version)}, expected "
            f"{FORMAT_VERSION}; refit the surface"
        )
    for name, ndim in _MEMBER_NDIM.items():
        array = data[name]
        kind = np.str_ if name == "report" else np.floating
        if array.ndim != ndim or not np.issubdtype(array.dtype, kind):
            raise SurfaceFileError(
                f"{str(path)!r}: member {name!r} has shape {array.shape} and dtype "
                f"{array.dtype}, expected {ndim} dimension(s) of "
                f"{'text' if name == 'report' else 'floats'}"
            )
    if data["v_range"].shape != (2,):
        raise SurfaceFileError(f"{str(path)!r}: v_range has shape {data['v_range'].shape}")
    return data


def _checked_curve(data: dict[str, np.ndarray]) -> dict[str, FloatArray]:
    """The skeleton-curve arrays, checked to build a valid :class:`SkeletonCurve`."""
    t, positions, normals = data["curve_t"], data["curve_positions"], data["curve_normals"]
    m = t.shape[0]
    if m < 2 or positions.shape != (m, 3) or normals.shape != (m, 3):
        raise GeometryError(
            f"skeleton-curve arrays of shapes {t.shape}, {positions.shape}, {normals.shape}; "
            "expected (M,), (M, 3), (M, 3) with M >= 2"
        )
    for name, values in (("t", t), ("positions", positions), ("normals", normals)):
        if not np.all(np.isfinite(values)):
            raise GeometryError(f"the skeleton curve's {name} are not finite")
    if t[0] != 0.0 or np.any(np.diff(t) <= 0.0):
        raise GeometryError("the skeleton curve's arc lengths do not increase from 0")
    norm_error = float(np.max(np.abs(np.linalg.norm(normals, axis=1) - 1.0)))
    if norm_error > 1e-6:
        raise GeometryError(f"the skeleton curve's normals are not unit (off by {norm_error:.3g})")
    return {"curve_t": t, "curve_positions": positions, "curve_normals": normals}


def _check_consistent(surface: FittedSurface) -> None:
    """Physical sanity of a loaded surface (its radius sign is checked by construction).

    The skeleton length (``alpha * pi``) must match the curve's and the report's, the valid
    range must match the report's, lengths must lie in the accepted object sizes, and no
    section may be wider than the object is long (the skeleton spans the object's extent).
    """
    length = surface.skeleton_length
    report = surface.report
    for what, value in (("curve", surface.curve.length), ("report", report.skeleton_length)):
        if not np.isclose(value, length, rtol=1e-9, atol=0.0):
            raise GeometryError(
                f"skeleton length {length:.9g} m (alpha * pi) but the {what} says {value:.9g} m"
            )
    if not np.allclose(report.v_range, surface.v_range, rtol=0.0, atol=1e-12):
        raise GeometryError(
            f"v_range ({surface.v_range[0]:.6g}, {surface.v_range[1]:.6g}) but the report says "
            f"({report.v_range[0]:.6g}, {report.v_range[1]:.6g})"
        )
    if not MIN_EXTENT <= length <= MAX_EXTENT:
        raise GeometryError(
            f"skeleton length {length:.6g} m is outside the accepted object sizes "
            f"[{MIN_EXTENT:g} m, {MAX_EXTENT:g} m]"
        )
    _, r_max, _, _ = radius_extremes(surface)
    if r_max > length:
        raise GeometryError(
            f"largest section radius {r_max:.6g} m exceeds the skeleton length {length:.6g} m"
        )


def _checked_report(text: str) -> FitReport:
    """The :class:`FitReport` in ``text``, built by its own constructor and type-checked.

    Every field is checked against the dataclass's annotation (so fields added to
    :class:`FitReport` are covered without change here); JSON ``null`` stands for NaN in a
    float. Per-slice lists (``slice_*``) must all have the same length.
    """
    try:
        report = FitReport.from_json(text)
    except Exception as exc:  # bad JSON, unknown or missing keys, wrong shapes
        raise GeometryError(f"the fit report does not parse ({type(exc).__name__}: {exc})") from exc
    hints = typing.get_type_hints(FitReport)
    for item in dataclasses.fields(FitReport):
        value = getattr(report, item.name)
        if not _matches(value, hints[item.name]):
            raise GeometryError(
                f"the fit report's {item.name!r} is {value!r:.80}, which is not of type "
                f"{hints[item.name]}"
            )
    per_slice = {
        item.name: len(getattr(report, item.name))
        for item in dataclasses.fields(FitReport)
        if item.name.startswith("slice_")
    }
    if len(set(per_slice.values())) > 1:
        raise GeometryError(f"the fit report's per-slice lists differ in length: {per_slice}")
    return report


def _matches(value: object, hint: object) -> bool:
    """Whether a JSON-decoded ``value`` fits the type annotation ``hint``."""
    if hint is typing.Any:
        return True
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        return any(_matches(value, arg) for arg in args)
    if origin is list:
        return isinstance(value, list) and all(_matches(v, args[0]) for v in value)
    if origin is tuple:
        if not isinstance(value, tuple | list):
            return False
        if len(args) == 2 and args[1] is Ellipsis:
            return all(_matches(v, args[0]) for v in value)
        return len(value) == len(args) and all(map(_matches, value, args))
    if origin is dict:
        return isinstance(value, dict) and all(
            isinstance(k, str) and _matches(v, args[1]) for k, v in value.items()
        )
    if hint is float:  # JSON null is NaN (see FitReport.to_json); JSON may drop ".0"
        return value is None or (isinstance(value, int | float) and not isinstance(value, bool))
    if hint is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if isinstance(hint, type):
        return isinstance(value, hint)
    return True  # an annotation this check does not know: left to the constructor
