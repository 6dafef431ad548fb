"""Frame alignment and stage-per-frame helpers; cache keys; per-stage sampling weights."""

from __future__ import annotations

import numpy as np
import pytest

from craft_ros.episode import Segment
from craft_ros.mixing.actions import ActionConfig
from craft_ros.mixing.cache import CacheConfig, CacheError, cache_key
from craft_ros.mixing.episodes import (
    STAGE_CODES,
    UNTAGGED,
    frame_segments,
    frame_stages,
    nearest,
    stage_codes,
)
from craft_ros.types import Stage
from policies.dataset import stage_sample_weights


def test_nearest_picks_the_closest_stamp():
    src = np.array([0, 10, 20, 30], np.int64)
    q = np.array([-5, 4, 5, 6, 29, 100], np.int64)
    np.testing.assert_array_equal(nearest(src, q), [0, 0, 0, 1, 3, 3])
    np.testing.assert_array_equal(nearest(np.array([7], np.int64), q), [0] * 6)
    with pytest.raises(ValueError, match="no stamps"):
        nearest(np.array([], np.int64), q)


def test_frames_take_the_stage_of_their_segment_and_clamp_outside():
    segs = (Segment(10, 20, Stage.SRP), Segment(20, 30, Stage.PIP), Segment(30, 40, Stage.SRP))
    stamps = np.array([5, 10, 19, 20, 29, 30, 45], np.int64)
    np.testing.assert_array_equal(frame_segments(stamps, segs), [0, 0, 0, 1, 1, 2, 2])
    np.testing.assert_array_equal(frame_stages(stamps, segs), [0, 0, 0, 1, 1, 0, 0])
    np.testing.assert_array_equal(frame_stages(stamps, ()), [UNTAGGED] * 7)
    np.testing.assert_array_equal(stage_codes([Stage.SRP, Stage.PIP, Stage.IDLE]),
                                  [STAGE_CODES[Stage.SRP], STAGE_CODES[Stage.PIP], UNTAGGED])


def test_cache_key_follows_the_manifest_and_the_settings():
    manifest = {"format": "craft-mix/1", "episodes": [{"episode_id": "a", "frames": 3}]}
    base = cache_key(manifest, CacheConfig())
    assert base == cache_key(dict(manifest), CacheConfig())
    assert base != cache_key({**manifest, "seed": 1}, CacheConfig())
    assert base != cache_key(manifest, CacheConfig((32, 32)))
    assert base != cache_key(manifest, CacheConfig(actions=ActionConfig(chunk=1)))
    cfg = CacheConfig((48, 32), ActionConfig(chunk=2))
    assert CacheConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(CacheError):
        CacheConfig((2, 64))


def test_stage_sample_weights_give_each_stage_its_share():
    stages = np.array([0] * 90 + [1] * 10, np.int8)
    w = stage_sample_weights(stages, {Stage.SRP: 1.0, Stage.PIP: 1.0})
    assert w[stages == 0].sum() == pytest.approx(0.5)
    assert w[stages == 1].sum() == pytest.approx(0.5)
    w = stage_sample_weights(stages, {Stage.SRP: 3.0, Stage.PIP: 1.0})
    assert w[stages == 1].sum() == pytest.approx(0.25)
    w = stage_sample_weights(stages, {Stage.PIP: 1.0})
    assert w[stages == 0].sum() == 0
    assert w.sum() == pytest.approx(1.0)
    with pytest.raises(ValueError, match="positive"):
        stage_sample_weights(stages[:90], {Stage.PIP: 1.0})
