"""From what a robot's camera gives to what the planner takes: the object cloud in the table frame.

``observe_depth(depth, intrinsics, camera_to_base)`` back-projects a depth image
(``perception.depth``), ``observe_cloud(points, camera_to_base)`` takes a camera-frame cloud; both

1. fit the table plane in the camera frame (``perception.segment.fit_table_plane``: a seeded RANSAC that gives
   the same plane in every process, refined by least squares; its normal turned toward the camera) and
   refuse a view
   where it is not a table (fewer than ``MIN_TABLE_SHARE`` of the points on it, or tilted more than
   ``robot.frames.MAX_TABLE_TILT_DEG`` from the base's z axis);
2. segment the object standing on it (``perception.segment.object_mask``: the largest cluster, or the
   one nearest ``near``, a base-frame point), and refuse an object cut by the image border;
3. derive the table frame (``robot.frames.table_frame``) and return the object's points in it: the
   planner's input (table frame, table removed), with the transforms that map its answer back.
"""

from __future__ import annotations

import math
import time
import warnings
from typing import NamedTuple

import numpy as np

from catgrasp_jax.errors import CatgraspInputError, CatgraspWarning
from catgrasp_jax.geometry import inverse, transform_points
from catgrasp_jax.perception.cloud_io import units_that_fit
from catgrasp_jax.perception.depth import DEPTH_RANGE_M, Intrinsics, depth_to_points, touches_border
from catgrasp_jax.robot.frames import MAX_TABLE_TILT_DEG, plane_in_frame, table_frame, table_tilt_deg

__all__ = [
    "FIELD_OF_VIEW_DEG",
    "MIN_TABLE_SHARE",
    "Observation",
    "intrinsics_suspects",
    "observe_cloud",
    "observe_depth",
]

#: The table must hold at least this share of the view's points (within ``TABLE_BAND_M`` of the plane).
MIN_TABLE_SHARE = 0.1
TABLE_BAND_M = 0.004


class Observation(NamedTuple):
    """One view, ready for the planner.

    Attributes:
      cloud: (M, 3) the object's points in the table frame [m] (``planner.plan``'s input).
      table_to_base, camera_to_base: (4, 4) transforms [m].
      points_base: (N, 3) every returned point of the view in the base frame; on_object: (N,) bool.
      plane_camera: (4,) the table plane (a, b, c, d) in the camera frame, normal toward the camera.
      timings: seconds of "decode" (depth images only) and "segment".
    """

    cloud: np.ndarray
    table_to_base: np.ndarray
    camera_to_base: np.ndarray
    points_base: np.ndarray
    on_object: np.ndarray
    plane_camera: np.ndarray
    timings: dict[str, float]


