"""Objects of no default category: household boxes and cylinders, for testing refusals.

A grasp planner given a milk carton with the mug model should say that no model fits, not return a
mug grasp. ``make_distractor(seed)`` draws one upright box or cylinder (alternating with the seed)
with sizes spanning household objects (metres):

* boxes: width 0.04-0.20, depth 0.03-0.15, height 0.03-0.30 (a juice box, a milk carton, a cereal
  box, a tissue box, a book lying flat);
* cylinders: radius 0.015-0.10, height 0.02-0.30 (a tube, a soda can, a thermos, a jar, a pot).

Some cylinders fall inside the mug generator's ranges (a plain tumbler): by shape, one view of such a
cylinder from a mug's handle side differs from a mug only by the handle. Their mass properties come
from a density of 500 kg/m^3; they carry no collision primitives (the planner refuses them before
any physics; ``sim.setup.build_setup`` is not meant for them).
"""

from __future__ import annotations

import numpy as np
import trimesh

from catgrasp_jax.objects.base import GraspObject, Part, build_object

__all__ = ["BOX_RANGES", "CYLINDER_RANGES", "make_distractor"]

BOX_RANGES: dict[str, tuple[float, float]] = {"width": (0.04, 0.20), "depth": (0.03, 0.15), "height": (0.03, 0.30)}
CYLINDER_RANGES: dict[str, tuple[float, float]] = {"radius": (0.015, 0.10), "height": (0.02, 0.30)}
DENSITY = 500.0


def make_distractor(seed: int = 0) -> GraspObject:
    """Distractor ``seed``: a box for even seeds, a cylinder for odd ones, upright on z = 0."""
    rng = np.random.default_rng([20160, int(seed)])
    if seed % 2 == 0:
        p = {k: float(rng.uniform(lo, hi)) for k, (lo, hi) in BOX_RANGES.items()}
        mesh = trimesh.creation.box(extents=[p["width"], p["depth"], p["height"]])
        kind = "box"
    else:
        p = {k: float(rng.uniform(lo, hi)) for k, (lo, hi) in CYLINDER_RANGES.items()}
        mesh = trimesh.creation.cylinder(radius=p["radius"], height=p["height"], sections=48)
        kind = "cylinder"
    mesh.apply_translation([0.0, 0.0, p["height"] / 2.0])
    return build_object(f"{kind}_{seed}", "distractor", p, [], [Part(mesh, DENSITY)])
