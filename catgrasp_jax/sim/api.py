"""One entry point for grasp trials: ``run_trials(setup, poses, backend="auto")``."""

from __future__ import annotations

import logging
from collections.abc import Sequence

import jax
import numpy as np

from catgrasp_jax.errors import CatgraspInputError
from catgrasp_jax.names import BACKENDS
from catgrasp_jax.sim.quality import QualityOptions
from catgrasp_jax.sim.setup import TrialSetup
from catgrasp_jax.sim.trial import (
    TrialBatch,
    TrialConfig,
    TrialResult,
    merge_results,
    setup_quality,
    split_by_topology,
    trial_batch,
)

__all__ = ["BACKEND_OPTIONS", "SMALL_BATCH", "available_backends", "resolve_backend", "run_trials"]

_log = logging.getLogger(__name__)

#: The options each back end takes besides the trial's inputs (``run_trials(..., **options)``).
BACKEND_OPTIONS = {
    "mjx": ("max_batch", "fixed_batch"),
    "warp": ("max_batch", "fixed_batch"),
    "mujoco": ("nthread", "chunk", "progress"),
}


def available_backends() -> tuple[str, ...]:
    """The back ends installed here: MJX-JAX and C MuJoCo always, MJX-Warp with ``warp-lang``."""
    from catgrasp_jax.sim.warp_backend import available

    return ("mjx", "mujoco", "warp") if available() else ("mjx", "mujoco")


#: ``"auto"`` on a GPU runs a call of at most this many trials in C MuJoCo on the host's cores: any MJX
#: call costs its 3 800 sequential steps (7.7 s for 256 trials on one H100, ``benchmarks/README.md``,
#: training), while C MuJoCo on that host's 16 threads ran about 52 trials/s (12.2 on one core, 4.3x
#: on 16), so below about 400 trials the host is the faster; a single scene's 3-9 trials take it
#: from seconds to a fraction of one.
SMALL_BATCH = 256


def _gpu_present() -> bool:
    return any(d.platform == "gpu" for d in jax.devices())


def resolve_backend(backend: str = "auto", trials: int | None = None, disturbances: str = "sequential") -> str:
    """``"auto"`` where JAX sees a GPU -> ``"warp"`` (MJX's Warp implementation) where ``warp-lang`` is
    installed and the disturbances are sequential (``TrialConfig.disturbances``; Warp runs no others),
    else ``"mjx"``; without a GPU ``"mujoco"`` (C MuJoCo is far faster on a CPU). With ``trials``
    given, a call of at most ``SMALL_BATCH`` trials -> ``"mujoco"`` on a GPU too.

    Warp over MJX-JAX: on one H200 (JAX 0.11.2, mujoco 3.17.0, warp-lang 1.18.0) a batch of 4 096
    trials of the default schedule ran at 993 trials/s on Warp and 194 on MJX-JAX, the 16 probe
    poses' outcomes all C MuJoCo's (``benchmarks/results/validation_nvidia_h200_first_warp.md``); Warp
    at 2 701 trials/s in calls of 65 536 since (``validation_nvidia_h200.md``)."""
    if backend not in BACKENDS:
        raise CatgraspInputError(f"unknown backend {backend!r}; choose one of {BACKENDS}")
    if backend != "auto":
        return backend
    if not _gpu_present() or (trials is not None and trials <= SMALL_BATCH):
        return "mujoco"
    from catgrasp_jax.sim.warp_backend import available

    return "warp" if disturbances == "sequential" and available() else "mjx"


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
    **options,
) -> TrialResult:
    """Run grasp trials of palm ``poses`` (N, 6) [m, rad] on ``setup`` with the chosen back end.

    Args:
      setup: one compiled setup (``build_setup``), or several; then ``object_index`` (N,) says which
        object each trial grasps (default: all the first). C MuJoCo runs each object's trials in a
        rollout of its own model; MJX and Warp compile one program per collision topology
        (``trial.split_by_topology``): a procedural category's objects batch together in one call,
        imported meshes (each its own topology) take a call and a compile each.
      poses: palm poses in the world frame. object_poses: optional (N, 6) or (6,) object placements
        (default: upright at the origin). spread: finger spread [rad], scalar or (N,) (default 0, the
        fingers side by side). config: the trial's schedule. backend: ``resolve_backend``'s choices.
      mesh: a ``sharding.scene_mesh``: MJX's batch split over its devices (ignored by the C and Warp
        back ends, which run on one).
      quality: the epsilon settings (its friction: the setup's, ``trial.setup_quality``).
      fingers: (N, 3) or (3,) share of the closing command per finger
        (default all 1; 0 keeps a finger open: the negative controls).
      options: the back end's own: ``max_batch``, ``fixed_batch`` (MJX, Warp: the largest batch
        compiled; every call in chunks of exactly this size, ``trial.batch_chunks``),
        ``nthread``, ``chunk``, ``progress`` (C MuJoCo: rollout threads, trials per rollout call, a
        progress bar).

    Returns:
      ``TrialResult`` with leading axis N (NumPy arrays).

    Raises:
      CatgraspInputError: bad inputs (``trial.trial_batch``), an unknown back end or option, or a back end that cannot
        run this call (Warp without warp-lang or with parallel disturbances).
    """
    resolve_backend(backend)  # an unknown back end is refused before the inputs are checked
    batch = trial_batch(setup, poses, object_poses, spread, config, fingers, object_index)
    quality = setup_quality(batch.setups[0], quality)
    # A back end's own options name it; without them "auto" also weighs the call's size.
    which = resolve_backend(backend, None if options else batch.hand7.shape[0], config.disturbances)
    if unknown := sorted(set(options) - set(BACKEND_OPTIONS[which])):
        known = ", ".join(BACKEND_OPTIONS[which])
        raise CatgraspInputError(f"the {which} back end takes no option {', '.join(unknown)}; its options: {known}")
    if which == "mujoco":
        from catgrasp_jax.sim.mujoco_backend import run_batch_mujoco

        return run_batch_mujoco(batch, config, quality, **options)
    if which == "mjx":
        from catgrasp_jax.sim.mjx_backend import run_batch_mjx

        def run(part: TrialBatch) -> TrialResult:
            return run_batch_mjx(part, config, quality, mesh=mesh, **options)
    else:
        from catgrasp_jax.sim.warp_backend import run_batch_warp

        def run(part: TrialBatch) -> TrialResult:
            return run_batch_warp(part, config, quality, **options)

    # One compiled program per collision topology: a category's procedural objects in one call, each
    # imported mesh (its own topology) in a call of its own.
    parts = split_by_topology(batch)
    if len(parts) == 1:
        return run(parts[0][1])
    _log.info("%s: %d trials on %d collision topologies, one program each", which, len(batch.index), len(parts))
    return merge_results(len(batch.index), [(rows, run(part)) for rows, part in parts])
