"""The upright registration on an accelerator: ``registration``'s 4-DOF ICP in JAX, batched.

``register_batch(clouds, models)`` registers every cloud to every model cloud at once, scenes x models
x yaw hypotheses in one jitted program (``jax.vmap`` over scenes and models, ``lax.fori_loop`` over
the ICP iterations), for the table-top default (``RegistrationParams(upright=True)``): the same
algorithm as ``registration._upright_icp`` and ``register_prepared``:

1. both clouds down-sampled at the category's voxel on the host (``voxel_down_sample``), the ICP
   subset of ``icp_points`` observed points drawn with the same seeded generator (``observe``; in a
   pool's worker processes when ``register_batch`` is given its ``mapper``);
2. coarse: every one of ``yaw_hypotheses`` initial yaws (the model's footprint centred on the cloud's)
   for 6 iterations on the subset; the 3 with the lowest truncated error go on for
   ``icp_iterations``; correspondences bounded at 3 d_max for the first third of each run, then d_max;
3. the fit with the lowest truncated error over every observed point, and its scores.

Nearest neighbours are found by brute force (every subset point against every model point), which
suits a GPU; the NumPy path uses KD-trees and stops an ICP run once it has converged, where this one
runs the fixed count (a converged run stays where it is). The fits agree to float32 rounding
(``tests/test_perception.py``). ``Fit.coverage`` (the membership's second side, a z-buffer over the
few models that can decide the score) is computed on the host (``cloud_coverages``, through the same
``mapper``).
Scenes go to the device ``chunk`` at a time, the last chunk padded, so one program serves any count.

The 6-DOF mode (FPFH + RANSAC) stays with open3d in ``registration``.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array
from scipy.spatial import cKDTree

from catgrasp_jax.device_lock import DEVICE_LOCK
from catgrasp_jax.errors import CatgraspInputError
from catgrasp_jax.geometry import matrix_to_pose
from catgrasp_jax.perception.cloud_io import validate_cloud
from catgrasp_jax.perception.registration import (
    Fit,
    Prepared,
    RegistrationParams,
    add_coverages,
    model_voxel,
    prepare_model,
    voxel_down_sample,
)

__all__ = [
    "POINT_BUCKET",
    "BatchFits",
    "DeviceBatch",
    "cloud_coverages",
    "observe",
    "pad_clouds",
    "prepare_batch",
    "register_batch",
    "register_padded",
]

#: Where padded points sit [m]: far from everything, so that they are never a nearest neighbour.
FAR = 1.0e3
#: Coarse ICP iterations per yaw hypothesis and the hypotheses refined (as ``register_prepared``).
COARSE_ITERATIONS, REFINED = 6, 3

_log = logging.getLogger(__name__)


class BatchFits(NamedTuple):
    """Fits of S clouds to M models (``Fit``'s fields, batched).

    Attributes:
      transform: (S, M, 4, 4) model frame -> world. epsilon, epsilon_mean, sigma, inlier_fraction,
      explained: (S, M), as in ``registration.Fit``.
    """

    transform: Array
    epsilon: Array
    epsilon_mean: Array
    sigma: Array
    inlier_fraction: Array
    explained: Array


def pad_clouds(clouds: list[np.ndarray], size: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(K, P, 3) float32 points padded at ``FAR`` to ``size`` (default: the largest) and (K, P) masks."""
    size = size or max(len(c) for c in clouds)
    points = np.full((len(clouds), size, 3), FAR, dtype=np.float32)
    mask = np.zeros((len(clouds), size), dtype=bool)
    for k, c in enumerate(clouds):
        n = min(len(c), size)
        points[k, :n] = c[:n]
        mask[k, :n] = True
    return points, mask


def _nearest(local: Array, model: Array, model_mask: Array) -> tuple[Array, Array]:
    """Distance (N,) and index (N,) of each point's nearest unmasked model point (brute force)."""
    d2 = jnp.sum((local[:, None, :] - model[None, :, :]) ** 2, axis=-1)
    d2 = jnp.where(model_mask[None, :], d2, jnp.inf)
    idx = jnp.argmin(d2, axis=1)
    return jnp.sqrt(jnp.take_along_axis(d2, idx[:, None], axis=1)[:, 0]), idx


def _to_model(points: Array, yaw: Array, t: Array) -> Array:
    """World points (N, 3) into the model frame of the upright pose (yaw, t = (x, y))."""
    c, s = jnp.cos(yaw), jnp.sin(yaw)
    dx, dy = points[:, 0] - t[0], points[:, 1] - t[1]
    return jnp.stack([c * dx + s * dy, -s * dx + c * dy, points[:, 2]], axis=-1)


def _icp(obs, obs_mask, model, model_mask, yaw, t, d_max, iters: int):
    """One 4-DOF ICP run (``registration._upright_icp`` for one hypothesis), ``iters`` iterations."""
    weight = obs_mask.astype(obs.dtype)
    o_xy = obs[:, :2]

    def body(k, state):
        yaw, t = state
        bound = jnp.where(k < iters // 3, 3.0 * d_max, d_max)
        d, idx = _nearest(_to_model(obs, yaw, t), model, model_mask)
        w = (d < bound) * weight
        cnt = jnp.maximum(w.sum(), 1.0)
        m_xy = model[idx, :2]
        mc = (w[:, None] * m_xy).sum(0) / cnt
        oc = (w[:, None] * o_xy).sum(0) / cnt
        a, b = m_xy - mc, o_xy - oc
        num = jnp.sum(w * (a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]))
        den = jnp.sum(w * (a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1]))
        new_yaw = jnp.arctan2(num, den)
        c, s = jnp.cos(new_yaw), jnp.sin(new_yaw)
        new_t = oc - jnp.stack([c * mc[0] - s * mc[1], s * mc[0] + c * mc[1]])
        keep = w.sum() >= 10
        return jnp.where(keep, new_yaw, yaw), jnp.where(keep, new_t, t)

    return jax.lax.fori_loop(0, iters, body, (yaw, t))


