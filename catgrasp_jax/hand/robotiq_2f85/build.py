"""The Robotiq 2F-85's numbers, its ``MjSpec`` builder and its ``Hand`` description (package docstring)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from catgrasp_jax.hand.base import HandNames, ParallelGripper, add_welded_palm, weld_palm

__all__ = ["ROBOTIQ_2F85", "Robotiq2F85", "Robotiq2F85Dims", "add_robotiq_2f85"]


@dataclass(frozen=True)
class Robotiq2F85Dims:
    """Geometry, masses and servo settings (SI units: m, kg, N, N·m, rad)."""

    hinge_y: float = 0.0132  # the proximal hinge off the centre line
    hinge_z: float = 0.003  # ... above the palm frame
    proximal: float = 0.0666  # the proximal phalanx, hinge to the pad's hinge
    rise: float = float(np.deg2rad(34.3))  # its angle above the outward y axis, open
    pad_offset: tuple[float, float] = (0.0215, 0.03225)  # the pad box's centre from its hinge: inward, up
    pad_half: tuple[float, float, float] = (0.011, 0.004, 0.01875)
    phalanx_radius: float = 0.006
    housing_half: tuple[float, float, float] = (0.028, 0.042, 0.028)
    housing_gap: float = 0.002
    flange: float = 0.069  # the palm frame from the flange (the coupling and the base)
    tcp: float = 0.095  # between the pads where they meet a thin object (they rise 27 mm as they close)
    close_range: float = 0.8  # the proximal hinge's range (the driver's 0-0.8 rad)
    overclose: float = 0.3  # the command runs this far past the range: saturated servos on contact
    curl: float = 1.0  # k: the pad curls by k x the command a stalled proximal phalanx misses
    grip_force: float = 100.0  # N at the pads (Robotiq: 20-235 N, set by the user)
    lever: float = 0.07  # the pads' height over the proximal hinge, open [m]
    proximal_kp: float = 35.0  # N·m/rad
    tendon_kp: float = 35.0
    housing_mass: float = 0.825  # Robotiq: 0.925 kg in all
    phalanx_mass: float = 0.03
    pad_mass: float = 0.02
    damping: float = 0.05
    armature: float = 0.002
    weld_solref: tuple[float, float] = (0.01, 1.0)
    friction: float = 1.0

    @property
    def torque(self) -> float:
        """Each servo's torque limit [N·m]: half the grip force on the pads' lever."""
        return 0.5 * self.grip_force * self.lever


ROBOTIQ_2F85 = Robotiq2F85Dims()


def add_robotiq_2f85(spec: mujoco.MjSpec, prefix: str = "hand/", dims: Robotiq2F85Dims = ROBOTIQ_2F85) -> HandNames:
    """Add the gripper (mocap target + welded free palm + two two-hinge fingers, a proximal servo and
    a tendon servo each) to ``spec``'s world body; collision geoms with ``contype = conaffinity = 0``."""
    dark, grey = [0.15, 0.15, 0.15, 1.0], [0.46, 0.46, 0.46, 1.0]
    unit = float(np.rad2deg(1.0)) if spec.compiler.degree else 1.0  # MJCF reads joint ranges in degrees by default
    palm = add_welded_palm(spec, prefix, dims.housing_mass, [2.6e-4, 2.3e-4, 1.5e-4])
    hx, hy, hz = dims.housing_half
    geoms = [f"{prefix}housing"]
    palm.add_geom(
        name=geoms[0],
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[hx, hy, hz],
        pos=[0.0, 0.0, -dims.housing_gap - hz],
        rgba=dark,
        friction=[dims.friction, 0.005, 0.0001],
    )
    palm.add_site(name=f"{prefix}palm_site", size=[0.005, 0, 0], rgba=[0, 1, 0, 1])
    palm.add_site(name=f"{prefix}tcp", pos=[0.0, 0.0, dims.tcp], size=[0.004, 0, 0], rgba=[0, 0, 1, 1], group=4)
    proximal, distal, bodies = [], [], [f"{prefix}palm"]
    tip = dims.proximal * np.array([np.cos(dims.rise), np.sin(dims.rise)])  # (outward, up) of the pad's hinge
    px, py, pz = dims.pad_half
    for index, side in ((1, 1.0), (2, -1.0)):  # finger 1 on +y, finger 2 on -y
        axis = [side, 0.0, 0.0]  # positive angles turn the finger inward (toward the centre line) and up
        link = palm.add_body(
            name=f"{prefix}proximal{index}",
            pos=[0.0, side * dims.hinge_y, dims.hinge_z],
            gravcomp=1.0,
            mass=dims.phalanx_mass,
            inertia=[1.2e-5, 1.2e-5, 2e-6],
        )
        link.explicitinertial = True
        joint = f"{prefix}proximal_joint{index}"
        link.add_joint(
            name=joint,
            type=mujoco.mjtJoint.mjJNT_HINGE,
            axis=axis,
            range=[0.0, dims.close_range * unit],
            damping=dims.damping,
            armature=dims.armature,
        )
        link.add_geom(
            name=f"{joint}_geom",
            type=mujoco.mjtGeom.mjGEOM_CAPSULE,
            fromto=[0.0, 0.0, 0.0, 0.0, side * tip[0], tip[1]],
            size=[dims.phalanx_radius, 0, 0],
            rgba=grey,
            friction=[dims.friction, 0.005, 0.0001],
        )
        pad = link.add_body(
            name=f"{prefix}pad{index}",
            pos=[0.0, side * tip[0], tip[1]],
            gravcomp=1.0,
            mass=dims.pad_mass,
            inertia=[4e-6, 4e-6, 1e-6],
        )
        pad.explicitinertial = True
        pad_joint = f"{prefix}pad_joint{index}"
        pad.add_joint(
            name=pad_joint,
            type=mujoco.mjtJoint.mjJNT_HINGE,
            axis=axis,
            range=[-1.2 * unit, 1.2 * unit],
            damping=dims.damping,
            armature=dims.armature,
        )
        pad.add_geom(
            name=f"{pad_joint}_geom",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[px, py, pz],
            pos=[0.0, -side * dims.pad_offset[0], dims.pad_offset[1]],
            rgba=dark,
            friction=[dims.friction, 0.005, 0.0001],
        )
        proximal.append(joint)
        distal.append(pad_joint)
        geoms += [f"{joint}_geom", f"{pad_joint}_geom"]
        bodies += [f"{prefix}proximal{index}", f"{prefix}pad{index}"]
    weld_palm(spec, prefix, dims.weld_solref)
    top = dims.close_range + dims.overclose
    actuators = []
    for index, joint in enumerate(proximal, start=1):
        name = f"{prefix}proximal{index}_servo"
        act = spec.add_actuator(name=name, target=joint, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_position(kp=dims.proximal_kp, kv=0.0)
        act.ctrlrange, act.ctrllimited = [0.0, top], True
        act.forcerange, act.forcelimited = [-dims.torque, dims.torque], True
        actuators.append(name)
    for index, (joint, pad_joint) in enumerate(zip(proximal, distal, strict=True), start=1):
        # The linkage's stop: the pad never tilts outward past parallel (pad angle p + d >= 0).
        level = spec.add_tendon(name=f"{prefix}level{index}", limited=True, range=[0.0, 2.4])
        level.wrap_joint(pad_joint, 1.0)
        level.wrap_joint(joint, 1.0)
        tendon = spec.add_tendon(name=f"{prefix}curl{index}")
        tendon.wrap_joint(pad_joint, 1.0)
        tendon.wrap_joint(joint, 1.0 + dims.curl)
        name = f"{prefix}curl{index}_servo"
        act = spec.add_actuator(name=name, target=tendon.name, trntype=mujoco.mjtTrn.mjTRN_TENDON)
        act.set_to_position(kp=dims.tendon_kp, kv=0.0)
        act.ctrlrange, act.ctrllimited = [0.0, dims.curl * top], True
        act.forcerange, act.forcelimited = [-dims.torque, dims.torque], True
        actuators.append(name)
    return HandNames(
        prefix=prefix,
        target=f"{prefix}target",
        palm=f"{prefix}palm",
        free_joint=f"{prefix}root",
        joints=(*proximal, *distal),
        actuators=tuple(actuators),
        collision_geoms=tuple(geoms),
        bodies=tuple(bodies),
    )


@dataclass(frozen=True)
class Robotiq2F85(ParallelGripper):
    """The 2F-85 of ``dims``: finger joints proximal 1-2, pad 1-2; servos proximal 1-2, curl 1-2."""

    name: str = "robotiq_2f85"
    title: str = "Robotiq 2F-85: two underactuated fingers, 0-85 mm, parallel and encompassing"
    dims: Robotiq2F85Dims = ROBOTIQ_2F85

    @property
    def close_max(self) -> float:
        """The driver's 0.8 rad and ``overclose`` past it."""
        return float(self.dims.close_range + self.dims.overclose)

    @property
    def force_limit(self) -> float:
        """The grip force at the pads [N]."""
        return float(self.dims.grip_force)

    @property
    def pad_friction(self) -> float:
        return float(self.dims.friction)

    @property
    def palm_in_flange(self) -> np.ndarray:
        out = np.eye(4)
        out[2, 3] = self.dims.flange
        return out

    @property
    def tcp(self) -> np.ndarray:
        return np.array([0.0, 0.0, self.dims.tcp])

    @property
    def reach(self) -> float:
        """The open pads' outer top corner from the palm origin."""
        d = self.dims
        out = d.hinge_y + d.proximal * np.cos(d.rise) - d.pad_offset[0] + d.pad_half[1]
        up = d.hinge_z + d.proximal * np.sin(d.rise) + d.pad_offset[1] + d.pad_half[2]
        return float(np.hypot(out, up))

    @property
    def half_span(self) -> float:
        """The housing's half width along the fingers' travel."""
        return float(self.dims.housing_half[1])

    @property
    def finger_length(self) -> float:
        """The open pads' tips ahead of the palm frame."""
        d = self.dims
        return float(d.hinge_z + d.proximal * np.sin(d.rise) + d.pad_offset[1] + d.pad_half[2])

    @property
    def half_stroke(self) -> float:
        """The open pads' inner faces from the centre line (42.5 mm: the 85 mm stroke)."""
        d = self.dims
        return float(d.hinge_y + d.proximal * np.cos(d.rise) - d.pad_offset[0] - d.pad_half[1])

    def add_to(self, spec: mujoco.MjSpec, prefix: str = "hand/") -> HandNames:
        return add_robotiq_2f85(spec, prefix, self.dims)

    def open_joints(self, preshape: Any, xp: Any = np) -> Any:
        """Every hinge at 0: the fingers open, the pads parallel."""
        return xp.zeros(xp.asarray(preshape).shape[:-1] + (4,))

    def drive(self, command: Any, shares: Any | None, xp: Any = np) -> Any:
        """The proximal targets ``m x share`` and the curl tendons' ``k m x share``."""
        command = xp.asarray(command)[..., None]
        motor = command * (xp.ones((2,), command.dtype) if shares is None else shares)
        return xp.concatenate([motor, self.dims.curl * motor], axis=-1)

    def lock(self, joints: Any, shares: Any | None = None, xp: Any = np) -> Any:
        """Each servo's target where its joint (tendon) stalled plus its force over its gain, clipped to
        the targets' range; a finger that never closed (share 0) open."""
        d = self.dims
        top = d.close_range + d.overclose
        p, pad = joints[..., 0:2], joints[..., 2:4]
        tendon = pad + (1.0 + d.curl) * p
        held = xp.concatenate(
            [
                xp.clip(p + d.torque / d.proximal_kp, 0.0, top),
                xp.clip(tendon + d.torque / d.tendon_kp, 0.0, d.curl * top),
            ],
            axis=-1,
        ).astype(joints.dtype)
        if shares is None:
            return held
        closed = xp.concatenate([shares, shares], axis=-1) > 0.0
        return xp.where(closed, held, 0.0).astype(joints.dtype)
