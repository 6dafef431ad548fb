"""Mixing real recorded bags end to end: manifest, cache, Dataset, segmenter and bad input."""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import torch

import craft_cli.main as craft_main
from craft_ros.mixing.actions import ActionConfig, ActionMode, action_labels
from craft_ros.mixing.bench import bench_mix
from craft_ros.mixing.cache import (
    ARRAYS,
    CACHE_DIR,
    CacheConfig,
    CacheError,
    build_cache,
    cache_status,
    ensure_cache,
    open_cache,
)
from craft_ros.mixing.episodes import STAGE_CODES, load_trajectory, scan_bag
from craft_ros.types import Stage
from launch_py.graphs import record_graph
from policies.dataset import MixDataset, stage_sampler
from tests.conftest import craft_inprocess
from tests.craft_ros.mixing.bagmaker import move_bags, running

pytestmark = pytest.mark.graph



@dataclass(frozen=True)
class Bags:
    root: Path
    full: Path  # 2 full-stage episodes
    srp: Path  # 4 SRP episodes
    cam96: Path  # 1 SRP episode with 96x96 cameras
    bad: Path  # a truncated copy and an incomplete copy
    targets: tuple[str, str]


@pytest.fixture(scope="module")
def bags(tmp_path_factory: pytest.TempPathFactory) -> Bags:
    root = tmp_path_factory.mktemp("mixbags")
    with running(record_graph(str(root / "rec")), root / "logs") as task:
        a, b = task.objects()[:2]
        task.full_episode("full_0", a, srp=0.4, pip=0.4, after=0.3, delta=0.3)
        task.full_episode("full_1", b, srp=0.3, pip=0.4, after=0.3, delta=-0.3)
        for i in range(4):
            task.srp_episode(f"srp_{i}", (a, b)[i % 2], seconds=0.4, delta=0.15 * (i - 1.5))
    move_bags(root / "rec", root / "full", ["full_0", "full_1"])
    srp = move_bags(root / "rec", root / "srp", [f"srp_{i}" for i in range(4)])
    desc = record_graph(str(root / "rec96")).with_overrides("sim", image_width=96,
                                                            image_height=96)
    with running(desc, root / "logs96") as task:
        task.srp_episode("srp_96", a, seconds=0.3, delta=0.1)
    move_bags(root / "rec96", root / "cam96", ["srp_96"])
    bad = root / "bad"
    bad.mkdir()
    trunc = bad / "srp_truncated"
    shutil.copytree(srp[0], trunc)
    (mcap,) = trunc.glob("*.mcap")
    os.truncate(mcap, mcap.stat().st_size // 2)
    inc = bad / "srp_incomplete"
    shutil.copytree(srp[1], inc)
    (inc / "metadata.yaml").unlink()
    side = json.loads((inc / "craft_episode.json").read_text())
    side.update(status="incomplete", info={"interrupted": "recorder died while writing"})
    (inc / "craft_episode.json").write_text(json.dumps(side))
    return Bags(root, root / "full", root / "srp", root / "cam96", bad, (a, b))


def craft(capsys: pytest.CaptureFixture[str], *argv: object) -> tuple[int, str, str]:
    """Run `craft ...` in-process."""
    return craft_inprocess(capsys, *argv)


def mix_args(bags: Bags, out: Path, *extra: object) -> list[object]:
    return ["mix", "--full", bags.full, "--srp", bags.srp, bags.bad, "--n1", 2, "--n2", 4,
            "--out", out, *extra]


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_real_bags_load_as_aligned_trajectories(bags):
    traj = load_trajectory(bags.full / "full_0")
    assert traj.table is not None
    assert traj.wrist is not None
    assert traj.n_frames > 20
    assert traj.table.shape == (traj.n_frames, 128, 128, 3) == traj.wrist.shape
    assert traj.table.dtype == np.uint8
    assert traj.table.std() > 1
    assert traj.stages is not None
    assert traj.target_pos is not None
    assert traj.command_q is not None
    assert traj.command_width is not None
    assert np.all(np.diff(traj.stamps_ns) > 0)
    assert traj.info["max_skew_ns"]["joint_states"] <= 10_000_000
    pip = traj.stages == STAGE_CODES[Stage.PIP]
    assert pip.any()
    assert not pip[0]
    assert not pip[-1]
    assert traj.gripper_width[pip].min() < 0.01 < traj.gripper_width[~pip].max()
    assert np.ptp(traj.ee_pos, axis=0).max() > 0.02  # the arm moved
    # Target-pose labels from the recorded arm commands (forward kinematics) track the state
    # labels closely here, since the sim follows its commands within millimetres.
    state = action_labels(traj, ActionConfig(chunk=1))
    target = action_labels(traj, ActionConfig(ActionMode.TARGET, chunk=1))
    assert np.isfinite(target).all()
    assert np.abs(target[:-1, 0, :3] - state[:-1, 0, :3]).max() < 0.01
    scan = scan_bag(bags.cam96 / "srp_96")
    assert (scan.cameras["table"].width, scan.cameras["wrist"].height) == (96, 96)
    assert scan.cameras["table"].rate_hz == pytest.approx(30.0, rel=1e-3)


def test_mix_end_to_end_manifest_cache_dataset_and_determinism(bags, tmp_path, capsys):
    out = tmp_path / "mix"
    code, stdout, stderr = craft(capsys, *mix_args(bags, out, "--seed", 3, "--image-size",
                                                   32, 24, "--chunk", 3))
    assert code == 0, stderr
    assert "p_srp = 0.667" in stdout
    assert re.search(r"skipped .*srp_truncated \(srp\): ", stderr), stderr
    assert re.search(r"skipped .*srp_incomplete \(srp\): .*incomplete", stderr), stderr
    m = json.loads((out / "manifest.json").read_text())
    assert (out / "manifest.json").read_text().startswith("{\n  ")  # human-readable
    assert m["counts"] == {"full": 2, "srp": 4, "tasks": []}
    assert m["p_srp"] == pytest.approx(4 / 6)
    assert m["repeat_factor"] == 2
    assert m["arguments"]["seed"] == m["seed"] == 3
    assert len(m["skipped"]) == 2
    kinds = sorted(ep["kind"] for ep in m["episodes"])
    assert kinds == ["full"] * 2 + ["srp"] * 4
    for ep in m["episodes"]:
        stages = [s["stage"] for s in ep["segments"]]
        repeats = [s["repeat"] for s in ep["segments"]]
        if ep["kind"] == "full":
            assert stages == ["SRP", "PIP", "SRP"]
            assert repeats == [1, 2, 1]
        else:
            assert stages == ["SRP"]
            assert repeats == [1]
        assert sum(s["frames"] for s in ep["segments"]) == ep["frames"]
    assert len(m["sources"]) == 6
    for src in m["sources"]:
        assert src["mcap"], src
        for f in src["mcap"]:
            assert f["sha256"] == sha256(Path(src["bag"]) / f["file"])
    pip, srp = m["totals"]["PIP"], m["totals"]["SRP"]
    assert (pip["episodes"], pip["segments"], pip["segments_repeated"]) == (2, 2, 4)
    assert (srp["episodes"], srp["segments"], srp["segments_repeated"]) == (6, 8, 8)
    assert pip["frames_repeated"] == 2 * pip["frames"] > 0
    # The cache.
    assert cache_status(out) is None
    cache = open_cache(out)
    n = sum(ep["frames"] for ep in m["episodes"])
    assert cache.frames == n == pip["frames"] + srp["frames"]
    assert cache["table"].shape == (n, 24, 32, 3) == cache["wrist"].shape
    assert cache["table"].dtype == np.uint8
    assert cache["proprio"].shape == (n, 17)
    assert cache["actions"].shape == (n, 3, 7)
    assert isinstance(cache["table"], np.memmap)
    assert int((cache["stage"] == STAGE_CODES[Stage.PIP]).sum()) == pip["frames"]
    assert int(cache["weight"].sum()) == pip["frames_repeated"] + srp["frames_repeated"]
    assert set(np.unique(cache["actions"][..., 6])) <= {0.0, 1.0}
    # The Dataset: PIP frames appear twice.
    ds = MixDataset(out)
    assert len(ds) == int(cache["weight"].sum())
    item = ds[0]
    assert item["table"].shape == (3, 24, 32)
    assert item["table"].dtype == torch.uint8
    assert item["wrist"].shape == (3, 24, 32)
    assert item["proprio"].shape == (17,)
    assert item["actions"].shape == (3, 7)
    assert item["stage"].dtype == torch.int64
    assert item["instruction"].startswith("pick up the")
    tok = MixDataset(out, tokenizer=lambda s: [len(w) for w in s.split()])
    assert tok[0]["instruction"].dtype == torch.int64
    sampler = stage_sampler(ds, {Stage.SRP: 0.5, Stage.PIP: 0.5}, num_samples=4000,
                            generator=torch.Generator().manual_seed(0))
    drawn = ds.stages[list(sampler)]
    assert 0.45 < float(np.mean(drawn == STAGE_CODES[Stage.PIP])) < 0.55
    batch = next(iter(torch.utils.data.DataLoader(ds, batch_size=5, sampler=sampler)))
    assert batch["table"].shape == (5, 3, 24, 32)
    assert len(batch["instruction"]) == 5
    # Same arguments, same manifest.
    again = tmp_path / "again"
    code, _, stderr = craft(capsys, *mix_args(bags, again, "--seed", 3, "--image-size", 32, 24,
                                              "--chunk", 3, "--no-cache"))
    assert code == 0, stderr
    assert (again / "manifest.json").read_text() == (out / "manifest.json").read_text()
    code, stdout, _ = craft(capsys, "mix", "--stats", out, "--plot", tmp_path / "stats.png")
    assert code == 0
    assert re.search(r"^PIP\s+2\s+2\s+4\s", stdout, re.M), stdout
    assert "cache: fresh" in stdout
    assert (tmp_path / "stats.png").read_bytes()[:4] == b"\x89PNG"


def test_per_task_and_repeat_policies(bags, tmp_path, capsys):
    out = tmp_path / "per_task"
    code, _, stderr = craft(capsys, "mix", "--full", bags.full, "--srp", bags.srp, "--n1", 1,
                            "--n2", 2, "--per-task", "--repeat-pip", "full", "--out", out,
                            "--no-cache")
    assert code == 0, stderr
    m = json.loads((out / "manifest.json").read_text())
    assert m["counts"]["tasks"] == sorted(bags.targets)
    for task in bags.targets:
        eps = [ep for ep in m["episodes"] if ep["target"] == task]
        assert sorted(ep["kind"] for ep in eps) == ["full", "srp", "srp"]
    full_repeats = [s["repeat"] for ep in m["episodes"] if ep["kind"] == "full"
                    for s in ep["segments"]]
    assert full_repeats == [2] * 6
    out = tmp_path / "none"
    code, _, stderr = craft(capsys, "mix", "--full", bags.full, "--srp", bags.srp, "--n1", 2,
                            "--n2", 4, "--repeat-pip", "none", "--out", out, "--no-cache")
    assert code == 0, stderr
    m = json.loads((out / "manifest.json").read_text())
    repeats = [s["repeat"] for ep in m["episodes"] for s in ep["segments"]]
    assert len(repeats) == 10
    assert set(repeats) == {1}


def test_bad_input_exits_2_and_writes_nothing(bags, tmp_path, capsys):
    out = tmp_path / "mix"
    code, _, stderr = craft(capsys, "mix", "--full", bags.full, bags.cam96, "--srp", bags.srp,
                            bags.bad, "--n1", 2, "--n2", 5, "--out", out)
    assert code == 2
    assert re.search(r"skipped .*srp_96 \(full\): a srp episode, not full", stderr), stderr
    assert "too few episodes: 5 SRP episodes requested, 4 usable" in stderr
    assert "skipped" in stderr
    assert not out.exists()
    code, _, stderr = craft(capsys, "mix", "--full", bags.full, "--srp", bags.srp, bags.cam96,
                            "--n1", 1, "--n2", 1, "--out", out)
    assert code == 2
    assert "image sizes differ" in stderr
    assert "96x96 in 1 bag(s) (srp_96)" in stderr, stderr
    assert not out.exists()
    code, _, stderr = craft(capsys, "mix", "--full", tmp_path / "nowhere", "--n1", 1, "--n2", 0,
                            "--out", out)
    assert code == 2
    assert "no such bag or directory" in stderr
    assert not out.exists()
    out.mkdir()
    code, _, stderr = craft(capsys, *mix_args(bags, out))
    assert code == 2
    assert "exists already" in stderr
    assert list(out.iterdir()) == []
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mix"]


def test_segment_command_reports_agreement_with_recorded_tags(bags, tmp_path, capsys):
    out = tmp_path / "seg"
    code, stdout, stderr = craft(capsys, "segment", bags.full, bags.srp, "--out", out)
    assert code == 0, stderr
    match = re.search(r"agreement with recorded tags: ([\d.]+)% of (\d+) frames", stdout)
    assert match, stdout
    print(stdout)
    assert float(match.group(1)) >= 90.0
    files = sorted(p.name for p in out.iterdir())
    assert files == ["full_0.json", "full_1.json"] + [f"srp_{i}.json" for i in range(4)]
    pred = json.loads((out / "full_0.json").read_text())
    assert len(pred["stages"]) == pred["frames"] == len(pred["recorded"])
    assert [s[2] for s in pred["segments"]] == ["SRP", "PIP", "SRP"]
    assert pred["agreement"]["frames"] == pred["frames"]


def test_missing_stale_and_changed_caches(bags, tmp_path):
    src = tmp_path / "src"
    shutil.copytree(bags.full, src / "full")
    shutil.copytree(bags.srp / "srp_2", src / "srp" / "srp_2")
    out = tmp_path / "mix"
    code = craft_main_run(["mix", "--full", src / "full", "--srp", src / "srp", "--n1", 2,
                           "--n2", 1, "--out", out, "--no-cache", "--image-size", 16, 16])
    assert code == 0
    assert cache_status(out) == "missing"
    lines: list[str] = []
    info = ensure_cache(out, progress=lines.append)
    assert info.rebuilt
    assert info.frames > 0
    assert info.mb_per_s > 0
    assert any("MB/s" in ln for ln in lines)
    assert not ensure_cache(out).rebuilt
    (out / CACHE_DIR / "weight.npy").unlink()
    assert cache_status(out) is not None
    assert "weight" in str(cache_status(out))
    assert ensure_cache(out).rebuilt
    other = CacheConfig((16, 16), ActionConfig(chunk=2))
    assert cache_status(out, other) is not None
    assert "stale" in str(cache_status(out, other))
    assert ensure_cache(out, other).rebuilt
    assert open_cache(out, other)["actions"].shape[1] == 2
    assert all((out / CACHE_DIR / f"{a}.npy").exists() for a in ARRAYS)
    (mcap,) = (src / "srp" / "srp_2").glob("*.mcap")
    with open(mcap, "ab") as f:
        f.write(b"\0")
    with pytest.raises(CacheError, match=r"srp_2\.mcap changed since the mix was made"):
        build_cache(out)


def craft_main_run(argv: list[object]) -> int:
    """craft ... without capturing (for tests that only need the exit status)."""
    try:
        craft_main.main([str(a) for a in argv])
    except SystemExit as e:
        return int(e.code or 0)
    return 0


def test_bench_mix_measures_cache_build_beside_raw_read(bags, tmp_path):
    result = bench_mix([bags.full], [bags.srp], work_dir=tmp_path)
    assert result["bags"] == 6
    assert result["frames"] > 0
    assert result["raw_read_mb_s"] > 0
    assert result["cache_build_mb_s"] > 0
    assert result["mcap_bytes"] == sum(p.stat().st_size for d in (bags.full, bags.srp)
                                       for p in d.glob("*/*.mcap"))
    assert list(tmp_path.iterdir()) == []  # the bench cleans up
