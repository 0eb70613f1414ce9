"""Segment the object from the table: the paper's planar-support heuristic (§3.4).

1. fit the dominant plane with RANSAC (open3d ``segment_plane``, seeded), orient its normal up;
2. keep the points more than ``min_height`` above it (and below ``max_height``);
3. cluster them (DBSCAN) and keep the largest cluster, or the one nearest ``near`` if given.
"""

from __future__ import annotations

import numpy as np
import open3d as o3d

from catgrasp_jax.errors import CatgraspInputError

__all__ = ["fit_table_plane", "object_mask", "segment_object"]


def fit_table_plane(
    points: np.ndarray, distance: float = 0.004, seed: int = 0, toward: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Plane (a, b, c, d) with a unit normal and the inlier mask (N,).

    The normal points up (c > 0) in a z-up frame, or, with ``toward`` (3,) given (e.g. the camera's
    origin for a camera-frame cloud), to the side of the plane that ``toward`` is on."""
    o3d.utility.random.seed(int(seed))
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, dtype=np.float64)))
    plane, inliers = pcd.segment_plane(distance_threshold=distance, ransac_n=3, num_iterations=500)
    plane = np.asarray(plane, dtype=float)
    plane /= np.linalg.norm(plane[:3])
    side = plane[2] if toward is None else float(np.dot(plane[:3], toward) + plane[3])
    if side < 0:
        plane = -plane
    mask = np.zeros(len(points), dtype=bool)
    mask[np.asarray(inliers, dtype=int)] = True
    return plane, mask


def object_mask(
    points: np.ndarray,
    plane: np.ndarray,
    min_height: float = 0.006,
    max_height: float = 0.5,
    cluster_eps: float = 0.015,
    min_points: int = 30,
    near: np.ndarray | None = None,
) -> np.ndarray:
    """Which of ``points`` (N, 3) [m] belong to the object standing on ``plane`` (a, b, c, d; unit
    normal toward the object's side): (N,) bool, steps 2-3 of the module docstring."""
    points = np.asarray(points, dtype=float)
    height = points @ plane[:3] + plane[3]
    band = np.flatnonzero((height > min_height) & (height < max_height))
    if len(band) < min_points:
        raise CatgraspInputError(f"no object above the table plane ({len(band)} points above {min_height} m)")
    above = points[band]
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(above))
    labels = np.asarray(pcd.cluster_dbscan(eps=cluster_eps, min_points=min(min_points, 10)))
    good = labels >= 0
    if not np.any(good):
        raise CatgraspInputError("clustering found no object above the table")
    ids, counts = np.unique(labels[good], return_counts=True)
    if near is not None:
        centres = np.array([above[labels == i].mean(axis=0) for i in ids])
        pick = ids[int(np.argmin(np.linalg.norm(centres[:, :2] - np.asarray(near)[:2], axis=1)))]
    else:
        pick = ids[int(np.argmax(counts))]
    chosen = band[labels == pick]
    if len(chosen) < min_points:
        raise CatgraspInputError(f"the object cluster has only {len(chosen)} points")
    mask = np.zeros(len(points), dtype=bool)
    mask[chosen] = True
    return mask


def segment_object(
    points: np.ndarray,
    min_height: float = 0.006,
    max_height: float = 0.5,
    cluster_eps: float = 0.015,
    min_points: int = 30,
    near: np.ndarray | None = None,
    seed: int = 0,
) -> np.ndarray:
    """The object's points (M, 3) [m] from a table-top cloud (N, 3) [m] in a z-up frame."""
    points = np.asarray(points, dtype=float)
    if len(points) < 3 * min_points:
        raise CatgraspInputError(f"too few points ({len(points)}) to segment a table and an object")
    plane, _ = fit_table_plane(points, seed=seed)
    return points[object_mask(points, plane, min_height, max_height, cluster_eps, min_points, near)]
