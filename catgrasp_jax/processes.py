"""Spawned worker processes: starting them safely, and calling a function that may crash or hang.

* ``caller_script_hidden``: start spawned workers without re-running the caller's ``__main__``
  script in each of them (the registration pool of ``planner.register_many``).
* ``call_isolated``: run one function in a fresh spawned process with a time limit, so that a crash
  in native code (a segmentation fault in a mesh library) or a hang becomes a ``WorkerFailed``
  exception in the caller instead of taking the caller down (``objects.mesh_import.decompose``).
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from contextlib import contextmanager
from multiprocessing import get_context

__all__ = ["WorkerFailed", "call_isolated", "caller_script_hidden"]


class WorkerFailed(RuntimeError):
    """The isolated call crashed, raised, or ran past its time limit (the message says which)."""


@contextmanager
def caller_script_hidden():
    """Start spawned workers without re-running the caller's ``__main__`` script in each of them.

    A spawned process imports the parent's main module (by path or module name) before it runs its
    task. Our workers need nothing from it (their functions live in the package), and a script that
    calls the planner at module level, with no ``if __name__ == "__main__":`` guard, would run again
    in every worker: the nested pool there raises and the parent's pool waits forever (seen with
    Python 3.11). So the main module's ``__spec__`` and ``__file__`` are set aside while the
    processes start, and put back after.
    """
    main = sys.modules.get("__main__")
    saved = {k: main.__dict__[k] for k in ("__spec__", "__file__") if main is not None and k in main.__dict__}
    try:
        if main is not None:
            main.__dict__.pop("__file__", None)
            if "__spec__" in saved:
                main.__spec__ = None
        yield
    finally:
        if main is not None:
            main.__dict__.update(saved)


def _run(conn, fn: Callable, args: tuple, kwargs: dict) -> None:
    try:
        conn.send(("ok", fn(*args, **kwargs)))
    except BaseException as exc:  # report any failure to the parent, then exit
        conn.send(("error", f"{type(exc).__name__}: {exc}"))
    finally:
        conn.close()


def call_isolated(fn: Callable, *args, timeout: float = 120.0, **kwargs):
    """``fn(*args, **kwargs)`` in a spawned process; its result, or ``WorkerFailed``.

    ``fn`` must be importable at module level and its arguments and result picklable. A crash (the
    process dies from a signal), an exception in ``fn`` or no answer within ``timeout`` seconds (the
    process is then killed) raise ``WorkerFailed`` with a one-line reason.
    """
    ctx = get_context("spawn")
    parent, child = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_run, args=(child, fn, args, kwargs), daemon=True)
    with caller_script_hidden():
        proc.start()
    child.close()
    try:
        if not parent.poll(timeout):
            proc.kill()
            proc.join()
            if proc.exitcode not in (None, 0) and proc.exitcode != -9:
                raise WorkerFailed(f"the worker crashed (exit code {proc.exitcode})")
            raise WorkerFailed(f"no answer within {timeout:g} s (the worker was stopped)")
        try:
            status, value = parent.recv()
        except EOFError:  # the process died before it could answer
            proc.join()
            raise WorkerFailed(f"the worker crashed (exit code {proc.exitcode})") from None
    finally:
        parent.close()
        proc.join(timeout=5)
        if proc.is_alive():
            proc.kill()
    if status != "ok":
        raise WorkerFailed(value)
    return value
