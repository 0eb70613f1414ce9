"""The grasp trial in MJX: ``jit(vmap(trial))`` over poses and over objects of one category.

Built the Brax / MuJoCo Playground way: the model is put on the device once (``mjx.put_model``), one
trial is a pure function of (hand pose, object pose, spread, object index) with two ``lax.scan``
rollouts (closing; lift + disturbances) and the contact read-out between, and the batch is a
``jax.vmap`` of it under one ``jax.jit``. Objects of one category share their collision topology
(``GraspObject.topology``), so a batch over objects swaps only the fields that differ (geom sizes,
positions, orientations, bounding radii; body mass and inertia) inside the vmap.

The schedule, classification and quality are ``catgrasp_jax.sim.trial``'s, the same as the C path;
so is the placement check that stops colliding trials before the rollouts. Each trial's closed-grasp
contacts come back with its result, and epsilons below ``QualityOptions.exact_below`` are made exact
on the host (``quality.exact_small_epsilon``), as on the C path.
"""

from __future__ import annotations

import contextlib
import functools
import io
import logging
import time
from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np

with contextlib.redirect_stdout(io.StringIO()):  # mujoco's optional Warp back end prints when absent
    from mujoco import mjx

from catgrasp_jax.sim.quality import QualityOptions, epsilon_quality
from catgrasp_jax.sim.setup import TrialSetup
from catgrasp_jax.sim.trial import (
    ClosedContacts,
    ContactSet,
    StepControls,
    TrialBatch,
    TrialConfig,
    TrialResult,
    batch_chunks,
    check_one_topology,
    classify,
    contact_readout,
    initial_qpos,
    lock_targets,
    make_schedule,
    open_controls,
    screened_trials,
    step_controls,
    worst_of_worlds,
)

__all__ = [
    "CPU_MAX_WORLDS",
    "cpu_max_batch",
    "MAX_BATCH",
    "OBJECT_FIELDS",
    "object_fields",
    "open_hand_data",
    "run_batch_mjx",
    "screen_function",
    "trial_fields",
    "trial_function",
    "with_controls",
]

_log = logging.getLogger(__name__)

#: Trials per compiled MJX call for large batches: the largest and fastest batch of
#: ``benchmarks/bench_validation.py`` on a GPU (``benchmarks/README.md``).
MAX_BATCH = 4096
#: The most worlds (trials x disturbance worlds) of one compiled trial call on XLA's CPU back end.
#: jaxlib 0.10.2 on the CPU deadlocks in larger calls of the trial's program: every thread asleep, no
#: error, the call never returns (a call compiled for 128 trials x 1 world: the 68 of 128 probe trials
#: that passed the placement check, padded; in each of four runs, two plain, one with Eigen
#: single-threaded, one with CPU async dispatch off; 16 x 6), while 64 x 1 and 8 x 6 ran
#: (a feasibility prototype (docs/design.md) saw it in the Newton solver's batched Cholesky from 128 on).
CPU_MAX_WORLDS = 64


OBJECT_FIELDS = (
    "geom_size",
    "geom_pos",
    "geom_quat",
    "geom_rbound",
    "geom_aabb",
    "body_mass",
    "body_inertia",
    "body_ipos",
    "body_iquat",
    "body_subtreemass",
    "body_invweight0",
    "dof_invweight0",
)


def object_fields(setups: Sequence[TrialSetup]) -> dict[str, jax.Array]:
    """Stack the model fields that differ between objects of one category: (num_objects, ...) each.

    Raises:
      CatgraspInputError: if the setups do not share their topology (different primitive types or
        counts), which MJX cannot batch.
    """
    check_one_topology(setups)
    fields = {f: jnp.asarray(np.stack([getattr(sc.model, f) for sc in setups])) for f in OBJECT_FIELDS}
    fields["mass"] = jnp.asarray([sc.obj.mass for sc in setups], jnp.float32)
    fields["max_radius"] = jnp.asarray([sc.obj.max_radius for sc in setups], jnp.float32)
    return fields


def trial_fields(fields: dict[str, jax.Array], object_index: jax.Array) -> dict[str, jax.Array]:
    """Each trial's row of ``object_fields`` (N, ...) by its object index (N,), gathered on the device
    inside the jitted program (the category's fields go to the device once per call)."""
    return jax.tree_util.tree_map(lambda x: x[object_index], fields)


def _contacts(d) -> ContactSet:
    c = d._impl.contact
    return ContactSet(c.dist, c.pos, c.frame[..., 0, :], c.geom1, c.geom2)


