"""`craft collect` under the faults of real machines, with real processes.

Ctrl-C, SIGKILL of the recorder, the sim and `craft collect` itself, SIGHUP (a closed
terminal) and a full disk: finished bags stay intact, an interrupted one is kept as
incomplete, nothing is left running, and `--resume` ends with exactly N complete, verified
episodes, the interrupted scene collected again as a new attempt (ep_train_000002.a1).

The faults hit SRP-only collections (the same pool, recorder, sim and planner, in a third of
a full-stage episode's wall time); the freeze test also freezes the grasp executor of a
full-stage one, and the full disk hits a full-stage episode (long enough to fill the disk in).
"""

from __future__ import annotations

import contextlib
import json
import os
import resource
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from craft_ros.bags.layout import read_sidecar
from craft_ros.bags.reader import verify_bag
from craft_ros.episode import BagStatus
from launch_py.domains import lease_domain

pytestmark = pytest.mark.graph

CRAFT = [sys.executable, "-c", "from craft_cli.main import main; main()"]
EPISODE_TIMEOUT = 400.0  # wall seconds for one episode on a loaded 2-core machine
SRP_DATA = 500_000  # bytes: an SRP bag past its opening (a discarded attempt stays below)
FULL_DATA = 2_000_000  # bytes: a full-stage bag past its opening


class Run:
    """A `craft collect` process in its own session, its output in files."""

    def __init__(self, out: Path, *args: str, preexec: Callable[[], None] | None = None,
                 logs: Path | None = None, mode: str = "srp"):
        self.out = out
        self.log = (logs or out.parent) / f"{out.name}-{time.monotonic_ns()}"
        self.stdout, self.stderr = Path(f"{self.log}.out"), Path(f"{self.log}.err")
        with open(self.stdout, "w") as o, open(self.stderr, "w") as e:
            self.proc = subprocess.Popen(
                [*CRAFT, "collect", "--mode", mode, "--out", str(out), *args],
                stdout=o, stderr=e, stdin=subprocess.DEVNULL, start_new_session=True,
                preexec_fn=preexec)

    def wait(self, timeout: float) -> int:
        try:
            return self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            raise

    def err(self) -> str:
        return self.stderr.read_text()

    def out_text(self) -> str:
        return self.stdout.read_text()


def collect(out: Path, *args: str, timeout: float = 2 * EPISODE_TIMEOUT, **kw) -> Run:
    run = Run(out, *args, **kw)
    run.wait(timeout)
    return run


def wait_for(cond: Callable[[], bool], timeout: float, what: str, run: Run | None = None):
    end = time.monotonic() + timeout
    while not cond():
        if run is not None and run.proc.poll() is not None:
            pytest.fail(f"craft collect ended ({run.proc.returncode}) before {what}:\n"
                        + run.err()[-3000:])
        if time.monotonic() > end:
            pytest.fail(f"timed out waiting for {what}")
        time.sleep(0.2)


def status(bag: Path) -> BagStatus | None:
    try:
        return read_sidecar(bag).status
    except Exception:
        return None


def recording_with_data(bag: Path, min_bytes: int = SRP_DATA) -> bool:
    """The bag is being written and holds more than its opening messages."""
    mcap = bag / f"{bag.name}.mcap"
    return (status(bag) is BagStatus.RECORDING and mcap.exists()
            and mcap.stat().st_size > min_bytes)


def recording(out: Path, but: str | tuple[str, ...] = "", min_bytes: int = SRP_DATA) -> str:
    """Name of a bag being recorded (with data) in out, other than `but`; "" if none."""
    if not out.is_dir():
        return ""
    but = (but,) if isinstance(but, str) else but
    return next((p.name for p in sorted(out.iterdir())
                 if p.is_dir() and p.name not in but and recording_with_data(p, min_bytes)),
                "")


