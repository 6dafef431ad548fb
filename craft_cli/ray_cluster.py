"""`craft collect --ray` and `craft eval --ray`: the same worker graphs on a Ray cluster.

The head (where craft runs) holds one queue of scene seeds, a Ray actor pinned to the head
node. Long-lived worker actors, N per node, each own one worker graph: the launcher of the
local pool, on a ROS domain leased on the actor's own node, with localhost-only discovery, so
DDS never crosses machines. The graph's task manager (or evaluator) asks the actor for every
scene (/craft/seed_queue), and the actor asks the queue: fast and slow nodes balance. Inside
the actor the graph runs in `run_workers`, the loop the local pool runs, with the local
pool's restart policy (`Collection.on_exit`).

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
import logging
import os
import signal
import socket
import threading
import time
from collections import Counter, deque
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, TextIO

from craft_cli.collect import (
    STOP_SIGNALS,
    BagState,
    CollectConfig,
    CollectError,
    Collection,
    Restart,
    _complete,
    _episodes,
    _progress,
    run_workers,
    say,
    scan_bags,
    worker_graph,
)
from craft_cli.evaluate import (
    EVAL_SEED_OFFSET,
    RESULTS_DIR,
    EvalConfig,
    eval_worker_graph,
    read_results,
)
from craft_ros.bags.errors import BagError
from craft_ros.bags.layout import WRITER_DIED, append_index, read_sidecar
from craft_ros.episode import BagStatus, episode_id, next_attempt
from craft_ros.errors import ConfigError
from craft_ros.task import TaskManagerConfig, scene_budget
from craft_ros.types import Split
from launch_py.description import LaunchDescription
from launch_py.domains import ros_environment
from launch_py.launcher import ExitReason, Launcher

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


# --- the queue (one actor on the head node) ---------------------------------------------------


@dataclass(frozen=True)
class QueuePlan:
    """What the queue hands out: for a collection, fresh seeds from first_seed on (those in
    skip are done already) until `need` have a complete bag or max_scenes were tried; for an
    evaluation, the trial seeds."""

    out: Path
    split: Split
    need: int
    first_seed: int = 0
    skip: frozenset[int] = frozenset()
    max_scenes: int = 0
    seeds: tuple[int, ...] = ()
    prefix: str = "ep"
    results: Path | None = None  # an evaluation: a trial is done once its row is there


class SeedQueue:
    """The one queue of a run: leases seeds to workers, takes them back from lost ones."""

    def __init__(self, plan: QueuePlan) -> None:
        self.plan = plan
        self.pending: deque[int] = deque(plan.seeds)
        self.fresh = plan.first_seed
        self.scenes = 0
        self.leases: dict[int, tuple[int, int, str]] = {}  # worker -> (seed, attempt, node)
        self.done: dict[int, str] = {}  # seed -> node that finished it
        self.skipped = 0  # scenes that gave no episode (no feasible grasp, discarded)
        self.requeued = 0
        self.stopped = False
        self.indexed = {str(r.get("bag")) for r in _episodes(plan.out)}

    # called by workers
    def ask(self, worker: int, node: str) -> dict[str, Any]:
        """The worker finished its scene (if it had one): its next lease, {"wait": True} or
        {"done": True}; "complete" says whether the finished scene gave an episode."""
        complete = self._finish(worker)
        return {**self._lease(worker, node), "complete": complete}

    def release(self, worker: int) -> None:
        """The worker's graph (or the worker) died: its scene goes back in the queue unless it
        was finished after all."""
        lease = self.leases.pop(worker, None)
        if lease is None:
            return
        seed, attempt, node = lease
        if self._is_done(seed, attempt):
            self.done[seed] = node
        else:
            self.pending.appendleft(seed)
            self.requeued += 1

    def stop(self) -> None:
        """No more leases: every worker's next ask says done."""
        self.stopped = True

    def is_stopped(self) -> bool:
        """Whether stop() was called."""
        return self.stopped

    def state(self) -> dict[str, Any]:
        """Progress: done, per node, in flight, and whether nothing is left to hand out."""
        return {"done": len(self.done), "need": self.plan.need, "skipped": self.skipped,
                "requeued": self.requeued, "per_node": dict(Counter(self.done.values())),
                "in_flight": {str(w): s for w, (s, _, _) in self.leases.items()},
                "finished": self.stopped or self._exhausted()}

    # inside
    def _exhausted(self) -> bool:
        if len(self.done) >= self.plan.need:
            return True
        return not self.pending and not self.leases and self.scenes >= self.plan.max_scenes

    def _finish(self, worker: int) -> bool:
        lease = self.leases.pop(worker, None)
        if lease is None:
            return False
        seed, attempt, node = lease
        if self._is_done(seed, attempt):
            self.done[seed] = node
            return True
        self.skipped += 1
        return False

    def _lease(self, worker: int, node: str) -> dict[str, Any]:
        plan = self.plan
        if self.stopped or len(self.done) >= plan.need:
            return {"done": True}
        if self.pending:
            seed = self.pending.popleft()
        elif (self.scenes < plan.max_scenes
              and len(self.done) + len(self.leases) < plan.need):
            while self.fresh in plan.skip:
                self.fresh += 1
            seed, self.fresh, self.scenes = self.fresh, self.fresh + 1, self.scenes + 1
        elif not self.leases:
            return {"done": True}  # nothing left to try
        else:
            return {"wait": True}  # others may fail and hand their scenes back
        attempt = 0
        if plan.results is None:
            taken = [p.name for p in plan.out.iterdir() if p.is_dir()]
            attempt = next_attempt(plan.prefix, plan.split, seed, taken)
        self.leases[worker] = (seed, attempt, node)
        return {"seed": seed, "attempt": attempt}

    def _is_done(self, seed: int, attempt: int) -> bool:
        """A complete bag of this attempt (or a trial row): index its closed bags once."""
        plan = self.plan
        if plan.results is not None:
            return any(r.get("seed") == seed for r in read_results(plan.results))
        stem = episode_id(plan.prefix, plan.split, seed, attempt)
        complete = False
        for bag in sorted(p for p in plan.out.iterdir()
                          if p.is_dir() and (p.name == stem or p.name.startswith(stem + "_r"))):
            try:
                s = read_sidecar(bag)
            except BagError:
                continue
            closed = s.status in (BagStatus.COMPLETE, BagStatus.DISCARDED)
            if closed and bag.name not in self.indexed:
                append_index(plan.out, bag, s)  # the head writes the index, once per bag
                self.indexed.add(bag.name)
            complete = complete or s.status is BagStatus.COMPLETE
        return complete


