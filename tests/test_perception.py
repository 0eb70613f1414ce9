"""Perception: camera, sensor model, ray-cast views, segmentation, cloud files, registration."""

import numpy as np
import pytest

from catgrasp_jax.errors import CatgraspInputError, CatgraspWarning
from catgrasp_jax.objects import default_set, make_object
from catgrasp_jax.perception import (
    RegistrationParams,
    SensorModel,
    kinect_camera,
    load_cloud,
    look_at,
    partial_view,
    register,
    register_all,
    segment_object,
    table_in_cloud,
    validate_cloud,
)
from catgrasp_jax.perception.evaluation import pose_error, random_table_view
from catgrasp_jax.perception.sensor import apply_sensor


def test_camera_defaults_and_look_at():
    cam = kinect_camera()
    assert (cam.width, cam.height) == (640, 480)
    assert 2 * np.rad2deg(np.arctan(cam.width / 2 / cam.fx)) == pytest.approx(57.0)
    r = cam.pose[:3, :3]
    np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-12)
    assert np.linalg.det(r) == pytest.approx(1.0)
    assert np.linalg.norm(cam.position - np.array([0, 0, 0.05])) == pytest.approx(0.8)
    pose = look_at(np.array([1.0, 0, 1.0]), np.zeros(3))
    np.testing.assert_allclose(pose[:3, 2], -np.array([1.0, 0, 1.0]) / np.sqrt(2))
    with pytest.raises(CatgraspInputError):
        look_at(np.zeros(3), np.zeros(3))


def test_sensor_noise_grows_with_distance_and_is_seeded():
    sensor = SensorModel()
    assert sensor.axial_sigma(1.5) > sensor.axial_sigma(1.0) > sensor.axial_sigma(0.5)
    depth = np.full((60, 80), 0.8)
    cos = np.ones_like(depth)
    a, b = apply_sensor(depth, cos, sensor, seed=3), apply_sensor(depth, cos, sensor, seed=3)
    np.testing.assert_array_equal(a, b)
    assert 0.0 < np.std(a[a > 0] - 0.8) < 0.01
    np.testing.assert_array_equal(apply_sensor(depth, cos, SensorModel.ideal()), depth)
    grazing = apply_sensor(depth, np.full_like(depth, np.cos(np.deg2rad(85.0))), sensor)
    assert np.all(grazing == 0.0)  # beyond 80 deg nothing returns


def test_noise_free_view_lies_on_the_surfaces():
    mug = make_object("mug", 0)
    pose = np.array([0.05, -0.03, 0.0, 0.0, 0.0, 0.6])
    view = partial_view(mug, pose, sensor=SensorModel.ideal())
    on = view.points[view.on_object]
    mesh = mug.mesh.copy()
    from catgrasp_jax.geometry import pose_to_matrix

    mesh.apply_transform(np.asarray(pose_to_matrix(pose), dtype=float))
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    tmesh = o3d.t.geometry.TriangleMesh()
    tmesh.vertex.positions = o3d.core.Tensor(np.asarray(mesh.vertices, dtype=np.float32))
    tmesh.triangle.indices = o3d.core.Tensor(np.asarray(mesh.faces, dtype=np.int32))
    scene.add_triangles(tmesh)
    dist = scene.compute_distance(o3d.core.Tensor(on.astype(np.float32))).numpy()
    assert np.max(dist) < 1e-3
    assert np.max(np.abs(view.points[~view.on_object][:, 2])) < 1e-4  # the rest is the table top
    assert 1000 < len(on) < len(view.points)


def test_segmentation_recovers_the_object():
    view = partial_view(make_object("mug", 1), np.zeros(6), seed=1)
    seg = segment_object(view.points, seed=1)
    truth = view.points[view.on_object]
    assert len(seg) == pytest.approx(len(truth), rel=0.1)
    assert np.min(seg[:, 2]) > 0.004 and np.max(seg[:, 2]) < 0.12


