"""What every task-side flow (full, SRP, eval) drives: the node's arm and the sim, recorder
and motion clients, composed once per node."""

from __future__ import annotations

from dataclasses import dataclass

from nodes.arm import ArmInterface
from nodes.common import LoopNode
from nodes.motion_client import MotionClient
from nodes.recorder_client import RecorderClient
from nodes.scene_sources import GroundTruthScene
from nodes.sim_client import SimClient


@dataclass(frozen=True)
class TaskSide:
    """The clients a flow shares."""

    node: LoopNode
    arm: ArmInterface
    sim: SimClient
    recorder: RecorderClient
    motion: MotionClient

    @staticmethod
    def of(node: LoopNode, recorder_timeout_s: float, truth: GroundTruthScene | None = None,
           record: bool = True) -> TaskSide:
        """The clients of a node (truth: settle on ground truth; record: a recorder confirms
        every episode)."""
        arm = ArmInterface(node)
        return TaskSide(node, arm, SimClient(node, arm, truth),
                        RecorderClient(node, recorder_timeout_s, record), MotionClient(node))
