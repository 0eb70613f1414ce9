"""Ferrari-Canny epsilon: the JAX search against SciPy's qhull."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from catgrasp_jax.sim.quality import QualityOptions, epsilon_qhull, epsilon_quality, exact_small_epsilon

K = 10


def _random_sets(n, seed):
    rng = np.random.default_rng(seed)
    pos, nrm, mask, sizes = [], [], [], []
    for _ in range(n):
        k = int(rng.integers(2, 9))
        p = rng.normal(size=(k, 3))
        p /= np.linalg.norm(p, axis=1, keepdims=True)
        v = -p + 0.3 * rng.normal(size=(k, 3))
        v /= np.linalg.norm(v, axis=1, keepdims=True)
        pos.append(np.pad(0.04 * p, ((0, K - k), (0, 0))))
        nrm.append(np.pad(v, ((0, K - k), (0, 0)), constant_values=1.0))
        mask.append(np.arange(K) < k)
        sizes.append(k)
    return np.array(pos), np.array(nrm), np.array(mask), sizes


batched = jax.jit(jax.vmap(epsilon_quality, in_axes=(0, 0, 0, None, None)))


def test_matches_qhull_on_random_contact_sets():
    """The search is an upper bound of qhull's epsilon, within 5 % where it is kept (>= ``exact_below``,
    0.1); below that it may miss the nearest facet (the module docstring: up to 8 % at 0.02-0.05 on
    simulated sets; 9 % on one of these random sets on an AMD EPYC CPU, whose rounding differs) and
    ``exact_small_epsilon`` puts qhull's value there, which the returned epsilons equal."""
    pos, nrm, mask, sizes = _random_sets(120, seed=3)
    ours = np.asarray(batched(pos, nrm, mask, jnp.zeros(3), 0.04))
    ref = np.array([epsilon_qhull(p[:k], n[:k], np.zeros(3), 0.04) for p, n, k in zip(pos, nrm, sizes, strict=True)])
    closure = ref > 0
    assert 0.3 < closure.mean() < 0.95  # both classes are present
    kept = closure & (ours >= QualityOptions().exact_below)
    assert kept.sum() >= 60
    rel = np.abs(ours[kept] - ref[kept]) / ref[kept]
    assert np.all(rel < 0.05), rel.max()
    assert np.median(np.abs(ours[closure] - ref[closure]) / ref[closure]) < 1e-3  # most sets snap to the facet
    # Sign: the only misses are sets whose origin lies on the hull's boundary (qhull: 0 -> -1).
    assert np.mean((ours > 0) == closure) >= 0.97
    assert np.all(ours[closure] >= ref[closure] * (1 - 1e-4))  # never below the true facet distance
    final = exact_small_epsilon(ours, pos, nrm, mask, np.zeros(3), 0.04)
    small = closure & (ours < QualityOptions().exact_below)
    np.testing.assert_allclose(final[small], ref[small], rtol=1e-5)


def test_invariant_to_translation_and_contact_order():
    """The returned epsilon (search, then qhull below ``exact_below``) does not depend on where the set
    sits or on its contacts' order. The search itself is invariant only up to its rounding: above 0.1
    one order may miss the nearest facet's snap by a fraction of a percent (0.12 % on one set on an
    AMD EPYC CPU); below, qhull's float64 value is exact."""
    # (A rotation is not an exact invariance: the eight cone edges turn with the tangent frame.)
    pos, nrm, mask, _ = _random_sets(20, seed=5)
    shift = np.array([0.3, -0.2, 0.1])
    perm = np.random.default_rng(0).permutation(K)
    a = np.asarray(batched(pos, nrm, mask, jnp.zeros(3), 0.04))
    b = np.asarray(batched(pos[:, perm] + shift, nrm[:, perm], mask[:, perm], jnp.asarray(shift), 0.04))
    a = exact_small_epsilon(a, pos, nrm, mask, np.zeros(3), 0.04)
    b = exact_small_epsilon(b, pos[:, perm] + shift, nrm[:, perm], mask[:, perm], shift, 0.04)
    np.testing.assert_array_equal(a > 0, b > 0)
    small = (a > 0) & (a < QualityOptions().exact_below)
    np.testing.assert_allclose(a[small], b[small], rtol=1e-9)
    np.testing.assert_allclose(a, b, rtol=5e-3, atol=1e-5)


def test_too_few_contacts_and_no_closure_give_minus_one():
    one = epsilon_quality(
        jnp.zeros((4, 3)), jnp.tile(jnp.array([0.0, 0.0, 1.0]), (4, 1)), jnp.arange(4) < 1, jnp.zeros(3), 0.05
    )
    assert float(one) == -1.0
    # Four contacts all pushing the same way (+z) cannot resist a push along -z.
    p = jnp.array([[0.02, 0, 0], [-0.02, 0, 0], [0, 0.02, 0], [0, -0.02, 0]])
    same = epsilon_quality(p, jnp.tile(jnp.array([0.0, 0.0, 1.0]), (4, 1)), jnp.ones(4, bool), jnp.zeros(3), 0.05)
    assert float(same) == -1.0
    assert epsilon_qhull(np.asarray(p), np.tile([0.0, 0.0, 1.0], (4, 1)), np.zeros(3), 0.05) == -1.0


def test_opposed_grasp_has_closure_and_more_friction_helps():
    # Six contacts on a sphere's +-x, +-y, +-z pushing inward: force closure with any friction.
    p = 0.04 * np.concatenate([np.eye(3), -np.eye(3)])
    n = -p / 0.04
    lo = epsilon_qhull(p, n, np.zeros(3), 0.04, mu=0.3)
    hi = epsilon_qhull(p, n, np.zeros(3), 0.04, mu=1.0)
    assert 0 < lo < hi
    ours = float(epsilon_quality(jnp.asarray(p), jnp.asarray(n), jnp.ones(6, bool), jnp.zeros(3), 0.04, mu=1.0))
    assert ours == pytest.approx(hi, rel=0.05)


def test_exact_small_epsilon_replaces_only_small_search_values_by_qhulls():
    pos, nrm, mask, sizes = _random_sets(200, seed=11)
    search = np.asarray(batched(pos, nrm, mask, jnp.zeros(3), 0.04))
    ref = np.array([epsilon_qhull(p[:k], n[:k], np.zeros(3), 0.04) for p, n, k in zip(pos, nrm, sizes, strict=True)])
    out = exact_small_epsilon(search, pos, nrm, mask, np.zeros(3), 0.04)
    small = (search > 0) & (search < QualityOptions().exact_below)
    assert 5 <= small.sum() < len(small)
    np.testing.assert_allclose(out[small], np.where(ref > 1e-5, ref, -1.0)[small], rtol=1e-5)
    np.testing.assert_array_equal(out[~small], search[~small])
    # Serial and threaded give the same; exact_below=0 keeps the search's values.
    np.testing.assert_array_equal(exact_small_epsilon(search, pos, nrm, mask, np.zeros(3), 0.04, threads=1), out)
    off = exact_small_epsilon(search, pos, nrm, mask, np.zeros(3), 0.04, QualityOptions(exact_below=0.0))
    np.testing.assert_array_equal(off, search)
