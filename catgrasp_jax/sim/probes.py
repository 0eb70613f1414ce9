"""Probe poses: a fixed, seeded mix of good and bad palm poses around an upright object.

Used to cross-check the back ends (parity) and to benchmark trials; not a planner. For an object of
height h and footprint radius r (from its mesh bounds) the mix holds side grasps from every yaw at
several heights and stand-offs, centred top grasps at several palm heights and spreads, and clearly
bad poses (the palm inside the object, below the table, far away, sideways offsets).
"""

from __future__ import annotations

import numpy as np

from catgrasp_jax.objects.base import GraspObject

__all__ = ["probe_poses"]


def probe_poses(obj: GraspObject, n: int = 32, seed: int = 0) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """``n`` probe poses (n, 6) [m, rad], their spreads (n,) [rad] and a label each.

    Side approach: the palm's +z (approach) points horizontally at the object's axis from yaw
    ``psi``: pose = [-d cos psi, -d sin psi, z, 0, pi/2, psi] (R = Rz(psi) Ry(pi/2)).
    """
    rng = np.random.default_rng([7, int(seed)])
    lo, hi = obj.mesh.bounds
    h = float(hi[2])
    r = 0.5 * min(hi[0] - lo[0], hi[1] - lo[1])
    poses, spreads, labels = [], [], []
    kinds = ["side", "side", "side", "top", "bad"]
    for k in range(n):
        kind = kinds[k % len(kinds)]
        if kind == "side":
            psi = rng.uniform(-np.pi, np.pi)
            d = r + rng.uniform(0.012, 0.04)
            z = h * rng.uniform(0.5, 0.75)
            poses.append([-d * np.cos(psi), -d * np.sin(psi), z, 0.0, np.pi / 2, psi])
            spreads.append(rng.choice([0.0, np.pi / 6]))
        elif kind == "top":
            z = max(h + rng.uniform(0.01, 0.04), 0.118)
            poses.append([rng.normal(0, 0.004), rng.normal(0, 0.004), z, np.pi, 0.0, rng.uniform(-np.pi, np.pi)])
            spreads.append(rng.choice([0.0, np.pi / 3]))
        else:
            which = k // len(kinds) % 4
            if which == 0:  # palm inside the object
                poses.append([0.0, 0.0, 0.5 * h, 0.0, np.pi / 2, rng.uniform(-np.pi, np.pi)])
            elif which == 1:  # below the table
                poses.append([rng.normal(0, 0.02), rng.normal(0, 0.02), -0.03, np.pi, 0.0, 0.0])
            elif which == 2:  # far from the object
                poses.append([0.35, 0.2, 0.15, np.pi, 0.0, 0.0])
            else:  # side grasp offset sideways past the object's edge
                psi = rng.uniform(-np.pi, np.pi)
                d = r + 0.03
                off = r + 0.06
                poses.append(
                    [
                        -d * np.cos(psi) - off * np.sin(psi),
                        -d * np.sin(psi) + off * np.cos(psi),
                        0.6 * h,
                        0.0,
                        np.pi / 2,
                        psi,
                    ]
                )
            spreads.append(0.0)
        labels.append(kind)
    return np.asarray(poses, dtype=float), np.asarray(spreads, dtype=float), labels
