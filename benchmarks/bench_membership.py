"""Category membership: how well the two-sided fit separates a model's category from other objects.

For every default model it registers one Kinect-like view (``experiments.cases.make_case``)
of ``--objects`` novel objects of its own category (generator seeds 500+ and 700+, in no training set)
and of ``--distractors`` household boxes and cylinders (``objects.distractors``, seeds 0+ and 200+),
and reports each view's membership score (``perception.membership``: the best model's min(share of
the cloud explained, share of the visible model surface explained)), with the camera's position
known (``plan(..., viewpoint=)``) and without it (blind), and the share refused at each model's
threshold, with a histogram. The first set of seeds calibrates the thresholds (``--write-models``
stores them in the shipped models, ``info["min_membership"]``); the second set tests them.

    python benchmarks/bench_membership.py --write-models     # calibrate; the figures in the README
    python benchmarks/bench_membership.py --models mug --objects 20 --distractors 20

Writes ``benchmarks/results/membership.json`` (``{"thresholds", "rows": [{"model", "kind", "split",
"views", "viewpoint", "threshold", "refused", "scores"}]}``), ``membership.md`` and ``membership.png``.
"""

from __future__ import annotations

import argparse
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"
sys.path.insert(0, str(Path(__file__).resolve().parent))


def _scores(job: tuple[str, str, int, str]) -> tuple[float, float]:
    """(score with the camera known, blind score) of one view: (model, "own" or "distractor", seed, split)."""
    from catgrasp_jax.data import default_model
    from catgrasp_jax.experiments.cases import make_case
    from catgrasp_jax.objects import make_object
    from catgrasp_jax.objects.distractors import make_distractor
    from catgrasp_jax.perception.membership import membership_score
    from catgrasp_jax.perception.registration import (
        RegistrationParams,
        fit_coverage,
        model_voxel,
        prepare,
        register_all,
    )

    name, kind, seed, _ = job
    model = default_model(name)
    obj = make_object(name, seed) if kind == "own" else make_distractor(seed)
    scene = make_case(obj, seed=1000 + seed)
    params = RegistrationParams()
    fits = register_all(scene.cloud, list(model.clouds), params, viewpoint=scene.camera_position)
    voxel = model_voxel(list(model.clouds), params)
    observed = prepare(scene.cloud, voxel, params)
    blind = [  # every model's coverage for the most charitable camera
        fit_coverage(f, observed, prepare(cloud, voxel, params), voxel, params, None)
        for f, cloud in zip(fits, model.clouds, strict=True)
    ]
    explained = [f.explained for f in fits]
    return membership_score(explained, [f.coverage for f in fits])[0], membership_score(explained, blind)[0]


PLURAL = {"knife": "knives"}
#: Candidate thresholds of the calibration (``--write-models``).
LEVELS = (0.6, 0.65, 0.7, 0.75, 0.8, 0.85, 0.9)
#: The largest share of a category's own novel views a calibrated threshold may refuse.
OWN_REFUSED = 0.025
#: Generator seeds of the calibration and the test views (own objects, distractors).
CALIBRATION, TEST = (500, 0), (700, 200)


def calibrate(own: np.ndarray) -> float:
    """The largest of ``LEVELS`` that refuses at most ``OWN_REFUSED`` of the own-category scores."""
    ok = [t for t in LEVELS if np.mean(own < t) <= OWN_REFUSED]
    return max(ok) if ok else LEVELS[0]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--models", default="mug,bottle,hammer,knife")
    parser.add_argument("--objects", type=int, default=40, help="novel objects of each model's category, per set")
    parser.add_argument("--distractors", type=int, default=40, help="boxes and cylinders per model, per set")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--write-models", action="store_true", help="store the calibrated thresholds in the models")
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args(argv)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from report import write_report
    from tqdm.auto import tqdm

    from catgrasp_jax.data import default_model, default_model_path
    from catgrasp_jax.planner import PlannerConfig, membership_threshold
    from catgrasp_jax.training.store import update_info

    names = args.models.split(",")
    jobs = []
    for split, (own0, dis0) in (("calibration", CALIBRATION), ("test", TEST)):
        jobs += [(n, "own", own0 + k, split) for n in names for k in range(args.objects)]
        jobs += [(n, "distractor", dis0 + k, split) for n in names for k in range(args.distractors)]
    with ProcessPoolExecutor(args.workers) as pool:
        scores = list(tqdm(pool.map(_scores, jobs), total=len(jobs), desc="views", unit="view"))

    def picked(name: str, kind: str, split: str, which: int) -> np.ndarray:
        return np.array(
            [s[which] for j, s in zip(jobs, scores, strict=True) if j[0] == name and j[1] == kind and j[3] == split]
        )

    thresholds = {}
    for name in names:
        if args.write_models:
            thresholds[name] = calibrate(picked(name, "own", "calibration", 0))
            update_info(default_model_path(name), {"min_membership": thresholds[name]})
        else:
            thresholds[name] = membership_threshold(default_model(name), PlannerConfig())
    rows, lines = [], []
    lines.append(
        "Thresholds (the models' `min_membership`, calibrated on the calibration views: the largest of "
        f"{', '.join(map(str, LEVELS))} refusing at most {OWN_REFUSED:.1%} of the model's own novel views):"
        f" {', '.join(f'{n} {t:g}' for n, t in thresholds.items())}. Refused shares on the held-out test views.\n"
    )
    lines.append("| model | views of | views | camera known: refused | score min / median / max | blind: refused |")
    lines.append("|---|---|---:|---:|---|---:|")
    fig, axes = plt.subplots(1, len(names), figsize=(4.0 * len(names), 3.2), squeeze=False)
    for col, name in enumerate(names):
        t = thresholds[name]
        for kind in ("own", "distractor"):
            label = f"novel {PLURAL.get(name, name + 's')}" if kind == "own" else "boxes and cylinders"
            for split in ("calibration", "test"):
                for which, viewpoint in ((0, "known"), (1, "blind")):
                    vals = picked(name, kind, split, which)
                    rows.append(
                        {
                            "model": name,
                            "kind": kind,
                            "split": split,
                            "views": len(vals),
                            "viewpoint": viewpoint,
                            "threshold": t,
                            "refused": float(np.mean(vals < t)),
                            "scores": [round(float(v), 4) for v in vals],
                        }
                    )
            cam, blind = picked(name, kind, "test", 0), picked(name, kind, "test", 1)
            lines.append(
                f"| {name} | {label} | {len(cam)} | {np.mean(cam < t):.0%} | "
                f"{cam.min():.2f} / {np.median(cam):.2f} / {cam.max():.2f} | {np.mean(blind < t):.0%} |"
            )
            axes[0, col].hist(cam, bins=np.linspace(0, 1, 41), alpha=0.6, label=label)
        axes[0, col].axvline(t, color="k", ls="--", lw=1)
        axes[0, col].set_title(f"{name} model (test views)")
        axes[0, col].set_xlabel("membership score (camera known)")
        axes[0, col].legend(fontsize=7)
    fig.tight_layout()
    write_report(
        args.out,
        "membership",
        {"thresholds": thresholds, "rows": rows},
        "Category membership",
        "python benchmarks/bench_membership.py --write-models",
        "\n".join(lines),
        fig,
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
