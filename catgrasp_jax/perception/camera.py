"""A pinhole depth camera (Kinect-like by default) and its pose in the world (table) frame.

Camera frame (OpenCV): x right, y down, z forward (the viewing direction); metres and radians.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from catgrasp_jax.errors import CatgraspInputError

__all__ = ["Camera", "kinect_camera", "look_at"]


@dataclass(frozen=True)
class Camera:
    """Intrinsics (pixels) and the camera-to-world transform ``pose`` (4, 4)."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    pose: np.ndarray

    @property
    def intrinsic(self) -> np.ndarray:
        """(3, 3) matrix K."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def position(self) -> np.ndarray:
        return self.pose[:3, 3]

    def rays(self) -> tuple[np.ndarray, np.ndarray]:
        """World-frame ray origins and unit directions, (H, W, 3) each, one per pixel centre."""
        u, v = np.meshgrid(np.arange(self.width) + 0.5, np.arange(self.height) + 0.5)
        d = np.stack([(u - self.cx) / self.fx, (v - self.cy) / self.fy, np.ones_like(u)], axis=-1)
        d = d @ self.pose[:3, :3].T
        d /= np.linalg.norm(d, axis=-1, keepdims=True)
        return np.broadcast_to(self.position, d.shape).copy(), d


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray = np.array([0.0, 0.0, 1.0])) -> np.ndarray:
    """Camera-to-world (4, 4) for a camera at ``eye`` looking at ``target`` (image "up" toward ``up``)."""
    eye, target = np.asarray(eye, dtype=float), np.asarray(target, dtype=float)
    z = target - eye
    if np.linalg.norm(z) < 1e-9:
        raise CatgraspInputError("camera eye and target coincide")
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-9:
        raise CatgraspInputError("camera looks straight along 'up'; give another up vector")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    pose = np.eye(4)
    pose[:3, :3] = np.stack([x, y, z], axis=1)
    pose[:3, 3] = eye
    return pose


def kinect_camera(
    target: np.ndarray = np.array([0.0, 0.0, 0.05]),
    distance: float = 0.8,
    elevation_deg: float = 38.0,
    azimuth_deg: float = 180.0,
    width: int = 640,
    height: int = 480,
    hfov_deg: float = 57.0,
) -> Camera:
    """A Kinect-like camera ``distance`` m from ``target``, ``elevation_deg`` above the table plane,
    at ``azimuth_deg`` about the table normal (180: looking along +x, from the -x side).

    Defaults: 640x480, 57 deg horizontal field of view (the Kinect v1's depth camera), 0.8 m, 38 deg.
    """
    if not (0.2 <= distance <= 5.0):
        raise CatgraspInputError(f"camera distance {distance} m is outside 0.2-5 m")
    el, az = np.deg2rad(elevation_deg), np.deg2rad(azimuth_deg)
    target = np.asarray(target, dtype=float)
    eye = target + distance * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    f = (width / 2.0) / np.tan(np.deg2rad(hfov_deg) / 2.0)
    return Camera(width, height, f, f, width / 2.0, height / 2.0, look_at(eye, target))
