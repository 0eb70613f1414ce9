"""The paper's protocols in simulation (§4, §5, §6) and gradient vs simplex inside the pipeline.

Each ``run_*`` returns a JSON-ready dict: ``rows`` (one per case and method) and ``summary``; the
``report`` module writes them as JSON, markdown and PNG. ``quick=True`` shrinks every protocol (fewer
objects and placements, the short trial schedule) for tests and notebooks; the committed results use
the full sizes.

* ``leave_one_out`` (§4): for each training object i of the category's default model, the model of
  the others plans from one noisy partial view of object i (random placement), for every task of the
  category (mugs: top, side, handle; bottles: side); each method's grasp is scored on object i.
* ``tool_transfer`` (§5): the default hammer model plans "use" grasps for the two default knives.
* ``placements`` (§6): six novel mugs (seeds 100-105 of the generator, the last without a handle),
  at 5 placements each (3 for the handle-less one): positions on a ±8 cm square and yaws spread over
  the circle, with sensor noise; top task; success / partial / failure and Table-2 causes per method.
* ``novel_families`` (beyond the paper, beside §4's leave-one-out): every method on the novel
  families of a bench category (``objects.families``: shapes of products built another way than the
  generators, imported as users' meshes, none in any training set, so every family is left out),
  ``views`` random views each, every task of the family; success per task and method, and the
  sign test of each method against best single per task and over all (outcome codes 1 / 0 / -1).
* ``solver_comparison``: the leave-one-out mug cases planned with Laplace by L-BFGS and by
  Nelder-Mead (the paper's fminsearch): objective reached, evaluations, wall time, and the trial
  outcome of the grasp each picks.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
from tqdm.auto import tqdm

from catgrasp_jax.data import default_model
from catgrasp_jax.experiments.cases import ExperimentCase, make_case
from catgrasp_jax.experiments.methods import DENSITY_METHODS, METHODS, MethodRun, run_methods
from catgrasp_jax.experiments.scoring import CAUSES, compare, failure_cause, outcome_code, score_grasps, sign_test
from catgrasp_jax.hand.registry import get_hand
from catgrasp_jax.objects import default_set, make_object
from catgrasp_jax.perception.evaluation import pose_error
from catgrasp_jax.planner import PlannerConfig, plan_batch, register_many
from catgrasp_jax.sim.trial import OUTCOME_NAMES, SUCCESS, TrialConfig

__all__ = ["leave_one_out", "novel_families", "placements", "solver_comparison", "tool_transfer"]


def _trial(quick: bool) -> TrialConfig:
    return TrialConfig.quick() if quick else TrialConfig()


def _registration_errors(run: MethodRun) -> tuple[float, float]:
    """Position and yaw error [m, rad] of the best-fitting registration (evaluation only)."""
    fits = run.plan.fits if run.plan is not None else None
    if fits is None:
        return float("nan"), float("nan")
    best = int(np.argmin([f.epsilon for f in fits]))
    dpos = float(np.linalg.norm(fits[best].pose[:2] - run.case.pose[:2]))
    _, ang = pose_error(fits[best].transform, run.case.pose)
    return dpos, ang


def _row(run: MethodRun, task: str, config: PlannerConfig, extra: dict | None = None) -> dict:
    dpos, dang = np.nan, np.nan
    if run.plan is not None:
        dpos, dang = _registration_errors(run)
    stability = run.plan.candidate.stability if run.plan is not None else float("nan")
    row = {
        "case": run.case.name,
        "object": run.case.obj.name,
        "task": task,
        "method": run.method,
        "outcome": OUTCOME_NAMES[run.score.outcome],
        "epsilon": run.score.epsilon,
        "table_epsilon": run.score.table_epsilon,
        "contacts": run.score.contacts,
        "pose": [float(x) for x in run.pose],
        "rule": run.plan.rule if run.plan is not None else "best single",
        "expected_stability": None if not np.isfinite(stability) else float(stability),
        "registration_position_error": None if not np.isfinite(dpos) else dpos,
        "registration_angle_error": None if not np.isfinite(dang) else dang,
        "seconds": run.seconds,
    }
    if extra:
        row.update(extra)
    return row


def _summary(runs_by_task: dict[str, list[MethodRun]]) -> dict:
    """Success rates and the better/equal/worse shares against best single (Fig. 5/6)."""
    out: dict = {"success_rate": {}, "vs_best_single": {}, "cases": 0}
    flat = [r for runs in runs_by_task.values() for r in runs]
    for m in METHODS:
        mine = [r for r in flat if r.method == m]
        if mine:
            out["success_rate"][m] = float(np.mean([r.score.outcome == SUCCESS for r in mine]))
    groups: dict[tuple[str, str], dict[str, MethodRun]] = {}
    for task, runs in runs_by_task.items():
        for r in runs:
            groups.setdefault((task, r.case.name), {})[r.method] = r
    out["cases"] = len(groups)
    for m in DENSITY_METHODS:
        for by in ("outcome", "epsilon"):
            c = [compare(g[m].score, g["best_single"].score, by) for g in groups.values() if m in g]
            if c:
                out["vs_best_single"][f"{m}/{by}"] = {
                    "better": float(np.mean(np.equal(c, 1))),
                    "equal": float(np.mean(np.equal(c, 0))),
                    "worse": float(np.mean(np.equal(c, -1))),
                }
    return out


def leave_one_out(
    category: str = "mug",
    quick: bool = False,
    seed: int = 0,
    progress: bool = True,
    config: PlannerConfig = PlannerConfig(),
    hand: str | None = None,
) -> dict:
    """§4: leave-one-out over the default model of ``category`` for ``hand`` (module docstring)."""
    model = default_model(category, hand)
    n = len(model.objects)
    held = range(min(n, 3)) if quick else range(n)
    tasks = list(model.tasks)[:1] if quick else list(model.tasks)
    trial = _trial(quick)
    runs_by_task: dict[str, list[MethodRun]] = {t: [] for t in tasks}
    rows = []
    t0 = time.perf_counter()
    for i in tqdm(held, desc=f"leave-one-out {category}", disable=not progress):
        sub = model.subset([k for k in range(n) if k != i])
        case = make_case(model.objects[i], seed=1000 * seed + i, name=f"{model.objects[i].name}")
        for task in tasks:
            if not sub.demos_for(task):
                continue
            runs = run_methods([case], sub, task, config, METHODS, trial)
            runs_by_task[task] += runs
            rows += [_row(r, task, config) for r in runs]
    summary = _summary(runs_by_task)
    summary["per_task_success"] = {
        t: {m: float(np.mean([r.score.outcome == SUCCESS for r in rs if r.method == m])) for m in METHODS}
        for t, rs in runs_by_task.items()
        if rs
    }
    summary["seconds"] = time.perf_counter() - t0
    return {
        "experiment": f"leave_one_out_{category}",
        "hand": get_hand(model.hand).name,
        "category": category,
        "tasks": tasks,
        "quick": quick,
        "rows": rows,
        "summary": summary,
    }


def novel_families(
    category: str = "mug",
    views: int = 2,
    quick: bool = False,
    seed: int = 0,
    progress: bool = True,
    config: PlannerConfig = PlannerConfig(),
    hand: str | None = None,
) -> dict:
    """Every method on ``category``'s novel families, per task, with the default model of ``hand``
    (module docstring)."""
    from catgrasp_jax.objects.families import BENCH_MODELS, FAMILIES, family_object

    model_name, tasks = BENCH_MODELS[category]
    model = default_model(model_name, hand)
    names = list(FAMILIES[category])[:2] if quick else list(FAMILIES[category])
    views = 1 if quick else views
    tasks = tasks[:1] if quick else tasks
    objects = {
        n: family_object(f"{category}/{n}") for n in tqdm(names, desc=f"{category} families", disable=not progress)
    }
    trial = _trial(quick)
    runs_by_task: dict[str, list[MethodRun]] = {}
    rows = []
    t0 = time.perf_counter()
    for task in tqdm(tasks, desc=f"novel {category}: tasks", disable=not progress):
        cases = [
            make_case(obj, seed=7000 + 1000 * seed + 10 * j + v, name=f"{n}#{v}")
            for j, (n, obj) in enumerate(objects.items())
            if task in (FAMILIES[category][n].tasks or (task,))
            for v in range(views)
        ]
        runs = run_methods(cases, model, task, config, METHODS, trial)
        runs_by_task[task] = runs
        rows += [_row(r, task, config, {"family": r.case.name.split("#")[0]}) for r in runs]
    summary = _summary(runs_by_task)
    summary["per_task_success"] = {
        t: {m: float(np.mean([r.score.outcome == SUCCESS for r in rs if r.method == m])) for m in METHODS}
        for t, rs in runs_by_task.items()
    }

    def test(keyed: list[tuple[str, MethodRun]], m: str) -> dict:
        """The sign test of method ``m`` against best single over the (task, case) pairs of ``keyed``."""
        base = {(t, r.case.name): outcome_code(r.score.outcome) for t, r in keyed if r.method == "best_single"}
        mine = [(t, r) for t, r in keyed if r.method == m]
        return sign_test(
            np.array([outcome_code(r.score.outcome) for _, r in mine]),
            np.array([base[(t, r.case.name)] for t, r in mine]),
        )

    keyed = {t: [(t, r) for r in rs] for t, rs in runs_by_task.items()}
    keyed["all"] = [pair for pairs in keyed.values() for pair in pairs]
    summary["sign_test"] = {
        group: {f"{m}_vs_best_single": test(pairs, m) for m in DENSITY_METHODS} for group, pairs in keyed.items()
    }
    summary["seconds"] = time.perf_counter() - t0
    return {
        "experiment": f"novel_families_{category}",
        "hand": get_hand(model.hand).name,
        "category": category,
        "families": names,
        "tasks": list(tasks),
        "views": views,
        "quick": quick,
        "rows": rows,
        "summary": summary,
    }


def tool_transfer(
    quick: bool = False, seed: int = 0, config: PlannerConfig = PlannerConfig(), hand: str | None = None
) -> dict:
    """§5: the hammer model (``hand``'s) plans "use" grasps for the knives (Table 1)."""
    model = default_model("hammer", hand)
    knives = default_set("knife")
    cases = [make_case(k, seed=500 + 1000 * seed + j, name=k.name) for j, k in enumerate(knives)]
    t0 = time.perf_counter()
    runs = run_methods(cases, model, "use", config, METHODS, _trial(quick))
    rows = [_row(r, "use", config) for r in runs]
    table = {s.name: {r.method: r.score.table_epsilon for r in runs if r.case is s} for s in cases}
    summary = _summary({"use": runs})
    summary["table1"] = table
    summary["seconds"] = time.perf_counter() - t0
    hand_name = get_hand(model.hand).name
    return {"experiment": "tool_transfer", "hand": hand_name, "rows": rows, "summary": summary, "quick": quick}


def novel_mugs() -> list:
    """The §6 test mugs: generator seeds 100-104 and a handle-less seed-105 mug (not in any training set)."""
    return [make_object("mug", s) for s in range(100, 105)] + [make_object("mug", 105, handle=False)]


def placement_poses(count: int, seed: int) -> np.ndarray:
    """``count`` placements (count, 6): positions on a ±8 cm square, yaws spread over the circle."""
    rng = np.random.default_rng([83, int(seed)])
    out = np.zeros((count, 6))
    out[:, 0:2] = rng.uniform(-0.08, 0.08, size=(count, 2))
    out[:, 5] = (np.arange(count) / count) * 2 * np.pi - np.pi + rng.uniform(0, 2 * np.pi / count)
    return out


def placements(
    quick: bool = False,
    seed: int = 0,
    progress: bool = True,
    config: PlannerConfig = PlannerConfig(),
    hand: str | None = None,
) -> dict:
    """§6: novel mugs x placements, top task, sensor noise; outcomes and Table-2 causes per method
    (the mug model of ``hand``)."""
    model = default_model("mug", hand)
    mugs = novel_mugs()
    if quick:
        mugs = mugs[:1] + mugs[-1:]
    cases: list[ExperimentCase] = []
    for j, mug in enumerate(mugs):
        count = (
            (1 if quick else 3)
            if mug.params.get("handle", 1.0) == 0.0 or "nohandle" in mug.name
            else (2 if quick else 5)
        )
        for k, pose in enumerate(placement_poses(count, 100 * seed + j)):
            cases.append(make_case(mug, seed=10_000 + 100 * j + k, pose=pose, name=f"{mug.name}#{k}"))
    t0 = time.perf_counter()
    runs: list[MethodRun] = []
    for s in tqdm(cases, desc="placements", disable=not progress):
        runs += run_methods([s], model, "top", config, METHODS, _trial(quick))
    rows = []
    # Registration errors per case (the density runs hold the fits; best single shares them).
    reg = {r.case.name: _registration_errors(r) for r in runs if r.plan is not None}
    for r in runs:
        dpos, dang = reg.get(r.case.name, (0.0, 0.0))
        # Best single's grasp is its model's own demonstration, stable there by training: stability 1.
        stab = r.plan.candidate.stability if r.plan is not None else 1.0
        cause = failure_cause(
            r.score, dpos, dang, "top", stab, config.stability_threshold, float(r.pose[2]), config.z_min
        )
        rows.append(_row(r, "top", config, {"cause": cause}))
    counts = {}
    for m in METHODS:
        mine = [row for row in rows if row["method"] == m]
        counts[m] = {o: int(sum(row["outcome"] == o for row in mine)) for o in OUTCOME_NAMES}
        counts[m]["causes"] = {c: int(sum(row["cause"] == c for row in mine)) for c in CAUSES}
        # The paper's Table 2 has success / partial success / failure: its failure rate counts failures
        # only (here failure or collision); ``not_success_rate`` also counts the partial ones.
        counts[m]["failure_rate"] = float(np.mean([row["outcome"] in ("failure", "collision") for row in mine]))
        counts[m]["not_success_rate"] = float(np.mean([row["outcome"] != "success" for row in mine]))
    summary = {"counts": counts, "scenes": len(cases), "seconds": time.perf_counter() - t0}
    hand_name = get_hand(model.hand).name
    return {"experiment": "placements", "hand": hand_name, "rows": rows, "summary": summary, "quick": quick}


def solver_comparison(
    quick: bool = False, seed: int = 0, config: PlannerConfig = PlannerConfig(), hand: str | None = None
) -> dict:
    """L-BFGS vs Nelder-Mead (Laplace) on the leave-one-out mug cases (module docstring), the mug
    model of ``hand``."""
    model = default_model("mug", hand)
    n = len(model.objects)
    held = range(min(n, 2)) if quick else range(n)
    tasks = ["top"] if quick else list(model.tasks)
    rows = []
    t0 = time.perf_counter()
    for i in held:
        sub = model.subset([k for k in range(n) if k != i])
        case = make_case(model.objects[i], seed=1000 * seed + i, name=model.objects[i].name)
        fits = register_many([case.cloud], sub, config.registration, config.seed, 1)
        for task in tasks:
            if not sub.demos_for(task):
                continue
            for solver in ("lbfgs", "nelder_mead"):
                cfg = dataclasses.replace(config, solver=solver, density="laplace")
                plan_batch([case.cloud], sub, task, cfg, fits=fits)  # warm-up (compile) outside the timing
                t1 = time.perf_counter()
                p = plan_batch([case.cloud], sub, task, cfg, fits=fits)[0]
                wall = time.perf_counter() - t1
                score = score_grasps(
                    [case], p.pose[None], np.array([p.spread]), _trial(quick), hand=sub.hand, physics=sub.physics
                )[0]
                rows.append(
                    {
                        "case": case.name,
                        "task": task,
                        "solver": solver,
                        "log_objective": float(p.result.log_objective),
                        "evaluations": int(np.sum(p.result.num_evals)),
                        "optimisation_seconds": float(p.timings["optimisation"]),
                        "plan_seconds": wall,
                        "outcome": OUTCOME_NAMES[score.outcome],
                        "epsilon": score.epsilon,
                        "pose": [float(x) for x in p.pose],
                    }
                )
    summary = {}
    for solver in ("lbfgs", "nelder_mead"):
        mine = [r for r in rows if r["solver"] == solver]
        summary[solver] = {
            "median_log_objective": float(np.median([r["log_objective"] for r in mine])),
            "median_evaluations": float(np.median([r["evaluations"] for r in mine])),
            "median_optimisation_seconds": float(np.median([r["optimisation_seconds"] for r in mine])),
            "success_rate": float(np.mean([r["outcome"] == "success" for r in mine])),
        }
    lb = [r for r in rows if r["solver"] == "lbfgs"]
    nm = [r for r in rows if r["solver"] == "nelder_mead"]
    gap = [a["log_objective"] - b["log_objective"] for a, b in zip(lb, nm, strict=True)]
    summary["lbfgs_minus_nm_log_objective"] = {
        "median": float(np.median(gap)),
        "min": float(np.min(gap)),
        "max": float(np.max(gap)),
    }
    summary["same_outcome"] = float(np.mean([a["outcome"] == b["outcome"] for a, b in zip(lb, nm, strict=True)]))
    summary["seconds"] = time.perf_counter() - t0
    hand_name = get_hand(model.hand).name
    return {"experiment": "solver_comparison", "hand": hand_name, "rows": rows, "summary": summary, "quick": quick}
