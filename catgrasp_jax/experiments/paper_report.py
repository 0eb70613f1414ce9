"""``catgrasp experiment paper``: the paper's claims rerun into one folder, with their tables and figures.

``write_paper(out)`` runs, with fixed seeds: the §6 study (``paper.paper_placements``) with the
upright and with the 6-DOF registration, each again with the planner's ``validation_jitter`` on
(``JITTER_STUDY``: the planner's answer to the robot's errors, beyond the paper), the error sweeps
(``paper.paper_sweep``: hand-eye error, registration noise), §5's tool transfer (Table 1), §4's
leave-one-out on mugs and every method on the novel mug and bottle families
(``protocols.novel_families``), and writes into ``out``:

* ``paper_placements.json`` / ``.md``: Table 2 per method (``methods`` -> name -> ``not_success_rate``,
  ``failure_rate``, ``causes``; ``sign_test`` -> ``"<method>_vs_best_single"`` -> ``p``) for the upright
  registration at the top level and for the 6-DOF one under ``six_dof``; the same two with the
  planner's ``validation_jitter`` at ``JITTER_STUDY`` under ``validation_jitter``; every grasp's row.
* ``paper_fig15.png``: outcomes per object and method (the paper's Fig. 15), objects ordered by their
  shape distance to the nearest training mug.
* ``paper_sweep.json`` / ``.md`` / ``.png``: the not-success rate per method against the hand-eye error,
  the registration noise and the shape distance.
* ``tool_transfer.*``, ``leave_one_out_mug.*``, ``novel_families_mug.*`` and ``novel_families_bottle.*`` as
  ``catgrasp experiment tools`` / ``loo_mug`` / ``novel_mug`` / ``novel_bottle`` write them.
"""

from __future__ import annotations

import json
import platform
from pathlib import Path

import numpy as np

from catgrasp_jax.experiments.methods import METHODS
from catgrasp_jax.experiments.paper import PAPER_CAUSES, Z_MIN
from catgrasp_jax.planner.config import PlannerConfig
from catgrasp_jax.plots.files import new_figure, save_figure

__all__ = [
    "JITTER_STUDY",
    "paper_markdown",
    "plot_fig15",
    "plot_sweep",
    "write_paper",
    "write_placements",
    "write_sweeps",
]

#: The planner variant the study also runs: ``PlannerConfig.validation_jitter`` [m] of the order of
#: the default hand-eye error's displacement at the object.
JITTER_STUDY = 0.004
LABELS = {"gaussian": "Gaussian", "gaussian_r": "Gaussian-R", "laplace": "Laplace", "best_single": "best single"}
SHORT = {"gaussian": "G", "gaussian_r": "GR", "laplace": "L", "best_single": "B"}
COLOURS = {"success": "#2e8b57", "partial": "#f0a030", "failure": "#c0392b"}


def _errors_text(e: dict) -> str:
    """The error model in millimetres and degrees."""
    cut = (
        "the default cut" if e["table_threshold"] is None else f"the table cut at {1000 * e['table_threshold']:.0f} mm"
    )
    return (
        f"depth noise {'on' if e['depth_noise'] else 'off'}; hand-eye σ {1000 * e['hand_eye_position']:.1f} mm, "
        f"{np.rad2deg(e['hand_eye_rotation']):.2f} deg; arm σ {1000 * e['arm_position']:.1f} mm, "
        f"{np.rad2deg(e['arm_rotation']):.2f} deg; segmentation: {cut}"
    )


def _table2(summary: dict) -> list[str]:
    lines = [
        "| method | success | partial | failure | not-success rate | failure rate | "
        + " | ".join(PAPER_CAUSES)
        + " | sign test vs best single (better / worse / tied, p) |",
        "|---|---:|---:|---:|---:|---:|" + "---:|" * len(PAPER_CAUSES) + "---|",
    ]
    for m, v in summary["methods"].items():
        c = v["counts"]
        causes = " | ".join("not modelled" if v["causes"][k] is None else f"{v['causes'][k]:.0%}" for k in PAPER_CAUSES)
        t = v.get("sign_test_vs_best_single")
        test = "" if t is None else f"{t['better']} / {t['worse']} / {t['ties']}, p = {t['p']:.3g}"
        lines.append(
            f"| {LABELS[m]} | {c['success']} | {c['partial']} | {c['failure'] + c['collision']} | "
            f"{v['not_success_rate']:.2f} | {v['failure_rate']:.2f} | {causes} | {test} |"
        )
    return lines


