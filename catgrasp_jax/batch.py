"""Planning for a directory of scenes: Ray fans the CPU stages out, the planner batches the rest.

``run_batch(model_dir, scenes, task, out)`` (the ``catgrasp batch`` command) plans a task grasp for
every cloud file of a directory or glob and writes one JSON per scene plus a summary:

1. **CPU stage, on Ray.** One Ray task per scene reads the file (``perception.load_cloud``),
   optionally removes the table (``segment_object``) and registers the cloud to every training
   model (``perception.register_all``). ``ray.init()`` starts a local Ray on this machine's cores by
   default; ``address=`` joins a cluster, so the registrations run on every host's cores. Workers
   run JAX on the CPU only (``JAX_PLATFORMS=cpu``): the accelerators stay with the driver.
2. **Accelerator stage, on the driver.** As registrations come back they are gathered into batches
   of ``batch_size`` scenes; each batch is one ``planner.plan_batch`` call (one batched solve,
   sharded over the local devices when there are several, and one batched validation), while Ray
   keeps registering the next scenes.

No scene is lost and none is done twice:

* a scene's result is written atomically (``scenes/<name>.json``, temporary file + rename) as soon as
  its batch is planned; a rerun with the same ``out`` skips every scene that has a result (errors
  too, unless ``retry_failed``), so a stopped batch resumes where it stopped;
* each result carries the key of what made it (``plan_key``: the task, the model's files, the
  planner's settings that change a plan, the table removal, the package version) and the scene
  file's size and modification time: a rerun with another task, model or setting, or over a changed
  cloud file, plans that scene again instead of keeping a result of other inputs;
* a bad file or a failed registration is recorded as ``{"status": "error", "stage", "reason"}``
  and the batch goes on; a registration whose best model explains less than
  ``min_inlier_fraction`` of the observed points is recorded as a registration failure;
* a Ray worker that dies (killed, out of memory) has its task rerun by Ray (``max_retries``); only
  a task that fails every retry is recorded, as an error of stage ``"worker"``.

The summary (``summary.json`` + ``summary.md``) counts the scenes by status and by the rule that chose
each grasp, and gives the wall time and scenes/s of this run.
"""

from __future__ import annotations

import dataclasses
import glob as globlib
import hashlib
import json
import os
import time
from collections import deque
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from catgrasp_jax.errors import CatgraspInputError

__all__ = ["CLOUD_SUFFIXES", "BatchSummary", "plan_key", "run_batch", "scene_files", "scene_names"]

#: Files a scene directory is searched for (``perception.load_cloud`` reads them).
CLOUD_SUFFIXES = (".npy", ".ply", ".pcd", ".xyz", ".txt")


@dataclass
class BatchSummary:
    """What one ``run_batch`` call did.

    Attributes:
      total: scene files found. planned: scenes planned by this call. skipped: scenes that already
        had a result. failed: scenes recorded as errors by this call (``errors``: name -> reason).
      status: counts over every result file (this call's and earlier ones): ``ok`` / ``error``.
      seconds: wall time of this call; scenes_per_s: (planned + failed) / seconds.
    """

    total: int
    planned: int
    skipped: int
    failed: int
    seconds: float
    status: dict[str, int] = field(default_factory=dict)
    rules: dict[str, int] = field(default_factory=dict)
    errors: dict[str, str] = field(default_factory=dict)

    @property
    def scenes_per_s(self) -> float:
        return (self.planned + self.failed) / self.seconds if self.seconds > 0 else float("nan")

    def to_json(self) -> dict:
        return {**asdict(self), "scenes_per_s": self.scenes_per_s}


def scene_files(scenes: str | Path | Sequence[str | Path]) -> list[Path]:
    """The cloud files of a directory (``CLOUD_SUFFIXES``, sorted), a glob pattern, or a list of paths."""
    if isinstance(scenes, (list, tuple)):
        files = [Path(p) for p in scenes]
    else:
        path = Path(scenes)
        if path.is_dir():
            files = sorted(p for p in path.iterdir() if p.is_file() and p.suffix.lower() in CLOUD_SUFFIXES)
        elif path.is_file():
            files = [path]
        else:
            files = sorted(Path(p) for p in globlib.glob(str(scenes), recursive=True) if Path(p).is_file())
    if not files:
        raise CatgraspInputError(f"no scene files in {scenes!s} (looked for {', '.join(CLOUD_SUFFIXES)})")
    return files


