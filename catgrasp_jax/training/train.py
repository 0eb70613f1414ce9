"""Train a category model: demonstrations for every object and task, Eq. 6 covariances, one store.

``train_category("mug")`` runs the paper's offline phase on the embedded default set (or any list of
objects): ``find_demonstrations`` for every (object, task) pair, then ``explore_covariance`` for every
demonstration, each round one batched trial call over the whole category (MJX batches the
objects); samples each object's registration cloud (3 000 surface points); returns a
``CategoryModel`` (save it with ``store.save_model``). Demonstrations from a JSON file
(``load_demonstrations``) are validated the same way: replayed in the trial, kept only if stable
(outcome SUCCESS) with a positive epsilon (q <= 0 would give the grasp zero weight, psi(q) = 0, Eq. 3).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from catgrasp_jax.category_model import CategoryModel, Demonstration
from catgrasp_jax.errors import CatgraspInputError
from catgrasp_jax.json_file import read_json
from catgrasp_jax.objective import ObjectiveConfig
from catgrasp_jax.objects import default_set
from catgrasp_jax.objects.base import GraspObject
from catgrasp_jax.objects.categories import CLOSED_CATEGORIES
from catgrasp_jax.physics import PhysicsConfig, describe_physics
from catgrasp_jax.sim.setup import build_setup
from catgrasp_jax.sim.trial import SUCCESS, TrialConfig
from catgrasp_jax.training.demonstrations import (
    ExplorationConfig,
    category_trials,
    explore_covariance,
    find_demonstrations,
)
from catgrasp_jax.training.tasks import CATEGORY_TASKS, TaskRule, hand_tasks

__all__ = ["CLOUD_POINTS", "load_demonstrations", "train_category"]

CLOUD_POINTS = 3000


def load_demonstrations(path: str | Path, objects: list[GraspObject], tasks: dict) -> list[Demonstration]:
    """Read user demonstrations: a JSON list of {"object": index or name, "task", "theta" (6), "spread"}.

    The trial and the quality come later (``train_category`` replays each in the physics).
    """
    records = read_json(path, "demonstration")
    if not isinstance(records, list):
        raise CatgraspInputError(f"{path}: expected a list of demonstrations")
    names = {o.name: i for i, o in enumerate(objects)}
    out = []
    for n, rec in enumerate(records):
        where = f"{path} entry {n}"
        try:
            obj = rec["object"]
            index = names[obj] if isinstance(obj, str) else int(obj)
            theta = np.asarray(rec["theta"], dtype=float)
            task = str(rec["task"])
        except (KeyError, TypeError, ValueError) as exc:
            raise CatgraspInputError(f"{where}: needs 'object', 'task' and 'theta' ({exc})") from exc
        if not 0 <= index < len(objects):
            raise CatgraspInputError(f"{where}: object {obj!r} is not one of the {len(objects)} training objects")
        if theta.shape != (6,) or not np.all(np.isfinite(theta)):
            raise CatgraspInputError(f"{where}: theta must be 6 finite numbers [x, y, z, ax, ay, az] (m, rad)")
        if task not in tasks:
            raise CatgraspInputError(f"{where}: unknown task {task!r}; choose one of {sorted(tasks)}")
        out.append(Demonstration(index, task, theta, float(rec.get("spread", 0.0)), np.nan, -1, source="file"))
    return out


def train_category(
    category: str,
    objects: list[GraspObject] | None = None,
    num_objects: int | None = None,
    seed: int = 0,
    demonstrations: str | Path | None = None,
    samples: int = 32,
    refine: int = 8,
    exploration: ExplorationConfig = ExplorationConfig(),
    config: TrialConfig = TrialConfig(),
    backend: str = "auto",
    progress: bool = True,
    report: list[str] | None = None,
    tasks: dict[str, TaskRule] | None = None,
    hand: str | None = None,
    physics: PhysicsConfig = PhysicsConfig(),
) -> CategoryModel:
    """The category model of ``category`` trained on ``objects`` (default: its embedded default set).

    Args:
      num_objects: use only the first N objects. seed: the search's seed (deterministic).
      demonstrations: optional JSON file of user demonstrations, replacing the automatic search for
        the (object, task) pairs it covers.
      samples, refine: trials per task in the search and its refinement. exploration: Eq. 6 grids.
      report: a list that receives one line per (object, task) with no stable demonstration.
      tasks: the task rules of a category of the user's own (``tasks.load_tasks``), with its
        ``objects`` (e.g. ``objects.import_mesh`` of each mesh); default: the built-in rules of ``hand``.
      hand: a registered hand's name (default the Barrett): the demonstrations are its grasps, the
        model names it (``CategoryModel.hand``) and plans with it.
      physics: the trial physics the demonstrations are searched and explored in; the model records
        it (``CategoryModel.physics``) and its scenes are built with it.
    """
    from catgrasp_jax.hand.registry import get_hand

    hand_name = get_hand(hand).name
    if tasks is None:
        if category not in CATEGORY_TASKS:
            raise CatgraspInputError(
                f"no built-in tasks for category {category!r} (known: {sorted(CATEGORY_TASKS)}); give its tasks "
                "(a tasks JSON: training.tasks.load_tasks)"
            )
        tasks = hand_tasks(hand_name)[category]
    if objects is None and category not in CATEGORY_TASKS:
        raise CatgraspInputError(f"category {category!r} has no default set: give its objects (meshes)")
    objects = list(objects) if objects is not None else default_set(category)
    if num_objects is not None:
        if num_objects < 1:
            raise CatgraspInputError("num_objects must be at least 1")
        objects = objects[:num_objects]
    given = load_demonstrations(demonstrations, objects, tasks) if demonstrations else []
    report = report if report is not None else []
    t0 = time.perf_counter()
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=4, desc=f"training {category}", unit="phase")
    setups = [build_setup(obj, physics, hand=hand_name) for obj in objects]
    pairs = [(k, task) for k in range(len(objects)) for task in tasks]
    found: dict[tuple[int, str], Demonstration] = {}
    # 1. User demonstrations: replayed all at once, kept only if stable.
    user = [d for d in given if (d.object_index, d.task) in set(pairs)]
    if user:
        if bar:
            bar.set_postfix_str("replaying the file's demonstrations")
        res = category_trials(
            setups,
            np.stack([d.theta for d in user]),
            np.array([d.spread for d in user]),
            np.array([d.object_index for d in user]),
            config,
            backend,
        )
        for d, out, eps in zip(user, res.outcome, res.epsilon, strict=True):
            name = objects[d.object_index].name
            if out == SUCCESS and eps > 0:
                key = (d.object_index, d.task)
                if key not in found or eps > found[key].quality:
                    found[key] = Demonstration(
                        d.object_index, d.task, d.theta, d.spread, float(eps), SUCCESS, source="file"
                    )
            else:
                report.append(
                    f"{name} / {d.task}: the demonstration from the file is not stable "
                    f"(outcome {int(out)}, epsilon {float(eps):.3f}); left out"
                )
    covered = {(d.object_index, d.task) for d in user}
    if bar:
        bar.update(1)
        bar.set_postfix_str("searching the task regions")
    # 2. The automatic search for every other (object, task), one batched call per round.
    jobs = [(k, tasks[task]) for k, task in pairs if (k, task) not in covered]
    for (k, rule), d in zip(
        jobs, find_demonstrations(setups, jobs, samples, refine, seed, config, backend), strict=True
    ):
        if d is None:
            report.append(
                f"{objects[k].name} / {rule.task}: no stable grasp in {samples} + {2 * samples} wider samples; left out"
            )
        else:
            found[(k, rule.task)] = d
    if bar:
        bar.update(1)
        bar.set_postfix_str("exploring the covariances (Eq. 6)")
    # 3. Eq. 6 for every demonstration of every object in one batched exploration.
    ordered = [found[p] for p in pairs if p in found]
    demos = explore_covariance(setups, ordered, exploration, config, backend)
    if bar:
        bar.update(2)
        bar.close()
    clouds = tuple(o.sample_surface(CLOUD_POINTS, seed=seed + k) for k, o in enumerate(objects))
    cfg = ObjectiveConfig()
    objective = {"lambda_psi": cfg.lambda_psi, "lambda_eps": cfg.lambda_eps, "fit_weight": cfg.fit_weight}
    info = {
        "seconds": round(time.perf_counter() - t0, 1),
        "seed": seed,
        "samples": samples,
        "refine": refine,
        "skipped": " | ".join(report),
        "physics": describe_physics(physics),
        "see_through": category in CLOSED_CATEGORIES,
    }
    stored = "barrett_bh8_282" if hand_name == "barrett" else hand_name  # the Barrett's name in the files before
    model = CategoryModel(
        category,
        tuple(objects),
        clouds,
        tuple(demos),
        objective,
        hand=stored,
        tasks=tuple(tasks),
        info=info,
        physics=physics,
    )
    from catgrasp_jax.planner.choice import round_model  # the planner's rule; imported here: planner imports training

    round_model(model)  # info["round"]: whether the planner judges a cloud's roundness against this model
    return model
