"""ROS bags in and out (``robot.bags``, ``robot.tf_tree``): bags written here with ``rosbags`` (ROS 1
and ROS 2, SQLite 3 and MCAP; PointCloud2 and depth + CameraInfo; a TF chain of three frames with a
static and a moving transform), planned from, and the output bag read back."""

import numpy as np
import pytest

from catgrasp_jax.errors import CatgraspInputError
from catgrasp_jax.geometry import inverse, matrix_to_quaternion, pose_to_matrix
from catgrasp_jax.robot.tf_tree import TransformTree, slerp

pytest.importorskip("rosbags")

T0 = 1_700_000_000_000_000_000  # ns: the moving transform's first sample
DT = 400_000_000  # ns between its samples; the camera message lies halfway
BASE_FROM_WORLD = np.asarray(pose_to_matrix(np.array([0.6, -0.1, 0.02, 0.0, 0.0, 0.3]), np))


def _rot_z(angle: float) -> np.ndarray:
    return np.asarray(pose_to_matrix(np.array([0.0, 0.0, 0.0, 0.0, 0.0, angle]), np))


def _quat(m: np.ndarray) -> np.ndarray:
    return np.asarray(matrix_to_quaternion(m[:3, :3], np), dtype=float)


@pytest.fixture(scope="module")
def view():
    """A novel mug seen by a Kinect-like camera, and the chain base_link -> head (moving: 2 cm and
    0.1 rad about z between its two samples) -> camera_optical (static) whose composition at the
    camera's stamp is the camera's true pose in the base."""
    from catgrasp_jax.objects import make_object
    from catgrasp_jax.perception import partial_view
    from catgrasp_jax.perception.camera import kinect_camera
    from catgrasp_jax.perception.depth import Intrinsics

    camera = kinect_camera(target=np.array([0.02, -0.01, 0.05]), distance=0.8, elevation_deg=40, azimuth_deg=150)
    v = partial_view(make_object("mug", 201), np.array([0.02, -0.01, 0.0, 0.0, 0.0, 0.7]), camera, seed=1)
    camera_to_base = BASE_FROM_WORLD @ camera.pose
    head0 = np.asarray(pose_to_matrix(np.array([0.1, 0.0, 0.5, 0.0, 0.2, 0.0]), np))
    head1 = head0 @ _rot_z(0.1)
    head1[:3, 3] += [0.02, 0.0, 0.0]
    head_mid = head0 @ _rot_z(0.05)  # halfway: the mean translation, half the turn
    head_mid[:3, 3] += [0.01, 0.0, 0.0]
    head_to_camera = np.asarray(inverse(head_mid, np)) @ camera_to_base
    cloud = (np.asarray(inverse(camera.pose, np)) @ np.c_[v.points, np.ones(len(v.points))].T).T[:, :3]
    return {
        "depth_mm": np.round(v.depth * 1000.0).astype(np.uint16),
        "intrinsics": Intrinsics.from_camera(camera),
        "cloud": cloud.astype(np.float32),
        "camera_to_base": camera_to_base,
        "head": (head0, head1),
        "head_to_camera": head_to_camera,
    }


