"""The grasp trial in C MuJoCo: the reference implementation, and the fast path on CPU-only machines.

``run_batch_mujoco`` runs a batch with the multithreaded ``mujoco.rollout``: the initial state of
every trial first (those that collide stop there), then one chunk of the others at a time, three
rollouts per chunk (closing; lift and hold; the disturbances, one row per trial and world) with the
contact read-out after the first;
``run_trial_steps`` runs one trial with a plain ``mj_step`` loop and can record the trajectory (for
pictures and debugging). Both follow ``catgrasp_jax.sim.trial`` step for step. The mocap pose travels
as a rollout control, not in the initial state: ``mujoco.rollout`` does not carry it in the state.
"""

from __future__ import annotations

import copy
import functools
import os
from concurrent.futures import ThreadPoolExecutor
from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import rollout
from tqdm.auto import tqdm

from catgrasp_jax.sim.quality import QualityOptions, exact_small_epsilon
from catgrasp_jax.sim.setup import TrialSetup
from catgrasp_jax.sim.trial import (
    ContactSet,
    Schedule,
    TrialBatch,
    TrialConfig,
    TrialResult,
    batch_inputs,
    classify_batch,
    collision_result,
    grasp_metrics,
    hand_penetration,
    initial_qpos_rows,
    lock_targets,
    make_schedule,
    merge_results,
    open_controls,
    padded_batch_size,
    screened_trials,
    setup_quality,
    step_controls,
    worst_of_worlds,
)

__all__ = ["ContactSet", "default_threads", "read_contacts", "run_batch_mujoco", "run_trial_steps"]

_CONTROL_SPEC = int(
    mujoco.mjtState.mjSTATE_CTRL.value
    | mujoco.mjtState.mjSTATE_XFRC_APPLIED.value
    | mujoco.mjtState.mjSTATE_EQ_ACTIVE.value
    | mujoco.mjtState.mjSTATE_MOCAP_POS.value
    | mujoco.mjtState.mjSTATE_MOCAP_QUAT.value
)
_STATE_SPEC = mujoco.mjtState.mjSTATE_FULLPHYSICS.value


def read_contacts(data: mujoco.MjData, slots: int) -> ContactSet:
    """The deepest ``slots`` contacts of ``data`` (after ``mj_forward``), padded with dist = +1."""
    n = data.ncon
    con = data.contact
    dist = np.array(con.dist[:n])
    order = np.argsort(dist)[:slots]
    k = len(order)
    out = ContactSet.empty(slots)
    out.dist[:k] = dist[order]
    out.pos[:k] = np.asarray(con.pos[:n])[order]
    out.normal[:k] = np.asarray(con.frame[:n])[order, :3]
    out.geom1[:k] = np.asarray(con.geom1[:n])[order]
    out.geom2[:k] = np.asarray(con.geom2[:n])[order]
    return out


def _controls(
    setup: TrialSetup,
    sched: Schedule,
    hand7: np.ndarray,
    obj7: np.ndarray,
    spread: np.ndarray,
    start: int,
    stop: int,
    lock: np.ndarray | None = None,
    fingers: np.ndarray | None = None,
    world: np.ndarray | None = None,
) -> np.ndarray:
    """Rollout controls (N, stop - start, nctrl) of steps ``start:stop``: ``trial.step_controls`` laid
    out as mj_getState orders them (ctrl, xfrc_applied, eq_active, mocap_pos, mocap_quat).
    ``lock``: (N, 6) finger targets once the hand has closed (``trial.lock_targets``); ``fingers``:
    (N, 3) finger shares (None: all close); ``world``: (N, 3) each row's disturbance world
    (``Schedule.world_accel``, added to the shared rows: only for steps of the disturbance phase)."""
    rows = [a[None, start:stop] for a in (sched.flex, sched.lift, sched.accel, sched.hold)]
    if world is not None:
        rows[2] = rows[2] + world[:, None, :]
    c = step_controls(
        setup,
        *rows,
        hand7[:, None],
        obj7[:, None],
        spread[:, None],
        setup.obj.mass,
        fingers=None if fingers is None else fingers[:, None],
        lock=None if lock is None else lock[:, None],
    )
    n, t = c.ctrl.shape[:2]
    parts = [c.ctrl, c.xfrc_applied, c.eq_active, c.mocap_pos, c.mocap_quat]
    return np.concatenate([p.reshape(n, t, -1) for p in parts], axis=-1)


