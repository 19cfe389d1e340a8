"""The fit report: what the pipeline did, per slice and per stage."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from typing import Any


@dataclass
class FitReport:
    """Diagnostics of one fit (lengths in metres, times in seconds).

    :param source: what was fitted (object name, file path or ``"array"``).
    :param n_input: points given; ``n_removed`` how many clean-up removed, by reason.
    :param skeleton_method: ``"laplacian-contraction"`` or ``"principal-axis-fallback"``.
    :param contraction_iterations: Laplacian contraction iterations run.
    :param branches: lengths of significant side branches of the skeleton graph (ignored).
    :param notes: remarks (fallbacks, ignored branches, partial sections).
    :param skeleton_length: ``L_s``, arc length of the skeleton curve.
    :param v_range: valid skeleton-parameter interval (closed sections).
    :param slice_v: per-slice v; ``slice_n`` harmonics; ``slice_rel_rmse`` relative RMSE;
        ``slice_coverage`` angular coverage; ``slice_points`` points; ``slice_valid``.
    :param noise: estimated sensor-noise standard deviation of the cloud (metres).
    :param timings: seconds per stage.
    :param options: the fit options used.
    :param residual_mean: mean |residual| of the input points in ``v_range`` against the
        surface (metres, sensor noise included); ``residual_p95`` and ``residual_max`` its
        95th percentile and maximum.
    :param error_mean: mean of the residual averaged over 32 neighbours (an estimate of the
        surface's own error, noise averaged out), metres; ``error_p95`` and ``error_max`` its
        95th percentile and maximum.
    :param lateral_coverage: fitted fraction of the side (non-cap) surface area;
        ``lateral_outside`` the fractions beyond ``v_range`` at the start and the end.
    :param cap_fraction: fraction of the area in end caps (left out of the fit).
    :param surface_support: fraction of the fitted surface with input points near it.
    :param slice_error_p95: per-slice p95 of the averaged residual (metres, null: none);
        ``worst_slices`` the worst slice indices; ``bridged_slices`` invalid slices inside
        the object that the fit bridges.
    :param quality_passed: False if the fit is below the quality thresholds (returned only
        with ``strict=False``).
    :param units: how :func:`~rolling_env.geometry.io.load_points` read the units, if known.
    """

    source: str = "array"
    n_input: int = 0
    n_removed: dict[str, int] = field(default_factory=dict)
    n_used: int = 0
    noise: float = 0.0
    skeleton_method: str = ""
    contraction_iterations: int = 0
    branches: list[float] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    skeleton_length: float = 0.0
    v_range: tuple[float, float] = (0.0, 0.0)
    slice_v: list[float] = field(default_factory=list)
    slice_n: list[int] = field(default_factory=list)
    slice_rel_rmse: list[float] = field(default_factory=list)
    slice_coverage: list[float] = field(default_factory=list)
    slice_points: list[int] = field(default_factory=list)
    slice_valid: list[bool] = field(default_factory=list)
    timings: dict[str, float] = field(default_factory=dict)
    options: dict[str, Any] = field(default_factory=dict)
    residual_mean: float = float("nan")
    residual_p95: float = float("nan")
    residual_max: float = float("nan")
    error_mean: float = float("nan")
    error_p95: float = float("nan")
    error_max: float = float("nan")
    lateral_coverage: float = float("nan")
    lateral_outside: list[float] = field(default_factory=list)
    cap_fraction: float = float("nan")
    slice_error_p95: list[float] = field(default_factory=list)
    worst_slices: list[int] = field(default_factory=list)
    bridged_slices: list[int] = field(default_factory=list)
    surface_support: float = float("nan")
    quality_passed: bool = True
    units: str = ""

    def record_quality(self, quality: Any) -> None:
        """Copy the measurements of a :class:`~rolling_env.geometry.quality.Quality`."""
        for name in ("residual_mean", "residual_p95", "residual_max", "error_mean"):
            setattr(self, name, float(getattr(quality, name)))
        self.error_p95, self.error_max = float(quality.error_p95), float(quality.error_max)
        self.lateral_coverage = float(quality.coverage)
        self.lateral_outside = [float(x) for x in quality.lateral_outside]
        self.cap_fraction = float(quality.cap_fraction)
        self.slice_error_p95 = [float(x) for x in quality.slice_error_p95]
        self.worst_slices = [int(i) for i in quality.worst]
        self.surface_support = float(quality.surface_support)

    def to_json(self) -> str:
        """JSON text (NaN-free: unfitted slices carry ``null``)."""

        def clean(value: Any) -> Any:
            if isinstance(value, float) and value != value:
                return None
            if isinstance(value, list | tuple):
                return [clean(v) for v in value]
            if isinstance(value, dict):
                return {k: clean(v) for k, v in value.items()}
            return value

        return json.dumps(clean(asdict(self)), allow_nan=False)

    @classmethod
    def from_json(cls, text: str) -> FitReport:
        """Inverse of :meth:`to_json`."""
        data = json.loads(text)
        data["v_range"] = tuple(data.get("v_range", (0.0, 0.0)))
        data["slice_rel_rmse"] = [float("nan") if x is None else x for x in data["slice_rel_rmse"]]
        for key in ("slice_error_p95",):
            data[key] = [float("nan") if x is None else x for x in data.get(key, [])]
        for key in (
            "residual_mean",
            "residual_p95",
            "residual_max",
            "error_mean",
            "error_p95",
            "error_max",
            "lateral_coverage",
            "cap_fraction",
            "surface_support",
        ):
            if data.get(key, 0.0) is None:
                data[key] = float("nan")
        return cls(**data)

    def __str__(self) -> str:
        valid = [i for i, ok in enumerate(self.slice_valid) if ok]
        lines = [
            f"fit report for {self.source}",
            f"  points: {self.n_input} given, {self.n_used} used "
            f"(removed: {', '.join(f'{k} {v}' for k, v in self.n_removed.items()) or 'none'}); "
            f"estimated noise {self.noise * 1e3:.2f} mm",
            f"  skeleton: {self.skeleton_method} ({self.contraction_iterations} contraction "
            f"iterations), length {self.skeleton_length * 1e3:.1f} mm",
            f"  valid v range: [{self.v_range[0]:.3f}, {self.v_range[1]:.3f}] rad "
            f"({len(valid)} of {len(self.slice_v)} slices valid)",
        ]
        if self.residual_mean == self.residual_mean:
            lines.append(
                f"  quality: residual mean {self.residual_mean * 1e3:.3f} / p95 "
                f"{self.residual_p95 * 1e3:.3f} / max {self.residual_max * 1e3:.3f} mm; "
                f"noise-averaged error p95 {self.error_p95 * 1e3:.3f} mm; lateral coverage "
                f"{self.lateral_coverage:.1%}; surface supported by points "
                f"{self.surface_support:.0%}; caps {self.cap_fraction:.0%} of the area"
                + ("" if self.quality_passed else "  ** BELOW THRESHOLDS **")
            )
            if self.worst_slices:
                lines.append(
                    "  worst slices: "
                    + ", ".join(
                        f"v = {self.slice_v[i]:.3f} (p95 {self.slice_error_p95[i] * 1e3:.2f} mm)"
                        for i in self.worst_slices
                    )
                )
        if self.units:
            lines.append(f"  units: {self.units}")
        if self.branches:
            lines.append(
                "  side branches (ignored): "
                + ", ".join(f"{b * 1e3:.1f} mm" for b in self.branches)
            )
        lines += [f"  note: {note}" for note in self.notes]
        lines.append("  slice      v    n  rel.RMSE  coverage  points  valid")
        for i, v in enumerate(self.slice_v):
            rmse = self.slice_rel_rmse[i]
            rmse_text = "      -" if rmse != rmse else f"{rmse:8.4f}"
            lines.append(
                f"  {i:5d} {v:6.3f} {self.slice_n[i]:4d} {rmse_text}  {self.slice_coverage[i]:8.2f}"
                f"  {self.slice_points[i]:6d}  {'yes' if self.slice_valid[i] else 'no'}"
            )
        if self.timings:
            lines.append(
                "  timings: " + ", ".join(f"{k} {v:.2f} s" for k, v in self.timings.items())
            )
        return "\n".join(lines)


@dataclass
class ChartAccuracy:
    """Distances (metres) from one chart's trusted region to the true surface.

    :param name: the chart's name; ``area`` its trusted area (square metres).
    :param mean: area-weighted mean distance; ``p95`` its 95th percentile; ``max``.
    :param covers: fraction of the true surface's area within the tolerance of this chart.
    """

    name: str
    area: float
    mean: float
    p95: float
    max: float
    covers: float = float("nan")


@dataclass
class AtlasReport:
    """Accuracy of a whole-object fit (tube and caps) against ground truth.

    :param source: what was fitted.
    :param charts: one :class:`ChartAccuracy` per chart (tube first).
    :param tolerance: the coverage distance (metres).
    :param coverage: fraction of the true surface's area within ``tolerance`` of some chart.
    :param mean: area-weighted mean distance of all charts to the truth (metres); ``p95``.
    :param uncovered_p95: p95 of the true surface's distance to the nearest chart (metres).
    :param caps: per end, the cap gate's figures (noise, residual RMS, error p95, support).
    :param refused: per end, why a cap was left out.
    :param timings: seconds per stage of the fit.
    """

    source: str = ""
    charts: list[ChartAccuracy] = field(default_factory=list)
    tolerance: float = 1e-3
    coverage: float = float("nan")
    mean: float = float("nan")
    p95: float = float("nan")
    uncovered_p95: float = float("nan")
    caps: dict[str, dict[str, float]] = field(default_factory=dict)
    refused: dict[str, str] = field(default_factory=dict)
    timings: dict[str, float] = field(default_factory=dict)

    def to_json(self) -> str:
        """JSON text of the report."""
        return json.dumps(asdict(self), allow_nan=False)

    def __str__(self) -> str:
        lines = [
            f"atlas report for {self.source or 'a fit'}",
            f"  coverage: {self.coverage:.1%} of the surface within "
            f"{self.tolerance * 1e3:.1f} mm of a chart (p95 distance to the nearest chart "
            f"{self.uncovered_p95 * 1e3:.2f} mm)",
            f"  all charts: mean {self.mean * 1e3:.3f} mm, p95 {self.p95 * 1e3:.3f} mm",
            "  chart       area cm^2   mean mm   p95 mm   max mm   covers",
        ]
        for row in self.charts:
            lines.append(
                f"  {row.name:10s} {row.area * 1e4:9.1f} {row.mean * 1e3:9.3f} "
                f"{row.p95 * 1e3:8.3f} {row.max * 1e3:8.3f} {row.covers:8.1%}"
            )
        for end, figures in self.caps.items():
            lines.append(
                f"  cap {end}: noise {figures.get('noise', 0) * 1e3:.2f} mm, residual RMS "
                f"{figures.get('residual_rms', 0) * 1e3:.2f} mm, error p95 "
                f"{figures.get('error_p95', 0) * 1e3:.2f} mm, support "
                f"{figures.get('support', 0):.0%}, cone {figures.get('max_angle_deg', 0):.1f} deg"
            )
        lines += [f"  refused {end}: {why}" for end, why in self.refused.items()]
        if self.timings:
            lines.append(
                "  timings: " + ", ".join(f"{k} {v:.2f} s" for k, v in self.timings.items())
            )
        return "\n".join(lines)
