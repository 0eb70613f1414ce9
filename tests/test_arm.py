"""Arms: forward kinematics against MuJoCo's, the Jacobian, the batched IK, reach and link checks."""

import math

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from catgrasp_jax.arm import ARMS, LBR4, PANDA, flange_pose, get_arm, hinge_frames, jacobian, manipulability
from catgrasp_jax.arm.ik import IKOptions, solve
from catgrasp_jax.arm.mjcf import arm_model
from catgrasp_jax.arm.reach import ArmLimits, Mount, arm_path, flange_targets, reach_refusal, reach_sphere
from catgrasp_jax.errors import CatgraspInputError
from catgrasp_jax.optimize import Bounds, limits_penalty, reach_penalty


def _configs(arm, count, seed=0):
    return np.random.default_rng(seed).uniform(arm.lower_array, arm.upper_array, size=(count, arm.dof))


@pytest.mark.parametrize("arm", list(ARMS.values()), ids=list(ARMS))
def test_forward_kinematics_equals_mujocos_on_random_configurations(arm):
    model = arm_model(arm)
    data = mujoco.MjData(model)
    q = _configs(arm, 200)
    frames, flange = hinge_frames(arm, q, np)
    with jax.enable_x64(True):
        flange_jax = np.asarray(flange_pose(arm, jnp.asarray(q)))
    for k in range(len(q)):
        data.qpos[:] = q[k]
        mujoco.mj_kinematics(model, data)
        np.testing.assert_allclose(data.site_xpos[0], flange[k, :3, 3], atol=1e-9)
        np.testing.assert_allclose(data.site_xmat[0].reshape(3, 3), flange[k, :3, :3], atol=1e-9)
        np.testing.assert_allclose(data.xpos[1:], frames[k, :, :3, 3], atol=1e-9)
        np.testing.assert_allclose(data.xaxis[:], frames[k, :, :3, 2], atol=1e-9)  # hinge axes = frame z
    np.testing.assert_allclose(flange_jax, flange, atol=1e-9)
    # float32 JAX (the IK's precision) within 1e-5 m
    np.testing.assert_allclose(np.asarray(flange_pose(arm, jnp.asarray(q, jnp.float32))), flange, atol=1e-5)


def test_panda_ready_pose_puts_the_flange_where_franka_says():
    """Franka's ready pose (0, -pi/4, 0, -3pi/4, 0, pi/2, pi/4): flange at (0.307, 0, 0.590) m facing down."""
    flange = flange_pose(PANDA, np.array(PANDA.home), np)
    np.testing.assert_allclose(flange[:3, 3], [0.3069, 0.0, 0.5903], atol=2e-4)
    np.testing.assert_allclose(flange[:3, 2], [0.0, 0.0, -1.0], atol=1e-9)


@pytest.mark.parametrize("arm", [PANDA, LBR4], ids=["panda", "lbr4"])
def test_jacobian_is_the_derivative_of_the_flange_pose(arm):
    q = _configs(arm, 5, seed=3)
    flange, jac = jacobian(arm, q, np)
    h = 1e-6
    for i in range(arm.dof):
        step = np.zeros(arm.dof)
        step[i] = h
        ahead, behind = flange_pose(arm, q + step, np), flange_pose(arm, q - step, np)
        linear = (ahead[:, :3, 3] - behind[:, :3, 3]) / (2 * h)
        np.testing.assert_allclose(jac[:, :3, i], linear, atol=1e-6)
        # angular velocity: vee of dR Rᵀ
        d_rot = (ahead[:, :3, :3] - behind[:, :3, :3]) / (2 * h) @ np.swapaxes(flange[:, :3, :3], 1, 2)
        omega = np.stack([d_rot[:, 2, 1], d_rot[:, 0, 2], d_rot[:, 1, 0]], axis=1)
        np.testing.assert_allclose(jac[:, 3:, i], omega, atol=1e-6)
    assert np.all(manipulability(arm, q, np) > 0)
    # a stretched LBR4+ (every joint 0) is singular: the shoulder, elbow and wrist axes line up
    assert float(manipulability(LBR4, np.zeros(7), np)) < 1e-9


@pytest.mark.parametrize("arm", [PANDA, LBR4], ids=["panda", "lbr4"])
def test_ik_solves_poses_sampled_from_forward_kinematics(arm):
    q = _configs(arm, 600, seed=11)
    targets = flange_pose(arm, q, np)
    result = solve(arm, targets)
    assert result.q.shape == (600, arm.dof)
    assert result.solved.mean() >= 0.99
    reached = flange_pose(arm, result.q.astype(float), np)
    ok = result.solved
    assert np.max(np.linalg.norm(reached[ok, :3, 3] - targets[ok, :3, 3], axis=1)) <= 1.2e-3
    cos = (np.einsum("kij,kij->k", reached[ok, :3, :3], targets[ok, :3, :3]) - 1.0) / 2.0
    assert np.max(np.arccos(np.clip(cos, -1.0, 1.0))) <= 0.012
    assert np.all(result.q >= arm.lower_array - 1e-6) and np.all(result.q <= arm.upper_array + 1e-6)


