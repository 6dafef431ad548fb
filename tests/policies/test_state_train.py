"""The state + detection policy on real recorded bags: the state cache (the detector run over
the table frames), fixed-step training, exact resume, runtime and the CLI."""

from __future__ import annotations

import json
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from craft_ros.mixing.cache import CacheConfig
from craft_ros.mixing.mix import plan_mix, write_mix
from craft_ros.mixing.state_cache import ensure_state_cache
from craft_ros.mixing.states import StepConfig
from craft_ros.observation import OBS_DIM
from launch_py.graphs import record_graph
from policies.runtime import (
    CheckpointError,
    PolicyInputError,
    checkpoint_kind,
    load_state_policy,
)
from policies.state_train import StateTrainConfig, train_state
from policies.training import TrainError
from tests.conftest import craft_inprocess
from tests.craft_ros.mixing.bagmaker import move_bags, running

pytestmark = pytest.mark.graph

CFG = StateTrainConfig(steps=40, batch_size=32, checkpoint_every=20, warmup=5, seed=3)
STEPS = StepConfig(stride=2, chunk=4)


@pytest.fixture(scope="module", autouse=True)
def one_thread() -> Iterator[None]:
    saved = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(saved)


@pytest.fixture(scope="module")
def mix(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Three full-stage episodes (the arm moves, the gripper closes and opens)."""
    root = tmp_path_factory.mktemp("statebags")
    with running(record_graph(str(root / "rec")), root / "logs") as task:
        a = task.objects()[0]
        for i, delta in enumerate((0.3, -0.3, 0.2)):
            task.full_episode(f"full_{i}", a, srp=0.4, pip=0.4, after=0.3, delta=delta)
    move_bags(root / "rec", root / "full", ["full_0", "full_1", "full_2"])
    plan = plan_mix([root / "full"], [], 3, 0, seed=0, cache=CacheConfig((32, 32)))
    return write_mix(plan, root / "mix")


def test_state_cache_runs_the_detector_and_labels_steps(mix: Path) -> None:
    cache = ensure_state_cache(mix, STEPS)
    obs, acts, mask = cache["obs"], cache["actions"], cache["mask"]
    assert obs.shape[1] == OBS_DIM
    assert acts.shape[1:] == (STEPS.chunk, 7)
    assert mask.shape == acts.shape[:2]
    assert len(cache.index["episodes"]) == 3
    assert np.isfinite(obs).all()
    # Each episode opens with the hand open and, somewhere, a label to close.
    assert (obs[:, 9] == 1).any()
    assert (acts[..., 6] == 0).any()
    assert not mask[-1].any()  # an episode's last step has nothing ahead
    assert cache["pregrasp"].any()
    assert ensure_state_cache(mix, STEPS).index["key"] == cache.index["key"]  # fresh: reused


def test_training_is_seeded_and_refuses_to_overwrite(mix: Path, tmp_path: Path) -> None:
    full = train_state(mix, tmp_path / "full", CFG, STEPS)
    assert full.steps == 40
    assert (tmp_path / "full" / "loss.png").read_bytes()[:4] == b"\x89PNG"
    again = tmp_path / "again"
    train_state(mix, again, CFG, STEPS)
    a = torch.load(tmp_path / "full" / "best.pt", weights_only=True)["model"]
    b = torch.load(again / "best.pt", weights_only=True)["model"]
    assert all(torch.equal(a[k], b[k]) for k in a)  # same seed, same batches, same weights
    with pytest.raises(TrainError, match="refusing to overwrite"):
        train_state(mix, tmp_path / "full", CFG, STEPS)
    with pytest.raises(TrainError, match="other settings"):
        train_state(mix, tmp_path / "full", StateTrainConfig(**{**CFG.to_dict(), "lr": 0.5}),
                    STEPS, resume=True)


def test_resume_from_a_mid_run_checkpoint_matches(mix: Path, tmp_path: Path) -> None:
    ref = tmp_path / "ref"
    train_state(mix, ref, CFG, STEPS)
    assert sorted(p.name for p in (ref / "checkpoints").iterdir()) == [
        "step_000020.pt", "step_000040.pt"]
    # A run that stopped after its step-20 checkpoint, resumed.
    cut = tmp_path / "cut"
    cut.mkdir()
    shutil.copy(ref / "checkpoints" / "step_000020.pt", cut / "last.pt")
    train_state(mix, cut, CFG, STEPS, resume=True)
    a = torch.load(ref / "best.pt", weights_only=True)["model"]
    b = torch.load(cut / "best.pt", weights_only=True)["model"]
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_runtime_and_cli(mix: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = craft_inprocess(capsys, "train", mix, "--out", tmp_path / "run",
                                     "--policy", "state", "--steps", 30)
    assert code == 0, err
    assert "trained 30 steps" in out
    assert checkpoint_kind(tmp_path / "run") == "state"
    policy = load_state_policy(tmp_path / "run")
    chunk = policy.act(np.zeros(OBS_DIM), "pick up the red cube")
    assert chunk.shape == (policy.chunk, 7)
    assert ((chunk[:, 6] >= 0) & (chunk[:, 6] <= 1)).all()
    with pytest.raises(PolicyInputError, match="observation must be"):
        policy.act(np.zeros(3), "x")
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="not a readable checkpoint"):
        load_state_policy(tmp_path / "junk.pt")


def trained_and_evaluated(mix: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
                          ) -> tuple[Path, list[Any]]:
    """A state policy trained briefly on the mixture and evaluated on 2 trials; the
    evaluation's directory and its arguments."""
    code, _, err = craft_inprocess(capsys, "train", mix, "--out", tmp_path / "run",
                                   "--policy", "state", "--steps", 20)
    assert code == 0, err
    out = tmp_path / "eval"
    args = ["eval", tmp_path / "run", "--split", "test", "--trials", 2, "--workers", 1,
            "--max-trial-s", 1.5, "--no-bags", "--out", out]
    code, _, err = craft_inprocess(capsys, *args)
    assert code == 0, err
    return out, args


def test_an_interrupted_evaluation_resumes_the_missing_trials_only(
        mix: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """`craft eval --resume` reruns exactly the scenes without a result, through the graph."""
    out, args = trained_and_evaluated(mix, tmp_path, capsys)
    results = out / "results" / "worker0.jsonl"
    lines = results.read_text().splitlines()
    seeds = [json.loads(line)["seed"] for line in lines]
    assert len(seeds) == 2
    # As if the run had died during its second trial, half-way through writing its line.
    results.write_text(lines[0] + "\n" + lines[1][: len(lines[1]) // 2])
    (out / "eval_report.json").unlink()
    code, _, err = craft_inprocess(capsys, *args)
    assert code == 2
    assert "already holds an evaluation" in err
    assert "--resume" in err
    code, _, err = craft_inprocess(capsys, *args[:5], 3, *args[6:], "--resume")
    assert code == 2
    assert "trials differ" in err
    code, _, err = craft_inprocess(capsys, *args, "--resume")
    assert code == 0, err
    assert "1 done already" in err
    report = json.loads((out / "eval_report.json").read_text())
    assert sorted(t["seed"] for t in report["trials"]) == sorted(seeds)
    assert report["overall"]["trials"] == 2
    # Lockstep: the rerun trial, in a new graph, is the trial that ran first, to the step.
    rerun = json.loads(results.read_text().splitlines()[-1])
    first = json.loads(lines[1])
    for row in (rerun, first):
        row["info"].pop("trial_wall_s")
        row.pop("episode_id")  # a resumed run's ids say so
    # Outcome, score and sim duration repeat exactly; the measured facts to 1 cm (contact is
    # not yet bit-exact: see the README's lockstep paragraph).
    facts = ("closest_m", "lift_m", "other_moved_m", "path_m")
    diff = {k: (rerun["info"].get(k), v) for k, v in first["info"].items()
            if (abs(rerun["info"][k] - v) > 0.01 if k in facts else rerun["info"].get(k) != v)}
    assert not diff, f"rerun vs first: {diff}"
    for row in (rerun, first):
        for k in facts:
            row["info"].pop(k)
    assert rerun == first


def test_an_evaluation_interrupted_on_ray_resumes_locally_without_rerunning_a_trial(
        mix: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A Ray worker's results file counts like a local one's: the resumed local pool runs only
    the seeds without a result (each trial reported once)."""
    out, args = trained_and_evaluated(mix, tmp_path, capsys)
    local = out / "results" / "worker0.jsonl"
    lines = local.read_text().splitlines()
    seeds = sorted(json.loads(line)["seed"] for line in lines)
    # As if a Ray worker had run the first trial and the cluster went away before the second.
    (out / "results" / "worker-0@head.jsonl").write_text(lines[0] + "\n")
    local.unlink()
    (out / "eval_report.json").unlink()
    code, _, err = craft_inprocess(capsys, *args, "--resume")
    assert code == 0, err
    assert "1 done already" in err
    report = json.loads((out / "eval_report.json").read_text())
    assert sorted(t["seed"] for t in report["trials"]) == seeds
    assert report["overall"]["trials"] == 2
    assert len(local.read_text().splitlines()) == 1  # only the missing trial ran


@pytest.mark.graph
@pytest.mark.timeout(600)
def test_an_evaluation_graph_whose_node_dies_reruns_its_trial_as_a_new_attempt(
        mix: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """SIGKILL of the policy node mid-trial: the pool restarts the eval graph (one restart
    policy), the trial runs again under a new attempt's name, the interrupted bag is kept."""
    import os
    import signal
    import subprocess
    import sys
    import time

    from craft_ros.bags.layout import list_bags, read_sidecar
    from craft_ros.episode import BagStatus
    from tests.craft_cli.test_faults import node_pids

    code, _, err = craft_inprocess(capsys, "train", mix, "--out", tmp_path / "run",
                                   "--policy", "state", "--steps", 20)
    assert code == 0, err
    out = tmp_path / "eval"
    proc = subprocess.Popen(
        [sys.executable, "-c", "from craft_cli.main import main; main()", "eval",
         str(tmp_path / "run"), "--split", "test", "--trials", "1", "--workers", "1",
         "--max-trial-s", "6", "--out", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        end = time.monotonic() + 300
        while not (out.is_dir() and any(read_sidecar(b).status is BagStatus.RECORDING
                                        for b in list_bags(out))):
            assert proc.poll() is None, proc.communicate()[1][-3000:]
            assert time.monotonic() < end, "no trial started recording"
            time.sleep(0.1)
        (pid,) = node_pids(out, "policy_node")
        os.kill(pid, signal.SIGKILL)
        _, stderr = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, stderr[-3000:]
    assert "node policy of worker 0 died (exit -9)" in stderr
    report = json.loads((out / "eval_report.json").read_text())
    (trial,) = report["trials"]
    assert trial["episode_id"].endswith(".a1"), trial
    stem = trial["episode_id"].removesuffix(".a1")
    assert read_sidecar(out / stem).status is BagStatus.INCOMPLETE  # kept, never a result
    assert read_sidecar(out / trial["episode_id"]).status is BagStatus.COMPLETE
