"""The expected success of a plan from more than its expected stability: a logistic confidence model.

The chosen candidate's expected stability (the fit-weighted share of registered models it held on)
is what the validation knows; how far to trust it depends on how well the models explain the cloud.
``plan_features`` reads, from one plan:

1. ``stability``: the chosen candidate's expected stability (0 when not validated);
2. ``membership``: the cloud's membership score (``perception.membership``);
3. ``explained`` and 4. ``coverage`` of the best-fitting model (the share of the cloud it explains,
   the share of its visible side that is seen);
5. ``residual_mm``: the best fit's RMS truncated distance [mm] (a shape distance to the nearest
   training object);
6. ``weight_max``: the largest normalised fit weight φ_i (one model dominating, or several agreeing);
7. ``checks_passed``: 1 when the chosen candidate passed every check (``Plan.status == "ok"`` before
   any membership refusal), else 0.

``fit_confidence`` fits P(success) = σ(b_task + w · z(x)) (z: standardised features; a task's own
intercept) by Newton's method on the L2-penalised log-likelihood over scored plans (the novel-object
benchmark's, ``benchmarks/bench_novel.py``, which fits one per default model leave-one-family-out to
measure it and on all families to ship it: ``info["confidence"]``). ``predict_confidence`` evaluates
it. This departs from the paper, which reports a grasp's stability on the models and nothing about
the true object's chance; a planner that a robot follows needs the latter.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from catgrasp_jax.errors import CatgraspInputError

if TYPE_CHECKING:
    from catgrasp_jax.category_model import CategoryModel
    from catgrasp_jax.planner.record import Plan

__all__ = [
    "FEATURES",
    "Confidence",
    "fit_confidence",
    "model_confidence",
    "plan_features",
    "predict_confidence",
]

FEATURES = ("stability", "membership", "explained", "coverage", "residual_mm", "weight_max", "checks_passed")


class Confidence(NamedTuple):
    """A fitted confidence model (module docstring): features' ``mean`` and ``scale`` (F,), ``weights``
    (F,), ``task_bias`` {task: intercept}, the fallback ``bias`` for an unseen task, ``l2``."""

    mean: np.ndarray
    scale: np.ndarray
    weights: np.ndarray
    task_bias: dict[str, float]
    bias: float
    l2: float

    def to_json(self) -> dict:
        return {
            "features": list(FEATURES),
            "mean": [float(x) for x in self.mean],
            "scale": [float(x) for x in self.scale],
            "weights": [float(x) for x in self.weights],
            "task_bias": {k: float(v) for k, v in self.task_bias.items()},
            "bias": float(self.bias),
            "l2": float(self.l2),
        }

    @classmethod
    def from_json(cls, data: dict) -> Confidence:
        if list(data.get("features", [])) != list(FEATURES):
            raise CatgraspInputError(
                f"a confidence model of features {data.get('features')}, this version reads {FEATURES}"
            )
        return cls(
            np.asarray(data["mean"], float),
            np.asarray(data["scale"], float),
            np.asarray(data["weights"], float),
            {str(k): float(v) for k, v in data["task_bias"].items()},
            float(data["bias"]),
            float(data["l2"]),
        )


def _nan0(x: float) -> float:
    return 0.0 if not np.isfinite(x) else float(x)


def plan_features(plan: Plan) -> np.ndarray:
    """(F,) the ``FEATURES`` of one ``Plan`` (module docstring)."""
    fits = plan.fits
    best = int(np.argmin([f.epsilon_mean for f in fits])) if fits else -1
    f = fits[best] if fits else None
    checks = (
        1.0
        if plan.rule in ("objective among stable", "objective (not validated)") and not plan.candidate.rejected
        else 0.0
    )
    return np.array(
        [
            _nan0(plan.candidate.stability),
            _nan0(plan.membership),
            _nan0(f.explained) if f else 0.0,
            _nan0(f.coverage) if f else 0.0,
            1000.0 * np.sqrt(max(f.epsilon_mean, 0.0)) if f else 10.0,
            float(np.max(plan.fit_weights)) if len(plan.fit_weights) else 0.0,
            checks,
        ]
    )


def _sigmoid(t: np.ndarray) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-np.clip(t, -40.0, 40.0)))


def fit_confidence(
    x: np.ndarray, tasks: list[str], success: np.ndarray, l2: float = 1.0, steps: int = 50
) -> Confidence:
    """Fit the logistic model on plans' features ``x`` (N, F), their ``tasks`` and outcomes (N,).

    Minimises Σ log(1 + e^{-y_n t_n}) + l2/2 (‖w‖² + Σ_task (b_task - b)²) + 1e-3/2 b² (y = ±1) by
    Newton steps; the task intercepts shrink toward the shared ``b`` (a task with few plans gets
    nearly the shared rate)."""
    x = np.asarray(x, dtype=float)
    y = np.asarray(success, dtype=float)
    if x.ndim != 2 or x.shape[1] != len(FEATURES) or len(x) != len(y) or len(tasks) != len(y):
        raise CatgraspInputError(f"fit_confidence takes (N, {len(FEATURES)}) features, N tasks and N outcomes")
    if len(y) == 0:
        raise CatgraspInputError("fit_confidence needs at least one scored plan")
    mean = x.mean(axis=0)
    scale = x.std(axis=0)
    scale = np.where(scale > 1e-9, scale, 1.0)
    z = (x - mean) / scale
    names = sorted(set(tasks))
    onehot = np.array([[t == n for n in names] for t in tasks], dtype=float)
    a = np.hstack([z, onehot, np.ones((len(y), 1))])  # weights, task offsets, shared bias
    f, t_count = z.shape[1], len(names)
    reg = np.concatenate([np.full(f, l2), np.full(t_count, l2), [1e-3]])
    theta = np.zeros(a.shape[1])
    for _ in range(steps):
        p = _sigmoid(a @ theta)
        grad = a.T @ (p - y) + reg * theta
        hess = (a * (p * (1 - p))[:, None]).T @ a + np.diag(reg)
        step = np.linalg.solve(hess, grad)
        theta -= step
        if np.max(np.abs(step)) < 1e-8:
            break
    w, offs, b = theta[:f], theta[f : f + t_count], float(theta[-1])
    return Confidence(mean, scale, w, {n: b + float(o) for n, o in zip(names, offs, strict=True)}, b, float(l2))


def predict_confidence(conf: Confidence, features: np.ndarray, task: str) -> float:
    """P(success) of one plan's ``features`` (F,) for ``task`` (the shared intercept for an unseen task)."""
    z = (np.asarray(features, dtype=float) - conf.mean) / conf.scale
    return float(_sigmoid(conf.task_bias.get(task, conf.bias) + z @ conf.weights))


def model_confidence(model: CategoryModel) -> Confidence | None:
    """The confidence model a category model ships (``info["confidence"]``), or None."""
    data = model.info.get("confidence")
    return None if data is None else Confidence.from_json(data)