def _tf_messages(store, view, ros1: bool):
    """(topic, stamp, message) of /tf (the head's two samples) and /tf_static (head -> camera)."""
    types = store.types

    def header(stamp, frame):
        t = types["builtin_interfaces/msg/Time"](sec=stamp // 10**9, nanosec=stamp % 10**9)
        if ros1:
            return types["std_msgs/msg/Header"](seq=0, stamp=t, frame_id=frame)
        return types["std_msgs/msg/Header"](stamp=t, frame_id=frame)

    def stamped(stamp, parent, child, m):
        q = _quat(m)
        tr = types["geometry_msgs/msg/Transform"](
            translation=types["geometry_msgs/msg/Vector3"](x=m[0, 3], y=m[1, 3], z=m[2, 3]),
            rotation=types["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]),
        )
        return types["geometry_msgs/msg/TransformStamped"](
            header=header(stamp, parent), child_frame_id=child, transform=tr
        )

    tf = types["tf2_msgs/msg/TFMessage"]
    out = [("/tf_static", T0, tf(transforms=[stamped(T0, "head", "camera_optical", view["head_to_camera"])]))]
    for k, m in enumerate(view["head"]):
        out.append(("/tf", T0 + k * 2 * DT, tf(transforms=[stamped(T0 + k * 2 * DT, "base_link", "head", m)])))
    return out, header


def _camera_messages(store, view, header, kind: str, stamp: int = T0 + DT, encoding: str = "16UC1"):
    types = store.types
    if kind == "cloud":
        pts = view["cloud"]
        fields = [
            types["sensor_msgs/msg/PointField"](name=n, offset=4 * k, datatype=7, count=1) for k, n in enumerate("xyz")
        ]
        msg = types["sensor_msgs/msg/PointCloud2"](
            header=header(stamp, "camera_optical"),
            height=1,
            width=len(pts),
            fields=fields,
            is_bigendian=False,
            point_step=12,
            row_step=12 * len(pts),
            data=np.frombuffer(pts.tobytes(), np.uint8),
            is_dense=True,
        )
        return [("/camera/points", stamp, msg)]
    depth = view["depth_mm"]
    intr = view["intrinsics"]
    image = types["sensor_msgs/msg/Image"](
        header=header(stamp, "camera_optical"),
        height=depth.shape[0],
        width=depth.shape[1],
        encoding=encoding,
        is_bigendian=0,
        step=2 * depth.shape[1],
        data=np.frombuffer(depth.astype("<u2").tobytes(), np.uint8),
    )
    info_type = types["sensor_msgs/msg/CameraInfo"]
    k = [intr.fx, 0.0, intr.cx, 0.0, intr.fy, intr.cy, 0.0, 0.0, 1.0]
    fields = {f: None for f in info_type.__dataclass_fields__}
    lower = "k" in fields
    roi = types["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
    info = info_type(
        **{
            "header": header(stamp, "camera_optical"),
            "height": depth.shape[0],
            "width": depth.shape[1],
            "distortion_model": "plumb_bob",
            ("d" if lower else "D"): np.zeros(5),
            ("k" if lower else "K"): np.array(k),
            ("r" if lower else "R"): np.eye(3).ravel(),
            ("p" if lower else "P"): np.zeros(12),
            "binning_x": 0,
            "binning_y": 0,
            "roi": roi,
        }
    )
    return [("/camera/depth", stamp, image), ("/camera/info", stamp, info)]


def _write_bag(path, view, kind: str, version: str, views: int = 1, tf: bool = True, encoding: str = "16UC1"):
    from rosbags.typesys import Stores, get_typestore

    ros1 = version == "ros1"
    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    if ros1:  # rosbags' Noetic store lacks tf2_msgs
        from rosbags.typesys import get_types_from_msg

        store.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"))
    if ros1:
        from rosbags.rosbag1 import Writer

        writer, serialize = Writer(path), store.serialize_ros1
    else:
        from rosbags.rosbag2 import StoragePlugin, Writer

        plugin = StoragePlugin.MCAP if version == "ros2-mcap" else StoragePlugin.SQLITE3
        writer, serialize = Writer(path, version=9, storage_plugin=plugin), store.serialize_cdr
    transforms, header = _tf_messages(store, view, ros1)
    camera = [
        m for k in range(views) for m in _camera_messages(store, view, header, kind, T0 + DT + k * DT // 2, encoding)
    ]
    messages = sorted((transforms if tf else []) + camera, key=lambda m: m[1])
    with writer:
        conns = {}
        for topic, stamp, msg in messages:
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msg.__msgtype__, typestore=store)
            writer.write(conns[topic], stamp, serialize(msg, msg.__msgtype__))
    return path


# --------------------------------------------------------------------------- the TF tree


def test_a_chain_of_transforms_composes_and_interpolates_as_tf_does():
    tree = TransformTree()
    a = np.asarray(pose_to_matrix(np.array([0.3, 0.1, 0.2, 0.1, -0.2, 0.4]), np))
    b = np.asarray(pose_to_matrix(np.array([-0.1, 0.05, 0.0, 0.3, 0.0, -0.5]), np))
    tree.add("world", "base", 0, a[:3, 3], _quat(a), static=True)
    tree.add("base", "arm", 0, np.zeros(3), _quat(np.eye(4)))
    tree.add("base", "arm", 10, np.array([0.2, 0.0, 0.0]), _quat(_rot_z(0.6)))
    tree.add("world", "camera", 0, b[:3, 3], _quat(b), static=True)
    mid = _rot_z(0.15)
    mid[:3, 3] = [0.05, 0.0, 0.0]  # a quarter of the way
    expected = np.asarray(inverse(b, np)) @ a @ mid  # arm -> camera at t = 2.5
    np.testing.assert_allclose(tree.lookup("camera", "arm", 2.5), expected, atol=1e-12)
    np.testing.assert_allclose(tree.lookup("arm", "camera", 2.5) @ expected, np.eye(4), atol=1e-12)
    np.testing.assert_allclose(tree.lookup("world", "world", 3), np.eye(4))
    assert tree.root("arm") == "world" and tree.time_range("camera", "arm") == (0, 10)
    q = slerp(_quat(np.eye(4)), -_quat(_rot_z(0.6)), 0.5)  # -q is the same turn: the shorter way
    np.testing.assert_allclose(np.abs(q), np.abs(_quat(_rot_z(0.3))), atol=1e-12)
    with pytest.raises(CatgraspInputError, match="from 0.000 s to 0.000 s, not at"):
        tree.lookup("camera", "arm", 11)  # no extrapolation
    tree.add("map", "odom", 0, np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]), static=True)
    with pytest.raises(CatgraspInputError, match="separate TF trees.*'world' and 'map'"):
        tree.lookup("odom", "arm", 5)
    with pytest.raises(CatgraspInputError, match="not in the TF data; its frames are arm, base, camera"):
        tree.lookup("base", "gripper", 0)
    with pytest.raises(CatgraspInputError, match="two parents"):
        tree.add("map", "arm", 0, np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]))


