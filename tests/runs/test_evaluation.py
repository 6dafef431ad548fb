"""The evaluation job without graphs: its shards cover the trial seeds once, and a seed with a
result in any pool's file is done (the one resume rule)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from craft_ros.errors import ConfigError
from craft_ros.task import Init
from craft_ros.types import PolicyKind, Split
from runs.evaluation import EVAL_SEED_OFFSET, EvalConfig, EvalJob
from runs.results import RESULTS_DIR, end_torn_line


def job(tmp_path: Path, trials: int = 5) -> EvalJob:
    (tmp_path / "run").mkdir(exist_ok=True)
    (tmp_path / "run" / "best.pt").write_bytes(b"")  # only its existence is checked here
    config = EvalConfig(run=tmp_path / "run", split=Split.TEST, init=Init.RANDOM,
                        trials=trials, out=tmp_path / "eval", seed=3)
    return EvalJob(config, PolicyKind.STATE, 15.0)


def row(seed: int) -> str:
    return json.dumps({"episode_id": f"eval_test_{seed:06d}", "seed": seed, "success": True,
                       "score": 1.0, "target": "red_cube", "info": {"outcome": "placed"}})


def test_shards_cover_every_trial_seed_once(tmp_path):
    j = job(tmp_path)
    for workers in (1, 2, 3, 7):
        shards = j.shards(workers)
        seeds = sorted(s.first_seed + k * s.stride for s in shards for k in range(s.target))
        assert seeds == list(range(EVAL_SEED_OFFSET + 3, EVAL_SEED_OFFSET + 8)), workers
        assert len(shards) == min(workers, 5)


def test_a_result_in_any_pools_file_makes_its_seed_done(tmp_path):
    j = job(tmp_path)
    first, second = j.shards(2)
    results = tmp_path / "eval" / RESULTS_DIR
    results.mkdir(parents=True)
    assert (j.remaining(first), j.remaining(second)) == (3, 2)
    (results / "worker-0@head.jsonl").write_text(row(first.first_seed) + "\n")  # a Ray worker
    (results / "worker1.jsonl").write_text(row(second.first_seed) + "\n")  # a local one
    assert (j.remaining(first), j.remaining(second)) == (2, 1)
    assert j.queue_plan().seeds == (first.first_seed + 2, first.first_seed + 3,
                                    first.first_seed + 4)
    assert len(j.rows()) == 2


def test_a_torn_last_line_is_not_a_result_and_new_lines_start_afresh(tmp_path):
    j = job(tmp_path, trials=2)
    (shard,) = j.shards(1)
    results = tmp_path / "eval" / RESULTS_DIR
    results.mkdir(parents=True)
    f = results / "worker0.jsonl"
    f.write_text(row(shard.first_seed) + "\n" + row(shard.first_seed + 1)[:20])
    assert j.remaining(shard) == 1
    end_torn_line(f)
    f.write_text(f.read_text() + row(shard.first_seed + 1) + "\n")
    assert j.remaining(shard) == 0


def test_a_missing_checkpoint_is_one_line(tmp_path):
    with pytest.raises(ConfigError, match=r"no checkpoint \(train first: craft train\)"):
        EvalConfig(run=tmp_path / "nothing", split=Split.TEST, init=Init.RANDOM, trials=1,
                   out=tmp_path / "eval")
