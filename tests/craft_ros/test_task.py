"""The task side's decisions without ROS: seeds, streams, ids, moves, success."""

from __future__ import annotations

import math

import pytest

from craft_ros.errors import ConfigError, SceneError
from craft_ros.geometry import Pose
from craft_ros.grasp_planning import STANDOFF_M, Approach, GraspPlan
from craft_ros.motion import MotionKind, MotionRequest
from craft_ros.scene import SettledState
from craft_ros.task import (
    EVAL_STREAM,
    INSTRUCTION_STREAM,
    PLAN_STREAM,
    Counts,
    EpisodeIds,
    Move,
    SceneReset,
    TaskManagerConfig,
    Timings,
    approach_moves,
    lift_success,
    reach_error,
    reached,
    scene_seeds,
    srp_approach_moves,
    stream_rng,
    transfer_moves,
)
from craft_ros.types import EpisodeKind, Split

Q = tuple(float(i) / 10 for i in range(7))


def plan() -> GraspPlan:
    def at(x: float) -> Pose:
        return Pose((x, 0.0, 0.1))

    return GraspPlan("red_cube", 3, grasp=at(0.1), offset=at(0.0), approach=at(0.2),
                     standoff=at(0.3), lift=at(0.4), above_tray=at(0.5), release=at(0.6),
                     q_grasp=Q, q_approach=tuple(v + 1 for v in Q),
                     q_standoff=tuple(v + 2 for v in Q), width=0.04)


def test_seeds_stride_skip_done_and_stop_at_the_scene_limit() -> None:
    assert list(scene_seeds(5, 2, 2, frozenset(), 2)) == [5, 7, 9, 11]
    # (2 episodes + 1 done) * 2 scenes = 6 seeds looked at, the done one skipped
    assert list(scene_seeds(0, 1, 2, frozenset({1}), 2)) == [0, 2, 3, 4, 5]
    assert list(scene_seeds(0, 1, 0, frozenset(), 4)) == []


def test_each_draw_has_its_own_stream() -> None:
    draws = {s: stream_rng(4, Split.TRAIN, s).random() for s in
             (PLAN_STREAM, INSTRUCTION_STREAM, EVAL_STREAM)}
    assert len(set(draws.values())) == 3
    assert stream_rng(4, Split.TRAIN, PLAN_STREAM).random() == draws[PLAN_STREAM]
    assert stream_rng(4, Split.TEST, PLAN_STREAM).random() != draws[PLAN_STREAM]


def test_episode_ids_take_the_first_free_attempt_and_count_retries() -> None:
    ids = EpisodeIds("ep", Split.TRAIN, ("ep_train_000001", "ep_train_000001.a1_r1"))
    assert ids(0) == "ep_train_000000"
    assert ids(0, 2) == "ep_train_000000_r2"
    assert ids(1) == "ep_train_000001.a2"
    assert ids.attempt_of(1) == 2


def test_the_task_manager_refuses_evaluation_trials() -> None:
    with pytest.raises(ConfigError, match="full or srp"):
        TaskManagerConfig(kind=EpisodeKind.EVAL)
    with pytest.raises(ConfigError, match="reach tolerances"):
        TaskManagerConfig(reach_tolerance_deg=60)


def test_scene_reset_parses_the_settled_state() -> None:
    settled = SettledState({"red_cube": Pose((0.5, 0.0, 0.02))}, Q)
    reset = SceneReset.from_dict({"target": "red_cube", "stamp_ns": 2_000_000_000,
                                  "settled": settled.to_dict(), "objects": []})
    assert (reset.target, reset.settled) == ("red_cube", settled)
    assert reset.settled_ns(0.3) == 2_300_000_000
    with pytest.raises(SceneError):
        SceneReset.from_dict({"target": "x", "stamp_ns": 0, "settled": {"arm": []}})