# --------------------------------------------------------------------------- bags in


@pytest.mark.parametrize(
    ("kind", "version"), [("cloud", "ros1"), ("depth", "ros2"), ("depth", "ros2-mcap"), ("cloud", "ros2")]
)
def test_a_bag_gives_the_view_and_the_camera_pose_at_its_stamp(tmp_path, view, kind, version):
    from catgrasp_jax.robot.bags import from_bag

    path = _write_bag(tmp_path / ("in.bag" if version == "ros1" else "in"), view, kind, version)
    topics = (
        {"cloud_topic": "/camera/points"}
        if kind == "cloud"
        else {"depth_topic": "/camera/depth", "camera_info_topic": "/camera/info"}
    )
    obs = from_bag(path, **topics)
    assert obs.base_frame == "base_link" and obs.frame_id == "camera_optical" and obs.stamp == T0 + DT
    np.testing.assert_allclose(obs.camera_to_base, view["camera_to_base"], atol=1e-9)
    if kind == "cloud":
        np.testing.assert_array_equal(obs.cloud, view["cloud"].astype(np.float64))
    else:
        np.testing.assert_array_equal(obs.depth, view["depth_mm"])
        assert obs.intrinsics == view["intrinsics"]
    assert from_bag(path, base_frame="head", **topics).camera_to_base == pytest.approx(view["head_to_camera"], abs=1e-9)


