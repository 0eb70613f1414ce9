"""Registration accuracy against a known pose (evaluation only: the planner never has the truth)."""

from __future__ import annotations

import numpy as np

from catgrasp_jax.geometry import pose_to_matrix
from catgrasp_jax.perception.camera import kinect_camera

__all__ = ["pose_error", "random_table_view"]


def pose_error(transform: np.ndarray, true_pose: np.ndarray) -> tuple[float, float]:
    """(position error [m], rotation error [rad]) of a model->world ``transform`` against a pose (6,)."""
    truth = np.asarray(pose_to_matrix(np.asarray(true_pose, dtype=float)), dtype=float)
    dpos = float(np.linalg.norm(transform[:3, 3] - truth[:3, 3]))
    rel = transform[:3, :3].T @ truth[:3, :3]
    angle = float(np.arccos(np.clip((np.trace(rel) - 1.0) / 2.0, -1.0, 1.0)))
    return dpos, angle


def random_table_view(rng: np.random.Generator, height: float, handle_side: bool = True):
    """A random object placement (6,) on the table and a Kinect-like camera looking at it.

    The camera is 0.6-1.0 m away, 30-45 deg above the table, and (``handle_side``) within 80 deg of
    the object's +x axis (where a mug's handle points): from the far side a mug's yaw is unobservable.
    """
    pose = np.array([rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), 0.0, 0.0, 0.0, rng.uniform(-np.pi, np.pi)])
    spread = 80.0 if handle_side else 180.0
    azimuth = np.rad2deg(pose[5]) + rng.uniform(-spread, spread)
    camera = kinect_camera(
        target=pose[:3] + np.array([0.0, 0.0, 0.5 * height]),
        distance=rng.uniform(0.6, 1.0),
        elevation_deg=rng.uniform(30.0, 45.0),
        azimuth_deg=azimuth,
    )
    return pose, camera
