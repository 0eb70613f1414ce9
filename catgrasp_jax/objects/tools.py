"""Procedural hammers and knives, lying flat on the table (as the paper's tool scenes).

Both share one collision topology (a handle capsule, a grip capsule, a head box), so that a model
trained on hammers can be validated on knives' registered shapes with the same scene layout; the
handle runs along +x of the object frame (head at +x), the object frame sits at the centre of the
footprint.

Hammer ranges (metres; claw and ball-peen hammers of 8-20 oz): ``handle_length`` 0.25-0.33,
``handle_radius`` 0.011-0.015, ``head_length`` (across the handle) 0.09-0.13, ``head_width`` (along the
handle) 0.022-0.032, wooden handle 700 kg/m^3, head 4000 kg/m^3 (a steel head is not a full box: claw
slot and cheeks; this gives 0.35-0.8 kg heads, as real 8-20 oz hammers).

``make_mallet(seed)`` makes a mallet of the hammer's topology: a square-section head as wide along
the handle as it is tall (wooden and rubber mallets of 8-32 oz), so that the hammer model knows heads
larger than its grip. Mallet ranges (``MALLET_RANGES``): ``handle_length`` 0.25-0.33,
``handle_radius`` 0.012-0.016, ``head_length`` 0.09-0.13, ``head_size`` (the square's side)
0.05-0.075, head ``density`` 600-1 000 kg/m^3 (hardwood to rubber: 0.15-0.7 kg heads). The handle's
axis is at the head's mid height, the grip clear of the table (the object is held in place until
the hand has closed, as every object).

Knife ranges (kitchen and utility knives): ``handle_length`` 0.09-0.13, ``handle_radius`` 0.008-0.012,
``blade_length`` 0.10-0.20, ``blade_width`` 0.018-0.035, blade 2 mm thick; plastic handle 1200 kg/m^3,
steel blade 7850 kg/m^3. The knife's "head" box is its blade, lying flat.
"""

from __future__ import annotations

import numpy as np
import trimesh

from catgrasp_jax.errors import CatgraspInputError
from catgrasp_jax.objects.base import GraspObject, Part, Primitive, build_object, capsule_between

__all__ = ["HAMMER_RANGES", "KNIFE_RANGES", "MALLET_RANGES", "make_hammer", "make_knife", "make_mallet"]

HAMMER_RANGES: dict[str, tuple[float, float]] = {
    "handle_length": (0.25, 0.33),
    "handle_radius": (0.011, 0.015),
    "head_length": (0.09, 0.13),
    "head_width": (0.022, 0.032),
}
MALLET_RANGES: dict[str, tuple[float, float]] = {
    "handle_length": (0.25, 0.33),
    "handle_radius": (0.012, 0.016),
    "head_length": (0.09, 0.13),
    "head_size": (0.05, 0.075),
    "density": (600.0, 1000.0),
}
KNIFE_RANGES: dict[str, tuple[float, float]] = {
    "handle_length": (0.09, 0.13),
    "handle_radius": (0.008, 0.012),
    "blade_length": (0.10, 0.20),
    "blade_width": (0.018, 0.035),
}


def _draw(ranges, salt: int, seed: int, overrides: dict[str, float]) -> dict[str, float]:
    unknown = set(overrides) - set(ranges)
    if unknown:
        raise CatgraspInputError(f"unknown parameters {sorted(unknown)}; known: {sorted(ranges)}")
    rng = np.random.default_rng([salt, int(seed)])
    p = {k: float(rng.uniform(lo, hi)) for k, (lo, hi) in ranges.items()}
    p.update({k: float(v) for k, v in overrides.items()})
    return p


def _box(center, half) -> tuple[Primitive, trimesh.Trimesh]:
    mesh = trimesh.creation.box(extents=2.0 * np.asarray(half))
    mesh.apply_translation(center)
    return Primitive("box", np.asarray(half, dtype=float), np.asarray(center, dtype=float)), mesh


def _tool(
    name, category, p, handle_len, handle_r, grip_r, head_center, head_half, densities, axis_height=None
) -> GraspObject:
    """Handle along x from 0 to handle_len at height ``axis_height`` (default grip_r: the grip on the
    table); the grip is the handle's last 45 %."""
    z = grip_r if axis_height is None else float(axis_height)
    x0, x1 = 0.0, handle_len
    grip_end = x0 + 0.45 * handle_len
    handle, handle_mesh = capsule_between([grip_end, 0, z], [x1, 0, z], handle_r)
    grip, grip_mesh = capsule_between([x0 + grip_r, 0, z], [grip_end, 0, z], grip_r)
    head, head_mesh = _box(head_center, head_half)
    prims = [handle, grip, head]
    meshes = [handle_mesh, grip_mesh, head_mesh]
    lo = np.min([m.bounds[0] for m in meshes], axis=0)
    hi = np.max([m.bounds[1] for m in meshes], axis=0)
    shift = -np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, 0.0])
    prims = [Primitive(q.type, q.size, q.pos + shift, q.quat) for q in prims]
    for m in meshes:
        m.apply_translation(shift)
    parts = [Part(mesh, dens) for mesh, dens in zip(meshes, densities, strict=True)]
    return build_object(name, category, p, prims, parts)


def make_hammer(seed: int = 0, name: str | None = None, **overrides: float) -> GraspObject:
    """A hammer from ``seed`` lying on its side: wooden handle with a thicker grip, steel head."""
    p = _draw(HAMMER_RANGES, 20152, seed, overrides)
    lh, rh = p["handle_length"], p["handle_radius"]
    grip_r = rh + 0.003
    head_half = np.array([p["head_width"] / 2, p["head_length"] / 2, grip_r])
    head_center = np.array([lh + head_half[0] - 0.5 * rh, 0.0, grip_r])
    return _tool(name or f"hammer_{seed}", "hammer", p, lh, rh, grip_r, head_center, head_half, (700.0, 700.0, 4000.0))


def make_mallet(seed: int = 0, name: str | None = None, **overrides: float) -> GraspObject:
    """A mallet from ``seed`` (``MALLET_RANGES``) lying on its side: wooden handle, square-section
    head of wood or rubber, the handle's axis at the head's mid height."""
    p = _draw(MALLET_RANGES, 20155, seed, overrides)
    lh, rh, side = p["handle_length"], p["handle_radius"], p["head_size"]
    grip_r = rh + 0.003
    head_half = np.array([side / 2, p["head_length"] / 2, side / 2])
    head_center = np.array([lh + head_half[0] - 0.5 * rh, 0.0, side / 2])
    return _tool(
        name or f"mallet_{seed}",
        "hammer",
        p,
        lh,
        rh,
        grip_r,
        head_center,
        head_half,
        (700.0, 700.0, p["density"]),
        axis_height=side / 2,
    )


def make_knife(seed: int = 0, name: str | None = None, **overrides: float) -> GraspObject:
    """A knife from ``seed`` lying flat: plastic handle (grip = handle), thin steel blade."""
    p = _draw(KNIFE_RANGES, 20153, seed, overrides)
    lh, rh = p["handle_length"], p["handle_radius"]
    head_half = np.array([p["blade_length"] / 2, p["blade_width"] / 2, 0.001])
    head_center = np.array([lh + head_half[0], 0.0, 0.001])
    return _tool(
        name or f"knife_{seed}", "knife", p, lh, rh * 0.9, rh, head_center, head_half, (1200.0, 1200.0, 7850.0)
    )
