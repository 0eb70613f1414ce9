"""One entry point for grasp trials: ``run_trials(setup, poses, backend="auto")``."""

from __future__ import annotations

from collections.abc import Sequence

import jax
import numpy as np

from catgrasp_jax.errors import CatgraspInputError
from catgrasp_jax.names import BACKENDS
from catgrasp_jax.sim.quality import QualityOptions
from catgrasp_jax.sim.setup import TrialSetup
from catgrasp_jax.sim.trial import TrialConfig, TrialResult

__all__ = ["available_backends", "resolve_backend", "run_trials"]


def available_backends() -> tuple[str, ...]:
    """The back ends installed here: MJX-JAX and C MuJoCo always, MJX-Warp with ``warp-lang``."""
    from catgrasp_jax.sim.warp_backend import available

    return ("mjx", "mujoco", "warp") if available() else ("mjx", "mujoco")


def resolve_backend(backend: str = "auto") -> str:
    """``"auto"`` -> ``"mjx"`` where JAX sees a GPU, else ``"mujoco"`` (C MuJoCo is far faster on CPU).

    ``"auto"`` never picks ``"warp"``: it is chosen by name until a measurement on a GPU shows it the
    faster (``benchmarks/bench_warp.py``)."""
    if backend not in BACKENDS:
        raise CatgraspInputError(f"unknown backend {backend!r}; choose one of {BACKENDS}")
    if backend != "auto":
        return backend
    return "mjx" if any(d.platform == "gpu" for d in jax.devices()) else "mujoco"


def run_trials(
    setup: TrialSetup | Sequence[TrialSetup],
    poses: np.ndarray,
    object_poses: np.ndarray | None = None,
    spread: np.ndarray | float | None = None,
    config: TrialConfig = TrialConfig(),
    backend: str = "auto",
    object_index: np.ndarray | None = None,
    mesh=None,
    quality: QualityOptions = QualityOptions(),
    fingers: np.ndarray | None = None,
) -> TrialResult:
    """Run grasp trials of palm ``poses`` (N, 6) [m, rad] on ``setup`` with the chosen back end.

    Both back ends take the same trial arguments (``run_trials_mjx`` and ``run_trials_mujoco``):
    several setups (objects of one category) with ``object_index`` (N,) batch over objects (the C back
    end runs each object's trials in its own rollout). ``mesh`` (``sharding.scene_mesh``) splits the
    MJX batch over several devices (ignored by the C and Warp back ends, which run on one).
    """
    which = resolve_backend(backend)
    if which == "mjx":
        from catgrasp_jax.sim.mjx_backend import run_trials_mjx

        return run_trials_mjx(setup, poses, object_poses, spread, config, object_index, quality, fingers, mesh=mesh)
    if which == "warp":
        from catgrasp_jax.sim.warp_backend import run_trials_warp

        return run_trials_warp(setup, poses, object_poses, spread, config, object_index, quality, fingers)
    from catgrasp_jax.sim.mujoco_backend import run_trials_mujoco

    return run_trials_mujoco(setup, poses, object_poses, spread, config, object_index, quality, fingers)