def _reach_text(arm: dict | None) -> str:
    """The reachability row's rule for the page: no arm, or which arm where, with or without the term."""
    if arm is None:
        return "Reachability: no arm is modelled (`--arm lbr4` or `--arm panda` models one)."
    term = "with" if arm["reach_term"] else "without"
    return (
        f"Reachability (checked first): the {arm['name']} arm {arm['offset_m']:.2f} m behind the table frame's "
        f"origin, each chosen grasp IK-checked before it runs, planned {term} the reach term."
    )


def paper_markdown(
    placements: dict[str, dict], distances: dict[str, float], command: str, variants: dict[str, dict] | None = None
) -> str:
    """The §6 page: conditions, Table 2 per registration mode (and per planner ``variants``), outcomes
    per object (``placements`` only)."""
    first = next(iter(placements.values()))
    cond = first["conditions"]
    lines = [
        "# §6 as the paper ran it: novel mugs, robot errors, Table 2",
        "",
        f"Regenerate: `{command}`",
        "",
        f"Machine: {platform.machine()}, {platform.system()}. {cond['scenes']} scenes "
        f"({len(cond['objects'])} mugs), task {cond['task']}, palm z >= {cond['z_min'] * 1000:.0f} mm, "
        f"the shipped mug model ({len(cond['model'])} mugs), trial {cond['trial']}, seed {cond['seed']}.",
        "",
        "Robot errors (`experiments.robot_errors`): " + _errors_text(cond["robot_errors"]) + ".",
        "",
        "Causes as shares of all grasps (the paper's Table 2 measure), first that applies: registration "
        "(the fits carrying over half the weight off by > 15 mm or tilted > 20 deg), robot error (holds "
        "with a perfect calibration and arm), shape dissimilarity (holds on the registered models, not on "
        "the object), other. " + _reach_text(cond.get("arm")) + " Sign test: outcomes coded 1 / 0 / -1, "
        "two-sided, against best single on the same scenes (the paper's footnote 1).",
        "",
    ]
    for reg, result in {**placements, **(variants or {})}.items():
        lines += [f"## Registration: {reg} ({result['seconds']:.0f} s)", "", *_table2(result["summary"]), ""]
    lines += ["## Outcomes per object", "", "Shape distance: mean surface distance to the nearest training mug.", ""]
    head = "| object | shape distance [mm] | " + " | ".join(
        f"{reg}: {LABELS[m]}" for reg in placements for m in METHODS
    )
    lines += [head + " |", "|---|---:|" + "---|" * (len(placements) * len(METHODS))]
    for obj in sorted(distances, key=distances.get):
        cells = []
        for result in placements.values():
            for m in METHODS:
                mine = [r for r in result["rows"] if r["object"] == obj and r["method"] == m]
                cells.append(
                    f"{sum(r['code'] == 1 for r in mine)}/{sum(r['code'] == 0 for r in mine)}/"
                    f"{sum(r['code'] == -1 for r in mine)}"
                )
        lines.append(f"| {obj} | {1000 * distances[obj]:.1f} | " + " | ".join(cells) + " |")
    lines += ["", "Cells: success / partial / failure.", ""]
    return "\n".join(lines)


def plot_fig15(placements: dict[str, dict], distances: dict[str, float], path: Path) -> None:
    """Fig. 15: per object (ordered by shape distance) and method, stacked success / partial / failure."""
    objects = sorted(distances, key=distances.get)
    fig = new_figure(figsize=(11, 3.4 * len(placements)))
    axes = fig.subplots(len(placements), 1, squeeze=False)
    width = 0.8 / len(METHODS)
    for ax, (reg, result) in zip(axes[:, 0], placements.items(), strict=True):
        for j, m in enumerate(METHODS):
            x = np.arange(len(objects)) + (j - (len(METHODS) - 1) / 2) * width
            bottom = np.zeros(len(objects))
            for code, key in ((1, "success"), (0, "partial"), (-1, "failure")):
                h = np.array(
                    [
                        sum(r["code"] == code for r in result["rows"] if r["object"] == o and r["method"] == m)
                        for o in objects
                    ]
                )
                ax.bar(x, h, width * 0.92, bottom=bottom, color=COLOURS[key], label=key if j == 0 else None)
                bottom += h
            for xi, top in zip(x, bottom, strict=True):
                ax.text(xi, top + 0.05, SHORT[m], ha="center", va="bottom", fontsize=7)
        ax.set_xticks(np.arange(len(objects)))
        ax.set_xticklabels([f"{o.split('/')[-1].split('@')[0]}\n{1000 * distances[o]:.1f} mm" for o in objects])
        ax.set_ylim(0, 5.8)
        ax.set_ylabel("grasps")
        ax.set_title(
            f"§6, registration {reg}: outcomes per object (G Gaussian, GR Gaussian-R, L Laplace, B best single)"
        )
        ax.legend(loc="upper right", fontsize=8)
    save_figure(fig, path)


