"""ROS_DOMAIN_ID allocation: every graph on its own domain, never shared on one machine."""

from __future__ import annotations

import fcntl
import os
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import IO

from launch_py.errors import LaunchError

# 0-101 are safe on Linux with default DDS ports; 0 is everybody's default, so skip it.
DOMAIN_RANGE = range(1, 102)
DOMAIN_IDS = range(233)  # every valid ROS_DOMAIN_ID
_LOCK_DIR = Path(tempfile.gettempdir()) / "craft-ros-domains"


class DomainLease:
    """An exclusive claim on a domain id, held until release() (or process exit)."""

    def __init__(self, domain_id: int, handle: IO[str] | None) -> None:
        self.domain_id = domain_id
        self._handle = handle

    def release(self) -> None:
        """Give the domain id back."""
        if self._handle is not None:
            fcntl.flock(self._handle, fcntl.LOCK_UN)
            self._handle.close()
            self._handle = None

    def __enter__(self) -> DomainLease:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


def lease_domain(domain_id: int | None = None) -> DomainLease:
    """Claim a free domain id (or the given one) with a lock file that dies with the process."""
    _LOCK_DIR.mkdir(parents=True, exist_ok=True)
    candidates = [domain_id] if domain_id is not None else list(DOMAIN_RANGE)
    if domain_id is not None and domain_id not in DOMAIN_IDS:
        raise LaunchError(f"domain id {domain_id} out of range 0..232")
    start = os.getpid() % len(candidates)
    for d in candidates[start:] + candidates[:start]:
        handle = open(_LOCK_DIR / f"{d}.lock", "w")  # noqa: SIM115 - held for the lease
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.close()
            continue
        return DomainLease(d, handle)
    if domain_id is not None:
        raise LaunchError(f"domain id {domain_id} is in use by another craft graph")
    raise LaunchError("no free ROS domain id left")


def ros_environment(domain_id: int | None, base: Mapping[str, str]) -> dict[str, str]:
    """The ROS variables of a craft process: the domain (base's when None), and localhost-only
    discovery unless base chose a range."""
    if domain_id is not None and domain_id not in DOMAIN_IDS:
        raise LaunchError(f"domain id {domain_id} out of range 0..232")
    env = {"ROS_AUTOMATIC_DISCOVERY_RANGE": base.get("ROS_AUTOMATIC_DISCOVERY_RANGE",
                                                     "LOCALHOST")}
    if domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(domain_id)
    return env


def graph_environment(domain_id: int, base: dict[str, str] | None = None) -> dict[str, str]:
    """Environment of a graph's processes: its domain, localhost-only discovery."""
    env = dict(os.environ if base is None else base)
    env |= ros_environment(domain_id, env)
    env["PYTHONUNBUFFERED"] = "1"
    env["RCUTILS_COLORIZED_OUTPUT"] = "0"
    return env
