"""Register a partial cloud to a training model: FPFH + RANSAC global alignment, then bounded ICP.

Paper §3.4: initial alignment by matching FPFH descriptors, refined by ICP with outlier rejection
(the models are not the target, so only close correspondences count). Here with open3d, parameters
scaled to the model's size (its bounding-box diagonal D):

* voxel down-sampling at ``voxel = voxel_fraction * D`` (default 0.035 D: 5 mm for a mug);
* normals from ``2 voxel`` neighbourhoods, FPFH from ``5 voxel`` ones;
* RANSAC on FPFH matches (3 points, edge-length and distance checkers, ``1.5 voxel`` inlier
  distance), run for ``hypotheses`` seeds; every hypothesis is refined and the best fit kept;
* point-to-plane ICP with correspondences bounded at ``icp_distance = 1.5 voxel``.

Beyond the paper, and the default for table-top scenes: ``upright=True`` restricts the pose to
table-top placements (a rotation about the table normal and a translation on the table, the model
resting on z = 0) and tries ``yaw_hypotheses`` initial yaws with a 4-DOF ICP; it needs no features
and never flips an object over.
``upright=False`` is the paper's full 6-DOF pipeline (FPFH + RANSAC + ICP); ``bench_registration.py``
reports both (the 6-DOF one flips mugs upside down in some views).

Fit scores (Eq. 4a/4b inputs), over the down-sampled observed points p_j with d_j the distance to the
registered model, truncated at the ICP bound (an unexplained point costs the most a point can):
``epsilon = sum_j min(d_j, d_max)^2`` [m^2] (``epsilon_mean`` the mean), ``sigma`` = the standard
deviation of those squared distances, ``inlier_fraction`` = share of points with d_j < d_max.
"""

from __future__ import annotations

import hashlib
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from scipy.spatial import cKDTree

from catgrasp_jax.errors import CatgraspInputError
from catgrasp_jax.geometry import matrix_to_pose
from catgrasp_jax.perception.cloud_io import validate_cloud
from catgrasp_jax.perception.membership import coverage, see_through

__all__ = [
    "Fit",
    "Prepared",
    "add_coverages",
    "fit_coverage",
    "fit_see_through",
    "voxel_down_sample",
    "RegistrationParams",
    "model_voxel",
    "prepare",
    "prepare_model",
    "register",
    "register_all",
    "register_prepared",
    "second_look",
]


def _o3d():
    """open3d, imported only for the 6-DOF (FPFH + RANSAC) mode: the upright mode runs without it."""
    import open3d as o3d

    o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
    return o3d


def voxel_down_sample(points: np.ndarray, voxel: float) -> np.ndarray:
    """The centroid of the points in each occupied cube of edge ``voxel`` [m], the grid anchored half a
    voxel below the cloud's minimum corner as in open3d's ``voxel_down_sample`` (same cells, same
    centroids), in the order of first occurrence."""
    points = np.asarray(points, dtype=np.float64)
    keys = np.floor((points - (points.min(axis=0) - 0.5 * voxel)) / voxel).astype(np.int64)
    span = keys.max(axis=0, initial=0) + 1
    if float(np.prod(span.astype(np.float64))) < 2.0**62:
        # One integer a cell, in the cells' lexicographic order: the same cells, first occurrences and
        # order as np.unique over the rows, at a fraction of its cost (a sort of int64, not of rows).
        keys = (keys[:, 0] * span[1] + keys[:, 1]) * span[2] + keys[:, 2]
        _, first, inverse = np.unique(keys, return_index=True, return_inverse=True)
    else:  # a grid too large for one int64 index (a cloud kilometres wide at a voxel of millimetres)
        _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    inverse = inverse.reshape(-1)
    counts = np.bincount(inverse)
    sums = np.stack([np.bincount(inverse, weights=points[:, j]) for j in range(3)], axis=1)
    order = np.argsort(first)
    return (sums / counts[:, None])[order]


#: ``second_look``: a fit whose coverage is below its explained share by more than this is looked at
#: again from every yaw; a pose it finds must explain no less than this below the fit's share.
SECOND_LOOK_GAP = 0.2
SECOND_LOOK_KEEP = 0.05


