"""A picture of a ``Plan`` (matplotlib, headless): what the planner saw and what it chose.

Left: the observed cloud and the best-fitting registered training models (their clouds at T_i).
Right: the cloud, every candidate palm pose as an approach arrow (+z of the palm, 5 cm) coloured by
its expected stability, the chosen one thick, and the best-single baseline dashed.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from catgrasp_jax.geometry import euler_to_matrix, transform_points  # noqa: E402
from catgrasp_jax.planner import Plan  # noqa: E402
from catgrasp_jax.plots.files import save_figure  # noqa: E402
from catgrasp_jax.training.store import CategoryModel  # noqa: E402

__all__ = ["plot_plan"]


def _arrow(ax, pose: np.ndarray, **kw) -> None:
    rot = np.asarray(euler_to_matrix(np.asarray(pose[3:], dtype=np.float64)))
    start = pose[:3] - 0.05 * rot[:, 2]  # the arrow ends at the palm, pointing along the approach
    ax.quiver(*start, *(0.05 * rot[:, 2]), arrow_length_ratio=0.25, **kw)
    ax.plot(*np.stack([pose[:3] - 0.02 * rot[:, 0], pose[:3] + 0.02 * rot[:, 0]]).T, color=kw.get("color"), lw=1)


def _frame(ax, pts: np.ndarray) -> None:
    c = 0.5 * (pts.max(0) + pts.min(0))
    span = 0.13
    ax.set_xlim(c[0] - span, c[0] + span)
    ax.set_ylim(c[1] - span, c[1] + span)
    ax.set_zlim(0.0, 2 * span)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.view_init(25, -60)


def plot_plan(plan: Plan, cloud: np.ndarray, model: CategoryModel, path: str | Path, models_shown: int = 3) -> Path:
    """Write the plan's PNG to ``path`` and return it."""
    cloud = np.asarray(cloud)
    fig = plt.figure(figsize=(12, 5.5))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    sub = cloud[:: max(1, len(cloud) // 1500)]
    ax.scatter(*sub.T, s=2, color="0.25", label="observed cloud", depthshade=False)
    order = np.argsort(-plan.fit_weights)[:models_shown]
    colours = plt.cm.viridis(np.linspace(0.15, 0.85, len(order)))
    for col, i in zip(colours, order, strict=True):
        pts = np.asarray(transform_points(plan.fits[i].transform, model.clouds[i][::6]))
        ax.scatter(
            *pts.T,
            s=1,
            color=col,
            alpha=0.35,
            label=f"model {i} ({model.objects[i].name}), phi share {plan.fit_weights[i]:.2f}",
        )
    _frame(ax, cloud)
    ax.legend(fontsize=7, loc="upper left")
    ax.set_title("registration to the training models", fontsize=10)

    ax = fig.add_subplot(1, 2, 2, projection="3d")
    ax.scatter(*sub.T, s=2, color="0.45", depthshade=False)
    cmap = plt.cm.RdYlGn
    for k, c in enumerate(plan.candidates):
        stab = 0.5 if np.isnan(c.stability) else c.stability
        _arrow(ax, c.pose, color=cmap(stab), linewidth=3.0 if k == plan.chosen else 1.2)
    _arrow(ax, plan.best_single.pose, color="royalblue", linewidth=1.5, linestyle="--")
    _frame(ax, cloud)
    ax.set_title(
        f"task {plan.task}: {len(plan.candidates)} candidates (colour = expected stability)\n"
        f"chosen thick ({plan.rule}); best single dashed blue",
        fontsize=9,
    )
    return save_figure(fig, path)
