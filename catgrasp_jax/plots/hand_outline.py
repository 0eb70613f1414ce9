"""The open hand drawn where a grasp puts it: its capsules as segments and its palm box as a wireframe.

The shape is the planner's own (``sim.clearance.HandShape``, the open pre-shape in the palm frame at
the grasp's spread), so the picture shows the hand the observed-cloud check tested.
"""

from __future__ import annotations

import itertools

import numpy as np

from catgrasp_jax.sim.clearance import HandShape

__all__ = ["draw_open_hand"]

#: The 12 edges of a box, as pairs of its corners' indices (corners: itertools.product of -1, 1).
_BOX_EDGES = [(a, b) for a, b in itertools.combinations(range(8), 2) if bin(a ^ b).count("1") == 1]
_CORNERS = np.array(list(itertools.product((-1.0, 1.0), repeat=3)))


def draw_open_hand(ax, shape: HandShape, palm_to_world: np.ndarray, **line) -> list:
    """Draw ``shape`` placed by the (4, 4) ``palm_to_world`` into the 3-D axis ``ax``; ``line``:
    matplotlib line options (colour, width, style). Returns the line artists."""
    rot, origin = np.asarray(palm_to_world)[:3, :3], np.asarray(palm_to_world)[:3, 3]

    def world(p: np.ndarray) -> np.ndarray:
        return p @ rot.T + origin

    artists = []
    for a, b in zip(world(shape.capsule_a), world(shape.capsule_b), strict=True):
        artists += ax.plot(*np.stack([a, b]).T, solid_capstyle="round", **line)
    thin = {**line, "linewidth": 0.6 * float(line.get("linewidth", line.get("lw", 1.5)))}
    thin.pop("lw", None)
    for centre, axes, half in zip(shape.box_center, shape.box_rot, shape.box_half, strict=True):
        corners = world(centre + (_CORNERS * half) @ axes.T)
        for i, j in _BOX_EDGES:
            artists += ax.plot(*corners[[i, j]].T, **thin)
    return artists
