"""Procedural mugs.

Parameter ranges (metres), drawn uniformly from a seed, with their real-world basis (common ceramic
coffee and tea mugs; a standard 11 oz mug is about 82 mm across and 95 mm tall):

* ``radius`` (outer, at the bottom) 0.032-0.045: 64-90 mm wide mugs, espresso-cup to jumbo;
* ``taper`` (top radius / bottom radius - 1) -0.05-0.20: slightly narrowing to flared (V-shaped) mugs;
* ``height`` 0.080-0.115;
* ``wall`` (thickness) 0.003-0.006: porcelain to stoneware;
* ``handle_span`` (the fraction of the height between the handle's attachments) 0.45-0.75;
* ``handle_reach`` (how far the grip stands off the wall) 0.022-0.038: one- to two-finger handles;
* ``handle_radius`` (half the handle's thickness) 0.005-0.008;
* ``handle_tilt`` (rad; the upper arm rising, the lower falling: round/C (0) to D/trapezoid) -0.35-0.35.

The handle points along +x of the object frame. ``handle=False`` makes a handle-less mug (a tumbler)
with the same collision topology: its three handle capsules shrink to 1 mm and hide inside the base,
where nothing can touch them, so that MJX still batches it with the other mugs.

Collision topology (fixed): 16 wall capsules (radius 5 mm, slanted with the taper), 1 base box,
3 handle capsules. The visual mesh is the exact revolved wall profile plus capsule meshes for the handle.
"""

from __future__ import annotations

import numpy as np
import trimesh

from catgrasp_jax.errors import CatgraspInputError
from catgrasp_jax.objects.base import GraspObject, Part, Primitive, build_object, capsule_between

__all__ = ["MUG_RANGES", "make_mug", "mug_params"]

MUG_RANGES: dict[str, tuple[float, float]] = {
    "radius": (0.032, 0.045),
    "taper": (-0.05, 0.20),
    "height": (0.080, 0.115),
    "wall": (0.003, 0.006),
    "handle_span": (0.45, 0.75),
    "handle_reach": (0.022, 0.038),
    "handle_radius": (0.005, 0.008),
    "handle_tilt": (-0.35, 0.35),
}
WALL_CAPSULES = 16
WALL_CAPSULE_RADIUS = 0.005
CERAMIC_DENSITY = 2300.0


def mug_params(seed: int) -> dict[str, float]:
    """Parameters of mug ``seed``: each drawn uniformly from ``MUG_RANGES``."""
    rng = np.random.default_rng([20150, int(seed)])
    return {k: float(rng.uniform(lo, hi)) for k, (lo, hi) in MUG_RANGES.items()}


def make_mug(seed: int = 0, handle: bool = True, name: str | None = None, **overrides: float) -> GraspObject:
    """A mug from ``seed`` (overrides replace single parameters, same units)."""
    p = mug_params(seed)
    p.update({k: float(v) for k, v in overrides.items()})
    unknown = set(overrides) - set(MUG_RANGES)
    if unknown:
        raise CatgraspInputError(f"unknown mug parameters {sorted(unknown)}; known: {sorted(MUG_RANGES)}")
    r0, h, t = p["radius"], p["height"], p["wall"]
    r1 = r0 * (1.0 + p["taper"])
    rc = WALL_CAPSULE_RADIUS
    prims: list[Primitive] = []
    for k in range(WALL_CAPSULES):
        a = 2.0 * np.pi * (k + 0.5) / WALL_CAPSULES
        u = np.array([np.cos(a), np.sin(a), 0.0])
        bottom = (r0 - rc) * u + np.array([0, 0, rc])
        top = (r1 - rc) * u + np.array([0, 0, h - rc])
        prims.append(capsule_between(bottom, top, rc)[0])
    base_half = 0.72 * (r0 - rc)
    prims.append(Primitive("box", np.array([base_half, base_half, 0.004]), np.array([0.0, 0.0, 0.004])))

    profile = np.array([[0.0, 0.0], [r0, 0.0], [r1, h], [r1 - t, h], [r0 - t, 1.5 * t], [0.0, 1.5 * t]])
    body = trimesh.creation.revolve(profile, sections=48)
    parts = [Part(body, CERAMIC_DENSITY)]
    if handle:
        hr, reach = p["handle_radius"], p["handle_reach"]
        z_hi = h * (0.5 + p["handle_span"] / 2.0) - hr
        z_lo = h * (0.5 - p["handle_span"] / 2.0) + hr
        wall_at = lambda z: r0 + (r1 - r0) * z / h - 0.5 * t  # noqa: E731  (inside the wall: joints overlap)
        rise = reach * np.tan(p["handle_tilt"])
        a_hi = np.array([wall_at(z_hi), 0.0, z_hi])
        b_hi = np.array([wall_at(z_hi) + reach, 0.0, z_hi + rise])
        b_lo = np.array([wall_at(z_lo) + reach, 0.0, z_lo - rise])
        a_lo = np.array([wall_at(z_lo), 0.0, z_lo])
        for a, b in [(a_hi, b_hi), (b_hi, b_lo), (b_lo, a_lo)]:
            prim, mesh = capsule_between(a, b, hr)
            prims.append(prim)
            parts.append(Part(mesh, CERAMIC_DENSITY))
    else:
        hidden = np.array([0.0, 0.0, 0.004])
        for dx in (-0.004, 0.0, 0.004):
            prims.append(capsule_between(hidden + [dx, 0, 0], hidden + [dx + 0.001, 0, 0], 0.001)[0])
    params = dict(p, handle=float(handle))
    return build_object(name or f"mug_{seed}{'' if handle else '_nohandle'}", "mug", params, prims, parts)
