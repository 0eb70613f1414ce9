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

* ``see_through`` (a model of closed objects only, ``RegistrationParams.see_through``: bottles and
  cans): the share of observed points the camera saw *through* the registered model, more than
  ``SEE_THROUGH_DEPTH`` cells behind its front-most surface along their viewing ray, on a steep
  surface. A closed model hides what lies behind its front; the inside wall of an open object (a
  pencil cup, a mug) lies there.

The score of one model is ``min(inlier_fraction, coverage, 1 - see_through)`` and a cloud's
membership is the best model's score; ``PlannerConfig.min_membership`` is the refusal threshold, calibrated by
``benchmarks/bench_membership.py`` on novel objects of the category against boxes and cylinders of
household sizes.

* ``side_roundness`` (a model whose every training object is round in every horizontal slice, as
  bottles and cans are; ``planner.choice.shape_evidence``): how far the cloud's side points lie from
  circles fitted to each horizontal slice of them, against the cloud's own noise. A box's flat faces
  leave centimetres where a bottle's side leaves its noise; the registration's shares cannot tell,
  as a round model fitted to a box lies within the membership radius of its faces (a tea box of
  8 x 8 x 13 cm passed the bottle model's test at 0.96). A refusal of its own, not a share.

Without a viewpoint (a bare cloud), the coverage is the largest over ``BLIND_VIEWS``, a fixed set of
orthographic viewing directions around the object (every 20 deg of azimuth at 20, 40 and 60 deg of
elevation): the most charitable camera, so a blind test refuses less than one that knows the camera.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from catgrasp_jax.errors import CatgraspInputError

__all__ = [
    "BLIND_VIEWS",
    "SEE_THROUGH_DEPTH",
    "SEE_THROUGH_MAX_NZ",
    "blind_visible_masks",
    "coverage",
    "membership_score",
    "see_through",
    "side_roundness",
    "visible_mask",
]

#: ``see_through``: how far [image cells of one voxel] behind the model's front surface an observed
#: point lies when the camera saw through the model (1.6 cm on the bottle model: more than a narrower
#: bottle's front lies behind a wider model's).
SEE_THROUGH_DEPTH = 2.0
#: ``see_through``: only surfaces steeper than 45 deg count (the normal's vertical part below this): a
#: lid or a floor seen below a taller model's top tells of the object's height, not of an open object.
SEE_THROUGH_MAX_NZ = 0.7


#: ``side_roundness``: slices this tall [m], each with at least ``ROUND_MIN_POINTS`` side points
#: (points whose surface normal is within 30 deg of horizontal) to be fitted.
ROUND_SLICE = 0.01
ROUND_MIN_POINTS = 30


def _local_planes(neighbourhoods: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The plane through each of ``neighbourhoods`` (N, K, 3) points [m]: its unit normal (N, 3), the
    least principal axis, and the points' RMS distance from it (N,) [m]."""
    centred = neighbourhoods - neighbourhoods.mean(axis=1, keepdims=True)
    values, vectors = np.linalg.eigh(np.einsum("nki,nkj->nij", centred, centred))
    return vectors[:, :, 0], np.sqrt(np.maximum(values[:, 0], 0.0) / neighbourhoods.shape[1])


def side_roundness(points: np.ndarray, normals: np.ndarray | None = None) -> tuple[float, float]:
    """How round the sides of ``points`` (N, 3) [m, z up] are: (residual, noise) [m].

    ``residual``: the median over the ``ROUND_SLICE``-tall slices of the side points (normal within
    30 deg of horizontal; slices with ``ROUND_MIN_POINTS`` or more) of their RMS distance from a circle
    fitted to the slice (Kasa's algebraic fit, in x-y): the median, so that a lid's lip, a shoulder or
    a table leftover in one slice does not decide; ``noise``: the median RMS distance of each side point's 12
    nearest neighbours from their own plane (the sensor's noise plus the surface's curvature at that
    scale). ``normals`` (N, 3): given (a mesh's samples: the noise is then 0), else estimated from the 12
    nearest points. (NaN, NaN) when no slice has enough side points: nothing to judge.
    """
    pts = np.asarray(points, dtype=np.float64)
    if len(pts) < ROUND_MIN_POINTS:
        return float("nan"), float("nan")
    if normals is None:
        normals, spread = _local_planes(pts[cKDTree(pts).query(pts, k=min(12, len(pts)))[1]])
    else:
        normals = np.asarray(normals, dtype=np.float64)
        spread = np.zeros(len(pts))
    side = np.abs(normals[:, 2]) < 0.5
    s = pts[side]
    if len(s) < ROUND_MIN_POINTS:
        return float("nan"), float("nan")
    bins = np.floor((s[:, 2] - s[:, 2].min()) / ROUND_SLICE).astype(np.int64)
    rms = []
    for b in np.unique(bins):
        xy = s[bins == b, :2]
        if len(xy) < ROUND_MIN_POINTS:
            continue
        centre = xy.mean(axis=0)
        q = xy - centre  # centred for conditioning: |p|^2 = 2 c.p + (r^2 - |c|^2)
        sol = np.linalg.lstsq(np.c_[2.0 * q, np.ones(len(q))], np.sum(q**2, axis=1), rcond=None)[0]
        radius = np.sqrt(max(sol[2] + sol[0] ** 2 + sol[1] ** 2, 0.0))
        rms.append(float(np.sqrt(np.mean((np.linalg.norm(q - sol[:2], axis=1) - radius) ** 2))))
    if not rms:
        return float("nan"), float("nan")
    return float(np.median(rms)), float(np.median(spread[side]))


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


def see_through(observed: np.ndarray, model_points: np.ndarray, cell: float, eye: np.ndarray, radius: float) -> float:
    """The share of ``observed`` (N, 3) points [m] that the camera at ``eye`` (3,) saw through the
    registered model's ``model_points`` (M, 3) [m] (module docstring).

    A point counts when it lies within ``radius`` of a model point (the explained share counted it)
    and more than ``SEE_THROUGH_DEPTH`` cells behind the model's front-most point in its image cell
    (a z-buffer of the model's points, cells ``cell`` [m] wide at the model's mean depth: one voxel),
    where that cell and the 8 around it all hold model points: at the model's silhouette the front's
    depth changes by centimetres over a cell (a wall seen edge-on) and a cell the down-sampled points
    leave empty has no front, so neither counts. Of those, only points on a surface steeper than
    45 deg count (``SEE_THROUGH_MAX_NZ``; the normal from the 8 nearest observed points): the inside
    of an open object's far wall does, the lid of a closed can shorter than the model does not (seen
    through the taller model's top, it tells of a height between the models', which the coverage
    judges). 0.0 for an empty cloud.
    """
    obs = np.asarray(observed, dtype=np.float64)
    pts = np.asarray(model_points, dtype=np.float64)
    if len(obs) == 0 or len(pts) == 0:
        return 0.0
    eye = np.asarray(eye, dtype=np.float64)
    rel_m, rel_o = pts - eye, obs - eye
    axis, side, up = _image_frame(-rel_m.mean(axis=0))
    depth_m, depth_o = np.maximum(-(rel_m @ axis), 1e-9), np.maximum(-(rel_o @ axis), 1e-9)
    mean_depth = float(depth_m.mean())

    def cells(rel, depth):
        scale = mean_depth / depth
        return np.floor(np.stack([rel @ side * scale, rel @ up * scale], axis=1) / cell).astype(np.int64)

    cm, co = cells(rel_m, depth_m), cells(rel_o, depth_o)
    lo = cm.min(axis=0) - 1
    shape = cm.max(axis=0) - lo + 2
    front = np.full(tuple(shape), np.inf)
    np.minimum.at(front, tuple((cm - lo).T), depth_m)
    inside = np.all((co - lo >= 1) & (co - lo <= shape - 2), axis=1)
    ij = np.where(inside[:, None], co - lo, 1)
    ring = np.array([front[ij[:, 0] + du, ij[:, 1] + dv] for du in (-1, 0, 1) for dv in (-1, 0, 1)])
    around = np.where(np.all(np.isfinite(ring), axis=0), ring[4], np.inf)  # at the silhouette: never
    behind = inside & (depth_o - around > SEE_THROUGH_DEPTH * cell)
    near = cKDTree(pts).query(obs[behind], distance_upper_bound=radius)[0] < radius
    seen = obs[behind][near]
    if len(seen) == 0:
        return 0.0
    # The surface's normal at each such point: the least principal axis of its 8 nearest observed points.
    normals = _local_planes(obs[cKDTree(obs).query(seen, k=min(8, len(obs)))[1]])[0]
    return float(np.sum(np.abs(normals[:, 2]) < SEE_THROUGH_MAX_NZ) / len(obs))


def membership_score(
    explained: np.ndarray, coverages: np.ndarray, through: np.ndarray | None = None
) -> tuple[float, int]:
    """The cloud's membership (the best model's ``min(explained, coverage, 1 - through)``; a NaN
    ``through``, not computed, counts as 0) and that model; models with a NaN coverage (not computed)
    are left out; (NaN, -1) when none has one."""
    cover = np.asarray(coverages, dtype=float)
    seen = np.asarray(explained, dtype=float)
    if through is not None:
        seen = np.minimum(seen, 1.0 - np.nan_to_num(np.asarray(through, dtype=float), nan=0.0))
    score = np.where(np.isfinite(cover), np.minimum(seen, cover), -np.inf)
    best = int(np.argmax(score))
    if not np.isfinite(score[best]):
        return float("nan"), -1
    return float(score[best]), best
