"""Programs compiled for one object, held by that object: the replacement of module-level caches.

A grasp scene holds its jitted trials, its open-hand shapes and its batched initial states; a category
model holds its trial scenes (``sim.category.simulated``). They are built on first use and go with
their holder, so nothing is keyed by ``id()`` and nothing outlives the object it was built for.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable
from typing import TypeVar

__all__ = ["Compiled"]

T = TypeVar("T")


class Compiled(dict):
    """A holder's compiled programs, keyed by what else they depend on (a trial config, a spread).

    Pickles empty: jitted functions and device arrays do not travel between processes, and a process
    that receives the holder rebuilds what it uses.
    """

    def get_or_build(self, key: Hashable, build: Callable[[], T]) -> T:
        """The value under ``key``, built by ``build()`` the first time."""
        try:
            return self[key]
        except KeyError:
            value = self[key] = build()
            return value

    def __reduce__(self):
        return (type(self), ())
