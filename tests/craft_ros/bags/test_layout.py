"""The recorder's output directory: made, checked, and left by no dead writer RECORDING."""

from __future__ import annotations

import socket
from pathlib import Path

import pytest

from craft_ros.bags.layout import (
    SHUT_DOWN,
    explain_interruption,
    open_out_dir,
    read_sidecar,
    write_sidecar,
)
from craft_ros.episode import BagStatus, EpisodeSummary
from craft_ros.errors import ConfigError
from craft_ros.types import EpisodeKind, Split


def test_the_output_directory_is_made_and_resolved(tmp_path):
    path, warnings = open_out_dir(str(tmp_path / "a" / ".." / "bags"))
    assert path == (tmp_path / "bags").resolve()
    assert path.is_dir()
    assert warnings == []


def test_a_file_in_the_way_is_a_one_line_config_error(tmp_path):
    (tmp_path / "bags").write_text("not a directory")
    with pytest.raises(ConfigError, match=r"^cannot create out_dir .*bags: ") as info:
        open_out_dir(str(tmp_path / "bags"))
    assert "\n" not in str(info.value)


def _bag(root, name: str, status: BagStatus, **info) -> Path:
    bag = root / name
    bag.mkdir()
    summary = EpisodeSummary(name, EpisodeKind.FULL, 1, Split.TRAIN, "red_cube", "pick it",
                             status=status, info={"host": socket.gethostname(), **info})
    write_sidecar(bag, summary)
    return bag


def test_a_stopped_graphs_reason_reaches_only_the_bags_its_recorder_left(tmp_path):
    gone = 2**22 + 12345  # no such pid here
    shut = _bag(tmp_path, "shut", BagStatus.INCOMPLETE, recorder_pid=gone, interrupted=SHUT_DOWN)
    left = _bag(tmp_path, "left", BagStatus.RECORDING, recorder_pid=gone)
    holed = _bag(tmp_path, "holed", BagStatus.INCOMPLETE, recorder_pid=gone,
                 interrupted="data missing: /clock: hole")
    other = _bag(tmp_path, "other", BagStatus.RECORDING, recorder_pid=gone + 1)
    done = _bag(tmp_path, "done", BagStatus.COMPLETE, recorder_pid=gone)
    why = "graph restarted: node recorder stalled"
    assert explain_interruption(shut, gone, why).info["interrupted"] == f"{why} ({SHUT_DOWN})"
    marked = explain_interruption(left, gone, why)
    assert (marked.status, marked.info["interrupted"]) == (BagStatus.INCOMPLETE, why)
    assert read_sidecar(left) == marked
    for bag in (holed, other, done):
        assert explain_interruption(bag, gone, why) is None
    assert read_sidecar(holed).info["interrupted"] == "data missing: /clock: hole"
    assert explain_interruption(tmp_path / "nothing", gone, why) is None
