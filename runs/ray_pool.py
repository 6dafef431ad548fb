"""RayPool: a job's worker graphs on a Ray cluster (`craft collect --ray`, `craft eval --ray`).

The head (where craft runs) holds one queue of scene seeds, a Ray actor pinned to the head
node. Long-lived worker actors, N per node, each own one worker graph: the launcher of the
local pool, on a ROS domain leased on the actor's own node, with localhost-only discovery, so
DDS never crosses machines. The graph's task manager (or evaluator) asks the actor for every
scene (/craft/seed_queue), and the actor asks the queue: fast and slow nodes balance. Inside
the actor the graph runs in `run_graphs`, the loop the local pool runs, with the one restart
policy (runs.restarts).

Bags go to one output directory that every node sees (NFS, say). Episode ids come from seeds,
and the queue hands out seeds in order, replacing a scene without an episode by the next
seed, so a run yields the first N collectable seeds however it is spread. A worker (or node)
that dies loses only its scene: the head puts its seed back in the queue and it runs
elsewhere as a new attempt (`.aN`); the interrupted bag is kept and marked incomplete.
`episodes.jsonl` (one line per closed bag) is written by the queue on the head, summary.json by
the head.
"""

from __future__ import annotations

import contextlib
import io
import json
import logging
import os
import signal
import sys
import threading
import time
from collections import Counter
from dataclasses import dataclass, replace
from typing import Any, TextIO

from craft_ros.errors import ConfigError
from launch_py.domains import ros_environment
from launch_py.launcher import ExitReason, Launcher
from runs.errors import RunError
from runs.pool import STOP_SIGNALS, Graph, Job, PoolRun, mark_unfinished, run_graphs
from runs.progress import ProgressLine, complete, say
from runs.queue import Answer, Lease, QueueState, SeedQueue
from runs.restarts import MAX_RESTARTS, Cause, Restart, RestartPolicy

RAY_MISSING = ("--ray needs Ray, an optional extra: pip install 'craft-ros[ray]' "
               "(or pip install 'ray[default]')")
WAIT_FOR_SEED_S = 20.0  # a worker with nothing to do asks again this often (others may fail)
STOP_GRACE_S = 30.0  # after a stop, how long actors get to shut their graphs down


@dataclass(frozen=True)
class RayTarget:
    """Which Ray cluster: an address, "auto" (the one the environment names) or None (start a
    local one); actors per node (None: one per CPU of the node)."""

    address: str | None = None
    workers_per_node: int | None = None

    def __post_init__(self) -> None:
        if self.workers_per_node is not None and not 1 <= self.workers_per_node <= 16:
            raise ConfigError(f"--workers-per-node must be in 1..16, got {self.workers_per_node}")


# Ray's one-machine mode: every node on 127.0.0.1 (set before ray is imported; a local
# cluster needs no other address).
LOCAL_ONLY_ENV = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"


def require_ray(local_only: bool = False) -> Any:
    """The ray module; ConfigError saying how to install it otherwise. local_only: a local
    cluster is to be started, on loopback only."""
    if local_only:
        os.environ.setdefault(LOCAL_ONLY_ENV, "0")
        os.environ.setdefault("RAY_raylet_start_wait_time_s", "120")  # 30 s: a loaded machine
    try:
        import ray
    except ImportError:
        raise ConfigError(RAY_MISSING) from None
    return ray


def connect(target: RayTarget) -> Any:
    """Join (or start) the cluster; the ray module."""
    ray = require_ray()
    quiet: dict[str, Any] = {"log_to_driver": False, "logging_level": logging.ERROR}
    try:
        if target.address is None:
            ray.init(address="local", include_dashboard=False, **quiet)
        else:
            ray.init(address=target.address, **quiet)
    except (ConnectionError, RuntimeError, ValueError) as e:
        first = (str(e).strip().splitlines() or [type(e).__name__])[0]
        raise ConfigError(f"cannot join the Ray cluster at {target.address}: {first}") from None
    return ray


# --- the workers (N actors per node) ----------------------------------------------------------


class QueuedLauncher(Launcher):
    """A worker graph whose task side asks the actor's SeedServer for its scenes."""

    def __init__(self, description: Any, log_dir: Any, worker: GraphWorker) -> None:
        super().__init__(description, log_dir=log_dir)
        self.worker = worker
        self.server: Any = None

    def start(self) -> QueuedLauncher:
        from nodes.seed_queue import SeedServer

        super().start()
        self.server = SeedServer(self.domain_id, self.worker.next_lease)
        return self

    def shutdown(self, grace: float = 5.0) -> dict[str, int]:
        if self.server is not None:
            self.server.close()
            self.server = None
        return super().shutdown(grace)


