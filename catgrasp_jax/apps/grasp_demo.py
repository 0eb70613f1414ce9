"""The main job on the embedded default data: plan a grasp for a mug the planner has never seen.

``catgrasp demo`` (``make demo``) loads the shipped default mug model (7 training mugs; package data),
makes a novel mug (generator seed ``200 + seed``, in no training set), places it at a random pose on
the table, renders one noisy Kinect-like view, removes the table, and plans a grasp for the task with
``planner.plan`` (registration to every model, the Eq. 2 mixture, multistart L-BFGS, validation on
the registered models). Then, as the evaluation (the planner never had it), it runs the full grasp
trial of the chosen grasp and of the best-single baseline on the true mug, prints both next to the
plan's candidate table, and writes:

* ``plan.png``: the cloud, the registered models and the candidates (``plan_figure``);
* ``grasp.png`` and ``best_single.png``: the trials on the true mug (start, grasp, end);
* ``plan.json``: the plan's summary with the true-object scores.

The first run compiles the JAX programs (cached on disk by JAX's persistent cache for later runs).
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import NamedTuple

import numpy as np
from tqdm.auto import tqdm

from catgrasp_jax.data import default_model
from catgrasp_jax.experiments.cases import make_case
from catgrasp_jax.experiments.scoring import score_grasps
from catgrasp_jax.objects import make_object
from catgrasp_jax.planner import plan
from catgrasp_jax.plots.plan_figure import plot_plan
from catgrasp_jax.sim.render import render_trial
from catgrasp_jax.sim.setup import build_setup
from catgrasp_jax.sim.trial import OUTCOME_NAMES, TrialConfig

__all__ = ["DemoResult", "run_grasp_demo"]


class DemoResult(NamedTuple):
    """What the demo printed and wrote."""

    text: str
    files: list[Path]
    plan: object
    chosen_score: object
    best_single_score: object


def run_grasp_demo(
    out_dir: str | Path = "out/demo",
    seed: int = 0,
    task: str = "top",
    density: str = "laplace",
    solver: str = "lbfgs",
    quick: bool = False,
    progress: bool = True,
    hand: str | None = None,
) -> DemoResult:
    """Run the demo (module docstring); ``quick`` uses the short trial schedule for the evaluation;
    ``hand``: the shipped mug model of that hand (default the Barrett's), which plans and scores."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    trial = TrialConfig.quick() if quick else TrialConfig()
    bar = tqdm(total=5, desc="demo", disable=not progress, unit="stage")
    t0 = time.perf_counter()
    model = default_model("mug", hand)
    mug = make_object("mug", 200 + int(seed))
    scene = make_case(mug, seed=int(seed), name=mug.name)
    bar.update(1)
    bar.set_postfix_str("planning (the first run compiles)")
    p = plan(scene.cloud, model, task, density=density, solver=solver, viewpoint=scene.camera_position)
    bar.update(1)
    bar.set_postfix_str("scoring on the true mug")
    chosen, single = score_grasps(
        [scene, scene],
        np.stack([p.pose, p.best_single.pose]),
        np.array([p.spread, p.best_single.spread]),
        trial,
        hand=model.hand,
        physics=model.physics,
    )
    bar.update(1)
    files = [plot_plan(p, scene.cloud, model, out / "plan.png")]
    bar.update(1)
    true_scene = build_setup(mug, model.physics, hand=model.hand)
    files.append(render_trial(true_scene, p.pose, out / "grasp.png", p.spread, scene.pose, trial))
    files.append(
        render_trial(true_scene, p.best_single.pose, out / "best_single.png", p.best_single.spread, scene.pose, trial)
    )
    bar.update(1)
    bar.close()
    seconds = time.perf_counter() - t0
    summary = p.to_json()
    summary["true_object"] = {"name": mug.name, "pose": [float(x) for x in scene.pose]}
    summary["score"] = {"outcome": OUTCOME_NAMES[chosen.outcome], "epsilon": chosen.epsilon}
    summary["best_single_score"] = {"outcome": OUTCOME_NAMES[single.outcome], "epsilon": single.epsilon}
    (out / "plan.json").write_text(json.dumps(summary, indent=1))
    files.append(out / "plan.json")
    schedule = (
        "short trial: close, lift, hold, six 0.25 s shakes"
        if quick
        else "full trial: close, lift, hold, six 1 s shakes"
    )
    lines = [
        f"novel mug {mug.name} at x={scene.pose[0]:.3f} y={scene.pose[1]:.3f} m, yaw {scene.pose[5]:.2f} rad; "
        f"{len(scene.cloud)} observed points; task {task}; {density} / {solver}",
        "",
        p.table(),
        "",
        f"chosen by: {p.rule}",
        "timings [s]: " + ", ".join(f"{k} {v:.2f}" for k, v in p.timings.items()),
        "",
        f"on the true mug ({schedule}):",
        f"  {'planned':12} {OUTCOME_NAMES[chosen.outcome]:>9}  epsilon {chosen.epsilon:7.4f}",
        f"  {'best single':12} {OUTCOME_NAMES[single.outcome]:>9}  epsilon {single.epsilon:7.4f}",
        "",
        f"demo finished in {seconds:.1f} s",
    ]
    text = "\n".join(lines)
    (out / "demo.txt").write_text(text + "\n")
    files.append(out / "demo.txt")
    return DemoResult(text, files, p, chosen, single)
