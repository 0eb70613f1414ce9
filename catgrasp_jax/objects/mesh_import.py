"""Import any OBJ / STL / PLY mesh as a graspable object: normalise, check, convex-decompose.

Steps (metres, kilograms):

1. load with trimesh (a scene is merged into one mesh); refuse empty meshes and non-finite vertices;
2. units: a mesh whose largest extent is over 2 m is refused as "plainly millimetres" unless
   ``scale`` is given (``scale=0.001`` converts millimetres); under 5 mm or over 1 m after scaling is
   refused as an absurd size for a hand-held object;
3. repair: merge duplicate vertices, drop degenerate faces (unless one closes a T-junction of a
   closed mesh: dropping it would open the mesh), fix winding and normals. Small holes (whose
   closing adds at most ``SMALL_HOLE`` of the surface's area: a few missing faces) are closed
   (``close_small_holes``); large ones are not: a downloaded mug is often one open surface, and
   closing its rim would put a lid on it. A mesh that is still open is rendered, sampled and
   registered as it is (``GraspObject.surface``);
4. object frame (docs/design.md): ``up`` (the mesh's axis that points up, "z" by default; "y" for the
   many exports with y up) turned onto +z, resting on z = 0 (its lowest point), origin at the centre
   of its footprint (the xy bounding-box centre of the points within 5 mm of the table); the same
   rule for every mesh of a category, so that one task rule (``training.tasks.BoxSeed``) fits all;
5. collision: approximate convex decomposition with CoACD (``coacd``, maintained; MJX collides meshes
   as their convex hulls, so a mug needs pieces to keep its cavity and handle hole), each piece capped
   at ``max_vertices`` hull vertices (MJX's guidance: keep convex meshes to ~64-200 vertices). CoACD
   runs in a spawned process with a time limit (``processes.call_isolated``): a crash inside it (seen
   on some downloaded meshes) or a hang cannot take the caller down. On failure it is retried with
   the quick settings, then the collision shape falls back to the convex hull, with a
   ``CatgraspWarning`` saying so (``params["decomposition"]``: 0 CoACD, 1 CoACD quick, 2 hull);
6. mass: from ``density`` (default 700 kg/m^3) and the watertight mesh; for an open one that is
   nearly closed (grid lines along the three axes pass through its holes only here and there: a few
   missing faces or open edges; ``inside_mass_properties``, by ray parity), from the cells those lines
   put inside; else from its closed version (the surface voxelised at ``MASS_VOXELS`` cells across its
   largest extent and the enclosed cells filled: an open wall, a cup's single surface, counts one cell
   thick), unless ``mass`` is given (kg: the density is scaled to match). A mass outside the
   category's ``MASS_RANGES`` gives a ``CatgraspWarning``, and so does an open mesh whose shell mass is
   under ``LIGHT_SHARE`` of its hull's solid mass (its inside could not be told: give ``mass``).

Imported objects have their own topology (a list of convex mesh pieces): MJX batches each over
poses, not together with other objects; ``sim.run_trials`` runs one program per topology
(``sim.trial.split_by_topology``), so a model trained on imported meshes validates and trains on a
GPU with one compile per object.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import trimesh

from catgrasp_jax.errors import CatgraspFileNotFoundError, CatgraspInputError, CatgraspWarning
from catgrasp_jax.objects.base import GraspObject, Part, Primitive, build_object
from catgrasp_jax.processes import WorkerFailed, call_isolated
from catgrasp_jax.progress import stage

__all__ = [
    "MASS_RANGES",
    "close_small_holes",
    "decompose",
    "import_mesh",
    "load_mesh",
    "normalise_mesh",
    "voxel_mass_properties",
    "cell_mass_properties",
    "inside_mass_properties",
    "parity_votes",
]

MAX_EXTENT_M = 2.0
MIN_SIZE_M = 0.005
MAX_SIZE_M = 1.0
#: Plausible masses [kg] per category; outside them ``import_mesh`` warns (check ``mass``/``density``).
MASS_RANGES: dict[str, tuple[float, float]] = {
    "mug": (0.1, 1.0),
    "bottle": (0.05, 2.0),
    "hammer": (0.2, 2.0),
    "knife": (0.02, 0.5),
    "cup": (0.005, 0.6),  # a paper cup 5-10 g, a ceramic one 0.2-0.4 kg
    "can": (0.01, 1.0),  # an empty aluminium can 15 g, a full 0.5 l one 0.55 kg
    "thermos": (0.15, 1.5),
    "imported": (0.005, 10.0),
}
#: Holes whose closing faces add at most this share of the surface's area are closed (a few missing
#: faces of a can or a box); larger ones (a cup's open top: about a fifth of its area) stay open.
SMALL_HOLE = 0.02
#: An open mesh whose shell mass is under this share of its hull's solid mass gets a warning.
LIGHT_SHARE = 0.1
#: Voxel cells across the largest extent for an open mesh's closed version (``voxel_mass_properties``).
MASS_VOXELS = 96
#: Grid cells across the largest extent for the ray-parity inside test (``inside_mass_properties``).
INSIDE_CELLS = 64
#: An open mesh counts as nearly closed (``inside_mass_properties``) when on every axis at most this
#: share of the grid lines that meet it pass through a hole: a few missing faces break a few lines (a
#: can missing three of its 192 faces: 7 % of one axis's), a cup's open top every vertical line
#: through its cavity (over half of them); a bottle's open mouth breaks a few per cent and counts
#: as closed (solid at ``density``: give ``mass`` for an empty one).
AMBIGUOUS_SHARE = 0.25
#: Seconds one CoACD run may take before it is stopped.
DECOMPOSE_TIMEOUT_S = 300.0


def load_mesh(path: str | Path) -> trimesh.Trimesh:
    """Read a triangle mesh (OBJ/STL/PLY/... as trimesh reads) with clear errors."""
    path = Path(path)
    if not path.exists():
        raise CatgraspFileNotFoundError(f"mesh file {path} does not exist")
    try:
        loaded = trimesh.load(path, force="mesh", process=False)
    except Exception as exc:  # trimesh raises many types for unreadable files
        raise CatgraspInputError(f"{path}: not a readable mesh ({type(exc).__name__}: {exc})") from exc
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0 or len(loaded.vertices) < 4:
        raise CatgraspInputError(f"{path}: the file holds no triangles (an empty mesh or a point cloud)")
    return loaded


#: ``up`` axis names -> the rotation turning that axis onto +z (right-handed, a quarter or half turn).
UP_AXES: dict[str, np.ndarray] = {
    "z": np.eye(3),
    "-z": np.diag([1.0, -1.0, -1.0]),
    "y": np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]),
    "-y": np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]]),
    "x": np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]]),
    "-x": np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]),
}


def normalise_mesh(
    mesh: trimesh.Trimesh, scale: float | None = None, source: str = "mesh", up: str = "z"
) -> trimesh.Trimesh:
    """Check, repair, scale and move ``mesh`` into the object frame (see the module docstring); an open
    mesh stays open."""
    faces, count = np.asarray(mesh.faces), len(mesh.vertices)
    if len(faces) == 0:
        raise CatgraspInputError(f"{source}: empty mesh")
    if faces.min() < 0 or faces.max() >= count:
        raise CatgraspInputError(
            f"{source}: faces refer to vertex {int(faces.max()) if faces.max() >= count else int(faces.min())}, "
            f"and the mesh has vertices 0-{count - 1} (a truncated or damaged file)"
        )
    if up not in UP_AXES:
        raise CatgraspInputError(f"{source}: up must be one of {sorted(UP_AXES)}, got {up!r}")
    if not np.all(np.isfinite(mesh.vertices)):
        raise CatgraspInputError(f"{source}: vertices contain NaN or inf")
    mesh = mesh.copy()
    extent = float(np.max(mesh.extents))
    if scale is None:
        if extent > MAX_EXTENT_M:
            raise CatgraspInputError(
                f"{source}: largest extent {extent:g} is over {MAX_EXTENT_M} m; it looks like millimetres: give "
                "`--scale 0.001` (Python: scale=0.001); metres are the unit everywhere here"
            )
        scale = 1.0
    if not (np.isfinite(scale) and scale > 0):
        raise CatgraspInputError(f"{source}: scale must be a positive number, got {scale}")
    mesh.apply_scale(scale)
    turn = np.eye(4)
    turn[:3, :3] = UP_AXES[up]
    mesh.apply_transform(turn)
    extent = float(np.max(mesh.extents))
    if not (MIN_SIZE_M <= extent <= MAX_SIZE_M):
        raise CatgraspInputError(
            f"{source}: size {extent:g} m after scaling is not a hand-held object's "
            f"({MIN_SIZE_M}-{MAX_SIZE_M} m); check the units or the scale"
        )
    mesh.merge_vertices()
    keep = mesh.nondegenerate_faces()
    if not np.any(keep):
        raise CatgraspInputError(f"{source}: every face is degenerate (zero area)")
    closed = bool(mesh.is_watertight)
    trimmed = mesh.copy()
    trimmed.update_faces(keep)
    if not closed or trimmed.is_watertight:
        mesh = trimmed  # a zero-area face that closes a T-junction stays: dropping it would open the mesh
    mesh.remove_unreferenced_vertices()
    trimesh.repair.fix_winding(mesh)
    trimesh.repair.fix_normals(mesh)
    v = mesh.vertices
    z0 = float(v[:, 2].min())
    foot = v[v[:, 2] < z0 + 0.005]
    centre = 0.5 * (foot[:, :2].min(axis=0) + foot[:, :2].max(axis=0))
    mesh.apply_translation([-centre[0], -centre[1], -z0])
    return mesh


def _coacd_parts(vertices: np.ndarray, faces: np.ndarray, options: dict) -> list[tuple[np.ndarray, np.ndarray]]:
    """CoACD's convex parts (vertices, faces) of a mesh: the part of ``decompose`` that may crash."""
    import coacd
    import open3d  # noqa: F401  (open3d must load before coacd: the other order breaks open3d's import)

    coacd.set_log_level("error")
    parts = coacd.run_coacd(coacd.Mesh(vertices, faces), **options)
    return [(np.asarray(v, dtype=np.float64), np.asarray(f, dtype=np.int64)) for v, f in parts]


