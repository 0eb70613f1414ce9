"""Procedural mugs.

Parameter ranges (metres), drawn uniformly from a seed, with their real-world basis (product
dimensions of ceramic, porcelain and stoneware cups and mugs: an espresso cup is 55-65 mm tall and
55-65 mm across (60-90 ml), a standard 11 oz mug about 82 mm across and 95 mm tall, a 15-20 oz jumbo
mug 90-95 mm across, a tall latte mug 130-140 mm tall; walls 2-3 mm for porcelain, 5-7 mm for
stoneware):

* ``radius`` (outer, at the bottom) 0.028-0.048: 56-96 mm wide, espresso cup to jumbo mug;
* ``taper`` (top radius / bottom radius - 1) -0.10-0.25: barrel-narrowing to flared (V-shaped) mugs;
* ``height`` 0.055-0.140, drawn within 0.8-1.8 times the bottom diameter (no 14 cm espresso cups, no
  6 cm jumbo mugs: ``ASPECT``);
* ``wall`` (thickness) 0.0025-0.0065: porcelain to stoneware;
* ``handle_span`` (the fraction of the height between the handle's attachments) 0.40-0.75;
* ``handle_reach`` (how far the grip stands off the wall) 0.016-0.038: one-finger espresso handles to
  two-finger mug handles;
* ``handle_radius`` (half the handle's thickness) 0.0035-0.008;
* ``handle_tilt`` (rad; the upper arm rising, the lower falling: round/C (0) to D/trapezoid) -0.35-0.35.

``make_tall_mug(seed)`` makes a latte or travel mug, taller than ``ASPECT`` allows the drawn mugs
(a 400-500 ml latte mug or travel mug is 130-155 mm tall and 60-72 mm across: 2.0-2.4 times its
diameter), from ``TALL_RANGES`` (``radius`` 0.030-0.036, ``height`` 0.130-0.155, ``taper`` 0-0.2, the
other parameters as ``MUG_RANGES``); the default mug set ends with two of them.

The handle points along +x of the object frame. ``handle=False`` makes a handle-less mug (a tumbler)
with the same collision topology: its three handle capsules shrink to 1 mm and hide inside the base,
where nothing can touch them, so that MJX still batches it with the other mugs.

Collision topology (fixed): 32 wall boxes, 1 base box, 3 handle capsules. The collision shape is as
thick as the visual wall: each wall box is a slab of the wall's thickness, slanted with the taper, its
outer face on the outer wall and its top at the rim, the 32 of them closing the wall as a 32-gon
(within 0.25 mm of the round wall at a 45 mm radius); the base box is the floor (1.5 walls thick) and
carries the mug on the table, the wall boxes starting 1 mm above it; the handle capsules are the
visual handle. Why 32: fingertips nest in the corners of a 16-gon's broad faces, and top grasps that
held there (0.42-0.83 of sampled top poses on three novel mugs) dropped on the same mugs' imported
visual meshes (0.08-0.25); on 32 slabs they hold 0.17-0.33, agreeing with the meshes in 0.83-0.92 of
the poses (``benchmarks/bench_collision.py``). Before these slabs the wall was 16 capsules of 5 mm
radius: a 10 mm wall, round at the rim, twice as thick as any real mug's. The visual mesh is the
exact revolved wall profile plus capsule meshes for the handle.
"""

from __future__ import annotations

import numpy as np
import trimesh

from catgrasp_jax.errors import CatgraspInputError
from catgrasp_jax.geometry import matrix_to_quaternion
from catgrasp_jax.objects.base import GraspObject, Part, Primitive, build_object, capsule_between

__all__ = ["ASPECT", "MUG_RANGES", "TALL_RANGES", "make_mug", "make_tall_mug", "mug_params", "wall_boxes"]

MUG_RANGES: dict[str, tuple[float, float]] = {
    "radius": (0.028, 0.048),
    "taper": (-0.10, 0.25),
    "height": (0.055, 0.140),
    "wall": (0.0025, 0.0065),
    "handle_span": (0.40, 0.75),
    "handle_reach": (0.016, 0.038),
    "handle_radius": (0.0035, 0.008),
    "handle_tilt": (-0.35, 0.35),
}
TALL_RANGES: dict[str, tuple[float, float]] = {"radius": (0.030, 0.036), "height": (0.130, 0.155), "taper": (0.0, 0.2)}
#: The height's range as multiples of the bottom diameter (module docstring).
ASPECT = (0.8, 1.8)
WALL_BOXES = 32
WALL_LIFT = 0.001  # the wall boxes start this far above the table: the base box alone rests on it [m]
CERAMIC_DENSITY = 2300.0


