"""Registration of partial views to every default mug: time per scene and accuracy per variant.

    python benchmarks/bench_registration.py                     # 56 views, every variant, PNG
    python benchmarks/bench_registration.py --quick --json out.json

Each view: a default mug (cycling through the 7) at a random table pose, a Kinect-like camera
0.6-1.0 m away, 30-45 deg up, within 80 deg of the handle's side (``perception.evaluation``), the
Kinect noise model, table segmentation; then the cloud is registered to all 7 default mugs (3 000
surface points each). Accuracy: the share of views where the true mug's own model lands within 1 cm
and 10 deg of the true pose (``self_within_1cm_10deg``) and where its epsilon is the lowest of the 7.
"Every model upright on the table": the share of all (view, model) fits whose axis is within 15 deg of
vertical and whose bottom is within 1 cm of the table (the other mugs' fits too). Variants:
``upright`` (4-DOF, 12 yaw hypotheses; the default for table-top scenes), ``6dof`` (FPFH + RANSAC +
ICP, 3 RANSAC seeds) and ``6dof_1seed`` (the paper's pipeline: one RANSAC run).

Writes ``benchmarks/results/registration.json`` + ``.md`` + ``registration.png`` (and ``--json PATH``)
with at least ``{"seconds_per_scene", "models", "self_within_1cm_10deg"}`` (of the default variant).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from catgrasp_jax.objects import default_set  # noqa: E402
from catgrasp_jax.perception import RegistrationParams, partial_view, register_all, segment_object  # noqa: E402
from catgrasp_jax.perception.evaluation import pose_error, random_table_view  # noqa: E402

VARIANTS = {
    "upright": RegistrationParams(upright=True),
    "6dof": RegistrationParams(upright=False, hypotheses=3),
    "6dof_1seed": RegistrationParams(upright=False, hypotheses=1),
}


def run(views: int, variants: list[str], seed: int):
    mugs = default_set("mug")
    models = [m.sample_surface(3000, seed=0) for m in mugs]
    rng = np.random.default_rng(seed)
    scenes = []
    for v in range(views):
        k = v % len(mugs)
        pose, cam = random_table_view(rng, float(mugs[k].mesh.bounds[1][2]))
        view = partial_view(mugs[k], pose, cam, seed=v)
        t0 = time.perf_counter()
        seg = segment_object(view.points, seed=v)
        scenes.append((k, pose, view, seg, time.perf_counter() - t0))
    register_all(scenes[0][3], models, VARIANTS[variants[0]])  # warm-up
    out = {}
    for name in variants:
        rows = []
        for k, pose, _, seg, t_seg in scenes:
            t0 = time.perf_counter()
            fits = register_all(seg, models, VARIANTS[name], seed=0)
            dt = time.perf_counter() - t0
            dpos, ang = pose_error(fits[k].transform, pose)
            tilt = [float(np.rad2deg(np.arccos(np.clip(f.transform[2, 2], -1, 1)))) for f in fits]
            bottom = [float(abs(f.transform[2, 3])) for f in fits]
            rows.append(
                {
                    "true": k,
                    "tilt_deg": tilt,
                    "bottom_m": bottom,
                    "seconds": dt,
                    "segment_seconds": t_seg,
                    "dpos_m": dpos,
                    "angle_deg": np.rad2deg(ang),
                    "lowest_epsilon": int(np.argmin([f.epsilon for f in fits])) == k,
                    "epsilon": [f.epsilon for f in fits],
                    "sigma": [f.sigma for f in fits],
                }
            )
        ok = [r["dpos_m"] < 0.01 and r["angle_deg"] < 10.0 for r in rows]
        out[name] = {
            "seconds_per_scene": float(np.median([r["seconds"] for r in rows])),
            "seconds_per_scene_mean": float(np.mean([r["seconds"] for r in rows])),
            "segment_seconds": float(np.median([r["segment_seconds"] for r in rows])),
            "self_within_1cm_10deg": float(np.mean(ok)),
            "own_model_lowest_epsilon": float(np.mean([r["lowest_epsilon"] for r in rows])),
            "all_models_upright_on_table": float(
                np.mean(
                    [t < 15.0 and b < 0.01 for r in rows for t, b in zip(r["tilt_deg"], r["bottom_m"], strict=True)]
                )
            ),
            "median_position_error_mm": float(1000 * np.median([r["dpos_m"] for r in rows])),
            "median_angle_error_deg": float(np.median([r["angle_deg"] for r in rows])),
            "views": rows,
        }
        o = out[name]
        print(
            f"{name:11s}: {o['seconds_per_scene']:.3f} s/scene (7 models), within 1 cm/10 deg "
            f"{o['self_within_1cm_10deg']:.2f}, own model lowest epsilon {o['own_model_lowest_epsilon']:.2f}, "
            f"median error {o['median_position_error_mm']:.1f} mm / {o['median_angle_error_deg']:.1f} deg",
            flush=True,
        )
    return scenes, models, out


def figure(path: Path, scene, models, variant: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    k, pose, view, seg, _ = scene
    fits = register_all(seg, models, VARIANTS[variant])
    fig = plt.figure(figsize=(14, 6.5))
    for i, fit in enumerate(fits):
        ax = fig.add_subplot(2, 4, i + 1, projection="3d")
        ax.scatter(*seg[::3].T, s=1, c="tab:blue", alpha=0.5)
        m = models[i][::6] @ fit.transform[:3, :3].T + fit.transform[:3, 3]
        ax.scatter(*m.T, s=1, c="tab:orange", alpha=0.5)
        ax.set_title(
            f"model {i}{' (true)' if i == k else ''}\neps {fit.epsilon:.4f} m², sigma {fit.sigma:.1e}", fontsize=8
        )
        ax.set_box_aspect((1, 1, 1))
        c = seg.mean(axis=0)
        for setter, j in ((ax.set_xlim, 0), (ax.set_ylim, 1), (ax.set_zlim, 2)):
            setter(c[j] - 0.07, c[j] + 0.07)
        ax.view_init(25, np.rad2deg(np.arctan2(*(view.camera.position[[1, 0]] - c[[1, 0]]))))
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_zticks([])
    ax = fig.add_subplot(2, 4, 8)
    d = view.depth.copy()
    d[d == 0] = np.nan
    ax.imshow(d, cmap="viridis")
    ax.set_title("noisy depth view (m)", fontsize=8)
    ax.axis("off")
    fig.suptitle(f"Partial view of default mug {k} (blue) and every default mug registered to it (orange), {variant}")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="7 views, the default variant only, no PNG")
    ap.add_argument("--views", type=int, default=None, help="number of views (default 56)")
    ap.add_argument("--variants", nargs="*", choices=list(VARIANTS), default=None)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", type=Path)
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results")
    args = ap.parse_args(argv)
    views = args.views or (7 if args.quick else 56)
    variants = args.variants or (["upright"] if args.quick else list(VARIANTS))
    scenes, models, out = run(views, variants, args.seed)
    default = "upright" if "upright" in out else variants[0]
    report = {
        "seconds_per_scene": out[default]["seconds_per_scene"],
        "models": len(models),
        "self_within_1cm_10deg": out[default]["self_within_1cm_10deg"],
        "default_variant": default,
        "views": views,
        "variants": {k: {kk: vv for kk, vv in v.items() if kk != "views"} for k, v in out.items()},
        "per_view": {k: v["views"] for k, v in out.items()},
    }
    if not args.quick:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "registration.json").write_text(json.dumps(report, indent=2))
        lines = [
            "# Registration: partial views of the default mugs against all 7 default mugs",
            "",
            f"{views} views (`python benchmarks/bench_registration.py`); 2-core CPU, open3d.",
            "",
            "| variant | s / scene (7 models, median) | within 1 cm & 10° | own model lowest ε | median error "
            "| every model upright on the table |",
            "|---|---:|---:|---:|---:|---:|",
        ]
        for k, v in out.items():
            lines.append(
                f"| {k} | {v['seconds_per_scene']:.3f} | {v['self_within_1cm_10deg']:.2f} | "
                f"{v['own_model_lowest_epsilon']:.2f} | {v['median_position_error_mm']:.1f} mm / "
                f"{v['median_angle_error_deg']:.1f}° | {v['all_models_upright_on_table']:.2f} |"
            )
        (args.out / "registration.md").write_text("\n".join(lines) + "\n")
        figure(args.out / "registration.png", scenes[3], models, default)
        figure(ROOT / "docs" / "registration.png", scenes[3], models, default)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
