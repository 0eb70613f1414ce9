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
* MuJoCo Warp sizes its buffers for the whole call (constraint rows and CCD workspaces per world,
  one contact pool), and several of its kernels are launched over every allocated row. A first try
  may run with smaller ones (``Allocation``, set by ``CCD_SLOTS``, ``CONSTRAINT_ROWS`` and
  ``CONTACT_SLOTS``); a trial that overflowed them runs again with the defaults, so its result is
  the default allocation's.
* Only sequential disturbances (``TrialConfig.disturbances == "sequential"``): parallel worlds would
  multiply the batch's contact allocation mid-trial.
"""

from __future__ import annotations

import contextlib
import io
import logging
import time
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

with contextlib.redirect_stdout(io.StringIO()):  # mujoco's optional Warp back end prints when absent
    from mujoco import mjx

from catgrasp_jax.device_lock import DEVICE_LOCK
from catgrasp_jax.errors import CatgraspInputError
from catgrasp_jax.sim.mjx_backend import OBJECT_FIELDS, object_fields, open_hand_data, trial_fields, with_controls
from catgrasp_jax.sim.quality import QualityOptions, epsilon_quality
from catgrasp_jax.sim.setup import TrialSetup
from catgrasp_jax.sim.trial import (
    ClosedContacts,
    ContactSet,
    TrialBatch,
    TrialConfig,
    TrialResult,
    batch_chunks,
    classify,
    contact_readout,
    lock_targets,
    make_schedule,
    screened_trials,
    step_controls,
)

__all__ = ["MAX_BATCH", "NJMAX", "PAD_STEPS", "Allocation", "available", "run_batch_warp"]

_log = logging.getLogger(__name__)

#: Trials per compiled call for large batches (larger ones run in chunks of this size). On one H100
#: (``benchmarks/bench_validation.py``, the probe trials of a mug) calls of 16 384 and 32 768 ran
#: 2 037 and 2 324 trials/s with ``PAD_STEPS``; with power-of-two padding 1 305 / 1 554 / 1 703 /
#: 1 784 at 8 192 ... 65 536. 8 192 holds the planner's 1 000 scenes (about 6 000 trials) in one call;
#: ``PlannerConfig.trial_batch`` sets it (a 65 536-trial call fits an H100 since the epsilon search
#: runs in chunks, ``EPSILON_CHUNK``).
MAX_BATCH = 8192
#: Compiled sizes per octave of batch sizes (``trial.padded_batch_size``): a call of n trials runs
#: in a program of at most 1.2 n worlds (the power-of-two buckets of the other back ends: up to 2 n).
#: The placement screen leaves about half of the benchmark's probe trials (17 408 of 32 768), which
#: a power of two padded back to 32 768 (1 703 trials/s on one H100; 2 324 in 20 480 worlds); a
#: program compiles in seconds once MuJoCo Warp's kernels are in its cache.
PAD_STEPS = 4
#: Constraint rows MuJoCo Warp allocates per world by default (contacts x 4 pyramidal rows, joint limits,
#: the welds): the most a probe placement needs (C MuJoCo, the default sets' probes) is 254, all of them
#: colliding placements (screened out before the trial); the held trials peak at 123 on a mug.
NJMAX = 256
#: Trials whose epsilon search runs at once inside a call (``jax.lax.map``'s ``batch_size``): its
#: temporaries are about 0.8 MB a trial, so a call's memory no longer grows with them past this many.
EPSILON_CHUNK = 1024
#: The first try's allocations (each None: the default). A trial that overflows one of them (MuJoCo
#: Warp's sticky per-world overflow flags) runs again with the defaults, so the results never depend
#: on them; what they change is the call's memory and the work of the kernels launched over them.
#:
#: ``CCD_SLOTS``: convex-collision (GJK/EPA) slots per trial. MuJoCo Warp allocates its EPA and
#: multi-contact workspaces for ``naccdmax`` pairs of the whole call, by default ``naconmax``;
#: a slot is taken only by a pair that penetrates or needs several contacts, from one pool per pair
#: of geom types; about 5 KB a slot here (EPA at 35 iterations), 7.5 GiB at 32 768 trials.
CCD_SLOTS: int | None = None
#: ``CONSTRAINT_ROWS``: constraint rows per world (``njmax``; default ``NJMAX``). The solver's
#: per-row kernels are launched over every allocated row of every world.
#:
#: Measured on one H100, 32 768 probe trials (``bench_validation.py --constraint-rows / --contact-slots
#: / --ccd-slots``): 1 703 trials/s by default, 1 727 with 192 rows, 1 717 with 24 contact slots,
#: 1 588 with 128 rows (21 and 31 trials ran again, in calls of their own); on an H200 8 CCD slots
#: 1 766 against 1 768. The kernels over the allocations are not where a step's time goes, so all
#: three stay at the defaults.
CONSTRAINT_ROWS: int | None = None
#: ``CONTACT_SLOTS``: the call's contact pool per trial (``naconmax`` = batch x this; default the
#: setup's ``max_contact_points``). The pool (and the broadphase's candidate list, which shares its
#: size) is shared by the call's worlds: an overflow flags every world, and the whole call runs again.
CONTACT_SLOTS: int | None = None


class Allocation(NamedTuple):
    """MuJoCo Warp's per-call allocations of a compiled trial: CCD slots, constraint rows and contact
    slots per trial (None: MuJoCo Warp's default for CCD)."""

    ccd: int | None
    rows: int
    contacts: int

    @classmethod
    def default(cls, setup: TrialSetup) -> Allocation:
        """MuJoCo Warp's CCD default, ``NJMAX`` rows, the setup's ``max_contact_points`` contacts."""
        return cls(None, NJMAX, int(setup.physics.max_contact_points))

    @classmethod
    def first_try(cls, setup: TrialSetup) -> Allocation:
        """The default with ``CCD_SLOTS``, ``CONSTRAINT_ROWS`` and ``CONTACT_SLOTS`` where set."""
        d = cls.default(setup)
        return cls(
            CCD_SLOTS,
            d.rows if CONSTRAINT_ROWS is None else CONSTRAINT_ROWS,
            d.contacts if CONTACT_SLOTS is None else CONTACT_SLOTS,
        )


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
    reach by design: ``sim.setup.PhysicsConfig``), and so are its printed overflow warnings of the
    allocations a first try may shrink (``Allocation``: constraint rows, CCD slots, the contact pool
    and the broadphase's list): their flags are read after the call instead, and a trial that
    overflows the default allocation too is logged (``_run_locked``). The others stay on."""

    def build():
        import warp as wp
        from mujoco.mjx.third_party.mujoco_warp import OverflowType

        wp.config.log_level = max(wp.config.log_level, logging.WARNING)  # no kernel-cache lines
        mx = mjx.put_model(setup.model, impl="warp")
        warn = int(OverflowType.ALL & ~(OverflowType.ITERATIONS | OverflowType.LS_ITERATIONS | _redo_flags()))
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


def _functions(setup: TrialSetup, config: TrialConfig, quality: QualityOptions, n: int, alloc: Allocation):
    """(screen, trial) jitted for batches of exactly ``n`` trials with MuJoCo Warp's allocations
    ``alloc``, kept in ``setup.compiled``; each also returns the per-trial overflow (``_overflowed``)."""
    key = ("warp_functions", config, quality, n, tuple(alloc), EPSILON_CHUNK)
    return setup.compiled.get_or_build(key, lambda: _build_functions(setup, config, quality, n, alloc))


def _object_fields(setups: list[TrialSetup]) -> dict:
    """``mjx_backend.object_fields`` of the setups, ``geom_aabb`` in MuJoCo Warp's (2, 3) layout."""
    objects = object_fields(setups)
    objects["geom_aabb"] = objects["geom_aabb"].reshape(objects["geom_aabb"].shape[:-1] + (2, 3))
    return objects


def _redo_flags(rows: bool = True) -> int:
    """MuJoCo Warp's overflow flags of the allocations that ``Allocation`` sizes (``rows``: with the
    constraint rows')."""
    from mujoco.mjx.third_party.mujoco_warp import OverflowType as T

    return int(T.CCD | T.NARROWPHASE | T.BROADPHASE | (T.NEFC if rows else T.NONE))


def _overflowed(d, pool: int, rows: bool = True) -> jax.Array:
    """(n,) bool: the trial overflowed an ``Allocation`` (a CCD slot, the call's contact pool of
    ``pool`` or its broadphase list, and with ``rows`` its constraint rows): at some step (the flags
    are sticky; a step sets the pool's), or now (the counts of the pool and the list: ``forward``
    sets no flag for them)."""
    c = d._impl
    flags = (c.overflow.reshape(d.qpos.shape[0], -1)[:, 0] & _redo_flags(rows)) != 0
    return flags | (jnp.max(c.nacon) > pool) | (jnp.max(c.ncollision) > pool)


def _build_functions(setup: TrialSetup, config: TrialConfig, quality: QualityOptions, n: int, alloc: Allocation):
    m = setup.model
    sched = make_schedule(setup, config)
    rows = tuple(jnp.asarray(a) for a in (sched.flex, sched.lift, sched.accel, sched.hold))
    close, carried = sched.close_steps, sched.close_steps + sched.lift_steps
    k = int(setup.physics.max_contact_points)
    hand_geoms, object_geoms = jnp.asarray(setup.hand_geoms), jnp.asarray(setup.object_geoms)
    readout = jax.vmap(lambda contacts: contact_readout(hand_geoms, object_geoms, contacts))

    def model_of(mx, fields):
        return mx.tree_replace({f: fields[f] for f in OBJECT_FIELDS})

    pool = n * alloc.contacts  # the call's contact pool

    def place(mx, fields, hand7, obj7, spread):
        naccdmax = None if alloc.ccd is None else min(n * alloc.ccd, pool)
        d = mjx.make_data(m, impl="warp", naconmax=pool, naccdmax=naccdmax, njmax=alloc.rows)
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
        return depth, _overflowed(d, pool, rows=False)  # the depth is the contacts' alone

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
        lock = lock_targets(setup, d.qpos, fingers, xp=jnp)
        d = rollout(mx, fields, d, slice(close, carried), *args, lock)
        qpos_carried = d.qpos
        end = rollout(mx, fields, d, slice(carried, None), *args, lock)
        finite = finite & jnp.all(jnp.isfinite(end.qpos), axis=1) & jnp.all(jnp.isfinite(end.qvel), axis=1)
        res = jax.vmap(lambda *a: classify(setup.palm_qpos, setup.object_qpos, config, *a))(
            qpos0, qpos_carried, end.qpos, depth0, eps, count, finite
        )
        return res, (pos, inward, mask, com), _overflowed(end, pool)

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

    first, default = Allocation.first_try(setups[0]), Allocation.default(setups[0])

    def run(which: int, rows: np.ndarray, *arrays: np.ndarray) -> tuple:
        """Program ``which`` (0: the placement screen, 1: the trial) over ``rows`` in chunks, with
        the first try's ``Allocation``; the rows that overflowed it run again with the default."""

        def calls(rows: np.ndarray, alloc: Allocation):
            out = []
            for count, size, take in _chunks(len(rows), max_batch, fixed_batch):
                fn = _functions(setups[0], config, quality, size, alloc)[which]
                res = fn(mx, objects, jnp.asarray(index[rows[take]]), *_device(rows[take], *arrays))
                out.append(jax.tree_util.tree_map(lambda a, count=count: np.asarray(a)[:count], res))
            return jax.tree_util.tree_map(lambda *a: np.concatenate(a), *out)

        *res, over = calls(rows, first)
        if first != default and over.any():
            again = np.flatnonzero(over)
            _log.info("Warp: %d of %d trials overflowed %s; run again with %s", len(again), len(rows), first, default)
            *redo, over_again = calls(rows[again], default)
            for leaf, fixed in zip(jax.tree_util.tree_leaves(res), jax.tree_util.tree_leaves(redo), strict=True):
                leaf[again] = fixed
            over = np.zeros_like(over)
            over[again] = over_again
        if which == 1 and over.any():
            _log.warning(
                "Warp: %d of %d trials overflowed MuJoCo Warp's allocation %s (constraint rows or contacts dropped)",
                int(over.sum()),
                len(rows),
                default,
            )
        return tuple(res)

    def screen() -> np.ndarray:
        return run(0, np.arange(n), hand7, obj7, spread)[0]

    def trials(live: np.ndarray) -> tuple[TrialResult, ClosedContacts]:
        res, closed = run(1, live, hand7, obj7, spread, fingers)
        return res, ClosedContacts(*closed)

    t0 = time.perf_counter()
    res = screened_trials(n, screen, trials, config, quality, np.asarray(objects["max_radius"])[index])
    _log.info("Warp: %d trials in %.2f s", n, time.perf_counter() - t0)
    return res


def _chunks(n: int, max_batch: int | None, fixed_batch: int | None = None):
    """(trials, compiled size, row indices) per chunk of ``trial.batch_chunks`` over ``n`` trials (a
    short chunk padded with its first row repeated)."""
    for start, count, size in batch_chunks(n, max_batch, fixed_batch, PAD_STEPS):
        yield count, size, np.concatenate([np.arange(start, start + count), np.full(size - count, start)])


def _device(rows: np.ndarray, *arrays: np.ndarray) -> tuple[jax.Array, ...]:
    """The rows of each array as float32 device arrays."""
    return tuple(jnp.asarray(a[rows], jnp.float32) for a in arrays)