def _level_label(lv: dict) -> str:
    return f"{1000 * lv['position']:.1f} mm\n{np.rad2deg(lv['rotation']):.2f} deg"


def plot_sweep(sweep: dict, placements: dict | None, distances: dict[str, float] | None, path: Path) -> None:
    """Not-success rate per method against the hand-eye error, the registration noise and (from the
    upright §6 run ``placements``) each mug's shape distance to the training set."""
    panels = [k for k in ("hand_eye", "registration") if k in sweep] + (["shape"] if placements else [])
    fig = new_figure(figsize=(5.2 * len(panels), 3.9))
    axes = fig.subplots(1, len(panels), squeeze=False)
    titles = {
        "hand_eye": ("hand-eye calibration error (σ per axis, σ of the rotation)", "the hand-eye error"),
        "registration": (
            "registration noise per fit (σ per axis, σ of the yaw)",
            "registration noise (perfect calibration)",
        ),
    }
    for ax, panel in zip(axes[0], panels, strict=True):
        if panel == "shape":
            objects = sorted(distances, key=distances.get)
            for m in METHODS:
                rates = [
                    np.mean([r["code"] != 1 for r in placements["rows"] if r["object"] == o and r["method"] == m])
                    for o in objects
                ]
                ax.plot([1000 * distances[o] for o in objects], rates, "o-", label=LABELS[m])
            ax.set_xlabel("shape distance to the nearest training mug [mm]")
            ax.set_title("against the shape distance (upright, robot errors)", fontsize=9)
        else:
            levels = sweep[panel]["levels"]
            x = np.arange(len(levels))
            for m in METHODS:
                ax.plot(x, [lv["methods"][m]["not_success_rate"] for lv in levels], "o-", label=LABELS[m])
            ax.set_xticks(x)
            ax.set_xticklabels([_level_label(lv) for lv in levels], fontsize=8)
            ax.set_xlabel(titles[panel][0], fontsize=8)
            ax.set_title(f"§6 (upright) against {titles[panel][1]}", fontsize=9)
        ax.set_ylabel("not-success rate (failure + partial)")
        ax.set_ylim(0, 1)
        ax.legend(fontsize=7)
    save_figure(fig, path)


def _sweep_markdown(sweep: dict, command: str) -> str:
    lines = ["# §6 against the robot's error sizes", "", f"Regenerate: `{command}` (part of it)", ""]
    what = {
        "hand_eye": "Hand-eye calibration error (the other sources at their defaults)",
        "registration": "Registration noise on every fit, with a perfect hand-eye calibration (the other sources at "
        "their defaults; the first level is the hand-eye sweep's first)",
    }
    for kind in ("hand_eye", "registration"):
        if kind not in sweep:
            continue
        lines += [
            f"## {what[kind]}",
            "",
            "| σ | " + " | ".join(LABELS[m] for m in METHODS) + " | Laplace vs best single (better / worse, p) |",
            "|---|" + "---:|" * len(METHODS) + "---|",
        ]
        for lv in sweep[kind]["levels"]:
            t = lv["sign_test"].get("laplace_vs_best_single", {})
            lines.append(
                f"| {1000 * lv['position']:.1f} mm, {np.rad2deg(lv['rotation']):.2f} deg | "
                + " | ".join(f"{lv['methods'][m]['not_success_rate']:.2f}" for m in METHODS)
                + f" | {t.get('better', 0)} / {t.get('worse', 0)}, p = {t.get('p', 1.0):.3g} |"
            )
        n = sweep[kind]["levels"][0]["methods"]["laplace"].get("grasps", "the")
        lines += ["", f"Cells: not-success rate (failure + partial) of {n} grasps per method.", ""]
    return "\n".join(lines)


