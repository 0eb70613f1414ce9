"""Category membership (the two-sided fit, its visibility model, the planner's refusal) and the
models' calibrations (membership threshold, expected success)."""

import json

import numpy as np
import pytest
from scipy.spatial import cKDTree

from catgrasp_jax.data import default_model
from catgrasp_jax.errors import CatgraspInputError
from catgrasp_jax.experiments.cases import make_case
from catgrasp_jax.objects import make_object
from catgrasp_jax.objects.distractors import make_distractor
from catgrasp_jax.perception.membership import (
    BLIND_VIEWS,
    blind_visible_masks,
    coverage,
    membership_score,
    see_through,
    side_roundness,
    visible_mask,
)
from catgrasp_jax.planner import DEFAULT_MIN_MEMBERSHIP, PlannerConfig, membership_threshold, plan, success_scale
from catgrasp_jax.planner.choice import ROUND_NOISE_FLOOR, ROUND_RATIO, round_model, shape_evidence
from catgrasp_jax.training.store import load_model, save_model, update_info


def _sphere(n: int = 4000, radius: float = 0.05) -> np.ndarray:
    rng = np.random.default_rng(0)
    v = rng.normal(size=(n, 3))
    return radius * v / np.linalg.norm(v, axis=1, keepdims=True) + np.array([0.0, 0.0, 0.2])


def test_a_sphere_shows_its_near_half_only():
    pts = _sphere()
    centre = np.array([0.0, 0.0, 0.2])
    for mask, toward in (
        (visible_mask(pts, 0.01, toward=np.array([1.0, 0.0, 0.0])), np.array([1.0, 0.0, 0.0])),
        (visible_mask(pts, 0.01, eye=centre + np.array([0.0, -0.8, 0.0])), np.array([0.0, -1.0, 0.0])),
    ):
        side = (pts - centre) @ toward
        assert np.all(side[mask] > -0.01)  # nothing from the far half (up to the tolerance at the rim)
        assert np.mean(mask[side > 0.02]) > 0.95  # the near cap is seen
        assert 0.35 < np.mean(mask) < 0.5


def test_a_point_behind_another_is_hidden():
    pts = np.array([[0.0, 0.0, 0.1], [-0.05, 0.0, 0.1], [0.0, 0.05, 0.1]])
    mask = visible_mask(pts, 0.005, toward=np.array([1.0, 0.0, 0.0]))
    assert mask.tolist() == [True, False, True]
    with pytest.raises(ValueError, match="exactly one"):
        visible_mask(pts, 0.005)


def test_the_blind_views_at_once_are_each_view_alone():
    """``blind_visible_masks`` (one product, one z-buffer for the 54 views) gives every view's
    ``visible_mask`` exactly, on a sphere and on a mug's down-sampled points, and the blind coverage
    is the best single view's share."""
    mug = np.asarray(make_object("mug", 0).mesh.sample(3000, seed=1))
    clouds = [_sphere(), _sphere(500, 0.03) + np.array([0.3, -0.1, 0.0]), mug]
    rng = np.random.default_rng(3)
    for pts in clouds:
        for cell in (0.004, 0.01):
            masks = blind_visible_masks(pts, cell)
            assert masks.shape == (len(pts), len(BLIND_VIEWS))
            for j, toward in enumerate(BLIND_VIEWS):
                np.testing.assert_array_equal(masks[:, j], visible_mask(pts, cell, toward=toward))
        seen = pts[rng.random(len(pts)) < 0.6]
        tree = cKDTree(seen)
        explained = tree.query(pts, distance_upper_bound=0.005)[0] < 0.005
        one_by_one = max(float(np.mean(explained[visible_mask(pts, 0.01, toward=t)])) for t in BLIND_VIEWS)
        assert coverage(tree, pts, 0.01, 0.005, -1.0) == one_by_one


