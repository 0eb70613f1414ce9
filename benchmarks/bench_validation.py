"""Grasp-trial throughput (MJX batched; C MuJoCo serial and threaded) and MJX/C parity.

    python benchmarks/bench_validation.py                  # full: default trial schedule
    python benchmarks/bench_validation.py --quick --json out.json   # <= 5 min on a 2-core CPU

Setup: default mug 0 (``catgrasp_jax.objects.make_mug(0)``), probe poses from
``catgrasp_jax.testing.probes.probe_poses`` (good and bad). Throughput counts whole trials of the chosen
schedule (default: ``TrialConfig``'s, the six disturbances one after another) after compilation. Parity: the share of
probe poses on which both back ends give the same outcome; the disagreements are listed.

Writes ``benchmarks/results/validation_<device>.json`` + ``.md`` (and ``--json PATH``) with at least
``{"device", "parity": {"n", "agreement"}, "runs": [{"backend", "batch", "trials_per_s"}]}``.

Runs of one card made apart (say MJX-JAX with C MuJoCo in one, Warp in another) join into that card's
file with ``--combine validation_<device>_mjx.json validation_<device>_warp.json``: their runs side by
side, each one's parity, and the ratios over all of them.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import logging
import os
import sys
import time
from pathlib import Path

import jax
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from machine import device_name, device_slug, provenance, provenance_line  # noqa: E402

from catgrasp_jax.objects import make_object  # noqa: E402
from catgrasp_jax.sim import run_trials  # noqa: E402
from catgrasp_jax.sim.setup import PhysicsConfig, build_setup  # noqa: E402
from catgrasp_jax.sim.trial import DISTURBANCES, OUTCOME_NAMES, TrialConfig, make_schedule  # noqa: E402
from catgrasp_jax.testing.probes import probe_poses  # noqa: E402


def tiled(poses, spreads, batch, index=None):
    reps = int(np.ceil(batch / len(poses)))
    index = np.zeros(len(poses), np.int32) if index is None else index
    return np.tile(poses, (reps, 1))[:batch], np.tile(spreads, reps)[:batch], np.tile(index, reps)[:batch]


def time_mjx(setup, poses, spreads, batch, config, repeats=1, backend="mjx", index=None, max_batch=None):
    """Batched trials/s of MJX-JAX (``backend="mjx"``) or MJX-Warp (``"warp"``) after the first call;
    ``setup`` one setup, or a list with ``index`` (the object of each pose); ``max_batch``: the most
    trials per compiled call (default the back end's ``MAX_BATCH``)."""

    options = {} if max_batch is None else {"max_batch": max_batch}
    run = functools.partial(run_trials, backend=backend, **options)
    p, s, i = tiled(poses, spreads, batch, index)
    kw = {} if index is None else {"object_index": i}
    t0 = time.perf_counter()
    res = run(setup, p, spread=s, config=config, **kw)
    compile_s = time.perf_counter() - t0
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        res = run(setup, p, spread=s, config=config, **kw)
        best = min(best, time.perf_counter() - t0)
    return {
        "backend": backend,
        "batch": batch,
        "seconds": best,
        "trials_per_s": batch / best,
        "first_call_s": compile_s,
        "nonfinite": int(np.sum(res.nonfinite)),
    }


def time_mujoco(setup, poses, spreads, batch, config, nthread):
    p, s, _ = tiled(poses, spreads, batch)
    run_trials(setup, p[:2], spread=s[:2], config=config, nthread=nthread, backend="mujoco")  # warm the JAX read-out
    t0 = time.perf_counter()
    run_trials(setup, p, spread=s, config=config, nthread=nthread, backend="mujoco")
    dt = time.perf_counter() - t0
    return {"backend": "mujoco", "batch": batch, "threads": nthread, "seconds": dt, "trials_per_s": batch / dt}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="small CPU run (<= 5 min): parity 32, batch 32")
    ap.add_argument("--json", type=Path, help="also write the results here")
    ap.add_argument("--batches", type=int, nargs="*", help="MJX batch sizes (default 1 8 32 on CPU; up to 4096 on GPU)")
    ap.add_argument("--parity", type=int, default=None, help="number of probe poses for parity (0: none)")
    ap.add_argument(
        "--schedule",
        choices=["default", "quick"],
        default=None,
        help="trial schedule (default: 'default'; --quick uses 'quick')",
    )
    ap.add_argument("--mujoco-batch", type=int, default=None, help="trials for the C MuJoCo timing")
    ap.add_argument(
        "--disturbances", choices=list(DISTURBANCES), help="six parallel worlds or one after another (TrialConfig's)"
    )
    ap.add_argument("--timestep", type=float, help="the physics timestep [s] (default: PhysicsConfig's)")
    ap.add_argument("--repeats", type=int, default=1, help="timed MJX calls after the first (best of them)")
    ap.add_argument("--iterations", type=int, help="solver iterations (default: PhysicsConfig's)")
    ap.add_argument("--ls-iterations", type=int, help="line-search iterations (default: PhysicsConfig's)")
    ap.add_argument("--max-contacts", type=int, help="MJX contact slots (max_contact_points; default: PhysicsConfig's)")
    ap.add_argument(
        "--warp", action="store_true", help="also MJX's Warp implementation (warp-lang): parity and the same batches"
    )
    ap.add_argument(
        "--backends",
        nargs="+",
        choices=["mjx", "warp"],
        default=None,
        help="the batched implementations to time (default: mjx; --warp: mjx warp)",
    )
    ap.add_argument(
        "--objects",
        type=int,
        default=1,
        help="time the batched back ends on trials spread over the first N default mugs in each call, as the "
        "planner's validation and training make them (parity and C MuJoCo stay on mug 0)",
    )
    ap.add_argument(
        "--max-batch", type=int, help="most trials per compiled MJX / Warp call (default: the back end's MAX_BATCH)"
    )
    ap.add_argument(
        "--ccd-slots",
        type=int,
        default=None,
        help="warp_backend.CCD_SLOTS: convex-collision workspace slots per Warp trial (default: MuJoCo Warp's, "
        "one per contact slot); the results do not depend on it, the call's GPU memory does",
    )
    ap.add_argument(
        "--constraint-rows",
        type=int,
        default=None,
        help="warp_backend.CONSTRAINT_ROWS: constraint rows per Warp world in the first try (default NJMAX); "
        "a trial that needs more runs again with the default",
    )
    ap.add_argument(
        "--contact-slots",
        type=int,
        default=None,
        help="warp_backend.CONTACT_SLOTS: the Warp call's contact pool per trial in the first try (default: "
        "max_contact_points); a call whose pool overflows runs again with the default",
    )
    ap.add_argument("--no-mujoco", action="store_true", help="skip the C MuJoCo timing (parity still runs C)")
    ap.add_argument("--tag", default="", help="suffix of the result files")
    ap.add_argument(
        "--combine",
        type=Path,
        nargs="+",
        help="join result files of one card and schedule (runs made apart) into one; nothing is run",
    )
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results")
    args = ap.parse_args(argv)
    if args.combine:
        try:
            out = combine([json.loads(f.read_text()) for f in args.combine])
        except ValueError as e:
            ap.error(str(e))
        out["combined_from"] = [f.name for f in args.combine]
        out["command"] = "python benchmarks/bench_validation.py " + " ".join(argv if argv is not None else sys.argv[1:])
        add_ratios(out)
        print(ratio_line(out))
        write(out, args, argv, out["scene"])
        return 0

    logging.basicConfig(format="%(name)s: %(message)s")
    logging.getLogger("catgrasp_jax.sim.warp_backend").setLevel(logging.INFO)  # its calls, and any reruns
    on_gpu = jax.devices()[0].platform == "gpu"
    backends = args.backends or (["mjx", "warp"] if args.warp else ["mjx"])
    schedule = args.schedule or ("quick" if args.quick else "default")
    config = TrialConfig.quick() if schedule == "quick" else TrialConfig()
    if args.disturbances:
        config = dataclasses.replace(config, disturbances=args.disturbances)
    n_parity = args.parity if args.parity is not None else (32 if args.quick else 64)
    if args.batches is not None:
        batches = args.batches
    elif args.quick:
        batches = [n_parity]
    else:
        batches = [1, 64, 512, 4096] if on_gpu else [1, 8, 32]
    mujoco_batch = args.mujoco_batch or (16 if args.quick else 64)

    obj = make_object("mug", 0)
    physics = PhysicsConfig()
    overrides = {
        "iterations": args.iterations,
        "ls_iterations": args.ls_iterations,
        "max_contact_points": args.max_contacts,
        "timestep": args.timestep,
    }
    physics = dataclasses.replace(physics, **{k: v for k, v in overrides.items() if v is not None})
    setup = build_setup(obj, physics=physics)
    poses, spreads, labels = probe_poses(obj, max(n_parity, 32), seed=0)
    sched = make_schedule(setup, config)
    out = {
        "command": "python benchmarks/bench_validation.py " + " ".join(argv if argv is not None else sys.argv[1:]),
        "device": device_name(),
        "jax": jax.__version__,
        **provenance(),
        "schedule": schedule,
        "disturbances": config.disturbances,
        "timestep": setup.model.opt.timestep,
        "physics": {k: v for k, v in overrides.items() if v is not None},
        "steps_per_trial": sched.steps,
        "worlds": sched.worlds,
        "scene": obj.name,
        "runs": [],
    }

    def save(complete: bool) -> None:
        """Write the result files with the runs so far: a run stopped later (a time limit, a crash at a
        larger batch) still leaves the figures it measured, marked ``"complete": false``."""
        out["complete"] = complete
        add_ratios(out)
        write(out, args, argv, obj.name)

    print(
        f"device: {out['device']}; schedule {schedule}: {sched.steps} steps per world, {sched.worlds} world(s) "
        "in the disturbances",
        flush=True,
    )
    if n_parity:
        if "mjx" in backends:
            out["parity"] = parity(setup, poses[:n_parity], spreads[:n_parity], labels, config)
        if "warp" in backends:
            out["parity_warp"] = parity(setup, poses[:n_parity], spreads[:n_parity], labels, config, "warp")
    if args.objects < 1:
        ap.error("--objects must be >= 1")
    timed, timed_poses, timed_spreads, timed_index = setup, poses, spreads, None
    if args.objects > 1:
        timed = [setup] + [build_setup(make_object("mug", k), physics=physics) for k in range(1, args.objects)]
        probes = [probe_poses(sc.obj, 32, seed=0)[:2] for sc in timed]
        # Interleaved (probe j of every object, then probe j + 1), so that any batch spans the objects.
        timed_poses = np.stack([p for p, _ in probes], axis=1).reshape(-1, 6)
        timed_spreads = np.stack([s for _, s in probes], axis=1).reshape(-1)
        timed_index = np.tile(np.arange(args.objects, dtype=np.int32), 32)
        out["timed_objects"] = [sc.obj.name for sc in timed]
    allocation = {name: getattr(args, name) for name in ("ccd_slots", "constraint_rows", "contact_slots")}
    if any(v is not None for v in allocation.values()):
        from catgrasp_jax.sim import warp_backend

        for name, value in allocation.items():
            setattr(warp_backend, name.upper(), value)
    for backend in backends:
        for batch in batches:
            run = time_mjx(
                timed, timed_poses, timed_spreads, batch, config, args.repeats, backend, timed_index, args.max_batch
            )
            run["max_batch"] = args.max_batch
            run["objects"] = args.objects
            if backend == "warp":
                run.update(allocation)
            out["runs"].append(run)
            print(
                f"{backend:6s} batch {batch:6d}: {run['trials_per_s']:10.1f} trials/s "
                f"(first call {run['first_call_s']:.1f} s)",
                flush=True,
            )
            save(complete=False)
    for nthread in [] if args.no_mujoco else sorted({1, len(os.sched_getaffinity(0))}):
        run = time_mujoco(setup, poses, spreads, mujoco_batch, config, nthread)
        out["runs"].append(run)
        print(f"mujoco batch {mujoco_batch:6d}, {nthread} thread(s): {run['trials_per_s']:10.1f} trials/s", flush=True)
        save(complete=False)
    save(complete=True)
    print(ratio_line(out), flush=True)
    return 0