def scene_names(files: Sequence[Path]) -> list[str]:
    """One result name per file: its stem, made unique with the parent folders where stems repeat."""
    stems = [f.stem for f in files]
    names = []
    for f, stem in zip(files, stems, strict=True):
        if stems.count(stem) == 1:
            names.append(stem)
        else:
            names.append("__".join([*f.parent.parts[-2:], stem]).replace(os.sep, "_"))
    if len(set(names)) != len(names):
        raise CatgraspInputError("scene files with the same name in the same folder")
    return names


# --------------------------------------------------------------------------- the Ray task

_MODELS: dict[str, object] = {}


def _model(model_dir: str):
    """The category model of ``model_dir``, loaded once per worker process."""
    if model_dir not in _MODELS:
        from catgrasp_jax.training.store import load_model

        _MODELS[model_dir] = load_model(model_dir)
    return _MODELS[model_dir]


def prepare_scene(path: str, model_dir: str, params, seed: int, segment: bool, min_inlier_fraction: float) -> dict:
    """Read, segment and register one scene (the body of the Ray task).

    Returns ``{"cloud": (N, 3), "fits": [Fit]}``, or ``{"error": reason, "stage": stage}`` for a bad
    file or a failed registration: errors of the input are results, not exceptions, so Ray does not
    retry them (it retries only crashed workers).
    """
    from catgrasp_jax.perception import load_cloud, register_all
    from catgrasp_jax.perception.fanout import check_cloud

    try:
        model = _model(model_dir)
        cloud = load_cloud(path)
        if segment:
            from catgrasp_jax.perception import segment_object

            cloud = segment_object(cloud)
        cloud = check_cloud(cloud, model, path)
    except (CatgraspInputError, FileNotFoundError, ValueError) as exc:
        return {"error": str(exc), "stage": "load"}
    try:
        fits = register_all(cloud, list(model.clouds), params, seed)
    except (CatgraspInputError, ValueError, np.linalg.LinAlgError) as exc:
        return {"error": f"registration failed: {exc}", "stage": "registration"}
    best = max(f.inlier_fraction for f in fits)
    if not np.isfinite(best) or best < min_inlier_fraction:
        return {
            "error": f"registration failed: the best model explains {best:.0%} of the points "
            f"(< {min_inlier_fraction:.0%}); not a {model.category}?",
            "stage": "registration",
        }
    return {"cloud": cloud, "fits": fits}


# --------------------------------------------------------------------------- the driver


def _write_json(path: Path, data: dict) -> None:
    """Write ``data`` to ``path`` atomically (a reader sees the old file or the whole new one)."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(data, indent=1))
    os.replace(tmp, path)


#: ``PlannerConfig`` fields that change how fast a batch is planned, never which plans come out.
_SPEED_FIELDS = {"workers": 0, "chunk": None, "devices": 0, "trial_batch": None}


def plan_key(model_dir: str | Path, task: str, config, segment: bool, min_inlier_fraction: float) -> str:
    """A digest of everything that makes a scene's plan besides its cloud: the package version, the
    task, the model's files (``model.json``, ``arrays.npz``), the ``PlannerConfig`` (less the fields
    that only change the speed: workers, chunk, devices, trial_batch), the table removal and the
    registration-failure bound. Two runs with the same key plan a cloud the same way."""
    from catgrasp_jax import __version__

    digest = hashlib.sha256()
    for name in ("model.json", "arrays.npz"):
        file = Path(model_dir) / name
        digest.update(file.read_bytes() if file.exists() else b"")
    settings = dataclasses.replace(config, **_SPEED_FIELDS)
    for part in (__version__, task, repr(settings), repr(bool(segment)), repr(float(min_inlier_fraction))):
        digest.update(b"\0" + part.encode())
    return digest.hexdigest()[:20]


def _file_stamp(path: Path) -> list[int]:
    """The scene file's size and modification time [ns]: a cloud rewritten under the same name is new."""
    stat = path.stat()
    return [int(stat.st_size), int(stat.st_mtime_ns)]


