"""The grasp trial, defined once: schedule, initial state, contact read-out and classification.

Both back ends (``mjx_backend``: batched MJX; ``mujoco_backend``: C MuJoCo) run exactly this trial:

1. place: the palm (and its mocap target) at the pose X, fingers open (flexion 0, distal 40 deg,
   the given spread), the object resting on the table; ``mj_forward`` reads the initial penetration
   (deepest hand-object or hand-table contact); deeper than ``collision_depth`` => outcome COLLISION.
   Both back ends stop such a trial here (``collision_result``: no closing, no epsilon, contacts 0):
   nothing later can change its outcome, and in a search around a seed many sampled poses collide.
2. close: the object is held in place by a stiff weld to its anchor (GraspIt's autoGrasp closes on a
   static object; a free object is shoved and tipped by whichever finger arrives first); every finger's
   motor command ramps from 0 to 144 deg at a constant rate (GraspIt's autoGrasp closes at constant
   speed until contact) and drives its proximal servo to the command and its distal servo to the
   coupled angle (``hand.barrett``: breakaway); the force-limited servos stall on the object. Then
   ``settle_time`` with the commands at the limit; for its last ``free_settle`` (40 ms) the weld is
   off, so that the object, on the table (or held only by the hand, for the tools), seats itself in
   the squeezing grasp before the drives lock. Measured with ``benchmarks/bench_hand.py``: without
   it, grasps formed on the welded object lose their squeeze when the object settles after the
   release (hammer use 0.09 success); with 100 ms, the squeeze tips mugs held by the handle (handle
   0.05); 40 ms held 0.72 and 0.34.
3. contacts and epsilon (``quality.epsilon_quality``) at the end of the closing phase; the worm drives
   lock: every finger servo's target moves to where its joint stalled (``lock_targets``).
4. release the object (the weld switches off) and lift: the mocap target rises ``lift_height`` (0.10 m) on a
   smooth (cosine) profile, then holds.
   Gravity acts on the object throughout; lifting takes the table's support away.
5. disturb (DexGraspBench style): a force of ``disturb_accel x mass`` (10 m/s^2: about the object's own
   weight) on the object's centre of mass along +x, -x, +y, -y, +z, -z, each held ``disturb_time``.
   ``disturbances="sequential"`` (the default, the judge the planner and the shipped models were
   calibrated with) runs them one after another in one world. ``"parallel"`` runs six worlds from the
   lifted state, one direction each (DexGraspNet's validation runs one world per gravity direction), so
   that a trial's sequential length is close + lift + one disturbance; the trial takes the worst of
   the six. It is another judge, not a faster form of this one (a slip that accumulates over six
   seconds can stay under 2 cm within any one of them): ``benchmarks/bench_trial_variants.py``
   measures how often the two agree (``benchmarks/README.md``).
6. classify (paper §6.2): FAILURE if the object is not held: it rose less than half the lift height
   by the end of the lift's hold or by the end, or it ended more than ``held_shift`` (8 cm) from where
   the palm carried it (a mug tipped over on the table can keep its origin above half the lift height,
   0.4 m from the hand); otherwise SUCCESS if its pose relative to the palm moved less than 2 cm and
   15 deg between the end of the lift's hold (the grasp as carried, after the release has settled)
   and the end of the disturbances, else PARTIAL (moved, still held). With parallel disturbances each
   world is classified so, and the trial takes the worst outcome, the largest shift and rotation, and
   is lifted only if every world held it (``worst_of_worlds``). A non-finite state
   anywhere counts as FAILURE and sets ``nonfinite``; it never raises.

What a step applies (servo targets, the palm's mocap pose, the object's force and hold weld) is
defined once, by ``step_controls``, for both back ends: the C path evaluates it on NumPy arrays over
whole phases, the MJX path on JAX arrays inside its scan.

Units: metres, radians, seconds, newtons.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from catgrasp_jax.errors import CatgraspInputError
from catgrasp_jax.geometry import (
    euler_to_matrix,
    matrix_to_quaternion,
    quaternion_conjugate,
    quaternion_multiply,
    quaternion_rotate,
)
from catgrasp_jax.sim.quality import QualityOptions, epsilon_quality, exact_small_epsilon
from catgrasp_jax.sim.setup import TrialSetup

__all__ = [
    "ClosedContacts",
    "ContactSet",
    "TrialBatch",
    "COLLISION",
    "DISTURBANCES",
    "FAILURE",
    "OUTCOME_NAMES",
    "PARTIAL",
    "SUCCESS",
    "Schedule",
    "StepControls",
    "TrialConfig",
    "TrialResult",
    "classify",
    "batch_inputs",
    "check_one_topology",
    "classify_batch",
    "collision_result",
    "contact_readout",
    "batch_chunks",
    "merge_results",
    "padded_batch_size",
    "grasp_metrics",
    "hand_penetration",
    "initial_qpos",
    "initial_qpos_rows",
    "lock_targets",
    "open_controls",
    "screened_trials",
    "setup_quality",
    "split_by_topology",
    "step_controls",
    "make_schedule",
    "worst_of_worlds",
    "pose_to_qpos7",
    "pose_to_qpos7_numpy",
    "trial_batch",
]

SUCCESS, PARTIAL, FAILURE, COLLISION = 0, 1, 2, 3
OUTCOME_NAMES = ("success", "partial", "failure", "collision")
#: How the six disturbances run: six worlds from the lifted state, or one after another in one world.
DISTURBANCES = ("parallel", "sequential")


@dataclass(frozen=True)
class TrialConfig:
    """Timing and thresholds of the grasp trial (seconds, metres, radians)."""

    close_time: float = 0.6
    settle_time: float = 0.2
    lift_time: float = 0.5
    lift_height: float = 0.10
    hold_time: float = 0.3
    disturb_time: float = 1.0
    disturb_accel: float = 10.0
    collision_depth: float = 0.003
    success_shift: float = 0.02
    success_angle: float = float(np.deg2rad(15.0))
    held_shift: float = 0.08
    free_settle: float = 0.04
    disturbances: str = "sequential"

    def __post_init__(self):
        if self.disturbances not in DISTURBANCES:
            raise CatgraspInputError(f"disturbances must be one of {DISTURBANCES}; got {self.disturbances!r}")

    @classmethod
    def quick(cls) -> TrialConfig:
        """A shorter schedule (0.25 s disturbances) for tests and quick looks; same classification."""
        return cls(close_time=0.5, settle_time=0.1, lift_time=0.3, hold_time=0.1, disturb_time=0.25)


class Schedule(NamedTuple):
    """Per-step inputs shared by both back ends (T = steps of one world's trial, W = its worlds).

    Attributes:
      flex: (T,) the motor command of a closing finger (GraspIt!'s DOF value), 0 to the hand's
        ``close_max``; the driven targets are the hand's ``drive`` of it (the Barrett: the proximal
        target, and the distal ``coupled_distal`` of it); each trial scales it by its finger shares,
        ``step_controls``). lift: (T,) mocap height offset [m].
      accel: (T, 3) the disturbance per unit of the object's mass [m/s^2] shared by every world (world
        frame; the force on its centre of mass is ``accel x mass``, ``step_controls``): the six pulses
        in turn for sequential disturbances, zero for parallel ones.
      world_accel: (W, 3) [m/s^2] what world w adds to ``accel`` in the disturbance phase (the rows
        from ``close_steps + lift_steps`` on): the six directions for parallel disturbances, (1, 3)
        zeros for sequential ones.
      hold: (T,) 1 while the object is welded in place (closing), 0 after.
      close_steps: steps of phase 2 (close + settle); lift_steps: steps of the lift and its hold; the
      rest are the disturbances.
    """

    flex: np.ndarray
    lift: np.ndarray
    accel: np.ndarray
    world_accel: np.ndarray
    hold: np.ndarray
    close_steps: int
    lift_steps: int

    @property
    def steps(self) -> int:
        return int(self.flex.shape[0])

    @property
    def worlds(self) -> int:
        return int(self.world_accel.shape[0])

    def disturbance_rows(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(flex, lift, accel, hold) of the disturbance phase, each with a leading world axis (W, D, ...)."""
        start = self.close_steps + self.lift_steps
        rows = (self.flex[start:], self.lift[start:], self.hold[start:])
        flex, lift, hold = (np.broadcast_to(a, (self.worlds,) + a.shape) for a in rows)
        accel = self.accel[None, start:] + self.world_accel[:, None, :]
        return flex, lift, accel.astype(np.float32), hold


