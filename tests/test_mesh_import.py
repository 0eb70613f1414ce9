"""Mesh import: normalisation to the object frame, refusals, convex decomposition, a trial on it."""

import warnings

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
    with pytest.raises(CatgraspInputError, match="millimetres") as info:
        normalise_mesh(big)
    assert "`--scale 0.001`" in str(info.value)  # the flag's name (on 3ba32b7: "Pass scale=0.001")
    np.testing.assert_allclose(normalise_mesh(big, scale=0.001).extents, [0.05, 0.08, 0.1])
    with pytest.raises(CatgraspInputError, match="hand-held"):
        normalise_mesh(trimesh.creation.box(extents=[0.001] * 3))
    bad = trimesh.creation.box(extents=[0.05] * 3)
    bad.vertices[0, 0] = np.nan
    with pytest.raises(CatgraspInputError, match="NaN"):
        normalise_mesh(bad)
    with pytest.raises(CatgraspInputError, match="empty"):
        normalise_mesh(trimesh.Trimesh())


@pytest.mark.slow
def test_imported_mug_decomposes_and_grasps(tmp_path):
    from catgrasp_jax.sim import run_trials
    from catgrasp_jax.sim.setup import build_setup

    mug = make_mug(2, radius=0.0423, taper=-0.0458, height=0.0821, wall=0.0041, handle_reach=0.0256)
    mesh = mug.mesh.copy()
    mesh.apply_scale(1000.0)  # a CAD export in millimetres
    path = tmp_path / "mug_mm.stl"
    mesh.export(path)
    obj = import_mesh(path, scale=0.001, density=2300.0, fast=True)
    assert obj.category == "imported" and 2 <= len(obj.primitives) <= 16
    assert all(p.type == "mesh" and 4 <= len(p.vertices) <= 64 for p in obj.primitives)
    assert obj.mass == pytest.approx(mug.mass, rel=0.25)
    np.testing.assert_allclose(obj.mesh.bounds[0][2], 0.0, atol=1e-9)
    setup = build_setup(obj)
    h, r = mug.params["height"], mug.params["radius"]
    poses = np.array([[-(r + 0.025), 0, 0.55 * h, 0, np.pi / 2, 0], [0, 0, 0.5 * h, 0, np.pi / 2, 0]])
    res = run_trials(setup, poses, spread=0.0, backend="mujoco")
    assert res.outcome.tolist() == [0, 3]  # side grasp holds; a palm inside the mug is a collision


def test_an_open_mesh_stays_open_and_takes_its_mass_from_a_closed_version():
    """A box with one side missing (an open container, as downloaded meshes often are) keeps its
    opening (no lid from hole filling); its closed version for the mass is the voxelised shell;
    ``import_mesh`` is importable from ``catgrasp_jax.objects``."""
    from catgrasp_jax.objects import import_mesh as exported

    assert exported is import_mesh
    box = trimesh.creation.box(extents=[0.06, 0.06, 0.06])
    keep = np.ones(len(box.faces), dtype=bool)
    keep[:2] = False  # the two triangles of one side
    open_box = trimesh.Trimesh(box.vertices, box.faces[keep], process=False)
    assert not open_box.is_watertight
    out = normalise_mesh(open_box)
    assert not out.is_watertight and len(out.faces) == 10
    np.testing.assert_allclose(out.extents, [0.06, 0.06, 0.06], atol=1e-9)
    # the closed version: five 6 cm walls one voxel (6 cm / 96) thick, far from the solid 0.216 kg
    from catgrasp_jax.objects.mesh_import import voxel_mass_properties

    shell, com, inertia = voxel_mass_properties(out, 1000.0)
    assert shell == pytest.approx(5 * 0.06 * 0.06 * (0.06 / 96) * 1000.0, rel=0.5) and shell < 0.05
    assert np.all(np.linalg.eigvalsh(inertia) > 0)
    # importing an open mesh (with a stated mass): the defective corpus's open cup below


