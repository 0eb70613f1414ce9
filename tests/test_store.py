"""Category model files: exact round trips, atomic replacement, clear errors on bad stores."""

import dataclasses
import json
import zipfile

import numpy as np
import pytest

from catgrasp_jax.errors import CatgraspInputError
from catgrasp_jax.objects import make_object
from catgrasp_jax.objects.mesh_import import import_mesh
from catgrasp_jax.physics import PhysicsConfig, describe_physics
from catgrasp_jax.training import SCHEMA_VERSION, CategoryModel, Demonstration, load_model, save_model


def _model(objects=None):
    objects = objects or [make_object("mug", 0), make_object("mug", 1, handle=False)]
    last = len(objects) - 1
    demos = [
        Demonstration(
            0,
            "side",
            np.array([-0.06, 0.0, 0.05, 0.0, np.pi / 2, 0.0]),
            0.0,
            0.12,
            0,
            np.array([0.01, 0.012, 0.008, 0.1, 0.12, 0.2]),
            np.full(6, 0.001),
        ),
        Demonstration(last, "top", np.array([0.0, 0.0, 0.12, np.pi, 0.0, 0.3]), 0.5, 0.08, 0),
    ]
    clouds = tuple(o.sample_surface(500, seed=1) for o in objects)
    return CategoryModel(
        "mug",
        tuple(objects),
        clouds,
        tuple(demos),
        {"lambda_psi": 20.0, "fit_weight": "eps_sigma"},
        tasks=("top", "side"),
        info={"command": "test"},
    )


def _assert_same(a: CategoryModel, b: CategoryModel):
    assert (a.category, a.hand, a.tasks, a.objective, a.info) == (b.category, b.hand, b.tasks, b.objective, b.info)
    assert a.physics == b.physics
    for oa, ob in zip(a.objects, b.objects, strict=True):
        assert (oa.name, oa.category, oa.params, oa.mass, oa.topology) == (
            ob.name,
            ob.category,
            ob.params,
            ob.mass,
            ob.topology,
        )
        np.testing.assert_array_equal(oa.com, ob.com)
        np.testing.assert_array_equal(oa.inertia, ob.inertia)
        for pa, pb in zip(oa.primitives, ob.primitives, strict=True):
            np.testing.assert_array_equal(pa.size, pb.size)
            np.testing.assert_array_equal(pa.pos, pb.pos)
            np.testing.assert_array_equal(pa.quat, pb.quat)
            if pa.vertices is not None:
                np.testing.assert_array_equal(pa.vertices, pb.vertices)
        np.testing.assert_array_equal(oa.mesh.vertices, ob.mesh.vertices)
        np.testing.assert_array_equal(oa.mesh.faces, ob.mesh.faces)
    for ca, cb in zip(a.clouds, b.clouds, strict=True):
        np.testing.assert_array_equal(ca, cb)
    for da, db in zip(a.demonstrations, b.demonstrations, strict=True):
        assert (da.object_index, da.task, da.spread, da.quality, da.outcome, da.source) == (
            db.object_index,
            db.task,
            db.spread,
            db.quality,
            db.outcome,
            db.source,
        )
        for field in ("theta", "sigma", "resolution"):
            np.testing.assert_array_equal(getattr(da, field), getattr(db, field))  # NaN == NaN here


def test_round_trip_is_exact_and_replaces_atomically(tmp_path):
    model = _model()
    path = save_model(model, tmp_path / "mug_model")
    _assert_same(model, load_model(path))
    assert load_model(path).demos_for("top")[0].object_index == 1
    with pytest.raises(CatgraspInputError, match="refers to object"):
        bad = CategoryModel("mug", model.objects[:1], model.clouds[:1], model.demonstrations, model.objective)
        load_model(save_model(bad, tmp_path / "bad"))
    smaller = CategoryModel("mug", model.objects[:1], model.clouds[:1], model.demonstrations[:1], model.objective)
    save_model(smaller, path)  # overwrite in place
    assert len(load_model(path).objects) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad", "mug_model"]  # no temporary left behind


def test_never_replaces_what_is_not_a_store(tmp_path):
    """``catgrasp train --category knife --out models`` once replaced a whole folder of models."""
    model = _model()
    folder = tmp_path / "models"
    save_model(model, folder / "mug")
    with pytest.raises(CatgraspInputError, match="not a model store.*refusing"):
        save_model(model, folder)  # holds another store: left as it is
    assert load_model(folder / "mug").category == "mug"
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(CatgraspInputError, match="is a file"):
        save_model(model, tmp_path / "notes.txt")
    (tmp_path / "empty").mkdir()
    assert load_model(save_model(model, tmp_path / "empty")).category == "mug"  # an empty folder is fine