def _truncated(obs, obs_mask, model, model_mask, yaw, t, d_max):
    """Sum of min(d, d_max)^2 over the unmasked observed points, and the distances d (N,)."""
    d, _ = _nearest(_to_model(obs, yaw, t), model, model_mask)
    return jnp.sum(jnp.where(obs_mask, jnp.minimum(d, d_max) ** 2, 0.0)), d


def _register_one(sub, sub_mask, obs, obs_mask, model, model_mask, yaws, d_max, radius, iters: int):
    """One cloud to one model: coarse hypotheses, refined best three, scores. Returns (yaw, t, scores)."""
    centre = jnp.sum(jnp.where(sub_mask[:, None], sub[:, :2], 0.0), 0) / jnp.maximum(sub_mask.sum(), 1)
    offset = jnp.sum(jnp.where(model_mask[:, None], model[:, :2], 0.0), 0) / jnp.maximum(model_mask.sum(), 1)
    c, s = jnp.cos(yaws), jnp.sin(yaws)
    t0 = centre[None] - jnp.stack([c * offset[0] - s * offset[1], s * offset[0] + c * offset[1]], axis=1)
    run = jax.vmap(_icp, in_axes=(None, None, None, None, 0, 0, None, None))
    yaw1, t1 = run(sub, sub_mask, model, model_mask, yaws, t0, d_max, COARSE_ITERATIONS)
    score = jax.vmap(_truncated, in_axes=(None, None, None, None, 0, 0, None))
    coarse, _ = score(sub, sub_mask, model, model_mask, yaw1, t1, d_max)
    best = jnp.argsort(coarse)[:REFINED]
    yaw2, t2 = run(sub, sub_mask, model, model_mask, yaw1[best], t1[best], d_max, iters)
    full, dists = score(obs, obs_mask, model, model_mask, yaw2, t2, d_max)
    k = jnp.argmin(full)
    d = dists[k]
    n = jnp.maximum(obs_mask.sum(), 1)
    sq = jnp.where(obs_mask, jnp.minimum(d, d_max) ** 2, 0.0)
    mean = sq.sum() / n
    sigma = jnp.sqrt(jnp.sum(jnp.where(obs_mask, (sq - mean) ** 2, 0.0)) / n)
    inliers = jnp.sum(obs_mask & (d < d_max)) / n
    explained = jnp.sum(obs_mask & (d < radius)) / n
    return yaw2[k], t2[k], jnp.stack([full[k], mean, sigma, inliers, explained])


