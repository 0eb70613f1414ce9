"""``catgrasp serve`` over real HTTP on localhost, and ``catgrasp plan`` on robot inputs."""

import json
import socket
import threading
import time
import urllib.error
import urllib.request
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from catgrasp_jax.geometry import pose_to_matrix

BASE_FROM_WORLD = np.asarray(pose_to_matrix(np.array([0.6, -0.1, 0.02, 0.0, 0.0, 0.3]), np))
MAX_BODY = 8 * 1024 * 1024


@pytest.fixture(scope="module")
def view():
    from catgrasp_jax.objects import make_object
    from catgrasp_jax.perception import partial_view
    from catgrasp_jax.perception.camera import kinect_camera

    camera = kinect_camera(target=np.array([0.0, 0.02, 0.05]), distance=0.75, elevation_deg=42, azimuth_deg=200)
    v = partial_view(make_object("mug", 202), np.array([0.0, 0.02, 0.0, 0.0, 0.0, -0.4]), camera, seed=2)
    return {
        "depth": np.round(v.depth * 1000.0).astype(np.uint16),
        "intrinsics": {"fx": camera.fx, "fy": camera.fy, "cx": camera.cx, "cy": camera.cy},
        "camera_to_base": BASE_FROM_WORLD @ camera.pose,
        "camera": camera,
        "points": v.points,
    }


@pytest.fixture(scope="module")
def server():
    """The service on a free localhost port (warmed up at start-up, as ``catgrasp serve`` does)."""
    import uvicorn

    from catgrasp_jax.data import default_model_path
    from catgrasp_jax.planner import PlannerConfig
    from catgrasp_jax.robot.service import PlanService, create_app

    service = PlanService.from_dirs([default_model_path("mug")], PlannerConfig(backend="mujoco"))
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    app = create_app(service, max_body_bytes=MAX_BODY, warm_up=True)
    srv = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning"))
    thread = threading.Thread(target=srv.run, daemon=True)
    thread.start()
    deadline = time.time() + 300
    while not srv.started:
        assert thread.is_alive() and time.time() < deadline, "the service did not start"
        time.sleep(0.1)
    yield {"url": f"http://127.0.0.1:{port}", "service": service}
    srv.should_exit = True
    thread.join(timeout=30)


def _post(url: str, data: bytes, headers: dict | None = None) -> tuple[int, dict]:
    request = urllib.request.Request(url + "/plan", data=data, method="POST", headers=headers or {})
    try:
        with urllib.request.urlopen(request, timeout=300) as response:
            return response.status, json.loads(response.read())
    except urllib.error.HTTPError as exc:
        return exc.code, json.loads(exc.read())


def _request(view, **changes) -> dict:
    body = {
        "model": "mug",
        "task": "top",
        "camera_to_base": view["camera_to_base"].tolist(),
        "depth": view["depth"].tolist(),
        "intrinsics": view["intrinsics"],
        "depth_scale": 0.001,
    }
    body.update(changes)
    return {k: v for k, v in body.items() if v is not None}


def test_health_lists_the_loaded_models(server):
    from catgrasp_jax.data import default_model
    from catgrasp_jax.robot.client import PlanClient

    health = PlanClient(server["url"]).health()
    assert health["status"] == "ok" and health["ready"] is True and health["warmup_s"] > 0
    mugs = len(default_model("mug").objects)
    assert health["models"]["mug"] == {"category": "mug", "tasks": ["top", "side", "handle"], "objects": mugs}


def test_a_depth_image_gets_the_table_frame_plan_mapped_to_the_base(server, view):
    from catgrasp_jax.data import default_model
    from catgrasp_jax.perception.depth import Intrinsics
    from catgrasp_jax.planner import plan
    from catgrasp_jax.robot.client import PlanClient
    from catgrasp_jax.robot.observation import observe_depth

    status, answer = _post(server["url"], json.dumps(_request(view)).encode())
    assert status == 200 and answer["status"] == "ok", answer
    # the same view planned by hand in the table frame, mapped through the transforms by hand
    intr = Intrinsics.from_dict(view["intrinsics"])
    obs = observe_depth(view["depth"], intr, view["camera_to_base"])
    np.testing.assert_allclose(np.array(answer["table_to_base"]), obs.table_to_base, atol=1e-12)
    p = plan(obs.cloud, default_model("mug"), "top", backend="mujoco", approach_distance=0.1, lazy_validation=True)
    expected = obs.table_to_base @ np.asarray(pose_to_matrix(np.asarray(p.pose, np.float64), np))
    got = answer["grasp"]["pose"]
    np.testing.assert_allclose([got["position"][k] for k in "xyz"], expected[:3, 3], atol=1e-6)
    np.testing.assert_allclose(np.array(answer["grasp"]["matrix"]), expected, atol=1e-6)
    pre = answer["pre_grasp"]["pose"]["position"]
    np.testing.assert_allclose([pre[k] for k in "xyz"], expected[:3, 3] - 0.1 * expected[:3, 2], atol=1e-6)
    assert answer["expected_stability"] == pytest.approx(p.candidate.stability)
    assert answer["spread"] == pytest.approx(p.spread)
    # the client sends the same image as a 16-bit PNG: the same answer
    again = PlanClient(server["url"]).plan(
        "mug", "top", view["camera_to_base"], depth=view["depth"], intrinsics=view["intrinsics"]
    )
    assert again["grasp"]["matrix"] == answer["grasp"]["matrix"]


