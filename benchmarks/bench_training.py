"""Wall time to train a category model, and the covariance exploration's trials per second.

    python benchmarks/bench_training.py                          # the default mug model, this machine
    python benchmarks/bench_training.py --objects 2 --quick --json out.json

Trains with ``catgrasp_jax.training.train_category`` (``backend="auto"``: C MuJoCo on a CPU, MJX on a
GPU) and writes its wall time; then times one more ``explore_covariance`` call on the first object's
demonstrations alone for the exploration's trials/s (``--no-exploration``: skipped) and writes again:
``benchmarks/results/training_<device>.json`` + ``.md`` (and ``--json PATH``) with ``{"device",
"category", "objects", "demonstrations", "seconds", "exploration_trials_per_s", "left_out"}``.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from machine import device_name, device_slug, provenance, provenance_line  # noqa: E402

from catgrasp_jax.sim import resolve_backend  # noqa: E402
from catgrasp_jax.sim.setup import build_setup  # noqa: E402
from catgrasp_jax.sim.trial import TrialConfig  # noqa: E402
from catgrasp_jax.training.demonstrations import ExplorationConfig, explore_covariance  # noqa: E402
from catgrasp_jax.training.inspect import tightness_table  # noqa: E402
from catgrasp_jax.training.train import train_category  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--category", default="mug")
    ap.add_argument("--objects", type=int, default=None, help="first N objects of the default set (default: all)")
    ap.add_argument("--samples", type=int, default=32)
    ap.add_argument("--quick", action="store_true", help="short trial schedule")
    ap.add_argument("--backend", default="auto", choices=["auto", "mjx", "mujoco", "warp"])
    ap.add_argument("--tag", default="", help="suffix of the result files (e.g. first, cached)")
    ap.add_argument("--no-exploration", action="store_true", help="skip timing the extra exploration")
    ap.add_argument("--verbose", action="store_true", help="log every trial call of the batched back ends (time, size)")
    ap.add_argument("--json", type=Path)
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results")
    args = ap.parse_args(argv)
    if args.verbose:
        logging.basicConfig(format="%(relativeCreated)9.0f ms %(name)s: %(message)s")
        for name in ("catgrasp_jax.sim.mjx_backend", "catgrasp_jax.sim.warp_backend"):
            logging.getLogger(name).setLevel(logging.INFO)
    config = TrialConfig.quick() if args.quick else TrialConfig()
    report: list[str] = []
    t0 = time.perf_counter()
    model = train_category(
        args.category,
        num_objects=args.objects,
        samples=args.samples,
        config=config,
        backend=args.backend,
        progress=False,
        report=report,
    )
    seconds = time.perf_counter() - t0
    out = {
        "command": "python benchmarks/bench_training.py " + " ".join(argv if argv is not None else sys.argv[1:]),
        "device": device_name(),
        **provenance(),
        "backend": resolve_backend(args.backend),
        "category": args.category,
        "objects": len(model.objects),
        "demonstrations": len(model.demonstrations),
        "seconds": seconds,
        "schedule": "quick" if args.quick else "default",
        "exploration_trials": None,
        "exploration_trials_per_s": None,
        "left_out": report,
    }
    # The training figure is written first: a run stopped during the extra exploration keeps it.
    _write(out, model, args)
    if not args.no_exploration:
        first = [d for d in model.demonstrations if d.object_index == 0]
        cfg = ExplorationConfig()
        scene = build_setup(model.objects[0])
        t1 = time.perf_counter()
        explore_covariance(scene, first, cfg, config, args.backend)
        t_explore = time.perf_counter() - t1
        out["exploration_trials"] = len(first) * (6 * 2 * len(cfg.position_steps) + 12 * (2**cfg.bisections - 1))
        out["exploration_trials_per_s"] = out["exploration_trials"] / t_explore if t_explore > 0 else None
        _write(out, model, args)
    print(json.dumps({k: v for k, v in out.items() if k != "left_out"}, indent=1))
    for line in report:
        print("left out:", line)
    return 0


def _write(out: dict, model, args) -> None:
    """``training_<device>[_tag].json`` + ``.md`` (full runs of the whole default set only), ``--json``."""
    if not args.quick and args.objects is None:
        tag = device_slug(out["device"]) + (f"_{args.tag}" if args.tag else "")
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / f"training_{tag}.json").write_text(json.dumps(out, indent=2))
        cache = os.environ.get("JAX_COMPILATION_CACHE_DIR", "off")
        rate = out["exploration_trials_per_s"]
        explore = (
            f"- covariance exploration: {rate:.1f} trials/s ({out['exploration_trials']} trials for object 0)"
            if rate is not None
            else "- covariance exploration: not timed"
        )
        md = (
            [
                f"# Training the default {args.category} model: {out['device']}",
                "",
                f"`{out['command']}` ({out['backend']} back end, {out['schedule']} "
                f"schedule; JAX compilation cache: {cache}).",
                "",
                provenance_line(out),
                "",
                f"- wall time: {out['seconds']:.1f} s for {out['objects']} objects, {out['demonstrations']} "
                "demonstrations",
                explore,
                "",
                "Left out:",
                "",
            ]
            + ([f"- {line}" for line in out["left_out"]] or ["- none"])
            + [
                "",
                "Eq. 6 tightness per task (the paper observes handle grasps tighter than top grasps):",
                "",
                "```",
                tightness_table(model),
                "```",
            ]
        )
        (args.out / f"training_{tag}.md").write_text("\n".join(md) + "\n")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(out, indent=2))


if __name__ == "__main__":
    raise SystemExit(main())
