"""The scene axis sharded over 4 forced host devices: the solver gives the single-device results, the
MJX trials C MuJoCo's."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from catgrasp_jax.sharding import pad_leading

ROOT = Path(__file__).resolve().parents[1]


def test_pad_leading_repeats_the_last_row_to_a_multiple():
    tree = {"a": np.arange(10).reshape(5, 2), "b": np.arange(5.0)}
    padded, n = pad_leading(tree, 4)
    assert n == 5 and padded["a"].shape == (8, 2) and padded["b"].shape == (8,)
    np.testing.assert_array_equal(padded["a"][5:], np.tile([[8, 9]], (3, 1)))
    same, n = pad_leading(tree, 5)
    assert n == 5 and same["a"] is tree["a"]


CODE = r"""
import os, sys, json
import numpy as np
import jax
assert len(jax.devices()) == 4, jax.devices()
from catgrasp_jax.objective import ObjectiveConfig
from catgrasp_jax.optimize import Bounds, solve
from catgrasp_jax.sharding import scene_mesh
from catgrasp_jax.testing.synthetic import synthetic_scenes
scenes = synthetic_scenes(10, seed=4)  # 10 scenes: not a multiple of 4 devices
cfg = ObjectiveConfig(density="gaussian_r")
one = solve(scenes, cfg, "top", bounds=Bounds.table(0.05))
four = solve(scenes, cfg, "top", bounds=Bounds.table(0.05), mesh=scene_mesh(4))
np.testing.assert_allclose(np.asarray(four.pose), np.asarray(one.pose), atol=1e-5)
np.testing.assert_allclose(np.asarray(four.log_objective), np.asarray(one.log_objective), atol=1e-5)
# Per-scene bounds (workspaces) are split with their scenes.
table = Bounds.table(0.05)
lower = np.tile(np.asarray(table.lower), (10, 1))
lower[:, 2] = np.linspace(0.05, 0.12, 10)
per = Bounds(lower, np.tile(np.asarray(table.upper), (10, 1)))
one = solve(scenes, cfg, "top", bounds=per)
four = solve(scenes, cfg, "top", bounds=per, mesh=scene_mesh(4))
np.testing.assert_allclose(np.asarray(four.log_objective), np.asarray(one.log_objective), atol=1e-5)
np.testing.assert_allclose(np.asarray(four.pose), np.asarray(one.pose), atol=2e-4)  # float32 L-BFGS, partitioned
assert np.all(np.asarray(four.pose)[:, 2] >= lower[:, 2] - 1e-4)
print("solve ok")
if os.environ.get("WITH_MJX"):
    from catgrasp_jax.objects import make_object
    from catgrasp_jax.sim import run_trials
    from catgrasp_jax.testing.probes import probe_poses
    from catgrasp_jax.sim.setup import build_setup
    from catgrasp_jax.sim.trial import COLLISION, TrialConfig
    scene = build_setup(make_object("mug", 2))
    # Eight probes, two a device: successes on three devices and collisions on three, so a trial run
    # with another shard's fields or put back at another place changes an outcome.
    poses, spreads, _ = probe_poses(scene.obj, n=8, seed=1)
    c = run_trials(scene, poses, spread=spreads, config=TrialConfig.quick(), backend="mujoco")
    b = run_trials(scene, poses, spread=spreads, config=TrialConfig.quick(), mesh=scene_mesh(4), backend="mjx")
    # The single-device MJX path's own parity with C MuJoCo is test_trial's (one MJX compile here, not two).
    np.testing.assert_array_equal(b.outcome, c.outcome)
    assert len(set(c.outcome.tolist())) >= 2 and not np.any(b.nonfinite)
    held = c.outcome != COLLISION
    # Epsilon is the closed hand's contact set: float32 MJX and float64 C can differ by a contact that
    # just touches (force closure or not) without changing the outcome; where both close, it agrees.
    both = held & (b.epsilon > 0) & (c.epsilon > 0)
    assert np.sum(held & ~both) <= 1 and both.sum() >= 1
    np.testing.assert_allclose(b.epsilon[both], c.epsilon[both], atol=0.02)
    np.testing.assert_array_equal(b.epsilon[~held], -1.0)
    print("mjx ok", b.outcome.tolist())
"""


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_sharded_solve_equals_the_single_device_path_and_sharded_mjx_trials_c_mujoco():
    env = {
        **os.environ,
        "XLA_FLAGS": "--xla_force_host_platform_device_count=4",
        "JAX_PLATFORMS": "cpu",
        "WITH_MJX": "1",
    }
    out = subprocess.run([sys.executable, "-c", CODE], capture_output=True, text=True, timeout=880, env=env, cwd=ROOT)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "solve ok" in out.stdout and "mjx ok" in out.stdout
