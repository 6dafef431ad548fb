"""The CALVIN segmentation rule on synthetic trajectories."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from craft_ros.geometry import quat_from_euler
from craft_ros.mixing.episodes import UNTAGGED
from craft_ros.mixing.segment import (
    PIP,
    SRP,
    SegmentError,
    SegmentRule,
    agreement,
    approach_vectors,
    codes_to_segments,
    gripper_closed,
    near_target,
    runs,
    segment_stages,
    segment_trajectory,
)
from craft_ros.types import Stage
from tests.craft_ros.mixing.synthetic import PERIOD_NS, pick_arrays, segments_at, trajectory


def stages_of(arrays: dict[str, np.ndarray], rule: SegmentRule | None = None) -> np.ndarray:
    return segment_stages(arrays["ee_pos"], arrays["ee_quat"], arrays["target_pos"],
                          arrays["width"], rule)


def test_pick_is_srp_then_pip_from_the_near_run_until_lifted_then_srp():
    arrays, at = pick_arrays()
    codes = stages_of(arrays)
    expected = np.full(at["n"], SRP, np.int8)
    expected[at["near"]:at["lifted"]] = PIP
    np.testing.assert_array_equal(codes, expected)
    assert [c for _, _, c in runs(codes)] == [SRP, PIP, SRP]


def test_approach_vector_is_the_tcp_z_axis():
    q = np.array([quat_from_euler(math.pi, 0, 0), quat_from_euler(0, math.pi / 2, 0)])
    np.testing.assert_allclose(approach_vectors(q), [[0, 0, -1], [1, 0, 0]], atol=1e-12)


def test_near_needs_both_distance_and_angle():
    rule = SegmentRule()
    down = np.tile(quat_from_euler(math.pi, 0, 0), (4, 1))
    ee = np.array([[0, 0, 0.15], [0, 0, 0.25], [0.1, 0, 0.1], [0.0, 0.0, 0.1]])
    target = np.zeros((4, 3))
    target[3] = np.nan
    # 0.15 m straight below: near; 0.25 m: too far; 45 deg off the approach: near; no target.
    np.testing.assert_array_equal(near_target(ee, down, target, rule), [True, False, True, False])
    sideways = np.array([[0.15, 0, 0.1]])  # ~56 deg off: near at pi/3, not at pi/4
    assert near_target(sideways, down[:1], target[:1], rule)[0]
    assert not near_target(sideways, down[:1], target[:1],
                           SegmentRule(max_angle_rad=math.pi / 4))[0]


def test_gripper_pointing_away_makes_pip_start_at_the_grasp():
    arrays, at = pick_arrays()
    up = np.array(quat_from_euler(0, 0, 0))  # z axis up: the target is behind the gripper
    arrays["ee_quat"][: at["close"]] = up
    codes = stages_of(arrays)
    assert runs(codes)[1][:2] == (at["close"], at["lifted"])


def test_near_frames_interrupted_before_the_grasp_are_srp():
    arrays, at = pick_arrays()
    arrays["ee_pos"][at["near"] + 2] = [0.5, 0.0, 0.5]  # a jump away inside the near run
    codes = stages_of(arrays)
    assert runs(codes)[1][0] == at["near"] + 3


def test_without_manipulation_everything_is_srp():
    arrays, _at = pick_arrays()
    arrays["width"][:] = 0.08
    arrays["target_pos"][:] = arrays["target_pos"][0]
    assert np.all(stages_of(arrays) == SRP)


def test_target_moving_starts_the_manipulation_and_release_ends_it():
    arrays, at = pick_arrays()
    n, close = at["n"], at["close"]
    arrays["width"][:] = 0.08  # never closes: pushed, not grasped
    arrays["target_pos"][:] = arrays["target_pos"][0]
    arrays["target_pos"][close:] += [0.05, 0, 0]  # starts to move at the 'close' frame
    codes = stages_of(arrays)
    assert runs(codes) == [(0, at["near"], SRP), (at["near"], n, PIP)]  # no lift: PIP to the end
    arrays, at = pick_arrays()
    arrays["width"][at["close"] + 3:] = 0.08  # opens again before any lift
    arrays["target_pos"][:] = arrays["target_pos"][0]
    codes = stages_of(arrays)
    assert runs(codes) == [(0, at["near"], SRP), (at["near"], at["close"] + 3, PIP),
                           (at["close"] + 3, at["n"], SRP)]


def test_gripper_hysteresis():
    w = np.array([0.08, 0.079, 0.07, 0.05, 0.045, 0.046, 0.045, 0.06, 0.08, 0.078])
    np.testing.assert_array_equal(gripper_closed(w, 0.004),
                                  [0, 0, 1, 1, 1, 1, 1, 0, 0, 0])


def test_segment_trajectory_needs_a_target():
    arrays, _ = pick_arrays()
    traj = trajectory(arrays["ee_pos"], arrays["ee_quat"], arrays["width"], None)
    with pytest.raises(SegmentError, match="synthetic: no position of target"):
        segment_trajectory(traj)


def test_agreement_with_recorded_tags_and_segments():
    arrays, at = pick_arrays()
    n = at["n"]
    tags = segments_at([(0, Stage.SRP), (at["near"] + 2, Stage.PIP), (at["lifted"], Stage.SRP)],
                       n)
    traj = trajectory(arrays["ee_pos"], arrays["ee_quat"], arrays["width"],
                      arrays["target_pos"], tags)
    codes = segment_trajectory(traj)
    assert traj.stages is not None
    agree = agreement(codes, traj.stages)
    assert (agree.frames, agree.matching) == (n, n - 2)
    assert agree.confusion == ((at["near"] + 2 + n - at["lifted"] - 2, 2), (0, at["lifted"] -
                                                                            at["near"] - 2))
    assert agree.fraction == pytest.approx((n - 2) / n)
    total = agree + agree
    assert (total.frames, total.matching) == (2 * n, 2 * (n - 2))
    segs = codes_to_segments(traj.stamps_ns, codes, n * PERIOD_NS)
    assert [s.stage for s in segs] == [Stage.SRP, Stage.PIP, Stage.SRP]
    assert segs[1].start_ns == at["near"] * PERIOD_NS
    assert segs[-1].end_ns == n * PERIOD_NS
    assert all(a.end_ns == b.start_ns for a, b in itertools.pairwise(segs))


def test_agreement_ignores_untagged_frames():
    pred = np.array([SRP, PIP, PIP], np.int8)
    rec = np.array([SRP, UNTAGGED, SRP], np.int8)
    agree = agreement(pred, rec)
    assert (agree.frames, agree.matching) == (2, 1)
    with pytest.raises(SegmentError):
        agreement(pred, rec[:2])


def test_rule_validation():
    with pytest.raises(SegmentError):
        SegmentRule(radius_m=0)
    with pytest.raises(SegmentError):
        SegmentRule(max_angle_rad=4.0)