def add_ratios(out: dict) -> None:
    """Put the speed-ups over C MuJoCo on one core (and Warp over MJX-JAX) into ``out``, from its runs
    (None where a side was not run)."""

    def best(backend: str, **match) -> float | None:
        rates = [
            r["trials_per_s"]
            for r in out["runs"]
            if r["backend"] == backend and all(r.get(k) == v for k, v in match.items())
        ]
        return max(rates) if rates else None

    serial, mjx, warp = best("mujoco", threads=1), best("mjx"), best("warp")
    over = lambda a, b: None if a is None or b is None else a / b  # noqa: E731
    out["mjx_best_over_mujoco_serial"] = over(mjx, serial)
    out["warp_best_over_mujoco_serial"] = over(warp, serial)
    out["warp_best_over_mjx_best"] = over(warp, mjx)


def ratio_line(out: dict) -> str:
    """``add_ratios``' figures of ``out`` as one line."""
    show = lambda x: "not run" if x is None else f"{x:.1f}x"  # noqa: E731
    line = f"best MJX / C MuJoCo on one core: {show(out['mjx_best_over_mujoco_serial'])}"
    if any(r["backend"] == "warp" for r in out["runs"]):
        line += (
            f"; best Warp / C MuJoCo on one core: {show(out['warp_best_over_mujoco_serial'])}; / best MJX: "
            f"{show(out['warp_best_over_mjx_best'])}"
        )
    return line


