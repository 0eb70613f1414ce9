"""The grasp trial: the C MuJoCo reference, the MJX batch, their parity, pictures, errors."""

import dataclasses

import numpy as np
import pytest
import trimesh

from catgrasp_jax.errors import CatgraspInputError
from catgrasp_jax.objects import make_object
from catgrasp_jax.sim import resolve_backend, run_trials
from catgrasp_jax.sim.mujoco_backend import run_trial_steps
from catgrasp_jax.sim.setup import build_setup
from catgrasp_jax.sim.trial import COLLISION, FAILURE, SUCCESS, TrialConfig
from catgrasp_jax.testing.probes import probe_poses


def side_pose(obj, gap=0.025, height=0.55):
    return [-(obj.params["radius"] + gap), 0.0, height * obj.params["height"], 0.0, np.pi / 2, 0.0]


def test_side_grasp_succeeds_and_bad_poses_fail(mug_scene):
    obj = mug_scene.obj
    h = obj.params["height"]
    poses = np.array(
        [
            side_pose(obj),
            side_pose(obj, gap=0.015, height=0.6),
            [0.0, 0.0, 0.5 * h, 0.0, np.pi / 2, 0.0],  # palm inside the mug
            [0.0, 0.0, -0.03, np.pi, 0.0, 0.0],  # below the table
            [0.35, 0.2, 0.15, np.pi, 0.0, 0.0],  # nowhere near it
        ]
    )
    res = run_trials(mug_scene, poses, spread=0.0, backend="mujoco")
    assert res.outcome.tolist() == [SUCCESS, SUCCESS, COLLISION, COLLISION, FAILURE]
    assert np.any(res.epsilon[:2] > 0) and np.all(res.contacts[:2] >= 4)  # epsilon alone is a weak judge
    assert res.contacts[4] == 0 and res.epsilon[4] == -1.0
    assert res.penetration[2] > 0.003 and res.penetration[0] < 0.003
    assert np.all(res.shift[:2] < 0.02) and not np.any(res.nonfinite)


def test_centred_top_grasp_succeeds_on_a_straight_mug(mug2_scene):
    """Default mug 2 (slightly narrowing to the top): the palm above its axis, high enough that the
    125 mm fingers sweep clear of the table, holds through lift and disturbances at two heights; turned
    by 90 deg about the axis the same grasp is still held (it moves 2.1-2.2 cm: partial at the 2 cm line)."""
    setup = mug2_scene
    poses = np.array([[0.0, 0.0, z, np.pi, 0.0, yaw] for yaw in (np.pi / 2, 0.0) for z in (0.122, 0.126)])
    res = run_trials(setup, poses, spread=0.0, backend="mujoco")
    assert res.outcome[:2].tolist() == [SUCCESS, SUCCESS], res
    assert np.all(res.lifted) and np.all(res.contacts >= 3) and np.all(res.shift < 0.03)


def test_step_loop_matches_rollout(mug_scene):
    pose = np.array(side_pose(mug_scene.obj))
    batch = run_trials(mug_scene, pose[None], spread=0.0, config=TrialConfig.quick(), backend="mujoco")
    single, traj = run_trial_steps(mug_scene, pose, spread=0.0, config=TrialConfig.quick(), record_every=50)
    assert int(single.outcome) == int(batch.outcome[0])
    assert float(single.epsilon) == pytest.approx(float(batch.epsilon[0]), abs=0.02)
    assert float(single.shift) == pytest.approx(float(batch.shift[0]), abs=2e-3)
    assert traj.qpos.shape[1] == mug_scene.model.nq


def test_parallel_schedule_has_six_worlds_of_one_disturbance_each(mug_scene):
    """Parallel disturbances: one world's schedule ends after one disturbance and six worlds add one
    direction each; the sequential schedule holds the six pulses in turn in its one world."""
    from catgrasp_jax.sim.trial import make_schedule

    config = TrialConfig.quick()
    seq = make_schedule(mug_scene, config)
    par = make_schedule(mug_scene, dataclasses.replace(config, disturbances="parallel"))
    d = int(round(config.disturb_time / mug_scene.model.opt.timestep))
    assert (seq.worlds, par.worlds) == (1, 6)
    assert seq.steps - par.steps == 5 * d and par.close_steps == seq.close_steps and par.lift_steps == seq.lift_steps
    assert not np.any(par.accel) and np.all(seq.world_accel == 0.0)
    six = config.disturb_accel * np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]])
    np.testing.assert_array_equal(par.world_accel, six)
    pulses = seq.accel[seq.close_steps + seq.lift_steps :].reshape(6, d, 3)
    np.testing.assert_array_equal(pulses, np.repeat(six[:, None], d, axis=1))
    flex, lift, accel, hold = par.disturbance_rows()
    assert flex.shape == lift.shape == hold.shape == (6, d) and accel.shape == (6, d, 3)
    np.testing.assert_array_equal(accel, np.repeat(six[:, None], d, axis=1))
    assert np.all(lift == config.lift_height) and not np.any(hold)
    with pytest.raises(ValueError, match="disturbances"):
        TrialConfig(disturbances="random")


