"""Load an exported dataset with LeRobot's own reader; print what it sees as one JSON line.

Run with a Python that has lerobot (not the project's venv: lerobot 0.4 pins torch < 2.11):
    /tmp/lerobot-venv/bin/python tests/craft_ros/export/lerobot_load.py DS [REPO_ID]
"""

import collections
import json
import sys

import torch

# torchvision's PyPI wheel is a CUDA build whose C ops cannot load beside a CPU torch; it then
# still registers fake kernels for these two ops. Defining them lets `import torchvision`
# (transforms, io) work; nothing in LeRobot's dataset code calls them.
_lib = torch.library.Library("torchvision", "DEF")
_lib.define("nms(Tensor dets, Tensor scores, float iou_threshold) -> Tensor")
_lib.define("qnms(Tensor dets, Tensor scores, float iou_threshold) -> Tensor")

from lerobot.datasets.lerobot_dataset import LeRobotDataset  # noqa: E402


def main() -> None:
    root = sys.argv[1]
    repo_id = sys.argv[2] if len(sys.argv) > 2 else "craft-ros/episodes"
    ds = LeRobotDataset(repo_id, root=root)
    per_episode = collections.defaultdict(collections.Counter)
    for ep, sub in zip(ds.hf_dataset["episode_index"], ds.hf_dataset["subtask_index"],
                       strict=True):
        per_episode[int(ep)][int(sub)] += 1
    first, last = ds[0], ds[len(ds) - 1]
    shapes = {k: list(v.shape) for k, v in first.items() if hasattr(v, "shape")}
    print(json.dumps({
        "episodes": ds.num_episodes, "frames": ds.num_frames, "fps": ds.fps,
        "features": sorted(ds.features), "camera_keys": ds.meta.camera_keys,
        "video_keys": ds.meta.video_keys, "shapes": shapes,
        "subtasks": [str(s) for s in ds.meta.subtasks.index],
        "tasks": [str(t) for t in ds.meta.tasks.index],
        "subtask_counts": {str(k): dict(v) for k, v in sorted(per_episode.items())},
        "first": {"task": first["task"], "subtask": first["subtask"],
                  "timestamp": float(first["timestamp"])},
        "last": {"task": last["task"], "subtask": last["subtask"],
                 "timestamp": float(last["timestamp"])},
    }))


if __name__ == "__main__":
    main()
