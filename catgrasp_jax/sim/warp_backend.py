"""The grasp trial on MJX's Warp implementation (``mjx.put_model(impl="warp")``): a third back end.

MuJoCo Warp runs MuJoCo's pipeline as Warp kernels (CUDA on a GPU; LLVM on the CPU), called from
JAX through MJX's foreign-function interface. It needs ``warp-lang`` (``pip install
'catgrasp-jax[warp]'``); ``available()`` says whether it is installed. The trial is the same as the
other back ends' (``sim.trial``: schedule, controls, read-out, classification, the placement check
that stops colliding trials first), in the shape Warp batches: one ``lax.scan`` over the schedule of
one ``vmap``-ed ``mjx.step`` over the trials, one compiled program per trial configuration and
batch size.

Where it differs from the MJX-JAX back end, and why:

* Warp allocates contacts for the whole batch (``naconmax`` = batch x ``max_contact_points``) and
  lists them with their world's index, not per world: the closed grasp's contacts are gathered into
  each trial's ``max_contact_points`` slots after the step (deepest first is not needed: a world
  rarely has more; any beyond are dropped, as MJX-JAX drops them).
* The objects of a category run in one call of one program: they share their topology, and the
  fields that differ (``mjx_backend.OBJECT_FIELDS``: geom sizes, poses and bounds, body masses and
  inertias) ride with each trial through the ``vmap``, which MuJoCo Warp takes as per-world model
  fields (``geom_aabb`` in its (2, 3) layout). Meshes could not (``geom_dataid`` is not per world):
  objects of different topologies (imported meshes) run one program each (``sim.run_trials`` splits
  the call, ``trial.split_by_topology``; one batch of them here is refused,
  ``trial.check_one_topology``).
* Only sequential disturbances (``TrialConfig.disturbances == "sequential"``): parallel worlds would
  multiply the batch's contact allocation mid-trial.
"""

from __future__ import annotations

import contextlib
import io
import logging
import time

import jax
import jax.numpy as jnp
import numpy as np

with contextlib.redirect_stdout(io.StringIO()):  # mujoco's optional Warp back end prints when absent
    from mujoco import mjx

from catgrasp_jax.device_lock import DEVICE_LOCK
from catgrasp_jax.errors import CatgraspInputError
from catgrasp_jax.sim.mjx_backend import OBJECT_FIELDS, object_fields, open_hand_data, trial_fields, with_controls
from catgrasp_jax.sim.quality import QualityOptions, epsilon_quality, exact_small_epsilon
from catgrasp_jax.sim.setup import TrialSetup
from catgrasp_jax.sim.trial import (
    ContactSet,
    TrialBatch,
    TrialConfig,
    TrialResult,
    batch_chunks,
    classify,
    collision_result,
    contact_readout,
    lock_targets,
    make_schedule,
    merge_results,
    step_controls,
)

__all__ = ["MAX_BATCH", "NJMAX", "available", "run_batch_warp"]

_log = logging.getLogger(__name__)

#: Trials per compiled call for large batches (larger ones run in chunks of this size). On one H100
#: (``benchmarks/bench_validation.py``) a call of 8 192 ran 1 305 trials/s and one of 16 384 1 554,
#: against 993 for 4 096 (an H200); 8 192 holds the planner's 1 000 scenes (about 6 000 trials) in one
#: call. A 32 768-trial call ran out of the H100's memory before the epsilon search ran in chunks
#: (``EPSILON_CHUNK``; not measured on a GPU since); ``PlannerConfig.trial_batch`` sets it.
MAX_BATCH = 8192
#: Constraint rows allocated per world (contacts x 4 pyramidal rows, joint limits, the welds).
NJMAX = 256
#: Trials whose epsilon search runs at once inside a call (``jax.lax.map``'s ``batch_size``): its
#: temporaries are about 0.8 MB a trial, so a call's memory no longer grows with them past this many.
EPSILON_CHUNK = 1024
#: Convex-collision (GJK/EPA) slots per trial: MuJoCo Warp allocates its EPA and multi-contact
#: workspaces for ``naccdmax`` pairs of the whole call, by default ``naconmax`` (batch x
#: ``max_contact_points`` = 48 a trial); a slot is taken only by a pair that penetrates or needs
#: several contacts, from one pool per pair of geom types; about 5 KB a slot here (EPA at 35
#: iterations), 7.5 GiB at 32 768 trials, in Warp's own allocations. ``n``: batch x n slots; a trial
#: whose pairs found the pool empty (MuJoCo Warp's CCD overflow flag, sticky over the trial) runs
#: again with the default allocation, so the results never depend on it. None: MuJoCo Warp's default.
CCD_SLOTS: int | None = None


