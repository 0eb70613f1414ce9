"""Summaries and pictures of a trained category model (``catgrasp inspect DIR``)."""

from __future__ import annotations

from pathlib import Path

import jax.numpy as jnp
import numpy as np

from catgrasp_jax.category_model import CategoryModel
from catgrasp_jax.plots.files import new_figure
from catgrasp_jax.sim.render import draw_state
from catgrasp_jax.sim.setup import build_setup
from catgrasp_jax.sim.trial import initial_qpos, pose_to_qpos7

__all__ = ["summary_table", "task_tightness", "tightness_table", "write_pictures"]


def summary_table(model: CategoryModel) -> str:
    """One row per demonstration: object, task, theta (mm, deg), q, Eq. 6 sigma (mm, deg), source."""
    head = (
        f"category {model.category}: {len(model.objects)} objects, {len(model.demonstrations)} demonstrations, "
        f"tasks {', '.join(model.tasks)}"
    )
    rows = [
        head,
        "",
        f"{'object':14s} {'task':7s} {'x y z [mm]':>20s} {'ax ay az [deg]':>20s} {'q':>6s} "
        f"{'sigma xyz [mm]':>17s} {'sigma angles [deg]':>19s} source",
    ]
    for d in model.demonstrations:
        t, s = d.theta, d.sigma
        rows.append(
            f"{model.objects[d.object_index].name:14s} {d.task:7s} "
            f"{' '.join(f'{1000 * v:6.1f}' for v in t[:3]):>20s} "
            f"{' '.join(f'{np.rad2deg(v):6.1f}' for v in t[3:]):>20s} "
            f"{d.quality:6.3f} {' '.join(f'{1000 * v:5.1f}' for v in s[:3]):>17s} "
            f"{' '.join(f'{np.rad2deg(v):5.1f}' for v in s[3:]):>19s} {d.source}"
        )
    missing = [
        (o.name, t)
        for k, o in enumerate(model.objects)
        for t in model.tasks
        if not any(d.object_index == k and d.task == t for d in model.demonstrations)
    ]
    if missing:
        rows += ["", "no stable demonstration: " + ", ".join(f"{n} / {t}" for n, t in missing)]
    if model.demonstrations:
        rows += ["", tightness_table(model)]
    return "\n".join(rows)


def task_tightness(model: CategoryModel) -> dict[str, dict[str, np.ndarray | float]]:
    """Per task, the median Eq. 6 sigma per DOF over its demonstrations (m and rad) and the geometric
    mean of the six sigmas in scaled units (mm and degrees): smaller = a tighter grasp (paper §4.1
    observes handle grasps tighter than top grasps)."""
    out = {}
    for task in model.tasks:
        sig = np.array([d.sigma for d in model.demos_for(task)])
        if len(sig) == 0:
            continue
        scaled = np.concatenate([1000.0 * sig[:, :3], np.rad2deg(sig[:, 3:])], axis=1)
        out[task] = {
            "demonstrations": len(sig),
            "median_sigma": np.median(sig, axis=0),
            "geometric_mean_scaled": float(np.exp(np.mean(np.log(np.maximum(scaled, 1e-9))))),
        }
    return out


def tightness_table(model: CategoryModel) -> str:
    """``task_tightness`` as text."""
    rows = [
        f"{'task':7s} {'n':>3s} {'median sigma xyz [mm]':>22s} {'median sigma angles [deg]':>26s} "
        f"{'geo. mean (mm, deg)':>20s}"
    ]
    for task, t in task_tightness(model).items():
        s = t["median_sigma"]
        rows.append(
            f"{task:7s} {t['demonstrations']:3d} {' '.join(f'{1000 * v:6.2f}' for v in s[:3]):>22s} "
            f"{' '.join(f'{np.rad2deg(v):7.2f}' for v in s[3:]):>26s} {t['geometric_mean_scaled']:20.2f}"
        )
    return "\n".join(rows)


def write_pictures(model: CategoryModel, out: str | Path) -> list[Path]:
    """A PNG per training object with the hand (open) at each of its demonstrated grasps."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for k, obj in enumerate(model.objects):
        demos = [d for d in model.demonstrations if d.object_index == k]
        if not demos:
            continue
        setup = build_setup(obj, model.physics, hand=model.hand)
        fig = new_figure(figsize=(4.2 * len(demos), 4.4))
        for j, d in enumerate(demos):
            hand7 = pose_to_qpos7(jnp.asarray(d.theta, jnp.float32))
            obj7 = jnp.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
            qpos = np.asarray(initial_qpos(setup, hand7, obj7, jnp.float32(d.spread)), dtype=float)
            ax = fig.add_subplot(1, len(demos), j + 1, projection="3d")
            draw_state(
                ax,
                setup,
                qpos,
                title=f"{d.task}: q {d.quality:.3f}",
                contacts=False,
                mocap_pose=np.asarray(hand7, dtype=float),
            )
        fig.suptitle(f"{obj.name}: demonstrated grasps (hand open at the grasp pose)")
        fig.tight_layout()
        path = out / f"{obj.name}.png"
        fig.savefig(path, dpi=90)
        paths.append(path)
    return paths
