"""A bag of depth frames through ``catgrasp batch --bag`` against the same frames as PNG + JSON files.

A still scene seen by a fixed Kinect-like camera: a novel mug (generator seed 201, in no training set)
rendered ``--frames`` times with fresh sensor noise (``partial_view`` seeds 0..N-1), written once as a
ROS 2 bag (``testing.bags.write_depth_bag``: 16UC1 depth + CameraInfo on each frame, the camera's pose on
``/tf_static``) and once as 16-bit PNGs with an intrinsics JSON and a camera-to-base JSON. After one
warm-up plan on each path (the compilation), the files are planned one after another as ``catgrasp plan --depth``
plans each (``load_depth``, ``load_intrinsics``, ``load_transform``, ``plan_robot``), and the bag by
``robot.bag_batch.run_bag_batch`` (its reading, decoding and TF lookups included); both with the
robot's lazy validation. Reports scenes/s of each and their ratio (target: within 10 %).

    python benchmarks/bench_bags.py                 # 100 frames, task side
    python benchmarks/bench_bags.py --frames 20

Writes ``benchmarks/results/bags_<device>.json`` and ``.md``.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"
sys.path.insert(0, str(Path(__file__).resolve().parent))


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=100)
    parser.add_argument("--task", default="side")
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args(argv)

    from machine import device_name, device_slug, provenance
    from PIL import Image
    from report import write_report
    from tqdm.auto import tqdm

    from catgrasp_jax.data import default_model, default_model_path
    from catgrasp_jax.geometry import pose_to_matrix
    from catgrasp_jax.objects import make_object
    from catgrasp_jax.perception import partial_view
    from catgrasp_jax.perception.camera import kinect_camera
    from catgrasp_jax.perception.depth import Intrinsics, load_depth, load_intrinsics
    from catgrasp_jax.planner import PlannerConfig
    from catgrasp_jax.robot.bag_batch import run_bag_batch
    from catgrasp_jax.robot.frames import load_transform
    from catgrasp_jax.robot.planning import plan_robot
    from catgrasp_jax.testing.bags import write_depth_bag

    camera = kinect_camera(target=np.array([0.02, -0.01, 0.05]), distance=0.8, elevation_deg=40, azimuth_deg=150)
    camera_to_base = np.asarray(pose_to_matrix(np.array([0.6, -0.1, 0.02, 0.0, 0.0, 0.3]), np)) @ camera.pose
    intrinsics = Intrinsics.from_camera(camera)
    mug, pose = make_object("mug", 201), np.array([0.02, -0.01, 0.0, 0.0, 0.0, 0.7])
    depths = [
        np.round(partial_view(mug, pose, camera, seed=k).depth * 1000.0).astype(np.uint16)
        for k in tqdm(range(args.frames), desc="rendering", unit="frame")
    ]
    model = default_model("mug")
    config = PlannerConfig(lazy_validation=True)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        bag = write_depth_bag(tmp / "frames", depths, intrinsics, camera_to_base)
        files = tmp / "files"
        files.mkdir()
        for k, depth in enumerate(depths):
            Image.fromarray(depth).save(files / f"{k:04d}.png")
        (files / "camera.json").write_text(
            json.dumps({"fx": intrinsics.fx, "fy": intrinsics.fy, "cx": intrinsics.cx, "cy": intrinsics.cy})
        )
        (files / "camera_to_base.json").write_text(json.dumps(camera_to_base.tolist()))
        # Warm-up of both paths (the compilation; the bag run's model is loaded once per process).
        plan_robot(model, args.task, camera_to_base, depth=depths[0], intrinsics=intrinsics, config=config)
        warm = write_depth_bag(tmp / "warm", depths[:1], intrinsics, camera_to_base)
        run_bag_batch(
            default_model_path("mug"),
            warm,
            args.task,
            tmp / "warm_out",
            depth_topic="/camera/depth",
            camera_info_topic="/camera/info",
            config=config,
            progress=False,
        )

        t0 = time.perf_counter()
        statuses = []
        for k in tqdm(range(args.frames), desc="PNG + JSON files", unit="frame"):
            grasp = plan_robot(
                model,
                args.task,
                load_transform(files / "camera_to_base.json"),
                depth=load_depth(files / f"{k:04d}.png"),
                intrinsics=load_intrinsics(files / "camera.json"),
                config=config,
            )
            statuses.append(grasp.status)
        t_files = time.perf_counter() - t0

        t0 = time.perf_counter()
        summary = run_bag_batch(
            default_model_path("mug"),
            bag,
            args.task,
            tmp / "out",
            depth_topic="/camera/depth",
            camera_info_topic="/camera/info",
            config=config,
        )
        t_bag = time.perf_counter() - t0
    files_rate, bag_rate = args.frames / t_files, summary.total / t_bag
    data = {
        "device": device_name(),
        **provenance(),
        "frames": args.frames,
        "task": args.task,
        "files": {"seconds": round(t_files, 2), "scenes_per_s": round(files_rate, 3), "ok": statuses.count("ok")},
        "bag": {
            "seconds": round(t_bag, 2),
            "scenes_per_s": round(bag_rate, 3),
            "planned": summary.planned,
            "status": summary.status,
        },
        "bag_over_files": round(bag_rate / files_rate, 3),
    }
    command = "python benchmarks/bench_bags.py" + "".join(f" {a}" for a in (sys.argv[1:] if argv is None else argv))
    table = "\n".join(
        [
            f"{args.frames} depth frames of one still scene, task {args.task}, on {data['device']}.\n",
            "| input | seconds | scenes/s | ok |",
            "|---|---:|---:|---:|",
            f"| PNG + JSON files, `plan_robot` each | {t_files:.1f} | {files_rate:.2f} | {statuses.count('ok')} |",
            f"| ROS 2 bag, `catgrasp batch --bag` | {t_bag:.1f} | {bag_rate:.2f} | {summary.status.get('ok', 0)} |",
            "",
            f"bag / files: {bag_rate / files_rate:.3f}",
        ]
    )
    write_report(args.out, f"bags_{device_slug(data['device'])}", data, "ROS bag against files", command, table)


if __name__ == "__main__":
    main()
