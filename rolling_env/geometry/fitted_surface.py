"""The fitted surface: Fourier radius sections along a curved skeleton (paper Eq. 3, 6)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rolling_env.errors import GeometryError
from rolling_env.geometry.curve import SkeletonCurve
from rolling_env.geometry.report import FitReport
from rolling_env.surfaces import FourierSurface

FloatArray = NDArray[np.float64]

FORMAT_VERSION = 1


class FittedSurface(FourierSurface):
    """A :class:`~rolling_env.surfaces.FourierSurface` bent along a skeleton curve.

    The radius ``R(u, v)`` (``radius``, ``radius_derivatives``, ``curvature``,
    ``fourier_coefficients``) is inherited unchanged: the kinematics see the paper's local
    chart ``f_g = [R cos u, R sin u, alpha v]``. :meth:`point` and :meth:`normal` place the
    sections on the real skeleton: ``p(u, v) = c(t) + R(u, v) (cos u N(t) + sin u B(t))``
    with ``t = alpha v`` and ``(T, N, B)`` the rotation-minimising frame.

    :param breaks, coefficients, alpha, v_range: as in :class:`FourierSurface`.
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
        """Write the surface to ``path`` (.npz, no pickle). Returns the path written."""
        path = Path(path)
        if path.suffix != ".npz":
            path = (
                path.with_suffix(path.suffix + ".npz") if path.suffix else path.with_suffix(".npz")
            )
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + f".{os.getpid()}.tmp.npz")
        np.savez(
            tmp,
            format_version=np.array(FORMAT_VERSION),
            breaks=self.breaks,
            coefficients=self.coefficients,
            alpha=np.array(self.alpha),
            v_range=np.array(self.v_range),
            report=np.array(self.report.to_json()),
            **self.curve.arrays(),
        )
        os.replace(tmp, path)  # atomic: a concurrent reader never sees a partial file
        return path

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> FittedSurface:
        """Read a surface written by :meth:`save`."""
        path = Path(path)
        if not path.is_file():
            from rolling_env.errors import PointCloudFileError

            raise PointCloudFileError(f"no fitted-surface file at {str(path)!r}")
        try:
            with np.load(path, allow_pickle=False) as data:
                version = int(data["format_version"])
                if version != FORMAT_VERSION:
                    raise GeometryError(
                        f"{str(path)!r} has fitted-surface format {version}, expected "
                        f"{FORMAT_VERSION}; refit the surface"
                    )
                curve = SkeletonCurve.from_arrays(
                    {k: data[k] for k in ("curve_t", "curve_positions", "curve_normals")}
                )
                return cls(
                    data["breaks"],
                    data["coefficients"],
                    float(data["alpha"]),
                    tuple(float(x) for x in data["v_range"]),
                    curve,
                    FitReport.from_json(str(data["report"])),
                )
        except (KeyError, ValueError, OSError) as exc:
            if isinstance(exc, GeometryError):
                raise
            raise GeometryError(f"{str(path)!r} is not a fitted-surface file: {exc}") from exc
