"""The compared methods on a batch of test cases that share one category model.

``run_methods`` registers every case's cloud once, plans with each density (Eq. 5a-c: Gaussian,
Gaussian-R, Laplace; ``planner.plan_batch`` with the registrations passed in) and takes the
best-single baseline (§4.1) from the same registrations; then it scores every final grasp on the
*true* object in one batch of full-schedule trials (``scoring.score_grasps``). The planner calls see
only the clouds.
"""

from __future__ import annotations

import time
from typing import NamedTuple

import numpy as np

from catgrasp_jax.category_model import CategoryModel
from catgrasp_jax.experiments.cases import ExperimentCase
from catgrasp_jax.experiments.scoring import Score, score_grasps
from catgrasp_jax.names import DENSITIES
from catgrasp_jax.planner import Plan, PlannerConfig, best_single, plan_batch, register_many
from catgrasp_jax.sim.trial import TrialConfig

__all__ = ["DENSITY_METHODS", "METHODS", "MethodRun", "run_methods"]

DENSITY_METHODS = DENSITIES
METHODS = DENSITY_METHODS + ("best_single",)


class MethodRun(NamedTuple):
    """Per case and method: the grasp, its score on the true object, and the plan (None for best single)."""

    case: ExperimentCase
    method: str
    pose: np.ndarray
    spread: float
    score: Score
    plan: Plan | None
    seconds: float


def run_methods(
    cases: list[ExperimentCase],
    model: CategoryModel,
    task: str,
    config: PlannerConfig = PlannerConfig(),
    methods: tuple[str, ...] = METHODS,
    trial: TrialConfig = TrialConfig(),
    backend: str = "auto",
) -> list[MethodRun]:
    """Every method on every case; returns len(cases) x len(methods) runs, case-major."""
    t0 = time.perf_counter()
    fits = register_many([s.cloud for s in cases], model, config.registration, config.seed, config.workers)
    t_reg = (time.perf_counter() - t0) / max(1, len(cases))
    plans: dict[str, list[Plan]] = {}
    seconds: dict[str, float] = {}
    for method in methods:
        if method == "best_single":
            continue
        t0 = time.perf_counter()
        plans[method] = plan_batch([s.cloud for s in cases], model, task, config, fits=fits, density=method)
        seconds[method] = t_reg + (time.perf_counter() - t0) / max(1, len(cases))
    if "best_single" not in methods:
        base = None
    else:
        base = [best_single(model, f, task) for f in fits]
    rows = []
    for k, case in enumerate(cases):
        for method in methods:
            if method == "best_single":
                b = base[k]
                rows.append((case, method, b.pose, b.spread, None, t_reg))
            else:
                p = plans[method][k]
                rows.append((case, method, p.pose, p.spread, p, seconds[method]))
    scores = score_grasps(
        [r[0] for r in rows],
        np.stack([r[2] for r in rows]),
        np.array([r[3] for r in rows]),
        trial,
        backend,
        model.hand,
        model.physics,
    )
    return [
        MethodRun(s, m, pose, spread, sc, p, sec) for (s, m, pose, spread, p, sec), sc in zip(rows, scores, strict=True)
    ]