@dataclass(frozen=True)
class RegistrationParams:
    """Registration settings (fractions of the model's bounding-box diagonal, counts).

    ``coverage_factor`` (voxels) is the membership radius of ``Fit.explained`` / ``Fit.coverage``;
    ``coverage_floor`` [m] (plus one voxel) the height below which model points are not expected in
    the segmented cloud (``perception.segment.segment_object``'s ``min_height``). ``see_through``:
    score the share of the cloud seen through each fit (``perception.membership.see_through``, with a
    known camera) into the membership, for models of closed objects; None: the category model's
    ``info["see_through"]`` (``perception.fanout.model_params``; False where nothing says).
    """

    voxel_fraction: float = 0.035
    normal_factor: float = 2.0
    feature_factor: float = 5.0
    ransac_factor: float = 1.5
    icp_factor: float = 1.5
    ransac_iterations: int = 20000
    hypotheses: int = 3
    icp_iterations: int = 30
    upright: bool = True
    yaw_hypotheses: int = 12
    icp_points: int = 300
    deterministic: bool = True
    coverage_factor: float = 3.0
    coverage_floor: float = 0.006
    see_through: bool | None = None


class Fit(NamedTuple):
    """One model's registration to the observed cloud (what the planner and best single consume).

    Attributes:
      transform: (4, 4) model frame -> world. pose: (6,) the same as [x, y, z, ax, ay, az].
      epsilon: sum of truncated squared distances [m^2]; epsilon_mean: their mean [m^2].
      sigma: standard deviation of the squared distances [m^2]. inlier_fraction: in [0, 1].
      seconds: wall time of this registration.
      explained: the share of observed points within the membership radius (``coverage_factor``
        voxels, looser than ``d_max``: novel shapes differ from the models) of the registered model.
      coverage: the share of the registered model's visible surface within that radius of an
        observed point (``perception.membership``). NaN when not computed (``register_all`` skips
        models whose ``explained`` shows they cannot give the cloud's membership score).
      blind_coverage: with a known camera, the best-explaining model's coverage from the most
        charitable of ``membership.BLIND_VIEWS`` as well (NaN otherwise): a cloud that fits from
        another side than the camera's points to a wrong camera position.
      see_through: the share of observed points the camera saw through the registered model
        (``perception.membership.see_through``); NaN when not computed (no camera, a model of open
        objects, or a fit whose coverage was not computed).
    """

    transform: np.ndarray
    pose: np.ndarray
    epsilon: float
    epsilon_mean: float
    sigma: float
    inlier_fraction: float
    seconds: float
    explained: float = float("nan")
    coverage: float = float("nan")
    blind_coverage: float = float("nan")
    see_through: float = float("nan")


def _pcd(points: np.ndarray):
    o3d = _o3d()
    return o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, dtype=np.float64)))


def _scores(observed: np.ndarray, model_tree: cKDTree, transform: np.ndarray, d_max: float):
    """Fit scores of ``observed`` (N, 3) world points against the model at ``transform``."""
    inv = np.linalg.inv(transform)
    local = observed @ inv[:3, :3].T + inv[:3, 3]
    d, _ = model_tree.query(local, distance_upper_bound=d_max)  # farther: inf, truncated at d_max below
    sq = np.minimum(d, d_max) ** 2
    return float(np.sum(sq)), float(np.mean(sq)), float(np.std(sq)), float(np.mean(d < d_max))