def _set_initial(
    setup: TrialSetup, data: mujoco.MjData, qpos: np.ndarray, hand7: np.ndarray, obj7: np.ndarray, spread: float
) -> None:
    mujoco.mj_resetData(setup.model, data)
    data.qpos[:] = qpos
    data.mocap_pos[setup.mocap] = hand7[:3]
    data.mocap_quat[setup.mocap] = hand7[3:]
    data.mocap_pos[setup.anchor_mocap] = obj7[:3]
    data.mocap_quat[setup.anchor_mocap] = obj7[3:]
    data.eq_active[:] = 1
    data.ctrl[:] = open_controls(setup, np.float64(spread))
    mujoco.mj_forward(setup.model, data)


def _slots(setup: TrialSetup) -> int:
    return int(setup.physics.max_contact_points)


def _hand_object_only(contacts: list[ContactSet], keeps: list[np.ndarray], slots: int) -> list[ContactSet]:
    """Each contact set cut down to its touching hand-object contacts ``keeps`` (``_hand_object_slots``)
    in ``slots`` slots (the deepest where there are more: ``read_contacts`` sorts by depth).

    ``trial.contact_readout`` masks every other slot out of the epsilon (table contacts, separated
    pairs, padding), so dropping them leaves epsilon and the count as they are; the search's cost
    grows with the slots (its support function is a max over slots x edges wrenches).
    """
    out = []
    for c, keep in zip(contacts, keeps, strict=True):
        keep = keep[:slots]
        cut = ContactSet.empty(slots)
        for name in ContactSet._fields:
            getattr(cut, name)[: len(keep)] = getattr(c, name)[keep]
        out.append(cut)
    return out


def _hand_object_slots(setup: TrialSetup, contacts: list[ContactSet]) -> list[np.ndarray]:
    """Indices of each set's touching hand-object contacts (``trial.contact_readout``'s mask)."""
    hand, obj = setup.hand_geoms, setup.object_geoms
    out = []
    for c in contacts:
        g1h, g2h = np.isin(c.geom1, hand), np.isin(c.geom2, hand)
        g1o, g2o = np.isin(c.geom1, obj), np.isin(c.geom2, obj)
        out.append(np.flatnonzero((c.dist < 0.0) & ((g1h & g2o) | (g1o & g2h))))
    return out


# Batch shapes of the epsilon read-out: contact slots 16 (almost every grasp: the Barrett's eight links
# rarely make more) or all of them; sets one at a time up to 4 (on a CPU a vmap over 2-4 sets costs
# more than 2-4 single calls), else padded to a power of two so that it compiles once per bucket.
_QUALITY_SLOTS = 16
_QUALITY_SINGLE_MAX = 4


def _quality_batch(setup: TrialSetup, contacts: list[ContactSet], com: np.ndarray, options: QualityOptions):
    """Hand-object epsilon and contact count of each contact set, (n,) each.

    The sets are cut to their hand-object contacts (``_hand_object_only``) in 16 slots where they all
    fit, else in the setup's full ``max_contact_points``; up to 4 sets run one by one, more are padded
    to the next power of two (>= 8) by repeating the first. Values below ``options.exact_below`` are
    then qhull's (``quality.exact_small_epsilon``).
    """
    eps, count, mask, inward, pos = _search_quality(setup, contacts, com, options)
    return exact_small_epsilon(eps, pos, inward, mask, np.asarray(com), setup.max_radius, options), count


