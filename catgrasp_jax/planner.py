"""The online pipeline (paper §3, Fig. 1) and the best-single baseline (§4.1).

``plan(cloud, model, task)`` takes the observed object cloud (world = table frame, metres; the table
already removed, see ``perception.segment_object``), a trained ``CategoryModel`` and a task, and
returns a ``Plan``:

1. **Registration** of the cloud to every training model i (``perception.registration``): T_i, the
   fit scores ε_i, σ_i (Eq. 4 inputs).
2. **Mixture** (Eq. 2): components X_ik = T_i ∘ θ_ik with weights ψ(q_ik)·φ(ε_i, σ_i). Σ_ik is the
   diagonal of Eq. 6 from training; its position block is rotated into the world by T_i's yaw and
   kept diagonal (``diag(R Σ_pos Rᵀ)``, exact for the upright registrations' yaw-only rotations up to
   the dropped x-y covariance); the angle block is used as trained, as in the paper.
3. **Multistart** optimisation (§3.3): one start per model at its highest-weight component, solved by
   ``optimize.solve`` (L-BFGS by default, Nelder-Mead as the paper's baseline), the palm kept above
   ``z_min`` by the softplus bound (the paper's robot: 50 mm; here 30 mm by default because the mugs'
   side grasps sit at 55 % of a 9-12 cm height; the fingers' reach below the palm is checked by the
   trial's table contact instead).
4. **Validation** (beyond the paper, which validated nothing online): the distinct start results are
   the candidates; each is run through the grasp trial (``sim.run_trials``, MJX on a GPU, C MuJoCo on
   a CPU; the full ``TrialConfig()`` schedule by default: the short one, 0.25 s shakes, passes top grasps
   that the full one sees twist out of the hand) on the ``validation_models`` best-fitting
   registered training models (model i placed at T_i). Its *expected stability* is the φ-weighted
   share of those models on which it succeeded. A candidate is rejected when the open hand contains
   more than ``max_penetrating_points`` observed points (``sim.clearance``; with ``approach_distance``
   also anywhere along the approach), its palm is below ``z_min`` or it leaves the ``workspace``.
   With C MuJoCo the candidates are validated lazily (``PlannerConfig.lazy_validation``).
   Membership (beyond the paper): the registration's two-sided fit (``perception.membership``)
   says whether the cloud looks like an object of the category at all; below ``min_membership``
   the plan is refused ("no model fits") whatever the candidates' checks.
5. **Choice**: the candidate with the highest objective among the unrejected ones whose expected
   stability is at least ``stability_threshold``; when none passes, the most stable unrejected one;
   when every candidate is rejected, the most stable of all. ``Plan.rule`` says which rule chose;
   ``Plan.status`` is "ok" for the first rule and "refused" (with ``Plan.reason``) otherwise, or
   when the cloud is no member of the category.

The planner never sees the true object: it takes only the cloud, the model and the settings (a test
runs it with every evaluation-only object absent from its inputs).

``plan_batch(clouds, model, task)`` does the same for many scenes: registration fanned out over CPU
processes, one batched ``solve`` for all scenes, one batched ``run_trials`` call for every candidate
of every scene.
"""

from __future__ import annotations

import os
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from multiprocessing import get_context
from typing import NamedTuple

import jax
import numpy as np

from catgrasp_jax.errors import CatgraspInputError
from catgrasp_jax.geometry import compose_poses, euler_to_matrix
from catgrasp_jax.objective import ObjectiveConfig, log_phi, make_scene
from catgrasp_jax.optimize import Bounds, MultistartResult, SolverOptions, solve
from catgrasp_jax.perception.cloud_io import table_in_cloud, validate_cloud
from catgrasp_jax.perception.membership import membership_score
from catgrasp_jax.perception.registration import Fit, RegistrationParams, register_all
from catgrasp_jax.processes import caller_script_hidden
from catgrasp_jax.sim.trial import SUCCESS, TrialConfig
from catgrasp_jax.training.store import CategoryModel
from catgrasp_jax.workspace import Workspace

__all__ = [
    "RULES",
    "BestSingle",
    "Candidate",
    "Plan",
    "PlannerConfig",
    "best_single",
    "best_singles",
    "build_scene_for",
    "build_scenes_for",
    "check_cloud",
    "object_size_range",
    "plan",
    "plan_batch",
    "register_many",
]

RULES = (
    "objective among stable",
    "most stable (none passed the threshold)",
    "most stable (all rejected)",
    "objective (not validated)",
)


