"""A picture of a ``Plan`` (matplotlib, headless): what the planner saw and what it chose.

Left: the observed cloud and the best-fitting registered training models (their clouds at T_i),
each in its own colour. Right: the cloud; every candidate palm pose as an approach arrow (+z of the
palm, 5 cm) coloured by its expected stability (colour bar); the open hand drawn at the chosen
grasp, and at the best-single baseline (dashed blue) when that is another pose. Both panels keep
equal axes (a level table looks level).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.cm import ScalarMappable
from matplotlib.colors import Normalize
from matplotlib.figure import Figure

from catgrasp_jax.category_model import CategoryModel
from catgrasp_jax.geometry import euler_to_matrix, pose_to_matrix, transform_points
from catgrasp_jax.planner import Plan
from catgrasp_jax.plots.files import new_figure, save_figure
from catgrasp_jax.plots.hand_outline import draw_open_hand
from catgrasp_jax.sim.category import simulated

__all__ = ["plan_figure", "plot_plan"]

#: Two poses closer than this [m] are drawn as one hand (the baseline is then named in the title).
SAME_POSE_M = 0.003
STABILITY_CMAP = "RdYlGn"


def _arrow(ax, pose: np.ndarray, **kw) -> None:
    rot = np.asarray(euler_to_matrix(np.asarray(pose[3:], dtype=np.float64)))
    start = pose[:3] - 0.05 * rot[:, 2]  # the arrow ends at the palm, pointing along the approach
    ax.quiver(*start, *(0.05 * rot[:, 2]), arrow_length_ratio=0.25, **kw)


def _frame(ax, pts: np.ndarray) -> None:
    c = 0.5 * (pts.max(0) + pts.min(0))
    span = 0.13
    ax.set_xlim(c[0] - span, c[0] + span)
    ax.set_ylim(c[1] - span, c[1] + span)
    ax.set_zlim(0.0, 2 * span)
    ax.set_box_aspect((1, 1, 1))  # equal spans and an equal box: metres are metres on every axis
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.view_init(25, -60)


def _plural(n: int, word: str) -> str:
    return f"{n} {word}" + ("" if n == 1 else "s")


def plan_figure(plan: Plan, cloud: np.ndarray, model: CategoryModel, models_shown: int = 3) -> Figure:
    """The plan's figure (module docstring), not yet written."""
    cloud = np.asarray(cloud)
    fig = new_figure(figsize=(13, 5.8))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    sub = cloud[:: max(1, len(cloud) // 1500)]
    ax.scatter(*sub.T, s=3, color="0.15", label="observed cloud", depthshade=False)
    order = np.argsort(-plan.fit_weights)[:models_shown]
    colours = matplotlib.colormaps["tab10"](np.arange(len(order)))
    for col, i in zip(colours, order, strict=True):
        pts = np.asarray(transform_points(plan.fits[i].transform, model.clouds[i][::3]))
        ax.scatter(
            *pts.T,
            s=3,
            color=col,
            alpha=0.7,
            depthshade=False,
            label=f"model {i} ({model.objects[i].name}), phi share {plan.fit_weights[i]:.2f}",
        )
    _frame(ax, cloud)
    ax.legend(fontsize=7, loc="upper left")
    ax.set_title("registration to the training models", fontsize=10)

    ax = fig.add_subplot(1, 2, 2, projection="3d")
    ax.scatter(*sub.T, s=2, color="0.45", depthshade=False)
    cmap, norm = matplotlib.colormaps[STABILITY_CMAP], Normalize(0.0, 1.0)
    sim = simulated(model)
    chosen = plan.candidate
    single = plan.best_single
    same = float(np.linalg.norm(np.asarray(single.pose[:3]) - chosen.pose[:3])) < SAME_POSE_M
    if not same:  # drawn first, so that the chosen grasp lies over it
        draw_open_hand(
            ax, sim.hand_shape(single.spread), np.asarray(pose_to_matrix(single.pose, np)), color="royalblue",
            linewidth=1.4, linestyle="--",
        )  # fmt: skip
    for k, c in enumerate(plan.candidates):
        if k != plan.chosen:  # grey: not validated (lazy validation stopped before it)
            _arrow(ax, c.pose, color="0.6" if np.isnan(c.stability) else cmap(norm(c.stability)), linewidth=1.3)
    stab = 0.5 if np.isnan(chosen.stability) else chosen.stability
    _arrow(ax, chosen.pose, color=cmap(norm(stab)), linewidth=3.0)
    draw_open_hand(
        ax, sim.hand_shape(chosen.spread), np.asarray(pose_to_matrix(chosen.pose, np)), color=cmap(norm(stab)),
        linewidth=2.4,
    )  # fmt: skip
    _frame(ax, cloud)
    bar = fig.colorbar(ScalarMappable(norm, cmap), ax=ax, shrink=0.6, pad=0.1)
    bar.set_label("expected stability (grey: not validated)")
    baseline = "best single: the same pose" if same else "best single: dashed blue hand"
    ax.set_title(
        f"task {plan.task}: {_plural(len(plan.candidates), 'candidate')} (arrows), the chosen one with its open "
        f"hand\nchosen by: {plan.rule}; {baseline}" + ("" if plan.status == "ok" else f"\nREFUSED: {plan.reason}"),
        fontsize=9,
        wrap=True,
    )
    return fig


def plot_plan(plan: Plan, cloud: np.ndarray, model: CategoryModel, path: str | Path, models_shown: int = 3) -> Path:
    """Write the plan's PNG (``plan_figure``) to ``path`` and return it."""
    return save_figure(plan_figure(plan, cloud, model, models_shown), path)