def test_segmentation_joins_a_cloud_split_by_its_own_shadow():
    """A table with two patches 3 cm apart (one object whose middle is hidden) comes back whole; with
    ``merge_gap=0`` only the larger patch; two objects 12 cm apart stay apart."""
    from catgrasp_jax.perception.segment import object_mask

    rng = np.random.default_rng(0)
    table = np.c_[rng.uniform(-0.3, 0.3, (4000, 2)), np.zeros(4000)]

    def patch(x0, x1, n):
        return np.c_[rng.uniform(x0, x1, n), rng.uniform(-0.02, 0.02, n), rng.uniform(0.02, 0.05, n)]

    head, handle, other = patch(0.0, 0.06, 1500), patch(0.09, 0.25, 700), patch(-0.24, -0.18, 600)
    points = np.vstack([table, head, handle, other])
    plane = np.array([0.0, 0.0, 1.0, 0.0])
    whole = object_mask(points, plane)
    assert whole[4000:6200].all() and not whole[6200:].any() and not whole[:4000].any()
    alone = object_mask(points, plane, merge_gap=0.0)
    assert alone[4000:5500].all() and not alone[5500:].any()
    seg = segment_object(points, seed=0)
    assert len(seg) == 2200


def test_second_look_turns_a_quarter_turned_fit_back():
    """A mallet seen mostly at its head (the handle's far end hidden): a fit turned away from the
    truth explains nearly every point but leaves much of the model's visible side unseen; the second
    look from every yaw and start returns the true pose, with a higher two-sided score, and keeps it."""
    import catgrasp_jax.perception.registration as reg
    from catgrasp_jax.geometry import pose_to_matrix
    from catgrasp_jax.objects.tools import make_mallet
    from catgrasp_jax.perception.membership import visible_mask

    mallet = make_mallet(0)
    model = mallet.sample_surface(3000, seed=0)
    params = RegistrationParams()
    voxel = reg.model_voxel([model], params)
    truth = np.array([0.05, -0.02, 0.0, 0.0, 0.0, 0.7])
    t = np.asarray(pose_to_matrix(truth), dtype=float)
    world = model @ t[:3, :3].T + t[:3, 3]
    eye = truth[:3] + 0.8 * np.array([np.cos(0.7), np.sin(0.7), 0.8])  # beyond the head, above it
    seen = world[visible_mask(world, 2 * voxel, eye=eye)]
    head = mallet.primitives[2].pos @ t[:3, :3].T + t[:3, 3]
    seen = seen[(seen[:, 2] > 0.012) & (np.linalg.norm(seen[:, :2] - head[:2], axis=1) < 0.12)]
    observed, prepared = reg.prepare(seen, voxel, params), reg.prepare(model, voxel, params)
    centre = seen[:, :2].mean(axis=0)
    for turn in (np.pi / 2, -np.pi / 2, np.pi):
        yaw = truth[5] + turn
        rot = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
        start = reg._yaw_matrix(yaw, np.r_[centre - rot @ model[:, :2].mean(axis=0), 0.0])
        wrong = reg._upright_icp(
            observed.points, prepared.points, prepared.tree, np.array([yaw]), 1.5 * voxel, 30, [start]
        )
        fit = reg._fit_at(wrong[0], observed, prepared, voxel, params, 0.0)
        fit = fit._replace(coverage=reg.fit_coverage(fit, observed, prepared, voxel, params, eye))
        assert fit.coverage < fit.explained - reg.SECOND_LOOK_GAP  # the case the look is for
        again = reg.second_look(fit, observed, prepared, voxel, params, eye)
        np.testing.assert_allclose(again.pose[:2], truth[:2], atol=0.005)
        assert abs(np.angle(np.exp(1j * (again.pose[5] - truth[5])))) < 0.03
        assert min(again.explained, again.coverage) > min(fit.explained, fit.coverage) + 0.05
    kept = reg.second_look(again, observed, prepared, voxel, params, eye)
    np.testing.assert_allclose(kept.pose, again.pose, atol=1e-3)  # nothing better than the truth


@pytest.fixture(scope="module")
def mug_models():
    return [m.sample_surface(3000, seed=0) for m in default_set("mug")]


@pytest.mark.slow
def test_self_registration_within_1cm_10deg(mug_models):
    """Each default mug registered to its own noisy partial view (20 views) lands within 1 cm and 10
    degrees in >= 90 % of the views, and its epsilon is the lowest of the category in most."""
    rng = np.random.default_rng(2024)
    mugs = default_set("mug")
    good, lowest = 0, 0
    for view_id in range(20):
        k = view_id % len(mugs)
        pose, cam = random_table_view(rng, float(mugs[k].mesh.bounds[1][2]))
        view = partial_view(mugs[k], pose, cam, seed=view_id)
        fits = register_all(segment_object(view.points, seed=view_id), mug_models, RegistrationParams(upright=True))
        dpos, ang = pose_error(fits[k].transform, pose)
        good += dpos < 0.01 and ang < np.deg2rad(10.0)
        lowest += int(np.argmin([f.epsilon for f in fits])) == k
    assert good >= 18, good
    assert lowest >= 12, lowest