def test_train_refuses_a_wrong_out_before_it_trains(tmp_path, monkeypatch, capsys):
    """``catgrasp train --category bottle --out models`` once trained for five minutes, then refused to
    replace the folder of models; it refuses before the training now."""
    import catgrasp_jax.training.train as train
    from catgrasp_jax.cli import main

    save_model(_model(), tmp_path / "models" / "mug")
    trained = []
    monkeypatch.setattr(train, "train_category", lambda *a, **k: trained.append(a))
    assert main(["train", "--category", "knife", "--out", str(tmp_path / "models"), "--no-progress"]) == 2
    assert "not a model store" in capsys.readouterr().err and trained == []


@pytest.mark.slow
def test_round_trip_of_an_imported_mesh_object(tmp_path):
    mesh = make_object("mug", 2).mesh
    obj = import_mesh(mesh, name="scan", fast=True)
    model = _model([obj])
    _assert_same(model, load_model(save_model(model, tmp_path / "m")))


def test_an_open_surface_survives_the_store(tmp_path):
    """An imported open mesh keeps its own visual surface (no parts) through save and load."""
    import dataclasses

    import trimesh

    box = trimesh.creation.box(extents=[0.05, 0.05, 0.05])
    box.apply_translation([0.0, 0.0, 0.025])
    opened = trimesh.Trimesh(box.vertices, box.faces[2:], process=False)
    obj = dataclasses.replace(make_object("mug", 0), parts=(), surface=opened)
    back = load_model(save_model(_model([obj]), tmp_path / "m")).objects[0]
    assert back.parts == () and not back.surface.is_watertight
    np.testing.assert_array_equal(back.mesh.vertices, opened.vertices)
    np.testing.assert_array_equal(back.mesh.faces, opened.faces)


