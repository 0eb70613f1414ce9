"""The Warp back end (MJX's ``impl="warp"``; warp-lang runs it on the CPU too) against the C reference."""

import numpy as np
import pytest

from catgrasp_jax.errors import CatgraspInputError
from catgrasp_jax.sim import run_trials
from catgrasp_jax.sim.trial import COLLISION, TrialConfig
from catgrasp_jax.sim.warp_backend import available
from catgrasp_jax.testing.probes import probe_poses

pytestmark = [pytest.mark.slow, pytest.mark.skipif(not available(), reason="warp-lang is not installed")]


@pytest.fixture(scope="module")
def setups(mug_pair):
    return mug_pair


@pytest.fixture(scope="module")
def mug_trials(setups):
    """Eight probe poses on each of two mugs, quick schedule: (poses, spreads, index, C MuJoCo's
    results, Warp's results of one call)."""
    poses, spreads = [], []
    for sc in setups:
        p, s, _ = probe_poses(sc.obj, n=8)
        poses.append(p)
        spreads.append(s)
    poses, spreads = np.concatenate(poses), np.concatenate(spreads)
    index = np.repeat([0, 1], 8)
    config = TrialConfig.quick()
    c = run_trials(setups, poses, spread=spreads, config=config, object_index=index, backend="mujoco")
    w = run_trials(setups, poses, spread=spreads, config=config, object_index=index, backend="warp")
    return poses, spreads, index, c, w


@pytest.mark.timeout(900)
def test_warp_trials_agree_with_c_mujoco_on_two_objects(mug_trials):
    """Eight probe poses on each of two mugs in one call (one program; each trial's object fields
    as per-world model fields): the same outcome as C MuJoCo for every trial, epsilon and shift
    close."""
    *_, c, w = mug_trials
    np.testing.assert_array_equal(w.outcome, c.outcome)
    assert np.any(c.outcome == COLLISION) and np.any(c.outcome != COLLISION)
    held = c.outcome != COLLISION
    np.testing.assert_allclose(w.epsilon[held], c.epsilon[held], atol=0.02)
    # Two implementations of the same equations: the slip of a held object differs by a few mm.
    np.testing.assert_allclose(w.shift[held], c.shift[held], atol=0.006)
    np.testing.assert_array_equal(w.contacts[~held], 0)


@pytest.mark.timeout(900)
def test_objects_of_two_topologies_run_in_one_warp_call(setups, mug_trials, bottle_scene):
    """The two mugs' trials and six on a bottle in one call (two programs,
    ``trial.split_by_topology``): every trial's result is that of a call on its own objects alone,
    the bottle's outcomes C MuJoCo's."""
    mug_poses, mug_spreads, mug_index, _, mugs_alone = mug_trials
    bottle = bottle_scene
    p, s, _ = probe_poses(bottle.obj, n=6, seed=1)
    # The bottle's trials among the mugs', so that each part's results come back to their places.
    at = np.array([1, 4, 7, 10, 13, 16])
    poses, spreads = np.insert(mug_poses, at, p, axis=0), np.insert(mug_spreads, at, s)
    index = np.insert(mug_index, at, 2)
    config = TrialConfig.quick()
    w = run_trials(setups + [bottle], poses, spread=spreads, config=config, object_index=index, backend="warp")
    bottle_alone = run_trials(bottle, p, spread=s, config=config, backend="warp")
    c = run_trials(bottle, p, spread=s, config=config, backend="mujoco")
    for name in ("outcome", "epsilon", "shift", "contacts"):
        np.testing.assert_array_equal(getattr(w, name)[index < 2], getattr(mugs_alone, name))
        np.testing.assert_array_equal(getattr(w, name)[index == 2], getattr(bottle_alone, name))
    np.testing.assert_array_equal(bottle_alone.outcome, c.outcome)
    assert len(set(c.outcome.tolist())) >= 2  # the bottle's probes are not all one class


def test_warp_refuses_what_it_does_not_run(setups, monkeypatch):
    pose = np.array([[-0.06, 0.0, 0.05, 0.0, np.pi / 2, 0.0]])
    with pytest.raises(CatgraspInputError, match="sequential"):
        run_trials(setups[0], pose, config=TrialConfig(disturbances="parallel"), backend="warp")
    import catgrasp_jax.sim.warp_backend as wb

    monkeypatch.setattr(wb, "available", lambda: False)
    with pytest.raises(CatgraspInputError, match="warp-lang"):
        run_trials(setups[0], pose, backend="warp")


@pytest.mark.timeout(900)
@pytest.mark.parametrize(
    ("small", "reruns"),
    [
        ({"CONSTRAINT_ROWS": 192}, False),
        ({"CCD_SLOTS": 0}, True),
        ({"CONSTRAINT_ROWS": 8}, True),
        ({"CONTACT_SLOTS": 1}, True),
    ],
    ids=["enough", "no-ccd-slot", "8-rows", "1-contact"],
)
def test_a_smaller_first_allocation_gives_the_same_trials(setups, mug_trials, monkeypatch, caplog, small, reruns):
    """A first try with fewer CCD slots, constraint rows or contact slots per trial gives the default
    allocation's results bit for bit: with enough for these probes (192 rows, in one
    call) nothing runs again; with too few of one of them (no CCD slot, 8 rows, a pool of one contact a
    trial) the trials that overflowed it (MuJoCo Warp's flags) run again with the default."""
    import logging

    from catgrasp_jax.sim import warp_backend

    poses, spreads, index, _, default = mug_trials
    for name, value in small.items():
        monkeypatch.setattr(warp_backend, name, value)
    with caplog.at_level(logging.INFO, logger="catgrasp_jax.sim.warp_backend"):
        w = run_trials(setups, poses, spread=spreads, config=TrialConfig.quick(), object_index=index, backend="warp")
    for field in w._fields:
        np.testing.assert_array_equal(getattr(w, field), getattr(default, field), err_msg=f"{field}, {small}")
    messages = [r.getMessage() for r in caplog.records]
    assert any("run again with" in m for m in messages) == reruns, messages
    assert not any(r.levelno >= logging.WARNING for r in caplog.records), messages


def test_a_warp_call_holds_the_epsilon_search_of_a_chunk_of_trials_at_once(setups, monkeypatch):
    """The epsilon search's temporaries (most of a trial's memory in the compiled call) are held for
    ``EPSILON_CHUNK`` trials at a time: doubling the batch past it adds far less than double the
    call's temporary memory (XLA's own count, from the compiled program; nothing runs)."""
    import jax.numpy as jnp

    from catgrasp_jax.sim import warp_backend
    from catgrasp_jax.sim.quality import QualityOptions

    monkeypatch.setattr(warp_backend, "EPSILON_CHUNK", 64)
    setup = setups[0]
    mx = warp_backend._warp_model(setup)
    objects = warp_backend._object_fields([setup])

    def temp_bytes(n: int) -> int:
        # EPSILON_CHUNK is part of the programs' key: these are compiled for the patched chunk
        alloc = warp_backend.Allocation.default(setup)
        trial = warp_backend._functions(setup, TrialConfig.quick(), QualityOptions(), n, alloc)[1]
        args = (
            mx,
            objects,
            jnp.zeros(n, jnp.int32),
            jnp.zeros((n, 7)),
            jnp.zeros((n, 7)),
            jnp.zeros(n),
            jnp.ones((n, 3)),
        )
        return trial.lower(*args).compile().memory_analysis().temp_size_in_bytes

    small, large = temp_bytes(128), temp_bytes(256)
    assert small < large < 1.5 * small, (small, large)
