"""Frames of a robot cell: the camera-to-base transform as users give it, and the table frame.

The planner works in the table frame (z up along the table's normal, the table top at z = 0; see
``docs/design.md``). On a robot the table is found in the camera's view (``perception.segment.fit_table_plane``,
the normal turned toward the camera) and its frame is derived here, in the robot's base frame:

* z: the table's normal;
* origin: the foot of the object's centroid on the table plane ("under the object");
* x: the base's x axis projected onto the table (its y axis if x is within 20 deg of the normal), so
  that a level table's frame differs from the base frame by a translation alone.

Transforms are (4, 4) homogeneous matrices mapping points of the first-named frame into the second
(``camera_to_base @ p_camera = p_base``), metres; they are given as a nested 4x4 list, or as a
position + quaternion ``{"position": [x, y, z], "orientation": [x, y, z, w]}`` (lists or ROS-style
``{"x": .., "y": .., ...}`` dicts).
"""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path

import numpy as np

from catgrasp_jax.errors import CatgraspFileNotFoundError, CatgraspInputError, CatgraspWarning
from catgrasp_jax.geometry import quaternion_to_matrix

__all__ = ["MAX_TABLE_TILT_DEG", "load_transform", "parse_transform", "plane_in_frame", "table_frame", "table_tilt_deg"]

#: The table's normal may be at most this far [deg] from the base's +z (else camera_to_base is wrong).
MAX_TABLE_TILT_DEG = 30.0
#: A quaternion's norm within the first of 1 is taken as it is, within the second normalised with a
#: warning, further off refused.
QUAT_NORM_TOLERANCE = (1e-3, 0.05)


def _vector(value, names: str, what: str) -> np.ndarray:
    if isinstance(value, dict):
        missing = [n for n in names if n not in value]
        if missing:
            raise CatgraspInputError(f"{what} needs the fields {', '.join(names)}; missing {', '.join(missing)}")
        value = [value[n] for n in names]
    try:
        out = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise CatgraspInputError(f"{what} must be {len(names)} numbers ({exc})") from exc
    if out.shape != (len(names),) or not np.all(np.isfinite(out)):
        raise CatgraspInputError(f"{what} must be {len(names)} finite numbers, got {value!r}")
    return out


def parse_transform(value, what: str = "camera_to_base") -> np.ndarray:
    """A rigid (4, 4) transform from a nested 4x4 list / array, or a position + quaternion dict.

    A 3x4 ``[R | t]`` (the top three rows, as OpenCV and many calibration tools write it) gets the
    bottom row (0, 0, 0, 1). A quaternion must be a unit one to within ``QUAT_NORM_TOLERANCE``: a
    little off (rounded digits) is normalised with a ``CatgraspWarning``, further off is refused (a
    quaternion of another convention, or another value, read as one).

    Raises ``CatgraspInputError`` for a wrong shape, non-finite entries, a rotation block that is not
    a rotation (orthonormal to 1e-3, determinant +1), a bottom row other than (0, 0, 0, 1), or a
    quaternion whose norm is not 1.
    """
    if isinstance(value, dict):
        if "position" not in value or "orientation" not in value:
            raise CatgraspInputError(f"{what}: a 4x4 matrix, or an object with 'position' and 'orientation'")
        position = _vector(value["position"], "xyz", f"{what}.position")
        quat = _vector(value["orientation"], "xyzw", f"{what}.orientation")
        norm = float(np.linalg.norm(quat))
        if abs(norm - 1.0) > QUAT_NORM_TOLERANCE[1]:
            raise CatgraspInputError(
                f"{what}.orientation {quat.tolist()} has norm {norm:.4g}: a rotation is a unit quaternion "
                "(x, y, z, w); check the order and the values"
            )
        if abs(norm - 1.0) > QUAT_NORM_TOLERANCE[0]:
            warnings.warn(
                f"{what}.orientation has norm {norm:.6f}; normalised to a unit quaternion",
                CatgraspWarning,
                stacklevel=2,
            )
        quat = quat / norm
        matrix = np.eye(4)
        matrix[:3, :3] = quaternion_to_matrix(quat, np)
        matrix[:3, 3] = position
        return matrix
    try:
        matrix = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise CatgraspInputError(f"{what} must be a 4x4 matrix of numbers ({exc})") from exc
    if matrix.shape == (3, 4):  # [R | t]
        matrix = np.vstack([matrix, [0.0, 0.0, 0.0, 1.0]])
    if matrix.shape != (4, 4):
        raise CatgraspInputError(f"{what} must be a 4x4 matrix (or a 3x4 [R | t]), got shape {matrix.shape}")
    if not np.all(np.isfinite(matrix)):
        raise CatgraspInputError(f"{what} has non-finite entries")
    if not np.allclose(matrix[3], [0.0, 0.0, 0.0, 1.0], atol=1e-9):
        raise CatgraspInputError(f"{what}'s bottom row must be 0 0 0 1, got {matrix[3].tolist()}")
    rot = matrix[:3, :3]
    if not np.allclose(rot.T @ rot, np.eye(3), atol=1e-3) or np.linalg.det(rot) < 0:
        raise CatgraspInputError(f"{what}'s upper-left 3x3 is not a rotation (orthonormal, determinant +1)")
    if np.abs(matrix[:3, 3]).max() > 100.0:
        raise CatgraspInputError(f"{what}'s translation {matrix[:3, 3].tolist()} is over 100: metres expected")
    return matrix