def mug_params(seed: int) -> dict[str, float]:
    """Parameters of mug ``seed``: each drawn uniformly from ``MUG_RANGES``, the height within the
    part of its range that ``ASPECT`` allows for the drawn radius."""
    rng = np.random.default_rng([20150, int(seed)])
    p = {k: float(rng.uniform(lo, hi)) for k, (lo, hi) in MUG_RANGES.items()}
    lo = max(MUG_RANGES["height"][0], ASPECT[0] * 2.0 * p["radius"])
    hi = min(MUG_RANGES["height"][1], ASPECT[1] * 2.0 * p["radius"])
    share = (p["height"] - MUG_RANGES["height"][0]) / (MUG_RANGES["height"][1] - MUG_RANGES["height"][0])
    p["height"] = float(lo + share * (hi - lo))
    return p


def wall_boxes(r0: float, r1: float, h: float, t: float, count: int = WALL_BOXES) -> list[Primitive]:
    """The wall as ``count`` slabs (module docstring): outer radius ``r0`` at the table and ``r1`` at
    the rim [m], height ``h``, thickness ``t``. Box frame: x out of the wall, y along it, z up the slant."""
    slope = np.array([r1 - r0, h])
    length = float(np.linalg.norm(slope)) - WALL_LIFT
    d_rz = slope / np.linalg.norm(slope)  # up the wall in (r, z)
    n_rz = np.array([d_rz[1], -d_rz[0]])  # out of the wall in (r, z)
    half_width = 1.03 * max(r0, r1) * np.tan(np.pi / count)
    prims = []
    for k in range(count):
        a = 2.0 * np.pi * (k + 0.5) / count
        u = np.array([np.cos(a), np.sin(a), 0.0])
        v = np.array([-np.sin(a), np.cos(a), 0.0])
        up = d_rz[0] * u + d_rz[1] * np.array([0.0, 0.0, 1.0])
        out = n_rz[0] * u + n_rz[1] * np.array([0.0, 0.0, 1.0])
        outer_mid = (r0 + r1) / 2.0 * u + np.array([0.0, 0.0, (h + WALL_LIFT) / 2.0])
        rot = np.stack([out, v, up], axis=1)
        prims.append(
            Primitive(
                "box",
                np.array([t / 2.0, half_width, length / 2.0]),
                outer_mid - out * t / 2.0,
                np.asarray(matrix_to_quaternion(rot, np, scalar_first=True), dtype=float),
            )
        )
    return prims


def make_mug(seed: int = 0, handle: bool = True, name: str | None = None, **overrides: float) -> GraspObject:
    """A mug from ``seed`` (overrides replace single parameters, same units)."""
    p = mug_params(seed)
    p.update({k: float(v) for k, v in overrides.items()})
    unknown = set(overrides) - set(MUG_RANGES)
    if unknown:
        raise CatgraspInputError(f"unknown mug parameters {sorted(unknown)}; known: {sorted(MUG_RANGES)}")
    r0, h, t = p["radius"], p["height"], p["wall"]
    r1 = r0 * (1.0 + p["taper"])
    prims = wall_boxes(r0, r1, h, t)
    floor = 1.5 * t
    base_half = 0.98 * (r0 - t) / np.sqrt(2.0)
    prims.append(Primitive("box", np.array([base_half, base_half, floor / 2.0]), np.array([0.0, 0.0, floor / 2.0])))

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


def make_tall_mug(seed: int = 0, name: str | None = None) -> GraspObject:
    """A tall latte or travel mug from ``seed`` (module docstring): ``make_mug`` with ``TALL_RANGES``."""
    rng = np.random.default_rng([20156, int(seed)])
    tall = {k: float(rng.uniform(lo, hi)) for k, (lo, hi) in TALL_RANGES.items()}
    return make_mug(seed, name=name or f"tall_mug_{seed}", **tall)