def _cap_vertices(v: np.ndarray, max_vertices: int) -> np.ndarray:
    """At most ``max_vertices`` of a hull's vertices ``v`` (V, 3): the farthest-spread ones."""
    if len(v) <= max_vertices:
        return v
    keep = [int(np.argmax(np.linalg.norm(v - v.mean(0), axis=1)))]
    d = np.linalg.norm(v - v[keep[0]], axis=1)
    while len(keep) < max_vertices:
        keep.append(int(np.argmax(d)))
        d = np.minimum(d, np.linalg.norm(v - v[keep[-1]], axis=1))
    return v[keep]


def decompose(
    mesh: trimesh.Trimesh,
    threshold: float = 0.08,
    max_pieces: int = 16,
    max_vertices: int = 64,
    seed: int = 0,
    fast: bool = False,
    isolate: bool = True,
    timeout: float = DECOMPOSE_TIMEOUT_S,
) -> list[np.ndarray]:
    """Convex pieces (list of (V, 3) hull vertices, V <= ``max_vertices``) of ``mesh`` via CoACD.

    ``fast`` trades accuracy for time (coarser voxels and a shallower tree search: seconds, not a
    minute, for a mug). ``isolate`` runs CoACD in a spawned process stopped after ``timeout`` s.

    Raises:
      WorkerFailed: CoACD crashed, raised or timed out. CatgraspInputError: it gave no usable piece.
    """
    options = dict(
        threshold=threshold,
        max_convex_hull=max_pieces,
        max_ch_vertex=max_vertices,
        decimate=True,
        seed=seed,
        **(dict(preprocess_resolution=30, resolution=500, mcts_nodes=10, mcts_iterations=30) if fast else {}),
    )
    args = (np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces, dtype=np.int64), options)
    parts = call_isolated(_coacd_parts, *args, timeout=timeout) if isolate else _coacd_parts(*args)
    pieces = []
    for verts, faces in parts:
        v = _cap_vertices(np.asarray(trimesh.Trimesh(verts, faces).convex_hull.vertices), max_vertices)
        if len(v) >= 4 and trimesh.Trimesh(v).convex_hull.volume > 1e-12:
            pieces.append(v)
    if not pieces:
        raise CatgraspInputError("convex decomposition produced no usable piece")
    return pieces