def observe_cloud(
    points: np.ndarray,
    camera_to_base: np.ndarray,
    near: np.ndarray | None = None,
    seed: int = 0,
    max_tilt_deg: float | None = MAX_TABLE_TILT_DEG,
    pixels: np.ndarray | None = None,
    image_shape: tuple[int, int] | None = None,
    min_height: float = 0.006,
    max_height: float = 0.5,
    suspects: str = "",
) -> Observation:
    """The ``Observation`` of a camera-frame cloud (N, 3) [m] with the table in it (module docstring).

    ``pixels`` (N, 2) (row, column) and ``image_shape`` (H, W), when the cloud comes from an image,
    let it refuse an object cut by the border. ``suspects``: what else looked wrong in the inputs
    (``intrinsics_suspects``), added to the errors that it could explain.
    """
    from catgrasp_jax.perception.segment import fit_table_plane, object_mask

    t0 = time.perf_counter()
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3:
        raise CatgraspInputError(f"a camera-frame cloud is an (N, 3) array of x, y, z; got shape {points.shape}")
    finite = np.all(np.isfinite(points), axis=1)
    if not np.all(finite):
        dropped = int(np.sum(~finite))
        warnings.warn(f"cloud: dropped {dropped} of {len(points)} rows with NaN or inf", CatgraspWarning, stacklevel=2)
        points = points[finite]
        pixels = None if pixels is None else np.asarray(pixels)[finite]
    if len(points) < 500:
        raise CatgraspInputError(f"the view has {len(points)} points; a table and an object need at least 500")
    also = f"; {suspects}" if suspects else ""
    # The depth along the optical axis (camera z), as the sensor measured it: unlike the distance it
    # does not grow with a wrong focal length.
    distance = float(np.median(points[:, 2]))
    lo, hi = DEPTH_RANGE_M
    if not (lo <= distance <= hi):
        fits = units_that_fit(distance, lo, hi)
        raise CatgraspInputError(
            f"the cloud's median depth (camera z) is {distance:g}, outside a depth camera's {lo:g}-{hi:g} m"
            + (f": it looks like {' or '.join(n for n, _ in fits)}, not metres" if fits else "")
            + also
        )
    plane_cam, _ = fit_table_plane(points, distance=TABLE_BAND_M, seed=seed, toward=np.zeros(3))
    on_plane = np.abs(points @ plane_cam[:3] + plane_cam[3]) < TABLE_BAND_M
    if np.mean(on_plane) < MIN_TABLE_SHARE:
        raise CatgraspInputError(
            f"no table plane found: the largest plane holds {np.mean(on_plane):.0%} of the view's points (at least "
            f"{MIN_TABLE_SHARE:.0%} needed); the camera must see the table around the object"
        )
    points_base = transform_points(camera_to_base, points, np)
    plane_base = plane_in_frame(plane_cam, camera_to_base)
    tilt = table_tilt_deg(plane_base)
    if max_tilt_deg is not None and tilt > max_tilt_deg:
        raise CatgraspInputError(
            f"no table plane found: the largest plane in view ({np.mean(on_plane):.0%} of the points) is {tilt:.0f} "
            f"deg from level in the base frame (at most {max_tilt_deg:g}); the camera must see the table around the "
            "object, and camera_to_base must map camera points into the robot base (metres, base z up)" + also
        )
    # A provisional table frame (origin under the camera) to segment in z-up coordinates.
    provisional = table_frame(plane_base, camera_to_base[None, :3, 3], max_tilt_deg=None)  # checked above
    to_table = inverse(provisional, np)
    near_table = None if near is None else transform_points(to_table, np.asarray(near, dtype=float)[None], np)[0]
    mask = object_mask(
        transform_points(to_table, points_base, np),
        np.array([0.0, 0.0, 1.0, 0.0]),
        min_height,
        max_height,
        near=near_table,
    )
    if pixels is not None and image_shape is not None:
        edge = touches_border(np.asarray(pixels)[mask], image_shape)
        if edge:
            raise CatgraspInputError(
                f"the object is cut by the image border ({edge} of its {int(mask.sum())} pixels lie at the edge): "
                "move the camera so that the whole object is in view"
            )
    table_to_base = table_frame(plane_base, points_base[mask], max_tilt_deg=None)
    cloud = transform_points(inverse(table_to_base, np), points_base[mask], np)
    timings = {"segment": time.perf_counter() - t0}
    return Observation(cloud, table_to_base, np.asarray(camera_to_base, float), points_base, mask, plane_cam, timings)


def observe_depth(
    depth: np.ndarray,
    intrinsics: Intrinsics,
    camera_to_base: np.ndarray,
    near: np.ndarray | None = None,
    seed: int = 0,
    **kwargs,
) -> Observation:
    """The ``Observation`` of a depth image (H, W) [units of ``intrinsics.depth_scale``]."""
    t0 = time.perf_counter()
    points, pixels = depth_to_points(depth, intrinsics)
    decode = time.perf_counter() - t0
    suspects = intrinsics_suspects(intrinsics, np.shape(depth))
    if suspects:
        warnings.warn(suspects, CatgraspWarning, stacklevel=2)
    obs = observe_cloud(
        points, camera_to_base, near, seed, pixels=pixels, image_shape=np.shape(depth), suspects=suspects, **kwargs
    )
    return obs._replace(timings={"decode": decode, **obs.timings})


#: The horizontal and vertical fields of view [deg] of table-top depth cameras (Kinect v1 57 x 43,
#: RealSense D435 87 x 58, Azure Kinect up to 120 x 120), widened.
FIELD_OF_VIEW_DEG = (20.0, 130.0)


def intrinsics_suspects(intrinsics: Intrinsics, image_shape: tuple[int, ...]) -> str:
    """What looks wrong in ``intrinsics`` for an image of ``image_shape`` (H, W), or "": a field of
    view outside ``FIELD_OF_VIEW_DEG`` (a wrong fx or fy), a principal point outside the image (a
    wrong cx or cy). A wrong focal length stretches the view and tilts its table, which reads as a
    wrong camera_to_base; the errors name this too."""
    height, width = int(image_shape[0]), int(image_shape[1])
    h_fov = math.degrees(2.0 * math.atan(0.5 * width / intrinsics.fx))
    v_fov = math.degrees(2.0 * math.atan(0.5 * height / intrinsics.fy))
    lo, hi = FIELD_OF_VIEW_DEG
    out = []
    if not (lo <= h_fov <= hi and lo <= v_fov <= hi):
        out.append(
            f"the intrinsics give this {width}x{height} image a {h_fov:.0f} x {v_fov:.0f} deg field of view (depth "
            f"cameras: {lo:.0f}-{hi:.0f} deg): check fx and fy"
        )
    if not (0.0 <= intrinsics.cx <= width and 0.0 <= intrinsics.cy <= height):
        out.append(
            f"the principal point ({intrinsics.cx:g}, {intrinsics.cy:g}) px is outside the image: check cx and cy"
        )
    return "; ".join(out)
