"""The Robotiq 2F-85: two underactuated linkage fingers, parallel (pinch) and encompassing grasps.

Numbers, from Robotiq's 2F-85 instruction manual (specifications): stroke 85 mm, grip force 20-235 N,
mass 0.925 kg. The finger's proportions (a proximal phalanx of 66.6 mm from its base hinge, 13 mm
off the centre line, 61 mm above the coupling, rising 34 deg outward when open; a pad 22 mm wide
hanging 19 mm inward from the phalanx's tip) are read off MuJoCo Menagerie's model of the gripper;
the collision geometry is this project's: a box housing, a capsule per phalanx, a box per pad.

The real finger is a four-bar linkage: the actuated driver and the sprung proximal link move
together while nothing touches (the pad stays parallel to the palm as it closes: the parallel or
pinch mode); when the proximal phalanx meets the object first, the driver goes on, the spring
yields and the pad curls in around the object (the encompassing mode). The model here is serial,
two hinges per finger (proximal ``p`` and the pad's ``d``, relative), and reproduces both modes with
two servos per finger, each a force-limited position servo:

* the proximal servo drives ``p`` to the motor command ``m`` (0-0.8 rad) with the weaker force (the
  spring link's);
* a servo on the fixed tendon ``d + (1 + k) p`` drives it to ``k m`` (``k`` = ``curl``): while ``p``
  follows ``m`` the pad's angle is ``d = -p`` (parallel); once ``p`` stalls at ``s``, ``d = -s + k (m - s)``:
  the pad curls in by ``k`` times the command the stalled phalanx misses (encompassing);
* a limited fixed tendon ``p + d >= 0`` is the linkage's stop: the pad never turns outward past
  parallel. Without it the squeeze on a wide body (a 63-79 mm bottle) turned the pads 0.2 rad
  outward about their hinges (the contact force above the hinge beat the curl servo), the pads
  opened into a V toward the fingertips and pressed the object out of the hand: bottle side grasps
  held 0.00 of 304 sampled poses, 0.23 with the stop (mug top 0.93 -> 0.94, handle 0.41 -> 0.44;
  ``python benchmarks/bench_hand.py --hand robotiq_2f85``).

Frames: the palm frame on the coupling's face at the fingers' base plane between the fingers, +z
the approach, the fingers closing along its y; ``palm_in_flange`` puts it on the flange (the
coupling's thickness, 11 mm, is counted in the housing); the TCP 95 mm ahead of the palm frame,
between the pads where they meet a thin object (the pads rise 27 mm as they close). After closing,
the drive holds (the motor's worm gear does not back-drive): ``lock`` moves each target to where its
joint or tendon stalled plus its servo's force over its gain.
"""

from catgrasp_jax.hand.robotiq_2f85.build import ROBOTIQ_2F85, Robotiq2F85, Robotiq2F85Dims, add_robotiq_2f85

__all__ = ["ROBOTIQ_2F85", "Robotiq2F85", "Robotiq2F85Dims", "add_robotiq_2f85"]
