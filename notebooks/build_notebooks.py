"""Build the notebooks from the cells below, and optionally execute them in place.

    python notebooks/build_notebooks.py            # write the .ipynb files (no outputs) to notebooks/out/
    python notebooks/build_notebooks.py --execute  # ... and run them, saving the outputs
    python notebooks/build_notebooks.py --execute --out notebooks   # replace the committed copies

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
        "from catgrasp_jax.testing.synthetic import synthetic_scenes\n"
        "from catgrasp_jax.plots.landscape import landscape_slice, plot_slice\n\n"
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


END_TO_END = [
    new_markdown_cell(
        "# 02 - End to end: train, view, register, plan, validate\n\n"
        "The whole pipeline of the paper (Fig. 1) on the embedded data, with pictures of every stage:\n\n"
        "1. **train** a category model (here a tiny one, to show the offline phase; the planner then uses the\n"
        "   shipped default mug model, made by `catgrasp train --out catgrasp_jax/data/models`);\n"
        "2. **view** a mug that is in no training set, once, with a noisy Kinect-like sensor, and segment it;\n"
        "3. **register** the cloud to every training model (T_i, fit scores);\n"
        "4. **plan**: the Eq. 2 mixture, multistart L-BFGS, validation of the candidates on the registered models;\n"
        "5. **evaluate** on the true mug in simulation (the planner never had it).\n\n"
        "Units: metres and radians."
    ),
    new_code_cell(
        "import os, tempfile\n"
        "import numpy as np\n"
        "import matplotlib.pyplot as plt\n"
        "from IPython.display import Image, display\n"
        "from catgrasp_jax.data import default_model\n"
        "from catgrasp_jax.objects import make_object\n"
        "from catgrasp_jax.sim.trial import TrialConfig, OUTCOME_NAMES\n"
        "from catgrasp_jax.training.train import train_category\n"
        "from catgrasp_jax.training.demonstrations import ExplorationConfig\n"
        "from catgrasp_jax.training.inspect import summary_table, write_pictures\n\n"
        "SMALL = bool(os.environ.get('CATGRASP_NOTEBOOK_SMALL'))\n"
        "QUICK = TrialConfig.quick()  # the short trial schedule, for the notebook's tiny training\n"
        "tiny = train_category('mug', num_objects=1, samples=6 if SMALL else 16, refine=2, config=QUICK,\n"
        "                      exploration=ExplorationConfig(bisections=0), backend='mujoco', progress=False)\n"
        "print(summary_table(tiny))\n"
        "pics = write_pictures(tiny, tempfile.mkdtemp())\n"
        "display(Image(filename=str(pics[0])))"
    ),
    new_markdown_cell(
        "## One view of a novel mug\n\n"
        "`make_case` places the mug on the table, renders one depth view (open3d ray casting with a\n"
        "Kinect noise model) and removes the table plane. Only `scene.cloud` goes to the planner."
    ),
    new_code_cell(
        "from catgrasp_jax.experiments.cases import make_case\n"
        "model = default_model('mug')\n"
        "mug = make_object('mug', 201)\n"
        "scene = make_case(mug, seed=3)\n"
        "fig = plt.figure(figsize=(10, 4))\n"
        "ax = fig.add_subplot(1, 2, 1, projection='3d')\n"
        "m = mug.mesh.copy()\n"
        "from catgrasp_jax.geometry import pose_to_matrix\n"
        "m.apply_transform(np.asarray(pose_to_matrix(scene.pose), dtype=float))\n"
        "ax.plot_trisurf(*m.vertices.T, triangles=m.faces, color='orange', alpha=0.3)\n"
        "ax.set_title(f'true {mug.name} (evaluation only)')\n"
        "ax = fig.add_subplot(1, 2, 2, projection='3d')\n"
        "ax.scatter(*scene.cloud[::3].T, s=1, c=scene.cloud[::3, 2], cmap='viridis')\n"
        "ax.set_title(f'observed cloud: {len(scene.cloud)} points')\n"
        "for a in fig.axes: a.set_box_aspect((1, 1, 1))\n"
        "plt.show()"
    ),
    new_markdown_cell(
        "## Register and plan\n\n"
        "`plan` registers the cloud to the 7 training mugs, builds the components X_ik = T_i ∘ θ_ik with\n"
        "weights ψ(q_ik)·φ(ε_i, σ_i), runs L-BFGS from one start per model, and validates every distinct\n"
        "result in the grasp trial on the three best-fitting registered models."
    ),
    new_code_cell(
        "from catgrasp_jax.planner import plan\n"
        "from catgrasp_jax.plots.plan_figure import plot_plan\n"
        "p = plan(scene.cloud, model, 'side', backend='mujoco')\n"
        "print(p.table())\n"
        "print('chosen by:', p.rule)\n"
        "print('fit weights:', np.round(p.fit_weights, 3))\n"
        "print('timings [s]:', {k: round(v, 3) for k, v in p.timings.items()})\n"
        "png = plot_plan(p, scene.cloud, model, os.path.join(tempfile.mkdtemp(), 'plan.png'))\n"
        "display(Image(filename=str(png)))"
    ),
    new_markdown_cell(
        "## Evaluate on the true mug\n\n"
        "The full trial (close, lift, hold, six 1 s shakes) of the chosen grasp and of the best-single\n"
        "baseline (the best-fitting model's own grasp, §4.1) on the true mug at its true pose."
    ),
    new_code_cell(
        "from catgrasp_jax.experiments.scoring import score_grasps\n"
        "from catgrasp_jax.sim.render import render_trial\n"
        "from catgrasp_jax.sim.setup import build_setup\n"
        "trial = QUICK if SMALL else TrialConfig()\n"
        "ours, single = score_grasps([scene, scene], np.stack([p.pose, p.best_single.pose]),\n"
        "                            np.array([p.spread, p.best_single.spread]), trial)\n"
        "print(f'planned:     {OUTCOME_NAMES[ours.outcome]:>8}  epsilon {ours.epsilon:.4f}')\n"
        "print(f'best single: {OUTCOME_NAMES[single.outcome]:>8}  epsilon {single.epsilon:.4f}')\n"
        "png = render_trial(build_setup(mug), p.pose, os.path.join(tempfile.mkdtemp(), 'grasp.png'), p.spread,\n"
        "                   scene.pose, trial)\n"
        "display(Image(filename=str(png)))"
    ),
]

GRADIENT_VS_SIMPLEX = [
    new_markdown_cell(
        "# 03 - Gradient vs simplex on pipeline scenes\n\n"
        "The paper maximised Eq. 2 with Matlab's `fminsearch` (Nelder-Mead). Here the default is L-BFGS on\n"
        "the log objective, jitted and vmapped over the starts. This notebook compares the two on scenes\n"
        "made by the real pipeline (leave-one-out views of the default mugs, registered to the other six):\n"
        "the objective each reaches, how many evaluations and how much time it takes, and how the best\n"
        "value so far grows with the evaluations."
    ),
    new_code_cell(
        "import os, time\n"
        "import numpy as np\n"
        "import matplotlib.pyplot as plt\n"
        "from catgrasp_jax.data import default_model\n"
        "from catgrasp_jax.experiments.cases import make_case\n"
        "from catgrasp_jax.objective import ObjectiveConfig\n"
        "from catgrasp_jax.optimize import Bounds, SolverOptions, solve\n"
        "from catgrasp_jax.planner import PlannerConfig, build_scene_for, register_many\n\n"
        "SMALL = bool(os.environ.get('CATGRASP_NOTEBOOK_SMALL'))\n"
        "full = default_model('mug')\n"
        "held = range(2) if SMALL else range(len(full.objects))\n"
        "tasks = ['top'] if SMALL else list(full.tasks)\n"
        "cases = []  # (name, task, Scene) with the six other mugs' registrations\n"
        "for i in held:\n"
        "    sub = full.subset([k for k in range(len(full.objects)) if k != i])\n"
        "    view = make_case(full.objects[i], seed=i)\n"
        "    fits = register_many([view.cloud], sub, PlannerConfig().registration, workers=1)[0]\n"
        "    for task in tasks:\n"
        "        if sub.demos_for(task):\n"
        "            cases.append((full.objects[i].name, task, build_scene_for(sub, fits)[0]))\n"
        "print(len(cases), 'pipeline scenes')"
    ),
    new_code_cell(
        "cfg = ObjectiveConfig(density='laplace')\n"
        "bounds = Bounds.table(0.03)\n"
        "rows = []\n"
        "for name, task, sc in cases:\n"
        "    for solver in ('lbfgs', 'nelder_mead'):\n"
        "        solve(sc, cfg, task, solver=solver, bounds=bounds)  # warm-up (compile)\n"
        "        t0 = time.perf_counter()\n"
        "        r = solve(sc, cfg, task, solver=solver, bounds=bounds)\n"
        "        rows.append((name, task, solver, float(r.log_objective), int(np.sum(r.num_evals)),\n"
        "                     time.perf_counter() - t0))\n"
        "print(f\"{'case':8} {'task':7} {'solver':12} {'log f':>8} {'evals':>7} {'ms':>8}\")\n"
        "for row in rows:\n"
        "    print(f'{row[0]:8} {row[1]:7} {row[2]:12} {row[3]:8.3f} {row[4]:7d} {1000 * row[5]:8.1f}')\n"
        "lb = np.array([r[3] for r in rows if r[2] == 'lbfgs'])\n"
        "nm = np.array([r[3] for r in rows if r[2] == 'nelder_mead'])\n"
        "fig, axes = plt.subplots(1, 3, figsize=(15, 4))\n"
        "axes[0].scatter(nm, lb); lo, hi = min(lb.min(), nm.min()), max(lb.max(), nm.max())\n"
        "axes[0].plot([lo, hi], [lo, hi], 'k--', lw=0.8)\n"
        "axes[0].set_xlabel('log f, Nelder-Mead'); axes[0].set_ylabel('log f, L-BFGS')\n"
        "for k, solver in enumerate(('lbfgs', 'nelder_mead')):\n"
        "    axes[1].bar(k, np.median([r[4] for r in rows if r[2] == solver]))\n"
        "    axes[2].bar(k, 1000 * np.median([r[5] for r in rows if r[2] == solver]))\n"
        "for a, label in ((axes[1], 'median evaluations'), (axes[2], 'median time [ms]')):\n"
        "    a.set_xticks([0, 1], ['L-BFGS', 'Nelder-Mead']); a.set_ylabel(label)\n"
        "plt.tight_layout(); plt.show()"
    ),
    new_markdown_cell(
        "## Convergence: the best value so far against the evaluations\n\n"
        "With `SolverOptions(history=True)` both solvers record, per start, the best point so far. Each line\n"
        "is one start (one training model) of the first scene."
    ),
    new_code_cell(
        "name, task, sc = cases[0]\n"
        "fig, ax = plt.subplots(figsize=(7, 4))\n"
        "for solver, colour in (('lbfgs', 'tab:blue'), ('nelder_mead', 'tab:orange')):\n"
        "    r = solve(sc, cfg, task, solver=solver, bounds=bounds, options=SolverOptions(history=True))\n"
        "    for m in np.flatnonzero(np.asarray(r.start_valid)):\n"
        "        ax.plot(np.asarray(r.path_evals)[m], np.asarray(r.path_log_objective)[m], color=colour, lw=1,\n"
        "                label=solver if m == np.flatnonzero(np.asarray(r.start_valid))[0] else None)\n"
        "ax.set_xscale('log'); ax.set_xlabel('evaluations'); ax.set_ylabel('search log f (best so far)')\n"
        "ax.set_title(f'{name}, task {task}: one line per start'); ax.legend()\n"
        "plt.show()"
    ),
    new_markdown_cell(
        "## What the grasp does\n\n"
        "Same objective, different optimum? Where the two solvers end at different poses, the trial on the\n"
        "true mug decides (`catgrasp experiment solvers` runs this over all 21 leave-one-out cases, with\n"
        "validation, and writes `out/experiments/solver_comparison.md`; the committed run is in\n"
        "`benchmarks/results/experiments/`)."
    ),
    new_code_cell(
        "gap = lb - nm\n"
        "print(f'log f (L-BFGS) - log f (Nelder-Mead): median {np.median(gap):.4f}, min {gap.min():.4f}, '\n"
        "      f'max {gap.max():.4f} over {len(gap)} scenes')\n"
        "plt.figure(figsize=(6, 3)); plt.hist(gap, bins=20); plt.xlabel('log f gap (L-BFGS - Nelder-Mead)')\n"
        "plt.ylabel('scenes'); plt.show()"
    ),
]

ON_A_ROBOT = [
    new_markdown_cell(
        "# 04 - On a robot: a depth image and a camera pose in, a base-frame grasp out\n\n"
        "The paper's system (§6.1-6.2) took one Kinect snapshot, mapped it into the robot's frame by the\n"
        "hand-eye calibration, found the table and planned a grasp the arm could reach. Here the same\n"
        "from files a robot cell has: a 16-bit depth PNG in millimetres, the camera's intrinsics as JSON and\n"
        "the camera-to-base transform. The files are made first from a rendered view of a mug that is in\n"
        "no training set (on a robot, the camera driver and the calibration write them)."
    ),
    new_code_cell(
        "import json\n"
        "from pathlib import Path\n"
        "import numpy as np\n"
        "import matplotlib.pyplot as plt\n"
        "from PIL import Image\n"
        "from IPython.display import Image as Show\n"
        "from catgrasp_jax.geometry import pose_to_matrix\n"
        "from catgrasp_jax.objects import make_object\n"
        "from catgrasp_jax.perception import partial_view\n"
        "from catgrasp_jax.perception.camera import kinect_camera\n\n"
        "out = Path('out/robot_example'); out.mkdir(parents=True, exist_ok=True)\n"
        "camera = kinect_camera(target=np.array([0.0, 0.0, 0.05]), distance=0.8, elevation_deg=40, azimuth_deg=150)\n"
        "view = partial_view(make_object('mug', 205), np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.5]), camera, seed=5)\n"
        "# the robot's base: 55 cm from the mug, turned 0.3 rad, its origin 2 cm below the table top\n"
        "base_from_table = np.asarray(pose_to_matrix(np.array([0.55, -0.1, 0.02, 0.0, 0.0, 0.3]), np))\n"
        "Image.fromarray(np.round(view.depth * 1000).astype(np.uint16)).save(out / 'depth.png')\n"
        "(out / 'camera.json').write_text(json.dumps({'fx': camera.fx, 'fy': camera.fy, 'cx': camera.cx,\n"
        "    'cy': camera.cy, 'width': camera.width, 'height': camera.height, 'depth_scale': 0.001}))\n"
        "(out / 'camera_to_base.json').write_text(json.dumps((base_from_table @ camera.pose).tolist()))\n"
        "print(sorted(p.name for p in out.iterdir()))"
    ),
    new_markdown_cell("## The inputs, read as a user reads them"),
    new_code_cell(
        "from catgrasp_jax.perception.depth import load_depth, load_intrinsics\n"
        "from catgrasp_jax.robot.frames import load_transform\n\n"
        "depth = load_depth(out / 'depth.png')  # uint16, millimetres\n"
        "intrinsics = load_intrinsics(out / 'camera.json')\n"
        "camera_to_base = load_transform(out / 'camera_to_base.json')\n"
        "print(depth.dtype, depth.shape, intrinsics)\n"
        "plt.figure(figsize=(6, 4.5)); plt.imshow(np.where(depth > 0, depth, np.nan), cmap='viridis')\n"
        "plt.colorbar(label='depth [mm]'); plt.title('the depth image'); plt.axis('off'); plt.show()"
    ),
    new_markdown_cell(
        "## Plan\n\n"
        "`plan_robot` finds the table plane in the camera frame, segments the mug, derives the table frame\n"
        "(z along the table's normal, origin under the mug, x along the base's x) and plans there; the\n"
        "answer is mapped into the base frame. The workspace here is a box the arm reaches and an approach\n"
        "cone of 60 deg around straight down; both bound the search, and the open hand is checked along\n"
        "the last 10 cm of the approach."
    ),
    new_code_cell(
        "from catgrasp_jax.data import default_model\n"
        "from catgrasp_jax.robot.planning import plan_robot\n"
        "from catgrasp_jax.workspace import Workspace\n\n"
        "model = default_model('mug')\n"
        "workspace = Workspace.make((0.2, -0.5, 0.0), (0.9, 0.5, 0.6), approach_axis=(0, 0, -1),\n"
        "                           approach_angle=np.deg2rad(60))\n"
        "grasp = plan_robot(model, 'top', camera_to_base, depth=depth, intrinsics=intrinsics, workspace=workspace)\n"
        "print(grasp.status, grasp.reason or '', f'expected stability {grasp.expected_stability:.2f}')\n"
        "for name in ('pre_grasp', 'grasp', 'lift'):\n"
        "    pose = getattr(grasp, name)\n"
        "    print(f'{name:10} position {pose.position.round(4)} m, quaternion xyzw {pose.quaternion.round(4)}')\n"
        "spread, close = np.rad2deg(grasp.spread), np.rad2deg(grasp.close_command)\n"
        "print(f'spread {spread:.0f} deg, close each finger to {close:.0f} deg')\n"
        "print({k: round(v, 3) for k, v in grasp.timings.items()})"
    ),
    new_code_cell(
        "from catgrasp_jax.robot.figure import plot_robot_grasp\n\n"
        "Show(filename=str(plot_robot_grasp(grasp, out / 'grasp.png')))"
    ),
    new_markdown_cell(
        "The base-frame grasp is the table-frame plan mapped through the table's pose in the base; the JSON\n"
        "mirrors `geometry_msgs/PoseStamped` (what a ROS node would publish), without depending on ROS."
    ),
    new_code_cell(
        "by_hand = grasp.table_to_base @ np.asarray(pose_to_matrix(grasp.plan.pose, np))\n"
        "print('max |difference|:', np.abs(by_hand - grasp.grasp.matrix).max())\n"
        "print(json.dumps(grasp.to_json()['grasp']['pose'], indent=1))"
    ),
    new_code_cell(
        "from catgrasp_jax.plots.plan_figure import plot_plan\n\n"
        "Show(filename=str(plot_plan(grasp.plan, grasp.observation.cloud, model, out / 'table_frame.png')))"
    ),
    new_markdown_cell(
        "## The same over HTTP\n\n"
        "`catgrasp serve --model catgrasp_jax/data/models/mug` loads and warms up the model once and answers\n"
        "`POST /plan`. Here it runs in this process on a free port (no warm-up: this kernel has compiled\n"
        "already), and the client sends the depth image as a PNG."
    ),
    new_code_cell(
        "import socket, threading, time\n"
        "import uvicorn\n"
        "from catgrasp_jax.robot.client import PlanClient\n"
        "from catgrasp_jax.robot.service import PlanService, create_app\n\n"
        "with socket.socket() as s:\n"
        "    s.bind(('127.0.0.1', 0)); port = s.getsockname()[1]\n"
        "server = uvicorn.Server(uvicorn.Config(create_app(PlanService({'mug': model}), warm_up=False),\n"
        "                                       host='127.0.0.1', port=port, log_level='warning'))\n"
        "threading.Thread(target=server.run, daemon=True).start()\n"
        "while not server.started:\n"
        "    time.sleep(0.05)\n"
        "client = PlanClient(f'http://127.0.0.1:{port}')\n"
        "print(client.health()['models'])\n"
        "answer = client.plan('mug', 'top', camera_to_base, depth=depth,\n"
        "                     intrinsics=json.loads((out / 'camera.json').read_text()),\n"
        "                     workspace={'min': [0.2, -0.5, 0.0], 'max': [0.9, 0.5, 0.6],\n"
        "                                'approach_axis': [0, 0, -1], 'approach_angle_deg': 60})\n"
        "print(answer['status'], 'same grasp as above:', np.allclose(answer['grasp']['matrix'], grasp.grasp.matrix))\n"
        "server.should_exit = True"
    ),
]

NOTEBOOKS = {
    "01_objective.ipynb": OBJECTIVE,
    "02_end_to_end.ipynb": END_TO_END,
    "03_gradient_vs_simplex.ipynb": GRADIENT_VS_SIMPLEX,
    "04_on_a_robot.ipynb": ON_A_ROBOT,
}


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


#: Where the notebooks go unless ``--out`` says otherwise: an ignored folder, never the committed copies.
DEFAULT_OUT = HERE / "out"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--execute", action="store_true")
    parser.add_argument("--only", help="build just this notebook (file name)")
    parser.add_argument(
        "--out",
        default=str(DEFAULT_OUT),
        help="folder to write the notebooks to (default: notebooks/out, not tracked; "
        "`--out notebooks` replaces the committed copies)",
    )
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for name, cells in NOTEBOOKS.items():
        if args.only and name != args.only:
            continue
        nb = build(name, cells)
        if args.execute:
            execute(nb)
        nbformat.write(nb, out / name)
        print(f"wrote {out / name}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
