"""Trial results: the JSON-lines files evaluator nodes append to, one row per trial."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

RESULTS_DIR = "results"


def read_results(results_dir: Path) -> list[dict[str, Any]]:
    """Trial rows of every evaluator's file in results_dir, whichever pool wrote it."""
    rows: list[dict[str, Any]] = []
    for f in sorted(Path(results_dir).glob("worker*.jsonl")):
        rows += read_results_file(f)
    return rows


def read_results_file(f: Path) -> list[dict[str, Any]]:
    """Trial rows of one evaluator's JSON-lines file ([] if it does not exist; a torn last
    line is skipped)."""
    rows: list[dict[str, Any]] = []
    if f.exists():
        for line in f.read_text().splitlines():
            try:
                d = json.loads(line)
            except json.JSONDecodeError:
                continue
            info = d.get("info", {})
            rows.append({"episode_id": d.get("episode_id"), "object": d.get("target"),
                         "success": bool(d.get("success")), "score": float(d.get("score") or 0),
                         "outcome": info.get("outcome", "?"), "init": info.get("init"),
                         "seed": d.get("seed"),
                         **{k: info[k] for k in ("lift_m", "closest_m", "path_m", "trial_wall_s",
                                                 "trial_sim_s") if k in info}})
    return rows


def done_seeds(results_dir: Path) -> set[int]:
    """Trial seeds with a result: done, and never run again (the one resume rule)."""
    return {int(r["seed"]) for r in read_results(results_dir) if r.get("seed") is not None}


def end_torn_line(f: Path) -> None:
    """Let a file whose last line was torn (its writer killed) take new lines of their own."""
    if f.exists() and not f.read_bytes().endswith(b"\n") and f.stat().st_size:
        with open(f, "a") as handle:
            handle.write("\n")
