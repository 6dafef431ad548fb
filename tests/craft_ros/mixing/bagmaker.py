"""Record small real episode bags with the sim + recorder graph and the scripted task side."""

from __future__ import annotations

import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from launch_py.description import LaunchDescription
from launch_py.launcher import Launcher
from tests.conftest import Probe, TaskSide


@contextmanager
def running(desc: LaunchDescription, log_dir: Path) -> Iterator[TaskSide]:
    """A graph with a scripted task side; shut down afterwards."""
    launcher = Launcher(desc, log_dir=log_dir).start()
    probe = None
    try:
        probe = Probe(launcher.domain_id, name="mixprobe")
        yield TaskSide(probe)
    finally:
        if probe is not None:
            probe.close()
        launcher.shutdown(grace=3.0)


def move_bags(src: Path, dst: Path, names: list[str]) -> list[Path]:
    """Move recorded bag directories into dst (bags are self-contained)."""
    dst.mkdir(parents=True, exist_ok=True)
    out = []
    for name in names:
        shutil.move(str(src / name), str(dst / name))
        out.append(dst / name)
    return out
