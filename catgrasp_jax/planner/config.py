"""The planner's settings (``PlannerConfig``) and the per-model values they resolve to."""

from __future__ import annotations

from dataclasses import dataclass

from catgrasp_jax.category_model import CategoryModel
from catgrasp_jax.errors import CatgraspInputError
from catgrasp_jax.objective import ObjectiveConfig
from catgrasp_jax.optimize import SolverOptions
from catgrasp_jax.perception.registration import RegistrationParams
from catgrasp_jax.sim.trial import TrialConfig
from catgrasp_jax.workspace import Workspace

__all__ = [
    "DEFAULT_MEMBERSHIP_BAND",
    "DEFAULT_MIN_MEMBERSHIP",
    "PlannerConfig",
    "check_task",
    "membership_band",
    "membership_threshold",
    "objective_config",
    "success_scale",
]

#: The membership threshold of a model without a calibrated one.
DEFAULT_MIN_MEMBERSHIP = 0.8

#: The membership band of a model without a calibrated one (``PlannerConfig.membership_band``).
DEFAULT_MEMBERSHIP_BAND = 0.0

#: The objective weights a trained model carries (``CategoryModel.objective``).
TRAINED_WEIGHTS = ("lambda_psi", "lambda_eps", "fit_weight")


@dataclass(frozen=True)
class PlannerConfig:
    """Settings of ``plan`` (metres, radians).

    Attributes:
      density: ``"gaussian"`` (5a), ``"gaussian_r"`` (5b) or ``"laplace"`` (5c) (``objective.DENSITIES``).
      solver: ``"lbfgs"``, ``"optax_lbfgs"``, ``"adam"`` or ``"nelder_mead"`` (``optimize.SOLVERS``).
      objective: the objective's weights and scales; None: the model's trained λψ, λε and fit weight
        with ``ObjectiveConfig``'s defaults for the rest. Its density must be ``density``.
      options: solver options. z_min: lowest palm height [m].
      registration: registration settings (default: upright 4-DOF ICP).
      validate: run the validation trials (False: choose by the objective alone).
      validation_models: how many of the best-fitting models validate each candidate (0: all).
      stability_threshold: least expected stability of an acceptable candidate.
      validation_jitter: [m] beyond the paper, for robots whose hand-eye calibration or arm is off by
        millimetres: each validation trial also runs with the palm moved by this much along +x, -x,
        +y and -y of the base frame, and a model's share is the mean success over the five (0: off).
        Five times the validation trials.
      merge_position, merge_angle: start results closer than these [m, rad] are one candidate.
      max_penetrating_points, penetration_margin: the observed-cloud collision check.
      trial: the validation trial's schedule (default: the full ``TrialConfig()``; ``TrialConfig.quick()``
        is 3x faster and more optimistic). backend: ``"auto"``, ``"mjx"``, ``"mujoco"`` or ``"warp"`` (``sim.api``).
      trial_batch: the most validation trials in one compiled call of MJX or Warp (``sim.run_trials``'s
        ``max_batch``; more run in calls of exactly this many); None: the back end's own
        (``mjx_backend.MAX_BATCH``, ``warp_backend.MAX_BATCH``). A larger call takes more GPU memory
        and may fill the GPU better (``benchmarks/README.md``); C MuJoCo ignores it.
      workers: registration processes in ``plan_batch`` (0: one per CPU core, at most 16).
      registration_device: ``"numpy"`` (KD-trees on the CPU, over ``workers`` processes), ``"jax"``
        (``perception.registration_jax``: every cloud of the batch in one device program; upright
        mode only) or ``"auto"``: JAX when the default device is an accelerator and the registration is
        upright (one cloud as well: its first plan of a cloud-size bucket compiles), NumPy otherwise.
      chunk: ``plan_batch`` takes the clouds through the stages this many at a time, registering the
        next chunk on a background thread while the device solves and validates this one (None: all
        at once, no overlap). The plans do not depend on it.
      devices: local devices for the batched solve and MJX validation, the scene axis sharded over
        them (``sharding``; 0: all; 1: no sharding).
      seed: registration seed.
      workspace: the robot's limits (``workspace.Workspace``, in the table frame): its box bounds the
        solver's palm position and its approach cone penalises the search; a candidate outside is
        rejected. None: only the table bound.
      approach_distance: when > 0 [m], the open hand is also checked every ``candidates.APPROACH_STEP``
        along the straight approach from this far back along the palm's -z to the grasp, and a
        candidate whose path passes through more than ``max_penetrating_points`` observed points is
        rejected.
      lazy_validation: validate the candidates one at a time, best objective first (unrejected ones
        before rejected ones), and stop at the first unrejected one that passes the threshold: the
        same choice as validating all (it is the best objective among the stable ones), in fewer
        trials; the candidates after it keep NaN stability. One trial call per round. None (the
        default): lazy with C MuJoCo when the trials outnumber its threads, where a round costs about
        a trial per thread (a bottle, whose symmetric starts end at 3-8 distinct yaws, validated 9-24
        trials a scene instead of about 3; ``candidates.lazy_by_default``), all at once with fewer
        trials (one round) and with MJX or Warp, where one batched call beats sequential rounds.
      lazy_rounds: with lazy validation, after this many rounds the candidates left of the scenes
        still undecided run in one call (the same choice again: those scenes are validated as fully
        as without lazy validation); None: rounds until every scene is decided. On a batched back end
        one round then the rest bounds the calls at two and saves the trials of every scene whose
        best candidate holds.
      min_membership: the least membership score (``perception.membership``) of a cloud the plan is
        not refused for; None: the model's calibrated threshold (``info["min_membership"]``, written
        by ``benchmarks/bench_membership.py --write-models``), else ``DEFAULT_MIN_MEMBERSHIP``; 0: never
        refuse for membership.
      membership_band: below the threshold by less than this, a plan is not refused but returned
        with a ``warning`` and an expected success lowered for the weak fit (the confidence model's
        membership term, or halved without one); None: the model's ``info["membership_band"]``
        (``benchmarks/bench_novel.py --write-models``), else ``DEFAULT_MEMBERSHIP_BAND``.
    """

    density: str = "laplace"
    solver: str = "lbfgs"
    objective: ObjectiveConfig | None = None
    options: SolverOptions = SolverOptions()
    z_min: float = 0.03
    registration: RegistrationParams = RegistrationParams()
    validate: bool = True
    validation_models: int = 3
    stability_threshold: float = 0.5
    validation_jitter: float = 0.0
    merge_position: float = 0.004
    merge_angle: float = 0.05
    max_penetrating_points: int = 3
    penetration_margin: float = 0.003
    trial: TrialConfig | None = None  # None: TrialConfig(), the evaluation's own schedule
    backend: str = "auto"
    trial_batch: int | None = None
    workers: int = 0
    registration_device: str = "auto"
    chunk: int | None = None
    devices: int = 0
    seed: int = 0
    workspace: Workspace | None = None
    approach_distance: float = 0.0
    lazy_validation: bool | None = None
    lazy_rounds: int | None = None
    min_membership: float | None = None
    membership_band: float | None = None

    def __post_init__(self) -> None:
        if self.lazy_rounds is not None and (
            isinstance(self.lazy_rounds, bool) or not isinstance(self.lazy_rounds, int) or self.lazy_rounds < 1
        ):
            raise CatgraspInputError(f"lazy_rounds must be a whole number >= 1 or None, got {self.lazy_rounds!r}")
        if self.objective is not None:
            if not isinstance(self.objective, ObjectiveConfig):
                raise CatgraspInputError(f"objective must be an ObjectiveConfig, got {type(self.objective).__name__}")
            if self.objective.density != self.density:
                raise CatgraspInputError(
                    f"PlannerConfig.density is {self.density!r} but its objective's density is "
                    f"{self.objective.density!r}: give the same density to both"
                )
        for name, unit in (("chunk", "clouds"), ("trial_batch", "trials")):
            value = getattr(self, name)
            if value is not None and (isinstance(value, bool) or int(value) != value or value < 1):
                raise CatgraspInputError(f"{name} must be a positive whole number of {unit} or None, got {value!r}")
        if not 0.0 <= self.validation_jitter <= 0.05:
            raise CatgraspInputError(
                f"validation_jitter is a palm offset in metres (0-0.05), got {self.validation_jitter!r}"
            )
        if not (self.approach_distance >= 0 and self.approach_distance < float("inf")):
            raise CatgraspInputError(f"approach_distance must be >= 0 m, got {self.approach_distance}")
        if self.membership_band is not None and not 0.0 <= self.membership_band <= 1.0:
            raise CatgraspInputError(
                f"membership_band must be 0-1 (a membership score's share), got {self.membership_band}"
            )

    @property
    def trial_config(self) -> TrialConfig:
        """The validation trial's schedule (``trial``, or the full ``TrialConfig()``)."""
        return self.trial if self.trial is not None else TrialConfig()