def _build_trial_function(setup: TrialSetup, config: TrialConfig, quality: QualityOptions):
    model = mjx.put_model(setup.model)
    sched = make_schedule(setup, config)
    inputs = tuple(jnp.asarray(a) for a in (sched.flex, sched.lift, sched.accel, sched.hold))
    worlds = tuple(jnp.asarray(a) for a in sched.disturbance_rows())  # (W, D, ...) each
    close = sched.close_steps
    carried = sched.close_steps + sched.lift_steps
    hand_geoms, object_geoms = jnp.asarray(setup.hand_geoms), jnp.asarray(setup.object_geoms)

    def rollout(m, d, rows, hand7, obj7, spread, fingers, fields, lock):
        def step(d, row):
            c = step_controls(setup, *row, hand7, obj7, spread, fields["mass"], fingers=fingers, lock=lock, xp=jnp)
            return mjx.step(m, with_controls(d, c)), None

        return jax.lax.scan(step, d, rows)[0]

    def grasp(hand7, obj7, spread, fingers, fields):
        """Place, close, read the contacts, lock the drives, lift and hold: the shared part of a trial."""
        m, qpos, d = _placed(setup, model, hand7, obj7, spread, fields)
        _, _, _, depth0 = contact_readout(hand_geoms, object_geoms, _contacts(d))
        args = (hand7, obj7, spread, fingers, fields)
        d = rollout(m, d, jax.tree_util.tree_map(lambda x: x[:close], inputs), *args, None)
        d = mjx.forward(m, d)
        contacts = _contacts(d)
        pos = contacts.pos
        mask, inward, count, _ = contact_readout(hand_geoms, object_geoms, contacts)
        com = d.xipos[setup.object_body]
        eps = epsilon_quality(pos, inward, mask, com, fields["max_radius"], options=quality)
        finite = jnp.all(jnp.isfinite(d.qpos)) & jnp.all(jnp.isfinite(d.qvel))
        lock = lock_targets(setup, d.qpos, fingers, xp=jnp)
        d = rollout(m, d, jax.tree_util.tree_map(lambda x: x[close:carried], inputs), *args, lock)
        # The closed grasp's contacts go back too, for the host's exact small epsilons.
        return d, (qpos, d.qpos, depth0, eps, count, finite, lock), (pos, inward, mask, com)

    def disturb(d, hand7, obj7, spread, fingers, fields, world, qpos, qpos_carried, depth0, eps, count, finite, lock):
        """One disturbance world from the lifted state ``d``, classified."""
        m = _object_model(model, fields)
        rows = jax.tree_util.tree_map(lambda x: x[world], worlds)
        end = rollout(m, d, rows, hand7, obj7, spread, fingers, fields, lock)
        finite = finite & jnp.all(jnp.isfinite(end.qpos)) & jnp.all(jnp.isfinite(end.qvel))
        return classify(
            setup.palm_qpos, setup.object_qpos, config, qpos, qpos_carried, end.qpos, depth0, eps, count, finite
        )

    def batched(hand7, obj7, spread, fingers, object_index, fields):
        per_trial = trial_fields(fields, object_index)
        d, shared, contacts = jax.vmap(grasp)(hand7, obj7, spread, fingers, per_trial)
        # Every trial's W disturbance worlds side by side in one flat batch (N * W, trial-major).
        n, w = hand7.shape[0], sched.worlds
        rep = functools.partial(jax.tree_util.tree_map, lambda x: jnp.repeat(x, w, axis=0))
        world = jnp.tile(jnp.arange(w), n)
        per_world = jax.vmap(disturb)(rep(d), *rep((hand7, obj7, spread, fingers, per_trial)), world, *rep(shared))
        per_world = jax.tree_util.tree_map(lambda x: x.reshape((n, w) + x.shape[1:]), per_world)
        return worst_of_worlds(per_world), contacts

    return jax.jit(batched)


def _object_model(model, fields):
    """The MJX model with one object's fields (``OBJECT_FIELDS``) swapped in."""
    return model.tree_replace({f: fields[f] for f in OBJECT_FIELDS})


def _placed(setup: TrialSetup, model, hand7, obj7, spread, fields):
    """Step 1 of the trial: the object's model fields swapped in, the hand placed open; after
    ``mjx.forward``. Returns (model, initial qpos, data)."""
    m = _object_model(model, fields)
    d = open_hand_data(setup, mjx.make_data(m), hand7, obj7, spread)
    return m, d.qpos, mjx.forward(m, d)