def node_pids(out: Path, module: str = "") -> list[int]:
    """Node processes of a collection into out (their --params-file lives under it)."""
    pids = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            argv = (d / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        cmd = [a.decode(errors="replace") for a in argv]
        if ("-m" in cmd and any(a.startswith(f"nodes.{module}") for a in cmd)
                and any(str(out) in a for a in cmd)):
            pids.append(int(d.name))
    return pids


def domain_of(pid: int) -> int:
    env = Path(f"/proc/{pid}/environ").read_bytes().split(b"\0")
    return int(next(e for e in env if e.startswith(b"ROS_DOMAIN_ID=")).split(b"=")[1])


def summary(out: Path) -> dict:
    return json.loads((out / "summary.json").read_text())


def assert_n_complete_verified(out: Path, n: int) -> list[str]:
    """Exactly n complete bags, each verifying; every other bag kept and marked."""
    s = summary(out)
    complete = [r["bag"] for r in s["episodes"] if r["status"] == "complete"]
    assert s["totals"]["episodes"] == n == len(complete), s["totals"]
    for bag in complete:
        report = verify_bag(out / bag)
        assert report.ok, (bag, report.problems)
    for row in s["episodes"]:
        if row["status"] != "complete":
            assert row["status"] in ("incomplete", "discarded"), row
            assert not verify_bag(out / row["bag"]).ok
    return complete


def assert_no_files_half_written(out: Path) -> None:
    for p in out.rglob("*.json"):
        json.loads(p.read_text())  # never empty, never half a document
    assert not [p for p in out.rglob("*") if ".tmp" in p.name]


@pytest.fixture(autouse=True)
def no_orphans_left(tmp_path: Path) -> Iterator[None]:
    yield
    for pid in node_pids(tmp_path):  # a failing test must not leave a graph behind
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGKILL)


@pytest.mark.timeout(1500)
def test_ctrl_c_then_resume_collects_the_interrupted_scene_again(tmp_path):
    out = tmp_path / "d"
    run = Run(out, "--episodes", "2", "--seed", "0")
    wait_for(lambda: recording(out, but="ep_train_000000"), 2 * EPISODE_TIMEOUT,
             "the second episode to record", run)
    second = recording(out, but="ep_train_000000")
    run.proc.send_signal(signal.SIGINT)
    assert run.wait(60) != 0
    assert "Traceback" not in run.err()
    assert status(out / "ep_train_000000") is BagStatus.COMPLETE
    assert status(out / second) is BagStatus.INCOMPLETE  # kept, never counted
    assert summary(out)["totals"]["episodes"] == 1
    wait_for(lambda: not node_pids(out), 10, "the nodes to exit")

    again = collect(out, "--episodes", "2", "--seed", "0", "--resume")
    assert again.proc.returncode == 0, again.err()[-3000:]
    complete = assert_n_complete_verified(out, 2)
    # .a1, or a later attempt if a loaded machine made a node time out (a restart) meanwhile
    assert complete[0] == "ep_train_000000"
    assert complete[1].startswith(f"{second}.a")
    lost, retried = read_sidecar(out / second), read_sidecar(out / complete[1])
    assert (lost.seed, lost.target, lost.instruction) == (
        retried.seed, retried.target, retried.instruction)  # same seed, same scene
    assert lost.status is BagStatus.INCOMPLETE
    assert_no_files_half_written(out)


@pytest.mark.timeout(1200)
def test_sigkill_of_the_recorder_and_of_the_sim_restarts_the_graph(tmp_path):
    out = tmp_path / "d"
    run = Run(out, "--episodes", "1", "--seed", "0")
    for module, bag in (("recorder_node", "ep_train_000000"), ("sim_node", "ep_train_000000.a1")):
        wait_for(lambda b=bag: recording_with_data(out / b), EPISODE_TIMEOUT,
                 f"{bag} to record", run)
        (pid,) = node_pids(out, module)
        os.kill(pid, signal.SIGKILL)
    assert run.wait(EPISODE_TIMEOUT) == 0, run.err()[-3000:]
    totals = summary(out)["totals"]
    # (a loaded machine may add a restart of its own: a node that timed out)
    assert totals["restarts"] >= 2
    assert totals["restarted_nodes"]["recorder"] == totals["restarted_nodes"]["sim"] == 1
    assert "recorder x1" in run.out_text()
    assert "sim x1" in run.out_text()
    (complete,) = assert_n_complete_verified(out, 1)
    assert complete.startswith("ep_train_000000.a")
    assert complete not in ("ep_train_000000.a1", "ep_train_000000.a0")
    assert status(out / "ep_train_000000") is BagStatus.INCOMPLETE
    assert status(out / "ep_train_000000.a1") is BagStatus.INCOMPLETE
    again = collect(out, "--episodes", "1", "--seed", "0", "--resume", timeout=120)
    assert again.proc.returncode == 0, again.err()
    assert "1 done already" in again.err()
    assert_n_complete_verified(out, 1)
    assert summary(out)["totals"]["restarts"] == totals["restarts"]  # kept across runs


