"""`craft bench collect`: episodes per wall-minute and where the wall time goes."""

from __future__ import annotations

import os
import shutil
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

from craft_ros.bags.layout import list_bags, read_sidecar
from craft_ros.bags.reader import decoded
from craft_ros.episode import BagStatus
from craft_ros.errors import ConfigError
from craft_ros.types import EpisodeKind
from craft_ros.view import DEFAULT_PORT
from launch_py.description import LaunchDescription
from launch_py.launcher import Launcher
from msgs_py import contract as c
from nodes.common import UP_MARK
from runs.collection import CollectConfig, collect
from runs.errors import RunError
from runs.pool import Graph, LocalPool, WorkerPool
from runs.ray_pool import RayPool, RayTarget, require_ray

PARTS = ("physics", "render", "publish", "pacer_wait", "paused")


def _sim_timing(bag: Path) -> dict[str, float]:
    """Wall seconds the sim spent per activity during the bag (first to last /diagnostics)."""
    first: dict[str, float] | None = None
    last: dict[str, float] = {}
    for _, _, msg in decoded(bag, (c.DIAGNOSTICS.name,)):
        values = {kv.key[:-2]: float(kv.value) for kv in msg.status[0].values
                  if kv.key.endswith("_s")}
        first = values if first is None else first
        last = values
    if first is None:
        return {}
    return {k: last.get(k, 0.0) - first.get(k, 0.0) for k in PARTS}


def bench_collect(mode: EpisodeKind, episodes: int = 5, seed: int = 0,
                  out: Path | None = None, pool: WorkerPool | None = None,
                  view_port: int | None = None) -> dict[str, Any]:
    """Collect `episodes` on pool (one local graph by default); the wall-time split per
    episode. view_port: with the live view (worker k on view_port + k)."""
    scratch = Path(tempfile.mkdtemp(prefix="craft-bench-collect-")) if out is None else out
    try:
        t0 = time.monotonic()
        summary = collect(CollectConfig(mode=mode, episodes=episodes, out=scratch / "bags",
                                        seed=seed, view_port=view_port),
                          pool or LocalPool(), echo=sys.stderr)
        command_wall = time.monotonic() - t0
        rows: list[dict[str, Any]] = []
        for bag in list_bags(scratch / "bags"):
            s = read_sidecar(bag)
            if s.status is not BagStatus.COMPLETE:
                continue
            wall = sum(float(v) for v in (s.info.get("wall_s") or {}).values())
            sim = _sim_timing(bag)
            rows.append({"bag": bag.name, "wall_s": wall, "sim_s": (s.end_ns - s.start_ns) / 1e9,
                         "planning_s": float(s.info.get("planning_s", 0.0)), **sim})
        n = len(rows)
        total_wall = sum(r["wall_s"] for r in rows)

        def share(key: str) -> float:
            return sum(r.get(key, 0.0) for r in rows) / total_wall if total_wall else 0.0

        split = {k: round(share(k), 4) for k in ("planning_s", *PARTS)}
        split["other"] = round(max(0.0, 1 - sum(v for k, v in split.items()
                                                if k not in ("planning_s",))), 4)
        totals = summary["totals"]
        return {
            "benchmark": "collect",
            "mode": mode.value,
            "episodes": n,
            "workers": totals["workers"],
            "ray": totals.get("ray"),
            # the whole command: labels check, cluster start-up or connection included
            "command_wall_s": round(command_wall, 1),
            "success_rate": totals["success_rate"],
            "episodes_per_wall_minute": totals["episodes_per_wall_minute"],
            "run_wall_s": totals["wall_s"],
            # Everything included (graph start, resets, planning before BEGIN): throughput.
            "wall_per_episode_s": totals["wall_s"] / n if n else None,
            "mean_episode_wall_s": total_wall / n if n else None,
            "mean_episode_sim_s": sum(r["sim_s"] for r in rows) / n if n else None,
            "wall_share": split,
            "notes": "planning happens while the sim is paused, so planning_s is part of "
                     "paused; physics+paused (planning) is the paper's 'planning plus contact "
                     "simulation'",
            "planning_plus_physics_share": round(split["paused"] + split["physics"], 4),
            "per_episode": rows,
        }
    finally:
        if out is None:
            shutil.rmtree(scratch, ignore_errors=True)


