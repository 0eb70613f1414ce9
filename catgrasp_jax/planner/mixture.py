"""Stage 2 of the planner: the Eq. 2 mixture of each observed cloud (paper §3.2).

Components X_ik = T_i ∘ θ_ik with weights ψ(q_ik)·φ(ε_i, σ_i): model i's demonstrations θ_ik mapped
to the world through the cloud's registration T_i. Σ_ik is the diagonal of Eq. 6 from training; its
position block is rotated into the world by T_i's rotation and kept diagonal (``diag(R Σ_pos Rᵀ)``,
exact for the upright registrations' yaw-only rotations up to the dropped x-y covariance); the angle
block is used as trained, as in the paper.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import numpy as np

from catgrasp_jax.category_model import CategoryModel
from catgrasp_jax.errors import CatgraspInputError
from catgrasp_jax.geometry import compose_poses, euler_to_matrix
from catgrasp_jax.objective import ObjectiveConfig, Scene, log_phi, make_scene
from catgrasp_jax.perception.registration import Fit

__all__ = ["Mixtures", "build_mixtures", "build_scene_for", "build_scenes_for", "fit_weights"]


class Mixtures(NamedTuple):
    """The mixtures of S clouds.

    Attributes:
      scenes: one batched ``objective.Scene`` (S, M, K, ...). spreads: (S, M, K) the demonstrations'
        finger spreads [rad]. fit_weights: (S, M) φ_i of every cloud's registrations, normalised per
        cloud (Eq. 4). objective: the Eq. 2 settings they were weighted with.
    """

    scenes: Scene
    spreads: np.ndarray
    fit_weights: np.ndarray
    objective: ObjectiveConfig


def build_mixtures(model: CategoryModel, all_fits: list[list[Fit]], objective: ObjectiveConfig) -> Mixtures:
    """The mixtures of S clouds registered as ``all_fits`` (S lists of M fits) and their φ weights."""
    scenes, spreads = build_scenes_for(model, all_fits)
    return Mixtures(scenes, spreads, fit_weights(scenes, objective), objective)


def fit_weights(scenes: Scene, objective: ObjectiveConfig) -> np.ndarray:
    """φ_i (Eq. 4) of every cloud's registrations, normalised to sum 1 per cloud: (S, M)."""
    logw = np.asarray(
        log_phi(np.asarray(scenes.fit_error), np.asarray(scenes.fit_std), objective.lambda_eps, objective.fit_weight),
        dtype=np.float64,
    )
    w = np.exp(logw - logw.max(axis=-1, keepdims=True))
    return w / w.sum(axis=-1, keepdims=True)


def build_scene_for(model: CategoryModel, fits: list[Fit]):
    """The Eq. 2 ``Scene`` of one observed cloud: components X_ik = T_i ∘ θ_ik (world), Σ_ik, q_ik, ε_i.

    Returns ``(scene, spreads)`` with spreads (M, K) the demonstrations' finger spreads [rad].
    """
    scenes, spreads = build_scenes_for(model, [fits])
    return jax.tree.map(lambda a: a[0], scenes), spreads[0]


def build_scenes_for(model: CategoryModel, all_fits: list[list[Fit]]):
    """``build_scene_for`` of S clouds at once: one batched ``Scene`` (S, M, K, ...) and spreads (S, M, K).

    The model's demonstrations are laid out once; the registrations compose with them in one call
    (no loop over scenes).
    """
    m = len(model.objects)
    for fits in all_fits:
        if len(fits) != m:
            raise CatgraspInputError(f"{len(fits)} fits for a model of {m} objects")
    per = [[d for d in model.demonstrations if d.object_index == i] for i in range(m)]
    k = max(1, max(len(p) for p in per))
    theta = np.zeros((m, k, 6))
    var = np.ones((m, k, 6))
    q = np.zeros((m, k))
    label = np.zeros((m, k), np.int32)
    mask = np.zeros((m, k), bool)
    spread = np.zeros((m, k))
    for i, demos in enumerate(per):
        for j, d in enumerate(demos):
            theta[i, j], q[i, j], spread[i, j], mask[i, j] = d.theta, d.quality, d.spread, True
            label[i, j] = model.tasks.index(d.task)
            var[i, j] = np.square(d.sigma)
    n = len(all_fits)
    t = np.array([[f.pose for f in fits] for fits in all_fits], dtype=np.float64)  # (S, M, 6)
    means = compose_poses(np.broadcast_to(t[:, :, None], (n, m, k, 6)), np.broadcast_to(theta, (n, m, k, 6)), np)
    # Rotate the position variances by each registration's rotation, keeping the diagonal.
    rot = euler_to_matrix(t[..., 3:], np)  # (S, M, 3, 3)
    var_pos = np.einsum("smij,mkj->smki", rot**2, var[..., :3])
    var = np.concatenate([var_pos, np.broadcast_to(var[..., 3:], (n, m, k, 3))], axis=-1)
    var = np.where(mask[..., None], np.maximum(var, 1e-10), 1.0)
    scene = make_scene(
        means,
        var,
        np.broadcast_to(np.where(mask, q, 0.0), (n, m, k)),
        np.array([[f.epsilon for f in fits] for fits in all_fits]),
        np.array([[f.sigma for f in fits] for fits in all_fits]),
        task=np.broadcast_to(label, (n, m, k)),
        mask=np.broadcast_to(mask, (n, m, k)),
        tasks=model.tasks,
    )
    return scene, np.broadcast_to(spread, (n, m, k)).copy()
