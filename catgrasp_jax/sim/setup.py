"""Grasp setup assembly: table plane, one object resting on it, a hand (default the Barrett), contact pairs.

Physics settings and why (tuned on the default mugs' top and side grasps; the feasibility
prototype of docs/design.md found the same):

* ``timestep`` 2 ms, ``implicitfast`` integrator: stable with stiff position servos and the 10 ms weld.
* friction as stiff as contact: pyramidal cones, condim 3, ``impratio`` 10. MuJoCo's friction is a
  soft constraint whose impedance equals the normal one's at ``impratio`` 1, and a soft friction row
  gives way in proportion to the load it carries: a grasp well inside its friction cone creeps. At 1,
  mugs held from the top slid 1-2 cm down through a 30-50 N squeeze under their own weight and dropped
  at the doubled load of the -z disturbance (a real rubber pad does not creep so). Measured on four
  novel mugs, three bottles and three hammers, 12 sampled poses per task, each on the generator's
  shape and on its own imported mesh (C MuJoCo, Newton 5 and 5): mug top success 0.27 / 0.15 (generator / mesh) at
  1, 0.42 / 0.25 at 3, 0.62 / 0.58 at 10; handle 0.15 / 0.04 -> 0.33 / 0.31; side 0.52 / 0.48 ->
  0.65 / 0.71; bottles 0.86 / 0.92 -> 0.89 / 0.94; hammers 0.86 / 0.89 -> 0.86 / 0.83; the two
  shapes' outcome agreement rose from 0.88-0.96 to 0.94-0.96 on the mug tasks. Elliptic cones with
  ``impratio`` 10 gave NaN accelerations in MJX and cost 4.5x per step, so the cones stay pyramidal
  (MJX and MJX-Warp scale a pyramid's friction rows by ``1 / impratio`` as C MuJoCo does).
* Newton solver, 10 iterations, 10 line-search iterations. The stiffer friction needs them: on the 32
  probe poses of two test mugs the C verdicts at 5 and 5 iterations matched those at 10 and 10 on 0.94
  (1.00 at ``impratio`` 1), 10 and 20 matched on 1.00, and MJX (float32) matched C on 0.84 at 5 and 5
  but 1.00 at 10 and 10. MJX runs every iteration of every trial, so a trial costs it about twice the
  5-iteration one; C MuJoCo's Newton stops once converged. Coarser timesteps soften the stiff hand
  contacts below (their 5 ms time constant is clamped to two timesteps) and change verdicts, so 2 ms
  stays. ``benchmarks/bench_trial_variants.py`` measures such variants (``benchmarks/README.md``; its
  figures were taken at ``impratio`` 1).
* hand-object contacts: ``solref`` (0.005 s, 1.0), four times stiffer than MuJoCo's default (0.02 s;
  timeconst 2.5 timesteps, inside MuJoCo's rule of at least two). With the default the fingers sank
  5-8 mm into the 5 mm wall capsules under their squeeze and the soft friction let a mug creep out of a
  top grasp in the disturbances (mug top 0.26 -> 0.81 success with the stiffer contact, the same poses).
  condim 4 (torsional friction) was measured against condim 3 on 56 poses per mug task: no gain
  (top 0.73 vs 0.77, side 0.41 vs 0.39, handle 0.36 vs 0.36), so condim 3 stays.
* friction: hand-object the hand's pad friction (``Hand.pad_friction``: 1.0 for every hand here, rubber
  finger pads on ceramic/plastic, GraspIt's rubber-plastic value) unless ``PhysicsConfig.hand_friction``
  sets another; the epsilon's friction cones use the same (``TrialSetup.hand_friction``);
  object-table and hand-table 0.5 (a wooden or laminate table).
* tools (hammer, knife) lie on a narrow rest, not on the table: the table plane is ``TOOL_REST_HEIGHT``
  (0.15 m) below the object frame's z = 0 (``PhysicsConfig.table_z``). A Barrett cannot close on a
  2 cm knife handle lying flat on a table (its fingertips meet the table first: no stable grasp among
  hundreds of samples), and the paper's GraspIt! runs had no table under the tools (§5). The object is
  held by its weld until the fingers have closed, as on the table; if the grasp fails it falls past
  the rest to the table. The camera and the planner see the rest's top as the support plane (z = 0).
* contacts only through explicit ``<pair>`` elements (hand geoms x object geoms, object x table,
  hand x table): every geom has contype = conaffinity = 0, so MJX tests no other pair. The MJCF custom
  numerics ``max_geom_pairs`` and ``max_contact_points`` cap what MJX allocates (it reserves a slot for
  every candidate pair whether or not it touches); C MuJoCo ignores them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from catgrasp_jax.compiled import Compiled
from catgrasp_jax.errors import CatgraspInputError
from catgrasp_jax.hand.base import Hand, HandNames
from catgrasp_jax.hand.registry import get_hand
from catgrasp_jax.objects.base import GraspObject
from catgrasp_jax.physics import PhysicsConfig, describe_physics

__all__ = [
    "TOOL_REST_HEIGHT",
    "PhysicsConfig",
    "TrialSetup",
    "build_setup",
    "describe_physics",
    "pair_friction",
    "setup_spec",
    "table_height",
]


@dataclass(frozen=True)
class TrialSetup:
    """A compiled grasp setup and the indices the trial needs.

    Attributes:
      model: the C MuJoCo model (``mjx.put_model`` makes the MJX one).
      obj: the object in the setup.
      hand: the hand's description (``hand.base.Hand``): the trial reads its closing program, open
        pose, pre-shape and limits from it. names: its elements' names in the model.
      palm_qpos, object_qpos: first qpos address of the palm's and the object's free joints.
      object_body, palm_body, mocap: ids. anchor_mocap: mocap id of the object's anchor; hold_eq: the
        weld that holds the object at its anchor while the fingers close (GraspIt's static object).
      hand_geoms, object_geoms: geom ids. table_geom: id.
      finger_qpos: qpos addresses of the hand's finger joints (``names.joints``, the description's order).
      max_radius: the object's largest centre-of-mass-to-surface distance [m] (epsilon's torque scale).
      compiled: what the back ends compiled for this setup (jitted trials, open-hand shapes), built on
        first use and kept with it (``catgrasp_jax.compiled``).
    """

    model: mujoco.MjModel
    obj: GraspObject
    hand: Hand
    names: HandNames
    physics: PhysicsConfig
    palm_qpos: int
    object_qpos: int
    object_body: int
    palm_body: int
    mocap: int
    anchor_mocap: int
    hold_eq: int
    hand_geoms: np.ndarray
    object_geoms: np.ndarray
    table_geom: int
    finger_qpos: np.ndarray
    max_radius: float
    compiled: Compiled = field(default_factory=Compiled, init=False, compare=False, repr=False)

    @property
    def hand_friction(self) -> float:
        """The hand-object friction its contacts are simulated with and its epsilon is scored with."""
        return pair_friction(self.physics, self.hand)


def pair_friction(physics: PhysicsConfig, hand: Hand) -> float:
    """Hand-object friction: ``physics.hand_friction``, or the hand's pad friction where that is None."""
    return float(hand.pad_friction if physics.hand_friction is None else physics.hand_friction)


