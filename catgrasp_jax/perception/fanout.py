"""Registration of many clouds: each cloud checked, then fanned out over processes or one device program.

``register_many`` is the planner's registration stage (paper §3.1 for every cloud of a batch):
the clouds are checked against the model's object sizes (``check_cloud``), then registered to every
training model's cloud, by ``registration.register_all`` on a pool of spawned CPU processes (their
JAX kept off the GPU), on threads for a few clouds, or by ``registration_jax.register_batch`` in one
device program (upright mode), whose host work per cloud (the check, the down-sampling, the
coverages) goes to the same pool of processes. ``batch.py``'s Ray task uses ``check_cloud`` and ``register_all``
the same way, one cloud per task.
"""

from __future__ import annotations

import dataclasses
import os
import time
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor
from contextlib import ExitStack, contextmanager
from functools import partial
from multiprocessing import get_context
from typing import TYPE_CHECKING

import jax
import numpy as np

from catgrasp_jax.errors import CatgraspInputError
from catgrasp_jax.perception.cloud_io import table_in_cloud, units_that_fit, validate_cloud
from catgrasp_jax.perception.depth import DEPTH_RANGE_M
from catgrasp_jax.perception.registration import Fit, RegistrationParams, register_all
from catgrasp_jax.processes import caller_script_hidden

if TYPE_CHECKING:
    from catgrasp_jax.category_model import CategoryModel

__all__ = [
    "REGISTRATION_DEVICES",
    "WORKER_ENV",
    "check_cloud",
    "check_viewpoint",
    "check_viewpoints",
    "object_size_range",
    "register_chunks",
    "model_params",
    "register_many",
    "registration_pool",
    "resolve_device",
]

#: ``PlannerConfig.registration_device`` values.
REGISTRATION_DEVICES = ("auto", "jax", "numpy")

#: The environment of ``registration_pool``'s spawned workers: JAX on the CPU, one BLAS / OpenMP
#: thread a process, as Ray gives its tasks (the pool is one process a core; on a 2-core CPU the
#: coverages cost the same either way, 8.6-10 ms a cloud: a guard against oversubscribed cores).
WORKER_ENV = {
    "JAX_PLATFORMS": "cpu",
    "XLA_PYTHON_CLIENT_PREALLOCATE": "false",
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
}

_WORKER_MODELS: list[np.ndarray] = []


def _init_worker(clouds: list[np.ndarray]) -> None:
    global _WORKER_MODELS
    jax.config.update("jax_platforms", "cpu")  # registration workers must not claim the GPU
    _WORKER_MODELS = clouds


def _register_one(args: tuple[np.ndarray, RegistrationParams, int, np.ndarray | None]) -> list[Fit]:
    cloud, params, seed, viewpoint = args
    return register_all(cloud, _WORKER_MODELS, params, seed, viewpoint=viewpoint)


def object_size_range(model: CategoryModel) -> tuple[float, float]:
    """The largest extents [m] a view of one of ``model``'s objects can plausibly span: a third of its
    smallest object's largest extent (a partial view) to three times its largest object's."""
    extents = [float(np.max(np.ptp(o.bounds, axis=0))) for o in model.objects]
    return min(extents) / 3.0, 3.0 * max(extents)


def check_cloud(cloud: np.ndarray, model: CategoryModel, source: str = "cloud") -> np.ndarray:
    """``perception.cloud_io.validate_cloud`` against the size of ``model``'s objects (units), and a
    refusal of a cloud that still holds the table (``cloud_io.table_in_cloud``): the planner's input
    check. Returns the (N, 3) finite points [m]."""
    return check_points(cloud, source, object_size_range(model))


def check_points(cloud: np.ndarray, source: str, size_range: tuple[float, float]) -> np.ndarray:
    """``check_cloud`` with the objects' size range given (picklable with ``functools.partial``: the
    check that ``registration_jax.register_batch`` runs in the pool's workers)."""
    points = validate_cloud(cloud, source, size_range=size_range)
    table, share = table_in_cloud(points)
    if table:
        raise CatgraspInputError(
            f"{source}: the cloud still holds the table ({share:.0%} of its points lie on the plane z = 0, "
            "spread wider than the object); remove it first: perception.segment_object, or `catgrasp plan "
            "--segment`"
        )
    return points


def check_viewpoints(viewpoints: list | None, clouds: list) -> list[np.ndarray | None]:
    """One checked camera position (3,) [m, the cloud's table frame] or None per cloud
    (``check_viewpoint``)."""
    if viewpoints is None:
        return [None] * len(clouds)
    if len(viewpoints) != len(clouds):
        raise CatgraspInputError(f"{len(viewpoints)} viewpoints for {len(clouds)} clouds")
    return [None if v is None else check_viewpoint(v, c) for v, c in zip(viewpoints, clouds, strict=True)]


