"""What long work tells its user: a notice when a stage runs long, and JAX's compile time kept apart.

The first call of a jitted program in a process compiles it (seconds to a minute on a CPU), and
later calls reuse it; with ``JAX_COMPILATION_CACHE_DIR`` set (the ``catgrasp`` command sets it) later
processes load it from disk. Without a word a user cannot tell a compile from a hang, and a stage's
wall time would report the compile as the stage's own work (a 5 ms solve shown as "optimisation
12 s"). So:

* ``stage(name, timings)`` times a block of work; the seconds JAX spent tracing, lowering and
  compiling during it go to ``timings["compile"]`` and the rest to ``timings[name]``. When the block
  is still running after ``NOTICE_AFTER`` seconds it writes one line to standard error (``catgrasp:
  registration ... (compiling, first run)``) and, at its end, how long it took and how much of that
  was compiling.
* ``compile_seconds()`` is this process's compile time so far (``jax.monitoring`` listeners,
  installed once, on first use); ``compiling()`` says whether a compile runs now.

Notices are on by default, as tqdm's bars are; ``set_notices(False)`` or ``CATGRASP_QUIET=1`` in the
environment turns them off. Compiles on other threads (a look-ahead registration) count towards the
stage that runs meanwhile: the split is exact for one thread and an estimate otherwise.
"""

from __future__ import annotations

import os
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager

import jax

__all__ = ["NOTICE_AFTER", "compile_seconds", "compiling", "current_stage", "notice", "set_notices", "stage"]

#: Seconds a stage runs before it says so.
NOTICE_AFTER = 2.0

#: The ``jax.monitoring`` events of a compile's phases (jax._src.dispatch): each records its start
#: as a scalar and its duration at its end.
_COMPILE_EVENTS = frozenset(
    {
        "/jax/core/compile/jaxpr_trace_duration",
        "/jax/core/compile/jaxpr_to_mlir_module_duration",
        "/jax/core/compile/backend_compile_duration",
    }
)

_lock = threading.Lock()
_state = {"seconds": 0.0, "open": 0, "notices": os.environ.get("CATGRASP_QUIET", "") in ("", "0")}
#: Each thread's depth of open compile phases: a jit traced inside another's trace is nested in it,
#: so only the outermost phase's duration is counted.
_depth = threading.local()
#: Each thread's open stages, outermost first (``current_stage``).
_open_stages: dict[int, list[str]] = {}


def _on_start(event: str, value: float, **_) -> None:
    if event in _COMPILE_EVENTS:
        _depth.n = getattr(_depth, "n", 0) + 1
        with _lock:
            _state["open"] += 1


def _on_duration(event: str, seconds: float, **_) -> None:
    if event in _COMPILE_EVENTS:
        _depth.n = max(0, getattr(_depth, "n", 0) - 1)
        with _lock:
            _state["open"] = max(0, _state["open"] - 1)
            if _depth.n == 0:
                _state["seconds"] += float(seconds)


def _install() -> None:
    """Register the listeners, once per process (on first use, not on import)."""
    with _lock:
        if _state.get("installed"):
            return
        _state["installed"] = True
    jax.monitoring.register_scalar_listener(_on_start)
    jax.monitoring.register_event_duration_secs_listener(_on_duration)


def compile_seconds() -> float:
    """Seconds this process has spent tracing, lowering and compiling JAX programs since the first
    ``stage`` (or call of this function)."""
    _install()
    with _lock:
        return float(_state["seconds"])


def compiling() -> bool:
    """Whether a JAX trace, lowering or compile is running now (on any thread)."""
    with _lock:
        return _state["open"] > 0


def current_stage(thread: int) -> str | None:
    """The innermost ``stage`` open now on the thread of ident ``thread`` (``threading.get_ident()``),
    or None: what a plan running there is doing (the service's deadline answer names it)."""
    with _lock:
        names = _open_stages.get(thread)
        return names[-1] if names else None


def set_notices(enabled: bool) -> bool:
    """Turn the stage notices on or off; returns the previous setting."""
    with _lock:
        previous, _state["notices"] = bool(_state["notices"]), bool(enabled)
    return previous


def notice(message: str) -> None:
    """Write ``catgrasp: message`` to standard error, unless notices are off."""
    if _state["notices"]:
        print(f"catgrasp: {message}", file=sys.stderr, flush=True)


@contextmanager
def stage(name: str, timings: dict[str, float] | None = None, notice_after: float | None = None) -> Iterator[None]:
    """Time the block as stage ``name`` (see the module): its compile seconds are added to
    ``timings["compile"]`` and the rest to ``timings[name]`` (``timings`` None: only the notices).
    ``notice_after`` [s]: when to say so (None: ``NOTICE_AFTER``)."""
    notice_after = NOTICE_AFTER if notice_after is None else notice_after
    t0, c0 = time.perf_counter(), compile_seconds()
    said = threading.Event()

    def say() -> None:
        said.set()
        busy = compiling() or compile_seconds() > c0
        notice(f"{name} ..." + (" (compiling, first run: later calls reuse the programs)" if busy else ""))

    timer = threading.Timer(notice_after, say)
    timer.daemon = True
    timer.start()
    me = threading.get_ident()
    with _lock:
        _open_stages.setdefault(me, []).append(name)
    try:
        yield
    finally:
        timer.cancel()
        with _lock:
            names = _open_stages.get(me, [])
            if names:
                names.pop()
            if not names:
                _open_stages.pop(me, None)
        wall, comp = time.perf_counter() - t0, compile_seconds() - c0
        comp = min(comp, wall)
        if timings is not None:
            timings[name] = timings.get(name, 0.0) + wall - comp
            timings["compile"] = timings.get("compile", 0.0) + comp
        if said.is_set():
            notice(f"{name} done in {wall:.1f} s" + (f" ({comp:.1f} s compiling)" if comp > 0.05 else ""))
