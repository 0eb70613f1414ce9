"""Multistart solvers: analytic optima, bounds, agreement with Nelder-Mead, no NaN."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from catgrasp_jax.errors import CatgraspInputError
from catgrasp_jax.geometry import wrap_angle
from catgrasp_jax.objective import ObjectiveConfig, log_objective, make_scene
from catgrasp_jax.optimize import (
    Bounds,
    SolverOptions,
    from_unconstrained,
    solve,
    to_unconstrained,
)
from catgrasp_jax.testing.synthetic import synthetic_scenes

JAX_SOLVERS = ["lbfgs", "optax_lbfgs", "adam"]
ALL_SOLVERS = JAX_SOLVERS + ["nelder_mead"]


def scene_of(means, var=None, quality=None, fit=None):
    means = np.asarray(means, float)
    m, k = means.shape[:2]
    var = np.broadcast_to([1e-4] * 3 + [0.01] * 3, means.shape) if var is None else var
    quality = np.full((m, k), 0.1) if quality is None else quality
    return make_scene(means, var, quality, np.zeros(m) if fit is None else fit)


@pytest.mark.parametrize("solver", ALL_SOLVERS)
def test_single_gaussian_optimum_is_its_mean(solver):
    mean = np.array([0.5, -0.1, 0.2, 0.3, -0.2, 1.0])
    scene = scene_of(mean[None, None])
    result = solve(scene, ObjectiveConfig(density="gaussian"), 0, solver=solver)
    np.testing.assert_allclose(np.asarray(result.pose)[:3], mean[:3], atol=2e-4)
    np.testing.assert_allclose(np.asarray(wrap_angle(result.pose[3:] - mean[3:])), 0.0, atol=2e-3)


def test_gaussian_from_an_offset_start_reaches_the_mean():
    # two components of one model: the start is the heavier, the optimum the mixture's peak
    means = np.array([[[0.5, 0, 0.2, 0, 0, 0], [0.52, 0.01, 0.21, 0.1, 0, 0]]])
    var = np.broadcast_to([4e-4] * 3 + [0.04] * 3, means.shape)
    scene = scene_of(means, var, quality=np.array([[0.2, 0.1]]))
    cfg = ObjectiveConfig(density="gaussian")
    result = solve(scene, cfg, 0)
    grad = jax.grad(log_objective)(result.pose, scene, cfg, 0)
    assert float(jnp.linalg.norm(grad * jnp.sqrt(var[0, 0]))) < 1e-3  # stationary
    assert float(result.log_objective) > float(log_objective(jnp.asarray(means[0, 0]), scene, cfg, 0))


@pytest.mark.parametrize("solver", ALL_SOLVERS)
def test_two_laplace_components_pick_the_heavier(solver):
    a = np.array([0.4, 0.0, 0.1, 0.0, 0.0, 0.0])
    b = np.array([0.6, 0.2, 0.3, 1.0, 0.5, -1.0])
    scene = scene_of(np.stack([a, b])[:, None], quality=np.array([[0.02], [0.2]]))
    result = solve(scene, ObjectiveConfig(density="laplace", b_pos=0.02, b_rot=0.1), 0, solver=solver)
    np.testing.assert_allclose(np.asarray(result.pose)[:3], b[:3], atol=1e-3)
    np.testing.assert_allclose(np.asarray(wrap_angle(result.pose[3:] - b[3:])), 0.0, atol=5e-3)
    assert int(result.best_start) == 1


def test_gaussian_r_with_large_s_tends_to_the_weighted_mean():
    rng = np.random.default_rng(0)
    means = np.concatenate([rng.normal([0.5, 0, 0.2], 0.02, (5, 3)), rng.normal(0, 0.1, (5, 3))], axis=1)[:, None]
    quality = rng.uniform(0.02, 0.2, (5, 1))
    fit = rng.uniform(0, 0.01, 5)
    scene = scene_of(means, quality=quality, fit=fit)
    cfg = ObjectiveConfig(density="gaussian_r", s_pos=10.0, s_rot=100.0, fit_weight="eps")
    result = solve(scene, cfg, 0)
    w = (1 - np.exp(-cfg.lambda_psi * quality[:, 0])) * np.exp(-cfg.lambda_eps * fit)
    weighted_mean = (w[:, None] * means[:, 0]).sum(0) / w.sum()
    np.testing.assert_allclose(np.asarray(result.pose), weighted_mean, atol=1e-4)
    # a small s keeps the optimum at a component instead
    tight = solve(scene, cfg.replace(s_pos=1e-6, s_rot=1e-6), 0)
    assert np.min(np.linalg.norm(means[:, 0, :3] - np.asarray(tight.pose)[:3], axis=1)) < 2e-3


@pytest.mark.parametrize("solver", ALL_SOLVERS)
def test_angles_converge_across_the_seam(solver):
    # a top grasp: αx = π ± small, components on both sides of the seam
    means = np.array([[[0.5, 0, 0.3, np.pi - 0.04, 0, 0.2]], [[0.5, 0, 0.3, -np.pi + 0.02, 0, 0.2]]])
    scene = scene_of(means, quality=np.array([[0.1], [0.1]]))
    result = solve(scene, ObjectiveConfig(density="gaussian"), 0, solver=solver)
    ax = float(result.pose[3])
    assert -np.pi <= ax < np.pi
    # the optimum is the circular mean, π - 0.01, not the arithmetic mean ~0
    assert float(wrap_angle(ax - (np.pi - 0.01))) == pytest.approx(0.0, abs=2e-3)


@pytest.mark.parametrize("solver", ALL_SOLVERS)
def test_table_bound_is_never_violated_and_binds_when_active(solver):
    z_min = 0.05
    means = np.array([[[0.5, 0.0, 0.02, 0.0, 0.0, 0.0]], [[0.52, 0.0, 0.03, 0.0, 0.0, 0.0]]])  # below the bound
    scene = scene_of(means)
    result = solve(scene, ObjectiveConfig(density="gaussian"), 0, solver=solver, bounds=Bounds.table(z_min))
    z = np.asarray(result.start_pose)[..., 2]
    assert np.all(z >= z_min)
    assert float(result.pose[2]) == pytest.approx(z_min, abs=1e-3)


def test_bound_transform_round_trips_and_respects_bounds():
    bounds = Bounds.box(lower=(0.0, -np.inf, 0.05), upper=(1.0, 0.3, np.inf))
    scale = jnp.array([0.01, 0.01, 0.01, 0.1, 0.1, 0.1])
    x = jnp.array([[0.4, 0.1, 0.2, 0.5, -0.5, 3.0], [0.9, -2.0, 0.051, 0.0, 0.0, 0.0]])
    np.testing.assert_allclose(
        np.asarray(from_unconstrained(to_unconstrained(x, bounds, scale), bounds, scale)), np.asarray(x), atol=2e-5
    )
    v = jnp.linspace(-1e3, 1e3, 101)[:, None] * jnp.ones(6)
    y = np.asarray(from_unconstrained(v, bounds, scale))
    assert np.all(y[:, 0] >= 0.0) and np.all(y[:, 0] <= 1.0)
    assert np.all(y[:, 1] <= 0.3) and np.all(y[:, 2] >= 0.05)
    assert np.all(np.isfinite(np.asarray(jax.jacobian(lambda u: from_unconstrained(u, bounds, scale))(v[0]))))


@pytest.mark.slow
def test_lbfgs_and_nelder_mead_agree_on_well_posed_scenes():
    scenes = synthetic_scenes(4, seed=11)
    cfg = ObjectiveConfig(density="gaussian_r")
    grad = solve(scenes, cfg, "side", solver="lbfgs")
    simplex = solve(scenes, cfg, "side", solver="nelder_mead")
    # the same optimum: values within 1e-3 in log space, poses within a few mm
    np.testing.assert_allclose(np.asarray(grad.log_objective), np.asarray(simplex.log_objective), atol=1e-3)
    np.testing.assert_allclose(np.asarray(grad.pose)[:, :3], np.asarray(simplex.pose)[:, :3], atol=5e-3)


@pytest.mark.slow
def test_batched_solve_equals_one_scene_at_a_time():
    scenes = synthetic_scenes(3, seed=4)
    cfg = ObjectiveConfig()
    batched = solve(scenes, cfg, "top")
    for b in range(3):
        single = solve(jax.tree.map(lambda a, b=b: a[b], scenes), cfg, "top")
        np.testing.assert_allclose(np.asarray(single.pose), np.asarray(batched.pose[b]), atol=1e-5)
        assert float(single.log_objective) == pytest.approx(float(batched.log_objective[b]), abs=1e-5)
    assert batched.start_pose.shape == (3, 7, 6) and batched.pose.shape == (3, 6)


@pytest.mark.slow
def test_every_start_is_returned_and_the_best_wins():
    scenes = synthetic_scenes(2, seed=8)
    result = solve(scenes, ObjectiveConfig(), "handle")
    values = np.where(np.asarray(result.start_valid), np.asarray(result.start_log_objective), -np.inf)
    np.testing.assert_array_equal(np.asarray(result.best_start), values.argmax(axis=1))
    np.testing.assert_allclose(np.asarray(result.log_objective), values.max(axis=1))
    assert np.all(np.asarray(result.num_evals)[np.asarray(result.start_valid)] > 0)


@pytest.mark.parametrize("solver", ALL_SOLVERS)
def test_degenerate_scene_returns_a_pose_and_a_flag(solver):
    means = np.array([[[0.5, 0, 0.2, 0, 0, 0]], [[0.55, 0, 0.2, 0, 0, 0]]])
    scene = scene_of(means, quality=np.zeros((2, 1)))  # every grasp unstable: ψ = 0
    result = solve(scene, ObjectiveConfig(), 0, solver=solver)
    assert bool(result.degenerate)
    assert np.all(np.isfinite(np.asarray(result.pose)))
    assert float(result.log_objective) == -np.inf
    assert np.min(np.abs(np.asarray(result.pose)[0] - means[:, 0, 0])) < 1e-3


def test_history_records_improving_paths():
    scenes = synthetic_scenes(1, seed=3)
    for solver in ("lbfgs", "nelder_mead"):
        r = solve(
            scenes, ObjectiveConfig(density="gaussian_r"), "top", solver=solver, options=SolverOptions(history=True)
        )
        values = np.asarray(r.path_log_objective)[0]
        assert values.shape[0] == 7 and np.asarray(r.path).shape[:2] == (1, 7)
        valid = np.asarray(r.start_valid)[0]
        # L-BFGS iterates and Nelder-Mead's best-so-far never get worse (small float32 slack)
        assert np.all(np.diff(values[valid], axis=-1) >= -1e-4)


def test_bad_solver_inputs_raise_clear_errors():
    scene = synthetic_scenes(1, seed=0)
    with pytest.raises(CatgraspInputError, match="unknown solver 'bfgs'"):
        solve(scene, ObjectiveConfig(), "top", solver="bfgs")
    with pytest.raises(CatgraspInputError, match="angles cannot be bounded"):
        Bounds(jnp.full(6, -1.0), jnp.full(6, 1.0)).validate()
    with pytest.raises(CatgraspInputError, match="lower bound must be below"):
        Bounds.box(lower=(0, 0, 1.0), upper=(1, 1, 0.5))
    with pytest.raises(CatgraspInputError, match="unknown task"):
        solve(scene, ObjectiveConfig(), "pour")
    bad = jax.tree.map(lambda a: a, scene)
    object.__setattr__(bad, "variances", bad.variances.at[0, 0, 0, 0].set(jnp.nan))
    with pytest.raises(CatgraspInputError, match="NaN"):
        solve(bad, ObjectiveConfig(), "top")
