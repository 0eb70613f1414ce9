"""Synthetic category scenes: the objective's inputs without physics or perception.

Until the physics, perception and training stages produce real components,
the demo, the benchmarks, the tests and the notebook need scenes that look
like the ones the planner will see.  :func:`synthetic_scenes` draws them from
a documented generative model of a mug category on a table (deterministic
from a seed, vectorised over scenes):

* **Target.**  A mug on the table at ``x ∈ [0.40, 0.70] m``,
  ``y ∈ [-0.20, 0.20] m`` (in front of a robot at the origin), yaw uniform.
* **Training models** (default 7, as the paper's CGDB mug set): radius
  ``r ∈ [0.030, 0.050] m``, height ``h ∈ [0.070, 0.130] m``, handle reach
  ``[0.020, 0.035] m`` -- the range of ordinary mugs.
* **Registration** ``T_i`` (model frame -> world): the target's pose plus
  the error of registering a different shape to a partial view: position
  ``N(0, 5 mm)`` per axis (z ``N(0, 2 mm)``), yaw ``N(0, 8°)``, tilt
  ``N(0, 2°)``.
* **Task grasps** ``θ_ik`` in the model frame (handle along +x), 1-3 per
  model and task, each jittered by ``N(0, 1 cm)`` in position and ``N(0, 5°)``
  per angle:

  - ``top``: palm 2 cm above the rim, approach straight down
    (``αx = π``, so the Euler triples straddle the ±π seam), yaw uniform;
  - ``side``: palm 3 cm from the wall opposite the handle at half height,
    approach horizontal toward the axis (``αx = -π/2, αz = -π/2``);
  - ``handle``: palm 3 cm beyond the handle, approach toward the axis
    (``αx = -π/2, αz = π/2``).

* **Covariances** (Eq. 6): ``Δ`` per DOF as the paper's exploration gives
  for a Barrett hand: positions ``Δ ∈ [5, 30] mm``, angles ``Δ ∈ [5°, 30°]``,
  handle grasps half as wide (the paper found them the tightest);
  ``σ = Δ / 3``.
* **Quality** ``q``: epsilon ``∈ [0.005, 0.15]``, and 3 % of grasps unstable
  (``q = 0``, ψ = 0) as a demonstration that failed re-validation would be.
* **Fit** ``ε_i``: sum over ``n ∈ [500, 1500]`` correspondences of squared
  distances with RMS ``∈ [2, 8] mm`` (``ε ≈ 0.002-0.1 m²``); ``σ_i`` = the
  std of those squared distances (``≈ 0.8-1.5 × RMS²``).

Units: metres and radians.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from catgrasp_jax.geometry import compose_poses
from catgrasp_jax.objective import Scene, validate_scene

__all__ = ["MUG_TASKS", "synthetic_scenes"]

MUG_TASKS = ("top", "side", "handle")


def _model_frame_grasps(
    rng: np.random.Generator,
    shape: tuple[int, ...],
    radius: np.ndarray,
    height: np.ndarray,
    reach: np.ndarray,
    task: int,
) -> np.ndarray:
    """``shape + (6,)`` task grasps in the model frame (before jitter)."""
    seed = np.zeros(shape + (6,))
    if task == 0:  # top
        seed[..., 2] = height + 0.02
        seed[..., 3] = np.pi
        seed[..., 5] = rng.uniform(-np.pi, np.pi, shape)
    elif task == 1:  # side, opposite the handle
        seed[..., 0] = -(radius + 0.03)
        seed[..., 2] = 0.5 * height
        seed[..., 3] = -np.pi / 2
        seed[..., 5] = -np.pi / 2
    else:  # handle
        seed[..., 0] = radius + reach + 0.03
        seed[..., 2] = 0.5 * height
        seed[..., 3] = -np.pi / 2
        seed[..., 5] = np.pi / 2
    return seed


def synthetic_scenes(
    num_scenes: int,
    seed: int = 0,
    num_models: int = 7,
    grasps_per_task: tuple[int, int] = (1, 3),
    unstable_fraction: float = 0.03,
) -> Scene:
    """Draw ``num_scenes`` mug scenes (module doc) as one batched :class:`Scene`.

    Args:
      num_scenes: number of scenes ``N``.
      seed: the same seed gives the same scenes.
      num_models: training models ``M`` per scene.
      grasps_per_task: inclusive range of demonstrated grasps per model and task.
      unstable_fraction: share of grasps with ``q = 0``.

    Returns:
      A scene with ``means (N, M, K, 6)``, ``K = 3 · max grasps``, tasks
      ``("top", "side", "handle")``, padding masked.
    """
    rng = np.random.default_rng(seed)
    n, m = int(num_scenes), int(num_models)
    g_lo, g_hi = grasps_per_task
    k_task = int(g_hi)
    k = len(MUG_TASKS) * k_task

    target = np.zeros((n, 6))
    target[:, 0] = rng.uniform(0.40, 0.70, n)
    target[:, 1] = rng.uniform(-0.20, 0.20, n)
    target[:, 5] = rng.uniform(-np.pi, np.pi, n)

    reg_error = np.zeros((n, m, 6))
    reg_error[..., :2] = rng.normal(0.0, 0.005, (n, m, 2))
    reg_error[..., 2] = rng.normal(0.0, 0.002, (n, m))
    reg_error[..., 3:5] = rng.normal(0.0, np.deg2rad(2.0), (n, m, 2))
    reg_error[..., 5] = rng.normal(0.0, np.deg2rad(8.0), (n, m))
    registration = np.asarray(compose_poses(target[:, None, :], reg_error))  # (n, m, 6)

    radius = rng.uniform(0.030, 0.050, (n, m, 1))
    height = rng.uniform(0.070, 0.130, (n, m, 1))
    reach = rng.uniform(0.020, 0.035, (n, m, 1))

    theta = np.zeros((n, m, k, 6))
    spread = np.zeros((n, m, k, 6))
    labels = np.zeros((n, m, k), np.int32)
    mask = np.zeros((n, m, k), bool)
    counts = rng.integers(g_lo, g_hi + 1, (n, m, len(MUG_TASKS)))
    for t in range(len(MUG_TASKS)):
        cols = slice(t * k_task, (t + 1) * k_task)
        shape = (n, m, k_task)
        theta[:, :, cols] = _model_frame_grasps(rng, shape, radius, height, reach, t)
        delta = np.concatenate(
            [rng.uniform(0.005, 0.030, shape + (3,)), rng.uniform(np.deg2rad(5), np.deg2rad(30), shape + (3,))],
            axis=-1,
        )
        spread[:, :, cols] = delta * (0.5 if MUG_TASKS[t] == "handle" else 1.0)
        labels[:, :, cols] = t
        mask[:, :, cols] = np.arange(k_task) < counts[..., t : t + 1]
    theta[..., :3] += rng.normal(0.0, 0.01, theta[..., :3].shape)
    theta[..., 3:] += rng.normal(0.0, np.deg2rad(5.0), theta[..., 3:].shape)

    means = np.asarray(compose_poses(registration[:, :, None, :], theta))
    variances = (spread / 3.0) ** 2
    quality = rng.uniform(0.005, 0.15, (n, m, k))
    quality[rng.random((n, m, k)) < unstable_fraction] = 0.0

    rms = rng.uniform(0.002, 0.008, (n, m))
    points = rng.integers(500, 1501, (n, m))
    fit_error = points * rms**2
    fit_std = rms**2 * rng.uniform(0.8, 1.5, (n, m))

    means = np.where(mask[..., None], means, 0.0)
    variances = np.where(mask[..., None], variances, 1.0)
    scene = Scene(
        means=jnp.asarray(means, jnp.float32),
        variances=jnp.asarray(variances, jnp.float32),
        quality=jnp.asarray(np.where(mask, quality, 0.0), jnp.float32),
        task=jnp.asarray(labels),
        mask=jnp.asarray(mask),
        fit_error=jnp.asarray(fit_error, jnp.float32),
        fit_std=jnp.asarray(fit_std, jnp.float32),
        tasks=MUG_TASKS,
    )
    validate_scene(scene)
    return scene
