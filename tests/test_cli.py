"""The command line: help, the demo (small), and clean errors."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from catgrasp_jax.cli import main
from catgrasp_jax.objects import DEFAULT_SET_SIZES

ROOT = Path(__file__).resolve().parents[1]


def test_help_lists_the_demo(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["--help"])
    assert exit_info.value.code == 0
    assert "demo" in capsys.readouterr().out


def test_python_dash_m_is_the_same_command():
    out = subprocess.run([sys.executable, "-m", "catgrasp_jax", "--help"], capture_output=True, text=True, check=True)
    assert "usage: catgrasp" in out.stdout and "demo" in out.stdout


@pytest.mark.slow
def test_landscape_prints_every_density_and_solver_and_writes_a_png(tmp_path, capsys):
    assert main(["landscape", "--out", str(tmp_path), "--quick", "--no-progress", "--task", "side"]) == 0
    text = capsys.readouterr().out
    for name in ("gaussian ", "gaussian_r", "laplace", "lbfgs", "optax_lbfgs", "adam", "nelder_mead"):
        assert name in text
    png = tmp_path / "landscape.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000
    rows = [line.split() for line in (tmp_path / "landscape.txt").read_text().splitlines()[2:]]
    assert len(rows) == 12
    # Labelled as what it is (on 3ba32b7: "demo" in the progress bar, the title and demo.txt).
    assert not (tmp_path / "demo.txt").exists() and "demo" not in text
    # for each density the gradient solver's optimum is at least as good as Nelder-Mead's (within 1e-3)
    by = {(r[0], r[1]): float(r[2]) for r in rows}
    for density in ("gaussian_r", "laplace"):
        assert by[(density, "lbfgs")] >= by[(density, "nelder_mead")] - 1e-3


def test_bad_input_prints_one_line_and_exits_2(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["demo", "--task", "pour"])
    assert exit_info.value.code == 2
    assert "invalid choice" in capsys.readouterr().err


def _run_benchmark(script: str, out: Path, *args: str) -> dict:
    """Run ``benchmarks/<script>`` with ``--json out`` and return the JSON it wrote."""
    cmd = [sys.executable, str(ROOT / "benchmarks" / script), *args, "--json", str(out)]
    subprocess.run(cmd, check=True, capture_output=True, cwd=ROOT)
    return json.loads(out.read_text())


@pytest.mark.slow
def test_benchmark_scripts_write_their_stable_keys(tmp_path):
    report = _run_benchmark(
        "bench_optimizers.py", tmp_path / "opt.json", "--scenes", "3", "--densities", "gaussian_r", "--no-figure"
    )
    assert report["scenes"] == 3
    for name in ("lbfgs", "optax_lbfgs", "nelder_mead"):
        row = report["solvers"][name]
        assert 0.0 <= row["frac_within_1e-3"] <= 1.0
        assert row["evals_per_start"] > 0 and row["seconds_per_scene"] > 0
    report = _run_benchmark("bench_planning.py", tmp_path / "plan.json", "--sizes", "1,4", "--repeats", "1")
    assert isinstance(report["device"], str)
    assert [r["scenes"] for r in report["runs"]] == [1, 4]
    assert all(r["scenes_per_s"] > 0 and r["compile_s"] >= 0 for r in report["runs"])


def test_trial_variants_benchmark_writes_its_stable_keys(tmp_path):
    """The variant benchmark on ten knife trials: every set with both outcome counts, one listed
    disagreement per trial that differs, and the result files."""
    args = ("--variants", "iter5", "--categories", "knife", "--probes", "4", "--per-object-scale", "0.1")
    report = _run_benchmark("bench_trial_variants.py", tmp_path / "tv.json", *args, "--out", str(tmp_path))
    assert report["trials"] == 10 and report["reference"]["seconds"] > 0
    row = report["variants"]["iter5"]
    assert set(row["sets"]) == {"probes/knife", "knife/use"} and 0.0 <= row["agreement"] <= 1.0
    assert all(sum(s["reference"]) == s["n"] == sum(s["variant"]) for s in row["sets"].values())
    assert len(row["disagreements"]) == round((1 - row["agreement"]) * report["trials"])
    assert list(tmp_path.glob("trial_variants_mujoco_*.md")) and list(tmp_path.glob("trial_variants_mujoco_*.json"))


def test_render_command_writes_pngs(tmp_path):
    assert main(["render", "--hand-only", "--out", str(tmp_path / "hand.png")]) == 0
    assert (tmp_path / "hand.png").stat().st_size > 10_000
    assert main(["render", "--quick", "--out", str(tmp_path / "grasp.png")]) == 0
    assert (tmp_path / "grasp.png").stat().st_size > 10_000
    assert main(["render", "--category", "teapot", "--out", str(tmp_path / "x.png")]) == 2


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_validation_benchmark_quick_writes_its_stable_keys(tmp_path):
    # The smallest run that has every key: 8 parity probes, and one timed MJX batch of as many.
    quick = ("--quick", "--parity", "8", "--mujoco-batch", "8", "--out", str(tmp_path))
    report = _run_benchmark("bench_validation.py", tmp_path / "validation.json", *quick)
    assert isinstance(report["device"], str)
    assert report["parity"]["n"] == 8 and 0.0 <= report["parity"]["agreement"] <= 1.0
    assert [r["batch"] for r in report["runs"] if r["backend"] == "mjx"] == [8]
    backends = {run["backend"] for run in report["runs"]}
    assert backends == {"mjx", "mujoco"}
    assert all(run["batch"] >= 1 and run["trials_per_s"] > 0 for run in report["runs"])
    assert report["complete"] is True  # written after each run; complete once the command finished
    assert "mujoco 3.17.0" in report["software"] and report["host_cores"] >= 1
    (md,) = tmp_path.glob("validation_quick_*.md")
    assert "Software: JAX " in md.read_text()
    # --combine: another run of the same card and trial (here a made-up Warp row) joins this one.
    serial = next(r["trials_per_s"] for r in report["runs"] if r["backend"] == "mujoco" and r["threads"] == 1)
    part = tmp_path / "warp_part.json"
    part.write_text(json.dumps(dict(report, runs=[{"backend": "warp", "batch": 32, "trials_per_s": 4 * serial}])))
    both = ("--combine", str(tmp_path / "validation.json"), str(part), "--out", str(tmp_path))
    joined = _run_benchmark("bench_validation.py", tmp_path / "joined.json", *both)
    assert [r["backend"] for r in joined["runs"]] == [r["backend"] for r in report["runs"]] + ["warp"]
    assert joined["warp_best_over_mujoco_serial"] == pytest.approx(4.0)
    assert joined["parity"] == report["parity"] and "--combine" in joined["command"]
    part.write_text(json.dumps(dict(report, device="another card")))
    refused = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "bench_validation.py"), *both], capture_output=True, text=True
    )
    assert refused.returncode == 2 and "differ in ['device']" in refused.stderr


@pytest.mark.slow
def test_training_benchmark_writes_its_figure_with_or_without_the_exploration_timing(tmp_path):
    args = ("--objects", "1", "--samples", "8", "--quick")
    report = _run_benchmark("bench_training.py", tmp_path / "training.json", *args, "--no-exploration")
    assert report["backend"] == "mujoco" and report["objects"] == 1 and report["schedule"] == "quick"
    assert report["seconds"] > 0 and report["exploration_trials_per_s"] is None
    assert report["software"].startswith("JAX ") and report["host_cores"] >= 1 and len(report["date"]) == 10
    # Every demonstration found or reported left out: top, side and handle of the one mug.
    assert report["demonstrations"] + len(report["left_out"]) == 3
    report = _run_benchmark("bench_training.py", tmp_path / "timed.json", *args)
    assert report["exploration_trials"] == report["demonstrations"] * (6 * 2 * 7 + 3 * 12)  # grid + 3 cuts
    assert report["exploration_trials_per_s"] > 0


def test_registration_benchmark_quick_writes_its_stable_keys(tmp_path):
    report = _run_benchmark("bench_registration.py", tmp_path / "registration.json", "--quick")
    assert report["models"] == DEFAULT_SET_SIZES["mug"]
    assert report["seconds_per_scene"] > 0
    assert 0.0 <= report["self_within_1cm_10deg"] <= 1.0


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_pipeline_benchmark_quick_writes_its_stable_keys(tmp_path):
    views = tmp_path / "views.npz"
    subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "bench_pipeline.py"), "--make-views", "2", "--views", str(views)],
        check=True,
        capture_output=True,
        cwd=ROOT,
    )
    report = _run_benchmark(
        "bench_pipeline.py",
        tmp_path / "pipeline.json",
        *("--views", str(views), "--scenes", "3", "--repeats", "1", "--warmup-scenes", "2"),
        *("--workers", "1", "--schedule", "quick", "--quick"),
    )
    assert report["scenes"] == 3 and report["warmup_scenes"] == 2 and report["backend"] == "mujoco"
    assert report["scenes_per_s"] > 0 and report["single_scene_seconds_median"] > 0
    assert set(report["batch_stages_seconds"]) >= {"registration", "optimisation", "validation"}
    assert report["validation_trials"] >= 3 and sum(report["rules"].values()) == 3
    # What a figure depends on travels with it: the versions, the host's cores, the day.
    assert report["software"].startswith("JAX ") and "mujoco-mjx 3.17.0" in report["software"]
    assert report["host_cores"] >= 1 and len(report["date"]) == 10
