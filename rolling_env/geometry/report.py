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