def available() -> bool:
    """Whether MJX's Warp implementation can run here (``warp-lang`` installed)."""
    try:
        import mujoco.mjx.warp as mjxw
    except ImportError:
        return False
    return bool(getattr(mjxw, "WARP_INSTALLED", False))


def _warp_model(setup: TrialSetup):
    """The setup's Warp model on the device, kept in ``setup.compiled``. Warp's notices are turned off
    (its kernel-cache lines, and the solver's iteration cap, which the trial's 5 Newton iterations
    reach by design: ``sim.setup.PhysicsConfig``); its overflow warnings (contacts or constraint rows
    beyond the allocation) stay on."""

    def build():
        import warp as wp
        from mujoco.mjx.third_party.mujoco_warp import OverflowType

        wp.config.log_level = max(wp.config.log_level, logging.WARNING)  # no kernel-cache lines
        mx = mjx.put_model(setup.model, impl="warp")
        warn = int(OverflowType.ALL & ~(OverflowType.ITERATIONS | OverflowType.LS_ITERATIONS))
        return mx.tree_replace({"opt._impl.warn_overflow": warn})

    return setup.compiled.get_or_build("warp_model", build)


def _gather_contacts(d, n: int, k: int) -> ContactSet:
    """The batch's contact list (``naconmax``, each with its world) as (n, k) slots per trial: dist,
    pos, normal (the frame's first row), geom1, geom2; empty slots have dist 1 and geoms -1."""
    c = d._impl
    total = c.contact__dist.shape[0]
    valid = jnp.arange(total) < c.nacon[0]
    world = jnp.where(valid, c.contact__worldid, n)
    order = jnp.argsort(world, stable=True)
    counts = jnp.bincount(world, length=n + 1)[:n]
    starts = jnp.cumsum(counts) - counts
    idx = order[jnp.clip(starts[:, None] + jnp.arange(k)[None, :], 0, total - 1)]
    used = jnp.arange(k)[None, :] < counts[:, None]
    dist = jnp.where(used, c.contact__dist[idx], 1.0)
    g1 = jnp.where(used, c.contact__geom[idx, 0], -1)
    g2 = jnp.where(used, c.contact__geom[idx, 1], -1)
    return ContactSet(dist, c.contact__pos[idx], c.contact__frame[idx, 0, :], g1, g2)


def _functions(setup: TrialSetup, config: TrialConfig, quality: QualityOptions, n: int, ccd: int | None):
    """(screen, trial) jitted for batches of exactly ``n`` trials and ``ccd`` CCD slots a trial
    (``CCD_SLOTS``), kept in ``setup.compiled``; each also returns the per-trial CCD overflow."""
    key = ("warp_functions", config, quality, n, ccd, EPSILON_CHUNK)
    return setup.compiled.get_or_build(key, lambda: _build_functions(setup, config, quality, n, ccd))


def _object_fields(setups: list[TrialSetup]) -> dict:
    """``mjx_backend.object_fields`` of the setups, ``geom_aabb`` in MuJoCo Warp's (2, 3) layout."""
    objects = object_fields(setups)
    objects["geom_aabb"] = objects["geom_aabb"].reshape(objects["geom_aabb"].shape[:-1] + (2, 3))
    return objects


def _ccd_overflow(d) -> jax.Array:
    """(n,) bool: a convex pair of the trial found no CCD slot at some step (the flag is sticky)."""
    from mujoco.mjx.third_party.mujoco_warp import OverflowType

    return (d._impl.overflow.reshape(d.qpos.shape[0], -1)[:, 0] & int(OverflowType.CCD)) != 0