def test_worst_of_worlds_takes_the_worst_outcome_and_the_largest_motion():
    from catgrasp_jax.sim.trial import PARTIAL, TrialResult, worst_of_worlds

    worlds = TrialResult(
        outcome=np.array([[SUCCESS, PARTIAL, SUCCESS], [SUCCESS, SUCCESS, SUCCESS]]),
        epsilon=np.full((2, 3), 0.2),
        contacts=np.full((2, 3), 5),
        shift=np.array([[0.001, 0.03, 0.002], [0.004, 0.001, 0.002]]),
        rotation=np.array([[0.1, 0.0, 0.05], [0.0, 0.2, 0.0]]),
        lifted=np.array([[True, True, True], [True, False, True]]),
        penetration=np.zeros((2, 3)),
        nonfinite=np.array([[False, False, False], [False, False, True]]),
    )
    res = worst_of_worlds(worlds, xp=np)
    assert res.outcome.tolist() == [PARTIAL, SUCCESS]
    np.testing.assert_allclose(res.shift, [0.03, 0.004])
    np.testing.assert_allclose(res.rotation, [0.1, 0.2])
    assert res.lifted.tolist() == [True, False] and res.nonfinite.tolist() == [False, True]
    assert res.contacts.tolist() == [5, 5] and res.epsilon.shape == (2,)


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_parallel_disturbances_agree_between_the_step_loop_the_rollout_and_mjx(mug_scene):
    """The same six-world trial in the plain step loop, the batched C rollout and MJX."""
    config = dataclasses.replace(TrialConfig.quick(), disturbances="parallel")
    poses, spreads, _ = probe_poses(mug_scene.obj, 16, seed=0)
    keep = [1, 3, 5, 8, 12, 13, 14, 15]  # successes, partial, failure and a collision
    poses, spreads = poses[keep], spreads[keep]
    batch = run_trials(mug_scene, poses, spread=spreads, config=config, backend="mujoco")
    single, traj = run_trial_steps(mug_scene, poses[1], spread=spreads[1], config=config, record_every=25)
    assert int(single.outcome) == int(batch.outcome[1]) == int(np.max(traj.world_outcomes))
    assert float(single.shift) == pytest.approx(float(batch.shift[1]), abs=2e-3)
    assert traj.world_ends.shape == (6, mug_scene.model.nq) and traj.world_outcomes.shape == (6,)
    mjx = run_trials(mug_scene, poses, spread=spreads, config=config, backend="mjx")
    assert np.mean(mjx.outcome == batch.outcome) >= 0.9, (mjx.outcome, batch.outcome)
    assert len(set(batch.outcome.tolist())) >= 3 and not np.any(mjx.nonfinite)


def test_a_colliding_placement_stops_at_step_one(mug_scene):
    """A palm inside the mug is a COLLISION (epsilon -1, no contacts, not lifted) in the batched and
    the step-loop reference alike, and putting it in a batch changes nothing for the other trials."""
    obj = mug_scene.obj
    good = np.array(side_pose(obj))
    inside = np.array([0.0, 0.0, 0.5 * obj.params["height"], 0.0, np.pi / 2, 0.0])
    config = TrialConfig.quick()
    alone = run_trials(mug_scene, good[None], spread=0.0, config=config, backend="mujoco")
    mixed = run_trials(mug_scene, np.stack([inside, good, inside]), spread=0.0, config=config, backend="mujoco")
    assert mixed.outcome.tolist() == [COLLISION, int(alone.outcome[0]), COLLISION]
    assert np.all(mixed.epsilon[[0, 2]] == -1.0) and np.all(mixed.contacts[[0, 2]] == 0)
    assert np.all(mixed.penetration[[0, 2]] > config.collision_depth) and not np.any(mixed.lifted[[0, 2]])
    for field in ("epsilon", "contacts", "shift", "rotation", "lifted"):
        np.testing.assert_array_equal(getattr(mixed, field)[1], getattr(alone, field)[0])
    single, _ = run_trial_steps(mug_scene, inside, spread=0.0, config=config)
    assert int(single.outcome) == COLLISION and float(single.epsilon) == -1.0 and int(single.contacts) == 0


def test_object_placement_moves_the_grasp_with_it(mug_scene):
    """A side grasp expressed relative to a moved, turned mug gives the same outcome."""
    from catgrasp_jax.geometry import compose_poses

    place = np.array([0.12, -0.05, 0.0, 0.0, 0.0, 0.7])
    local = np.array(side_pose(mug_scene.obj))
    world = np.asarray(compose_poses(place, local))
    res = run_trials(
        mug_scene, np.stack([local, world]), object_poses=np.stack([np.zeros(6), place]), spread=0.0, backend="mujoco"
    )
    assert res.outcome.tolist() == [SUCCESS, SUCCESS]


def test_bad_inputs_raise(mug_scene):
    with pytest.raises(CatgraspInputError, match="shape"):
        run_trials(mug_scene, np.zeros((3, 5)), backend="mujoco")
    with pytest.raises(CatgraspInputError, match="NaN"):
        run_trials(mug_scene, np.full((1, 6), np.nan), backend="mujoco")
    with pytest.raises(CatgraspInputError, match="spread"):
        run_trials(mug_scene, np.zeros((1, 6)), spread=4.0, backend="mujoco")
    with pytest.raises(CatgraspInputError, match="backend"):
        resolve_backend("cuda")
    with pytest.raises(CatgraspInputError, match="takes no option max_batch; its options: nthread"):
        run_trials(mug_scene, np.zeros((1, 6)), backend="mujoco", max_batch=8)
    with pytest.raises(CatgraspInputError, match="mjx back end takes no option nthread"):
        run_trials(mug_scene, np.zeros((1, 6)), backend="mjx", nthread=2)
    assert resolve_backend("auto") == "mujoco"  # the tests run on a CPU