def _search_quality(setup: TrialSetup, contacts: list[ContactSet], com: np.ndarray, options: QualityOptions):
    """The JAX search's epsilon (n,) and hand-object contact count (n,) of each set, and the read-out
    of the sets cut to those contacts: mask (n, slots), inward normals and points (n, slots, 3)."""
    n = len(contacts)
    keeps = _hand_object_slots(setup, contacts)
    slots = _QUALITY_SLOTS if max(len(k) for k in keeps) <= _QUALITY_SLOTS else _slots(setup)
    contacts = _hand_object_only(contacts, keeps, slots)
    com = np.asarray(com)

    def run(sets: list[ContactSet], centres: np.ndarray):
        def stack(attr, dtype=None):
            a = np.stack([getattr(c, attr) for c in sets])
            return jnp.asarray(a, dtype) if dtype else jnp.asarray(a)

        with jax.default_device(jax.devices("cpu")[0]):
            eps, count, _, mask, inward = grasp_metrics(
                jnp.asarray(setup.hand_geoms),
                jnp.asarray(setup.object_geoms),
                ContactSet(
                    stack("dist", jnp.float32),
                    stack("pos", jnp.float32),
                    stack("normal", jnp.float32),
                    stack("geom1"),
                    stack("geom2"),
                ),
                jnp.asarray(centres, jnp.float32),
                jnp.float32(setup.max_radius),
                options=options,
            )
        return np.asarray(eps), np.asarray(count), np.asarray(mask), np.asarray(inward)

    pos = np.stack([c.pos for c in contacts])
    if n <= _QUALITY_SINGLE_MAX:
        parts = [run([c], com[i : i + 1]) for i, c in enumerate(contacts)]
        return (*(np.concatenate(a) for a in zip(*parts, strict=True)), pos)
    size = padded_batch_size(n)
    pad = list(range(n)) + [0] * (size - n)
    return (*(a[:n] for a in run([contacts[i] for i in pad], com[pad])), pos)


def _penetration(setup: TrialSetup, contacts: list[ContactSet]) -> np.ndarray:
    """Deepest initial hand penetration [m] of each contact set."""
    with jax.default_device(jax.devices("cpu")[0]):
        depth = hand_penetration(
            jnp.asarray(setup.hand_geoms),
            jnp.asarray(setup.object_geoms),
            jnp.asarray(np.stack([c.dist for c in contacts]), jnp.float32),
            jnp.asarray(np.stack([c.geom1 for c in contacts])),
            jnp.asarray(np.stack([c.geom2 for c in contacts])),
        )
    return np.asarray(depth)


def _classify(setup, config, *arrays) -> TrialResult:
    with jax.default_device(jax.devices("cpu")[0]):
        args = [jnp.asarray(a, jnp.float32) if np.asarray(a).dtype.kind == "f" else jnp.asarray(a) for a in arrays]
        res = classify_batch(setup.palm_qpos, setup.object_qpos, config, *args)
    return jax.tree_util.tree_map(np.asarray, res)


def default_threads() -> int:
    """The rollout threads of a call without ``nthread``: the CPUs this process may use."""
    return len(os.sched_getaffinity(0))


