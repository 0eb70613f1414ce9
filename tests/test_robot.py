"""The robot side: depth images and camera frames in, base-frame grasps out (no HTTP here)."""

import json
import math

import numpy as np
import pytest

from catgrasp_jax.errors import CatgraspInputError, CatgraspWarning
from catgrasp_jax.geometry import inverse, matrix_to_quaternion, pose_to_matrix, quaternion_to_matrix
from catgrasp_jax.perception.depth import Intrinsics, depth_to_points, touches_border
from catgrasp_jax.robot.frames import parse_transform, plane_in_frame, table_frame
from catgrasp_jax.workspace import Workspace

# The robot's base: the table frame (world) seen from a base 60 cm away, turned 0.3 rad, table 2 cm up.
BASE_FROM_WORLD = np.asarray(pose_to_matrix(np.array([0.6, -0.1, 0.02, 0.0, 0.0, 0.3]), np))
MUG_POSE = np.array([0.02, -0.01, 0.0, 0.0, 0.0, 0.7])


@pytest.fixture(scope="module")
def robot_view():
    """A novel mug rendered by a Kinect-like camera, its depth in millimetres, and the transforms."""
    from catgrasp_jax.objects import make_object
    from catgrasp_jax.perception import partial_view
    from catgrasp_jax.perception.camera import kinect_camera

    mug = make_object("mug", 201)
    camera = kinect_camera(target=np.array([0.02, -0.01, 0.05]), distance=0.8, elevation_deg=40, azimuth_deg=150)
    view = partial_view(mug, MUG_POSE, camera, seed=1)
    depth_mm = np.round(view.depth * 1000.0).astype(np.uint16)
    return {
        "view": view,
        "camera": camera,
        "depth_mm": depth_mm,
        "intrinsics": Intrinsics.from_camera(camera),
        "camera_to_base": BASE_FROM_WORLD @ camera.pose,
    }


@pytest.fixture(scope="module")
def robot_plan(mug_model, robot_view):
    from catgrasp_jax.robot.planning import plan_robot

    return plan_robot(
        mug_model,
        "side",
        robot_view["camera_to_base"],
        depth=robot_view["depth_mm"],
        intrinsics=robot_view["intrinsics"],
        backend="mujoco",
    )


# --------------------------------------------------------------------------- quaternions and frames


def test_quaternion_round_trip_matches_scipy_to_1e12():
    from scipy.spatial.transform import Rotation

    rot = Rotation.random(500, random_state=3)
    q = matrix_to_quaternion(rot.as_matrix(), np)
    expected = rot.as_quat()
    expected = np.where(expected[:, 3:] < 0, -expected, expected)
    assert q.dtype == np.float64 and np.all(q[:, 3] >= 0)
    np.testing.assert_allclose(q, expected, atol=1e-12)
    np.testing.assert_allclose(quaternion_to_matrix(q, np), rot.as_matrix(), atol=1e-12)
    # the branches of Shepperd's method: identity and half-turns about each axis
    for m in (np.eye(3), np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, 1.0, -1.0]), np.diag([-1.0, -1.0, 1.0])):
        np.testing.assert_allclose(quaternion_to_matrix(matrix_to_quaternion(m, np), np), m, atol=1e-12)


