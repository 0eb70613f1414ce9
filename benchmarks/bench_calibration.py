"""Calibration of the expected success: how often a plan that expects p succeeds on the true object.

For every default model and task it plans one Kinect-like view (``experiments.cases.make_case``)
of ``--objects`` novel objects (generator seeds 500+ and 700+, in no training set; for the mug model
also ``--imported`` novel mugs imported from defective meshes: open, unmerged, millimetres) with the
default ``PlannerConfig`` (C MuJoCo), and runs the chosen grasp on the true object at its true pose
(``experiments.scoring.score_grasps``, the full trial schedule).

The chosen candidate's expected stability (its share of the registered training models it held on)
is optimistic where the true object differs from every model (knives; mug handles). The first split
measures, per model and task, the success rate over the mean expected stability: the calibration
factor (``--write-models`` stores it, ``info["success_scale_<task>"]``; ``Plan.expected_success`` is
the stability times it). The second split tests it: a reliability diagram (success rate against the
prediction, in bins) of both estimates, and among the plans predicted >= 0.5 the success rate and
the mean prediction.

    python benchmarks/bench_calibration.py --write-models   # calibrate; the figures in the README
    python benchmarks/bench_calibration.py --objects 10 --models mug

Writes ``benchmarks/results/calibration.json`` (``{"rows": [{"model", "task", "object", "split",
"status", "stability", "expected_success", "success"}], "summary": {...}}``), ``calibration.md`` and
``calibration.png``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"
sys.path.insert(0, str(Path(__file__).resolve().parent))
BINS = (0.0, 0.25, 0.5, 0.75, 1.0 + 1e-9)


def defective_mug(k: int):
    """Novel mug ``800 + k`` as a downloaded mesh would come: open (no bottom faces), an unmerged
    triangle soup, or in millimetres, by ``k % 3``; imported (``objects.import_mesh``, quick CoACD)."""
    import trimesh

    from catgrasp_jax.objects import import_mesh, make_object

    mesh = make_object("mug", 800 + k).mesh
    scale = None
    if k % 3 == 0:
        keep = ~((mesh.face_normals[:, 2] < -0.9) & (mesh.triangles_center[:, 2] < 1e-6))
        mesh = trimesh.Trimesh(mesh.vertices, mesh.faces[keep])
    elif k % 3 == 1:
        tri = mesh.vertices[mesh.faces].reshape(-1, 3)
        mesh = trimesh.Trimesh(tri, np.arange(len(tri)).reshape(-1, 3), process=False)
    else:
        mesh = mesh.copy()
        mesh.apply_scale(1000.0)
        scale = 0.001
    return import_mesh(mesh, name=f"imported_mug_{k}", scale=scale, category="mug", density=2300.0, fast=True)


#: Generator seeds of the calibration and the test objects (the imported mugs: 800+ and 900+).
SPLITS = {"calibration": (500, 800), "test": (700, 900)}


def _plan_and_score(name: str, task: str, objects: list, seed: int) -> list[dict]:
    """Plan one view of each object with the default model, score the grasp on the true object."""
    from catgrasp_jax.data import default_model
    from catgrasp_jax.experiments.cases import make_case
    from catgrasp_jax.experiments.scoring import score_grasps
    from catgrasp_jax.planner import plan_batch
    from catgrasp_jax.sim.trial import SUCCESS

    scenes = [make_case(o, seed=seed + k) for k, o in enumerate(objects)]
    plans = plan_batch(
        [s.cloud for s in scenes],
        default_model(name),
        task,
        viewpoints=[s.camera_position for s in scenes],
        backend="mujoco",
        workers=1,
    )
    scores = score_grasps(
        scenes, np.stack([p.pose for p in plans]), np.array([p.spread for p in plans]), backend="mujoco"
    )
    rows = []
    for s, p, sc in zip(scenes, plans, scores, strict=True):
        stab = p.candidate.stability
        rows.append(
            {
                "model": name,
                "task": task,
                "object": s.obj.name,
                "status": p.status,
                "stability": None if np.isnan(stab) else float(stab),
                "success": bool(sc.outcome == SUCCESS),
            }
        )
    return rows


def reliability(p: np.ndarray, ok: np.ndarray) -> list[dict]:
    """Plans, mean predicted and success rate per ``BINS`` bin of the predicted values ``p``."""
    bins = []
    for lo, hi in zip(BINS[:-1], BINS[1:], strict=True):
        sel = (p >= lo) & (p < hi)
        bins.append(
            {
                "from": lo,
                "to": min(hi, 1.0),
                "plans": int(sel.sum()),
                "mean_predicted": float(p[sel].mean()) if sel.any() else None,
                "success_rate": float(ok[sel].mean()) if sel.any() else None,
            }
        )
    return bins


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--models", default="mug,bottle,hammer,knife")
    parser.add_argument("--objects", type=int, default=24, help="novel objects per model and task, per split")
    parser.add_argument("--imported", type=int, default=6, help="defective imported mug meshes per split (mug model)")
    parser.add_argument("--write-models", action="store_true", help="store the calibration factors in the models")
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args(argv)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from report import write_report
    from tqdm.auto import tqdm

    from catgrasp_jax.data import default_model, default_model_path
    from catgrasp_jax.objects import make_object
    from catgrasp_jax.planner import success_scale
    from catgrasp_jax.training.store import update_info

    t0 = time.perf_counter()
    names = args.models.split(",")
    jobs = [(n, t) for n in names for t in default_model(n).tasks]
    rows = []
    for split, (base, imported_base) in SPLITS.items():
        imported = [defective_mug(imported_base - 800 + k) for k in range(args.imported)] if "mug" in names else []
        for name, task in tqdm(jobs, desc=f"{split}: model/task", unit="task"):
            objects = [make_object(name, base + k) for k in range(args.objects)]
            if name == "mug":
                objects += imported
            for r in _plan_and_score(name, task, objects, seed=3000 + base):
                rows.append({**r, "split": split})
    scales = {}
    for name, task in jobs:
        sel = [r for r in rows if r["split"] == "calibration" and r["model"] == name and r["task"] == task]
        sel = [r for r in sel if r["stability"] is not None]
        if args.write_models and sel:
            mean_p = float(np.mean([r["stability"] for r in sel]))
            rate = float(np.mean([r["success"] for r in sel]))
            scales[f"{name}/{task}"] = round(min(1.0, max(0.05, rate / mean_p)), 3) if mean_p > 0 else 1.0
            update_info(default_model_path(name), {f"success_scale_{task}": scales[f"{name}/{task}"]})
        else:
            scales[f"{name}/{task}"] = success_scale(default_model(name), task)
    for r in rows:
        r["expected_success"] = (
            None if r["stability"] is None else min(1.0, scales[f"{r['model']}/{r['task']}"] * r["stability"])
        )
    seconds = time.perf_counter() - t0
    test = [r for r in rows if r["split"] == "test" and r["stability"] is not None]
    ok = np.array([r["success"] for r in test], dtype=float)
    raw = np.array([r["stability"] for r in test])
    cal = np.array([r["expected_success"] for r in test])
    summary = {"plans": len(rows), "seconds": round(seconds, 1), "scales": scales}
    for label, p in (("raw", raw), ("calibrated", cal)):
        conf = p >= 0.5
        summary[label] = {
            "confident": int(conf.sum()),
            "success_rate": float(ok[conf].mean()) if conf.any() else None,
            "mean_predicted": float(p[conf].mean()) if conf.any() else None,
            "bins": reliability(p, ok),
        }

    def fmt(x):
        return "-" if x is None else f"{x:.2f}"

    lines = [
        f"{len(rows)} plans of novel objects ({args.objects} generator objects per model, task and split, and "
        f"{args.imported} imported defective mug meshes per split for the mug model), {seconds:.0f} s on the 2-core "
        "CPU. The factors (success rate / mean expected stability per task on the calibration split): "
        + ", ".join(f"{k} {v:g}" for k, v in scales.items())
        + ". Figures on the held-out test split.\n",
    ]
    for label in ("raw", "calibrated"):
        sm = summary[label]
        name = "expected stability (raw)" if label == "raw" else "expected success (calibrated)"
        lines += [
            f"**{name}**: of {sm['confident']} plans predicted >= 0.5, {fmt(sm['success_rate'])} succeeded on the "
            f"true object, predicted {fmt(sm['mean_predicted'])}.\n",
            f"| {name} | plans | mean predicted | success on the true object |",
            "|---|---:|---:|---:|",
            *[
                f"| {b['from']:.2f}-{b['to']:.2f} | {b['plans']} | {fmt(b['mean_predicted'])} | "
                f"{fmt(b['success_rate'])} |"
                for b in sm["bins"]
            ],
            "",
        ]
    lines += [
        "| model / task | test plans | success | mean expected stability | mean expected success |",
        "|---|---:|---:|---:|---:|",
    ]
    for name, task in jobs:
        sel = [r for r in test if r["model"] == name and r["task"] == task]
        if sel:
            lines.append(
                f"| {name} / {task} | {len(sel)} | {np.mean([r['success'] for r in sel]):.2f} | "
                f"{np.mean([r['stability'] for r in sel]):.2f} | {np.mean([r['expected_success'] for r in sel]):.2f} |"
            )
    fig, ax = plt.subplots(figsize=(4.4, 4.2))
    ax.plot([0, 1], [0, 1], "k--", lw=1, label="calibrated")
    for label, style in (("raw", "s:"), ("calibrated", "o-")):
        bins = [b for b in summary[label]["bins"] if b["plans"]]
        xs, ys = [b["mean_predicted"] for b in bins], [b["success_rate"] for b in bins]
        ax.plot(xs, ys, style, label="expected stability" if label == "raw" else "expected success")
        for b in bins:
            ax.annotate(
                str(b["plans"]),
                (b["mean_predicted"], b["success_rate"]),
                fontsize=7,
                xytext=(4, -9),
                textcoords="offset points",
            )
    ax.set_xlabel("predicted (chosen grasp)")
    ax.set_ylabel("success on the true object")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.set_title("reliability, held-out novel objects")
    ax.legend(fontsize=8)
    fig.tight_layout()
    write_report(
        args.out,
        "calibration",
        {"rows": rows, "summary": summary},
        "Calibration of the expected success",
        "python benchmarks/bench_calibration.py --write-models",
        "\n".join(lines),
        fig,
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
