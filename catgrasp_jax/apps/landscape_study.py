"""Every density and solver on one synthetic mug scene, with pictures of the objective's landscape.

``catgrasp landscape`` draws one synthetic mug scene (7 training models, tasks
top/side/handle: :mod:`catgrasp_jax.testing.synthetic`), maximises the objective of
Eq. (2) with each density (Gaussian, Gaussian-R, Laplace) and each solver
(jaxopt L-BFGS, optax L-BFGS, Adam ascent, scipy Nelder-Mead), prints a table
and writes ``landscape.png``: for each density, the x-y slice of ``log f``
through the L-BFGS optimum with the components, the multistart paths and
every solver's optimum marked.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from pathlib import Path

import jax
import numpy as np
from tqdm.auto import tqdm

from catgrasp_jax.geometry import wrap_angle
from catgrasp_jax.objective import DENSITIES, ObjectiveConfig, Scene, resolve_task, task_mixture
from catgrasp_jax.optimize import SOLVERS, Bounds, MultistartResult, SolverOptions, solve
from catgrasp_jax.testing.synthetic import synthetic_scenes

__all__ = ["LandscapeRow", "format_table", "run_landscape"]


@dataclass(frozen=True)
class LandscapeRow:
    """One (density, solver) result of the landscape study."""

    density: str
    solver: str
    log_objective: float
    pose: np.ndarray
    evals: int
    seconds: float
    compile_seconds: float


def _timed(
    scene: Scene, config: ObjectiveConfig, task: str, solver: str, bounds: Bounds, options: SolverOptions
) -> tuple[MultistartResult, float, float]:
    """Solve twice (JAX solvers) or warm up with a 2-evaluation run (Nelder-Mead); return run and compile s."""
    warm = dataclasses.replace(options, nm_maxiter=1, nm_maxfev=2) if solver == "nelder_mead" else options
    start = time.perf_counter()
    jax.block_until_ready(solve(scene, config, task, solver=solver, bounds=bounds, options=warm))
    first = time.perf_counter() - start
    start = time.perf_counter()
    result = jax.block_until_ready(solve(scene, config, task, solver=solver, bounds=bounds, options=options))
    again = time.perf_counter() - start
    return result, again, max(first - (0.0 if solver == "nelder_mead" else again), 0.0)


def format_table(rows: list[LandscapeRow]) -> str:
    """A fixed-width table of the study's results (positions in mm, angles in degrees)."""
    head = (
        f"{'density':<11} {'solver':<12} {'log f':>9} {'x mm':>7} {'y mm':>7} {'z mm':>7} "
        f"{'αx °':>7} {'αy °':>7} {'αz °':>7} {'evals':>6} {'run s':>7} {'compile s':>9}"
    )
    lines = [head, "-" * len(head)]
    for r in rows:
        pos = r.pose[:3] * 1000.0
        ang = np.rad2deg(np.asarray(wrap_angle(r.pose[3:])))
        lines.append(
            f"{r.density:<11} {r.solver:<12} {r.log_objective:>9.4f} {pos[0]:>7.1f} {pos[1]:>7.1f} {pos[2]:>7.1f} "
            f"{ang[0]:>7.1f} {ang[1]:>7.1f} {ang[2]:>7.1f} {r.evals:>6d} {r.seconds:>7.3f} {r.compile_seconds:>9.2f}"
        )
    return "\n".join(lines)


def run_landscape(
    out_dir: str | Path = "out/landscape",
    seed: int = 0,
    task: str = "top",
    z_min: float = 0.05,
    quick: bool = False,
    show_progress: bool = True,
) -> tuple[list[LandscapeRow], Path]:
    """Run the study; return its rows and the PNG's path.

    Args:
      out_dir: where ``landscape.png`` and ``landscape.txt`` go (created).
      seed: the synthetic scene's seed.
      task: ``"top"``, ``"side"`` or ``"handle"``.
      z_min: table bound on the palm height (m); the paper's robot used 50 mm (§6.2).
      quick: coarser picture (for tests).
      show_progress: a progress bar over the density x solver runs.
    """
    from catgrasp_jax.plots.files import new_figure
    from catgrasp_jax.plots.landscape import landscape_slice, plot_slice

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    scene = jax.tree.map(lambda a: a[0], synthetic_scenes(1, seed=seed))
    label = resolve_task(scene, task)
    bounds = Bounds.table(z_min)
    options = SolverOptions(history=True)
    rows: list[LandscapeRow] = []
    results: dict[tuple[str, str], MultistartResult] = {}
    combos = [(d, s) for d in DENSITIES for s in SOLVERS]
    for density, solver in tqdm(combos, desc="landscape: density x solver", disable=not show_progress):
        config = ObjectiveConfig(density=density)
        result, seconds, compile_s = _timed(scene, config, task, solver, bounds, options)
        results[(density, solver)] = result
        rows.append(
            LandscapeRow(
                density,
                solver,
                float(result.log_objective),
                np.asarray(result.pose),
                int(np.sum(result.num_evals)),
                seconds,
                compile_s,
            )
        )

    fig = new_figure(figsize=(6.2 * len(DENSITIES), 5.2))
    axes = fig.subplots(1, len(DENSITIES))
    resolution = 41 if quick else 121
    for ax, density in zip(axes, DENSITIES, strict=True):
        config = ObjectiveConfig(density=density)
        best = results[(density, "lbfgs")]
        a, b, values = landscape_slice(scene, config, label, best.pose, (0, 1), (0.07, 0.07), resolution)
        mix = task_mixture(scene, config, label)
        components = np.asarray(mix.means)[np.asarray(mix.active)]
        valid = np.asarray(best.start_valid)
        paths = {
            "L-BFGS": [p for p, ok in zip(np.asarray(best.path), valid, strict=True) if ok],
            "Nelder-Mead": [
                p for p, ok in zip(np.asarray(results[(density, "nelder_mead")].path), valid, strict=True) if ok
            ],
        }
        markers = {f"{s} optimum": results[(density, s)].pose for s in ("lbfgs", "nelder_mead", "adam")}
        plot_slice(
            ax,
            a,
            b,
            values,
            (0, 1),
            components,
            markers,
            paths,
            title=f"{density}: log f, x-y slice through the L-BFGS optimum (task {task})",
        )
    fig.suptitle(f"catgrasp landscape: synthetic mug scene (seed {seed}), 7 training models, multistart from each")
    fig.tight_layout()
    png = out / "landscape.png"
    fig.savefig(png, dpi=80 if quick else 110)
    (out / "landscape.txt").write_text(format_table(rows) + "\n")
    return rows, png
