"""`craft bench mix`: bags-to-cache throughput beside the raw read speed of the same files."""

from __future__ import annotations

import shutil
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from rosbags.highlevel import AnyReader

from craft_ros.bags.writer import typestore
from craft_ros.mixing.cache import CacheConfig, build_cache
from craft_ros.mixing.manifest import MixError
from craft_ros.mixing.mix import RepeatPolicy, plan_mix, write_mix


def raw_read(bags: Sequence[Path]) -> tuple[int, int, float]:
    """Read every message of the bags with AnyReader, not deserializing: (messages, payload
    bytes, seconds)."""
    t0 = time.perf_counter()
    count = payload = 0
    for bag in bags:
        with AnyReader([bag], default_typestore=typestore()) as reader:
            for _conn, _t, raw in reader.messages():
                count += 1
                payload += len(raw)
    return count, payload, time.perf_counter() - t0


def _mb_s(nbytes: int, seconds: float) -> float:
    return round(nbytes / 1e6 / seconds, 2) if seconds > 0 else 0.0


def bench_mix(full_dirs: Sequence[Path], srp_dirs: Sequence[Path], work_dir: Path | None = None,
              image_size: tuple[int, int] = (64, 64), repeats: int = 1) -> dict[str, Any]:
    """Mix every usable bag (N1 = all full-stage, N2 = all SRP), build the cache, and time it
    against a raw read of the same .mcap files; the best of `repeats` runs of each.

    The files are read once beforehand so that both measurements see a warm page cache.
    """
    if not full_dirs:
        raise MixError("bench mix needs at least one full-stage bag")
    plan = plan_mix(full_dirs, srp_dirs, None, None, cache=CacheConfig(image_size))
    bags = [Path(s["bag"]) for s in plan.manifest["sources"]]
    mcap_bytes = sum(int(f["bytes"]) for s in plan.manifest["sources"] for f in s["mcap"])
    raw_read(bags)  # warm-up
    tmp = Path(tempfile.mkdtemp(prefix="craft-bench-mix-", dir=work_dir))
    try:
        best_raw = best_cache = float("inf")
        messages = payload = frames = 0
        for i in range(max(1, repeats)):
            messages, payload, dt = raw_read(bags)
            best_raw = min(best_raw, dt)
            mix = write_mix(plan, tmp / f"mix{i}")
            info = build_cache(mix, verify=False)
            frames = info.frames
            best_cache = min(best_cache, info.seconds)
        verify_t0 = time.perf_counter()
        build_cache(tmp / "mix0", verify=True)
        with_verify = time.perf_counter() - verify_t0
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return {
        "bags": len(bags),
        "full_episodes": plan.manifest["counts"]["full"],
        "srp_episodes": plan.manifest["counts"]["srp"],
        "mcap_bytes": mcap_bytes,
        "messages": messages,
        "payload_bytes": payload,
        "frames": frames,
        "cache_image_size": list(image_size),
        "raw_read_s": round(best_raw, 4),
        "raw_read_mb_s": _mb_s(mcap_bytes, best_raw),
        "cache_build_s": round(best_cache, 4),
        "cache_build_mb_s": _mb_s(mcap_bytes, best_cache),
        "cache_build_frames_s": round(frames / best_cache, 1) if best_cache > 0 else 0.0,
        "cache_build_with_checksums_s": round(with_verify, 4),
        "cache_build_with_checksums_mb_s": _mb_s(mcap_bytes, with_verify),
        "cache_vs_raw": round(best_raw / best_cache, 3) if best_cache > 0 else 0.0,
        "repeat_pip": RepeatPolicy.AUTO.value,
    }

