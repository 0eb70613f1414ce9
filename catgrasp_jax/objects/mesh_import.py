"""Import any OBJ / STL / PLY mesh as a graspable object: normalise, check, convex-decompose.

Steps (metres, kilograms):

1. load with trimesh (a scene is merged into one mesh); refuse empty meshes and non-finite vertices;
2. units: a mesh whose largest extent is over 2 m is refused as "plainly millimetres" unless
   ``scale`` is given (``scale=0.001`` converts millimetres); under 5 mm or over 1 m after scaling is
   refused as an absurd size for a hand-held object;
3. repair: merge duplicate vertices, drop degenerate faces, fix winding and normals, fill holes; a
   mesh that is still not watertight is replaced by its convex hull for mass properties (and the
   caller is told through ``params["hull_for_mass"] = 1``);
4. object frame (DESIGN.md): resting on z = 0 (its lowest point), origin at the centre of its
   footprint (the xy bounding-box centre of the points within 5 mm of the table), z up as given;
5. collision: approximate convex decomposition with CoACD (``coacd``, maintained; MJX collides meshes
   as their convex hulls, so a mug needs pieces to keep its cavity and handle hole), each piece capped
   at ``max_vertices`` hull vertices (MJX's guidance: keep convex meshes to ~64-200 vertices);
6. mass from ``density`` (default 700 kg/m^3) and the watertight mesh (or its hull).

Imported objects have their own topology (a list of convex mesh pieces): MJX batches them over
poses, not together with the procedural categories.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

from catgrasp_jax.errors import CatgraspInputError
from catgrasp_jax.objects.base import GraspObject, Part, Primitive, build_object

__all__ = ["decompose", "import_mesh", "load_mesh", "normalise_mesh"]

MAX_EXTENT_M = 2.0
MIN_SIZE_M = 0.005
MAX_SIZE_M = 1.0


def load_mesh(path: str | Path) -> trimesh.Trimesh:
    """Read a triangle mesh (OBJ/STL/PLY/... as trimesh reads) with clear errors."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"mesh file {path} does not exist")
    try:
        loaded = trimesh.load(path, force="mesh", process=False)
    except Exception as exc:  # trimesh raises many types for unreadable files
        raise CatgraspInputError(f"{path}: not a readable mesh ({type(exc).__name__}: {exc})") from exc
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0 or len(loaded.vertices) < 4:
        raise CatgraspInputError(f"{path}: the file holds no triangles (an empty mesh or a point cloud)")
    return loaded


def normalise_mesh(mesh: trimesh.Trimesh, scale: float | None = None, source: str = "mesh") -> trimesh.Trimesh:
    """Check, repair, scale and move ``mesh`` into the object frame (see the module docstring)."""
    mesh = mesh.copy()
    if len(mesh.faces) == 0:
        raise CatgraspInputError(f"{source}: empty mesh")
    if not np.all(np.isfinite(mesh.vertices)):
        raise CatgraspInputError(f"{source}: vertices contain NaN or inf")
    extent = float(np.max(mesh.extents))
    if scale is None:
        if extent > MAX_EXTENT_M:
            raise CatgraspInputError(
                f"{source}: largest extent {extent:g} is over {MAX_EXTENT_M} m; it looks like millimetres. "
                "Pass scale=0.001 (metres are the unit everywhere here)"
            )
        scale = 1.0
    if not (np.isfinite(scale) and scale > 0):
        raise CatgraspInputError(f"{source}: scale must be a positive number, got {scale}")
    mesh.apply_scale(scale)
    extent = float(np.max(mesh.extents))
    if not (MIN_SIZE_M <= extent <= MAX_SIZE_M):
        raise CatgraspInputError(
            f"{source}: size {extent:g} m after scaling is not a hand-held object's "
            f"({MIN_SIZE_M}-{MAX_SIZE_M} m); check the units or the scale"
        )
    mesh.merge_vertices()
    mesh.update_faces(mesh.nondegenerate_faces())
    mesh.remove_unreferenced_vertices()
    trimesh.repair.fix_winding(mesh)
    trimesh.repair.fix_normals(mesh)
    trimesh.repair.fill_holes(mesh)
    v = mesh.vertices
    z0 = float(v[:, 2].min())
    foot = v[v[:, 2] < z0 + 0.005]
    centre = 0.5 * (foot[:, :2].min(axis=0) + foot[:, :2].max(axis=0))
    mesh.apply_translation([-centre[0], -centre[1], -z0])
    return mesh


