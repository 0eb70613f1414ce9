"""Every view of a ROS bag planned as a scene (``catgrasp batch --bag``), resumable as ``catgrasp batch``.

``run_bag_batch(model_dir, bag, task, out, cloud_topic=...)`` plans each message of the camera topic
that has a camera-to-base transform (``robot.bags.bag_observations``; one every ``every``) with
``robot.planning.plan_robot`` and writes its base-frame answer to ``out/scenes/<stamp ns>.json``
atomically as soon as it is planned, with the key of what made it (``batch.plan_key`` and the bag
file's size and modification time), then ``out/summary.json`` and ``summary.md``. A rerun skips the
views that have a result of the same key (errors too, unless ``retry_failed``): a stopped run resumes.
A view the planner rejects as input (no table, the object cut by the image border) is recorded as an
error of stage ``"planning"`` and the run goes on. The views are planned one after another on this
host (each ``plan_robot`` call batches its own candidates; the compiled programs are reused).
"""

from __future__ import annotations

import time
from pathlib import Path

from catgrasp_jax.batch import BatchSummary, _model, _result_done, _summarise, _summary_md, _write_json, plan_key
from catgrasp_jax.errors import CatgraspInputError

__all__ = ["run_bag_batch"]


def _bag_stamp(path: Path) -> list[int]:
    """The bag's size and modification time [ns] (a ROS 2 bag directory: its files' sum and newest)."""
    files = [path] if path.is_file() else [p for p in path.rglob("*") if p.is_file()]
    stats = [p.stat() for p in files]
    return [int(sum(s.st_size for s in stats)), int(max(s.st_mtime_ns for s in stats))]


def run_bag_batch(
    model_dir: str | Path,
    bag: str | Path,
    task: str,
    out: str | Path,
    *,
    cloud_topic: str | None = None,
    depth_topic: str | None = None,
    camera_info_topic: str | None = None,
    base_frame: str | None = None,
    start: float = 0.0,
    every: int = 1,
    config=None,
    retry_failed: bool = False,
    progress: bool = True,
) -> BatchSummary:
    """Plan ``task`` for every view of ``bag`` (module docstring); the topics and frames as for
    ``robot.bags.from_bag``. Returns the ``BatchSummary`` (also in ``out/summary.json``)."""
    from tqdm.auto import tqdm

    from catgrasp_jax.planner import PlannerConfig
    from catgrasp_jax.robot.bags import bag_observations
    from catgrasp_jax.robot.planning import plan_robot

    t0 = time.perf_counter()
    bag, out = Path(bag), Path(out)
    if not bag.exists():
        raise CatgraspInputError(f"bag {bag} does not exist")
    config = config or PlannerConfig()
    model = _model(str(model_dir))  # loaded once per process: a second run reuses its compiled programs
    key = plan_key(model_dir, task, config, False, 0.0)
    stamp = _bag_stamp(bag)
    result_dir = out / "scenes"
    result_dir.mkdir(parents=True, exist_ok=True)
    names: list[str] = []
    planned = skipped = failed = 0
    errors: dict[str, str] = {}
    views = bag_observations(
        bag,
        cloud_topic=cloud_topic,
        depth_topic=depth_topic,
        camera_info_topic=camera_info_topic,
        base_frame=base_frame,
        start=start,
        every=every,
    )
    for obs in tqdm(views, desc=f"planning {task} from {bag.name}", unit="view", disable=not progress):
        name = str(obs.stamp)
        names.append(name)
        path = result_dir / f"{name}.json"
        if _result_done(path, key, stamp, retry_failed):
            skipped += 1
            continue
        record = {"key": key, "source_stamp": stamp, "topic": obs.topic, "stamp_ns": obs.stamp}
        try:
            grasp = plan_robot(model, task, config=config, **obs.plan_inputs())
        except CatgraspInputError as exc:
            failed += 1
            errors[name] = str(exc)
            _write_json(path, {**record, "status": "error", "stage": "planning", "reason": str(exc)})
            continue
        planned += 1
        _write_json(path, {**record, **grasp.to_json()})
    seconds = time.perf_counter() - t0
    summary = _summarise(result_dir, names, len(names), planned, skipped, failed, seconds, errors)
    _write_json(out / "summary.json", {"model": str(model_dir), "task": task, "bag": str(bag), **summary.to_json()})
    (out / "summary.md").write_text(_summary_md(summary, str(model_dir), task))
    return summary