# --- the workers (N actors per node) ----------------------------------------------------------


@dataclass(frozen=True)
class CollectJob:
    """What a collection worker runs: the local pool's worker graph, fed by the queue."""

    config: CollectConfig
    max_restarts: int

    def graph(self, worker: GraphWorker) -> LaunchDescription:
        return worker_graph(self.config, 0, 0, BagState(frozenset(), frozenset()), queue=True)

    def supervisor(self, worker: GraphWorker) -> WorkerRestarts | None:
        return WorkerRestarts(worker, self.config, self.max_restarts)

    @property
    def out(self) -> Path:
        return self.config.out


@dataclass(frozen=True)
class EvalJob:
    """What an evaluation worker runs: the local pool's eval graph, fed by the queue."""

    config: EvalConfig
    kind: str
    rate: float
    prefix: str = ""  # bag names of a resumed evaluation's new round

    def graph(self, worker: GraphWorker) -> LaunchDescription:
        results = self.config.out / RESULTS_DIR / f"worker-{worker.name}.jsonl"
        return eval_worker_graph(self.config, self.kind, self.rate, results,
                                 prefix=self.prefix, queue=True)

    def supervisor(self, worker: GraphWorker) -> WorkerRestarts | None:
        return None  # as in the local pool: a node that dies ends the worker (its seed is kept)

    @property
    def out(self) -> Path:
        return self.config.out


