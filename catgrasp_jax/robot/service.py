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
uses every core for one scene). Under load the service sheds instead of queueing without end:

* at most ``max_queue`` requests wait for the planner; one more is answered 503 with ``Retry-After``
  (the waiting requests times the recent median plan time), so a client can tell a busy server from
  a dead one;
* a request not answered within ``timeout`` seconds is answered 504 with the stage it reached
  (``"queue"``, or the planner's stage: ``registration``, ``validation``, ...); a plan already running
  finishes in the background (it cannot be interrupted) and its answer is dropped;
* every answer carries a request id (the client's ``X-Request-ID``, else a new one) in its JSON and its
  headers, and every log line is one JSON object with it;
* ``GET /metrics`` is the Prometheus text format (``prometheus-client``): requests by code, refusals,
  errors, the latency per stage and in all, the queue length and the plans in flight;
* with a ``token``, every request but ``GET /health`` needs ``Authorization: Bearer <token>`` (401
  otherwise); ``serve`` refuses a non-loopback address without one unless ``insecure``;
* on SIGTERM (or Ctrl-C) the service drains: new requests get 503, the ones in flight finish within
  ``timeout``, and ``catgrasp serve`` exits 0.
"""

from __future__ import annotations

import asyncio
import hmac
import ipaddress
import json
import logging
import signal
import socket
import threading
import time
import uuid
from collections import deque
from contextlib import asynccontextmanager
from pathlib import Path

import numpy as np
from fastapi import FastAPI, Request
from fastapi.responses import JSONResponse, Response
from starlette.concurrency import run_in_threadpool
from starlette.exceptions import HTTPException as StarletteHTTPException

from catgrasp_jax.category_model import CategoryModel
from catgrasp_jax.errors import CatgraspError, CatgraspInputError
from catgrasp_jax.geometry import inverse, transform_points
from catgrasp_jax.perception.camera import kinect_camera
from catgrasp_jax.planner import PlannerConfig
from catgrasp_jax.progress import current_stage
from catgrasp_jax.robot.planning import plan_robot
from catgrasp_jax.robot.request import parse_request
from catgrasp_jax.training.store import load_model

__all__ = [
    "DEFAULT_MAX_QUEUE",
    "DEFAULT_TIMEOUT",
    "MAX_BODY_BYTES",
    "DeadlineExceeded",
    "Overloaded",
    "PlanService",
    "create_app",
    "is_loopback",
    "listen_socket",
    "serve",
    "warmup_view",
]

#: The largest request body accepted (a VGA depth image as a JSON list is about 2 MB; 4K about 80 MB).
MAX_BODY_BYTES = 100 * 1024 * 1024

#: Requests that may wait for the planner (``catgrasp serve --max-queue``); one more is answered 503.
DEFAULT_MAX_QUEUE = 8
#: Seconds a request may take before it is answered 504 (``catgrasp serve --timeout``).
DEFAULT_TIMEOUT = 60.0

log = logging.getLogger("catgrasp.serve")


def _log(event: str, **fields) -> None:
    """One structured log line: a JSON object with the event and its fields."""
    log.info(json.dumps({"event": event, **fields}, default=str))


class Overloaded(CatgraspError):
    """The queue is full (or the service is draining): answer 503 with ``retry_after`` [s]."""

    def __init__(self, message: str, retry_after: float) -> None:
        super().__init__(message)
        self.retry_after = retry_after


class DeadlineExceeded(CatgraspError):
    """A request's deadline passed at ``stage``: answer 504."""

    def __init__(self, message: str, stage: str) -> None:
        super().__init__(message)
        self.stage = stage


class _Metrics:
    """The service's Prometheus metrics, in a registry of its own (several services in one process
    keep theirs apart)."""

    def __init__(self) -> None:
        from prometheus_client import CollectorRegistry, Counter, Gauge, Histogram

        self.registry = CollectorRegistry()
        buckets = (0.01, 0.05, 0.1, 0.25, 0.5, 1.0, 2.0, 5.0, 10.0, 30.0, 60.0, 120.0)
        self.requests = Counter(
            "catgrasp_requests", "Requests answered, by path and HTTP code", ["path", "code"], registry=self.registry
        )
        self.refusals = Counter(
            "catgrasp_refusals", "Plans answered refused (HTTP 200, status refused)", registry=self.registry
        )
        self.errors = Counter("catgrasp_errors", "Error answers, by HTTP code", ["code"], registry=self.registry)
        self.latency = Histogram(
            "catgrasp_request_seconds",
            "Seconds from a plan request to its answer",
            buckets=buckets,
            registry=self.registry,
        )
        self.stages = Histogram(
            "catgrasp_stage_seconds", "Seconds per planner stage", ["stage"], buckets=buckets, registry=self.registry
        )
        self.queue = Gauge("catgrasp_queue_length", "Requests waiting for the planner", registry=self.registry)
        self.in_flight = Gauge("catgrasp_plans_in_flight", "Plans running now", registry=self.registry)

    def text(self) -> tuple[bytes, str]:
        from prometheus_client import CONTENT_TYPE_LATEST, generate_latest

        return generate_latest(self.registry), CONTENT_TYPE_LATEST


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


def plan_request(model: CategoryModel, request, config: PlannerConfig):
    """``plan_robot`` of a parsed ``robot.request.PlanRequest`` with ``model`` (here and in a planner
    process of ``robot.workers``)."""
    return plan_robot(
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
        config=config,
        arm=request.arm,
    )


class PlanService:
    """The loaded models and the planner slots the plans queue for (one, or one per planner process of
    ``workers``: ``robot.workers.PlannerWorkers``); framework-free (``create_app`` wraps it)."""

    def __init__(
        self,
        models: dict[str, CategoryModel],
        config: PlannerConfig | None = None,
        max_queue: int = DEFAULT_MAX_QUEUE,
        timeout: float = DEFAULT_TIMEOUT,
        workers=None,
    ) -> None:
        if not models:
            raise CatgraspError("the service needs at least one model")
        if not (isinstance(max_queue, int) and max_queue >= 0):
            raise CatgraspInputError(f"max_queue must be a whole number >= 0, got {max_queue!r}")
        if not (np.isfinite(timeout) and timeout > 0):
            raise CatgraspInputError(f"timeout must be > 0 s, got {timeout}")
        self.models = dict(models)
        self.config = config or PlannerConfig()
        self.max_queue = max_queue
        self.timeout = float(timeout)
        self.workers = workers
        self.slots = 1 if workers is None else workers.count
        self.lock = threading.Semaphore(self.slots)  # a plan holds one slot while it runs
        self.ready = False
        self.draining = False
        self.warmup_s = 0.0
        self.metrics = _Metrics()
        self._admission = threading.Lock()
        self._waiting = 0
        self._running = 0
        self._seconds: deque[float] = deque(maxlen=32)  # recent plans' seconds (Retry-After)

    @classmethod
    def from_dirs(cls, dirs: list[str | Path], config: PlannerConfig | None = None, **options) -> PlanService:
        """Load each model directory; a model's name is its directory's name (``options``: the
        constructor's ``max_queue``, ``timeout``)."""
        models = {}
        for d in dirs:
            name = Path(d).resolve().name
            if name in models:
                raise CatgraspError(f"two models are named {name!r}: give directories with distinct names")
            models[name] = load_model(d)
        return cls(models, config, **options)

    @property
    def queue_length(self) -> int:
        """Requests admitted and waiting for the planner."""
        return self._waiting

    def retry_after(self) -> float:
        """Seconds after which a shed request may come back: the queue ahead of it times the recent
        median plan time (at least 1 s)."""
        median = float(np.median(self._seconds)) if self._seconds else 1.0
        return max(1.0, (self._waiting + self._running) * median / self.slots)

    def admit(self) -> None:
        """Take a place in the queue, or raise ``Overloaded`` (full, or draining)."""
        with self._admission:
            if self.draining:
                raise Overloaded("the service is shutting down", 5.0)
            if self._waiting >= self.max_queue:
                raise Overloaded(
                    f"the queue is full ({self._waiting} waiting, --max-queue {self.max_queue}): try again later",
                    self.retry_after(),
                )
            self._waiting += 1
            self.metrics.queue.set(self._waiting)

    def warm_up(self) -> float:
        """Plan once per model and task (compiles; builds the trial scenes), in every planner process
        when there are ``workers``. Returns seconds."""
        t0 = time.perf_counter()
        if self.workers is not None:
            self.workers.warm_up()
            self.warmup_s = time.perf_counter() - t0
            self.ready = True
            log.info("warmed up %d planner processes in %.1f s", self.slots, self.warmup_s)
            return self.warmup_s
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
            "status": "draining" if self.draining else "ok",
            "ready": self.ready and not self.draining,
            "queue": self._waiting,
            "in_flight": self._running,
            "max_queue": self.max_queue,
            "workers": self.slots,
            "warmup_s": round(self.warmup_s, 3),
            "models": {
                name: {"category": m.category, "tasks": list(m.tasks), "objects": len(m.objects)}
                for name, m in self.models.items()
            },
        }

    def plan(self, body, deadline: float | None = None, progress: dict | None = None, admitted: bool = False) -> dict:
        """Answer a decoded request body; ``CatgraspInputError`` for a bad one.

        ``deadline``: a ``time.monotonic()`` by which the plan must have started (``DeadlineExceeded``
        at stage ``"queue"`` otherwise). ``progress``: a dict this call keeps ``{"thread": ident}`` in
        while it plans (the caller reads the planner's stage from it). ``admitted``: the caller took
        the queue place (``admit``); this call gives it back."""
        t0 = time.perf_counter()
        progress = {} if progress is None else progress
        if not admitted:
            self.admit()
        try:
            request = parse_request(body)
            return self._plan(request, t0, deadline, progress)
        finally:
            with self._admission:
                if not progress.get("started"):  # left the queue without planning (a bad request, the deadline)
                    self._waiting = max(0, self._waiting - 1)
                self.metrics.queue.set(self._waiting)

    def _plan(self, request, t0: float, deadline: float | None, progress: dict | None) -> dict:
        if request.model not in self.models:
            raise CatgraspInputError(f"unknown model {request.model!r}; loaded: {', '.join(self.models)}")
        model = self.models[request.model]
        if request.task not in model.tasks:
            raise CatgraspInputError(
                f"model {request.model!r} has no task {request.task!r}; it has {list(model.tasks)}"
            )
        parsed = time.perf_counter() - t0
        wait = None if deadline is None else max(0.0, deadline - time.monotonic())
        if not self.lock.acquire(timeout=-1 if wait is None else wait):
            raise DeadlineExceeded(f"the deadline passed after {time.perf_counter() - t0:.1f} s in the queue", "queue")
        try:
            with self._admission:  # from the queue into the planner
                self._waiting = max(0, self._waiting - 1)
                self._running += 1
                progress.update(started=True, thread=threading.get_ident())
                self.metrics.queue.set(self._waiting)
                self.metrics.in_flight.set(self._running)
            waited = time.perf_counter() - t0 - parsed
            started = time.perf_counter()
            if self.workers is not None:  # on a planner process (its stages are not seen from here)
                answer = self.workers.plan(request)
            else:
                answer = plan_request(model, request, self.config).to_json()
            self._seconds.append(time.perf_counter() - started)
        finally:
            with self._admission:
                self._running -= 1
                self.metrics.in_flight.set(self._running)
            self.lock.release()
        answer["model"] = request.model
        answer["timings"] = {"parse": round(parsed, 4), "queue": round(waited, 4), **answer["timings"]}
        return answer


def _one_line(error: BaseException) -> str:
    return " ".join(str(error).split()) or type(error).__name__


def create_app(
    service: PlanService, max_body_bytes: int = MAX_BODY_BYTES, warm_up: bool = True, token: str | None = None
):
    """The FastAPI application serving ``service`` (module docstring); ``warm_up`` at start-up;
    ``token``: the bearer token every request but ``GET /health`` must carry (None: none needed)."""

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        if warm_up:
            await run_in_threadpool(service.warm_up)
        else:
            service.ready = True
        yield

    app = FastAPI(title="catgrasp-jax", summary="task-specific grasps for robots", lifespan=lifespan)
    metrics = service.metrics

    def error(status: int, message: str, request_id: str, headers: dict | None = None) -> JSONResponse:
        return JSONResponse({"error": message, "request_id": request_id}, status_code=status, headers=headers)

    @app.middleware("http")
    async def request_id_and_access(request: Request, call_next):
        """A request id on every answer (header and log); the bearer token where one is set."""
        rid = request.headers.get("x-request-id", "")[:128] or uuid.uuid4().hex
        request.state.request_id = rid
        t0 = time.perf_counter()
        if token is not None and request.url.path != "/health":
            given = request.headers.get("authorization", "")
            if not hmac.compare_digest(given.encode(), f"Bearer {token}".encode()):
                answer = error(401, "a bearer token is needed (Authorization: Bearer <token>)", rid)
                answer.headers["WWW-Authenticate"] = "Bearer"
            else:
                answer = await call_next(request)
        else:
            answer = await call_next(request)
        answer.headers["X-Request-ID"] = rid
        code = answer.status_code
        metrics.requests.labels(
            request.url.path if request.url.path in ("/plan", "/health", "/metrics") else "other", str(code)
        ).inc()
        if code >= 400:
            metrics.errors.labels(str(code)).inc()
        if request.url.path != "/metrics":
            _log(
                "request",
                request_id=rid,
                method=request.method,
                path=request.url.path,
                code=code,
                seconds=round(time.perf_counter() - t0, 4),
            )
        return answer

    @app.exception_handler(StarletteHTTPException)
    async def http_error(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        """Every error answer has one shape, ``{"error": ...}``: an unknown path (404) or method (405) too."""
        rid = getattr(request.state, "request_id", "")
        answer = error(exc.status_code, f"{request.method} {request.url.path}: {exc.detail}", rid)
        for name, value in (exc.headers or {}).items():  # e.g. 405's Allow
            answer.headers[name] = value
        return answer

    @app.get("/health")
    async def health() -> dict:
        return service.health()

    @app.get("/metrics")
    async def prometheus() -> Response:
        body, kind = metrics.text()
        return Response(body, media_type=kind)

    @app.post("/plan")
    async def plan(request: Request):
        rid = request.state.request_id
        t0 = time.perf_counter()
        deadline = time.monotonic() + service.timeout
        if service.draining:
            return error(503, "the service is shutting down", rid, {"Retry-After": "5"})
        size = request.headers.get("content-length")
        if size is not None and size.isdigit() and int(size) > max_body_bytes:
            return error(413, f"the body is {int(size)} bytes, over the limit of {max_body_bytes}", rid)
        raw = bytearray()
        async for chunk in request.stream():
            raw += chunk
            if len(raw) > max_body_bytes:
                return error(413, f"the body is over the limit of {max_body_bytes} bytes", rid)
        try:
            body = json.loads(raw)
        except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as exc:
            return error(400, f"the body is not JSON: {_one_line(exc)}", rid)
        try:
            service.admit()
        except Overloaded as exc:
            return error(503, _one_line(exc), rid, {"Retry-After": str(int(np.ceil(exc.retry_after)))})
        progress: dict = {}
        job = asyncio.ensure_future(run_in_threadpool(service.plan, body, deadline, progress, True))
        try:
            answer = await asyncio.wait_for(asyncio.shield(job), max(0.0, deadline - time.monotonic()))
        except TimeoutError:
            stage = current_stage(progress["thread"]) if "thread" in progress else None
            stage = stage or ("queue" if "thread" not in progress else "planning")
            job.add_done_callback(lambda j: j.exception())  # the plan finishes alone; its answer is dropped
            return error(504, f"no answer within the {service.timeout:g} s deadline (at stage {stage})", rid)
        except DeadlineExceeded as exc:
            return error(504, f"{_one_line(exc)} (at stage {exc.stage})", rid)
        except CatgraspInputError as exc:
            return error(422, _one_line(exc), rid)
        except Exception as exc:  # a planner failure: logged with its traceback, answered in one line
            log.exception("planning failed (request %s)", rid)
            return error(500, f"planning failed: {type(exc).__name__}: {_one_line(exc)}", rid)
        answer["request_id"] = rid
        metrics.latency.observe(time.perf_counter() - t0)
        for name, seconds in answer.get("timings", {}).items():
            metrics.stages.labels(name).observe(float(seconds))
        if answer.get("status") == "refused":
            metrics.refusals.inc()
        return answer

    return app


def is_loopback(host: str) -> bool:
    """Whether ``host`` (an address or "localhost") is this machine's loopback only."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def serve(
    model_dirs: list[str | Path],
    host: str = "127.0.0.1",
    port: int = 8000,
    config: PlannerConfig | None = None,
    warm_up: bool = True,
    max_queue: int = DEFAULT_MAX_QUEUE,
    timeout: float = DEFAULT_TIMEOUT,
    token: str | None = None,
    insecure: bool = False,
    workers: int = 1,
) -> None:
    """Load the models and serve until SIGTERM or Ctrl-C (``catgrasp serve``; module docstring).

    The port is taken first, before the models are loaded and warmed up: a port in use fails at once
    with ``CatgraspInputError`` (the command's bad-input exit, 2), not after a minute of warm-up; so
    does a non-loopback ``host`` without a ``token`` (unless ``insecure``). On SIGTERM the service
    drains: new requests get 503, the plans in flight get ``timeout`` seconds to finish. ``workers``
    > 1: that many planner processes (``robot.workers``), each warm before the service says ready.
    """
    import uvicorn  # the service's optional dependency

    if not is_loopback(host) and token is None and not insecure:
        raise CatgraspInputError(
            f"--host {host} lets other machines plan: give --token TOKEN (clients send Authorization: Bearer "
            "TOKEN), or --insecure to serve without one"
        )
    if token is not None and len(token) < 8:
        raise CatgraspInputError("--token must be at least 8 characters")
    sock = listen_socket(host, port)
    try:
        pool = None
        if workers != 1:
            from catgrasp_jax.robot.workers import PlannerWorkers

            pool = PlannerWorkers({Path(d).resolve().name: d for d in model_dirs}, config or PlannerConfig(), workers)
        service = PlanService.from_dirs(model_dirs, config, max_queue=max_queue, timeout=timeout, workers=pool)
        logging.basicConfig(level=logging.INFO, format="%(message)s")

        class DrainingServer(uvicorn.Server):
            def handle_exit(self, sig, frame) -> None:  # SIGTERM / SIGINT: refuse new plans first
                service.draining = True
                _log("draining", signal=int(sig), in_flight=service._running, queue=service.queue_length)
                super().handle_exit(sig, frame)
                # A SIGTERM is the way to stop a service: drained, it exits 0 (uvicorn re-raises it).
                self._captured_signals = [s for s in self._captured_signals if s != signal.SIGTERM]

        app = create_app(service, warm_up=warm_up, token=token)
        server = DrainingServer(
            uvicorn.Config(app, log_level="warning", timeout_graceful_shutdown=int(np.ceil(timeout)))
        )
        try:
            server.run(sockets=[sock])
        finally:
            if pool is not None:
                pool.close()
        _log("stopped", queue=service.queue_length)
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