def test_parse_transform_forms_agree_and_bad_ones_are_refused():
    m = BASE_FROM_WORLD
    q = matrix_to_quaternion(m[:3, :3], np)
    as_lists = parse_transform({"position": m[:3, 3].tolist(), "orientation": q.tolist()})
    as_ros = parse_transform(
        {"position": dict(zip("xyz", m[:3, 3], strict=True)), "orientation": dict(zip("xyzw", q, strict=True))}
    )
    np.testing.assert_allclose(parse_transform(m.tolist()), m, atol=1e-15)
    np.testing.assert_allclose(as_lists, m, atol=1e-12)
    np.testing.assert_allclose(as_ros, m, atol=1e-12)
    # A 3x4 [R | t] is the same transform (on 3ba32b7 it was refused).
    np.testing.assert_array_equal(parse_transform(m[:3].tolist()), m)
    # A quaternion a little off unit length (rounded digits) is normalised with a warning; far off, refused
    # (on 3ba32b7 any non-unit quaternion was used silently).
    with pytest.warns(CatgraspWarning, match="normalised"):
        rounded = parse_transform({"position": m[:3, 3].tolist(), "orientation": (q * 1.004).tolist()})
    np.testing.assert_allclose(rounded, m, atol=1e-12)
    with pytest.raises(CatgraspInputError, match="unit quaternion"):
        parse_transform({"position": [0, 0, 0], "orientation": [0.0, 0.0, 0.0, 2.0]})
    bad = [
        (np.eye(3).tolist(), "4x4"),
        ([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 1, 1]], "bottom row"),
        ((np.diag([1.0, 1.0, -1.0, 1.0])).tolist(), "not a rotation"),
        ((2.0 * np.eye(4)).tolist(), "bottom row"),
        ([[float("nan")] * 4] * 4, "non-finite"),
        ({"position": [0, 0, 0], "orientation": [0, 0, 0, 0]}, "unit quaternion"),
        ({"position": [0, 0, 0]}, "orientation"),
        ({"position": [0, 0, 0, 1], "orientation": [0, 0, 0, 1]}, "3 finite"),
    ]
    translated = np.eye(4)
    translated[:3, 3] = [800.0, 0.0, 500.0]
    bad.append((translated.tolist(), "metres"))
    for value, words in bad:
        with pytest.raises(CatgraspInputError, match=words):
            parse_transform(value)


def test_table_frame_of_a_level_table_is_the_base_frame_moved():
    plane = np.array([0.0, 0.0, 1.0, -0.75])  # z = 0.75 in the base
    pts = np.array([[0.5, 0.2, 0.8], [0.52, 0.18, 0.85]])
    frame = table_frame(plane, pts)
    np.testing.assert_allclose(frame[:3, :3], np.eye(3), atol=1e-12)
    np.testing.assert_allclose(frame[:3, 3], [0.51, 0.19, 0.75], atol=1e-12)
    # a plane moved between frames: points on it stay on it
    t = BASE_FROM_WORLD
    on = np.array([0.3, -0.2, 0.75])
    moved = plane_in_frame(plane, t)
    assert abs(moved[:3] @ (t[:3, :3] @ on + t[:3, 3]) + moved[3]) < 1e-12
    tilted = np.array([0.0, math.sin(0.7), math.cos(0.7), 0.0])  # 40 deg
    with pytest.raises(CatgraspInputError, match="camera_to_base"):
        table_frame(tilted, pts)


# --------------------------------------------------------------------------- depth images


def test_depth_back_projection_matches_the_rendered_view():
    from catgrasp_jax.objects import make_object
    from catgrasp_jax.perception import SensorModel, partial_view
    from catgrasp_jax.perception.camera import kinect_camera

    camera = kinect_camera(target=np.array([0.0, 0.0, 0.05]), distance=0.7)
    view = partial_view(make_object("mug", 3), None, camera, SensorModel.ideal())
    intr = Intrinsics.from_camera(camera, depth_scale=1.0)  # the rendered depth is in metres
    points, pixels = depth_to_points(view.depth, intr)
    world = points @ camera.pose[:3, :3].T + camera.pose[:3, 3]
    np.testing.assert_allclose(world, view.points, atol=1e-9)
    assert pixels.shape == (len(points), 2) and touches_border(pixels, view.depth.shape) > 0  # the table does


def test_depth_units_and_shapes_are_checked():
    intr = Intrinsics(500.0, 500.0, 32.0, 24.0, 64, 48)
    metres = np.full((48, 64), 0.8)
    with pytest.raises(CatgraspInputError, match="looks like metres"):
        depth_to_points(metres, intr)  # metres read with the millimetre scale
    with pytest.raises(CatgraspInputError, match="looks like millimetres"):
        depth_to_points(np.full((48, 64), 800.0), Intrinsics(500.0, 500.0, 32.0, 24.0, 64, 48, depth_scale=1.0))
    with pytest.raises(CatgraspInputError, match="no returns"):
        depth_to_points(np.zeros((48, 64)), intr)
    with pytest.raises(CatgraspInputError, match="intrinsics are for"):
        depth_to_points(np.full((40, 64), 800), intr)
    with pytest.raises(CatgraspInputError, match="2-D"):
        depth_to_points(np.full((48, 64, 3), 800), intr)
    points, _ = depth_to_points(np.where(np.arange(64) < 32, 800, 0)[None].repeat(48, 0), intr)
    assert len(points) == 48 * 32 and np.allclose(points[:, 2], 0.8)


