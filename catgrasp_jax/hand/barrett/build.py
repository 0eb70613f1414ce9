"""The BH8-282 built with ``mujoco.MjSpec`` (package docstring: frames, links, servos, base)."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from catgrasp_jax.geometry import axis_angle_to_quaternion
from catgrasp_jax.hand.barrett.dims import BARRETT, BarrettDims, coupled_distal, servo_table
from catgrasp_jax.hand.base import HandNames, add_welded_palm, weld_palm

__all__ = ["BarrettNames", "add_barrett", "barrett_spec"]


@dataclass(frozen=True)
class BarrettNames(HandNames):
    """``HandNames`` with the Barrett's joints by kind (``joints`` = spread 1-2, proximal 1-3, distal 1-3)."""

    spread_joints: tuple[str, str]
    proximal_joints: tuple[str, str, str]
    distal_joints: tuple[str, str, str]


def _angle_unit(spec: mujoco.MjSpec) -> float:
    """Factor from radians to the spec's angle unit (MJCF reads joint angles in degrees by default)."""
    return float(np.rad2deg(1.0)) if spec.compiler.degree else 1.0


def _add_link(
    parent: mujoco.MjsBody,
    name: str,
    joint: str,
    pos: np.ndarray,
    axis: np.ndarray,
    offset: float,
    joint_range: tuple[float, float],
    ref: float,
    length: float,
    radius: float,
    start: float,
    mass: float,
    inertia: float,
    dims: BarrettDims,
    direction: np.ndarray,
    rgba: list[float],
) -> mujoco.MjsBody:
    """One finger link: a body turned ``offset`` about its hinge, the hinge, and its capsule along
    ``direction`` from ``start`` to ``length`` (angles already in the spec's unit where they go to MJCF)."""
    body = parent.add_body(
        name=name,
        pos=pos,
        quat=axis_angle_to_quaternion(np.asarray(axis, float), offset, np, scalar_first=True),
        gravcomp=1.0,
        mass=mass,
        inertia=[inertia] * 3,
    )
    body.explicitinertial = True
    body.add_joint(
        name=joint,
        type=mujoco.mjtJoint.mjJNT_HINGE,
        axis=axis,
        ref=ref,
        range=list(joint_range),
        damping=dims.joint_damping,
        armature=dims.armature,
    )
    body.add_geom(
        name=f"{joint}_geom",
        type=mujoco.mjtGeom.mjGEOM_CAPSULE,
        fromto=np.concatenate([start * direction, length * direction]),
        size=[radius, 0, 0],
        rgba=rgba,
        friction=[dims.friction, 0.005, 0.0001],
    )
    return body


def _add_finger(
    spec: mujoco.MjSpec,
    parent: mujoco.MjsBody,
    prefix: str,
    index: int,
    knuckle: np.ndarray,
    direction: np.ndarray,
    dims: BarrettDims,
    rgba: list[float],
) -> tuple[str, str, list[str], list[str]]:
    """Proximal + distal link of one finger; ``direction`` points radially out in ``parent``'s frame."""
    axis = np.cross(direction, [0.0, 0.0, 1.0])  # positive flexion turns ``direction`` toward +z
    unit = _angle_unit(spec)
    prox, dist = f"{prefix}prox{index}", f"{prefix}dist{index}"
    proximal = _add_link(
        parent,
        f"{prefix}proximal{index}",
        prox,
        knuckle,
        axis,
        dims.proximal_offset,
        (0.0, dims.flex_max * unit),
        0.0,
        dims.proximal,
        dims.proximal_radius,
        0.012,
        dims.link_mass,
        2e-5,
        dims,
        direction,
        rgba,
    )
    _add_link(
        proximal,
        f"{prefix}distal{index}",
        dist,
        dims.proximal * direction,
        axis,
        dims.distal_offset,
        (dims.distal_offset * unit, float(coupled_distal(dims.flex_max, dims)) * unit),
        dims.distal_offset * unit,
        dims.distal,
        dims.distal_radius,
        0.010,
        0.6 * dims.link_mass,
        1e-5,
        dims,
        direction,
        rgba,
    )
    return prox, dist, [f"{prox}_geom", f"{dist}_geom"], [f"{prefix}proximal{index}", f"{prefix}distal{index}"]


