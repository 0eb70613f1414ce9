"""Build the notebooks from the cells below, and optionally execute them in place.

    python notebooks/build_notebooks.py            # write the .ipynb files (no outputs)
    python notebooks/build_notebooks.py --execute  # ... and run them, saving the outputs

The committed notebooks carry their outputs (the pictures).  The test suite
executes them again with ``CATGRASP_NOTEBOOK_SMALL=1`` (coarser grids).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import nbformat
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook

HERE = Path(__file__).resolve().parent

OBJECTIVE = [
    new_markdown_cell(
        "# 01 - The objective: densities, multistart paths, and the effect of s and b\n\n"
        "Nikandrova & Kyrki (2015) choose the grasp that maximises Eq. (2),\n\n"
        "$$f(X) = \\sum_{ik} p(X; X_{ik})\\,\\psi(q_{ik})\\,\\varphi(\\epsilon_i, \\sigma_i),$$\n\n"
        "a mixture over every training model $i$ and demonstrated grasp $k$.  This notebook draws that\n"
        "landscape for the three densities of Eq. (5) on a synthetic mug scene, the paths that L-BFGS and\n"
        "Nelder-Mead take from the paper's starts (one per model), and what the regulariser $s$ (5b) and the\n"
        "Laplace scale $b$ (5c) do.  Units: metres and radians inside, mm and degrees in the plots."
    ),
    new_code_cell(
        "import os\n"
        "import jax\n"
        "import numpy as np\n"
        "import matplotlib.pyplot as plt\n"
        "from catgrasp_jax.objective import ObjectiveConfig, DENSITIES, resolve_task, task_mixture\n"
        "from catgrasp_jax.optimize import solve, SolverOptions, Bounds\n"
        "from catgrasp_jax.synthetic import synthetic_scenes\n"
        "from catgrasp_jax.landscape import landscape_slice, plot_slice\n\n"
        "SMALL = bool(os.environ.get('CATGRASP_NOTEBOOK_SMALL'))\n"
        "RES = 31 if SMALL else 101\n"
        "scene = jax.tree.map(lambda a: a[0], synthetic_scenes(1, seed=3))\n"
        "task = 'side'\n"
        "label = resolve_task(scene, task)\n"
        "mix = task_mixture(scene, ObjectiveConfig(), label)\n"
        "components = np.asarray(mix.means)[np.asarray(mix.active)]\n"
        "print(f'{len(components)} components of task {task!r} from {scene.num_models} training models')\n"
        "print(np.round(components[:, :3] * 1000, 1), '(x, y, z in mm)')"
    ),
    new_markdown_cell(
        "## The three densities\n\n"
        "Each panel is a 2-D slice of $\\log f$ through the L-BFGS optimum (the other four coordinates fixed\n"
        "there).  The Gaussian (5a) is a sum of narrow peaks (its $\\Sigma_{ik}$ come from the covariance\n"
        "exploration, Eq. 6); the regularised Gaussian (5b) widens each by $s$ and merges nearby\n"
        "demonstrations; the Laplace (5c) has fat tails and a kink at every component."
    ),
    new_code_cell(
        "results = {}\n"
        "fig, axes = plt.subplots(2, 3, figsize=(18, 10))\n"
        "for col, density in enumerate(DENSITIES):\n"
        "    cfg = ObjectiveConfig(density=density)\n"
        "    r = solve(scene, cfg, task, options=SolverOptions(history=True))\n"
        "    results[density] = r\n"
        "    for row, dims, half in ((0, (0, 1), (0.06, 0.06)), (1, (0, 5), (0.06, 0.8))):\n"
        "        a, b, v = landscape_slice(scene, cfg, label, r.pose, dims, half, RES)\n"
        "        plot_slice(axes[row, col], a, b, v, dims, components, {'L-BFGS optimum': r.pose},\n"
        "                   title=f'{density}, log f = {float(r.log_objective):.3f}')\n"
        "fig.tight_layout()"
    ),
    new_markdown_cell(
        "## Multistart paths: L-BFGS and Nelder-Mead from the same starts\n\n"
        "One start per training model, at its highest-weight component of the task (paper §3.3); the best\n"
        "result wins.  L-BFGS works on the log objective with a smoothed Laplace kink and finishes with an\n"
        "exact coordinate polish over the kinks; Nelder-Mead (scipy, fminsearch settings, float64) works on\n"
        "the exact objective, as the paper's Matlab did."
    ),
    new_code_cell(
        "fig, axes = plt.subplots(1, 3, figsize=(18, 5))\n"
        "rows = []\n"
        "for ax, density in zip(axes, DENSITIES):\n"
        "    cfg = ObjectiveConfig(density=density)\n"
        "    grad = results[density]\n"
        "    simplex = solve(scene, cfg, task, solver='nelder_mead', options=SolverOptions(history=True))\n"
        "    valid = np.asarray(grad.start_valid)\n"
        "    a, b, v = landscape_slice(scene, cfg, label, grad.pose, (0, 1), (0.06, 0.06), RES)\n"
        "    paths = {'L-BFGS': [p for p, ok in zip(np.asarray(grad.path), valid) if ok],\n"
        "             'Nelder-Mead': [p for p, ok in zip(np.asarray(simplex.path), valid) if ok]}\n"
        "    plot_slice(ax, a, b, v, (0, 1), components,\n"
        "               {'L-BFGS optimum': grad.pose, 'Nelder-Mead optimum': simplex.pose}, paths, title=density)\n"
        "    rows.append((density, float(grad.log_objective), int(grad.num_evals.sum()),\n"
        "                 float(simplex.log_objective), int(simplex.num_evals.sum())))\n"
        "fig.tight_layout()\n"
        "print(f\"{'density':<11} {'L-BFGS log f':>13} {'evals':>6} {'N-M log f':>10} {'evals':>6}\")\n"
        "for d, lf, le, nf, ne in rows:\n"
        "    print(f'{d:<11} {lf:>13.4f} {le:>6d} {nf:>10.4f} {ne:>6d}')"
    ),
    new_markdown_cell(
        "## The effect of s (Gaussian-R) and b (Laplace)\n\n"
        "A small $s$ leaves the narrow Gaussian peaks (local optima, the paper's reason to regularise); a large\n"
        "$s$ merges all components into one hump whose peak tends to the weighted mean of the components.\n"
        "The Laplace scale $b$ does the same for the fat-tailed density.  The paper used $s = b = 50$ in\n"
        "simulation and $700$ on the robot (we read mm and degrees: our defaults are the simulation values)."
    ),
    new_code_cell(
        "fig, axes = plt.subplots(2, 3, figsize=(18, 10))\n"
        "for ax, s_pos in zip(axes[0], (1e-6, 5e-5, 2e-3)):\n"
        "    cfg = ObjectiveConfig(density='gaussian_r', s_pos=s_pos, s_rot=s_pos * 300)\n"
        "    r = solve(scene, cfg, task)\n"
        "    a, b, v = landscape_slice(scene, cfg, label, r.pose, (0, 1), (0.06, 0.06), RES)\n"
        "    plot_slice(ax, a, b, v, (0, 1), components, {'optimum': r.pose},\n"
        "               title=f'gaussian_r, s_pos = {s_pos:g} m² (std {np.sqrt(s_pos)*1000:.0f} mm)')\n"
        "for ax, b_pos in zip(axes[1], (0.005, 0.05, 0.3)):\n"
        "    cfg = ObjectiveConfig(density='laplace', b_pos=b_pos, b_rot=b_pos * 17.45)\n"
        "    r = solve(scene, cfg, task)\n"
        "    a, b, v = landscape_slice(scene, cfg, label, r.pose, (0, 1), (0.06, 0.06), RES)\n"
        "    plot_slice(ax, a, b, v, (0, 1), components, {'optimum': r.pose},\n"
        "               title=f'laplace, b_pos = {b_pos * 1000:g} mm')\n"
        "fig.tight_layout()"
    ),
    new_markdown_cell(
        "## Take-aways\n\n"
        "* In log space the objective stays finite and informative far from every component; the product form\n"
        "  of Eq. (2) underflows in float32 there.\n"
        "* L-BFGS reaches the same optima as the paper's simplex search with a fraction of the evaluations,\n"
        "  and all starts of many scenes run in one `jit(vmap)` call (see `benchmarks/`).\n"
        "* $s$ and $b$ trade precision (stay on one demonstration) against generalisation (merge them)."
    ),
]

NOTEBOOKS = {"01_objective.ipynb": OBJECTIVE}


def build(name: str, cells: list) -> nbformat.NotebookNode:
    nb = new_notebook(cells=cells)
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    nb.metadata["language_info"] = {"name": "python"}
    return nb


def execute(nb: nbformat.NotebookNode, timeout: int = 900) -> nbformat.NotebookNode:
    import os
    import sys

    from nbclient import NotebookClient

    os.environ["PATH"] = os.path.dirname(sys.executable) + os.pathsep + os.environ.get("PATH", "")
    NotebookClient(nb, timeout=timeout, kernel_name="python3", resources={"metadata": {"path": str(HERE)}}).execute()
    return nb


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--execute", action="store_true")
    args = parser.parse_args()
    for name, cells in NOTEBOOKS.items():
        nb = build(name, cells)
        if args.execute:
            execute(nb)
        nbformat.write(nb, HERE / name)
        print(f"wrote {HERE / name}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
