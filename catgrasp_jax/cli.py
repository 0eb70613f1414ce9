"""The ``catgrasp`` command (also ``python -m catgrasp_jax``).

Errors from bad input print one line (``catgrasp: error: ...``) and exit
with status 2; no traceback.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from . import __version__
from .errors import CatgraspError

__all__ = ["main", "build_parser"]


def _cmd_demo(args: argparse.Namespace) -> int:
    from .demo import format_table, run_demo

    rows, png = run_demo(
        args.out, seed=args.seed, task=args.task, z_min=args.z_min, quick=args.quick, show_progress=not args.no_progress
    )
    print(format_table(rows))
    print(f"\nwrote {png} and {png.with_name('demo.txt')}")
    return 0


def _cmd_render(args: argparse.Namespace) -> int:
    import numpy as np

    from .objects import make_object
    from .sim.render import render_hand, render_trial
    from .sim.scene import build_scene
    from .sim.trial import TrialConfig

    if args.hand_only:
        path = render_hand(args.out, spread=args.spread)
        print(f"wrote {path}")
        return 0
    if args.mesh:
        from .objects.mesh_import import import_mesh

        obj = import_mesh(args.mesh, scale=args.scale)
    else:
        obj = make_object(args.category, args.seed)
    if args.pose is None:
        lo, hi = obj.mesh.bounds
        r = 0.5 * min(hi[0] - lo[0], hi[1] - lo[1])
        pose = np.array([-(r + 0.025), 0.0, 0.55 * hi[2], 0.0, np.pi / 2, 0.0])  # a side grasp
    else:
        pose = np.asarray(args.pose, dtype=float)
    config = TrialConfig.quick() if args.quick else TrialConfig()
    scene = build_scene(obj)
    path = render_trial(scene, pose, args.out, spread=args.spread, config=config)
    print(f"{obj.name}: pose {np.round(pose, 4).tolist()} spread {args.spread:.3f} rad")
    print(f"wrote {path}")
    return 0


def _cmd_train(args: argparse.Namespace) -> int:
    from pathlib import Path

    from .objects import CATEGORIES
    from .sim.trial import TrialConfig
    from .training.store import save_model
    from .training.train import train_category

    categories = [args.category] if args.category else list(CATEGORIES)
    out = Path(args.out)
    config = TrialConfig.quick() if args.quick else TrialConfig()
    for category in categories:
        report: list[str] = []
        model = train_category(
            category,
            num_objects=args.objects,
            seed=args.seed,
            demonstrations=args.demos,
            samples=args.samples,
            config=config,
            backend=args.backend,
            progress=not args.no_progress,
            report=report,
        )
        target = out if args.category else out / category
        save_model(model, target)
        print(
            f"{category}: {len(model.demonstrations)} demonstrations on {len(model.objects)} objects in "
            f"{model.info['seconds']} s -> {target}"
        )
        for line in report:
            print(f"  left out: {line}")
    return 0


def _cmd_inspect(args: argparse.Namespace) -> int:
    from pathlib import Path

    from .training.inspect import summary_table, write_pictures
    from .training.store import load_model

    model = load_model(args.model)
    print(summary_table(model))
    if not args.no_pictures:
        paths = write_pictures(model, Path(args.png_dir) if args.png_dir else Path(args.model) / "pictures")
        print(f"\nwrote {len(paths)} pictures to {paths[0].parent if paths else '-'}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``catgrasp`` (one sub-command per job)."""
    parser = argparse.ArgumentParser(
        prog="catgrasp",
        description="Category-based task-specific grasp planning (Nikandrova & Kyrki 2015) in JAX. "
        "Units: metres and radians.",
    )
    parser.add_argument("--version", action="version", version=f"catgrasp-jax {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    demo = sub.add_parser(
        "demo",
        help="optimise a synthetic mug scene with every density and solver; print a table, write a PNG",
        description="Draw a synthetic mug scene (7 training models), maximise Eq. (2) with the Gaussian, "
        "Gaussian-R and Laplace densities and the lbfgs, optax_lbfgs, adam and nelder_mead solvers, print "
        "the results and write OUT/landscape.png (objective slices with the optima and multistart paths).",
    )
    demo.add_argument("--out", default="out/demo", help="output folder (default: out/demo)")
    demo.add_argument("--seed", type=int, default=0, help="seed of the synthetic scene (default: 0)")
    demo.add_argument("--task", default="top", choices=["top", "side", "handle"], help="task (default: top)")
    demo.add_argument("--z-min", type=float, default=0.05, help="table bound on the palm height, m (default: 0.05)")
    demo.add_argument("--quick", action="store_true", help="coarser picture (faster)")
    demo.add_argument("--no-progress", action="store_true", help="no progress bar")
    demo.set_defaults(func=_cmd_demo)

    render = sub.add_parser(
        "render",
        help="run one grasp trial (C MuJoCo) and write a PNG of its start, grasp and end",
        description="Place the Barrett hand at a palm pose X = [x y z ax ay az] (m, rad; world = table frame, "
        "the object upright at the origin), run the grasp trial and draw the hand, object and contacts. "
        "Without --pose: a side grasp. --hand-only draws the hand alone.",
    )
    render.add_argument("--category", default="mug", help="procedural category (default: mug)")
    render.add_argument("--seed", type=int, default=0, help="object seed (default: 0)")
    render.add_argument("--mesh", help="an OBJ/STL/PLY file to grasp instead (metres, or give --scale)")
    render.add_argument("--scale", type=float, help="mesh units to metres (0.001 for millimetres)")
    render.add_argument("--pose", type=float, nargs=6, metavar=("X", "Y", "Z", "AX", "AY", "AZ"), help="palm pose")
    render.add_argument("--spread", type=float, default=0.0, help="finger spread, rad in [0, pi] (default: 0)")
    render.add_argument("--quick", action="store_true", help="short trial schedule")
    render.add_argument("--hand-only", action="store_true", help="draw the hand alone (open and closed)")
    render.add_argument("--out", default="out/render.png", help="PNG path (default: out/render.png)")
    render.set_defaults(func=_cmd_render)

    train = sub.add_parser(
        "train",
        help="find demonstrated task grasps, explore their covariances (Eq. 6) and save a category model",
        description="For every training object and task: search the task's region for the most stable grasp "
        "(batched grasp trials), explore each DOF both ways until it turns unstable (Eq. 6), sample the "
        "object's registration cloud, and save the category model directory. Without --category: all four "
        "default categories into OUT/<category>.",
    )
    train.add_argument("--category", help="mug, bottle, hammer or knife (default: all four)")
    train.add_argument("--objects", type=int, help="use the first N objects of the default set")
    train.add_argument("--seed", type=int, default=0, help="search seed (default: 0)")
    train.add_argument("--demos", help="JSON file of demonstrations to use instead of the search")
    train.add_argument("--samples", type=int, default=32, help="trials per task in the search (default: 32)")
    train.add_argument("--backend", default="auto", choices=["auto", "mjx", "mujoco"], help="trial back end")
    train.add_argument("--quick", action="store_true", help="the short trial schedule (faster, for trying out)")
    train.add_argument("--no-progress", action="store_true", help="no progress bar")
    train.add_argument("--out", required=True, help="output directory")
    train.set_defaults(func=_cmd_train)

    inspect = sub.add_parser("inspect", help="summarise a category model and draw its demonstrated grasps")
    inspect.add_argument("model", help="a directory written by `catgrasp train`")
    inspect.add_argument("--png-dir", help="where the PNGs go (default: MODEL/pictures)")
    inspect.add_argument("--no-pictures", action="store_true", help="print the table only")
    inspect.set_defaults(func=_cmd_inspect)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``catgrasp``; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 0
    try:
        return int(args.func(args) or 0)
    except (CatgraspError, FileNotFoundError) as error:
        print(f"catgrasp: error: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
