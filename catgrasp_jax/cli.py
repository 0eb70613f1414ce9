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
