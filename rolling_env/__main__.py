"""Command-line entry: ``rolling-env fit SOURCE`` or ``python -m rolling_env fit SOURCE``.

Fits (or loads from the cache) the surface of a built-in object or a point-cloud/mesh
file, prints the fit report and optionally writes a PNG figure or opens an Open3D view.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence

from rolling_env.errors import RollingEnvError


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="rolling-env",
        description="Tools of rolling_env: fit Fourier-series surfaces to object point clouds.",
    )
    commands = parser.add_subparsers(dest="command", required=True)
    fit = commands.add_parser(
        "fit",
        help="fit a surface to a built-in object or a file and print the fit report",
        description="Fit a surface (carrot, banana, egg, or a .ply/.pcd/.xyz/.pts/.npy/.obj/.stl "
        "file in metres), print the fit report, optionally draw it.",
    )
    fit.add_argument("source", help="built-in name (carrot, banana, egg) or file path")
    fit.add_argument("--figure", metavar="PNG", help="write a figure of the fit to this file")
    fit.add_argument("--show", action="store_true", help="open an interactive Open3D view")
    fit.add_argument(
        "--n-points", type=int, default=20_000, help="points sampled (built-ins, meshes)"
    )
    fit.add_argument("--seed", type=int, default=0, help="sampling seed (built-ins, meshes)")
    fit.add_argument(
        "--noise", type=float, default=None, help="sensor noise of built-ins in metres (0.0005)"
    )
    fit.add_argument("--missing-patch", action="store_true", help="built-ins: cut a scan hole")
    fit.add_argument("--cache-dir", default=None, help="cache directory (default: user cache)")
    fit.add_argument("--no-cache", action="store_true", help="fit afresh and store nothing")
    fit.add_argument("--json", action="store_true", help="print the report as JSON")
    return parser


def _fit(args: argparse.Namespace) -> int:
    from rolling_env.geometry import resolve_surface
    from rolling_env.geometry.cache import input_points
    from rolling_env.geometry.names import builtin_name

    load_options: dict[str, object] = {"n_points": args.n_points, "seed": args.seed}
    if builtin_name(args.source) is not None:
        if args.noise is not None:
            load_options["noise"] = args.noise
        if args.missing_patch:
            load_options["missing_patch"] = True
    elif str(args.source).lower().endswith(".npy"):
        load_options = {}
    start = time.perf_counter()
    surface = resolve_surface(
        args.source,
        cache_dir=args.cache_dir,
        use_cache=not args.no_cache,
        progress=sys.stderr.isatty(),
        **load_options,
    )
    elapsed = time.perf_counter() - start
    if args.json:
        print(surface.report.to_json())
    else:
        print(surface.report)
        print(f"{surface!r}; ready in {elapsed:.2f} s")
    if args.figure or args.show:
        points, _ = input_points(args.source, **load_options)
        if args.figure:
            from rolling_env.geometry.plotting import plot_fit

            written = plot_fit(surface, points, args.figure)
            print(f"figure written to {written}")
        if args.show:
            from rolling_env.geometry.plotting import show_open3d

            if not show_open3d(surface, points):
                print("no display available: skipping the interactive view", file=sys.stderr)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the process exit status."""
    args = _parser().parse_args(argv)
    try:
        if args.command == "fit":
            return _fit(args)
    except RollingEnvError as exc:
        print(f"rolling-env: error: {exc}", file=sys.stderr)
        return 2
    return 1  # pragma: no cover - argparse rejects unknown commands


if __name__ == "__main__":
    sys.exit(main())