def close_small_holes(mesh: trimesh.Trimesh, small: float = SMALL_HOLE) -> trimesh.Trimesh:
    """``mesh`` with its holes closed when they are small: the faces that close them add at most
    ``small`` of the surface's area (a few missing faces of a can or a box). A mesh with a large hole
    (a cup's open top, a scan's missing back) is returned as it is: closing it would put a lid on it;
    so are a closed mesh and one that the filling does not close."""
    if mesh.is_watertight:
        return mesh
    filled = mesh.copy()
    trimesh.repair.fill_holes(filled)
    if not filled.is_watertight or filled.area - mesh.area > small * mesh.area:
        return mesh
    trimesh.repair.fix_normals(filled)
    return filled if filled.volume > 0 else mesh


def voxel_mass_properties(mesh: trimesh.Trimesh, density: float, cells: int = MASS_VOXELS):
    """Mass [kg], centre of mass (3,) and inertia (3, 3) about it of ``mesh``'s closed version: its
    surface voxelised at ``cells`` cells across the largest extent, enclosed cells filled, each cell a
    cube of ``density`` (an open wall counts one cell thick)."""
    pitch = float(np.max(mesh.extents)) / cells
    grid = mesh.voxelized(pitch).fill()
    centres = np.asarray(grid.points)
    return cell_mass_properties(centres, pitch, density)


