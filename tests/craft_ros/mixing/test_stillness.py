"""Still-frame counts: which frames are still, per stage, with and without the episode ends."""

from __future__ import annotations

import numpy as np
import pytest

from craft_ros.mixing.episodes import STAGE_CODES
from craft_ros.mixing.stillness import (
    StillnessError,
    StillStats,
    moving_span,
    still_frames,
    still_stats,
)
from craft_ros.types import Stage

SRP, PIP = STAGE_CODES[Stage.SRP], STAGE_CODES[Stage.PIP]


def line(steps_mm: list[float]) -> np.ndarray:
    """TCP positions along x whose consecutive steps are steps_mm."""
    x = np.concatenate([[0.0], np.cumsum(steps_mm)]) / 1000
    return np.stack([x, np.zeros_like(x), np.full_like(x, 0.2)], axis=1)


def test_a_frame_is_still_when_the_step_to_the_next_is_under_half_a_millimetre():
    p = line([0.0, 0.4, 0.6, 5.0, 0.49])
    np.testing.assert_array_equal(still_frames(p), [True, True, False, False, True, False])
    # the fingers moving is motion, not stillness
    w = np.array([0.08, 0.08, 0.08, 0.08, 0.08, 0.07])
    np.testing.assert_array_equal(still_frames(p, w), [True, True, False, False, False, False])
    assert not still_frames(line([])).any()


def test_stats_count_one_stage_and_can_trim_the_episode_ends():
    # 3 still frames at the start, a stop in the middle, 4 still frames at the end
    steps = [0, 0, 0, 5, 5, 0.1, 5, 5, 5, 0, 0, 0, 0]
    p = line(steps)
    stages = np.array([SRP] * 8 + [PIP] * 6, np.int8)
    assert moving_span(still_frames(p)) == (3, 10)
    raw = still_stats(p, stages)
    assert raw == StillStats(8, 4)  # frames 0-7: 0, 1, 2 and the stop at 5
    assert raw.fraction == 0.5
    trimmed = still_stats(p, stages, trim_ends=True)
    assert trimmed == StillStats(5, 1)  # frames 3-7: only the stop
    pip = still_stats(p, stages, Stage.PIP, trim_ends=True)
    assert pip == StillStats(1, 0)  # frame 8 moves; 9-12 trail, 13 is the last
    assert still_stats(p, stages, Stage.PIP) == StillStats(5, 4)
    assert (raw + pip).frames == 9
    assert StillStats(0, 0).fraction == 0.0


def test_nothing_moves():
    p = line([0.0] * 5)
    assert moving_span(still_frames(p)) == (0, 0)
    assert still_stats(p, np.zeros(6, np.int8), trim_ends=True) == StillStats(0, 0)


def test_bad_inputs_name_the_problem():
    with pytest.raises(StillnessError, match=r"ee_pos must be \(T, 3\)"):
        still_frames(np.zeros((4, 2)))
    with pytest.raises(StillnessError, match="gripper_width has 3 frames"):
        still_frames(np.zeros((4, 3)), np.zeros(3))
    with pytest.raises(StillnessError, match="eps_m must be > 0"):
        still_frames(np.zeros((4, 3)), eps_m=0.0)
    with pytest.raises(StillnessError, match="stages has 2 frames"):
        still_stats(np.zeros((4, 3)), np.zeros(2, np.int8))