def test_intrinsics_from_json_and_ros_camera_info():
    plain = Intrinsics.from_dict({"fx": 525.0, "fy": 526.0, "cx": 319.5, "cy": 239.5, "width": 640, "height": 480})
    ros = Intrinsics.from_dict(
        {"K": [525.0, 0.0, 319.5, 0.0, 526.0, 239.5, 0.0, 0.0, 1.0], "width": 640, "height": 480}, depth_scale=0.001
    )
    assert plain == ros
    np.testing.assert_allclose(plain.matrix, np.array([[525.0, 0, 319.5], [0, 526.0, 239.5], [0, 0, 1]]))
    for bad, words in (
        ({"fx": 500.0}, "fx, fy, cx, cy"),
        ({"fx": 500.0, "fy": 500.0}, "missing cx, cy"),  # on 3ba32b7: "not numbers"
        ({"fx": -1.0, "fy": 500.0, "cx": 1.0, "cy": 1.0}, "> 0"),
        ({"fx": float("nan"), "fy": 500.0, "cx": 1.0, "cy": 1.0}, "finite"),
        ({"K": [1, 2, 3]}, "9 numbers"),
        ({"fx": "a", "fy": 500.0, "cx": 1.0, "cy": 1.0}, "not numbers"),
    ):
        with pytest.raises(CatgraspInputError, match=words):
            Intrinsics.from_dict(bad)


# --------------------------------------------------------------------------- observation


def test_observation_finds_the_table_frame_and_the_object(robot_view):
    from catgrasp_jax.robot.observation import observe_depth

    obs = observe_depth(robot_view["depth_mm"], robot_view["intrinsics"], robot_view["camera_to_base"])
    table = obs.table_to_base
    # the table's normal is the world's z seen from the base (to a fraction of a degree)
    assert math.degrees(math.acos(min(1.0, table[:3, 2] @ BASE_FROM_WORLD[:3, 2]))) < 0.5
    # the table frame's origin lies on the table (world z = 0), under the object
    origin_world = np.asarray(inverse(BASE_FROM_WORLD, np))[:3] @ np.append(table[:3, 3], 1.0)
    assert abs(origin_world[2]) < 0.003 and np.linalg.norm(origin_world[:2] - MUG_POSE[:2]) < 0.03
    # the object's cloud: on the mug (the evaluation's labels), above the table, in the table frame
    truth = robot_view["view"].points[robot_view["view"].on_object]
    assert abs(len(obs.cloud) - len(truth)) < 0.1 * len(truth)
    assert obs.cloud[:, 2].min() > 0.0 and obs.cloud[:, 2].max() < 0.2
    assert np.all(np.isfinite(obs.cloud)) and obs.on_object.sum() == len(obs.cloud)


