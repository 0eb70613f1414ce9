"""End-to-end planning throughput: one scene's latency and scenes/s for a batch of scenes.

    python benchmarks/bench_pipeline.py --make-views 40        # render the views once (needs open3d)
    python benchmarks/bench_pipeline.py --scenes 1000          # time plan_batch on 1 000 scenes
    python benchmarks/bench_pipeline.py --scenes 8 --quick --json out.json

``--make-views N`` renders N noisy single views of novel mugs (generator seeds 300+, random
placements; ``experiments.cases.make_case``: open3d ray casting and table segmentation) into
``benchmarks/data/pipeline_views.npz``. The timed runs need no open3d (the GPU machines lack it):
each of the ``--scenes`` scenes is one of those views moved by a random rotation about the table
normal and a shift on the table (a valid partial view of the moved mug: the camera moves with it).

Timed, with the shipped default mug model and the top task (``planner.plan_batch``: registration
over ``--workers`` processes, one batched L-BFGS solve, one batched validation call with
``backend="auto"``: MJX on a GPU for large batches, C MuJoCo on a CPU or for a few trials):

* ``single``: ``plan`` of one cloud after a warm-up, the median of ``--repeats`` (registration
  included);
* ``batch``: ``plan_batch`` of all scenes after a warm-up run (so that no compile is timed; the
  warm-up's wall time is reported as ``first_seconds``), with the stage timings. The warm-up plans
  the same batch, or ``--warmup-scenes K`` of them: MJX validates large batches in chunks of
  ``sim.mjx_backend.MAX_BATCH`` trials, so any warm-up of more than half a chunk's trials compiles
  the program the big batch runs (the GPU's budget does not allow planning 1 000 scenes twice).
  With ``--keep-pool`` both runs register on one ``registration_pool`` (``plan_batch(pool=...)``),
  so the timed run no longer includes starting the registration processes.

Writes ``benchmarks/results/pipeline_<device>.json`` + ``.md`` (and ``--json PATH``).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from contextlib import ExitStack
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

VIEWS = ROOT / "benchmarks" / "data" / "pipeline_views.npz"


def make_views(count: int, path: Path = VIEWS) -> Path:
    """Render ``count`` segmented views of novel mugs and save them (ragged: points + offsets)."""
    from tqdm.auto import tqdm

    from catgrasp_jax.experiments.cases import make_case
    from catgrasp_jax.objects import make_object

    clouds = []
    for k in tqdm(range(count), desc="views"):
        clouds.append(make_case(make_object("mug", 300 + k % 20), seed=7000 + k).cloud.astype(np.float32))
    path.parent.mkdir(parents=True, exist_ok=True)
    offsets = np.cumsum([0] + [len(c) for c in clouds])
    np.savez_compressed(path, points=np.concatenate(clouds), offsets=offsets)
    return path


def load_scenes(count: int, seed: int = 0, path: Path = VIEWS) -> list[np.ndarray]:
    """``count`` clouds: the saved views moved by random yaws and shifts on the table."""
    if not path.exists():
        raise SystemExit(f"{path} is missing: run `python benchmarks/bench_pipeline.py --make-views 40` first")
    data = np.load(path)
    pts, off = data["points"].astype(np.float64), data["offsets"]
    views = [pts[off[k] : off[k + 1]] for k in range(len(off) - 1)]
    rng = np.random.default_rng([5, seed])
    out = []
    for k in range(count):
        v = views[k % len(views)]
        centre = np.array([*v[:, :2].mean(axis=0), 0.0])
        yaw = rng.uniform(-np.pi, np.pi)
        c, s = np.cos(yaw), np.sin(yaw)
        rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        shift = np.array([*rng.uniform(-0.1, 0.1, 2), 0.0])
        out.append((v - centre) @ rot.T + centre + shift)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--make-views", type=int, metavar="N", help="render N views and exit")
    ap.add_argument("--views", type=Path, default=VIEWS, help=f"the saved views (default {VIEWS.relative_to(ROOT)})")
    ap.add_argument("--scenes", type=int, default=1000)
    ap.add_argument("--repeats", type=int, default=5, help="single-scene repeats (median)")
    ap.add_argument("--workers", type=int, default=0, help="registration processes (0: one per core, max 16)")
    ap.add_argument("--warmup-scenes", type=int, default=0, help="scenes in the warm-up run (0: all)")
    ap.add_argument(
        "--no-warmup", action="store_true", help="one timed run, compiles included (the MJX chunk times are logged)"
    )
    ap.add_argument("--task", default="top")
    ap.add_argument(
        "--chunk", type=int, default=None, help="PlannerConfig.chunk: scenes per chunk, registration one chunk ahead"
    )
    ap.add_argument("--backend", default="auto", choices=["auto", "mjx", "mujoco", "warp"], help="validation back end")
    ap.add_argument(
        "--single-backend",
        default="auto",
        choices=["auto", "mjx", "mujoco", "warp"],
        help="validation back end of the single-scene latency (default auto: C MuJoCo for a scene's few trials)",
    )
    ap.add_argument(
        "--trial-batch", type=int, default=None, help="PlannerConfig.trial_batch: most trials per MJX or Warp call"
    )
    ap.add_argument(
        "--lazy-validation",
        default="auto",
        choices=["auto", "on", "off"],
        help="PlannerConfig.lazy_validation of the batch (auto: lazy with C MuJoCo only; on: rounds, one "
        "candidate per scene each, on any back end; off: every candidate's trials in one round)",
    )
    ap.add_argument(
        "--lazy-rounds",
        type=int,
        default=None,
        help="PlannerConfig.lazy_rounds: with --lazy-validation on, after this many rounds the rest at once",
    )
    ap.add_argument(
        "--registration-device",
        default="auto",
        choices=["auto", "jax", "numpy"],
        help="PlannerConfig.registration_device of the batch",
    )
    ap.add_argument(
        "--single-registration-device",
        default="auto",
        choices=["auto", "jax", "numpy"],
        help="PlannerConfig.registration_device of the single-scene latency (auto: JAX beside a GPU, NumPy on a CPU)",
    )
    ap.add_argument("--no-validate", action="store_true", help="time without the validation trials")
    ap.add_argument("--schedule", default="full", choices=["full", "quick"], help="validation trial schedule")
    ap.add_argument("--quick", action="store_true", help="short sizes (tests)")
    ap.add_argument(
        "--keep-pool",
        action="store_true",
        help="one registration pool for the warm-up and the timed run (its processes start once)",
    )
    ap.add_argument("--tag", default="", help="suffix of the result files")
    ap.add_argument("--json", type=Path)
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results")
    args = ap.parse_args(argv)
    if args.make_views:
        print(f"wrote {make_views(args.make_views, args.views)}")
        return 0

    import logging

    from machine import device_name, device_slug, provenance, provenance_line

    logging.basicConfig(format="%(name)s: %(message)s")
    logging.getLogger("catgrasp_jax.sim.mjx_backend").setLevel(logging.INFO)
    logging.getLogger("catgrasp_jax.sim.warp_backend").setLevel(logging.INFO)
    logging.getLogger("catgrasp_jax.perception.registration_jax").setLevel(logging.INFO)  # its split

    from catgrasp_jax.data import default_model
    from catgrasp_jax.planner import PlannerConfig, plan, plan_batch, registration_pool
    from catgrasp_jax.sim import resolve_backend

    model = default_model("mug")
    from catgrasp_jax.sim.trial import TrialConfig

    trial = TrialConfig.quick() if args.schedule == "quick" else TrialConfig()
    config = PlannerConfig(
        workers=args.workers,
        validate=not args.no_validate,
        trial=trial,
        chunk=args.chunk,
        backend=args.backend,
        trial_batch=args.trial_batch,
        registration_device=args.registration_device,
        lazy_validation={"auto": None, "on": True, "off": False}[args.lazy_validation],
        lazy_rounds=args.lazy_rounds,
    )
    clouds = load_scenes(args.scenes, path=args.views)
    # One scene, after a warm-up (skipped with --repeats 0).
    single, stages_single, first_pass = [float("nan")], {}, []
    if args.repeats > 0:
        one = dataclasses.replace(
            config,
            backend=args.single_backend,
            registration_device=args.single_registration_device,
            lazy_validation=None,
        )
        # warm-up: every timed cloud once (the JAX registration compiles per size bucket)
        for k in range(args.repeats):
            t0 = time.perf_counter()
            plan(clouds[k % len(clouds)], model, args.task, one)
            first_pass.append(time.perf_counter() - t0)
        single = []
        for k in range(args.repeats):
            t0 = time.perf_counter()
            p = plan(clouds[k % len(clouds)], model, args.task, one)
            single.append(time.perf_counter() - t0)
        stages_single = p.timings
        print(f"single scene: median {np.median(single):.3f} s", flush=True)
    # The batch: a warm-up run (the same batch, or its first --warmup-scenes), then the timed run.
    keep = ExitStack()
    pool = keep.enter_context(registration_pool(model, args.workers)) if args.keep_pool else None
    t0 = time.perf_counter()
    warm_clouds = [] if args.no_warmup else clouds[: args.warmup_scenes] if args.warmup_scenes > 0 else clouds
    if warm_clouds:
        warm = plan_batch(warm_clouds, model, args.task, config, pool=pool)
        if len(warm_clouds) < len(clouds):
            # Compile the solve for the full scene count too (the warm-up's fits, no validation).
            cycled = [warm[k % len(warm)].fits for k in range(len(clouds))]
            plan_batch(clouds, model, args.task, config, fits=cycled, validate=False)
        print(f"warm-up run ({len(warm_clouds)} scenes): {time.perf_counter() - t0:.1f} s", flush=True)
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    plans = plan_batch(clouds, model, args.task, config, pool=pool)
    seconds = time.perf_counter() - t0
    keep.close()
    stages = {k: v * len(clouds) for k, v in plans[0].timings.items()}
    trials = sum(len(c.outcomes) for p in plans for c in p.candidates)
    out = {
        "command": "python benchmarks/bench_pipeline.py " + " ".join(argv if argv is not None else sys.argv[1:]),
        "device": device_name(),
        **provenance(),
        "backend": resolve_backend(args.backend),
        "single_backend": resolve_backend(args.single_backend, 1),
        "chunk": args.chunk,
        "trial_batch": args.trial_batch,
        "lazy_validation": args.lazy_validation,
        "lazy_rounds": args.lazy_rounds,
        "registration_device": args.registration_device,
        "single_registration_device": args.single_registration_device,
        "kept_pool": args.keep_pool,
        "task": args.task,
        "validate": not args.no_validate,
        "schedule": args.schedule,
        "scenes": len(clouds),
        "single_scene_seconds_median": float(np.median(single)) if args.repeats > 0 else None,
        "single_scene_first_pass_seconds": [round(t, 3) for t in first_pass],
        "single_scene_stages": {k: round(v, 4) for k, v in stages_single.items()},
        "warmup_scenes": len(warm_clouds),
        "batch_first_seconds": first,
        "batch_seconds": seconds,
        "scenes_per_s": len(clouds) / seconds,
        "batch_stages_seconds": {k: round(v, 3) for k, v in stages.items()},
        "validation_trials": trials,
        "rules": {r: sum(p.rule == r for p in plans) for r in sorted({p.rule for p in plans})},
    }
    print(json.dumps(out, indent=1))
    if not args.quick:
        args.out.mkdir(parents=True, exist_ok=True)
        slug = device_slug(out["device"])
        mode = "novalidation" if args.no_validate else args.schedule
        base = args.out / f"pipeline_{slug}_{mode}{'' if args.backend == 'auto' else '_' + args.backend}"
        base = base.with_name(
            base.name + ("" if args.chunk is None else f"_chunk{args.chunk}") + (f"_{args.tag}" if args.tag else "")
        )
        base.with_suffix(".json").write_text(json.dumps(out, indent=1))
        lines = [
            f"# End-to-end planning on {out['device']} ({out['backend']} validation, {mode})",
            "",
            f"`python benchmarks/bench_pipeline.py {' '.join(sys.argv[1:] if argv is None else argv)}`",
            "",
            (
                f"* one scene, after warm-up (registration to 7 models, solve, validation): median "
                f"{out['single_scene_seconds_median']:.3f} s over {args.repeats}; stages "
                + ", ".join(f"{k} {v:.3f} s" for k, v in out["single_scene_stages"].items())
                if args.repeats > 0
                else "* one scene: not timed (`--repeats 0`)"
            ),
            f"* {len(clouds)} scenes in one `plan_batch`: {seconds:.1f} s = **{out['scenes_per_s']:.1f} scenes/s** "
            + (
                f"(warm-up run of {len(warm_clouds)} scenes, with compiles: {first:.1f} s)"
                if warm_clouds
                else "(no warm-up: compiles included)"
            )
            + f"; {trials} validation trials",
            "* stages of the batch [s]: " + ", ".join(f"{k} {v:.1f}" for k, v in out["batch_stages_seconds"].items()),
            "",
            provenance_line(out),
        ]
        base.with_suffix(".md").write_text("\n".join(lines) + "\n")
    if args.json:
        args.json.write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