def cell_mass_properties(centres: np.ndarray, pitch: float, density: float):
    """Mass [kg], centre of mass (3,) and inertia (3, 3) about it of cubes of side ``pitch`` [m] and
    ``density`` centred at ``centres`` (N, 3)."""
    cell_mass = density * pitch**3
    com = centres.mean(axis=0)
    r = centres - com
    inertia = cell_mass * (np.sum(r * r) * np.eye(3) - r.T @ r) + len(centres) * cell_mass * pitch**2 / 6.0 * np.eye(3)
    return float(cell_mass * len(centres)), com, inertia


def parity_votes(
    mesh: trimesh.Trimesh, cells: int = INSIDE_CELLS
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, float]:
    """Ray-parity inside votes on a grid over ``mesh``'s bounding box. For each of the three axes, a
    line along it through every column of cells; a cell is inside along that axis when the line
    crosses the surface an odd number of times before the cell's centre. A line that crosses an odd
    number of times in all has passed through a hole: it is broken and does not vote.

    Returns the cell centres (N, 3), the inside votes (N,) and the votes cast (N,) (0-3 each), the
    share of the lines that meet the surface which are broken, on the worst axis, and the pitch [m]. A closed
    surface breaks no line; a few missing faces break the few lines through them; a cup's open top
    breaks every vertical line through its cavity."""
    tri = np.asarray(mesh.triangles, dtype=np.float64)
    lo, hi = mesh.bounds
    pitch = float(np.max(hi - lo)) / cells
    n = np.maximum(1, np.ceil((hi - lo) / pitch - 1e-9).astype(int))
    # the lines sit at cell centres, nudged off the mesh's own grid (faces of a box meet there)
    axes = [lo[k] + (np.arange(n[k]) + 0.5) * pitch + 1.3e-4 * pitch * (k + 1) for k in range(3)]
    inside = np.zeros(tuple(n), dtype=np.int8)
    cast = np.zeros(tuple(n), dtype=np.int8)
    broken_share = 0.0
    for k in range(3):
        u, v = [j for j in range(3) if j != k]
        gu, gv = np.meshgrid(axes[u], axes[v], indexing="ij")
        cu, cv = gu.ravel(), gv.ravel()  # (C,) the columns
        counts = np.zeros((len(cu), n[k] + 1), dtype=np.int32)
        step = max(1, 400_000 // len(cu))
        for f0 in range(0, len(tri), step):
            t = tri[f0 : f0 + step]
            p0 = t[:, 0]
            du1, dv1 = t[:, 1, u] - p0[:, u], t[:, 1, v] - p0[:, v]
            du2, dv2 = t[:, 2, u] - p0[:, u], t[:, 2, v] - p0[:, v]
            det = du1 * dv2 - du2 * dv1
            ok = np.abs(det) > 1e-18  # a face edge-on to the lines is crossed by none of them
            if not ok.any():
                continue
            t, p0, du1, dv1, du2, dv2, det = t[ok], p0[ok], du1[ok], dv1[ok], du2[ok], dv2[ok], det[ok]
            qu = cu[:, None] - p0[None, :, u]
            qv = cv[:, None] - p0[None, :, v]
            b1 = (qu * dv2 - qv * du2) / det
            b2 = (du1 * qv - dv1 * qu) / det
            col, face = np.nonzero((b1 >= 0) & (b2 >= 0) & (b1 + b2 <= 1))
            w1, w2 = b1[col, face], b2[col, face]
            depth = (1 - w1 - w2) * t[face, 0, k] + w1 * t[face, 1, k] + w2 * t[face, 2, k]
            first = np.clip(np.ceil((depth - lo[k]) / pitch - 0.5).astype(int), 0, n[k])  # first cell beyond
            np.add.at(counts, (col, first), 1)
        total = counts.sum(axis=1)
        broken = total % 2 == 1
        if np.any(total > 0):
            broken_share = max(broken_share, float(np.sum(broken) / np.sum(total > 0)))
        odd = (np.cumsum(counts[:, :-1], axis=1) % 2).astype(np.int8) * (~broken)[:, None]  # (C, n_k)
        votes = np.broadcast_to((~broken)[:, None], odd.shape).astype(np.int8)
        inside += np.moveaxis(odd.reshape(n[u], n[v], n[k]), (0, 1, 2), (u, v, k))
        cast += np.moveaxis(votes.reshape(n[u], n[v], n[k]), (0, 1, 2), (u, v, k))
    centres = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    return centres, inside.ravel(), cast.ravel(), broken_share, pitch


def inside_mass_properties(mesh: trimesh.Trimesh, density: float, cells: int = INSIDE_CELLS):
    """Mass [kg], centre of mass (3,) and inertia (3, 3) of an open ``mesh`` taken solid where most of
    the unbroken lines through a cell say inside (``parity_votes``), or None when the mesh is not
    nearly closed: more than ``AMBIGUOUS_SHARE`` of some axis's lines pass through its holes (an open
    cup: every vertical line through its cavity)."""
    centres, inside, cast, broken, pitch = parity_votes(mesh, cells)
    solid = (cast > 0) & (2 * inside > cast)
    if broken > AMBIGUOUS_SHARE or not solid.any():
        return None
    return cell_mass_properties(centres[solid], pitch, density)


def _collision_pieces(mesh, label, threshold, max_pieces, max_vertices, seed, fast) -> tuple[list[np.ndarray], int]:
    """``decompose``, retried quick, then the convex hull (warned): (pieces, params code 0/1/2)."""
    reasons = []
    for quick in (True,) if fast else (False, True):
        try:
            return decompose(mesh, threshold, max_pieces, max_vertices, seed, quick), int(quick)
        except (WorkerFailed, CatgraspInputError) as exc:
            reasons.append(f"{'quick ' if quick else ''}CoACD: {exc}")
    warnings.warn(
        f"{label}: convex decomposition failed ({'; '.join(reasons)}); the collision shape is the convex hull "
        "(cavities and handle holes are solid to the hand)",
        CatgraspWarning,
        stacklevel=3,
    )
    return [_cap_vertices(np.asarray(mesh.convex_hull.vertices), max_vertices)], 2


def import_mesh(
    source: str | Path | trimesh.Trimesh,
    name: str | None = None,
    scale: float | None = None,
    density: float = 700.0,
    mass: float | None = None,
    category: str = "imported",
    up: str = "z",
    rest_height: float | None = None,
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
      density: kg/m^3 for the mass properties; mass: the object's mass [kg] instead (the density is
        scaled to it). category: the object's category label, also choosing the plausible-mass range
        (``MASS_RANGES``) and, for the tools, their rest (``sim.setup.table_height``). up: the
        mesh's up axis (``normalise_mesh``). rest_height: how far above the table the object lies on a
        rest [m] (stored as ``params["rest_height"]``, used by every scene of it); None: the category's
        rule. threshold, max_pieces, max_vertices, seed, fast: CoACD's concavity
        threshold, piece and vertex caps, its seed (the result is deterministic) and the quick
        setting (``decompose``).

    Warns ``CatgraspWarning`` when the decomposition fell back to the hull or the mass is implausible
    for the category; raises ``CatgraspInputError`` with a one-line reason for what cannot be imported.
    """
    if isinstance(source, trimesh.Trimesh):
        mesh, label = source, name or "mesh"
    else:
        mesh, label = load_mesh(source), str(source)
    if not (np.isfinite(density) and density > 0):
        raise CatgraspInputError(f"{label}: density must be a positive number of kg/m^3, got {density}")
    if mass is not None and not (np.isfinite(mass) and mass > 0):
        raise CatgraspInputError(f"{label}: mass must be a positive number of kg, got {mass}")
    if rest_height is not None and not (np.isfinite(rest_height) and 0.0 <= rest_height <= 1.0):
        raise CatgraspInputError(f"{label}: rest_height must be 0-1 m, got {rest_height}")
    mesh = normalise_mesh(mesh, scale=scale, source=label, up=up)
    mesh = close_small_holes(mesh)
    watertight = bool(mesh.is_watertight)
    if watertight and mesh.volume <= 0:
        raise CatgraspInputError(f"{label}: the closed mesh encloses no volume (a flat or inside-out sliver)")
    nearly_closed = False
    if watertight:
        closed_mass = float(mesh.volume) * density
    else:
        inside = inside_mass_properties(mesh, density)
        nearly_closed = inside is not None
        closed_mass, com, inertia = inside if nearly_closed else voxel_mass_properties(mesh, density)
    if not closed_mass > 0:
        raise CatgraspInputError(f"{label}: the mesh encloses no volume to take a mass from; give mass=")
    ratio = 1.0 if mass is None else mass / closed_mass  # a stated mass: the density scaled to it
    density *= ratio
    with stage(f"{label}: convex decomposition (CoACD; a minute or two for a detailed mesh)"):
        pieces, method = _collision_pieces(mesh, label, threshold, max_pieces, max_vertices, seed, fast)
    prims = [Primitive("mesh", np.zeros(3), np.zeros(3), vertices=v) for v in pieces]
    params = {
        "scale": float(scale or 1.0),
        "density": float(density),
        "pieces": float(len(pieces)),
        "open_surface": float(not watertight),
        "nearly_closed": float(nearly_closed),
        "decomposition": float(method),
    }
    if rest_height is not None:
        params["rest_height"] = float(rest_height)
    label = name or (Path(str(source)).stem if not isinstance(source, trimesh.Trimesh) else "mesh")
    if watertight:
        obj = build_object(label, category, params, prims, [Part(mesh, density)])
    else:
        obj = GraspObject(
            label, category, params, tuple(prims), (), closed_mass * ratio, com, inertia * ratio, surface=mesh
        )
    if mass is None and not watertight and not nearly_closed:
        solid = float(mesh.convex_hull.volume) * density
        if obj.mass < LIGHT_SHARE * solid:
            warnings.warn(
                f"{label}: an open surface whose inside could not be told: mass {obj.mass:.3g} kg from its shell "
                f"one voxel thick, {solid:.3g} kg if it were solid to its hull; give mass= (kg)",
                CatgraspWarning,
                stacklevel=2,
            )
    lo, hi = MASS_RANGES.get(category, MASS_RANGES["imported"])
    if not lo <= obj.mass <= hi:
        warnings.warn(
            f"{label}: mass {obj.mass:.3g} kg is outside {lo:g}-{hi:g} kg, plausible for a {category}; "
            "give mass= (kg) or density= (kg/m^3)",
            CatgraspWarning,
            stacklevel=2,
        )
    return obj