def open_hand_data(setup: TrialSetup, d, hand7: jax.Array, obj7: jax.Array, spread: jax.Array):
    """Step 1 of the trial on fresh MJX data ``d`` (either implementation): the palm (7,) and the
    object (7,) placed, their mocap targets (the palm's and the object anchor's) set, the fingers open
    at ``spread`` [rad] and their servos commanded there (``trial.open_controls``)."""
    mocap_pos = d.mocap_pos.at[setup.mocap].set(hand7[:3]).at[setup.anchor_mocap].set(obj7[:3])
    mocap_quat = d.mocap_quat.at[setup.mocap].set(hand7[3:]).at[setup.anchor_mocap].set(obj7[3:])
    ctrl0 = jnp.zeros(setup.model.nu).at[:].set(open_controls(setup, spread, jnp))
    qpos = initial_qpos(setup, hand7, obj7, spread)
    return d.replace(qpos=qpos, mocap_pos=mocap_pos, mocap_quat=mocap_quat, ctrl=ctrl0)


def with_controls(d, c: StepControls):
    """MJX data ``d`` with one step's controls (``trial.step_controls``) applied."""
    return d.replace(
        ctrl=c.ctrl,
        mocap_pos=c.mocap_pos,
        mocap_quat=c.mocap_quat,
        xfrc_applied=c.xfrc_applied,
        eq_active=c.eq_active > 0.5,
    )


def _build_screen_function(setup: TrialSetup):
    """The jitted batched placement check: (N,) initial penetration [m], one ``mjx.forward`` each."""
    model = mjx.put_model(setup.model)
    hand_geoms, object_geoms = jnp.asarray(setup.hand_geoms), jnp.asarray(setup.object_geoms)

    def depth(hand7, obj7, spread, fields):
        _, _, d = _placed(setup, model, hand7, obj7, spread, fields)
        return contact_readout(hand_geoms, object_geoms, _contacts(d))[3]

    def batched(hand7, obj7, spread, object_index, fields):
        per_trial = trial_fields(fields, object_index)
        return jax.vmap(depth)(hand7, obj7, spread, per_trial)

    return jax.jit(batched)


def trial_function(setup: TrialSetup, config: TrialConfig = TrialConfig(), quality: QualityOptions = QualityOptions()):
    """The jitted batched trial ``f(hand7 (N,7), obj7 (N,7), spread (N,), fingers (N,3), object_index (N,),
    fields)``.

    Returns (``TrialResult``, (pos (N, K, 3), inward normals (N, K, 3), mask (N, K), com (N, 3))): the
    results with the JAX search's epsilon, and the closed grasp's contacts (hand-object slots in
    ``mask``) for ``quality.exact_small_epsilon``. Compiled once per (setup, config, quality);
    ``fields`` comes from ``object_fields``. The program is kept in ``setup.compiled``.
    """
    return setup.compiled.get_or_build(
        ("mjx_trial", config, quality), lambda: _build_trial_function(setup, config, quality)
    )


def screen_function(setup: TrialSetup):
    """The jitted batched placement check ``f(hand7, obj7, spread, object_index, fields)`` -> (N,)
    initial penetration [m]; kept in ``setup.compiled``."""
    return setup.compiled.get_or_build("mjx_screen", lambda: _build_screen_function(setup))