def check_viewpoint(viewpoint, cloud) -> np.ndarray:
    """A camera position (3,) [m] checked against its cloud: where a camera could have been, outside the
    cloud's bounding box (1 cm margin), a depth camera's distance from its centre
    (``perception.depth.DEPTH_RANGE_M``; one that fits in millimetres is refused as such) and above the
    table plane (z > 0). A camera inside the object made the coverage's z-buffer ask for petabytes."""
    v = np.asarray(viewpoint, dtype=float)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise CatgraspInputError(f"a viewpoint must be 3 finite numbers (the camera's position, m), got {v}")
    pts = np.asarray(cloud, dtype=float)
    pts = pts[:, :3] if pts.ndim == 2 and pts.shape[1] >= 3 else np.zeros((0, 3))  # else check_cloud says
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if len(pts) == 0:
        return v
    lo, hi = DEPTH_RANGE_M
    low, high = pts.min(axis=0), pts.max(axis=0)
    distance = float(np.linalg.norm(v - 0.5 * (low + high)))
    where = f"the viewpoint {np.round(v, 4).tolist()} (the camera's position)"
    if np.all(v > low - 0.01) and np.all(v < high + 0.01):
        raise CatgraspInputError(
            f"{where} lies inside the cloud's bounding box: give where the camera was, in the cloud's table "
            f"frame, {lo:g}-{hi:g} m away"
        )
    if not (lo <= distance <= hi):
        units = [name for name, _ in units_that_fit(distance, lo, hi)]
        raise CatgraspInputError(
            f"{where} is {distance:.4g} from the cloud; a depth camera sees from {lo:g}-{hi:g} m"
            + (f": it looks like {' or '.join(units)} (metres are the unit everywhere here)" if units else "")
        )
    if v[2] <= 0.0:
        raise CatgraspInputError(
            f"{where} is below the table plane (z = 0): the cloud's frame is the table frame, z up; the camera "
            "looks down at the table"
        )
    return v


def _use_pool(workers: int, count: int) -> bool:
    """Whether ``count`` clouds go to a process pool of ``workers`` (few clouds: threads instead)."""
    return workers > 1 and count >= 2 * workers


def _workers(workers: int) -> int:
    return workers or min(16, os.cpu_count() or 1)


@contextmanager
def registration_pool(model: CategoryModel, workers: int = 0) -> Iterator[ProcessPoolExecutor]:
    """A pool of ``workers`` spawned registration processes holding ``model``'s clouds, for several
    ``register_many`` calls (``plan_batch``'s chunks) without a new pool for each.

    While it is open the spawned workers' JAX is kept on the CPU (no GPU claimed), their BLAS and
    OpenMP run one thread each (``WORKER_ENV``: the pool is one process a core, and a thread pool of
    a core's count in each of them would put 256 threads on a 16-core host), and the caller's
    ``__main__`` script is hidden from them (``processes.caller_script_hidden``)."""
    saved = {k: os.environ.get(k) for k in WORKER_ENV}
    os.environ.update(WORKER_ENV)
    try:
        with caller_script_hidden():  # workers start at a submit, inside the block
            with ProcessPoolExecutor(
                _workers(workers),
                mp_context=get_context("spawn"),
                initializer=_init_worker,
                initargs=(list(model.clouds),),
            ) as pool:
                yield pool
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def model_params(params: RegistrationParams, model: CategoryModel) -> RegistrationParams:
    """``params`` with what it leaves to the model filled in: ``see_through`` from the model's
    ``info["see_through"]`` (False where the model says nothing)."""
    if params.see_through is None:
        return dataclasses.replace(params, see_through=bool(model.info.get("see_through", False)))
    return params


