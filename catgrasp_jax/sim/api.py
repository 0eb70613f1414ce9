"""One entry point for grasp trials: ``run_trials(scene, poses, backend="auto")``."""

from __future__ import annotations

from collections.abc import Sequence

import jax
import numpy as np

from catgrasp_jax.errors import CatgraspInputError
from catgrasp_jax.sim.scene import SceneModel
from catgrasp_jax.sim.trial import TrialConfig, TrialResult, merge_results

__all__ = ["available_backends", "resolve_backend", "run_trials"]

BACKENDS = ("auto", "mjx", "mujoco")


def available_backends() -> tuple[str, ...]:
    """Both back ends are always installed; this names them."""
    return ("mjx", "mujoco")


def resolve_backend(backend: str = "auto") -> str:
    """``"auto"`` -> ``"mjx"`` where JAX sees a GPU, else ``"mujoco"`` (C MuJoCo is far faster on CPU)."""
    if backend not in BACKENDS:
        raise CatgraspInputError(f"unknown backend {backend!r}; choose one of {BACKENDS}")
    if backend != "auto":
        return backend
    return "mjx" if any(d.platform == "gpu" for d in jax.devices()) else "mujoco"


def run_trials(
    scene: SceneModel | Sequence[SceneModel],
    poses: np.ndarray,
    object_poses: np.ndarray | None = None,
    spread: np.ndarray | float | None = None,
    config: TrialConfig = TrialConfig(),
    backend: str = "auto",
    object_index: np.ndarray | None = None,
    mesh=None,
) -> TrialResult:
    """Run grasp trials of palm ``poses`` (N, 6) [m, rad] on ``scene`` with the chosen back end.

    Several scenes (objects of one category) with ``object_index`` (N,) batch over objects; the C
    back end then runs each object's trials in its own rollout. ``mesh`` (``sharding.scene_mesh``)
    splits the MJX batch over several devices (ignored by the C back end).
    """
    which = resolve_backend(backend)
    if which == "mjx":
        from catgrasp_jax.sim.mjx_backend import run_trials_mjx

        return run_trials_mjx(scene, poses, object_poses, spread, config, object_index, mesh=mesh)
    from catgrasp_jax.sim.mujoco_backend import run_trials_mujoco

    if isinstance(scene, SceneModel):
        return run_trials_mujoco(scene, poses, object_poses, spread, config)
    scenes = list(scene)
    poses = np.atleast_2d(np.asarray(poses, dtype=float))
    index = np.zeros(len(poses), dtype=int) if object_index is None else np.asarray(object_index)
    spread_all = np.broadcast_to(config.spread if spread is None else spread, (len(poses),))
    obj_all = None if object_poses is None else np.broadcast_to(np.asarray(object_poses, float), (len(poses), 6))
    parts = []
    for k, sc in enumerate(scenes):
        sel = np.flatnonzero(index == k)
        if len(sel):
            res = run_trials_mujoco(sc, poses[sel], None if obj_all is None else obj_all[sel], spread_all[sel], config)
            parts.append((sel, res))
    return merge_results(len(poses), parts)