@dataclass(frozen=True)
class PlannerConfig:
    """Settings of ``plan`` (metres, radians).

    Attributes:
      density: ``"gaussian"`` (5a), ``"gaussian_r"`` (5b) or ``"laplace"`` (5c).
      solver: ``"lbfgs"``, ``"optax_lbfgs"``, ``"adam"`` or ``"nelder_mead"`` (``optimize.SOLVERS``).
      objective: further ``ObjectiveConfig`` fields (s, b, fit form); λψ and λε come from the model.
      options: solver options. z_min: lowest palm height [m].
      registration: registration settings (default: upright 4-DOF ICP).
      validate: run the validation trials (False: choose by the objective alone).
      validation_models: how many of the best-fitting models validate each candidate (0: all).
      stability_threshold: least expected stability of an acceptable candidate.
      merge_position, merge_angle: start results closer than these [m, rad] are one candidate.
      max_penetrating_points, penetration_margin: the observed-cloud collision check.
      trial: the validation trial's schedule (default: the full ``TrialConfig()``; ``TrialConfig.quick()``
        is 3x faster and more optimistic). backend: ``"auto"``, ``"mjx"`` or ``"mujoco"``.
      workers: registration processes in ``plan_batch`` (0: one per CPU core, at most 16).
      registration_device: ``"numpy"`` (KD-trees on the CPU, over ``workers`` processes), ``"jax"``
        (``perception.registration_jax``: every cloud of the batch in one device program; upright
        mode only) or ``"auto"``: JAX when the default device is an accelerator, the registration is
        upright and there are several clouds, NumPy otherwise.
      devices: local devices for the batched solve and MJX validation, the scene axis sharded over
        them (``sharding``; 0: all; 1: no sharding).
      seed: registration seed.
      workspace: the robot's limits (``workspace.Workspace``, in the table frame): its box bounds the
        solver's palm position and its approach cone penalises the search; a candidate outside is
        rejected. None: only the table bound.
      approach_distance: when > 0 [m], the open hand is also checked every ``APPROACH_STEP`` along
        the straight approach from this far back along the palm's -z to the grasp, and a candidate
        whose path passes through more than ``max_penetrating_points`` observed points is rejected.
      lazy_validation: validate the candidates one at a time, best objective first (unrejected ones
        before rejected ones), and stop at the first unrejected one that passes the threshold: the
        same choice as validating all (it is the best objective among the stable ones), in fewer
        trials; the candidates after it keep NaN stability. One trial call per round. None (the
        default): lazy with C MuJoCo, where a trial costs the same in any call (a bottle, whose
        symmetric starts end at 3-8 distinct yaws, validated 9-24 trials a scene instead of about 3),
        all at once with MJX, where one batched call beats sequential rounds.
      min_membership: the least membership score (``perception.membership``) of a cloud the plan is
        not refused for; None: the model's calibrated threshold (``info["min_membership"]``, written
        by ``benchmarks/bench_membership.py --write-models``), else ``DEFAULT_MIN_MEMBERSHIP``; 0: never
        refuse for membership.
    """

    density: str = "laplace"
    solver: str = "lbfgs"
    objective: dict = field(default_factory=dict)
    options: SolverOptions = SolverOptions()
    z_min: float = 0.03
    registration: RegistrationParams = RegistrationParams()
    validate: bool = True
    validation_models: int = 3
    stability_threshold: float = 0.5
    merge_position: float = 0.004
    merge_angle: float = 0.05
    max_penetrating_points: int = 3
    penetration_margin: float = 0.003
    trial: TrialConfig | None = None  # None: TrialConfig(), the evaluation's own schedule
    backend: str = "auto"
    workers: int = 0
    registration_device: str = "auto"
    devices: int = 0
    seed: int = 0
    workspace: Workspace | None = None
    approach_distance: float = 0.0
    lazy_validation: bool | None = None
    min_membership: float | None = None


#: The membership threshold of a model without a calibrated one.
DEFAULT_MIN_MEMBERSHIP = 0.8
#: Spacing [m] of the open-hand checks along the approach path.
APPROACH_STEP = 0.01
#: ``Plan.status`` values.
STATUSES = ("ok", "refused")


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


class BestSingle(NamedTuple):
    """The §4.1 baseline: the best-fitting model's grasp of the task through its registration."""

    pose: np.ndarray
    spread: float
    model: int
    quality: float