def test_auto_backend_weighs_the_batch_beside_a_gpu(monkeypatch):
    """``"auto"`` with a GPU: Warp for a large call where warp-lang is installed and the disturbances
    are sequential, else MJX-JAX; C MuJoCo for a small one (``SMALL_BATCH``: any batched call costs
    its sequential steps); without a GPU always C MuJoCo; a named back end stays."""
    from catgrasp_jax.sim import api, warp_backend

    monkeypatch.setattr(api, "_gpu_present", lambda: True)
    monkeypatch.setattr(warp_backend, "available", lambda: True)
    assert resolve_backend("auto") == "warp"
    assert resolve_backend("auto", api.SMALL_BATCH + 1) == "warp"
    assert resolve_backend("auto", api.SMALL_BATCH + 1, "parallel") == "mjx"  # Warp runs sequential only
    assert resolve_backend("auto", api.SMALL_BATCH) == "mujoco"
    assert resolve_backend("auto", 3) == "mujoco"
    assert resolve_backend("mjx", 3) == "mjx" and resolve_backend("warp", 3) == "warp"
    monkeypatch.setattr(warp_backend, "available", lambda: False)
    assert resolve_backend("auto", api.SMALL_BATCH + 1) == "mjx"
    monkeypatch.setattr(api, "_gpu_present", lambda: False)
    assert resolve_backend("auto", 10_000) == "mujoco"


def test_render_draws_a_large_mesh_without_the_optional_decimation(mug_scene, monkeypatch):
    """An object mesh over 3 000 faces is decimated for the picture where trimesh can (its optional
    fast_simplification package), else drawn whole, never an ImportError."""
    import dataclasses
    import types

    import trimesh
    from matplotlib.figure import Figure

    from catgrasp_jax.sim.render import draw_state

    big = mug_scene.obj.mesh.subdivide_to_size(0.01)
    assert 3000 < len(big.faces) < 30_000

    def missing(*args, **kwargs):
        raise ImportError("No module named 'fast_simplification'")

    monkeypatch.setattr(trimesh.Trimesh, "simplify_quadric_decimation", missing)
    setup = dataclasses.replace(mug_scene, obj=types.SimpleNamespace(mesh=big))
    ax = Figure().add_subplot(projection="3d")
    draw_state(ax, setup, mug_scene.model.qpos0.copy())
    faces = np.asarray(ax.collections[0]._faces)  # matplotlib's (F, 3, 3) polygons
    assert faces.shape == (len(big.faces), 3, 3)


def test_render_writes_png(mug_scene, tmp_path):
    from catgrasp_jax.sim.render import render_trial

    path = render_trial(
        mug_scene, np.array(side_pose(mug_scene.obj)), tmp_path / "grasp.png", spread=0.0, config=TrialConfig.quick()
    )
    assert path.stat().st_size > 20_000
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_pictures_keep_equal_axes(mug_scene, tmp_path, monkeypatch):
    """Metres are metres on every axis: on 3ba32b7 the trial picture's z range was cut at the table
    (shorter than x and y in an equal box), so a level table looked sloped."""
    from catgrasp_jax.sim import render

    drawn = []
    monkeypatch.setattr(render, "save_figure", lambda fig, path: drawn.append(fig) or path)
    render.render_trial(mug_scene, np.array(side_pose(mug_scene.obj)), tmp_path / "g.png", config=TrialConfig.quick())
    render.render_hand(tmp_path / "h.png")
    axes = [ax for fig in drawn for ax in fig.axes if hasattr(ax, "get_zlim")]
    assert len(axes) >= 4
    for ax in axes:
        spans = np.array([np.ptp(ax.get_xlim()), np.ptp(ax.get_ylim()), np.ptp(ax.get_zlim())])
        box = np.asarray(ax.get_box_aspect())
        np.testing.assert_allclose(spans / spans[0], box / box[0], rtol=1e-6)


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_mjx_matches_c_mujoco_on_probe_poses(mug_scene, mug_pair, monkeypatch):
    """Parity: >= 90 % equal outcomes on 32 good and bad probe poses (short schedule), batched in
    MJX over poses and over two mugs of the category at once (swapped geom sizes and masses), in
    chunks of 16 (a large call's chunks are put back in the order of the trials)."""
    from catgrasp_jax.sim import trial as driver
    from catgrasp_jax.sim.quality import epsilon_qhull

    setups = mug_pair
    poses, spreads, _ = probe_poses(mug_scene.obj, 32, seed=0)
    index = np.arange(32) % 2
    config = TrialConfig.quick()
    ref = run_trials(setups, poses, spread=spreads, config=config, backend="mujoco", object_index=index)
    seen = []
    exact = driver.exact_small_epsilon  # the trial driver's (``trial.screened_trials``)
    monkeypatch.setattr(driver, "exact_small_epsilon", lambda *a: seen.append(a) or exact(*a))
    mjx = run_trials(setups, poses, spread=spreads, config=config, backend="mjx", object_index=index, max_batch=16)
    monkeypatch.undo()
    # The contacts that come back with the MJX trials are each trial's counted hand-object set, and
    # the host turns the search's small epsilons into qhull's on them.
    ((search, pos, inward, mask, com, rho, _),) = seen
    live = mjx.outcome != COLLISION
    np.testing.assert_array_equal(mask.sum(axis=1), mjx.contacts[live])
    out = mjx.epsilon[live]
    small = np.flatnonzero((search > 0) & (search < 0.1))
    assert len(small) >= 1  # 3 of the 17 free placements here
    for i in small:
        exact = epsilon_qhull(pos[i][mask[i]], inward[i][mask[i]], com[i], rho[i])
        assert out[i] == pytest.approx(exact if exact > 1e-5 else -1.0, rel=1e-5)  # below 1e-5: no closure
        assert search[i] >= out[i] * (1 - 1e-4)
    agree = np.mean(ref.outcome == mjx.outcome)
    assert agree >= 0.9, (ref.outcome, mjx.outcome)
    assert len(set(ref.outcome.tolist())) >= 3  # the probe set holds successes and failures
    both = (ref.epsilon > 0) & (mjx.epsilon > 0)
    assert np.median(np.abs(ref.epsilon[both] - mjx.epsilon[both]) / ref.epsilon[both]) < 0.1
    assert not np.any(mjx.nonfinite)
    # Colliding placements stop at step 1 in both back ends, with the same penetration read-out.
    for res in (ref, mjx):
        hit = res.outcome == COLLISION
        assert 4 <= hit.sum() < 28  # the probes hold colliding and free placements
        assert np.all(res.epsilon[hit] == -1.0) and np.all(res.contacts[hit] == 0) and not np.any(res.lifted[hit])
        np.testing.assert_array_equal(hit, res.penetration > config.collision_depth)
    # (The depths themselves differ where the placements collide deeply: MJX's primitive-pair
    # routines are not C MuJoCo's; both are far past the threshold there.)
    # fixed_batch=16 runs the same chunks of 16 through the same program: the same results, bitwise.
    # (One compiled shape: each batch size is a program of its own, a minute to compile on this CPU.)
    fixed = run_trials(setups, poses, spread=spreads, config=config, object_index=index, fixed_batch=16, backend="mjx")
    for name in ("outcome", "epsilon", "shift", "contacts"):
        np.testing.assert_array_equal(getattr(fixed, name), getattr(mjx, name))