def decompose(
    mesh: trimesh.Trimesh,
    threshold: float = 0.08,
    max_pieces: int = 16,
    max_vertices: int = 64,
    seed: int = 0,
    fast: bool = False,
) -> list[np.ndarray]:
    """Convex pieces (list of (V, 3) hull vertices, V <= ``max_vertices``) of ``mesh`` via CoACD.

    ``fast`` trades accuracy for time (coarser voxels and a shallower tree search: seconds, not a
    minute, for a mug).
    """
    import coacd
    import open3d  # noqa: F401  (open3d must load before coacd: the other order breaks open3d's import)

    coacd.set_log_level("error")
    parts = coacd.run_coacd(
        coacd.Mesh(np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces, dtype=np.int64)),
        threshold=threshold,
        max_convex_hull=max_pieces,
        max_ch_vertex=max_vertices,
        decimate=True,
        seed=seed,
        **(dict(preprocess_resolution=30, resolution=500, mcts_nodes=10, mcts_iterations=30) if fast else {}),
    )
    pieces = []
    for verts, _faces in parts:
        hull = trimesh.Trimesh(verts, _faces).convex_hull
        v = np.asarray(hull.vertices)
        if len(v) > max_vertices:  # CoACD's cap is approximate: keep the farthest-spread vertices
            keep = [int(np.argmax(np.linalg.norm(v - v.mean(0), axis=1)))]
            d = np.linalg.norm(v - v[keep[0]], axis=1)
            while len(keep) < max_vertices:
                keep.append(int(np.argmax(d)))
                d = np.minimum(d, np.linalg.norm(v - v[keep[-1]], axis=1))
            v = v[keep]
        if len(v) >= 4 and trimesh.Trimesh(v).convex_hull.volume > 1e-12:
            pieces.append(v)
    if not pieces:
        raise CatgraspInputError("convex decomposition produced no usable piece")
    return pieces


def import_mesh(
    source: str | Path | trimesh.Trimesh,
    name: str | None = None,
    scale: float | None = None,
    density: float = 700.0,
    threshold: float = 0.08,
    max_pieces: int = 16,
    max_vertices: int = 64,
    seed: int = 0,
    fast: bool = False,
) -> GraspObject:
    """A ``GraspObject`` from a mesh file or a ``trimesh.Trimesh`` (units: metres unless ``scale``).

    Args:
      source: path to an OBJ/STL/PLY file, or a mesh.
      scale: factor to metres (0.001 for millimetres); required when the mesh is plainly in mm.
      density: kg/m^3 for the mass properties. threshold, max_pieces, max_vertices, seed, fast: CoACD's
        concavity threshold, piece and vertex caps, its seed (the result is deterministic) and the
        quick setting (``decompose``).
    """
    if isinstance(source, trimesh.Trimesh):
        mesh, label = source, name or "mesh"
    else:
        mesh, label = load_mesh(source), str(source)
    mesh = normalise_mesh(mesh, scale=scale, source=label)
    watertight = bool(mesh.is_watertight)
    mass_mesh = mesh if watertight else mesh.convex_hull
    pieces = decompose(mesh, threshold, max_pieces, max_vertices, seed, fast)
    prims = [Primitive("mesh", np.zeros(3), np.zeros(3), vertices=v) for v in pieces]
    params = {
        "scale": float(scale or 1.0),
        "density": float(density),
        "pieces": float(len(pieces)),
        "hull_for_mass": float(not watertight),
    }
    label = name or (Path(str(source)).stem if not isinstance(source, trimesh.Trimesh) else "mesh")
    return build_object(label, "imported", params, prims, [Part(mass_mesh, density)])
