"""What the trial, the planner and the robot output know of a hand: the ``Hand`` description.

A hand is a free palm body welded to a mocap target (the pose the planner plans), finger joints, and
position servos. The trial (``sim.trial``) never names a joint or an actuator; it asks the hand:

* ``add_to(spec, prefix)``: build it into an ``MjSpec`` (MJCF builder); returns its ``HandNames``:
  the finger joints in the order the description's arrays use (pre-shape joints first), the
  actuators (pre-shape actuators first, then the driven ones), collision geoms and bodies;
* the **pre-shape** DOFs, set before closing and held (the Barrett's spread; none for a
  parallel-jaw gripper): ``preshape_names``, ``preshape_range``;
* the **closing program**: one motor command ``m`` that ramps from 0 to ``close_max`` (GraspIt!'s
  autoGrasp: every DOF closes at constant speed until it stalls), and ``drive(m, shares)``: the
  driven actuators' targets, each finger getting its share of the command (0 keeps it open: the
  negative controls);
* ``open_joints(preshape)``: the finger joints' positions at placement (the open hand);
* ``lock(q)``: the driven actuators' targets once the hand has closed (drives that hold where they
  stalled: the Barrett's worm gears, a gripper's self-locking spindle);
* the palm frame: +z the approach, the origin on the palm's surface; ``palm_in_flange``: the palm
  frame in the flange frame of the arm it is mounted on (``arm.reach.Mount``); ``tcp``: the point
  between the fingertips at closure, in the palm frame (the robot output's TCP);
* ``pad_friction``: the hand-object friction its pads are simulated and scored with; ``force_limit``
  [N or N·m]: the driven servos' largest force (the robot output's force command).

Every method takes ``xp`` (``numpy`` or ``jax.numpy``) and broadcasts over leading axes, so that the
C MuJoCo path evaluates them over whole phases on NumPy arrays and MJX inside its scan.

A description is a frozen dataclass (hashable: it is static under ``jax.jit`` and keys the compiled
programs of ``TrialSetup.compiled``). ``hand.registry`` holds them by name.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

__all__ = ["Hand", "HandNames", "ParallelGripper", "add_welded_palm", "weld_palm"]


@dataclass(frozen=True)
class HandNames:
    """Names of the elements a hand's ``add_to`` created (all carry its prefix).

    Attributes:
      prefix: the prefix. target: the mocap body the palm is welded to. palm: the palm body.
      free_joint: the palm's free joint. joints: the finger joints, in the description's order
      (pre-shape joints first). actuators: pre-shape actuators first, then the driven ones.
      collision_geoms: every geom that touches the object or the table. bodies: every hand body.
    """

    prefix: str
    target: str
    palm: str
    free_joint: str
    joints: tuple[str, ...]
    actuators: tuple[str, ...]
    collision_geoms: tuple[str, ...]
    bodies: tuple[str, ...]


@dataclass(frozen=True)
class Hand(abc.ABC):
    """A hand's description (module docstring). Subclasses set the class attributes and implement
    the methods; the instance's fields are its dimensions (frozen, hashable)."""

    #: The registry name ("barrett", "franka", ...) and a line for the user.
    name: str = ""
    title: str = ""

    # -- structure --------------------------------------------------------------------------
    @property
    @abc.abstractmethod
    def fingers(self) -> int:
        """How many fingers share the closing command (the trial's ``fingers`` shares (N, fingers))."""

    @property
    @abc.abstractmethod
    def preshape_names(self) -> tuple[str, ...]:
        """The pre-shape DOFs by name (``("spread",)``; ``()`` for a gripper)."""

    @property
    @abc.abstractmethod
    def preshape_range(self) -> tuple[tuple[float, float], ...]:
        """Each pre-shape DOF's (lowest, highest) value [rad or m]."""

    @property
    @abc.abstractmethod
    def close_max(self) -> float:
        """The closing command's last value (the motor command ramps from 0 to it)."""

    @property
    @abc.abstractmethod
    def force_limit(self) -> float:
        """The driven servos' largest force [N for a gripper's fingers, N·m for a hinge's]."""

    @property
    @abc.abstractmethod
    def pad_friction(self) -> float:
        """Hand-object friction coefficient of its pads."""

    @property
    @abc.abstractmethod
    def palm_in_flange(self) -> np.ndarray:
        """(4, 4) the palm frame in the flange frame of the arm it is mounted on."""

    @property
    @abc.abstractmethod
    def tcp(self) -> np.ndarray:
        """(3,) the tool centre point in the palm frame [m]: between the fingertips at closure."""

    # -- model ------------------------------------------------------------------------------
    @abc.abstractmethod
    def add_to(self, spec: mujoco.MjSpec, prefix: str = "hand/") -> HandNames:
        """Build the hand into ``spec``'s world body (mocap target, welded free palm, fingers,
        servos); every collision geom with ``contype = conaffinity = 0`` (the scene pairs them)."""

    def spec(self) -> tuple[mujoco.MjSpec, HandNames]:
        """A spec holding only the hand."""
        spec = mujoco.MjSpec()
        spec.modelname = self.name or type(self).__name__
        return spec, self.add_to(spec)

    # -- the closing program ----------------------------------------------------------------
    @abc.abstractmethod
    def open_joints(self, preshape: Any, xp: Any = np) -> Any:
        """``preshape (..., P)`` -> the finger joints' positions at placement ``(..., J)``."""

    @abc.abstractmethod
    def drive(self, command: Any, shares: Any | None, xp: Any = np) -> Any:
        """The driven actuators' targets ``(..., D)`` for the motor command ``command (...)`` and each
        finger's share of it ``shares (..., fingers)`` (None: every finger closes)."""

    @abc.abstractmethod
    def lock(self, joints: Any, shares: Any | None = None, xp: Any = np) -> Any:
        """The driven actuators' targets ``(..., D)`` that hold the closed hand where its finger
        joints ``joints (..., J)`` stalled; a finger whose share ``shares (..., fingers)`` is 0 never
        closed and keeps its open target (None: every finger closed)."""

    @property
    @abc.abstractmethod
    def reach(self) -> float:
        """How far from the palm's origin the fingers sweep while closing [m] (the negative controls
        stand the hand this much plus 5 cm off the object)."""

    @property
    def finger_length(self) -> float:
        """How far a parallel gripper's fingertips stand ahead of its palm frame [m] (0 for other hands)."""
        return 0.0

    @property
    def half_stroke(self) -> float:
        """A parallel gripper's open pads' distance from its centre line [m] (0 for other hands)."""
        return 0.0

    @property
    @abc.abstractmethod
    def half_span(self) -> float:
        """The open hand's half width across the approach [m]."""

    @property
    def soft_pads(self) -> tuple[int, float] | None:
        """``(condim, torsional friction [m])`` of its pads' contacts with the object, or None: the
        physics' (``PhysicsConfig.hand_condim``, ``torsional_friction``). A parallel gripper's flat
        pads resist a turn about the line between them by torsional friction (a soft-finger
        contact), which condim 3 leaves out. The registered grippers keep condim 3: with condim 4
        (torsional friction 0.01 m) MJX and C MuJoCo agreed on 9 of 12 Franka Hand box probes (12 of
        12 at condim 3), MJX dropping grasps that C held."""
        return None

    @property
    def force_unit(self) -> str:
        """The unit of ``force_limit``: "N" (a gripper's fingers) or "N·m" (a hinge)."""
        return "N"

    def command(self, preshape: np.ndarray) -> dict:
        """What a robot sends its hand for a grasp at ``preshape (P,)``, JSON-ready: the pre-shape
        before the approach, then the closing command (the fingers stop where they meet the object)
        with its force limit."""
        return {
            "name": self.name,
            "fingers": self.fingers,
            **{k: float(v) for k, v in zip(self.preshape_names, np.atleast_1d(preshape), strict=False)},
            "close_command": self.close_max,
            "force_limit": self.force_limit,
            "force_unit": self.force_unit,
            "tcp_in_palm": [float(v) for v in self.tcp],
        }

    def preshape_controls(self, preshape: Any, xp: Any = np) -> Any:
        """The pre-shape actuators' targets ``(..., P)`` for ``preshape (..., P)`` (default: equal)."""
        return preshape

    # -- checks -----------------------------------------------------------------------------
    def check_preshape(self, preshape: np.ndarray) -> np.ndarray:
        """``preshape`` as ``(N, P)`` float64, or ``CatgraspInputError`` naming the allowed range. A
        hand with one pre-shape DOF takes ``(N,)`` or a scalar; one with none takes None or zeros."""
        from catgrasp_jax.errors import CatgraspInputError

        values = np.asarray(0.0 if preshape is None else preshape, dtype=np.float64)
        count = len(self.preshape_names)
        if count == 0:
            if np.any(values != 0.0):
                raise CatgraspInputError(f"the {self.name} hand has no pre-shape DOF (spread): pass 0 or None")
            return np.zeros(values.shape[:1] + (0,)) if values.ndim else np.zeros((1, 0))
        if count == 1 and values.ndim <= 1:
            values = values[..., None]
        for k, (lo, hi) in enumerate(self.preshape_range):
            v = values[..., k]
            if np.any((v < lo) | (v > hi)) or not np.all(np.isfinite(v)):
                raise CatgraspInputError(
                    f"{self.preshape_names[k]} must lie in [{lo:g}, {hi:g}]; got {np.min(v)}..{np.max(v)}"
                )
        return values