def add_barrett(spec: mujoco.MjSpec, prefix: str = "hand/", dims: BarrettDims = BARRETT) -> BarrettNames:
    """Add the hand (mocap target + welded free palm + fingers) to ``spec``'s world body.

    The hand starts at the world origin; set the mocap target pose (and the palm's free joint to the
    same pose) to place it. Collision geoms get ``contype = conaffinity = 0``: the scene declares
    explicit contact pairs (``catgrasp_jax.sim.setup``), so nothing collides unless a pair says so.

    Returns:
      The names of the joints, actuators, geoms and bodies it created.
    """
    grey, dark = [0.75, 0.75, 0.78, 1.0], [0.25, 0.25, 0.28, 1.0]
    palm = add_welded_palm(spec, prefix, dims.palm_mass, [2.5e-3, 2.5e-3, 2.0e-3])
    hx, hy, hz = dims.palm_half
    palm.add_geom(
        name=f"{prefix}palm_geom",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[hx, hy, hz],
        pos=[0.0, 0.0, -dims.palm_gap - hz],
        rgba=dark,
        friction=[dims.friction, 0.005, 0.0001],
    )
    palm.add_site(name=f"{prefix}palm_site", size=[0.005, 0, 0], rgba=[0, 1, 0, 1])

    spread_names, prox_names, dist_names, geoms, bodies = [], [], [], [f"{prefix}palm_geom"], [f"{prefix}palm"]
    out = np.array([0.0, 1.0, 0.0])  # fingers 1 and 2 point along +y at zero spread
    for index, (sx, sense) in enumerate([(dims.finger_mount_x, -1.0), (-dims.finger_mount_x, 1.0)], start=1):
        base = palm.add_body(
            name=f"{prefix}knuckle{index}",
            pos=[sx, 0.0, dims.mount_z],
            gravcomp=1.0,
            mass=0.5 * dims.link_mass,
            inertia=[1e-5, 1e-5, 1e-5],
        )
        base.explicitinertial = True
        base.add_joint(
            name=f"{prefix}spread{index}",
            type=mujoco.mjtJoint.mjJNT_HINGE,
            axis=[0.0, 0.0, sense],
            range=[0.0, dims.spread_max * _angle_unit(spec)],
            damping=dims.joint_damping,
            armature=dims.armature,
        )
        base.add_geom(
            name=f"{prefix}spread_link{index}",
            type=mujoco.mjtGeom.mjGEOM_CAPSULE,
            fromto=np.concatenate([[0, 0, 0], dims.spread_link * out]),
            size=[0.008, 0, 0],
            rgba=dark,
            contype=0,
            conaffinity=0,
            group=1,
        )
        spread_names.append(f"{prefix}spread{index}")
        p, d, g, b = _add_finger(spec, base, prefix, index, dims.spread_link * out, out, dims, grey)
        prox_names.append(p)
        dist_names.append(d)
        geoms += g
        bodies += [f"{prefix}knuckle{index}", *b]
    p, d, g, b = _add_finger(
        spec, palm, prefix, 3, np.array([0.0, dims.thumb_y, dims.mount_z]), np.array([0.0, -1.0, 0.0]), dims, grey
    )
    prox_names.append(p)
    dist_names.append(d)
    geoms += g
    bodies += b
    weld_palm(spec, prefix, dims.weld_solref)
    spec.add_equality(
        name=f"{prefix}spread_coupling",
        type=mujoco.mjtEq.mjEQ_JOINT,
        objtype=mujoco.mjtObj.mjOBJ_JOINT,
        name1=spread_names[1],
        name2=spread_names[0],
    ).data = np.array([0, 1, 0, 0, 0] + [0] * 7, dtype=float)
    actuators = [f"{prefix}spread"] + [f"{prefix}flex{i}" for i in (1, 2, 3)] + [f"{prefix}tip{i}" for i in (1, 2, 3)]
    joints = [spread_names[0], *prox_names, *dist_names]
    for name, joint, (kp, force, lower, upper) in zip(actuators, joints, servo_table(dims), strict=True):
        act = spec.add_actuator(name=name, target=joint, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_position(kp=float(kp), kv=0.0)
        act.ctrlrange = [float(lower), float(upper)]
        act.ctrllimited = True
        act.forcerange = [-float(force), float(force)]
        act.forcelimited = True

    return BarrettNames(
        prefix=prefix,
        target=f"{prefix}target",
        palm=f"{prefix}palm",
        free_joint=f"{prefix}root",
        joints=(spread_names[0], spread_names[1], *prox_names, *dist_names),
        actuators=tuple(actuators),
        collision_geoms=tuple(geoms),
        bodies=tuple(bodies),
        spread_joints=(spread_names[0], spread_names[1]),
        proximal_joints=tuple(prox_names),  # type: ignore[arg-type]
        distal_joints=tuple(dist_names),  # type: ignore[arg-type]
    )


def barrett_spec(dims: BarrettDims = BARRETT) -> tuple[mujoco.MjSpec, BarrettNames]:
    """A spec holding only the hand (no gravity on it: every body is gravity-compensated)."""
    spec = mujoco.MjSpec()
    spec.modelname = "barrett_bh8_282"
    names = add_barrett(spec, dims=dims)
    return spec, names