def test_bag_errors_name_what_the_bag_has(tmp_path, view):
    from catgrasp_jax.robot.bags import bag_observations, from_bag

    path = _write_bag(tmp_path / "in.bag", view, "cloud", "ros1")
    with pytest.raises(
        CatgraspInputError,
        match=r"no cloud topic '/points'; its topics: /camera/points \(sensor_msgs/msg/PointCloud2\), /tf",
    ):
        from_bag(path, cloud_topic="/points")
    with pytest.raises(CatgraspInputError, match="carries sensor_msgs/msg/PointCloud2, not the depth type"):
        from_bag(path, depth_topic="/camera/points", camera_info_topic="/camera/points")
    with pytest.raises(
        CatgraspInputError, match="frame 'tool0' is not in the TF data; its frames are base_link, camera_optical, head"
    ):
        from_bag(path, cloud_topic="/camera/points", base_frame="tool0")
    with pytest.raises(CatgraspInputError, match="no message from 5 s into the bag"):
        from_bag(path, cloud_topic="/camera/points", time=5.0)
    with pytest.raises(CatgraspInputError, match="needs its camera info topic"):
        from_bag(path, depth_topic="/camera/depth")
    with pytest.raises(CatgraspInputError, match="either a cloud topic"):
        next(bag_observations(path))
    with pytest.raises(FileNotFoundError, match="does not exist"):
        from_bag(tmp_path / "missing.bag", cloud_topic="/camera/points")


# --------------------------------------------------------------------------- plans and bags out


def test_a_plan_from_a_bag_is_the_plan_of_its_files_and_its_messages_read_back(tmp_path, view, mug_model):
    """The same view from a ROS 2 bag, a ROS 1 bag and PNG + JSON files: the same grasp to 1e-9; the
    output bags (ROS 1, ROS 2 SQLite 3 and MCAP) read back to the grasp's poses."""
    import json

    from PIL import Image
    from rosbags.highlevel import AnyReader

    from catgrasp_jax.perception.depth import load_depth, load_intrinsics
    from catgrasp_jax.robot.bags import GRASP_TOPICS, candidate_matrices, from_bag, moveit_grasp, write_grasp_bag
    from catgrasp_jax.robot.frames import load_transform
    from catgrasp_jax.robot.planning import plan_robot

    topics = dict(depth_topic="/camera/depth", camera_info_topic="/camera/info")
    obs = from_bag(_write_bag(tmp_path / "in", view, "depth", "ros2"), **topics)
    ros1 = from_bag(_write_bag(tmp_path / "in.bag", view, "depth", "ros1"), **topics)
    Image.fromarray(view["depth_mm"]).save(tmp_path / "depth.png")  # the same view as files
    intr = view["intrinsics"]
    (tmp_path / "camera.json").write_text(json.dumps({"fx": intr.fx, "fy": intr.fy, "cx": intr.cx, "cy": intr.cy}))
    (tmp_path / "camera_to_base.json").write_text(json.dumps(view["camera_to_base"].tolist()))
    options = dict(backend="mujoco", validate=False)
    from_files = plan_robot(
        mug_model,
        "side",
        load_transform(tmp_path / "camera_to_base.json"),
        depth=load_depth(tmp_path / "depth.png"),
        intrinsics=load_intrinsics(tmp_path / "camera.json"),
        frame_id="base_link",
        **options,
    )
    grasp = plan_robot(mug_model, "side", **obs.plan_inputs(), **options)
    from_ros1 = plan_robot(mug_model, "side", **ros1.plan_inputs(), **options)
    assert grasp.status == from_files.status == from_ros1.status == "ok"
    for name in ("grasp", "pre_grasp", "lift"):
        np.testing.assert_allclose(getattr(grasp, name).matrix, getattr(from_files, name).matrix, atol=1e-9)
        np.testing.assert_allclose(getattr(from_ros1, name).matrix, getattr(from_files, name).matrix, atol=1e-9)
    for out in (tmp_path / "out.bag", tmp_path / "out_sqlite", tmp_path / "out_mcap"):
        write_grasp_bag(out, grasp, obs.stamp, obs.base_frame, storage="mcap" if out.name == "out_mcap" else "sqlite3")
        with AnyReader([out]) as reader:
            got = {}
            for conn, stamp, raw in reader.messages():
                got[conn.topic] = (stamp, reader.deserialize(raw, conn.msgtype))
        assert set(got) == set(GRASP_TOPICS.values())
        for name in ("grasp", "pre_grasp", "lift"):
            stamp, msg = got[GRASP_TOPICS[name]]
            pose = getattr(grasp, name)
            assert stamp == obs.stamp and msg.header.frame_id == "base_link"
            p, q = msg.pose.position, msg.pose.orientation
            np.testing.assert_allclose([p.x, p.y, p.z], pose.position, atol=1e-12)
            np.testing.assert_allclose([q.x, q.y, q.z, q.w], pose.quaternion, atol=1e-12)
        poses = got[GRASP_TOPICS["candidates"]][1].poses
        assert len(poses) == len(grasp.plan.candidates) >= 1
        first = candidate_matrices(grasp)[0]
        np.testing.assert_allclose(
            [poses[0].position.x, poses[0].position.y, poses[0].position.z], first[:3, 3], atol=1e-12
        )
    with pytest.raises(CatgraspInputError, match="exists"):
        write_grasp_bag(tmp_path / "out.bag", grasp, obs.stamp)
    record = moveit_grasp(grasp, obs.stamp)
    assert record["grasp_pose"]["header"]["frame_id"] == "base_link"
    assert record["pre_grasp_approach"]["desired_distance"] == pytest.approx(0.10)
    assert record["post_grasp_retreat"]["desired_distance"] == pytest.approx(0.10)
    approach = record["pre_grasp_approach"]["direction"]["vector"]
    np.testing.assert_allclose(
        [approach[k] for k in "xyz"], grasp.grasp.matrix[:3, 2], atol=1e-9
    )  # along the palm's +z
    assert record["grasp_posture"]["points"][0]["positions"][0] == pytest.approx(grasp.spread)