def test_observation_refuses_what_is_not_a_table_top_view(robot_view):
    from catgrasp_jax.robot.observation import observe_cloud, observe_depth

    view, cam_to_base = robot_view["view"], robot_view["camera_to_base"]
    to_camera = np.asarray(inverse(robot_view["camera"].pose, np))
    object_only = view.points[view.on_object] @ to_camera[:3, :3].T + to_camera[:3, 3]
    with pytest.raises(CatgraspInputError, match="no table plane"):
        observe_cloud(object_only, cam_to_base)
    with pytest.raises(CatgraspInputError, match="millimetres"):
        observe_cloud(1000.0 * (view.points @ to_camera[:3, :3].T + to_camera[:3, 3]), cam_to_base)
    tilted = cam_to_base.copy()
    tilted[:3, :3] = np.asarray(pose_to_matrix(np.array([0, 0, 0, 0.9, 0, 0]), np))[:3, :3] @ tilted[:3, :3]
    with pytest.raises(CatgraspInputError, match="camera_to_base"):
        observe_depth(robot_view["depth_mm"], robot_view["intrinsics"], tilted)
    # A wrong focal length tilts the table too: the error names the intrinsics beside camera_to_base
    # (on 3ba32b7 it blamed camera_to_base alone), and a wrong fx no longer reads as millimetres.
    intr = robot_view["intrinsics"]
    wrong = Intrinsics(100.0, 100.0, intr.cx, intr.cy, intr.width, intr.height)
    with pytest.warns(CatgraspWarning, match="field of view"), pytest.raises(CatgraspInputError) as info:
        observe_depth(robot_view["depth_mm"], wrong, cam_to_base)
    assert "camera_to_base" in str(info.value) and "check fx and fy" in str(info.value)
    # fx = 1 px stretches the view 500-fold sideways: on 3ba32b7 "it looks like millimetres"; the
    # depth along the optical axis is right, so the unit check passes and the warning names fx.
    squeezed = Intrinsics(1.0, intr.fy, intr.cx, intr.cy, intr.width, intr.height)
    with pytest.warns(CatgraspWarning, match="check fx and fy"):
        try:
            observe_depth(robot_view["depth_mm"], squeezed, cam_to_base)
        except CatgraspInputError as exc:
            assert "millimetres" not in str(exc)
    # the object cut by the image border: keep only the image's left part up to the mug's middle
    depth = robot_view["depth_mm"].copy()
    cols = np.nonzero(np.any(depth > 0, axis=0))[0]
    _, pixels = depth_to_points(depth, robot_view["intrinsics"])
    cut = depth[:, : int(np.median(pixels[:, 1]))]
    intr = robot_view["intrinsics"]
    narrow = Intrinsics(intr.fx, intr.fy, intr.cx, intr.cy, cut.shape[1], cut.shape[0])
    assert len(cols) > 0
    with pytest.raises(CatgraspInputError, match="image border|no object"):
        observe_depth(cut, narrow, cam_to_base)


# --------------------------------------------------------------------------- the base-frame plan


def test_robot_grasp_is_the_table_frame_plan_mapped_to_1e6(mug_model, robot_plan):
    from catgrasp_jax.planner import plan

    g = robot_plan
    assert g.status == "ok" and g.reason == ""
    # the same cloud planned in the table frame by hand, with the same settings
    p = plan(g.observation.cloud, mug_model, "side", backend="mujoco", approach_distance=0.1, lazy_validation=True)
    np.testing.assert_array_equal(p.pose, g.plan.pose)
    by_hand = g.table_to_base @ np.asarray(pose_to_matrix(np.asarray(p.pose, np.float64), np))
    np.testing.assert_allclose(g.grasp.matrix, by_hand, atol=1e-6)
    q = g.grasp.quaternion
    np.testing.assert_allclose(quaternion_to_matrix(q, np), by_hand[:3, :3], atol=1e-9)
    # pre-grasp 10 cm back along the approach (+z of the palm), same orientation; lift 10 cm up the table
    np.testing.assert_allclose(g.pre_grasp.position, by_hand[:3, 3] - 0.1 * by_hand[:3, 2], atol=1e-9)
    np.testing.assert_allclose(g.pre_grasp.matrix[:3, :3], by_hand[:3, :3], atol=1e-12)
    np.testing.assert_allclose(g.lift.position - g.grasp.position, 0.1 * g.table_to_base[:3, 2], atol=1e-9)
    # the table frame of this view is the world frame up to a yaw and a shift in the plane
    world_z = BASE_FROM_WORLD[:3, 2]
    assert g.lift.position @ world_z - g.grasp.position @ world_z == pytest.approx(0.1, abs=1e-3)


