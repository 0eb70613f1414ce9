"""Is a generator's collision shape its surface? The same grasps on the generator's shape and on its mesh.

For ``--objects`` novel generator objects per category (seeds 500+, in no training set), samples
``--poses`` grasps in each task's search region (``TaskRule.sample``, the seed pose and around it)
and runs each twice with the full trial (C MuJoCo): on the generator's collision primitives and on
the object's own visual mesh imported as a user's file would be (``objects.import_mesh``: CoACD
pieces, the same mass). Outcome agreement (success or not) per task region is the figure; the issue
behind it: with 5 mm wall capsules, mug top grasps held on the generator's shape and dropped on the
mesh. The floor beside it: each grasp also runs on the generator's shape nudged by ``--nudge`` mm per
axis and as many tenths of a degree (a rotation about a random axis), and the agreement of the shape
with itself so nudged says how much of the disagreement any collision model must leave: grasps on
the edge of holding flip under a sub-millimetre change. ``--as-meshes`` adds a third shape, the
generator's own primitives as convex mesh pieces (boxes by their corners, capsules as hulls of their
meshes): the same geometry through the mesh collider, so that a disagreement with the imported mesh
can be told apart into contact generation (primitives against meshes) and geometry (CoACD's pieces).

    python benchmarks/bench_collision.py                    # mug, bottle, hammer; 4 objects, 16 poses
    python benchmarks/bench_collision.py --categories mug --objects 2 --poses 8
    python benchmarks/bench_collision.py --categories mug --as-meshes

Writes ``benchmarks/results/collision_agreement.json`` and ``.md``.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"
sys.path.insert(0, str(Path(__file__).resolve().parent))


def _nudge(rng: np.random.Generator, size: float) -> np.ndarray:
    """A pose (6,) in the palm frame: ``size`` mm per axis, ``size / 10`` deg about a random axis."""
    from catgrasp_jax.geometry import axis_angle_to_matrix, matrix_to_pose

    m = np.eye(4)
    m[:3, :3] = np.asarray(axis_angle_to_matrix(rng.normal(size=3), np.deg2rad(size / 10), xp=np))
    m[:3, 3] = rng.choice([-1.0, 1.0], size=3) * size / 1000
    return np.asarray(matrix_to_pose(m, xp=np))


def _as_meshes(obj):
    """``obj`` with each collision primitive replaced by its convex mesh piece (object frame)."""
    import trimesh

    from catgrasp_jax.geometry import quaternion_to_matrix
    from catgrasp_jax.objects.base import Primitive, build_object

    pieces = []
    for p in obj.primitives:
        if p.type == "box":
            corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * p.size
        elif p.type == "capsule":
            corners = trimesh.creation.capsule(height=2 * p.size[1], radius=p.size[0], count=[8, 8]).vertices
        else:
            corners = p.vertices
        turn = np.asarray(quaternion_to_matrix(p.quat, xp=np, scalar_first=True))
        pieces.append(Primitive("mesh", np.zeros(3), np.zeros(3), vertices=corners @ turn.T + p.pos))
    return build_object(f"{obj.name}_as_meshes", obj.category, obj.params, pieces, list(obj.parts))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--categories", default="mug,bottle,hammer")
    parser.add_argument("--objects", type=int, default=4)
    parser.add_argument("--poses", type=int, default=16, help="grasps per object and task")
    parser.add_argument("--nudge", type=float, default=0.5, help="the floor's nudge: mm per axis, tenths of a degree")
    parser.add_argument("--as-meshes", action="store_true", help="also the generator's primitives as mesh pieces")
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args(argv)

    from report import write_report
    from tqdm.auto import tqdm

    from catgrasp_jax.geometry import compose_poses
    from catgrasp_jax.objects import import_mesh, make_object
    from catgrasp_jax.sim import run_trials
    from catgrasp_jax.sim.setup import build_setup
    from catgrasp_jax.sim.trial import SUCCESS
    from catgrasp_jax.training.tasks import CATEGORY_TASKS

    t0 = time.perf_counter()
    rows = []
    jobs = [(c, 500 + k) for c in args.categories.split(",") for k in range(args.objects)]
    for category, seed in tqdm(jobs, desc="objects", unit="object"):
        obj = make_object(category, seed)
        density = obj.mass / obj.mesh.volume if obj.mesh.is_watertight else 700.0
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            surface = import_mesh(
                obj.mesh, name=f"{obj.name}_mesh", category=category, mass=obj.mass, density=density, fast=True
            )
        setups = [build_setup(obj), build_setup(surface)] + ([build_setup(_as_meshes(obj))] if args.as_meshes else [])
        rng = np.random.default_rng([42, seed])
        for task, rule in CATEGORY_TASKS[category].items():
            poses, spreads = rule.sample(obj, args.poses, rng)
            nudged = np.stack([compose_poses(p, _nudge(rng, args.nudge), np) for p in poses])
            shapes = [0, 1, 0] + ([2] if args.as_meshes else [])
            res = run_trials(
                setups,
                np.concatenate([poses, poses, nudged] + ([poses] if args.as_meshes else [])),
                spread=np.concatenate([spreads] * len(shapes)),
                backend="mujoco",
                object_index=np.repeat(shapes, len(poses)),
            )
            held = res.outcome == SUCCESS
            n = len(poses)
            for k in range(n):
                row = {
                    "category": category,
                    "object": obj.name,
                    "task": task,
                    "generator": int(res.outcome[k]),
                    "mesh": int(res.outcome[n + k]),
                    "nudged": int(res.outcome[2 * n + k]),
                    "agree": bool(held[k] == held[n + k]),
                    "self_agree": bool(held[k] == held[2 * n + k]),
                }
                if args.as_meshes:
                    row["as_meshes"] = int(res.outcome[3 * n + k])
                    row["as_meshes_agree"] = bool(held[k] == held[3 * n + k])
                rows.append(row)
    seconds = time.perf_counter() - t0
    summary = {}
    for key in sorted({(r["category"], r["task"]) for r in rows}):
        sel = [r for r in rows if (r["category"], r["task"]) == key]
        summary["/".join(key)] = {
            "n": len(sel),
            "agreement": float(np.mean([r["agree"] for r in sel])),
            "self_agreement": float(np.mean([r["self_agree"] for r in sel])),
            "generator_success": float(np.mean([r["generator"] == SUCCESS for r in sel])),
            "mesh_success": float(np.mean([r["mesh"] == SUCCESS for r in sel])),
        }
        if args.as_meshes:
            summary["/".join(key)]["as_meshes_agreement"] = float(np.mean([r["as_meshes_agree"] for r in sel]))
            summary["/".join(key)]["as_meshes_success"] = float(np.mean([r["as_meshes"] == SUCCESS for r in sel]))
    lines = [
        f"{len(rows)} grasps, each on a generator's collision shape and on its imported visual mesh "
        f"({args.objects} novel objects per category, {args.poses} poses per task), {seconds:.0f} s. "
        f"Floor: the generator's shape against itself with the grasp nudged by {args.nudge:g} mm per axis "
        f"and {args.nudge / 10:g} deg.\n",
        "| category / task | grasps | outcome agreement | floor (shape vs itself, nudged) "
        "| success on the generator's shape | on the mesh |"
        + (" primitives as meshes: agreement | success |" if args.as_meshes else ""),
        "|---|---:|---:|---:|---:|---:|" + ("---:|---:|" if args.as_meshes else ""),
        *[
            f"| {k} | {v['n']} | {v['agreement']:.2f} | {v['self_agreement']:.2f} | {v['generator_success']:.2f} "
            f"| {v['mesh_success']:.2f} |"
            + (f" {v['as_meshes_agreement']:.2f} | {v['as_meshes_success']:.2f} |" if args.as_meshes else "")
            for k, v in summary.items()
        ],
    ]
    command = "python benchmarks/bench_collision.py" + "".join(
        f" {a}" for a in (sys.argv[1:] if argv is None else argv)
    )
    write_report(
        args.out,
        "collision_agreement",
        {"command": command, "seconds": round(seconds, 1), "summary": summary, "rows": rows},
        "Generator collision shapes against their own meshes",
        command,
        "\n".join(lines),
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
