"""One writer of ``docs/benchmarks.md``: each benchmark script owns one ``## title`` section.

A script run with ``--markdown`` calls :func:`update_section` with its table and notes; the
section is replaced in place (or appended), the other scripts' sections are kept, and the file
is written atomically, so a rerun refreshes the measurements instead of someone retyping them.
"""

from __future__ import annotations

import datetime
import os
import platform
import re
from pathlib import Path

from youbot_env.core.atomic import atomic_write_text

DOCS = Path(__file__).resolve().parents[1] / "docs" / "benchmarks.md"
HEADER = "# Benchmarks\n\nWritten by the `benchmarks/` scripts (`--markdown`); a rerun refreshes a section.\n"


def machine() -> str:
    """One line naming the date, the Python and the machine a measurement was taken on."""
    load = " / ".join(f"{x:.1f}" for x in os.getloadavg())
    return f"{datetime.date.today()}, Python {platform.python_version()}, {os.cpu_count()} cores, load {load}"


def update_section(title: str, body: str, path: Path = DOCS) -> Path:
    """Replace (or append) the section ``## title`` of ``path`` with ``body``.

    Args:
        title: the section heading, without the ``## ``; one per script.
        body: Markdown text of the section (the command, the table, the notes).
        path: the Markdown file, ``docs/benchmarks.md`` by default.

    Returns:
        The path written.
    """
    text = path.read_text() if path.exists() else HEADER
    section = f"## {title}\n\n{body.strip()}\n"
    pattern = re.compile(rf"^## {re.escape(title)}\n.*?(?=^## |\Z)", re.S | re.M)
    if pattern.search(text):
        text = pattern.sub(lambda _: section + "\n", text, count=1).rstrip() + "\n"
    else:
        text = text.rstrip() + "\n\n" + section
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, text)
    return path