@dataclass
class Plan:
    """What ``plan`` returns (one scene).

    Attributes:
      pose: (6,) the chosen palm pose [m, rad]; spread [rad]. task, density, solver: as asked.
      rule: which choice rule picked it (``RULES``). chosen: its index in ``candidates``.
      candidates: every distinct candidate with its checks. fits: the registration to every model.
      fit_weights: (M,) φ_i normalised to sum 1. best_single: the baseline.
      result: the solver's ``MultistartResult`` (one scene). timings: seconds per stage.
      status: ``"ok"`` when the chosen candidate passed every check (collision-free, inside the
        workspace, expected stability >= the threshold; or, unvalidated, unrejected), else
        ``"refused"``: ``pose`` is then the best of what failed, for inspection, not for a robot.
      reason: why it was refused ("" when ok).
      membership: the cloud's membership score in the category (``perception.membership``; NaN when
        the fits given lack it) and membership_threshold the threshold it was held to.
      expected_success: the chance that the grasp holds the true object: the chosen candidate's
        expected stability (which the choice rules use) times the model's calibration factor for the
        task (``success_scale``; 1 for an uncalibrated model); NaN when not validated or when no
        model fits the cloud.
    """

    pose: np.ndarray
    spread: float
    task: str
    density: str
    solver: str
    rule: str
    chosen: int
    candidates: list[Candidate]
    fits: list[Fit]
    fit_weights: np.ndarray
    best_single: BestSingle
    result: MultistartResult
    timings: dict[str, float]
    status: str = "ok"
    reason: str = ""
    membership: float = float("nan")
    membership_threshold: float = 0.0
    expected_success: float = float("nan")

    @property
    def candidate(self) -> Candidate:
        return self.candidates[self.chosen]

    def table(self) -> str:
        """The candidates and their checks as a text table (the chosen one marked ``*``)."""
        cols = "".join(f"{c:>7}" for c in ("x", "y", "z", "ax", "ay", "az"))
        head = f"{'':2}{cols}{'log f':>9}{'stab.':>7}{'pts':>5}  starts / note"
        lines = [head, "-" * len(head)]
        for k, c in enumerate(self.candidates):
            p = c.pose
            mark = "*" if k == self.chosen else ""
            stab = "  -  " if np.isnan(c.stability) else f"{c.stability:5.2f}"
            lines.append(
                f"{mark:2}{p[0]:7.3f}{p[1]:7.3f}{p[2]:7.3f}{p[3]:7.2f}{p[4]:7.2f}{p[5]:7.2f}"
                f"{c.log_objective:9.2f}{stab:>7}{c.penetrating_points:5d}  {list(c.starts)} {c.rejected}"
            )
        b = self.best_single.pose
        lines.append(
            f"{'bs':2}{b[0]:7.3f}{b[1]:7.3f}{b[2]:7.3f}{b[3]:7.2f}{b[4]:7.2f}{b[5]:7.2f}"
            f"{'':9}{'':>7}{'':5}  best single: model {self.best_single.model}"
        )
        return "\n".join(lines)

    def to_json(self) -> dict:
        """A JSON-ready summary (poses, checks, fits, timings)."""
        return {
            "status": self.status,
            "reason": self.reason,
            "membership": None if np.isnan(self.membership) else float(self.membership),
            "membership_threshold": float(self.membership_threshold),
            "expected_success": None if np.isnan(self.expected_success) else float(self.expected_success),
            "pose": [float(x) for x in self.pose],
            "spread": float(self.spread),
            "task": self.task,
            "density": self.density,
            "solver": self.solver,
            "rule": self.rule,
            "chosen": int(self.chosen),
            "candidates": [
                {
                    "pose": [float(x) for x in c.pose],
                    "spread": float(c.spread),
                    "starts": [int(s) for s in c.starts],
                    "log_objective": float(c.log_objective),
                    "stability": None if np.isnan(c.stability) else float(c.stability),
                    "outcomes": [int(o) for o in c.outcomes],
                    "epsilons": [float(e) for e in c.epsilons],
                    "validated_on": [int(v) for v in c.validated_on],
                    "penetrating_points": int(c.penetrating_points),
                    "rejected": c.rejected,
                }
                for c in self.candidates
            ],
            "fits": [
                {
                    "pose": [float(x) for x in f.pose],
                    "epsilon": f.epsilon,
                    "sigma": f.sigma,
                    "inlier_fraction": f.inlier_fraction,
                    "explained": None if np.isnan(f.explained) else f.explained,
                    "coverage": None if np.isnan(f.coverage) else f.coverage,
                }
                for f in self.fits
            ],
            "fit_weights": [float(w) for w in self.fit_weights],
            "best_single": {
                "pose": [float(x) for x in self.best_single.pose],
                "spread": self.best_single.spread,
                "model": int(self.best_single.model),
                "quality": float(self.best_single.quality),
            },
            "timings": {k: round(float(v), 4) for k, v in self.timings.items()},
        }


# --------------------------------------------------------------------------- the mixture


def _objective_config(model: CategoryModel, config: PlannerConfig) -> ObjectiveConfig:
    base = {k: model.objective[k] for k in ("lambda_psi", "lambda_eps", "fit_weight") if k in model.objective}
    return ObjectiveConfig(density=config.density, **{**base, **config.objective})


def _check_task(model: CategoryModel, task: str) -> None:
    if task not in model.tasks:
        raise CatgraspInputError(f"task {task!r} is not one of the model's tasks {list(model.tasks)}")
    if not model.demos_for(task):
        raise CatgraspInputError(f"the {model.category} model has no demonstration of task {task!r}")