def make_schedule(setup: TrialSetup, config: TrialConfig = TrialConfig()) -> Schedule:
    """The trial's per-step inputs for ``setup`` (its timestep); the disturbance per unit mass."""
    dt = setup.model.opt.timestep

    def n(t: float) -> int:
        return int(round(t / dt))

    fmax = setup.hand.close_max
    parallel = config.disturbances == "parallel"
    disturb = n(config.disturb_time) * (1 if parallel else 6)
    flex = [np.linspace(0.0, fmax, n(config.close_time)), np.full(n(config.settle_time), fmax)]
    close_steps = sum(len(a) for a in flex)
    ramp = 0.5 - 0.5 * np.cos(np.pi * np.linspace(0.0, 1.0, n(config.lift_time)))
    lift = [np.zeros(close_steps), config.lift_height * ramp]
    rest = n(config.hold_time) + disturb
    lift.append(np.full(rest, config.lift_height))
    flex.append(np.full(n(config.lift_time) + rest, fmax))
    directions = np.concatenate([np.eye(3), -np.eye(3)])[[0, 3, 1, 4, 2, 5]] * config.disturb_accel  # +x -x +y ...
    accel = np.zeros((close_steps + n(config.lift_time) + n(config.hold_time) + disturb, 3))
    if parallel:
        world_accel = directions
    else:
        accel[-disturb:] = np.repeat(directions, n(config.disturb_time), axis=0)
        world_accel = np.zeros((1, 3))
    flex, lift = np.concatenate(flex), np.concatenate(lift)
    assert flex.shape[0] == lift.shape[0] == accel.shape[0]
    hold = (np.arange(flex.shape[0]) < close_steps - n(config.free_settle)).astype(np.float32)
    lift_steps = n(config.lift_time) + n(config.hold_time)
    return Schedule(
        flex.astype(np.float32),
        lift.astype(np.float32),
        accel.astype(np.float32),
        world_accel.astype(np.float32),
        hold,
        close_steps,
        lift_steps,
    )