def _build_functions(setup: TrialSetup, config: TrialConfig, quality: QualityOptions, n: int, ccd: int | None):
    m = setup.model
    sched = make_schedule(setup, config)
    rows = tuple(jnp.asarray(a) for a in (sched.flex, sched.lift, sched.accel, sched.hold))
    close, carried = sched.close_steps, sched.close_steps + sched.lift_steps
    k = int(setup.physics.max_contact_points)
    hand_geoms, object_geoms = jnp.asarray(setup.hand_geoms), jnp.asarray(setup.object_geoms)
    readout = jax.vmap(lambda contacts: contact_readout(hand_geoms, object_geoms, contacts))

    def model_of(mx, fields):
        return mx.tree_replace({f: fields[f] for f in OBJECT_FIELDS})

    def place(mx, fields, hand7, obj7, spread):
        naccdmax = None if ccd is None else n * min(ccd, k)
        d = mjx.make_data(m, impl="warp", naconmax=n * k, naccdmax=naccdmax, njmax=NJMAX)
        return mjx.forward(model_of(mx, fields), open_hand_data(setup, d, hand7, obj7, spread))

    def placed(mx, fields, hand7, obj7, spread):
        d = jax.vmap(place, in_axes=(None, 0, 0, 0, 0))(mx, fields, hand7, obj7, spread)
        return d, readout(_gather_contacts(d, n, k))[3]

    def rollout(mx, fields, d, part, hand7, obj7, spread, fingers, lock):
        def one(d, row, fields, hand7, obj7, spread, fingers, lock):
            c = step_controls(setup, *row, hand7, obj7, spread, fields["mass"], fingers=fingers, lock=lock, xp=jnp)
            return mjx.step(model_of(mx, fields), with_controls(d, c))

        lock_axis = None if lock is None else 0
        step = jax.vmap(one, in_axes=(0, None, 0, 0, 0, 0, 0, lock_axis))

        def body(d, row):
            return step(d, row, fields, hand7, obj7, spread, fingers, lock), None

        return jax.lax.scan(body, d, jax.tree_util.tree_map(lambda x: x[part], rows))[0]

    def screen(mx, objects, index, hand7, obj7, spread):
        d, depth = placed(mx, trial_fields(objects, index), hand7, obj7, spread)
        return depth, _ccd_overflow(d)

    def trial(mx, objects, index, hand7, obj7, spread, fingers):
        fields = trial_fields(objects, index)
        d, depth0 = placed(mx, fields, hand7, obj7, spread)
        qpos0 = d.qpos
        args = (hand7, obj7, spread, fingers)
        d = rollout(mx, fields, d, slice(0, close), *args, None)
        d = jax.vmap(lambda f, d: mjx.forward(model_of(mx, f), d))(fields, d)
        contacts = _gather_contacts(d, n, k)
        pos = contacts.pos
        mask, inward, count, _ = readout(contacts)
        com = d.xipos[:, setup.object_body]
        # In chunks: the epsilon search's temporaries (192 directions x 384 wrenches a trial, about
        # 0.8 MB) would otherwise be held for every trial at once, most of the call's memory.
        eps = jax.lax.map(
            lambda a: epsilon_quality(*a, options=quality),
            (pos, inward, mask, com, fields["max_radius"]),
            batch_size=min(n, EPSILON_CHUNK),
        )
        finite = jnp.all(jnp.isfinite(d.qpos), axis=1) & jnp.all(jnp.isfinite(d.qvel), axis=1)
        lock = lock_targets(setup, d.qpos, xp=jnp)
        d = rollout(mx, fields, d, slice(close, carried), *args, lock)
        qpos_carried = d.qpos
        end = rollout(mx, fields, d, slice(carried, None), *args, lock)
        finite = finite & jnp.all(jnp.isfinite(end.qpos), axis=1) & jnp.all(jnp.isfinite(end.qvel), axis=1)
        res = jax.vmap(lambda *a: classify(setup.palm_qpos, setup.object_qpos, config, *a))(
            qpos0, qpos_carried, end.qpos, depth0, eps, count, finite
        )
        return res, (pos, inward, mask, com), _ccd_overflow(end)

    return jax.jit(screen), jax.jit(trial)