def test_a_camera_frame_cloud_is_planned_too(server, view):
    from catgrasp_jax.geometry import inverse

    to_camera = np.asarray(inverse(view["camera"].pose, np))
    cloud = view["points"] @ to_camera[:3, :3].T + to_camera[:3, 3]
    body = _request(view, depth=None, intrinsics=None, cloud=cloud[::2].round(5).tolist(), task="side")
    status, answer = _post(server["url"], json.dumps(body).encode())
    assert status == 200 and answer["status"] in ("ok", "refused"), answer
    assert answer["task"] == "side" and (answer["status"] == "refused") == ("grasp" not in answer)


def test_malformed_requests_get_a_4xx_one_line_and_the_server_stays_up(server, view):
    good = _request(view)
    cases = {
        "not json": (b"{not json", 400),
        "empty": (b"", 400),
        "a list": (b"[1, 2]", 422),
        "missing model": (json.dumps({k: v for k, v in good.items() if k != "model"}).encode(), 422),
        "missing camera": (json.dumps({k: v for k, v in good.items() if k != "camera_to_base"}).encode(), 422),
        "no image": (json.dumps({k: v for k, v in good.items() if k != "depth"}).encode(), 422),
        "two images": (json.dumps({**good, "cloud": [[0.0, 0.0, 1.0]] * 10}).encode(), 422),
        "unknown model": (json.dumps({**good, "model": "teapot"}).encode(), 422),
        "unknown task": (json.dumps({**good, "task": "pour"}).encode(), 422),
        "3x3 camera": (json.dumps({**good, "camera_to_base": np.eye(3).tolist()}).encode(), 422),
        "NaN camera": (json.dumps({**good, "camera_to_base": [[float("nan")] * 4] * 4}).encode(), 422),
        "NaN fx": (json.dumps({**good, "intrinsics": {**good["intrinsics"], "fx": float("nan")}}).encode(), 422),
        "no intrinsics": (json.dumps({k: v for k, v in good.items() if k != "intrinsics"}).encode(), 422),
        "ragged depth": (json.dumps({**good, "depth": [[1, 2], [3]]}).encode(), 422),
        "1-D depth": (json.dumps({**good, "depth": [800] * 100}).encode(), 422),
        "depth in metres": (json.dumps({**good, "depth": (view["depth"][::4, ::4] / 1000.0).tolist()}).encode(), 422),
        "metres scale": (json.dumps({**good, "depth_scale": 1.0}).encode(), 422),
        "bad base64": (
            json.dumps({**{k: v for k, v in good.items() if k != "depth"}, "depth_png": "@@"}).encode(),
            422,
        ),
        "not a png": (
            json.dumps({**{k: v for k, v in good.items() if k != "depth"}, "depth_png": "aGVsbG8="}).encode(),
            422,
        ),
        "cloud N x 2": (
            json.dumps({**{k: v for k, v in good.items() if k != "depth"}, "cloud": [[0, 1]] * 900}).encode(),
            422,
        ),
        "bad workspace": (json.dumps({**good, "workspace": {"min": [0, 0, 1], "max": [1, 1, 0]}}).encode(), 422),
        "negative approach": (json.dumps({**good, "approach_distance": -0.1}).encode(), 422),
        "empty view": (
            json.dumps(
                {
                    **good,
                    "depth": np.zeros((48, 64), int).tolist(),
                    "intrinsics": {"fx": 50, "fy": 50, "cx": 32, "cy": 24},
                }
            ).encode(),
            422,
        ),  # noqa: E501
    }
    for name, (data, expected) in cases.items():
        status, answer = _post(server["url"], data, {"Content-Type": "application/json"})
        assert status == expected, (name, status, answer)
        assert set(answer) == {"error", "request_id"}, name
        assert "\n" not in answer["error"] and "Traceback" not in answer["error"], name
    # a body over the limit: refused from its Content-Length before it is read (a raw socket, since the
    # server closes the connection while a client would still be sending)
    host, port = server["url"].removeprefix("http://").split(":")
    with socket.create_connection((host, int(port)), timeout=60) as sock:
        head = f"POST /plan HTTP/1.1\r\nHost: {host}\r\nContent-Type: application/json\r\n"
        sock.sendall((head + f"Content-Length: {MAX_BODY + 10}\r\n\r\n").encode() + b'{"pad": "' + b"x" * 1000)
        reply = b""
        while b"}" not in reply.split(b"\r\n\r\n", 1)[-1]:
            chunk = sock.recv(4096)
            if not chunk:
                break
            reply += chunk
    status_line, _, rest = reply.partition(b"\r\n")
    assert b" 413 " in status_line and "error" in json.loads(rest.split(b"\r\n\r\n", 1)[1])
    with urllib.request.urlopen(server["url"] + "/health", timeout=30) as response:
        assert response.status == 200
    # An unknown path or method answers in the same shape (on 3ba32b7: FastAPI's {"detail": ...}).
    for method, path, expected in (("GET", "/nothing", 404), ("GET", "/plan", 405), ("DELETE", "/health", 405)):
        request = urllib.request.Request(server["url"] + path, method=method)
        with pytest.raises(urllib.error.HTTPError) as info:
            urllib.request.urlopen(request, timeout=30)
        answer = json.loads(info.value.read())
        assert info.value.code == expected and set(answer) == {"error", "request_id"}, answer
        assert path in answer["error"], answer
    assert "POST" in info.value.headers.get("allow", "") or "GET" in info.value.headers.get("allow", "")
    status, answer = _post(server["url"], json.dumps(good).encode())
    assert status == 200 and answer["status"] == "ok"


