"""Barrett BH8-282 hand, built programmatically with ``mujoco.MjSpec``.

Dimensions follow GraspIt!'s Barrett model (docs/design.md, "The hand"), in metres:

* fingers 1 and 2 have their spread axes at x = +0.025 and x = -0.025, z = -0.001 in the palm frame;
  a 0.050 m link runs from each spread axis to the knuckle; finger 3 (the thumb) has its knuckle at
  y = -0.050 and no spread;
* every finger has a proximal link of 0.070 m (flexion 0-144 deg, mounted 5 deg raised) and a distal
  link of 0.055 m coupled to it: theta_distal = theta_proximal / 3 + 40 deg (an equality constraint);
* spread 0-180 deg: fingers 1 and 2 turn in opposite senses about the palm normal. At 0 they lie side
  by side opposite the thumb (cylindrical grasp), at 90 deg they face each other across x (T shape),
  at 180 deg they sit beside the thumb (hook).

Frames. The palm frame (the pose ``X`` everything in this project plans) has its origin at the palm
centre on the finger-mount plane, +z is the approach direction, and flexion turns each finger from
lying flat in the palm plane (pointing radially out) toward +z and over the palm. The palm plate is a
box whose face is 1 cm below the origin, so that the open fingers clear it.

Actuation: the BH8-282 drives each finger with one motor through two worm gears (Barrett's
"BH8-280/282 kinematics, joint ranges, conversion factors" page): motor to proximal joint 125:1, motor to
distal joint 93.75:1, the proximal worm coupled to the motor pinion by the TorqueSwitch, a friction
clutch (Belleville washers) that disengages when the inner link is stopped: the inner link then stays
where it is (its worm does not back-drive) while the fingertip keeps closing. GraspIt!'s Barrett model
(the paper's simulator) models the same in its ``BreakAwayDOF``: every joint follows the DOF (motor)
value by its static ratio until it is stopped, then stays. Here:

* one motor command per finger, ``m`` (GraspIt!'s DOF value, 0-144 deg), drives two force-limited
  position servos: the proximal joint to ``m`` and the distal joint to ``m / 3 + 40 deg``
  (``coupled_distal``). Unobstructed, the finger moves exactly as the coupled kinematics; when the
  proximal link meets the object its servo stalls at the breakaway torque while the distal one goes on
  (breakaway); when the fingertip meets it first, the tip stalls and the inner link goes on, as
  GraspIt!'s joints stop one by one;
* the distal drive's torque limit is ``distal_factor`` = 0.75 of the proximal's: the same motor torque
  through the 93.75:1 instead of the 125:1 worm;
* worm drives hold: once the hand has closed, the trial moves every servo's target to where its joint
  stalled plus the servo's own limit over its gain (``trial.lock_targets``), so the finger keeps its
  squeeze but does not chase an object that slides (a servo aimed at 144 deg is a pure torque source);
* the spread is worm-driven too (it never gives way to a grasped object): a stiff servo with a torque
  limit well above anything a held object exerts.

The three fingers are alike, as on the BH8-282, whose three finger assemblies are identical
(``thumb_factor`` 1). GraspIt!'s model gives the thumb's DOF twice the ``maxEffort`` of the others,
and the feasibility prototype (docs/design.md) needed a thumb of twice the torque with servos aimed
at 144 deg throughout and no breakaway; with the drives above a strong thumb hooks over a mug's rim
and shoves it out of the other two fingers (measured:
mug top grasps held 0.48 of the time with equal fingers, 0.26 with the thumb at twice). The second
spread joint follows the first through an equality constraint.

Numbers and where they come from. Link lengths, joint ranges, the coupling and the mounts: GraspIt!'s
Barrett model (docs/design.md). The proximal drive's 3.5 N·m torque limit (about 35 N at a 10 cm lever)
and the 15 N·m/rad gains are this project's, chosen with ``benchmarks/bench_hand.py`` (2.5 N·m held
0.39 of mug side grasps, 3.5 N·m 0.62, on 56 poses each); the distal limit is 0.75 of it (gear
ratios above). The palm face lies 2 mm below the finger-mount plane (the palm frame sits on the palm's
surface, as in GraspIt!, whose palm contact lies at z = 0; a 10 mm gap left side grasps caged by the
fingertips alone).

Base: the palm is a free body tied by a stiff weld (solref 0.01) to a mocap body, with gravity
compensation on every hand body. Setting the mocap pose moves the hand to any 6-DOF pose and lifts it;
a purely kinematic (mocap) palm made every grasp slip (friction saw no slip velocity), this does not.

Collision geometry is one box (palm) and six capsules (proximal and distal links) only: MJX has no
cylinder-box or cylinder-mesh collision. The 50 mm spread links are visual only (they sit over the
palm and never reach an object before the palm does).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from catgrasp_jax.geometry import axis_angle_to_quaternion

__all__ = ["BARRETT", "BarrettDims", "HandNames", "add_barrett", "barrett_spec", "coupled_distal", "servo_table"]


@dataclass(frozen=True)
class BarrettDims:
    """Geometry, masses and servo settings of the hand (SI units: m, kg, N·m, rad)."""

    finger_mount_x: float = 0.025
    mount_z: float = -0.001
    spread_link: float = 0.050
    thumb_y: float = -0.050
    proximal: float = 0.070
    distal: float = 0.055
    proximal_offset: float = np.deg2rad(5.0)
    distal_offset: float = np.deg2rad(40.0)
    distal_ratio: float = 1.0 / 3.0
    flex_max: float = np.deg2rad(144.0)
    spread_max: float = np.pi
    proximal_radius: float = 0.0095
    distal_radius: float = 0.0085
    palm_half: tuple[float, float, float] = (0.045, 0.045, 0.035)
    palm_gap: float = 0.002
    palm_mass: float = 0.80
    link_mass: float = 0.08
    # Servos: position gain [N·m/rad], torque limit [N·m], joint damping [N·m·s/rad].
    flex_kp: float = 15.0
    flex_force: float = 3.5
    distal_kp: float = 15.0
    distal_factor: float = 0.75  # the distal drive's torque / the proximal's: 93.75:1 against 125:1
    thumb_factor: float = 1.0
    spread_kp: float = 40.0
    spread_force: float = 10.0
    joint_damping: float = 0.05
    armature: float = 0.002
    # Weld of the palm to its mocap target: time constant [s] and damping ratio.
    weld_solref: tuple[float, float] = (0.01, 1.0)
    friction: float = 1.0


BARRETT = BarrettDims()


@dataclass(frozen=True)
class HandNames:
    """Names of the elements ``add_barrett`` created (all carry its prefix)."""

    prefix: str
    target: str
    palm: str
    free_joint: str
    spread_joints: tuple[str, str]
    proximal_joints: tuple[str, str, str]
    distal_joints: tuple[str, str, str]
    actuators: tuple[str, ...]
    collision_geoms: tuple[str, ...]
    bodies: tuple[str, ...]


def coupled_distal(proximal, dims: BarrettDims = BARRETT):
    """Distal joint angle [rad] for a proximal flexion [rad]: ``theta3 = theta2 / 3 + 40 deg`` (floats,
    NumPy or JAX arrays alike)."""
    return dims.distal_offset + dims.distal_ratio * proximal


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


def servo_table(dims: BarrettDims = BARRETT) -> np.ndarray:
    """(7, 4) rows [gain N·m/rad, torque limit N·m, lowest target rad, highest target rad] of the
    actuators in ``HandNames.actuators`` order: spread, flex 1-3 (proximal), tip 1-3 (distal)."""
    rows = [[dims.spread_kp, dims.spread_force, 0.0, dims.spread_max]]
    for finger in (1, 2, 3):
        f = dims.thumb_factor if finger == 3 else 1.0
        rows.append([f * dims.flex_kp, f * dims.flex_force, 0.0, dims.flex_max])
    for finger in (1, 2, 3):
        f = dims.thumb_factor if finger == 3 else 1.0
        top = float(coupled_distal(dims.flex_max, dims))
        rows.append([f * dims.distal_kp, f * dims.distal_factor * dims.flex_force, dims.distal_offset, top])
    return np.asarray(rows, dtype=float)


def add_barrett(spec: mujoco.MjSpec, prefix: str = "hand/", dims: BarrettDims = BARRETT) -> HandNames:
    """Add the hand (mocap target + welded free palm + fingers) to ``spec``'s world body.

    The hand starts at the world origin; set the mocap target pose (and the palm's free joint to the
    same pose) to place it. Collision geoms get ``contype = conaffinity = 0``: the scene declares
    explicit contact pairs (``catgrasp_jax.sim.setup``), so nothing collides unless a pair says so.

    Returns:
      The names of the joints, actuators, geoms and bodies it created.
    """
    grey, dark = [0.75, 0.75, 0.78, 1.0], [0.25, 0.25, 0.28, 1.0]
    target = spec.worldbody.add_body(name=f"{prefix}target", mocap=True)
    target.add_site(name=f"{prefix}target_site", size=[0.004, 0, 0], rgba=[1, 0, 0, 0.5], group=4)
    palm = spec.worldbody.add_body(name=f"{prefix}palm", gravcomp=1.0, mass=dims.palm_mass)
    palm.inertia = [2.5e-3, 2.5e-3, 2.0e-3]
    palm.explicitinertial = True
    palm.add_freejoint(name=f"{prefix}root")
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
    for geom in spec.geoms:
        if geom.name.startswith(prefix):
            geom.contype = 0
            geom.conaffinity = 0

    weld = spec.add_equality(
        name=f"{prefix}weld",
        type=mujoco.mjtEq.mjEQ_WELD,
        objtype=mujoco.mjtObj.mjOBJ_BODY,
        name1=f"{prefix}palm",
        name2=f"{prefix}target",
        solref=list(dims.weld_solref),
    )
    weld.data = np.array([0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 1, 0], dtype=float)  # anchor, relpose (identity), torquescale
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

    return HandNames(
        prefix=prefix,
        target=f"{prefix}target",
        palm=f"{prefix}palm",
        free_joint=f"{prefix}root",
        spread_joints=(spread_names[0], spread_names[1]),
        proximal_joints=tuple(prox_names),  # type: ignore[arg-type]
        distal_joints=tuple(dist_names),  # type: ignore[arg-type]
        actuators=tuple(actuators),  # type: ignore[arg-type]
        collision_geoms=tuple(geoms),
        bodies=tuple(bodies),
    )


def barrett_spec(dims: BarrettDims = BARRETT) -> tuple[mujoco.MjSpec, HandNames]:
    """A spec holding only the hand (no gravity on it: every body is gravity-compensated)."""
    spec = mujoco.MjSpec()
    spec.modelname = "barrett_bh8_282"
    names = add_barrett(spec, dims=dims)
    return spec, names