def test_object_batch_needs_one_topology(mug_scene, bottle_scene):
    from catgrasp_jax.sim.mjx_backend import object_fields

    with pytest.raises(CatgraspInputError, match="topolog"):
        object_fields([mug_scene, bottle_scene])
    fields = object_fields([mug_scene, build_setup(make_object("mug", 2))])
    assert fields["geom_size"].shape[0] == 2 and float(fields["mass"][0]) != float(fields["mass"][1])


@pytest.mark.parametrize("backend", ["mjx", "warp"])
def test_batched_back_ends_run_one_call_per_topology(mug_pair, bottle_scene, backend, monkeypatch):
    """Objects of two topologies in one call (two mugs and a bottle, as a model of imported meshes
    has): ``run_trials`` splits it into one batch per topology, each with its topology's setups and
    indices into them, and puts every result back at its trial."""
    from catgrasp_jax.sim import mjx_backend, warp_backend
    from catgrasp_jax.sim.trial import TrialResult

    bottle = bottle_scene
    setups = [mug_pair[0], bottle, mug_pair[1]]
    index = np.array([1, 0, 2, 1, 0, 0])
    poses = np.column_stack([np.arange(6) * 0.01, np.zeros((6, 2)), np.zeros((6, 2)), np.full(6, np.pi / 2)])
    calls = []

    def fake(part, config, quality, mesh=None, **options):
        calls.append(([sc.obj.name for sc in part.setups], part.index.tolist()))
        n = len(part.index)
        owner = np.array([next((k for k, sc in enumerate(setups) if sc is part.setups[i]), -1) for i in part.index])
        zeros = np.zeros(n)
        # epsilon carries the pose (which trial), contacts the setup it ran on (which object).
        return TrialResult(owner, part.hand7[:, 0], owner, zeros, zeros, zeros > 0, zeros, zeros > 0)

    monkeypatch.setattr(mjx_backend, "run_batch_mjx", fake)
    monkeypatch.setattr(warp_backend, "run_batch_warp", fake)
    res = run_trials(setups, poses, object_index=index, backend=backend)
    mug0, mug2, bot = (sc.obj.name for sc in (mug_pair[0], mug_pair[1], bottle))
    assert calls == [([mug0, mug2], [0, 1, 0, 0]), ([bot], [0, 0])]
    np.testing.assert_array_equal(res.contacts, index)
    np.testing.assert_allclose(res.epsilon, poses[:, 0], atol=1e-12)
    # A part keeps every setup of its topology, used or not (one fields shape from call to call);
    # a topology without trials makes no call.
    calls.clear()
    run_trials(setups, poses[:3], object_index=np.array([0, 1, 0]), backend=backend)
    assert calls == [([mug0, mug2], [0, 0]), ([bot], [0])]
    calls.clear()
    run_trials(setups, poses[:2], object_index=np.array([1, 1]), backend=backend)
    assert calls == [([bot], [0, 0])]
    # One topology: one call with the setups as given.
    calls.clear()
    run_trials(mug_pair, poses[:2], object_index=np.array([1, 0]), backend=backend)
    assert calls == [([mug0, mug2], [1, 0])]
    # Two imported-like objects of one convex piece each: the same primitive types, other vertices
    # (which MJX does not swap per object): apart. The same mesh twice: together.
    box, cylinder = (mesh_object(name, m) for name, m in (("box", BOX), ("cylinder", CYLINDER)))
    assert box.topology != cylinder.topology and [p.type for p in box.primitives] == ["mesh"]
    calls.clear()
    pieces = [build_setup(box), build_setup(cylinder), build_setup(mesh_object("box_again", BOX))]
    run_trials(pieces, poses[:3], object_index=np.array([0, 1, 2]), backend=backend)
    assert calls == [(["box", "box_again"], [0, 1]), (["cylinder"], [0])]


