"""`craft collect --ray` on a real two-node Ray cluster on this machine (ray.cluster_utils).

Each node gets one CPU and one worker actor; SRP-only episodes (the cheap ones). N episodes
land exactly once and verify, in one shared output directory; removing a node mid-episode
still gives all N, its scene collected again elsewhere as a new attempt; the same seeds give
the same scenes and stages as the local process pool; without Ray, `--ray` is one line.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from collections import Counter
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from craft_ros.bags.layout import read_sidecar
from craft_ros.bags.reader import verify_bag
from craft_ros.episode import BagStatus
from runs.ray_pool import LOCAL_ONLY_ENV

pytestmark = pytest.mark.graph

CRAFT = [sys.executable, "-c", "from craft_cli.main import main; main()"]
SRP = ("--mode", "srp", "--seed", "22")  # 22-25 give episodes in every run seen; a scene
# without one (3, say) may be discarded before the test removes the node that records it
RUN_TIMEOUT = 900.0  # wall seconds for a few SRP episodes on a loaded 2-core machine


def craft(*args: str, env: dict[str, str] | None = None,
          timeout: float = RUN_TIMEOUT) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*CRAFT, *args], capture_output=True, text=True, timeout=timeout,
                          env=env, stdin=subprocess.DEVNULL)


@pytest.fixture(scope="module")
def cluster() -> Iterator[tuple[object, object]]:
    """A head node and a worker node, one CPU each, on loopback (127.0.0.1: Ray's one-machine
    mode, which craft's subprocesses inherit); quick to notice a node that is gone. One cluster
    for the module (starting one takes 10-15 s): the test that removes the worker node runs
    last."""
    cluster_utils = pytest.importorskip("ray.cluster_utils")
    head = {"num_cpus": 1, "include_dashboard": False,
            "_system_config": {"health_check_period_ms": 1000,
                               "health_check_failure_threshold": 3}}
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv(LOCAL_ONLY_ENV, "0")
        mp.setenv("RAY_raylet_start_wait_time_s", "120")  # a loaded machine's agents
        c = cluster_utils.Cluster()
        for attempt in range(3):  # a raylet gets 30 s to register: a loaded machine may miss it
            try:
                c.add_node(**head)
                break
            except Exception:
                if attempt == 2:
                    raise
        try:
            worker = None
            for attempt in range(3):
                try:
                    worker = c.add_node(num_cpus=1)
                    break
                except Exception:
                    if attempt == 2:
                        raise
            c.wait_for_nodes(timeout=120)
            yield c, worker
        finally:
            c.shutdown()


def summary(out: Path) -> dict:
    return json.loads((out / "summary.json").read_text())


def index_rows(out: Path) -> list[dict]:
    return [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]


def assert_exactly_once(out: Path, n: int) -> list[str]:
    """n complete bags of n different seeds, each verifying; one index line per closed bag."""
    s = summary(out)
    complete = [r["bag"] for r in s["episodes"] if r["status"] == "complete"]
    assert s["totals"]["episodes"] == n == len(complete), s["totals"]
    seeds = [r["seed"] for r in s["episodes"] if r["status"] == "complete"]
    assert len(set(seeds)) == n, seeds  # no duplicates
    for bag in complete:
        report = verify_bag(out / bag)
        assert report.ok, (bag, report.problems)
    rows = index_rows(out)
    names = [r["bag"] for r in rows]
    assert len(names) == len(set(names)), Counter(names)  # one line per bag
    closed = {r["bag"] for r in s["episodes"] if r["status"] in ("complete", "discarded")}
    assert set(names) == closed
    for row in s["episodes"]:
        if row["status"] != "complete":
            assert row["status"] in ("incomplete", "discarded"), row
    return complete


def scene_and_stages(bag: Path) -> tuple:
    s = read_sidecar(bag)
    return (s.seed, s.target, s.instruction, [seg.stage for seg in s.segments])


@pytest.mark.timeout(1800)
def test_n_episodes_on_two_nodes_land_once_and_match_a_local_run(cluster, tmp_path):
    c, _ = cluster
    shared = tmp_path / "shared"  # the directory every node sees
    run = craft("collect", *SRP, "--episodes", "3", "--out", str(shared),
                "--ray", c.address, "--workers-per-node", "1")
    assert run.returncode == 0, run.stderr[-3000:]
    assert "Traceback" not in run.stderr
    assert "2 worker(s) on 2 node(s)" in run.stderr
    complete = assert_exactly_once(shared, 3)
    totals = summary(shared)["totals"]
    assert totals["workers"] == 2
    nodes = totals["ray"]["nodes"]
    assert sum(v["episodes"] for v in nodes.values()) == 3
    assert len(list((shared / "logs").iterdir())) == 2  # one graph's logs per actor

    local = tmp_path / "local"
    run = craft("collect", *SRP, "--episodes", "3", "--out", str(local))
    assert run.returncode == 0, run.stderr[-3000:]
    local_complete = assert_exactly_once(local, 3)
    assert sorted(complete) == sorted(local_complete)  # the same bags however spread
    for bag in complete:
        assert scene_and_stages(shared / bag) == scene_and_stages(local / bag)


def ancestors(pid: int) -> set[int]:
    out = set()
    while pid > 1:
        try:
            stat = Path(f"/proc/{pid}/stat").read_text()
        except OSError:
            break
        pid = int(stat.rsplit(")", 1)[1].split()[1])
        out.add(pid)
    return out


def recording_on(out: Path, node_pids: set[int]) -> str:
    """A bag being recorded (with data) by a recorder running under one of node_pids."""
    if not out.is_dir():
        return ""
    for bag in sorted(p for p in out.iterdir() if p.is_dir()):
        try:
            s = read_sidecar(bag)
        except Exception:
            continue
        mcap = bag / f"{bag.name}.mcap"
        pid = s.info.get("recorder_pid")
        if (s.status is BagStatus.RECORDING and isinstance(pid, int) and mcap.exists()
                and mcap.stat().st_size > 200_000 and ancestors(pid) & node_pids):
            return bag.name
    return ""


def wait_for(cond: Callable[[], object], timeout: float, what: str,
             proc: subprocess.Popen | None = None) -> object:
    end = time.monotonic() + timeout
    while not (value := cond()):
        if proc is not None and proc.poll() is not None:
            pytest.fail(f"craft collect ended ({proc.returncode}) before {what}")
        if time.monotonic() > end:
            pytest.fail(f"timed out waiting for {what}")
        time.sleep(0.2)
    return value


@pytest.mark.timeout(1800)
def test_removing_a_node_mid_episode_loses_only_that_episode(cluster, tmp_path):
    c, worker = cluster
    shared = tmp_path / "shared"
    err = tmp_path / "collect.err"
    with open(err, "w") as e:
        proc = subprocess.Popen([*CRAFT, "collect", *SRP, "--episodes", "3", "--out",
                                 str(shared), "--ray", c.address, "--workers-per-node", "1"],
                                stdout=subprocess.DEVNULL, stderr=e, stdin=subprocess.DEVNULL)
    try:
        node_pids = {p.process.pid for procs in worker.all_processes.values() for p in procs}
        lost = str(wait_for(lambda: recording_on(shared, node_pids), RUN_TIMEOUT,
                            "the worker node to record an episode", proc))
        c.remove_node(worker, allow_graceful=False)  # the node dies mid-episode
        assert proc.wait(timeout=RUN_TIMEOUT) == 0, err.read_text()[-3000:]
    finally:
        if proc.poll() is None:
            proc.kill()
    text = err.read_text()
    assert "Traceback" not in text
    assert "was lost" in text
    complete = assert_exactly_once(shared, 3)
    s = summary(shared)
    assert s["totals"]["ray"]["lost_workers"]
    assert read_sidecar(shared / lost).status is BagStatus.INCOMPLETE  # kept, never counted
    again = next(b for b in complete if b.startswith(f"{lost}.a"))  # a new attempt, elsewhere
    assert scene_and_stages(shared / again)[:3] == scene_and_stages(shared / lost)[:3]

    # --resume on what is left of the cluster adds what is missing, nothing twice
    run = craft("collect", *SRP, "--episodes", "4", "--out", str(shared), "--resume",
                "--ray", c.address, "--workers-per-node", "1")
    assert run.returncode == 0, run.stderr[-3000:]
    assert "3 done already" in run.stderr
    assert_exactly_once(shared, 4)


def test_without_ray_installed_ray_is_one_line(tmp_path):
    hidden = tmp_path / "hide" / "ray"
    hidden.mkdir(parents=True)
    (hidden / "__init__.py").write_text(
        "raise ModuleNotFoundError(\"No module named 'ray'\", name='ray')\n")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(hidden.parent), *filter(None, [os.environ.get("PYTHONPATH")])])}
    for args in (("collect", *SRP, "--episodes", "1", "--out", str(tmp_path / "x"), "--ray"),
                 ("eval", str(tmp_path / "run"), "--ray", "auto")):
        result = craft(*args, env=env, timeout=600)
        assert result.returncode == 2, result.stderr
        lines = result.stderr.strip().splitlines()
        assert len(lines) == 1, result.stderr
        assert "pip install 'craft-ros[ray]'" in lines[0]
    assert not (tmp_path / "x").exists()