class StepControls(NamedTuple):
    """What one step (or a run of steps: leading axes ``...``) applies, in MuJoCo's layout.

    Attributes:
      ctrl: (..., nu) servo targets [rad]: spread, proximal 1-3, distal 1-3.
      mocap_pos: (..., nmocap, 3) [m]; mocap_quat: (..., nmocap, 4) (w first).
      xfrc_applied: (..., nbody, 6) [N, N·m]: the disturbance on the object's centre of mass.
      eq_active: (..., neq) 1 for every equality, the object's hold weld 0 after closing.
    """

    ctrl: np.ndarray
    mocap_pos: np.ndarray
    mocap_quat: np.ndarray
    xfrc_applied: np.ndarray
    eq_active: np.ndarray


def lock_targets(setup: TrialSetup, qpos, fingers=None, xp=np):
    """The driven servos' targets once the hand has closed (its drives hold), (..., D): the hand's
    ``lock`` of its finger joints in ``qpos`` (..., nq) (the Barrett: each proximal and distal joint
    where it stalled plus its servo's torque limit over its gain, so that it keeps squeezing at its
    limit and resists further closing with its full stiffness; ``hand.barrett``); a finger whose
    share ``fingers`` (..., F) is 0 never closed and keeps its open target.
    ``xp``: ``numpy`` or ``jax.numpy``."""
    return setup.hand.lock(qpos[..., setup.finger_qpos], None if fingers is None else xp.asarray(fingers), xp)


def open_controls(setup: TrialSetup, spread, xp=np):
    """The servo targets at placement (..., nu): the pre-shape at ``spread`` (...) and the driven
    servos at the motor command 0 (the open hand; the Barrett's distal servos at their coupling
    offset). ``xp``: ``numpy`` or ``jax.numpy``."""
    hand = setup.hand
    spread = xp.asarray(spread)
    preshape = spread[..., None][..., : len(hand.preshape_names)]
    return xp.concatenate([hand.preshape_controls(preshape, xp), hand.drive(xp.zeros_like(spread), None, xp)], axis=-1)


def step_controls(
    setup: TrialSetup,
    flex,
    lift,
    accel,
    hold,
    hand7,
    obj7,
    spread,
    mass,
    fingers=None,
    lock=None,
    xp=np,
) -> StepControls:
    """The controls of a step, for both back ends (``xp`` = ``numpy`` or ``jax.numpy``).

    Args:
      flex (...), lift (...), accel (..., 3) [m/s^2], hold (...): ``Schedule`` rows.
      hand7 (..., 7), obj7 (..., 7): the palm's and the object's placements; spread (...) [rad]: the
        pre-shape (ignored by a hand without one); mass [kg] of the object (scalar or (...));
        fingers (..., F): the share of the motor command each finger gets (None: all close; 0: the
        finger stays open, for the negative controls).
      lock: None while the hand closes (the driven servos follow the hand's ``drive`` of the motor
        command ``flex``), else the driven targets (..., D) of ``lock_targets``.
    Leading axes broadcast (the C path passes (N, 1, ...) inputs against (T, ...) rows).
    """
    m = setup.model
    flex, lift, accel, hold = (xp.asarray(a) for a in (flex, lift, accel, hold))
    hand7, obj7, spread = xp.asarray(hand7), xp.asarray(obj7), xp.asarray(spread)
    batch = xp.broadcast_shapes(lift.shape, hand7.shape[:-1], spread.shape)
    dtype = hand7.dtype
    hand = setup.hand
    pre = len(hand.preshape_names)
    if lock is None:
        targets = hand.drive(flex, None if fingers is None else xp.asarray(fingers, dtype), xp)
    else:
        targets = xp.asarray(lock)
    targets = xp.broadcast_to(targets, batch + (m.nu - pre,)).astype(dtype)
    preshape = xp.broadcast_to(spread, batch)[..., None].astype(dtype)[..., :pre]
    ctrl = xp.concatenate([hand.preshape_controls(preshape, xp), targets], axis=-1)
    up = xp.stack([xp.zeros_like(lift), xp.zeros_like(lift), lift], axis=-1)
    palm, anchor = (
        (xp.arange(m.nmocap) == k).astype(dtype)[:, None] for k in (setup.mocap, setup.anchor_mocap)
    )  # (nmocap, 1) one-hot rows: the palm's target and the object's anchor
    mpos = palm * (hand7[..., :3] + up)[..., None, :] + anchor * obj7[..., None, :3]
    identity = xp.asarray([1.0, 0.0, 0.0, 0.0], dtype)
    mquat = identity + palm * (hand7[..., None, 3:] - identity) + anchor * (obj7[..., None, 3:] - identity)
    mpos = xp.broadcast_to(mpos, batch + (m.nmocap, 3)).astype(dtype)
    mquat = xp.broadcast_to(mquat, batch + (m.nmocap, 4)).astype(dtype)
    wrench = xp.concatenate([accel * xp.asarray(mass, dtype)[..., None], xp.zeros_like(accel)], axis=-1)
    onehot = (xp.arange(m.nbody) == setup.object_body).astype(dtype)
    xfrc = xp.broadcast_to(onehot[:, None] * wrench[..., None, :], batch + (m.nbody, 6))
    is_hold = (xp.arange(m.neq) == setup.hold_eq).astype(dtype)
    eq = xp.broadcast_to(1.0 - is_hold * (1.0 - hold[..., None]), batch + (m.neq,))
    return StepControls(ctrl, mpos, mquat, xfrc.astype(dtype), eq.astype(dtype))


