"""The MIX directory's manifest.json: reading, writing and the checksums it records."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

from craft_ros.errors import CraftError

MANIFEST = "manifest.json"
FORMAT = "craft-mix/1"


class MixError(CraftError):
    """A mixture cannot be made or read; nothing was written."""


def sha256_file(path: Path, block: int = 1 << 20) -> str:
    """Hex sha256 of a file, read in blocks."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while chunk := f.read(block):
            h.update(chunk)
    return h.hexdigest()


def read_manifest(mix_dir: Path) -> dict[str, Any]:
    """The manifest of a MIX directory; MixError naming the problem."""
    path = Path(mix_dir) / MANIFEST
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise MixError(f"{mix_dir}: no {MANIFEST} (not a mix directory)") from None
    except (OSError, json.JSONDecodeError) as e:
        raise MixError(f"{path}: unreadable: {e}") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise MixError(f"{path}: not a {FORMAT} manifest")
    return data
