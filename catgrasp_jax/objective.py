"""The paper's objective (Nikandrova & Kyrki 2015, Eq. 1-5), in log space.

The planner maximises the expected stability and task compatibility of a hand
pose ``X`` over the shape uncertainty of the new object (Eq. 1-2)::

    f(X) = Σ_ik  p(X; X_ik) · ψ(q_ik) · φ(ε_i, σ_i)                      (2)

with, for training model ``i`` and its demonstrated grasp ``k``:

* ``X_ik`` the grasp in the world frame (``T_i ∘ θ_ik``, registration of model
  ``i`` composed with the grasp in the model's frame), a 6-vector pose
  ``[x, y, z, αx, αy, αz]`` in metres and radians (:mod:`catgrasp_jax.geometry`);
* ``ψ(q) = 1 - exp(-λψ q)`` for ``q > 0`` and ``ψ = 0`` for an unstable grasp
  (``q <= 0``) -- the stability weight (3); ``q`` is the grasp's epsilon
  quality;
* ``φ(ε) = exp(-λε ε)`` (4a) or ``φ(ε, σ) = exp(-λε (ε + σ))`` (4b) -- the
  fit weight of model ``i`` from its registration score ``ε_i`` (sum, or as an
  option mean, of squared point distances, m²) and ``σ_i`` (standard deviation
  of those squared distances, m²), see :func:`fit_score`;
* ``p`` a density centred at ``X_ik`` (5a-c), over the difference
  ``X - X_ik`` with the angles wrapped to ``[-π, π)`` (§3.3):

  - ``"gaussian"`` (5a): ``N(d; 0, Σ_ik)``, ``Σ_ik = diag(σ_j²)`` from the
    covariance exploration (Eq. 6);
  - ``"gaussian_r"`` (5b): ``N(d; 0, Σ_ik + S)``, the regularised Gaussian;
  - ``"laplace"`` (5c): ``Π_j exp(-|d_j| / b_j) / (2 b_j)``, independent
    Laplace densities per DOF (the paper's ``|x - θ| / b`` read as the L1
    norm, which makes (5c) a proper 6-D density).

Departures from the paper, and why:

* **Log space.**  We return ``log f(X) = logsumexp_ik(log p + log ψ + log φ)``.
  The product of small weights and far-away densities underflows in float32
  (``exp(-λε ε)`` alone is ``1e-40`` for plausible ``ε``), and the log keeps a
  useful gradient (that of the nearest component) far from every component.
  The maximiser is the same.
* **Per-group regulariser and scale.**  Positions (m) and angles (rad) have
  different units, so ``S = diag(s_pos, s_pos, s_pos, s_rot, s_rot, s_rot)``
  and ``b = (b_pos ×3, b_rot ×3)``.  The paper's scalars are the special case
  of equal groups in its units.  Our reading of its units is millimetres and
  degrees (its simulation used ``s = b = 50``, its robot ``s = b = 700``); the
  defaults below are the simulation values converted: ``s_pos = 50 mm² =
  5e-5 m²``, ``s_rot = 50 deg² = 0.01523 rad²``, ``b_pos = 50 mm = 0.05 m``,
  ``b_rot = 50° = 0.8727 rad``.
* **Optional Laplace smoothing.**  ``|d|`` has a kink at every component
  mean, where a gradient solver in float32 cannot meet a tight gradient
  tolerance.  ``laplace_smoothing = δ > 0`` replaces ``|d_j|`` by the
  pseudo-Huber ``sqrt(d_j² + (δ b_j)²) - δ b_j`` (equal to ``|d_j|`` up to
  ``δ b_j`` and smooth).  It is off (``0``) by default: the objective the
  library reports is the exact (5c); the gradient solvers search with their
  own ``SolverOptions.laplace_smoothing`` and report this one.

Inputs are a :class:`Scene` pytree, padded with a mask so that scenes with
different numbers of models and grasps batch together, and an
:class:`ObjectiveConfig` whose string fields are static (they select code)
and whose numbers are leaves (they can be traced, e.g. swept with ``vmap``).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array
from jax.typing import ArrayLike

from .errors import CatgraspInputError
from .geometry import pose_difference
from .names import DENSITIES

__all__ = [
    "DENSITIES",
    "FIT_WEIGHTS",
    "ObjectiveConfig",
    "Scene",
    "make_scene",
    "validate_scene",
    "resolve_task",
    "pad_scene",
    "stack_scenes",
    "fit_score",
    "log_psi",
    "log_phi",
    "log_density",
    "log_component_weights",
    "Mixture",
    "task_mixture",
    "max_task_components",
    "mixture_log_value",
    "masked_logsumexp",
    "log_objective",
    "objective",
]


FIT_WEIGHTS = ("eps", "eps_sigma")
"""Fit-weight forms: Eq. (4a) ``exp(-λε ε)`` and Eq. (4b) ``exp(-λε (ε + σ))``."""

_LOG_2PI = math.log(2.0 * math.pi)


# --------------------------------------------------------------------------- config


@dataclasses.dataclass(frozen=True)
class ObjectiveConfig:
    """Parameters of Eq. (2)-(5).  Units: metres, radians.

    Attributes:
      density: ``"gaussian"`` (5a), ``"gaussian_r"`` (5b) or ``"laplace"`` (5c).
      fit_weight: ``"eps"`` (4a) or ``"eps_sigma"`` (4b, the paper's choice on
        the robot, §6.2).
      lambda_psi: ``λψ`` of Eq. (3), 1/(unit of q).  With epsilon qualities of
        0.01-0.15, ``λψ = 20`` maps them to ψ = 0.18-0.95.
      lambda_eps: ``λε`` of Eq. (4), 1/m².  ``ε`` is a sum over ~10³ points of
        squared distances; a 3 mm RMS fit over 1000 points (ε = 0.009 m²)
        then weighs ``exp(-0.9) = 0.41`` and a 6 mm fit ``0.03``.
      s_pos, s_rot: the regulariser ``s`` of (5b) for positions (m²) and
        angles (rad²).
      b_pos, b_rot: the Laplace scale ``b`` of (5c) for positions (m) and
        angles (rad).
      laplace_smoothing: ``δ``, relative to ``b``; 0 is the exact (5c).
    """

    density: str = "laplace"
    fit_weight: str = "eps_sigma"
    lambda_psi: float = 20.0
    lambda_eps: float = 100.0
    s_pos: float = 5e-5
    s_rot: float = float(np.deg2rad(1.0) ** 2 * 50.0)
    b_pos: float = 0.05
    b_rot: float = float(np.deg2rad(50.0))
    laplace_smoothing: float = 0.0

    def __post_init__(self) -> None:
        if self.density not in DENSITIES:
            raise CatgraspInputError(f"unknown density {self.density!r}: choose one of {', '.join(DENSITIES)}")
        if self.fit_weight not in FIT_WEIGHTS:
            raise CatgraspInputError(
                f"unknown fit weight {self.fit_weight!r}: choose 'eps' (Eq. 4a) or 'eps_sigma' (Eq. 4b)"
            )
        for name in ("lambda_psi", "lambda_eps", "s_pos", "s_rot", "b_pos", "b_rot"):
            value = getattr(self, name)
            if isinstance(value, (int, float)) and not (math.isfinite(value) and value > 0):
                raise CatgraspInputError(f"ObjectiveConfig.{name} must be finite and > 0, got {value}")
        smoothing = self.laplace_smoothing
        if isinstance(smoothing, (int, float)) and not (math.isfinite(smoothing) and smoothing >= 0):
            raise CatgraspInputError(f"ObjectiveConfig.laplace_smoothing must be >= 0, got {smoothing}")

    def replace(self, **changes: Any) -> ObjectiveConfig:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    @property
    def regulariser(self) -> Array:
        """``(6,)`` diagonal of ``S`` in (5b): ``s_pos`` ×3 (m²), ``s_rot`` ×3 (rad²)."""
        return _per_group(self.s_pos, self.s_rot)

    @property
    def laplace_scale(self) -> Array:
        """``(6,)`` Laplace scales ``b``: ``b_pos`` ×3 (m), ``b_rot`` ×3 (rad)."""
        return _per_group(self.b_pos, self.b_rot)


jax.tree_util.register_dataclass(
    ObjectiveConfig,
    data_fields=["lambda_psi", "lambda_eps", "s_pos", "s_rot", "b_pos", "b_rot", "laplace_smoothing"],
    meta_fields=["density", "fit_weight"],
)


def _per_group(position: ArrayLike, rotation: ArrayLike) -> Array:
    position = jnp.asarray(position, dtype=jnp.result_type(float))
    rotation = jnp.asarray(rotation, dtype=jnp.result_type(float))
    return jnp.concatenate([jnp.broadcast_to(position, (3,)), jnp.broadcast_to(rotation, (3,))])


# --------------------------------------------------------------------------- scene


@dataclasses.dataclass(frozen=True)
class Scene:
    """The mixture's inputs for one scene (or a batch, with leading axes).

    ``M`` training models (padded), ``K`` grasps per model (padded).  All
    poses are in the world frame (table frame, z up, metres and radians).

    Attributes:
      means: ``(..., M, K, 6)`` component poses ``X_ik = T_i ∘ θ_ik``.
      variances: ``(..., M, K, 6)`` diagonals of ``Σ_ik`` (m², rad²), > 0.
      quality: ``(..., M, K)`` grasp qualities ``q_ik`` (epsilon; <= 0 means
        unstable, ψ = 0).
      task: ``(..., M, K)`` int task labels, indices into ``tasks``.
      mask: ``(..., M, K)`` bool, True for real (not padding) components.
      fit_error: ``(..., M)`` registration scores ``ε_i`` (m²).
      fit_std: ``(..., M)`` ``σ_i``, std of the squared distances (m²).
      tasks: task names (static); ``task`` labels index into it.
    """

    means: Array
    variances: Array
    quality: Array
    task: Array
    mask: Array
    fit_error: Array
    fit_std: Array
    tasks: tuple[str, ...] = ()

    @property
    def batch_shape(self) -> tuple[int, ...]:
        """Leading batch axes (``()`` for a single scene)."""
        return tuple(self.means.shape[:-3])

    @property
    def num_models(self) -> int:
        return int(self.means.shape[-3])

    @property
    def num_grasps(self) -> int:
        return int(self.means.shape[-2])


jax.tree_util.register_dataclass(
    Scene,
    data_fields=["means", "variances", "quality", "task", "mask", "fit_error", "fit_std"],
    meta_fields=["tasks"],
)


def make_scene(
    means: ArrayLike,
    variances: ArrayLike,
    quality: ArrayLike,
    fit_error: ArrayLike,
    fit_std: ArrayLike | None = None,
    task: ArrayLike | None = None,
    mask: ArrayLike | None = None,
    tasks: Sequence[str] = ("grasp",),
) -> Scene:
    """Build and validate a :class:`Scene` from array-likes.

    Args:
      means: ``(..., M, K, 6)`` component poses (m, rad).
      variances: ``(..., M, K, 6)`` diagonal covariances (m², rad²).
      quality: ``(..., M, K)`` epsilon qualities.
      fit_error: ``(..., M)`` ``ε_i`` (m²).
      fit_std: ``(..., M)`` ``σ_i`` (m²); zeros if omitted.
      task: ``(..., M, K)`` int labels into ``tasks``; all 0 if omitted.
      mask: ``(..., M, K)`` bool; all True if omitted.
      tasks: task names.

    Raises:
      CatgraspInputError: on mismatched shapes, non-finite values,
        non-positive variances or negative fit scores (see :func:`validate_scene`).
    """
    float_dtype = jnp.result_type(float)
    means = np.asarray(means, dtype=np.float64)
    fit_error = np.asarray(fit_error, dtype=np.float64)
    shape_mk = means.shape[:-1]
    scene = Scene(
        means=jnp.asarray(means, float_dtype),
        variances=jnp.asarray(variances, float_dtype),
        quality=jnp.asarray(quality, float_dtype),
        task=jnp.asarray(np.zeros(shape_mk, np.int32) if task is None else task, jnp.int32),
        mask=jnp.asarray(np.ones(shape_mk, bool) if mask is None else mask, bool),
        fit_error=jnp.asarray(fit_error, float_dtype),
        fit_std=jnp.asarray(np.zeros_like(fit_error) if fit_std is None else fit_std, float_dtype),
        tasks=tuple(tasks),
    )
    validate_scene(scene)
    return scene


def validate_scene(scene: Scene) -> None:
    """Check a concrete scene; raise :class:`CatgraspInputError` saying what is wrong.

    Checks: ``means``/``variances`` end in ``(M, K, 6)`` with equal shapes;
    ``quality``, ``task`` and ``mask`` are ``(..., M, K)``; ``fit_error`` and
    ``fit_std`` are ``(..., M)``; no NaN or inf in any input; variances > 0
    and fit scores >= 0 on real components; task labels index ``tasks``.
    Padding (``mask == False``) may hold anything finite.
    """
    means = np.asarray(scene.means)
    if means.ndim < 3 or means.shape[-1] != 6:
        raise CatgraspInputError(
            f"scene.means must have shape (..., M, K, 6) (poses x, y, z, ax, ay, az), got {means.shape}"
        )
    shape_mk = means.shape[:-1]
    shape_m = means.shape[:-2]
    expected = {
        "variances": means.shape,
        "quality": shape_mk,
        "task": shape_mk,
        "mask": shape_mk,
        "fit_error": shape_m,
        "fit_std": shape_m,
    }
    for name, shape in expected.items():
        got = np.shape(getattr(scene, name))
        if got != shape:
            raise CatgraspInputError(f"scene.{name} has shape {got} but scene.means {means.shape} needs {shape}")
    for name in ("means", "variances", "quality", "fit_error", "fit_std"):
        values = np.asarray(getattr(scene, name))
        if not np.all(np.isfinite(values)):
            bad = int(np.size(values) - np.count_nonzero(np.isfinite(values)))
            raise CatgraspInputError(f"scene.{name} has {bad} NaN or infinite value(s): fix the input")
    mask = np.asarray(scene.mask, bool)
    variances = np.asarray(scene.variances)
    if np.any(variances[mask] <= 0):
        raise CatgraspInputError(
            f"scene.variances must be > 0 (diagonal of Σ_ik, m² and rad²); smallest given is {variances[mask].min():g}"
        )
    model_mask = mask.any(axis=-1)
    for name in ("fit_error", "fit_std"):
        values = np.asarray(getattr(scene, name))
        if np.any(values[model_mask] < 0):
            raise CatgraspInputError(f"scene.{name} must be >= 0 (m²), got {values[model_mask].min():g}")
    labels = np.asarray(scene.task)
    if scene.tasks and np.any((labels[mask] < 0) | (labels[mask] >= len(scene.tasks))):
        raise CatgraspInputError(
            f"scene.task labels must index scene.tasks {scene.tasks}, got values {np.unique(labels[mask])}"
        )


def resolve_task(scene: Scene, task: str | int) -> int:
    """The integer label of ``task`` (a name in ``scene.tasks`` or a label).

    Raises:
      CatgraspInputError: if the task is unknown or no real component of the
        scene (of any scene in a batch) has it.
    """
    if isinstance(task, str):
        if task not in scene.tasks:
            raise CatgraspInputError(
                f"unknown task {task!r}: this scene's tasks are {', '.join(scene.tasks) or '(none named)'}"
            )
        label = scene.tasks.index(task)
    else:
        label = int(task)
    labels = np.asarray(scene.task)
    has_task = (np.asarray(scene.mask, bool) & (labels == label)).reshape((-1,) + labels.shape[-2:]).any(axis=(-1, -2))
    if not np.any(has_task):
        raise CatgraspInputError(f"no component of the scene has task {task!r}: nothing to optimise")
    if not np.all(has_task):
        missing = np.flatnonzero(~has_task)
        raise CatgraspInputError(f"task {task!r} has no component in scene(s) {missing[:10].tolist()} of the batch")
    return label


def pad_scene(scene: Scene, num_models: int, num_grasps: int) -> Scene:
    """Pad a single scene to ``(num_models, num_grasps)`` with masked components.

    Padding uses finite, harmless values (zero poses, unit variances) so that
    no NaN can reach a gradient through a masked component.
    """
    if scene.batch_shape:
        raise CatgraspInputError("pad_scene takes one scene; pad scenes before stacking them")
    m, k = scene.num_models, scene.num_grasps
    if num_models < m or num_grasps < k:
        raise CatgraspInputError(f"cannot pad a ({m}, {k}) scene down to ({num_models}, {num_grasps})")
    pad_mk = ((0, num_models - m), (0, num_grasps - k))

    def pad(x: Array, value: float | bool | int, extra: tuple = ()) -> Array:
        return jnp.pad(x, pad_mk + extra, constant_values=value)

    return Scene(
        means=pad(scene.means, 0.0, ((0, 0),)),
        variances=pad(scene.variances, 1.0, ((0, 0),)),
        quality=pad(scene.quality, 0.0),
        task=pad(scene.task, 0),
        mask=pad(scene.mask, False),
        fit_error=jnp.pad(scene.fit_error, (0, num_models - m)),
        fit_std=jnp.pad(scene.fit_std, (0, num_models - m)),
        tasks=scene.tasks,
    )


def stack_scenes(scenes: Sequence[Scene]) -> Scene:
    """Pad scenes to a common ``(M, K)`` and stack them on a new leading axis."""
    if not scenes:
        raise CatgraspInputError("stack_scenes needs at least one scene")
    if len({s.tasks for s in scenes}) > 1:
        raise CatgraspInputError("scenes to stack must share the same task names")
    m = max(s.num_models for s in scenes)
    k = max(s.num_grasps for s in scenes)
    padded = [pad_scene(s, m, k) for s in scenes]
    return jax.tree.map(lambda *xs: jnp.stack(xs), *padded)


# --------------------------------------------------------------------------- weights


def fit_score(squared_distances: ArrayLike, valid: ArrayLike | None = None, mode: str = "sum") -> tuple[Array, Array]:
    """Registration fitting score ``ε`` and spread ``σ`` (paper §3.2, Eq. 4).

    Args:
      squared_distances: ``(..., N)`` squared distances (m²) between the
        target's points and the registered model's closest points.
      valid: ``(..., N)`` bool, the correspondences that count (e.g. ICP
        inliers); all if omitted.
      mode: ``"sum"`` (the paper's ε: sum of squared distances) or
        ``"mean"`` (their mean, which does not grow with the cloud's size).

    Returns:
      ``(ε, σ)``, each ``(...)``: ε in m² and σ = standard deviation of the
      valid squared distances, m².
    """
    d2 = jnp.asarray(squared_distances)
    valid = jnp.ones(d2.shape, bool) if valid is None else jnp.asarray(valid, bool)
    if mode not in ("sum", "mean"):
        raise CatgraspInputError(f"unknown fit-score mode {mode!r}: choose 'sum' or 'mean'")
    count = jnp.maximum(valid.sum(axis=-1), 1)
    total = jnp.where(valid, d2, 0.0).sum(axis=-1)
    mean = total / count
    std = jnp.sqrt(jnp.where(valid, (d2 - mean[..., None]) ** 2, 0.0).sum(axis=-1) / count)
    return (total if mode == "sum" else mean), std


def log_psi(quality: ArrayLike, lambda_psi: ArrayLike) -> Array:
    """``log ψ(q)``, Eq. (3): ``log(1 - exp(-λψ q))`` for ``q > 0``, ``-inf`` otherwise."""
    q = jnp.asarray(quality)
    safe_q = jnp.where(q > 0, q, 1.0)
    value = jnp.log(-jnp.expm1(-lambda_psi * safe_q))
    return jnp.where(q > 0, value, -jnp.inf)


def log_phi(fit_error: ArrayLike, fit_std: ArrayLike, lambda_eps: ArrayLike, form: str = "eps_sigma") -> Array:
    """``log φ``: Eq. (4a) ``-λε ε`` or Eq. (4b) ``-λε (ε + σ)``."""
    if form not in FIT_WEIGHTS:
        raise CatgraspInputError(f"unknown fit weight {form!r}: choose 'eps' (4a) or 'eps_sigma' (4b)")
    score = jnp.asarray(fit_error)
    if form == "eps_sigma":
        score = score + jnp.asarray(fit_std)
    return -lambda_eps * score


def _precision_and_log_norm(variances: ArrayLike, config: ObjectiveConfig) -> tuple[Array, Array]:
    """Per-DOF precision and the log normaliser of (5a)-(5c).

    Gaussian (5a/5b): precision ``1 / (Σ_jj (+ s_j))`` and
    ``-½ Σ_j log(2π Σ_jj)``.  Laplace (5c): precision ``1 / b_j`` and
    ``-Σ_j log(2 b_j)``.  Shapes ``(..., 6)`` and ``(...)``.
    """
    variances = jnp.asarray(variances)
    if config.density == "laplace":
        scale = jnp.broadcast_to(config.laplace_scale, variances.shape)
        return 1.0 / scale, -jnp.sum(jnp.log(2.0 * scale), axis=-1)
    if config.density == "gaussian_r":
        variances = variances + config.regulariser
    return 1.0 / variances, -0.5 * jnp.sum(jnp.log(variances) + _LOG_2PI, axis=-1)


def _penalty(delta: Array, precision: Array, config: ObjectiveConfig) -> Array:
    """``-log`` of the unnormalised density: ``Σ_j |d_j| / b_j`` or ``½ Σ_j d_j² / Σ_jj``."""
    if config.density == "laplace":
        smoothing = config.laplace_smoothing  # δ relative to b: δ b_j = δ / precision_j
        distance = jnp.sqrt(delta**2 + (smoothing / precision) ** 2) - smoothing / precision
        return jnp.sum(distance * precision, axis=-1)
    return 0.5 * jnp.sum(delta**2 * precision, axis=-1)


def log_density(delta: ArrayLike, variances: ArrayLike, config: ObjectiveConfig) -> Array:
    """Log of the density (5a), (5b) or (5c) at ``delta = X - X_ik`` (angles wrapped).

    Args:
      delta: ``(..., 6)`` pose differences (m, rad).
      variances: ``(..., 6)`` diagonal of ``Σ_ik`` (unused by the Laplace density).
      config: selects the density and holds ``s`` and ``b``.

    Returns:
      ``(...)`` log densities (normalised: the ``(2π)^n |Σ|`` and ``2b``
      factors are kept, so tight components peak higher, as in the paper).
    """
    precision, log_norm = _precision_and_log_norm(variances, config)
    return log_norm - _penalty(jnp.asarray(delta), precision, config)


def log_component_weights(scene: Scene, config: ObjectiveConfig, task: int | Array) -> Array:
    """``(..., M, K)`` log weights ``log ψ(q_ik) + log φ(ε_i, σ_i)``.

    ``-inf`` for padding, for components of other tasks, and for unstable
    grasps (``q <= 0``).  ``task`` is an integer label (see :func:`resolve_task`).
    """
    active = scene.mask & (scene.task == task)
    log_w = (
        log_psi(scene.quality, config.lambda_psi)
        + log_phi(scene.fit_error, scene.fit_std, config.lambda_eps, config.fit_weight)[..., None]
    )
    return jnp.where(active, log_w, -jnp.inf)


class Mixture(NamedTuple):
    """One scene's mixture for one task, flattened, with constants folded in.

    ``log f(X) = logsumexp_c(log_coeff_c - penalty(X - means_c; precision_c))``.
    ``C`` components (``M · K``, or fewer after :func:`task_mixture` compacts
    them); ``log_coeff = -inf`` switches a component off.
    """

    means: Array
    """``(C, 6)`` component poses (m, rad)."""
    precision: Array
    """``(C, 6)`` ``1 / Σ_jj`` (Gaussians) or ``1 / b_j`` (Laplace)."""
    log_coeff: Array
    """``(C,)`` ``log ψ + log φ + log normaliser``; ``-inf`` when off."""
    log_norm: Array
    """``(C,)`` the density's log normaliser alone (for unweighted fallbacks)."""
    model: Array
    """``(C,)`` int index of the training model each component belongs to."""
    active: Array
    """``(C,)`` bool: a real component of the task (even if its weight is 0)."""


def task_mixture(scene: Scene, config: ObjectiveConfig, task: int | Array, size: int | None = None) -> Mixture:
    """Flatten one scene's ``(M, K)`` components of ``task`` into a :class:`Mixture`.

    Args:
      scene: an unbatched scene.
      config: density and weights.
      task: integer task label.
      size: if given (static), keep only the first ``size`` active
        components (in model order); pick ``size >=`` the number of active
        components (see :func:`max_task_components`) so that none is lost.
        Compaction is what makes batched solves fast: a mug scene has 63
        component slots but ~14 of one task.
    """
    m, k = scene.means.shape[-3:-1]
    active = (scene.mask & (scene.task == task)).reshape(m * k)
    log_w = log_component_weights(scene, config, task).reshape(m * k)
    means = scene.means.reshape(m * k, 6)
    variances = jnp.where(active[:, None], scene.variances.reshape(m * k, 6), 1.0)
    model = jnp.repeat(jnp.arange(m), k)
    if size is not None:
        order = jnp.argsort(~active, stable=True)[:size]
        active, log_w, means, variances, model = (a[order] for a in (active, log_w, means, variances, model))
    precision, log_norm = _precision_and_log_norm(variances, config)
    means = jnp.where(active[:, None], means, 0.0)
    return Mixture(means, precision, log_w + log_norm, log_norm, model, active)


def max_task_components(scene: Scene, task: int) -> int:
    """Largest number of components of ``task`` in any scene of a (batched) scene."""
    active = np.asarray(scene.mask) & (np.asarray(scene.task) == task)
    return int(active.reshape((-1,) + active.shape[-2:]).sum(axis=(-1, -2)).max())


def mixture_log_value(pose: ArrayLike, mixture: Mixture, config: ObjectiveConfig) -> Array:
    """``log f(X)`` for one pose ``(6,)`` and a :class:`Mixture`: a masked logsumexp.

    Returns ``-inf`` only if every coefficient is ``-inf``.  Switched-off
    components contribute neither value nor gradient.
    """
    terms = mixture.log_coeff - _penalty(pose_difference(pose, mixture.means), mixture.precision, config)
    return masked_logsumexp(terms, jnp.isfinite(mixture.log_coeff))


def masked_logsumexp(terms: ArrayLike, on: ArrayLike) -> Array:
    """``log Σ_c exp(terms_c)`` over the last axis, counting only where ``on``.

    ``-inf`` where nothing is on; entries that are off contribute neither
    value nor gradient, whatever they hold (NaN and inf included).
    """
    terms = jnp.where(on, terms, -jnp.inf)
    top = jnp.max(terms, axis=-1, keepdims=True)
    safe_top = jnp.where(jnp.isfinite(top), jax.lax.stop_gradient(top), 0.0)
    total = jnp.sum(jnp.where(on, jnp.exp(terms - safe_top), 0.0), axis=-1)
    safe_top = safe_top[..., 0]
    return jnp.where(total > 0, safe_top + jnp.log(jnp.where(total > 0, total, 1.0)), -jnp.inf)


def log_objective(pose: ArrayLike, scene: Scene, config: ObjectiveConfig, task: int | Array) -> Array:
    """``log f(X)`` of Eq. (2) for one pose ``(6,)`` and one scene (jit-able).

    ``task`` is an integer label; use :func:`resolve_task` for a name.  Batch
    over poses or scenes with ``jax.vmap``.
    """
    return mixture_log_value(pose, task_mixture(scene, config, task), config)


def objective(pose: ArrayLike, scene: Scene, config: ObjectiveConfig, task: int | Array) -> Array:
    """``f(X)`` of Eq. (2) computed directly as the paper writes it (no log).

    For comparison and tests: it underflows to 0 in float32 wherever the
    weights or densities are small, which is why the planner uses
    :func:`log_objective`.
    """
    active = scene.mask & (scene.task == task)
    q = scene.quality
    psi = jnp.where(q > 0, 1.0 - jnp.exp(-config.lambda_psi * q), 0.0)
    score = scene.fit_error + (scene.fit_std if config.fit_weight == "eps_sigma" else 0.0)
    phi = jnp.exp(-config.lambda_eps * score)[..., None]
    density = jnp.exp(log_density(pose_difference(pose, scene.means), scene.variances, config))
    return jnp.sum(jnp.where(active, density * psi * phi, 0.0))