#: What must be equal in result files that ``combine`` joins.
_SAME = ("device", "schedule", "disturbances", "timestep", "physics", "steps_per_trial", "worlds", "scene")


def combine(parts: list[dict]) -> dict:
    """One result of several runs of one card and trial configuration: their runs in order, each
    parity from the file that has it. Raises ``ValueError`` where the files differ in ``_SAME``."""
    first = parts[0]
    for p in parts[1:]:
        diff = [k for k in _SAME if p.get(k) != first.get(k)]
        if diff:
            raise ValueError(f"cannot combine results that differ in {diff}")
    out = {k: v for k, v in first.items() if k in _SAME or k in ("jax", "software", "host_cores", "date")}
    out["runs"] = [r for p in parts for r in p["runs"]]
    out["commands_of_the_runs"] = [p.get("command") for p in parts]
    for key in ("parity", "parity_warp", "timed_objects"):
        found = [p[key] for p in parts if key in p]
        if found:
            out[key] = found[0]
    return out


def parity(setup, poses, spreads, labels, config, backend="mjx") -> dict:
    """The share of probe poses on which C MuJoCo and MJX (``backend``: ``"mjx"`` or ``"warp"``) give
    the same outcome (also compiles the batched back end). The keys name the MJX side "mjx" either way."""
    t0 = time.perf_counter()
    ref = run_trials(setup, poses, spread=spreads, config=config, backend="mujoco")
    t_ref = time.perf_counter() - t0
    t0 = time.perf_counter()
    mjx_res = run_trials(setup, poses, spread=spreads, config=config, backend=backend)
    t_mjx = time.perf_counter() - t0
    agree = ref.outcome == mjx_res.outcome
    disagreements = [
        {
            "pose": int(i),
            "kind": labels[i],
            "mujoco": OUTCOME_NAMES[ref.outcome[i]],
            "mjx": OUTCOME_NAMES[mjx_res.outcome[i]],
            "shift_mm": [round(1000 * float(ref.shift[i]), 1), round(1000 * float(mjx_res.shift[i]), 1)],
            "epsilon": [round(float(ref.epsilon[i]), 3), round(float(mjx_res.epsilon[i]), 3)],
        }
        for i in np.flatnonzero(~agree)
    ]
    both_pos = (ref.epsilon > 0) & (mjx_res.epsilon > 0)
    eps_rel = np.abs(ref.epsilon - mjx_res.epsilon)[both_pos] / ref.epsilon[both_pos]
    result = {
        "n": int(len(poses)),
        "agreement": float(np.mean(agree)),
        "outcomes_mujoco": {name: int(np.sum(ref.outcome == k)) for k, name in enumerate(OUTCOME_NAMES)},
        "outcomes_mjx": {name: int(np.sum(mjx_res.outcome == k)) for k, name in enumerate(OUTCOME_NAMES)},
        "epsilon_sign_agreement": float(np.mean((ref.epsilon > 0) == (mjx_res.epsilon > 0))),
        "epsilon_median_rel_diff": float(np.median(eps_rel)) if eps_rel.size else None,
        "disagreements": disagreements,
        "first_call_s": {"mujoco": t_ref, "mjx": t_mjx},
    }
    print(
        f"parity ({backend}): {np.sum(agree)}/{len(agree)} outcomes agree; C {t_ref:.1f} s, {backend} first call "
        f"{t_mjx:.1f} s",
        flush=True,
    )
    for d in disagreements:
        print("  disagree:", d, flush=True)
    return result


