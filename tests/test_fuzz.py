"""Fuzzed inputs: request bodies, cloud files, model directories, meshes and bags. Each parser either
accepts its input or raises ``CatgraspInputError`` (or ``CatgraspFileNotFoundError``) with one line;
never another exception (a traceback for the user) and never a hang."""

import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from catgrasp_jax.errors import CatgraspError, CatgraspInputError

#: Cases per parser (the issue's bar: 2 000 in CI's run); the full mesh import, which decomposes
#: what it accepts, runs fewer (its parser, ``normalise_mesh``, the 2 000).
CASES = 2000
FUZZ = settings(max_examples=CASES, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])

#: JSON values: numbers (huge, non-finite written as the strings JSON parsers also read), strings,
#: lists, objects, nested.
numbers = st.one_of(
    st.integers(min_value=-(10**30), max_value=10**30),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, -1, 1e308, -1e308, 1e-320]),
)
json_values = st.recursive(
    st.one_of(st.none(), st.booleans(), numbers, st.text(max_size=20)),
    lambda inner: st.one_of(st.lists(inner, max_size=6), st.dictionaries(st.text(max_size=10), inner, max_size=6)),
    max_leaves=40,
)
ROW4 = st.lists(numbers, min_size=4, max_size=4)
FIELDS = ["model", "task", "camera_to_base", "depth", "depth_png", "cloud", "intrinsics", "depth_scale",
          "workspace", "approach_distance", "near", "frame_id"]  # fmt: skip


def _one_line(exc: BaseException) -> None:
    assert isinstance(exc, CatgraspError), f"{type(exc).__name__}: {exc}"
    assert "\n" not in str(exc) and str(exc), repr(str(exc))


@FUZZ
@given(st.one_of(json_values, st.dictionaries(st.sampled_from(FIELDS), json_values, max_size=12)))
def test_request_bodies_are_parsed_or_refused_in_one_line(body):
    from catgrasp_jax.robot.request import parse_request

    try:
        parse_request(body)
    except Exception as exc:  # noqa: BLE001 - the assertion names what it was
        _one_line(exc)


@FUZZ
@given(
    st.fixed_dictionaries(
        {"model": st.just("mug"), "task": st.just("top")},
        optional={
            "camera_to_base": st.one_of(json_values, st.lists(ROW4, min_size=4, max_size=4)),
            "cloud": st.one_of(json_values, st.lists(st.lists(numbers, min_size=3, max_size=3), max_size=30)),
            "depth": st.one_of(
                json_values, st.lists(st.lists(st.integers(0, 70000), min_size=2, max_size=4), max_size=4)
            ),
            "intrinsics": st.one_of(
                json_values, st.dictionaries(st.sampled_from(["fx", "fy", "cx", "cy", "K"]), numbers)
            ),
            "depth_png": st.one_of(st.text(max_size=40), st.binary(max_size=40).map(lambda b: b.hex())),
        },
    )
)
def test_request_bodies_near_valid_ones_are_parsed_or_refused_in_one_line(body):
    from catgrasp_jax.robot.request import parse_request

    try:
        parse_request(json.loads(json.dumps(body, default=str)))
    except Exception as exc:  # noqa: BLE001
        _one_line(exc)


@FUZZ
@given(data=st.binary(max_size=400), suffix=st.sampled_from([".ply", ".pcd", ".npy", ".xyz", ".txt"]))
def test_cloud_files_of_random_bytes_are_refused_in_one_line(tmp_path, data, suffix):
    from catgrasp_jax.perception import load_cloud

    path = tmp_path / f"cloud{suffix}"
    path.write_bytes(data)
    try:
        load_cloud(path)
    except Exception as exc:  # noqa: BLE001
        _one_line(exc)


