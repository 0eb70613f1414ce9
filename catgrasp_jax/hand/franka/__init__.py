"""The Franka Hand (Panda / FR3 gripper): two parallel fingers, one servo each, no pre-shape.

Numbers, from Franka Robotics' "Robot and interface specifications" (Franka Hand): travel 80 mm (each
finger 0-40 mm from the centre line), grasping force 70 N continuous and 140 N peak, mass 0.73 kg,
the fingers' mounting plane 58.4 mm and the TCP (between the fingertip pads) 103.4 mm from the
flange. The geometry is this project's, boxes only (MJX collides boxes with boxes, capsules, meshes
and planes): the housing a 60 x 200 mm box below the mounting plane, each finger a 19 x 15 x 54 mm
box whose inner face is its pad.

Frames. The palm frame (the pose planned) lies on the mounting plane between the fingers, +z the
approach, the fingers closing along its y axis; ``palm_in_flange`` is 58.4 mm along the flange's z,
so the TCP is 45 mm out along the approach in the palm frame.

Actuation. The real hand couples its fingers through one motor and rack, and its robot complies at
the wrist under an impedance controller; the trial holds the palm welded to its target and the
object still while the hand closes (``sim.trial``), so coupled fingers would stop at the first pad
that meets an off-centre object. Here each finger has its own force-limited position servo (the
fingers meet the object from both sides, as a compliant wrist lets them): the joint is the finger's
opening (Franka's convention: 0 closed, 0.04 m open); the closing command ``m`` (0-70 mm) drives both
targets from 40 mm down to -30 mm, past closed, so that each servo is saturated at its force limit
(70 N) once its pad meets the object; after closing, the self-locking spindle holds: the target
moves to the stalled opening minus the servo's force limit over its gain (``lock``).
"""

from catgrasp_jax.hand.franka.build import FRANKA, FrankaDims, FrankaHand, add_franka

__all__ = ["FRANKA", "FrankaDims", "FrankaHand", "add_franka"]
