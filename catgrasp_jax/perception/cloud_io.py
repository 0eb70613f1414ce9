"""Load point clouds from .ply, .pcd (open3d), .npy and .xyz (NumPy) with validation."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from catgrasp_jax.errors import CatgraspInputError

__all__ = ["MIN_POINTS", "load_cloud", "validate_cloud"]

MIN_POINTS = 50
MAX_EXTENT_M = 2.0


def validate_cloud(points: np.ndarray, source: str = "cloud", min_points: int = MIN_POINTS) -> np.ndarray:
    """(N, 3) float64 metres: non-finite points dropped; refuses too few points and clouds in mm."""
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] < 3:
        raise CatgraspInputError(f"{source}: a cloud is an (N, 3) array of x, y, z; got shape {points.shape}")
    points = points[:, :3]
    finite = np.all(np.isfinite(points), axis=1)
    points = points[finite]
    if len(points) < min_points:
        raise CatgraspInputError(
            f"{source}: {len(points)} finite points ({int(np.sum(~finite))} non-finite dropped); "
            f"at least {min_points} needed"
        )
    extent = float(np.max(points.max(axis=0) - points.min(axis=0)))
    if extent > MAX_EXTENT_M:
        raise CatgraspInputError(
            f"{source}: the cloud spans {extent:g} units; that is millimetres, not metres (divide by 1000)"
        )
    return points


def load_cloud(path: str | Path, min_points: int = MIN_POINTS) -> np.ndarray:
    """Read ``path`` (.ply, .pcd, .npy, .xyz / .txt) as an (N, 3) cloud in metres."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"cloud file {path} does not exist")
    suffix = path.suffix.lower()
    try:
        if suffix in (".ply", ".pcd"):
            import open3d as o3d

            points = np.asarray(o3d.io.read_point_cloud(str(path)).points)
        elif suffix == ".npy":
            points = np.load(path, allow_pickle=False)
        elif suffix in (".xyz", ".txt"):
            points = np.loadtxt(path, ndmin=2)
        else:
            raise CatgraspInputError(f"{path}: unknown cloud format {suffix!r}; use .ply, .pcd, .npy or .xyz")
    except CatgraspInputError:
        raise
    except Exception as exc:
        raise CatgraspInputError(f"{path}: not a readable point cloud ({type(exc).__name__}: {exc})") from exc
    return validate_cloud(points, str(path), min_points)