BOX = trimesh.creation.box([0.06, 0.06, 0.1])
CYLINDER = trimesh.creation.cylinder(0.03, 0.1, sections=12)


def mesh_object(name, mesh):
    """An object of one convex mesh piece resting on the table, as ``import_mesh`` makes them."""
    from catgrasp_jax.objects.base import Part, Primitive, build_object

    mesh = mesh.copy()
    mesh.apply_translation([0.0, 0.0, -mesh.bounds[0][2]])
    piece = Primitive("mesh", np.zeros(3), np.zeros(3), vertices=np.asarray(mesh.vertices))
    return build_object(name, "imported", {}, [piece], [Part(mesh, 700.0)])


def touching_hand_object(setup, traj):
    """Points and inward normals of a trajectory's closed-grasp hand-object contacts, read here
    independently of the back ends' own read-out."""
    c = traj.grasp_contacts
    hand, body = set(setup.hand_geoms.tolist()), set(setup.object_geoms.tolist())
    sel = [
        k
        for k in range(len(c.dist))
        if c.dist[k] < 0 and {int(c.geom1[k]), int(c.geom2[k])} & hand and {int(c.geom1[k]), int(c.geom2[k])} & body
    ]
    inward = np.array([c.normal[k] * (-1.0 if int(c.geom1[k]) in body else 1.0) for k in sel])
    return c.pos[sel], inward


def test_epsilon_of_simulated_contacts_matches_qhull(mug_scene):
    """The JAX epsilon of a real closed grasp equals qhull's on the same contacts (within 5 %)."""
    from catgrasp_jax.sim.quality import epsilon_qhull

    obj = mug_scene.obj
    checked = 0
    for pose in (side_pose(obj), side_pose(obj, gap=0.015, height=0.65), side_pose(obj, gap=0.035, height=0.5)):
        res, traj = run_trial_steps(mug_scene, np.array(pose), spread=0.0, config=TrialConfig.quick())
        pos, inward = touching_hand_object(mug_scene, traj)
        ref = epsilon_qhull(pos, inward, traj.grasp_com, mug_scene.max_radius)
        assert len(pos) == int(res.contacts)
        if ref > 0:
            assert float(res.epsilon) == pytest.approx(ref, rel=0.05)
            checked += 1
        else:
            assert float(res.epsilon) == -1.0
    assert checked >= 1


def test_friction_has_one_source_the_contacts_and_the_epsilon_share_it(mug_scene, monkeypatch):
    """The hand-object friction is the hand's pad friction unless the physics sets another; the contact
    pairs are simulated with it and the epsilon's cones are built with it (a setup at 0.7 scores its
    grasps as qhull does at mu 0.7, not at 1.0); one trial call refuses setups of different physics."""
    from catgrasp_jax.physics import PhysicsConfig
    from catgrasp_jax.sim import mujoco_backend
    from catgrasp_jax.sim.quality import QualityOptions, epsilon_qhull
    from catgrasp_jax.sim.trial import setup_quality

    obj = mug_scene.obj
    assert mug_scene.hand_friction == mug_scene.hand.pad_friction == 1.0
    slippery = build_setup(obj, PhysicsConfig(hand_friction=0.7))
    pairs = slippery.model.pair_friction[np.isin(slippery.model.pair_geom1, slippery.hand_geoms)]
    assert len(pairs) and np.all(pairs[:, :2] == 0.7)
    assert setup_quality(slippery, QualityOptions()).mu == 0.7
    assert setup_quality(slippery, QualityOptions(friction=0.3)).mu == 0.3  # a caller's own value stays
    checked = 0
    for pose in (side_pose(obj), side_pose(obj, gap=0.015, height=0.65), side_pose(obj, gap=0.035, height=0.5)):
        res, traj = run_trial_steps(slippery, np.array(pose), spread=0.0, config=TrialConfig.quick())
        pos, inward = touching_hand_object(slippery, traj)
        ref = epsilon_qhull(pos, inward, traj.grasp_com, slippery.max_radius, mu=0.7)
        if ref > 0:
            assert float(res.epsilon) == pytest.approx(ref, rel=0.05)
            assert ref < epsilon_qhull(pos, inward, traj.grasp_com, slippery.max_radius, mu=1.0)
            checked += 1
    assert checked >= 2
    seen = []
    monkeypatch.setattr(mujoco_backend, "run_batch_mujoco", lambda batch, config, quality, **kw: seen.append(quality))
    run_trials(slippery, np.array(side_pose(obj)), backend="mujoco")
    assert seen[0].mu == 0.7
    with pytest.raises(CatgraspInputError, match="share their hand and their physics"):
        run_trials([mug_scene, slippery], np.zeros((2, 6)), object_index=np.array([0, 1]), backend="mujoco")