def _result_done(path: Path, key: str, stamp: list[int], retry_failed: bool) -> bool:
    """Whether the result at ``path`` stands: made with this ``key`` from this version of the file,
    and a plan (ok or refused) or, unless ``retry_failed``, an error."""
    if not path.exists():
        return False
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return False  # a foreign or damaged file: plan the scene again
    if data.get("key") != key or data.get("source_stamp") != stamp:
        return False  # made with another task, model, setting or version, or from an older file
    status = data.get("status")
    return status in ("ok", "refused") or (status == "error" and not retry_failed)


def _ray_init(address: str | None, num_cpus: int | None) -> bool:
    """Start (or join) Ray unless it runs already; True when this call started it."""
    import ray

    if ray.is_initialized():
        return False
    env = {"JAX_PLATFORMS": "cpu", "XLA_PYTHON_CLIENT_PREALLOCATE": "false"}
    ray.init(
        address=address,
        num_cpus=None if address else num_cpus,
        include_dashboard=False,
        log_to_driver=False,
        runtime_env={"env_vars": env},
        configure_logging=False,
    )
    return True


def run_batch(
    model_dir: str | Path,
    scenes: str | Path | Sequence[str | Path],
    task: str,
    out: str | Path,
    config=None,
    batch_size: int = 256,
    address: str | None = None,
    num_cpus: int | None = None,
    segment: bool = False,
    retry_failed: bool = False,
    min_inlier_fraction: float = 0.3,
    max_retries: int = 3,
    progress: bool = True,
) -> BatchSummary:
    """Plan ``task`` for every scene file of ``scenes`` with the model of ``model_dir``; see the module.

    Args:
      model_dir: a category model directory (``catgrasp train``; ``data.default_model_path``).
      scenes: a directory, a glob pattern or a list of cloud files (world = table frame, metres).
      task: one of the model's tasks. out: the results directory (``scenes/``, ``summary.*``).
      config: a ``planner.PlannerConfig`` (density, solver, validation, registration parameters).
      batch_size: scenes per ``plan_batch`` call. address, num_cpus: for ``ray.init``.
      segment: remove the table from each cloud first. retry_failed: plan recorded errors again.
      min_inlier_fraction: below this best-model inlier fraction a registration counts as failed.
      max_retries: Ray's reruns of a task whose worker died.

    Returns:
      the ``BatchSummary`` (also written to ``out/summary.json`` and ``summary.md``).
    """
    import ray
    from tqdm.auto import tqdm

    from catgrasp_jax.planner import PlannerConfig, check_task, plan_batch
    from catgrasp_jax.training.store import load_model

    if batch_size < 1:
        raise CatgraspInputError(f"batch_size must be >= 1, got {batch_size}")
    config = config or PlannerConfig()
    model_dir = str(Path(model_dir).resolve())
    model = load_model(model_dir)
    check_task(model, task)
    files = scene_files(scenes)
    names = scene_names(files)
    out = Path(out)
    result_dir = out / "scenes"
    result_dir.mkdir(parents=True, exist_ok=True)
    key = plan_key(model_dir, task, config, segment, min_inlier_fraction)
    stamps = {n: _file_stamp(f) for n, f in zip(names, files, strict=True)}
    todo = [
        (n, f)
        for n, f in zip(names, files, strict=True)
        if not _result_done(result_dir / f"{n}.json", key, stamps[n], retry_failed)
    ]
    t_start = time.perf_counter()
    planned = failed = 0
    errors: dict[str, str] = {}

    def record(name: str, path: Path, data: dict) -> None:
        data = {"scene": name, "source": str(path), "source_stamp": stamps[name], "key": key, "task": task, **data}
        _write_json(result_dir / f"{name}.json", data)

    def record_error(name: str, path: Path, stage: str, reason: str) -> None:
        nonlocal failed
        failed += 1
        errors[name] = reason
        record(name, path, {"status": "error", "stage": stage, "reason": reason})

    def flush(buffer: list) -> None:
        nonlocal planned
        if not buffer:
            return
        clouds = [b[2]["cloud"] for b in buffer]
        fits = [b[2]["fits"] for b in buffer]
        try:
            plans = plan_batch(clouds, model, task, config, fits=fits)
        except Exception:  # one bad scene must not sink its batch: plan them one by one
            plans = []
            for c, f in zip(clouds, fits, strict=True):
                try:
                    plans.append(plan_batch([c], model, task, config, fits=[f])[0])
                except Exception as exc:
                    plans.append(exc)
        for (name, path, _), p in zip(buffer, plans, strict=True):
            if isinstance(p, Exception):
                record_error(name, path, "planning", f"{type(p).__name__}: {p}")
            else:
                planned += 1
                record(name, path, p.to_json())
        buffer.clear()

    started = False
    if todo:
        started = _ray_init(address, num_cpus)
        try:
            task_fn = ray.remote(num_cpus=1, max_retries=max_retries)(prepare_scene)
            params = config.registration
            queue = deque(todo)
            inflight: dict = {}
            limit = max(4 * batch_size, 2 * int(ray.cluster_resources().get("CPU", 1)))
            buffer: list = []
            bar = tqdm(total=len(todo), desc=f"planning {task}", unit="scene", disable=not progress)
            while queue or inflight:
                while queue and len(inflight) < limit:
                    name, path = queue.popleft()
                    ref = task_fn.remote(str(path), model_dir, params, config.seed, segment, min_inlier_fraction)
                    inflight[ref] = (name, path)
                ready, _ = ray.wait(list(inflight), num_returns=1)
                for ref in ready:
                    name, path = inflight.pop(ref)
                    try:
                        res = ray.get(ref)
                    except Exception as exc:  # the task's worker died on every retry
                        record_error(name, path, "worker", f"{type(exc).__name__}: {exc}".splitlines()[0])
                        bar.update(1)
                        continue
                    if "error" in res:
                        record_error(name, path, res["stage"], res["error"])
                        bar.update(1)
                        continue
                    buffer.append((name, path, res))
                    if len(buffer) >= batch_size:
                        n = len(buffer)
                        flush(buffer)
                        bar.update(n)
            n = len(buffer)
            flush(buffer)
            bar.update(n)
            bar.close()
        finally:
            if started:
                ray.shutdown()
    seconds = time.perf_counter() - t_start
    summary = _summarise(result_dir, names, len(files), planned, len(files) - len(todo), failed, seconds, errors)
    _write_json(out / "summary.json", {"model": model_dir, "task": task, **summary.to_json()})
    (out / "summary.md").write_text(_summary_md(summary, model_dir, task))
    return summary