@jax.jit
def _batch(sub, sub_mask, obs, obs_mask, models, model_mask, yaws, d_max, radius, iters_arr):
    iters = iters_arr.shape[0]  # static through the array's shape
    per_model = jax.vmap(_register_one, in_axes=(None, None, None, None, 0, 0, None, None, None, None))
    per_scene = jax.vmap(per_model, in_axes=(0, 0, 0, 0, None, None, None, None, None, None))
    return per_scene(sub, sub_mask, obs, obs_mask, models, model_mask, yaws, d_max, radius, iters)


def register_padded(
    sub: Array,
    sub_mask: Array,
    obs: Array,
    obs_mask: Array,
    models: Array,
    model_mask: Array,
    voxel: float,
    params: RegistrationParams = RegistrationParams(),
) -> BatchFits:
    """``register_batch`` on padded device arrays (the compiled program alone, for benchmarks).

    Args:
      sub, sub_mask: (S, n, 3) / (S, n) the ICP subsets; obs, obs_mask: (S, N, 3) / (S, N) the
        down-sampled clouds; models, model_mask: (M, P, 3) / (M, P) the down-sampled model clouds.
      voxel: the category's voxel [m] (``registration.model_voxel``).
    """
    yaws = 2.0 * jnp.pi * jnp.arange(params.yaw_hypotheses, dtype=jnp.float32) / params.yaw_hypotheses
    d_max = jnp.float32(params.icp_factor * voxel)
    radius = jnp.float32(params.coverage_factor * voxel)
    yaw, t, scores = _batch(
        sub, sub_mask, obs, obs_mask, models, model_mask, yaws, d_max, radius, jnp.zeros(params.icp_iterations)
    )
    c, s = jnp.cos(yaw), jnp.sin(yaw)
    transform = jnp.zeros(yaw.shape + (4, 4), jnp.float32)
    transform = transform.at[..., 0, 0].set(c).at[..., 0, 1].set(-s).at[..., 1, 0].set(s).at[..., 1, 1].set(c)
    transform = transform.at[..., 2, 2].set(1.0).at[..., 3, 3].set(1.0)
    transform = transform.at[..., 0, 3].set(t[..., 0]).at[..., 1, 3].set(t[..., 1])
    return BatchFits(transform, *(scores[..., j] for j in range(5)))


def _pad_rows(a: np.ndarray, rows: int) -> np.ndarray:
    """``a`` with its first row repeated up to ``rows`` rows (the last chunk at the compiled shape)."""
    return a if len(a) == rows else np.concatenate([a, np.repeat(a[:1], rows - len(a), axis=0)])


class DeviceBatch(NamedTuple):
    """Clouds and models ready for ``register_padded`` (``prepare_batch``).

    Attributes:
      voxel: the category's voxel [m]. observed: each cloud's down-sampled points (host).
      model_points: each model's down-sampled points (host). models: (points, mask) on the device.
      chunks: per device call, (sub, sub_mask, obs, obs_mask) on the device, the last chunk padded.
    """

    voxel: float
    observed: list[np.ndarray]
    model_points: list[np.ndarray]
    models: tuple[Array, Array]
    chunks: list[tuple[Array, Array, Array, Array]]


