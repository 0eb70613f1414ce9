"""On a robot: depth images or camera-frame clouds in, base-frame grasps out, and a planning service.

* ``robot.frames``: camera-to-base transforms as users give them, the table frame;
* ``robot.observation``: table plane, object segment and table-frame cloud from a view;
* ``robot.planning.plan_robot``: the whole step, returning a ``robot.output.RobotGrasp``;
* ``robot.output``: base-frame grasp / pre-grasp / lift poses (``PoseStamped`` JSON), hand command;
* ``robot.bags``: ROS 1 / ROS 2 bags in (``from_bag``: PointCloud2 or depth + CameraInfo, the camera
  pose from ``/tf`` and ``/tf_static``; ``robot.tf_tree``) and ROS messages out (``write_grasp_bag``,
  ``moveit_grasp``); ``robot.bag_batch``: every view of a bag (``catgrasp batch --bag``);
* ``robot.request``, ``robot.service``: ``catgrasp serve`` (``POST /plan``, ``GET /health``);
* ``robot.client.PlanClient``: a Python client of the service.

``from_bag`` is importable from here; the rest from their modules (the package's import stays light).
"""


def __getattr__(name: str):
    if name == "from_bag":  # robot.bags.from_bag, imported on first use
        from catgrasp_jax.robot.bags import from_bag

        return from_bag
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["from_bag"]
