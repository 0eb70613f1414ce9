"""How a change to the grasp trial moves its verdicts: outcome agreement with the reference judge.

    python benchmarks/bench_trial_variants.py                          # every variant, C MuJoCo
    python benchmarks/bench_trial_variants.py --variants parallel dt4  # some of them
    python benchmarks/bench_trial_variants.py --backend mjx --per-object-scale 2   # on a GPU

The reference is the judge the planner was tuned with: six disturbances one after another in one
world (``TrialConfig(disturbances="sequential")``) on the physics of ``REFERENCE_PHYSICS`` (2 ms,
10 solver and 10 line-search iterations, 64 candidate pairs and 48 contact slots per MJX collision
group). Every variant changes one or more of these (``VARIANTS``) and runs the same
trials: the probe poses of each category's first default object (``testing.probes.probe_poses``: good and
bad palms around it) and the poses of ``bench_hand.py`` in every default task region (uniform in the
task's search region on every object of the default set, the same seeds). Agreement is the share of
trials with the same outcome (success / partial / failure / collision), per set; each disagreement is
listed with both outcomes and the object's shift.

The time per variant is that of the whole run on this machine and back end (the same trials), so
the ratio to the reference is the variant's speed-up for this mix of trials.

Writes ``benchmarks/results/trial_variants_<backend>_<device>[_<tag>].{json,md}`` (and ``--json PATH``):
``{"reference": {...}, "variants": {name: {"trial", "physics", "seconds", "speedup", "agreement",
"sets": {"probes/mug": {"n", "agreement", "reference", "variant"}, "mug/top": ...},
"disagreements": [...]}}}``.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from bench_hand import PER_OBJECT  # noqa: E402
from machine import device_name, device_slug  # noqa: E402
from report import write_report  # noqa: E402

from catgrasp_jax.objects import default_set  # noqa: E402
from catgrasp_jax.sim import run_trials  # noqa: E402
from catgrasp_jax.sim.setup import PhysicsConfig, build_setup  # noqa: E402
from catgrasp_jax.sim.trial import OUTCOME_NAMES, TrialConfig  # noqa: E402
from catgrasp_jax.testing.probes import probe_poses  # noqa: E402
from catgrasp_jax.training.tasks import CATEGORY_TASKS  # noqa: E402

#: The judge the planner and the shipped models were tuned with (the defaults before the solver
#: settings were measured here); every variant changes some of these.
REFERENCE_PHYSICS = {
    "timestep": 0.002,
    "iterations": 10,
    "ls_iterations": 10,
    "max_geom_pairs": 64,
    "max_contact_points": 48,
}
REFERENCE = ({"disturbances": "sequential"}, REFERENCE_PHYSICS)

#: name -> (TrialConfig fields, PhysicsConfig fields) changed from the default ones.
SEQ, PAR = {"disturbances": "sequential"}, {"disturbances": "parallel"}
VARIANTS: dict[str, tuple[dict, dict]] = {
    # The reference judge itself, perturbed by less than any change proposed: its noise floor.
    "noise_timestep": (SEQ, {"timestep": 0.001999}),
    # The six disturbances as six worlds from the lifted state (DexGraspNet's layout): another judge.
    "parallel": (PAR, {}),
    "parallel_dt4_iter5": (PAR, {"timestep": 0.004, "iterations": 5, "ls_iterations": 5}),
    # The reference's schedule, cheaper physics.
    "dt3": (SEQ, {"timestep": 0.003}),
    "dt4": (SEQ, {"timestep": 0.004}),
    "iter5": (SEQ, {"iterations": 5, "ls_iterations": 5}),
    "ls4": (SEQ, {"ls_iterations": 4}),
    "dt4_iter5": (SEQ, {"timestep": 0.004, "iterations": 5, "ls_iterations": 5}),
    "iter4": (SEQ, {"iterations": 4, "ls_iterations": 4}),
    "iter5_ls3": (SEQ, {"iterations": 5, "ls_iterations": 3}),
    # The default solver (Newton 5/5) with shorter disturbances: fewer sequential steps, the same six
    # pushes; another judge unless its verdicts agree (a slip under 2 cm per shorter push may add up
    # to more over the reference's 1 s ones).
    "iter5_push05": ({**SEQ, "disturb_time": 0.5}, {"iterations": 5, "ls_iterations": 5}),
    "iter5_push033": ({**SEQ, "disturb_time": 1 / 3}, {"iterations": 5, "ls_iterations": 5}),
    # MJX only (C MuJoCo ignores both): candidate pairs per collision group, contact slots.
    "pairs32_slots24": (SEQ, {"max_geom_pairs": 32, "max_contact_points": 24}),
    "iter5_pairs32_slots24": (
        SEQ,
        {"iterations": 5, "ls_iterations": 5, "max_geom_pairs": 32, "max_contact_points": 24},
    ),
}


def trial_sets(categories: list[str], probes: int, scale: float) -> list[tuple[str, object, np.ndarray, np.ndarray]]:
    """(set name, object, poses (n, 6), spreads (n,)) of every set: probes, then task regions."""
    sets = []
    for category in categories:
        obj = default_set(category)[0]
        poses, spreads, _ = probe_poses(obj, probes, seed=0)
        sets.append((f"probes/{category}", obj, poses, spreads))
    for category in categories:
        for task_index, (task, rule) in enumerate(CATEGORY_TASKS[category].items()):
            per_object = max(1, int(round(PER_OBJECT[category][task] * scale)))
            for k, obj in enumerate(default_set(category)):
                rng = np.random.default_rng([0, k, task_index])  # bench_hand.py's seeds
                poses, spreads = rule.sample(obj, per_object, rng)
                sets.append((f"{category}/{task}", obj, poses, spreads))
    return sets


def run_all(
    sets, trial: dict, physics: dict, backend: str, batch: int | None = None
) -> tuple[dict[str, dict], float, int]:
    """Outcomes and shifts of every set under one (trial, physics) setting, the seconds it took and
    the trials it ran.

    One call per category (its objects' setups built once; MJX batches them, C MuJoCo runs each
    object's rollout), after a warm-up that compiles: 8 trials per category on C MuJoCo (its JAX
    read-outs), the same call on MJX (its program is compiled for the call's shape). ``batch``: each
    category's trials repeated to this many per call (the timing of a full GPU batch; the verdicts are
    the first copy's).
    """

    run = functools.partial(run_trials, backend=backend)
    config = TrialConfig(**trial)
    phys = PhysicsConfig(**{**REFERENCE_PHYSICS, **physics})
    calls = []
    for category in dict.fromkeys(obj.category for _, obj, _, _ in sets):
        members = [(name, obj, p, s) for name, obj, p, s in sets if obj.category == category]
        objects = list(dict.fromkeys(obj.name for _, obj, _, _ in members))
        by_name = {obj.name: obj for _, obj, _, _ in members}
        setups = [build_setup(by_name[n], phys) for n in objects]
        index = np.concatenate([np.full(len(p), objects.index(obj.name)) for _, obj, p, _ in members])
        poses = np.concatenate([p for _, _, p, _ in members])
        spreads = np.concatenate([s for _, _, _, s in members])
        names = np.concatenate([np.full(len(p), name) for name, _, p, _ in members])
        if batch:
            take = np.resize(np.arange(len(poses)), max(batch, len(poses)))
            poses, spreads, index = poses[take], spreads[take], index[take]
        calls.append((category, setups, poses, spreads, index, names))
    for _, setups, poses, spreads, index, _ in calls:
        k = len(poses) if backend == "mjx" else 8
        run(setups, poses[:k], spread=spreads[:k], config=config, object_index=index[:k])
    out: dict[str, dict] = {}
    t0 = time.perf_counter()
    for category, setups, poses, spreads, index, names in calls:
        res = run(setups, poses, spread=spreads, config=config, object_index=index)
        for name in dict.fromkeys(names):
            sel = np.flatnonzero(names == name)
            out[name] = {"outcome": np.asarray(res.outcome)[sel], "shift": np.asarray(res.shift)[sel]}
        print(f"  {category}: {len(poses)} trials, {time.perf_counter() - t0:.0f} s", flush=True)
    return out, time.perf_counter() - t0, sum(len(c[2]) for c in calls)


def compare(ref: dict[str, dict], var: dict[str, dict]) -> tuple[dict, list, float]:
    sets, disagreements, same, total = {}, [], 0, 0
    for name, r in ref.items():
        v = var[name]
        agree = r["outcome"] == v["outcome"]
        counts = {k: [int(np.sum(x["outcome"] == c)) for c in range(4)] for k, x in (("reference", r), ("variant", v))}
        sets[name] = {"n": int(len(agree)), "agreement": round(float(np.mean(agree)), 4), **counts}
        same, total = same + int(np.sum(agree)), total + len(agree)
        for i in np.flatnonzero(~agree):
            disagreements.append(
                {
                    "set": name,
                    "trial": int(i),
                    "reference": OUTCOME_NAMES[r["outcome"][i]],
                    "variant": OUTCOME_NAMES[v["outcome"][i]],
                    "shift_mm": [round(1000 * float(r["shift"][i]), 1), round(1000 * float(v["shift"][i]), 1)],
                }
            )
    return sets, disagreements, same / max(total, 1)


def markdown(report: dict) -> str:
    ref = report["reference"]
    lines = [
        f"Reference: {report['reference']['trial']} {report['reference']['physics']} "
        f"({report['reference']['seconds']:.0f} s, {report['trials']} trials, {report['backend']}).",
        "",
        "| variant | changes | seconds | trials/s | speed-up | agreement | worst set |",
        "|---|---|---:|---:|---:|---:|---|",
        f"| reference | | {ref['seconds']:.0f} | {ref['trials_per_s']:.1f} | 1.00 | | |",
    ]
    for name, v in report["variants"].items():
        worst = min(v["sets"].items(), key=lambda kv: kv[1]["agreement"])
        changes = ", ".join(f"{k}={x}" for k, x in {**v["trial"], **v["physics"]}.items())
        lines.append(
            f"| {name} | {changes} | {v['seconds']:.0f} | {v['trials_per_s']:.1f} | {v['speedup']:.2f} | "
            f"{v['agreement']:.3f} | "
            f"{worst[0]} {worst[1]['agreement']:.3f} |"
        )
    for name, v in report["variants"].items():
        lines += [
            "",
            f"## {name}",
            "",
            "| set | n | agreement | reference s/p/f/c | variant s/p/f/c |",
            "|---|---:|---:|---|---|",
        ]
        for s, r in v["sets"].items():
            lines.append(f"| {s} | {r['n']} | {r['agreement']:.3f} | {r['reference']} | {r['variant']} |")
        if v["disagreements"]:
            lines += ["", "Disagreements (reference -> variant, shift mm reference / variant):", ""]
            lines += [
                f"- {d['set']} #{d['trial']}: {d['reference']} -> {d['variant']} "
                f"({d['shift_mm'][0]} / {d['shift_mm'][1]})"
                for d in v["disagreements"]
            ]
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--variants", nargs="*", default=list(VARIANTS), choices=list(VARIANTS))
    ap.add_argument("--categories", nargs="*", default=list(CATEGORY_TASKS), choices=list(CATEGORY_TASKS))
    ap.add_argument("--backend", choices=["mujoco", "mjx"], default="mujoco")
    ap.add_argument("--probes", type=int, default=32, help="probe poses per category (default 32)")
    ap.add_argument("--per-object-scale", type=float, default=1.0, help="times bench_hand.py's poses per object")
    ap.add_argument("--batch", type=int, help="MJX: repeat each category's trials to this batch for the timing")
    ap.add_argument("--json", type=Path, help="also write the results here")
    ap.add_argument("--tag", default="", help="suffix of the result files (e.g. pushes)")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results")
    args = ap.parse_args(argv)
    sets = trial_sets(args.categories, args.probes, args.per_object_scale)
    trials = sum(len(p) for _, _, p, _ in sets)
    print(f"{trials} trials per setting on {args.backend}", flush=True)
    print("reference", REFERENCE, flush=True)
    ref, ref_s, ran = run_all(sets, *REFERENCE, args.backend, args.batch)
    report = {
        "device": device_name(),
        "backend": args.backend,
        "trials": trials,
        "batch": args.batch,
        "reference": {"trial": REFERENCE[0], "physics": REFERENCE[1], "seconds": ref_s, "trials_per_s": ran / ref_s},
        "variants": {},
    }
    for name in args.variants:
        trial, physics = VARIANTS[name]
        print(name, trial, physics, flush=True)
        var, secs, ran = run_all(sets, trial, physics, args.backend, args.batch)
        per_set, disagreements, agreement = compare(ref, var)
        report["variants"][name] = {
            "trial": trial,
            "physics": physics,
            "seconds": secs,
            "trials_per_s": ran / secs,
            "speedup": ref_s / secs,
            "agreement": agreement,
            "sets": per_set,
            "disagreements": disagreements,
        }
        print(f"{name}: agreement {agreement:.3f}, {secs:.0f} s ({ref_s / secs:.2f}x)", flush=True)
        write(report, args, argv, echo=False)  # after every variant: a run cut short keeps what it had
    write(report, args, argv)
    return 0


def write(report: dict, args, argv, echo: bool = True) -> None:
    report["defaults"] = {
        "trial": dataclasses.asdict(TrialConfig()),
        "physics": {k: v for k, v in dataclasses.asdict(PhysicsConfig()).items() if not isinstance(v, tuple)},
    }
    command = "python benchmarks/bench_trial_variants.py " + " ".join(argv if argv is not None else sys.argv[1:])
    stem = f"trial_variants_{args.backend}_{device_slug(report['device'])}" + (f"_{args.tag}" if args.tag else "")
    title = f"Trial variants against the reference judge ({report['device']})"
    write_report(args.out, stem, report, title, command, markdown(report), echo=echo)
    if args.json:
        args.json.write_text(json.dumps(report, indent=1))


if __name__ == "__main__":
    raise SystemExit(main())
