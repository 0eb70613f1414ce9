"""Single depth views of a table-top scene by ray casting (open3d's RaycastingScene: no GPU, no GL).

``partial_view`` renders the table (a large thin box, top at z = 0) and one object at a pose, applies
the sensor model, back-projects every returned pixel to the world frame and returns the cloud with
the ground truth needed only by the evaluation (which pixels hit the object, its true pose).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import open3d as o3d
import trimesh

from catgrasp_jax.geometry import pose_to_matrix
from catgrasp_jax.objects.base import GraspObject
from catgrasp_jax.perception.camera import Camera, kinect_camera
from catgrasp_jax.perception.sensor import SensorModel, apply_sensor

__all__ = ["PartialView", "partial_view", "raycast_depth"]

OBJECT_ID, TABLE_ID = 0, 1


class PartialView(NamedTuple):
    """One rendered view.

    Attributes:
      points: (N, 3) world-frame cloud [m] of every returned pixel (table and object).
      on_object: (N,) ground truth, which points hit the object (evaluation only).
      depth: (H, W) the noisy depth image [m], 0 where nothing returned.
      camera: the camera. object_pose: (6,) the object's true pose [x, y, z, ax, ay, az].
    """

    points: np.ndarray
    on_object: np.ndarray
    depth: np.ndarray
    camera: Camera
    object_pose: np.ndarray


def _tensor_mesh(mesh: trimesh.Trimesh) -> o3d.t.geometry.TriangleMesh:
    t = o3d.t.geometry.TriangleMesh()
    t.vertex.positions = o3d.core.Tensor(np.asarray(mesh.vertices, dtype=np.float32))
    t.triangle.indices = o3d.core.Tensor(np.asarray(mesh.faces, dtype=np.int32))
    return t


def raycast_depth(meshes: list[trimesh.Trimesh], camera: Camera) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cast one ray per pixel: (depth along the optical axis (H, W) [m], geometry id (H, W), |cos
    incidence| (H, W)). Pixels that hit nothing have depth 0 and id -1."""
    scene = o3d.t.geometry.RaycastingScene()
    for mesh in meshes:
        scene.add_triangles(_tensor_mesh(mesh))
    origins, dirs = camera.rays()
    rays = o3d.core.Tensor(np.concatenate([origins, dirs], axis=-1).astype(np.float32))
    hit = scene.cast_rays(rays)
    t = hit["t_hit"].numpy()
    ids = hit["geometry_ids"].numpy().astype(np.int64)
    normals = hit["primitive_normals"].numpy()
    found = np.isfinite(t)
    forward = camera.pose[:3, 2]
    depth = np.where(found, t * (dirs @ forward), 0.0)
    ids = np.where(found, ids, -1)
    cos = np.abs(np.sum(normals * dirs, axis=-1))
    return depth, ids, np.where(found, cos, 0.0)


def _table_mesh(center: np.ndarray, size: float = 1.6) -> trimesh.Trimesh:
    table = trimesh.creation.box(extents=[size, size, 0.02])
    table.apply_translation([center[0], center[1], -0.01])
    return table


def partial_view(
    obj: GraspObject,
    object_pose: np.ndarray | None = None,
    camera: Camera | None = None,
    sensor: SensorModel = SensorModel(),
    seed: int = 0,
) -> PartialView:
    """Render ``obj`` at ``object_pose`` (6,) on the table from ``camera`` (default: a Kinect 0.8 m
    away, 38 deg up, looking at the object) with the sensor model; deterministic from ``seed``."""
    object_pose = np.zeros(6) if object_pose is None else np.asarray(object_pose, dtype=float)
    mesh = obj.mesh.copy()
    mesh.apply_transform(np.asarray(pose_to_matrix(object_pose), dtype=float))
    if camera is None:
        camera = kinect_camera(target=object_pose[:3] + np.array([0.0, 0.0, 0.5 * float(obj.mesh.bounds[1][2])]))
    depth, ids, cos = raycast_depth([mesh, _table_mesh(object_pose[:3])], camera)
    noisy = apply_sensor(depth, cos, sensor, seed)
    rng = np.random.default_rng([12, int(seed)])
    u, v = np.meshgrid(np.arange(camera.width) + 0.5, np.arange(camera.height) + 0.5)
    if sensor.noise:
        u = u + rng.normal(scale=sensor.lateral_px, size=u.shape)
        v = v + rng.normal(scale=sensor.lateral_px, size=v.shape)
    keep = noisy > 0
    z = noisy[keep]
    cam = np.stack([(u[keep] - camera.cx) / camera.fx * z, (v[keep] - camera.cy) / camera.fy * z, z], axis=-1)
    points = cam @ camera.pose[:3, :3].T + camera.pose[:3, 3]
    return PartialView(points, ids[keep] == OBJECT_ID, noisy, camera, object_pose)
