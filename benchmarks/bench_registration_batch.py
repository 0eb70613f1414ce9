"""Registration in JAX: scenes x models per second on the device, and agreement with the NumPy path.

    python benchmarks/bench_pipeline.py --make-views 40              # the views, once (needs open3d)
    python benchmarks/bench_registration_batch.py --scenes 1000      # on a GPU: the figure of issue 19
    python benchmarks/bench_registration_batch.py --scenes 16 --check 4

The scenes are ``bench_pipeline.load_scenes`` (saved views of novel mugs moved on the table), the
models the shipped mug model's 7 clouds. Host preparation (down-sampling, the ICP subsets, padding)
is timed apart from the device program (``perception.registration_jax.register_padded``, warm: the
first call compiles and is reported as ``first_seconds``); ``--chunk`` scenes go to the device per
call. ``--check K`` registers the first K scenes with the NumPy path (``registration.register_all``)
as well and reports the largest position and yaw differences of the fits.

Writes ``benchmarks/results/registration_batch_<device>[_<tag>].json`` and ``.md`` (``{"device", "scenes",
"models", "chunk", "host_seconds", "device_seconds", "first_seconds", "scenes_per_s",
"scene_models_per_s", "check": {"scenes", "max_position_m", "max_yaw_deg"}}``).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))


def model_clouds(path: Path) -> list[np.ndarray]:
    """A model store's registration clouds, read without the rest of the store (no trimesh needed)."""
    import json

    count = len(json.loads((path / "model.json").read_text())["objects"])
    with np.load(path / "arrays.npz") as npz:
        return [np.asarray(npz[f"cloud{k}"], dtype=np.float64) for k in range(count)]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--scenes", type=int, default=1000)
    parser.add_argument("--chunk", type=int, default=250, help="scenes per device call")
    parser.add_argument("--check", type=int, default=8, help="scenes also registered by the NumPy path")
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results")
    parser.add_argument("--tag", default="", help="appended to the result files' names")
    args = parser.parse_args(argv)

    import jax
    from bench_pipeline import load_scenes
    from machine import device_name, device_slug, provenance, provenance_line
    from report import write_report

    from catgrasp_jax.data import default_model_path
    from catgrasp_jax.perception.registration import RegistrationParams, register_all
    from catgrasp_jax.perception.registration_jax import prepare_batch, register_batch, register_padded

    params = RegistrationParams()
    clouds = load_scenes(args.scenes)
    models = model_clouds(default_model_path("mug"))
    t0 = time.perf_counter()
    batch = prepare_batch(clouds, models, params, chunk=args.chunk)
    jax.block_until_ready(batch.chunks)
    host_seconds = time.perf_counter() - t0
    chunks, mod_d, voxel = batch.chunks, batch.models, batch.voxel

    def run_all():
        out = [register_padded(*c, *mod_d, voxel, params) for c in chunks]
        jax.block_until_ready(out)
        return out

    t0 = time.perf_counter()
    register_padded(*chunks[0], *mod_d, voxel, params).transform.block_until_ready()
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    run_all()
    device_seconds = time.perf_counter() - t0

    check = {"scenes": 0, "max_position_m": None, "max_yaw_deg": None}
    if args.check:
        k = min(args.check, len(clouds))
        got = register_batch(clouds[:k], models, params)
        worst_p, worst_y = 0.0, 0.0
        for c, row in zip(clouds[:k], got, strict=True):
            for fa, fb in zip(register_all(c, models, params), row, strict=True):
                worst_p = max(worst_p, float(np.linalg.norm(fa.transform[:3, 3] - fb.transform[:3, 3])))
                ya = np.arctan2(fa.transform[1, 0], fa.transform[0, 0])
                yb = np.arctan2(fb.transform[1, 0], fb.transform[0, 0])
                worst_y = max(worst_y, abs(float((ya - yb + np.pi) % (2 * np.pi) - np.pi)))
        check = {"scenes": k, "max_position_m": worst_p, "max_yaw_deg": float(np.degrees(worst_y))}
    device = device_name()
    from jax.extend import backend

    platform = backend.get_backend().platform_version  # e.g. "cuda 13000"
    result = {
        "device": device,
        "jax": jax.__version__,
        "platform": platform,
        **provenance(),
        "scenes": len(clouds),
        "models": len(models),
        "chunk": args.chunk,
        "host_seconds": round(host_seconds, 3),
        "device_seconds": round(device_seconds, 4),
        "first_seconds": round(first, 2),
        "scenes_per_s": round(len(clouds) / device_seconds, 1),
        "scene_models_per_s": round(len(clouds) * len(models) / device_seconds, 1),
        "check": check,
    }
    table = "\n".join(
        [
            f"{device}, JAX {jax.__version__} ({platform}): {len(clouds)} scenes x {len(models)} models x "
            f"{params.yaw_hypotheses} yaws, {args.chunk} scenes per call.\n",
            "| host preparation [s] | device [s] | first call (compile) [s] | scenes/s | scene-models/s |",
            "|---:|---:|---:|---:|---:|",
            f"| {host_seconds:.2f} | {device_seconds:.3f} | {first:.1f} | {result['scenes_per_s']:.0f} | "
            f"{result['scene_models_per_s']:.0f} |",
            "",
            f"Against the NumPy path on {check['scenes']} scenes: largest difference "
            + (
                f"{check['max_position_m'] * 1000:.3f} mm, {check['max_yaw_deg']:.3f} deg."
                if check["scenes"]
                else "not checked."
            ),
            "",
            provenance_line(result),
        ]
    )
    cmd = (
        "python benchmarks/bench_registration_batch.py "
        + f"--scenes {args.scenes} --chunk {args.chunk} --check {args.check}"
        + (f" --tag {args.tag}" if args.tag else "")
    )
    stem = f"registration_batch_{device_slug(device)}" + (f"_{args.tag}" if args.tag else "")
    write_report(args.out, stem, result, "Registration in JAX", cmd, table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
