"""A small Python client of ``catgrasp serve`` (standard library HTTP; NumPy arrays in, JSON out).

```python
from catgrasp_jax.robot.client import PlanClient

client = PlanClient("http://127.0.0.1:8000")
client.health()["models"]
intrinsics = {"fx": 554.3, "fy": 554.3, "cx": 320.0, "cy": 240.0}
answer = client.plan("mug", "top", camera_to_base, depth=depth_mm, intrinsics=intrinsics)
answer["status"], answer["grasp"]["pose"]["position"]
```
"""

from __future__ import annotations

import base64
import io
import json
import urllib.error
import urllib.request

import numpy as np

from catgrasp_jax.errors import CatgraspError, CatgraspInputError

__all__ = ["PlanClient", "ServiceError", "encode_depth_png"]


class ServiceError(CatgraspError):
    """The service answered with an error: ``status`` (HTTP) and its one-line ``message``."""

    def __init__(self, status: int, message: str) -> None:
        super().__init__(f"HTTP {status}: {message}")
        self.status, self.message = status, message


def encode_depth_png(depth: np.ndarray) -> str:
    """Base64 of a 16-bit PNG of an integer depth image (H, W) (e.g. millimetres)."""
    from PIL import Image

    depth = np.asarray(depth)
    if depth.ndim != 2 or depth.min() < 0 or depth.max() > 65535:
        raise CatgraspInputError("a 16-bit depth PNG holds a 2-D image of integers 0-65535")
    buffer = io.BytesIO()
    Image.fromarray(depth.astype(np.uint16)).save(buffer, format="PNG")
    return base64.b64encode(buffer.getvalue()).decode("ascii")


class PlanClient:
    """Talks to one ``catgrasp serve`` at ``url``."""

    def __init__(self, url: str = "http://127.0.0.1:8000", timeout: float = 120.0) -> None:
        self.url, self.timeout = url.rstrip("/"), timeout

    def _call(self, method: str, path: str, body: dict | None = None) -> dict:
        data = None if body is None else json.dumps(body).encode()
        request = urllib.request.Request(
            self.url + path, data=data, method=method, headers={"Content-Type": "application/json"}
        )
        try:
            with urllib.request.urlopen(request, timeout=self.timeout) as response:
                return json.loads(response.read())
        except urllib.error.HTTPError as exc:
            try:
                message = json.loads(exc.read()).get("error", exc.reason)
            except (json.JSONDecodeError, AttributeError):
                message = str(exc.reason)
            raise ServiceError(exc.code, message) from None

    def health(self) -> dict:
        """``GET /health``."""
        return self._call("GET", "/health")

    @staticmethod
    def request_body(
        model: str,
        task: str,
        camera_to_base: np.ndarray,
        depth: np.ndarray | None = None,
        intrinsics: dict | None = None,
        depth_scale: float = 0.001,
        cloud: np.ndarray | None = None,
        workspace: dict | None = None,
        approach_distance: float | None = None,
        **fields,
    ) -> dict:
        """The ``POST /plan`` body (e.g. to save as ``request.json`` for ``curl -d @request.json``): a
        depth image goes as a base64 16-bit PNG."""
        body: dict = {"model": model, "task": task, "camera_to_base": np.asarray(camera_to_base).tolist(), **fields}
        if depth is not None:
            body.update(depth_png=encode_depth_png(depth), intrinsics=intrinsics, depth_scale=depth_scale)
        if cloud is not None:
            body["cloud"] = np.asarray(cloud).tolist()
        if workspace is not None:
            body["workspace"] = workspace
        if approach_distance is not None:
            body["approach_distance"] = approach_distance
        return body

    def plan(self, model: str, task: str, camera_to_base: np.ndarray, **inputs) -> dict:
        """``POST /plan`` with the body of ``request_body(model, task, camera_to_base, **inputs)``: a
        depth image with ``intrinsics``, or a camera-frame ``cloud``; returns the answer (``status``
        "ok" or "refused"); raises ``ServiceError`` on 4xx/5xx."""
        return self._call("POST", "/plan", self.request_body(model, task, camera_to_base, **inputs))
