"""Scoring a final grasp on the true object (evaluation only) and comparing methods.

``score_grasps`` runs the full trial schedule (``TrialConfig()``: close, lift, hold, six 1 s shakes)
for each grasp on its case's true object at its true pose, all in one ``run_trials`` call (the
cases' objects batched through ``object_index``). The comparison ranks outcomes success > partial >
failure = collision; by epsilon, the result's epsilon with -1 for a grasp that is not a success (the
paper's Table 1 convention), equal within ``EPS_TIE``.

Failure causes (paper Table 2), assigned in this order to a grasp that is not a success:
1. *reachability / table collision*: the trial reports a collision at the start (hand in the table or
   the object), or the palm is below the table bound;
2. *registration failure*: the best-fitting model's origin is more than 1.5 cm from the true object's
   (the frame origin is the footprint centre, comparable across shapes), or for tasks that depend on
   the yaw (side, handle) its yaw is more than 30° off;
3. *shape dissimilarity*: registration fine and the grasp was expected to hold on the registered
   models (the planner's validation: stability >= its threshold; best single: its own model's stable
   demonstration), yet it failed on the true object;
4. *other*: the rest (e.g. the planner already expected a failure: no stable candidate).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from catgrasp_jax.errors import CatgraspInputError
from catgrasp_jax.experiments.cases import ExperimentCase
from catgrasp_jax.physics import PhysicsConfig
from catgrasp_jax.sim import run_trials
from catgrasp_jax.sim.setup import build_setup
from catgrasp_jax.sim.trial import COLLISION, FAILURE, PARTIAL, SUCCESS, TrialConfig

__all__ = ["CAUSES", "EPS_TIE", "Score", "compare", "failure_cause", "outcome_code", "score_grasps", "sign_test"]

EPS_TIE = 1e-3
CAUSES = ("reachability/table", "registration", "shape dissimilarity", "other")
_RANK = {SUCCESS: 0, PARTIAL: 1, FAILURE: 2, COLLISION: 2}


class Score(NamedTuple):
    """A grasp's trial on the true object: outcome code, epsilon (-1: no force closure), contacts."""

    outcome: int
    epsilon: float
    contacts: int

    @property
    def table_epsilon(self) -> float:
        """Epsilon as the paper's Table 1 reports it: -1 unless the grasp is a success."""
        return self.epsilon if self.outcome == SUCCESS else -1.0


def score_grasps(
    cases: list[ExperimentCase],
    poses: np.ndarray,
    spreads: np.ndarray,
    trial: TrialConfig = TrialConfig(),
    backend: str = "auto",
    hand: str | None = None,
    physics: PhysicsConfig = PhysicsConfig(),
) -> list[Score]:
    """Trial every grasp (N, 6) on its case's true object at its true pose, with ``hand`` (a
    registered hand's name; default the Barrett) in ``physics``: the hand and the physics of the model
    that planned them (``CategoryModel.hand``, ``.physics``), or the score is another hand's."""
    if len(cases) == 0:
        return []
    objects, index = [], []
    for s in cases:
        for k, o in enumerate(objects):
            if o is s.obj:
                index.append(k)
                break
        else:
            objects.append(s.obj)
            index.append(len(objects) - 1)
    built = [build_setup(o, physics, hand=hand) for o in objects]
    res = run_trials(
        built,
        np.asarray(poses, float),
        object_poses=np.stack([s.pose for s in cases]),
        spread=np.asarray(spreads, float),
        config=trial,
        backend=backend,
        object_index=np.array(index),
    )
    return [Score(int(o), float(e), int(c)) for o, e, c in zip(res.outcome, res.epsilon, res.contacts, strict=True)]


def compare(a: Score, b: Score, by: str = "outcome") -> int:
    """+1 if ``a`` is better than ``b``, 0 if equal, -1 if worse (``by`` = "outcome" or "epsilon")."""
    if by == "outcome":
        ra, rb = _RANK[a.outcome], _RANK[b.outcome]
        return int(np.sign(rb - ra))
    if by == "epsilon":
        d = a.table_epsilon - b.table_epsilon
        return 0 if abs(d) <= EPS_TIE else int(np.sign(d))
    raise CatgraspInputError(f"compare by 'outcome' or 'epsilon', not {by!r}")


def failure_cause(
    score: Score,
    position_error: float,
    yaw_error: float,
    task: str,
    stability: float,
    threshold: float,
    palm_z: float,
    z_min: float,
) -> str:
    """The Table-2 cause of a failed grasp ("" for a success); the rule of the module docstring."""
    if score.outcome == SUCCESS:
        return ""
    if score.outcome == COLLISION or palm_z < z_min - 1e-6:
        return CAUSES[0]
    yaw_matters = task in ("side", "handle")
    if position_error > 0.015 or (yaw_matters and yaw_error > np.deg2rad(30.0)):
        return CAUSES[1]
    if np.isfinite(stability) and stability >= threshold:
        return CAUSES[2]
    return CAUSES[3]


def outcome_code(outcome: int) -> int:
    """The paper's coding (§6.3, footnote 1): success 1, partial success 0, failure -1 (a collision
    at the start is a failure)."""
    return {SUCCESS: 1, PARTIAL: 0}.get(int(outcome), -1)


def sign_test(codes: np.ndarray, baseline: np.ndarray) -> dict:
    """The paper's sign test (footnote 1) of paired outcome codes (N,) against a baseline's (N,).

    H0: the median of the differences ``codes - baseline`` is zero. Ties (equal codes) drop out; the
    exact two-sided binomial p of the ``better`` pairs among the ``better + worse`` untied ones at
    1/2 (1.0 when every pair is tied).
    """
    from scipy.stats import binomtest

    codes, baseline = np.asarray(codes, int), np.asarray(baseline, int)
    if codes.ndim != 1 or codes.shape != baseline.shape:
        raise CatgraspInputError(
            f"sign_test needs two (N,) code arrays of one length, got {codes.shape} and {baseline.shape}"
        )
    d = codes - baseline
    better, worse = int(np.sum(d > 0)), int(np.sum(d < 0))
    p = 1.0 if better + worse == 0 else float(binomtest(better, better + worse, 0.5).pvalue)
    return {"better": better, "worse": worse, "ties": int(np.sum(d == 0)), "p": p}
