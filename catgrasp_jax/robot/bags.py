"""ROS bags in and out without a ROS installation (the ``rosbags`` package: ROS 1 ``.bag`` files and
ROS 2 bag directories, SQLite 3 or MCAP storage).

In: ``from_bag(path, cloud_topic=...)`` or ``from_bag(path, depth_topic=..., camera_info_topic=...)``
returns a ``BagObservation``: the camera-frame cloud of a ``sensor_msgs/PointCloud2`` (x, y, z as
float32 or float64; NaN points dropped), or the depth of a ``sensor_msgs/Image`` (``16UC1`` /
``mono16`` in millimetres, REP 118, or ``32FC1`` in metres; NaN -> no return) with the intrinsics of
the ``sensor_msgs/CameraInfo`` nearest in time; the camera-to-base transform at the message's
header stamp from ``/tf`` and ``/tf_static`` (``robot.tf_tree``: the chain composed, each moving edge
interpolated); its stamp and frames. ``plan_robot(model, task, **obs.plan_inputs())`` plans from it.
``bag_observations`` yields every message of the topic (or one every ``every``) that has a transform.

Out: ``write_grasp_bag(path, grasp, stamp)`` writes the grasp, pre-grasp and lift as
``geometry_msgs/PoseStamped`` on ``/catgrasp/grasp``, ``/catgrasp/pre_grasp`` and ``/catgrasp/lift`` and the
planner's candidates as a ``geometry_msgs/PoseArray`` on ``/catgrasp/candidates`` (a ``.bag`` path: ROS 1;
any other: a ROS 2 bag directory), stamped with the input's time, in the base frame;
``moveit_grasp(grasp, stamp)`` is the record of a ``moveit_msgs/Grasp`` (pre-grasp approach, grasp
pose, post-grasp retreat, the hand's open and closed joint states) that ``write_grasp_yaml`` writes.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import NamedTuple

import numpy as np

from catgrasp_jax.errors import CatgraspFileNotFoundError, CatgraspInputError
from catgrasp_jax.geometry import pose_to_matrix
from catgrasp_jax.perception.depth import Intrinsics
from catgrasp_jax.robot.output import RobotGrasp
from catgrasp_jax.robot.tf_tree import TransformTree

__all__ = [
    "GRASP_TOPICS",
    "HAND_JOINTS",
    "BagObservation",
    "bag_observations",
    "candidate_matrices",
    "decode_cloud",
    "decode_depth",
    "from_bag",
    "moveit_grasp",
    "read_transforms",
    "write_grasp_bag",
    "write_grasp_yaml",
]

#: The output bag's topics: the three poses (PoseStamped) and the candidates (PoseArray).
GRASP_TOPICS = {
    "grasp": "/catgrasp/grasp",
    "pre_grasp": "/catgrasp/pre_grasp",
    "lift": "/catgrasp/lift",
    "candidates": "/catgrasp/candidates",
}
#: The hand's joints in ``moveit_grasp``'s postures: the Barrett's spread and its three proximal
#: joints, named as the package's MJCF names them (rename them to your robot description's).
HAND_JOINTS = ("spread1", "prox1", "prox2", "prox3")
_CLOUD = "sensor_msgs/msg/PointCloud2"
_IMAGE = "sensor_msgs/msg/Image"
_INFO = "sensor_msgs/msg/CameraInfo"
_TF = "tf2_msgs/msg/TFMessage"
#: PointField datatypes (sensor_msgs/PointField) -> NumPy kinds.
_FIELD_TYPES = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}
#: Depth image encodings -> (dtype, metres per unit).
_DEPTH_ENCODINGS = {"16UC1": ("u2", 0.001), "mono16": ("u2", 0.001), "32FC1": ("f4", 1.0)}


class BagObservation(NamedTuple):
    """One camera message of a bag with what ``plan_robot`` needs (module docstring).

    Attributes:
      camera_to_base: (4, 4) camera-frame points -> ``base_frame`` at ``stamp``.
      stamp: the message's header stamp [ns]. frame_id: its (camera) frame. base_frame: the base.
      topic: the camera topic. cloud: (N, 3) camera-frame points [m], or None;
      depth: (H, W) depth in units of ``intrinsics.depth_scale``, or None; intrinsics: with a depth.
    """

    camera_to_base: np.ndarray
    stamp: int
    frame_id: str
    base_frame: str
    topic: str
    cloud: np.ndarray | None = None
    depth: np.ndarray | None = None
    intrinsics: Intrinsics | None = None

    def plan_inputs(self) -> dict:
        """The keyword arguments of ``robot.planning.plan_robot`` for this view (and its base frame)."""
        out = {"camera_to_base": self.camera_to_base, "frame_id": self.base_frame}
        if self.cloud is not None:
            out["cloud"] = self.cloud
        else:
            out.update(depth=self.depth, intrinsics=self.intrinsics)
        return out


def _rosbags():
    try:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore
    except ImportError as exc:  # pragma: no cover - a dependency of the package
        raise CatgraspInputError("reading ROS bags needs the rosbags package: pip install rosbags") from exc
    return AnyReader, Stores, get_typestore


def _one_line(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {' '.join(str(exc).split())}"


@contextmanager
def _reader(path: str | Path) -> Iterator[object]:
    """An open ``rosbags`` reader of the ROS 1 or ROS 2 bag at ``path`` (closed on exit); a file that
    is not one raises ``CatgraspInputError`` in one line."""
    path = Path(path)
    if not path.exists():
        raise CatgraspFileNotFoundError(f"bag {path} does not exist")
    any_reader, stores, get_typestore = _rosbags()
    try:
        reader = any_reader([path], default_typestore=get_typestore(stores.ROS2_HUMBLE))
        reader.open()
    except Exception as exc:
        raise CatgraspInputError(f"{path}: not a readable ROS 1 or ROS 2 bag ({_one_line(exc)})") from exc
    try:
        yield reader
    finally:
        reader.close()


def _messages(reader, connections, start: int | None = None) -> Iterator[tuple[object, object]]:
    """(connection, deserialized message) of ``connections`` in time order; a damaged bag (truncated,
    a message that does not deserialize) raises ``CatgraspInputError`` in one line. No connections:
    no messages (``rosbags`` reads every topic for an empty list)."""
    if not connections:
        return
    try:
        for conn, _, raw in reader.messages(connections=connections, start=start):
            yield conn, reader.deserialize(raw, conn.msgtype)
    except CatgraspInputError:
        raise
    except Exception as exc:
        raise CatgraspInputError(f"the bag is damaged or truncated ({_one_line(exc)})") from exc


def _stamp(msg) -> int:
    stamp = msg.header.stamp
    return int(stamp.sec) * 1_000_000_000 + int(getattr(stamp, "nanosec", getattr(stamp, "nsec", 0)))


def _topic(reader, topic: str, msgtype: str, what: str):
    """The connections of ``topic``, checked to carry ``msgtype``; the error lists the bag's topics."""
    conns = [c for c in reader.connections if c.topic == topic]
    if not conns:
        listed = ", ".join(f"{c.topic} ({c.msgtype})" for c in sorted(reader.connections, key=lambda c: c.topic))
        raise CatgraspInputError(f"the bag has no {what} topic {topic!r}; its topics: {listed or 'none'}")
    if any(c.msgtype != msgtype for c in conns):
        raise CatgraspInputError(f"topic {topic!r} carries {conns[0].msgtype}, not the {what} type {msgtype}")
    return conns