@pytest.mark.parametrize("suffix", [".ply", ".pcd", ".npy", ".xyz"])
def test_truncated_cloud_files_are_refused_in_one_line(tmp_path, suffix):
    import open3d as o3d

    from catgrasp_jax.perception import load_cloud

    pts = np.random.default_rng(0).uniform(-0.05, 0.05, (500, 3))
    path = tmp_path / f"full{suffix}"
    if suffix == ".npy":
        np.save(path, pts)
    elif suffix == ".xyz":
        np.savetxt(path, pts)
    else:
        pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
        o3d.io.write_point_cloud(str(path), pcd, write_ascii=False)
    raw = path.read_bytes()
    for cut in (len(raw) // 3, len(raw) // 2, len(raw) - 7):
        short = tmp_path / f"cut{cut}{suffix}"
        short.write_bytes(raw[:cut])
        try:
            load_cloud(short)
        except Exception as exc:  # noqa: BLE001
            _one_line(exc)


@pytest.fixture(scope="module")
def knife_store(tmp_path_factory):
    import shutil

    from catgrasp_jax.data import default_model_path

    path = tmp_path_factory.mktemp("store") / "knife"
    shutil.copytree(default_model_path("knife"), path)
    return path  # (not the files' bytes: hypothesis prints a failing case's arguments)


@FUZZ
@given(which=st.sampled_from(["model.json", "arrays.npz"]), cut=st.floats(0.0, 1.0), junk=st.binary(max_size=16))
def test_truncated_model_stores_are_refused_in_one_line(knife_store, which, cut, junk):
    from catgrasp_jax.data import default_model_path
    from catgrasp_jax.training.store import load_model

    path = knife_store
    whole = (default_model_path("knife") / which).read_bytes()
    try:
        (path / which).write_bytes(whole[: int(cut * (len(whole) - 1))] + junk)
        try:  # junk may close what the cut opened: then a smaller store loads, or the digest refuses it
            load_model(path)
        except Exception as exc:  # noqa: BLE001
            _one_line(exc)
    finally:
        (path / which).write_bytes(whole)


def test_damaged_model_directories_are_refused_in_one_line(tmp_path):
    import shutil

    from catgrasp_jax.data import default_model_path
    from catgrasp_jax.training.store import load_model

    source = default_model_path("knife")
    cases = {}
    for name in ("truncated_json", "truncated_npz", "version", "swapped", "no_arrays", "garbage"):
        shutil.copytree(source, tmp_path / name)
        cases[name] = tmp_path / name
    meta = (source / "model.json").read_text()
    (cases["truncated_json"] / "model.json").write_text(meta[: len(meta) // 2])
    arrays = (source / "arrays.npz").read_bytes()
    (cases["truncated_npz"] / "arrays.npz").write_bytes(arrays[: len(arrays) // 2])
    data = json.loads(meta)
    data["schema_version"] = 99
    (cases["version"] / "model.json").write_text(json.dumps(data))
    other = default_model_path("hammer")
    shutil.copy(other / "arrays.npz", cases["swapped"] / "arrays.npz")  # another model's arrays
    (cases["no_arrays"] / "arrays.npz").unlink()
    (cases["garbage"] / "model.json").write_bytes(bytes(range(256)))
    for name, path in cases.items():
        with pytest.raises(CatgraspError) as info:
            load_model(path)
        _one_line(info.value)
        assert name and str(path) in str(info.value) or "model" in str(info.value)


MESHES = st.tuples(
    st.lists(st.tuples(numbers, numbers, numbers), min_size=0, max_size=12),
    st.lists(st.tuples(st.integers(-2, 14), st.integers(-2, 14), st.integers(-2, 14)), max_size=12),
)


def _mesh(vertices, faces):
    import trimesh

    v = np.array(vertices, dtype=float).reshape(-1, 3)
    f = np.array(faces, dtype=np.int64).reshape(-1, 3)
    try:
        return trimesh.Trimesh(v, f, process=False, validate=False)
    except Exception:  # noqa: BLE001 - trimesh itself refuses to build it: nothing of ours to test
        return None


@FUZZ
@given(MESHES, st.sampled_from(["z", "y", "-x", "w"]), st.sampled_from([None, 0.001, 1.0, -1.0, float("nan")]))
def test_degenerate_and_non_finite_meshes_are_checked_or_refused_in_one_line(mesh, up, scale):
    from catgrasp_jax.objects.mesh_import import normalise_mesh

    mesh = _mesh(*mesh)
    if mesh is None:
        return
    try:
        normalise_mesh(mesh, scale=scale, up=up)
    except Exception as exc:  # noqa: BLE001
        _one_line(exc)


@settings(FUZZ, max_examples=100)
@given(MESHES)
def test_degenerate_and_non_finite_meshes_import_or_are_refused_in_one_line(mesh):
    from catgrasp_jax.objects import import_mesh

    mesh = _mesh(*mesh)
    if mesh is None:
        return
    try:
        import_mesh(mesh, name="fuzz", fast=True)
    except Exception as exc:  # noqa: BLE001
        _one_line(exc)


def test_a_huge_mesh_is_refused_or_imported_not_hung():
    import trimesh

    from catgrasp_jax.objects import import_mesh

    huge = trimesh.creation.box((1e6, 1e6, 1e6))  # a box a thousand kilometres wide
    with pytest.raises(CatgraspInputError) as info:
        import_mesh(huge, name="huge", fast=True)
    _one_line(info.value)
    assert not math.isnan(float(np.sum(huge.vertices)))


@FUZZ
@given(data=st.binary(max_size=600), ros1=st.booleans())
def test_bags_of_random_bytes_are_refused_in_one_line(tmp_path, data, ros1):
    pytest.importorskip("rosbags")
    from catgrasp_jax.robot.bags import from_bag

    path = tmp_path / ("fuzz.bag" if ros1 else "fuzz_ros2")
    if ros1:
        path.write_bytes(b"#ROSBAG V2.0\n" + data if data[:1] == b"\0" else data)
    else:
        path.mkdir(exist_ok=True)
        (path / "metadata.yaml").write_bytes(data)
    try:
        from_bag(path, cloud_topic="/points")
    except Exception as exc:  # noqa: BLE001
        _one_line(exc)
