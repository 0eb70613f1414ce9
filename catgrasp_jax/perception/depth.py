"""Depth images as sensors give them: pinhole intrinsics, 16-bit PNG / .npy depth, back-projection.

Camera frame (OpenCV, as ROS ``sensor_msgs/CameraInfo``): x right, y down, z forward; a pixel (u, v)
with depth z [m] is the point ``((u - cx) z / fx, (v - cy) z / fy, z)`` (u, v at pixel centres,
``u = column + 0.5`` as in ``perception.views``). A depth value d in the image's units is
``z = d * depth_scale`` metres (0.001 for the usual 16-bit millimetre PNGs); 0, NaN and negative
values are "no return".

Intrinsics come as a small JSON ``{"fx", "fy", "cx", "cy", "width", "height", "depth_scale"}`` or
with ROS ``CameraInfo`` field names (``K``/``k``: the row-major 3x3, ``width``, ``height``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from catgrasp_jax.errors import CatgraspFileNotFoundError, CatgraspInputError
from catgrasp_jax.json_file import read_json

__all__ = ["DEPTH_RANGE_M", "Intrinsics", "depth_to_points", "load_depth", "load_intrinsics", "touches_border"]

#: The depths [m] a table-top depth camera returns (Kinect v1: 0.4-4.5 m; RealSense D4xx from 0.1 m).
DEPTH_RANGE_M = (0.1, 10.0)


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics [px] and the depth unit [m per unit]; width and height may be unknown (0)."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int = 0
    height: int = 0
    depth_scale: float = 0.001

    def __post_init__(self) -> None:
        for name in ("fx", "fy", "cx", "cy", "depth_scale"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                raise CatgraspInputError(f"intrinsics: {name} must be a finite number, got {value!r}")
        if self.fx <= 0 or self.fy <= 0:
            raise CatgraspInputError(f"intrinsics: fx and fy must be > 0 px, got {self.fx} and {self.fy}")
        if self.depth_scale <= 0:
            raise CatgraspInputError(f"intrinsics: depth_scale must be > 0 m per unit, got {self.depth_scale}")
        if self.width < 0 or self.height < 0:
            raise CatgraspInputError(f"intrinsics: width and height must be >= 0, got {self.width}x{self.height}")

    @property
    def matrix(self) -> np.ndarray:
        """(3, 3) K."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @classmethod
    def from_dict(cls, data: dict, depth_scale: float | None = None) -> Intrinsics:
        """From ``{"fx", "fy", "cx", "cy"}`` or a ROS ``CameraInfo`` dict (``K`` or ``k``: 9 numbers);
        ``width``, ``height`` and ``depth_scale`` optional (``depth_scale`` argument wins)."""
        if not isinstance(data, dict):
            raise CatgraspInputError(f"intrinsics must be a JSON object, got {type(data).__name__}")
        try:
            if all(k in data for k in ("fx", "fy", "cx", "cy")):
                fx, fy, cx, cy = (float(data[k]) for k in ("fx", "fy", "cx", "cy"))
            elif "K" in data or "k" in data:
                k = np.asarray(data.get("K", data.get("k")), dtype=float).reshape(-1)
                if k.shape != (9,):
                    raise CatgraspInputError(f"intrinsics: K must have 9 numbers (row-major 3x3), got {k.size}")
                fx, fy, cx, cy = float(k[0]), float(k[4]), float(k[2]), float(k[5])
            else:
                missing = [k for k in ("fx", "fy", "cx", "cy") if k not in data]
                raise CatgraspInputError(
                    f"intrinsics: missing {', '.join(missing)} (they need fx, fy, cx, cy in pixels, or K as in ROS "
                    f"CameraInfo; got the keys {', '.join(data) or 'none'})"
                )
            scale = depth_scale if depth_scale is not None else float(data.get("depth_scale", 0.001))
            return cls(fx, fy, cx, cy, int(data.get("width", 0)), int(data.get("height", 0)), float(scale))
        except CatgraspInputError:
            raise
        except (TypeError, ValueError) as exc:
            raise CatgraspInputError(f"intrinsics: not numbers ({exc})") from exc

    @classmethod
    def from_camera(cls, camera, depth_scale: float = 0.001) -> Intrinsics:
        """From a ``perception.camera.Camera``."""
        return cls(camera.fx, camera.fy, camera.cx, camera.cy, camera.width, camera.height, depth_scale)


