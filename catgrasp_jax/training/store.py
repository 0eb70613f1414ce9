"""Category model files: what training produces and the planner loads.

A ``CategoryModel`` (``catgrasp_jax.category_model``) holds, per training object, its registration
cloud (sampled from its mesh), its mesh and collision primitives (for validating candidates in
physics), its mass properties, and its demonstrated task grasps (theta_ik in the object frame,
quality q_ik, per-DOF sigma of Eq. 6, task); plus the psi/phi parameters used. On disk it is one directory:

* ``model.json``: schema version, category, hand, objective parameters, the trial physics
  (``physics.PhysicsConfig``; a store without it has the defaults with the settings of its
  ``info["physics"]`` line), objects (names, params, primitives, mass properties), demonstrations,
  and ``arrays_sha256``, the digest of the arrays it goes with (another store's ``arrays.npz``
  copied beside it loaded as a wrong model before);
* ``arrays.npz``: the registration clouds, mesh vertices and faces, mesh-primitive vertices.

Both are written to a temporary directory next to the target and renamed into place (atomic on one
file system); loading checks the schema version and every array, and a truncated, corrupted or
future-version store raises ``CatgraspInputError`` that says which file and what is wrong.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
import zipfile
from pathlib import Path

import numpy as np
import trimesh

from catgrasp_jax.category_model import CategoryModel, Demonstration
from catgrasp_jax.errors import CatgraspFileNotFoundError, CatgraspInputError
from catgrasp_jax.objects.base import GraspObject, Part, Primitive
from catgrasp_jax.physics import physics_from_json, physics_to_json

__all__ = [
    "SCHEMA_VERSION",
    "CategoryModel",
    "Demonstration",
    "check_store_target",
    "load_model",
    "save_model",
    "update_info",
]

#: 2: each demonstration's pre-shape by the hand's DOF names (``"preshape": {"spread": x}`` for the
#: Barrett, ``{}`` for a gripper) and the store's ``"preshape"`` list of them; 1 wrote ``"spread"``
#: (still read: a version-1 store is a Barrett's).
SCHEMA_VERSION = 2


def _object_json(obj: GraspObject, k: int, arrays: dict[str, np.ndarray]) -> dict:
    prims = []
    for j, p in enumerate(obj.primitives):
        rec = {"type": p.type, "size": p.size.tolist(), "pos": p.pos.tolist(), "quat": p.quat.tolist()}
        if p.vertices is not None:
            arrays[f"o{k}_prim{j}_vertices"] = np.asarray(p.vertices, dtype=np.float64)
            rec["vertices"] = f"o{k}_prim{j}_vertices"
        prims.append(rec)
    parts = []
    for j, part in enumerate(obj.parts):
        arrays[f"o{k}_part{j}_vertices"] = np.asarray(part.mesh.vertices, dtype=np.float64)
        arrays[f"o{k}_part{j}_faces"] = np.asarray(part.mesh.faces, dtype=np.int64)
        parts.append({"density": part.density, "vertices": f"o{k}_part{j}_vertices", "faces": f"o{k}_part{j}_faces"})
    surface = None
    if obj.surface is not None:
        arrays[f"o{k}_surface_vertices"] = np.asarray(obj.surface.vertices, dtype=np.float64)
        arrays[f"o{k}_surface_faces"] = np.asarray(obj.surface.faces, dtype=np.int64)
        surface = {"vertices": f"o{k}_surface_vertices", "faces": f"o{k}_surface_faces"}
    return {
        "name": obj.name,
        "category": obj.category,
        "surface": surface,
        "params": {k_: float(v) for k_, v in obj.params.items()},
        "primitives": prims,
        "parts": parts,
        "mass": obj.mass,
        "com": obj.com.tolist(),
        "inertia": obj.inertia.tolist(),
    }


_STORE_FILES = {"model.json", "arrays.npz", "pictures"}  # what a store holds (``catgrasp inspect`` adds pictures)


def check_store_target(path: str | Path) -> Path:
    """``path`` as a ``Path`` if ``save_model`` may write a store there: it does not exist, or it is an
    empty directory or a store's own directory (``catgrasp train`` checks before it trains).

    Raises:
      CatgraspInputError: ``path`` is a file, or a directory with anything but a store's files in it.
    """
    path = Path(path)
    if path.exists():
        entries = {p.name for p in path.iterdir()} if path.is_dir() else None
        if entries is None or not entries <= _STORE_FILES or (entries and "model.json" not in entries):
            what = "a file" if entries is None else f"a directory holding {', '.join(sorted(entries - _STORE_FILES))}"
            raise CatgraspInputError(
                f"{path} is {what}, not a model store: refusing to replace it (give a new or empty directory, "
                "or a store's own directory)"
            )
    return path


def save_model(model: CategoryModel, path: str | Path) -> Path:
    """Write ``model`` to the directory ``path`` atomically (replacing an older store there).

    Raises:
      CatgraspInputError: ``path`` exists and is not a store (a file, or a directory with anything
        but a store's files in it): it is never replaced, so that a mistyped ``--out`` cannot delete
        a folder of other models.
    """
    path = check_store_target(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays: dict[str, np.ndarray] = {}
    objects = [_object_json(o, k, arrays) for k, o in enumerate(model.objects)]
    preshape = _hand_of(model.hand).preshape_names
    for k, cloud in enumerate(model.clouds):
        arrays[f"cloud{k}"] = np.asarray(cloud, dtype=np.float64)
    meta = {
        "schema_version": SCHEMA_VERSION,
        "category": model.category,
        "hand": model.hand,
        "preshape": list(preshape),
        "tasks": list(model.tasks),
        "objective": model.objective,
        "info": model.info,
        "physics": physics_to_json(model.physics),
        "objects": objects,
        "demonstrations": [d.to_json(preshape) for d in model.demonstrations],
    }
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", dir=path.parent))
    try:
        np.savez_compressed(tmp / "arrays.npz", **arrays)
        meta["arrays_sha256"] = _digest(tmp / "arrays.npz")  # the arrays belong to this model.json
        (tmp / "model.json").write_text(json.dumps(meta, indent=1))
        if path.exists():
            old = path.with_name(f".{path.name}.old")
            shutil.rmtree(old, ignore_errors=True)
            os.replace(path, old)
            os.replace(tmp, path)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, path)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return path


def update_info(path: str | Path, items: dict[str, str | float]) -> None:
    """Merge ``items`` into the ``info`` of the store at ``path`` (e.g. a calibrated threshold), rewriting
    only ``model.json`` (atomically: a temporary file renamed over it)."""
    load_model(path)  # a valid store, or the clear error
    meta_path = Path(path) / "model.json"
    meta = json.loads(meta_path.read_text())
    meta["info"] = {**meta.get("info", {}), **items}
    tmp = meta_path.with_name(".model.json.tmp")
    tmp.write_text(json.dumps(meta, indent=1))
    os.replace(tmp, meta_path)


def _digest(path: Path) -> str:
    """The SHA-256 of a file, hex."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _known_hand(name: str, where: str) -> str:
    """``name`` if it is a registered hand (or an alias of one), else a one-line input error."""
    from catgrasp_jax.hand.registry import get_hand

    try:
        get_hand(name)
    except CatgraspInputError as err:
        raise CatgraspInputError(f"{where}: {err}") from None
    return name


def _hand_of(name: str):
    """The registered ``Hand`` of a model's hand name."""
    from catgrasp_jax.hand.registry import get_hand

    return get_hand(name)


def _need(d: dict, key: str, where: str):
    if key not in d:
        raise CatgraspInputError(f"{where}: missing field {key!r} (a truncated or hand-edited store?)")
    return d[key]


def load_model(path: str | Path) -> CategoryModel:
    """Read a store written by ``save_model``; clear errors for missing, corrupt or future files."""
    path = Path(path)
    meta_path, arr_path = path / "model.json", path / "arrays.npz"
    if not path.is_dir():
        raise CatgraspFileNotFoundError(f"category model {path} does not exist (train one with `catgrasp train`)")
    if not meta_path.exists() and not arr_path.exists():
        raise CatgraspInputError(
            f"{path} is not a category model directory (it has no model.json or arrays.npz): give a directory "
            "written by `catgrasp train` (or training.save_model), e.g. catgrasp_jax/data/models/mug"
        )
    for p in (meta_path, arr_path):
        if not p.exists():
            raise CatgraspInputError(f"{path}: {p.name} is missing; the store is incomplete")
    try:
        meta = json.loads(meta_path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise CatgraspInputError(f"{meta_path}: not valid JSON ({exc}); the store is corrupted") from exc
    if not isinstance(meta, dict):
        raise CatgraspInputError(f"{meta_path}: holds a JSON {type(meta).__name__}, not a model's object; corrupted")
    version = _need(meta, "schema_version", str(meta_path))
    if not isinstance(version, int) or version > SCHEMA_VERSION:
        raise CatgraspInputError(
            f"{meta_path}: schema version {version} is newer than this catgrasp-jax reads ({SCHEMA_VERSION}); "
            "upgrade catgrasp-jax"
        )
    if version < 1:
        raise CatgraspInputError(f"{meta_path}: schema version {version} is not a catgrasp-jax store")
    digest = meta.get("arrays_sha256")
    if digest is not None and digest != _digest(arr_path):
        raise CatgraspInputError(
            f"{arr_path} does not belong to {meta_path} (its SHA-256 differs from the one recorded: another "
            "store's arrays, or a changed file); the store is corrupted"
        )
    try:
        with np.load(arr_path, allow_pickle=False) as npz:
            arrays = {k: npz[k] for k in npz.files}
    except (zipfile.BadZipFile, ValueError, OSError, EOFError) as exc:
        raise CatgraspInputError(
            f"{arr_path}: unreadable ({type(exc).__name__}: {exc}); the store is corrupted"
        ) from exc

    def array(key: str) -> np.ndarray:
        if key not in arrays:
            raise CatgraspInputError(f"{arr_path}: array {key!r} is missing; the store is corrupted")
        a = arrays[key]
        if a.dtype.kind == "f" and not np.all(np.isfinite(a)):
            raise CatgraspInputError(f"{arr_path}: array {key!r} holds NaN or inf")
        return a

    objects = []
    for k, rec in enumerate(_need(meta, "objects", str(meta_path))):
        where = f"{meta_path} object {k}"
        prims = []
        for p in _need(rec, "primitives", where):
            verts = array(p["vertices"]) if "vertices" in p else None
            prims.append(
                Primitive(p["type"], np.asarray(p["size"]), np.asarray(p["pos"]), np.asarray(p["quat"]), verts)
            )
        parts = [
            Part(trimesh.Trimesh(array(p["vertices"]), array(p["faces"]), process=False), float(p["density"]))
            for p in _need(rec, "parts", where)
        ]
        surf = rec.get("surface")
        surface = None if not surf else trimesh.Trimesh(array(surf["vertices"]), array(surf["faces"]), process=False)
        objects.append(
            GraspObject(
                name=_need(rec, "name", where),
                category=_need(rec, "category", where),
                params=dict(_need(rec, "params", where)),
                primitives=tuple(prims),
                parts=tuple(parts),
                mass=float(_need(rec, "mass", where)),
                com=np.asarray(_need(rec, "com", where), dtype=float),
                inertia=np.asarray(_need(rec, "inertia", where), dtype=float),
                surface=surface,
            )
        )
    clouds = tuple(array(f"cloud{k}") for k in range(len(objects)))
    hand = _known_hand(meta.get("hand", "barrett_bh8_282"), str(meta_path))
    names = _hand_of(hand).preshape_names
    if version >= 2 and _need(meta, "preshape", str(meta_path)) != list(names):
        raise CatgraspInputError(
            f"{meta_path}: the demonstrations' pre-shape DOFs {meta['preshape']} are not the {hand} hand's "
            f"{list(names)}; the store is corrupted"
        )
    try:
        demos = tuple(Demonstration.from_json(d, names) for d in _need(meta, "demonstrations", str(meta_path)))
    except (KeyError, TypeError, ValueError) as exc:
        raise CatgraspInputError(f"{meta_path}: a demonstration is incomplete ({exc!r}); corrupted") from exc
    for d in demos:
        if not 0 <= d.object_index < len(objects):
            raise CatgraspInputError(
                f"{meta_path}: a demonstration refers to object {d.object_index} of {len(objects)}"
            )
    info = dict(meta.get("info", {}))
    try:  # a store written before the physics was recorded: the one its info line names
        physics = physics_from_json(meta.get("physics"), info.get("physics"))
    except CatgraspInputError as exc:
        raise CatgraspInputError(f"{meta_path}: {exc}") from None
    return CategoryModel(
        category=_need(meta, "category", str(meta_path)),
        objects=tuple(objects),
        clouds=clouds,
        demonstrations=demos,
        objective=dict(_need(meta, "objective", str(meta_path))),
        hand=hand,
        tasks=tuple(meta.get("tasks", [])),
        info=info,
        physics=physics,
    )
