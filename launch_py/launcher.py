"""Run a LaunchDescription: each node its own process, monitored, shut down cleanly.

A node that exits on its own is reported with its last log lines; its OnExit policy then
restarts it or shuts the graph down. SIGINT/SIGTERM to the launcher forward SIGINT to every
node, then escalate to SIGTERM and SIGKILL for nodes that do not stop in time. If the launcher
itself dies (even by SIGKILL), every node leaves on its own: nodes.common.watch_parent reads
the launcher's pid from CRAFT_PARENT_PID. Start graphs from the main thread: the kernel's
parent-death signal follows the thread that spawned the node.
"""

from __future__ import annotations

import collections
import contextlib
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from enum import Enum
from pathlib import Path
from types import FrameType
from typing import IO, TextIO

from craft_ros.errors import NodeExit
from launch_py.description import LaunchDescription, NodeSpec, OnExit
from launch_py.domains import DomainLease, graph_environment, lease_domain
from launch_py.errors import LaunchError
from launch_py.params import resolve_parameters, write_parameter_file

TAIL_LINES = 20
PARENT_PID_ENV = "CRAFT_PARENT_PID"  # read by nodes.common.watch_parent


class ExitReason(int, Enum):
    """Exit status of a launch, as `craft launch` returns it."""

    CLEAN = 0  # stopped by request, every node exited cleanly
    NODE_FAILED = 1  # a node died and its policy shut the graph down
    CONFIG = 2  # bad parameters or description: nothing ran (or a node refused its config)
    INTERRUPTED = 130  # stopped by SIGINT/SIGTERM (same as CLEAN for a clean stop)


@dataclass(frozen=True)
class NodeFailure:
    """The node whose exit ended the graph: its name, exit code and last output line."""

    node: str
    code: int
    last_line: str


@dataclass
class NodeProcess:
    """A running (or finished) node process and its recent output."""

    spec: NodeSpec
    popen: subprocess.Popen[str]
    log_path: Path
    tail: collections.deque[str]
    restarts: int = 0
    reader: threading.Thread | None = None

    @property
    def returncode(self) -> int | None:
        """Exit code, or None while running."""
        return self.popen.poll()


def node_command(spec: NodeSpec, params_file: Path) -> list[str]:
    """The command line of one node process."""
    cmd = [sys.executable, "-m", spec.module, "--ros-args", "-r", f"__node:={spec.name}"]
    if spec.namespace.strip("/"):
        cmd += ["-r", f"__ns:=/{spec.namespace.strip('/')}"]
    cmd += ["--params-file", str(params_file)]
    for src, dst in spec.remappings:
        cmd += ["-r", f"{src}:={dst}"]
    return cmd