def load_intrinsics(path: str | Path, depth_scale: float | None = None) -> Intrinsics:
    """Read an intrinsics JSON file (module docstring)."""
    return Intrinsics.from_dict(read_json(path, "intrinsics"), depth_scale)


def load_depth(path: str | Path) -> np.ndarray:
    """A depth image (H, W) in its own units from a 16-bit PNG (e.g. millimetres) or a ``.npy``."""
    path = Path(path)
    if not path.exists():
        raise CatgraspFileNotFoundError(f"depth file {path} does not exist")
    suffix = path.suffix.lower()
    if suffix == ".npy":
        depth = np.load(path, allow_pickle=False)
    elif suffix == ".png":
        from PIL import Image

        try:
            with Image.open(path) as image:
                if image.mode not in ("I;16", "I;16B", "I;16L", "I", "F"):
                    raise CatgraspInputError(
                        f"{path}: a depth PNG holds one 16-bit channel; this one is {image.mode!r} (a colour or "
                        "8-bit image?)"
                    )
                depth = np.asarray(image)
        except CatgraspInputError:
            raise
        except Exception as exc:
            raise CatgraspInputError(f"{path}: not a readable PNG ({type(exc).__name__}: {exc})") from exc
    else:
        raise CatgraspInputError(f"{path}: unknown depth format {suffix!r}; use a 16-bit .png or a .npy")
    return np.asarray(depth)


def _unit_hint(median_m: float, depth_scale: float) -> str:
    lo, hi = DEPTH_RANGE_M
    for factor, name in ((1000.0, "millimetres"), (1.0 / 1000.0, "metres")):
        if lo <= median_m / factor <= hi:
            return f": it looks like {name} (depth_scale {depth_scale * (1.0 / factor):g}, not {depth_scale:g})"
    return ""


def depth_to_points(depth: np.ndarray, intrinsics: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
    """Back-project a depth image (H, W) [units of ``intrinsics.depth_scale``] to the camera frame.

    Returns (points (N, 3) [m], pixels (N, 2) int (row, column)) of every pixel with a return.

    Raises:
      CatgraspInputError: not a 2-D image, a size unlike the intrinsics', no returns, or depths out of
        ``DEPTH_RANGE_M`` (the median return; with the unit it looks like).
    """
    depth = np.asarray(depth)
    if depth.ndim != 2 or min(depth.shape) < 2:
        raise CatgraspInputError(f"a depth image is a 2-D array (H, W); got shape {depth.shape}")
    if not (np.issubdtype(depth.dtype, np.number) and not np.issubdtype(depth.dtype, np.complexfloating)):
        raise CatgraspInputError(f"a depth image holds numbers; got dtype {depth.dtype}")
    h, w = depth.shape
    if intrinsics.width and intrinsics.height and (intrinsics.width, intrinsics.height) != (w, h):
        raise CatgraspInputError(
            f"the depth image is {w}x{h} px but the intrinsics are for {intrinsics.width}x{intrinsics.height}"
        )
    z = depth.astype(np.float64) * intrinsics.depth_scale
    valid = np.isfinite(z) & (z > 0)
    if not np.any(valid):
        raise CatgraspInputError("the depth image has no returns (every pixel is 0, NaN or negative)")
    median = float(np.median(z[valid]))
    lo, hi = DEPTH_RANGE_M
    if not (lo <= median <= hi):
        raise CatgraspInputError(
            f"the depth image's median return is {median:g} m with depth_scale {intrinsics.depth_scale:g}, outside "
            f"a depth camera's {lo:g}-{hi:g} m" + _unit_hint(median, intrinsics.depth_scale)
        )
    valid &= (z >= lo) & (z <= hi)
    rows, cols = np.nonzero(valid)
    zs = z[rows, cols]
    u, v = cols + 0.5, rows + 0.5
    points = np.stack([(u - intrinsics.cx) / intrinsics.fx * zs, (v - intrinsics.cy) / intrinsics.fy * zs, zs], axis=1)
    return points, np.stack([rows, cols], axis=1)


def touches_border(pixels: np.ndarray, shape: tuple[int, int], margin: int = 2) -> int:
    """How many of ``pixels`` (N, 2) (row, column) lie within ``margin`` px of the edge of an image of
    ``shape`` (H, W): an object with such pixels is cut off by the image border."""
    pixels = np.asarray(pixels)
    h, w = shape
    rows, cols = pixels[:, 0], pixels[:, 1]
    edge = (rows < margin) | (cols < margin) | (rows >= h - margin) | (cols >= w - margin)
    return int(np.sum(edge))
