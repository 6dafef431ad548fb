"""Training on a cache built from real recorded bags: checkpoints, resume, runtime, CLI."""

from __future__ import annotations

import io
import json
import re
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import torch

from craft_ros.mixing.actions import ActionConfig
from craft_ros.mixing.cache import CacheConfig, build_cache, open_cache
from craft_ros.mixing.episodes import load_trajectory
from craft_ros.mixing.mix import plan_mix, write_mix
from craft_ros.types import Stage
from launch_py.graphs import record_graph
from policies.model import PolicyConfig
from policies.runtime import CheckpointError, PolicyInputError, load_policy, read_checkpoint
from policies.train import train
from policies.training import StderrProgress, TrainError
from tests.conftest import craft_inprocess
from tests.craft_ros.mixing.bagmaker import move_bags, running

pytestmark = pytest.mark.graph

SMALL = PolicyConfig(channels=(8, 16, 16), image_features=32, text_dim=16, proprio_hidden=32,
                     head_hidden=64)


@pytest.fixture(scope="module", autouse=True)
def one_thread() -> Iterator[None]:
    """One torch thread: fastest for these tiny batches on a busy 2-core machine."""
    saved = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(saved)


@dataclass(frozen=True)
class Run:
    mix: Path
    run: Path
    stderr: str
    seconds: float