#: The observed clouds' padded length is a multiple of this (points): chunks and batches of clouds of
#: nearby sizes share one compiled program.
POINT_BUCKET = 256


def observe(
    cloud: np.ndarray,
    source: str,
    voxel: float,
    params: RegistrationParams,
    seed: int,
    check: Callable[[np.ndarray, str], np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """One cloud's host preparation: checked (``check(cloud, source)``, default ``validate_cloud``),
    down-sampled at the category's ``voxel`` and its ICP subset drawn (``register_prepared``'s seeded
    draw). Returns (points (N, 3), subset (min(N, icp_points), 3)). Runs in a worker process when
    ``register_batch`` is given a pool's ``mapper``."""
    points = check(cloud, source) if check is not None else validate_cloud(cloud, source)
    pts = voxel_down_sample(points, voxel)
    rng = np.random.default_rng([13, int(seed)])  # the subset register_prepared draws
    return pts, pts[rng.choice(len(pts), size=min(len(pts), params.icp_points), replace=False)]


def cloud_coverages(
    row: list[Fit],
    observed: np.ndarray,
    viewpoint: np.ndarray | None,
    model_points: list[np.ndarray],
    voxel: float,
    params: RegistrationParams,
) -> list[Fit]:
    """One cloud's fits with ``registration.add_coverages``'s coverages (the host's KD-tree and z-buffer);
    a worker process's job when ``register_batch`` is given a pool's ``mapper``. The coverage queries
    the observed cloud's tree only: the models go as bare points."""
    models = [Prepared(None, None, m, None) for m in model_points]
    return add_coverages(row, Prepared(None, None, observed, cKDTree(observed)), models, voxel, params, viewpoint)


def prepare_batch(
    clouds: list[np.ndarray],
    models: list[np.ndarray],
    params: RegistrationParams = RegistrationParams(),
    seed: int = 0,
    chunk: int = 128,
    mapper: Callable = map,
    check: Callable[[np.ndarray, str], np.ndarray] | None = None,
) -> DeviceBatch:
    """The host's part of ``register_batch``: ``observe`` every cloud (through ``mapper``, e.g. a
    process pool's ``map``) and down-sample the models at the category's voxel, then pad them into
    ``chunk``-cloud device arrays of one shape (the clouds' length padded to a ``POINT_BUCKET``)."""
    voxel = model_voxel(models, params)
    model_pts = [prepare_model(m, voxel, params, f"model cloud {i}").points for i, m in enumerate(models)]
    sources = [f"cloud {i}" for i in range(len(clouds))] if len(clouds) > 1 else ["cloud"]
    jobs = partial(observe, voxel=voxel, params=params, seed=seed, check=check)
    observed, subsets = (list(x) for x in zip(*mapper(jobs, clouds, sources), strict=True))
    size = -(-max(len(o) for o in observed) // POINT_BUCKET) * POINT_BUCKET
    chunk = max(1, min(chunk, len(clouds)))
    host = []
    for a in range(0, len(clouds), chunk):
        sub, sub_mask = pad_clouds(subsets[a : a + chunk], params.icp_points)
        obs, obs_mask = pad_clouds(observed[a : a + chunk], size)
        host.append(tuple(_pad_rows(x, chunk) for x in (sub, sub_mask, obs, obs_mask)))
    with DEVICE_LOCK:  # the transfers: not beside a Warp trial's graph capture on another thread
        return DeviceBatch(voxel, observed, model_pts, jax.device_put(pad_clouds(model_pts)), jax.device_put(host))


def register_batch(
    clouds: list[np.ndarray],
    models: list[np.ndarray],
    params: RegistrationParams = RegistrationParams(),
    seed: int = 0,
    viewpoints: list[np.ndarray | None] | None = None,
    chunk: int = 128,
    mapper: Callable = map,
    check: Callable[[np.ndarray, str], np.ndarray] | None = None,
) -> list[list[Fit]]:
    """Register every cloud (N_s, 3) [m] to every model cloud (M_i, 3) [m]: ``registration.register_all``
    for many clouds in one device program (module docstring), ``chunk`` clouds per call. Returns one
    list of ``Fit`` per cloud (``seconds``: the batch's wall time shared out); ``viewpoints`` (one
    camera position or None per cloud) for the coverage, as in ``register_all``.

    The host's work per cloud (``observe`` before the device, ``cloud_coverages`` after) goes through
    ``mapper`` (default the built-in ``map``; ``perception.fanout`` passes its process pool's, so that
    16 host cores share it); ``check(cloud, source)`` replaces ``validate_cloud`` (a picklable callable
    for a pool: ``fanout.check_points`` with the model's size range). Every chunk's program is
    dispatched at once, and each chunk's fits go to ``mapper``'s coverages as soon as they are back,
    so that a pool works on them beside the device's next chunks (one H200, 1 000 clouds: the stage
    3.1 -> 1.5 s). The device work (the transfers, the program) holds ``device_lock.DEVICE_LOCK``; the
    host's does not. The stage's split (host preparation, device program, coverages) is logged at INFO."""
    if not params.upright:
        raise CatgraspInputError("register_batch implements the upright mode only; use registration.register_all")
    viewpoints = [None] * len(clouds) if viewpoints is None else list(viewpoints)
    t0 = time.perf_counter()
    batch = prepare_batch(clouds, models, params, seed, chunk, mapper, check)
    voxel, observed, model_pts = batch.voxel, batch.observed, batch.model_points
    t1 = time.perf_counter()
    jobs = partial(cloud_coverages, model_points=model_pts, voxel=voxel, params=params)
    pending, size = [], len(batch.chunks[0][0])
    with DEVICE_LOCK:  # not beside a Warp trial's graph capture on another thread (device_lock)
        parts = [register_padded(*c, *batch.models, voxel, params) for c in batch.chunks]  # all dispatched
        for k, part in enumerate(parts):  # each chunk's coverages start while the device runs the next
            span = slice(k * size, min((k + 1) * size, len(clouds)))
            fits = _fit_rows(BatchFits(*(np.asarray(x, dtype=np.float64) for x in part)), span.stop - span.start)
            pending.append(mapper(jobs, fits, observed[span], viewpoints[span]))  # a pool's map submits now
    t2 = time.perf_counter()
    rows = [row for chunk_rows in pending for row in chunk_rows]
    t3 = time.perf_counter()
    _log.info(
        "registration of %d clouds x %d models: %.2f s (host preparation %.2f s, device program and the "
        "coverages beside it %.2f s, the coverages after it %.2f s)",
        len(clouds),
        len(models),
        t3 - t0,
        t1 - t0,
        t2 - t1,
        t3 - t2,
    )
    seconds = (t3 - t0) / max(1, len(clouds) * len(models))
    return [[f._replace(seconds=seconds) for f in row] for row in rows]


def _fit_rows(fits: BatchFits, count: int) -> list[list[Fit]]:
    """The first ``count`` clouds' fits of one device chunk (host arrays of shape (K, M, ...)) as one
    list of ``Fit`` per cloud (coverage 0 until ``cloud_coverages``)."""
    poses = np.asarray(matrix_to_pose(fits.transform[:count], np), dtype=float)  # (count, M, 6) at once
    return [
        [
            Fit(
                fits.transform[s, m],
                poses[s, m],
                float(fits.epsilon[s, m]),
                float(fits.epsilon_mean[s, m]),
                float(fits.sigma[s, m]),
                float(fits.inlier_fraction[s, m]),
                0.0,
                float(fits.explained[s, m]),
            )
            for m in range(fits.transform.shape[1])
        ]
        for s in range(count)
    ]