def write(out: dict, args, argv, scene_name: str) -> None:
    tag = device_slug(out["device"])
    tag = ("quick_" if args.quick else "") + tag + (f"_{args.tag}" if args.tag else "")
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / f"validation_{tag}.json").write_text(json.dumps(out, indent=2))
    lines = [
        f"# Grasp-trial throughput: {out['device']}",
        "",
        f"Schedule `{out['schedule']}`, {out['disturbances']} disturbances ({out['steps_per_trial']} steps of "
        f"{1000 * out['timestep']:g} ms per world, {out['worlds']} world(s) in the disturbances), setup "
        f"{scene_name}, JAX {out.get('jax', jax.__version__)}. Command: "
        f"`python benchmarks/bench_validation.py {' '.join(argv or sys.argv[1:])}`.",
        "",
        "| backend | batch | threads | trials/s |",
        "|---|---:|---:|---:|",
    ]
    for r in out["runs"]:
        lines.append(f"| {r['backend']} | {r['batch']} | {r.get('threads', '')} | {r['trials_per_s']:.1f} |")
    lines += ["", ratio_line(out) + "."]
    if "software" in out:
        lines += ["", provenance_line(out)]
    if out.get("complete") is False:
        lines += ["", "Partial: the command had not finished when these runs were written (stopped, or still running)."]
    if "combined_from" in out:
        lines += ["", f"Joined from the runs of {', '.join(out['combined_from'])}."]
    p = out.get("parity", {"disagreements": []})
    if "n" in p:
        lines += [
            "",
            f"Parity: {p['agreement']:.3f} of {p['n']} probe poses give the same outcome "
            f"(C: {p['outcomes_mujoco']}, MJX: {p['outcomes_mjx']}).",
            "",
        ]
    for d in p["disagreements"]:
        lines.append(
            f"- pose {d['pose']} ({d['kind']}): C {d['mujoco']}, MJX {d['mjx']}; shift mm {d['shift_mm']}, "
            f"epsilon {d['epsilon']}"
        )
    if "parity_warp" in out:
        w = out["parity_warp"]
        lines += ["", f"Warp parity: {w['agreement']:.3f} of {w['n']} (Warp: {w['outcomes_mjx']})."]
        lines += [f"- pose {d['pose']} ({d['kind']}): C {d['mujoco']}, Warp {d['mjx']}" for d in w["disagreements"]]
    (args.out / f"validation_{tag}.md").write_text("\n".join(lines) + "\n")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(out, indent=2))


if __name__ == "__main__":
    raise SystemExit(main())
