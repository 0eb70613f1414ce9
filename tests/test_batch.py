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


@pytest.mark.timeout(900)
def test_batch_survives_a_killed_worker_records_errors_and_resumes(tmp_path):
    from catgrasp_jax.batch import run_batch
    from catgrasp_jax.data import default_model_path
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
        assert r["status"] == "ok" and len(r["pose"]) == 6 and len(r["fits"]) == 7 and r["task"] == "top"
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == {"ok": 6, "error": 2} and summary["task"] == "top"
    assert "| ok | 6 |" in (out / "summary.md").read_text()
    # Resume: only the scene whose result is gone is planned again; its plan is the same.
    before = results["view_03"]
    (out / "scenes" / "view_03.json").unlink()
    s2 = run_batch(default_model_path("mug"), scene_dir, "top", out, config, batch_size=4, num_cpus=2, progress=False)
    assert (s2.planned, s2.failed, s2.skipped) == (1, 0, 7)
    after = json.loads((out / "scenes" / "view_03.json").read_text())
    np.testing.assert_allclose(after["pose"], before["pose"], atol=1e-4)
    # Nothing left to do: no Ray started, the summary still counts every result.
    s3 = run_batch(default_model_path("mug"), scene_dir, "top", out, config, progress=False)
    assert (s3.planned, s3.skipped, s3.status["ok"]) == (0, 8, 6)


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