class Launcher:
    """Starts, watches and stops the nodes of one graph on its own ROS domain."""

    def __init__(self, description: LaunchDescription, domain_id: int | None = None,
                 log_dir: Path | None = None, echo: TextIO | None = None) -> None:
        self.description = description
        self._requested_domain = domain_id
        self._lease: DomainLease | None = None
        self.log_dir = Path(log_dir) if log_dir else Path(tempfile.mkdtemp(prefix="craft-launch-"))
        self.echo = echo
        self.processes: dict[str, NodeProcess] = {}
        self.events: list[str] = []
        self.failure: NodeFailure | None = None
        self._stopping = False
        self._params: dict[str, Path] = {}
        # Resolve every node's parameters before starting anything: a bad file starts nothing.
        self.log_dir.mkdir(parents=True, exist_ok=True)
        for spec in description.nodes:
            params = resolve_parameters(spec)
            self._params[spec.name] = write_parameter_file(
                spec, params, self.log_dir / f"{spec.name}.params.yaml")

    def pid(self, node: str) -> int | None:
        """The process id of a started node (None if the graph has no such node)."""
        proc = self.processes.get(node)
        return None if proc is None else proc.popen.pid

    @property
    def domain_id(self) -> int:
        """The graph's ROS_DOMAIN_ID (known once started)."""
        if self._lease is None:
            raise LaunchError("graph is not started")
        return self._lease.domain_id

    def start(self) -> Launcher:
        """Lease a domain and start every node."""
        self._lease = lease_domain(self._requested_domain)
        for spec in self.description.nodes:
            self.processes[spec.name] = self._spawn(spec)
        self._report(f"graph {self.description.name!r} started on ROS_DOMAIN_ID="
                     f"{self.domain_id} ({len(self.processes)} nodes, logs in {self.log_dir})")
        return self

    def _spawn(self, spec: NodeSpec, restarts: int = 0) -> NodeProcess:
        log_path = self.log_dir / f"{spec.name}.log"
        popen = subprocess.Popen(
            node_command(spec, self._params[spec.name]),
            env={**graph_environment(self.domain_id), PARENT_PID_ENV: str(os.getpid())},
            stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
            text=True, bufsize=1, start_new_session=True)
        proc = NodeProcess(spec, popen, log_path, collections.deque(maxlen=TAIL_LINES), restarts)
        proc.reader = threading.Thread(target=self._pump, args=(proc,), daemon=True)
        proc.reader.start()
        return proc

    def _pump(self, proc: NodeProcess) -> None:
        assert proc.popen.stdout is not None
        log: IO[str] | None = None
        with contextlib.suppress(OSError):
            log = open(proc.log_path, "a")  # noqa: SIM115 - closed below
        for line in proc.popen.stdout:  # drained to the end even when the log cannot be written
            line = line.rstrip("\n")
            if not line or line.startswith(("pybullet build time", "argv[0]")):
                continue
            proc.tail.append(line)
            if log is not None:
                try:
                    log.write(line + "\n")
                    log.flush()
                except OSError:  # a full disk: keep the tail in memory only
                    _close(log)
                    log = None
            if self.echo is not None:
                with contextlib.suppress(OSError):  # a closed terminal
                    print(f"[{proc.spec.name}] {line}", file=self.echo, flush=True)
        _close(log)

    def _report(self, message: str) -> None:
        self.events.append(message)
        if self.echo is not None:
            with contextlib.suppress(OSError):
                print(f"[launch] {message}", file=self.echo, flush=True)

    def poll(self) -> ExitReason | None:
        """Handle nodes that exited; an ExitReason when the graph must stop, else None."""
        for name, proc in list(self.processes.items()):
            code = proc.returncode
            if code is None or self._stopping:
                continue
            if proc.reader is not None:
                proc.reader.join(timeout=1.0)
            tail = "\n    ".join(list(proc.tail)[-8:]) or "(no output)"
            self._report(f"node {proc.spec.fqn} ({proc.spec.module}) exited with code {code}; "
                         f"last lines:\n    {tail}")
            policy = proc.spec.on_exit
            restartable = code != NodeExit.CONFIG and proc.restarts < proc.spec.max_restarts
            if policy is OnExit.RESTART and restartable:
                self._report(f"restarting {proc.spec.fqn} "
                             f"({proc.restarts + 1}/{proc.spec.max_restarts})")
                self.processes[name] = self._spawn(proc.spec, proc.restarts + 1)
            elif policy is OnExit.IGNORE:
                del self.processes[name]
            else:
                self.failure = NodeFailure(proc.spec.name, code,
                                           proc.tail[-1] if proc.tail else "")
                if code == NodeExit.CONFIG:
                    return ExitReason.CONFIG
                return ExitReason.CLEAN if code == NodeExit.OK else ExitReason.NODE_FAILED
        return None

    def wait(self, timeout: float | None = None,
             stop: threading.Event | None = None) -> ExitReason | None:
        """Watch the graph until a node's policy ends it, stop is set, or timeout passes.

        Returns how the graph ended (it is shut down then), or None if timeout passed with
        the graph still running.
        """
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            reason = self.poll()
            if reason is not None:
                self.shutdown()
                return reason
            if stop is not None and stop.is_set():
                self.shutdown()
                return ExitReason.INTERRUPTED
            if deadline is not None and time.monotonic() >= deadline:
                return None
            time.sleep(0.05)

    def shutdown(self, grace: float = 5.0) -> dict[str, int]:
        """SIGINT every node, then SIGTERM, then SIGKILL; exit codes by node name."""
        self._stopping = True
        live = [p for p in self.processes.values() if p.returncode is None]
        for sig, wait_s in ((signal.SIGINT, grace), (signal.SIGTERM, 2.0), (signal.SIGKILL, 2.0)):
            for p in live:
                if p.returncode is None:
                    with contextlib.suppress(ProcessLookupError):
                        p.popen.send_signal(sig)
            end = time.monotonic() + wait_s
            while time.monotonic() < end and any(p.returncode is None for p in live):
                time.sleep(0.02)
            stubborn = [p for p in live if p.returncode is None]
            if not stubborn:
                break
            if sig is not signal.SIGKILL:
                self._report(f"{', '.join(p.spec.fqn for p in stubborn)} ignored {sig.name}")
        for p in self.processes.values():
            if p.reader is not None:
                p.reader.join(timeout=1.0)
            _close(p.popen.stdout)
        if self._lease is not None:
            self._lease.release()
        return {n: p.popen.wait() for n, p in self.processes.items()}

    def __enter__(self) -> Launcher:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        if not self._stopping:
            self.shutdown()


def _close(stream: IO[str] | None) -> None:
    if stream is not None:
        with contextlib.suppress(OSError):
            stream.close()


def run_until_signal(launcher: Launcher) -> ExitReason:
    """Start a graph and run it until SIGINT/SIGTERM/SIGHUP or until a node's policy ends it."""
    stop = threading.Event()

    def handler(signum: int, frame: FrameType | None) -> None:
        stop.set()

    stops = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)  # SIGHUP: the terminal closed
    previous = {s: signal.signal(s, handler) for s in stops}
    try:
        launcher.start()
        reason = launcher.wait(stop=stop)
        assert reason is not None  # no timeout: wait returns only once the graph ended
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
    if reason is ExitReason.INTERRUPTED:
        codes = {n: p.popen.returncode for n, p in launcher.processes.items()}
        clean = (NodeExit.OK, -signal.SIGINT, NodeExit.INTERRUPTED)
        bad = {n: c for n, c in codes.items() if c not in clean}
        if bad:
            launcher._report(f"nodes did not exit cleanly: {bad}")
            return ExitReason.NODE_FAILED
        return ExitReason.CLEAN
    return reason