class QueuedLauncher(Launcher):
    """A worker graph whose task side asks the actor's SeedServer for its scenes."""

    def __init__(self, description: LaunchDescription, log_dir: Path,
                 worker: GraphWorker) -> None:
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


class WorkerRestarts(Collection):
    """The local pool's restart policy for one Ray worker: a node that dies restarts the graph
    (max_restarts in a row without a finished episode); the scene goes back in the queue."""

    def __init__(self, worker: GraphWorker, config: CollectConfig, max_restarts: int) -> None:
        super().__init__(replace(config, workers=1), BagState(frozenset(), frozenset()),
                         max_restarts)
        self.worker = worker
        self.targets = [2**31]  # the queue says when it is done

    def worker_name(self, w: int) -> str:
        return f"Ray worker {self.worker.name}"

    def recorded_by(self, w: int, bags: BagState) -> int:
        return self.worker.completed

    def scan(self, reason: str = WRITER_DIED) -> BagState:
        return scan_bags(self.config, sole_writer=False, reason=reason)  # others are writing

    def launcher(self, w: int, bags: BagState) -> Launcher:
        return self.worker.new_launcher()

    def on_exit(self, w: int, launcher: Launcher, reason: ExitReason) -> Launcher | None:
        if reason is ExitReason.NODE_FAILED:
            self.worker.release()
        return super().on_exit(w, launcher, reason)


class GraphWorker:
    """A Ray actor owning one worker graph on its node (see the module doc)."""

    def __init__(self, job: CollectJob | EvalJob, index: int, node: str, queue: Any) -> None:
        self.job = job
        self.index = index
        self.node = node
        self.name = f"{index}@{node}"
        self.queue = queue
        self.completed = 0
        self.stop = threading.Event()

    def where(self) -> tuple[str, int]:
        """(host, pid) of the actor."""
        return socket.gethostname(), os.getpid()

    def new_launcher(self) -> Launcher:
        """A fresh graph (its log next to the bags)."""
        return QueuedLauncher(self.job.graph(self), self.job.out / "logs" / f"ray-{self.name}",
                              self)

    def next_lease(self) -> tuple[bool, str]:
        """For the SeedServer: (True, '{"seed", "attempt"}'), (True, "{}") = ask again, or
        (False, reason) = no more."""
        import json

        import ray

        deadline = time.monotonic() + WAIT_FOR_SEED_S
        while not self.stop.is_set():
            answer = ray.get(self.queue.ask.remote(self.index, self.node))
            self.completed += int(answer.get("complete", False))
            if "seed" in answer:
                return True, json.dumps({"seed": answer["seed"], "attempt": answer["attempt"]})
            if answer.get("done"):
                return False, "no more scenes"
            if time.monotonic() > deadline:
                return True, "{}"
            self.stop.wait(0.5)
        return False, "stopped"

    def release(self) -> None:
        """Give the current scene back to the queue."""
        import ray

        ray.get(self.queue.release.remote(self.index))

    def run(self) -> dict[str, Any]:
        """Run the graph until the queue is done (or stopped); exit, restarts, error."""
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
        supervisor = self.job.supervisor(self)
        error, reason = "", ExitReason.NODE_FAILED
        try:
            exits = run_workers([self.new_launcher()], self.job.out, 0, io.StringIO(),
                                supervisor, stop=self.stop)
            reason = exits[0]
        except CollectError as e:
            error = str(e)
        finally:
            ended.set()
            with contextlib.suppress(Exception):
                self.release()
        restarts = [asdict(replace(r, worker=self.index))
                    for r in (supervisor.restarts if supervisor else [])]
        return {"exit": reason.name, "error": error, "restarts": restarts,
                "completed": self.completed}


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


