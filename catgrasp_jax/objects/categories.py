"""The category registry and the default training sets (mirroring the paper's CGDB sets).

Default sets: 14 mugs (12 drawn mugs and 2 tall latte / travel mugs: ``objects.mug.make_tall_mug``,
seeds 0..1), 19 bottles (11 bottles and 8 cans: ``objects.bottle.make_can``, the 8 seeds that spread
farthest over the can's radius and height, ``spanning_seeds(8, kind="can")``: the corners and edges of
the can space, from a 5.7 cm x 7 cm tin to a 10 cm x 17 cm one, so that the bottle model knows neckless
shapes of every can size), 6 hammers (4 hammers and 2 mallets:
``objects.tools.make_mallet``, seeds 0..1, so that the hammer model knows heads larger than its
grip), 2 knives; seeds 0..n-1 of each
generator, except the mugs: their shape space (``objects.mug``: espresso cups to jumbo and tall
mugs) is wider than 7 draws cover, so the default mug set's drawn mugs are the 12 of seeds 0..``SPAN_POOL``-1 that
spread farthest over the mug's size and wall parameters (``spanning_seeds``: farthest-point sampling
from the seed nearest the middle, each parameter scaled to its range). ``default_set("mug", size=7)``
is a 7-mug set like the paper's (§4: 7 mugs; no tall mugs).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from catgrasp_jax.errors import CatgraspInputError
from catgrasp_jax.objects.base import GraspObject
from catgrasp_jax.objects.bottle import CAN_RANGES, can_params, make_bottle, make_can
from catgrasp_jax.objects.mug import MUG_RANGES, make_mug, make_tall_mug, mug_params
from catgrasp_jax.objects.tools import make_hammer, make_knife, make_mallet

__all__ = [
    "CATEGORIES",
    "CLOSED_CATEGORIES",
    "DEFAULT_SET_SIZES",
    "GENERATORS",
    "default_seeds",
    "default_set",
    "make_object",
    "spanning_seeds",
]

GENERATORS: dict[str, Callable[..., GraspObject]] = {
    "mug": make_mug,
    "bottle": make_bottle,
    "hammer": make_hammer,
    "knife": make_knife,
}
CATEGORIES = tuple(GENERATORS)
DEFAULT_SET_SIZES = {"mug": 14, "bottle": 19, "hammer": 6, "knife": 2}
#: How many of the default mug set are tall mugs, of the bottle set cans, and of the hammer set
#: mallets (the last ones of each).
DEFAULT_TALL_MUGS = 2
DEFAULT_CANS = 8
DEFAULT_MALLETS = 2
_EXTRA = {"mug": DEFAULT_TALL_MUGS, "bottle": DEFAULT_CANS, "hammer": DEFAULT_MALLETS}
#: Categories whose objects are closed surfaces (bottles, cans): nothing behind their front is seen,
#: so their models score the share of a cloud seen through a fit (``perception.membership``'s
#: ``see_through``; ``info["see_through"]`` of a trained model). Mugs are open; hammers and knives
#: are not measured with it.
CLOSED_CATEGORIES = ("bottle",)
SPAN_POOL = 200
_SPAN_KEYS = {
    "mug": ("radius", "height", "taper", "wall", "handle_reach", "handle_radius"),
    "can": ("radius", "height"),
}


def spanning_seeds(size: int, pool: int = SPAN_POOL, kind: str = "mug") -> list[int]:
    """Seeds in ``range(pool)`` of ``kind`` (``"mug"`` or ``"can"``) that cover its shape space:
    farthest-point sampling over ``_SPAN_KEYS[kind]`` (a mug's ``radius, height, taper, wall,
    handle_reach, handle_radius``; a can's ``radius, height``), each scaled by its range, from the
    seed nearest the middle of the space."""
    if kind not in _SPAN_KEYS:
        raise CatgraspInputError(f"a spanning set is of {sorted(_SPAN_KEYS)}, not {kind!r}")
    if not 0 < size <= pool:
        raise CatgraspInputError(f"a spanning set takes 1..{pool} objects, not {size}")
    keys = _SPAN_KEYS[kind]
    params, ranges = (mug_params, MUG_RANGES) if kind == "mug" else (can_params, CAN_RANGES)
    x = np.array([[params(s)[k] for k in keys] for s in range(pool)])
    lo, hi = np.array([ranges[k] for k in keys]).T
    x = (x - lo) / (hi - lo)
    chosen = [int(np.argmin(np.linalg.norm(x - 0.5, axis=1)))]
    dist = np.linalg.norm(x - x[chosen[0]], axis=1)
    while len(chosen) < size:
        nxt = int(np.argmax(dist))
        chosen.append(nxt)
        dist = np.minimum(dist, np.linalg.norm(x - x[nxt], axis=1))
    return chosen


def make_object(category: str, seed: int = 0, **kwargs) -> GraspObject:
    """Object ``seed`` of ``category`` (deterministic: the same seed gives the same object)."""
    if category not in GENERATORS:
        raise CatgraspInputError(f"unknown category {category!r}; choose one of {CATEGORIES}")
    return GENERATORS[category](seed, **kwargs)


def default_seeds(category: str, size: int | None = None) -> list[int]:
    """The generator seeds of ``category``'s default training set (module docstring)."""
    if category not in DEFAULT_SET_SIZES:
        raise CatgraspInputError(f"unknown category {category!r}; choose one of {CATEGORIES}")
    n = DEFAULT_SET_SIZES[category] if size is None else int(size)
    drawn = min(n, DEFAULT_SET_SIZES[category] - _EXTRA.get(category, 0))
    if category == "mug":
        return spanning_seeds(drawn)
    return list(range(drawn))


def default_set(category: str, size: int | None = None) -> list[GraspObject]:
    """The embedded default training set of ``category`` (``default_seeds``; ``size`` objects, default
    ``DEFAULT_SET_SIZES``; the mug set ends with its tall mugs, the bottle set with its cans, the
    hammer set with its mallets)."""
    objects = [make_object(category, seed) for seed in default_seeds(category, size)]
    extra = {"mug": make_tall_mug, "bottle": make_can, "hammer": make_mallet}.get(category)
    if extra is not None:
        n = DEFAULT_SET_SIZES[category] if size is None else int(size)
        count = n - len(objects)
        if count > 0:  # the cans span their space; the tall mugs and the mallets are seeds 0..count-1
            seeds = spanning_seeds(count, kind="can") if category == "bottle" else range(count)
            objects += [extra(seed) for seed in seeds]
    return objects
