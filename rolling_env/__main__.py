"""Command-line entry ``rolling-env COMMAND`` (also ``python -m rolling_env COMMAND``).

- ``fit SOURCE``: fit (or load from the cache) the surface of a built-in object or a
  point-cloud/mesh file, print the fit report, optionally write a PNG figure or open an
  Open3D view;
- ``objects FOLDER``: list an object set (a folder of scans) and its train/test split
  (:mod:`rolling_env.geometry.object_sets`), optionally with each object's fit status;
- ``view``: record an episode (random, zero or scripted actions) or read a saved one, and
  show it with the object's fit in an interactive matplotlib window (:mod:`rolling_env.viewer`;
  ``--png`` writes the view headless);
- ``simulate``: the paper's Sec. IV rolling simulations (:mod:`rolling_env.simulate`);
- ``train`` / ``evaluate`` / ``sweep`` / ``dataset``: the Stable-Baselines3 baselines and
  the scripted controller's demonstrations (``agents/cli.py``, the
  code behind ``train.py``, installed as ``rolling_env_baselines.cli``); they need the
  ``[train]`` extra (``sweep`` also ``[sweep]``) and say so when it is missing.

The commands other than ``fit`` are imported only when run, so ``rolling-env fit`` works on
the core install (``view`` needs the ``[render]`` extra, its scripted policy ``[train]``).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable, Sequence

from rolling_env.errors import RollingEnvError

#: commands that own their argument parser; ``rolling-env CMD ARGS`` hands ARGS to it.
_DELEGATED_HELP = {
    "train": "train a Stable-Baselines3 baseline (needs the [train] extra); see `train -h`",
    "evaluate": "evaluate a saved model, the scripted controller or random actions ([train])",
    "sweep": "run a grid or Optuna sweep of trainings as Ray Tune trials ([train] + [sweep])",
    "dataset": "record the scripted controller's episodes as a Minari dataset ([train] + [data])",
    "simulate": "reproduce the paper's Sec. IV rolling simulations (figures need [render])",
}


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="rolling-env",
        description="Tools of rolling_env: fit surfaces to point clouds, simulate rolling, "
        "train and evaluate RL baselines.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    commands = parser.add_subparsers(dest="command", required=True)
    for name, text in _DELEGATED_HELP.items():
        commands.add_parser(name, help=text, add_help=False)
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
    objects = commands.add_parser(
        "objects",
        help="list an object set (a folder of scans) and its train/test split",
        description="List the objects of a set folder (YCB, Google Scanned Objects or your own "
        "scans), the split of each and its file; use them as object='set:FOLDER@train'.",
    )
    objects.add_argument("folder", help="the set's folder")
    objects.add_argument(
        "--fit", action="store_true", help="also fit each object (cached) and say which work"
    )
    fit.add_argument("--no-cache", action="store_true", help="fit afresh and store nothing")
    fit.add_argument("--json", action="store_true", help="print the report as JSON")
    view = commands.add_parser(
        "view",
        help="show an episode and the object's fit interactively (needs [render])",
        description="Record one episode (or read a saved one) and show it: the frames under a "
        "step slider with play/pause, beside the scan points over the fitted surface.",
    )
    view.add_argument(
        "--env", default="RollingContact-Carrot-v1", help="a RollingContact* Gymnasium id"
    )
    view.add_argument("--object", default=None, help="the env's object (a name or a file)")
    view.add_argument("--task", default=None, help="the env's task (object, contacts, full)")
    view.add_argument(
        "--policy",
        default="random",
        choices=("random", "zero", "scripted"),
        help="actions of the episode (scripted: the baselines' controller, needs [train])",
    )
    view.add_argument("--steps", type=int, default=200, help="step limit of the episode")
    view.add_argument("--seed", type=int, default=0, help="reset seed (and random actions')")
    view.add_argument("--trajectory", metavar="NPZ", help="show this saved episode instead")
    view.add_argument("--save-trajectory", metavar="NPZ", help="write the episode here")
    view.add_argument("--png", metavar="PNG", help="write the view (last step) to this file")
    view.add_argument("--no-fit", action="store_true", help="leave out the fit panel")
    view.add_argument("--no-window", action="store_true", help="open no window")
    return parser


def _view(args: argparse.Namespace) -> int:
    from rolling_env import viewer

    if args.trajectory:
        rollout = viewer.load_rollout(args.trajectory)
    else:
        kwargs = {k: getattr(args, k) for k in ("object", "task") if getattr(args, k)}
        rollout = viewer.record_rollout(args.env, args.policy, args.steps, args.seed, **kwargs)
    print(
        f"{rollout.env_id} [{rollout.config.object_name}]: {rollout.steps} steps, return "
        f"{rollout.rewards.sum():+.3f}, success {bool(rollout.successes[-1])}"
    )
    if args.save_trajectory:
        print(f"episode written to {rollout.save(args.save_trajectory)}")
    if args.png:
        scene = viewer.build_figure(rollout, with_fit=not args.no_fit)
        scene.slider.set_val(rollout.steps)
        scene.figure.savefig(args.png)
        print(f"view written to {args.png}")
    if not args.no_window and not viewer.show(rollout, with_fit=not args.no_fit):
        print("no display available: skipping the interactive view", file=sys.stderr)
    return 0


def _fit(args: argparse.Namespace) -> int:
    from rolling_env.geometry import resolve_surface
    from rolling_env.geometry.cache import input_points
    from rolling_env.geometry.names import builtin_name, object_name

    load_options: dict[str, object] = {"n_points": args.n_points, "seed": args.seed}
    named = object_name(args.source)
    if named is not None and named[0] == "random":
        load_options = {}  # the shape and scan of its seed, exactly as the envs fit it
    elif builtin_name(args.source) is not None:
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


def _objects(args: argparse.Namespace) -> int:
    from rolling_env.errors import GeometryError
    from rolling_env.geometry import resolve_surface
    from rolling_env.geometry.object_sets import read_object_set

    found = read_object_set(args.folder)
    print(f"{len(found.objects)} objects in {found.folder} (split by {found.split_rule})")
    for item in found.objects:
        status = ""
        if args.fit:
            try:
                resolve_surface(str(item.path))
                status = "  fits"
            except GeometryError as exc:
                status = f"  refused: {type(exc).__name__}: {str(exc).splitlines()[0][:120]}"
        print(f"  {item.split:5}  {item.name}  {item.path}{status}")
    print(f"use: object='set:{found.folder}@train' (or @test, or no suffix for all)")
    return 0


def _version() -> str:
    from rolling_env import __version__

    return __version__


def baselines_package() -> str:
    """Import name of the training package that belongs to this ``rolling_env``.

    The repository's ``agents/`` folder installs as ``rolling_env_baselines`` (a top-level
    ``agents`` would collide on the package index). In a checkout (repository root on the path)
    it is ``agents``, taken only if it is that folder: never a foreign ``agents`` package, nor
    an installed copy of another tree.
    """
    import importlib.util
    from pathlib import Path

    checkout = Path(__file__).resolve().parents[1] / "agents" / "__init__.py"
    spec = importlib.util.find_spec("agents")  # a top-level lookup imports nothing
    if spec is not None and spec.origin and Path(spec.origin).resolve() == checkout:
        return "agents"
    return "rolling_env_baselines"


def _agents_command(command: str) -> Callable[[Sequence[str]], int]:
    """The ``train``/``evaluate``/``sweep`` runner of the training package's ``cli`` module
    (:func:`baselines_package`; it loads torch)."""
    import importlib

    from rolling_env._optional import require_extra

    require_extra("train", f"`rolling-env {command}`")
    agents_main = importlib.import_module(f"{baselines_package()}.cli").main
    return lambda rest: agents_main([command, *rest], prog="rolling-env")


def _simulate_command(rest: Sequence[str]) -> Callable[[Sequence[str]], int]:
    if "--no-figures" not in rest and not {"-h", "--help"} & set(rest):
        from rolling_env._optional import require

        require("matplotlib", "`rolling-env simulate` figures (--no-figures: report only)")
    from rolling_env.simulate import main as simulate_main

    return lambda args: simulate_main(args, prog="rolling-env simulate")


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the process exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] in _DELEGATED_HELP:
        command, rest = argv[0], argv[1:]
        try:
            runner = _simulate_command(rest) if command == "simulate" else _agents_command(command)
        except RollingEnvError as exc:
            print(f"rolling-env {command}: error: {exc}", file=sys.stderr)
            return 2
        return runner(rest)
    args = _parser().parse_args(argv)
    try:
        if args.command == "fit":
            return _fit(args)
        if args.command == "objects":
            return _objects(args)
        if args.command == "view":
            return _view(args)
    except RollingEnvError as exc:
        print(f"rolling-env: error: {exc}", file=sys.stderr)
        return 2
    return 1  # pragma: no cover - argparse rejects unknown commands


if __name__ == "__main__":
    sys.exit(main())
