"""How exact the v2 envs' default stepping is: the compiled atlas roller at the env's
defaults against the independent 3-D reference after 5 s (issue 23's target: < 0.1 mm on
the carrot, banana, egg and the YCB banana scan, near the tips and with slip).

The v2 envs (``RollingContact-{Carrot,Banana,Egg}-v2``) step each row with
:class:`~rolling_env.kinematics.atlas_kernels.CompiledAtlasRoller` at ``sphere_radius``
0.01 m, ``control_dt`` 0.05 s and ``substeps`` 1 (a failing substep is halved,
``atlas_rolling.SUBSTEP_SPLITS``) on the shipped blended atlases
(:func:`~rolling_env.geometry.atlas_cache.resolve_atlas`). This script rolls that engine
(world-frame inputs, constant over the 5 s as an env's action held constant) and, per path,
the independent reference of tests/kinematics/reference_atlas.py (sphere centre and
orientation as a rigid body, the contact by closest-point projection onto the charts'
embeddings, DOP853 at tight tolerances; none of the rolling model's equations, frames or
switching rules), computed once per path and compared with the engine at every substep
setting.

Paths: from 6 mm of arc inside the tube's trusted start (end), a constant world omega of
``omega0`` about the tube's binormal there (plus a tenth of it about the normal) rolls the
contact along the tube towards that end, over the cap and back along the other side
(and on, over the other cap where 5 s reach it); ``omega0`` 5 rad/s (the env's
``max_angular_speed``, action 1.0) over the start, 3 rad/s over the end; each without and
with a constant world slip velocity (2, -3, 1) mm/s (its normal part dropped, as
tests/kinematics/test_fitted_atlas_rolling.py).

Usage::

    python benchmarks/bench_atlas_accuracy.py
    python benchmarks/bench_atlas_accuracy.py --out benchmarks/results/atlas_accuracy.md
"""

from __future__ import annotations

import argparse
import datetime
import math
import os
import sys
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

for _variable in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")  # small matrix products: one thread (tests/conftest)

import numpy as np  # noqa: E402
from machine import cpu_model  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # the reference lives in tests/kinematics

from rolling_env.atlas import Atlas  # noqa: E402
from rolling_env.geometry.atlas_cache import resolve_atlas  # noqa: E402
from rolling_env.kinematics.atlas_kernels import (  # noqa: E402
    AtlasState,
    CompiledAtlasRoller,
    raise_for_status,
)
from rolling_env.kinematics.atlas_rolling import AtlasPose, contact_view, start_pose  # noqa: E402
from tests.kinematics.reference_atlas import AtlasProjector, AtlasReference, simulate  # noqa: E402

RS = 0.01  # m: the env's sphere_radius
DT = 0.05  # s: the env's control_dt
T_FINAL = 5.0
LEAD = 0.006  # m of arc inside the tube's trusted end
SLIP = np.array([0.002, -0.003, 0.001])  # m/s, world (its normal part dropped)
TARGET = 1e-4  # m: issue 23's 0.1 mm
YCB_BANANA = "../shared/data/ycb_banana/banana_scan.obj"
MAX_STEP = 0.02  # s: the reference's solver steps (its trial stages stay near the contact)
PATHS = (("start", 5.0), ("end", 3.0))  # (end crossed first, omega0 rad/s)


@dataclass
class Roll:
    """The engine's rollout sampled at the env steps (or where it stopped)."""

    points: np.ndarray  # (K + 1, 3)
    rotations: np.ndarray  # (K + 1, 3, 3) body -> world
    switches: int
    seconds: float  # wall time of the steps
    failure: str | None  # the exception that stopped it before 5 s