def run_batch_mujoco(
    batch: TrialBatch,
    config: TrialConfig,
    quality: QualityOptions,
    nthread: int | None = None,
    chunk: int = 64,
    progress: bool = False,
) -> TrialResult:
    """The trials of a checked ``batch`` in C MuJoCo (``sim.run_trials(..., backend="mujoco")``),
    batched with ``mujoco.rollout``; each object's trials in a rollout of its own model (objects of
    any category mix).

    Args:
      batch: ``trial.trial_batch``'s checked inputs. config, quality: the schedule and the epsilon
        settings (``sim.run_trials``).
      nthread: rollout threads (default: the CPUs this process may use).
      chunk: trials per rollout call (bounds the control arrays' memory). progress: a progress bar.

    Returns:
      ``TrialResult`` with leading axis N (NumPy arrays).
    """
    setups, index, hand7, obj7, spread, fingers = batch
    n = hand7.shape[0]
    groups = [(k, np.flatnonzero(index == k)) for k in range(len(setups))]
    groups = [(k, sel) for k, sel in groups if len(sel)]
    threads = nthread or default_threads()

    def run(group: tuple[int, np.ndarray], threads: int) -> tuple[np.ndarray, TrialResult]:
        k, sel = group
        inputs = (hand7[sel], obj7[sel], spread[sel], fingers[sel])
        return sel, _run_setup(setups[k], *inputs, config, quality, threads, chunk, progress)

    if len(groups) > 1 and threads > 1 and max(len(sel) for _, sel in groups) < threads:
        # Few trials per object (the planner's validation: a candidate on 3 models): the objects'
        # rollouts run side by side, each on its share of the threads (MuJoCo releases the GIL).

        workers = min(len(groups), threads)
        with ThreadPoolExecutor(workers) as pool:
            parts = list(pool.map(lambda g: run(g, max(1, threads // workers)), groups))
    else:
        parts = [run(g, threads) for g in groups]
    return merge_results(n, parts)


def _run_setup(
    setup: TrialSetup,
    hand7: np.ndarray,
    obj7: np.ndarray,
    spread: np.ndarray,
    fingers: np.ndarray,
    config: TrialConfig,
    quality: QualityOptions,
    nthread: int | None,
    chunk: int,
    progress: bool,
) -> TrialResult:
    """The trials of one setup from validated inputs (``trial.batch_inputs``)."""
    sched = make_schedule(setup, config)
    m = setup.model
    nthread = nthread or default_threads()
    probe = mujoco.MjData(m)
    nstate = mujoco.mj_stateSize(m, _STATE_SPEC)
    total = hand7.shape[0]
    # Step 1 for every trial: the initial state and its penetration; colliding trials stop here
    # (``trial.screened_trials``).
    q0 = np.empty((total, m.nq))
    state0 = np.empty((total, nstate))
    depth0 = np.empty(total)

    def screen() -> np.ndarray:
        for lo in range(0, total, chunk):
            hi = min(lo + chunk, total)
            q0[lo:hi] = initial_qpos_rows(setup, hand7[lo:hi], obj7[lo:hi], spread[lo:hi])
            start_contacts = []
            for i in range(lo, hi):
                _set_initial(setup, probe, q0[i], hand7[i], obj7[i], spread[i])
                start_contacts.append(read_contacts(probe, _slots(setup)))
                mujoco.mj_getState(m, probe, state0[i], _STATE_SPEC)
            # Padded to a bucket size (8, 16, 32 ... chunk; repeating the first) so that the jitted
            # read-out compiles once per bucket, not once per batch size.
            size = min(chunk, padded_batch_size(hi - lo))
            depth0[lo:hi] = _penetration(setup, start_contacts + [start_contacts[0]] * (size - (hi - lo)))[: hi - lo]
        return depth0

    def run(live: np.ndarray) -> tuple[TrialResult, None]:
        # The epsilons are qhull's exact values already: C MuJoCo classifies on the host.
        parts = []
        datas = [mujoco.MjData(m) for _ in range(nthread)]
        chunks = range(0, len(live), chunk)
        if progress:
            chunks = tqdm(chunks, desc="trials (C MuJoCo)", unit="chunk")
        with rollout.Rollout(nthread=nthread) as runner:
            for lo in chunks:
                sel = live[lo : lo + chunk]
                inputs = (hand7[sel], obj7[sel], spread[sel], fingers[sel], q0[sel], state0[sel], depth0[sel])
                res = _full_trials(setup, sched, config, quality, runner, datas, probe, chunk, *inputs)
                parts.append((np.arange(lo, lo + len(sel)), res))
        return merge_results(len(live), parts), None

    return screened_trials(total, screen, run, config, quality)


def _full_trials(
    setup: TrialSetup,
    sched: Schedule,
    config: TrialConfig,
    quality: QualityOptions,
    runner: rollout.Rollout,
    datas: list[mujoco.MjData],
    probe: mujoco.MjData,
    chunk: int,
    h7: np.ndarray,
    o7: np.ndarray,
    sp: np.ndarray,
    fg: np.ndarray,
    q0: np.ndarray,
    state0: np.ndarray,
    depth0: np.ndarray,
) -> TrialResult:
    """One rollout chunk of placed trials (n of them: hand and object qpos7, spread, finger shares,
    initial qpos and state, placement penetration): close, lock, lift, the disturbance worlds,
    epsilon and classification; the worst world's result per trial."""
    m = setup.model
    n = len(h7)
    ctrl_a = _controls(setup, sched, h7, o7, sp, 0, sched.close_steps, fingers=fg)
    states_a, _ = runner.rollout(m, datas, state0, ctrl_a, control_spec=_CONTROL_SPEC)
    state_grasp = states_a[:, -1]
    grasp_contacts, warm, com = [], np.empty((n, m.nv)), np.empty((n, 3))
    for i in range(n):
        mujoco.mj_setState(m, probe, state_grasp[i], _STATE_SPEC)
        mujoco.mj_setState(m, probe, ctrl_a[i, -1], _CONTROL_SPEC)
        mujoco.mj_forward(m, probe)
        grasp_contacts.append(read_contacts(probe, _slots(setup)))
        warm[i] = probe.qacc
        com[i] = probe.xipos[setup.object_body]
    carried = sched.close_steps + sched.lift_steps
    lock = lock_targets(setup, state_grasp[:, 1 : 1 + m.nq], fg)
    ctrl_b = _controls(setup, sched, h7, o7, sp, sched.close_steps, carried, lock)
    states_b, _ = runner.rollout(m, datas, state_grasp, ctrl_b, control_spec=_CONTROL_SPEC, initial_warmstart=warm)
    # The disturbances: W worlds per trial from its lifted state (rows trial-major).
    w = sched.worlds
    rep = functools.partial(np.repeat, repeats=w, axis=0)
    world = np.tile(sched.world_accel, (n, 1))
    ctrl_c = _controls(setup, sched, rep(h7), rep(o7), rep(sp), carried, sched.steps, rep(lock), world=world)
    states_c, _ = runner.rollout(m, datas, rep(states_b[:, -1]), ctrl_c, control_spec=_CONTROL_SPEC)
    qpos_carried = states_b[:, -1, 1 : 1 + m.nq]
    qpos_end = states_c[:, -1, 1 : 1 + m.nq]
    finite = np.all(np.isfinite(states_a), axis=(1, 2)) & np.all(np.isfinite(states_b), axis=(1, 2))
    finite = rep(finite) & np.all(np.isfinite(states_c), axis=(1, 2))
    # The classification compiles once per bucket size too; the epsilon search, the costly
    # read-out, picks its own shapes (``_quality_batch``).
    rows = n * w
    size = min(chunk * w, padded_batch_size(rows))
    pad = list(range(rows)) + [0] * (size - rows)
    eps, count = _quality_batch(setup, grasp_contacts, com, quality)
    per_world = _classify(
        setup,
        config,
        rep(q0)[pad],
        rep(qpos_carried)[pad],
        qpos_end[pad],
        rep(depth0)[pad],
        rep(eps)[pad],
        rep(count)[pad],
        finite[pad],
    )
    shape = (n, w)
    per_world = jax.tree_util.tree_map(lambda a, s=shape: np.asarray(a)[: s[0] * s[1]].reshape(s), per_world)
    return worst_of_worlds(per_world, xp=np)


class Trajectory(NamedTuple):
    """Recorded single trial: qpos (T', nq) every ``record_every`` steps (the shared steps, then each
    disturbance world's steps in turn: with parallel disturbances every world starts again from the
    lifted state), the contact sets at the start and at the grasp, the object's centre of mass at the
    grasp (world frame, m), the qpos (nq,) as carried (the end of the lift's hold), and each disturbance
    world's final qpos (W, nq) and outcome (W,)."""

    qpos: np.ndarray
    start_contacts: ContactSet
    grasp_contacts: ContactSet
    grasp_com: np.ndarray
    carried: np.ndarray
    world_ends: np.ndarray
    world_outcomes: np.ndarray


def run_trial_steps(
    setup: TrialSetup,
    pose: np.ndarray,
    object_pose: np.ndarray | None = None,
    spread: float | None = None,
    config: TrialConfig = TrialConfig(),
    quality: QualityOptions = QualityOptions(),
    record_every: int = 0,
    fingers: np.ndarray | None = None,
) -> tuple[TrialResult, Trajectory]:
    """One trial with an ``mj_step`` loop (the plainest form of the reference); optionally records qpos.

    A colliding placement is simulated to the end all the same (its trajectory shows what happens),
    but its result is ``trial.collision_result``'s, as in the batched back ends.
    """
    hand7, obj7, sp, fg = batch_inputs(setup, pose, object_pose, spread, config, fingers)
    quality = setup_quality(setup, quality)
    h7, o7, sp, fg = hand7[0], obj7[0], float(sp[0]), fg[0]
    sched = make_schedule(setup, config)
    m = setup.model
    data = mujoco.MjData(m)
    q0 = initial_qpos_rows(setup, h7, o7, np.array([sp]))[0]
    _set_initial(setup, data, q0, h7, o7, sp)
    start = read_contacts(data, _slots(setup))
    frames = []
    state = {"grasp": None, "com": None, "lock": None}

    def advance(d: mujoco.MjData, steps: range, extra: np.ndarray) -> bool:
        finite = True
        for t in steps:
            if t == sched.close_steps:
                mujoco.mj_forward(m, d)
                state["grasp"] = read_contacts(d, _slots(setup))
                state["com"] = d.xipos[setup.object_body].copy()
                state["lock"] = lock_targets(setup, d.qpos.copy(), fg)
            rows = (sched.flex[t], sched.lift[t], sched.accel[t] + extra, sched.hold[t])
            c = step_controls(setup, *rows, h7, o7, sp, setup.obj.mass, fingers=fg, lock=state["lock"])
            d.ctrl[:] = c.ctrl
            d.xfrc_applied[:] = c.xfrc_applied
            d.mocap_pos[:] = c.mocap_pos
            d.mocap_quat[:] = c.mocap_quat
            d.eq_active[:] = c.eq_active > 0.5
            mujoco.mj_step(m, d)
            if record_every and t % record_every == 0:
                frames.append(d.qpos.copy())
            finite = finite and bool(np.all(np.isfinite(d.qpos)))
        return finite

    carried = sched.close_steps + sched.lift_steps
    finite = advance(data, range(carried), np.zeros(3))
    qpos_carried = data.qpos.copy()
    lifted = copy.copy(data)
    ends, world_finite = [], []
    for extra in sched.world_accel:
        world = copy.copy(lifted)
        world_finite.append(finite and advance(world, range(carried, sched.steps), extra))
        ends.append(world.qpos.copy())
    w = sched.worlds
    depth0 = _penetration(setup, [start])
    eps, count = _quality_batch(setup, [state["grasp"]], state["com"][None], quality)
    per_world = _classify(
        setup,
        config,
        np.repeat(q0[None], w, 0),
        np.repeat(qpos_carried[None], w, 0),
        np.array(ends),
        np.repeat(depth0, w),
        np.repeat(eps, w),
        np.repeat(count, w),
        np.array(world_finite),
    )
    res = worst_of_worlds(jax.tree_util.tree_map(lambda x: x[None], per_world), xp=np)
    if depth0[0] > config.collision_depth:  # the batched path stops such a trial at placement
        res = collision_result(depth0)
    res = jax.tree_util.tree_map(lambda x: x[0], res)
    traj = Trajectory(
        np.array(frames) if frames else np.empty((0, m.nq)),
        start,
        state["grasp"],
        state["com"],
        qpos_carried,
        np.array(ends),
        np.asarray(per_world.outcome),
    )
    return res, traj