def bench_collect_ray(mode: EpisodeKind, episodes: int, seed: int, workers: int,
                      address: str | None = None) -> dict[str, Any]:
    """The same episodes with the local process pool (`workers` graphs) and on a Ray cluster
    (a local one unless address; `workers` graphs per node), one after the other."""
    require_ray(local_only=address is None)
    local = bench_collect(mode, episodes, seed, pool=LocalPool(workers))
    on_ray = bench_collect(mode, episodes, seed,
                           pool=RayPool(RayTarget(address, workers_per_node=workers)))
    rate_local, rate_ray = (r["episodes_per_wall_minute"] for r in (local, on_ray))
    per_command = [r["episodes"] / r["command_wall_s"] * 60 for r in (local, on_ray)]
    return {
        "benchmark": "collect_ray", "mode": mode.value, "episodes": episodes,
        "workers": workers, "local_pool": local, "ray": on_ray,
        "episodes_per_minute": {"local_pool": rate_local, "ray": rate_ray},
        # from the first graph's start to the last episode (the overhead Ray adds per episode)
        "ray_to_local_ratio": round(rate_ray / rate_local, 3) if rate_local and rate_ray
        else None,
        # the whole command, the cluster's start-up included
        "ray_to_local_ratio_whole_command": round(per_command[1] / per_command[0], 3)
        if per_command[0] else None,
        "goal_ratio": 0.9,
    }


def bench_collect_modes(modes: tuple[EpisodeKind, ...], episodes: int, seed: int
                        ) -> dict[str, Any]:
    """Each mode's collection beside the render bound measured in the same run: the sim alone
    stepping physics and rendering both cameras at the rates a collection uses."""
    from sim_bridge.bench import bench_sim

    results = {m.value: bench_collect(m, episodes, seed) for m in modes}
    sim = bench_sim(sim_seconds=5.0)
    bound = sim["realtime_factor_cameras_on"]
    for r in results.values():
        rtf = r["mean_episode_sim_s"] / r["mean_episode_wall_s"] if r["episodes"] else 0.0
        r["real_time_factor"] = round(rtf, 4)
        r["render_bound_rtf"] = round(bound, 4)
        r["of_render_bound"] = round(rtf / bound, 4)
    if len(results) == 1:
        return next(iter(results.values()))
    full, srp = results["full"], results["srp"]
    return {
        "benchmark": "collect_both", "full": full, "srp": srp,
        "render_bound": {"real_time_factor": round(bound, 4),
                         "render_ms_per_frame": round(sim["render_ms_per_frame"], 3),
                         "what": "the sim alone: physics and both cameras at 30 Hz"},
        "srp_to_full_wall_per_episode": srp["wall_per_episode_s"] / full["wall_per_episode_s"],
        "full_to_srp_speedup": full["wall_per_episode_s"] / srp["wall_per_episode_s"],
        "srp_to_full_in_episode_wall": srp["mean_episode_wall_s"] / full["mean_episode_wall_s"],
        "paper_speedup": 2.5}


def _cpu_seconds(pid: int) -> float | None:
    """User + system CPU seconds of a process so far (None once it is gone)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


class NodeCpu:
    """CPU seconds of one node in every graph a local pool starts (its graph factory),
    sampled from /proc/<pid>/stat until stop(). Besides the total, the steady state: from
    the node's "node up" log line (imports and set-up done) to its last sample."""

    def __init__(self, node: str, period_s: float = 0.25) -> None:
        self.node = node
        self.period_s = period_s
        self.graphs: list[Launcher] = []
        self.last: dict[int, tuple[float, float]] = {}  # pid -> (wall, CPU s) last seen
        self.up: dict[int, tuple[float, float]] = {}  # pid -> (wall, CPU s) once up
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def factory(self, description: LaunchDescription, log_dir: Path) -> Graph:
        graph = Launcher(description, log_dir=log_dir)
        self.graphs.append(graph)
        return graph

    def _run(self) -> None:
        while not self._stop.wait(self.period_s):
            self.sample()

    def sample(self) -> None:
        for graph in list(self.graphs):
            pid = graph.pid(self.node)
            seconds = None if pid is None else _cpu_seconds(pid)
            if pid is None or seconds is None:
                continue
            now = time.monotonic()
            self.last[pid] = (now, seconds)
            if pid not in self.up and subscribed_when_up(graph, self.node):
                self.up[pid] = (now, seconds)

    def stop(self) -> tuple[float, float | None]:
        """Stop sampling; the node's CPU seconds over every graph, and its steady share of
        a core (None if it never came up)."""
        self._stop.set()
        self._thread.join()
        spans = [(self.last[p][0] - t0, self.last[p][1] - c0) for p, (t0, c0) in self.up.items()]
        wall = sum(w for w, _ in spans)
        steady = sum(s for _, s in spans) / wall if wall > 0 else None
        return sum(cpu for _, cpu in self.last.values()), steady