def read_transforms(reader) -> TransformTree:
    """Every ``/tf`` and ``/tf_static`` transform of an open bag reader in one ``TransformTree``."""
    tree = TransformTree()
    conns = [c for c in reader.connections if c.topic in ("/tf", "/tf_static") and c.msgtype == _TF]
    for conn, msg in _messages(reader, conns):
        for tf in msg.transforms:
            t, q = tf.transform.translation, tf.transform.rotation
            tree.add(
                tf.header.frame_id,
                tf.child_frame_id,
                _stamp(tf),
                np.array([t.x, t.y, t.z]),
                np.array([q.x, q.y, q.z, q.w]),
                static=conn.topic == "/tf_static",
            )
    return tree


def decode_cloud(msg) -> np.ndarray:
    """(N, 3) float64 x, y, z of a ``PointCloud2`` (non-finite points dropped)."""
    fields = {f.name: f for f in msg.fields}
    missing = [k for k in "xyz" if k not in fields]
    if missing:
        raise CatgraspInputError(f"the PointCloud2 has no {', '.join(missing)} field (fields: {', '.join(fields)})")
    order = ">" if msg.is_bigendian else "<"
    kinds = {k: _FIELD_TYPES.get(int(fields[k].datatype)) for k in "xyz"}
    if any(kind not in ("f4", "f8") for kind in kinds.values()):
        raise CatgraspInputError(f"the PointCloud2's x, y, z are not floats (datatypes {kinds})")
    dtype = np.dtype(
        {
            "names": list("xyz"),
            "formats": [order + kinds[k] for k in "xyz"],
            "offsets": [int(fields[k].offset) for k in "xyz"],
            "itemsize": int(msg.point_step),
        }
    )
    count = int(msg.width) * int(msg.height)
    data = np.asarray(msg.data, dtype=np.uint8)
    if msg.height > 1 and msg.row_step != msg.width * msg.point_step:  # rows padded: take each row's points
        rows = data.reshape(int(msg.height), int(msg.row_step))[:, : int(msg.width) * int(msg.point_step)]
        data = np.ascontiguousarray(rows).reshape(-1)
    if data.size < count * int(msg.point_step):
        raise CatgraspInputError(
            f"the PointCloud2 holds {data.size} bytes, {count} points of {msg.point_step} need more"
        )
    points = np.frombuffer(data[: count * int(msg.point_step)].tobytes(), dtype=dtype)
    xyz = np.stack([points[k].astype(np.float64) for k in "xyz"], axis=1)
    return xyz[np.all(np.isfinite(xyz), axis=1)]


