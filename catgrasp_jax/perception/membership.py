"""Category membership: does the observed cloud look like an object of the model's category at all?

The registration's own score (``Fit.inlier_fraction``) is one-sided: it asks whether every observed
point lies near the registered model. A cloud much smaller than the category's objects (a cube, a
puck, a thin tube) or one missing what every member has (a cylinder without a mug's handle, seen
from the handle's side) passes it. The membership test is two-sided (paper §3.4 scores only the
first side; this is an addition, and the planner's refusal rests on it):

* ``inlier_fraction`` (the registration's): the share of observed points within ``d_max`` of the
  registered model;
* ``coverage``: the share of the registered model's *visible* surface, seen from the camera, that
  the observed cloud explains (an observed point within ``radius``). Visible means front-most along
  the viewing ray in an image cell two voxels wide (a z-buffer over the model's down-sampled points,
  a few to a cell so that no cell of the near side is empty: self-occlusion, the far side and a
  mug's inside wall seen from below the rim drop out);
  model points lower than ``floor`` above the support plane are left out, as the table segmentation
  removes the observed ones there.

The score of one model is ``min(inlier_fraction, coverage)`` and a cloud's membership is the best
model's score; ``PlannerConfig.min_membership`` is the refusal threshold, calibrated by
``benchmarks/bench_membership.py`` on novel objects of the category against boxes and cylinders of
household sizes.

Without a viewpoint (a bare cloud), the coverage is the largest over ``BLIND_VIEWS``, a fixed set of
orthographic viewing directions around the object (every 20 deg of azimuth at 20, 40 and 60 deg of
elevation): the most charitable camera, so a blind test refuses less than one that knows the camera.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from catgrasp_jax.errors import CatgraspInputError

__all__ = ["BLIND_VIEWS", "blind_visible_masks", "coverage", "membership_score", "visible_mask"]


def _blind_views() -> np.ndarray:
    az = np.deg2rad(np.arange(0.0, 360.0, 20.0))
    el = np.deg2rad(np.array([20.0, 40.0, 60.0]))
    a, e = np.meshgrid(az, el, indexing="ij")
    return np.stack([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)], axis=-1).reshape(-1, 3)


#: (54, 3) unit directions from the object toward an unknown camera (module docstring).
BLIND_VIEWS = _blind_views()


def _image_frame(axis: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(axis, side, up): the unit viewing axis (toward the camera) and the image's two axes."""
    axis = axis / np.linalg.norm(axis)
    side = np.cross(axis, [0.0, 0.0, 1.0])
    if np.linalg.norm(side) < 1e-6:  # looking straight down or up
        side = np.cross(axis, [1.0, 0.0, 0.0])
    side /= np.linalg.norm(side)
    return axis, side, np.cross(axis, side)


#: (3, 54, 3): ``_image_frame`` of every blind view (axis, side, up), made once.
_BLIND_FRAMES = np.stack([np.stack(_image_frame(np.asarray(t, dtype=np.float64))) for t in BLIND_VIEWS], axis=1)


def _front_most(nearness: np.ndarray, iu: np.ndarray, iv: np.ndarray, cell: float) -> np.ndarray:
    """(N, V) bool: in each of V views, the points front-most within ``1.5 cell`` in their image cell
    (cells ``iu``, ``iv``; ``nearness`` larger nearer the camera). One z-buffer, the views' cells kept
    apart by an offset."""
    key = (iu - iu.min(axis=0)) * (iv.max(axis=0) - iv.min(axis=0) + 1) + (iv - iv.min(axis=0))
    cells = key.max(axis=0) + 1
    key = key + (np.cumsum(cells) - cells)[None, :]
    front = np.full(int(cells.sum()), -np.inf)
    np.maximum.at(front, key.ravel(), nearness.ravel())
    return nearness >= front[key] - 1.5 * cell


