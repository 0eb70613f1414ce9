"""On a robot: depth images or camera-frame clouds in, base-frame grasps out, and a planning service.

* ``robot.frames``: camera-to-base transforms as users give them, the table frame;
* ``robot.observation``: table plane, object segment and table-frame cloud from a view;
* ``robot.planning.plan_robot``: the whole step, returning a ``robot.output.RobotGrasp``;
* ``robot.output``: base-frame grasp / pre-grasp / lift poses (``PoseStamped`` JSON), hand command;
* ``robot.request``, ``robot.service``: ``catgrasp serve`` (``POST /plan``, ``GET /health``);
* ``robot.client.PlanClient``: a Python client of the service.
"""
