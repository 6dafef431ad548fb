"""What every task-side flow (full, SRP, eval) drives: the node's arm and the sim, recorder
and motion clients, composed once per node."""

from __future__ import annotations

from dataclasses import dataclass

from craft_ros.motion import RequestIds
from nodes.arm import ArmInterface
from nodes.common import LoopNode
from nodes.motion_client import MotionClient
from nodes.recorder_client import RecorderClient
from nodes.scene_sources import GroundTruthScene
from nodes.sim_client import SimClient


@dataclass(frozen=True)
class TaskSide:
    """The clients a flow shares; ids is the node's one sequence of request ids."""

    node: LoopNode
    arm: ArmInterface
    sim: SimClient
    recorder: RecorderClient
    motion: MotionClient
    ids: RequestIds

    @staticmethod
    def of(node: LoopNode, recorder_timeout_s: float, truth: GroundTruthScene | None = None,
           record: bool = True) -> TaskSide:
        """The clients of a node (truth: settle on ground truth; record: a recorder confirms
        every episode)."""
        arm = ArmInterface(node)
        ids = RequestIds(node.get_name())
        return TaskSide(node, arm, SimClient(node, arm, truth),
                        RecorderClient(node, recorder_timeout_s, record),
                        MotionClient(node, ids), ids)
