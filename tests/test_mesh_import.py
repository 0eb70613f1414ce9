"""Mesh import: normalisation to the object frame, refusals, convex decomposition, a trial on it."""

import numpy as np
import pytest
import trimesh

from catgrasp_jax.errors import CatgraspInputError
from catgrasp_jax.objects.mesh_import import import_mesh, load_mesh, normalise_mesh
from catgrasp_jax.objects.mug import make_mug


def test_normalise_puts_the_object_on_the_table_centred():
    box = trimesh.creation.box(extents=[0.05, 0.08, 0.1])
    box.apply_translation([0.3, -0.2, 0.5])
    out = normalise_mesh(box)
    lo, hi = out.bounds
    np.testing.assert_allclose(lo, [-0.025, -0.04, 0.0], atol=1e-9)
    np.testing.assert_allclose(hi, [0.025, 0.04, 0.1], atol=1e-9)


def test_refusals_say_what_is_wrong(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        load_mesh(tmp_path / "missing.stl")
    (tmp_path / "notes.obj").write_text("this is not a mesh\n")
    with pytest.raises(CatgraspInputError, match="no triangles|not a readable mesh"):
        load_mesh(tmp_path / "notes.obj")
    big = trimesh.creation.box(extents=[50.0, 80.0, 100.0])
    with pytest.raises(CatgraspInputError, match="millimetres"):
        normalise_mesh(big)
    np.testing.assert_allclose(normalise_mesh(big, scale=0.001).extents, [0.05, 0.08, 0.1])
    with pytest.raises(CatgraspInputError, match="hand-held"):
        normalise_mesh(trimesh.creation.box(extents=[0.001] * 3))
    bad = trimesh.creation.box(extents=[0.05] * 3)
    bad.vertices[0, 0] = np.nan
    with pytest.raises(CatgraspInputError, match="NaN"):
        normalise_mesh(bad)
    with pytest.raises(CatgraspInputError, match="empty"):
        normalise_mesh(trimesh.Trimesh())


def test_imported_mug_decomposes_and_grasps(tmp_path):
    from catgrasp_jax.sim.mujoco_backend import run_trials_mujoco
    from catgrasp_jax.sim.scene import build_scene

    mug = make_mug(2)
    mesh = mug.mesh.copy()
    mesh.apply_scale(1000.0)  # a CAD export in millimetres
    path = tmp_path / "mug_mm.stl"
    mesh.export(path)
    obj = import_mesh(path, scale=0.001, density=2300.0, fast=True)
    assert obj.category == "imported" and 2 <= len(obj.primitives) <= 16
    assert all(p.type == "mesh" and 4 <= len(p.vertices) <= 64 for p in obj.primitives)
    assert obj.mass == pytest.approx(mug.mass, rel=0.25)
    np.testing.assert_allclose(obj.mesh.bounds[0][2], 0.0, atol=1e-9)
    scene = build_scene(obj)
    h, r = mug.params["height"], mug.params["radius"]
    poses = np.array([[-(r + 0.025), 0, 0.55 * h, 0, np.pi / 2, 0], [0, 0, 0.5 * h, 0, np.pi / 2, 0]])
    res = run_trials_mujoco(scene, poses, spread=0.0)
    assert res.outcome.tolist() == [0, 3]  # side grasp holds; a palm inside the mug is a collision


def test_an_open_mesh_is_repaired_and_the_public_names_import():
    """A box with one side missing (an open container, as downloaded meshes often are) is closed by
    trimesh's hole filling, which needs networkx: a pinned dependency, so this must not fail with
    ModuleNotFoundError; ``import_mesh`` is importable from ``catgrasp_jax.objects``."""
    from catgrasp_jax.objects import import_mesh as exported

    assert exported is import_mesh
    box = trimesh.creation.box(extents=[0.06, 0.06, 0.06])
    keep = np.ones(len(box.faces), dtype=bool)
    keep[:2] = False  # the two triangles of one side
    open_box = trimesh.Trimesh(box.vertices, box.faces[keep], process=False)
    assert not open_box.is_watertight
    out = normalise_mesh(open_box)
    assert out.is_watertight
    np.testing.assert_allclose(out.extents, [0.06, 0.06, 0.06], atol=1e-9)


def test_open3d_still_imports_after_a_decomposition():
    """coacd loaded before open3d breaks open3d's import (std::bad_cast); decompose guards the order."""
    import subprocess
    import sys

    code = (
        "import trimesh\n"
        "from catgrasp_jax.objects.mesh_import import decompose\n"
        "decompose(trimesh.creation.box(extents=[0.05, 0.05, 0.08]), fast=True)\n"
        "import open3d\n"
        "print('ok')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0 and out.stdout.strip().endswith("ok"), out.stderr[-500:]