def test_catgrasp_plan_reads_a_bag_and_writes_ros_messages(tmp_path, view, capsys):
    import json

    from ruamel.yaml import YAML

    from catgrasp_jax.cli import main
    from catgrasp_jax.data import default_model_path

    path = _write_bag(tmp_path / "in.bag", view, "cloud", "ros1")
    args = [
        "plan",
        "--model",
        str(default_model_path("mug")),
        "--task",
        "side",
        "--bag",
        str(path),
        "--cloud-topic",
        "/camera/points",
        "--no-validate",
        "--backend",
        "mujoco",
        "--json",
        str(tmp_path / "p.json"),
        "--bag-out",
        str(tmp_path / "out"),
        "--grasp-yaml",
        str(tmp_path / "g.yaml"),
    ]
    assert main(args) == 0
    answer = json.loads((tmp_path / "p.json").read_text())
    assert answer["grasp"]["header"]["frame_id"] == "base_link" and answer["stamp"]["nanosec"] == (T0 + DT) % 10**9
    record = YAML(typ="safe").load((tmp_path / "g.yaml").read_text())
    assert record["grasp_pose"]["pose"]["position"]["x"] == pytest.approx(answer["grasp"]["pose"]["position"]["x"])
    assert (tmp_path / "out" / "metadata.yaml").exists()
    assert main(args) == 2  # the output bag exists now: refused before planning
    assert "exists" in capsys.readouterr().err
    assert (
        main(
            [
                "plan",
                "--model",
                str(default_model_path("mug")),
                "--task",
                "side",
                "--bag",
                str(path),
                "--cloud-topic",
                "/nope",
            ]
        )
        == 2
    )
    assert "its topics: /camera/points" in capsys.readouterr().err


