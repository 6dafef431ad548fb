"""Episode ids: retries and new attempts after an interruption never reuse a bag's name."""

from __future__ import annotations

import pytest

from craft_ros.episode import EpisodeError, check_episode_id, episode_id, next_attempt
from craft_ros.types import Split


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