def _summarise(result_dir: Path, names, total, planned, skipped, failed, seconds, errors) -> BatchSummary:
    status: dict[str, int] = {}
    rules: dict[str, int] = {}
    for name in names:
        path = result_dir / f"{name}.json"
        if not path.exists():
            status["missing"] = status.get("missing", 0) + 1
            continue
        data = json.loads(path.read_text())
        status[data["status"]] = status.get(data["status"], 0) + 1
        if data["status"] in ("ok", "refused"):
            rules[data["rule"]] = rules.get(data["rule"], 0) + 1
    return BatchSummary(total, planned, skipped, failed, seconds, status, rules, errors)


def _summary_md(s: BatchSummary, model_dir: str, task: str) -> str:
    lines = [
        f"# Batch: task {task}, model {model_dir}",
        "",
        f"{s.total} scenes: {s.planned} planned and {s.failed} failed by this run, {s.skipped} already done; "
        f"{s.seconds:.1f} s ({s.scenes_per_s:.2f} scenes/s)",
        "",
        "| status | scenes |",
        "|---|---|",
        *[f"| {k} | {v} |" for k, v in sorted(s.status.items())],
        "",
        "| rule | scenes |",
        "|---|---|",
        *[f"| {k} | {v} |" for k, v in sorted(s.rules.items())],
    ]
    if s.errors:
        lines += ["", "Errors of this run:", "", *[f"* `{k}`: {v}" for k, v in sorted(s.errors.items())]]
    return "\n".join(lines) + "\n"
