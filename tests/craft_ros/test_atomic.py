"""The atomic writer: all or nothing, temporaries cleaned up."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from craft_ros.atomic import (
    stale_temporaries,
    temporary_for,
    write_atomic,
    write_json_atomic,
    write_text_atomic,
)


def test_round_trip_and_replace(tmp_path: Path) -> None:
    p = tmp_path / "a.json"
    write_json_atomic(p, {"b": 1, "a": [1, 2]})
    assert json.loads(p.read_text()) == {"a": [1, 2], "b": 1}
    write_text_atomic(p, "new\n")
    assert p.read_text() == "new\n"
    assert list(stale_temporaries(tmp_path)) == []


def test_failed_write_keeps_old_file_and_removes_temporary(tmp_path: Path) -> None:
    p = tmp_path / "summary.json"
    p.write_text("old")

    def fail(f: object) -> None:
        f.write(b"half")  # type: ignore[attr-defined]
        raise OSError(28, "No space left on device")

    with pytest.raises(OSError, match="No space left"):
        write_atomic(p, fail)
    assert p.read_text() == "old"
    assert not temporary_for(p).exists()


def test_stale_temporaries_found(tmp_path: Path) -> None:
    (tmp_path / ".summary.json.tmp-123").write_text("x")
    (tmp_path / "summary.json").write_text("y")
    assert [q.name for q in stale_temporaries(tmp_path)] == [".summary.json.tmp-123"]
    assert list(stale_temporaries(tmp_path / "missing")) == []
