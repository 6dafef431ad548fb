"""The policy node's controllers: one tick at a time, from a policy's chunks to commands."""

from __future__ import annotations

import numpy as np

from craft_ros.kinematics import fk_pose, pose_error
from craft_ros.policy_control import StateController, VisionController
from craft_ros.scene import HOME_Q
from tests.craft_ros.test_chunk_control import chunk

Q9 = np.array([*HOME_Q, 0.04, 0.04])  # open fingers
TARGET = (0.5, 0.0, 0.05)


class Chunks:
    """A policy that predicts a given chunk (what it saw is kept)."""

    def __init__(self, c: np.ndarray) -> None:
        self.chunk = c
        self.seen: list[tuple[object, ...]] = []

    def act(self, *inputs: object) -> np.ndarray:
        self.seen.append(inputs)
        return self.chunk


def test_state_ticks_open_first_hold_without_a_target_then_command_horizon_steps():
    policy = Chunks(chunk(0.01))
    ctl = StateController(policy, rate_hz=10.0, horizon=2, ensemble_m=0.01, ensemble_window=4)
    ee = fk_pose(Q9[:7])
    cmd = ctl.tick(0, Q9, ee, "pick", None)
    assert cmd.gripper_open is True  # episodes start open, commanded once
    assert cmd.waypoints == ()
    assert policy.seen == []  # no detection yet: nothing is predicted
    cmd = ctl.tick(100_000_000, Q9, ee, "pick", TARGET)
    assert cmd.gripper_open is None
    assert cmd.period_s == 0.1
    assert len(cmd.waypoints) == 2
    np.testing.assert_allclose(cmd.start, Q9[:7])
    want = ee.position[0] + 0.02
    assert np.linalg.norm(pose_error(cmd.waypoints[-1], type(ee)(
        (want, *ee.position[1:]), ee.orientation))) < 1e-3
    assert ctl.k == 1


def test_state_gripper_change_holds_the_arm_until_the_fingers_settle():
    ctl = StateController(Chunks(chunk(0.01, p_open=0.0)), 10.0, 2, 0.01, 4)
    ee = fk_pose(Q9[:7])
    ctl.tick(0, Q9, ee, "pick", TARGET)  # open, then the chunk says close
    cmd = ctl.tick(100_000_000, Q9, ee, "pick", TARGET)
    assert cmd.gripper_open is None  # commanded once already, at the first tick
    ctl.reset(3)
    first = ctl.tick(0, Q9, ee, "pick", TARGET)
    assert first.gripper_open is False  # reset: open is implied, the chunk closes
    assert len(first.waypoints) == 1
    assert first.period_s == 0.05
    np.testing.assert_allclose(first.waypoints[0], Q9[:7])  # hold where it is
    # Fingers still moving: wait, no prediction.
    closing = Q9.copy()
    closing[7:] = 0.03
    assert ctl.tick(100_000_000, closing, ee, "pick", TARGET).waypoints == ()
    assert ctl.k == 1


def test_vision_commands_the_chunk_pose_and_a_gripper_change_once():
    policy = Chunks(chunk(0.01, n=4, p_open=0.0))
    ctl = VisionController(policy, rate_hz=10.0, horizon=2, max_step_m=0.025)
    ee = fk_pose(Q9[:7])
    image = np.zeros((8, 8, 3), np.uint8)
    cmd = ctl.tick(Q9, ee, "pick", image, image)
    assert cmd.gripper_open is False
    assert cmd.period_s == 0.2  # two steps at 10 Hz
    (goal,) = cmd.waypoints
    # Relative steps of 1 and 2 cm sum to 3 cm, clamped to max_step_m.
    want = type(ee)((ee.position[0] + 0.025, *ee.position[1:]), ee.orientation)
    assert np.linalg.norm(pose_error(goal, want)) < 1e-3
    proprio = policy.seen[0][2]
    assert proprio.shape == (17,)
    assert proprio[9] == np.float32(0.08)  # the opening, as in the training cache
    assert ctl.tick(Q9, ee, "pick", image, image).gripper_open is None
