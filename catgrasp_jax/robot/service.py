"""``catgrasp serve``: the planner as an HTTP service (FastAPI on uvicorn).

Each model is loaded once and warmed up at start-up: one plan per task on a view of the model's own
first training object, which compiles the solver for the model's scene shape and builds the trial
scenes (JAX's persistent compilation cache, on by default, makes the next start-up cheaper). Then:

* ``GET /health`` -> 200 ``{"status": "ok", "ready": bool, "models": {name: {category, tasks,
  objects}}, "warmup_s": seconds}``;
* ``POST /plan`` -> 200 with ``robot.output.RobotGrasp.to_json()`` (``status`` "ok" or "refused"),
  400 for a body that is not JSON, 413 for one over ``max_body_bytes``, 422 for a request that is
  wrong (``robot.request``: missing fields, wrong shapes, NaN, units, unknown model or task, no table
  or object in view), 500 if the planner fails; every error answers ``{"error": one line}``.

Requests are served concurrently by the HTTP layer and planned one at a time (a lock: the planner
uses every core for one scene), so N concurrent requests are queued, never dropped; ``/health``
answers while a plan runs.
"""

from __future__ import annotations

import json
import logging
import socket
import threading
import time
from contextlib import asynccontextmanager
from pathlib import Path

import numpy as np
from fastapi import FastAPI, Request
from fastapi.responses import JSONResponse
from starlette.concurrency import run_in_threadpool
from starlette.exceptions import HTTPException as StarletteHTTPException

from catgrasp_jax.errors import CatgraspError, CatgraspInputError
from catgrasp_jax.geometry import inverse, transform_points
from catgrasp_jax.perception.camera import kinect_camera
from catgrasp_jax.planner import PlannerConfig
from catgrasp_jax.robot.planning import plan_robot
from catgrasp_jax.robot.request import parse_request
from catgrasp_jax.training.store import CategoryModel, load_model

__all__ = ["MAX_BODY_BYTES", "PlanService", "create_app", "listen_socket", "serve", "warmup_view"]

#: The largest request body accepted (a VGA depth image as a JSON list is about 2 MB; 4K about 80 MB).
MAX_BODY_BYTES = 100 * 1024 * 1024

log = logging.getLogger("catgrasp.serve")


def warmup_view(model: CategoryModel) -> tuple[np.ndarray, np.ndarray]:
    """A camera-frame cloud (with a table) of the model's first object and its camera_to_base: the
    input the warm-up plans on (the base frame is the table frame here)."""
    obj_cloud = np.asarray(model.clouds[0], dtype=float)
    height = float(obj_cloud[:, 2].max())
    camera = kinect_camera(target=np.array([0.0, 0.0, 0.5 * height]), distance=0.7, elevation_deg=40.0)
    g = np.linspace(-0.25, 0.25, 120)
    table = np.stack(np.meshgrid(g, g), axis=-1).reshape(-1, 2)
    table = np.concatenate([table, np.zeros((len(table), 1))], axis=1)
    world = np.concatenate([table, obj_cloud])
    return transform_points(inverse(camera.pose, np), world, np), camera.pose


class PlanService:
    """The loaded models and the lock that queues the plans; framework-free (``create_app`` wraps it)."""

    def __init__(self, models: dict[str, CategoryModel], config: PlannerConfig | None = None) -> None:
        if not models:
            raise CatgraspError("the service needs at least one model")
        self.models = dict(models)
        self.config = config or PlannerConfig()
        self.lock = threading.Lock()
        self.ready = False
        self.warmup_s = 0.0

    @classmethod
    def from_dirs(cls, dirs: list[str | Path], config: PlannerConfig | None = None) -> PlanService:
        """Load each model directory; a model's name is its directory's name."""
        models = {}
        for d in dirs:
            name = Path(d).resolve().name
            if name in models:
                raise CatgraspError(f"two models are named {name!r}: give directories with distinct names")
            models[name] = load_model(d)
        return cls(models, config)

    def warm_up(self) -> float:
        """Plan once per model and task (compiles; builds the trial scenes). Returns seconds."""
        t0 = time.perf_counter()
        for name, model in self.models.items():
            cloud, camera_to_base = warmup_view(model)
            for task in model.tasks:
                with self.lock:
                    plan_robot(model, task, camera_to_base, cloud=cloud, config=self.config)
                log.info("warmed up %s / %s at %.1f s", name, task, time.perf_counter() - t0)
        self.warmup_s = time.perf_counter() - t0
        self.ready = True
        return self.warmup_s

    def health(self) -> dict:
        return {
            "status": "ok",
            "ready": self.ready,
            "warmup_s": round(self.warmup_s, 3),
            "models": {
                name: {"category": m.category, "tasks": list(m.tasks), "objects": len(m.objects)}
                for name, m in self.models.items()
            },
        }

    def plan(self, body) -> dict:
        """Answer a decoded request body; ``CatgraspInputError`` for a bad one."""
        t0 = time.perf_counter()
        request = parse_request(body)
        if request.model not in self.models:
            raise CatgraspInputError(f"unknown model {request.model!r}; loaded: {', '.join(self.models)}")
        model = self.models[request.model]
        if request.task not in model.tasks:
            raise CatgraspInputError(
                f"model {request.model!r} has no task {request.task!r}; it has {list(model.tasks)}"
            )
        parsed = time.perf_counter() - t0
        with self.lock:
            waited = time.perf_counter() - t0 - parsed
            grasp = plan_robot(
                model,
                request.task,
                request.camera_to_base,
                depth=request.depth,
                intrinsics=request.intrinsics,
                cloud=request.cloud,
                workspace=request.workspace,
                approach_distance=request.approach_distance,
                near=request.near,
                frame_id=request.frame_id,
                config=self.config,
            )
        answer = grasp.to_json()
        answer["model"] = request.model
        answer["timings"] = {"parse": round(parsed, 4), "queue": round(waited, 4), **answer["timings"]}
        return answer