def test_robot_grasp_json_mirrors_pose_stamped(robot_plan):
    data = json.loads(json.dumps(robot_plan.to_json()))
    assert data["status"] == "ok" and data["expected_stability"] >= 0.5
    for key in ("grasp", "pre_grasp", "lift", "tcp"):
        msg = data[key]
        assert msg["header"] == {"frame_id": "base"}
        assert set(msg["pose"]["position"]) == {"x", "y", "z"}
        assert set(msg["pose"]["orientation"]) == {"x", "y", "z", "w"}
        quat = np.array([msg["pose"]["orientation"][k] for k in "xyzw"])
        assert abs(np.linalg.norm(quat) - 1.0) < 1e-9
    assert data["hand"]["close_command"] == pytest.approx(np.deg2rad(144.0))
    # the TCP: the hand's tcp_in_palm carried into the base frame by the grasp, same orientation
    grasp, tcp = np.array(data["grasp"]["matrix"]), np.array(data["tcp"]["matrix"])
    np.testing.assert_allclose(tcp[:3, 3], grasp[:3, :3] @ np.array(data["hand"]["tcp_in_palm"]) + grasp[:3, 3])
    np.testing.assert_array_equal(tcp[:3, :3], grasp[:3, :3])
    assert data["spread"] == data["hand"]["spread"] and 0.0 <= data["spread"] <= np.pi
    assert {"decode", "segment", "registration", "validation", "total"} <= set(data["timings"])


@pytest.mark.slow
def test_workspace_box_and_cone_bound_the_solver_and_the_checks(mug_model, robot_view, robot_plan):
    from catgrasp_jax.robot.planning import plan_robot

    free = robot_plan.grasp.position
    # a box whose top is 1 cm below the free (side) grasp: the grasp comes out inside it, or the plan refuses
    top = free[2] - 0.01
    box = Workspace.make((0.0, -1.0, -1.0), (2.0, 1.0, top))
    g = plan_robot(
        mug_model,
        "side",
        robot_view["camera_to_base"],
        depth=robot_view["depth_mm"],
        intrinsics=robot_view["intrinsics"],
        workspace=box,
        backend="mujoco",
    )
    assert g.plan.pose is not None
    if g.status == "ok":
        assert g.grasp.position[2] <= top + 1e-6
    for c in g.plan.candidates:  # every candidate outside the box is marked
        pos = g.table_to_base @ np.append(c.pose[:3], 1.0)
        assert (pos[2] > top + 1e-6) == ("outside the workspace" in c.rejected)
    # a cone: the palm's approach within 30 deg of straight down in the base frame
    cone = Workspace.make(approach_axis=(0.0, 0.0, -1.0), approach_angle=math.radians(30.0))
    down = np.array([0.0, 0.0, -1.0])
    for task in ("top", "side"):
        g = plan_robot(
            mug_model,
            task,
            robot_view["camera_to_base"],
            depth=robot_view["depth_mm"],
            intrinsics=robot_view["intrinsics"],
            workspace=cone,
            backend="mujoco",
        )
        if task == "top":  # top grasps come from above: the cone keeps one (validated stable or not)
            chosen = g.plan.candidate
            approach = (g.table_to_base[:3, :3] @ np.asarray(pose_to_matrix(chosen.pose, np))[:3, :3])[:, 2]
            assert "outside the workspace" not in chosen.rejected
            assert approach @ down >= math.cos(math.radians(30.0)) - 1e-3
        for c in g.plan.candidates:  # what is outside the cone is rejected (or collides anyway)
            approach = (g.table_to_base[:3, :3] @ np.asarray(pose_to_matrix(c.pose, np))[:3, :3])[:, 2]
            if approach @ down < math.cos(math.radians(30.0) + 2e-3):
                assert c.rejected


