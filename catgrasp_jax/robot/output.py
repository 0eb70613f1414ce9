"""What a robot executes: base-frame poses shaped like ROS ``geometry_msgs/PoseStamped``, the hand
command, and the plan's verdict.

From a table-frame ``planner.Plan`` and the ``Observation`` that made its cloud:

* ``grasp``: the palm pose in the base frame, ``table_to_base @ X`` (NumPy float64);
* ``pre_grasp``: ``approach_distance`` (default 0.10 m) back along the palm's +z (the approach
  direction), the same orientation: move there first, then straight in;
* ``lift``: the grasp raised ``lift_height`` (default the validation trial's 0.10 m) along the
  table's normal: where the trial carried the object;
* ``tcp``: the hand's tool centre point at the grasp (``Hand.tcp`` in the palm frame), for
  controllers that command the TCP rather than the palm;
* the hand's command (``Hand.command``; the model's hand): the pre-shape before the approach (the
  Barrett BH8-282's spread [rad]), then the closing command (the Barrett: 144 deg on each proximal
  joint; the fingers stop where they meet the object, as the breakaway does) with its force limit;
  a gripper's opens to ``open_width`` [m] first, then grasps at its force limit.

The JSON mirrors ``PoseStamped`` field names (``header.frame_id``, ``pose.position.{x,y,z}``,
``pose.orientation.{x,y,z,w}``) with no dependency on ROS; every pose also carries its 4x4 matrix.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from catgrasp_jax.arm.reach import ArmPath, Mount, arm_path
from catgrasp_jax.geometry import matrix_to_quaternion, pose_to_matrix
from catgrasp_jax.hand.base import Hand
from catgrasp_jax.hand.registry import get_hand
from catgrasp_jax.planner import Plan
from catgrasp_jax.robot.observation import Observation
from catgrasp_jax.sim.trial import TrialConfig

__all__ = ["APPROACH_DISTANCE", "RobotGrasp", "StampedPose", "robot_grasp"]

#: Default pre-grasp distance [m] back along the approach.
APPROACH_DISTANCE = 0.10


@dataclass(frozen=True)
class StampedPose:
    """A pose ``matrix`` (4, 4) [m] in ``frame_id``."""

    frame_id: str
    matrix: np.ndarray

    @property
    def position(self) -> np.ndarray:
        return self.matrix[:3, 3]

    @property
    def quaternion(self) -> np.ndarray:
        """[x, y, z, w], w >= 0."""
        return matrix_to_quaternion(self.matrix[:3, :3], np)

    def to_json(self) -> dict:
        """``geometry_msgs/PoseStamped`` field names, plus ``matrix`` (row-major 4x4)."""
        p, q = self.position, self.quaternion
        return {
            "header": {"frame_id": self.frame_id},
            "pose": {
                "position": {"x": float(p[0]), "y": float(p[1]), "z": float(p[2])},
                "orientation": {"x": float(q[0]), "y": float(q[1]), "z": float(q[2]), "w": float(q[3])},
            },
            "matrix": [[float(v) for v in row] for row in self.matrix],
        }


@dataclass
class RobotGrasp:
    """A plan in the robot's base frame.

    Attributes:
      status: "ok" or "refused" (``planner.Plan.status``); reason: why refused ("" when ok). The
        plan's ``warning`` (a membership in the band below the threshold) is in ``to_json``.
      grasp, pre_grasp, lift: base-frame palm poses (None when refused).
      spread: the pre-shape (the Barrett's finger spread [rad]; 0 for a gripper); close_command: the
        hand's closing command (the Barrett: each finger's proximal target [rad]); close_torque: its
        force limit (``hand.force_unit``). hand: the hand (``hand.base.Hand``). expected_stability:
        the chosen candidate's (NaN if not validated); expected_success: the calibrated chance that it
        holds (``planner.Plan``).
        table_to_base: (4, 4). plan: the table-frame ``Plan``. timings: seconds per stage.
      observation: the view it was planned from (``robot.observation.Observation``).
      mount: the arm and hand mounting (``arm.reach.Mount``) or None; arm: the arm's joint
        configurations for the three poses (``arm.reach.ArmPath``; None without an arm or when refused).
    """

    status: str
    reason: str
    grasp: StampedPose | None
    pre_grasp: StampedPose | None
    lift: StampedPose | None
    spread: float
    close_command: float
    close_torque: float
    expected_stability: float
    expected_success: float
    table_to_base: np.ndarray
    plan: Plan
    timings: dict[str, float] = field(default_factory=dict)
    observation: Observation | None = None
    mount: Mount | None = None
    arm: ArmPath | None = None
    hand: Hand = field(default_factory=lambda: get_hand(None))

    @property
    def tcp(self) -> StampedPose | None:
        """The hand's tool centre point at the grasp: ``grasp`` moved by ``hand.tcp`` in the palm frame
        (the pose a controller that commands its TCP goes to; None when refused)."""
        if self.grasp is None:
            return None
        matrix = self.grasp.matrix.copy()
        matrix[:3, 3] = self.grasp.matrix[:3, :3] @ np.asarray(self.hand.tcp, dtype=float) + self.grasp.matrix[:3, 3]
        return StampedPose(self.grasp.frame_id, matrix)

    def to_json(self) -> dict:
        """The answer of ``POST /plan`` and ``catgrasp plan --json`` on robot inputs."""
        stability = self.expected_stability
        out = {
            "status": self.status,
            "reason": self.reason,
            "warning": self.plan.warning,
            "task": self.plan.task,
            "rule": self.plan.rule,
            "expected_stability": None if np.isnan(stability) else float(stability),
            "expected_success": None if np.isnan(self.expected_success) else float(self.expected_success),
            "spread": float(self.spread),
            "hand": self.hand.command(np.array([self.spread])),
            "table_to_base": [[float(v) for v in row] for row in self.table_to_base],
            "table_frame_pose": [float(x) for x in self.plan.pose],
            "timings": {k: round(float(v), 4) for k, v in self.timings.items()},
        }
        for name in ("grasp", "pre_grasp", "lift", "tcp"):
            pose = getattr(self, name)
            if pose is not None:
                out[name] = pose.to_json()
        if self.arm is not None and self.mount is not None:
            out["arm"] = self.arm.to_json(self.mount)
        out["plan"] = self.plan.to_json()
        return out


def robot_grasp(
    plan: Plan,
    observation: Observation,
    approach_distance: float = APPROACH_DISTANCE,
    lift_height: float | None = None,
    frame_id: str = "base",
    timings: dict[str, float] | None = None,
    mount: Mount | None = None,
    cloud_base: np.ndarray | None = None,
    hand: Hand | str | None = None,
) -> RobotGrasp:
    """The base-frame ``RobotGrasp`` of a table-frame ``plan`` of ``observation``'s cloud; with a
    ``mount``, the arm's configurations (``arm.reach.arm_path``: the links checked against the table
    and ``cloud_base``, the object's points in the base frame), and a refusal when they are blocked;
    ``hand``: the model's hand (default the Barrett), whose command the answer carries."""
    hand = get_hand(hand)
    lift_height = TrialConfig().lift_height if lift_height is None else float(lift_height)
    table_to_base = np.asarray(observation.table_to_base, dtype=np.float64)
    grasp = table_to_base @ pose_to_matrix(np.asarray(plan.pose, dtype=np.float64), np)
    back = np.eye(4)
    back[2, 3] = -float(approach_distance)
    pre = grasp @ back
    lift = grasp.copy()
    lift[:3, 3] += lift_height * table_to_base[:3, 2]
    ok = plan.status == "ok"
    status, reason, path = plan.status, plan.reason, None
    if ok and mount is not None:
        path = arm_path(mount, {"pre_grasp": pre, "grasp": grasp, "lift": lift}, None, table_to_base, cloud_base)
        if not path.ok:
            ok, status, reason = False, "refused", path.reason
    poses = [StampedPose(frame_id, m) if ok else None for m in (grasp, pre, lift)]
    return RobotGrasp(
        status=status,
        reason=reason,
        grasp=poses[0],
        pre_grasp=poses[1],
        lift=poses[2],
        spread=float(plan.spread),
        close_command=float(hand.close_max),
        close_torque=float(hand.force_limit),
        expected_stability=float(plan.candidate.stability),
        expected_success=float(plan.expected_success),
        table_to_base=table_to_base,
        plan=plan,
        timings={**observation.timings, **plan.timings, **(timings or {})},
        observation=observation,
        mount=mount,
        arm=path if ok else None,
        hand=hand,
    )