def load_transform(path: str | Path, what: str = "camera_to_base") -> np.ndarray:
    """Read a transform from a JSON file (``parse_transform``'s forms), a ``.npy`` or a text 4x4."""
    path = Path(path)
    if not path.exists():
        raise CatgraspFileNotFoundError(f"{what} file {path} does not exist")
    suffix = path.suffix.lower()
    try:
        if suffix == ".json":
            value = json.loads(path.read_text())
        elif suffix == ".npy":
            value = np.load(path, allow_pickle=False)
        else:
            value = np.loadtxt(path, ndmin=2)
    except (ValueError, json.JSONDecodeError) as exc:
        raise CatgraspInputError(f"{path}: not a readable transform ({exc})") from exc
    return parse_transform(value, what)


def plane_in_frame(plane: np.ndarray, transform: np.ndarray) -> np.ndarray:
    """The plane (a, b, c, d) (``n·p + d = 0``) in the frame that ``transform`` (4, 4) maps into."""
    normal = transform[:3, :3] @ plane[:3]
    return np.concatenate([normal, [plane[3] - normal @ transform[:3, 3]]])


def table_tilt_deg(plane_base: np.ndarray) -> float:
    """Degrees between a plane's normal (a, b, c) and the base's +z."""
    normal = np.asarray(plane_base[:3], dtype=float)
    return math.degrees(math.acos(float(np.clip(normal[2] / np.linalg.norm(normal), -1.0, 1.0))))


def table_frame(
    plane_base: np.ndarray, object_points_base: np.ndarray, max_tilt_deg: float | None = MAX_TABLE_TILT_DEG
) -> np.ndarray:
    """table_to_base (4, 4) from the table plane in the base frame (unit normal toward the object's
    side) and the object's points (N, 3) in the base frame (module docstring)."""
    normal = np.asarray(plane_base[:3], dtype=float)
    normal = normal / np.linalg.norm(normal)
    tilt = table_tilt_deg(plane_base)
    if max_tilt_deg is not None and tilt > max_tilt_deg:
        raise CatgraspInputError(
            f"the table's normal is {tilt:.0f} deg from the base's z axis (at most {max_tilt_deg:g}): check "
            "camera_to_base (it maps camera points into the base frame, metres) or the scene (is the largest "
            "plane the table?)"
        )
    centroid = np.mean(object_points_base, axis=0)
    origin = centroid - (normal @ centroid + plane_base[3]) * normal
    x = np.array([1.0, 0.0, 0.0])
    if abs(normal @ x) > math.cos(math.radians(20.0)):
        x = np.array([0.0, 1.0, 0.0])
    x = x - (x @ normal) * normal
    x /= np.linalg.norm(x)
    frame = np.eye(4)
    frame[:3, :3] = np.stack([x, np.cross(normal, x), normal], axis=1)
    frame[:3, 3] = origin
    return frame
