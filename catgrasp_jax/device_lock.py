"""One lock for device work that must not run beside a CUDA graph capture on another thread.

MuJoCo Warp records its solver's loop as a CUDA graph inside each trial call (``sim.warp_backend``).
While a stream is being captured, device work that another thread of the same process sends to the
GPU (a transfer or a JAX program that waits on the captured stream) joins the capture, which then
fails: "Warp CUDA error 904: capturing stream has unjoined work". The planner's look-ahead thread
(``perception.fanout.register_chunks``) registers the next chunk of clouds on the device while the
current chunk's trials run, so the two hold this lock: a Warp trial call and a device registration
run one at a time; the solve and the MJX-JAX trials (no capture) need not take it.
"""

from __future__ import annotations

import threading

__all__ = ["DEVICE_LOCK"]

#: Held by ``sim.warp_backend.run_batch_warp`` for its whole call and by
#: ``perception.registration_jax.register_batch`` for its device work.
DEVICE_LOCK = threading.RLock()
