"""The sim node's parameters (its step schedule is craft_ros.sim_schedule)."""

from __future__ import annotations

from dataclasses import dataclass

from craft_ros.catalog import resolve_objects
from craft_ros.errors import ConfigError
from craft_ros.sim_schedule import Rates
from craft_ros.types import Split
from msgs_py import contract as c
from nodes.parameters import param
from sim_bridge.world import CameraConfig


@dataclass(frozen=True)
class SimNodeConfig:
    """Parameters of the sim node."""

    seed: int = param(0, "scene seed of the next /sim/reset", lo=0, live=True)
    split: Split = param(Split.TRAIN, "object split of the next /sim/reset", live=True)
    objects: tuple[str, ...] = param(
        (), "scene pool of catalog object names; empty = every seen object")
    targets: tuple[str, ...] = param((), "target candidates; empty = the pool")
    physics_hz: int = param(240, "physics steps per sim second", lo=1, hi=10_000)
    joint_state_hz: int = param(120, "/joint_states rate (Hz); must divide physics_hz",
                                lo=1, hi=10_000)
    clock_hz: int = param(0, "/clock rate (Hz); 0 = every physics step; must divide physics_hz",
                          lo=0, hi=10_000)
    camera_hz: int = param(30, "camera frame rate (Hz); must divide physics_hz", lo=1, hi=1000)
    cameras_enabled: bool = param(True, "render and publish the cameras")
    cameras: tuple[str, ...] = param(("table", "wrist"),
                                     "which cameras render when enabled (table, wrist)")
    image_width: int = param(128, "camera image width (px)", lo=1, hi=4096)
    image_height: int = param(128, "camera image height (px)", lo=1, hi=4096)
    fov_deg: float = param(60.0, "vertical field of view of both cameras (deg)", lo=1.0, hi=179.0)
    shadows: bool = param(False, "render shadows")
    real_time_factor: float = param(0.0, "sim seconds per wall second; 0 = as fast as possible",
                                    lo=0.0)
    recorder_lead_s: float = param(
        0.25, "never run more sim seconds ahead of a live recorder; 0 = don't wait", lo=0.0)
    policy_lead_s: float = param(
        0.1, "nor ahead of a live policy (closed-loop lockstep: one policy period holds the sim "
        "at each of its steps); 0 = don't wait", lo=0.0)
    motion_lead_s: float = param(
        round(1 / 120, 9), "nor ahead of a motion node watching the sim (settling, the "
        "gripper, a hand-off): one joint-state period holds the sim at each joint state "
        "until that node has seen it; 0 = don't wait", lo=0.0)
    detector_lead_s: float = param(
        0.0, "nor ahead of a live detector (one camera period holds the sim at each table "
        "frame until it is reported); 0 = don't wait", lo=0.0)
    hold_after_goal: bool = param(
        True, "pause at the physics step an arm goal ends, before its result goes out (the "
        "lockstep: whatever the client does next starts at the same step in every run; it "
        "resumes the sim)", live=True)
    reject_invalid_goals: bool = param(
        False, "reject invalid arm goals as Jazzy's joint_trajectory_controller does (no "
        "result); false: accept and abort them at once with the error code that says why")
    pacer_warn_s: float = param(
        2.0, "wall seconds of pacer silence before a warning (and a check that it is still "
        "there: a pacer whose topic has no publisher left is not waited for)", lo=0.0)
    stall_timeout_s: float = param(
        10.0, "wall seconds of pacer silence, while the sim holds for it, before the pacer is "
        "treated as dead: the sim exits and the graph restarts (it never runs free of it)",
        lo=0.0)

    def __post_init__(self) -> None:
        if self.seed < 0:
            raise ConfigError(f"seed must be >= 0, got {self.seed}")
        for name in ("physics_hz", "joint_state_hz", "camera_hz"):
            if getattr(self, name) <= 0:
                raise ConfigError(f"{name} must be > 0, got {getattr(self, name)}")
        for name in ("joint_state_hz", "camera_hz", "clock_hz"):
            if getattr(self, name) and self.physics_hz % getattr(self, name):
                raise ConfigError(
                    f"{name}={getattr(self, name)} must divide physics_hz={self.physics_hz}")
        leads = (self.recorder_lead_s, self.policy_lead_s, self.motion_lead_s,
                 self.detector_lead_s)
        if min(leads) < 0 or not 0 < self.pacer_warn_s < self.stall_timeout_s:
            raise ConfigError("need every *_lead_s >= 0 and 0 < pacer_warn_s < stall_timeout_s")
        # Each pacer reports the stamp of the last message it saw; a lead shorter than that
        # message's period holds the sim before it publishes the next one: a deadlock.
        clock_hz = self.clock_hz or self.physics_hz
        for name, topic, hz in (("recorder_lead_s", "/clock", clock_hz),
                                ("policy_lead_s", "/joint_states", self.joint_state_hz),
                                ("motion_lead_s", "/joint_states", self.joint_state_hz),
                                ("detector_lead_s", "table camera", self.camera_hz)):
            lead = getattr(self, name)
            if 0 < lead < 1.0 / hz - 0.5 / self.physics_hz:  # the pacer's slack: half a step
                raise ConfigError(f"{name}={lead:g} is shorter than one {topic} period "
                                  f"(1/{hz} s): the sim would wait for a message it holds back")
        if self.real_time_factor < 0:
            raise ConfigError(f"real_time_factor must be >= 0, got {self.real_time_factor}")
        resolve_objects(self.objects)  # unknown names raise ConfigError
        resolve_objects(self.targets)
        CameraConfig(self.image_width, self.image_height, self.fov_deg)
        unknown = [cam for cam in self.cameras if cam not in c.CAMERAS]
        if unknown:
            raise ConfigError(f"unknown camera(s) {', '.join(unknown)} "
                              f"(known: {', '.join(c.CAMERAS)})")

    @property
    def rates(self) -> Rates:
        """The publication rates, for the step schedule."""
        return Rates(self.physics_hz, self.clock_hz, self.joint_state_hz, self.camera_hz)

    @property
    def camera(self) -> CameraConfig:
        """Camera configuration of both cameras."""
        return CameraConfig(self.image_width, self.image_height, self.fov_deg)