def _yaw_matrix(yaw: float, t: np.ndarray) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    out = np.eye(4)
    out[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    out[:3, 3] = t
    return out


def _upright_icp(
    observed: np.ndarray,
    model: np.ndarray,
    tree: cKDTree,
    yaws: np.ndarray,
    d_max: float,
    iters: int,
    starts: list[np.ndarray] | None = None,
) -> list[np.ndarray]:
    """4-DOF ICP (yaw, x, y; z = 0: resting on the table) from every initial yaw at once.

    Each iteration matches all hypotheses' points in one KD-tree query and solves each hypothesis'
    planar Procrustes problem in closed form; correspondences are bounded at 3 d_max for the first
    third of the iterations, then at d_max.
    """
    h, n = len(yaws), len(observed)
    centre = np.array([observed[:, 0].mean(), observed[:, 1].mean()])
    offset = model[:, :2].mean(axis=0)
    yaw = np.asarray(yaws, dtype=float).copy()
    c, s = np.cos(yaw), np.sin(yaw)
    t = centre[None] - np.stack([c * offset[0] - s * offset[1], s * offset[0] + c * offset[1]], axis=1)
    if starts is not None:  # continue from given transforms
        t = np.array([tr[:2, 3] for tr in starts])
    o_xy, o_z = observed[:, :2], observed[:, 2]
    for k in range(iters):
        bound = d_max * (3.0 if k < iters // 3 else 1.0)
        c, s = np.cos(yaw), np.sin(yaw)
        # world -> model frame for every hypothesis: R^T (p - t)
        dx, dy = o_xy[None, :, 0] - t[:, None, 0], o_xy[None, :, 1] - t[:, None, 1]
        local = np.stack(
            [c[:, None] * dx + s[:, None] * dy, -s[:, None] * dx + c[:, None] * dy, np.broadcast_to(o_z, (h, n))],
            axis=-1,
        )
        # Bounded query: a point farther than the bound has no weight, so its neighbour is never needed
        # (the tree stops searching there; such a point gets d = inf and index len(model), clipped).
        d, idx = tree.query(local.reshape(-1, 3), workers=1, distance_upper_bound=bound)
        d, idx = d.reshape(h, n), np.minimum(idx, len(model) - 1).reshape(h, n)
        w = (d < bound).astype(float)
        cnt = np.maximum(w.sum(axis=1), 1.0)
        m_xy = model[idx, :2]
        mc = np.einsum("hn,hnk->hk", w, m_xy) / cnt[:, None]
        oc = (w @ o_xy) / cnt[:, None]
        a_ = m_xy - mc[:, None]
        b_ = o_xy[None] - oc[:, None]
        num = np.sum(w * (a_[..., 0] * b_[..., 1] - a_[..., 1] * b_[..., 0]), axis=1)
        den = np.sum(w * (a_[..., 0] * b_[..., 0] + a_[..., 1] * b_[..., 1]), axis=1)
        new_yaw = np.arctan2(num, den)
        c, s = np.cos(new_yaw), np.sin(new_yaw)
        new_t = oc - np.stack([c * mc[:, 0] - s * mc[:, 1], s * mc[:, 0] + c * mc[:, 1]], axis=1)
        keep = w.sum(axis=1) >= 10
        moved = np.max(np.abs(np.where(keep, new_yaw - yaw, 0.0)))
        yaw, t = np.where(keep, new_yaw, yaw), np.where(keep[:, None], new_t, t)
        if k > iters // 3 and moved < 1e-5:
            break
    return [_yaw_matrix(float(y), np.array([tt[0], tt[1], 0.0])) for y, tt in zip(yaw, t, strict=True)]


class Prepared(NamedTuple):
    """A down-sampled cloud: points, KD-tree and, in 6-DOF mode only, open3d's cloud with normals and
    its FPFH features (both None in upright mode, which needs no open3d)."""

    pcd: object | None
    feature: object | None
    points: np.ndarray
    tree: cKDTree


def prepare(points: np.ndarray, voxel: float, params: RegistrationParams, source: str = "cloud") -> Prepared:
    """Validate, down-sample at ``voxel`` [m], estimate normals and (unless upright) FPFH features."""
    points = validate_cloud(points, source)
    pts = voxel_down_sample(points, voxel)
    if len(pts) < 10:
        raise CatgraspInputError(f"{source}: {len(pts)} points left after {voxel:.4f} m down-sampling")
    pcd = feat = None
    if not params.upright:
        o3d = _o3d()
        pcd = _pcd(pts)
        pcd.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=params.normal_factor * voxel, max_nn=30))
        feat = o3d.pipelines.registration.compute_fpfh_feature(
            pcd, o3d.geometry.KDTreeSearchParamHybrid(radius=params.feature_factor * voxel, max_nn=100)
        )
    return Prepared(pcd, feat, pts, cKDTree(pts))


#: Prepared model clouds kept by ``prepare_model`` (a category's few models, every scene).
_MODEL_CACHE: dict[tuple, Prepared] = {}
_MODEL_CACHE_SIZE = 64


def prepare_model(points: np.ndarray, voxel: float, params: RegistrationParams, source: str) -> Prepared:
    """``prepare`` of a model cloud, kept for the next scene (``register_all``, and the device path's
    ``registration_jax.prepare_batch``; upright mode; the 6-DOF mode's open3d
    features are made anew): keyed by the points' bytes and the voxel, so a changed cloud is prepared
    again. Its points are read-only."""
    if not params.upright:
        return prepare(points, voxel, params, source)
    arr = np.ascontiguousarray(points)
    key = (hashlib.blake2b(arr.tobytes(), digest_size=16).hexdigest(), arr.dtype.str, arr.shape, float(voxel))
    hit = _MODEL_CACHE.get(key)
    if hit is None:
        hit = prepare(points, voxel, params, source)
        hit.points.setflags(write=False)
        if len(_MODEL_CACHE) >= _MODEL_CACHE_SIZE:
            _MODEL_CACHE.pop(next(iter(_MODEL_CACHE)))
        _MODEL_CACHE[key] = hit
    return hit