def check_task(model: CategoryModel, task: str) -> None:
    """Raise ``CatgraspInputError`` unless ``task`` is one of ``model``'s tasks with a demonstration."""
    if task not in model.tasks:
        raise CatgraspInputError(f"task {task!r} is not one of the model's tasks {list(model.tasks)}")
    if not model.demos_for(task):
        raise CatgraspInputError(f"the {model.category} model has no demonstration of task {task!r}")


def objective_config(model: CategoryModel, config: PlannerConfig) -> ObjectiveConfig:
    """The Eq. 2 settings the planner maximises: ``config.objective``, else ``config.density`` with the
    model's trained weights (``TRAINED_WEIGHTS``)."""
    if config.objective is not None:
        return config.objective
    trained = {k: model.objective[k] for k in TRAINED_WEIGHTS if k in model.objective}
    return ObjectiveConfig(density=config.density, **trained)


def membership_threshold(model: CategoryModel, config: PlannerConfig) -> float:
    """The membership threshold ``config`` holds ``model``'s clouds to (``PlannerConfig.min_membership``)."""
    if config.min_membership is not None:
        return float(config.min_membership)
    return float(model.info.get("min_membership", DEFAULT_MIN_MEMBERSHIP))


def membership_band(model: CategoryModel, config: PlannerConfig) -> float:
    """How far below the membership threshold a plan is returned with a warning (``PlannerConfig``)."""
    if config.membership_band is not None:
        return float(config.membership_band)
    return float(model.info.get("membership_band", DEFAULT_MEMBERSHIP_BAND))


def success_scale(model: CategoryModel, task: str) -> float:
    """The model's calibration factor for ``task``: the success rate on novel objects' true shapes
    over the mean expected stability of their plans (``info["success_scale_<task>"]``, written by
    ``benchmarks/bench_calibration.py --write-models``); 1.0 when the model is not calibrated."""
    return float(model.info.get(f"success_scale_{task}", 1.0))
