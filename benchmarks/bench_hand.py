"""How well a simulated hand holds the default objects: task-region success and negative controls.

    python benchmarks/bench_hand.py                      # every default category and task (C MuJoCo)
    python benchmarks/bench_hand.py --per-object 8 --categories mug --json out.json   # a quick look
    python benchmarks/bench_hand.py --hand franka        # another registered hand, its own task rules
    python benchmarks/bench_hand.py --hand franka --parity 16   # and 16 poses per region on MJX too

For every (category, task) of the hand's rules (``training.tasks.hand_tasks``: the Barrett's
``CATEGORY_TASKS``, a gripper's ``GRIPPER_TASKS``) it draws poses uniformly in the task's
search region around its seed (``TaskRule.sample``, the first pose of each object is the seed) on every
object of the default set, runs the full grasp trial (``TrialConfig()``) and counts the outcomes; then
the same in a region three times as wide (``"<category>/<task>/wide"``). The negative controls are
trials that must never succeed (``testing.probes.negative_controls``): an open hand at the task seed,
the hand 5 cm back from the seed, fingers closing on air far from the object, and one finger touching
the object.

Writes ``benchmarks/results/hand_<device>.json`` + ``.md`` (e.g. ``hand_cpu_x86_64_2_cores``; another hand
than the Barrett: ``hand_<name>_<device>``) (and ``--json PATH``): ``{"hand", "regions": {"mug/top": {"n",
"success", "partial", "failure", "collision", "epsilon_pos"}, ...}, "negative_controls": {"n", "success",
"cases": [...]}, "seconds", "command"}``, with ``--parity N`` also ``"parity": {backend: {"n", "agreement",
"success_agreement", "regions": {...}}}``: the first N poses of each region (spread over the objects)
on C MuJoCo and on MJX (``--parity-backend mjx warp``), outcome by outcome.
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
sys.path.insert(0, str(ROOT / "benchmarks"))

from machine import device_name, device_slug  # noqa: E402

from catgrasp_jax.hand import HANDS  # noqa: E402
from catgrasp_jax.objects import DEFAULT_SET_SIZES, default_set  # noqa: E402
from catgrasp_jax.sim import run_trials  # noqa: E402
from catgrasp_jax.sim.setup import build_setup  # noqa: E402
from catgrasp_jax.sim.trial import COLLISION, FAILURE, PARTIAL, SUCCESS, TrialConfig  # noqa: E402
from catgrasp_jax.testing.probes import negative_controls  # noqa: E402
from catgrasp_jax.training.tasks import TaskRule, hand_tasks  # noqa: E402

#: Poses per object and task: 32 on the small sets (mug top, knives), else chosen so that every task
#: gets about 160-220 trials.
PER_OBJECT = {
    "mug": {"top": 32, "side": 24, "handle": 24},
    "bottle": {"side": 16},
    "hammer": {"use": 32},
    "knife": {"use": 32},
}


def widened(rule: TaskRule, factor: float) -> TaskRule:
    """The same rule with every half-width times ``factor`` (yaw capped at pi)."""
    hw = tuple(min(w * factor, np.pi) for w in rule.half_width)
    return TaskRule(rule.category, rule.task, hw, rule.spreads, rule.box_seed, rule.hand)  # type: ignore[arg-type]


def rates(outcome: np.ndarray, epsilon: np.ndarray) -> dict:
    n = int(len(outcome))
    out = {"n": n}
    for name, code in (("success", SUCCESS), ("partial", PARTIAL), ("failure", FAILURE), ("collision", COLLISION)):
        out[name] = round(float(np.mean(outcome == code)), 4) if n else 0.0
    out["epsilon_pos"] = round(float(np.mean(epsilon > 0)), 4) if n else 0.0
    return out


def region_trials(category: str, rule: TaskRule, per_object: int, seed: int, config: TrialConfig):
    task_index = list(hand_tasks(rule.hand)[category]).index(rule.task)  # stable across processes (not hash())
    outcomes, eps = [], []
    for k, obj in enumerate(default_set(category)):
        rng = np.random.default_rng([seed, k, task_index])
        poses, spreads = rule.sample(obj, per_object, rng)
        res = run_trials(build_setup(obj, hand=rule.hand), poses, spread=spreads, config=config, backend="mujoco")
        outcomes.append(res.outcome)
        eps.append(res.epsilon)
    return np.concatenate(outcomes), np.concatenate(eps)


def parity_trials(category: str, rule: TaskRule, count: int, seed: int, config: TrialConfig, backend: str) -> dict:
    """The region's first poses (``region_trials``' draws, about ``count`` spread over the objects) on C
    MuJoCo and on ``backend``: how many outcomes (success / partial / failure / collision) agree."""
    task_index = list(hand_tasks(rule.hand)[category]).index(rule.task)
    objects = default_set(category)
    each = max(1, -(-count // len(objects)))
    setups, poses, spreads, index = [], [], [], []
    for k, obj in enumerate(objects):
        rng = np.random.default_rng([seed, k, task_index])
        p, sp = rule.sample(obj, each, rng)
        setups.append(build_setup(obj, hand=rule.hand))
        poses.append(p)
        spreads.append(sp)
        index += [k] * each
    poses, spreads, index = np.concatenate(poses)[:count], np.concatenate(spreads)[:count], np.array(index[:count])
    ref = run_trials(setups, poses, spread=spreads, config=config, backend="mujoco", object_index=index)
    other = run_trials(setups, poses, spread=spreads, config=config, backend=backend, object_index=index)
    agree = ref.outcome == other.outcome
    return {
        "n": int(len(agree)),
        "agreement": round(float(np.mean(agree)), 4),
        "success_agreement": round(float(np.mean((ref.outcome == SUCCESS) == (other.outcome == SUCCESS))), 4),
        "outcomes_c": ref.outcome.tolist(),
        f"outcomes_{backend}": other.outcome.tolist(),
    }


def markdown(report: dict) -> str:
    lines = [
        f"# The simulated {report['hand']} hand on the default sets ({report['device']})",
        "",
        f"Command: `{report['command']}` ({report['seconds']:.0f} s).",
        "",
        "| region | n | success | partial | failure | collision | epsilon > 0 |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for key, r in report["regions"].items():
        lines.append(
            f"| {key} | {r['n']} | {r['success']:.2f} | {r['partial']:.2f} | {r['failure']:.2f} | "
            f"{r['collision']:.2f} | {r['epsilon_pos']:.2f} |"
        )
    nc = report["negative_controls"]
    lines += ["", f"Negative controls: {nc['success']} successes of {nc['n']} trials.", ""]
    lines += ["| control | n | success | outcomes (s/p/f/c) |", "|---|---:|---:|---|"]
    for case in nc["cases"]:
        lines.append(f"| {case['name']} | {case['n']} | {case['success']} | {case['counts']} |")
    for backend, par in report.get("parity", {}).items():
        lines += ["", f"Outcome parity, {backend} against C MuJoCo (the regions' first poses, the full trial):", ""]
        lines += ["| region | n | outcome agreement | success agreement |", "|---|---:|---:|---:|"]
        for key, r in par["regions"].items():
            lines.append(f"| {key} | {r['n']} | {r['agreement']:.2f} | {r['success_agreement']:.2f} |")
        lines.append(f"| all | {par['n']} | {par['agreement']:.3f} | {par['success_agreement']:.3f} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--categories", nargs="*", default=list(DEFAULT_SET_SIZES), help="default: all four")
    ap.add_argument("--per-object", type=int, default=None, help="poses per object and task (default: PER_OBJECT)")
    ap.add_argument("--wide", type=float, default=3.0, help="the wide regions' factor (0: skip them)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--hand", default="barrett", choices=sorted(HANDS), help="a registered hand (default: barrett)")
    ap.add_argument("--json", type=Path, help="also write the results here")
    ap.add_argument("--parity", type=int, default=0, help="per task region, this many poses also on --parity-backend")
    ap.add_argument("--parity-backend", nargs="*", default=["mjx"], choices=("mjx", "warp"), help="default: mjx")
    ap.add_argument("--no-save", action="store_true", help="do not write benchmarks/results/")
    args = ap.parse_args(argv)
    config = TrialConfig()
    t0 = time.perf_counter()
    regions: dict[str, dict] = {}
    for category in args.categories:
        for task, rule in hand_tasks(args.hand)[category].items():
            n = args.per_object or PER_OBJECT[category][task]
            out, eps = region_trials(category, rule, n, args.seed, config)
            regions[f"{category}/{task}"] = rates(out, eps)
            print(f"{category}/{task}: {regions[f'{category}/{task}']}", flush=True)
            if args.wide > 0:
                out, eps = region_trials(category, widened(rule, args.wide), n, args.seed + 1, config)
                regions[f"{category}/{task}/wide"] = rates(out, eps)
                print(f"{category}/{task}/wide: {regions[f'{category}/{task}/wide']}", flush=True)
    cases = []
    for category in args.categories:
        for case in negative_controls(category, build_setup(default_set(category)[0], hand=args.hand)):
            res = run_trials(
                case.setup, case.poses, spread=case.spreads, config=config, fingers=case.fingers, backend="mujoco"
            )
            counts = [int(np.sum(res.outcome == c)) for c in (SUCCESS, PARTIAL, FAILURE, COLLISION)]
            cases.append({"name": case.name, "n": len(case.poses), "success": counts[0], "counts": counts})
            print(f"negative control {case.name}: {counts}", flush=True)
    parity: dict[str, dict] = {}
    for backend in args.parity_backend if args.parity > 0 else ():
        per_region = {}
        for category in args.categories:
            for task, rule in hand_tasks(args.hand)[category].items():
                key = f"{category}/{task}"
                per_region[key] = parity_trials(category, rule, args.parity, args.seed, config, backend)
                print(f"parity {backend} {key}: {per_region[key]['agreement']}", flush=True)
        n = sum(r["n"] for r in per_region.values())
        parity[backend] = {
            "n": n,
            "agreement": round(sum(r["agreement"] * r["n"] for r in per_region.values()) / n, 4),
            "success_agreement": round(sum(r["success_agreement"] * r["n"] for r in per_region.values()) / n, 4),
            "regions": per_region,
        }
    report = {
        "hand": args.hand,
        "device": device_name(),
        "command": "python benchmarks/bench_hand.py " + " ".join(argv if argv is not None else sys.argv[1:]),
        "trial": "TrialConfig() (full schedule), C MuJoCo",
        "regions": regions,
        "negative_controls": {
            "n": sum(c["n"] for c in cases),
            "success": sum(c["success"] for c in cases),
            "cases": cases,
        },
        "seconds": time.perf_counter() - t0,
    }
    if parity:
        report["parity"] = parity
    text = markdown(report)
    print(text)
    if not args.no_save:
        tag = device_slug(report["device"])
        stem = f"hand_{tag}" if args.hand == "barrett" else f"hand_{args.hand}_{tag}"
        base = ROOT / "benchmarks" / "results" / stem
        base.with_suffix(".json").write_text(json.dumps(report, indent=2) + "\n")
        base.with_suffix(".md").write_text(text)
    if args.json:
        args.json.write_text(json.dumps(report, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