#: How far below the object frame's z = 0 the table lies under a tool on its rest [m].
TOOL_REST_HEIGHT = 0.15
_ON_A_REST = ("hammer", "knife")


def table_height(category: str, rest_height: float | None = None) -> float:
    """The table plane's height [m] in the setup of an object of ``category``: 0 (the object stands on
    it), or ``-TOOL_REST_HEIGHT`` for the tools, which lie on a rest (module docstring);
    ``rest_height`` [m] (an object's ``params["rest_height"]``: an imported object or a user's
    category states its own) replaces the category's rule."""
    if rest_height is not None:
        return -float(rest_height)
    return -TOOL_REST_HEIGHT if category in _ON_A_REST else 0.0


def _add_object(spec: mujoco.MjSpec, obj: GraspObject) -> list[str]:
    spec.worldbody.add_body(name="object/anchor", mocap=True)
    body = spec.worldbody.add_body(name="object", pos=[0.0, 0.0, 0.0])
    body.add_freejoint(name="object_root")
    body.mass = obj.mass
    body.ipos = obj.com
    i = obj.inertia
    body.fullinertia = [i[0, 0], i[1, 1], i[2, 2], i[0, 1], i[0, 2], i[1, 2]]
    body.explicitinertial = True
    names = []
    for k, prim in enumerate(obj.primitives):
        name = f"object/{k}"
        kwargs = dict(name=name, pos=prim.pos, quat=prim.quat, contype=0, conaffinity=0, rgba=[0.85, 0.55, 0.3, 1])
        if prim.type == "capsule":
            geom = body.add_geom(type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=[prim.size[0], prim.size[1], 0], **kwargs)
        elif prim.type == "box":
            geom = body.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=prim.size, **kwargs)
        elif prim.type == "mesh":
            mesh = spec.add_mesh(name=f"object_mesh_{k}", uservert=np.asarray(prim.vertices, dtype=float).ravel())
            geom = body.add_geom(type=mujoco.mjtGeom.mjGEOM_MESH, meshname=mesh.name, **kwargs)
        else:
            raise CatgraspInputError(f"unknown primitive type {prim.type!r}")
        geom.mass = 0.0
        names.append(name)
    hold = spec.add_equality(
        name="object/hold",
        type=mujoco.mjtEq.mjEQ_WELD,
        objtype=mujoco.mjtObj.mjOBJ_BODY,
        name1="object",
        name2="object/anchor",
        solref=[0.005, 1.0],
    )
    hold.data = np.array([0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 1, 0], dtype=float)
    return names