def test_batch_plans_every_view_of_a_bag_and_resumes(tmp_path, view):
    import json

    from catgrasp_jax.data import default_model_path
    from catgrasp_jax.planner import PlannerConfig
    from catgrasp_jax.robot.bag_batch import run_bag_batch

    path = _write_bag(tmp_path / "in", view, "cloud", "ros2", views=3)
    config = PlannerConfig(validate=False, backend="mujoco")
    args = dict(cloud_topic="/camera/points", config=config, progress=False)
    first = run_bag_batch(default_model_path("mug"), path, "side", tmp_path / "out", **args)
    assert (first.total, first.planned, first.skipped, first.failed) == (3, 3, 0, 0)
    again = run_bag_batch(default_model_path("mug"), path, "side", tmp_path / "out", **args)
    assert (again.planned, again.skipped) == (0, 3)  # resumed: every view has its result
    stamps = sorted(int(p.stem) for p in (tmp_path / "out" / "scenes").glob("*.json"))
    assert stamps == [T0 + DT, T0 + DT + DT // 2, T0 + 2 * DT]
    result = json.loads((tmp_path / "out" / "scenes" / f"{T0 + DT}.json").read_text())
    assert result["status"] == "ok" and result["grasp"]["header"]["frame_id"] == "base_link"
    sparse = run_bag_batch(default_model_path("mug"), path, "side", tmp_path / "sparse", every=2, **args)
    assert sparse.total == 2 and json.loads((tmp_path / "sparse" / "summary.json").read_text())["planned"] == 2
    from catgrasp_jax.cli import main

    command = ["batch", "--model", str(default_model_path("mug")), "--task", "side", "--bag", str(path),
               "--cloud-topic", "/camera/points", "--every", "3", "--out", str(tmp_path / "cli"), "--no-validate",
               "--backend", "mujoco", "--no-progress"]  # fmt: skip
    assert main(command) == 0
    assert json.loads((tmp_path / "cli" / "summary.json").read_text())["total"] == 1
    assert main([*command, "--scenes", str(tmp_path)]) == 2  # --scenes and --bag: one of them


def test_every_malformed_bag_is_one_line_and_exit_2(tmp_path, view, capsys):
    from catgrasp_jax.cli import main
    from catgrasp_jax.data import default_model_path

    good = _write_bag(tmp_path / "good.bag", view, "depth", "ros1")
    truncated = tmp_path / "truncated.bag"
    truncated.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    empty = _write_bag(tmp_path / "empty.bag", view, "depth", "ros1", views=0, tf=False)
    depth = ["--depth-topic", "/camera/depth", "--camera-info-topic", "/camera/info"]
    cases = {
        "missing topic": ([good, "--cloud-topic", "/points"], "its topics: /camera/depth (sensor_msgs/msg/Image)"),
        "wrong encoding": (
            [_write_bag(tmp_path / "rgb.bag", view, "depth", "ros1", encoding="rgb8"), *depth],
            "'rgb8'",
        ),
        "no TF": ([_write_bag(tmp_path / "notf.bag", view, "depth", "ros1", tf=False), *depth], "no /tf or /tf_static"),
        "no TF path": ([good, *depth, "--base-frame", "map"], "frame 'map' is not in the TF data; its frames are"),
        "empty bag": ([empty, *depth], "its topics: none"),
        "truncated file": ([truncated, *depth], "not a readable ROS 1 or ROS 2 bag"),
        "not a bag": ([tmp_path / "notes.bag", *depth], "not a readable ROS 1 or ROS 2 bag"),
    }
    (tmp_path / "notes.bag").write_text("not a bag")
    for name, (args, words) in cases.items():
        rc = main(["plan", "--model", str(default_model_path("mug")), "--task", "side", "--bag", *map(str, args)])
        err = capsys.readouterr().err.strip()
        assert rc == 2, (name, err)
        assert err.startswith("catgrasp: error: ") and "\n" not in err and words in err, (name, err)


@pytest.mark.parametrize("name", ["frames.bag", "frames"])
def test_the_depth_bag_of_the_benchmarks_reads_back(tmp_path, view, name):
    from catgrasp_jax.robot.bags import bag_observations
    from catgrasp_jax.testing.bags import write_depth_bag

    depths = [view["depth_mm"], view["depth_mm"][::-1].copy()]
    path = write_depth_bag(tmp_path / name, depths, view["intrinsics"], view["camera_to_base"], start_ns=T0, period=0.5)
    got = list(bag_observations(path, depth_topic="/camera/depth", camera_info_topic="/camera/info"))
    assert [o.stamp for o in got] == [T0, T0 + 500_000_000] and got[0].base_frame == "base_link"
    for obs, depth in zip(got, depths, strict=True):
        np.testing.assert_array_equal(obs.depth, depth)
        np.testing.assert_allclose(obs.camera_to_base, view["camera_to_base"], atol=1e-12)
        assert obs.intrinsics == view["intrinsics"]
