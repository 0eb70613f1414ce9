"""Load point clouds from .ply, .pcd (open3d), .npy and .xyz (NumPy) with validation."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from catgrasp_jax.errors import CatgraspFileNotFoundError, CatgraspInputError, CatgraspWarning

__all__ = [
    "frame_hints",
    "MIN_POINTS",
    "OBJECT_EXTENT_M",
    "load_cloud",
    "read_points",
    "table_in_cloud",
    "units_that_fit",
    "validate_cloud",
]

MIN_POINTS = 50
MAX_EXTENT_M = 2.0
#: The sizes [m] a table-top object of any category can span (a 2 cm knife handle to a 60 cm box).
OBJECT_EXTENT_M = (0.02, 0.6)
#: Table check: points within this height [m] of the table plane z = 0 ...
TABLE_BAND_M = 0.005
#: ... making up more than this share of the cloud, spread this many times wider than the rest.
TABLE_SHARE, TABLE_SPREAD = 0.25, 1.5

_UNITS = ((100.0, "centimetres", "divide by 100"), (1000.0, "millimetres", "divide by 1000"))


def units_that_fit(value: float, lo: float, hi: float) -> list[tuple[str, str]]:
    """(name, what to do) of each unit (centimetres, millimetres) in which a length ``value`` that
    should lie in [lo, hi] metres does."""
    return [(name, how) for factor, name, how in _UNITS if lo <= value / factor <= hi]


def validate_cloud(
    points: np.ndarray,
    source: str = "cloud",
    min_points: int = MIN_POINTS,
    size_range: tuple[float, float] | None = None,
) -> np.ndarray:
    """(N, 3) float64 metres from an (N, >= 3) array, with clear errors for what is plainly wrong.

    * shape: (N, 3) or more columns (the first three are x, y, z); a (3, N) array is refused as
      transposed;
    * non-finite rows are dropped, counted and reported (``CatgraspWarning``); fewer than
      ``min_points`` finite points are refused;
    * units, by the object's size: the cloud's largest extent must fit ``size_range`` [m] (default
      ``OBJECT_EXTENT_M``, or the span of a model's objects, widened 3x, see ``planner``); one that
      fits it in centimetres or millimetres is refused with the factor to divide by.
    """
    points = np.asarray(points, dtype=np.float64)
    if points.ndim == 2 and points.shape[0] == 3 and points.shape[1] > 3:
        raise CatgraspInputError(
            f"{source}: a cloud is an (N, 3) array of x, y, z; got shape {points.shape}, which looks "
            "transposed: pass points.T"
        )
    if points.ndim != 2 or points.shape[1] < 3:
        raise CatgraspInputError(f"{source}: a cloud is an (N, 3) array of x, y, z; got shape {points.shape}")
    points = points[:, :3]
    finite = np.all(np.isfinite(points), axis=1)
    dropped = int(np.sum(~finite))
    points = points[finite]
    if len(points) < min_points:
        raise CatgraspInputError(
            f"{source}: {len(points)} finite points ({dropped} non-finite dropped); at least {min_points} needed"
        )
    if dropped:
        message = f"{source}: dropped {dropped} of {dropped + len(points)} rows with NaN or inf"
        warnings.warn(message, CatgraspWarning, stacklevel=2)
    extent = float(np.max(points.max(axis=0) - points.min(axis=0)))
    lo, hi = size_range or OBJECT_EXTENT_M
    if extent > MAX_EXTENT_M or (size_range is not None and extent > hi):
        fits = units_that_fit(extent, lo, hi)
        if fits:
            name, how = " or ".join(f[0] for f in fits), "; ".join(f[1] for f in fits)
            raise CatgraspInputError(
                f"{source}: the cloud spans {extent:g} units and an object of this kind {lo:g}-{hi:g} m: it "
                f"looks like {name}, not metres ({how})"
            )
        hints = frame_hints(points)
        if table_in_cloud(points)[0]:
            cause = "it still holds the table: remove it with `--segment` (Python: perception.segment_object)"
        elif hints:
            cause = "; ".join(hints)
        else:
            cause = (
                "not metres, or more than the object: remove the table and the background (`--segment`; "
                "Python: perception.segment_object)"
            )
        raise CatgraspInputError(
            f"{source}: the cloud spans {extent:g} m, an object of this kind {lo:g}-{hi:g} m: {cause}"
        )
    return points


#: How far below the table plane (z = 0) a table-frame cloud's points may reach: the sensor's noise.
BELOW_TABLE_M = 0.02
#: How high above the table a table-frame object's lowest observed point may be: a rest (the shipped
#: tools lie 15 cm up) plus an occluded base.
ABOVE_TABLE_M = 0.3


def frame_hints(points: np.ndarray) -> list[str]:
    """What the coordinates of an (N, 3) cloud say against the table frame the planner expects (z up,
    the table top at z = 0, the object standing on it): likely causes for a clear message, or [].

    * the lowest points far above the table and every z positive: a camera-frame cloud (z is depth);
    * points well below the table: another up axis (a y-up export) or another frame.
    """
    points = np.asarray(points, dtype=np.float64)
    z_low = float(np.percentile(points[:, 2], 2))
    hints = []
    if z_low > ABOVE_TABLE_M:
        hints.append(
            f"its lowest points are {z_low:.2f} m above the table plane z = 0: a camera-frame cloud? give "
            "`--camera-to-base` with it (Python: robot.plan_robot), or transform it into the table frame"
        )
    elif z_low < -BELOW_TABLE_M:
        hints.append(
            f"its points reach {-z_low:.2f} m below the table plane z = 0: is its up axis z (a y-up export needs "
            "turning) and is it in the table frame?"
        )
    return hints


def table_in_cloud(points: np.ndarray) -> tuple[bool, float]:
    """Whether an (N, 3) cloud in the table frame (table top at z = 0) still holds the table: more
    than ``TABLE_SHARE`` of its points within ``TABLE_BAND_M`` of z = 0, spread over more than
    ``TABLE_SPREAD`` times the horizontal extent of the points 1 cm and more above it (extents from
    the 5th to the 95th percentile, so that the sensor's noise on the table does not count). Returns
    (verdict, that share)."""
    points = np.asarray(points, dtype=np.float64)
    low = np.abs(points[:, 2]) < TABLE_BAND_M
    share = float(np.mean(low))
    if share <= TABLE_SHARE:
        return False, share

    def spread(xy: np.ndarray) -> float:
        return float(np.max(np.percentile(xy, 95, axis=0) - np.percentile(xy, 5, axis=0)))

    rest = points[points[:, 2] > 2 * TABLE_BAND_M, :2]
    return spread(points[low, :2]) > TABLE_SPREAD * (spread(rest) if len(rest) >= 10 else 0.0), share


def _check_header(path: Path, suffix: str) -> None:
    """Refuse an empty file or one without a PLY / PCD header before open3d's parser sees it (it prints
    its own errors to the terminal and returns no points)."""
    with open(path, "rb") as f:
        head = f.read(256)
    if not head.strip():
        raise CatgraspInputError(f"{path}: the file is empty")
    if suffix == ".ply" and not head.startswith(b"ply"):
        raise CatgraspInputError(f"{path}: not a PLY file (it does not start with the line 'ply')")
    if suffix == ".pcd" and not any(line.split()[:1] in ([b"VERSION"], [b"FIELDS"]) for line in head.splitlines()):
        raise CatgraspInputError(f"{path}: not a PCD file (no VERSION or FIELDS line in its header)")


def read_points(path: str | Path) -> np.ndarray:
    """Read ``path`` (.ply, .pcd, .npy, .xyz / .txt) as it is: an array, no checks of shape or units
    (a camera-frame view with its table and background, see ``robot.observation``)."""
    path = Path(path)
    if not path.exists():
        raise CatgraspFileNotFoundError(f"cloud file {path} does not exist")
    suffix = path.suffix.lower()
    if suffix in (".ply", ".pcd"):
        _check_header(path, suffix)
    try:
        if suffix in (".ply", ".pcd"):
            import open3d as o3d

            return np.asarray(o3d.io.read_point_cloud(str(path)).points)
        if suffix == ".npy":
            return np.load(path, allow_pickle=False)
        if suffix in (".xyz", ".txt"):
            return np.loadtxt(path, ndmin=2)
    except Exception as exc:
        raise CatgraspInputError(f"{path}: not a readable point cloud ({type(exc).__name__}: {exc})") from exc
    raise CatgraspInputError(f"{path}: unknown cloud format {suffix!r}; use .ply, .pcd, .npy or .xyz")


def load_cloud(path: str | Path, min_points: int = MIN_POINTS) -> np.ndarray:
    """Read ``path`` (.ply, .pcd, .npy, .xyz / .txt) as an (N, 3) object cloud in metres
    (``read_points``, then ``validate_cloud``)."""
    return validate_cloud(read_points(path), str(path), min_points)
