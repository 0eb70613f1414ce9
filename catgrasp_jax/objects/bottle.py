"""Procedural bottles (round body, shoulder, neck; solid, as a capped bottle grasps).

Parameter ranges (metres), drawn uniformly from a seed, with their real-world basis (0.33-1.5 l
beverage bottles, glass and PET):

* ``radius`` (body) 0.030-0.045: 60-90 mm bodies (a 0.5 l PET bottle is about 65 mm wide);
* ``body_height`` 0.11-0.20; ``shoulder_height`` 0.02-0.06 (stubby beer to long-shouldered wine);
* ``neck_radius`` 0.012-0.017 (a standard 28 mm closure is 14 mm in radius); ``neck_height`` 0.02-0.07;
* ``density`` of the bulk 300-700 kg/m^3 (an empty glass bottle to a part-filled one: 0.15-0.9 kg).

Collision topology (fixed): 12 body capsules (radius 8 mm) in a ring, 6 shoulder capsules from the
body's top to the neck, 1 neck capsule, 1 base box.

``make_can(seed)`` makes a closed can with the same parameters and topology (a bottle whose neck is
its lid, 4 mm inside the body's radius, on a 4 mm shoulder), so that the bottle model can be trained
on cans too and batch them with the bottles. Can ranges (``CAN_RANGES``, beverage and food cans from a
150 ml slim can to a 10 cm paint tin): ``radius`` 0.026-0.050, ``height`` 0.07-0.17, ``density`` of
the full can 800-1 100 kg/m^3.
"""

from __future__ import annotations

import numpy as np
import trimesh

from catgrasp_jax.errors import CatgraspInputError
from catgrasp_jax.objects.base import GraspObject, Part, Primitive, build_object, capsule_between

__all__ = ["BOTTLE_RANGES", "CAN_RANGES", "can_params", "make_bottle", "make_can"]

BOTTLE_RANGES: dict[str, tuple[float, float]] = {
    "radius": (0.030, 0.045),
    "body_height": (0.11, 0.20),
    "shoulder_height": (0.02, 0.06),
    "neck_radius": (0.012, 0.017),
    "neck_height": (0.02, 0.07),
    "density": (300.0, 700.0),
}
CAN_RANGES: dict[str, tuple[float, float]] = {
    "radius": (0.026, 0.050),
    "height": (0.07, 0.17),
    "density": (800.0, 1100.0),
}
CAN_SHOULDER = 0.004
RING = 12
RING_RADIUS = 0.008


def make_bottle(seed: int = 0, name: str | None = None, **overrides: float) -> GraspObject:
    """A bottle from ``seed`` (overrides replace single parameters, same units)."""
    unknown = set(overrides) - set(BOTTLE_RANGES)
    if unknown:
        raise CatgraspInputError(f"unknown bottle parameters {sorted(unknown)}; known: {sorted(BOTTLE_RANGES)}")
    rng = np.random.default_rng([20151, int(seed)])
    p = {k: float(rng.uniform(lo, hi)) for k, (lo, hi) in BOTTLE_RANGES.items()}
    p.update({k: float(v) for k, v in overrides.items()})
    r, hb, hs, rn, hn = p["radius"], p["body_height"], p["shoulder_height"], p["neck_radius"], p["neck_height"]
    rc = RING_RADIUS
    prims: list[Primitive] = []
    for k in range(RING):
        a = 2.0 * np.pi * (k + 0.5) / RING
        u = np.array([np.cos(a), np.sin(a), 0.0])
        prims.append(capsule_between((r - rc) * u + [0, 0, rc], (r - rc) * u + [0, 0, hb - rc], rc)[0])
    for k in range(6):
        a = 2.0 * np.pi * (k + 0.5) / 6
        u = np.array([np.cos(a), np.sin(a), 0.0])
        prims.append(capsule_between((r - rc) * u + [0, 0, hb - rc], (rn - rc) * u + [0, 0, hb + hs], rc)[0])
    prims.append(capsule_between([0, 0, hb + hs - rn], [0, 0, hb + hs + hn - rn], rn)[0])
    half = 0.7 * (r - rc)
    prims.append(Primitive("box", np.array([half, half, 0.004]), np.array([0.0, 0.0, 0.004])))
    profile = np.array([[0.0, 0.0], [r, 0.0], [r, hb], [rn, hb + hs], [rn, hb + hs + hn], [0.0, hb + hs + hn]])
    body = trimesh.creation.revolve(profile, sections=40)
    return build_object(name or f"bottle_{seed}", "bottle", p, prims, [Part(body, p["density"])])


def can_params(seed: int = 0) -> dict[str, float]:
    """The parameters (``CAN_RANGES``) of can ``seed``."""
    rng = np.random.default_rng([20154, int(seed)])
    return {k: float(rng.uniform(lo, hi)) for k, (lo, hi) in CAN_RANGES.items()}


def make_can(seed: int = 0, name: str | None = None) -> GraspObject:
    """A closed can from ``seed`` (``CAN_RANGES``): ``make_bottle`` with the neck as the lid."""
    p = can_params(seed)
    r, h = p["radius"], p["height"]
    return make_bottle(
        name=name or f"can_{seed}",
        radius=r,
        body_height=h - 2 * CAN_SHOULDER,
        shoulder_height=CAN_SHOULDER,
        neck_radius=r - 0.004,
        neck_height=CAN_SHOULDER,
        density=p["density"],
    )