@dataclass
class ClusterRun:
    """One run of worker actors on the cluster, driven from the head."""

    exits: dict[int, ExitReason] = field(default_factory=dict)
    restarts: list[Restart] = field(default_factory=list)
    stopped: str = ""
    t0: float = field(default_factory=time.monotonic)
    totals: dict[str, Any] = field(default_factory=dict)
    ended: float = 0.0  # when the last worker ended (before the cluster is left)

    def excluding_shutdown(self) -> ClusterRun:
        """t0 moved so that now - t0 is the run's wall time, without leaving the cluster."""
        if self.ended:
            self.t0 += time.monotonic() - self.ended
        return self


def drive(target: RayTarget, job: CollectJob | EvalJob, plan: QueuePlan, echo: TextIO,
          what: str, rows: Any) -> ClusterRun:
    """Start the queue and the workers, show progress until the queue is done, Ctrl-C or a
    fatal error; every actor's graph is stopped before this returns."""
    ray = connect(target)
    from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

    run = ClusterRun()
    try:
        slots = worker_slots(ray, target.workers_per_node)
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
        ).remote(job, i, s.label, queue) for i, s in enumerate(slots)]
        nodes = Counter(s.label for s in slots)
        say(echo, f"{what} on a Ray cluster: {len(workers)} worker(s) on {len(nodes)} node(s) "
                  f"({', '.join(f'{n} x{k}' for n, k in nodes.items())}) into {plan.out}")
        run.t0 = time.monotonic()
        _drive(ray, run, queue, workers, slots, plan, echo, rows)
    finally:
        with contextlib.suppress(Exception):
            ray.shutdown()
    return run


def _drive(ray: Any, run: ClusterRun, queue: Any, workers: list[Any], slots: list[Slot],
           plan: QueuePlan, echo: TextIO, rows: Any) -> None:
    stop = threading.Event()
    main = threading.current_thread() is threading.main_thread()
    previous = {s: signal.signal(s, lambda *_: stop.set()) for s in STOP_SIGNALS} if main else {}
    futures = {w.run.remote(): i for i, w in enumerate(workers)}
    lost: list[str] = []
    last: list[str] = []
    state: dict[str, Any] = {}
    before = len(_complete(rows()))  # --resume: what earlier runs finished
    try:
        while futures and not stop.is_set():
            ready, _ = ray.wait(list(futures), num_returns=len(futures), timeout=0.5)
            for ref in ready:
                i = futures.pop(ref)
                try:
                    result = ray.get(ref)
                except ray.exceptions.RayActorError as e:  # the actor or its node died
                    queue.release.remote(i)
                    lost.append(slots[i].label)
                    say(echo, f"\nRay worker {i}@{slots[i].label} was lost "
                              f"({type(e).__name__}); its scene goes back in the queue")
                    continue
                except ray.exceptions.RayError as e:  # a bug in the worker: stop, say which
                    last_line = (str(e).strip().splitlines() or [type(e).__name__])[-1]
                    result = {"exit": ExitReason.NODE_FAILED.name, "restarts": [],
                              "error": f"Ray worker {i}@{slots[i].label} failed: {last_line}"}
                run.exits[i] = ExitReason[result["exit"]]
                run.restarts += [Restart(**r) for r in result["restarts"]]
                if result["error"] and not run.stopped:
                    run.stopped = result["error"]
                    queue.stop.remote()
            with contextlib.suppress(Exception):
                state = ray.get(queue.state.remote(), timeout=10)
            with contextlib.suppress(OSError, ValueError):
                _progress(rows(), plan.need + before, run.t0, echo, last,
                          suffix=_node_rates(state, run.t0), before=before)
    finally:
        if futures:  # Ctrl-C or an error: every actor stops its graph, finished bags stay
            with contextlib.suppress(Exception):
                ray.get(queue.stop.remote(), timeout=10)
            with contextlib.suppress(Exception):
                ray.wait(list(futures), num_returns=len(futures), timeout=STOP_GRACE_S)
            for ref, i in futures.items():
                with contextlib.suppress(Exception):
                    result = ray.get(ref, timeout=0)
                    run.exits[i] = ExitReason[result["exit"]]
                    run.restarts += [Restart(**r) for r in result["restarts"]]
                    continue
                run.exits.setdefault(i, ExitReason.INTERRUPTED)
                with contextlib.suppress(Exception):
                    ray.kill(workers[i])
        for s, h in previous.items():
            signal.signal(s, h)
        say(echo, "")
    with contextlib.suppress(Exception):
        state = ray.get(queue.state.remote(), timeout=10)
    if not run.stopped and state and not state.get("finished") and not stop.is_set():
        run.stopped = (f"every Ray worker ended with {plan.need - state['done']} of "
                       f"{plan.need} scenes left (see the logs under {plan.out / 'logs'})")
    run.ended = time.monotonic()
    wall = max(1e-9, run.ended - run.t0)
    run.totals = {"workers": len(workers), "ray": {
        "nodes": {n: {"episodes": k, "per_minute": round(k / (wall / 60), 3)}
                  for n, k in sorted(state.get("per_node", {}).items())},
        "lost_workers": lost, "requeued": state.get("requeued", 0),
        "skipped_scenes": state.get("skipped", 0)}}


