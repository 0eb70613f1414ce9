"""An arm in the loop: forward kinematics against MuJoCo, batched IK, and a plan's cost with the arm.

* FK: ``arm.kinematics.flange_pose`` (JAX, float64) against MuJoCo's ``mj_kinematics`` of the same
  chain (``arm.mjcf``) on ``--configs`` random configurations within the limits: the largest
  position and rotation differences of the flange and of every hinge frame.
* IK: ``arm.ik.solve`` on ``--poses`` flange poses sampled from FK (random configurations), after a
  compiling call of the same size: the share solved within 1 mm / 0.01 rad and poses/s (the median of
  three timed calls).
* §6 with the arm (``--placements``): ``experiments.paper.paper_placements`` (upright registration, the
  robot's default errors) with the arm standing ``ARM_OFFSET`` behind the table, without and with the
  reach term in the mixtures' planning: reachability failures and successes per method.
* Plan: the mug's top task on one robot view (a novel mug 0.6 m in front of the arm, the view of
  ``tests/test_robot.py``) planned by ``plan_robot`` with and without the arm, each after a warm-up
  plan: total seconds (median of ``--plans``), and whether the arm's answer is reachable.

    python benchmarks/bench_arm.py --arm panda
    python benchmarks/bench_arm.py --arm lbr4 --poses 10000
    python benchmarks/bench_arm.py --arm lbr4 --placements-only   # §6 with the arm, into the same file

Writes ``benchmarks/results/arm_<arm>.json`` and ``.md``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"
sys.path.insert(0, str(Path(__file__).resolve().parent))


def _fk(arm, configs: int) -> dict:
    import jax
    import jax.numpy as jnp
    import mujoco

    from catgrasp_jax.arm import hinge_frames
    from catgrasp_jax.arm.mjcf import arm_model

    model = arm_model(arm)
    data = mujoco.MjData(model)
    q = np.random.default_rng(1).uniform(arm.lower_array, arm.upper_array, size=(configs, arm.dof))
    with jax.enable_x64(True):
        frames, flange = (np.asarray(a) for a in hinge_frames(arm, jnp.asarray(q)))
    pos_err = rot_err = 0.0
    for k in range(configs):
        data.qpos[:] = q[k]
        mujoco.mj_kinematics(model, data)
        pos_err = max(pos_err, float(np.abs(data.site_xpos[0] - flange[k, :3, 3]).max()))
        pos_err = max(pos_err, float(np.abs(data.xpos[1:] - frames[k, :, :3, 3]).max()))
        turn = data.site_xmat[0].reshape(3, 3).T @ flange[k, :3, :3]
        skew = 0.5 * np.array([turn[2, 1] - turn[1, 2], turn[0, 2] - turn[2, 0], turn[1, 0] - turn[0, 1]])
        rot_err = max(rot_err, float(np.arcsin(min(1.0, np.linalg.norm(skew)))))
    return {"fk_configs": configs, "fk_max_error_m": pos_err, "fk_max_error_rad": rot_err}


def _ik(arm, poses: int) -> dict:
    from catgrasp_jax.arm import flange_pose
    from catgrasp_jax.arm.ik import IKOptions, solve

    q = np.random.default_rng(2).uniform(arm.lower_array, arm.upper_array, size=(poses, arm.dof))
    targets = flange_pose(arm, q, np)
    solve(arm, targets)  # compile every round's shapes
    times = []
    for _ in range(3):  # the median of three calls: this machine's run-to-run spread is about 30 %
        start = time.perf_counter()
        result = solve(arm, targets)
        times.append(time.perf_counter() - start)
    seconds = float(np.median(times))
    options = IKOptions()
    return {
        "ik_poses": poses,
        "ik_success_rate": float(result.solved.mean()),
        "ik_seconds": seconds,
        "ik_seconds_each": times,
        "ik_poses_per_s": poses / seconds,
        "ik_position_error_p99_m": float(np.percentile(result.position_error, 99)),
        "ik_options": options._asdict(),
    }


def _plans(arm_name: str, count: int) -> dict:
    from catgrasp_jax.data import default_model
    from catgrasp_jax.geometry import pose_to_matrix
    from catgrasp_jax.objects import make_object
    from catgrasp_jax.perception import partial_view
    from catgrasp_jax.perception.camera import kinect_camera
    from catgrasp_jax.perception.depth import Intrinsics
    from catgrasp_jax.robot.planning import plan_robot

    model = default_model("mug")
    mug = make_object("mug", 201)
    camera = kinect_camera(target=np.array([0.02, -0.01, 0.05]), distance=0.8, elevation_deg=40, azimuth_deg=150)
    view = partial_view(mug, np.array([0.02, -0.01, 0.0, 0.0, 0.0, 0.7]), camera, seed=1)
    base = np.asarray(pose_to_matrix(np.array([0.6, -0.1, 0.02, 0.0, 0.0, 0.3]), np))
    inputs = dict(depth=np.round(view.depth * 1000.0).astype(np.uint16), intrinsics=Intrinsics.from_camera(camera))
    out = {}
    for label, arm in (("without_arm", None), ("with_arm", arm_name)):
        plan_robot(model, "top", base @ camera.pose, arm=arm, **inputs)  # warm-up: compiles
        times, last = [], None
        for _ in range(count):
            start = time.perf_counter()
            last = plan_robot(model, "top", base @ camera.pose, arm=arm, **inputs)
            times.append(time.perf_counter() - start)
        out[label] = {"median_s": float(np.median(times)), "status": last.status, "reason": last.reason}
        if last.arm is not None:
            out[label]["manipulability"] = [float(m) for m in last.arm.manipulability]
    out["added_s"] = out["with_arm"]["median_s"] - out["without_arm"]["median_s"]
    return out


def _placements(arm_name: str) -> dict:
    from catgrasp_jax.experiments.paper import ARM_OFFSET, paper_placements

    out = {"arm_offset_m": ARM_OFFSET, "registration": "upright"}
    for label, term in (("without_term", False), ("with_term", True)):
        result = paper_placements("upright", arm=arm_name, reach_term=term, progress=True)
        per = {}
        for method, entry in result["summary"]["methods"].items():
            rows = [r for r in result["rows"] if r["method"] == method]
            per[method] = {
                "grasps": entry["grasps"],
                "reachability_failures": int(sum(r["cause"] == "reachability" for r in rows)),
                "successes": entry["counts"]["success"],
                "not_success_rate": entry["not_success_rate"],
            }
        out[label] = {"methods": per, "seconds": result["seconds"]}
        print(label, {m: (v["reachability_failures"], v["successes"]) for m, v in per.items()}, flush=True)
    return out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--arm", default="panda", choices=("panda", "lbr4"))
    parser.add_argument("--configs", type=int, default=1000)
    parser.add_argument("--poses", type=int, default=10000)
    parser.add_argument("--plans", type=int, default=3)
    parser.add_argument("--no-plans", action="store_true", help="kinematics only")
    parser.add_argument("--placements-only", action="store_true", help="§6 with the arm, merged into the file")
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args(argv)

    from machine import device_name, provenance

    from catgrasp_jax.arm import get_arm

    arm = get_arm(args.arm)
    stem = args.out / f"arm_{arm.name}"
    if args.placements_only:
        result = json.loads(stem.with_suffix(".json").read_text())
        result["placement_study"] = _placements(arm.name)
        stem.with_suffix(".json").write_text(json.dumps(result, indent=2) + "\n")
        _write_md(stem, result)
        return
    result = {"arm": arm.name, "source": arm.source, "device": device_name(), **_fk(arm, args.configs)}
    print(
        f"FK vs MuJoCo on {args.configs} configurations: {result['fk_max_error_m']:.1e} m, "
        f"{result['fk_max_error_rad']:.1e} rad",
        flush=True,
    )
    result.update(_ik(arm, args.poses))
    print(
        f"IK on {args.poses} poses from FK: {100 * result['ik_success_rate']:.2f} % solved, "
        f"{result['ik_poses_per_s']:.0f} poses/s",
        flush=True,
    )
    if not args.no_plans:
        result["plan"] = _plans(arm.name, args.plans)
        p = result["plan"]
        print(
            f"plan (top task, median of {args.plans}): {p['without_arm']['median_s']:.2f} s without the arm, "
            f"{p['with_arm']['median_s']:.2f} s with it ({p['added_s']:+.2f} s); "
            f"with: {p['with_arm']['status']} {p['with_arm']['reason']}",
            flush=True,
        )
    previous = json.loads(stem.with_suffix(".json").read_text()) if stem.with_suffix(".json").exists() else {}
    kept = previous.get("placement_study")  # the §6 run of --placements-only, kept
    result["placement_study"] = kept if isinstance(kept, dict) else "not measured: --placements-only"
    result.update(provenance())
    args.out.mkdir(parents=True, exist_ok=True)
    stem.with_suffix(".json").write_text(json.dumps(result, indent=2) + "\n")
    _write_md(stem, result)


def _write_md(stem: Path, result: dict) -> None:
    arm_name = result["arm"]
    lines = [
        f"# Arm {arm_name}: kinematics, IK and a plan's cost ({result['device']})",
        "",
        f"`python benchmarks/bench_arm.py --arm {arm_name} --poses {result['ik_poses']}`",
        "",
        "| measure | value |",
        "|---|---|",
        f"| FK vs MuJoCo, {result['fk_configs']} configurations | {result['fk_max_error_m']:.1e} m / "
        f"{result['fk_max_error_rad']:.1e} rad |",
        f"| IK solved (1 mm / 0.01 rad), {result['ik_poses']} poses from FK | "
        f"{100 * result['ik_success_rate']:.2f} % |",
        f"| IK poses/s, batched, after compilation | {result['ik_poses_per_s']:.0f} |",
    ]
    if "plan" in result:
        p = result["plan"]
        lines.append(
            f"| plan without / with the arm, median s | {p['without_arm']['median_s']:.2f} / "
            f"{p['with_arm']['median_s']:.2f} ({p['added_s']:+.2f}) |"
        )
    study = result.get("placement_study")
    if isinstance(study, dict):
        lines += [
            "",
            f"§6 with the arm {study['arm_offset_m']:.2f} m behind the table (`--placements-only`, upright "
            "registration, the robot's default errors): reachability failures / successes of each method's grasps",
            "",
            "| method | without the reach term | with it |",
            "|---|---|---|",
        ]
        for m, without in study["without_term"]["methods"].items():
            with_ = study["with_term"]["methods"][m]
            lines.append(
                f"| {m} | {without['reachability_failures']} / {without['successes']} of {without['grasps']} | "
                f"{with_['reachability_failures']} / {with_['successes']} of {with_['grasps']} |"
            )
    stem.with_suffix(".md").write_text("\n".join(lines) + "\n")
    print(f"wrote {stem}.json and .md")


if __name__ == "__main__":
    main()
