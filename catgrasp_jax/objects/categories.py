"""The category registry and the default training sets (mirroring the paper's CGDB sets).

Default sets: 7 mugs, 11 bottles, 4 hammers, 2 knives (paper §4-5), seeds 0..n-1 of each generator.
"""

from __future__ import annotations

from collections.abc import Callable

from catgrasp_jax.errors import CatgraspInputError
from catgrasp_jax.objects.base import GraspObject
from catgrasp_jax.objects.bottle import make_bottle
from catgrasp_jax.objects.mug import make_mug
from catgrasp_jax.objects.tools import make_hammer, make_knife

__all__ = ["CATEGORIES", "DEFAULT_SET_SIZES", "GENERATORS", "default_set", "make_object"]

GENERATORS: dict[str, Callable[..., GraspObject]] = {
    "mug": make_mug,
    "bottle": make_bottle,
    "hammer": make_hammer,
    "knife": make_knife,
}
CATEGORIES = tuple(GENERATORS)
DEFAULT_SET_SIZES = {"mug": 7, "bottle": 11, "hammer": 4, "knife": 2}


def make_object(category: str, seed: int = 0, **kwargs) -> GraspObject:
    """Object ``seed`` of ``category`` (deterministic: the same seed gives the same object)."""
    if category not in GENERATORS:
        raise CatgraspInputError(f"unknown category {category!r}; choose one of {CATEGORIES}")
    return GENERATORS[category](seed, **kwargs)


def default_set(category: str) -> list[GraspObject]:
    """The embedded default training set of ``category`` (seeds 0 .. size-1)."""
    if category not in DEFAULT_SET_SIZES:
        raise CatgraspInputError(f"unknown category {category!r}; choose one of {CATEGORIES}")
    return [make_object(category, seed) for seed in range(DEFAULT_SET_SIZES[category])]