class _QueuedRestarts:
    """The restart policy for one Ray worker: a node that dies restarts the graph; its scene
    goes back in the queue (and runs again, here or elsewhere, as a new attempt)."""

    def __init__(self, worker: GraphWorker, policy: RestartPolicy) -> None:
        self.worker = worker
        self.policy = policy

    def on_exit(self, w: int, launcher: Graph, reason: ExitReason) -> Graph | None:
        failure = launcher.failure
        if reason is not ExitReason.NODE_FAILED or failure is None:
            return None
        worker = self.worker
        worker.release()
        cause = Cause.of(failure)
        mark_unfinished(worker.job.out, launcher, cause.why, sole_writer=False)  # others write
        n = self.policy.failed(worker.index, f"Ray worker {worker.name}", failure,
                               worker.completed)
        say(sys.stderr, f"node {cause.node} of Ray worker {worker.name} {cause.what}; "
                        f"restarting the graph ({n}/{self.policy.max_in_a_row})")
        return worker.new_launcher().start()


class GraphWorker:
    """A Ray actor owning one worker graph on its node (see the module doc)."""

    def __init__(self, job: Job, index: int, node: str, queue: Any, max_restarts: int) -> None:
        self.job = job
        self.index = index
        self.node = node
        self.name = f"{index}@{node}"
        self.queue = queue
        self.max_restarts = max_restarts
        self.completed = 0
        self.stop = threading.Event()

    def new_launcher(self) -> Launcher:
        """A fresh graph (its log next to the bags)."""
        return QueuedLauncher(self.job.queued_graph(self.name),
                              self.job.out / "logs" / f"ray-{self.name}", self)

    def next_lease(self) -> tuple[bool, str]:
        """For the SeedServer: (True, '{"seed", "attempt"}'), (True, "{}") = ask again, or
        (False, reason) = no more."""
        import ray

        deadline = time.monotonic() + WAIT_FOR_SEED_S
        while not self.stop.is_set():
            lease: Lease = ray.get(self.queue.ask.remote(self.index, self.node))
            self.completed += int(lease.complete)
            if lease.answer is Answer.RUN:
                return True, json.dumps({"seed": lease.seed, "attempt": lease.attempt})
            if lease.answer is Answer.DONE:
                return False, "no more scenes"
            if time.monotonic() > deadline:
                return True, "{}"
            self.stop.wait(0.5)
        return False, "stopped"

    def release(self) -> None:
        """Give the current scene back to the queue."""
        import ray

        ray.get(self.queue.release.remote(self.index))

    def run(self) -> WorkerEnd:
        """Run the graph until the queue is done (or stopped)."""
        import ray

        os.environ.update(ros_environment(None, os.environ))  # localhost-only discovery
        ended = threading.Event()

        def watch() -> None:  # the head stops everyone through the queue
            while not ended.is_set():
                with contextlib.suppress(Exception):
                    if ray.get(self.queue.is_stopped.remote()):
                        self.stop.set()
                ended.wait(1.0)

        threading.Thread(target=watch, name="stop-watch", daemon=True).start()
        supervisor = _QueuedRestarts(self, RestartPolicy(self.max_restarts))
        error, reason = "", ExitReason.NODE_FAILED
        try:
            reason = run_graphs([self.new_launcher()], io.StringIO(), supervisor=supervisor,
                                stop=self.stop)[0]
        except RunError as e:
            error = str(e)
        finally:
            ended.set()
            with contextlib.suppress(Exception):
                self.release()
        return WorkerEnd(reason, error, tuple(replace(r, worker=self.index)
                                              for r in supervisor.policy.restarts))


@dataclass(frozen=True)
class WorkerEnd:
    """How a worker actor's run ended: its graph's exit, the error that stopped it, restarts."""

    exit: ExitReason
    error: str = ""
    restarts: tuple[Restart, ...] = ()


# --- the head ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class Slot:
    """Room for one worker actor on a node."""

    node_id: str
    label: str
    cpus: float


def worker_slots(ray: Any, per_node: int | None) -> list[Slot]:
    """Actor slots over the alive nodes, the head's first, interleaved across nodes."""
    head = ray.get_runtime_context().get_node_id()
    nodes = sorted((n for n in ray.nodes() if n.get("Alive")),
                   key=lambda n: (n["NodeID"] != head, n["NodeID"]))
    per: list[list[Slot]] = []
    for n in nodes:
        cpus = float(n.get("Resources", {}).get("CPU", 0.0))
        k = per_node or int(cpus)
        if k < 1:
            continue
        label = f"{n.get('NodeManagerHostname', 'node')}-{n['NodeID'][:6]}"
        per.append([Slot(n["NodeID"], label, min(1.0, cpus / k))] * k)
    slots: list[Slot] = []
    for i in range(max((len(p) for p in per), default=0)):
        slots += [p[i] for p in per if i < len(p)]
    return slots


