"""One scene with each shipped model: planning time after warm-up, per model and task.

For every default model (mug, bottle, hammer, knife) and each of its tasks it plans ``--scenes``
novel objects (generator seeds 500+, in no training set) seen once by a Kinect-like camera
(``experiments.cases.make_case``), after one warm-up plan of that task (which compiles), with
the default ``PlannerConfig`` on C MuJoCo, and reports the median, p90 and max seconds of ``plan``
and the median of its stages.

    python benchmarks/bench_models.py                  # the 2-core CPU figure of the README

Writes ``benchmarks/results/models_<device>.json`` and ``.md``; keys: ``{"device", "rows": [{"model",
"task", "scenes", "median_s", "p90_s", "max_s", "stages": {...}, "trials_per_scene"}]}``.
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


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--scenes", type=int, default=6)
    parser.add_argument("--models", default="mug,bottle,hammer,knife")
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args(argv)

    from machine import device_name, device_slug

    from catgrasp_jax.data import default_model
    from catgrasp_jax.experiments.cases import make_case
    from catgrasp_jax.objects import make_object
    from catgrasp_jax.planner import plan

    rows = []
    for name in args.models.split(","):
        model = default_model(name)
        scenes = [make_case(make_object(name, 500 + k), seed=k) for k in range(args.scenes + 1)]
        for task in model.tasks:
            plan(scenes[0].cloud, model, task, backend="mujoco")  # warm-up: compiles
            seconds, stages, trials = [], [], []
            for sc in scenes[1:]:
                t0 = time.perf_counter()
                p = plan(sc.cloud, model, task, backend="mujoco")
                seconds.append(time.perf_counter() - t0)
                stages.append(p.timings)
                trials.append(sum(len(c.outcomes) for c in p.candidates))
            a = np.asarray(seconds)
            row = {
                "model": name,
                "task": task,
                "objects": len(model.objects),
                "scenes": len(a),
                "median_s": round(float(np.median(a)), 3),
                "p90_s": round(float(np.percentile(a, 90)), 3),
                "max_s": round(float(a.max()), 3),
                "stages": {k: round(float(np.median([s[k] for s in stages])), 3) for k in stages[0]},
                "trials_per_scene": float(np.mean(trials)),
            }
            rows.append(row)
            print(row)
    device = device_name()
    out = {"device": device, "command": "python benchmarks/bench_models.py " + " ".join(argv or sys.argv[1:]),
           "rows": rows}  # fmt: skip
    path = args.json or RESULTS / f"models_{device_slug(device)}.json"
    path.write_text(json.dumps(out, indent=1) + "\n")
    lines = [
        f"# One scene with each default model on {device}",
        "",
        f"`{out['command'].strip()}`; C MuJoCo validation, default `PlannerConfig` (lazy validation).",
        "",
        "| model | objects | task | median [s] | p90 [s] | max [s] | registration [s] | validation [s] | trials |",
        "|---|---:|---|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        st = r["stages"]
        lines.append(
            f"| {r['model']} | {r['objects']} | {r['task']} | {r['median_s']} | {r['p90_s']} | {r['max_s']} | "
            f"{st['registration']} | {st['validation']} | {r['trials_per_scene']:.1f} |"
        )
    path.with_suffix(".md").write_text("\n".join(lines) + "\n")
    print(f"wrote {path} and {path.with_suffix('.md')}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