def test_approach_moves_follow_the_configured_approach() -> None:
    p = plan()
    relaxed = approach_moves(Approach.RELAXED_LINEAR, p)
    assert relaxed == (Move(MotionKind.FREE, p.standoff, p.q_standoff),
                       Move(MotionKind.LINEAR, p.approach))
    assert approach_moves(Approach.RANDOM_DIRECTION, p) == (
        Move(MotionKind.FREE, p.approach, p.q_approach),)
    assert approach_moves(Approach.STRICT_LINEAR, p) == (Move(MotionKind.LINEAR, p.approach),)


def test_moves_become_the_requests_the_planner_reads() -> None:
    p = plan()
    free, line = approach_moves(Approach.RELAXED_LINEAR, p)
    assert free.request("tm-1") == MotionRequest("tm-1", MotionKind.FREE, p.standoff,
                                                 joint_goal=p.q_standoff)
    assert line.request("tm-2") == MotionRequest("tm-2", MotionKind.LINEAR, p.approach)
    above, release = transfer_moves(p, -0.001)  # a sagging reading counts as closed
    assert above.request("tm-3") == MotionRequest("tm-3", MotionKind.FREE, p.above_tray,
                                                  attached="red_cube", gripper_width=0.0)
    assert release.request("tm-4") == MotionRequest("tm-4", MotionKind.LINEAR, p.release,
                                                    attached="red_cube", gripper_width=0.0)
    back = MotionRequest.from_json(above.request("tm-3").to_json())
    assert back.gripper_width == 0.0


def test_success_needs_a_held_lift_of_five_centimetres() -> None:
    assert lift_success(True, 0.05)
    assert not lift_success(True, 0.049)
    assert not lift_success(False, 0.2)


def test_reach_error_and_tolerances() -> None:
    goal = Pose((0.5, 0.0, 0.3))
    turned = Pose((0.505, 0.0, 0.3), (0.0, 0.0, math.sin(math.radians(2)), math.cos(
        math.radians(2))))  # 4 degrees about z
    pos, ang = reach_error(goal, turned)
    assert pos == pytest.approx(0.005)
    assert math.degrees(ang) == pytest.approx(4.0)
    assert reached(pos, ang, 0.01, 5.0)
    assert not reached(pos, ang, 0.01, 3.0)
    assert reach_error(goal, None) == (math.inf, math.inf)
    assert not reached(*reach_error(goal, None), 0.01, 5.0)


def test_counts_and_timings_report_what_the_end_event_carries() -> None:
    counts = Counts()
    counts.recorded(True)
    counts.recorded(False)
    counts.discarded += 1
    assert str(counts) == ("2 episodes, 1 succeeded, 1 discarded, 0 without a grasp, "
                           "0 with data missing")
    t = Timings(planning_s=0.123456, phases={"approach": 1.23456})
    assert t.info() == {"planning_s": 0.1235, "wall_s": {"approach": 1.235}}


def test_srp_approaches_are_shaped_like_the_full_stage_ones():
    """Relaxed approach: free to the stand-off behind g_app, then straight in, as approach_moves
    does for full-stage plans; random direction: one free move to g_app."""
    g_app = Pose((0.5, 0.0, 0.15), (1.0, 0.0, 0.0, 0.0))  # pointing down
    q = (0.0,) * 7
    free, linear = srp_approach_moves(Approach.RELAXED_LINEAR, g_app, q)
    assert (free.kind, linear.kind) == (MotionKind.FREE, MotionKind.LINEAR)
    assert free.joint_goal == ()  # no stand-off solution given: the planner solves IK
    stand_q = tuple(v + 1 for v in q)
    assert srp_approach_moves(Approach.RELAXED_LINEAR, g_app, q, stand_q)[0].joint_goal == stand_q
    assert linear.target == g_app
    assert free.target.position == pytest.approx((0.5, 0.0, 0.15 + STANDOFF_M))
    (only,) = srp_approach_moves(Approach.RANDOM_DIRECTION, g_app, q)
    assert (only.kind, only.target, only.joint_goal) == (MotionKind.FREE, g_app, q)
