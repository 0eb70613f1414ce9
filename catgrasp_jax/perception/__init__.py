"""Perception: single-view partial clouds (open3d ray casting + a Kinect noise model), table
segmentation, cloud files, and registration of a cloud to every training model (FPFH + RANSAC + ICP,
or the default upright 4-DOF ICP).

Names load lazily (PEP 562): importing ``catgrasp_jax.perception.registration`` in upright mode
needs no open3d, so the GPU machines (which lack it) can register clouds; the views and the
table segmentation import open3d when first used.
"""

from importlib import import_module

_WHERE = {
    "Camera": "camera",
    "kinect_camera": "camera",
    "look_at": "camera",
    "load_cloud": "cloud_io",
    "validate_cloud": "cloud_io",
    "table_in_cloud": "cloud_io",
    "Fit": "registration",
    "RegistrationParams": "registration",
    "register": "registration",
    "register_all": "registration",
    "fit_table_plane": "segment",
    "segment_object": "segment",
    "SensorModel": "sensor",
    "apply_sensor": "sensor",
    "PartialView": "views",
    "partial_view": "views",
    "raycast_depth": "views",
}

__all__ = sorted(_WHERE)


def __getattr__(name: str):
    if name in _WHERE:
        return getattr(import_module(f"catgrasp_jax.perception.{_WHERE[name]}"), name)
    raise AttributeError(f"module 'catgrasp_jax.perception' has no attribute {name!r}")
