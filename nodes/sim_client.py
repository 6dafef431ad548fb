"""The simulator as the task side sees it: reset to a scene, and wait for it to settle.

Simulation only (a real set-up has no /sim/reset): the task manager and the evaluator use it
to put the world into the scene of (seed, split) before each episode or trial.
"""

from __future__ import annotations

import json

from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from std_srvs.srv import Trigger

from craft_ros.errors import ConfigError, CraftError
from craft_ros.task import SceneReset
from craft_ros.types import Split
from msgs_py import contract as c
from nodes.arm import ArmInterface
from nodes.common import LoopNode
from nodes.scene_sources import GroundTruthScene


class SimClient:
    """/sim/reset with its seed and split parameters; settling waits on the sim's clock."""

    def __init__(self, node: LoopNode, arm: ArmInterface,
                 truth: GroundTruthScene | None = None) -> None:
        self.node = node
        self.arm = arm
        self.truth = truth  # with ground truth, settling waits for a newer /sim/objects
        self._set_params = node.create_client(SetParameters, "/sim/set_parameters")
        self._reset = node.create_client(Trigger, c.SIM_RESET.name)

    def reset(self, seed: int, split: Split) -> SceneReset:
        """Reset the sim to the scene of (seed, split); what it answered. The sim runs again
        afterwards (the objects settle, and a hand-off pause ends)."""
        params = [Parameter(name="seed", value=ParameterValue(
                      type=ParameterType.PARAMETER_INTEGER, integer_value=seed)),
                  Parameter(name="split", value=ParameterValue(
                      type=ParameterType.PARAMETER_STRING, string_value=split.value))]
        result = self.node.call(self._set_params, SetParameters.Request(parameters=params))
        if not all(r.successful for r in result.results):
            raise ConfigError(f"sim refused seed/split: {[r.reason for r in result.results]}")
        response = self.node.call(self._reset, Trigger.Request())
        if not response.success:
            raise CraftError(f"sim reset failed: {response.message}")
        self.arm.resume()
        return SceneReset.from_dict(json.loads(response.message))

    def wait_settled(self, after_ns: int, hold: bool = False) -> None:
        """Wait (pacing the sim) until a sample newer than after_ns has arrived: ground truth
        when this client has it, joint states otherwise. hold: see ArmInterface.paced_wait."""
        truth = self.truth
        if truth is None:
            self.arm.paced_wait(lambda: self.arm.stamp_ns > after_ns, 60.0, "objects to settle",
                                hold)
        else:
            self.arm.paced_wait(lambda: truth.stamp_ns > after_ns, 60.0, "objects to settle",
                                hold)