def model_voxel(models: list[np.ndarray], params: RegistrationParams) -> float:
    """One voxel size [m] for a category: ``voxel_fraction`` x the median bounding-box diagonal."""
    diags = [float(np.linalg.norm(np.max(m, axis=0) - np.min(m, axis=0))) for m in models]
    return params.voxel_fraction * float(np.median(diags))


def register_prepared(
    observed: Prepared,
    model: Prepared,
    voxel: float,
    params: RegistrationParams = RegistrationParams(),
    seed: int = 0,
    viewpoint: np.ndarray | None = None,
    with_coverage: bool = True,
) -> Fit:
    """``register`` on prepared clouds (reuse them across models and scenes); ``with_coverage=False``
    leaves ``Fit.coverage`` NaN (``register_all`` computes it only where it can matter)."""
    t0 = time.perf_counter()
    d_max = params.icp_factor * voxel
    candidates = []
    if params.upright:
        # Coarse to fine: every yaw for a few iterations on a fixed subset of the observed points, then
        # the best three to convergence (all scores below use every observed point).
        rng = np.random.default_rng([13, int(seed)])
        pts = observed.points
        sub = pts[rng.choice(len(pts), size=min(len(pts), params.icp_points), replace=False)]
        yaws = 2.0 * np.pi * np.arange(params.yaw_hypotheses) / params.yaw_hypotheses
        coarse = _upright_icp(sub, model.points, model.tree, yaws, d_max, 6)
        ranked = sorted(coarse, key=lambda tr: _scores(sub, model.tree, tr, d_max)[0])[:3]
        start = np.array([np.arctan2(tr[1, 0], tr[0, 0]) for tr in ranked])
        candidates += _upright_icp(sub, model.points, model.tree, start, d_max, params.icp_iterations, ranked)
    else:
        o3d = _o3d()
        reg = o3d.pipelines.registration
        checkers = [
            reg.CorrespondenceCheckerBasedOnEdgeLength(0.9),
            reg.CorrespondenceCheckerBasedOnDistance(params.ransac_factor * voxel),
        ]
        threads = o3d.utility.get_max_threads()
        if params.deterministic:  # open3d's parallel RANSAC repeats only on one thread
            o3d.utility.set_max_threads(1)
        for h in range(params.hypotheses):
            o3d.utility.random.seed(int(seed) * 1000 + h)
            glob = reg.registration_ransac_based_on_feature_matching(
                model.pcd,
                observed.pcd,
                model.feature,
                observed.feature,
                False,
                params.ransac_factor * voxel,
                reg.TransformationEstimationPointToPoint(False),
                3,
                checkers,
                reg.RANSACConvergenceCriteria(params.ransac_iterations, 0.999),
            )
            icp = reg.registration_icp(
                model.pcd,
                observed.pcd,
                d_max,
                glob.transformation,
                reg.TransformationEstimationPointToPlane(),
                reg.ICPConvergenceCriteria(max_iteration=params.icp_iterations),
            )
            candidates.append(np.asarray(icp.transformation))
        o3d.utility.set_max_threads(threads)
    best, best_scores = None, None
    for transform in candidates:
        scores = _scores(observed.points, model.tree, transform, d_max)
        if best_scores is None or scores[0] < best_scores[0]:
            best, best_scores = transform, scores
    fit = _fit_at(best, observed, model, voxel, params, time.perf_counter() - t0)
    if with_coverage:
        fit = fit._replace(coverage=fit_coverage(fit, observed, model, voxel, params, viewpoint))
    return fit


def fit_coverage(
    fit: Fit, observed: Prepared, model: Prepared, voxel: float, params: RegistrationParams, viewpoint
) -> float:
    """``Fit.coverage`` of ``model`` registered by ``fit`` (``perception.membership.coverage``)."""
    moved = model.points @ fit.transform[:3, :3].T + fit.transform[:3, 3]
    radius = params.coverage_factor * voxel
    return coverage(observed.tree, moved, 2.0 * voxel, radius, params.coverage_floor + voxel, viewpoint)