def test_other_mugs_register_upright_on_the_table(mug_models):
    rng = np.random.default_rng(5)
    target = make_object("mug", 3)
    pose, cam = random_table_view(rng, float(target.mesh.bounds[1][2]))
    seg = segment_object(partial_view(target, pose, cam, seed=5).points)
    fits = register_all(seg, mug_models, RegistrationParams(upright=True))
    for fit in fits:
        np.testing.assert_allclose(fit.transform[:3, 2], [0, 0, 1], atol=1e-9)  # axis vertical
        assert abs(fit.transform[2, 3]) < 1e-9  # bottom on the table
        assert np.linalg.norm(fit.transform[:2, 3] - pose[:2]) < 0.02
        # the training mugs span espresso cups to tall mugs: the far-sized ones explain less of the cloud
        assert 0.0 < fit.epsilon_mean < fit.epsilon and fit.sigma > 0 and 0.3 < fit.inlier_fraction <= 1.0
    assert max(f.inlier_fraction for f in fits) > 0.8


def _segmented_table_views(rng_seed: int, mug_seeds: tuple[int, ...]) -> list[np.ndarray]:
    """One segmented partial view (N, 3) [m] of each generated mug, upright at a random table pose."""
    rng = np.random.default_rng(rng_seed)
    clouds = []
    for seed in mug_seeds:
        target = make_object("mug", seed)
        pose, cam = random_table_view(rng, float(target.mesh.bounds[1][2]))
        clouds.append(segment_object(partial_view(target, pose, cam, seed=seed).points))
    return clouds


def test_jax_registration_matches_the_numpy_path(mug_models):
    """``registration_jax.register_batch`` (the device program) gives the NumPy path's upright fits: the
    same hypotheses, iterations and scores, to float32 rounding (issue target: 2 mm / 2 deg)."""
    from catgrasp_jax.perception.registration_jax import register_batch

    clouds = _segmented_table_views(11, (4, 5))
    models = mug_models[:3]
    got = register_batch(clouds, models, chunk=1)  # two device calls of one program
    for cloud, row in zip(clouds, got, strict=True):
        for ref, fit in zip(register_all(cloud, models), row, strict=True):
            assert np.linalg.norm(ref.transform[:3, 3] - fit.transform[:3, 3]) < 2e-4
            np.testing.assert_allclose(fit.transform[:3, :3], ref.transform[:3, :3], atol=1e-4)
            assert fit.epsilon == pytest.approx(ref.epsilon, rel=1e-3)
            assert fit.inlier_fraction == pytest.approx(ref.inlier_fraction, abs=0.01)
            assert fit.explained == pytest.approx(ref.explained, abs=0.01)
            assert np.isnan(fit.coverage) == np.isnan(ref.coverage)  # the same models decide membership
            if not np.isnan(ref.coverage):
                assert fit.coverage == pytest.approx(ref.coverage, abs=0.01)
    with pytest.raises(ValueError, match="upright"):
        register_batch(clouds, models, RegistrationParams(upright=False))
    from catgrasp_jax.data import default_model
    from catgrasp_jax.planner import register_many

    with pytest.raises(CatgraspInputError, match="auto, jax or numpy"):
        register_many(clouds, default_model("mug"), RegistrationParams(), device="gpu")


@pytest.mark.slow
def test_jax_registration_host_work_on_the_pool_gives_the_same_fits():
    """The JAX path's host work per cloud (check, down-sampling, coverages) on a pool of two processes:
    the fits equal the serial host work's exactly; a bad cloud's error comes back through the pool
    with its index."""
    import dataclasses

    from catgrasp_jax.data import default_model
    from catgrasp_jax.perception import fanout

    model = default_model("mug")
    model = dataclasses.replace(model, clouds=model.clouds[:2])  # two models: a small device program
    clouds = _segmented_table_views(3, (4, 5, 6, 7))
    params = RegistrationParams()
    serial = fanout.register_many(clouds, model, params, workers=1, device="jax")
    pooled = fanout.register_many(clouds, model, params, workers=2, device="jax")  # 4 clouds: a pool of 2
    for a, b in zip(serial, pooled, strict=True):
        for fa, fb in zip(a, b, strict=True):
            np.testing.assert_array_equal(fa.transform, fb.transform)
            assert (fa.epsilon, fa.explained) == (fb.epsilon, fb.explained)
            np.testing.assert_equal(fa.coverage, fb.coverage)
    millimetres = [c * (1000.0 if i == 2 else 1.0) for i, c in enumerate(clouds)]
    with pytest.raises(CatgraspInputError, match="cloud 2"):
        fanout.register_many(millimetres, model, params, workers=2, device="jax")


