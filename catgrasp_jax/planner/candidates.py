"""Stage 4 of the planner: the candidates, their checks and their validation (beyond the paper).

The multistart's distinct start results are the candidates (``merge_starts``). Each is checked
(``check_candidates``): it is rejected when the open hand contains more than
``max_penetrating_points`` observed points (``sim.clearance``; with ``approach_distance`` also
anywhere along the straight approach), when its palm is below ``z_min`` or when it leaves the
robot's ``workspace``. Then each is validated (``validate``): the grasp trial (``sim.run_trials``)
on the ``validation_models`` best-fitting registered training models, model i placed at its
registration T_i; a candidate's *expected stability* is the φ-weighted share of those models on
which it succeeded (``expected_stability``). With ``PlannerConfig.validation_jitter`` each model's
trial also runs with the palm moved by that much along ±x and ±y of the base frame (``JITTER``), and a
model counts by its mean success over the five: a grasp that holds only where it was planned, and
drops a few millimetres away, is worth less to a robot whose calibration is off by that much. With
C MuJoCo the candidates are validated lazily (``PlannerConfig.lazy_validation``).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import numpy as np

from catgrasp_jax.geometry import euler_to_matrix
from catgrasp_jax.optimize import MultistartResult
from catgrasp_jax.perception.registration import Fit
from catgrasp_jax.planner.config import PlannerConfig
from catgrasp_jax.planner.mixture import Mixtures
from catgrasp_jax.sim.api import resolve_backend
from catgrasp_jax.sim.category import SimulatedCategory
from catgrasp_jax.sim.clearance import batch_points_in_hand, points_in_hand
from catgrasp_jax.sim.mujoco_backend import default_threads
from catgrasp_jax.sim.trial import SUCCESS
from catgrasp_jax.workspace import Workspace

__all__ = [
    "APPROACH_STEP",
    "JITTER",
    "Candidate",
    "Checked",
    "approach_path",
    "check_candidates",
    "expected_stability",
    "lazy_by_default",
    "merge_starts",
    "validate",
    "validation_models",
]

#: Spacing [m] of the open-hand checks along the approach path.
APPROACH_STEP = 0.01
#: The palm offsets (directions, times ``validation_jitter``) of a jittered validation, nominal first.
JITTER = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, -1.0, 0.0]])


class Checked(NamedTuple):
    """A candidate after its checks, before its validation.

    Attributes:
      pose: (6,) palm pose [m, rad]. spread: finger spread [rad] (that of the start's demonstration).
      starts: the model indices whose starts converged here. log_objective: exact log f.
      penetrating_points: observed points inside the open hand. rejected: "" or the reasons.
      validate_on: (V,) the models it is to be validated on (best-fitting first; empty when the
        planner does not validate).
    """

    pose: np.ndarray
    spread: float
    starts: tuple[int, ...]
    log_objective: float
    penetrating_points: int
    rejected: str
    validate_on: np.ndarray


class Candidate(NamedTuple):
    """One distinct start result and its checks.

    Attributes:
      pose: (6,) palm pose [m, rad]. spread: finger spread [rad] (that of the start's demonstration).
      starts: the model indices whose starts converged here. log_objective: exact log f.
      stability: φ-weighted share of the validation models on which the trial succeeded (NaN if not
        validated). outcomes, epsilons: (V,) per validation model (``validated_on`` lists them).
      penetrating_points: observed points inside the open hand. rejected: "" or the reason.
    """

    pose: np.ndarray
    spread: float
    starts: tuple[int, ...]
    log_objective: float
    stability: float
    outcomes: np.ndarray
    epsilons: np.ndarray
    validated_on: tuple[int, ...]
    penetrating_points: int
    rejected: str


def merge_starts(
    poses: np.ndarray, valid: np.ndarray, order: np.ndarray, tol_pos: float, tol_ang: float
) -> list[list[int]]:
    """Group start results (M, 6) closer than the tolerances [m, rad]; groups in ``order`` (best
    objective first), each listing its starts, its first the best."""
    groups: list[list[int]] = []
    for s in order:
        if not valid[s]:
            continue
        for g in groups:
            d = poses[s] - poses[g[0]]
            d[3:] = (d[3:] + np.pi) % (2.0 * np.pi) - np.pi  # wrapped angle differences (NumPy: no dispatch)
            if np.all(np.abs(d[:3]) < tol_pos) and np.all(np.abs(d[3:]) < tol_ang):
                g.append(int(s))
                break
        else:
            groups.append([int(s)])
    return groups


def approach_path(pose: np.ndarray, distance: float, step: float = APPROACH_STEP) -> np.ndarray:
    """(P, 6) palm poses from ``distance`` [m] back along the palm's -z up to ``pose`` (6,), every
    ``step`` [m] or closer (the grasp pose itself is the last)."""
    pose = np.asarray(pose, dtype=float)
    count = max(1, int(np.ceil(distance / step)))
    back = np.linspace(distance, 0.0, count + 1)
    approach = euler_to_matrix(pose[3:], np)[:, 2]
    path = np.repeat(pose[None], count + 1, axis=0)
    path[:, :3] -= back[:, None] * approach
    return path


def validation_models(weights: np.ndarray, count: int) -> np.ndarray:
    """The ``count`` models of largest φ weight (M,), best first (0: all of them)."""
    order = np.argsort(-weights, kind="stable")
    return order if count <= 0 else order[: min(count, len(order))]


def _start_spread(task: np.ndarray, mask: np.ndarray, quality: np.ndarray, spreads: np.ndarray, label: int) -> float:
    """The spread of a model's start: that of its start component, the model's highest-quality
    component of the task (``task``, ``mask``, ``quality``, ``spreads``: the model's (K,) rows)."""
    ks = np.flatnonzero((task == label) & mask)
    return float(spreads[ks[np.argmax(quality[ks])]]) if len(ks) else 0.0


def check_candidates(
    result: MultistartResult,
    mixtures: Mixtures,
    label: int,
    clouds: list[np.ndarray],
    workspaces: list[Workspace | None],
    sim: SimulatedCategory,
    config: PlannerConfig,
) -> list[list[Checked]]:
    """The distinct start results of every scene (``merge_starts``) with their checks (module docstring).

    The open-hand counts of every candidate (and its approach path) of every scene are one
    ``clearance.batch_points_in_hand`` call on an accelerator, NumPy's ``points_in_hand`` per candidate
    on the CPU."""
    task, mask, quality = (np.asarray(a) for a in (mixtures.scenes.task, mixtures.scenes.mask, mixtures.scenes.quality))
    found = []  # (scene, group, pose, spread) per candidate
    for s in range(len(clouds)):
        order = np.argsort(-result.start_log_objective[s], kind="stable")
        groups = merge_starts(
            result.start_pose[s], result.start_valid[s], order, config.merge_position, config.merge_angle
        )
        for g in groups:
            m0 = g[0]
            pose = result.start_pose[s, m0].astype(np.float64)
            spread = _start_spread(task[s, m0], mask[s, m0], quality[s, m0], mixtures.spreads[s, m0], label)
            found.append((s, g, pose, spread))
    # The poses to check per candidate: the grasp, then its approach path (which ends at the grasp).
    paths = [
        approach_path(pose, config.approach_distance) if config.approach_distance > 0 else pose[None]
        for _, _, pose, _ in found
    ]
    counts = _open_hand_counts(found, paths, clouds, sim, config.penetration_margin)
    outside = [""] * len(found)  # the workspace's verdicts, one batched call per scene (the arm's IK)
    for s in {s for s, _, _, _ in found if workspaces[s] is not None}:
        ks = [k for k, f in enumerate(found) if f[0] == s]
        for k, reason in zip(ks, workspaces[s].violations(np.stack([found[k][2] for k in ks])), strict=True):
            outside[k] = reason
    out: list[list[Checked]] = [[] for _ in clouds]
    for (s, g, pose, spread), on_path, out_of_limits in zip(found, counts, outside, strict=True):
        pts = int(on_path[-1])
        rejected = []
        if pts > config.max_penetrating_points:
            rejected.append(f"passes through {pts} observed points")
        if config.approach_distance > 0 and pts <= config.max_penetrating_points:
            if int(np.max(on_path)) > config.max_penetrating_points:
                rejected.append(f"the approach passes through {int(np.max(on_path))} observed points")
        if pose[2] < config.z_min - 1e-6:
            rejected.append("palm below the table bound")
        if out_of_limits:
            rejected.append(out_of_limits)
        models = mixtures.fit_weights[s]
        on = validation_models(models, config.validation_models) if config.validate else np.array([], int)
        out[s].append(
            Checked(pose, spread, tuple(g), float(result.start_log_objective[s, g[0]]), pts, "; ".join(rejected), on)
        )
    return out


def _batched_checks() -> bool:
    """Whether the open-hand checks run as one JAX program (on an accelerator) or in NumPy."""
    return jax.default_backend() != "cpu"


def _open_hand_counts(found, paths, clouds, sim: SimulatedCategory, margin: float) -> list[np.ndarray]:
    """Observed points inside the open hand at every pose of each candidate's path: one batched JAX
    call on an accelerator, NumPy per candidate on the CPU."""
    if not _batched_checks() or not found:
        return [
            points_in_hand(path, clouds[s], sim.hand_shape(spread), margin)
            for (s, _, _, spread), path in zip(found, paths, strict=True)
        ]
    lengths = [len(p) for p in paths]
    scene = np.repeat([s for s, _, _, _ in found], lengths)
    shapes = [sim.hand_shape(spread) for (_, _, _, spread), n in zip(found, lengths, strict=True) for _ in range(n)]
    flat = batch_points_in_hand(np.concatenate(paths), scene, clouds, shapes, margin)
    return np.split(flat, np.cumsum(lengths)[:-1])


def expected_stability(outcomes: np.ndarray, weights: np.ndarray) -> float:
    """The φ-weighted share (``weights`` (V,) of the validation models) of successful ``outcomes`` (V,)."""
    return float(np.sum(weights * (np.asarray(outcomes) == SUCCESS)) / np.sum(weights))


def lazy_by_default(backend: str, trials: int) -> bool:
    """``PlannerConfig.lazy_validation=None``'s choice: lazy with C MuJoCo when the trials outnumber
    the threads its rollout runs on (the CPUs this process may use), where every round costs about
    one trial per thread; all at once otherwise (a round of at most one trial per thread costs about
    one trial, so rounds only add up; batched back ends run one call)."""
    return backend == "mujoco" and trials > default_threads()


def validate(
    checked: list[list[Checked]],
    all_fits: list[list[Fit]],
    fit_weights: np.ndarray,
    sim: SimulatedCategory,
    config: PlannerConfig,
    mesh=None,
) -> list[list[Candidate]]:
    """Run every checked candidate's trials and return the candidates with their expected stability.

    Eager (``PlannerConfig.lazy_validation`` off; the default with MJX): every trial of every scene in
    one batched call. Lazy: in rounds, one candidate per scene per round, best objective first
    (unrejected before rejected), a scene stopping at its first unrejected candidate that passes the
    threshold; after ``PlannerConfig.lazy_rounds`` rounds the candidates left of the undecided scenes
    in one call; candidates never reached keep NaN stability and no outcomes.
    """
    offsets = JITTER * config.validation_jitter if config.validation_jitter > 0 else JITTER[:1]
    jobs = [
        (s, c, int(i), j)
        for s, rows in enumerate(checked)
        for c, row in enumerate(rows)
        for i in row.validate_on
        for j in range(len(offsets))
    ]
    trials: dict[tuple[int, int], dict[tuple[int, int], tuple[int, float]]] = {}

    def run(batch: list[tuple[int, int, int, int]]) -> None:
        """Trials of ``batch`` (scene, candidate, model, offset) in one call; results into ``trials``."""
        if not batch:
            return
        poses = np.stack([checked[s][c].pose for s, c, _, _ in batch])
        poses[:, :3] += offsets[[j for _, _, _, j in batch]]
        res = sim.run_trials(
            poses,
            object_poses=np.stack([all_fits[s][i].pose for s, _, i, _ in batch]),
            spread=np.array([checked[s][c].spread for s, c, _, _ in batch]),
            object_index=np.array([i for _, _, i, _ in batch]),
            config=config.trial_config,
            backend=backend,
            mesh=mesh,
            **options,
        )
        for n, (s, c, i, j) in enumerate(batch):
            trials.setdefault((s, c), {})[(i, j)] = (int(res.outcome[n]), float(res.epsilon[n]))

    def nominal(s: int, c: int) -> list[tuple[int, float]]:
        """(outcome, epsilon) per validation model at the planned pose, in ``validate_on``'s order."""
        return [trials[(s, c)][(int(i), 0)] for i in checked[s][c].validate_on]

    def stability(s: int, c: int) -> float:
        on = checked[s][c].validate_on
        held = np.array([np.mean([trials[(s, c)][(int(i), j)][0] == SUCCESS for j in range(len(offsets))]) for i in on])
        w = fit_weights[s][list(on)]
        return float(np.sum(w * held) / np.sum(w))

    # One back end for every round: "auto" weighs the whole batch's trials (a single scene's few go to
    # C MuJoCo on the host even beside a GPU, ``sim.api.SMALL_BATCH``).
    backend = resolve_backend(config.backend, len(jobs), config.trial_config.disturbances)
    options = {"max_batch": int(config.trial_batch)} if config.trial_batch and backend in ("mjx", "warp") else {}
    lazy = config.lazy_validation
    if lazy is None:
        lazy = lazy_by_default(backend, len(jobs))
    if not lazy:
        run(jobs)
    else:
        queue = {
            s: [
                c
                for c in sorted(
                    range(len(rows)), key=lambda c, rows=rows: (bool(rows[c].rejected), -rows[c].log_objective)
                )
                if len(rows[c].validate_on)
            ]
            for s, rows in enumerate(checked)
        }
        queue = {s: q for s, q in queue.items() if q}
        rounds = 0
        while queue:
            if config.lazy_rounds is not None and rounds == config.lazy_rounds:
                # the rest of the undecided scenes at once: validated as fully as without rounds
                run([job for job in jobs if job[1] in queue.get(job[0], ())])
                break
            rounds += 1
            batch = {s: q.pop(0) for s, q in queue.items()}
            run([job for job in jobs if batch.get(job[0]) == job[1]])
            for s, c in batch.items():
                passed = not checked[s][c].rejected and stability(s, c) >= config.stability_threshold
                # the rejected ones matter only when every candidate is rejected (the last fallback)
                only_rejected_left = not queue[s] or (checked[s][queue[s][0]].rejected and not checked[s][c].rejected)
                if passed or only_rejected_left:
                    del queue[s]
    out = []
    for s, rows in enumerate(checked):
        scene = []
        for c, row in enumerate(rows):
            done = nominal(s, c) if (s, c) in trials else []
            scene.append(
                Candidate(
                    row.pose,
                    row.spread,
                    row.starts,
                    row.log_objective,
                    stability(s, c) if done else float("nan"),
                    np.array([o for o, _ in done], dtype=int),
                    np.array([e for _, e in done], dtype=float),
                    tuple(int(i) for i in row.validate_on) if done else (),
                    row.penetrating_points,
                    row.rejected,
                )
            )
        out.append(scene)
    return out
