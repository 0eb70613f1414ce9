"""The planning service end to end: start-up (cold and warm compilation cache), first answer, latency.

Starts ``catgrasp serve --model <the shipped mug model>`` as its own process twice on one
compilation-cache folder: first empty (cold), then as the first start left it (warm). For each
start it records the seconds from launch until ``GET /health`` answers (loading + the warm-up plans,
which compile), the first ``POST /plan`` after it, and then ``--requests`` more requests, each a depth
image (16-bit PNG) of a novel mug (generator seeds 200+, in no training set) from a Kinect-like camera
at a random pose, with a camera-to-base transform; the latency measured by the client (encode, HTTP,
decode, segment, register, solve, validate, answer) and the server's own ``total``. On the warm
server, then: a burst of ``--burst`` requests from 10 clients (``--max-queue 8``: the overflow is
answered 503), two clients that leave mid-request (half a body; a whole body, gone before the
answer), and a soak of ``--soak`` requests from 4 clients (codes, latency, the server's memory).

    python benchmarks/bench_service.py                 # CPU (the 2-core figure of the README)
    python benchmarks/bench_service.py --requests 20 --task side

Writes ``benchmarks/results/service_<device>.json`` and ``.md``; keys: ``{"device", "task",
"starts": [{"cache", "startup_s", "first_answer_s", "latency_s": {"median", "p90", "max"},
"server_total_s": {"median", ...}, "statuses"}]}``.
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"
sys.path.insert(0, str(Path(__file__).resolve().parent))


def _views(count: int, seed: int) -> list[dict]:
    from catgrasp_jax.geometry import pose_to_matrix
    from catgrasp_jax.objects import make_object
    from catgrasp_jax.perception import partial_view
    from catgrasp_jax.perception.camera import kinect_camera

    rng = np.random.default_rng([97, seed])
    base_from_table = np.asarray(pose_to_matrix(np.array([0.6, -0.1, 0.02, 0.0, 0.0, 0.3]), np))
    views = []
    for k in range(count):
        pose = np.array([*rng.uniform(-0.05, 0.05, 2), 0.0, 0.0, 0.0, rng.uniform(-np.pi, np.pi)])
        camera = kinect_camera(
            target=pose[:3] + np.array([0.0, 0.0, 0.05]),
            distance=rng.uniform(0.65, 0.95),
            elevation_deg=rng.uniform(32.0, 48.0),
            azimuth_deg=rng.uniform(120.0, 240.0),
        )
        view = partial_view(make_object("mug", 200 + k), pose, camera, seed=k)
        views.append(
            {
                "depth": np.round(view.depth * 1000.0).astype(np.uint16),
                "intrinsics": {"fx": camera.fx, "fy": camera.fy, "cx": camera.cx, "cy": camera.cy},
                "camera_to_base": base_from_table @ camera.pose,
            }
        )
    return views


def _summary(values: list[float]) -> dict:
    a = np.asarray(values, dtype=float)
    return {"median": round(float(np.median(a)), 3), "p90": round(float(np.percentile(a, 90)), 3),
            "max": round(float(a.max()), 3), "n": len(a)}  # fmt: skip


def _start(cache: Path, port: int, task_timeout: float) -> tuple[subprocess.Popen, float]:
    from catgrasp_jax.data import default_model_path
    from catgrasp_jax.robot.client import PlanClient

    env = dict(os.environ, JAX_COMPILATION_CACHE_DIR=str(cache), JAX_PLATFORMS=os.environ.get("JAX_PLATFORMS", "cpu"))
    cmd = [sys.executable, "-m", "catgrasp_jax", "serve", "--model", str(default_model_path("mug")),
           "--port", str(port), "--backend", "mujoco"]  # fmt: skip
    t0 = time.perf_counter()
    # The server's log (a JSON line per request) goes to a file: a pipe nobody reads fills after a few
    # hundred lines and then blocks the server's writes (a soak of 500 requests hung on it).
    log = (cache / f"serve_{port}_{time.time_ns()}.log").open("w")
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=log, text=True)
    client = PlanClient(f"http://127.0.0.1:{port}", timeout=10)
    while True:
        if proc.poll() is not None:
            log.close()
            raise RuntimeError(f"the service exited: {Path(log.name).read_text()[-2000:]}")
        try:
            if client.health()["ready"]:
                return proc, time.perf_counter() - t0
        except OSError:
            pass
        if time.perf_counter() - t0 > task_timeout:
            proc.kill()
            raise RuntimeError("the service did not start in time")
        time.sleep(0.2)


def _post(url: str, body: bytes, timeout: float = 300.0) -> tuple[int, float]:
    """(HTTP code, seconds) of one ``POST /plan``."""
    import urllib.error
    import urllib.request

    t0 = time.perf_counter()
    request = urllib.request.Request(url + "/plan", data=body, method="POST")
    try:
        with urllib.request.urlopen(request, timeout=timeout) as response:
            response.read()
            code = response.status
    except urllib.error.HTTPError as exc:
        exc.read()
        code = exc.code
    return code, time.perf_counter() - t0


def _bodies(views: list[dict], task: str) -> list[bytes]:
    from catgrasp_jax.robot.client import encode_depth_png

    return [
        json.dumps(
            {
                "model": "mug",
                "task": task,
                "camera_to_base": v["camera_to_base"].tolist(),
                "depth_png": encode_depth_png(v["depth"]),
                "intrinsics": v["intrinsics"],
            }
        ).encode()
        for v in views
    ]


def _disconnects(port: int, body: bytes) -> None:
    """A client that sends half its body and goes, and one that sends all of it and goes before the answer."""
    for part in (body[: len(body) // 2], body):
        with socket.create_connection(("127.0.0.1", port), timeout=10) as sock:
            head = (
                "POST /plan HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
                f"Content-Length: {len(body)}\r\n\r\n"
            )
            sock.sendall(head.encode() + part)
        time.sleep(0.5)


def _load(url: str, port: int, pid: int, bodies: list[bytes], burst: int, soak: int) -> dict:
    """The burst (``burst`` requests from 10 clients), the disconnecting clients and the soak (``soak``
    requests from 4 clients) against the warm server: codes, latencies, the server's memory."""
    from concurrent.futures import ThreadPoolExecutor

    import psutil

    from catgrasp_jax.robot.client import PlanClient

    server = psutil.Process(pid)
    out: dict = {}
    if burst:
        with ThreadPoolExecutor(10) as pool:
            answers = list(pool.map(lambda k: _post(url, bodies[k % len(bodies)]), range(burst)))
        codes = [c for c, _ in answers]
        out["burst"] = {
            "requests": burst,
            "clients": 10,
            "codes": {str(c): codes.count(c) for c in sorted(set(codes))},
            "answered_s": _summary([t for c, t in answers if c == 200]) if 200 in codes else None,
            "p99_accepted_s": round(float(np.percentile([t for c, t in answers if c == 200], 99)), 3)
            if 200 in codes
            else None,
            "max_s": round(max(t for _, t in answers), 3),
            "server_up": bool(PlanClient(url, timeout=10).health()["ready"]),
        }
        print("burst", out["burst"])
    _disconnects(port, bodies[0])
    health = PlanClient(url, timeout=30).health()
    out["disconnects"] = {"server_up": bool(health["ready"]), "next_answer": _post(url, bodies[0])[0]}
    print("disconnects", out["disconnects"])
    if soak:
        # RSS at the 50th answer and at the last: the growth once the caches are built (the target's)
        done, rss = [0], {}
        lock = __import__("threading").Lock()

        def one(k):
            answer = _post(url, bodies[k % len(bodies)])
            with lock:
                done[0] += 1
                if done[0] in (50, soak):
                    rss[done[0]] = server.memory_info().rss
            return answer

        t0 = time.perf_counter()
        with ThreadPoolExecutor(4) as pool:
            answers = list(pool.map(one, range(soak)))
        codes = [c for c, _ in answers]
        times = [t for _, t in answers]
        first = rss.get(50, rss.get(soak))
        out["soak"] = {
            "requests": soak,
            "clients": 4,
            "seconds": round(time.perf_counter() - t0, 1),
            "codes": {str(c): codes.count(c) for c in sorted(set(codes))},
            "errors_5xx": sum(c >= 500 for c in codes),
            "p50_s": round(float(np.percentile(times, 50)), 3),
            "p99_s": round(float(np.percentile(times, 99)), 3),
            "rss_mb_at_50": round(first / 2**20, 1),
            "rss_mb_at_end": round(rss[soak] / 2**20, 1),
            "rss_growth": round(rss[soak] / first - 1.0, 4),
        }
        print("soak", out["soak"])
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--requests", type=int, default=12, help="requests after the first (default 12)")
    parser.add_argument("--task", default="top")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("--burst", type=int, default=50, help="burst requests from 10 clients (0: none)")
    parser.add_argument("--soak", type=int, default=500, help="soak requests from 4 clients (0: none)")
    args = parser.parse_args(argv)

    from machine import device_name, device_slug

    from catgrasp_jax.robot.client import PlanClient

    views = _views(args.requests + 1, args.seed)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    starts = []
    with tempfile.TemporaryDirectory() as cache:
        for label in ("cold", "warm"):
            proc, startup = _start(Path(cache), port, 900.0)
            try:
                client = PlanClient(f"http://127.0.0.1:{port}", timeout=300)
                latencies, totals, statuses = [], [], []
                for k, v in enumerate(views if label == "cold" else views[:1]):
                    t0 = time.perf_counter()
                    answer = client.plan(
                        "mug", args.task, v["camera_to_base"], depth=v["depth"], intrinsics=v["intrinsics"]
                    )
                    latencies.append(time.perf_counter() - t0)
                    totals.append(answer["timings"]["total"])
                    statuses.append(answer["status"])
                    print(f"{label} request {k}: {latencies[-1]:.3f} s (server {totals[-1]:.3f} s) {answer['status']}")
                row = {"cache": label, "startup_s": round(startup, 2), "first_answer_s": round(latencies[0], 3)}
                if len(latencies) > 1:
                    row["latency_s"] = _summary(latencies[1:])
                    row["server_total_s"] = _summary(totals[1:])
                    row["statuses"] = {s: statuses[1:].count(s) for s in sorted(set(statuses[1:]))}
                if label == "warm" and (args.burst or args.soak):
                    load = _load(
                        f"http://127.0.0.1:{port}", port, proc.pid, _bodies(views, args.task), args.burst, args.soak
                    )
                    row.update(load)
                starts.append(row)
                print(row)
            finally:
                proc.terminate()
                proc.wait(timeout=60)
    device = device_name()
    warm_total = [r["server_total_s"]["median"] for r in starts if "server_total_s" in r]
    load = next((r for r in starts if "burst" in r or "soak" in r), {})
    out = {
        "single": {"median_s": warm_total[0] if warm_total else None},
        "burst": load.get("burst"),
        "disconnects": load.get("disconnects"),
        "soak": load.get("soak"),
        "device": device,
        "task": args.task,
        "requests": args.requests,
        "command": "python benchmarks/bench_service.py " + " ".join(argv or sys.argv[1:]),
        "starts": starts,
    }
    path = args.json or RESULTS / f"service_{device_slug(device)}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=1) + "\n")
    lines = [
        f"# Planning service on {device}",
        "",
        f"`{out['command'].strip()}`: one mug model, task `{args.task}`, depth PNG requests of novel mugs.",
        "",
        "| compilation cache | start-up [s] | first answer [s] | latency median / p90 / max [s] "
        "| server total median [s] |",
        "|---|---|---|---|---|",
    ]
    for r in starts:
        lat, tot = r.get("latency_s"), r.get("server_total_s")
        lat_s = f"{lat['median']} / {lat['p90']} / {lat['max']}" if lat else "-"
        lines.append(
            f"| {r['cache']} | {r['startup_s']} | {r['first_answer_s']} | {lat_s} | {tot['median'] if tot else '-'} |"
        )
    for r in starts:
        if "burst" in r:
            b = r["burst"]
            lines.append(
                f"\nBurst of {b['requests']} requests from {b['clients']} clients (`--max-queue 8`): "
                f"codes {b['codes']}, p99 of the accepted {b['p99_accepted_s']} s, slowest answer {b['max_s']} s, "
                f"server up after: {b['server_up']}."
            )
        if "disconnects" in r:
            d = r["disconnects"]
            lines.append(
                f"Clients that left mid-request: server up {d['server_up']}, the next answer {d['next_answer']}."
            )
        if "soak" in r:
            k = r["soak"]
            lines.append(
                f"Soak of {k['requests']} requests from {k['clients']} clients in {k['seconds']} s: "
                f"codes {k['codes']}, 5xx {k['errors_5xx']}, latency p50 / p99 {k['p50_s']} / {k['p99_s']} s, "
                f"server memory {k['rss_mb_at_50']} MB at the 50th answer -> {k['rss_mb_at_end']} MB at the last "
                f"({100 * k['rss_growth']:+.1f} %)."
            )
    path.with_suffix(".md").write_text("\n".join(lines) + "\n")
    print(f"wrote {path} and {path.with_suffix('.md')}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