@pytest.mark.slow
def test_jax_registration_coverages_go_out_one_device_chunk_at_a_time(mug_models):
    """``register_batch`` hands each device chunk's fits to the mapper as soon as that chunk is back
    (the host's coverages beside the device's next chunk): the observe call takes every cloud, then one
    coverage call per chunk in order, the last chunk's padding dropped; the fits equal one chunk's."""
    from catgrasp_jax.perception.registration_jax import register_batch

    clouds = _segmented_table_views(8, (4, 5, 6, 7))
    models = mug_models[:2]
    calls = []

    def recording_map(fn, *iterables):
        items = list(zip(*iterables, strict=True))
        calls.append(len(items))
        return map(fn, *zip(*items, strict=True))

    whole = register_batch(clouds, models, chunk=4)
    chunked = register_batch(clouds, models, chunk=3, mapper=recording_map)  # chunks of 3 and 1 (padded to 3)
    assert calls == [4, 3, 1]
    assert [len(row) for row in chunked] == [2, 2, 2, 2]
    for a, b in zip(whole, chunked, strict=True):
        for fa, fb in zip(a, b, strict=True):
            np.testing.assert_allclose(fa.transform, fb.transform, atol=1e-6)
            assert fa.epsilon == pytest.approx(fb.epsilon, rel=1e-5)
            np.testing.assert_equal(fa.coverage, fb.coverage)


def test_full_6dof_registration_is_deterministic(mug_models):
    view = partial_view(make_object("mug", 0), np.zeros(6), seed=0)
    seg = segment_object(view.points)
    params = RegistrationParams(upright=False)
    a = register(seg, mug_models[0], params, seed=7)
    b = register(seg, mug_models[0], params, seed=7)
    np.testing.assert_allclose(a.transform, b.transform, atol=1e-9)
    assert a.epsilon == pytest.approx(b.epsilon, rel=1e-9)


def test_cloud_files_round_trip(tmp_path):
    import open3d as o3d

    pts = np.random.default_rng(0).uniform(-0.1, 0.1, size=(500, 3))
    np.save(tmp_path / "c.npy", pts)
    np.savetxt(tmp_path / "c.xyz", pts)
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    o3d.io.write_point_cloud(str(tmp_path / "c.ply"), pcd)
    o3d.io.write_point_cloud(str(tmp_path / "c.pcd"), pcd)
    for name in ("c.npy", "c.xyz", "c.ply", "c.pcd"):
        np.testing.assert_allclose(load_cloud(tmp_path / name), pts, atol=1e-6)


def test_bad_clouds_fail_clearly(tmp_path):
    with pytest.raises(CatgraspInputError, match="at least"):
        validate_cloud(np.zeros((0, 3)))
    with pytest.raises(CatgraspInputError, match="at least"):
        validate_cloud(np.random.default_rng(0).normal(size=(3, 3)))
    nan = np.random.default_rng(0).normal(scale=0.05, size=(100, 3))
    nan[:60] = np.nan
    with pytest.raises(CatgraspInputError, match="non-finite"):
        validate_cloud(nan)
    with pytest.warns(CatgraspWarning, match="dropped 40 of 80 rows"):
        assert len(validate_cloud(nan[20:], min_points=30)) == 40  # NaNs dropped, counted, the rest kept
    with pytest.raises(CatgraspInputError, match="millimetres"):
        validate_cloud(np.random.default_rng(0).uniform(0, 100, size=(200, 3)))
    with pytest.raises(CatgraspInputError, match=r"\(N, 3\)"):
        validate_cloud(np.zeros((10, 2)))
    with pytest.raises(CatgraspInputError, match="transposed"):
        validate_cloud(np.random.default_rng(0).normal(scale=0.05, size=(3, 200)))
    cm = np.random.default_rng(0).uniform(0, 9.0, size=(200, 3))  # a 9 cm object in centimetres
    with pytest.raises(CatgraspInputError, match="centimetres"):
        validate_cloud(cm, size_range=(0.03, 0.3))
    with pytest.raises(CatgraspInputError, match="not metres, or more than the object"):
        validate_cloud(cm / 10.0, size_range=(0.03, 0.3))  # 0.9 m: no unit makes it a mug
    with pytest.raises(CatgraspInputError, match="does not exist"):  # a FileNotFoundError too
        load_cloud(tmp_path / "none.ply")
    (tmp_path / "junk.npy").write_text("not numpy")
    with pytest.raises(CatgraspInputError, match="junk.npy"):
        load_cloud(tmp_path / "junk.npy")
    (tmp_path / "c.obj").write_text("v 0 0 0\n")
    with pytest.raises(CatgraspInputError, match="unknown cloud format"):
        load_cloud(tmp_path / "c.obj")