def test_coverage_counts_the_seen_surface_the_cloud_explains():
    pts = _sphere()
    eye = np.array([0.0, -0.8, 0.2])
    seen = pts[visible_mask(pts, 0.01, eye=eye)]
    assert coverage(cKDTree(seen), pts, 0.01, 0.01, 0.0, viewpoint=eye) == pytest.approx(1.0, abs=0.01)
    half = seen[seen[:, 0] > 0]  # half of what the camera saw is missing from the cloud
    assert coverage(cKDTree(half), pts, 0.01, 0.01, 0.0, viewpoint=eye) == pytest.approx(0.5, abs=0.1)
    # blind: the most charitable direction (the cloud's own side) explains almost everything seen
    assert coverage(cKDTree(seen), pts, 0.01, 0.01, 0.0) > 0.9
    assert BLIND_VIEWS.shape == (54, 3) and np.allclose(np.linalg.norm(BLIND_VIEWS, axis=1), 1.0)
    # everything under the floor: nothing to miss
    assert coverage(cKDTree(seen), pts, 0.01, 0.01, 1.0, viewpoint=eye) == 1.0
    assert membership_score(np.array([0.9, 0.99]), np.array([0.95, 0.5])) == (pytest.approx(0.9), 0)
    assert membership_score(np.array([0.9, 0.99]), np.array([np.nan, 0.5])) == (pytest.approx(0.5), 1)
    score, best = membership_score(np.array([0.9]), np.array([np.nan]))
    assert np.isnan(score) and best == -1


def _cylinder(lid: bool, eye: np.ndarray | None = None, h: float = 0.1) -> np.ndarray:
    """Points on a cylinder 8 cm across and ``h`` tall on the table, with a lid or open at the top (a
    3 mm wall); with ``eye``, only those a camera there sees (the first hit of the ray to each)."""
    import trimesh

    profile = [[0.0, 0.0], [0.04, 0.0], [0.04, h]] + ([[0.0, h]] if lid else [[0.037, h], [0.037, 0.003], [0.0, 0.003]])
    mesh = trimesh.creation.revolve(np.array(profile), sections=48)
    pts, faces = mesh.sample(6000, return_index=True, seed=2)
    if eye is None:
        return np.asarray(pts, dtype=float)
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor(np.asarray(mesh.vertices, np.float32)), o3d.core.Tensor(np.asarray(mesh.faces, np.uint32))
    )
    rays = (pts - eye) / np.linalg.norm(pts - eye, axis=1)[:, None]
    hit = scene.cast_rays(o3d.core.Tensor(np.c_[np.repeat(eye[None], len(pts), axis=0), rays].astype(np.float32)))
    return np.asarray(pts[hit["primitive_ids"].numpy() == faces], dtype=float)


def test_a_closed_model_is_not_seen_through_but_an_open_object_is():
    """What a camera sees of a closed can lies on the can model's front (share 0); what it sees of a
    pencil cup of the same size (its inside wall through the open top) lies behind the model's lid,
    where nothing can be seen through it; the membership score takes it off. A shorter can's lid,
    seen through the taller model's top, does not count (a horizontal surface)."""
    eye = np.array([0.45, 0.1, 0.35])
    cell, radius = 0.008, 0.024
    from catgrasp_jax.perception.registration import voxel_down_sample

    model = voxel_down_sample(_cylinder(lid=True), cell)  # as the registration holds a model's points
    closed, opened = _cylinder(lid=True, eye=eye), _cylinder(lid=False, eye=eye)
    assert see_through(closed, model, cell, eye, radius) < 0.01
    inside = np.linalg.norm(opened[:, :2], axis=1) < 0.0385  # the inside wall and floor
    share = see_through(opened, model, cell, eye, radius)
    assert 0.1 < share <= np.mean(inside) + 0.01
    assert see_through(opened[~inside], model, cell, eye, radius) < 0.02  # its outside is like the can's
    shorter = _cylinder(lid=True, eye=eye, h=0.07)  # its lid 3 cm below the model's: a height, not an opening
    assert see_through(shorter, model, cell, eye, radius) < 0.02
    assert see_through(np.empty((0, 3)), model, cell, eye, radius) == 0.0
    score, best = membership_score(np.array([1.0, 0.9]), np.array([0.95, 0.9]), np.array([share, np.nan]))
    assert best == 1 and score == pytest.approx(0.9)  # a NaN see-through share (not computed) counts 0
    assert membership_score(np.array([1.0]), np.array([0.95]), np.array([share]))[0] == pytest.approx(1.0 - share)


