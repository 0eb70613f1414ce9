"""Reading a user's JSON input file with errors that name it (tasks, demonstrations, intrinsics)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from catgrasp_jax.errors import CatgraspFileNotFoundError, CatgraspInputError

__all__ = ["read_json"]


def read_json(path: str | Path, what: str) -> Any:
    """The parsed contents of the JSON file ``path``, a ``what`` file ("task", "intrinsics", ...).

    Raises:
      CatgraspFileNotFoundError: no such file. CatgraspInputError: not valid JSON (with the parser's reason).
    """
    path = Path(path)
    if not path.exists():
        raise CatgraspFileNotFoundError(f"{what} file {path} does not exist")
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise CatgraspInputError(f"{path}: not valid JSON ({exc})") from exc