@pytest.mark.timeout(600)
def test_a_node_that_keeps_dying_stops_the_collection_with_one_line(tmp_path):
    out = tmp_path / "d"
    run = Run(out, "--episodes", "1", "--seed", "0", "--max-restarts", "0")
    wait_for(lambda: bool(node_pids(out, "planner_node")), EPISODE_TIMEOUT, "the planner", run)
    (pid,) = node_pids(out, "planner_node")
    os.kill(pid, signal.SIGKILL)
    assert run.wait(120) == 2
    err = run.err().strip().splitlines()
    assert "Traceback" not in run.err()
    assert err[-1].startswith("craft collect: error: node planner of worker 0 died 1 time(s) in "
                              "a row"), err[-1]
    assert err[-1].endswith(f"0 episodes complete in {out}; rerun with --resume")
    assert summary(out)["totals"]["stopped"].startswith("node planner")
    wait_for(lambda: not node_pids(out), 10, "the nodes to exit")


@pytest.mark.timeout(1200)
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGHUP])
def test_no_node_outlives_craft_collect(tmp_path, sig):
    out = tmp_path / "d"
    run = Run(out, "--episodes", "1", "--seed", "0")
    # Whichever try of the scene is being recorded (a loaded machine may retry the first).
    seen: list[str] = []
    wait_for(lambda: bool(seen.append(recording(out)) or seen[-1]), EPISODE_TIMEOUT,
             "an episode to record", run)
    bag = out / seen[-1]
    domain = domain_of(node_pids(out)[0])
    run.proc.send_signal(sig)
    run.wait(30)
    wait_for(lambda: not node_pids(out), 10, "every node to exit")
    with lease_domain(domain):  # the graph's domain is free again
        pass
    wait_for(lambda: status(bag) is BagStatus.INCOMPLETE, 10, "the bag to be marked incomplete")
    if sig is signal.SIGHUP:  # a closed terminal stops it like Ctrl-C, summary and all
        assert run.proc.returncode == 1
        assert summary(out)["totals"]["incomplete"] == 1
        return
    again = collect(out, "--episodes", "1", "--seed", "0", "--resume")
    assert again.proc.returncode == 0, again.err()[-3000:]
    (complete,) = assert_n_complete_verified(out, 1)
    assert complete.startswith("ep_train_000000.a")


@pytest.fixture
def small_disk(tmp_path: Path) -> Iterator[tuple[Path, Callable[[], None] | None]]:
    """A 400 MB tmpfs (if this machine lets us mount one); else a per-file size limit."""
    mnt = tmp_path / "disk"
    mnt.mkdir()
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=400m", "tmpfs", str(mnt)],
                             capture_output=True).returncode == 0
    if mounted:
        yield mnt, None
        subprocess.run(["umount", "-l", str(mnt)], check=False)
    else:
        def limit() -> None:  # writes past 1 MB fail with EFBIG instead of killing the writer
            signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
            resource.setrlimit(resource.RLIMIT_FSIZE, (1_000_000, 1_000_000))
        yield mnt, limit


def fill(directory: Path) -> Path:
    """Fill the filesystem of directory up to the last byte."""
    filler = directory / "filler"
    with contextlib.suppress(OSError), open(filler, "wb") as f:  # it may be full already
        for block in (1 << 20, 4096):
            with contextlib.suppress(OSError):
                while True:
                    f.write(b"\0" * block)
                    f.flush()
    return filler


