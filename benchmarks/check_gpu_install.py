"""After ``pip install -e '.[gpu]'`` on an NVIDIA machine: is the install the pinned one, and does Warp run?

    python benchmarks/check_gpu_install.py            # 32 probe trials, Warp against C MuJoCo
    python benchmarks/check_gpu_install.py --trials 64

Checks, and prints one line each:

1. the installed jax, jaxlib, jax-cuda13-plugin, mujoco, mujoco-mjx and warp-lang are the versions
   ``pyproject.toml`` pins for this Python (the `gpu` extra: JAX and its CUDA plugin at one version);
2. JAX sees a GPU, and ``backend="auto"`` picks MJX's Warp implementation for a large batch;
3. ``--trials`` probe trials of default mug 0 (quick schedule) on Warp give C MuJoCo's outcomes.

Writes ``benchmarks/results/gpu_install_<card>.json`` and exits non-zero when a check fails.
"""

from __future__ import annotations

import argparse
import json
import sys
import tomllib
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
import machine  # noqa: E402

PACKAGES = ("jax", "jaxlib", "jax-cuda13-plugin", "mujoco", "mujoco-mjx", "warp-lang")


def pinned() -> dict[str, str]:
    """The versions pyproject.toml pins for this interpreter (the base pins and the gpu extra)."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    here = sys.version_info[:2]
    out = {}
    for line in project["dependencies"] + project["optional-dependencies"]["gpu"]:
        spec, _, marker = line.partition(";")
        name, _, ver = spec.strip().partition("==")
        marker = marker.strip()
        if marker == "python_version < '3.12'" and here >= (3, 12):
            continue
        if marker == "python_version >= '3.12'" and here < (3, 12):
            continue
        name = name.replace("[cuda13]", "")
        out[name] = ver.strip()
    out["jax-cuda13-plugin"] = out["jax"]  # jax[cuda13] pins its plugin to its own version
    return {k: v for k, v in out.items() if k in PACKAGES}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=32)
    args = parser.parse_args(argv)

    report: dict = {
        "command": "python benchmarks/check_gpu_install.py" + (f" --trials {args.trials}" if args.trials != 32 else "")
    }
    ok = True
    want = pinned()
    installed = {}
    for name in PACKAGES:
        try:
            installed[name] = version(name)
        except PackageNotFoundError:
            installed[name] = None
    mismatched = {n: (installed[n], want.get(n)) for n in PACKAGES if want.get(n) and installed[n] != want[n]}
    report["installed"], report["pinned"] = installed, want
    print(f"1. versions: {'as pinned' if not mismatched else 'NOT as pinned: ' + str(mismatched)}")
    ok &= not mismatched

    import jax
    import numpy as np

    from catgrasp_jax.objects import make_object
    from catgrasp_jax.sim import api, resolve_backend, run_trials
    from catgrasp_jax.sim.setup import build_setup
    from catgrasp_jax.sim.trial import TrialConfig
    from catgrasp_jax.testing.probes import probe_poses

    device = jax.devices()[0]
    chosen = resolve_backend("auto", api.SMALL_BATCH + 1)
    report["device"], report["auto_backend"] = device.device_kind, chosen
    print(f"2. JAX device: {device.device_kind} ({device.platform}); backend='auto' for a large batch: {chosen}")
    ok &= device.platform == "gpu" and chosen == "warp"

    setup = build_setup(make_object("mug", 0))
    poses, spreads, _ = probe_poses(setup.obj, args.trials, seed=0)
    config = TrialConfig.quick()
    ref = run_trials(setup, poses, spread=spreads, config=config, backend="mujoco")
    got = run_trials(setup, poses, spread=spreads, config=config, backend="warp")
    agree = float(np.mean(got.outcome == ref.outcome))
    report["trials"], report["outcome_agreement_with_c_mujoco"] = args.trials, agree
    report["outcomes"] = {"warp": got.outcome.tolist(), "mujoco": ref.outcome.tolist()}
    print(f"3. {args.trials} probe trials on Warp: the same outcome as C MuJoCo in {agree:.0%}")
    ok &= agree >= 0.9 and not np.any(got.nonfinite)

    report["ok"] = bool(ok)
    report.update(machine.provenance())
    card = device.device_kind.lower().replace(" ", "_")
    out = ROOT / "benchmarks" / "results" / f"gpu_install_{card}.json"
    out.write_text(json.dumps(report, indent=1))
    print(f"{'all checks passed' if ok else 'a check FAILED'}; wrote {out}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