def build_scene_for(model: CategoryModel, fits: list[Fit]):
    """The Eq. 2 ``Scene`` of one observed cloud: components X_ik = T_i ∘ θ_ik (world), Σ_ik, q_ik, ε_i.

    Returns ``(scene, spreads)`` with spreads (M, K) the demonstrations' finger spreads [rad].
    """
    scenes, spreads = build_scenes_for(model, [fits])
    return jax.tree.map(lambda a: a[0], scenes), spreads[0]


def build_scenes_for(model: CategoryModel, all_fits: list[list[Fit]]):
    """``build_scene_for`` of S clouds at once: one batched ``Scene`` (S, M, K, ...) and spreads (S, M, K).

    The model's demonstrations are laid out once; the registrations compose with them in one call
    (no loop over scenes).
    """
    m = len(model.objects)
    for fits in all_fits:
        if len(fits) != m:
            raise CatgraspInputError(f"{len(fits)} fits for a model of {m} objects")
    per = [[d for d in model.demonstrations if d.object_index == i] for i in range(m)]
    k = max(1, max(len(p) for p in per))
    theta = np.zeros((m, k, 6))
    var = np.ones((m, k, 6))
    q = np.zeros((m, k))
    label = np.zeros((m, k), np.int32)
    mask = np.zeros((m, k), bool)
    spread = np.zeros((m, k))
    for i, demos in enumerate(per):
        for j, d in enumerate(demos):
            theta[i, j], q[i, j], spread[i, j], mask[i, j] = d.theta, d.quality, d.spread, True
            label[i, j] = model.tasks.index(d.task)
            var[i, j] = np.square(d.sigma)
    n = len(all_fits)
    t = np.array([[f.pose for f in fits] for fits in all_fits], dtype=np.float64)  # (S, M, 6)
    means = np.asarray(
        compose_poses(np.broadcast_to(t[:, :, None], (n, m, k, 6)), np.broadcast_to(theta, (n, m, k, 6))),
        dtype=np.float64,
    )
    # Rotate the position variances by each registration's rotation, keeping the diagonal.
    rot = np.asarray(euler_to_matrix(t[..., 3:]), dtype=np.float64)  # (S, M, 3, 3)
    var_pos = np.einsum("smij,mkj->smki", rot**2, var[..., :3])
    var = np.concatenate([var_pos, np.broadcast_to(var[..., 3:], (n, m, k, 3))], axis=-1)
    var = np.where(mask[..., None], np.maximum(var, 1e-10), 1.0)
    scene = make_scene(
        means,
        var,
        np.broadcast_to(np.where(mask, q, 0.0), (n, m, k)),
        np.array([[f.epsilon for f in fits] for fits in all_fits]),
        np.array([[f.sigma for f in fits] for fits in all_fits]),
        task=np.broadcast_to(label, (n, m, k)),
        mask=np.broadcast_to(mask, (n, m, k)),
        tasks=model.tasks,
    )
    return scene, np.broadcast_to(spread, (n, m, k)).copy()


def best_single(model: CategoryModel, fits: list[Fit], task: str) -> BestSingle:
    """The best-fitting model (smallest ε_i) that has a demonstration of ``task``; its best-quality
    demonstration of the task mapped to the world: X = T_i ∘ θ_i (§4.1)."""
    return best_singles(model, [fits], task)[0]


def best_singles(model: CategoryModel, all_fits: list[list[Fit]], task: str) -> list[BestSingle]:
    """``best_single`` of S clouds, the poses composed in one call."""
    _check_task(model, task)
    # Per model that has one, its best-quality demonstration of the task (_check_task: some model has).
    best = {}
    for d in model.demos_for(task):
        if d.object_index not in best or d.quality > best[d.object_index].quality:
            best[d.object_index] = d
    picks = []
    for fits in all_fits:
        order = np.argsort([f.epsilon for f in fits], kind="stable")
        picks.append(next(int(i) for i in order if int(i) in best))
    t = np.array([fits[i].pose for fits, i in zip(all_fits, picks, strict=True)])
    theta = np.array([best[i].theta for i in picks])
    poses = np.asarray(compose_poses(t, theta), dtype=np.float64)
    return [BestSingle(poses[n], float(best[i].spread), i, float(best[i].quality)) for n, i in enumerate(picks)]


# --------------------------------------------------------------------------- registration fan-out

_WORKER_MODELS: list[np.ndarray] = []


def _init_worker(clouds: list[np.ndarray]) -> None:
    global _WORKER_MODELS
    import jax

    jax.config.update("jax_platforms", "cpu")  # registration workers must not claim the GPU
    _WORKER_MODELS = clouds


