"""Batched planning throughput: scenes per second of the multistart optimiser.

For N = 1, 10, 100, 1 000, 10 000 synthetic mug scenes (7 models, one start
per model, Laplace density, default L-BFGS, table bound z >= 0.05 m) it times
one ``solve`` call over the whole batch: the first call (compile + run) and
the best of ``--repeats`` further calls (run only).  ``compile_s`` is the
first call minus a run.  Scene generation is not timed.

    python benchmarks/bench_planning.py                  # CPU
    python benchmarks/bench_planning.py --device         # the default JAX device (GPU if present)

Writes ``--json`` (default ``benchmarks/results/planning_<device>.json``) and a
markdown table beside it; keys: ``{"device", "runs": [{"scenes", "scenes_per_s",
"compile_s"}]}``.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
import time
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--sizes", default="1,10,100,1000,10000")
    parser.add_argument("--device", action="store_true", help="run on JAX's default device (GPU if present)")
    parser.add_argument("--density", default="laplace")
    parser.add_argument("--solver", default="lbfgs")
    parser.add_argument("--task", default="top")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args(argv)
    if not args.device:
        os.environ["JAX_PLATFORMS"] = "cpu"

    import jax
    import numpy as np

    from catgrasp_jax.objective import ObjectiveConfig
    from catgrasp_jax.optimize import Bounds, solve
    from catgrasp_jax.testing.synthetic import synthetic_scenes

    dev = jax.devices()[0]
    if dev.platform == "cpu":
        from bench_optimizers import cpu_name

        device = f"cpu: {cpu_name()}"
    else:
        device = f"{dev.platform}: {dev.device_kind}"
    config = ObjectiveConfig(density=args.density)
    bounds = Bounds.table(0.05)
    runs = []
    print(f"[bench_planning] {device}, {args.solver}, {args.density}, task {args.task}", flush=True)
    for n in [int(s) for s in args.sizes.split(",") if s]:
        scenes = jax.device_put(synthetic_scenes(n, seed=args.seed))
        start = time.perf_counter()
        result = jax.block_until_ready(solve(scenes, config, args.task, solver=args.solver, bounds=bounds))
        first = time.perf_counter() - start
        times = []
        for _ in range(args.repeats):
            start = time.perf_counter()
            result = jax.block_until_ready(solve(scenes, config, args.task, solver=args.solver, bounds=bounds))
            times.append(time.perf_counter() - start)
        run = min(times)
        row = {
            "scenes": n,
            "scenes_per_s": n / run,
            "seconds": run,
            "compile_s": max(first - run, 0.0),
            "finite": bool(np.all(np.isfinite(np.asarray(result.pose)))),
        }
        runs.append(row)
        print(
            f"  N={n:>6}: {row['scenes_per_s']:>12.1f} scenes/s  ({run:.4f} s/batch, compile {row['compile_s']:.2f} s)",
            flush=True,
        )
    tag = re.sub(r"[^A-Za-z0-9]+", "_", dev.device_kind if dev.platform != "cpu" else "cpu").strip("_").lower()
    path = args.json or RESULTS / f"planning_{tag}.json"
    report = {
        "device": device,
        "solver": args.solver,
        "density": args.density,
        "task": args.task,
        "jax": jax.__version__,
        "runs": runs,
        "command": "python benchmarks/bench_planning.py " + " ".join(argv if argv is not None else sys.argv[1:]),
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(report, indent=2) + "\n")
    lines = [
        f"# Planning throughput on {device}",
        "",
        f"`{report['command']}` ({args.solver}, {args.density})",
        "",
        "| scenes | scenes/s | s / batch | compile s |",
        "|---:|---:|---:|---:|",
    ]
    lines += [f"| {r['scenes']} | {r['scenes_per_s']:.1f} | {r['seconds']:.4f} | {r['compile_s']:.2f} |" for r in runs]
    path.with_suffix(".md").write_text("\n".join(lines) + "\n")
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    sys.exit(main())
