"""The shipped default models (four categories per shipped hand): they load, match the current schema,
and every stored demonstration is stable again in the C MuJoCo reference trial, in the model's physics."""

import json

import numpy as np
import pytest

from catgrasp_jax.data import DEFAULT_MODELS, SHIPPED_HANDS, default_model, default_model_path
from catgrasp_jax.errors import CatgraspInputError
from catgrasp_jax.objects import default_set
from catgrasp_jax.physics import PhysicsConfig, describe_physics
from catgrasp_jax.sim import run_trials
from catgrasp_jax.sim.category import simulated
from catgrasp_jax.sim.trial import SUCCESS
from catgrasp_jax.training.store import SCHEMA_VERSION
from catgrasp_jax.training.tasks import hand_tasks

SHIPPED = [(hand, category) for hand in SHIPPED_HANDS for category in DEFAULT_MODELS]


@pytest.mark.parametrize(("hand", "category"), SHIPPED)
def test_default_model_loads_with_the_current_schema(hand, category):
    meta = json.loads((default_model_path(category, hand) / "model.json").read_text())
    assert meta["schema_version"] == SCHEMA_VERSION and "physics" in meta
    model = default_model(category, hand)
    assert model.category == category and model.tasks == tuple(hand_tasks(hand)[category])
    assert model.physics == PhysicsConfig() and model.info["physics"] == describe_physics(model.physics)
    # The stored objects are the embedded default set (same names and masses).
    ref = default_set(category)
    assert [o.name for o in model.objects] == [o.name for o in ref]
    np.testing.assert_allclose([o.mass for o in model.objects], [o.mass for o in ref], rtol=1e-9)
    for d in model.demonstrations:
        assert d.quality > 0 and d.outcome == SUCCESS
        assert np.all(d.sigma > 0) and np.all(np.isfinite(d.theta))


@pytest.mark.slow
@pytest.mark.timeout(900)
@pytest.mark.parametrize(("hand", "category"), SHIPPED)
def test_every_shipped_demonstration_is_stable_in_the_reference(hand, category):
    model = default_model(category, hand)
    # Every (object, task) pair without a stored demonstration is reported in the model's info.
    have = {(d.object_index, d.task) for d in model.demonstrations}
    for k, obj in enumerate(model.objects):
        for task in model.tasks:
            if (k, task) not in have:
                assert f"{obj.name} / {task}" in model.info["skipped"]
    if not model.demonstrations:
        return
    # Replayed with the model's hand in the physics it records (every shipped model: the default):
    # the same verdicts and qualities.
    demos = model.demonstrations
    stored = np.array([d.quality for d in demos])
    res = run_trials(
        list(simulated(model).setups),
        np.stack([d.theta for d in demos]),
        spread=np.array([d.spread for d in demos]),
        backend="mujoco",
        object_index=np.array([d.object_index for d in demos]),
    )
    assert np.all(res.outcome == SUCCESS), [
        (d.object_index, d.task) for d, o in zip(demos, res.outcome, strict=True) if o
    ]
    # The stored q is the epsilon of the same trial. Below ``QualityOptions.exact_below`` (0.1) it is
    # qhull's exact value in both runs; above, the annealed JAX search's (float32, in a padded batch of
    # another size), which scatters most just above the cut-off: the replays of every shipped model
    # moved it by up to 5.7 % in [0.1, 0.15) and 1.9 % above 0.15.
    exact = stored < 0.1
    np.testing.assert_allclose(res.epsilon[exact], stored[exact], rtol=1e-4, atol=1e-5)
    near = (stored >= 0.1) & (stored < 0.15)
    np.testing.assert_allclose(res.epsilon[near], stored[near], rtol=0.08)
    np.testing.assert_allclose(res.epsilon[stored >= 0.15], stored[stored >= 0.15], rtol=0.03)
    assert np.all(res.epsilon > 0)


def test_unknown_default_model_fails_clearly():
    with pytest.raises(CatgraspInputError, match="ships"):
        default_model("teapot")