def visible_mask(points: np.ndarray, cell: float, eye: np.ndarray | None = None, toward: np.ndarray | None = None):
    """Which of ``points`` (N, 3) [m] a camera sees: front-most within ``1.5 cell`` in their image cell.

    Give ``eye`` (3,), the camera's position (a perspective view), or ``toward`` (3,), a direction
    from the object to a far camera (an orthographic view). Image cells are ``cell`` [m] wide at the
    points' mean depth. Returns an (N,) bool mask.
    """
    points = np.asarray(points, dtype=np.float64)
    if (eye is None) == (toward is None):
        raise CatgraspInputError("give exactly one of eye and toward")
    rel = points - np.asarray(eye, dtype=np.float64) if eye is not None else points
    axis = -rel.mean(axis=0) if eye is not None else np.asarray(toward, dtype=np.float64)
    axis, side, up = _image_frame(axis)  # axis: toward the camera
    nearness = rel @ axis  # larger is nearer the camera
    u, v = rel @ side, rel @ up
    if eye is not None:  # perspective: image coordinates at the mean depth
        scale = float(np.mean(-nearness)) / np.maximum(-nearness, 1e-9)
        u, v = u * scale, v * scale
    iu = np.floor(u / cell).astype(np.int64)
    iv = np.floor(v / cell).astype(np.int64)
    return _front_most(nearness[:, None], iu[:, None], iv[:, None], cell)[:, 0]


def blind_visible_masks(points: np.ndarray, cell: float) -> np.ndarray:
    """``visible_mask(points, cell, toward=t)`` for every ``t`` of ``BLIND_VIEWS`` at once: (N, 54)
    bool (the projections as one product, one z-buffer for all views)."""
    points = np.asarray(points, dtype=np.float64)
    axis, side, up = (points @ f.T for f in _BLIND_FRAMES)  # (N, 54) each
    return _front_most(axis, np.floor(side / cell).astype(np.int64), np.floor(up / cell).astype(np.int64), cell)


def coverage(
    observed_tree: cKDTree,
    model_points: np.ndarray,
    cell: float,
    radius: float,
    floor: float,
    viewpoint: np.ndarray | None = None,
) -> float:
    """The share of the visible registered model surface that the observed cloud explains (module
    docstring).

    Args:
      observed_tree: KD-tree of the observed (down-sampled) points [m, world].
      model_points: (M, 3) the model's down-sampled points moved by the fit [m, world].
      cell: image cell [m] (the registration voxel). radius: an explained point's distance [m].
      floor: model points below this height [m] are left out (the segmentation's cut).
      viewpoint: (3,) the camera's position [m, world]; None: the best of ``BLIND_VIEWS``.
    Returns a share in [0, 1] (1.0 when no model point is left above the floor: nothing to miss).
    """
    pts = np.asarray(model_points, dtype=np.float64)
    pts = pts[pts[:, 2] >= floor]
    if len(pts) == 0:
        return 1.0
    explained = observed_tree.query(pts, distance_upper_bound=radius)[0] < radius
    if viewpoint is not None:
        seen = visible_mask(pts, cell, eye=viewpoint)
        return float(np.mean(explained[seen]))
    seen = blind_visible_masks(pts, cell)  # every view sees its front-most points: no view is empty
    return float(np.max((seen & explained[:, None]).sum(axis=0) / seen.sum(axis=0)))


def membership_score(explained: np.ndarray, coverages: np.ndarray) -> tuple[float, int]:
    """The cloud's membership (the best model's ``min(explained, coverage)``) and that model; models
    with a NaN coverage (not computed) are left out; (NaN, -1) when none has one."""
    cover = np.asarray(coverages, dtype=float)
    score = np.where(np.isfinite(cover), np.minimum(np.asarray(explained, dtype=float), cover), -np.inf)
    best = int(np.argmax(score))
    if not np.isfinite(score[best]):
        return float("nan"), -1
    return float(score[best]), best