def test_small_epsilon_of_a_tool_grasp_is_qhulls_exact_value():
    """The shipped hammer grasp of the smallest epsilon (about 0.05: a thin wrench space, where the JAX
    search alone can land above the nearest facet) reads out qhull's exact value; the search alone is
    an upper bound of it."""
    from catgrasp_jax.data import default_model
    from catgrasp_jax.sim.quality import QualityOptions, epsilon_qhull

    model = default_model("hammer")
    demo = min(model.demonstrations, key=lambda d: d.quality)
    setup = build_setup(model.objects[demo.object_index])
    res, traj = run_trial_steps(setup, np.asarray(demo.theta), spread=demo.spread)
    search, _ = run_trial_steps(
        setup, np.asarray(demo.theta), spread=demo.spread, quality=QualityOptions(exact_below=0.0)
    )
    pos, inward = touching_hand_object(setup, traj)
    ref = epsilon_qhull(pos, inward, traj.grasp_com, setup.max_radius)
    assert 0 < ref < QualityOptions().exact_below
    assert float(res.epsilon) == pytest.approx(ref, rel=1e-5)
    assert float(search.epsilon) >= ref * (1 - 1e-4)


def test_epsilon_on_hand_object_slots_equals_the_full_contact_list(mug_scene):
    """The C path cuts each contact list to its hand-object contacts before the epsilon search (16
    slots instead of 48; sets one by one or padded): the epsilon and the count stay those of the full
    padded list (table contacts, separated pairs and padding are masked out of it anyway)."""
    import jax.numpy as jnp

    from catgrasp_jax.sim.mujoco_backend import _quality_batch
    from catgrasp_jax.sim.quality import QualityOptions
    from catgrasp_jax.sim.trial import ContactSet, grasp_metrics

    obj = mug_scene.obj
    poses = [side_pose(obj), side_pose(obj, gap=0.015, height=0.65), side_pose(obj, gap=0.035, height=0.5)]
    poses.append([0.0, 0.0, obj.params["height"] + 0.09, np.pi, 0.0, 0.0])  # from above
    sets, coms = [], []
    for pose in poses:
        _, traj = run_trial_steps(mug_scene, np.array(pose), spread=0.0, config=TrialConfig.quick())
        sets.append(traj.grasp_contacts)
        coms.append(traj.grasp_com)
    sets, coms = sets * 2, np.array(coms * 2)  # 8 sets: the padded (vmapped) shape too
    assert any(int(np.sum(s.dist < 0)) > 0 for s in sets)

    def stack(attr):
        return jnp.asarray(np.stack([getattr(s, attr) for s in sets]))

    full_eps, full_count, *_ = grasp_metrics(
        jnp.asarray(mug_scene.hand_geoms),
        jnp.asarray(mug_scene.object_geoms),
        ContactSet(
            stack("dist").astype(jnp.float32),
            stack("pos").astype(jnp.float32),
            stack("normal").astype(jnp.float32),
            stack("geom1"),
            stack("geom2"),
        ),
        jnp.asarray(coms, jnp.float32),
        jnp.float32(mug_scene.max_radius),
    )
    for chosen in (sets[:3], sets):  # one by one, and padded to a batch of 8
        eps, count = _quality_batch(mug_scene, chosen, coms[: len(chosen)], QualityOptions())
        np.testing.assert_array_equal(count, np.asarray(full_count)[: len(chosen)])
        # The annealed float32 search over 16 slots or 48 (masked) lands within 1 % of itself (0.5 %
        # on these sets; ``test_default_models``: a batch's shape moves it by up to ~1 %).
        np.testing.assert_allclose(eps, np.asarray(full_eps)[: len(chosen)], rtol=1e-2, atol=1e-5)
    assert np.any(np.asarray(full_eps) > 0)


