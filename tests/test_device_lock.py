"""A Warp trial call and a device registration on another thread run one at a time (``device_lock``):
MuJoCo Warp's CUDA graph capture fails when another thread's device work joins its stream."""

import threading
import time

import numpy as np

from catgrasp_jax.device_lock import DEVICE_LOCK
from catgrasp_jax.objects import make_object
from catgrasp_jax.perception import partial_view, segment_object
from catgrasp_jax.perception import registration_jax as rj
from catgrasp_jax.perception.evaluation import random_table_view
from catgrasp_jax.sim import warp_backend as wb
from catgrasp_jax.sim.quality import QualityOptions
from catgrasp_jax.sim.trial import TrialConfig


def _held_by_another_thread() -> bool:
    """Whether a thread other than the caller holds ``DEVICE_LOCK`` (probed from a fresh thread)."""
    got = []

    def probe():
        ok = DEVICE_LOCK.acquire(blocking=False)
        got.append(ok)
        if ok:
            DEVICE_LOCK.release()

    t = threading.Thread(target=probe)
    t.start()
    t.join()
    return not got[0]


def test_warp_calls_and_device_registration_never_overlap(monkeypatch):
    """Both hold the lock for their device work (the fakes below stand for the device programs and
    record when they ran), so a registration started during a Warp call waits for its end."""
    spans: dict[str, tuple[float, float]] = {}
    started = threading.Event()

    def fake_trials(*args):
        assert _held_by_another_thread()  # the caller's thread holds it; a fresh thread cannot take it
        spans["warp"] = (time.perf_counter(), None)
        started.set()
        time.sleep(0.3)
        spans["warp"] = (spans["warp"][0], time.perf_counter())
        return "result"

    def fake_register_padded(sub, sub_mask, obs, obs_mask, models, model_mask, voxel, params):
        assert _held_by_another_thread()
        t0 = time.perf_counter()
        time.sleep(0.1)
        s, m = np.shape(sub)[0], np.shape(models)[0]
        spans["registration"] = (t0, time.perf_counter())
        eye = np.broadcast_to(np.eye(4), (s, m, 4, 4))
        return rj.BatchFits(eye, *(np.ones((s, m)) for _ in range(5)))

    monkeypatch.setattr(wb, "available", lambda: True)
    monkeypatch.setattr(wb, "_run_locked", fake_trials)
    monkeypatch.setattr(rj, "register_padded", fake_register_padded)
    target = make_object("mug", 4)
    pose, cam = random_table_view(np.random.default_rng(3), float(target.mesh.bounds[1][2]))
    cloud = segment_object(partial_view(target, pose, cam, seed=4).points)
    models = [make_object("mug", k).mesh.sample(400) for k in (0, 1)]

    trial = threading.Thread(target=lambda: wb.run_batch_warp(None, TrialConfig(), QualityOptions()))
    trial.start()
    assert started.wait(5)
    fits = rj.register_batch([cloud, cloud], models)  # on this thread, during the Warp call
    trial.join()
    assert len(fits) == 2 and all(len(row) == 2 for row in fits)
    assert spans["registration"][0] >= spans["warp"][1]  # it waited for the Warp call's end
    assert not _held_by_another_thread()  # both released it
