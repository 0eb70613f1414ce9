"""``catgrasp batch``: Ray fan-out, a worker killed mid-batch, resume, and per-scene error records."""

from __future__ import annotations

import json
import signal
import threading
import time

import numpy as np
import pytest

from catgrasp_jax.errors import CatgraspInputError


def _views(tmp_path, count: int):
    """``count`` partial views of two novel mugs at several yaws and shifts, saved as .npy files."""
    from catgrasp_jax.experiments.cases import make_case
    from catgrasp_jax.objects import make_object

    base = [make_case(make_object("mug", 300 + k), seed=40 + k).cloud for k in range(2)]
    rng = np.random.default_rng(3)
    scene_dir = tmp_path / "scenes"
    scene_dir.mkdir()
    for k in range(count):
        v = base[k % 2]
        yaw = rng.uniform(-np.pi, np.pi)
        c, s = np.cos(yaw), np.sin(yaw)
        rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        centre = np.array([*v[:, :2].mean(axis=0), 0.0])
        np.save(scene_dir / f"view_{k:02d}.npy", (v - centre) @ rot.T + centre + [*rng.uniform(-0.05, 0.05, 2), 0])
    (scene_dir / "broken.npy").write_text("not a cloud")
    np.save(scene_dir / "tiny.npy", np.zeros((10, 3)))
    return scene_dir


def _kill_one_worker(found: list, stop: threading.Event) -> None:
    """SIGKILL the first Ray worker seen running a registration task (its process title says so)."""
    import psutil

    while not stop.is_set():
        for proc in psutil.process_iter(["pid", "cmdline"]):
            cmd = " ".join(proc.info["cmdline"] or [])
            if "ray::prepare_scene" in cmd:
                try:
                    proc.send_signal(signal.SIGKILL)
                except psutil.Error:
                    continue
                found.append(proc.info["pid"])
                return
        time.sleep(0.02)


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_batch_survives_a_killed_worker_records_errors_and_resumes(tmp_path):
    from catgrasp_jax.batch import run_batch
    from catgrasp_jax.data import default_model, default_model_path
    from catgrasp_jax.planner import PlannerConfig

    scene_dir = _views(tmp_path, 6)
    out = tmp_path / "out"
    config = PlannerConfig(validate=False)
    killed: list[int] = []
    stop = threading.Event()
    killer = threading.Thread(target=_kill_one_worker, args=(killed, stop), daemon=True)
    killer.start()
    try:
        s = run_batch(
            default_model_path("mug"), scene_dir, "top", out, config, batch_size=4, num_cpus=2, progress=False
        )
    finally:
        stop.set()
        killer.join(5)
    assert killed, "no Ray worker was seen running a registration task"
    # Nothing lost: every scene has its result, the killed task was rerun by Ray.
    assert (s.total, s.planned, s.failed, s.skipped) == (8, 6, 2, 0)
    assert s.status == {"ok": 6, "error": 2}
    results = {p.stem: json.loads(p.read_text()) for p in (out / "scenes").glob("*.json")}
    assert sorted(results) == sorted(["broken", "tiny", *[f"view_{k:02d}" for k in range(6)]])
    assert results["broken"]["stage"] == "load" and "not a readable point cloud" in results["broken"]["reason"]
    assert "at least 50" in results["tiny"]["reason"]
    for k in range(6):
        r = results[f"view_{k:02d}"]
        assert r["status"] == "ok" and len(r["grasp"]["pose"]) == 6 and r["task"] == "top"
        assert len(r["fits"]) == len(default_model("mug").objects)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == {"ok": 6, "error": 2} and summary["task"] == "top"
    assert "| ok | 6 |" in (out / "summary.md").read_text()
    # Resume: only the scene whose result is gone is planned again; its plan is the same.
    before = results["view_03"]
    (out / "scenes" / "view_03.json").unlink()
    s2 = run_batch(default_model_path("mug"), scene_dir, "top", out, config, batch_size=4, num_cpus=2, progress=False)
    assert (s2.planned, s2.failed, s2.skipped) == (1, 0, 7)
    after = json.loads((out / "scenes" / "view_03.json").read_text())
    np.testing.assert_allclose(after["grasp"]["pose"], before["grasp"]["pose"], atol=1e-4)
    # Nothing left to do: no Ray started, the summary still counts every result.
    s3 = run_batch(default_model_path("mug"), scene_dir, "top", out, config, progress=False)
    assert (s3.planned, s3.skipped, s3.status["ok"]) == (0, 8, 6)
    # Another task on the same out: every scene is planned again, and every record is of that task.
    s4 = run_batch(default_model_path("mug"), scene_dir, "side", out, config, num_cpus=2, progress=False)
    assert (s4.planned, s4.skipped) == (6, 0)
    again = [json.loads(p.read_text()) for p in (out / "scenes").glob("*.json")]
    assert {r["task"] for r in again} == {"side"} and json.loads((out / "summary.json").read_text())["task"] == "side"