def test_a_cloud_larger_than_every_training_object_is_refused(mug_model):
    """A mug's view twice the size (a jar, a pot) is refused as larger than every model, whatever its
    fit, with the sizes in the reason; the view at its size is planned."""
    case = make_case(make_object("mug", 900), seed=5)
    big = case.cloud * 2.0
    p = plan(big, mug_model, "top", validate=False, viewpoint=case.camera_position * 2.0)
    assert p.status == "refused" and p.reason.startswith("larger than every model: it is ")
    assert "cm wide, the training objects" in p.reason and "not a mug" in p.reason
    assert plan(case.cloud, mug_model, "top", validate=False, viewpoint=case.camera_position).status == "ok"


def test_the_planner_refuses_a_box_and_plans_a_novel_mug(mug_model):
    model = mug_model
    threshold = membership_threshold(model, PlannerConfig())
    assert threshold == model.info["min_membership"] and 0.5 <= threshold < 1.0
    mug = make_case(make_object("mug", 900), seed=5)
    box = make_case(make_distractor(4), seed=5)  # a box of household size
    p_mug = plan(mug.cloud, model, "top", backend="mujoco", viewpoint=mug.camera_position)
    p_box = plan(box.cloud, model, "top", validate=False, viewpoint=box.camera_position)
    assert p_mug.status == "ok" and p_mug.membership >= threshold
    # the calibrated chance of success: the shipped confidence model of the plan's features, or without
    # one the expected stability times the task's factor
    from catgrasp_jax.planner.confidence import model_confidence, plan_features, predict_confidence

    conf = model_confidence(model)
    if conf is not None:
        assert p_mug.expected_success == pytest.approx(predict_confidence(conf, plan_features(p_mug), "top"))
    else:
        scale = success_scale(model, "top")
        assert 0.05 <= scale <= 1.0
        assert p_mug.expected_success == pytest.approx(min(1.0, scale * p_mug.candidate.stability))
    assert 0.0 < p_mug.expected_success <= 1.0
    assert p_mug.to_json()["expected_success"] == pytest.approx(p_mug.expected_success)
    assert p_box.status == "refused" and p_box.membership < threshold
    assert np.isnan(p_box.expected_success) and p_box.to_json()["expected_success"] is None
    assert p_box.reason.startswith("no model fits") and "not a mug" in p_box.reason
    # ... naming what failed (on 3ba32b7 every refusal read the same): which share of the best model
    assert "of the cloud lies near the best-fitting model" in p_box.reason or (
        "of the surface the camera would see of the best-fitting model" in p_box.reason
    )
    data = p_box.to_json()
    assert data["membership"] == pytest.approx(p_box.membership) and data["membership_threshold"] == threshold
    # A refused plan carries no pose to execute (on 3ba32b7 its JSON had the pose at the top level):
    # "grasp" is null and what was inspected is under "inspected".
    assert data["grasp"] is None and "pose" not in data
    assert data["inspected"]["pose"] == pytest.approx(p_box.pose.tolist()) and "spread" in data["inspected"]
    ok = p_mug.to_json()
    assert ok["grasp"]["pose"] == pytest.approx(p_mug.pose.tolist()) and ok["grasp"] == ok["inspected"]
    assert all(0.0 <= f["explained"] <= 1.0 for f in data["fits"])
    # coverage only where it can decide the score: the models in order of explained until none can beat it
    covered = [f for f in data["fits"] if f["coverage"] is not None]
    assert covered and all(0.0 <= f["coverage"] <= 1.0 for f in covered)
    assert p_box.membership == pytest.approx(max(min(f["explained"], f["coverage"]) for f in covered))
    skipped = [f["explained"] for f in data["fits"] if f["coverage"] is None]
    assert all(e <= p_box.membership + 1e-12 for e in skipped)
    # the same fits, membership test off: the same pose, no refusal for membership
    off = plan(box.cloud, model, "top", validate=False, fits=p_box.fits, min_membership=0.0)
    assert not off.reason.startswith("no model fits") and np.array_equal(off.pose, p_box.pose)
    # just below the threshold, within the band: returned with a warning naming what failed, not refused
    near = dict(validate=False, fits=p_box.fits, min_membership=p_box.membership + 0.01)
    banded = plan(box.cloud, model, "top", membership_band=0.05, **near)
    assert not banded.reason.startswith("no model fits") and banded.warning.startswith("weak fit, planned anyway")
    assert "the best-fitting model" in banded.warning  # the share that failed, as in a refusal
    assert banded.to_json()["warning"] == banded.warning and off.warning == "" and p_mug.warning == ""
    strict = plan(box.cloud, model, "top", membership_band=0.0, **near)
    assert strict.status == "refused" and strict.reason.startswith("no model fits") and strict.warning == ""
    with pytest.raises(CatgraspInputError, match="membership_band"):
        PlannerConfig(membership_band=1.5)
    with pytest.raises(Exception, match="viewpoint"):
        plan(box.cloud, model, "top", validate=False, viewpoint=[0.0, 1.0])