def test_empty_and_foreign_ply_files_get_one_line_and_no_parser_noise(tmp_path, capfd):
    """On 3ba32b7 an empty .ply printed open3d's parser errors (RPly, "Read PLY failed") before ours."""
    (tmp_path / "empty.ply").write_text("")
    (tmp_path / "text.ply").write_text("x y z\n0 0 0\n")
    (tmp_path / "empty.pcd").write_bytes(b"")
    for name, words in (("empty.ply", "is empty"), ("text.ply", "not a PLY file"), ("empty.pcd", "is empty")):
        with pytest.raises(CatgraspInputError, match=words):
            load_cloud(tmp_path / name)
    out, err = capfd.readouterr()
    assert "RPly" not in out + err and "Open3D" not in out + err


def test_what_the_coordinates_say_against_the_table_frame():
    """A cloud in the wrong frame gets the likely cause named (on 3ba32b7: "not a mug", or a Python
    function for a table the command line removes with --segment)."""
    from catgrasp_jax.perception.cloud_io import frame_hints
    from catgrasp_jax.perception.views import partial_view

    view = partial_view(make_object("mug", 201), np.zeros(6), seed=1)
    mug = view.points[view.on_object]
    assert frame_hints(mug) == []  # the table frame: nothing to say
    to_camera = np.linalg.inv(view.camera.pose)
    in_camera = mug @ to_camera[:3, :3].T + to_camera[:3, 3]
    assert "camera-frame" in frame_hints(in_camera)[0] and "--camera-to-base" in frame_hints(in_camera)[0]
    y_up = mug[:, [0, 2, 1]] * [1.0, 1.0, -1.0]
    assert "up axis" in frame_hints(y_up)[0]
    with pytest.raises(CatgraspInputError, match="still holds the table: remove it with `--segment`"):
        validate_cloud(view.points, size_range=(0.03, 0.4))
    everything_in_camera = view.points @ to_camera[:3, :3].T + to_camera[:3, 3]
    with pytest.raises(CatgraspInputError, match="camera-frame cloud"):
        validate_cloud(everything_in_camera, size_range=(0.03, 0.4))


def test_numpy_voxel_down_sample_matches_open3d():
    import open3d as o3d

    from catgrasp_jax.perception.registration import voxel_down_sample

    pts = make_object("mug", 0).sample_surface(4000, seed=1)
    ours = voxel_down_sample(pts, 0.005)
    ref = np.asarray(o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts)).voxel_down_sample(0.005).points)
    assert len(ours) == len(ref)
    # Same centroids (as sets): every one of ours has a reference centroid at (numerically) zero distance.
    from scipy.spatial import cKDTree

    d, _ = cKDTree(ref).query(ours)
    assert np.max(d) < 1e-9
    # One point per voxel, inside the cloud's bounds.
    assert np.all(ours >= pts.min(0) - 1e-12) and np.all(ours <= pts.max(0) + 1e-12)
    # A point kilometres away (a grid too large for one integer a cell: the rows' own sort) adds its
    # own cell, last (the order of first occurrence), and leaves every other centroid bit for bit.
    far = pts.max(axis=0) + 1e4
    np.testing.assert_array_equal(voxel_down_sample(np.vstack([pts, far]), 0.005), np.vstack([ours, far]))


