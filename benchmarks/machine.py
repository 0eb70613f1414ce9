"""The machine a benchmark ran on (its first JAX device) and the software, for result files."""

from __future__ import annotations

import os
import platform
import re
import time
from importlib import metadata

import jax

__all__ = ["device_name", "device_slug", "host_cores", "provenance", "provenance_line", "software"]


def device_name() -> str:
    """The GPU's kind (e.g. "NVIDIA H100 80GB HBM3"), or "cpu (<arch>, <n> cores)"."""
    dev = jax.devices()[0]
    if dev.platform == "gpu":
        return dev.device_kind
    return f"cpu ({platform.processor() or platform.machine()}, {host_cores()} cores)"


def host_cores() -> int:
    """The CPU cores this process may run on."""
    return len(os.sched_getaffinity(0))


def device_slug(name: str) -> str:
    """A result file's name part for a device name: "cpu (x86_64, 2 cores)" -> "cpu_x86_64_2_cores"."""
    return re.sub(r"[^a-z0-9]+", "_", name.lower()).strip("_")


def software() -> str:
    """The versions a figure depends on, e.g. "JAX 0.11.2 (jax-cuda13-plugin 0.11.2), mujoco 3.17.0,
    mujoco-mjx 3.17.0, warp-lang 1.18.0"; a package that is not installed is left out."""

    def version(name: str) -> str | None:
        try:
            return metadata.version(name)
        except metadata.PackageNotFoundError:
            return None

    plugins = sorted(
        {
            f"{d.metadata['Name'].lower()} {d.version}"
            for d in metadata.distributions()
            if re.fullmatch(r"jax[-_]cuda\d+[-_]plugin", (d.metadata["Name"] or "").lower())
        }
    )
    parts = [f"JAX {jax.__version__}" + (f" ({', '.join(plugins)})" if plugins else "")]
    parts += [f"{name} {v}" for name in ("mujoco", "mujoco-mjx", "warp-lang") if (v := version(name))]
    return ", ".join(parts)


def provenance() -> dict:
    """What a result file records beside its device: ``software``, ``host_cores`` and ``date``."""
    return {"software": software(), "host_cores": host_cores(), "date": time.strftime("%Y-%m-%d")}


def provenance_line(result: dict) -> str:
    """``provenance()``'s keys of ``result`` as the sentence a result file's Markdown page ends with."""
    return f"Software: {result['software']}; {result['host_cores']} host cores ({result['date']})."