def test_a_viewpoint_where_no_camera_could_be_is_refused_in_one_line():
    """On 3ba32b7 a viewpoint at the object's centre raised MemoryError (the coverage's z-buffer asked
    for 397 PiB) and one in millimetres was accepted silently."""
    from catgrasp_jax.perception.fanout import check_viewpoints

    case = make_case(make_object("mug", 901), seed=6)
    cloud, eye = case.cloud, np.asarray(case.camera_position, dtype=float)
    centre = 0.5 * (cloud.min(axis=0) + cloud.max(axis=0))
    np.testing.assert_array_equal(check_viewpoints([eye], [cloud])[0], eye)
    assert check_viewpoints(None, [cloud, cloud]) == [None, None]
    for where, words in (
        (centre, "inside the cloud's bounding box"),
        (eye * 1000.0, "millimetres"),
        (centre + [0.0, 0.0, 40.0], "a depth camera sees from"),
        (centre + [0.0, 0.5, -centre[2] - 0.2], "below the table plane"),
    ):
        with pytest.raises(CatgraspInputError, match=words):
            check_viewpoints([where], [cloud])
    with pytest.raises(CatgraspInputError, match="inside the cloud"):
        plan(cloud, default_model("mug"), "top", validate=False, viewpoint=centre)


def test_calibrations_are_stored_and_read(tmp_path):
    model = default_model("knife")
    path = save_model(model, tmp_path / "knife")
    update_info(path, {"min_membership": 0.42, "success_scale_use": 0.4})
    again = load_model(path)
    assert membership_threshold(again, PlannerConfig()) == 0.42
    assert success_scale(again, "use") == 0.4 and success_scale(again, "other") == 1.0
    assert membership_threshold(again, PlannerConfig(min_membership=0.7)) == 0.7
    meta = json.loads((path / "model.json").read_text())
    meta["info"].pop("min_membership")
    meta["info"].pop("success_scale_use")
    (path / "model.json").write_text(json.dumps(meta))
    assert membership_threshold(load_model(path), PlannerConfig()) == DEFAULT_MIN_MEMBERSHIP
    assert success_scale(load_model(path), "use") == 1.0  # not calibrated


def test_a_refusal_names_the_share_that_failed_and_the_size():
    from catgrasp_jax.perception.registration import Fit
    from catgrasp_jax.planner.choice import membership_evidence

    model = default_model("mug")
    fit = Fit(np.eye(4), np.zeros(6), 0.0, 0.0, 0.0, 1.0, 0.0)
    others = len(model.objects) - 1
    fits = [fit._replace(explained=0.95, coverage=0.4)] + [fit._replace(explained=0.5, coverage=0.3)] * others
    small = np.random.default_rng(0).uniform([-0.02, -0.02, 0.0], [0.02, 0.02, 0.03], (300, 3))
    said = membership_evidence(fits, small, model)
    assert "only 40% of the surface the camera would see" in said and "3 cm tall" in said
    assert model.objects[0].name in said
    large = small * [1.0, 1.0, 10.0]  # 30 cm tall
    fits = [fit._replace(explained=0.3, coverage=0.9)] * len(model.objects)
    said = membership_evidence(fits, large, model)
    assert "only 30% of the cloud lies near" in said and "29 cm tall" in said  # 1st-99th percentile
    assert membership_evidence([fit] * 7, small, model) == ""  # no two-sided scores: nothing to say


