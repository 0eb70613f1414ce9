"""Draw ``docs/architecture.png``: the planner's stages, the module that owns each, and what flows between.

python docs/architecture_figure.py
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
from matplotlib import pyplot as plt  # noqa: E402
from matplotlib.patches import FancyArrowPatch, FancyBboxPatch  # noqa: E402

STAGES = [
    ("1 registration", "perception.fanout\nperception.registration", "T_i\nε_i, σ_i"),
    ("2 mixture", "planner.mixture\nobjective (Eq. 2-5)", "X_ik, Σ_ik\nψ·φ"),
    ("3 multistart", "optimize.solve\n(L-BFGS / Nelder-Mead)", "a pose\nper start"),
    ("4 candidates", "planner.candidates\nsim.clearance\nsim.category", "checked,\nstability"),
    ("5 choice", "planner.choice\nplanner.record", "Plan"),
]
OFFLINE = [
    ("objects", "objects (procedural)\nobjects.mesh_import"),
    ("training", "training.train\n(demonstrations, Eq. 6)"),
    ("model", "training.store\nCategoryModel"),
]


def box(ax, x, y, w, h, title, body, color):
    ax.add_patch(FancyBboxPatch((x, y), w, h, boxstyle="round,pad=0.02", fc=color, ec="0.3", lw=1.0))
    ax.text(x + w / 2, y + h * 0.72, title, ha="center", va="center", fontsize=10, weight="bold")
    ax.text(x + w / 2, y + h * 0.32, body, ha="center", va="center", fontsize=7.5, family="monospace")


def arrow(ax, a, b, label=""):
    ax.add_patch(FancyArrowPatch(a, b, arrowstyle="-|>", mutation_scale=12, lw=1.0, color="0.25"))
    if label:
        ax.text(
            (a[0] + b[0]) / 2, (a[1] + b[1]) / 2 + 0.08, label, ha="center", va="bottom", fontsize=6.5, style="italic"
        )


def main(out: Path = Path(__file__).with_name("architecture.png")) -> Path:
    fig, ax = plt.subplots(figsize=(14, 4.6))
    ax.set_xlim(-0.2, 14.0)
    ax.set_ylim(-0.2, 4.6)
    ax.axis("off")
    w, h, gap = 2.1, 1.1, 0.75
    y = 2.9
    ax.text(-0.1, 4.35, "online: planner.pipeline.plan_batch (plan = plan_batch of one cloud)", fontsize=9)
    xs = [0.2 + k * (w + gap) for k in range(len(STAGES))]
    for x, (title, body, _) in zip(xs, STAGES, strict=True):
        box(ax, x, y, w, h, title, body, "#dbe9f6")
    for k in range(len(STAGES) - 1):
        arrow(ax, (xs[k] + w, y + h / 2), (xs[k + 1], y + h / 2), STAGES[k][2])
    ax.text(xs[-1] + w / 2, y - 0.25, "Plan: pose, spread, rule, status", ha="center", fontsize=7.5)
    ax.text(xs[0] + w / 2, y + h + 0.12, "cloud (N, 3) [m], table removed", ha="center", fontsize=7.5)
    yo = 0.5
    ax.text(-0.1, 1.95, "offline: catgrasp train (one model per category)", fontsize=9)
    xo = [0.2 + k * (w + gap) for k in range(len(OFFLINE))]
    for x, (title, body) in zip(xo, OFFLINE, strict=True):
        box(ax, x, yo, w, h, title, body, "#e6f2df")
    for k in range(len(OFFLINE) - 1):
        arrow(ax, (xo[k] + w, yo + h / 2), (xo[k + 1], yo + h / 2))
    # The model feeds registration (its clouds), the mixture (its demonstrations) and validation (its objects).
    for k, label in ((0, "model clouds"), (1, "θ_ik, Σ_ik, q_ik"), (3, "training objects")):
        start = (xo[-1] + w * (0.2 + 0.3 * (k > 0) + 0.3 * (k > 1)), yo + h)
        end = (xs[k] + w / 2, y)
        arrow(ax, start, end)
        ax.text(
            0.45 * start[0] + 0.55 * end[0],
            0.45 * start[1] + 0.55 * end[1],
            label,
            ha="center",
            fontsize=7,
            style="italic",
            backgroundcolor="white",
        )
    box(ax, xs[4], yo, w, h, "trial", "sim.trial, sim.setup\nsim.mjx_backend / mujoco_backend", "#f6e7d8")
    arrow(ax, (xs[4] + w / 2, yo + h), (xs[3] + w * 0.8, y))
    ax.text(
        0.5 * (xs[4] + w / 2 + xs[3] + w * 0.8),
        0.5 * (yo + h + y),
        "validation trials",
        ha="center",
        fontsize=7,
        style="italic",
        backgroundcolor="white",
    )
    fig.tight_layout()
    fig.savefig(out, dpi=130)
    plt.close(fig)
    return out


if __name__ == "__main__":
    print(main())
