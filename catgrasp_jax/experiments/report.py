"""Write an experiment's result as JSON + markdown + PNG (``benchmarks/results/experiments/``).

Charts: leave-one-out -> the Fig. 5/6-style stacked bars (share of cases where each density is
better / equal / worse than best single, by trial outcome and by epsilon) plus success rates;
placements -> outcomes and Table-2 causes per method; tool transfer -> Table 1's epsilons; solver
comparison -> objective, evaluations and time of L-BFGS vs Nelder-Mead.
"""

from __future__ import annotations

import json
import platform
from pathlib import Path

import numpy as np

from catgrasp_jax.experiments.methods import DENSITY_METHODS, METHODS
from catgrasp_jax.experiments.scoring import CAUSES
from catgrasp_jax.plots.files import new_figure

__all__ = ["markdown", "write_report"]

LABELS = {"gaussian": "Gaussian", "gaussian_r": "Gaussian-R", "laplace": "Laplace", "best_single": "best single"}


def _fmt(x) -> str:
    return f"{x:.3f}" if isinstance(x, float) else str(x)


def _method_table(title: str, key: str, rows: dict[str, dict[str, float]], fmt: str) -> list[str]:
    """A markdown table under ``title``: one row per ``rows`` entry (named in column ``key``), one
    column per method of ``METHODS``."""
    lines = ["", title, "", f"| {key} | " + " | ".join(LABELS[m] for m in METHODS) + " |"]
    lines.append("|---" * (len(METHODS) + 1) + "|")
    lines += [f"| {name} | " + " | ".join(fmt.format(v[m]) for m in METHODS) + " |" for name, v in rows.items()]
    return lines


def markdown(result: dict, command: str) -> str:
    """The result as a markdown page (headline tables, then every row)."""
    name = result["experiment"]
    s = result["summary"]
    hand = result.get("hand", "barrett")
    lines = [
        f"# {name}" + (f" ({hand})" if hand != "barrett" else ""),
        "",
        f"Regenerate: `{command}`",
        "",
        f"Machine: {platform.machine()}, {platform.system()}; quick={result.get('quick')}; "
        f"{s.get('seconds', 0):.0f} s.",
        "",
    ]
    if name.startswith(("leave_one_out", "novel_families")) or name == "tool_transfer":
        lines += ["| method | success rate |", "|---|---|"]
        lines += [f"| {LABELS[m]} | {v:.2f} |" for m, v in s["success_rate"].items()]
        lines += [
            "",
            "Against best single (share of cases), by trial outcome and by epsilon:",
            "",
            "| method / by | better | equal | worse |",
            "|---|---|---|---|",
        ]
        for k, v in s["vs_best_single"].items():
            m, by = k.split("/")
            lines.append(f"| {LABELS[m]} / {by} | {v['better']:.2f} | {v['equal']:.2f} | {v['worse']:.2f} |")
        if "per_task_success" in s:
            lines += _method_table("Success rate per task:", "task", s["per_task_success"], "{:.2f}")
        if isinstance(s.get("sign_test"), dict):
            lines += [
                "",
                "Sign test against best single (outcomes 1 / 0 / -1; better / worse / tied, two-sided p):",
                "",
                "| task | " + " | ".join(LABELS[m] for m in DENSITY_METHODS) + " |",
                "|---" * (1 + len(DENSITY_METHODS)) + "|",
            ]
            for group, tests in s["sign_test"].items():
                cells = [tests[f"{m}_vs_best_single"] for m in DENSITY_METHODS]
                lines.append(
                    f"| {group} | "
                    + " | ".join(f"{t['better']} / {t['worse']} / {t['ties']}, p = {t['p']:.3g}" for t in cells)
                    + " |"
                )
        if "table1" in s:
            title = "Table 1 (epsilon of the result on the true knife, -1 where not a success):"
            lines += _method_table(title, "knife", s["table1"], "{:.4f}")
    elif name == "placements":
        lines += [
            "| method | success | partial | failure | collision | failure rate | not-success rate | "
            + " | ".join(CAUSES)
            + " |",
            "|---" * (7 + len(CAUSES)) + "|",
        ]
        for m, c in s["counts"].items():
            lines.append(
                f"| {LABELS[m]} | {c['success']} | {c['partial']} | {c['failure']} | {c['collision']} | "
                f"{c['failure_rate']:.2f} | {c.get('not_success_rate', float('nan')):.2f} | "
                + " | ".join(str(c["causes"][k]) for k in CAUSES)
                + " |"
            )
        lines += [
            "",
            "Failure rate: failure + collision (the paper's Table 2 counts partial successes apart); the causes "
            "are assigned to every grasp that is not a success (`experiments.scoring`).",
        ]
    elif name == "solver_comparison":
        lines += [
            "| solver | median log f | median evaluations | median optimisation [s] | success rate |",
            "|---|---|---|---|---|",
        ]
        for solver in ("lbfgs", "nelder_mead"):
            v = s[solver]
            lines.append(
                f"| {solver} | {v['median_log_objective']:.3f} | {v['median_evaluations']:.0f} | "
                f"{v['median_optimisation_seconds']:.4f} | {v['success_rate']:.2f} |"
            )
        g = s["lbfgs_minus_nm_log_objective"]
        lines += [
            "",
            f"log f (L-BFGS) - log f (Nelder-Mead): median {g['median']:.3f}, min {g['min']:.3f}, "
            f"max {g['max']:.3f}; same trial outcome in {s['same_outcome']:.0%} of the cases.",
        ]
    rows = result["rows"]
    if rows:
        keys = [k for k in rows[0] if k not in ("pose",)]
        lines += ["", "## Every case", "", "| " + " | ".join(keys) + " |", "|---" * len(keys) + "|"]
        for r in rows:
            lines.append("| " + " | ".join(_fmt(r.get(k)) for k in keys) + " |")
    return "\n".join(lines) + "\n"


