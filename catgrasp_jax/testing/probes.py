"""Probe poses: a fixed, seeded mix of good and bad palm poses around an upright object, and the
negative controls of the grasp trial (trials that must never succeed).

Used to cross-check the back ends (parity), to benchmark trials and to keep the judge strict; not a
planner. For an object of
height h and footprint radius r (from its mesh bounds) the mix holds side grasps from every yaw at
several heights and stand-offs, centred top grasps at several palm heights and spreads, and clearly
bad poses (the palm inside the object, below the table, far away, sideways offsets).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from catgrasp_jax.geometry import euler_to_matrix
from catgrasp_jax.objects import default_set
from catgrasp_jax.objects.base import GraspObject
from catgrasp_jax.sim.setup import TrialSetup, build_setup
from catgrasp_jax.training.tasks import hand_tasks

__all__ = ["NegativeControl", "negative_controls", "probe_poses"]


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


class NegativeControl(NamedTuple):
    """Trials that must all fail: ``name`` ("<category>/<task>/<case>"), the setup, palm poses (n, 6)
    [m, rad], spreads (n,) [rad] and finger shares (n, 3) (which fingers close: the trials' ``fingers``)."""

    name: str
    setup: TrialSetup
    poses: np.ndarray
    spreads: np.ndarray
    fingers: np.ndarray


def negative_controls(category: str, setup: TrialSetup | None = None, seed: int = 0) -> list[NegativeControl]:
    """The negative controls of every task of ``category`` on its default object 0 (or on ``setup``'s
    object: a setup already built, so that MJX reuses its compiled trial); a physics that makes them
    succeed makes things stick:

    * ``open``: the hand at the task's seed and at 7 poses drawn in its region, the fingers never close;
    * ``5cm``: the seed and 3 region poses moved straight back along the approach until the open hand's
      reach (``Hand.reach``) ends 5 cm short of the object, fingers closing;
    * ``air``: the hand closing on air, 0.4 m beside the object, at the seed's height and orientation;
    * ``one_finger``: the seed and 3 region poses moved back 5 cm along the approach, so that only
      fingertips reach the object, and only the last finger closes (the Barrett's thumb).

    The tasks and the hand are the setup's hand's (``training.tasks.hand_tasks``; default the Barrett).
    """
    setup = setup or build_setup(default_set(category)[0])
    hand = setup.hand
    obj = setup.obj
    lo, hi = obj.mesh.bounds
    extent = float(np.max(np.abs(np.concatenate([lo[:2], hi[:2]]))))
    out = []
    for task, rule in hand_tasks(hand.name)[category].items():
        rng = np.random.default_rng([seed, 4242, len(out)])
        poses, spreads = rule.sample(obj, 8, rng)
        approach = euler_to_matrix(poses[:, 3:], np)[:, :, 2]  # the palm's +z, world (8, 3)

        def back(p, a, d):
            return np.concatenate([p[:, :3] - d * a, p[:, 3:]], axis=1)

        # Back along the approach: its component toward the object's axis shrinks the gap by |a_h|.
        gap = np.linalg.norm(poses[:, :2], axis=1) - extent  # palm-to-footprint distance, horizontally
        far = extent + hand.reach + 0.05
        off = np.where(np.abs(approach[:, 2]) > 0.7, 0.0, np.maximum(far - extent - gap, 0.0))
        five = back(poses, approach, off[:, None])
        top = np.abs(approach[:, 2]) > 0.7  # approaching from above: move sideways instead
        five[top, 0] += extent + hand.half_span + 0.05  # the open hand's half span, then 5 cm
        air = poses[:2].copy()
        air[:, 0] += 0.4
        one = back(poses[:4], approach[:4], 0.05)
        base = f"{category}/{task}"

        def shares(n, closing=None):
            return np.tile(np.ones(hand.fingers) if closing is None else closing, (n, 1))

        last = np.eye(hand.fingers)[-1]

        out += [
            NegativeControl(f"{base}/open", setup, poses, spreads, shares(8, np.zeros(hand.fingers))),
            NegativeControl(f"{base}/5cm", setup, five[:4], spreads[:4], shares(4)),
            NegativeControl(f"{base}/air", setup, air, spreads[:2], shares(2)),
            NegativeControl(f"{base}/one_finger", setup, one, spreads[:4], shares(4, last)),
        ]
    return out