def test_bad_stores_fail_clearly(tmp_path):
    from catgrasp_jax.errors import CatgraspFileNotFoundError

    with pytest.raises(CatgraspFileNotFoundError, match="catgrasp train"):  # a FileNotFoundError too
        load_model(tmp_path / "nothing")
    # A folder that is no model at all is named so (on 3ba32b7: "model.json is missing; the store is incomplete").
    (tmp_path / "scans").mkdir()
    with pytest.raises(CatgraspInputError, match="is not a category model directory") as info:
        load_model(tmp_path / "scans")
    assert "incomplete" not in str(info.value) and "catgrasp train" in str(info.value)
    path = save_model(_model(), tmp_path / "m")
    meta = json.loads((path / "model.json").read_text())

    meta["schema_version"] = SCHEMA_VERSION + 1
    (path / "model.json").write_text(json.dumps(meta))
    with pytest.raises(CatgraspInputError, match="newer"):
        load_model(path)

    (path / "model.json").write_text(json.dumps(meta)[:200])
    with pytest.raises(CatgraspInputError, match="not valid JSON"):
        load_model(path)

    meta["schema_version"] = SCHEMA_VERSION
    del meta["demonstrations"]
    (path / "model.json").write_text(json.dumps(meta))
    with pytest.raises(CatgraspInputError, match="demonstrations"):
        load_model(path)

    path = save_model(_model(), tmp_path / "m2")
    data = (path / "arrays.npz").read_bytes()
    (path / "arrays.npz").write_bytes(data[: len(data) // 2])
    with pytest.raises(CatgraspInputError, match="arrays.npz"):
        load_model(path)

    path = save_model(_model(), tmp_path / "m3")
    with zipfile.ZipFile(path / "arrays.npz") as z:
        keep = {n: z.read(n) for n in z.namelist() if not n.startswith("cloud1")}
    with zipfile.ZipFile(path / "arrays.npz", "w") as z:
        for n, b in keep.items():
            z.writestr(n, b)
    with pytest.raises(CatgraspInputError, match="does not belong to"):  # the digest tells first
        load_model(path)
    meta = json.loads((path / "model.json").read_text())
    del meta["arrays_sha256"]  # a store written before the digest: the missing array is named
    (path / "model.json").write_text(json.dumps(meta))
    with pytest.raises(CatgraspInputError, match="cloud1"):
        load_model(path)

    path = save_model(_model(), tmp_path / "m4")
    (path / "arrays.npz").unlink()
    with pytest.raises(CatgraspInputError, match="incomplete"):
        load_model(path)


def test_the_store_names_the_hands_preshape_and_version_one_stores_still_load(tmp_path):
    """Schema 2 writes each demonstration's pre-shape under the hand's DOF names (the Barrett's
    ``spread``; nothing for a gripper); a version-1 store (``"spread"``) loads to the same model, and a
    store whose names are not its hand's is refused."""
    model = _model()
    path = save_model(model, tmp_path / "v2")
    meta = json.loads((path / "model.json").read_text())
    assert meta["schema_version"] == SCHEMA_VERSION == 2 and meta["preshape"] == ["spread"]
    assert [d["preshape"] for d in meta["demonstrations"]] == [{"spread": 0.0}, {"spread": 0.5}]
    # the same store as version 1 wrote it
    old = dict(meta, schema_version=1)
    del old["preshape"], old["physics"]
    old["demonstrations"] = [
        {**{k: v for k, v in d.items() if k != "preshape"}, "spread": d["preshape"]["spread"]}
        for d in meta["demonstrations"]
    ]
    (path / "model.json").write_text(json.dumps(old))
    _assert_same(model, load_model(path))
    # a gripper's store names no pre-shape DOF, and its demonstrations' spread reads back as 0
    demos = tuple(dataclasses.replace(d, spread=0.0) for d in model.demonstrations)
    gripper = dataclasses.replace(model, hand="franka", demonstrations=demos)
    path = save_model(gripper, tmp_path / "franka")
    meta = json.loads((path / "model.json").read_text())
    assert meta["preshape"] == [] and all(d["preshape"] == {} for d in meta["demonstrations"])
    _assert_same(gripper, load_model(path))
    meta["preshape"] = ["spread"]
    (path / "model.json").write_text(json.dumps(meta))
    with pytest.raises(CatgraspInputError, match="pre-shape DOFs"):
        load_model(path)


def test_the_store_records_the_physics_and_older_stores_get_the_one_they_name(tmp_path):
    """A model's physics goes into its store and comes back equal; a store written before the physics
    was recorded gets the settings of its ``info["physics"]`` line (the defaults otherwise); an
    unknown or ill-typed setting is refused with the store's path."""
    physics = PhysicsConfig(iterations=5, ls_iterations=5, impratio=1.0, hand_friction=0.8, hand_solref=(0.01, 1.0))
    model = dataclasses.replace(_model(), physics=physics, info={"physics": describe_physics(physics)})
    path = save_model(model, tmp_path / "m")
    assert load_model(path).physics == physics
    meta = json.loads((path / "model.json").read_text())
    assert meta["physics"]["hand_solref"] == [0.01, 1.0] and meta["physics"]["table_z"] is None
    del meta["physics"]  # as an older store: only the one-line description
    (path / "model.json").write_text(json.dumps(meta))
    assert load_model(path).physics == PhysicsConfig(iterations=5, ls_iterations=5, impratio=1.0)
    del meta["info"]["physics"]
    (path / "model.json").write_text(json.dumps(meta))
    assert load_model(path).physics == PhysicsConfig()
    for bad, match in (
        ({"gravity": 3}, "unknown physics settings"),
        ({"iterations": 2.5}, "invalid value"),
        ({"iterations": True}, "invalid value"),
        ({"hand_solref": [0.01]}, "invalid value"),
        ({"timestep": None}, "invalid value"),
        ([1, 2], "an object of settings"),
    ):
        (path / "model.json").write_text(json.dumps(dict(meta, physics=bad)))
        with pytest.raises(CatgraspInputError, match=match) as err:
            load_model(path)
        assert "model.json" in str(err.value)
    (path / "model.json").write_text(json.dumps(dict(meta, info={"physics": "Newton, some"})))
    with pytest.raises(CatgraspInputError, match="unreadable physics description"):
        load_model(path)


def test_the_category_model_sits_below_sim_and_training():
    """``CategoryModel`` and ``PhysicsConfig`` are plain data: importing them loads no physics engine,
    no trial code and no training code."""
    import subprocess
    import sys

    code = (
        "import sys; import catgrasp_jax.category_model, catgrasp_jax.physics; "
        "print(sorted(m for m in ('mujoco', 'catgrasp_jax.sim', 'catgrasp_jax.training') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_a_models_scenes_are_built_in_its_physics_with_its_hand():
    """``sim.category.simulated`` builds every training object's scene with the model's hand and in
    the physics its demonstrations were found in (the store's record), not the defaults."""
    from catgrasp_jax.sim.category import simulated

    physics = PhysicsConfig(iterations=5, ls_iterations=5, hand_friction=0.6)
    scenes = simulated(dataclasses.replace(_model(), physics=physics)).setups
    assert [s.physics for s in scenes] == [physics, physics] and scenes[0].hand_friction == 0.6
    assert scenes[0].model.opt.iterations == 5 and scenes[0].hand.name == "barrett"
    gripper = simulated(dataclasses.replace(_model(), hand="franka")).setups
    assert gripper[0].hand.name == "franka" and gripper[0].physics == PhysicsConfig()