def run_batch_warp(
    batch: TrialBatch,
    config: TrialConfig,
    quality: QualityOptions,
    max_batch: int | None = MAX_BATCH,
    fixed_batch: int | None = None,
) -> TrialResult:
    """The trials of a checked ``batch`` on MJX's Warp implementation (``sim.run_trials(...,
    backend="warp")``); the arguments and the results are ``mjx_backend.run_batch_mjx``'s (no
    ``mesh``: one device).

    The call holds ``device_lock.DEVICE_LOCK``: MuJoCo Warp captures CUDA graphs, which device work
    of another thread (the planner's look-ahead registration) would break.

    Raises:
      CatgraspInputError: ``warp-lang`` is not installed, or parallel disturbances were asked for.
    """
    if not available():
        raise CatgraspInputError("the Warp back end needs warp-lang: pip install 'catgrasp-jax[warp]'")
    if config.disturbances != "sequential":
        raise CatgraspInputError("the Warp back end runs sequential disturbances only (TrialConfig.disturbances)")
    with DEVICE_LOCK:
        return _run_locked(batch, config, quality, max_batch, fixed_batch)


def _run_locked(
    batch: TrialBatch,
    config: TrialConfig,
    quality: QualityOptions,
    max_batch: int | None,
    fixed_batch: int | None,
) -> TrialResult:
    """``run_batch_warp``'s work, under ``DEVICE_LOCK``."""
    setups, index, hand7, obj7, spread, fingers = batch
    n = hand7.shape[0]
    # One program and one model for the category (the objects share their topology and the trial's
    # indices); each trial's object fields (gathered on the device by its object index) ride with it,
    # as MuJoCo Warp's per-world model fields.
    mx = _warp_model(setups[0])
    objects = _object_fields(setups)

    def run(which: int, rows: np.ndarray, *arrays: np.ndarray) -> tuple:
        """Program ``which`` (0: the placement screen, 1: the trial) over ``rows`` in chunks, with
        ``CCD_SLOTS``; the rows whose CCD pool ran dry run again with MuJoCo Warp's default."""

        def calls(rows: np.ndarray, ccd: int | None):
            out = []
            for count, size, take in _chunks(len(rows), max_batch, fixed_batch):
                fn = _functions(setups[0], config, quality, size, ccd)[which]
                res = fn(mx, objects, jnp.asarray(index[rows[take]]), *_device(rows[take], *arrays))
                out.append(jax.tree_util.tree_map(lambda a, count=count: np.asarray(a)[:count], res))
            return jax.tree_util.tree_map(lambda *a: np.concatenate(a), *out)

        *res, over = calls(rows, CCD_SLOTS)
        if CCD_SLOTS is not None and over.any():
            again = np.flatnonzero(over)
            _log.info("Warp: %d of %d trials ran out of CCD slots; run again with the default", len(again), len(rows))
            *redo, _ = calls(rows[again], None)
            for leaf, fixed in zip(jax.tree_util.tree_leaves(res), jax.tree_util.tree_leaves(redo), strict=True):
                leaf[again] = fixed
        return tuple(res)

    t0 = time.perf_counter()
    (depth0,) = run(0, np.arange(n), hand7, obj7, spread)
    hit = depth0 > config.collision_depth
    dead, live = np.flatnonzero(hit), np.flatnonzero(~hit)
    parts = [(dead, collision_result(depth0[hit]))]
    if len(live):
        res, (pos, inward, mask, com) = run(1, live, hand7, obj7, spread, fingers)
        rho = np.asarray(objects["max_radius"])[index[live]]
        res = res._replace(epsilon=exact_small_epsilon(res.epsilon, pos, inward, mask, com, rho, quality))
        parts.append((live, res))
    _log.info("Warp: %d trials in %.2f s", n, time.perf_counter() - t0)
    return merge_results(n, parts)


def _chunks(n: int, max_batch: int | None, fixed_batch: int | None = None):
    """(trials, compiled size, row indices) per chunk of ``trial.batch_chunks`` over ``n`` trials (a
    short chunk padded with its first row repeated)."""
    for start, count, size in batch_chunks(n, max_batch, fixed_batch):
        yield count, size, np.concatenate([np.arange(start, start + count), np.full(size - count, start)])


def _device(rows: np.ndarray, *arrays: np.ndarray) -> tuple[jax.Array, ...]:
    """The rows of each array as float32 device arrays."""
    return tuple(jnp.asarray(a[rows], jnp.float32) for a in arrays)
