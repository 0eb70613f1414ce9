"""Eq. (2)-(5) against direct formulas and SciPy, log space vs product form, bad input."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy import stats

from catgrasp_jax.errors import CatgraspInputError
from catgrasp_jax.objective import (
    ObjectiveConfig,
    fit_score,
    log_density,
    log_objective,
    log_phi,
    log_psi,
    make_scene,
    objective,
    resolve_task,
    stack_scenes,
)
from catgrasp_jax.testing.synthetic import synthetic_scenes


def small_scene(seed=0, m=3, k=2, spread=0.02):
    rng = np.random.default_rng(seed)
    means = np.concatenate([rng.normal(0.0, spread, (m, k, 3)), rng.normal(0.0, 0.2, (m, k, 3))], axis=-1)
    var = np.concatenate([rng.uniform(1e-4, 4e-4, (m, k, 3)), rng.uniform(0.01, 0.04, (m, k, 3))], axis=-1)
    return make_scene(means, var, rng.uniform(0.02, 0.1, (m, k)), rng.uniform(1e-3, 1e-2, m), rng.uniform(0, 1e-4, m))


def test_psi_and_phi_follow_eq3_eq4():
    q = jnp.array([0.05, 0.2, 0.0, -0.1])
    psi = np.exp(np.asarray(log_psi(q, 20.0)))
    np.testing.assert_allclose(psi[:2], 1 - np.exp(-20 * np.array([0.05, 0.2])), rtol=1e-6)
    assert psi[2] == 0.0 and psi[3] == 0.0  # unstable grasps weigh nothing
    np.testing.assert_allclose(float(log_phi(0.01, 0.002, 100.0, "eps")), -1.0, rtol=1e-6)
    np.testing.assert_allclose(float(log_phi(0.01, 0.002, 100.0, "eps_sigma")), -1.2, rtol=1e-6)


def test_fit_score_sum_mean_and_std():
    d2 = jnp.array([1e-6, 4e-6, 9e-6, 1.0])
    valid = jnp.array([True, True, True, False])
    eps, sigma = fit_score(d2, valid, "sum")
    assert float(eps) == pytest.approx(14e-6, rel=1e-5)
    assert float(sigma) == pytest.approx(np.std([1e-6, 4e-6, 9e-6]), rel=1e-4)
    eps_mean, _ = fit_score(d2, valid, "mean")
    assert float(eps_mean) == pytest.approx(14e-6 / 3, rel=1e-5)
    with pytest.raises(CatgraspInputError, match="mode"):
        fit_score(d2, mode="median")


def test_densities_match_scipy():
    rng = np.random.default_rng(3)
    delta = rng.normal(0, 0.05, 6)
    var = rng.uniform(1e-4, 1e-2, 6)
    gauss = float(log_density(delta, var, ObjectiveConfig(density="gaussian")))
    assert gauss == pytest.approx(stats.multivariate_normal(np.zeros(6), np.diag(var)).logpdf(delta), rel=1e-5)
    cfg_r = ObjectiveConfig(density="gaussian_r", s_pos=1e-3, s_rot=0.05)
    reg = var + np.array([1e-3] * 3 + [0.05] * 3)
    got_r = float(log_density(delta, var, cfg_r))
    assert got_r == pytest.approx(stats.multivariate_normal(np.zeros(6), np.diag(reg)).logpdf(delta), rel=1e-5)
    cfg_l = ObjectiveConfig(density="laplace", b_pos=0.03, b_rot=0.4)
    b = np.array([0.03] * 3 + [0.4] * 3)
    got_l = float(log_density(delta, var, cfg_l))
    assert got_l == pytest.approx(stats.laplace(scale=b).logpdf(delta).sum(), rel=1e-5)


def test_laplace_smoothing_is_close_and_smooth():
    cfg = ObjectiveConfig(density="laplace")
    smooth = cfg.replace(laplace_smoothing=1e-3)
    delta = jnp.array([0.01, -0.02, 0.0, 0.1, 0.0, -0.3])
    gap = float(log_density(delta, jnp.ones(6), cfg) - log_density(delta, jnp.ones(6), smooth))
    assert 0 <= -gap <= 6e-3  # within δ per DOF
    grad = jax.grad(lambda d: log_density(d, jnp.ones(6), smooth))(jnp.zeros(6))
    np.testing.assert_allclose(np.asarray(grad), 0.0, atol=1e-6)  # smooth peak: zero gradient


@pytest.mark.parametrize("density", ["gaussian", "gaussian_r", "laplace"])
def test_log_space_equals_product_form(density):
    scene = small_scene()
    cfg = ObjectiveConfig(density=density)
    pose = scene.means[0, 0] + jnp.array([0.005, -0.004, 0.003, 0.05, -0.02, 0.03])
    direct = float(objective(pose, scene, cfg, 0))
    assert direct > 0
    assert float(log_objective(pose, scene, cfg, 0)) == pytest.approx(np.log(direct), rel=1e-5, abs=1e-5)


def test_log_space_stays_finite_where_product_underflows():
    scene = small_scene()
    cfg = ObjectiveConfig(density="gaussian", lambda_eps=1e4)  # φ ~ exp(-100) per model
    far = jnp.array([0.5, 0.5, 0.5, 1.0, 1.0, 1.0])
    assert float(objective(far, scene, cfg, 0)) == 0.0  # underflows in float32
    value = log_objective(far, scene, cfg, 0)
    grad = jax.grad(log_objective)(far, scene, cfg, 0)
    assert np.isfinite(float(value)) and float(value) < -100
    assert np.all(np.isfinite(np.asarray(grad))) and float(jnp.linalg.norm(grad)) > 0
    # the gradient points back toward the components
    step = far + 1e-4 * grad / jnp.linalg.norm(grad)
    assert float(log_objective(step, scene, cfg, 0)) > float(value)


@given(st.permutations(list(range(6))), st.sampled_from(["gaussian", "gaussian_r", "laplace"]))
def test_permuting_components_keeps_the_value(perm, density):
    rng = np.random.default_rng(5)
    means = np.concatenate([rng.normal(0, 0.02, (1, 6, 3)), rng.normal(0, 0.2, (1, 6, 3))], axis=-1)
    var = np.concatenate([rng.uniform(1e-4, 4e-4, (1, 6, 3)), rng.uniform(0.01, 0.04, (1, 6, 3))], axis=-1)
    quality = rng.uniform(0.02, 0.1, (1, 6))
    perm = np.asarray(perm)
    base = make_scene(means, var, quality, [1e-3])
    shuffled = make_scene(means[:, perm], var[:, perm], quality[:, perm], [1e-3])
    cfg = ObjectiveConfig(density=density)
    pose = jnp.array([0.01, 0.0, -0.01, 0.1, 0.0, 0.1])
    assert float(log_objective(pose, base, cfg, 0)) == pytest.approx(
        float(log_objective(pose, shuffled, cfg, 0)), rel=1e-6, abs=1e-6
    )


def test_permuting_models_keeps_the_value():
    scene = small_scene(seed=7, m=4, k=2)
    perm = np.array([2, 0, 3, 1])
    shuffled = jax.tree.map(lambda a: a[perm], scene)
    cfg = ObjectiveConfig()
    pose = scene.means[1, 1]
    assert float(log_objective(pose, scene, cfg, 0)) == pytest.approx(
        float(log_objective(pose, shuffled, cfg, 0)), rel=1e-6
    )


def test_task_selection_and_padding():
    scene = synthetic_scenes(1, seed=2)
    one = jax.tree.map(lambda a: a[0], scene)
    cfg = ObjectiveConfig()
    label = resolve_task(one, "side")
    pose = one.means[0][np.asarray(one.task[0]) == label][0]
    # only the side components count: switching every other task off changes nothing
    keep = one.mask & (one.task == label)
    only_side = make_scene(one.means, one.variances, one.quality, one.fit_error, one.fit_std, one.task, keep, one.tasks)
    assert float(log_objective(pose, one, cfg, label)) == pytest.approx(
        float(log_objective(pose, only_side, cfg, label)), rel=1e-6
    )
    # padding a scene does not change the objective
    stacked = stack_scenes([one, jax.tree.map(lambda a: a[:3], one)])
    assert float(log_objective(pose, jax.tree.map(lambda a: a[0], stacked), cfg, label)) == pytest.approx(
        float(log_objective(pose, one, cfg, label)), rel=1e-6
    )


# ----------------------------------------------------------------------------- bad input


def test_bad_scenes_raise_clear_errors():
    means = np.zeros((2, 1, 6))
    var = np.full((2, 1, 6), 1e-4)
    with pytest.raises(CatgraspInputError, match="variances has shape"):
        make_scene(means, np.ones((2, 2, 6)), np.ones((2, 1)), np.zeros(2))
    with pytest.raises(CatgraspInputError, match=r"\(\.\.\., M, K, 6\)"):
        make_scene(np.zeros((2, 1, 5)), var, np.ones((2, 1)), np.zeros(2))
    with pytest.raises(CatgraspInputError, match="fit_error has shape"):
        make_scene(means, var, np.ones((2, 1)), np.zeros(3))
    with pytest.raises(CatgraspInputError, match="variances must be > 0"):
        make_scene(means, -var, np.ones((2, 1)), np.zeros(2))
    with pytest.raises(CatgraspInputError, match="fit_error must be >= 0"):
        make_scene(means, var, np.ones((2, 1)), -np.ones(2))
    for field in range(4):
        args = [means.copy(), var.copy(), np.ones((2, 1)), np.zeros(2)]
        args[field].flat[0] = np.nan
        with pytest.raises(CatgraspInputError, match="NaN"):
            make_scene(*args)


def test_bad_names_raise_clear_errors():
    with pytest.raises(CatgraspInputError, match="unknown density 'gauss'"):
        ObjectiveConfig(density="gauss")
    with pytest.raises(CatgraspInputError, match="fit weight"):
        ObjectiveConfig(fit_weight="sigma")
    with pytest.raises(CatgraspInputError, match="b_pos must be finite and > 0"):
        ObjectiveConfig(b_pos=-1.0)
    scene = synthetic_scenes(1, seed=0)
    with pytest.raises(CatgraspInputError, match="unknown task 'pour'"):
        resolve_task(scene, "pour")
    no_handle = make_scene(
        scene.means,
        scene.variances,
        scene.quality,
        scene.fit_error,
        scene.fit_std,
        scene.task,
        scene.mask & (scene.task != 2),
        scene.tasks,
    )
    with pytest.raises(CatgraspInputError, match="no component of the scene has task 'handle'"):
        resolve_task(no_handle, "handle")


def test_compacted_mixture_gives_the_same_objective():
    from catgrasp_jax.objective import max_task_components, mixture_log_value, task_mixture

    scene = jax.tree.map(lambda a: a[0], synthetic_scenes(1, seed=9))
    cfg = ObjectiveConfig(density="gaussian_r")
    label = resolve_task(scene, "handle")
    size = max_task_components(scene, label)
    assert size < scene.num_models * scene.num_grasps
    full, small = task_mixture(scene, cfg, label), task_mixture(scene, cfg, label, size)
    assert int(small.active.sum()) == size == int(full.active.sum())
    for pose in np.asarray(full.means)[np.asarray(full.active)][:5]:
        assert float(mixture_log_value(pose, small, cfg)) == pytest.approx(
            float(mixture_log_value(pose, full, cfg)), rel=1e-6
        )