def decode_depth(msg) -> tuple[np.ndarray, float]:
    """The depth (H, W) of a ``sensor_msgs/Image`` in its units and the metres per unit (module
    docstring; a 32FC1 image's NaN and infinite pixels become 0, no return)."""
    encoding = str(msg.encoding)
    if encoding not in _DEPTH_ENCODINGS:
        raise CatgraspInputError(
            f"a depth image's encoding is one of {', '.join(_DEPTH_ENCODINGS)}; this one is {encoding!r} "
            "(a colour image?)"
        )
    kind, scale = _DEPTH_ENCODINGS[encoding]
    dtype = np.dtype((">" if msg.is_bigendian else "<") + kind)
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    data = np.asarray(msg.data, dtype=np.uint8)
    if step < w * dtype.itemsize or data.size < h * step:
        raise CatgraspInputError(
            f"the depth image's data ({data.size} bytes, step {step}) is short of {h} x {w} pixels"
        )
    rows = data[: h * step].reshape(h, step)[:, : w * dtype.itemsize]
    depth = (
        np.frombuffer(np.ascontiguousarray(rows).tobytes(), dtype=dtype).reshape(h, w).astype(dtype.newbyteorder("="))
    )
    if kind == "f4":
        depth = np.where(np.isfinite(depth), depth, 0.0).astype(np.float32)
    return depth, scale


def _intrinsics(msg, depth_scale: float) -> Intrinsics:
    k = getattr(msg, "k", None)
    if k is None:
        k = msg.K
    return Intrinsics.from_dict(
        {"K": list(np.asarray(k, dtype=float)), "width": int(msg.width), "height": int(msg.height)}, depth_scale
    )


