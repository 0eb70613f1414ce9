"""The name of the machine a benchmark ran on (its first JAX device), for result files."""

from __future__ import annotations

import os
import platform
import re

import jax

__all__ = ["device_name", "device_slug"]


def device_name() -> str:
    """The GPU's kind (e.g. "NVIDIA H100 80GB HBM3"), or "cpu (<arch>, <n> cores)"."""
    dev = jax.devices()[0]
    if dev.platform == "gpu":
        return dev.device_kind
    return f"cpu ({platform.processor() or platform.machine()}, {len(os.sched_getaffinity(0))} cores)"


def device_slug(name: str) -> str:
    """A result file's name part for a device name: "cpu (x86_64, 2 cores)" -> "cpu_x86_64_2_cores"."""
    return re.sub(r"[^a-z0-9]+", "_", name.lower()).strip("_")
