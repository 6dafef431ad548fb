"""Episode ids: retries and new attempts after an interruption never reuse a bag's name."""

from __future__ import annotations

import os
import socket

import pytest

from craft_ros.episode import (
    BagStatus,
    EpisodeError,
    Segment,
    check_episode_id,
    closing_outcome,
    episode_id,
    next_attempt,
    opening_summary,
)
from craft_ros.types import Split, Stage


def test_ids_of_retries_and_attempts():
    assert episode_id("ep", Split.TRAIN, 82) == "ep_train_000082"
    assert episode_id("ep", Split.TRAIN, 82, retry=1) == "ep_train_000082_r1"
    assert episode_id("ep", Split.TEST, 82, attempt=1) == "ep_test_000082.a1"
    assert episode_id("ep", Split.TRAIN, 82, 2, 1) == "ep_train_000082.a2_r1"
    check_episode_id(episode_id("ep", Split.TRAIN, 82, 2, 1))  # a valid directory name


@pytest.mark.parametrize(("taken", "attempt"), [
    ((), 0),
    (("ep_train_000081", "ep_train_000083"), 0),  # other seeds do not matter
    (("ep_train_000082",), 1),
    (("ep_train_000082_r1",), 1),  # a retry of attempt 0 took attempt 0
    (("ep_train_000082", "ep_train_000082.a1_r2"), 2),
    (("ep_train_0000820",), 0),  # a prefix of another seed's id is not this seed's
])
def test_next_attempt_skips_every_taken_name(taken, attempt):
    assert next_attempt("ep", Split.TRAIN, 82, taken) == attempt


def test_bad_ids_are_refused():
    with pytest.raises(EpisodeError, match="must be 1-128 characters"):
        check_episode_id("../x")


def test_a_recorder_opens_with_its_writer_named_and_closes_with_the_outcome():
    body = {"event": "begin", "episode_id": "ep_train_000001", "kind": "full", "seed": 1,
            "split": "train", "target": "red_cube", "instruction": "pick it",
            "info": {"attempt": 0}}
    opened = opening_summary(body, 5)
    assert (opened.start_ns, opened.status) == (5, BagStatus.RECORDING)
    assert opened.info == {"attempt": 0, "recorder_pid": os.getpid(),
                           "host": socket.gethostname()}
    with pytest.raises(EpisodeError):
        opening_summary({**body, "kind": "nonsense"}, 5)
    segs = (Segment(5, 9, Stage.SRP),)
    end = {"success": True, "score": 1, "info": {"lifted_m": 0.1}}
    final, status = closing_outcome(opened, end, segs, 9, [], "")
    assert (final.success, final.score, final.end_ns, status) == (True, 1.0, 9,
                                                                   BagStatus.COMPLETE)
    assert final.info["lifted_m"] == 0.1
    _, status = closing_outcome(opened, {"info": {"discarded": "no plan"}}, segs, 9, [], "")
    assert status is BagStatus.DISCARDED
    hole = {"topic": "/clock", "start_ns": 5, "end_ns": 9, "period_ns": 1, "missing": 3}
    holed, status = closing_outcome(opened, end, segs, 9, [hole], "data missing: /clock")
    assert status is BagStatus.INCOMPLETE
    assert (holed.info["interrupted"], holed.info["holes"]) == ("data missing: /clock", [hole])