def bag_observations(
    path: str | Path,
    *,
    cloud_topic: str | None = None,
    depth_topic: str | None = None,
    camera_info_topic: str | None = None,
    base_frame: str | None = None,
    start: float = 0.0,
    every: int = 1,
) -> Iterator[BagObservation]:
    """Every ``every``-th message of the camera topic from ``start`` seconds into the bag on whose
    stamp the camera-to-base transform is known, as a ``BagObservation`` (``from_bag``'s arguments).
    A bag none of whose messages has one raises ``CatgraspInputError`` naming the transform's range."""
    if (cloud_topic is None) == (depth_topic is None):
        raise CatgraspInputError("give either a cloud topic (PointCloud2) or a depth topic (Image), not both")
    if depth_topic is not None and camera_info_topic is None:
        raise CatgraspInputError("a depth topic needs its camera info topic (sensor_msgs/CameraInfo)")
    if not (isinstance(every, int) and every >= 1):
        raise CatgraspInputError(f"every must be a whole number >= 1, got {every!r}")
    if not (np.isfinite(start) and start >= 0.0):
        raise CatgraspInputError(f"the start time must be >= 0 s into the bag, got {start}")
    with _reader(path) as reader:
        topic = cloud_topic if cloud_topic is not None else depth_topic
        conns = _topic(
            reader, topic, _CLOUD if cloud_topic is not None else _IMAGE, "cloud" if cloud_topic else "depth"
        )
        infos = []
        if depth_topic is not None:
            info_conns = _topic(reader, camera_info_topic, _INFO, "camera info")
            infos = [msg for _, msg in _messages(reader, info_conns)]
            if not infos:
                raise CatgraspInputError(f"the camera info topic {camera_info_topic!r} has no message")
        tree = read_transforms(reader)
        if not tree.frames:
            raise CatgraspInputError("the bag has no /tf or /tf_static transforms: the camera's pose is unknown")
        begin = int(reader.start_time) + int(round(start * 1e9))
        seen = found = 0
        last = None
        for _, msg in _messages(reader, conns, begin):
            frame = str(msg.header.frame_id).lstrip("/")
            base = base_frame.lstrip("/") if base_frame else tree.root(frame)
            stamp = _stamp(msg)
            lo, hi = tree.time_range(base, frame)
            last = (frame, base, lo, hi, stamp)
            if not lo <= stamp <= hi:
                continue
            seen += 1
            if (seen - 1) % every:
                continue
            found += 1
            camera_to_base = tree.lookup(base, frame, stamp)
            if cloud_topic is not None:
                yield BagObservation(camera_to_base, stamp, frame, base, topic, cloud=decode_cloud(msg))
            else:
                depth, scale = decode_depth(msg)
                info = min(infos, key=lambda m: abs(_stamp(m) - stamp))
                yield BagObservation(
                    camera_to_base, stamp, frame, base, topic, depth=depth, intrinsics=_intrinsics(info, scale)
                )
        if not found:
            if last is None:
                raise CatgraspInputError(f"topic {topic!r} has no message from {start:g} s into the bag")
            frame, base, lo, hi, stamp = last
            raise CatgraspInputError(
                f"no message on {topic!r} has a transform from {frame!r} to {base!r}: it is known from {lo * 1e-9:.3f} "
                f"to {hi * 1e-9:.3f} s, the last message is at {stamp * 1e-9:.3f} s"
            )


def from_bag(
    path: str | Path,
    *,
    cloud_topic: str | None = None,
    depth_topic: str | None = None,
    camera_info_topic: str | None = None,
    base_frame: str | None = None,
    time: float = 0.0,
) -> BagObservation:
    """The first message of ``cloud_topic`` (PointCloud2) or ``depth_topic`` (Image, with the
    ``camera_info_topic``'s intrinsics) at or after ``time`` seconds into the bag that has a transform
    from its frame to ``base_frame`` (default: the root of the TF tree the camera frame is in).

    Raises:
      CatgraspInputError: a missing topic (the message lists the bag's topics and types), a topic of
        another type, no transform path (the message names the frames there are), no message with a
        transform, a cloud without x, y, z floats, a depth image of another encoding.
      CatgraspFileNotFoundError: no bag at ``path``.
    """
    return next(
        bag_observations(
            path,
            cloud_topic=cloud_topic,
            depth_topic=depth_topic,
            camera_info_topic=camera_info_topic,
            base_frame=base_frame,
            start=time,
        )
    )