def _register_one(args: tuple[np.ndarray, RegistrationParams, int, np.ndarray | None]) -> list[Fit]:
    cloud, params, seed, viewpoint = args
    return register_all(cloud, _WORKER_MODELS, params, seed, viewpoint=viewpoint)


def object_size_range(model: CategoryModel) -> tuple[float, float]:
    """The largest extents [m] a view of one of ``model``'s objects can plausibly span: a third of its
    smallest object's largest extent (a partial view) to three times its largest object's."""
    extents = [float(np.max(np.ptp(np.asarray(o.mesh.vertices), axis=0))) for o in model.objects]
    return min(extents) / 3.0, 3.0 * max(extents)


def check_cloud(cloud: np.ndarray, model: CategoryModel, source: str = "cloud") -> np.ndarray:
    """``perception.cloud_io.validate_cloud`` against the size of ``model``'s objects (units), and a
    refusal of a cloud that still holds the table (``cloud_io.table_in_cloud``): the planner's input
    check. Returns the (N, 3) finite points [m]."""
    points = validate_cloud(cloud, source, size_range=object_size_range(model))
    table, share = table_in_cloud(points)
    if table:
        raise CatgraspInputError(
            f"{source}: the cloud still holds the table ({share:.0%} of its points lie on the plane z = 0, "
            "spread wider than the object); remove it first: perception.segment_object, or `catgrasp plan "
            "--segment`"
        )
    return points


def register_many(
    clouds: list[np.ndarray],
    model: CategoryModel,
    params: RegistrationParams,
    seed: int = 0,
    workers: int = 0,
    viewpoints: list[np.ndarray | None] | None = None,
    device: str = "auto",
) -> list[list[Fit]]:
    """Register every cloud to every model cloud; several clouds go to a pool of spawned processes.

    Every cloud is checked first (``check_cloud``: shape, units by the objects' size, non-finite rows,
    the table still in it). ``viewpoints``: each cloud's camera position (3,) [m] or None, for the
    fits' coverage (``perception.membership``). ``device``: ``PlannerConfig.registration_device``."""
    if device not in ("auto", "jax", "numpy"):
        raise CatgraspInputError(f"registration device must be auto, jax or numpy, got {device!r}")
    viewpoints = _viewpoints(viewpoints, len(clouds))
    clouds = [check_cloud(c, model, f"cloud {i}" if len(clouds) > 1 else "cloud") for i, c in enumerate(clouds)]
    if device == "auto":
        device = "jax" if jax.default_backend() != "cpu" and params.upright and len(clouds) > 1 else "numpy"
    if device == "jax":
        from catgrasp_jax.perception.registration_jax import register_batch

        return register_batch(clouds, list(model.clouds), params, seed, viewpoints)
    workers = workers or min(16, os.cpu_count() or 1)
    models = list(model.clouds)
    if workers <= 1 or len(clouds) < 2 * workers:  # few clouds: the models of each on threads instead
        return [register_all(c, models, params, seed, workers, v) for c, v in zip(clouds, viewpoints, strict=True)]
    # The workers inherit the environment at spawn: keep their JAX on the CPU (no GPU claimed).
    saved = {k: os.environ.get(k) for k in ("JAX_PLATFORMS", "XLA_PYTHON_CLIENT_PREALLOCATE")}
    os.environ.update(JAX_PLATFORMS="cpu", XLA_PYTHON_CLIENT_PREALLOCATE="false")
    try:
        with ProcessPoolExecutor(
            workers, mp_context=get_context("spawn"), initializer=_init_worker, initargs=(models,)
        ) as pool:
            with caller_script_hidden():  # the workers start at the first submit, inside map
                jobs = [(c, params, seed, v) for c, v in zip(clouds, viewpoints, strict=True)]
                results = pool.map(_register_one, jobs, chunksize=4)
            return list(results)
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _viewpoints(viewpoints: list | None, count: int) -> list[np.ndarray | None]:
    """One checked camera position (3,) [m] or None per cloud."""
    if viewpoints is None:
        return [None] * count
    if len(viewpoints) != count:
        raise CatgraspInputError(f"{len(viewpoints)} viewpoints for {count} clouds")
    out = []
    for v in viewpoints:
        if v is not None:
            v = np.asarray(v, dtype=float)
            if v.shape != (3,) or not np.all(np.isfinite(v)):
                raise CatgraspInputError(f"a viewpoint must be 3 finite numbers (the camera's position, m), got {v}")
        out.append(v)
    return out


def membership_threshold(model: CategoryModel, config: PlannerConfig) -> float:
    """The membership threshold ``config`` holds ``model``'s clouds to (``PlannerConfig.min_membership``)."""
    if config.min_membership is not None:
        return float(config.min_membership)
    return float(model.info.get("min_membership", DEFAULT_MIN_MEMBERSHIP))