def test_workspace_in_another_frame_and_its_solver_bounds():
    ws = Workspace.make((0.2, -0.3, 0.0), (0.8, 0.3, 0.5), (0.0, 0.0, -1.0), math.radians(40.0))
    yawed = np.asarray(pose_to_matrix(np.array([0.5, 0.0, 0.1, 0.0, 0.0, 0.4]), np))
    moved = ws.in_frame(np.asarray(inverse(yawed, np)))
    inside_base = np.array([0.5, 0.1, 0.3])
    inside = np.asarray(inverse(yawed, np)) @ np.append(inside_base, 1.0)
    down = np.array([math.pi, 0.0, 0.0])  # palm +z pointing down
    assert moved.violation(np.concatenate([inside[:3], down])) == ""
    assert "box" in moved.violation(np.concatenate([inside[:3] + [0, 0, 1.0], down]))
    assert "approach" in moved.violation(np.concatenate([inside[:3], [0.0, 0.0, 0.0]]))
    b = moved.bounds(z_min=0.03)
    assert float(b.lower[2]) == pytest.approx(max(0.03, -0.1)) and float(b.upper[2]) == pytest.approx(0.4)
    assert float(b.cone_cos) == pytest.approx(math.cos(math.radians(40.0)))
    # the hull of the yawed box contains its corners
    lo, hi = np.asarray(b.lower[:3]), np.asarray(b.upper[:3])
    corner = np.asarray(inverse(yawed, np)) @ np.array([0.8, 0.3, 0.5, 1.0])
    assert np.all(corner[:3] >= lo - 1e-9) and np.all(corner[:3] <= hi + 1e-9)
    for args, words in (
        (((0, 0, 0), (0, 1, 1)), "below max"),
        (((0, 0, 0), (1, 1, 1), (0, 0, 0), 0.5), "non-zero"),
        (((0, 0, 0), (1, 1, 1), (0, 0, 1), None), "both"),
        (((0, 0, 0), (1, 1, 1), (0, 0, 1), 4.0), "half-angle"),
    ):
        with pytest.raises(CatgraspInputError, match=words):
            Workspace.make(*args)


@pytest.mark.slow
def test_approach_cone_penalty_is_zero_inside_and_steers_the_solver():
    from catgrasp_jax.optimize import Bounds, approach_penalty, solve
    from catgrasp_jax.testing.synthetic import synthetic_scenes

    cone = Bounds.box(cone_axis=(0.0, 0.0, -1.0), cone_angle=math.radians(20.0))
    assert float(approach_penalty(np.array([0, 0, 0, math.pi, 0, 0]), cone)) == 0.0
    assert float(approach_penalty(np.array([0, 0, 0, 0.0, 0, 0]), cone)) > 1e3
    assert float(approach_penalty(np.array([0, 0, 0, 0.0, 0, 0]), Bounds.unbounded())) == 0.0
    scenes = synthetic_scenes(4, seed=0)
    free = solve(scenes, task="top")
    held = solve(scenes, task="top", bounds=cone)
    rot = np.asarray(pose_to_matrix(np.asarray(held.pose)))[:, :3, 2]
    assert np.all(rot @ np.array([0.0, 0.0, -1.0]) >= math.cos(math.radians(20.0)) - 0.02)
    # off: bit-identical to no bounds at all
    same = solve(scenes, task="top", bounds=Bounds.unbounded())
    np.testing.assert_array_equal(np.asarray(same.pose), np.asarray(free.pose))


def test_lazy_validation_chooses_what_validating_all_chooses(mug_model, robot_plan):
    from catgrasp_jax.planner import plan

    cloud = robot_plan.observation.cloud
    for task in ("top", "side"):
        eager = plan(cloud, mug_model, task, backend="mujoco", lazy_validation=False)
        lazy = plan(cloud, mug_model, task, backend="mujoco", lazy_validation=True)
        assert eager.chosen == lazy.chosen and eager.rule == lazy.rule and eager.status == lazy.status
        np.testing.assert_array_equal(eager.pose, lazy.pose)
        done = [c for c in lazy.candidates if c.validated_on]
        assert len(done) <= len(eager.candidates)
        for c in done:
            match = [e for e in eager.candidates if np.array_equal(e.pose, c.pose)][0]
            assert c.stability == match.stability
    unvalidated = plan(cloud, mug_model, "top", backend="mujoco", validate=False)  # lazy with nothing to run
    assert unvalidated.rule == "objective (not validated)" and not any(c.validated_on for c in unvalidated.candidates)