def write_sweeps(
    out: Path, seed: int, quick: bool, progress: bool, mugs, command: str, placements, distances
) -> list[Path]:
    """Both sweeps (the registration sweep's first level is the hand-eye sweep's first: the same
    condition) into ``paper_sweep.json`` / ``.md`` / ``.png``."""
    from catgrasp_jax.experiments.paper import paper_sweep

    hand_eye = paper_sweep(seed, quick, progress, mugs=mugs, kind="hand_eye")
    registration = paper_sweep(seed, quick, progress, mugs=mugs, kind="registration", skip=(0,))
    registration["levels"] = hand_eye["levels"][:1] + registration["levels"]
    sweep = {"experiment": "paper_sweep", "command": command, "hand_eye": hand_eye, "registration": registration}
    paths = [out / "paper_sweep.json", out / "paper_sweep.md", out / "paper_sweep.png"]
    paths[0].write_text(json.dumps(sweep, indent=1, default=float))
    paths[1].write_text(_sweep_markdown(sweep, command))
    plot_sweep(sweep, placements, distances, paths[2])
    return paths


def write_placements(
    out: Path,
    placements: dict[str, dict],
    jittered: dict[str, dict],
    distances: dict[str, float],
    command: str,
    quick: bool,
) -> list[Path]:
    """``paper_placements.json`` / ``.md`` and ``paper_fig15.png`` from the §6 runs: ``placements`` (the
    planner's defaults) and ``jittered`` (``validation_jitter`` on), each by registration mode."""
    up, six = placements["upright"], placements["6dof"]
    record = {
        "command": command,
        "conditions": {**up["conditions"], "shape_distance": distances},
        "methods": up["summary"]["methods"],
        "sign_test": up["summary"]["sign_test"],
        "six_dof": {**six["summary"], "seconds": six["seconds"]},
        "validation_jitter": {
            reg: {**r["summary"], "validation_jitter": r["conditions"]["validation_jitter"]}
            for reg, r in jittered.items()
        },
        "seconds": up["seconds"],
        "rows": {
            **{reg: r["rows"] for reg, r in placements.items()},
            **{f"{reg}, validation jitter": r["rows"] for reg, r in jittered.items()},
        },
        "quick": quick,
    }
    paths = [out / "paper_placements.json", out / "paper_placements.md", out / "paper_fig15.png"]
    paths[0].write_text(json.dumps(record, indent=1, default=float))
    tables = {
        **placements,
        **{f"{reg}, planner with validation_jitter {1000 * JITTER_STUDY:.0f} mm": r for reg, r in jittered.items()},
    }
    paths[1].write_text(paper_markdown(tables, distances, command))
    plot_fig15(placements, distances, paths[2])
    return paths


def write_paper(
    out: str | Path,
    seed: int = 0,
    quick: bool = False,
    progress: bool = True,
    command: str = "",
    arm: str | None = None,
) -> list[Path]:
    """Run every study of the module docstring into ``out``; return the files written. ``arm`` (a
    registered arm's name) stands the arm behind the table in the placement studies: Table 2's
    reachability row counted, the reach term in the objective."""
    from catgrasp_jax.data import default_model
    from catgrasp_jax.experiments import run_experiment
    from catgrasp_jax.experiments.paper import paper_mugs, paper_placements, shape_distance
    from catgrasp_jax.experiments.report import write_report

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    command = command or "catgrasp experiment paper" + (" --quick" if quick else "")
    mugs = paper_mugs(quick)
    training = default_model("mug").objects
    distances = {m.name: shape_distance(m, training) for m in mugs}
    placements = {
        reg: paper_placements(reg, seed=seed, quick=quick, progress=progress, mugs=mugs, arm=arm)
        for reg in ("upright", "6dof")
    }
    robust = PlannerConfig(z_min=Z_MIN, validation_jitter=JITTER_STUDY)
    jittered = {
        reg: paper_placements(reg, seed=seed, quick=quick, progress=progress, mugs=mugs, config=robust, arm=arm)
        for reg in ("upright", "6dof")
    }
    paths = write_placements(out, placements, jittered, distances, command, quick)
    up = placements["upright"]
    paths += write_sweeps(out, seed, quick, progress, mugs, command, up, distances)
    for name in ("tools", "loo_mug", "novel_mug", "novel_bottle"):
        result = run_experiment(name, quick=quick, seed=seed, progress=progress)
        paths += write_report(result, out, f"{command} (part of it)")
    return [p for p in paths if p.exists()]