@pytest.mark.timeout(1500)
def test_full_disk_is_one_line_keeps_what_was_done_and_resume_completes(tmp_path, small_disk):
    disk, limit = small_disk
    out = disk / "d"
    n = 1 if limit else 2  # a per-file limit fails the first episode, a full disk the second
    # Full-stage: the disk must fill while the second episode still has seconds to record
    # (an SRP-only one may close before the filler is written).
    run = Run(out, "--episodes", str(n), "--seed", "0", preexec=limit, logs=tmp_path,
              mode="full")
    second = ""
    if limit is None:
        wait_for(lambda: recording(out, but="ep_train_000000", min_bytes=FULL_DATA),
                 2 * EPISODE_TIMEOUT, "the second episode to record", run)
        second = recording(out, but="ep_train_000000", min_bytes=FULL_DATA)
        # the disk fills during the second episode, once the first is closed for good
        wait_for(lambda: status(out / "ep_train_000000") is BagStatus.COMPLETE, EPISODE_TIMEOUT,
                 "the first episode to be complete", run)
        filler = fill(disk)
    code = run.wait(EPISODE_TIMEOUT)
    err = run.err()
    assert code != 0
    assert "Traceback" not in err
    last = err.strip().splitlines()[-1]
    assert last.startswith("craft collect: error: "), last
    reason = "No space left on device" if limit is None else "File too large"
    assert reason in last
    assert str(out) in last  # names the path
    hint = "free space and rerun" if limit is None else "rerun"
    assert last.endswith(f"{n - 1} episodes complete in {out}; {hint} with --resume"), last
    wait_for(lambda: not node_pids(out), 10, "the nodes to exit")
    if (out / "summary.json").exists():
        json.loads((out / "summary.json").read_text())  # never empty or half-written
    if limit is None:
        assert status(out / "ep_train_000000") is BagStatus.COMPLETE
        assert verify_bag(out / "ep_train_000000").ok
        filler.unlink(missing_ok=True)
    again = collect(out, "--episodes", str(n), "--seed", "0", "--resume", logs=tmp_path,
                    mode="full")
    assert again.proc.returncode == 0, again.err()[-3000:]
    complete = assert_n_complete_verified(out, n)
    assert complete[-1].startswith(f"{second or 'ep_train_000000'}.a")
    assert_no_files_half_written(out)


# As an operator meets it (a debugger, swap, a stuck callback), past the sim's 10 s
# stall_timeout_s: the node is treated as dead while frozen.
FREEZE_S = 14.0


def freeze_in_turn(run: Run, modules: tuple[str, ...], min_bytes: int) -> list[str]:
    """SIGSTOP each module's node for FREEZE_S in the middle of a different episode, then
    SIGCONT (the graph may have killed it meanwhile); the bags each freeze hit."""
    hit: list[str] = []
    for module in modules:
        wait_for(lambda m=module: bool(recording(run.out, tuple(hit), min_bytes)) and bool(
            node_pids(run.out, m)), 3 * EPISODE_TIMEOUT, f"an episode for {module}", run)
        hit.append(recording(run.out, tuple(hit), min_bytes))
        pids = node_pids(run.out, module)
        for pid in pids:
            os.kill(pid, signal.SIGSTOP)
        time.sleep(FREEZE_S)  # the fault itself lasts this long; nothing is awaited here
        for pid in pids:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGCONT)
    return hit


@pytest.mark.timeout(2400)
def test_a_frozen_node_never_yields_a_complete_bag_with_a_gap(tmp_path):
    """Recorder, sim and planner frozen in an SRP-only collection, the grasp executor in a
    full-stage one (both running at once): every complete bag is whole (verify checks each
    periodic topic for gaps over 2.5 periods), every other bag says why, N of N complete."""
    srp, full = tmp_path / "srp", tmp_path / "full"
    runs = {"srp": Run(srp, "--episodes", "3", "--seed", "20", mode="srp"),
            "full": Run(full, "--episodes", "1", "--seed", "0", mode="full")}
    plans = {"srp": (("recorder_node", "sim_node", "planner_node"), 150_000),
             "full": (("grasp_executor_node",), FULL_DATA)}
    hits: dict[str, list[str]] = {}
    errors: list[BaseException] = []

    def freeze(name: str) -> None:
        try:
            hits[name] = freeze_in_turn(runs[name], *plans[name])
        except BaseException as e:  # re-raised in the test's thread
            errors.append(e)

    threads = [threading.Thread(target=freeze, args=(n,)) for n in runs]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    if errors:
        raise errors[0]
    for name, n in (("srp", 3), ("full", 1)):
        run = runs[name]
        assert run.wait(3 * EPISODE_TIMEOUT) == 0, run.err()[-3000:]
        assert "Traceback" not in run.err()
        assert_n_complete_verified(run.out, n)
        for row in summary(run.out)["episodes"]:
            if row["status"] != "complete":  # kept, and says why
                assert row.get("interrupted") or row.get("discarded"), row
    # The sim held for the frozen recorder instead of running free, then restarted the graph
    # naming it; the bag it was writing says so.
    srp_summary = summary(srp)
    assert srp_summary["totals"]["restarted_nodes"].get("recorder", 0) >= 1, srp_summary["totals"]
    first = read_sidecar(srp / hits["srp"][0])
    assert first.status is BagStatus.INCOMPLETE
    assert "recorder stalled" in first.info["interrupted"], first.info
    assert "node recorder of worker 0 stalled" in runs["srp"].err()