@pytest.mark.slow
def test_the_same_view_gets_the_same_plan_bit_for_bit_in_separate_processes(tmp_path, robot_view):
    """Table plane, segmentation, registration, solve and validation are deterministic for a seed:
    two fresh interpreters (run side by side) plan one depth image to identical bytes."""
    import subprocess
    import sys

    np.save(tmp_path / "depth.npy", robot_view["depth_mm"])
    np.save(tmp_path / "camera_to_base.npy", robot_view["camera_to_base"])
    intr = robot_view["intrinsics"]
    code = f"""
import numpy as np
from catgrasp_jax.data import default_model
from catgrasp_jax.perception.depth import Intrinsics
from catgrasp_jax.robot.planning import plan_robot
g = plan_robot(default_model("mug"), "side", np.load({str(tmp_path / "camera_to_base.npy")!r}),
               depth=np.load({str(tmp_path / "depth.npy")!r}),
               intrinsics=Intrinsics({intr.fx!r}, {intr.fy!r}, {intr.cx!r}, {intr.cy!r}), backend="mujoco")
print(g.table_to_base.tobytes().hex(), g.plan.pose.tobytes().hex(), g.status, g.plan.chosen)
print([c.pose.tobytes().hex() for c in g.plan.candidates])
"""
    env = {**__import__("os").environ, "JAX_PLATFORMS": "cpu"}
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env
        )
        for _ in range(2)
    ]
    outs = [p.communicate(timeout=600) for p in procs]
    for p, (_out, err) in zip(procs, outs, strict=True):
        assert p.returncode == 0, err[-2000:]
    assert outs[0][0] == outs[1][0] and len(outs[0][0]) > 100


def test_the_robot_picture_keeps_its_frame_labels_apart(robot_plan, tmp_path, monkeypatch):
    """On 3ba32b7 the pre-grasp, grasp and lift labels sat on top of one another."""
    from catgrasp_jax.robot import figure

    drawn = []
    monkeypatch.setattr(figure, "save_figure", lambda fig, path: drawn.append(fig) or path)
    figure.plot_robot_grasp(robot_plan, tmp_path / "grasp.png")
    close = drawn[0].axes[1]
    where = {t.get_text(): np.array(t.get_position_3d(), dtype=float) for t in close.texts}
    assert {"pre-grasp", "grasp", "lift"} <= set(where)
    for a, b in (("pre-grasp", "grasp"), ("grasp", "lift"), ("pre-grasp", "lift")):
        assert np.linalg.norm(where[a] - where[b]) > 0.03, (a, b)


def test_an_arm_gives_joint_configurations_a_picture_and_refuses_what_it_cannot_reach(mug_model, robot_view, tmp_path):
    from catgrasp_jax.arm import PANDA, flange_pose
    from catgrasp_jax.arm.reach import Mount
    from catgrasp_jax.robot.planning import plan_robot

    inputs = dict(depth=robot_view["depth_mm"], intrinsics=robot_view["intrinsics"], backend="mujoco")
    grasp = plan_robot(mug_model, "top", robot_view["camera_to_base"], arm="panda", **inputs)
    assert grasp.status == "ok", grasp.reason
    answer = json.loads(json.dumps(grasp.to_json()))
    arm = answer["arm"]
    assert arm["name"] == "panda" and arm["ok"] and set(arm["joints"]) == {"pre_grasp", "grasp", "lift"}
    mount = Mount.make(PANDA)
    for name in ("pre_grasp", "grasp", "lift"):
        q = np.array(arm["joints"][name])
        assert np.all(q >= PANDA.lower_array) and np.all(q <= PANDA.upper_array)
        palm = flange_pose(PANDA, q, np) @ mount.palm_matrix  # the joints put the palm on the answer's pose
        np.testing.assert_allclose(palm[:3, 3], np.array(answer[name]["matrix"])[:3, 3], atol=1.5e-3)
        assert arm["manipulability"][name] > 0
    np.testing.assert_allclose(arm["tcp_in_flange"], mount.palm_matrix)
    from catgrasp_jax.robot.figure import _arm_chain, plot_robot_grasp

    chain = _arm_chain(grasp, "grasp")  # what the picture draws: base ... flange, palm
    np.testing.assert_allclose(chain[0], np.zeros(3), atol=1e-12)
    np.testing.assert_allclose(chain[-1], grasp.grasp.position, atol=1.5e-3)
    assert plot_robot_grasp(grasp, tmp_path / "arm.png").stat().st_size > 10_000
    # the same scene 1.6 m from the arm: refused before any planning, with where it could reach
    far = np.asarray(pose_to_matrix(np.array([1.6, -0.1, 0.02, 0.0, 0.0, 0.3]), np)) @ robot_view["camera"].pose
    with pytest.raises(CatgraspInputError, match=r"unreachable: .* nearest reachable point toward it"):
        plan_robot(mug_model, "top", far, arm="panda", **inputs)