def cpu_max_batch(setup: TrialSetup, config: TrialConfig) -> int:
    """Trials per compiled call on the CPU: ``CPU_MAX_WORLDS`` over the trial's worlds, down to a
    power of two (64 sequential, 8 with six parallel worlds)."""
    fit = max(1, CPU_MAX_WORLDS // make_schedule(setup, config).worlds)
    return 1 << (fit.bit_length() - 1)


def run_batch_mjx(
    batch: TrialBatch,
    config: TrialConfig,
    quality: QualityOptions,
    mesh=None,
    max_batch: int | None = MAX_BATCH,
    fixed_batch: int | None = None,
) -> TrialResult:
    """The trials of a checked ``batch`` in MJX (``sim.run_trials(..., backend="mjx")``), ``jit(vmap)``
    calls of at most ``max_batch``.

    A first batched call places every hand (one ``mjx.forward`` per trial); trials whose placement
    collides stop there (``trial.collision_result``) and only the others run the full trial, gathered
    into calls of their own (padded as below).

    Args:
      batch: ``trial.trial_batch``'s checked inputs; its setups must share one topology (objects of
        one procedural category).
      config, quality: the schedule and the epsilon settings (``sim.run_trials``).
      mesh: a ``sharding.scene_mesh``: the trials are split over its devices (padded to a multiple
        of their count), the objects' fields replicated; the same program, partitioned.
      max_batch: the largest batch compiled; more trials run in chunks of exactly this size, one
        program for every large call (None: one call of any size). On the CPU never more than
        ``cpu_max_batch`` (XLA's CPU back end deadlocks in larger calls: ``CPU_MAX_WORLDS``).
      fixed_batch: every call in chunks of exactly this many trials (``trial.batch_chunks``): one
        compiled program for a run of calls of different sizes (training).

    Returns:
      ``TrialResult`` with leading axis N (NumPy arrays).
    """
    setups, index, hand7, obj7, spread, fingers = batch
    n = hand7.shape[0]
    base = setups[0]
    fields = object_fields(setups)
    if jax.default_backend() == "cpu":
        per_call = cpu_max_batch(base, config)
        max_batch = min(max_batch or per_call, per_call)
        fixed_batch = None if fixed_batch is None else min(int(fixed_batch), per_call)
    if mesh is not None and mesh.size > 1:
        from jax.sharding import NamedSharding
        from jax.sharding import PartitionSpec as P

        fields = jax.device_put(fields, NamedSharding(mesh, P()))
    # Step 1 for all trials in one cheap call (one forward each); the colliding ones stop there and
    # only the rest run the full trial (``trial.screened_trials``).
    t0 = time.perf_counter()

    def screen() -> np.ndarray:
        fn = screen_function(base)
        pending = _dispatch(fn, (hand7, obj7, spread, index), fields, max_batch, mesh, fixed_batch)
        depth0 = np.concatenate([np.asarray(out)[:m] for m, out in pending])
        _log.info("MJX placement check of %d trials (%.2f s)", n, time.perf_counter() - t0)
        return depth0

    def run(live: np.ndarray) -> tuple[TrialResult, ClosedContacts]:
        fn = trial_function(base, config, quality)
        arrays = (hand7[live], obj7[live], spread[live], fingers[live], index[live])
        pending = _dispatch(fn, arrays, fields, max_batch, mesh, fixed_batch)
        results = [jax.tree_util.tree_map(lambda a, m=m: np.asarray(a)[:m], res) for m, res in pending]
        _log.info("MJX %d trials in %d chunk(s): %.2f s", len(live), len(results), time.perf_counter() - t0)
        res, closed = jax.tree_util.tree_map(lambda *a: np.concatenate(a), *results)
        return res, ClosedContacts(*closed)

    rho = np.asarray(fields["max_radius"])[index]
    return screened_trials(n, screen, run, config, quality, rho)


def _dispatch(fn, arrays: tuple, fields, max_batch, mesh, fixed_batch=None) -> list[tuple[int, object]]:
    """Call the batched ``fn(*arrays, fields)`` on every chunk of the per-trial ``arrays`` (leading axis
    N: float ones go as float32, integer ones as they are) and return [(trials in the chunk, result)].

    The chunks are ``trial.batch_chunks``'s: padded (the chunk's first trial repeated) to a bucket size,
    so that calls of nearby sizes share one compiled program (a compile costs a minute on a GPU, more
    than thousands of trials), and no larger than ``max_batch`` (or all exactly ``fixed_batch``)."""
    pending = []
    t0 = time.perf_counter()
    n = arrays[0].shape[0]
    for start, m, size in batch_chunks(n, max_batch, fixed_batch):
        if mesh is not None:
            size = -(-size // mesh.size) * mesh.size
        take = np.concatenate([np.arange(start, start + m), np.full(size - m, start, dtype=np.int64)])
        inputs = tuple(
            jnp.asarray(a[take], jnp.float32) if a.dtype.kind == "f" else jnp.asarray(a[take]) for a in arrays
        )
        if mesh is not None and mesh.size > 1:
            from catgrasp_jax.sharding import shard_leading

            inputs = shard_leading(inputs, mesh)
        # Dispatch every chunk before reading any back: the device runs them back to back.
        pending.append((m, fn(*inputs, fields)))
        _log.info(
            "MJX chunk %d-%d of %d (batch %d) dispatched at %.2f s", start, start + m, n, size, time.perf_counter() - t0
        )
    return pending