def setup_spec(
    obj: GraspObject, physics: PhysicsConfig = PhysicsConfig(), hand: Hand | str | None = None
) -> tuple[mujoco.MjSpec, HandNames, list[str]]:
    """The setup as an editable ``MjSpec`` (hand, object, table, pairs, options); ``hand``: a
    ``Hand`` or a registered hand's name (default: the Barrett)."""
    spec = mujoco.MjSpec()
    spec.modelname = f"grasp_{obj.name}"
    spec.compiler.degree = False
    opt = spec.option
    opt.timestep = physics.timestep
    opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    opt.solver = mujoco.mjtSolver.mjSOL_NEWTON
    opt.iterations = physics.iterations
    opt.ls_iterations = physics.ls_iterations
    opt.cone = mujoco.mjtCone.mjCONE_PYRAMIDAL
    opt.impratio = physics.impratio
    opt.gravity = [0.0, 0.0, -9.81]
    spec.add_numeric(name="max_geom_pairs", data=[float(physics.max_geom_pairs)])
    spec.add_numeric(name="max_contact_points", data=[float(physics.max_contact_points)])
    table_z = table_height(obj.category, obj.params.get("rest_height")) if physics.table_z is None else physics.table_z
    spec.worldbody.add_geom(
        name="table",
        pos=[0.0, 0.0, table_z],
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[physics.table_size, physics.table_size, 0.01],
        contype=0,
        conaffinity=0,
        rgba=[0.6, 0.6, 0.6, 1],
    )
    spec.worldbody.add_light(name="light", pos=[0, 0, 1.5], dir=[0, 0, -1])
    description = get_hand(hand)
    hand = description.add_to(spec)
    object_geoms = _add_object(spec, obj)
    mu_h, mu_t = pair_friction(physics, description), physics.table_friction
    condim, tors = description.soft_pads or (physics.hand_condim, physics.torsional_friction)
    for g in hand.collision_geoms:
        for o in object_geoms:
            spec.add_pair(
                geomname1=g,
                geomname2=o,
                condim=condim,
                friction=[mu_h, mu_h, tors, 0.0001, 0.0001],
                solref=list(physics.hand_solref),
                solimp=list(physics.hand_solimp),
            )
    for o in object_geoms:
        spec.add_pair(geomname1=o, geomname2="table", condim=3, friction=[mu_t, mu_t, 0.005, 0.0001, 0.0001])
    for g in hand.collision_geoms:
        spec.add_pair(geomname1=g, geomname2="table", condim=3, friction=[mu_t, mu_t, 0.005, 0.0001, 0.0001])
    return spec, hand, object_geoms


def build_setup(
    obj: GraspObject, physics: PhysicsConfig = PhysicsConfig(), hand: Hand | str | None = None
) -> TrialSetup:
    """Compile the grasp setup for ``obj`` (resting at the world origin, upright) with ``hand`` (a
    ``Hand`` or a registered hand's name; default: the Barrett)."""
    description = get_hand(hand)
    spec, hand, object_geoms = setup_spec(obj, physics, description)
    model = spec.compile()

    def jadr(name: str) -> int:
        return int(model.jnt_qposadr[model.joint(name).id])

    fingers = list(hand.joints)
    return TrialSetup(
        model=model,
        obj=obj,
        hand=description,
        names=hand,
        physics=physics,
        palm_qpos=jadr(hand.free_joint),
        object_qpos=jadr("object_root"),
        object_body=int(model.body("object").id),
        palm_body=int(model.body(hand.palm).id),
        mocap=int(model.body_mocapid[model.body(hand.target).id]),
        anchor_mocap=int(model.body_mocapid[model.body("object/anchor").id]),
        hold_eq=int(model.equality("object/hold").id),
        hand_geoms=np.array([model.geom(g).id for g in hand.collision_geoms]),
        object_geoms=np.array([model.geom(g).id for g in object_geoms]),
        table_geom=int(model.geom("table").id),
        finger_qpos=np.array([jadr(j) for j in fingers]),
        max_radius=obj.max_radius,
    )
