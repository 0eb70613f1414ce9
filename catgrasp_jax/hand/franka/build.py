"""The Franka Hand's numbers, its ``MjSpec`` builder and its ``Hand`` description (package docstring)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from catgrasp_jax.hand.base import HandNames, ParallelGripper, add_welded_palm, weld_palm

__all__ = ["FRANKA", "FrankaDims", "FrankaHand", "add_franka"]


@dataclass(frozen=True)
class FrankaDims:
    """Geometry, masses and servo settings (SI units: m, kg, N, N/m)."""

    opening: float = 0.040  # each finger's travel from the centre line (Franka: 80 mm stroke)
    mount: float = 0.0584  # the fingers' mounting plane from the flange (Franka)
    tcp: float = 0.045  # the pads' centre above the mounting plane (Franka: TCP 0.1034 m from the flange)
    housing_half: tuple[float, float, float] = (0.030, 0.100, 0.028)
    housing_gap: float = 0.002
    finger_half: tuple[float, float, float] = (0.0095, 0.0075, 0.027)  # x, thickness y, length z
    hand_mass: float = 0.73  # Franka
    finger_mass: float = 0.015
    force: float = 70.0  # N per finger: Franka's continuous grasping force (140 N peak)
    kp: float = 4000.0  # N/m: saturated at 70 N from 17.5 mm of closing error on
    overclose: float = 0.030  # the closing targets run this far past closed
    damping: float = 10.0  # N s/m
    armature: float = 0.05  # kg
    weld_solref: tuple[float, float] = (0.01, 1.0)
    friction: float = 1.0


FRANKA = FrankaDims()


def add_franka(spec: mujoco.MjSpec, prefix: str = "hand/", dims: FrankaDims = FRANKA) -> HandNames:
    """Add the hand (mocap target + welded free palm + two fingers) to ``spec``'s world body; collision
    geoms have ``contype = conaffinity = 0`` (the scene pairs them)."""
    grey, dark = [0.9, 0.92, 0.93, 1.0], [0.25, 0.25, 0.25, 1.0]
    palm = add_welded_palm(spec, prefix, dims.hand_mass, [2.5e-3, 1.0e-3, 1.7e-3])
    hx, hy, hz = dims.housing_half
    geoms = [f"{prefix}housing"]
    palm.add_geom(
        name=geoms[0],
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[hx, hy, hz],
        pos=[0.0, 0.0, -dims.housing_gap - hz],
        rgba=grey,
        friction=[dims.friction, 0.005, 0.0001],
    )
    palm.add_site(name=f"{prefix}palm_site", size=[0.005, 0, 0], rgba=[0, 1, 0, 1])
    palm.add_site(name=f"{prefix}tcp", pos=[0.0, 0.0, dims.tcp], size=[0.004, 0, 0], rgba=[0, 0, 1, 1], group=4)
    fx, fy, fz = dims.finger_half
    joints, bodies = [], [f"{prefix}palm"]
    for index, side in ((1, 1.0), (2, -1.0)):  # finger 1 on +y, finger 2 on -y
        body = palm.add_body(
            name=f"{prefix}finger{index}", gravcomp=1.0, mass=dims.finger_mass, inertia=[2.4e-6, 2.4e-6, 7.5e-7]
        )
        body.explicitinertial = True
        joint = f"{prefix}finger_joint{index}"
        body.add_joint(
            name=joint,
            type=mujoco.mjtJoint.mjJNT_SLIDE,
            axis=[0.0, side, 0.0],
            range=[0.0, dims.opening],
            damping=dims.damping,
            armature=dims.armature,
        )
        body.add_geom(  # the inner face (the pad) on the joint's zero: the two meet at the centre line
            name=f"{joint}_geom",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[fx, fy, fz],
            pos=[0.0, side * fy, fz],
            rgba=dark,
            friction=[dims.friction, 0.005, 0.0001],
        )
        joints.append(joint)
        geoms.append(f"{joint}_geom")
        bodies.append(f"{prefix}finger{index}")
    weld_palm(spec, prefix, dims.weld_solref)
    actuators = []
    for index, joint in enumerate(joints, start=1):
        name = f"{prefix}finger{index}_servo"
        act = spec.add_actuator(name=name, target=joint, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_position(kp=dims.kp, kv=0.0)
        act.ctrlrange = [-dims.overclose, dims.opening]
        act.ctrllimited = True
        act.forcerange = [-dims.force, dims.force]
        act.forcelimited = True
        actuators.append(name)
    return HandNames(
        prefix=prefix,
        target=f"{prefix}target",
        palm=f"{prefix}palm",
        free_joint=f"{prefix}root",
        joints=tuple(joints),
        actuators=tuple(actuators),
        collision_geoms=tuple(geoms),
        bodies=tuple(bodies),
    )


@dataclass(frozen=True)
class FrankaHand(ParallelGripper):
    """The Franka Hand of ``dims``: finger joints (openings) 1 (+y) and 2 (-y); their two servos."""

    name: str = "franka"
    title: str = "Franka Hand: two parallel fingers, 0-80 mm, 70 N continuous"
    dims: FrankaDims = FRANKA

    @property
    def close_max(self) -> float:
        """The targets' travel: from open (40 mm) to ``overclose`` past closed."""
        return float(self.dims.opening + self.dims.overclose)

    @property
    def force_limit(self) -> float:
        """Each finger's force limit [N] (Franka's continuous grasping force)."""
        return float(self.dims.force)

    @property
    def reach(self) -> float:
        """The open fingertips' corner from the palm origin: 54 mm ahead, 55 mm aside."""
        ahead, aside = 2.0 * self.dims.finger_half[2], self.dims.opening + 2.0 * self.dims.finger_half[1]
        return float(np.hypot(ahead, aside))

    @property
    def finger_length(self) -> float:
        """54 mm."""
        return float(2.0 * self.dims.finger_half[2])

    @property
    def half_stroke(self) -> float:
        """40 mm: each finger's travel."""
        return float(self.dims.opening)

    @property
    def half_span(self) -> float:
        """The housing's half width along the fingers' travel (100 mm)."""
        return float(self.dims.housing_half[1])

    def command(self, preshape: np.ndarray) -> dict:
        """``franka_gripper``'s grasp action: open to ``open_width`` before the approach, then close to
        ``width`` 0 at ``force`` (each finger's limit; the fingers stop on the object)."""
        return {
            **super().command(preshape),
            "open_width": 2.0 * self.dims.opening,
            "width": 0.0,
            "force": self.force_limit,
        }

    @property
    def pad_friction(self) -> float:
        return float(self.dims.friction)

    @property
    def palm_in_flange(self) -> np.ndarray:
        out = np.eye(4)
        out[2, 3] = self.dims.mount
        return out

    @property
    def tcp(self) -> np.ndarray:
        return np.array([0.0, 0.0, self.dims.tcp])

    def add_to(self, spec: mujoco.MjSpec, prefix: str = "hand/") -> HandNames:
        return add_franka(spec, prefix, self.dims)

    def open_joints(self, preshape: Any, xp: Any = np) -> Any:
        """Both fingers fully open."""
        shape = xp.asarray(preshape).shape[:-1] + (2,)
        return xp.full(shape, self.dims.opening)

    def drive(self, command: Any, shares: Any | None, xp: Any = np) -> Any:
        """Each finger's target: open minus its share of the command."""
        command = xp.asarray(command)[..., None]
        share = xp.ones((2,), command.dtype) if shares is None else shares
        return self.dims.opening - command * share

    def lock(self, joints: Any, shares: Any | None = None, xp: Any = np) -> Any:
        """Each finger's stalled opening minus its force limit over its gain (the spindle holds the
        squeeze), clipped to the targets' range; a finger that never closed (share 0) open."""
        lo, hi = -self.dims.overclose, self.dims.opening
        held = xp.clip(joints - self.dims.force / self.dims.kp, lo, hi).astype(joints.dtype)
        return held if shares is None else xp.where(shares > 0.0, held, hi).astype(joints.dtype)
