"""Bags of depth views written for benchmarks and examples (``rosbags``; no ROS installation).

``write_depth_bag(path, depths, intrinsics, camera_to_base)`` writes depth images (16UC1, millimetres)
on ``/camera/depth`` with their ``CameraInfo`` on ``/camera/info`` at ``period`` seconds apart, and the
camera's pose as one static transform ``base_link`` -> ``camera_optical`` on ``/tf_static``: a ROS 1
bag for a ``.bag`` path, else a ROS 2 bag directory (SQLite 3).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from catgrasp_jax.geometry import matrix_to_quaternion
from catgrasp_jax.perception.depth import Intrinsics

__all__ = ["write_depth_bag"]


def write_depth_bag(
    path: str | Path,
    depths: list[np.ndarray],
    intrinsics: Intrinsics,
    camera_to_base: np.ndarray,
    start_ns: int = 1_700_000_000_000_000_000,
    period: float = 0.1,
) -> Path:
    """Write the bag of the module docstring; ``depths``: (H, W) uint16 images [mm]."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    path = Path(path)
    ros1 = path.suffix == ".bag"
    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    if ros1:
        from rosbags.rosbag1 import Writer

        store.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"))
        writer, serialize = Writer(path), store.serialize_ros1
    else:
        from rosbags.rosbag2 import Writer

        writer, serialize = Writer(path, version=9), store.serialize_cdr
    types = store.types

    def header(stamp: int, frame: str):
        t = types["builtin_interfaces/msg/Time"](sec=stamp // 10**9, nanosec=stamp % 10**9)
        if ros1:
            return types["std_msgs/msg/Header"](seq=0, stamp=t, frame_id=frame)
        return types["std_msgs/msg/Header"](stamp=t, frame_id=frame)

    m = np.asarray(camera_to_base, dtype=float)
    q = np.asarray(matrix_to_quaternion(m[:3, :3], np), dtype=float)
    transform = types["geometry_msgs/msg/TransformStamped"](
        header=header(start_ns, "base_link"),
        child_frame_id="camera_optical",
        transform=types["geometry_msgs/msg/Transform"](
            translation=types["geometry_msgs/msg/Vector3"](x=m[0, 3], y=m[1, 3], z=m[2, 3]),
            rotation=types["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]),
        ),
    )
    info_type = types["sensor_msgs/msg/CameraInfo"]
    lower = "k" in info_type.__dataclass_fields__  # ROS 2 names CameraInfo's matrices in lower case
    k = np.array([intrinsics.fx, 0.0, intrinsics.cx, 0.0, intrinsics.fy, intrinsics.cy, 0.0, 0.0, 1.0])
    roi = types["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
    with writer:
        tf = writer.add_connection("/tf_static", "tf2_msgs/msg/TFMessage", typestore=store)
        image = writer.add_connection("/camera/depth", "sensor_msgs/msg/Image", typestore=store)
        info = writer.add_connection("/camera/info", "sensor_msgs/msg/CameraInfo", typestore=store)
        msg = types["tf2_msgs/msg/TFMessage"](transforms=[transform])
        writer.write(tf, start_ns, serialize(msg, msg.__msgtype__))
        for i, depth in enumerate(depths):
            stamp = start_ns + int(round(i * period * 1e9))
            h, w = depth.shape
            msg = types["sensor_msgs/msg/Image"](
                header=header(stamp, "camera_optical"),
                height=h,
                width=w,
                encoding="16UC1",
                is_bigendian=0,
                step=2 * w,
                data=np.frombuffer(np.asarray(depth, dtype="<u2").tobytes(), np.uint8),
            )
            writer.write(image, stamp, serialize(msg, msg.__msgtype__))
            names = ("d", "k", "r", "p") if lower else ("D", "K", "R", "P")
            fields = dict(zip(names, (np.zeros(5), k, np.eye(3).ravel(), np.zeros(12)), strict=True))
            msg = info_type(
                header=header(stamp, "camera_optical"),
                height=h,
                width=w,
                distortion_model="plumb_bob",
                binning_x=0,
                binning_y=0,
                roi=roi,
                **fields,
            )
            writer.write(info, stamp, serialize(msg, msg.__msgtype__))
    return path
