"""Planner processes for ``catgrasp serve --workers N``: N plans at once where the host has the cores.

``PlannerWorkers(model_dirs, config, count)`` spawns ``count`` processes, each of which loads every
model once (its initializer) and plans one request at a time; ``warm_up()`` runs the service's warm-up
plans in every process (compiling there; with the persistent compilation cache that the ``catgrasp``
command sets, the second process loads what the first compiled) and returns when all are warm, so the
service says ready only then. ``plan(request)`` takes a free process (waiting for one) and returns the
``RobotGrasp``'s JSON. The processes are spawned, not forked (JAX and threads do not survive a fork),
and the caller's ``__main__`` script is hidden from them.
"""

from __future__ import annotations

import queue
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path

from catgrasp_jax.errors import CatgraspInputError
from catgrasp_jax.processes import caller_script_hidden

__all__ = ["PlannerWorkers"]

_MODELS: dict = {}
_CONFIG: list = [None]


def _init(model_dirs: dict[str, str], config) -> None:
    from catgrasp_jax.training.store import load_model

    _MODELS.update({name: load_model(path) for name, path in model_dirs.items()})
    _CONFIG[0] = config


def _warm() -> float:
    from catgrasp_jax.robot.planning import plan_robot
    from catgrasp_jax.robot.service import warmup_view

    t0 = time.perf_counter()
    for model in _MODELS.values():
        cloud, camera_to_base = warmup_view(model)
        for task in model.tasks:
            plan_robot(model, task, camera_to_base, cloud=cloud, config=_CONFIG[0])
    return time.perf_counter() - t0


def _plan(request) -> dict:
    from catgrasp_jax.robot.service import plan_request

    return plan_request(_MODELS[request.model], request, _CONFIG[0]).to_json()


class PlannerWorkers:
    """``count`` spawned planner processes holding the models of ``model_dirs`` (module docstring)."""

    def __init__(self, model_dirs: dict[str, str | Path], config, count: int) -> None:
        if not (isinstance(count, int) and count >= 1):
            raise CatgraspInputError(f"--workers must be a whole number >= 1, got {count!r}")
        self.count = count
        dirs = {name: str(path) for name, path in model_dirs.items()}
        self._free: queue.Queue[ProcessPoolExecutor] = queue.Queue()
        self._pools = []
        with caller_script_hidden():
            for _ in range(count):
                pool = ProcessPoolExecutor(
                    1, mp_context=get_context("spawn"), initializer=_init, initargs=(dirs, config)
                )
                self._pools.append(pool)
                self._free.put(pool)

    def warm_up(self) -> float:
        """Warm every process (in parallel); the seconds until the last one is warm."""
        t0 = time.perf_counter()
        for job in [pool.submit(_warm) for pool in self._pools]:
            job.result()
        return time.perf_counter() - t0

    def plan(self, request) -> dict:
        """``robot_grasp.to_json()`` of a parsed ``robot.request.PlanRequest``, on the next free process."""
        pool = self._free.get()
        try:
            return pool.submit(_plan, request).result()
        finally:
            self._free.put(pool)

    def close(self) -> None:
        for pool in self._pools:
            pool.shutdown(wait=True, cancel_futures=True)
