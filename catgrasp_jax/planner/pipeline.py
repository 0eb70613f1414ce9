"""``plan`` and ``plan_batch``: the planner's stages called in order (``catgrasp_jax.planner``'s docstring)."""

from __future__ import annotations

import dataclasses
import functools
from concurrent.futures import ProcessPoolExecutor
from contextlib import closing

import jax
import numpy as np

from catgrasp_jax.category_model import CategoryModel
from catgrasp_jax.errors import CatgraspInputError
from catgrasp_jax.optimize import BOUNDS_FIELDS, Bounds, MultistartResult, solve
from catgrasp_jax.perception.cloud_io import frame_hints
from catgrasp_jax.perception.fanout import check_viewpoints, register_chunks
from catgrasp_jax.perception.registration import Fit
from catgrasp_jax.planner.baseline import best_singles
from catgrasp_jax.planner.candidates import check_candidates, validate
from catgrasp_jax.planner.choice import (
    STATUSES,
    choose,
    membership,
    membership_evidence,
    membership_refusal,
    membership_warning,
    shape_evidence,
    shape_refusal,
    size_evidence,
    size_refusal,
    verdict,
    viewpoint_hint,
)
from catgrasp_jax.planner.confidence import model_confidence, plan_features, predict_confidence
from catgrasp_jax.planner.config import (
    PlannerConfig,
    check_task,
    membership_band,
    membership_threshold,
    objective_config,
    success_scale,
)
from catgrasp_jax.planner.mixture import build_mixtures
from catgrasp_jax.planner.record import Plan
from catgrasp_jax.progress import stage
from catgrasp_jax.sharding import pad_leading, scene_mesh
from catgrasp_jax.sim.category import SimulatedCategory, simulated
from catgrasp_jax.workspace import Workspace

__all__ = ["plan", "plan_batch"]


def plan(
    cloud: np.ndarray,
    model: CategoryModel,
    task: str,
    config: PlannerConfig | None = None,
    fits: list[Fit] | None = None,
    viewpoint: np.ndarray | None = None,
    **changes,
) -> Plan:
    """Plan a ``task`` grasp for the object seen as ``cloud`` (N, 3) [m, world, table removed].

    Keyword arguments override ``PlannerConfig`` fields, e.g. ``plan(cloud, model, "top",
    density="gaussian", solver="nelder_mead")``. See ``catgrasp_jax.planner`` for the stages.
    ``viewpoint`` (3,): the camera's position in the cloud's frame [m], when known: the membership
    test then checks the model's surface that this camera sees (without it, the most charitable of
    ``perception.membership.BLIND_VIEWS``). ``plan`` is ``plan_batch`` of one cloud.

    Raises:
      CatgraspInputError: a bad cloud (``check_cloud``: too few points, transposed, centimetres or
        millimetres, the table still in it), an unknown task, density or
        solver, or a model without a demonstration of the task.
    """
    viewpoints = None if viewpoint is None else [viewpoint]
    fits_ = None if fits is None else [fits]
    return plan_batch([cloud], model, task, config, fits=fits_, viewpoints=viewpoints, **changes)[0]


def plan_batch(
    clouds: list[np.ndarray],
    model: CategoryModel,
    task: str,
    config: PlannerConfig | None = None,
    fits: list[list[Fit]] | None = None,
    workspaces: list[Workspace | None] | None = None,
    viewpoints: list[np.ndarray | None] | None = None,
    pool: ProcessPoolExecutor | None = None,
    **changes,
) -> list[Plan]:
    """``plan`` for many clouds: registration over processes, one solve, one batch of trials.

    ``fits`` (one list per cloud, e.g. from ``register_many``) skips the registration, to plan the same
    views with several densities or solvers. ``workspaces`` (one per cloud, in each cloud's table
    frame) replaces ``config.workspace`` scene by scene (views from robots or cameras placed
    differently). ``viewpoints``: each cloud's camera position [m] or None (``plan``'s ``viewpoint``).

    With ``config.chunk`` the clouds go through the stages ``chunk`` at a time, and chunk k + 1 is
    registered on a background thread while chunk k is solved and validated (the host's registration
    overlaps the device's work); the plans are the same as in one chunk. Every plan's ``timings`` is
    its share of the batch's seconds per stage (summed over the chunks: with the overlap their sum
    exceeds the wall time).

    ``pool``: an open ``perception.fanout.registration_pool(model, workers)`` to register on, kept by
    the caller across batches (its spawned processes start once, not once per call)::

        with registration_pool(model, 16) as pool:  # catgrasp_jax.planner.registration_pool
            for views in batches:
                plans = plan_batch(views, model, "top", pool=pool)
    """
    config = dataclasses.replace(config or PlannerConfig(), **changes)
    check_task(model, task)
    clouds = list(clouds)
    if len(clouds) == 0:
        return []
    workspaces = _workspaces(workspaces, config, len(clouds))
    fits = _given_fits(fits, len(clouds))
    viewpoints = check_viewpoints(viewpoints, clouds)
    spans = _spans(len(clouds), config.chunk)
    sim = simulated(model)
    timings: dict[str, float] = {}
    if fits is not None:
        registered = ((fits[span], 0.0) for span in spans)
    else:
        registered = register_chunks(
            [clouds[span] for span in spans],
            model,
            config.registration,
            config.seed,
            config.workers,
            [viewpoints[span] for span in spans],
            config.registration_device,
            pool,
        )
    plans: list[Plan] = []
    with closing(registered):  # stage 1 (perception.fanout), one chunk ahead
        for span in spans:
            with stage("registration"):  # the notice only: the registration reports its own seconds
                chunk_fits, seconds = next(registered)
            timings["registration"] = timings.get("registration", 0.0) + seconds
            plans += _plan_chunk(clouds[span], chunk_fits, workspaces[span], model, task, config, sim, timings)
    share = {k: v / len(clouds) for k, v in timings.items()} if len(clouds) > 1 else timings
    for p in plans:
        p.timings = dict(share)
    return plans