def fit_see_through(
    fit: Fit, observed: Prepared, model: Prepared, voxel: float, params: RegistrationParams, eye
) -> float:
    """``Fit.see_through`` of ``model`` registered by ``fit``, seen from ``eye`` (3,) [m]."""
    moved = model.points @ fit.transform[:3, :3].T + fit.transform[:3, 3]
    return see_through(observed.points, moved, voxel, eye, params.coverage_factor * voxel)


def _score(fit: Fit) -> float:
    """A fit's membership score: ``min(explained, coverage, 1 - see_through)`` (a NaN see-through: 0)."""
    through = 0.0 if np.isnan(fit.see_through) else fit.see_through
    return min(fit.explained, fit.coverage, 1.0 - through)


def _fit_at(transform: np.ndarray, observed: Prepared, model: Prepared, voxel: float, params, seconds: float) -> Fit:
    """The ``Fit`` (coverage NaN) of ``model`` placed by ``transform`` against ``observed``."""
    eps, eps_mean, sigma, inliers = _scores(observed.points, model.tree, transform, params.icp_factor * voxel)
    pose = np.asarray(matrix_to_pose(transform, np), dtype=float)  # NumPy: no device dispatch per fit
    explained = _scores(observed.points, model.tree, transform, params.coverage_factor * voxel)[3]
    return Fit(transform, pose, eps, eps_mean, sigma, inliers, seconds, explained)


def second_look(fit: Fit, observed: Prepared, model: Prepared, voxel: float, params, viewpoint) -> Fit:
    """The fit again from every yaw hypothesis, chosen by the two-sided score, where its two sides
    disagree (upright mode).

    The registration ranks its hypotheses by the one-sided truncated error, which a model turned a
    quarter round can win (a mallet's head seen end-on lies on a hammer model's handle and head
    alike): every observed point is near the model, but much of the model's visible side is unseen.
    When ``fit.coverage`` is below ``fit.explained`` by more than ``SECOND_LOOK_GAP``, the
    ``yaw_hypotheses`` yaws, each from five starts along the model's long axis (a cloud seen mostly
    at one end of a long object puts its centroid far from the model's centre), go through the coarse
    ICP on every observed point; the two best by ``min(explained, coverage)`` among the poses that
    explain the cloud nearly as well as ``fit`` (``SECOND_LOOK_KEEP``: a wrong camera position makes
    a turned pose that leaves part of the cloud look better seen) are refined to convergence, and the
    best of them and ``fit`` by that score is returned (with its coverage; ``seconds`` includes the
    look).
    """
    if not params.upright or not fit.coverage < fit.explained - SECOND_LOOK_GAP:
        return fit
    t0 = time.perf_counter()
    if model.tree is None:  # the device path's coverages get the models as bare points
        model = model._replace(tree=cKDTree(model.points))
    d_max = params.icp_factor * voxel
    yaws = 2.0 * np.pi * np.arange(params.yaw_hypotheses) / params.yaw_hypotheses
    pts = observed.points

    def scored(transforms):
        out = []
        for tr in transforms:
            f = _fit_at(tr, observed, model, voxel, params, fit.seconds)
            f = f._replace(coverage=fit_coverage(f, observed, model, voxel, params, viewpoint))
            keeps = f.explained >= fit.explained - SECOND_LOOK_KEEP  # a look that loses the cloud is no fit
            out.append((min(f.explained, f.coverage) if keeps else -1.0, f))
        return sorted(out, key=lambda sf: -sf[0])

    # Starts: every yaw, the model's centre on the cloud's and moved a quarter and a half of the
    # model's length either way along its long axis (a cloud seen mostly at one end of a long object).
    centre = pts[:, :2].mean(axis=0)
    flat = model.points[:, :2] - model.points[:, :2].mean(axis=0)
    axis = np.linalg.eigh(flat.T @ flat)[1][:, -1]
    length = float(np.ptp(flat @ axis))
    starts, start_yaws = [], []
    for yaw in yaws:
        rot = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
        for shift in length * np.array([-0.5, -0.25, 0.0, 0.25, 0.5]):
            t = centre - rot @ (model.points[:, :2].mean(axis=0) + shift * axis)
            starts.append(_yaw_matrix(float(yaw), np.array([t[0], t[1], 0.0])))
            start_yaws.append(yaw)
    coarse = scored(_upright_icp(pts, model.points, model.tree, np.array(start_yaws), d_max, 6, starts))[:2]
    refine = [f.transform for _, f in coarse]
    refine_yaws = np.array([np.arctan2(tr[1, 0], tr[0, 0]) for tr in refine])
    fine = scored(_upright_icp(pts, model.points, model.tree, refine_yaws, d_max, params.icp_iterations, refine))
    score, best = fine[0]
    seconds = fit.seconds + time.perf_counter() - t0
    if score > min(fit.explained, fit.coverage):
        return best._replace(seconds=seconds)
    return fit._replace(seconds=seconds)


