"""Perception: single-view partial clouds (open3d ray casting + a Kinect noise model), table
segmentation, cloud files, and registration of a cloud to every training model (FPFH + RANSAC + ICP).

Only the CPU stages use open3d; nothing on the GPU path imports this package.
"""

from catgrasp_jax.perception.camera import Camera, kinect_camera, look_at
from catgrasp_jax.perception.cloud_io import load_cloud, validate_cloud
from catgrasp_jax.perception.registration import Fit, RegistrationParams, register, register_all
from catgrasp_jax.perception.segment import fit_table_plane, segment_object
from catgrasp_jax.perception.sensor import SensorModel, apply_sensor
from catgrasp_jax.perception.views import PartialView, partial_view, raycast_depth

__all__ = [
    "Camera",
    "Fit",
    "PartialView",
    "RegistrationParams",
    "SensorModel",
    "apply_sensor",
    "fit_table_plane",
    "kinect_camera",
    "load_cloud",
    "look_at",
    "partial_view",
    "raycast_depth",
    "register",
    "register_all",
    "segment_object",
    "validate_cloud",
]
