"""The best-single baseline of the paper's §4.1: the best-fitting model's grasp of the task."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from catgrasp_jax.category_model import CategoryModel
from catgrasp_jax.geometry import compose_poses
from catgrasp_jax.perception.registration import Fit
from catgrasp_jax.planner.config import check_task

__all__ = ["BestSingle", "best_single", "best_singles"]


class BestSingle(NamedTuple):
    """The §4.1 baseline: the best-fitting model's grasp of the task through its registration."""

    pose: np.ndarray
    spread: float
    model: int
    quality: float


def best_single(model: CategoryModel, fits: list[Fit], task: str) -> BestSingle:
    """The best-fitting model (smallest ε_i) that has a demonstration of ``task``; its best-quality
    demonstration of the task mapped to the world: X = T_i ∘ θ_i (§4.1)."""
    return best_singles(model, [fits], task)[0]


def best_singles(model: CategoryModel, all_fits: list[list[Fit]], task: str) -> list[BestSingle]:
    """``best_single`` of S clouds, the poses composed in one call."""
    check_task(model, task)
    # Per model that has one, its best-quality demonstration of the task (check_task: some model has).
    best = {}
    for d in model.demos_for(task):
        if d.object_index not in best or d.quality > best[d.object_index].quality:
            best[d.object_index] = d
    picks = []
    for fits in all_fits:
        order = np.argsort([f.epsilon for f in fits], kind="stable")
        picks.append(next(int(i) for i in order if int(i) in best))
    t = np.array([fits[i].pose for fits, i in zip(all_fits, picks, strict=True)])
    theta = np.array([best[i].theta for i in picks])
    poses = compose_poses(t, theta, np)
    return [BestSingle(poses[n], float(best[i].spread), i, float(best[i].quality)) for n, i in enumerate(picks)]
