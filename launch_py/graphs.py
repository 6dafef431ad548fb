"""The named graphs `craft launch` knows."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from craft_ros.types import PolicyKind
from launch_py.description import LaunchDescription, NodeSpec, OnExit
from launch_py.errors import LaunchError


def default_params(name: str) -> Path:
    """Path of a parameter file shipped in launch_py/params/."""
    return Path(__file__).resolve().parent / "params" / name


def sim_graph() -> LaunchDescription:
    """The simulator alone: everything a real robot and its cameras would publish."""
    return LaunchDescription("sim", (
        NodeSpec("nodes.sim_node", "sim", parameter_files=(default_params("sim.yaml"),),
                 use_sim_time=False),
    ))


def recorder_graph(out_dir: str = "bags") -> LaunchDescription:
    """The recorder alone (for live robots, or for re-recording a replay)."""
    return LaunchDescription("recorder", (
        NodeSpec("nodes.recorder_node", "recorder", parameters={"out_dir": out_dir}),
    ))


def replay_graph(bag: str, out_dir: str, rate: float = 0.0) -> LaunchDescription:
    """A bag replayed into a recorder (`craft replay` beside `craft launch recorder`); the
    graph ends, exit 0, when the replay is done and the recorder has closed the episode."""
    return LaunchDescription("replay", (
        *recorder_graph(out_dir).nodes,
        NodeSpec("nodes.replay_node", "replay", parameters={"bag": bag, "rate": float(rate)},
                 use_sim_time=False),
    ))


def record_graph(out_dir: str = "bags") -> LaunchDescription:
    """The simulator and the recorder: bags of whatever episodes a task side announces."""
    return LaunchDescription("record", (
        *sim_graph().nodes,
        NodeSpec("nodes.recorder_node", "recorder", parameters={"out_dir": out_dir}),
    ))


def collection_sim() -> NodeSpec:
    """The sim of a collection graph: /clock with the joint states (120 Hz) rather than every
    physics step, which halves the sim's publications and executor passes; nothing in a
    collection acts between joint states."""
    sim = sim_graph().nodes[0]
    return NodeSpec(sim.module, sim.name, parameter_files=sim.parameter_files,
                    parameters={"clock_hz": 120}, use_sim_time=False)


def collect_full_graph(out_dir: str = "bags", **task: object) -> LaunchDescription:
    """Full-stage collection: sim, recorder, planner, grasp executor, task manager.

    The task manager exits when its episodes are done, which ends the graph (exit 0).
    """
    seed = int(task.get("first_seed", 0))  # type: ignore[call-overload]
    return LaunchDescription("collect_full", (
        collection_sim(),
        NodeSpec("nodes.recorder_node", "recorder", parameters={"out_dir": out_dir}),
        NodeSpec("nodes.planner_node", "planner", parameters={"seed": seed}),
        NodeSpec("nodes.grasp_executor_node", "grasp_executor", parameters={"seed": seed}),
        NodeSpec("nodes.task_manager_node", "task_manager", parameters=dict(task)),
    ))


def collect_srp_graph(out_dir: str = "bags", **task: object) -> LaunchDescription:
    """SRP-only collection from perception: sim, recorder, detector, sampler, planner (depth
    scene), task manager. No node but the sim touches /sim/... ground truth."""
    seed = int(task.get("first_seed", 0))  # type: ignore[call-overload]
    return LaunchDescription("collect_srp", (
        collection_sim(),
        NodeSpec("nodes.recorder_node", "recorder", parameters={"out_dir": out_dir}),
        NodeSpec("nodes.detector_node", "detector"),
        NodeSpec("nodes.approach_sampler_node", "approach_sampler",
                 parameters={"seed": seed, **({"grasp_cache": task["grasp_cache"]}
                                              if "grasp_cache" in task else {})}),
        NodeSpec("nodes.planner_node", "planner",
                 parameters={"seed": seed, "scene_source": "depth"}),
        NodeSpec("nodes.task_manager_node", "task_manager",
                 parameters={**task, "kind": "srp"}),
    ))


def eval_graph(out_dir: str = "bags", checkpoint: str = "",
               policy_kind: PolicyKind = PolicyKind.VISION,
               rate_hz: float = 30.0, detect_hz: int = 2,
               **evaluator: object) -> LaunchDescription:
    """Closed-loop evaluation: sim, recorder (if evaluator record), planner (near init only),
    detector (state policies), policy, evaluator.

    Only what the policy consumes is rendered: a state policy needs the table camera for the
    detector, at detect_hz (the target stands still until grasped, and the policy holds the
    latest estimate); a vision policy both cameras at 30 Hz. The sim never runs
    past a policy step before the policy has acted on it (lockstep).
    """
    seed = int(evaluator.get("first_seed", 0))  # type: ignore[call-overload]
    record = bool(evaluator.get("record", True))
    near = evaluator.get("init") == "near"
    state = policy_kind is PolicyKind.STATE
    sim = sim_graph().nodes[0]
    joint_hz = 120  # the sim's default
    sim_params: dict[str, object] = {}
    if state:
        # The sim holds at each table frame until the detector has reported it.
        sim_params |= {"cameras": ["table"], "camera_hz": detect_hz,
                       "detector_lead_s": round(1.0 / detect_hz, 9)}
    if not near:
        # Nothing watches trajectories step by step (near init's planner does): state and
        # clock at 30 Hz do, three ticks per 10 Hz policy step; the evaluator paces on them.
        joint_hz = 30
        sim_params |= {"clock_hz": joint_hz, "joint_state_hz": joint_hz,
                       "motion_lead_s": round(1.0 / joint_hz, 9)}
    # Lockstep: the sim holds at each policy step until the policy has acted on it. Off the
    # joint-state grid the policy ticks on the first state past its step: one more period.
    aligned = abs(joint_hz / rate_hz - round(joint_hz / rate_hz)) < 1e-9
    sim_params["policy_lead_s"] = round(1.0 / rate_hz + (0 if aligned else 1.0 / joint_hz), 9)
    nodes = [NodeSpec(sim.module, sim.name, parameter_files=sim.parameter_files,
                      parameters=sim_params, use_sim_time=False)]
    if record:
        nodes.append(NodeSpec("nodes.recorder_node", "recorder", parameters={"out_dir": out_dir}))
    if near:
        nodes.append(NodeSpec("nodes.planner_node", "planner", parameters={"seed": seed}))
    if state:
        nodes.append(NodeSpec("nodes.detector_node", "detector"))
    nodes += [
        NodeSpec("nodes.policy_node", "policy",
                 parameters={"checkpoint": checkpoint, "rate_hz": rate_hz}),
        NodeSpec("nodes.evaluator_node", "evaluator", parameters={
            **evaluator, "episode_subscribers": 1 + int(record),
            "instruction_subscribers": 1 + int(record) + int(state)}),
    ]
    return LaunchDescription("eval", tuple(nodes))


def with_viewer(desc: LaunchDescription, port: int, episodes: int = 0,
                on_exit: OnExit = OnExit.SHUTDOWN) -> LaunchDescription:
    """The graph with the live view (nodes/viewer_node.py) serving it on 127.0.0.1:port;
    episodes: what the graph is to record, for the view's progress (0: not known).
    on_exit IGNORE: a viewer that dies leaves the graph running (a collection's data matters
    more than its view)."""
    viewer = NodeSpec("nodes.viewer_node", "viewer", on_exit=on_exit, use_sim_time=False,
                      parameters={"port": port, "episodes": episodes})
    return LaunchDescription(desc.name, (*desc.nodes, viewer))


GRAPHS: dict[str, Callable[[], LaunchDescription]] = {
    "sim": sim_graph,
    "record": record_graph,
    "recorder": recorder_graph,
    "collect_full": collect_full_graph,
    "collect_srp": collect_srp_graph,
}


def get_graph(name: str) -> LaunchDescription:
    """Graph by name; LaunchError listing the known ones otherwise."""
    try:
        return GRAPHS[name]()
    except KeyError:
        raise LaunchError(f"unknown graph {name!r} (known: {', '.join(sorted(GRAPHS))})") from None
