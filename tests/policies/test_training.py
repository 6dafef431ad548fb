"""The shared training module: run directory, split, normalisation, RNG, checkpoints, plot."""

from __future__ import annotations

import io
import json
import random
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from craft_ros.atomic import stale_temporaries
from policies.model import PolicyError
from policies.runtime import CheckpointError, read_checkpoint
from policies.training import (
    LAST,
    StderrProgress,
    TrainError,
    as_progress,
    check_out_dir,
    normalisation,
    plot_losses,
    rng_state,
    save_checkpoint,
    save_progress,
    set_rng_state,
    split_episodes,
    stream_seeds,
    write_summary,
)

FMT = "craft-test/1"


def test_checkpoint_round_trip_is_atomic_and_checks_the_format(tmp_path: Path) -> None:
    payload: dict[str, Any] = {"format": FMT, "step": 3, "weights": torch.arange(6.0).reshape(2, 3),
               "history": [[1.0, 0.5, float("nan")]], "rng": rng_state()}
    save_progress(tmp_path, "step_000003.pt", payload)
    for path in (tmp_path / "checkpoints" / "step_000003.pt", tmp_path / LAST):
        back = read_checkpoint(path, FMT, ())
        assert back["step"] == 3
        assert torch.equal(back["weights"], payload["weights"])
        assert back["history"][0][:2] == [1.0, 0.5]
    assert not [*stale_temporaries(tmp_path), *stale_temporaries(tmp_path / "checkpoints")]
    with pytest.raises(CheckpointError, match=r"last\.pt: not a other/1 checkpoint"):
        read_checkpoint(tmp_path / LAST, "other/1", ())
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match=r"junk\.pt: not a readable checkpoint"):
        read_checkpoint(tmp_path / "junk.pt", FMT, ())
    with pytest.raises(TrainError, match=r"missing/x\.pt: cannot write checkpoint"):
        save_checkpoint(tmp_path / "missing" / "x.pt", payload)
    assert issubclass(TrainError, PolicyError)


def test_split_is_seeded_disjoint_and_keeps_training_episodes() -> None:
    train, val = split_episodes(40, seed=5, fraction=0.1)
    assert (train, val) == split_episodes(40, seed=5, fraction=0.1)
    assert len(val) == 4
    assert val == sorted(val)
    assert not set(train) & set(val)
    assert sorted(train + val) == list(range(40))
    assert any(split_episodes(40, s, 0.1)[1] != val for s in range(6, 10))
    assert len(split_episodes(4, seed=0, fraction=0.1)[1]) == 1  # at least one
    assert len(split_episodes(2, seed=0, fraction=0.49)[0]) == 1  # at least one trains
    assert split_episodes(5, seed=0, fraction=0.0) == ([0, 1, 2, 3, 4], [])
    assert split_episodes(1, seed=0, fraction=0.1) == ([0], [])


def test_normalisation_floors_the_deviation_over_the_first_axis() -> None:
    x = np.stack([np.array([[1.0, 5.0], [2.0, 5.0]]), np.array([[3.0, 5.0], [4.0, 5.0]])])
    mean, std = normalisation(x, floor=0.25)
    assert mean.dtype == std.dtype == torch.float32
    assert mean.shape == std.shape == (2, 2)
    assert torch.allclose(mean, torch.tensor([[2.0, 5.0], [3.0, 5.0]]))
    assert torch.allclose(std, torch.tensor([[1.0, 0.25], [1.0, 0.25]]))


def test_out_dir_refuses_to_overwrite_and_resumes_only_a_run(tmp_path: Path) -> None:
    assert check_out_dir(tmp_path / "new", resume=False) is False
    (tmp_path / "empty").mkdir()
    assert check_out_dir(tmp_path / "empty", resume=False) is False
    run = tmp_path / "run"
    run.mkdir()
    (run / LAST).write_bytes(b"x")
    with pytest.raises(TrainError, match=r"run: exists already, refusing to overwrite a run"):
        check_out_dir(run, resume=False)
    assert check_out_dir(run, resume=True) is True
    with pytest.raises(TrainError, match=r"gone/last\.pt: no run to resume"):
        check_out_dir(tmp_path / "gone", resume=True)
    started = tmp_path / "started"
    (started / "checkpoints").mkdir(parents=True)
    assert check_out_dir(started, resume=True) is False  # stopped before a checkpoint
    (started / "checkpoints" / "epoch_001.pt").write_bytes(b"x")
    with pytest.raises(TrainError, match=r"started/last\.pt: no run to resume"):
        check_out_dir(started, resume=True)


def test_rng_state_survives_a_checkpoint(tmp_path: Path) -> None:
    state = rng_state()
    save_checkpoint(tmp_path / "rng.pt", {"format": FMT, "rng": state})
    first = (torch.rand(3), np.random.rand(3), random.random())
    set_rng_state(read_checkpoint(tmp_path / "rng.pt", FMT, ())["rng"])
    again = (torch.rand(3), np.random.rand(3), random.random())
    assert torch.equal(first[0], again[0])
    assert np.array_equal(first[1], again[1])
    assert first[2] == again[2]


def test_stream_seeds_are_deterministic_and_distinct() -> None:
    assert stream_seeds(3, 7, 3) == stream_seeds(3, 7, 3)
    assert len(set(stream_seeds(3, 7, 3) + stream_seeds(3, 8, 3) + stream_seeds(4, 7, 3))) == 9


def test_plot_and_summary(tmp_path: Path) -> None:
    png = tmp_path / "loss.png"
    plot_losses(png, [20, 40], [1.0, 0.5], [float("nan"), 0.7], "optimiser step", "loss",
                mark_best=True)
    assert png.read_bytes()[:4] == b"\x89PNG"
    plot_losses(tmp_path / "none.png", [], [], [], "epoch", "loss")
    assert not (tmp_path / "none.png").exists()
    with pytest.raises(TrainError, match=r"nowhere/loss\.png: cannot write plot"):
        plot_losses(tmp_path / "nowhere" / "loss.png", [1], [1.0], [1.0], "epoch", "loss")
    write_summary(tmp_path, {"epochs": 2, "split": (1, 2)})
    assert json.loads((tmp_path / "train.json").read_text()) == {"epochs": 2, "split": [1, 2]}


def test_progress_adapters() -> None:
    lines: list[str] = []
    report = as_progress(lines.append)
    report.batch("train", 1, 2, 0.5)
    report.line("step 1/2")
    assert lines == ["step 1/2"]
    stream = io.StringIO()
    bar = StderrProgress(stream)
    assert as_progress(bar) is bar
    bar.batch("epoch 1/1", 1, 1, 0.5)  # not a terminal: no bar
    bar.line("epoch 1/1: done")
    assert stream.getvalue() == "epoch 1/1: done\n"
    as_progress(None).line("silent")
