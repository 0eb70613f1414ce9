"""Plan from what a robot has: a depth image (or a camera-frame cloud) and the camera's pose.

``plan_robot(model, task, camera_to_base, depth=..., intrinsics=...)`` (or ``cloud=...``) is
``robot.observation`` (table plane, segmentation, table frame), then ``planner.plan`` on the object's
table-frame cloud with the workspace mapped into the table frame and the approach path checked, then
``robot.output.robot_grasp`` (base-frame poses). The planner itself is unchanged: the base-frame grasp
is the table-frame plan mapped through ``table_to_base``.
"""

from __future__ import annotations

import time

import numpy as np

from catgrasp_jax.arm import get_arm
from catgrasp_jax.arm.reach import ArmLimits, Mount, reach_refusal
from catgrasp_jax.category_model import CategoryModel
from catgrasp_jax.errors import CatgraspInputError
from catgrasp_jax.geometry import inverse
from catgrasp_jax.hand.registry import get_hand
from catgrasp_jax.perception.depth import Intrinsics
from catgrasp_jax.planner import PlannerConfig, plan
from catgrasp_jax.robot.observation import Observation, observe_cloud, observe_depth
from catgrasp_jax.robot.output import APPROACH_DISTANCE, RobotGrasp, robot_grasp
from catgrasp_jax.sim.trial import TrialConfig
from catgrasp_jax.workspace import Workspace

__all__ = ["MAX_APPROACH_DISTANCE", "observe", "plan_robot"]

#: The longest pre-grasp distance [m] accepted.
MAX_APPROACH_DISTANCE = 0.5


def observe(
    camera_to_base: np.ndarray,
    depth: np.ndarray | None = None,
    intrinsics: Intrinsics | None = None,
    cloud: np.ndarray | None = None,
    near: np.ndarray | None = None,
    seed: int = 0,
) -> Observation:
    """``observe_depth`` or ``observe_cloud``, whichever input is given (exactly one)."""
    if (depth is None) == (cloud is None):
        raise CatgraspInputError("give either a depth image (with intrinsics) or a camera-frame cloud, not both")
    if depth is not None:
        if intrinsics is None:
            raise CatgraspInputError("a depth image needs the camera's intrinsics (fx, fy, cx, cy)")
        return observe_depth(depth, intrinsics, camera_to_base, near=near, seed=seed)
    return observe_cloud(cloud, camera_to_base, near=near, seed=seed)


def plan_robot(
    model: CategoryModel,
    task: str,
    camera_to_base: np.ndarray,
    *,
    depth: np.ndarray | None = None,
    intrinsics: Intrinsics | None = None,
    cloud: np.ndarray | None = None,
    workspace: Workspace | None = None,
    approach_distance: float = APPROACH_DISTANCE,
    near: np.ndarray | None = None,
    frame_id: str = "base",
    config: PlannerConfig | None = None,
    seed: int = 0,
    arm: Mount | str | None = None,
    **changes,
) -> RobotGrasp:
    """A base-frame grasp of ``task`` for the object on the table in the view (module docstring).

    Args:
      model: the category model; task: one of its tasks.
      camera_to_base: (4, 4) camera-frame points -> base frame [m] (``robot.frames.parse_transform``).
      depth, intrinsics: a depth image (H, W) in units of ``intrinsics.depth_scale``; or
      cloud: (N, 3) camera-frame points [m] with the table in them.
      workspace: limits in the base frame (``Workspace.make``), or None.
      approach_distance: pre-grasp distance [m] back along the approach, also the length of the path
        whose open-hand collisions are checked.
      near: (3,) base-frame point: plan for the object nearest it (default: the largest).
      arm: the arm whose base is the robot base (``arm.reach.Mount``, or a registered arm's name with
        the BH8-282 on its flange), or None: an object beyond its reach is refused before planning;
        its reach shell enters the solver (``optimize.reach_penalty``), its IK checks every
        candidate's pre-grasp, grasp and lift, and the answer carries the joint configurations.
      config, changes: ``PlannerConfig`` and its field overrides, as for ``planner.plan``; here
        ``lazy_validation`` defaults to True (the same choice in fewer trials: a robot waits for it).

    Raises:
      CatgraspInputError: bad inputs, no table, no object, an object cut by the image border, and
        everything ``planner.plan`` refuses. A plan that finds nothing stable and reachable is not an
        error: its ``status`` is "refused".
    """
    t0 = time.perf_counter()
    if not (np.isfinite(approach_distance) and 0.0 <= approach_distance <= MAX_APPROACH_DISTANCE):
        raise CatgraspInputError(f"approach_distance must be 0-{MAX_APPROACH_DISTANCE:g} m, got {approach_distance}")
    changes.setdefault("lazy_validation", True)
    if isinstance(arm, str):
        mount = Mount.make(get_arm(arm), palm_in_flange=get_hand(model.hand).palm_in_flange)
    else:
        mount = arm
    obs = observe(np.asarray(camera_to_base, dtype=float), depth, intrinsics, cloud, near, seed)
    base_to_table = np.asarray(inverse(obs.table_to_base, np))
    cloud_base = obs.cloud @ obs.table_to_base[:3, :3].T + obs.table_to_base[:3, 3]
    if mount is not None:
        if refusal := reach_refusal(mount, cloud_base):
            raise CatgraspInputError(refusal)
        lift = TrialConfig().lift_height * obs.table_to_base[:3, 2]
        limits = ArmLimits(mount, np.eye(4), float(approach_distance), lift, obs.table_to_base, cloud_base)
        workspace = (workspace or Workspace.make()).with_arm(limits)
    table_workspace = None if workspace is None else workspace.in_frame(base_to_table)
    camera_in_table = base_to_table[:3, :3] @ obs.camera_to_base[:3, 3] + base_to_table[:3, 3]
    p = plan(
        obs.cloud,
        model,
        task,
        config,
        viewpoint=camera_in_table,  # the membership test knows what the camera saw
        workspace=table_workspace,
        approach_distance=float(approach_distance),
        **changes,
    )
    grasp = robot_grasp(
        p, obs, approach_distance, frame_id=frame_id, mount=mount, cloud_base=cloud_base, hand=model.hand
    )
    grasp.timings["total"] = time.perf_counter() - t0
    return grasp
