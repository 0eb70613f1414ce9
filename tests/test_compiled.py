"""Compiled programs live with the object they were built for; the planner's settings refuse contradictions."""

import pickle

import numpy as np
import pytest

from catgrasp_jax.data import default_model
from catgrasp_jax.errors import CatgraspInputError
from catgrasp_jax.objective import ObjectiveConfig
from catgrasp_jax.planner import PlannerConfig, objective_config
from catgrasp_jax.sim.category import simulated


def test_a_model_keeps_its_scenes_a_subset_gets_its_own_and_pickles_drop_them():
    model = default_model("mug")
    sim = simulated(model)
    assert simulated(model) is sim and len(sim.setups) == len(model.objects)
    shape = sim.hand_shape(0.3)
    assert sim.hand_shape(0.3) is shape and sim.hand_shape(0.0) is not shape
    sub = model.subset([0, 2])
    assert simulated(sub) is not sim
    assert [s.obj.name for s in simulated(sub).setups] == [model.objects[0].name, model.objects[2].name]
    clone = pickle.loads(pickle.dumps(model))
    assert len(clone.compiled) == 0 and "simulated" in model.compiled
    assert [o.name for o in clone.objects] == [o.name for o in model.objects]
    assert len(simulated(clone).setups) == len(model.objects)  # rebuilt where it is used
    setup = pickle.loads(pickle.dumps(sim.setups[0]))
    assert len(setup.compiled) == 0 and len(sim.setups[0].compiled) > 0


def test_planner_config_holds_an_objective_config_and_refuses_contradictions():
    model = default_model("mug")
    trained = objective_config(model, PlannerConfig(density="gaussian"))
    assert trained.density == "gaussian" and trained.lambda_psi == pytest.approx(model.objective["lambda_psi"])
    own = ObjectiveConfig(density="gaussian", b_pos=0.02)
    assert objective_config(model, PlannerConfig(density="gaussian", objective=own)) is own
    with pytest.raises(CatgraspInputError, match="density"):
        PlannerConfig(density="laplace", objective=own)
    with pytest.raises(CatgraspInputError, match="ObjectiveConfig"):
        PlannerConfig(objective={"b_pos": 0.02})
    for bad in (-0.01, np.nan, np.inf):
        with pytest.raises(CatgraspInputError, match="approach_distance"):
            PlannerConfig(approach_distance=bad)
