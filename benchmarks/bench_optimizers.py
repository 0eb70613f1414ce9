"""Solver quality and cost on synthetic scenes: L-BFGS (jaxopt, optax), Adam, Nelder-Mead.

For each density and each solver, on the same scenes (:mod:`catgrasp_jax.testing.synthetic`:
7 mug models, 1-3 grasps per model and task, tasks cycled top/side/handle
over the scenes, table bound z >= 0.05 m):

* ``frac_within_1e-3``: share of scenes whose result (the best of that
  solver's starts) is within 1e-3 of the best log objective any solver found
  for that scene (exact objective, float32 evaluation);
* ``evals_per_start``: objective(+gradient) evaluations per valid start
  (L-BFGS counts its line-search trials and, for Laplace, the kink polish);
* ``seconds_per_scene``: wall time / scenes after compilation (JAX solvers:
  all scenes of a task in one call; Nelder-Mead: one start at a time).

Writes ``--json`` (default ``benchmarks/results/optimizers.json``), a markdown
table beside it and ``optimizers_convergence.png`` (objective gap vs
evaluations for L-BFGS and Nelder-Mead on the same scenes).

    python benchmarks/bench_optimizers.py --scenes 100 --seed 0
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

os.environ.setdefault("JAX_PLATFORMS", "cpu")

import jax  # noqa: E402
import numpy as np  # noqa: E402

from catgrasp_jax.objective import DENSITIES, ObjectiveConfig  # noqa: E402
from catgrasp_jax.optimize import SOLVERS, Bounds, SolverOptions, solve  # noqa: E402
from catgrasp_jax.testing.synthetic import MUG_TASKS, synthetic_scenes  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"


def cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return f"{line.split(':', 1)[1].strip()} x{os.cpu_count()}"
    except OSError:
        pass
    return f"{platform.processor() or platform.machine()} x{os.cpu_count()}"


def run_density(density: str, scenes_by_task: dict, solvers: list[str], bounds: Bounds, options: SolverOptions) -> dict:
    """Every solver on every task group; per-scene values and timings."""
    config = ObjectiveConfig(density=density)
    values = {s: [] for s in solvers}
    evals = {s: [] for s in solvers}
    seconds = dict.fromkeys(solvers, 0.0)
    for task, scenes in scenes_by_task.items():
        for solver in solvers:
            if solver == "nelder_mead":  # compile its float64 objective on one scene first
                solve(jax.tree.map(lambda a: a[:1], scenes), config, task, solver=solver, bounds=bounds)
            else:
                jax.block_until_ready(solve(scenes, config, task, solver=solver, bounds=bounds, options=options))
            start = time.perf_counter()
            result = jax.block_until_ready(solve(scenes, config, task, solver=solver, bounds=bounds, options=options))
            seconds[solver] += time.perf_counter() - start
            values[solver].append(np.asarray(result.log_objective, np.float64))
            valid = np.asarray(result.start_valid)
            evals[solver].append(np.asarray(result.num_evals)[valid])
    values = {s: np.concatenate(v) for s, v in values.items()}
    best = np.max(np.stack(list(values.values())), axis=0)
    n = best.size
    out = {}
    for s in solvers:
        out[s] = {
            "frac_within_1e-3": float(np.mean(values[s] >= best - 1e-3)),
            "evals_per_start": float(np.mean(np.concatenate(evals[s]))),
            "seconds_per_scene": seconds[s] / n,
            "median_gap": float(np.median(best - values[s])),
            "max_gap": float(np.max(best - values[s])),
        }
    return out


def convergence_figure(scenes, density: str, bounds: Bounds, path: Path, count: int = 4) -> None:
    """Objective gap vs evaluations, winning start of L-BFGS and Nelder-Mead per scene.

    Drawn for a smooth density (Gaussian-R by default): there every solver
    searches the exact objective, so the curves compare like with like (with
    the Laplace the gradient solvers search a smoothed objective and finish
    with a polish that no path shows).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    config = ObjectiveConfig(density=density)
    options = SolverOptions(history=True)
    fig, axes = plt.subplots(1, count, figsize=(4.2 * count, 3.6), squeeze=False)
    for b in range(count):
        one = jax.tree.map(lambda a, b=b: a[b : b + 1], scenes)
        task = MUG_TASKS[b % len(MUG_TASKS)]
        runs = {
            s: solve(one, config, task, solver=s, bounds=bounds, options=options)
            for s in ("lbfgs", "optax_lbfgs", "nelder_mead")
        }
        best = max(float(r.log_objective[0]) for r in runs.values())
        ax = axes[0, b]
        for (name, r), color in zip(runs.items(), ("C0", "C2", "C1"), strict=True):
            k = int(r.best_start[0])
            gap = np.maximum(best - np.asarray(r.path_log_objective[0, k], np.float64), 1e-7)
            ax.semilogy(
                np.asarray(r.path_evals[0, k]),
                gap,
                color=color,
                label=name,
                marker="." if name != "nelder_mead" else None,
                ms=3,
            )
        ax.set_xlabel("objective evaluations (winning start)")
        ax.set_ylabel("best log f - log f")
        ax.set_title(f"scene {b}, task {task}", fontsize=9)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(f"Convergence from the same starts: L-BFGS (jaxopt, optax) vs Nelder-Mead, {density} density")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def markdown(report: dict) -> str:
    lines = [
        f"# Optimiser benchmark ({report['scenes']} synthetic scenes, seed {report['seed']}, {report['device']})",
        "",
        "Command: `" + report["command"] + "`",
        "",
    ]
    for density, table in report["by_density"].items():
        lines += [
            f"## {density}",
            "",
            "| solver | frac within 1e-3 | evals / start | s / scene | median gap | max gap |",
            "|---|---:|---:|---:|---:|---:|",
        ]
        for s, row in table.items():
            lines.append(
                f"| {s} | {row['frac_within_1e-3']:.3f} | {row['evals_per_start']:.0f} | "
                f"{row['seconds_per_scene']:.2e} | {row['median_gap']:.1e} | {row['max_gap']:.2e} |"
            )
        if "nelder_mead" in table and "lbfgs" in table:
            speed = table["nelder_mead"]["seconds_per_scene"] / table["lbfgs"]["seconds_per_scene"]
            lines += ["", f"L-BFGS is {speed:.0f}x faster per scene than Nelder-Mead."]
        lines.append("")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--scenes", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", type=Path, default=RESULTS / "optimizers.json")
    parser.add_argument(
        "--densities",
        default=",".join(("laplace", "gaussian_r", "gaussian")),
        help="comma-separated; the first fills the top-level 'solvers' entry",
    )
    parser.add_argument("--solvers", default=",".join(SOLVERS))
    parser.add_argument("--z-min", type=float, default=0.05)
    parser.add_argument("--maxiter", type=int, default=SolverOptions.maxiter, help="gradient solvers' iteration cap")
    parser.add_argument("--maxls", type=int, default=SolverOptions.maxls, help="L-BFGS line-search trials")
    parser.add_argument(
        "--smoothing",
        type=float,
        default=SolverOptions.laplace_smoothing,
        help="Laplace smoothing during the gradient search (relative to b)",
    )
    parser.add_argument("--polish", type=int, default=SolverOptions.laplace_polish, help="Laplace kink-polish sweeps")
    parser.add_argument(
        "--convergence-density",
        default="gaussian_r",
        help="density of the convergence figure (smooth, so every solver sees the same objective)",
    )
    parser.add_argument("--no-figure", action="store_true")
    args = parser.parse_args(argv)
    options = SolverOptions(
        maxiter=args.maxiter, maxls=args.maxls, laplace_smoothing=args.smoothing, laplace_polish=args.polish
    )
    densities = [d for d in args.densities.split(",") if d]
    solvers = [s for s in args.solvers.split(",") if s]
    for d in densities:
        if d not in DENSITIES:
            parser.error(f"unknown density {d}")
    scenes = synthetic_scenes(args.scenes, seed=args.seed)
    bounds = Bounds.table(args.z_min)
    idx = np.arange(args.scenes)
    scenes_by_task = {
        t: jax.tree.map(lambda a, i=i: a[idx % len(MUG_TASKS) == i], scenes)
        for i, t in enumerate(MUG_TASKS)
        if np.any(idx % len(MUG_TASKS) == i)
    }
    by_density = {}
    for d in densities:
        print(f"[bench_optimizers] {d}: {', '.join(solvers)} on {args.scenes} scenes ...", flush=True)
        by_density[d] = run_density(d, scenes_by_task, solvers, bounds, options)
    report = {
        "scenes": args.scenes,
        "seed": args.seed,
        "device": cpu_name(),
        "density": densities[0],
        "command": "python benchmarks/bench_optimizers.py " + " ".join(argv if argv is not None else sys.argv[1:]),
        "solvers": by_density[densities[0]],
        "by_density": by_density,
        "options": {k: getattr(options, k) for k in ("maxiter", "tol", "maxls", "laplace_smoothing", "laplace_polish")},
    }
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(report, indent=2) + "\n")
    md = markdown(report)
    args.json.with_suffix(".md").write_text(md + "\n")
    if not args.no_figure:
        png = args.json.with_name(args.json.stem + "_convergence.png")
        convergence_figure(scenes, args.convergence_density, bounds, png, count=min(4, args.scenes))
        print(f"wrote {png}")
    print(md)
    print(f"wrote {args.json} and {args.json.with_suffix('.md')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