def test_step_controls_are_one_definition_for_numpy_and_jax(mug_scene):
    """``trial.step_controls`` gives the same controls from NumPy over a whole phase (the C path) and
    from JAX one step at a time (the MJX scan), with and without locked fingers."""
    import jax.numpy as jnp

    from catgrasp_jax.sim.mujoco_backend import _controls
    from catgrasp_jax.sim.trial import lock_targets, make_schedule, pose_to_qpos7_numpy, step_controls

    sched = make_schedule(mug_scene, TrialConfig.quick())
    rng = np.random.default_rng(3)
    poses = np.column_stack([rng.uniform(-0.1, 0.1, (2, 3)), rng.uniform(-np.pi, np.pi, (2, 3))])
    h7, o7 = pose_to_qpos7_numpy(poses), pose_to_qpos7_numpy(np.zeros((2, 6)))
    spread = np.array([0.0, 0.4])
    qpos = np.tile(mug_scene.model.qpos0, (2, 1))
    qpos[:, mug_scene.finger_qpos[2:]] = rng.uniform(0.2, 1.2, (2, 6))
    lock = lock_targets(mug_scene, qpos)
    shares = np.array([[1.0, 1.0, 1.0], [0.0, 0.5, 1.0]])  # the second trial: finger 1 stays open
    m = mug_scene.model
    for start, stop, lk in ((0, sched.close_steps, None), (sched.close_steps, sched.steps, lock)):
        rows = _controls(mug_scene, sched, h7, o7, spread, start, stop, lk, fingers=shares)
        for t in (start, (start + stop) // 2, stop - 1):
            for i in range(2):
                c = step_controls(
                    mug_scene,
                    *(jnp.asarray(a[t]) for a in (sched.flex, sched.lift, sched.accel, sched.hold)),
                    jnp.asarray(h7[i]),
                    jnp.asarray(o7[i]),
                    jnp.asarray(spread[i]),
                    mug_scene.obj.mass,
                    fingers=jnp.asarray(shares[i]),
                    lock=None if lk is None else jnp.asarray(lk[i]),
                    xp=jnp,
                )
                order = (c.ctrl, c.xfrc_applied, c.eq_active, c.mocap_pos, c.mocap_quat)  # mj_getState's
                flat = np.concatenate([np.ravel(np.asarray(x)) for x in order])
                np.testing.assert_allclose(rows[i, t - start], flat, atol=1e-6)
    # Locked targets: where the joint is plus the servo's limit over its gain, inside the range.
    from catgrasp_jax.hand.barrett import servo_table

    table = servo_table()[1:]
    q = qpos[:, mug_scene.finger_qpos[2:]]
    np.testing.assert_allclose(lock, np.clip(q + table[:, 1] / table[:, 0], table[:, 2], table[:, 3]))
    closing = _controls(mug_scene, sched, h7, o7, spread, sched.close_steps - 1, sched.close_steps, fingers=shares)
    np.testing.assert_allclose(closing[1, 0, 1:4], [0.0, 0.5 * sched.flex[-1], sched.flex[-1]], atol=1e-6)
    assert rows.shape[-1] == m.nu + 6 * m.nbody + m.neq + 7 * m.nmocap


def test_locked_worm_drives_hold_the_fingers_where_they_stalled(mug_scene):
    """After closing, the finger joints stay within a few degrees through lift and disturbances (the
    worm drives hold; up to 7 deg on the slab wall as the contacts settle); servos aimed at 144 deg let a
    thumb swing 40-80 deg as the mug slid."""
    setup = mug_scene
    res, traj = run_trial_steps(setup, [0.0, 0.0, 0.117, np.pi, 0.0, 0.0], spread=0.0, record_every=20)
    from catgrasp_jax.sim.trial import make_schedule

    sched = make_schedule(setup)
    after = traj.qpos[sched.close_steps // 20 + 1 :, setup.finger_qpos[2:]]
    assert int(res.outcome) == SUCCESS
    assert np.max(np.ptp(after, axis=0)) < np.deg2rad(8.0), np.rad2deg(np.ptp(after, axis=0))


@pytest.mark.parametrize("category", ["mug", "knife"])
def test_negative_controls_never_succeed_in_c_mujoco(category):
    """An open hand, a hand 5 cm out of reach, fingers closing on air and a one-finger touch never hold
    the object (full schedule): physics that makes everything stick would pass them."""
    from catgrasp_jax.testing.probes import negative_controls

    cases = negative_controls(category)
    assert {c.name.rsplit("/", 1)[1] for c in cases} == {"open", "5cm", "air", "one_finger"}
    for case in cases:
        res = run_trials(case.setup, case.poses, spread=case.spreads, fingers=case.fingers, backend="mujoco")
        assert not np.any(res.outcome == SUCCESS), (case.name, res.outcome)
        assert not np.any(res.lifted), (case.name, res.outcome)


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_negative_controls_never_succeed_in_mjx(mug_pair):
    """The same controls in MJX (short schedule; the mug's top task and the side task's open hand and
    one finger), in the program the parity test compiles (the same setups, in chunks of 16)."""
    from catgrasp_jax.testing.probes import negative_controls

    cases = [c for c in negative_controls("mug", setup=mug_pair[0]) if "/handle/" not in c.name]
    cases = [c for c in cases if "/top/" in c.name or c.name.endswith(("/open", "/one_finger"))]
    poses = np.concatenate([c.poses for c in cases])
    res = run_trials(
        mug_pair,
        poses,
        spread=np.concatenate([c.spreads for c in cases]),
        config=TrialConfig.quick(),
        backend="mjx",
        object_index=np.zeros(len(poses), dtype=int),
        fingers=np.concatenate([c.fingers for c in cases]),
        max_batch=16,
    )
    assert not np.any(res.outcome == SUCCESS), res.outcome
    assert not np.any(res.lifted)


def test_batch_chunks_cover_every_trial_once_in_few_shapes():
    from catgrasp_jax.sim.trial import batch_chunks

    for n in (0, 1, 7, 8, 9, 255, 256, 257, 4095, 4096, 4097, 10_000):
        for max_batch, fixed in ((4096, None), (256, None), (None, None), (4096, 512), (None, 8)):
            chunks = batch_chunks(n, max_batch, fixed)
            covered = np.concatenate([np.arange(s, s + c) for s, c, _ in chunks] or [np.zeros(0, int)])
            np.testing.assert_array_equal(covered, np.arange(n))
            assert all(0 < c <= size for _, c, size in chunks)
            sizes = {size for _, _, size in chunks}
            if fixed is not None:
                assert sizes <= {fixed}  # one compiled shape, whatever n
            else:
                assert all(size == 8 or (size & (size - 1)) == 0 for size in sizes)  # power-of-two buckets
                if max_batch is not None:
                    assert max(sizes, default=0) <= max_batch
                    assert len(sizes) <= 2  # chunks of max_batch, the last padded, or one bucket
    with pytest.raises(ValueError, match="fixed_batch"):
        batch_chunks(10, 4096, 0)


def test_finer_batch_buckets_pad_less_and_keep_the_power_of_two_ones():
    """``steps`` sizes per octave: every size holds its n, pads at most n / steps past it (the
    power-of-two buckets up to n), the octave's powers of two stay sizes, and steps=1 is the
    power-of-two rule."""
    from catgrasp_jax.sim.trial import batch_chunks, padded_batch_size

    n = np.arange(1, 70_000)
    for steps in (1, 2, 4, 8):
        size = np.array([padded_batch_size(int(k), steps) for k in n])
        assert np.all(size >= n) and np.all(size >= 8)
        big = n > 8
        assert np.all(size[big] - n[big] < n[big] / steps), steps
        assert np.all(np.diff(size) >= 0)  # more trials never get a smaller program
        powers = 1 << np.arange(3, 17)
        assert set(powers) <= set(size.tolist())
        octave = size[(n > 1024) & (n <= 2048)]
        assert len(set(octave.tolist())) == steps  # steps programs per octave
    assert [padded_batch_size(k) for k in (1, 9, 17, 1000, 17_408)] == [8, 16, 32, 1024, 32_768]
    assert padded_batch_size(17_408, 4) == 20_480 and padded_batch_size(5_967, 4) == 6_144
    assert batch_chunks(17_408, 65_536, None, 4) == [(0, 17_408, 20_480)]
    # Past max_batch the last chunk takes its own bucket with finer steps, max_batch with one step.
    assert batch_chunks(9_000, 8_192, None, 4) == [(0, 8_192, 8_192), (8_192, 808, 896)]
    assert batch_chunks(9_000, 8_192) == [(0, 8_192, 8_192), (8_192, 808, 8_192)]
    with pytest.raises(ValueError, match="power of two"):
        padded_batch_size(100, 3)


def test_mjx_calls_on_the_cpu_stay_under_the_deadlock_size(mug_scene, monkeypatch):
    """XLA's CPU back end deadlocks in trial calls of more than ``CPU_MAX_WORLDS`` worlds, so MJX on
    the CPU splits every batch (default, ``max_batch`` or ``fixed_batch``) into calls no larger."""
    import jax

    from catgrasp_jax.sim import mjx_backend

    assert jax.default_backend() == "cpu"
    sequential = mjx_backend.cpu_max_batch(mug_scene, TrialConfig())
    parallel = mjx_backend.cpu_max_batch(mug_scene, TrialConfig(disturbances="parallel"))
    assert (sequential, parallel) == (64, 8)  # powers of two: one compiled bucket size
    assert sequential * 1 <= mjx_backend.CPU_MAX_WORLDS and parallel * 6 <= mjx_backend.CPU_MAX_WORLDS

    seen = []

    class Stop(Exception):
        pass

    def spy(fn, arrays, fields, max_batch, mesh, fixed_batch=None):
        seen.append((len(arrays[0]), max_batch, fixed_batch))
        raise Stop  # the sizes are decided before the first call; nothing needs to run

    monkeypatch.setattr(mjx_backend, "_dispatch", spy)
    poses = np.tile(probe_poses(mug_scene.obj, 4)[0], (50, 1))  # 200 trials
    for options in ({}, {"fixed_batch": 512}):
        with pytest.raises(Stop):
            run_trials(mug_scene, poses, backend="mjx", **options)
    with pytest.raises(Stop):
        run_trials(mug_scene, poses, config=TrialConfig(disturbances="parallel"), backend="mjx", max_batch=4096)
    assert seen == [(200, 64, None), (200, 64, 64), (200, 8, None)]


def test_one_driver_screens_runs_the_rest_scores_small_epsilons_exactly_and_merges(monkeypatch):
    """``trial.screened_trials``, the call every back end makes: the trials that collide at placement
    stop there (COLLISION, never run), the others run once, in order; where the back end hands back the
    closed contacts, the search's epsilons in (0, ``exact_below``) become qhull's (on that trial's
    torque scale) and larger ones stay; the results come back in trial order."""
    from catgrasp_jax.sim import trial
    from catgrasp_jax.sim.quality import QualityOptions

    config = TrialConfig()
    depth = np.array([0.0, 1.0, 0.0, 0.0, 1.0])  # trials 1 and 4 collide
    ran = []

    def run(live):
        ran.append(live.copy())
        m = len(live)
        res = trial.collision_result(np.zeros(m))._replace(
            outcome=np.full(m, SUCCESS, np.int32), epsilon=np.array([0.05, 0.5, 0.02], np.float32)
        )
        k = np.zeros((m, 2, 3))
        return res, trial.ClosedContacts(k, k, np.ones((m, 2), bool), np.zeros((m, 3)))

    calls = []

    def exact(eps, pos, normal, mask, com, rho, quality):
        calls.append((np.asarray(eps).copy(), np.asarray(rho).copy()))
        return np.where((eps > 0) & (eps < quality.exact_below), 0.01, eps).astype(np.float32)

    monkeypatch.setattr(trial, "exact_small_epsilon", exact)
    rho = np.array([0.1, 0.2, 0.3, 0.4, 0.5])
    res = trial.screened_trials(5, lambda: depth, run, config, QualityOptions(), rho)
    assert [r.tolist() for r in ran] == [[0, 2, 3]]
    assert res.outcome.tolist() == [SUCCESS, COLLISION, SUCCESS, SUCCESS, COLLISION]
    np.testing.assert_allclose(res.epsilon, [0.01, -1.0, 0.5, 0.01, -1.0])
    np.testing.assert_array_equal(calls[0][1], [0.1, 0.3, 0.4])
    # a back end that scored exactly already (C MuJoCo) hands back no contacts: nothing replaced
    res = trial.screened_trials(5, lambda: depth, lambda live: (run(live)[0], None), config, QualityOptions())
    np.testing.assert_allclose(res.epsilon, [0.05, -1.0, 0.5, 0.02, -1.0])
    assert len(calls) == 1
    # every trial colliding: nothing runs
    res = trial.screened_trials(2, lambda: np.ones(2), run, config, QualityOptions(), rho[:2])
    assert res.outcome.tolist() == [COLLISION, COLLISION] and len(ran) == 2