def _plot(result: dict, path: Path) -> None:
    name = result["experiment"]
    s = result["summary"]
    if name.startswith(("leave_one_out", "novel_families")) or name == "tool_transfer":
        fig = new_figure(figsize=(11, 4))
        axes = fig.subplots(1, 2)
        ax = axes[0]
        labels, better, equal, worse = [], [], [], []
        for by in ("outcome", "epsilon"):
            for m in DENSITY_METHODS:
                v = s["vs_best_single"].get(f"{m}/{by}")
                if v:
                    labels.append(f"{LABELS[m]}\nby {by}")
                    better.append(v["better"])
                    equal.append(v["equal"])
                    worse.append(v["worse"])
        x = np.arange(len(labels))
        ax.bar(x, better, color="seagreen", label="better")
        ax.bar(x, equal, bottom=better, color="0.75", label="equal")
        ax.bar(x, worse, bottom=np.add(better, equal), color="indianred", label="worse")
        ax.set_xticks(x, labels, fontsize=7)
        ax.set_ylabel("share of cases")
        ax.set_title(f"{name}: against best single ({s['cases']} cases)", fontsize=9)
        ax.legend(fontsize=7)
        ax = axes[1]
        ms = list(s["success_rate"])
        ax.bar([LABELS[m] for m in ms], [s["success_rate"][m] for m in ms], color="steelblue")
        ax.set_ylim(0, 1)
        ax.set_ylabel("trial success rate on the true object")
        ax.set_title("success rate", fontsize=9)
    elif name == "placements":
        fig = new_figure(figsize=(11, 4))
        axes = fig.subplots(1, 2)
        ms = list(s["counts"])
        bottom = np.zeros(len(ms))
        for o, col in zip(
            ("success", "partial", "failure", "collision"), ("seagreen", "gold", "indianred", "purple"), strict=True
        ):
            v = np.array([s["counts"][m][o] for m in ms])
            axes[0].bar([LABELS[m] for m in ms], v, bottom=bottom, color=col, label=o)
            bottom += v
        axes[0].set_ylabel("scenes")
        axes[0].legend(fontsize=7)
        axes[0].set_title(f"placements: {s['scenes']} scenes, top grasp", fontsize=9)
        bottom = np.zeros(len(ms))
        for c, col in zip(CAUSES, ("purple", "darkorange", "indianred", "0.6"), strict=True):
            v = np.array([s["counts"][m]["causes"][c] for m in ms])
            axes[1].bar([LABELS[m] for m in ms], v, bottom=bottom, color=col, label=c)
            bottom += v
        axes[1].set_ylabel("failed scenes")
        axes[1].legend(fontsize=7)
        axes[1].set_title("failure causes (Table 2 rule)", fontsize=9)
    elif name == "solver_comparison":
        rows = result["rows"]
        lb = [r for r in rows if r["solver"] == "lbfgs"]
        nm = [r for r in rows if r["solver"] == "nelder_mead"]
        fig = new_figure(figsize=(13, 4))
        axes = fig.subplots(1, 3)
        a = [r["log_objective"] for r in lb]
        b = [r["log_objective"] for r in nm]
        axes[0].scatter(b, a, s=14)
        lo, hi = min(a + b), max(a + b)
        axes[0].plot([lo, hi], [lo, hi], "k--", lw=0.8)
        axes[0].set_xlabel("log f, Nelder-Mead")
        axes[0].set_ylabel("log f, L-BFGS")
        axes[1].bar(["L-BFGS", "Nelder-Mead"], [np.median([r["evaluations"] for r in x]) for x in (lb, nm)])
        axes[1].set_ylabel("median evaluations per plan")
        axes[2].bar(["L-BFGS", "Nelder-Mead"], [np.median([r["optimisation_seconds"] for r in x]) for x in (lb, nm)])
        axes[2].set_ylabel("median optimisation time [s]")
        fig.suptitle("gradient vs simplex inside the pipeline (Laplace)", fontsize=10)
    else:
        return
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def write_report(result: dict, out_dir: str | Path, command: str) -> list[Path]:
    """Write ``<name>.json``, ``<name>.md`` and ``<name>.png`` into ``out_dir`` (``<name>_<hand>`` for
    another hand than the Barrett: ``result["hand"]``); return the paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    name = result["experiment"] + (f"_{result['hand']}" if result.get("hand", "barrett") != "barrett" else "")
    paths = [out / f"{name}.json", out / f"{name}.md", out / f"{name}.png"]
    paths[0].write_text(json.dumps({**result, "command": command}, indent=1, default=float))
    paths[1].write_text(markdown(result, command))
    _plot(result, paths[2])
    return [p for p in paths if p.exists()]