def test_ik_prefers_the_reference_configuration_and_refuses_bad_input():
    q = np.array(PANDA.home) + 0.1
    target = flange_pose(PANDA, q, np)
    near = solve(PANDA, target, q_ref=q)
    assert near.solved and np.max(np.abs(near.q - q)) < 0.02  # from its own solution it stays there
    far = target.copy()
    far[0, 3] = 2.0  # 2 m out: beyond the Panda's 0.855 m
    assert not solve(PANDA, far).solved
    with pytest.raises(CatgraspInputError, match="finite"):
        solve(PANDA, np.full((4, 4), np.nan))
    with pytest.raises(CatgraspInputError, match="7 joint angles"):
        solve(PANDA, target, q_ref=np.zeros(6))
    with pytest.raises(CatgraspInputError, match="round"):
        solve(PANDA, target, options=IKOptions(rounds=()))
    with pytest.raises(CatgraspInputError, match="unknown arm 'ur5'"):
        get_arm("ur5")


def _top_grasp(x, z=0.15):
    g = np.eye(4)
    g[:3, :3] = np.diag([1.0, -1.0, -1.0])  # palm's approach (+z) pointing down
    g[:3, 3] = [x, 0.0, z]
    return g


def test_reach_penalty_is_zero_in_the_shell_and_steers_outside_back_in():
    mount = Mount.make(PANDA)
    sphere = reach_sphere(mount)
    bounds = Bounds.table(0.0).with_reach(sphere.centre, sphere.offset, sphere.r_min, sphere.r_max)
    inside = jnp.array([0.5, 0.0, 0.15, math.pi, 0.0, 0.0])  # a top grasp 0.5 m out
    outside = jnp.array([1.3, 0.0, 0.15, math.pi, 0.0, 0.0])
    assert float(reach_penalty(inside, bounds)) == 0.0
    assert float(reach_penalty(outside, bounds)) > 1e3
    assert float(reach_penalty(outside, Bounds.table(0.0))) == 0.0  # no arm: no penalty
    grad = jax.grad(lambda x: limits_penalty(x, bounds))(outside)
    assert float(grad[0]) > 0.0  # descending it pulls the palm back toward the arm
    with pytest.raises(CatgraspInputError, match="r_min < r_max"):
        Bounds.table(0.0).with_reach(sphere.centre, sphere.offset, 0.9, 0.5)
    # every sampled reachable configuration's palm is inside the shell
    q = _configs(PANDA, 2000, seed=5)
    palms = flange_pose(PANDA, q, np) @ mount.palm_matrix
    assert np.all(sphere.distance(palms) <= sphere.r_max) and np.all(sphere.distance(palms) >= sphere.r_min)


def test_arm_path_reaches_a_top_grasp_and_names_what_blocks_others():
    mount = Mount.make(PANDA)
    grasp = _top_grasp(0.5)
    pre, lift = grasp.copy(), grasp.copy()
    pre[2, 3] += 0.10
    lift[2, 3] += 0.10
    path = arm_path(mount, {"pre_grasp": pre, "grasp": grasp, "lift": lift}, table_to_base=np.eye(4))
    assert path.ok, path.reason
    reached = flange_pose(PANDA, path.q, np) @ mount.palm_matrix
    np.testing.assert_allclose(reached[1], grasp, atol=2e-3)
    assert np.max(np.abs(path.q[0] - path.q[1])) < 0.6  # the pre-grasp starts near the grasp's configuration
    assert np.all(path.manipulability > 0)
    np.testing.assert_allclose(flange_targets(mount, grasp), path.flange[1], atol=2e-3)
    assert arm_path(mount, {"grasp": _top_grasp(1.5)}).reason.startswith("unreachable")
    # a table 0.45 m above the arm's base: the links from the shoulder down are in it
    table = np.eye(4)
    table[2, 3] = 0.45
    blocked = arm_path(mount, {"grasp": _top_grasp(0.5, z=0.6)}, table_to_base=table)
    assert "into the table" in blocked.reason
    # the links through an observed object
    wall = np.stack(np.meshgrid(np.linspace(0.0, 0.4, 40), [0.0], np.linspace(0.3, 0.8, 40)), -1).reshape(-1, 3)
    through = arm_path(mount, {"grasp": grasp}, cloud_base=wall)
    assert "through the observed object" in through.reason


