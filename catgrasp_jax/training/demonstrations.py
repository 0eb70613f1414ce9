"""Demonstrated task grasps found automatically, and the covariance exploration of Eq. 6.

The paper had users demonstrate one grasp per training object and task, and derived each grasp's
covariance by stepping every DOF away from it in simulation until the grasp turned unstable (§3.2):

    Delta_j = (Delta_j^+ + Delta_j^-) / 2 = c sigma_j,   c = 3,   Sigma_ik = diag(sigma_j^2)      (6)

``find_demonstrations`` replaces the user: for each (object, task) job it samples candidate poses in
the task's search region (``tasks.TaskRule``), runs every job's samples as one batch of grasp trials
(``sim.run_trials``, ``backend="auto"``), keeps the successful trial with the best epsilon, then
samples again closer around it (refinement) and keeps the better. A job that no sample makes stable
returns ``None`` (the caller reports it).

``explore_covariance`` runs every DOF, both directions and all step sizes of one or many grasps in one
batched call of the trial, takes in each direction the largest step before the first failing one,
then narrows that bracket (that step to the next) in one more batched call: ``bisections = b`` cuts it
at 2^b - 1 evenly spaced points at once, the resolution of b bisections in one call where b
sequential halvings would take b (on a batch machine a call costs its length, not its width); the
bracket width left is the resolution reported. A step counts as stable when its trial outcome is
SUCCESS. The whole exploration is two trial calls, whatever the number of grasps.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import jax
import numpy as np

from catgrasp_jax.category_model import Demonstration
from catgrasp_jax.errors import CatgraspInputError
from catgrasp_jax.geometry import wrap_angle
from catgrasp_jax.sim import resolve_backend, run_trials
from catgrasp_jax.sim.setup import TrialSetup
from catgrasp_jax.sim.trial import SUCCESS, TrialConfig
from catgrasp_jax.training.tasks import TaskRule

__all__ = ["TRAINING_BATCH", "ExplorationConfig", "category_trials", "explore_covariance", "find_demonstrations"]


#: Trials per compiled call of every training round on an accelerator (``trial.batch_chunks``'s
#: ``fixed_batch``): the search, the refinement and the two Eq. 6 calls of a category differ in size,
#: and one shape for all of them is traced and compiled once per process (and loaded once from
#: JAX's persistent compilation cache), where a bucket per size cost 20-30 s each even when cached.
TRAINING_BATCH = 512


def category_trials(
    setups: Sequence[TrialSetup],
    poses: np.ndarray,
    spread: np.ndarray,
    object_index: np.ndarray,
    config: TrialConfig,
    backend: str,
):
    """One training round's trials (N poses, (N,) spreads and object indices) on the resolved back end
    (``"auto"`` weighs the round's size, ``sim.api.SMALL_BATCH``); batched back ends on an accelerator
    run them in chunks of exactly ``TRAINING_BATCH``."""
    which = resolve_backend(backend, len(poses), config.disturbances)
    options = {}
    if which in ("mjx", "warp") and jax.default_backend() != "cpu":
        options["fixed_batch"] = TRAINING_BATCH
    return run_trials(setups, poses, spread=spread, config=config, backend=which, object_index=object_index, **options)


def _stable(res) -> np.ndarray:
    return (np.asarray(res.outcome) == SUCCESS) & (np.asarray(res.epsilon) > 0)


def find_demonstrations(
    setups: Sequence[TrialSetup],
    jobs: Sequence[tuple[int, TaskRule]],
    samples: int = 48,
    refine: int = 16,
    seed: int = 0,
    config: TrialConfig = TrialConfig(),
    backend: str = "auto",
    retry: int = 2,
    object_indices: Sequence[int] | None = None,
) -> list[Demonstration | None]:
    """The best stable grasp for each job ``(k, rule)``: ``rule``'s task on ``setups[k]``'s object.

    For every job, ``samples`` poses are drawn uniformly in the task's region; where none is stable
    (outcome SUCCESS with epsilon > 0) a second round draws ``retry x samples`` poses in a region
    1.5 times as wide (0 skips it); the best stable pose is then refined by ``refine`` local samples.
    Each round runs every job's trials in one batched ``run_trials`` call (objects batched through
    ``object_index``: one MJX program for the whole category on a GPU). Each job draws from its own
    generator seeded by (``seed``, object index), so a job's result does not depend on the others.
    Returns one ``Demonstration`` (object frame) or None per job.
    """
    setups = list(setups)
    index = [k for k, _ in jobs] if object_indices is None else list(object_indices)
    rngs = [np.random.default_rng([31, int(seed), int(i)]) for i in index]

    def trials(poses: list[np.ndarray], spreads: list[np.ndarray], which: list[int]):
        obj = np.concatenate([np.full(len(p), jobs[j][0]) for p, j in zip(poses, which, strict=True)])
        res = category_trials(setups, np.concatenate(poses), np.concatenate(spreads), obj, config, backend)
        bounds = np.cumsum([0] + [len(p) for p in poses])
        return [_rows(res, bounds[n], bounds[n + 1]) for n in range(len(poses))]

    drawn = [rule.sample(setups[k].obj, samples, rngs[j]) for j, (k, rule) in enumerate(jobs)]
    results = trials([d[0] for d in drawn], [d[1] for d in drawn], list(range(len(jobs))))
    again = [j for j, r in enumerate(results) if not np.any(_stable(r))] if retry > 0 else []
    if again:
        for j in again:
            k, rule = jobs[j]
            wide = replace(rule, half_width=tuple(1.5 * np.asarray(rule.half_width)))
            drawn[j] = wide.sample(setups[k].obj, retry * samples, rngs[j])
        for j, r in zip(again, trials([drawn[j][0] for j in again], [drawn[j][1] for j in again], again), strict=True):
            results[j] = r
    best: list[tuple[np.ndarray, float, float] | None] = []
    for j, r in enumerate(results):
        ok = _stable(r)
        if not np.any(ok):
            best.append(None)
            continue
        b = int(np.flatnonzero(ok)[np.argmax(np.asarray(r.epsilon)[ok])])
        best.append((drawn[j][0][b], float(drawn[j][1][b]), float(r.epsilon[b])))
    found = [j for j, b in enumerate(best) if b is not None]
    if refine and found:
        local = []
        for j in found:
            width = 0.25 * np.asarray(jobs[j][1].half_width).clip(max=0.2)
            loc = best[j][0] + rngs[j].normal(size=(refine, 6)) * width
            loc[:, 3:] = np.asarray(wrap_angle(loc[:, 3:]))
            local.append(loc)
        refined = trials(local, [np.full(refine, best[j][1]) for j in found], found)
        for j, loc, r in zip(found, local, refined, strict=True):
            ok = _stable(r) & (np.asarray(r.epsilon) > best[j][2])
            if np.any(ok):
                k = int(np.flatnonzero(ok)[np.argmax(np.asarray(r.epsilon)[ok])])
                best[j] = (loc[k], best[j][1], float(r.epsilon[k]))
    return [
        None if b is None else Demonstration(int(index[j]), jobs[j][1].task, b[0], b[1], b[2], SUCCESS)
        for j, b in enumerate(best)
    ]


def _rows(res, lo: int, hi: int):
    """Rows ``lo:hi`` of a ``TrialResult`` of NumPy arrays."""
    return type(res)(*[np.asarray(a)[lo:hi] for a in res])


@dataclass(frozen=True)
class ExplorationConfig:
    """Step grids per DOF group (m for x, y, z; rad for the angles), bisection depth and c of Eq. 6.

    ``bisections = b``: the bracket after the grid is narrowed to 1/2^b of its width (2^b - 1 points in
    one call)."""

    position_steps: tuple[float, ...] = (0.004, 0.008, 0.012, 0.018, 0.026, 0.036, 0.05)
    angle_steps: tuple[float, ...] = (0.05, 0.1, 0.16, 0.24, 0.34, 0.48, 0.65)
    bisections: int = 2
    c: float = 3.0

    def __post_init__(self):
        if not 0 <= int(self.bisections) <= 6:
            raise CatgraspInputError(f"bisections must be 0 .. 6 (2^b - 1 points per bracket); got {self.bisections}")
        if self.c <= 0:
            raise CatgraspInputError(f"c must be positive; got {self.c}")


def _cut_brackets(setups, owner, theta, spread, lo, hi, k: int, config: TrialConfig, backend: str):
    """Narrow every bracket [lo, hi] (n, 6, 2) to one of its k + 1 equal parts in one trial call.

    The k interior points of every DOF and direction run together; the new bracket ends at the first
    failing point (the same rule as the grid: the largest step before the first failure), so k = 2^b - 1
    points give the resolution of b bisections in one call of (n x 6 x 2 x k) trials instead of b calls.
    """
    n = theta.shape[0]
    frac = np.arange(1, k + 1) / (k + 1)
    points = lo[..., None] + (hi - lo)[..., None] * frac  # (n, 6, 2, k)
    sign = np.array([1.0, -1.0])[None, :, None]
    probe = np.broadcast_to(theta[:, None, None, None, :], (n, 6, 2, k, 6)).copy()
    for j in range(6):
        probe[:, j, :, :, j] += sign * points[:, j]
    res = category_trials(
        setups, probe.reshape(-1, 6), np.repeat(spread, 6 * 2 * k), np.repeat(owner, 6 * 2 * k), config, backend
    )
    ok = (np.asarray(res.outcome) == SUCCESS).reshape(n, 6, 2, k)
    first_fail = np.where(~ok, np.arange(k), k).min(axis=-1)[..., None]  # (n, 6, 2, 1): k if none fails
    edges = np.concatenate([lo[..., None], points, hi[..., None]], axis=-1)  # (n, 6, 2, k + 2)
    return np.take_along_axis(edges, first_fail, -1)[..., 0], np.take_along_axis(edges, first_fail + 1, -1)[..., 0]


def _steps(cfg: ExplorationConfig) -> np.ndarray:
    """(6, S) step grid per DOF."""
    pos, ang = np.asarray(cfg.position_steps), np.asarray(cfg.angle_steps)
    if pos.shape != ang.shape:
        raise CatgraspInputError("position_steps and angle_steps need the same length")
    return np.stack([pos, pos, pos, ang, ang, ang])


def explore_covariance(
    setup: TrialSetup | Sequence[TrialSetup],
    demos: list[Demonstration],
    cfg: ExplorationConfig = ExplorationConfig(),
    config: TrialConfig = TrialConfig(),
    backend: str = "auto",
) -> list[Demonstration]:
    """Eq. 6 for every demonstration: returns them with ``sigma`` and ``resolution``.

    ``setup`` is the demonstrations' object, or a list of setups indexed by each demonstration's
    ``object_index`` (a whole category at once). Batched: first one call with (demos x 6 DOF x 2
    directions x S steps) trials, then one call with (demos x 6 x 2 x (2^bisections - 1)) trials.
    """
    if not demos:
        return []
    if isinstance(setup, TrialSetup):
        setups, owner = [setup], np.zeros(len(demos), dtype=int)
    else:
        setups, owner = list(setup), np.array([d.object_index for d in demos])
    steps = _steps(cfg)
    n, s = len(demos), steps.shape[1]
    theta = np.stack([d.theta for d in demos])
    spread = np.array([d.spread for d in demos])
    # Poses: (n, 6 dof, 2 dirs, s) -> flat.
    sign = np.array([1.0, -1.0])
    offsets = np.zeros((n, 6, 2, s, 6))
    for j in range(6):
        offsets[:, j, :, :, j] = sign[None, :, None] * steps[j][None, None, :]
    poses = theta[:, None, None, None, :] + offsets
    sp = np.broadcast_to(spread[:, None, None, None], (n, 6, 2, s))
    res = category_trials(setups, poses.reshape(-1, 6), sp.reshape(-1), np.repeat(owner, 6 * 2 * s), config, backend)
    stable = (res.outcome == SUCCESS).reshape(n, 6, 2, s)
    # Largest step before the first failure: lo (stable, 0 if the first step fails), hi (first failure).
    first_fail = np.where(~stable, np.arange(s), s).min(axis=-1)  # (n, 6, 2)
    grid = np.concatenate([np.zeros((6, 1)), steps, 2.0 * steps[:, -1:]], axis=1)  # index 0 = no step
    dof = np.arange(6)[None, :, None]
    lo, hi = grid[dof, first_fail], grid[dof, first_fail + 1]  # (n, 6, 2)
    # Stable across the whole grid: the bracket is the last step to twice it.
    if cfg.bisections > 0:
        lo, hi = _cut_brackets(setups, owner, theta, spread, lo, hi, 2**cfg.bisections - 1, config, backend)
    delta = 0.5 * (lo[..., 0] + lo[..., 1])  # (n, 6): Delta_j = (Delta+ + Delta-) / 2
    # A DOF that fails at its first step either way still gets the smallest grid step / 2 as its scale.
    delta = np.maximum(delta, 0.5 * steps[:, 0][None, :])
    sigma = delta / cfg.c
    resolution = np.max(hi - lo, axis=-1)
    out = []
    for k, d in enumerate(demos):
        out.append(
            Demonstration(
                d.object_index, d.task, d.theta, d.spread, d.quality, d.outcome, sigma[k], resolution[k], d.source
            )
        )
    return out
