"""Scale-out: scenes/s of the sharded planner on 1, 2, 4, 8 devices, and of Ray's registration fan-out.

    python benchmarks/bench_scale.py                                # this CPU: 4 forced host devices
    python benchmarks/bench_scale.py --devices 1,2,4,8 --scenes 2048 --schedule full   # a multi-GPU host

Two measurements, with the shipped default mug model and the top task:

* **devices**: the optimiser + validation stage of ``planner.plan_batch`` (the registrations are done
  once beforehand and passed as ``fits=``), with the scene axis sharded over the first ``d`` local
  devices (``PlannerConfig(devices=d)``: ``optimize.solve(mesh=)`` and ``run_trials(backend="mjx", mesh=)``),
  validation in MJX. Per ``d``: one warm-up call (compiles), then the median of ``--repeats`` timed
  calls; scenes/s, speed-up over one device, efficiency = speed-up / d (the issue's target: >= 0.8).
  Also the solve alone (``validate=False``) on ``--solve-scenes`` scenes.
  On a CPU machine ``--host-devices N`` (default 4) sets
  ``XLA_FLAGS=--xla_force_host_platform_device_count=N`` before JAX starts: N devices that share
  this machine's cores, which tests the partitioning, not a speed-up (2 cores cannot run 4 devices
  4x faster).
* **ray**: the CPU stage of ``catgrasp batch`` (``batch.prepare_scene``: read + register to the 7
  models, one Ray task per scene) over ``--ray-scenes`` files with a local Ray of 1 ... all cores.

The scenes are ``bench_pipeline``'s saved views (``python benchmarks/bench_pipeline.py
--make-views 40`` first). Writes ``benchmarks/results/scale_<device>.json`` + ``.md``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))


def _time_devices(clouds, fits, model, task, devices, repeats, config):
    import dataclasses

    import numpy as np

    from catgrasp_jax.planner import plan_batch

    rows = []
    for d in devices:
        cfg = dataclasses.replace(config, devices=d)
        t0 = time.perf_counter()
        plan_batch(clouds, model, task, cfg, fits=fits)
        first = time.perf_counter() - t0
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            plans = plan_batch(clouds, model, task, cfg, fits=fits)
            times.append(time.perf_counter() - t0)
        sec = float(np.median(times))
        stages = {k: round(v * len(clouds), 3) for k, v in plans[0].timings.items() if k != "registration"}
        rows.append({"devices": d, "seconds": sec, "first_seconds": first, "scenes_per_s": len(clouds) / sec, **stages})
        print(f"  {d} device(s): {sec:.2f} s = {len(clouds) / sec:.2f} scenes/s (first {first:.1f} s)", flush=True)
    base = rows[0]["scenes_per_s"]
    for r in rows:
        r["speedup"] = r["scenes_per_s"] / base
        r["efficiency"] = r["speedup"] * rows[0]["devices"] / r["devices"]
    return rows


def _time_ray(clouds, model_dir, cpus_list, params):
    import numpy as np
    import ray

    from catgrasp_jax.batch import prepare_scene

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        files = []
        for k, c in enumerate(clouds):
            files.append(str(Path(tmp) / f"scene_{k:04d}.npy"))
            np.save(files[-1], c)
        for cpus in cpus_list:
            ray.init(num_cpus=cpus, include_dashboard=False, log_to_driver=False, configure_logging=False)
            try:
                fn = ray.remote(num_cpus=1)(prepare_scene)
                ray.get([fn.remote(files[k], model_dir, params, 0, False, 0.3) for k in range(cpus)])  # start workers
                t0 = time.perf_counter()
                out = ray.get([fn.remote(f, model_dir, params, 0, False, 0.3) for f in files])
                sec = time.perf_counter() - t0
            finally:
                ray.shutdown()
            ok = sum("fits" in o for o in out)
            rows.append({"cpus": cpus, "seconds": sec, "scenes_per_s": len(files) / sec, "registered": ok})
            print(f"  ray, {cpus} CPU(s): {sec:.1f} s = {len(files) / sec:.2f} scenes/s", flush=True)
    for r in rows:
        r["speedup"] = r["scenes_per_s"] / rows[0]["scenes_per_s"]
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--devices", default="1,2,4,8", help="device counts to time (those available)")
    ap.add_argument("--host-devices", type=int, default=4, help="forced host devices on a CPU machine")
    ap.add_argument("--scenes", type=int, default=8, help="scenes of the solve + validation stage")
    ap.add_argument("--solve-scenes", type=int, default=256, help="scenes of the solve-only stage")
    ap.add_argument("--schedule", default="quick", choices=["full", "quick"], help="validation trial schedule")
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--ray-scenes", type=int, default=40)
    ap.add_argument("--no-ray", action="store_true")
    ap.add_argument("--task", default="top")
    ap.add_argument("--views", type=Path, help="bench_pipeline's saved views (default: its file)")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results")
    ap.add_argument("--report", type=Path, metavar="JSON", help="rewrite the markdown of a saved result and exit")
    args = ap.parse_args(argv)
    if args.report:
        args.report.with_suffix(".md").write_text(markdown(json.loads(args.report.read_text())))
        return 0
    if args.host_devices > 1 and "xla_force_host_platform_device_count" not in os.environ.get("XLA_FLAGS", ""):
        os.environ["XLA_FLAGS"] = (
            os.environ.get("XLA_FLAGS", "") + f" --xla_force_host_platform_device_count={args.host_devices}"
        ).strip()

    import jax
    from bench_pipeline import VIEWS, load_scenes
    from machine import device_name, device_slug

    from catgrasp_jax.data import default_model, default_model_path
    from catgrasp_jax.planner import PlannerConfig, register_many
    from catgrasp_jax.sim.trial import TrialConfig

    local = len(jax.local_devices())
    devices = [d for d in (int(x) for x in args.devices.split(",")) if d <= local]
    model = default_model("mug")
    trial = TrialConfig.quick() if args.schedule == "quick" else TrialConfig()
    config = PlannerConfig(backend="mjx", trial=trial)
    n = max(args.scenes, args.solve_scenes)
    clouds = load_scenes(n, path=args.views or VIEWS)
    print(f"{device_name()}: {local} local devices; registering {n} scenes once", flush=True)
    fits = register_many(clouds, model, config.registration, config.seed)
    print(f"solve only, {args.solve_scenes} scenes:", flush=True)
    solve_rows = _time_devices(
        clouds[: args.solve_scenes],
        fits[: args.solve_scenes],
        model,
        args.task,
        devices,
        max(args.repeats, 3),
        PlannerConfig(backend="mjx", validate=False),
    )
    print(f"solve + MJX validation ({args.schedule} schedule), {args.scenes} scenes:", flush=True)
    full_rows = _time_devices(
        clouds[: args.scenes], fits[: args.scenes], model, args.task, devices, args.repeats, config
    )
    ray_rows = []
    if not args.no_ray:
        cores = len(os.sched_getaffinity(0))
        cpus = sorted({1, 2, 4, 8, 16, cores} & set(range(1, cores + 1)))
        print(f"Ray registration fan-out, {args.ray_scenes} scenes:", flush=True)
        ray_rows = _time_ray(clouds[: args.ray_scenes], str(default_model_path("mug")), cpus, config.registration)

    out = {
        "device": device_name(),
        "platform": jax.devices()[0].platform,
        "local_devices": local,
        "forced_host_devices": jax.devices()[0].platform == "cpu" and local > 1,
        "cores": len(os.sched_getaffinity(0)),
        "task": args.task,
        "schedule": args.schedule,
        "solve_only": {"scenes": args.solve_scenes, "runs": solve_rows},
        "solve_and_validation": {"scenes": args.scenes, "runs": full_rows},
        "ray_registration": {"scenes": args.ray_scenes, "runs": ray_rows},
    }
    args.out.mkdir(parents=True, exist_ok=True)
    slug = device_slug(out["device"])
    base = args.out / f"scale_{slug}"
    out["command"] = "python benchmarks/bench_scale.py " + " ".join(argv if argv is not None else sys.argv[1:])
    base.with_suffix(".json").write_text(json.dumps(out, indent=1))
    base.with_suffix(".md").write_text(markdown(out))
    print(f"wrote {base}.json and .md")
    return 0


def markdown(out: dict) -> str:
    """The markdown report of a result dict (``python benchmarks/bench_scale.py --report JSON`` rewrites it)."""
    local = out["local_devices"]
    note = (
        f"{local} forced host devices sharing {out['cores']} cores: this checks the partitioning, not a speed-up"
        if out["forced_host_devices"]
        else f"{local} {out['platform']} devices"
    )
    lines = [f"# Scale-out on {out['device']}", "", f"`{out.get('command', '')}`; {note}.", ""]
    for title, key in (
        (f"Solve only ({out['solve_only']['scenes']} scenes)", "solve_only"),
        (
            f"Solve + MJX validation ({out['solve_and_validation']['scenes']} scenes, {out['schedule']} schedule)",
            "solve_and_validation",
        ),
    ):
        lines += [
            f"## {title}",
            "",
            "Wall time of `plan_batch(fits=...)` (mixture, solve, checks, validation; no registration), and its "
            "two sharded stages.",
            "",
            "| devices | s | scenes/s | speed-up | efficiency | optimisation s | validation s |",
            "|---|---|---|---|---|---|---|",
        ]
        lines += [
            f"| {r['devices']} | {r['seconds']:.2f} | {r['scenes_per_s']:.2f} | {r['speedup']:.2f} | "
            f"{r['efficiency']:.2f} | {r.get('optimisation', float('nan')):.3f} | {r.get('validation', 0.0):.2f} |"
            for r in out[key]["runs"]
        ]
        lines.append("")
    ray_rows = out["ray_registration"]["runs"]
    if ray_rows:
        lines += [
            f"## Ray: read + register ({out['ray_registration']['scenes']} scenes, 7 models each)",
            "",
            "| CPUs | s | scenes/s | speed-up |",
            "|---|---|---|---|",
            *[f"| {r['cpus']} | {r['seconds']:.1f} | {r['scenes_per_s']:.2f} | {r['speedup']:.2f} |" for r in ray_rows],
        ]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    raise SystemExit(main())