def test_a_camera_placed_on_the_far_side_is_named_as_the_likelier_cause(mug_model):
    """On 3ba32b7 a camera position on the far side refused a real mug as "not a mug, or too partial a
    view to tell"; seen from any side the cloud fits, and the refusal says so."""
    case = make_case(make_object("mug", 901), seed=0)
    eye = np.asarray(case.camera_position, dtype=float)
    centre = case.cloud.mean(axis=0)
    far = centre + (centre - eye) * [1.0, 1.0, 0.0]
    far[2] = eye[2]
    right = plan(case.cloud, mug_model, "top", validate=False, viewpoint=eye)
    wrong = plan(case.cloud, mug_model, "top", validate=False, viewpoint=far, membership_band=0.0)
    assert right.status == "ok" and wrong.status == "refused"
    assert "is the camera position right" in wrong.reason and "not a mug, or too partial" not in wrong.reason
    banded = plan(case.cloud, mug_model, "top", validate=False, viewpoint=far, fits=wrong.fits, membership_band=0.5)
    assert banded.warning and "is the camera position right" in banded.warning  # the band's warning says it too
    blind = [f["blind_coverage"] for f in wrong.to_json()["fits"] if f["blind_coverage"] is not None]
    assert len(blind) == 1 and blind[0] > wrong.membership


def _surface(mesh, n: int = 6000):
    import trimesh

    points, faces = trimesh.sample.sample_surface(mesh, n, seed=0)
    return points, mesh.face_normals[faces]


def test_side_roundness_tells_a_cylinder_from_a_box():
    """Circles fit a cylinder's horizontal slices to its facets (a 48-gon of 4 cm: 0.09 mm at most) and
    miss a box's by centimetres; turning the object about the vertical changes neither; a cloud with
    too few side points (a plate seen from above) has nothing to judge."""
    import trimesh
    from scipy.spatial.transform import Rotation

    cylinder = trimesh.creation.cylinder(radius=0.04, height=0.12, sections=48)
    box = trimesh.creation.box(extents=[0.08, 0.08, 0.13])
    for mesh, lo, hi in ((cylinder, 0.0, 1e-4), (box, 5e-3, 3e-2)):
        points, normals = _surface(mesh)
        residual, noise = side_roundness(points, normals)
        assert lo <= residual <= hi and noise == 0.0
        turn = Rotation.from_euler("z", 0.7)
        turned = side_roundness(turn.apply(points), turn.apply(normals))[0]
        assert turned == pytest.approx(residual, rel=1e-6, abs=1e-9)
    flat = np.c_[np.random.default_rng(0).uniform(-0.1, 0.1, (500, 2)), np.zeros(500)]
    assert np.isnan(side_roundness(flat)[0]) and np.isnan(side_roundness(flat[:10])[0])


def test_a_cloud_with_flat_sides_is_refused_by_a_model_of_round_objects():
    """The bottle model's objects are all round, the mug model's are not (a handle, an inner wall); a
    view of a box is refused by the bottle model as unlike every model (on 5d0837e a tea box passed
    its membership test at 0.96), a view of a cylinder and of a novel bottle are judged round."""
    bottle, mug = default_model("bottle"), default_model("mug")
    assert bottle.info["round"] is True and mug.info["round"] is False
    fresh = default_model("bottle")
    del fresh.info["round"]
    assert round_model(fresh) is True and fresh.info["round"] is True  # from the objects, then cached
    for seed, round_ in ((0, False), (2, False), (1, True), (3, True)):  # boxes even, cylinders odd
        cloud = make_case(make_distractor(seed), seed=5).cloud
        residual, noise = side_roundness(cloud)
        assert (residual > ROUND_RATIO * max(noise, ROUND_NOISE_FLOOR)) is not round_
        assert bool(shape_evidence(cloud, bottle)) is not round_ and shape_evidence(cloud, mug) == ""
    box = make_case(make_distractor(0), seed=5)
    p = plan(box.cloud, bottle, "side", validate=False, viewpoint=box.camera_position)
    assert p.status == "refused" and p.reason.startswith("unlike every model: its sides are not round")
    assert "not a bottle" in p.reason and np.isnan(p.expected_success)
    novel = make_case(make_object("bottle", 900), seed=5)
    assert shape_evidence(novel.cloud, bottle) == ""