def pose_to_qpos7(pose: jax.Array) -> jax.Array:
    """(..., 6) pose [x, y, z, ax, ay, az] -> (..., 7) free-joint qpos [x, y, z, qw, qx, qy, qz]."""
    rot = euler_to_matrix(pose[..., 3:])
    return jnp.concatenate([pose[..., :3], matrix_to_quaternion(rot, jnp, scalar_first=True)], axis=-1)


def pose_to_qpos7_numpy(pose: np.ndarray) -> np.ndarray:
    """``pose_to_qpos7`` in float64 NumPy (``geometry``'s extrinsic "xyz" Euler angles, R = Rz Ry Rx; w >= 0):
    the host-side input preparation of every batch, with no JAX dispatch or compile per batch size."""
    pose = np.asarray(pose, dtype=np.float64)
    flat = pose.reshape(-1, 6)
    q = matrix_to_quaternion(euler_to_matrix(flat[:, 3:], np), np, scalar_first=True)
    return np.concatenate([flat[:, :3], q], axis=-1).reshape(pose.shape[:-1] + (7,))


def initial_qpos(setup: TrialSetup, hand7: jax.Array, object7: jax.Array, spread: jax.Array) -> jax.Array:
    """Full qpos (nq,) for one trial: palm free joint, the hand's open pose at its pre-shape ``spread``
    [rad] (``Hand.open_joints``), object."""
    qpos = jnp.asarray(setup.model.qpos0, dtype=hand7.dtype)
    qpos = qpos.at[setup.palm_qpos : setup.palm_qpos + 7].set(hand7)
    qpos = qpos.at[setup.object_qpos : setup.object_qpos + 7].set(object7)
    preshape = jnp.reshape(jnp.asarray(spread, qpos.dtype), (1,))[: len(setup.hand.preshape_names)]
    return qpos.at[setup.finger_qpos].set(setup.hand.open_joints(preshape, jnp).astype(qpos.dtype))


def initial_qpos_rows(setup: TrialSetup, hand7: np.ndarray, object7: np.ndarray, spread: np.ndarray) -> np.ndarray:
    """``initial_qpos`` of each row in NumPy, for the C MuJoCo back end (nothing to compile per
    setup model): hand7, object7 (n, 7), spread (n,) -> qpos (n, nq) float64.

    The rows are assembled in float32, as the JAX program does by default (x64 off), then widened,
    so that both back ends start every trial from the same bits."""
    f32 = np.float32
    hand7, object7 = np.asarray(hand7, f32).reshape(-1, 7), np.asarray(object7, f32).reshape(-1, 7)
    n = len(hand7)
    qpos = np.tile(np.asarray(setup.model.qpos0, f32), (n, 1))
    qpos[:, setup.palm_qpos : setup.palm_qpos + 7] = hand7
    qpos[:, setup.object_qpos : setup.object_qpos + 7] = object7
    preshape = np.asarray(spread, f32).reshape(n, 1)[:, : len(setup.hand.preshape_names)]
    qpos[:, np.asarray(setup.finger_qpos)] = np.asarray(setup.hand.open_joints(preshape, np), f32)
    return qpos.astype(np.float64)


class TrialResult(NamedTuple):
    """Per-trial results (a pytree; every field has a leading batch axis in batched calls).

    Attributes:
      outcome: int, SUCCESS / PARTIAL / FAILURE / COLLISION (``OUTCOME_NAMES``).
      epsilon: Ferrari-Canny epsilon of the closed hand's contacts (-1: no force closure).
      contacts: number of hand-object contacts when the hand has closed.
      shift [m], rotation [rad]: the object's displacement relative to the palm during the
        disturbances (end of the lift's hold to the end).
      lifted: the object was held: at least half the lift height above where it started at the end
        of the lift's hold and at the end, and within ``held_shift`` of where the palm carried it.
      penetration [m]: deepest initial hand-object or hand-table penetration (0 if none). A trial
        deeper than ``collision_depth`` stops at placement: COLLISION, epsilon -1, contacts 0.
      nonfinite: a NaN or inf appeared in the state (the outcome is then FAILURE).
    """

    outcome: jax.Array
    epsilon: jax.Array
    contacts: jax.Array
    shift: jax.Array
    rotation: jax.Array
    lifted: jax.Array
    penetration: jax.Array
    nonfinite: jax.Array


