"""MJX's two implementations on the grasp trial's setup: steps per second of the trial's own rollout.

    python benchmarks/bench_warp.py                          # GPU: batch 4096, both implementations
    python benchmarks/bench_warp.py --batch 8 --steps 50     # a check that both run (CPU)

MJX runs a model through JAX (``impl="jax"``, the trial back end today) or through MuJoCo Warp's CUDA
kernels (``impl="warp"``, needs ``warp-lang``). This measures what the second would give the trial
before it is built as a back end: the default mug setup, the probe poses (``testing.probes``) tiled to
``--batch`` worlds, the hand placed and then driven by the trial's controls (``trial.step_controls``:
the close, the lift and the first disturbance of the default schedule, ``--steps`` of them) as one
``lax.scan`` of a ``vmap``-ed ``mjx.step``, compiled once, then timed. Both implementations get the
same model, the same placements and the same controls; the object's height and shift at the end are
compared between them (the two integrate the same equations with different collision and solver
kernels, so they agree in distribution, not to the bit).

Figures: ``steps_per_s`` (world steps per second) and its ``trials_per_s`` equivalent (a default
trial is ``make_schedule(...).steps`` steps). Writes ``benchmarks/results/warp_<device>.{json,md}``
(and ``--json PATH``): ``{"device", "batch", "steps", "runs": [{"impl", "compile_s", "seconds",
"steps_per_s", "trials_per_s"}], "agreement": {...}}``.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from machine import device_name, device_slug  # noqa: E402

with contextlib.redirect_stdout(io.StringIO()):
    from mujoco import mjx  # noqa: E402

from catgrasp_jax.objects import make_object  # noqa: E402
from catgrasp_jax.sim.mjx_backend import open_hand_data, with_controls  # noqa: E402
from catgrasp_jax.sim.setup import build_setup  # noqa: E402
from catgrasp_jax.sim.trial import TrialConfig, batch_inputs, make_schedule, step_controls  # noqa: E402
from catgrasp_jax.testing.probes import probe_poses  # noqa: E402


def rollout_function(setup, impl: str, steps: int, batch: int, njmax: int):
    """jit((hand7, obj7, spread) (B, ...) -> final qpos (B, nq)) for one implementation."""
    m = setup.model
    mx = mjx.put_model(m, impl=impl)
    sched = make_schedule(setup, TrialConfig())
    rows = tuple(jnp.asarray(a[:steps]) for a in (sched.flex, sched.lift, sched.accel, sched.hold))
    mass = jnp.float32(setup.obj.mass)
    extra = {"naconmax": batch * int(m.nconmax if m.nconmax > 0 else 48), "njmax": njmax} if impl == "warp" else {}

    def place(hand7, obj7, spread):
        return mjx.forward(mx, open_hand_data(setup, mjx.make_data(m, impl=impl, **extra), hand7, obj7, spread))

    def controlled_step(d, row, hand7, obj7, spread):
        c = step_controls(setup, *row, hand7, obj7, spread, mass, fingers=jnp.ones(3), xp=jnp)
        return mjx.step(mx, with_controls(d, c))

    def run(hand7, obj7, spread):
        d = jax.vmap(place)(hand7, obj7, spread)
        step = jax.vmap(controlled_step, in_axes=(0, None, 0, 0, 0))

        def body(d, row):
            return step(d, row, hand7, obj7, spread), None

        return jax.lax.scan(body, d, rows)[0].qpos

    return jax.jit(run)


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--batch", type=int, default=4096, help="worlds per call")
    ap.add_argument("--steps", type=int, default=None, help="steps per world (default: close + lift + one disturbance)")
    ap.add_argument("--impls", nargs="*", default=["jax", "warp"], choices=["jax", "warp"])
    ap.add_argument("--njmax", type=int, default=256, help="Warp: constraint rows per world")
    ap.add_argument("--repeats", type=int, default=2, help="timed calls after the first (best of them)")
    ap.add_argument("--json", default=None, help="also write the results here")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results"))
    args = ap.parse_args(argv)

    obj = make_object("mug", 0)
    setup = build_setup(obj)
    sched = make_schedule(setup, TrialConfig())
    steps = args.steps or (
        sched.close_steps + sched.lift_steps + int(round(TrialConfig().disturb_time / setup.model.opt.timestep))
    )
    poses, spreads, _ = probe_poses(obj)
    reps = -(-args.batch // len(poses))
    poses, spreads = np.tile(poses, (reps, 1))[: args.batch], np.tile(spreads, reps)[: args.batch]
    hand7, obj7, spread, _ = batch_inputs(setup, poses, None, spreads, TrialConfig())
    inputs = tuple(jnp.asarray(a, jnp.float32) for a in (hand7, obj7, spread))
    out = {
        "device": device_name(),
        "scene": obj.name,
        "batch": args.batch,
        "steps": steps,
        "trial_steps": int(sched.steps),
        "command": "python benchmarks/bench_warp.py " + " ".join(argv or sys.argv[1:]),
        "runs": [],
    }
    finals = {}
    for impl in args.impls:
        fn = rollout_function(setup, impl, steps, args.batch, args.njmax)
        t0 = time.perf_counter()
        q = np.asarray(jax.block_until_ready(fn(*inputs)))
        compile_s = time.perf_counter() - t0
        best = np.inf
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            q = np.asarray(jax.block_until_ready(fn(*inputs)))
            best = min(best, time.perf_counter() - t0)
        finals[impl] = q
        sps = args.batch * steps / best
        run = {
            "impl": impl,
            "compile_s": round(compile_s, 2),
            "seconds": round(best, 3),
            "steps_per_s": round(sps),
            "trials_per_s": round(sps / sched.steps, 1),
            "finite": float(np.mean(np.all(np.isfinite(q), axis=1))),
        }
        out["runs"].append(run)
        print(json.dumps(run), flush=True)
    if len(finals) == 2:
        a, b = (finals[k][:, setup.object_qpos : setup.object_qpos + 3] for k in ("jax", "warp"))
        lifted_a, lifted_b = a[:, 2] - obj7[:, 2] > 0.02, b[:, 2] - obj7[:, 2] > 0.02
        out["agreement"] = {
            "lifted_jax": float(lifted_a.mean()),
            "lifted_warp": float(lifted_b.mean()),
            "lifted_same": float(np.mean(lifted_a == lifted_b)),
            "median_object_gap_m": float(np.median(np.linalg.norm(a - b, axis=1))),
        }
        print(json.dumps(out["agreement"]))
    if len(out["runs"]) == 2:
        out["warp_speedup"] = round(out["runs"][1]["steps_per_s"] / out["runs"][0]["steps_per_s"], 2)
    dest = Path(args.out)
    dest.mkdir(parents=True, exist_ok=True)
    slug = device_slug(out["device"])
    (dest / f"warp_{slug}.json").write_text(json.dumps(out, indent=2) + "\n")
    lines = [
        f"# MJX JAX vs MJX Warp on the trial setup: {out['device']}",
        "",
        f"Setup {obj.name}, batch {args.batch}, {steps} steps of the trial's controls per world "
        f"(a whole default trial is {sched.steps}). Command: `{out['command']}`.",
        "",
        "| impl | compile [s] | run [s] | steps/s | trials/s equivalent |",
        "|---|---:|---:|---:|---:|",
    ]
    lines += [
        f"| {r['impl']} | {r['compile_s']} | {r['seconds']} | {r['steps_per_s']} | {r['trials_per_s']} |"
        for r in out["runs"]
    ]
    if "agreement" in out:
        lines += ["", f"Agreement at the end: {out['agreement']}"]
    (dest / f"warp_{slug}.md").write_text("\n".join(lines) + "\n")
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2) + "\n")
    return out


if __name__ == "__main__":
    main()