def test_repairs_never_open_a_closed_mesh_and_small_holes_close_for_the_mass():
    """On 3ba32b7 two watertight boxes became open on import (their zero-area faces dropped), and a
    closed can with three open edges weighed 0.019 kg (its one-voxel shell) instead of its 0.199."""
    from catgrasp_jax.errors import CatgraspWarning
    from catgrasp_jax.objects.mesh_import import close_small_holes

    box = trimesh.creation.box(extents=[0.06, 0.08, 0.1])
    v, f = box.vertices.copy(), box.faces.copy()
    a, b, c = f[0]
    v = np.vstack([v, 0.5 * (v[a] + v[b])])  # a vertex on an edge: a T-junction ...
    m = len(v) - 1
    f = np.vstack([f[1:], [[a, m, c], [m, b, c], [b, a, m]]])  # ... closed by a zero-area face
    t_junction = trimesh.Trimesh(v, f, process=False)
    assert t_junction.is_watertight and not np.all(t_junction.nondegenerate_faces())
    out = normalise_mesh(t_junction)
    assert out.is_watertight and out.volume == pytest.approx(0.06 * 0.08 * 0.1)

    can = trimesh.creation.cylinder(radius=0.033, height=0.12, sections=48)
    holed = trimesh.Trimesh(can.vertices, can.faces[1:], process=False)  # one face missing: three open edges
    closed = close_small_holes(normalise_mesh(holed))
    assert closed.is_watertight and closed.volume == pytest.approx(can.volume, rel=1e-9)
    # a cup's open top is a large hole: no lid
    cup = trimesh.creation.cylinder(radius=0.04, height=0.09, sections=48)
    open_cup = trimesh.Trimesh(cup.vertices, cup.faces[cup.triangles_center[:, 2] < 0.044], process=False)
    assert not close_small_holes(normalise_mesh(open_cup)).is_watertight
    obj = import_mesh(holed, name="can", density=1000.0, category="can", fast=True)
    assert obj.params["open_surface"] == 0.0 and obj.mass == pytest.approx(1000.0 * can.volume, rel=1e-6)
    # an open single surface: its one-voxel shell is no mass to trust, and the import says so
    with pytest.warns(CatgraspWarning, match="inside could not be told"):
        import_mesh(open_cup, name="cup", category="cup", fast=True)


def test_a_nearly_closed_mesh_weighs_as_solid_by_ray_parity_and_an_open_cup_does_not():
    """Three missing faces of a can are not one small hole that filling closes: the ray-parity inside
    test (``inside_mass_properties``) finds the can solid all the same; a cup's open top breaks every
    vertical line through its cavity, so the cup keeps its one-voxel shell and the warning."""
    from catgrasp_jax.errors import CatgraspWarning
    from catgrasp_jax.objects.mesh_import import inside_mass_properties, parity_votes

    box = trimesh.creation.box(extents=[0.06, 0.08, 0.1])
    centres, inside, cast, broken, _ = parity_votes(box)
    assert broken == 0.0 and np.all(cast == 3) and np.all((inside == 0) | (inside == 3))
    in_box = np.all(np.abs(centres) < [0.03, 0.04, 0.05], axis=1)
    np.testing.assert_array_equal(inside == 3, in_box)  # every cell centre inside the box, none out
    mass, com, inertia = inside_mass_properties(box, 1000.0)
    assert mass == pytest.approx(1000.0 * box.volume, rel=0.03)
    np.testing.assert_allclose(com, 0.0, atol=1e-3)
    np.testing.assert_allclose(np.diag(inertia), np.diag(box.moment_inertia) * 1000.0, rtol=0.08)

    can = trimesh.creation.cylinder(radius=0.033, height=0.115, sections=48)
    can.apply_translation([0.0, 0.0, 0.0575])
    holed = can.copy()
    keep = np.ones(len(holed.faces), dtype=bool)
    keep[[5, 70, 150]] = False  # two wall slivers and a lid wedge: three holes, not one
    holed.update_faces(keep)
    holed.remove_unreferenced_vertices()
    assert not holed.is_watertight
    with warnings.catch_warnings():
        warnings.simplefilter("error", CatgraspWarning)  # no "inside could not be told", no mass range
        obj = import_mesh(holed, name="can", density=300.0, category="can", fast=True)
    assert obj.params["open_surface"] == 1.0 and obj.params["nearly_closed"] == 1.0
    assert obj.mass == pytest.approx(300.0 * can.volume, rel=0.03)

    cup = trimesh.creation.cylinder(radius=0.04, height=0.09, sections=48)
    cup.apply_translation([0.0, 0.0, 0.045])
    cup.update_faces(cup.triangles_center[:, 2] < 0.0899)  # no top
    assert inside_mass_properties(cup, 1000.0) is None and parity_votes(cup)[3] > 0.5


