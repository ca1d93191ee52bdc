"""Run files written whole or not at all: a crash never leaves half a design.json or report.json."""

from __future__ import annotations

import json
import os
from pathlib import Path


def write_text(path: Path, text: str) -> None:
    """Write through a temporary file and rename it into place; an OSError names the file."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        tmp.write_text(text)
        os.replace(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise OSError(exc.errno, exc.strerror, str(path)) from exc


def write_json(path: Path, doc: dict) -> None:
    """A JSON document, indented, atomically (see :func:`write_text`)."""
    write_text(path, json.dumps(doc, indent=2) + "\n")
