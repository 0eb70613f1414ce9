"""Writing a benchmark's figures: the JSON, a Markdown page with the command that made them, a PNG."""

from __future__ import annotations

import json
from pathlib import Path

__all__ = ["write_report"]


def write_report(
    out: Path, stem: str, data: dict, title: str, command: str, table: str, figure=None, echo: bool = True
) -> None:
    """``out/stem.json`` (``data``), ``out/stem.md`` (title, command, table) and ``out/stem.png``
    (``figure``, a matplotlib figure, when given); prints the table (``echo``)."""
    out.mkdir(parents=True, exist_ok=True)
    if figure is not None:
        figure.savefig(out / f"{stem}.png", dpi=110)
    (out / f"{stem}.json").write_text(json.dumps(data, indent=1))
    (out / f"{stem}.md").write_text(f"# {title}\n\n`{command}`\n\n{table}\n")
    if echo:
        print(table)