class ParallelGripper(Hand):
    """What every two-finger gripper shares: two fingers, no pre-shape DOF."""

    @property
    def fingers(self) -> int:
        return 2

    @property
    def preshape_names(self) -> tuple[str, ...]:
        return ()

    @property
    def preshape_range(self) -> tuple[tuple[float, float], ...]:
        return ()

    def command(self, preshape: np.ndarray) -> dict:
        """``Hand.command`` and the width a gripper's driver takes: open to ``open_width`` [m] (the
        full stroke) before the approach, then grasp (close until the pads stop on the object) at
        ``force_limit``."""
        return {**super().command(preshape), "open_width": round(2.0 * self.half_stroke, 6)}


def add_welded_palm(spec: mujoco.MjSpec, prefix: str, mass: float, inertia: list[float]) -> mujoco.MjsBody:
    """The mocap target and the free palm body (gravity-compensated, ``mass`` [kg], diagonal
    ``inertia`` [kg m^2]) every hand starts from; ``weld_palm`` ties them once the hand is built."""
    target = spec.worldbody.add_body(name=f"{prefix}target", mocap=True)
    target.add_site(name=f"{prefix}target_site", size=[0.004, 0, 0], rgba=[1, 0, 0, 0.5], group=4)
    palm = spec.worldbody.add_body(name=f"{prefix}palm", gravcomp=1.0, mass=mass)
    palm.inertia = inertia
    palm.explicitinertial = True
    palm.add_freejoint(name=f"{prefix}root")
    return palm


def weld_palm(spec: mujoco.MjSpec, prefix: str, solref: tuple[float, float]) -> None:
    """Finish a hand: its geoms out of MuJoCo's default collision (``contype = conaffinity = 0``: the
    scene pairs them) and the palm welded to its mocap target (time constant, damping ratio)."""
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
        solref=list(solref),
    )
    weld.data = np.array([0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 1, 0], dtype=float)  # anchor, relpose (identity), torquescale