@dataclass(frozen=True)
class RayPool:
    """Worker actors on a Ray cluster, fed by one queue of seeds on the head."""

    target: RayTarget = RayTarget()
    max_restarts: int = MAX_RESTARTS

    def __post_init__(self) -> None:
        RestartPolicy(self.max_restarts)  # validates

    def run(self, job: Job, echo: TextIO) -> PoolRun:
        plan = job.queue_plan()
        if plan.need <= 0:
            return PoolRun()
        ray = connect(self.target)
        from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

        run = PoolRun()
        t0 = time.monotonic()
        try:
            slots = worker_slots(ray, self.target.workers_per_node)
            if not slots:
                raise ConfigError("the Ray cluster has no node with a CPU for a worker "
                                  "(or give --workers-per-node)")
            head = ray.get_runtime_context().get_node_id()
            queue = ray.remote(SeedQueue).options(
                num_cpus=0, scheduling_strategy=NodeAffinitySchedulingStrategy(head, soft=False),
            ).remote(plan)
            slots = slots[:max(1, min(len(slots), plan.need))]
            actor = ray.remote(GraphWorker)
            workers = [actor.options(
                num_cpus=s.cpus, max_restarts=0,
                scheduling_strategy=NodeAffinitySchedulingStrategy(s.node_id, soft=False),
            ).remote(job, i, s.label, queue, self.max_restarts) for i, s in enumerate(slots)]
            nodes = Counter(s.label for s in slots)
            say(echo, f"{job.title()} on a Ray cluster: {len(workers)} worker(s) on "
                      f"{len(nodes)} node(s) ({', '.join(f'{n} x{k}' for n, k in nodes.items())})"
                      f" into {plan.out}")
            t0 = time.monotonic()
            _drive(ray, run, queue, workers, slots, job, echo)
            run.wall_s = time.monotonic() - t0  # without leaving the cluster
        finally:
            with contextlib.suppress(Exception):
                ray.shutdown()
        return run


def _drive(ray: Any, run: PoolRun, queue: Any, workers: list[Any], slots: list[Slot],
           job: Job, echo: TextIO) -> None:
    stop = threading.Event()
    main = threading.current_thread() is threading.main_thread()
    previous = {s: signal.signal(s, lambda *_: stop.set()) for s in STOP_SIGNALS} if main else {}
    futures = {w.run.remote(): i for i, w in enumerate(workers)}
    lost: list[str] = []
    state: QueueState | None = None
    progress = ProgressLine(echo, job.total(), before=len(complete(job.rows())))

    def ended(i: int, end: WorkerEnd) -> None:
        run.exits[i] = end.exit
        run.restarts += end.restarts
        if end.error and not run.stopped:
            run.stopped = end.error
            queue.stop.remote()

    try:
        while futures and not stop.is_set():
            ready, _ = ray.wait(list(futures), num_returns=len(futures), timeout=0.5)
            for ref in ready:
                i = futures.pop(ref)
                try:
                    ended(i, ray.get(ref))
                except ray.exceptions.RayActorError as e:  # the actor or its node died
                    queue.release.remote(i)
                    lost.append(slots[i].label)
                    say(echo, f"\nRay worker {i}@{slots[i].label} was lost "
                              f"({type(e).__name__}); its scene goes back in the queue")
                except ray.exceptions.RayError as e:  # a bug in the worker: stop, say which
                    last_line = (str(e).strip().splitlines() or [type(e).__name__])[-1]
                    ended(i, WorkerEnd(ExitReason.NODE_FAILED,
                                       f"Ray worker {i}@{slots[i].label} failed: {last_line}"))
            with contextlib.suppress(Exception):
                state = ray.get(queue.state.remote(), timeout=10)
            with contextlib.suppress(OSError, ValueError):
                progress.show(job.rows(), suffix=_node_rates(state, progress.t0))
    finally:
        if futures:  # Ctrl-C or an error: every actor stops its graph, finished bags stay
            with contextlib.suppress(Exception):
                ray.get(queue.stop.remote(), timeout=10)
            with contextlib.suppress(Exception):
                ray.wait(list(futures), num_returns=len(futures), timeout=STOP_GRACE_S)
            for ref, i in futures.items():
                with contextlib.suppress(Exception):
                    end: WorkerEnd = ray.get(ref, timeout=0)
                    run.exits[i] = end.exit
                    run.restarts += end.restarts
                    continue
                run.exits.setdefault(i, ExitReason.INTERRUPTED)
                with contextlib.suppress(Exception):
                    ray.kill(workers[i])
        for s, h in previous.items():
            signal.signal(s, h)
        say(echo, "")
    with contextlib.suppress(Exception):
        state = ray.get(queue.state.remote(), timeout=10)
    if state is not None and not (run.stopped or state.finished or stop.is_set()):
        run.stopped = (f"every Ray worker ended with {state.need - state.done} of "
                       f"{state.need} scenes left (see the logs under {job.out / 'logs'})")
    wall = max(1e-9, time.monotonic() - progress.t0)
    per_node = state.per_node if state else {}
    run.totals = {"workers": len(workers), "ray": {
        "nodes": {n: {"episodes": k, "per_minute": round(k / (wall / 60), 3)}
                  for n, k in sorted(per_node.items())},
        "lost_workers": lost, "requeued": state.requeued if state else 0,
        "skipped_scenes": state.skipped if state else 0}}


def _node_rates(state: QueueState | None, t0: float) -> str:
    minutes = max(1e-9, (time.monotonic() - t0) / 60)
    per = state.per_node if state else {}
    if not per:
        return ""
    return "; " + ", ".join(f"{n} {k / minutes:.1f}/min" for n, k in sorted(per.items()))
