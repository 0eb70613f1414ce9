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

from catgrasp_jax.hand.barrett.build import BarrettNames, add_barrett, barrett_spec
from catgrasp_jax.hand.barrett.dims import BARRETT, BarrettDims, coupled_distal, servo_table
from catgrasp_jax.hand.barrett.hand import BarrettHand

__all__ = [
    "BARRETT",
    "BarrettDims",
    "BarrettHand",
    "BarrettNames",
    "add_barrett",
    "barrett_spec",
    "coupled_distal",
    "servo_table",
]