def collision_result(penetration: np.ndarray) -> TrialResult:
    """Results of trials stopped at placement (step 1): COLLISION, epsilon -1, no contacts, no motion.

    ``penetration``: (M,) their initial penetration [m] (deeper than ``collision_depth``).
    """
    m = len(penetration)
    zeros = np.zeros(m, dtype=np.float32)
    return TrialResult(
        outcome=np.full(m, COLLISION, dtype=np.int32),
        epsilon=np.full(m, -1.0, dtype=np.float32),
        contacts=np.zeros(m, dtype=np.int32),
        shift=zeros,
        rotation=zeros.copy(),
        lifted=np.zeros(m, dtype=bool),
        penetration=np.asarray(penetration, dtype=np.float32),
        nonfinite=np.zeros(m, dtype=bool),
    )


def padded_batch_size(n: int, steps: int = 1) -> int:
    """The compiled batch size for ``n`` trials (or contact sets): the next power of two, at least 8;
    with ``steps`` > 1 (a power of two) the next of ``steps`` sizes per octave (``steps`` = 4: 8, 10,
    12, 14, 16, 20, ...), at the price of more compiled shapes for less padding (at most 1 / (1 +
    ``steps``) of a call, against one half).

    Both back ends pad their jitted calls (MJX trials; the C path's read-outs) to it, so that calls of
    nearby sizes share one program; ``mjx_backend.run_batch_mjx`` never compiles more than ``max_batch`` trials
    (larger calls run in chunks of exactly that size), so a process compiles at most a dozen shapes.
    The Warp back end, whose programs compile in seconds and whose calls are the longest, takes
    finer steps (``warp_backend.PAD_STEPS``).
    """
    steps = int(steps)
    if steps < 1 or steps & (steps - 1):
        raise CatgraspInputError(f"steps must be a power of two; got {steps}")
    if n <= 8:
        return 8
    octave = 1 << ((n - 1).bit_length() - 1)  # the power of two below n (n > octave)
    quantum = max(octave // steps, 1)
    return -(-n // quantum) * quantum


def batch_chunks(
    n: int, max_batch: int | None, fixed_batch: int | None = None, steps: int = 1
) -> list[tuple[int, int, int]]:
    """How a batched back end splits ``n`` trials into compiled calls: [(start, trials, compiled size)].

    By default a call of at most ``max_batch`` trials runs in one program of ``padded_batch_size``
    trials (``steps`` sizes per octave), and a larger one in chunks of exactly ``max_batch`` (the
    last padded to ``max_batch``; with ``steps`` > 1 to its own size's bucket). ``fixed_batch``
    makes every chunk exactly that size, whatever ``n``: one compiled program for calls of every size
    (training's search, refinement and Eq. 6 calls), at the price of padding the small ones.
    """
    if fixed_batch is not None:
        if int(fixed_batch) < 1:
            raise CatgraspInputError(f"fixed_batch must be positive; got {fixed_batch}")
        step = int(fixed_batch)
        return [(start, min(step, n - start), step) for start in range(0, n, step)]
    step = n if max_batch is None or n <= max_batch else int(max_batch)
    out = []
    for start in range(0, n, max(step, 1)):
        count = min(step, n - start)
        size = step if step < n and steps == 1 else padded_batch_size(count, steps)
        if max_batch is not None:
            size = min(size, int(max_batch))
        out.append((start, count, size))
    return out


def merge_results(n: int, parts: list[tuple[np.ndarray, TrialResult]]) -> TrialResult:
    """One ``TrialResult`` of ``n`` trials from (indices, results) parts that cover 0 .. n-1 once."""
    parts = [(np.asarray(i), r) for i, r in parts if len(i)]
    fields = {}
    for name in TrialResult._fields:
        template = np.asarray(getattr(parts[0][1], name))
        arr = np.empty((n,) + template.shape[1:], dtype=template.dtype)
        for idx, res in parts:
            arr[idx] = np.asarray(getattr(res, name))
        fields[name] = arr
    return TrialResult(**fields)


def relative_pose(palm7: jax.Array, object7: jax.Array) -> tuple[jax.Array, jax.Array]:
    """The object's position (3,) and orientation (4,) in the palm frame, from free-joint qpos."""
    qp = palm7[3:] / jnp.linalg.norm(palm7[3:])
    qo = object7[3:] / jnp.linalg.norm(object7[3:])
    inv = quaternion_conjugate(qp, jnp, scalar_first=True)
    return quaternion_rotate(inv, object7[:3] - palm7[:3], jnp, True), quaternion_multiply(inv, qo, jnp, True)


def classify(
    palm_qpos: int,
    object_qpos: int,
    config: TrialConfig,
    qpos_start: jax.Array,
    qpos_carried: jax.Array,
    qpos_end: jax.Array,
    penetration: jax.Array,
    epsilon: jax.Array,
    contacts: jax.Array,
    finite: jax.Array,
) -> TrialResult:
    """Outcome of one trial from three qpos snapshots (start, end of the lift's hold, end); rules above.

    ``palm_qpos`` and ``object_qpos`` are the free joints' qpos addresses (``TrialSetup``).
    """
    p, o = palm_qpos, object_qpos
    pos0, rot0 = relative_pose(qpos_carried[p : p + 7], qpos_carried[o : o + 7])
    pos1, rot1 = relative_pose(qpos_end[p : p + 7], qpos_end[o : o + 7])
    shift = jnp.linalg.norm(pos1 - pos0)
    dq = quaternion_multiply(quaternion_conjugate(rot0, jnp, True), rot1, jnp, True)
    rotation = 2.0 * jnp.arctan2(jnp.linalg.norm(dq[1:]), jnp.abs(dq[0]))
    rise = 0.5 * config.lift_height
    lifted = (qpos_carried[o + 2] - qpos_start[o + 2] > rise) & (qpos_end[o + 2] - qpos_start[o + 2] > rise)
    lifted = lifted & (shift < config.held_shift)
    finite = finite & jnp.all(jnp.isfinite(qpos_end)) & jnp.isfinite(epsilon)
    held_still = (shift < config.success_shift) & (rotation < config.success_angle)
    outcome = jnp.where(lifted, jnp.where(held_still, SUCCESS, PARTIAL), FAILURE)
    outcome = jnp.where(penetration > config.collision_depth, COLLISION, outcome)
    outcome = jnp.where(finite, outcome, FAILURE)
    clean = lambda x: jnp.where(finite, x, jnp.nan_to_num(x, nan=-1.0, posinf=-1.0, neginf=-1.0))  # noqa: E731
    return TrialResult(
        outcome=outcome.astype(jnp.int32),
        epsilon=clean(epsilon),
        contacts=contacts.astype(jnp.int32),
        shift=clean(shift),
        rotation=clean(rotation),
        lifted=lifted & finite,
        penetration=jnp.maximum(clean(penetration), 0.0),
        nonfinite=~finite,
    )


def worst_of_worlds(results: TrialResult, xp=jnp) -> TrialResult:
    """Trial results from their W disturbance worlds (every field (..., W): the worlds last): the worst
    outcome (SUCCESS < PARTIAL < FAILURE < COLLISION), the largest shift and rotation, lifted only if
    every world held the object, non-finite if any world was; epsilon, contacts and penetration are the
    closed grasp's, the same in every world. ``xp``: ``numpy`` or ``jax.numpy``."""
    return TrialResult(
        outcome=xp.max(results.outcome, axis=-1),
        epsilon=results.epsilon[..., 0],
        contacts=results.contacts[..., 0],
        shift=xp.max(results.shift, axis=-1),
        rotation=xp.max(results.rotation, axis=-1),
        lifted=xp.all(results.lifted, axis=-1),
        penetration=results.penetration[..., 0],
        nonfinite=xp.any(results.nonfinite, axis=-1),
    )


class ContactSet(NamedTuple):
    """A padded contact list (K slots) in the MJX layout: dist (K,) [m], pos (K, 3) [m, world], normal
    (K, 3) (geom1 -> geom2), geom1, geom2 (K,) ids (-1: an empty slot). NumPy or JAX arrays, with
    leading batch axes where batched (a pytree: it passes through ``vmap``)."""

    dist: Any
    pos: Any
    normal: Any
    geom1: Any
    geom2: Any

    @classmethod
    def empty(cls, slots: int) -> ContactSet:
        """``slots`` unused slots: dist +1 (separated), normal +z, geoms -1."""
        return cls(
            np.ones(slots),
            np.zeros((slots, 3)),
            np.tile([0.0, 0.0, 1.0], (slots, 1)),
            np.full(slots, -1, dtype=np.int32),
            np.full(slots, -1, dtype=np.int32),
        )


def contact_readout(
    hand_geoms: jax.Array, object_geoms: jax.Array, contacts: ContactSet
) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
    """From a padded contact list (K slots) to the hand-object set and the penetration.

    Returns:
      (mask (K,), inward normals (K, 3), hand-object count, deepest hand penetration [m] >= 0).
    MuJoCo's contact normal points from geom1 to geom2; it is flipped where geom1 is the object's,
    so that it always points from the hand into the object.
    """
    dist, normal, geom1, geom2 = contacts.dist, contacts.normal, contacts.geom1, contacts.geom2
    hand = jnp.asarray(hand_geoms)
    obj = jnp.asarray(object_geoms)
    is_hand1 = jnp.isin(geom1, hand)
    is_hand2 = jnp.isin(geom2, hand)
    is_obj1 = jnp.isin(geom1, obj)
    is_obj2 = jnp.isin(geom2, obj)
    touching = dist < 0.0
    hand_obj = touching & ((is_hand1 & is_obj2) | (is_obj1 & is_hand2))
    hand_any = touching & (is_hand1 | is_hand2)
    inward = jnp.where(is_obj1[:, None], -normal, normal)
    depth = jnp.max(jnp.where(hand_any, -dist, 0.0), initial=0.0)
    return hand_obj, inward, jnp.sum(hand_obj), depth


def _topology_key(setup: TrialSetup) -> tuple:
    return setup.obj.topology, setup.model.nq


def check_one_topology(setups: Sequence[TrialSetup]) -> None:
    """Raise ``CatgraspInputError`` unless every setup's object shares the first's collision topology
    (primitive types in order, mesh pieces by their vertices: ``GraspObject.topology``): what one
    compiled MJX program can batch."""
    base = setups[0]
    for sc in setups[1:]:
        if _topology_key(sc) != _topology_key(base):
            raise CatgraspInputError(
                f"objects {base.obj.name!r} and {sc.obj.name!r} have different collision topologies; "
                "one MJX program batches only objects of one topology (sim.run_trials splits such calls)"
            )


class TrialBatch(NamedTuple):
    """A trial call's inputs, checked, the same for every back end (``trial_batch``).

    Attributes:
      setups: the trial setups, one per object. index: (N,) int32, each trial's setup.
      hand7, obj7: (N, 7) the hand's and the object's free-joint qpos [m, quaternion wxyz].
      spread: (N,) finger spread [rad]. fingers: (N, 3) each finger's share of the closing command.
    """

    setups: list[TrialSetup]
    index: np.ndarray
    hand7: np.ndarray
    obj7: np.ndarray
    spread: np.ndarray
    fingers: np.ndarray


def trial_batch(
    setup: TrialSetup | Sequence[TrialSetup],
    poses: np.ndarray,
    object_poses: np.ndarray | None,
    spread: np.ndarray | float | None,
    config: TrialConfig,
    fingers: np.ndarray | None,
    object_index: np.ndarray | None,
) -> TrialBatch:
    """A trial call's inputs, checked, for every back end (``TrialBatch``): the setups as a list, each
    trial's object (N,) int32 (default: all the first) and ``batch_inputs``' hand qpos7, object qpos7,
    spread and finger shares.

    Raises:
      CatgraspInputError: no setups, setups of different hands or physics, bad poses (``batch_inputs``),
        or ``object_index`` not N integers in [0, number of setups).
    """
    setups = [setup] if isinstance(setup, TrialSetup) else list(setup)
    if not setups:
        raise CatgraspInputError("no trial setups given")
    if any(sc.hand != setups[0].hand or sc.physics != setups[0].physics for sc in setups[1:]):
        raise CatgraspInputError("the setups of one trial call must share their hand and their physics")
    hand7, obj7, spread, fingers = batch_inputs(setups[0], poses, object_poses, spread, config, fingers)
    n = hand7.shape[0]
    if object_index is None:
        return TrialBatch(setups, np.zeros(n, dtype=np.int32), hand7, obj7, spread, fingers)
    index = np.asarray(object_index)
    whole = index.dtype.kind in "iu" or (index.dtype.kind == "f" and np.all(index == np.round(index)))
    if index.shape != (n,) or not whole or np.any(index < 0) or np.any(index >= len(setups)):
        raise CatgraspInputError(f"object_index must be (N,) = ({n},) integers in [0, {len(setups)})")
    return TrialBatch(setups, index.astype(np.int32), hand7, obj7, spread, fingers)


class ClosedContacts(NamedTuple):
    """The closed grasp's hand-object contacts of M trials, for the exact epsilons on the host:
    pos (M, K, 3) [m], inward unit normals (M, K, 3), mask (M, K) real contacts, com (M, 3) [m]."""

    pos: np.ndarray
    inward: np.ndarray
    mask: np.ndarray
    com: np.ndarray


def screened_trials(
    n: int,
    screen: Callable[[], np.ndarray],
    run: Callable[[np.ndarray], tuple[TrialResult, ClosedContacts | None]],
    config: TrialConfig,
    quality: QualityOptions,
    max_radius: np.ndarray | None = None,
) -> TrialResult:
    """A trial call of ``n`` trials as every back end makes it, from the back end's own primitives.

    1. ``screen()``: the hand-object penetration (n,) [m] of every trial at placement (step 1);
    2. the trials deeper than ``config.collision_depth`` stop there (``collision_result``);
    3. ``run(live)``: the full trial of the others (``live``: their indices, ascending) -> their
       ``TrialResult`` and the closed grasps' contacts, or None where the back end scored them exactly
       already (C MuJoCo classifies on the host with qhull's values);
    4. the search's epsilons in (0, ``quality.exact_below``) replaced by qhull's
       (``quality.exact_small_epsilon``; ``max_radius`` (n,): each trial's torque scale [m]);
    5. the parts merged into trial order (``merge_results``).
    """
    depth0 = np.asarray(screen())
    hit = depth0 > config.collision_depth
    dead, live = np.flatnonzero(hit), np.flatnonzero(~hit)
    parts = [(dead, collision_result(depth0[dead]))]
    if len(live):
        res, closed = run(live)
        if closed is not None:
            rho = np.asarray(max_radius)[live]
            eps = exact_small_epsilon(res.epsilon, closed.pos, closed.inward, closed.mask, closed.com, rho, quality)
            res = res._replace(epsilon=eps)
        parts.append((live, res))
    return merge_results(n, parts)


def setup_quality(setup: TrialSetup, quality: QualityOptions) -> QualityOptions:
    """``quality`` with the epsilon's friction cones at ``setup``'s hand-object friction
    (``TrialSetup.hand_friction``) unless it names its own (``QualityOptions.friction``): every back end
    scores the contact its simulation holds."""
    return quality if quality.friction is not None else quality._replace(friction=setup.hand_friction)


def split_by_topology(batch: TrialBatch) -> list[tuple[np.ndarray, TrialBatch]]:
    """``batch`` split by the collision topology of its objects, for the back ends that compile one
    program per topology (MJX-JAX, Warp): [(trial indices in ``batch`` (M,), their batch)], one per
    topology that has trials, in the order of the setups.

    Each part holds every setup of its topology, whether or not its trials use them all, re-indexed
    into that list: the objects' fields keep one shape from call to call (a planner validating on a
    varying few of a model's objects compiles once). Procedural objects of one category share one
    topology: one part, ``batch`` itself. Imported meshes each have their own."""
    groups: dict[tuple, list[int]] = {}
    for k, sc in enumerate(batch.setups):
        groups.setdefault(_topology_key(sc), []).append(k)
    if len(groups) == 1:
        return [(np.arange(len(batch.index)), batch)]
    parts = []
    for members in groups.values():
        rows = np.flatnonzero(np.isin(batch.index, members))
        if not len(rows):
            continue
        remap = np.full(len(batch.setups), -1, dtype=np.int32)
        remap[members] = np.arange(len(members), dtype=np.int32)
        part = TrialBatch(
            [batch.setups[k] for k in members],
            remap[batch.index[rows]],
            batch.hand7[rows],
            batch.obj7[rows],
            batch.spread[rows],
            batch.fingers[rows],
        )
        parts.append((rows, part))
    return parts


def batch_inputs(
    setup: TrialSetup,
    poses: np.ndarray,
    object_poses: np.ndarray | None,
    spread: np.ndarray | float | None,
    config: TrialConfig,
    fingers: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Validate and broadcast trial inputs: hand qpos7 (N, 7), object qpos7 (N, 7), spread (N,) (the
    hand's pre-shape, within its range; 0 for a hand without one) and finger shares (N, F) in [0, 1]
    (default: every finger closes; ``step_controls``)."""
    poses = np.asarray(poses, dtype=np.float64)
    if poses.ndim == 1:
        poses = poses[None]
    if poses.ndim != 2 or poses.shape[1] != 6:
        raise CatgraspInputError(f"poses must have shape (N, 6) [x, y, z, ax, ay, az]; got {poses.shape}")
    if not np.all(np.isfinite(poses)):
        raise CatgraspInputError("poses contain NaN or inf")
    n = poses.shape[0]
    hand7 = pose_to_qpos7_numpy(poses)
    if object_poses is None:
        obj7 = np.tile([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0], (n, 1))
    else:
        obj7 = pose_to_qpos7_numpy(np.broadcast_to(np.asarray(object_poses, dtype=np.float64), (n, 6)))
    spread = np.broadcast_to(np.asarray(0.0 if spread is None else spread, dtype=np.float64), (n,))
    setup.hand.check_preshape(spread)
    count = setup.hand.fingers
    shares = np.ones((n, count)) if fingers is None else np.asarray(fingers, dtype=np.float64)
    if shares.shape not in ((count,), (n, count)) or not np.all((shares >= 0.0) & (shares <= 1.0)):
        raise CatgraspInputError(
            f"fingers must be ({count},) or (N, {count}) shares in [0, 1] (the {setup.hand.name} hand); "
            f"got shape {shares.shape}"
        )
    return hand7, obj7, np.array(spread), np.array(np.broadcast_to(shares, (n, count)))


@functools.partial(jax.jit, static_argnames=("options",))
def grasp_metrics(
    hand_geoms: jax.Array,
    object_geoms: jax.Array,
    contacts: ContactSet,
    com: jax.Array,
    max_radius: jax.Array,
    options: QualityOptions = QualityOptions(),
) -> tuple[jax.Array, ...]:
    """Batched (N, K) contact lists ``contacts`` and centres of mass ``com`` (N, 3) -> (epsilon (N,) of
    the JAX search, hand-object contacts (N,), penetration (N,) [m], hand-object mask (N, K), inward
    normals (N, K, 3)): ``contact_readout``
    and ``quality.epsilon_quality`` per list (the last two for ``quality.exact_small_epsilon``)."""

    def one(contact_set, c):
        mask, inward, count, depth = contact_readout(hand_geoms, object_geoms, contact_set)
        return (
            epsilon_quality(contact_set.pos, inward, mask, c, max_radius, options=options),
            count,
            depth,
            mask,
            inward,
        )

    return jax.vmap(one)(contacts, com)


@jax.jit
def hand_penetration(
    hand_geoms: jax.Array, object_geoms: jax.Array, dist: jax.Array, geom1: jax.Array, geom2: jax.Array
) -> jax.Array:
    """Batched (N, K) contact lists -> deepest hand-object or hand-table penetration (N,) [m] >= 0."""
    unused = jnp.zeros(dist.shape[1:] + (3,), dist.dtype)  # positions and normals do not enter the depth

    def one(d, g1, g2):
        return contact_readout(hand_geoms, object_geoms, ContactSet(d, unused, unused, g1, g2))[3]

    return jax.vmap(one)(dist, geom1, geom2)


@functools.partial(jax.jit, static_argnums=(0, 1, 2))
def classify_batch(palm_qpos: int, object_qpos: int, config: TrialConfig, *args: jax.Array) -> TrialResult:
    """``classify`` over a leading batch axis of every array argument."""
    return jax.vmap(lambda *a: classify(palm_qpos, object_qpos, config, *a))(*args)