def test_concurrent_requests_are_all_answered(server, view):
    body = json.dumps(_request(view, task="side")).encode()
    with ThreadPoolExecutor(3) as pool:
        answers = list(pool.map(lambda _: _post(server["url"], body), range(3)))
    assert all(status == 200 for status, _ in answers), answers
    grasps = {json.dumps(a.get("grasp")) for _, a in answers}
    assert len(grasps) == 1  # the same request, the same answer
    assert max(a["timings"]["queue"] for _, a in answers) > 0.0  # planned one at a time: queued


def test_plan_command_takes_robot_inputs_and_exits_3_on_refusal(tmp_path, view):
    from PIL import Image

    from catgrasp_jax.cli import EXIT_REFUSED, main
    from catgrasp_jax.data import default_model_path

    Image.fromarray(view["depth"]).save(tmp_path / "depth.png")
    (tmp_path / "camera.json").write_text(json.dumps({**view["intrinsics"], "width": 640, "height": 480}))
    (tmp_path / "camera_to_base.json").write_text(json.dumps(view["camera_to_base"].tolist()))
    args = [
        "plan",
        "--model",
        str(default_model_path("mug")),
        "--task",
        "top",
        "--backend",
        "mujoco",
        "--depth",
        str(tmp_path / "depth.png"),
        "--intrinsics",
        str(tmp_path / "camera.json"),
        "--camera-to-base",
        str(tmp_path / "camera_to_base.json"),
        "--json",
        str(tmp_path / "grasp.json"),
        "--png",
        str(tmp_path / "grasp.png"),
    ]
    assert main(args) == 0
    data = json.loads((tmp_path / "grasp.json").read_text())
    assert data["status"] == "ok" and data["grasp"]["header"]["frame_id"] == "base"
    assert (tmp_path / "grasp.png").stat().st_size > 20_000
    # a side grasp that must come from straight above: refused, exit 3, the JSON says why
    refused = args[:4] + ["side"] + args[5:] + ["--approach-axis", "0", "0", "-1", "--approach-angle-deg", "20"]
    assert main(refused) == EXIT_REFUSED
    data = json.loads((tmp_path / "grasp.json").read_text())
    assert data["status"] == "refused" and data["reason"] and "grasp" not in data
    assert main(args[:-4] + ["--intrinsics", str(tmp_path / "missing.json")]) == 2


def test_serve_command_starts_answers_health_and_stops(tmp_path):
    import os
    import subprocess
    import sys

    from catgrasp_jax.data import default_model_path
    from catgrasp_jax.robot.client import PlanClient

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    env = dict(os.environ, JAX_PLATFORMS="cpu", JAX_COMPILATION_CACHE_DIR=str(tmp_path / "cache"))
    cmd = [sys.executable, "-m", "catgrasp_jax", "serve", "--model", str(default_model_path("bottle")),
           "--port", str(port), "--no-warmup"]  # fmt: skip
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        client = PlanClient(f"http://127.0.0.1:{port}", timeout=10)
        deadline = time.time() + 120
        while True:
            assert proc.poll() is None, proc.stderr.read()[-2000:]
            try:
                health = client.health()
                break
            except OSError:
                assert time.time() < deadline, "catgrasp serve did not answer"
                time.sleep(0.2)
        assert health["ready"] and list(health["models"]) == ["bottle"]
    finally:
        proc.terminate()  # SIGTERM: the service drains and exits
        assert proc.wait(timeout=60) == 0  # drained on SIGTERM, it exits 0
    bad = subprocess.run(cmd[:5] + [str(tmp_path / "missing"), "--port", str(port)], env=env, capture_output=True,
                         text=True, timeout=120)  # fmt: skip
    assert bad.returncode == 2 and "catgrasp: error:" in bad.stderr
    # A port in use: refused before the models are loaded and warmed up, with the bad-input exit code
    # (on 3ba32b7 it failed after the warm-up, with exit 3, the refusal code).
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        taken = cmd[:6] + ["--port", str(busy.getsockname()[1])]  # warm-up on
        bad = subprocess.run(taken, env=env, capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "cannot listen on 127.0.0.1" in bad.stderr, bad.stderr[-2000:]
    assert "warmed up" not in bad.stderr