# --------------------------------------------------------------------------- out


def _writer(path: Path, storage: str):
    """(writer, typestore, serialize) for a ``.bag`` path (ROS 1) or a ROS 2 bag directory."""
    from rosbags.typesys import Stores, get_typestore

    if path.exists():
        raise CatgraspInputError(f"{path} exists: the output bag is written new (give another path)")
    if path.suffix == ".bag":
        from rosbags.rosbag1 import Writer

        store = get_typestore(Stores.ROS1_NOETIC)
        return Writer(path), store, store.serialize_ros1
    from rosbags.rosbag2 import StoragePlugin, Writer

    plugins = {"sqlite3": StoragePlugin.SQLITE3, "mcap": StoragePlugin.MCAP}
    if storage not in plugins:
        raise CatgraspInputError(f"a ROS 2 bag's storage is sqlite3 or mcap, not {storage!r}")
    store = get_typestore(Stores.ROS2_HUMBLE)
    return Writer(path, version=9, storage_plugin=plugins[storage]), store, store.serialize_cdr


def _header(store, stamp: int, frame_id: str):
    types = store.types
    time = types["builtin_interfaces/msg/Time"](sec=stamp // 1_000_000_000, nanosec=stamp % 1_000_000_000)
    header = types["std_msgs/msg/Header"]
    if "seq" in header.__dataclass_fields__:  # ROS 1
        return header(seq=0, stamp=time, frame_id=frame_id)
    return header(stamp=time, frame_id=frame_id)


def _pose(store, matrix: np.ndarray):
    from catgrasp_jax.geometry import matrix_to_quaternion

    types = store.types
    q = np.asarray(matrix_to_quaternion(matrix[:3, :3], np), dtype=float)
    p = matrix[:3, 3]
    return types["geometry_msgs/msg/Pose"](
        position=types["geometry_msgs/msg/Point"](x=float(p[0]), y=float(p[1]), z=float(p[2])),
        orientation=types["geometry_msgs/msg/Quaternion"](x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])),
    )


def candidate_matrices(grasp: RobotGrasp) -> list[np.ndarray]:
    """The planner's candidates as base-frame palm poses (4, 4) each (``table_to_base @ X``)."""
    return [
        grasp.table_to_base @ pose_to_matrix(np.asarray(c.pose, dtype=np.float64), np) for c in grasp.plan.candidates
    ]


def write_grasp_bag(
    path: str | Path, grasp: RobotGrasp, stamp: int, frame_id: str = "base", storage: str = "sqlite3"
) -> Path:
    """Write ``grasp`` to a new bag at ``path`` (module docstring); ``stamp`` [ns] is the input's
    header stamp and the messages' bag time, ``frame_id`` the base frame (the grasp's own where it
    has one); ``storage`` of a ROS 2 bag: ``sqlite3`` or ``mcap``. A refused plan writes its
    candidates only."""
    path = Path(path)
    frame = grasp.grasp.frame_id if grasp.grasp is not None else frame_id
    writer, store, serialize = _writer(path, storage)
    types = store.types
    with writer:
        for name in ("grasp", "pre_grasp", "lift"):
            pose = getattr(grasp, name)
            conn = writer.add_connection(GRASP_TOPICS[name], "geometry_msgs/msg/PoseStamped", typestore=store)
            if pose is not None:
                msg = types["geometry_msgs/msg/PoseStamped"](
                    header=_header(store, stamp, frame), pose=_pose(store, pose.matrix)
                )
                writer.write(conn, stamp, serialize(msg, msg.__msgtype__))
        conn = writer.add_connection(GRASP_TOPICS["candidates"], "geometry_msgs/msg/PoseArray", typestore=store)
        poses = [_pose(store, m) for m in candidate_matrices(grasp)]
        msg = types["geometry_msgs/msg/PoseArray"](header=_header(store, stamp, frame), poses=poses)
        writer.write(conn, stamp, serialize(msg, msg.__msgtype__))
    return path