def test_arm_limits_check_candidates_in_a_batch_and_refuse_far_objects():
    mount = Mount.make(LBR4)
    lift = np.array([0.0, 0.0, 0.10])
    limits = ArmLimits(mount, np.eye(4), 0.10, lift, np.eye(4), None)
    poses = np.array([[0.5, 0.0, 0.15, math.pi, 0.0, 0.0], [1.4, 0.0, 0.15, math.pi, 0.0, 0.0]])
    reasons = limits.violations(poses)
    assert reasons[0] == "" and reasons[1].startswith("unreachable by the arm")
    # the same limits seen from a table frame 0.5 m in front of the arm: the same verdicts
    base_to_table = np.eye(4)
    base_to_table[0, 3] = -0.5
    moved = limits.in_frame(base_to_table)
    assert moved.violations(poses - np.array([0.5, 0, 0, 0, 0, 0])) == reasons
    far = np.random.default_rng(0).normal([2.0, 0.0, 0.1], 0.02, size=(200, 3))
    assert reach_refusal(mount, far).startswith("unreachable: the object's nearest point is")
    assert reach_refusal(mount, far - np.array([1.5, 0.0, 0.0])) == ""


def test_the_reach_term_moves_the_optimum_into_the_arms_reach():
    from catgrasp_jax.geometry import pose_to_matrix
    from catgrasp_jax.optimize import solve as optimise
    from catgrasp_jax.testing.synthetic import synthetic_scenes

    scenes = synthetic_scenes(4, seed=0)
    free = optimise(scenes, task="top")
    offset = reach_sphere(Mount.make(PANDA)).offset
    palms = np.asarray(pose_to_matrix(np.asarray(free.pose, dtype=float), np))
    wrist = palms[:, :3, :3] @ offset + palms[:, :3, 3]
    r_max = 0.30
    centre = wrist - (r_max + 0.05) * np.array([1.0, 0.0, 0.0])  # each free optimum 5 cm out of reach
    bounds = Bounds(
        *(np.broadcast_to(np.asarray(getattr(Bounds.unbounded(), f)), (4,) + np.shape(getattr(Bounds.unbounded(), f)))
          for f in ("lower", "upper", "cone_axis", "cone_cos")),
        reach_centre=centre, reach_offset=np.broadcast_to(offset, (4, 3)),
        reach_min=np.zeros(4), reach_max=np.full(4, r_max),
    )  # fmt: skip
    held = optimise(scenes, task="top", bounds=bounds)
    palms = np.asarray(pose_to_matrix(np.asarray(held.pose, dtype=float), np))
    reach = np.linalg.norm(palms[:, :3, :3] @ offset + palms[:, :3, 3] - centre, axis=1)
    assert np.all(reach <= r_max + 0.005)  # pulled in to the shell (the penalty leaves mm outside)
    assert np.all(np.asarray(held.log_objective) < np.asarray(free.log_objective))  # at a price


def test_the_refusal_names_a_palm_pose_the_arm_reaches_toward_the_object():
    from catgrasp_jax.arm.reach import nearest_reachable_palm

    mount = Mount.make(LBR4)
    direction = np.array([0.98, 0.16, -0.11])
    palm = nearest_reachable_palm(mount, direction)
    assert palm is not None
    np.testing.assert_allclose(palm[:3, 2], direction / np.linalg.norm(direction), atol=1e-9)  # approaching it
    assert solve(LBR4, flange_targets(mount, palm[None])).solved[0]
    far = np.random.default_rng(0).normal([2.0, 0.3, 0.1], 0.02, size=(200, 3))
    assert "a palm pose the arm reaches there" in reach_refusal(mount, far)


def test_the_panda_refusal_falls_back_to_a_reached_pose_of_the_seed_table():
    from catgrasp_jax.arm.reach import nearest_reachable_palm

    mount = Mount.make(PANDA)  # its joint 6 cannot point the hand straight out along the line
    direction = np.array([1.0, 0.0, 0.0])
    palm = nearest_reachable_palm(mount, direction)
    assert palm is not None
    assert palm[:3, 2] @ direction >= 0.5  # approaching within 60 deg of the line
    assert palm[0, 3] > 0.6  # well out toward the object, not a pose near the shoulder
    assert solve(PANDA, flange_targets(mount, palm[None])).solved[0]
    far = np.random.default_rng(0).normal([2.0, 0.0, 0.3], 0.02, size=(200, 3))
    assert "a palm pose the arm reaches there" in reach_refusal(mount, far)