def test_scene_discovery_and_bad_arguments(tmp_path):
    from catgrasp_jax.batch import run_batch, scene_files, scene_names
    from catgrasp_jax.data import default_model_path

    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    for d in ("a", "b"):
        np.save(tmp_path / d / "view.npy", np.zeros((60, 3)))
    (tmp_path / "a" / "notes.md").write_text("not a cloud file")
    files = scene_files(str(tmp_path / "*" / "*.npy"))
    assert [f.parent.name for f in files] == ["a", "b"]
    names = scene_names(files)
    assert len(set(names)) == 2 and all(n.endswith("view") for n in names)
    assert scene_files(tmp_path / "a") == [tmp_path / "a" / "view.npy"]  # suffix filter
    with pytest.raises(CatgraspInputError, match="no scene files"):
        scene_files(tmp_path / "nothing-*.npy")
    with pytest.raises(CatgraspInputError, match="task"):
        run_batch(default_model_path("mug"), tmp_path / "a", "pour", tmp_path / "out")
    with pytest.raises(CatgraspInputError, match="batch_size"):
        run_batch(default_model_path("mug"), tmp_path / "a", "top", tmp_path / "out", batch_size=0)


def test_a_result_stands_only_for_the_inputs_that_made_it(tmp_path):
    """A rerun on the same ``out`` with another task, model, setting or cloud file plans the scene
    again: the result's key names what made it (on 3ba32b7 a rerun with another task kept every
    scene file of the old task while the summary named the new one)."""
    import dataclasses

    from catgrasp_jax.batch import _file_stamp, _result_done, plan_key
    from catgrasp_jax.data import default_model_path
    from catgrasp_jax.planner import PlannerConfig

    mug, bottle = default_model_path("mug"), default_model_path("bottle")
    config = PlannerConfig()
    key = plan_key(mug, "top", config, False, 0.3)
    assert key == plan_key(mug, "top", PlannerConfig(), False, 0.3)  # deterministic
    others = [
        plan_key(mug, "side", config, False, 0.3),
        plan_key(bottle, "top", config, False, 0.3),
        plan_key(mug, "top", PlannerConfig(density="gaussian"), False, 0.3),
        plan_key(mug, "top", PlannerConfig(validate=False), False, 0.3),
        plan_key(mug, "top", config, True, 0.3),
        plan_key(mug, "top", config, False, 0.5),
    ]
    assert key not in others and len(set(others)) == len(others)
    # The fields that only change the speed keep the key.
    assert key == plan_key(mug, "top", dataclasses.replace(config, workers=3, chunk=8, trial_batch=64), False, 0.3)

    cloud = tmp_path / "view.npy"
    np.save(cloud, np.zeros((60, 3)))
    stamp = _file_stamp(cloud)
    result = tmp_path / "view.json"
    for status, done in (("ok", True), ("refused", True), ("error", True)):
        result.write_text(json.dumps({"status": status, "key": key, "source_stamp": stamp}))
        assert _result_done(result, key, stamp, retry_failed=False) is done
    assert not _result_done(result, key, stamp, retry_failed=True)  # an error, retried
    result.write_text(json.dumps({"status": "ok", "key": key, "source_stamp": stamp}))
    assert not _result_done(result, others[0], stamp, retry_failed=False)  # another task
    result.write_text(json.dumps({"status": "ok", "task": "top"}))  # a result of an older version: no key
    assert not _result_done(result, key, stamp, retry_failed=False)
    time.sleep(0.01)
    np.save(cloud, np.ones((70, 3)))  # the cloud file rewritten under the same name
    assert _file_stamp(cloud) != stamp
