"""The experiments: the comparison and failure-cause rules, and quick runs of the protocols and the
demo that check their reports' structure and numbers."""

import json

import numpy as np
import pytest

from catgrasp_jax.cli import main
from catgrasp_jax.errors import CatgraspInputError
from catgrasp_jax.experiments import EXPERIMENTS, run_experiment
from catgrasp_jax.experiments.methods import METHODS
from catgrasp_jax.experiments.report import write_report
from catgrasp_jax.experiments.scoring import CAUSES, Score, compare, failure_cause
from catgrasp_jax.sim.trial import COLLISION, FAILURE, PARTIAL, SUCCESS


def test_compare_ranks_outcomes_and_epsilons():
    ok, part, fail, coll = (
        Score(SUCCESS, 0.1, 4),
        Score(PARTIAL, 0.2, 4),
        Score(FAILURE, 0.3, 2),
        Score(COLLISION, -1, 0),
    )
    assert compare(ok, part) == 1 and compare(part, ok) == -1 and compare(fail, coll) == 0
    assert compare(ok, Score(SUCCESS, 0.05, 3)) == 0  # same outcome: equal by outcome
    assert compare(ok, Score(SUCCESS, 0.05, 3), by="epsilon") == 1
    assert compare(part, ok, by="epsilon") == -1  # a partial grasp counts -1 (Table 1 convention)
    assert compare(ok, Score(SUCCESS, 0.1005, 3), by="epsilon") == 0  # within the tie tolerance
    with pytest.raises(ValueError):
        compare(ok, ok, by="weight")


def test_failure_causes_follow_the_documented_order():
    args = dict(task="top", threshold=0.5, palm_z=0.12, z_min=0.03)
    assert failure_cause(Score(SUCCESS, 0.1, 4), 0.1, 1.0, stability=0.0, **args) == ""
    assert failure_cause(Score(COLLISION, -1, 0), 0.0, 0.0, stability=1.0, **args) == CAUSES[0]
    assert failure_cause(Score(FAILURE, -1, 0), 0.02, 0.0, stability=1.0, **args) == CAUSES[1]
    assert failure_cause(Score(FAILURE, -1, 0), 0.005, 1.0, stability=1.0, **args) == CAUSES[2]  # yaw: no matter
    side = dict(args, task="side")
    assert failure_cause(Score(FAILURE, -1, 0), 0.005, 1.0, stability=1.0, **side) == CAUSES[1]
    assert failure_cause(Score(PARTIAL, 0.1, 3), 0.005, 0.0, stability=0.2, **args) == CAUSES[3]


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_tool_transfer_quick_report(tmp_path):
    result = run_experiment("tools", quick=True, progress=False)
    rows = result["rows"]
    assert len(rows) == 2 * len(METHODS)  # two knives x four methods
    assert {r["method"] for r in rows} == set(METHODS)
    for r in rows:
        assert r["outcome"] in ("success", "partial", "failure", "collision")
        assert r["table_epsilon"] == -1.0 or (r["outcome"] == "success" and r["table_epsilon"] == r["epsilon"])
    table = result["summary"]["table1"]
    assert set(table) == {"knife_0", "knife_1"} and all(set(v) == set(METHODS) for v in table.values())
    shares = result["summary"]["vs_best_single"]["laplace/outcome"]
    assert np.isclose(shares["better"] + shares["equal"] + shares["worse"], 1.0)
    paths = write_report(result, tmp_path, "catgrasp experiment tools --quick")
    assert [p.suffix for p in paths] == [".json", ".md", ".png"]
    assert json.loads(paths[0].read_text())["experiment"] == "tool_transfer"
    assert "Table 1" in paths[1].read_text()


def test_experiments_run_with_another_hands_models_under_their_own_name(monkeypatch, capsys):
    """``run_experiment(hand=)`` hands the hand to its protocol (which loads that hand's default
    models); the report's files are named for another hand than the Barrett, beside the Barrett's;
    the paper's §6 stays the Barrett's."""
    from catgrasp_jax.experiments import protocols

    given = []

    def tools(quick=False, seed=0, hand=None):
        given.append(hand)
        return {"experiment": "tool_transfer", "hand": hand or "barrett"}

    monkeypatch.setattr(protocols, "tool_transfer", tools)
    assert run_experiment("tools", hand="franka") == {"experiment": "tool_transfer", "hand": "franka"}
    assert run_experiment("tools") == run_experiment("tools", hand="barrett")
    assert given == ["franka", None, "barrett"]
    assert main(["experiment", "paper", "--hand", "franka"]) == 2
    assert "the Barrett" in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_the_franka_hands_models_plan_and_score_the_tool_transfer(tmp_path):
    result = run_experiment("tools", quick=True, progress=False, hand="franka")
    assert result["experiment"] == "tool_transfer" and result["hand"] == "franka"
    assert len(result["rows"]) == 2 * len(METHODS)
    assert all(r["outcome"] in ("success", "partial", "failure", "collision") for r in result["rows"])
    paths = write_report(result, tmp_path, "catgrasp experiment tools --hand franka --quick")
    assert [p.name for p in paths] == [f"tool_transfer_franka{s}" for s in (".json", ".md", ".png")]
    assert paths[1].read_text().startswith("# tool_transfer (franka)") and "Table 1" in paths[1].read_text()


def test_unknown_experiment_fails_clearly(capsys):
    with pytest.raises(CatgraspInputError, match="unknown experiment"):
        run_experiment("fig7")
    assert "loo_mug" in EXPERIMENTS
    with pytest.raises(SystemExit):
        main(["experiment", "fig7"])


@pytest.mark.timeout(900)
def test_demo_plans_a_novel_mug_and_writes_pictures(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path), "--quick", "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "best single" in out and "chosen by" in out and "on the true mug" in out
    assert "short trial" in out and "full trial" not in out  # --quick says which trial scored it
    for name in ("plan.png", "grasp.png", "best_single.png"):
        assert (tmp_path / name).stat().st_size > 20_000
    data = json.loads((tmp_path / "plan.json").read_text())
    assert data["true_object"]["name"] == "mug_200" and data["score"]["outcome"] in (
        "success",
        "partial",
        "failure",
        "collision",
    )


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_novel_families_compares_every_method_per_task_with_sign_tests():
    from catgrasp_jax.experiments.protocols import novel_families
    from catgrasp_jax.objects.families import FAMILIES

    result = novel_families("can", quick=True, progress=False)
    rows = result["rows"]
    assert result["families"] == list(FAMILIES["can"])[:2] and result["tasks"] == ["side"]
    assert len(rows) == 2 * len(METHODS) and {r["family"] for r in rows} == set(result["families"])
    tests = result["summary"]["sign_test"]
    assert set(tests) == {"side", "all"}
    for t in tests["all"].values():
        assert t["better"] + t["worse"] + t["ties"] == 2 and 0 < t["p"] <= 1
    assert set(result["summary"]["per_task_success"]["side"]) == set(METHODS)
