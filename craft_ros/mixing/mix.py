"""D_mix: N1 full-stage episodes plus N2 independent SRP episodes, with PIP repeating.

Every input bag is validated before anything is written (missing, corrupt, incomplete or
mismatched bags are skipped with a per-bag report; too few episodes or different cameras refuse
the whole mixture). The selection is drawn with a seeded numpy Generator, overall or per task
(target object). With RepeatPolicy.AUTO the PIP segments of the full-stage episodes appear
floor(N2/N1) times (at least once), the paper's best balancing; FULL repeats whole full-stage
episodes instead; NONE repeats nothing. p_srp = N2 / (N1 + N2); above 0.8 the paper finds
extra SRP data stops paying off, so plan_mix warns.
"""

from __future__ import annotations

import os
import shutil
from collections import Counter, defaultdict
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path
from typing import Any

import numpy as np

from craft_ros.atomic import dump_json, temporary_for, write_text_atomic
from craft_ros.bags.errors import BagError
from craft_ros.bags.layout import list_bags
from craft_ros.bags.reader import verify_bag
from craft_ros.episode import EpisodeSummary
from craft_ros.mixing.cache import CacheConfig
from craft_ros.mixing.episodes import (
    BagScan,
    CameraSpec,
    EpisodeLoadError,
    frame_segments,
    scan_bag,
)
from craft_ros.mixing.manifest import FORMAT, MANIFEST, MixError, sha256_file
from craft_ros.types import EpisodeKind, Stage

P_SRP_WARN = 0.8
RATE_TOLERANCE = 0.01  # relative


class RepeatPolicy(Enum):
    """How full-stage data is repeated to balance the SRP surplus."""

    AUTO = "auto"  # PIP segments of full episodes, floor(N2/N1) times
    FULL = "full"  # whole full-stage episodes, floor(N2/N1) times
    NONE = "none"


def p_srp(n1: int, n2: int) -> float:
    """Share of independent SRP episodes, N2 / (N1 + N2)."""
    return n2 / (n1 + n2) if n1 + n2 else 0.0


def p_srp_warning(n1: int, n2: int) -> str | None:
    """The warning for p_srp above 0.8 (N2 > 4 N1), else None."""
    ratio = p_srp(n1, n2)
    if ratio <= P_SRP_WARN:
        return None
    return (f"p_srp = {ratio:.3f} > {P_SRP_WARN}: the paper finds that more than N2 = 4*N1 "
            f"independent SRP episodes costs success (N1={n1}, N2={n2})")