def _node_rates(state: dict[str, Any], t0: float) -> str:
    minutes = max(1e-9, (time.monotonic() - t0) / 60)
    per = state.get("per_node") or {}
    if not per:
        return ""
    return "; " + ", ".join(f"{n} {k / minutes:.1f}/min" for n, k in sorted(per.items()))


def collection_plan(config: CollectConfig, bags: BagState) -> QueuePlan:
    """The queue of `craft collect --ray`: the local pool's scenes and budget (the queue
    counts fresh scenes only, so the done ones come off the budget)."""
    done = len(bags.done_seeds)
    budget = scene_budget(config.episodes, done, TaskManagerConfig.max_scenes_factor) - done
    return QueuePlan(config.out, config.split, config.episodes - done, config.seed,
                     bags.done_seeds, max_scenes=budget)


def collect_on_ray(config: CollectConfig, bags: BagState, max_restarts: int,
                   echo: TextIO) -> ClusterRun:
    """`craft collect --ray`: the queue's seeds, the local pool's worker graph on each actor."""
    target = config.ray
    assert target is not None
    config = replace(config, out=config.out.resolve(),
                     grasp_cache=config.grasp_cache.resolve())
    plan = collection_plan(config, bags)
    if plan.need <= 0:
        return ClusterRun()
    return drive(target, CollectJob(config, max_restarts), plan, echo,
                 f"collecting {config.episodes} {config.mode.value} episodes "
                 f"({len(bags.done_seeds)} done already)",
                 lambda: _episodes(config.out)).excluding_shutdown()


def evaluate_on_ray(config: EvalConfig, kind: str, rate: float, echo: TextIO,
                    prefix: str = "") -> tuple[dict[int, ExitReason], float, dict[str, Any]]:
    """`craft eval --ray`: every trial seed without a result through the queue; exits, t0,
    report extras."""
    target = config.ray
    assert target is not None
    config = replace(config, out=config.out.resolve(), run=config.run.resolve())
    results = config.out / RESULTS_DIR
    done = {r.get("seed") for r in read_results(results)}  # --resume
    seeds = tuple(s for s in (EVAL_SEED_OFFSET + config.seed + i for i in range(config.trials))
                  if s not in done)
    plan = QueuePlan(config.out, config.split, len(seeds), seeds=seeds, results=results)
    if not seeds:
        return {}, time.monotonic(), {}
    run = drive(target, EvalJob(config, kind, rate, prefix), plan, echo,
                f"evaluating {config.checkpoint} ({kind} policy) on {config.trials} "
                f"{config.split.value} trials", lambda: [{**r, "status": "complete"}
                                                          for r in read_results(results)])
    run.excluding_shutdown()
    return run.exits, run.t0, {**run.totals, "stopped": run.stopped}