def subscribed_when_up(graph: Launcher, node: str) -> bool:
    """Whether a node's log says it is constructed."""
    proc = graph.processes.get(node)
    try:
        return proc is not None and UP_MARK in proc.log_path.read_text()
    except OSError:
        return False


def _viewed(mode: EpisodeKind, episodes: int, seed: int, port: int, client: bool
            ) -> dict[str, Any]:
    from runs.view_client import ViewClient

    cpu = NodeCpu("viewer")
    watcher = ViewClient([port]).start() if client else None
    try:
        result = bench_collect(mode, episodes, seed, pool=LocalPool(graphs=cpu.factory),
                               view_port=port)
    finally:
        stats = watcher.stop() if watcher is not None else None
        cpu_s, steady = cpu.stop()
    result["viewer_cpu_s"] = round(cpu_s, 2)
    # over the whole run, the node's start (imports: rclpy, the SDK, OpenCV) included
    result["viewer_cpu_share_of_a_core"] = round(cpu_s / result["run_wall_s"], 4) \
        if result["run_wall_s"] else None
    # once up: what the view costs while the collection runs
    result["viewer_steady_cpu_share_of_a_core"] = None if steady is None else round(steady, 4)
    if stats is not None:
        result["client"] = stats.to_dict()
    return result


def _pooled(runs: list[dict[str, Any]]) -> float | None:
    """Episodes per wall-minute over several runs of the same episodes."""
    wall = sum(r["run_wall_s"] for r in runs)
    return round(sum(r["episodes"] for r in runs) / (wall / 60), 3) if wall else None


def bench_collect_view(mode: EpisodeKind, episodes: int, seed: int,
                       port: int = DEFAULT_PORT, rounds: int = 1) -> dict[str, Any]:
    """The same episodes (same seeds) side by side in one run: each round without the live
    view and with it and a client subscribed to every channel, one right after the other
    (the order alternating between rounds, so that neither always goes first on a machine
    whose load drifts); then once with the view and no client (the viewer's idle cost)."""
    from craft_ros.view import check_ports

    if rounds < 1:
        raise ConfigError(f"--rounds must be >= 1, got {rounds}")
    check_ports(port)
    plain: list[dict[str, Any]] = []
    watched: list[dict[str, Any]] = []
    for k in range(rounds):
        for client in ((False, True) if k % 2 == 0 else (True, False)):
            if client:
                watched.append(_viewed(mode, episodes, seed, port, client=True))
            else:
                plain.append(bench_collect(mode, episodes, seed))
    idle = _viewed(mode, episodes, seed, port, client=False)
    if not all(r.get("client", {}).get("messages") for r in watched):
        raise RunError("the view client received nothing: a with-client run measured "
                       "no client")
    rates = {"without_view": _pooled(plain), "view_with_client": _pooled(watched),
             "view_no_client": idle["episodes_per_wall_minute"]}

    def ratio(a: float | None, b: float | None) -> float | None:
        return round(a / b, 3) if a and b else None

    with_client = [r["viewer_steady_cpu_share_of_a_core"] for r in watched]
    return {
        "benchmark": "collect_view", "mode": mode.value, "episodes": episodes, "seed": seed,
        "port": port, "rounds": rounds,
        "without_view": plain, "view_with_client": watched, "view_no_client": idle,
        "episodes_per_minute": rates,
        "per_round": [{"without_view": a["episodes_per_wall_minute"],
                       "view_with_client": b["episodes_per_wall_minute"]}
                      for a, b in zip(plain, watched, strict=True)],
        "ratio_with_client": ratio(rates["view_with_client"], rates["without_view"]),
        "ratio_no_client": ratio(rates["view_no_client"], rates["without_view"]),
        "viewer_cpu_share_no_client": idle["viewer_steady_cpu_share_of_a_core"],
        "viewer_cpu_share_no_client_start_included": idle["viewer_cpu_share_of_a_core"],
        "viewer_cpu_share_with_client": max((v for v in with_client if v is not None),
                                            default=None),
        "goal_ratio_with_client": 0.9, "goal_viewer_cpu_share_no_client": 0.05,
    }