def _pose_record(matrix: np.ndarray) -> dict:
    from catgrasp_jax.geometry import matrix_to_quaternion

    q = np.asarray(matrix_to_quaternion(matrix[:3, :3], np), dtype=float)
    p = matrix[:3, 3]
    return {
        "position": {"x": float(p[0]), "y": float(p[1]), "z": float(p[2])},
        "orientation": {"x": float(q[0]), "y": float(q[1]), "z": float(q[2]), "w": float(q[3])},
    }


def moveit_grasp(grasp: RobotGrasp, stamp: int, grasp_id: str = "catgrasp") -> dict:
    """A record shaped like ``moveit_msgs/Grasp`` for an "ok" ``grasp`` (module docstring): the grasp
    pose, the pre-grasp approach (``pre_grasp`` -> grasp along the palm's +z, its distance), the
    post-grasp retreat (grasp -> ``lift`` along the base frame's direction of the table normal), the
    hand's open and closed joint states (the Barrett's spread and three proximal joints), the expected
    success as ``grasp_quality``."""
    if grasp.hand.name != "barrett":
        raise CatgraspInputError(
            f"the MoveIt grasp message names the Barrett's joints; a {grasp.hand.name} hand's is not written yet"
        )
    if grasp.grasp is None:
        raise CatgraspInputError(f"a refused plan has no grasp to give MoveIt ({grasp.reason})")
    frame = grasp.grasp.frame_id
    header = {"stamp": {"sec": stamp // 1_000_000_000, "nanosec": stamp % 1_000_000_000}, "frame_id": frame}
    approach = grasp.grasp.position - grasp.pre_grasp.position
    retreat = grasp.lift.position - grasp.grasp.position
    joints = list(HAND_JOINTS)

    def direction(vector: np.ndarray) -> dict:
        length = float(np.linalg.norm(vector))
        unit = vector / length if length > 0 else np.array([0.0, 0.0, 1.0])
        return {
            "direction": {"header": header, "vector": {"x": float(unit[0]), "y": float(unit[1]), "z": float(unit[2])}},
            "desired_distance": length,
            "min_distance": 0.5 * length,
        }

    quality = grasp.expected_success if np.isfinite(grasp.expected_success) else grasp.expected_stability
    return {
        "id": grasp_id,
        "pre_grasp_posture": {"joint_names": joints, "points": [{"positions": [float(grasp.spread), 0.0, 0.0, 0.0]}]},
        "grasp_posture": {
            "joint_names": joints,
            "points": [
                {
                    "positions": [float(grasp.spread)] + [float(grasp.close_command)] * 3,
                    "effort": [0.0] + [float(grasp.close_torque)] * 3,
                }
            ],
        },
        "grasp_pose": {"header": header, "pose": _pose_record(grasp.grasp.matrix)},
        "grasp_quality": None if not np.isfinite(quality) else float(quality),
        "pre_grasp_approach": direction(approach),
        "post_grasp_retreat": direction(retreat),
        "max_contact_force": float(grasp.close_torque),
        "allowed_touch_objects": ["object"],
    }


def write_grasp_yaml(path: str | Path, grasp: RobotGrasp, stamp: int) -> Path:
    """``moveit_grasp`` written as YAML to ``path``."""
    from ruamel.yaml import YAML

    path = Path(path)
    yaml = YAML()
    yaml.default_flow_style = False
    with path.open("w") as f:
        yaml.dump(moveit_grasp(grasp, stamp), f)
    return path