def add_coverages(fits, observed: Prepared, models: list[Prepared], voxel, params, viewpoint) -> list[Fit]:
    """The fits with ``coverage`` for the models that can give the cloud's membership score: in order of
    ``explained``, until the next one's ``explained`` is no more than the best min(explained, coverage)
    so far (its score could not be higher); the others keep NaN. A fit whose coverage falls well
    short of its ``explained`` gets a ``second_look``; with ``params.see_through`` and a
    ``viewpoint``, each covered fit gets its ``see_through`` share. With a ``viewpoint``, the
    best-explaining model gets its ``blind_coverage`` too."""
    out = list(fits)
    best = -1.0
    order = np.argsort([-f.explained for f in fits], kind="stable")
    for i in order:
        if fits[i].explained <= best:
            break
        covered = fits[i]._replace(coverage=fit_coverage(fits[i], observed, models[i], voxel, params, viewpoint))
        out[i] = second_look(covered, observed, models[i], voxel, params, viewpoint)
        if params.see_through and viewpoint is not None:
            out[i] = out[i]._replace(see_through=fit_see_through(out[i], observed, models[i], voxel, params, viewpoint))
        best = max(best, _score(out[i]))
    if viewpoint is not None and len(order):  # the best-explaining model seen from any side, as well
        i = order[0]  # (at the registered pose or the second look's, whichever fits better from there:
        poses = {id(f): f for f in (fits[i], out[i])}.values()  # a wrong camera misleads the look)
        blind = max(fit_coverage(f, observed, models[i], voxel, params, None) for f in poses)
        out[i] = out[i]._replace(blind_coverage=blind)
    return out


def register(
    cloud: np.ndarray,
    model: np.ndarray,
    params: RegistrationParams = RegistrationParams(),
    seed: int = 0,
    viewpoint: np.ndarray | None = None,
) -> Fit:
    """Register ``model`` (M, 3) points in its object frame [m] to the observed ``cloud`` (N, 3) [m].

    Returns the best ``Fit`` over the hypotheses (deterministic for a fixed seed: open3d's global
    seed is set before every RANSAC run, which runs on one thread unless ``deterministic=False``).
    """
    t0 = time.perf_counter()
    voxel = model_voxel([validate_cloud(model, "model cloud")], params)
    fit = register_prepared(
        prepare(cloud, voxel, params, "observed cloud"),
        prepare(model, voxel, params, "model cloud"),
        voxel,
        params,
        seed,
        viewpoint,
    )
    return fit._replace(seconds=time.perf_counter() - t0)


def register_all(
    cloud: np.ndarray,
    models: list[np.ndarray],
    params: RegistrationParams = RegistrationParams(),
    seed: int = 0,
    threads: int = 1,
    viewpoint: np.ndarray | None = None,
) -> list[Fit]:
    """Register the cloud to every model (one voxel size for the category; the cloud prepared once).

    ``threads`` > 1 registers the models on that many threads (the KD-tree queries and most NumPy
    work release the GIL; upright mode only, open3d runs its own threads); the fits do not depend on it.
    """
    voxel = model_voxel(models, params)
    observed = prepare(cloud, voxel, params, "observed cloud")

    prepared = [prepare_model(m, voxel, params, f"model cloud {i}") for i, m in enumerate(models)]

    def one(i: int) -> Fit:
        return register_prepared(observed, prepared[i], voxel, params, seed, viewpoint, with_coverage=False)

    if threads <= 1 or not params.upright or len(models) < 2:
        fits = [one(i) for i in range(len(models))]
    else:
        with ThreadPoolExecutor(min(threads, len(models))) as pool:
            fits = list(pool.map(one, range(len(models))))
    return add_coverages(fits, observed, prepared, voxel, params, viewpoint)