def repeat_factor(n1: int, n2: int) -> int:
    """floor(N2 / N1), at least 1 (a repeat count is how often a segment appears in total)."""
    if n1 < 1:
        raise MixError("need at least one full-stage episode (N1 >= 1)")
    return max(1, n2 // n1)


def segment_repeats(stages: Sequence[Stage], kind: EpisodeKind, policy: RepeatPolicy,
                    factor: int) -> tuple[int, ...]:
    """Repeat count of each segment of an episode."""
    if kind is not EpisodeKind.FULL or policy is RepeatPolicy.NONE:
        return tuple(1 for _ in stages)
    if policy is RepeatPolicy.FULL:
        return tuple(factor for _ in stages)
    return tuple(factor if s is Stage.PIP else 1 for s in stages)


@dataclass(frozen=True)
class Candidate:
    """A usable episode: its bag (the identity), id, kind and task (target object)."""

    bag: str
    episode_id: str
    kind: EpisodeKind
    target: str


@dataclass(frozen=True)
class Selection:
    """The chosen episodes, in a deterministic order."""

    full: tuple[Candidate, ...]
    srp: tuple[Candidate, ...]
    tasks: tuple[str, ...] = ()  # per task: the tasks, else empty


def _order(pool: Sequence[Candidate]) -> list[Candidate]:
    return sorted(pool, key=lambda x: (x.target, x.episode_id, x.bag))


def _draw(seed: int, stream: str, pool: list[Candidate], n: int) -> list[Candidate]:
    """The first n of one seeded shuffle of the pool: a smaller draw is a subset of a larger
    one (the N1 points of a sweep are nested), and each pool (full-stage or SRP, per task) has
    its own stream, so how many SRP episodes are drawn never changes the full-stage ones."""
    key = [seed, *(ord(ch) for ch in stream)]
    order = np.random.default_rng(key).permutation(len(pool))[:n]
    return [pool[i] for i in sorted(int(i) for i in order)]


def select_episodes(full: Sequence[Candidate], srp: Sequence[Candidate], n1: int, n2: int,
                    seed: int, per_task: bool = False,
                    srp_tasks: Sequence[str] | None = None) -> Selection:
    """Draw N1 full-stage and N2 SRP episodes (per task: that many of each per target with
    full-stage episodes; with srp_tasks, N2 SRP of exactly those targets instead, which may
    have no full-stage episodes, e.g. a novel object)."""
    if n1 < 1 or n2 < 0:
        raise MixError(f"need N1 >= 1 and N2 >= 0, got N1={n1} N2={n2}")
    fpool, spool = _order(full), _order(srp)
    if not per_task:
        short = []
        if len(fpool) < n1:
            short.append(f"{n1} full-stage episodes requested, {len(fpool)} usable")
        if len(spool) < n2:
            short.append(f"{n2} SRP episodes requested, {len(spool)} usable")
        if short:
            raise MixError("too few episodes: " + "; ".join(short))
        return Selection(tuple(_draw(seed, "full", fpool, n1)),
                         tuple(_draw(seed, "srp", spool, n2)))
    tasks = sorted({x.target for x in fpool})
    if not tasks:
        raise MixError("too few episodes: no usable full-stage episode, so no task")
    by_f: dict[str, list[Candidate]] = defaultdict(list)
    by_s: dict[str, list[Candidate]] = defaultdict(list)
    for x in fpool:
        by_f[x.target].append(x)
    for x in spool:
        by_s[x.target].append(x)
    chosen_srp_tasks = sorted(tasks if srp_tasks is None else set(srp_tasks)) if n2 else []
    short = [f"task {t}: {len(by_f[t])}/{n1} full-stage, {len(by_s[t])}/{n2} SRP usable"
             for t in sorted(set(tasks) | set(chosen_srp_tasks))
             if (t in tasks and len(by_f[t]) < n1)
             or (t in chosen_srp_tasks and len(by_s[t]) < n2)]
    if short:
        raise MixError("too few episodes per task: " + "; ".join(short))
    chosen_f: list[Candidate] = []
    chosen_s: list[Candidate] = []
    for t in tasks:
        chosen_f += _draw(seed, f"full/{t}", by_f[t], n1)
    for t in chosen_srp_tasks:
        chosen_s += _draw(seed, f"srp/{t}", by_s[t], n2)
    return Selection(tuple(chosen_f), tuple(chosen_s),
                     tuple(sorted(set(tasks) | set(chosen_srp_tasks))))


@dataclass(frozen=True)
class SkippedBag:
    """A bag left out of the mixture, with why."""

    bag: str
    pool: str  # "full" or "srp"
    problems: tuple[str, ...]

    def line(self) -> str:
        """One report line."""
        return f"skipped {self.bag} ({self.pool}): {'; '.join(self.problems)}"


@dataclass
class _Usable:
    path: Path
    summary: EpisodeSummary
    scan: BagScan


@dataclass
class MixPlan:
    """A validated mixture: the manifest to write, the skipped bags and the warnings."""

    manifest: dict[str, Any]
    skipped: list[SkippedBag] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    @property
    def p_srp(self) -> float:
        """p_srp of the mixture."""
        return float(self.manifest["p_srp"])


Report = Callable[[str], None]


def check_out(out: Path) -> None:
    """MixError if the MIX directory exists already (never overwritten)."""
    if Path(out).exists():
        raise MixError(f"{out}: exists already, refusing to overwrite a mix")


def _discover(dirs: Sequence[Path], pool: str, skipped: list[SkippedBag]) -> list[Path]:
    found: list[Path] = []
    for d in dirs:
        d = Path(d)
        try:
            bags = list_bags(d)
        except BagError as e:
            skipped.append(SkippedBag(str(d), pool, (str(e).split(": ", 1)[-1],)))
            continue
        if not bags:
            skipped.append(SkippedBag(str(d), pool, ("no episode bags in this directory",)))
        found += [b.resolve() for b in bags]
    return list(dict.fromkeys(found))


def _validate(bag: Path, pool: str, kind: EpisodeKind) -> tuple[_Usable | None, SkippedBag | None]:
    report = verify_bag(bag)
    if not report.ok or report.info is None or report.info.summary is None:
        return None, SkippedBag(str(bag), pool, report.problems or ("no episode summary",))
    summary = report.info.summary
    problems = []
    if summary.kind is not kind:
        problems.append(f"a {summary.kind.value} episode, not {kind.value}")
    if summary.success is False:
        problems.append("the episode failed (success=false)")
    if problems:
        return None, SkippedBag(str(bag), pool, tuple(problems))
    try:
        scan = scan_bag(bag)
    except EpisodeLoadError as e:
        return None, SkippedBag(str(bag), pool, (str(e).split(": ", 1)[-1],))
    return _Usable(bag, summary, scan), None


def _names(names: list[str]) -> str:
    return ", ".join(names[:3]) + (", ..." if len(names) > 3 else "")


def _camera_problems(usable: Sequence[_Usable]) -> list[str]:
    problems: list[str] = []
    if not usable:
        return problems
    for cam in usable[0].scan.cameras:
        sizes: dict[tuple[int, int], list[str]] = defaultdict(list)
        for u in usable:
            spec = u.scan.cameras[cam]
            sizes[(spec.width, spec.height)].append(u.path.name)
        if len(sizes) > 1:
            parts = [f"{w}x{h} in {len(v)} bag(s) ({_names(v)})"
                     for (w, h), v in sorted(sizes.items(), key=lambda kv: -len(kv[1]))]
            problems.append(f"camera {cam} image sizes differ: {'; '.join(parts)}")
        rates = sorted({u.scan.cameras[cam].rate_hz for u in usable})
        if rates and rates[0] > 0 and (rates[-1] - rates[0]) / rates[0] > RATE_TOLERANCE:
            slow = [u.path.name for u in usable if u.scan.cameras[cam].rate_hz == rates[0]]
            fast = [u.path.name for u in usable if u.scan.cameras[cam].rate_hz == rates[-1]]
            problems.append(f"camera {cam} frame rates differ: {rates[0]} Hz ({_names(slow)})"
                            f" vs {rates[-1]} Hz ({_names(fast)})")
    return problems


def _common_cameras(usable: Sequence[_Usable]) -> dict[str, dict[str, Any]]:
    out = {}
    for cam, spec in usable[0].scan.cameras.items():
        rates = [u.scan.cameras[cam].rate_hz for u in usable]
        out[cam] = CameraSpec(spec.width, spec.height, round(float(np.median(rates)), 3)).to_dict()
    return out


def _episode_entry(u: _Usable, policy: RepeatPolicy, factor: int) -> dict[str, Any]:
    s = u.summary
    seg_of_frame = frame_segments(u.scan.stamps_ns, s.segments)
    repeats = segment_repeats([x.stage for x in s.segments], s.kind, policy, factor)
    counts = Counter(int(i) for i in seg_of_frame)
    segments = []
    start = 0
    for i, (seg, rep) in enumerate(zip(s.segments, repeats, strict=True)):
        n = counts.get(i, 0)
        segments.append({"stage": seg.stage.value, "start_ns": seg.start_ns,
                         "end_ns": seg.end_ns, "frame_start": start, "frame_end": start + n,
                         "frames": n, "repeat": rep})
        start += n
    return {"episode_id": s.episode_id, "bag": str(u.path), "kind": s.kind.value,
            "target": s.target, "instruction": s.instruction, "seed": s.seed,
            "split": s.split.value, "frames": len(u.scan.stamps_ns), "segments": segments}


def _totals(episodes: list[dict[str, Any]]) -> dict[str, dict[str, int]]:
    totals = {st.value: {"episodes": 0, "segments": 0, "segments_repeated": 0, "frames": 0,
                         "frames_repeated": 0} for st in (Stage.SRP, Stage.PIP)}
    for ep in episodes:
        seen = set()
        for seg in ep["segments"]:
            t = totals[seg["stage"]]
            seen.add(seg["stage"])
            t["segments"] += 1
            t["segments_repeated"] += seg["repeat"]
            t["frames"] += seg["frames"]
            t["frames_repeated"] += seg["frames"] * seg["repeat"]
        for st in seen:
            totals[st]["episodes"] += 1
    return totals


def plan_mix(full_dirs: Sequence[Path], srp_dirs: Sequence[Path], n1: int | None,
             n2: int | None, *, seed: int = 0, per_task: bool = False,
             repeat: RepeatPolicy = RepeatPolicy.AUTO, cache: CacheConfig | None = None,
             report: Report | None = None, srp_tasks: Sequence[str] | None = None) -> MixPlan:
    """Validate every input and choose the mixture; writes nothing. MixError if impossible.

    n1 or n2 None means every usable episode of that pool (not with per_task); with per_task,
    srp_tasks (default: every task) are the targets that get N2 SRP episodes each; they may
    lack full-stage data (a novel object).
    """
    if not isinstance(repeat, RepeatPolicy):
        raise MixError(f"repeat must be a RepeatPolicy, got {repeat!r}")
    if per_task and (n1 is None or n2 is None):
        raise MixError("per-task mixing needs explicit N1 and N2")
    if (n1 is not None and n1 < 1) or (n2 is not None and n2 < 0):
        raise MixError(f"need N1 >= 1 and N2 >= 0, got N1={n1} N2={n2}")
    if n2 and not srp_dirs:
        raise MixError(f"N2={n2} SRP episodes requested but no --srp directory given")
    cache = cache or CacheConfig()
    say = report or (lambda _line: None)
    skipped: list[SkippedBag] = []
    usable: dict[str, list[_Usable]] = {"full": [], "srp": []}
    for pool, dirs, kind in (("full", full_dirs, EpisodeKind.FULL),
                             ("srp", srp_dirs, EpisodeKind.SRP)):
        for bag in _discover(dirs, pool, skipped):
            ok, bad = _validate(bag, pool, kind)
            if ok is not None:
                usable[pool].append(ok)
            elif bad is not None:
                skipped.append(bad)
    for s in skipped:
        say(s.line())
    everything = usable["full"] + usable["srp"]
    problems = _camera_problems(everything)
    if problems:
        raise MixError("refusing to mix bags with different cameras: " + "; ".join(problems))
    by_bag = {str(u.path): u for u in everything}
    cands = {pool: [Candidate(str(u.path), u.summary.episode_id, u.summary.kind, u.summary.target)
                    for u in us] for pool, us in usable.items()}
    n1 = len(cands["full"]) if n1 is None else n1
    n2 = len(cands["srp"]) if n2 is None else n2
    try:
        sel = select_episodes(cands["full"], cands["srp"], n1, n2, seed, per_task,
                              srp_tasks)
    except MixError as e:
        if skipped:
            raise MixError(f"{e} ({len(skipped)} bag(s) skipped, see above)") from None
        raise
    factor = repeat_factor(n1, n2)
    chosen = [by_bag[x.bag] for x in (*sel.full, *sel.srp)]
    episodes = [_episode_entry(u, repeat, factor) for u in chosen]
    sources = []
    for u in chosen:
        mcaps = sorted(u.path.glob("*.mcap"))
        sources.append({"bag": str(u.path), "episode_id": u.summary.episode_id,
                        "mcap": [{"file": p.name, "bytes": p.stat().st_size,
                                  "sha256": sha256_file(p)} for p in mcaps]})
    n1_total, n2_total = len(sel.full), len(sel.srp)
    ratio = p_srp(n1_total, n2_total)
    manifest: dict[str, Any] = {
        "format": FORMAT,
        "arguments": {
            "full": [str(Path(d).resolve()) for d in full_dirs],
            "srp": [str(Path(d).resolve()) for d in srp_dirs],
            "n1": n1, "n2": n2, "seed": seed, "per_task": per_task,
            "repeat_pip": repeat.value,
        },
        "seed": seed,
        "p_srp": round(ratio, 6),
        "repeat_factor": factor,
        "counts": {"full": n1_total, "srp": n2_total, "tasks": list(sel.tasks)},
        "cameras": _common_cameras(everything),
        "cache": cache.to_dict(),
        "sources": sources,
        "skipped": [{"bag": s.bag, "pool": s.pool, "problems": list(s.problems)}
                    for s in skipped],
        "episodes": episodes,
        "totals": _totals(episodes),
    }
    warning = p_srp_warning(n1_total, n2_total)
    return MixPlan(manifest, skipped, [warning] if warning else [])


def write_mix(plan: MixPlan, out: Path) -> Path:
    """Create the MIX directory with its manifest (never overwriting one)."""
    out = Path(out)
    check_out(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = temporary_for(out)  # a directory, renamed into place whole
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    try:
        write_text_atomic(tmp / MANIFEST, dump_json(plan.manifest))
        try:
            os.rename(tmp, out)  # atomic; fails if out appeared meanwhile
        except OSError:
            raise MixError(f"{out}: exists already, refusing to overwrite a mix") from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return out


def stage_composition(manifest: dict[str, Any]) -> list[dict[str, Any]]:
    """Per stage (SRP, PIP): episodes, segments and frames, plain and with repeats, frame
    shares, and frames by episode kind."""
    totals = manifest["totals"]
    weighted = sum(t["frames_repeated"] for t in totals.values()) or 1
    plain = sum(t["frames"] for t in totals.values()) or 1
    by_kind: dict[str, Counter[str]] = defaultdict(Counter)
    for ep in manifest["episodes"]:
        for seg in ep["segments"]:
            by_kind[seg["stage"]][ep["kind"]] += seg["frames"]
    order = [s.value for s in (Stage.SRP, Stage.PIP) if s.value in totals]
    return [{"stage": st, **totals[st], "share": totals[st]["frames"] / plain,
             "share_repeated": totals[st]["frames_repeated"] / weighted,
             "frames_full": by_kind[st][EpisodeKind.FULL.value],
             "frames_srp": by_kind[st][EpisodeKind.SRP.value]}
            for st in order]


def format_stats(manifest: dict[str, Any]) -> str:
    """The stage composition as a text table."""
    c = manifest["counts"]
    lines = [f"episodes: {c['full']} full-stage + {c['srp']} SRP, p_srp = {manifest['p_srp']:.3f},"
             f" repeat {manifest['arguments']['repeat_pip']} x{manifest['repeat_factor']}"
             + (f", {len(c['tasks'])} tasks" if c["tasks"] else ""),
             f"{'stage':<6}{'episodes':>9}{'segments':>10}{'(rep.)':>8}{'frames':>9}"
             f"{'(rep.)':>9}{'share':>8}{'(rep.)':>8}{'full/srp frames':>17}"]
    for r in stage_composition(manifest):
        lines.append(f"{r['stage']:<6}{r['episodes']:>9}{r['segments']:>10}"
                     f"{r['segments_repeated']:>8}{r['frames']:>9}{r['frames_repeated']:>9}"
                     f"{r['share']:>8.1%}{r['share_repeated']:>8.1%}"
                     f"{r['frames_full']:>9}/{r['frames_srp']:<7}")
    return "\n".join(lines)