def _plan_chunk(
    clouds: list[np.ndarray],
    all_fits: list[list[Fit]],
    workspaces: list[Workspace | None],
    model: CategoryModel,
    task: str,
    config: PlannerConfig,
    sim: SimulatedCategory,
    timings: dict[str, float],
) -> list[Plan]:
    """Stages 2-5 for the registered clouds of one chunk; each stage's seconds added to ``timings``."""
    mesh = _mesh(config, len(clouds))
    timed = functools.partial(stage, timings=timings)
    with timed("mixture"):  # stage 2 (Eq. 2)
        mixtures = build_mixtures(model, all_fits, objective_config(model, config))
    with timed("optimisation"):  # stage 3 (§3.3, optimize.solve)
        scenes, bounds, count = mixtures.scenes, _bounds(workspaces, config.z_min), len(clouds)
        if config.chunk is not None and count < config.chunk:
            # A last chunk shorter than the others is padded to their size (its last scene repeated):
            # the solve keeps the one compiled program of the other chunks.
            scenes = pad_leading(scenes, config.chunk)[0]
            if np.ndim(bounds.lower) > 1:
                bounds = pad_leading(bounds, config.chunk)[0]
        result = solve(
            scenes, mixtures.objective, task, solver=config.solver, bounds=bounds, options=config.options, mesh=mesh
        )
        result = MultistartResult(*[None if a is None else np.asarray(a)[:count] for a in result])
    with timed("checks"):  # stage 4a: distinct candidates, clearance, workspace
        checked = check_candidates(result, mixtures, model.tasks.index(task), clouds, workspaces, sim, config)
    with timed("validation"):  # stage 4b: the trials, expected stability
        candidates = validate(checked, all_fits, mixtures.fit_weights, sim, config, mesh)

    baselines = best_singles(model, all_fits, task)
    threshold = membership_threshold(model, config)
    band = membership_band(model, config)
    scale = success_scale(model, task)
    confidence = model_confidence(model)
    plans = []
    for s, cands in enumerate(candidates):  # stage 5: the choice and the record
        chosen, rule = choose(cands, config)
        status, reason = verdict(cands[chosen], rule, config)
        score = membership(all_fits[s])
        success = float(np.minimum(1.0, scale * cands[chosen].stability))  # NaN stays NaN
        refusal = warning = ""
        if oversize := size_evidence(clouds[s], model):
            refusal = size_refusal(oversize, model.category)
        elif unlike := shape_evidence(clouds[s], model):
            refusal = shape_refusal(unlike, model.category)
        elif score < threshold:
            evidence = membership_evidence(all_fits[s], clouds[s], model)
            hints = [h for h in (viewpoint_hint(all_fits[s], threshold), *frame_hints(clouds[s])) if h]
            if score >= threshold - band:
                warning = membership_warning(score, threshold, model.category, hints, evidence)
                success = 0.5 * success if confidence is None else success
            else:
                refusal = membership_refusal(score, threshold, model.category, hints, evidence)
        if refusal:
            status, reason = STATUSES[1], refusal
            success = float("nan")  # the models it was validated on are not this object's kind
        plans.append(
            Plan(
                pose=cands[chosen].pose,
                spread=cands[chosen].spread,
                task=task,
                density=config.density,
                solver=config.solver,
                rule=rule,
                chosen=chosen,
                candidates=cands,
                fits=all_fits[s],
                fit_weights=mixtures.fit_weights[s],
                best_single=baselines[s],
                result=MultistartResult(*[None if a is None else a[s] for a in result]),
                timings={},  # the batch's share, set by plan_batch
                status=status,
                reason=reason,
                membership=score,
                membership_threshold=threshold,
                expected_success=success,
                warning=warning,
            )
        )
        if confidence is not None and np.isfinite(success):
            plans[-1].expected_success = predict_confidence(confidence, plan_features(plans[-1]), task)
    return plans


def _spans(count: int, chunk: int | None) -> list[slice]:
    """The chunks of ``count`` clouds, ``chunk`` at a time (None: one chunk)."""
    size = count if chunk is None else chunk
    return [slice(i, min(i + size, count)) for i in range(0, count, size)]


def _workspaces(workspaces: list[Workspace | None] | None, config: PlannerConfig, count: int) -> list[Workspace | None]:
    if workspaces is None:
        return [config.workspace] * count
    if len(workspaces) != count:
        raise CatgraspInputError(f"{len(workspaces)} workspaces for {count} clouds")
    return list(workspaces)


def _given_fits(fits: list[list[Fit]] | None, count: int) -> list[list[Fit]] | None:
    if fits is None:
        return None
    if len(fits) != count:
        raise CatgraspInputError(f"{len(fits)} fit lists for {count} clouds")
    return [list(f) for f in fits]


def _mesh(config: PlannerConfig, count: int):
    """The device mesh the scenes are split over (None: one device)."""
    if config.devices == 1 or count < 2 or len(jax.local_devices()) < 2:
        return None
    return scene_mesh(config.devices or None)


def _bounds(workspaces: list[Workspace | None], z_min: float) -> Bounds:
    """The solver's bounds: the table bound, or per-scene (S, 6) bounds when any scene has a workspace."""
    if all(w is None for w in workspaces):
        return Bounds.table(z_min)
    each = [Bounds.table(z_min) if w is None else w.bounds(z_min) for w in workspaces]
    return Bounds(*(np.stack([np.asarray(getattr(b, f)) for b in each]) for f in BOUNDS_FIELDS))
