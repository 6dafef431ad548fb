"""The one atomic writer: a temporary file beside the target, fsync, rename.

Readers never see half a file; a failed write (a full disk, say) leaves the old file, if any,
untouched and removes its temporary. Temporaries are named `.NAME.tmp-PID` so a later run can
recognise and remove stale ones (`stale_temporaries`).
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO, Any

TMP_MARK = ".tmp-"


def temporary_for(path: Path) -> Path:
    """The temporary a write of `path` goes through."""
    return path.with_name(f".{path.name}{TMP_MARK}{os.getpid()}")


def write_atomic(path: Path | str, write: Callable[[IO[bytes]], object]) -> Path:
    """Write `path` through `write(file)` on a temporary, fsync it and rename it into place.

    Any exception (OSError for a full disk) propagates after the temporary is removed.
    """
    path = Path(path)
    tmp = temporary_for(path)
    try:
        with open(tmp, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def write_bytes_atomic(path: Path | str, data: bytes) -> Path:
    """Atomic `Path.write_bytes`."""
    return write_atomic(path, lambda f: f.write(data))


def write_text_atomic(path: Path | str, text: str) -> Path:
    """Atomic `Path.write_text` (UTF-8)."""
    return write_bytes_atomic(path, text.encode())


def dump_json(payload: Any) -> str:
    """Human-readable, key-sorted JSON with a final newline (every JSON file craft writes)."""
    return json.dumps(payload, indent=2, sort_keys=True) + "\n"


def write_json_atomic(path: Path | str, payload: Any) -> Path:
    """Atomic JSON file (dump_json form)."""
    return write_text_atomic(path, dump_json(payload))


def append_line(path: Path | str, line: str) -> None:
    """Append one line durably (fsync): a JSON-lines log whose lines survive a crash; a
    reader skips a torn last line."""
    with open(path, "a") as f:
        f.write(line + "\n")
        f.flush()
        os.fsync(f.fileno())


def stale_temporaries(directory: Path | str) -> Iterator[Path]:
    """Temporaries left in `directory` by interrupted atomic writes (not recursive)."""
    d = Path(directory)
    if not d.is_dir():
        return iter(())
    return (p for p in d.iterdir() if p.name.startswith(".") and TMP_MARK in p.name)