def _one_line(error: BaseException) -> str:
    return " ".join(str(error).split()) or type(error).__name__


def create_app(service: PlanService, max_body_bytes: int = MAX_BODY_BYTES, warm_up: bool = True):
    """The FastAPI application serving ``service`` (module docstring); ``warm_up`` at start-up."""

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        if warm_up:
            await run_in_threadpool(service.warm_up)
        else:
            service.ready = True
        yield

    app = FastAPI(title="catgrasp-jax", summary="task-specific grasps for robots", lifespan=lifespan)

    def error(status: int, message: str) -> JSONResponse:
        return JSONResponse({"error": message}, status_code=status)

    @app.exception_handler(StarletteHTTPException)
    async def http_error(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        """Every error answer has one shape, ``{"error": ...}``: an unknown path (404) or method (405) too."""
        answer = error(exc.status_code, f"{request.method} {request.url.path}: {exc.detail}")
        for name, value in (exc.headers or {}).items():  # e.g. 405's Allow
            answer.headers[name] = value
        return answer

    @app.get("/health")
    async def health() -> dict:
        return service.health()

    @app.post("/plan")
    async def plan(request: Request):
        size = request.headers.get("content-length")
        if size is not None and size.isdigit() and int(size) > max_body_bytes:
            return error(413, f"the body is {int(size)} bytes, over the limit of {max_body_bytes}")
        raw = bytearray()
        async for chunk in request.stream():
            raw += chunk
            if len(raw) > max_body_bytes:
                return error(413, f"the body is over the limit of {max_body_bytes} bytes")
        try:
            body = json.loads(raw)
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            return error(400, f"the body is not JSON: {_one_line(exc)}")
        try:
            return await run_in_threadpool(service.plan, body)
        except CatgraspInputError as exc:
            return error(422, _one_line(exc))
        except Exception as exc:  # a planner failure: logged with its traceback, answered in one line
            log.exception("planning failed")
            return error(500, f"planning failed: {type(exc).__name__}: {_one_line(exc)}")

    return app


def serve(
    model_dirs: list[str | Path],
    host: str = "127.0.0.1",
    port: int = 8000,
    config: PlannerConfig | None = None,
    warm_up: bool = True,
) -> None:
    """Load the models and serve until interrupted (``catgrasp serve``).

    The port is taken first, before the models are loaded and warmed up: a port in use fails at once
    with ``CatgraspInputError`` (the command's bad-input exit, 2), not after a minute of warm-up.
    """
    import uvicorn  # the service's optional dependency

    sock = listen_socket(host, port)
    try:
        service = PlanService.from_dirs(model_dirs, config)
        logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
        server = uvicorn.Server(uvicorn.Config(create_app(service, warm_up=warm_up), log_level="info"))
        server.run(sockets=[sock])
    finally:
        sock.close()


def listen_socket(host: str, port: int) -> socket.socket:
    """A TCP socket bound to ``host``:``port`` (as uvicorn binds: address reuse on, so a port left in
    TIME_WAIT is free); ``CatgraspInputError`` with the reason when it cannot be had."""
    if not (0 <= int(port) <= 65535):
        raise CatgraspInputError(f"--port must be 0-65535, got {port}")
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((host, int(port)))
    except OSError as exc:
        sock.close()
        raise CatgraspInputError(
            f"cannot listen on {host}:{port}: {exc.strerror or exc} (another server on that port? give another --port)"
        ) from exc
    return sock