def register_many(
    clouds: list[np.ndarray],
    model: CategoryModel,
    params: RegistrationParams,
    seed: int = 0,
    workers: int = 0,
    viewpoints: list[np.ndarray | None] | None = None,
    device: str = "auto",
    pool: ProcessPoolExecutor | None = None,
) -> list[list[Fit]]:
    """Register every cloud to every model cloud; several clouds go to a pool of spawned processes.

    Every cloud is checked first (``check_cloud``: shape, units by the objects' size, non-finite rows,
    the table still in it). ``viewpoints``: each cloud's camera position (3,) [m] or None, for the
    fits' coverage (``perception.membership``). ``device``: ``PlannerConfig.registration_device``
    (``REGISTRATION_DEVICES``). ``pool``: an open ``registration_pool`` of this model to use instead
    of starting one (the NumPy registration of many clouds, or the JAX path's host work)."""
    if device not in REGISTRATION_DEVICES:
        raise CatgraspInputError(f"registration device must be auto, jax or numpy, got {device!r}")
    params = model_params(params, model)
    viewpoints = check_viewpoints(viewpoints, clouds)
    device = resolve_device(device, params)
    workers = _workers(workers)
    if device == "jax":
        # The host's work per cloud (the check, the down-sampling, the coverages) on the pool's
        # processes where there is one; the ICP of every cloud and model in one device program.
        from catgrasp_jax.perception.registration_jax import register_batch

        with ExitStack() as stack:
            if pool is None and _use_pool(workers, len(clouds)):
                pool = stack.enter_context(registration_pool(model, workers))
            mapper = map if pool is None else partial(pool.map, chunksize=_chunksize(len(clouds), workers))
            check = partial(check_points, size_range=object_size_range(model))
            return register_batch(clouds, list(model.clouds), params, seed, viewpoints, mapper=mapper, check=check)
    clouds = [check_cloud(c, model, f"cloud {i}" if len(clouds) > 1 else "cloud") for i, c in enumerate(clouds)]
    if pool is None and not _use_pool(workers, len(clouds)):  # few clouds: the models of each on threads
        models = list(model.clouds)
        return [register_all(c, models, params, seed, workers, v) for c, v in zip(clouds, viewpoints, strict=True)]
    jobs = [(c, params, seed, v) for c, v in zip(clouds, viewpoints, strict=True)]
    if pool is not None:
        return list(pool.map(_register_one, jobs, chunksize=4))
    with registration_pool(model, workers) as own:
        return list(own.map(_register_one, jobs, chunksize=4))


def _chunksize(count: int, workers: int) -> int:
    """Clouds per pool task: about four tasks per worker (few round trips, balanced load)."""
    return max(1, count // (4 * workers))


def resolve_device(device: str, params: RegistrationParams) -> str:
    """``"auto"`` -> ``"jax"`` when the default device is an accelerator and the registration upright
    (one cloud too: on one H100 a single cloud's seven models took 0.030 s in the device program
    against 0.124 s for the NumPy path on 16 host threads, ``benchmarks/README.md``), else
    ``"numpy"``; other values unchanged."""
    if device == "auto":
        return "jax" if jax.default_backend() != "cpu" and params.upright else "numpy"
    return device


def register_chunks(
    chunks: list[list[np.ndarray]],
    model: CategoryModel,
    params: RegistrationParams,
    seed: int = 0,
    workers: int = 0,
    viewpoints: list[list[np.ndarray | None] | None] | None = None,
    device: str = "auto",
    pool: ProcessPoolExecutor | None = None,
) -> Iterator[tuple[list[list[Fit]], float]]:
    """``register_many`` of each chunk of clouds in turn, one chunk ahead: while the caller works on
    the chunk just yielded, the next one registers on a background thread (``plan_batch``'s overlap of
    the host's registration with the device's solve and trials).

    Yields ``(fits, seconds)`` per chunk, in order: its fits (one list per cloud) and the seconds its
    registration took. ``device`` is resolved once for all chunks (``resolve_device``), and one
    ``registration_pool`` serves every chunk when they go to processes: ``pool``, an open one of this
    model kept by the caller across calls, or one started here and ended with the generator. Closing
    the generator early waits for the registration in flight, then ends its pool.
    """
    if not chunks:
        return
    viewpoints = [None] * len(chunks) if viewpoints is None else viewpoints
    if len(viewpoints) != len(chunks):
        raise CatgraspInputError(f"{len(viewpoints)} viewpoint lists for {len(chunks)} chunks")
    device = resolve_device(device, params)
    with ExitStack() as stack:
        if pool is None and _use_pool(_workers(workers), max(len(c) for c in chunks)):  # NumPy ICP, or JAX's host work
            pool = stack.enter_context(registration_pool(model, workers))
        ahead = stack.enter_context(ThreadPoolExecutor(1, thread_name_prefix="catgrasp-registration"))

        def job(k: int) -> tuple[list[list[Fit]], float]:
            t0 = time.perf_counter()
            fits = register_many(chunks[k], model, params, seed, workers, viewpoints[k], device, pool)
            return fits, time.perf_counter() - t0

        pending = ahead.submit(job, 0)
        for k in range(len(chunks)):
            done = pending.result()
            if k + 1 < len(chunks):
                pending = ahead.submit(job, k + 1)
            yield done