def test_decomposition_failures_fall_back_to_the_hull_with_a_warning(monkeypatch):
    from catgrasp_jax.errors import CatgraspWarning
    from catgrasp_jax.objects import mesh_import
    from catgrasp_jax.processes import WorkerFailed

    calls = []

    def crash(*args, **kwargs):
        calls.append(args[5] if len(args) > 5 else kwargs.get("fast"))
        raise WorkerFailed("the worker crashed (exit code -11)")

    monkeypatch.setattr(mesh_import, "decompose", crash)
    with pytest.warns(CatgraspWarning, match="convex decomposition failed.*convex hull"):
        obj = mesh_import.import_mesh(trimesh.creation.box(extents=[0.05, 0.05, 0.08]))
    assert calls == [False, True]  # full settings, then the quick ones
    assert obj.params["decomposition"] == 2.0 and len(obj.primitives) == 1


def test_an_isolated_call_survives_crashes_hangs_and_errors():
    import math
    import os
    import time

    from catgrasp_jax.processes import WorkerFailed, call_isolated

    assert call_isolated(math.hypot, 3.0, 4.0, timeout=60) == 5.0
    with pytest.raises(WorkerFailed, match="crashed"):
        call_isolated(os.abort, timeout=60)
    with pytest.raises(WorkerFailed, match="no answer within 2 s"):
        call_isolated(time.sleep, 30, timeout=2)
    with pytest.raises(WorkerFailed, match="ValueError: math domain error"):
        call_isolated(math.sqrt, -1.0, timeout=60)


def _defective_corpus() -> dict[str, trimesh.Trimesh]:
    """Meshes with the faults of downloaded ones, built here (metres unless named otherwise)."""
    body = trimesh.creation.cylinder(radius=0.035, height=0.1, sections=32)
    open_cup = body.copy()
    top = open_cup.face_normals[:, 2] > 0.9
    open_cup = trimesh.Trimesh(open_cup.vertices, open_cup.faces[~top])  # no top: a single open surface
    two = trimesh.util.concatenate(
        [trimesh.creation.box(extents=[0.04, 0.04, 0.1]), trimesh.creation.box(extents=[0.02, 0.02, 0.05])]
    )
    two.vertices[len(two.vertices) // 2 :] += [0.06, 0.0, 0.0]  # two disjoint parts
    inward = body.copy()
    inward.invert()  # every face pointing in
    soup = trimesh.Trimesh(
        body.vertices[body.faces].reshape(-1, 3), np.arange(3 * len(body.faces)).reshape(-1, 3), process=False
    )
    mm = trimesh.creation.box(extents=[60.0, 40.0, 90.0])  # (the millimetre mug: test_imported_mug_...)
    sliver = trimesh.Trimesh(
        [[0, 0, 0], [0.1, 0, 0], [0.1, 1e-9, 0], [0, 1e-9, 0]], [[0, 1, 2], [0, 2, 3]], process=False
    )
    return {
        "open_cup": open_cup,
        "multi_part": two,
        "inward_faces": inward,
        "duplicate_vertices": soup,
        "millimetres": mm,
        "sliver": sliver,
    }


@pytest.mark.slow
def test_the_defective_corpus_imports_or_is_refused_in_one_line():
    from catgrasp_jax.objects.mesh_import import normalise_mesh, voxel_mass_properties

    outcomes = {}
    options = {"millimetres": {"scale": 0.001}, "open_cup": {"mass": 0.3, "category": "mug"}}
    for name, mesh in _defective_corpus().items():
        try:
            obj = import_mesh(mesh, name=name, fast=True, **options.get(name, {}))
            outcomes[name] = "imported"
            assert obj.mass > 0 and len(obj.primitives) >= 1
            np.testing.assert_allclose(obj.mesh.bounds[0][2], 0.0, atol=1e-9)
            if name == "open_cup":  # rendered as it is; the stated mass, the density scaled to it
                assert obj.surface is not None and obj.parts == () and not obj.mesh.is_watertight
                assert obj.params["open_surface"] == 1.0 and obj.mass == pytest.approx(0.3)
                shell, com, inertia = voxel_mass_properties(normalise_mesh(mesh), 700.0)
                assert obj.params["density"] == pytest.approx(700.0 * 0.3 / shell)
                np.testing.assert_allclose(obj.com, com, atol=1e-9)
                np.testing.assert_allclose(obj.inertia, inertia * 0.3 / shell, rtol=1e-9)
        except CatgraspInputError as exc:
            outcomes[name] = "refused"
            assert "\n" not in str(exc) and name in str(exc) or "mesh" in str(exc)
    assert outcomes == {
        "open_cup": "imported",
        "multi_part": "imported",
        "inward_faces": "imported",
        "duplicate_vertices": "imported",
        "millimetres": "imported",
        "sliver": "refused",
    }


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
