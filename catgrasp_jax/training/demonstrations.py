"""Demonstrated task grasps found automatically, and the covariance exploration of Eq. 6.

The paper had users demonstrate one grasp per training object and task, and derived each grasp's
covariance by stepping every DOF away from it in simulation until the grasp turned unstable (§3.2):

    Delta_j = (Delta_j^+ + Delta_j^-) / 2 = c sigma_j,   c = 3,   Sigma_ik = diag(sigma_j^2)      (6)

``find_demonstration`` replaces the user: it samples candidate poses in the task's search region
(``tasks.TaskRule``), runs them as one batch of grasp trials (``sim.run_trials``, ``backend="auto"``),
keeps the successful trial with the best epsilon, then samples again closer around it (refinement)
and keeps the better. A task that no sample makes stable returns ``None`` (the caller reports it).

``explore_covariance`` runs every DOF, both directions and all step sizes of one or many grasps in one
batched call of the trial, takes in each direction the largest step before the first failing one,
then bisects between that step and the next in further batched calls; the bracket width left is the
resolution reported. A step counts as stable when its trial outcome is SUCCESS.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from catgrasp_jax.geometry import wrap_angle
from catgrasp_jax.sim import run_trials
from catgrasp_jax.sim.scene import SceneModel
from catgrasp_jax.sim.trial import SUCCESS, TrialConfig
from catgrasp_jax.training.store import Demonstration
from catgrasp_jax.training.tasks import TaskRule

__all__ = ["ExplorationConfig", "explore_covariance", "find_demonstration"]


def find_demonstration(
    scene: SceneModel,
    rule: TaskRule,
    object_index: int = 0,
    samples: int = 48,
    refine: int = 16,
    seed: int = 0,
    config: TrialConfig = TrialConfig(),
    backend: str = "auto",
    retry: int = 2,
) -> Demonstration | None:
    """The best stable grasp of ``rule``'s task on ``scene``'s object (object frame), or None.

    ``samples`` poses are drawn uniformly in the task's region; where none is stable (outcome
    SUCCESS with epsilon > 0) a second round draws ``retry x samples`` poses in a region 1.5 times as
    wide (0 skips it). The best stable one is then refined by ``refine`` local samples.
    """
    rng = np.random.default_rng([31, int(seed), object_index])
    poses, spreads = rule.sample(scene.obj, samples, rng)
    res = run_trials(scene, poses, spread=spreads, config=config, backend=backend)
    ok = (res.outcome == SUCCESS) & (res.epsilon > 0)
    if not np.any(ok) and retry > 0:
        wide = replace(rule, half_width=tuple(1.5 * np.asarray(rule.half_width)))
        poses, spreads = wide.sample(scene.obj, retry * samples, rng)
        res = run_trials(scene, poses, spread=spreads, config=config, backend=backend)
        ok = (res.outcome == SUCCESS) & (res.epsilon > 0)
    if not np.any(ok):
        return None
    best = int(np.flatnonzero(ok)[np.argmax(res.epsilon[ok])])
    pose, spread, eps = poses[best], float(spreads[best]), float(res.epsilon[best])
    if refine:
        local = pose + rng.normal(size=(refine, 6)) * 0.25 * np.asarray(rule.half_width).clip(max=0.2)
        local[:, 3:] = np.asarray(wrap_angle(local[:, 3:]))
        res2 = run_trials(scene, local, spread=np.full(refine, spread), config=config, backend=backend)
        ok2 = (res2.outcome == SUCCESS) & (res2.epsilon > eps)
        if np.any(ok2):
            k = int(np.flatnonzero(ok2)[np.argmax(res2.epsilon[ok2])])
            pose, eps = local[k], float(res2.epsilon[k])
    return Demonstration(object_index, rule.task, pose, spread, eps, SUCCESS)


@dataclass(frozen=True)
class ExplorationConfig:
    """Step grids per DOF group (m for x, y, z; rad for the angles), bisection rounds and c of Eq. 6."""

    position_steps: tuple[float, ...] = (0.004, 0.008, 0.012, 0.018, 0.026, 0.036, 0.05)
    angle_steps: tuple[float, ...] = (0.05, 0.1, 0.16, 0.24, 0.34, 0.48, 0.65)
    bisections: int = 2
    c: float = 3.0


def _steps(cfg: ExplorationConfig) -> np.ndarray:
    """(6, S) step grid per DOF."""
    pos, ang = np.asarray(cfg.position_steps), np.asarray(cfg.angle_steps)
    if pos.shape != ang.shape:
        raise ValueError("position_steps and angle_steps need the same length")
    return np.stack([pos, pos, pos, ang, ang, ang])


def explore_covariance(
    scene: SceneModel,
    demos: list[Demonstration],
    cfg: ExplorationConfig = ExplorationConfig(),
    config: TrialConfig = TrialConfig(),
    backend: str = "auto",
) -> list[Demonstration]:
    """Eq. 6 for every demonstration of ``scene``'s object: returns them with ``sigma`` and ``resolution``.

    Batched: first one call with (demos x 6 DOF x 2 directions x S steps) trials, then ``bisections``
    calls with (demos x 6 x 2) trials each.
    """
    if not demos:
        return []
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
    res = run_trials(scene, poses.reshape(-1, 6), spread=sp.reshape(-1), config=config, backend=backend)
    stable = (res.outcome == SUCCESS).reshape(n, 6, 2, s)
    # Largest step before the first failure: lo (stable, 0 if the first step fails), hi (first failure).
    first_fail = np.where(~stable, np.arange(s), s).min(axis=-1)  # (n, 6, 2)
    grid = np.concatenate([np.zeros((6, 1)), steps, 2.0 * steps[:, -1:]], axis=1)  # index 0 = no step
    dof = np.arange(6)[None, :, None]
    lo, hi = grid[dof, first_fail], grid[dof, first_fail + 1]  # (n, 6, 2)
    # Stable across the whole grid: bisect between the last step and twice it.
    for _ in range(cfg.bisections):
        mid = 0.5 * (lo + hi)
        probe = theta[:, None, None, :] + np.zeros((n, 6, 2, 6))
        for j in range(6):
            probe[:, j, :, j] += sign[None, :] * mid[:, j, :]
        sp2 = np.broadcast_to(spread[:, None, None], (n, 6, 2))
        r = run_trials(scene, probe.reshape(-1, 6), spread=sp2.reshape(-1), config=config, backend=backend)
        ok = (r.outcome == SUCCESS).reshape(n, 6, 2)
        lo, hi = np.where(ok, mid, lo), np.where(ok, hi, mid)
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
