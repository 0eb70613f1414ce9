"""Task definitions per category (paper §4.1, §5): a seed pose rule in the object frame + a search region.

Object frame (docs/design.md): origin at the footprint centre on the table, z up; a mug's handle points
along +x; tools lie along x with the head at +x. Poses are palm poses X = [x, y, z, ax, ay, az] (m, rad,
R = Rz Ry Rx); the palm approaches along its +z.

* mug / top: the palm above the axis, approaching straight down (R = Rx(pi)), at least 0.117 m above
  the table so that the 125 mm fingers sweep clear of it (see ``sim.trial``), spread 0 (two fingers
  against the thumb).
* mug / side: from the side opposite the handle (approach +x, R = Ry(pi/2)) at 55 % of the height.
* mug / handle: from the handle side (approach -x, R = Rz(pi) Ry(pi/2)) at the handle's mid height.
* bottle / side: like the mug's side grasp, at 40 % of the body height.
* hammer / use, knife / use: from above onto the grip (the handle's end away from the head), the
  fingers closing across it and round under it (the tools lie on a rest, ``sim.setup.table_height``);
  the palm 4 cm above the grip's top, the region 2-6 cm above it and from the grip's centre 7 cm
  toward the head.

A parallel-jaw gripper (``hand.registry``: the Franka Hand) has rules of its own (``hand_tasks``),
its pads' centre ``Hand.tcp`` ahead of the palm, closing along the palm's y axis:

* mug / top: pinch the rim wall opposite the handle from above (R = Rz(pi/2) Rx(pi): the fingers
  close radially), the pads' lower 2 cm over the rim;
* mug / side: around the body from the side opposite the handle at 55 % of the height, the pads'
  centre on the axis, or, on a body too wide for the open pads to clear by 3 mm, the fingertips as
  deep into its front as its chord (the body taken as a circle of its half width) fits between them;
* mug / handle: pinch the handle from its side (approach -x), the pads' centre 1 cm inside its
  outer edge, at its mid height;
* bottle / side: the same at 40 % of the body height;
* hammer / use, knife / use: from above across the grip, the pads' centre at the grip's axis, 3 cm
  from its centre toward the head.

``TaskRule.sample`` draws candidate poses uniformly in the search region around the seed.

A category of the user's own (``catgrasp train --meshes ... --tasks tasks.json``) states its seeds the
same way for every object, in its bounding box (``BoxSeed``): the palm at a point given in units of
the box's half extents from its centre (``[0, 0, 1]`` is the top's centre, ``[-1, 0, 0]`` the middle
of the -x side) plus an offset in metres, turned by ``euler`` (R = Rz Ry Rx; the palm approaches
along its +z). ``load_tasks`` reads them::

    {"tasks": {"top": {"box": [0, 0, 1], "offset": [0, 0, 0.04], "euler": [3.1416, 0, 0],
                       "half_width": [0.01, 0.01, 0.015, 0.12, 0.12, 3.1416], "spreads": [0.0]}}}
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from catgrasp_jax.errors import CatgraspInputError
from catgrasp_jax.json_file import read_json
from catgrasp_jax.objects.base import GraspObject

__all__ = ["CATEGORY_TASKS", "GRIPPER_TASKS", "BoxSeed", "TaskRule", "hand_tasks", "load_tasks", "task_rule"]

TOP_CLEARANCE = 0.117
TOOL_PALM_GAP = 0.04  # the tools' seed: palm this far above the grip's top [m]


@dataclass(frozen=True)
class BoxSeed:
    """A seed pose rule in the object's bounding box (module docstring).

    Attributes:
      box: (3,) the palm's position in half extents from the box's centre (-1..1 spans the box).
      offset: (3,) metres added to it. euler: (3,) the palm's orientation [rad] (R = Rz Ry Rx).
    """

    box: tuple[float, float, float]
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    euler: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def pose(self, obj: GraspObject) -> np.ndarray:
        """The seed pose (6,) for ``obj`` in its object frame."""
        lo, hi = obj.mesh.bounds
        centre, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
        position = centre + np.asarray(self.box) * half + np.asarray(self.offset)
        return np.concatenate([position, np.asarray(self.euler, dtype=float)])


@dataclass(frozen=True)
class TaskRule:
    """A task's seed pose and search region (half-widths per DOF: m, m, m, rad, rad, rad).

    ``box_seed`` (a user's category) replaces the built-in seed rules of the default categories;
    ``hand``: the registered hand the seed is for (the Barrett's rules, or a gripper's).
    """

    category: str
    task: str
    half_width: tuple[float, float, float, float, float, float]
    spreads: tuple[float, ...] = (0.0,)
    box_seed: BoxSeed | None = None
    hand: str = "barrett"

    def seed(self, obj: GraspObject) -> np.ndarray:
        """The seed pose (6,) for ``obj`` in its object frame."""
        if self.box_seed is not None:
            return self.box_seed.pose(obj)
        if self.hand != "barrett":
            return self._gripper_seed(obj)
        lo, hi = obj.mesh.bounds
        h = float(hi[2])
        r = 0.5 * float(min(hi[0] - lo[0], hi[1] - lo[1]))
        if self.category == "mug" and "radius" in obj.params:
            r = obj.params["radius"]
        key = (self.category, self.task)
        if key == ("mug", "top"):
            return np.array([0.0, 0.0, max(h + 0.01, TOP_CLEARANCE), np.pi, 0.0, 0.0])
        if key == ("mug", "side"):
            return np.array([-(r + 0.025), 0.0, 0.55 * h, 0.0, np.pi / 2, 0.0])
        if key == ("mug", "handle"):
            return np.array([float(hi[0]) + 0.025, 0.0, 0.5 * h, 0.0, np.pi / 2, np.pi])
        if key == ("bottle", "side"):
            hb = obj.params.get("body_height", h)
            return np.array([-(r + 0.025), 0.0, 0.4 * hb, 0.0, np.pi / 2, 0.0])
        if self.category in ("hammer", "knife") and self.task == "use":
            grip = obj.primitives[1]  # the grip capsule (``objects.tools``): centre, [radius, half length]
            # 3 cm from the grip's centre toward the head: nearer the centre of mass (the steel head
            # makes a grasp at the grip's far end twist out of the hand when lifted).
            top = float(grip.pos[2]) + float(grip.size[0])
            return np.array([float(grip.pos[0]) + 0.03, 0.0, top + TOOL_PALM_GAP, np.pi, 0.0, 0.0])
        raise CatgraspInputError(f"no seed rule for task {self.task!r} of {self.category!r}")

    def _gripper_seed(self, obj: GraspObject) -> np.ndarray:
        """A parallel-jaw gripper's seed (module docstring): its pads' centre ``tcp`` ahead of the palm."""
        from catgrasp_jax.hand.registry import get_hand

        gripper = get_hand(self.hand)
        depth = float(gripper.tcp[2])
        lo, hi = obj.mesh.bounds
        h = float(hi[2])
        r = float(obj.params.get("radius", 0.5 * min(hi[0] - lo[0], hi[1] - lo[1])))
        key = (self.category, self.task)
        if key == ("mug", "top"):
            wall = float(obj.params.get("wall", 0.006))
            return np.array([-(r - 0.5 * wall), 0.0, h + depth - 0.01, np.pi, 0.0, 0.5 * np.pi])
        if key in (("mug", "side"), ("bottle", "side")):
            height = 0.55 * h if self.category == "mug" else 0.4 * obj.params.get("body_height", h)
            # the body as a circle of its half width: the open pads (3 mm clear) straddle its axis, or
            # the fingertips go as deep into its front as its chord fits between them
            radius, front, clear = max(-float(lo[1]), float(hi[1])), -float(lo[0]), gripper.half_stroke - 0.003
            if radius <= clear:
                return np.array([-depth, 0.0, height, 0.0, np.pi / 2, 0.0])
            deep = radius - np.sqrt(radius**2 - clear**2)
            return np.array([-(front + gripper.finger_length - deep), 0.0, height, 0.0, np.pi / 2, 0.0])
        if key == ("mug", "handle"):
            return np.array([float(hi[0]) - 0.01 + depth, 0.0, 0.5 * h, 0.0, np.pi / 2, np.pi])
        if self.category in ("hammer", "knife") and self.task == "use":
            grip = obj.primitives[1]
            return np.array([float(grip.pos[0]) + 0.03, 0.0, float(grip.pos[2]) + depth, np.pi, 0.0, 0.0])
        raise CatgraspInputError(f"no seed rule for task {self.task!r} of {self.category!r} with the {self.hand} hand")

    def sample(self, obj: GraspObject, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """``n`` candidate poses (n, 6) around the seed (the first is the seed) and spreads (n,)."""
        seed = self.seed(obj)
        poses = seed + rng.uniform(-1.0, 1.0, size=(n, 6)) * np.asarray(self.half_width)
        poses[0] = seed
        if self.task == "top" and self.box_seed is None and self.hand == "barrett":
            poses[:, 2] = np.maximum(poses[:, 2], TOP_CLEARANCE - 0.002)
        spreads = rng.choice(np.asarray(self.spreads), size=n)
        spreads[0] = self.spreads[0]
        return poses, spreads


CATEGORY_TASKS: dict[str, dict[str, TaskRule]] = {
    "mug": {
        "top": TaskRule("mug", "top", (0.01, 0.01, 0.015, 0.12, 0.12, np.pi)),
        "side": TaskRule("mug", "side", (0.01, 0.012, 0.015, 0.1, 0.1, 0.25)),
        "handle": TaskRule("mug", "handle", (0.012, 0.012, 0.015, 0.1, 0.1, 0.25)),
    },
    "bottle": {"side": TaskRule("bottle", "side", (0.01, 0.012, 0.02, 0.1, 0.1, 0.25))},
    "hammer": {"use": TaskRule("hammer", "use", (0.04, 0.01, 0.02, 0.1, 0.1, 0.3))},
    "knife": {"use": TaskRule("knife", "use", (0.04, 0.008, 0.02, 0.1, 0.1, 0.3))},
}


#: A parallel-jaw gripper's rules (module docstring): the regions of the Barrett's, the spread 0.
GRIPPER_TASKS: dict[str, dict[str, tuple[float, ...]]] = {
    "mug": {
        "top": (0.004, 0.01, 0.01, 0.12, 0.12, 0.3),
        "side": (0.005, 0.003, 0.015, 0.1, 0.1, 0.15),
        "handle": (0.008, 0.006, 0.012, 0.1, 0.1, 0.25),
    },
    "bottle": {"side": (0.005, 0.003, 0.02, 0.1, 0.1, 0.15)},
    "hammer": {"use": (0.04, 0.006, 0.01, 0.1, 0.1, 0.3)},
    "knife": {"use": (0.04, 0.005, 0.01, 0.1, 0.1, 0.3)},
}


def hand_tasks(hand: str | None = None) -> dict[str, dict[str, TaskRule]]:
    """Every default category's task rules for ``hand`` (a registered hand's name; None or an alias
    of the Barrett: ``CATEGORY_TASKS``)."""
    from catgrasp_jax.hand.registry import get_hand

    name = get_hand(hand).name
    if name == "barrett":
        return CATEGORY_TASKS
    return {
        category: {task: TaskRule(category, task, half, (0.0,), None, name) for task, half in tasks.items()}
        for category, tasks in GRIPPER_TASKS.items()
    }


def task_rule(category: str, task: str, hand: str | None = None) -> TaskRule:
    """The rule of ``task`` for ``category`` with ``hand`` (default the Barrett; clear error for unknown ones)."""
    rules = hand_tasks(hand)
    if category not in rules:
        raise CatgraspInputError(f"no tasks for category {category!r}; known: {sorted(rules)}")
    tasks = rules[category]
    if task not in tasks:
        raise CatgraspInputError(f"unknown task {task!r} for {category!r}; choose one of {sorted(tasks)}")
    return tasks[task]


def _numbers(value, count: int, where: str) -> tuple[float, ...]:
    try:
        out = tuple(float(x) for x in value)
    except (TypeError, ValueError):
        out = ()
    if len(out) != count or not all(np.isfinite(out)):
        raise CatgraspInputError(f"{where}: expected {count} finite numbers, got {value!r}")
    return out


def load_tasks(path: str | Path, category: str) -> dict[str, TaskRule]:
    """The task rules of a user's category from a JSON file (module docstring), checked field by field."""
    data = read_json(path, "task")
    tasks = data.get("tasks") if isinstance(data, dict) else None
    if not isinstance(tasks, dict) or not tasks:
        raise CatgraspInputError(f'{path}: expected {{"tasks": {{"name": {{"box": [..], "half_width": [..]}}}}}}')
    rules = {}
    for name, rec in tasks.items():
        where = f"{path} task {name!r}"
        if not isinstance(rec, dict) or "box" not in rec or "half_width" not in rec:
            raise CatgraspInputError(f"{where}: needs 'box' (3 numbers) and 'half_width' (6 numbers)")
        unknown = set(rec) - {"box", "offset", "euler", "half_width", "spreads"}
        if unknown:
            raise CatgraspInputError(f"{where}: unknown fields {sorted(unknown)}")
        half = _numbers(rec["half_width"], 6, f"{where} half_width")
        if min(half) < 0:
            raise CatgraspInputError(f"{where}: half_width must not be negative")
        spreads = tuple(float(x) for x in rec.get("spreads", [0.0]))
        if not spreads or not all(0.0 <= x <= np.pi for x in spreads):
            raise CatgraspInputError(f"{where}: spreads must be finger spreads in [0, pi] rad")
        seed = BoxSeed(
            _numbers(rec["box"], 3, f"{where} box"),
            _numbers(rec.get("offset", [0, 0, 0]), 3, f"{where} offset"),
            _numbers(rec.get("euler", [0, 0, 0]), 3, f"{where} euler"),
        )
        rules[str(name)] = TaskRule(category, str(name), half, spreads, seed)
    return rules