def success_scale(model: CategoryModel, task: str) -> float:
    """The model's calibration factor for ``task``: the success rate on novel objects' true shapes
    over the mean expected stability of their plans (``info["success_scale_<task>"]``, written by
    ``benchmarks/bench_calibration.py --write-models``); 1.0 when the model is not calibrated."""
    return float(model.info.get(f"success_scale_{task}", 1.0))


def membership(fits: list[Fit]) -> float:
    """A cloud's membership score from its fits (``perception.membership.membership_score``; NaN when
    the fits lack the two-sided scores, e.g. fits made before they existed)."""
    return membership_score(np.array([f.explained for f in fits]), np.array([f.coverage for f in fits]))[0]


# --------------------------------------------------------------------------- candidates


def _distinct(
    poses: np.ndarray, valid: np.ndarray, order: np.ndarray, tol_pos: float, tol_ang: float
) -> list[list[int]]:
    """Group start results closer than the tolerances; groups in ``order`` (best objective first)."""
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


def _validation_models(weights: np.ndarray, count: int) -> np.ndarray:
    order = np.argsort(-weights, kind="stable")
    return order if count <= 0 else order[: min(count, len(order))]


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
    density="gaussian", solver="nelder_mead")``. See the module docstring for the stages.
    ``viewpoint`` (3,): the camera's position in the cloud's frame [m], when known: the membership
    test then checks the model's surface that this camera sees (without it, the most charitable of
    ``perception.membership.BLIND_VIEWS``).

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
    **changes,
) -> list[Plan]:
    """``plan`` for many clouds: registration over processes, one solve, one batch of trials.

    ``fits`` (one list per cloud, e.g. from ``register_many``) skips the registration, to plan the same
    views with several densities or solvers. ``workspaces`` (one per cloud, in each cloud's table
    frame) replaces ``config.workspace`` scene by scene (views from robots or cameras placed
    differently). ``viewpoints``: each cloud's camera position [m] or None (``plan``'s ``viewpoint``).
    """
    import dataclasses

    from catgrasp_jax.sim import run_trials
    from catgrasp_jax.sim.clearance import hand_shape, points_in_hand

    config = dataclasses.replace(config or PlannerConfig(), **changes)
    _check_task(model, task)
    obj_cfg = _objective_config(model, config)
    threshold = membership_threshold(model, config)
    scale = success_scale(model, task)
    trial = config.trial if config.trial is not None else TrialConfig()
    if len(clouds) == 0:
        return []
    if workspaces is None:
        workspaces = [config.workspace] * len(clouds)
    elif len(workspaces) != len(clouds):
        raise CatgraspInputError(f"{len(workspaces)} workspaces for {len(clouds)} clouds")
    if not (np.isfinite(config.approach_distance) and config.approach_distance >= 0):
        raise CatgraspInputError(f"approach_distance must be >= 0 m, got {config.approach_distance}")
    bounds = _scene_bounds(workspaces, config.z_min)
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    if fits is None:
        all_fits = register_many(
            list(clouds),
            model,
            config.registration,
            config.seed,
            config.workers,
            viewpoints,
            config.registration_device,
        )
    else:
        if len(fits) != len(clouds):
            raise CatgraspInputError(f"{len(fits)} fit lists for {len(clouds)} clouds")
        all_fits = [list(f) for f in fits]
    timings["registration"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    scenes, spreads = build_scenes_for(model, all_fits)  # spreads (S, M, K)
    timings["mixture"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    mesh = None
    if config.devices != 1 and len(clouds) > 1:
        import jax

        from catgrasp_jax.sharding import scene_mesh, solve_sharded

        if len(jax.local_devices()) > 1:
            mesh = scene_mesh(config.devices or None)
    if mesh is not None and bounds is None:
        result = solve_sharded(
            scenes,
            obj_cfg,
            task,
            mesh=mesh,
            solver=config.solver,
            bounds=Bounds.table(config.z_min),
            options=config.options,
        )
    else:
        if bounds is None:
            bounds = Bounds.table(config.z_min)
        result = solve(scenes, obj_cfg, task, solver=config.solver, bounds=bounds, options=config.options)
    result = MultistartResult(*[None if a is None else np.asarray(a) for a in result])
    timings["optimisation"] = time.perf_counter() - t0

    # Distinct candidates of every scene, and which models validate them.
    t0 = time.perf_counter()
    label = model.tasks.index(task)
    # φ_i of every scene's registrations, normalised per scene: (S, M).
    logw = np.asarray(
        log_phi(np.asarray(scenes.fit_error), np.asarray(scenes.fit_std), obj_cfg.lambda_eps, obj_cfg.fit_weight),
        dtype=np.float64,
    )
    w = np.exp(logw - logw.max(axis=1, keepdims=True))
    fit_w = list(w / w.sum(axis=1, keepdims=True))
    per_scene = []
    for s in range(len(all_fits)):
        order = np.argsort(-result.start_log_objective[s], kind="stable")
        groups = _distinct(
            result.start_pose[s], result.start_valid[s], order, config.merge_position, config.merge_angle
        )
        per_scene.append(groups)
    # The spread of a start: that of its start component (the model's highest-weight task component).
    shape_cache = {}
    jobs = []  # (scene, candidate, model)
    cands: list[list[dict]] = []
    task_all, mask_all, q_all = np.asarray(scenes.task), np.asarray(scenes.mask), np.asarray(scenes.quality)
    for s, groups in enumerate(per_scene):
        rows = []
        comp_spread = spreads[s]
        task_mask = (task_all[s] == label) & mask_all[s]
        q = q_all[s]
        for g in groups:
            m0 = g[0]
            ks = np.flatnonzero(task_mask[m0])
            spread = float(comp_spread[m0, ks[np.argmax(q[m0, ks])]]) if len(ks) else 0.0
            pose = result.start_pose[s, m0].astype(np.float64)
            if spread not in shape_cache:
                shape_cache[spread] = hand_shape(_scenes(model)[0], spread)
            pts = int(points_in_hand(pose, clouds[s], shape_cache[spread], config.penetration_margin)[0])
            rejected = []
            if pts > config.max_penetrating_points:
                rejected.append(f"passes through {pts} observed points")
            if config.approach_distance > 0 and pts <= config.max_penetrating_points:
                path = approach_path(pose, config.approach_distance)
                on_path = int(np.max(points_in_hand(path, clouds[s], shape_cache[spread], config.penetration_margin)))
                if on_path > config.max_penetrating_points:
                    rejected.append(f"the approach passes through {on_path} observed points")
            if pose[2] < config.z_min - 1e-6:
                rejected.append("palm below the table bound")
            if workspaces[s] is not None and (outside := workspaces[s].violation(pose)):
                rejected.append(outside)
            vmodels = _validation_models(fit_w[s], config.validation_models) if config.validate else np.array([], int)
            rows.append(
                {
                    "pose": pose,
                    "spread": spread,
                    "starts": tuple(g),
                    "pts": pts,
                    "rejected": "; ".join(rejected),
                    "vmodels": vmodels,
                    "log_f": float(result.start_log_objective[s, m0]),
                }
            )
            for i in vmodels:
                jobs.append((s, len(rows) - 1, int(i)))
        cands.append(rows)
    timings["checks"] = time.perf_counter() - t0

    t0 = time.perf_counter()

    def run(batch: list[tuple[int, int, int]]) -> None:
        """Trials of ``batch`` (scene, candidate, model) in one call; results into ``trials``."""
        if not batch:
            return
        res = run_trials(
            _scenes(model),
            np.stack([cands[s][c]["pose"] for s, c, _ in batch]),
            object_poses=np.stack([all_fits[s][i].pose for s, _, i in batch]),
            spread=np.array([cands[s][c]["spread"] for s, c, _ in batch]),
            config=trial,
            backend=config.backend,
            object_index=np.array([i for _, _, i in batch]),
            mesh=mesh,
        )
        for n, (s, c, _) in enumerate(batch):
            trials.setdefault((s, c), []).append((int(res.outcome[n]), float(res.epsilon[n])))

    def stability(s: int, c: int) -> float:
        outs = np.array([o for o, _ in trials[(s, c)]])
        w = fit_w[s][list(cands[s][c]["vmodels"])]
        return float(np.sum(w * (outs == SUCCESS)) / np.sum(w))

    trials: dict[tuple[int, int], list[tuple[int, float]]] = {}
    lazy = config.lazy_validation
    if lazy is None:
        from catgrasp_jax.sim.api import resolve_backend

        lazy = resolve_backend(config.backend) == "mujoco"
    if not lazy:
        run(jobs)
    else:  # best objective first, unrejected before rejected; a scene stops at its first stable free one
        queue = {
            s: sorted(range(len(rows)), key=lambda c, rows=rows: (bool(rows[c]["rejected"]), -rows[c]["log_f"]))
            for s, rows in enumerate(cands)
        }
        queue = {s: [c for c in q if len(cands[s][c]["vmodels"])] for s, q in queue.items()}
        queue = {s: q for s, q in queue.items() if q}
        while queue:
            batch = {s: q.pop(0) for s, q in queue.items()}
            run([job for job in jobs if batch.get(job[0]) == job[1]])
            for s, c in batch.items():
                passed = not cands[s][c]["rejected"] and stability(s, c) >= config.stability_threshold
                # the rejected ones matter only when every candidate is rejected (the last fallback)
                only_rejected_left = not queue[s] or (cands[s][queue[s][0]]["rejected"] and not cands[s][c]["rejected"])
                if passed or only_rejected_left:
                    del queue[s]
    timings["validation"] = time.perf_counter() - t0

    plans = []
    n_scenes = len(clouds)
    baselines = best_singles(model, all_fits, task)
    share = {k: v / n_scenes for k, v in timings.items()}
    for s in range(n_scenes):
        candidates = []
        for c, row in enumerate(cands[s]):
            done = trials.get((s, c), [])
            outs = np.array([o for o, _ in done], dtype=int)
            epss = np.array([e for _, e in done], dtype=float)
            vm = tuple(int(i) for i in row["vmodels"]) if done else ()
            stab = stability(s, c) if done else float("nan")
            candidates.append(
                Candidate(
                    row["pose"],
                    row["spread"],
                    row["starts"],
                    row["log_f"],
                    stab,
                    outs,
                    epss,
                    vm,
                    row["pts"],
                    row["rejected"],
                )
            )
        chosen, rule = _choose(candidates, config)
        status, reason = _verdict(candidates[chosen], rule, config)
        score = membership(all_fits[s])
        success = float(np.minimum(1.0, scale * candidates[chosen].stability))  # NaN stays NaN
        if score < threshold:  # NaN (no two-sided scores) never refuses
            status, reason = (
                STATUSES[1],
                (
                    f"no model fits: membership {score:.2f} < {threshold:.2f} (the shares of the cloud near the "
                    f"best-fitting {model.category} model and of that model's visible surface near the cloud): "
                    f"not a {model.category}, or too partial a view to tell"
                ),
            )
            success = float("nan")  # the models it was validated on are not this object's kind
        scene_result = MultistartResult(*[None if a is None else a[s] for a in result])
        plans.append(
            Plan(
                pose=candidates[chosen].pose,
                spread=candidates[chosen].spread,
                task=task,
                density=config.density,
                solver=config.solver,
                rule=rule,
                chosen=chosen,
                candidates=candidates,
                fits=all_fits[s],
                fit_weights=fit_w[s],
                best_single=baselines[s],
                result=scene_result,
                timings=dict(share) if n_scenes > 1 else dict(timings),
                status=status,
                reason=reason,
                membership=score,
                membership_threshold=threshold,
                expected_success=success,
            )
        )
    return plans


def _choose(candidates: list[Candidate], config: PlannerConfig) -> tuple[int, str]:
    """Index of the chosen candidate and the rule that chose it (module docstring, stage 5)."""
    logf = np.array([c.log_objective for c in candidates])
    if not config.validate:
        ok = [k for k, c in enumerate(candidates) if not c.rejected]
        pool = ok or list(range(len(candidates)))
        return int(max(pool, key=lambda k: logf[k])), RULES[3]
    stab = np.array([c.stability for c in candidates])
    free = [k for k, c in enumerate(candidates) if not c.rejected]
    passing = [k for k in free if stab[k] >= config.stability_threshold]
    if passing:
        return int(max(passing, key=lambda k: logf[k])), RULES[0]
    pool, rule = (free, RULES[1]) if free else (list(range(len(candidates))), RULES[2])
    return int(max(pool, key=lambda k: (stab[k], logf[k]))), rule


def _verdict(chosen: Candidate, rule: str, config: PlannerConfig) -> tuple[str, str]:
    """``Plan.status`` and ``Plan.reason`` of the chosen candidate picked by ``rule``."""
    if rule in (RULES[0], RULES[3]) and not chosen.rejected:
        return STATUSES[0], ""
    if chosen.rejected:
        return STATUSES[1], f"nothing collision-free and reachable: the best candidate {chosen.rejected}"
    return STATUSES[1], (
        f"nothing stable and collision-free: the most stable candidate's expected stability is "
        f"{chosen.stability:.2f} (< {config.stability_threshold:g})"
    )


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


def _scene_bounds(workspaces: list[Workspace | None], z_min: float) -> Bounds | None:
    """Per-scene solver bounds (S, 6) when any scene has a workspace; None: the table bound alone."""
    if all(w is None for w in workspaces):
        return None
    each = [Bounds.table(z_min) if w is None else w.bounds(z_min) for w in workspaces]
    fields = ("lower", "upper", "cone_axis", "cone_cos")
    return Bounds(*(np.stack([np.asarray(getattr(b, f)) for b in each]) for f in fields))


_SCENE_CACHE: dict[int, tuple[CategoryModel, list]] = {}


def _scenes(model: CategoryModel) -> list:
    """The compiled trial scenes of the model's training objects (built once per model object)."""
    from catgrasp_jax.sim.scene import build_scene

    hit = _SCENE_CACHE.get(id(model))
    if hit is None or hit[0] is not model:
        if len(_SCENE_CACHE) > 8:
            _SCENE_CACHE.clear()
        hit = _SCENE_CACHE[id(model)] = (model, [build_scene(o) for o in model.objects])
    return hit[1]