def path_start(atlas: Atlas, end: str, omega0: float) -> tuple[AtlasPose, np.ndarray]:
    """The start pose ``LEAD`` inside the tube's trusted ``end`` and the world omega that
    rolls the contact towards that end (tilted by a tenth about the normal)."""
    tube = atlas.charts[0]
    surface = tube.surface  # type: ignore[attr-defined]
    if end == "start":
        v, sign = tube.trusted[0] + LEAD / surface.alpha, -1.0  # type: ignore[attr-defined]
    else:
        v, sign = tube.trusted[1] - LEAD / surface.alpha, 1.0  # type: ignore[attr-defined]
    _, normal, binormal = surface.frame(np.array(v))
    omega = omega0 * (sign * np.asarray(binormal) + 0.1 * np.asarray(normal))
    return start_pose(atlas, surface.point(0.0, v)), omega


def engine_roll(
    atlas: Atlas, pose: AtlasPose, omega: np.ndarray, slip: np.ndarray | None, substeps: int
) -> Roll:
    """The env's stepping: ``CompiledAtlasRoller(atlas, RS, DT, substeps)`` for 5 s."""
    roller = CompiledAtlasRoller(atlas, RS, DT, substeps)
    state = AtlasState.from_poses([pose])
    roller.step(state, omega, slip, "world")  # compile / warm up outside the timing
    views = [contact_view(atlas, pose, RS)]
    switches, failure, seconds = 0, None, 0.0
    for _ in range(round(T_FINAL / DT)):
        start = time.perf_counter()
        result = roller.step(state, omega, slip, "world")
        seconds += time.perf_counter() - start
        try:
            raise_for_status(atlas, result, state)
        except Exception as error:  # reported in the table
            failure = f"{type(error).__name__} at {len(views) * DT - DT:.2f} s"
            break
        switches += int(result.switches[0])
        state = result.state
        views.append(contact_view(atlas, state.pose(0), RS))
    return Roll(
        np.array([v.point for v in views]),
        np.array([v.rotation for v in views]),
        switches,
        seconds,
        failure,
    )


class Projector(AtlasProjector):
    """The reference's projection with one more fallback: where no warm start finds a
    chart holding the contact, every chart's Newton is tried from its inverse of the
    sphere's centre and of the last contact (the blended caps' inverse is radial from the
    cap's centre, so these are near the contact)."""

    def project(self, c: np.ndarray) -> tuple[np.ndarray, int]:
        try:
            return super().project(c)
        except AssertionError:
            pass
        best, best_margin = None, 0.0
        for k, chart in enumerate(self.charts):
            points = [c] if self.last is None else [c, self.last]
            for point in points:
                a, b = chart.inverse(point)
                if not (np.isfinite(a) and np.isfinite(b)):
                    continue
                found = self._newton(k, c, float(a), float(b))
                if found is not None and float(chart.margin(*found)) > best_margin:
                    best, best_margin = (k, found), float(chart.margin(*found))
        assert best is not None, f"no chart holds the contact {c} (fallback)"
        k, found = best
        self.guesses[k], self.current = found, k
        self.last = self.charts[k].embedding_derivatives(*found).x
        return self.last, k


def reference_roll(
    atlas: Atlas,
    pose: AtlasPose,
    omega: np.ndarray,
    slip: np.ndarray | None,
    rtol: float,
    atol: float,
) -> AtlasReference:
    """The independent reference sampled at the env steps."""
    start = contact_view(atlas, pose, RS)
    projector = Projector(atlas.charts)
    projector.seed(pose.chart, pose.a, pose.b)
    t = DT * np.arange(round(T_FINAL / DT) + 1)
    return simulate(
        projector, start.point, start.normal, start.rotation, RS, t, omega,
        rtol=rtol, atol=atol, slip=slip, max_step=MAX_STEP, partial=True,
    )  # fmt: skip


def angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The rotation angle (degrees) of ``a b^T`` for stacks of rotations."""
    trace = np.einsum("kij,kij->k", a, b)  # trace(a b^T)
    return np.degrees(np.arccos(np.clip(0.5 * (trace - 1.0), -1.0, 1.0)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", nargs="+", default=["carrot", "banana", "egg", "ycb"])
    parser.add_argument("--substeps", nargs="+", type=int, default=[1, 2, 4, 8, 16])
    parser.add_argument("--rtol", type=float, default=1e-9, help="the reference's rtol")
    parser.add_argument("--atol", type=float, default=1e-11, help="the reference's atol (m)")
    parser.add_argument("--out", help="also write the Markdown report to this file")
    args = parser.parse_args()
    began = time.perf_counter()
    load = os.getloadavg()
    warnings.filterwarnings("ignore", category=RuntimeWarning)
    command = "python benchmarks/bench_atlas_accuracy.py" + (
        f" --out {args.out}" if args.out else ""
    )
    notes: list[str] = []
    summary: list[str] = []
    detail: list[str] = []
    worst: dict[int, float] = {}  # max over the paths of the max over the 5 s (m)
    final: dict[int, float] = {}  # max over the paths of the error at 5 s (m)
    for name in args.objects:
        source = YCB_BANANA if name == "ycb" else name
        label = "YCB banana scan" if name == "ycb" else name
        if name == "ycb" and not (ROOT / YCB_BANANA).exists():
            notes.append(f"- the YCB banana scan (`{YCB_BANANA}`) is not here: skipped")
            continue
        atlas = resolve_atlas(str(ROOT / YCB_BANANA) if name == "ycb" else source)
        for end, omega0 in PATHS:
            pose, omega = path_start(atlas, end, omega0)
            for slip in (None, SLIP):
                clock = time.perf_counter()
                try:
                    reference = reference_roll(atlas, pose, omega, slip, args.rtol, args.atol)
                except AssertionError as error:  # the projector found no chart
                    notes.append(f"- {label}, over the {end}: the reference failed ({error})")
                    continue
                ref_seconds = time.perf_counter() - clock
                slipping = "yes" if slip is not None else "no"
                path = f"{label} | over the {end}, {omega0:g} rad/s | {slipping}"
                cells = []
                ref_stop = None
                if reference.failure is not None:
                    ref_stop = f"reference stopped {reference.failure.split(':')[0]}"
                    notes.append(f"- {label}, over the {end}, slip {slipping}: the reference "
                                 f"stopped {reference.failure}")  # fmt: skip
                for substeps in args.substeps:
                    roll = engine_roll(atlas, pose, omega, slip, substeps)
                    k = min(roll.points.shape[0], reference.contact.shape[0])
                    error = np.linalg.norm(roll.points[:k] - reference.contact[:k], axis=1)
                    angle = angle_deg(roll.rotations[:k], reference.rotation[:k])
                    complete = roll.failure is None and ref_stop is None
                    at_end = f"{1e3 * error[-1]:.4f}" if complete else "-"
                    angle_end = f"{angle[-1]:.4f}" if complete else "-"
                    stop = "; ".join(x for x in (roll.failure, ref_stop) if x)
                    if roll.failure is not None:
                        worst[substeps] = final[substeps] = math.inf
                    else:  # up to where the reference stopped, if it did
                        worst[substeps] = max(worst.get(substeps, 0.0), float(error.max()))
                        if complete:
                            final[substeps] = max(final.get(substeps, 0.0), float(error[-1]))
                    cells.append(f"{1e3 * error.max():.4f}" + (f" ({stop})" if stop else ""))
                    if substeps == 1:
                        summary.append(
                            f"| {path} | {roll.switches} | {1e3 * error.max():.4f} | {at_end} "
                            f"| {angle.max():.4f} | {angle_end} | {stop} "
                            f"| {1e3 * reference.gap:.1e} "
                            f"| {sorted(set(reference.chart.tolist()))} | {ref_seconds:.0f} |"
                        )
                    detail.append(
                        f"| {path} | {substeps} | {roll.switches} | {1e3 * error.max():.4f} "
                        f"| {at_end} | {angle.max():.4f} "
                        f"| {1e6 * roll.seconds / max(roll.points.shape[0] - 1, 1):.1f} "
                        f"| {stop} |"
                    )
                print(f"{path}: max contact error (mm) by substeps {cells}; reference "
                      f"{ref_seconds:.0f} s", flush=True)  # fmt: skip
    elapsed = time.perf_counter() - began
    meets = [s for s in args.substeps if worst.get(s, math.inf) < TARGET]
    within = "within" if worst.get(1, math.inf) < TARGET else "NOT within"
    verdict = (
        f"the default (1 substep) is {within} 0.1 mm: worst contact error over the paths "
        f"{1e3 * final.get(1, math.inf):.3f} mm at 5 s, {1e3 * worst.get(1, math.inf):.3f} mm "
        "at any time;"
        + (
            f" the fewest substeps within 0.1 mm on every path at all times: {meets[0]}"
            if meets
            else f" none of substeps {args.substeps} is within 0.1 mm on every path"
        )
    )
    lines = [
        "# v2 envs' default stepping against the independent 3-D reference (5 s)",
        "",
        f"- command: `{command}` ({elapsed:.0f} s)",
        f"- date: {datetime.datetime.now(datetime.UTC):%Y-%m-%d %H:%M} UTC",
        f"- machine: {cpu_model()}, {os.cpu_count()} cores; load average at start "
        f"{load[0]:.2f} {load[1]:.2f} {load[2]:.2f}, at the end "
        + " ".join(f"{x:.2f}" for x in os.getloadavg()),
        f"- engine: `CompiledAtlasRoller(atlas, {RS}, {DT}, substeps)` on the shipped blended "
        "atlases (`resolve_atlas`), world-frame omega (and slip) held constant over the 5 s, "
        "the env's defaults `sphere_radius` 0.01 m, `control_dt` 0.05 s, `substeps` 1",
        f"- reference: tests/kinematics/reference_atlas.py `simulate` (DOP853, rtol "
        f"{args.rtol:g}, atol {args.atol:g} m), sampled at the env steps; computed once per "
        "path and compared with every substep setting",
        "- paths: from 6 mm inside the tube's trusted start (end), omega0 about the tube's "
        "binormal there plus 0.1 omega0 about its normal, towards that end: over its cap and "
        "back along the other side (and over the other cap where 5 s reach it); slip "
        "(2, -3, 1) mm/s world",
        f"- issue 23's target: < 0.1 mm after 5 s. Result: {verdict}",
        *notes,
        "",
        "## Default (1 substep of 50 ms)",
        "",
        "Contact error `|p_env - p_ref|` (mm) and orientation error (the angle of "
        "`R_env R_ref^T`, degrees) over the 5 s and at 5 s; switches: the engine's chart "
        "switches; gap: the reference's own `max | |c - p| - R_s |`; reference charts: the "
        "charts its contacts were found in (0 tube, 1 start cap, 2 end cap).",
        "",
        "| object | path | slip | switches | contact max (mm) | contact at 5 s (mm) "
        "| orientation max (deg) | at 5 s (deg) | stopped | ref. gap (mm) | ref. charts "
        "| ref. time (s) |",
        "|---|---|---|---:|---:|---:|---:|---:|---|---:|---|---:|",
        *summary,
        "",
        "## By substeps (what it costs to reach 0.1 mm)",
        "",
        "The same 50 ms env step in 1, 2, 4, ... RK4 substeps (the cost of a step is about "
        "proportional to the substeps: the time per step column, B = 1, includes the "
        "call's fixed overhead).",
        "",
        "| object | path | slip | substeps | switches | contact max (mm) | at 5 s (mm) "
        "| orientation max (deg) | time per step (us) | stopped |",
        "|---|---|---|---:|---:|---:|---:|---:|---:|---|",
        *detail,
        "",
        "Worst contact error over all paths by substeps (mm), at 5 s / at any time: "
        + ", ".join(
            f"{s}: {1e3 * final.get(s, math.inf):.4f} / {1e3 * worst.get(s, math.inf):.4f}"
            for s in args.substeps
        ),
        "",
    ]
    report = "\n".join(lines)
    print(report)
    if args.out:
        Path(args.out).write_text(report)


if __name__ == "__main__":
    main()