@pytest.fixture(scope="module")
def mix(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 4-episode mixture of real recorded bags with a 32x32, chunk-3 cache."""
    root = tmp_path_factory.mktemp("policybags")
    with running(record_graph(str(root / "rec")), root / "logs") as task:
        a, b = task.objects()[:2]
        task.full_episode("full_0", a, srp=0.3, pip=0.3, after=0.2, delta=0.3)
        task.full_episode("full_1", b, srp=0.3, pip=0.3, after=0.2, delta=-0.3)
        task.srp_episode("srp_0", a, seconds=0.4, delta=0.2)
        task.srp_episode("srp_1", b, seconds=0.4, delta=-0.2)
    move_bags(root / "rec", root / "full", ["full_0", "full_1"])
    move_bags(root / "rec", root / "srp", ["srp_0", "srp_1"])
    plan = plan_mix([root / "full"], [root / "srp"], 2, 2, seed=0,
                    cache=CacheConfig((32, 32), ActionConfig(chunk=3)))
    out = write_mix(plan, root / "mix")
    build_cache(out)
    return out


@pytest.fixture(scope="module")
def run2(mix: Path, tmp_path_factory: pytest.TempPathFactory) -> Run:
    """An uninterrupted 2-epoch run."""
    out = tmp_path_factory.mktemp("runs") / "run2"
    err = io.StringIO()
    t0 = time.perf_counter()
    train(mix, out, epochs=2, seed=7, batch_size=16, lr=2e-3, config=SMALL,
          progress=StderrProgress(err))
    return Run(mix, out, err.getvalue(), time.perf_counter() - t0)


def test_training_writes_checkpoints_plot_and_summary(run2):
    out = run2.run
    assert sorted(p.name for p in (out / "checkpoints").iterdir()) == \
        ["epoch_001.pt", "epoch_002.pt"]
    assert (out / "loss.png").read_bytes()[:4] == b"\x89PNG"
    summary = json.loads((out / "train.json").read_text())
    assert summary["epochs"] == 2
    train_loss, val_loss = summary["train_loss"], summary["val_loss"]
    assert len(train_loss) == len(val_loss) == 2
    assert all(np.isfinite(train_loss + val_loss))
    assert train_loss[1] < train_loss[0]
    assert summary["best_val_loss"] == min(val_loss)
    assert summary["best_epoch"] == 1 + int(np.argmin(val_loss))
    assert 0 < summary["wall_seconds"] <= run2.seconds
    assert len(summary["val_episodes"]) == 1
    assert len(summary["train_episodes"]) == 3
    assert summary["parameters"] > 0
    assert summary["config"]["image_size"] == [32, 32]
    assert summary["config"]["chunk"] == 3
    # Progress on stderr: one line per epoch with both losses.
    lines = re.findall(r"epoch (\d)/2: train ([\d.]+) val ([\d.]+)", run2.stderr)
    assert [int(e) for e, _, _ in lines] == [1, 2], run2.stderr
    assert float(lines[1][1]) == pytest.approx(train_loss[1], abs=1e-4)
    # The checkpoint layout.
    ckpt = read_checkpoint(out / "last.pt")
    assert ckpt["epoch"] == 2
    assert set(ckpt) >= {"model", "optimizer", "rng", "config", "vocab", "normalisation",
                         "cache_config", "cache_key", "train", "history", "train_loss",
                         "val_loss"}
    assert ckpt["cache_config"] == open_cache(run2.mix).index["config"]
    assert ckpt["vocab"][:2] == ["<pad>", "<unk>"]
    assert len(ckpt["normalisation"]["action_std"]) == 6
    assert min(ckpt["normalisation"]["action_std"]) > 0
    best = read_checkpoint(out / "best.pt")
    assert best["epoch"] == summary["best_epoch"]
    assert read_checkpoint(out)["epoch"] == best["epoch"]  # a run directory means best.pt


def test_resume_reproduces_an_uninterrupted_run(run2, tmp_path):
    out = tmp_path / "resumed"
    first = train(run2.mix, out, epochs=1, seed=7, batch_size=16, lr=2e-3, config=SMALL)
    assert first.epochs == 1
    assert not (out / "checkpoints" / "epoch_002.pt").exists()
    again = train(run2.mix, out, epochs=2, resume=True)  # seed, batch size, lr: the run's
    summary = json.loads((run2.run / "train.json").read_text())
    assert list(again.train_loss) == summary["train_loss"]
    assert list(again.val_loss) == summary["val_loss"]
    a = read_checkpoint(run2.run / "last.pt")
    b = read_checkpoint(out / "last.pt")
    assert a["model"].keys() == b["model"].keys()
    for k in a["model"]:
        assert torch.equal(a["model"][k], b["model"][k]), k
    assert sorted(p.name for p in (out / "checkpoints").iterdir()) == \
        ["epoch_001.pt", "epoch_002.pt"]
    with pytest.raises(TrainError, match=r"--seed 8 differs from the resumed run's 7"):
        train(run2.mix, out, epochs=3, resume=True, seed=8)


def test_policy_acts_on_native_camera_frames(run2):
    policy = load_policy(run2.run)
    assert policy.config.image_size == (32, 32)
    assert policy.chunk == 3
    index = open_cache(run2.mix).index
    ep = index["episodes"][0]
    traj = load_trajectory(Path(ep["bag"]))
    assert traj.table is not None
    assert traj.wrist is not None
    assert traj.table.shape[1:] == (128, 128, 3)
    # Resizing inside the policy is exactly the cache's.
    cache = open_cache(run2.mix)
    got = policy.preprocess(traj.table[5], "table")[0].permute(1, 2, 0).numpy()
    assert np.array_equal(got, cache["table"][ep["start"] + 5])
    proprio = np.asarray(cache["proprio"][ep["start"] + 5], np.float64)
    actions = policy.act(traj.table[5], traj.wrist[5], proprio, ep["instruction"])
    assert actions.shape == (3, 7)
    assert actions.dtype == np.float32
    assert np.isfinite(actions).all()
    assert ((actions[:, 6] >= 0) & (actions[:, 6] <= 1)).all()
    novel = policy.act(traj.table[5], traj.wrist[5], proprio, "pick up the golden giraffe")
    assert novel.shape == (3, 7)
    times = []
    for _ in range(30):
        t0 = time.perf_counter()
        policy.act(traj.table[5], traj.wrist[5], proprio, ep["instruction"])
        times.append(time.perf_counter() - t0)
    assert float(np.median(times)) < 0.020
    policy.threads = 2
    policy.act(traj.table[5], traj.wrist[5], proprio, ep["instruction"])
    assert torch.get_num_threads() == 1  # restored after acting
    with pytest.raises(PolicyInputError, match="table image must be"):
        policy.act(traj.table[5][..., 0], traj.wrist[5], proprio, ep["instruction"])
    with pytest.raises(PolicyInputError, match="proprio must be 17"):
        policy.act(traj.table[5], traj.wrist[5], proprio[:9], ep["instruction"])


def test_missing_and_corrupt_checkpoints_name_the_path(run2, tmp_path):
    with pytest.raises(CheckpointError, match=r"nothing\.pt: no such checkpoint"):
        load_policy(tmp_path / "nothing.pt")
    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(b"not a checkpoint at all")
    with pytest.raises(CheckpointError, match=r"garbage\.pt: not a readable checkpoint"):
        load_policy(garbage)
    truncated = tmp_path / "truncated.pt"
    data = (run2.run / "best.pt").read_bytes()
    truncated.write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match=r"truncated\.pt: not a readable checkpoint"):
        load_policy(truncated)
    other = tmp_path / "other.pt"
    torch.save({"weights": torch.zeros(3)}, other)
    with pytest.raises(CheckpointError, match=r"other\.pt: not a craft-policy/1 checkpoint"):
        load_policy(other)
    bent = tmp_path / "bent.pt"
    ckpt = read_checkpoint(run2.run / "best.pt")
    ckpt["model"].pop("head.0.weight")
    torch.save(ckpt, bent)
    with pytest.raises(CheckpointError, match=r"bent\.pt: incompatible checkpoint"):
        load_policy(bent)


def test_refuses_to_overwrite_a_run(run2, tmp_path):
    before = sorted(p.name for p in run2.run.iterdir())
    with pytest.raises(TrainError, match=r"run2: exists already, refusing to overwrite"):
        train(run2.mix, run2.run, epochs=1)
    assert sorted(p.name for p in run2.run.iterdir()) == before
    with pytest.raises(TrainError, match=r"fresh/last\.pt: no run to resume"):
        train(run2.mix, tmp_path / "fresh", epochs=1, resume=True)
    started = tmp_path / "started"  # stopped during its first epoch: nothing to resume yet
    (started / "checkpoints").mkdir(parents=True)
    assert train(run2.mix, started, epochs=1, resume=True, config=SMALL).epochs == 1


def test_stage_weights_draw_stages_and_are_kept_on_resume(run2, tmp_path):
    out = tmp_path / "pip_only"
    first = train(run2.mix, out, epochs=1, seed=7, batch_size=32, config=SMALL,
                  stage_weights={Stage.PIP: 1.0})
    assert first.train_frames > 0
    summary = json.loads((out / "train.json").read_text())
    assert summary["stage_weights"] == {"PIP": 1.0}
    with pytest.raises(TrainError, match="stage weights"):
        train(run2.mix, out, epochs=2, resume=True, stage_weights={Stage.SRP: 1.0})
    with pytest.raises(TrainError, match=r"stage weights \{'SRP': 0.0\}: .*positive weight"):
        train(run2.mix, tmp_path / "zero", epochs=1, stage_weights={Stage.SRP: 0.0})


def craft(capsys: pytest.CaptureFixture[str], *argv: object) -> tuple[int, str, str]:
    """Run `craft ...` in-process."""
    try:
        return craft_inprocess(capsys, *argv)
    finally:
        torch.set_num_threads(1)


def test_craft_train_command(run2, tmp_path, capsys):
    out = tmp_path / "cli"
    code, stdout, stderr = craft(capsys, "train", run2.mix, "--out", out, "--policy", "vision",
                                 "--epochs", 1, "--batch-size", 32, "--threads", 1)
    assert code == 0, stderr
    assert re.search(r"trained 1 epoch\(s\) in [\d.]+ s: train loss [\d.]+, val loss [\d.]+",
                     stdout), stdout
    assert "epoch 1/1: train" in stderr
    assert (out / "best.pt").exists()
    code, _, stderr = craft(capsys, "train", run2.mix, "--out", out, "--policy", "vision",
                            "--epochs", 1)
    assert code == 2
    assert stderr.strip().count("\n") == 0
    assert "exists already" in stderr
    code, _, stderr = craft(capsys, "train", run2.mix, "--out", out, "--policy", "vision",
                            "--epochs", 2, "--resume", "--batch-size", 8)
    assert code == 2
    assert "--batch-size 8 differs from the resumed run's 32" in stderr