def test_upright_registration_needs_no_open3d():
    import subprocess
    import sys

    code = (
        "import sys; sys.modules['open3d'] = None\n"  # any import of open3d now fails
        "import numpy as np\n"
        "from catgrasp_jax.objects import make_object\n"
        "from catgrasp_jax.perception.registration import register_all\n"
        "m = make_object('mug', 1).sample_surface(2000, seed=0)\n"
        "c = m[m[:, 0] < 0.0] + np.array([0.1, 0.05, 0.0])\n"
        "f = register_all(c, [m])[0]\n"
        "assert abs(f.pose[0] - 0.1) < 0.01 and abs(f.pose[1] - 0.05) < 0.01, f.pose\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr


def test_table_left_in_a_cloud_is_found_and_a_segmented_one_passes():
    """A raw view holds the table (most of its points on z = 0, spread far wider than the mug); the
    segmented object cloud of the same view, a side view's lower wall, and a lying knife do not."""
    view = partial_view(make_object("mug", 2), np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.3]), seed=1)
    found, share = table_in_cloud(view.points)
    assert found and share > 0.5
    assert not table_in_cloud(segment_object(view.points))[0]
    assert not table_in_cloud(view.points[view.on_object])[0]
    knife = partial_view(make_object("knife", 0), np.zeros(6), seed=2)
    assert not table_in_cloud(knife.points[knife.on_object])[0]


def test_prepared_model_clouds_are_kept_until_they_change():
    """``register_all`` prepares each model cloud once and reuses it for the next cloud (the same fits
    as preparing anew); a model cloud whose points change is prepared again."""
    from catgrasp_jax.data import default_model
    from catgrasp_jax.perception import registration

    models = [np.array(c) for c in default_model("mug").clouds[:2]]
    params = RegistrationParams(upright=True)
    cloud = models[0][::3] + np.array([0.01, -0.02, 0.0])
    registration._MODEL_CACHE.clear()
    first = register_all(cloud, models, params)
    assert len(registration._MODEL_CACHE) == 2
    kept = list(registration._MODEL_CACHE.values())
    again = register_all(cloud, models, params)
    assert [a is b for a, b in zip(kept, registration._MODEL_CACHE.values(), strict=True)] == [True, True]
    for a, b in zip(first, again, strict=True):
        np.testing.assert_array_equal(a.transform, b.transform)
        assert a.epsilon == b.epsilon
    assert not kept[0].points.flags.writeable
    models[1] = models[1] + np.array([0.001, 0.0, 0.0])  # changed points (same voxel): prepared again
    register_all(cloud, models, params)
    assert len(registration._MODEL_CACHE) == 3


def test_bounded_neighbour_queries_change_no_upright_fit(mug_models, monkeypatch):
    """The ICP and the scores query the model's KD-tree only out to the correspondence bound (a point
    beyond it has no weight): every fit equals, bit for bit, the one from unbounded queries."""
    from scipy.spatial import cKDTree

    from catgrasp_jax.perception import registration

    rng = np.random.default_rng(11)
    target = make_object("mug", 2)
    pose, cam = random_table_view(rng, float(target.mesh.bounds[1][2]))
    seg = segment_object(partial_view(target, pose, cam, seed=11).points)
    bounded = register_all(seg, mug_models, RegistrationParams(upright=True), seed=3)

    class Unbounded(cKDTree):
        def query(self, x, *args, distance_upper_bound=np.inf, **kwargs):
            return super().query(x, *args, **kwargs)

    monkeypatch.setattr(registration, "cKDTree", Unbounded)
    monkeypatch.setattr(registration, "_MODEL_CACHE", {})
    unbounded = register_all(seg, mug_models, RegistrationParams(upright=True), seed=3)
    assert isinstance(registration.prepare_model(mug_models[0], 0.005, RegistrationParams(), "m").tree, Unbounded)
    for a, b in zip(bounded, unbounded, strict=True):
        np.testing.assert_array_equal(a.transform, b.transform)
        assert (a.epsilon, a.sigma, a.inlier_fraction, a.explained) == (
            b.epsilon,
            b.sigma,
            b.inlier_fraction,
            b.explained,
        )
        assert a.coverage == b.coverage or (np.isnan(a.coverage) and np.isnan(b.coverage))


def test_auto_registration_device(monkeypatch):
    """``registration_device="auto"``: the JAX program beside an accelerator for the upright default,
    one cloud or many; NumPy on a CPU and for the 6-DOF mode (open3d); explicit choices stay."""
    from catgrasp_jax.perception import fanout

    upright, full = RegistrationParams(upright=True), RegistrationParams(upright=False)
    assert fanout.resolve_device("auto", upright) == "numpy"  # this test machine: a CPU
    monkeypatch.setattr(fanout.jax, "default_backend", lambda: "gpu")
    assert fanout.resolve_device("auto", upright) == "jax"
    assert fanout.resolve_device("auto", full) == "numpy"
    assert fanout.resolve_device("numpy", upright) == "numpy"
    assert fanout.resolve_device("jax", upright) == "jax"
