"""`craft demo`: what the tool does, in order, each step one line and one record.

Collect full-stage and SRP-only episodes of the seen tasks; inspect them (contact sheets, bag
info, verify); their cost side by side; the mixtures; a policy trained on every full-stage demo
and evaluated on the test split; a replay of one bag into a recorder; a LeRobot export; then the
SRP comparison (the small version of `craft experiment configs/experiment.yaml`) beside the
shipped study. Every step writes OUT/steps/KEY.json when its outputs are complete and is
skipped when that record exists; an interrupted collection or evaluation resumes, so a stopped
demo continues where it stopped. OUT/report.md shows every figure.
"""

from __future__ import annotations

import contextlib
import functools
import json
import statistics
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, TextIO

import yaml

from craft_ros.atomic import write_json_atomic, write_text_atomic
from craft_ros.bags.layout import list_bags, read_sidecar
from craft_ros.bags.memo import once_per_bag
from craft_ros.bags.reader import bag_info, format_info, verify_bag
from craft_ros.episode import BagStatus
from craft_ros.report import Artefact, Report, StepReport, write_report
from craft_ros.types import EpisodeKind, Split
from runs.collection import CollectConfig, collect
from runs.demo_config import DemoConfig
from runs.demo_plots import (
    KindCost,
    MixBar,
    Rate,
    collect_plot,
    cost_plot,
    eval_plot,
    export_plot,
    mix_plot,
    replay_plot,
    srp_plot,
    summary_plot,
)
from runs.errors import RunError
from runs.evaluation import EvalConfig, evaluate
from runs.experiment import mix_arm, run_experiment
from runs.experiment_config import ExperimentConfig, object_seed
from runs.pool import WorkerPool

SEEN_GOAL = 0.7  # the seen-object policy's placed rate the demo expects
STEPS_DIR = "steps"
LOG = "logs/demo.log"
CLEAR_LINE = "\033[K"
KIND_LABEL = {EpisodeKind.FULL: "full-stage", EpisodeKind.SRP: "SRP-only"}


class DemoError(RunError):
    """A demo step stopped; what it finished is kept and a rerun continues."""


@dataclass(frozen=True)
class Step:
    """A step: its record's key, its title, and what produces its report."""

    key: str
    title: str
    run: Callable[[], StepReport]


def run_steps(steps: Sequence[Step], records: Path, echo: TextIO) -> list[StepReport]:
    """Each step in order: its record if one exists (skipped), else run and recorded; one
    line each, `[demo] i/n LINE`."""
    records.mkdir(parents=True, exist_ok=True)
    reports = []
    tty = echo.isatty()
    for i, step in enumerate(steps, 1):
        record = records / f"{step.key}.json"
        head = f"[demo] {i}/{len(steps)}"
        if record.exists():
            report = StepReport.from_dict(json.loads(record.read_text()))
            print(f"{head} {report.line} (done before)", file=echo, flush=True)
        else:
            if tty:
                print(f"{head} {step.title} ...", end="\r", file=echo, flush=True)
            t0 = time.monotonic()
            try:
                report = step.run()
            except (RunError, OSError) as e:  # interrupted, a node that kept dying, a full disk
                if tty:
                    print(CLEAR_LINE, end="", file=echo)
                why = f"{e.filename}: {e.strerror}" if isinstance(e, OSError) else str(e)
                raise DemoError(f"step {i}/{len(steps)} ({step.title}) stopped: {why}; rerun "
                                f"the demo to continue") from None
            report = StepReport(report.key, report.title, report.line, report.body,
                                report.commands, report.artefacts,
                                round(time.monotonic() - t0, 1))
            write_json_atomic(record, report.to_dict())
            clear = CLEAR_LINE if tty else ""
            print(f"{clear}{head} {report.line}", file=echo, flush=True)
        reports.append(report)
    return reports


def _summary(d: Path) -> dict[str, Any]:
    path = d / "summary.json"
    return json.loads(path.read_text()) if path.exists() else {"totals": {"episodes": 0}}


def _complete_bags(d: Path) -> list[Path]:
    return [b for b in list_bags(d) if read_sidecar(b).status is BagStatus.COMPLETE]


def _rel(path: Path, root: Path) -> str:
    return path.relative_to(root).as_posix()


class Demo:
    """The steps over one output directory (out) on one pool."""

    def __init__(self, config: DemoConfig, out: Path, pool: WorkerPool, log: TextIO,
                 repo: Path = Path("."), shown: str | None = None) -> None:
        self.config = config
        self.out = out
        self.pool = pool
        self.log = log
        self.repo = repo  # where a relative config.study is
        self.shown = shown or str(out)  # how commands name out
        self.experiment = config.experiment()
        self.data = out / "data"
        self.store = out / "episode_steps"

    def steps(self) -> list[Step]:
        """The demo's steps, in order."""
        return [Step("collect", "collect full-stage and SRP-only episodes", self.collect),
                Step("inspect", "inspect: contact sheets, bag info, verify", self.inspect),
                Step("cost", "cost of each kind, side by side", self.cost),
                Step("mix", "the mixtures", self.mix),
                Step("train", "train the seen-object policy", self.train),
                Step("evaluate", "evaluate it on the test split", self.evaluate),
                Step("replay", "replay a bag into a recorder", self.replay),
                Step("export", "LeRobot export", self.export),
                Step("srp", "the SRP comparison", self.srp)]

    # -- data

    def collections(self) -> Iterator[tuple[EpisodeKind, str, Path, int, Split]]:
        """(kind, task, directory, episodes, split) of every collection."""
        c = self.config
        for kind, n, split in ((EpisodeKind.FULL, c.full_episodes, Split.TRAIN),
                               (EpisodeKind.SRP, c.srp_episodes, c.srp_split)):
            for task in c.tasks:
                yield kind, task, self.data / kind.value / task, n, split

    def _collect_command(self, kind: EpisodeKind, task: str, n: int, split: Split) -> str:
        seed = object_seed(self.experiment, task, kind)
        return (f"craft collect --mode {kind.value} --episodes {n} --objects {task} "
                f"--grasps {self.config.grasps.value} --split {split.value} --seed {seed} "
                f"--workers {self.config.workers} --out {self.shown}/data/{kind.value}/{task}")

    def collect(self) -> StepReport:
        rows, commands, artefacts, bars = [], [], [], []
        for kind, task, d, n, split in self.collections():
            if _summary(d)["totals"]["episodes"] < n:
                collect(CollectConfig(mode=kind, episodes=n, out=d, split=split,
                                      seed=object_seed(self.experiment, task, kind),
                                      objects=(task,), resume=d.exists(),
                                      grasps=self.config.grasps), self.pool, echo=self.log)
            t = _summary(d)["totals"]
            if t["episodes"] < n:
                raise DemoError(f"{d}: {t['episodes']} of {n} episodes")
            rows.append(f"| {KIND_LABEL[kind]} | {task} | {split.value} | {t['episodes']} | "
                        f"{t['succeeded']} | {t['discarded']} | {t['skipped_scenes']} | "
                        f"{t['wall_s']:.0f} s |")
            bars.append((f"{KIND_LABEL[kind]}\n{task}", t["episodes"], t["discarded"],
                         t["skipped_scenes"]))
            commands.append(self._collect_command(kind, task, n, split))
            artefacts.append(Artefact(f"data/{kind.value}/{task}/summary.json",
                                      f"{KIND_LABEL[kind]} {task}: the collection's summary"))
        collect_plot(self.out / "collect.png", *(list(x) for x in zip(*bars, strict=True)))
        artefacts.insert(0, Artefact("collect.png", "the collections", figure=True))
        c = self.config
        n = len(c.tasks)
        line = (f"collect: {n * c.full_episodes} full-stage ({c.full_episodes} per task, train "
                f"split) and {n * c.srp_episodes} SRP-only episodes ({c.srp_episodes} per task, "
                f"{c.srp_split.value} split) of {', '.join(c.tasks)} -> collect.png")
        body = "\n".join([
            "| kind | task | split | complete | lifted and held | attempts discarded | scenes "
            "skipped | wall |", "|---|---|---|---|---|---|---|---|", *rows])
        return StepReport("collect", "Collect", line, body, tuple(commands), tuple(artefacts))

    def shown_bags(self) -> tuple[Path, Path]:
        """The full-stage and the SRP-only bag the demo looks into."""
        task = self.config.tasks[0]
        return (_complete_bags(self.data / "full" / task)[0],
                _complete_bags(self.data / "srp" / task)[0])

    def inspect(self) -> StepReport:
        from craft_ros.bags.contact_sheet import contact_sheet

        artefacts, stages = [], []
        for kind, bag in zip(("full", "srp"), self.shown_bags(), strict=True):
            sheet = self.out / "sheets" / f"{kind}.png"
            if not sheet.exists():
                contact_sheet(bag, sheet)
            info = bag_info(bag)
            (self.out / "info").mkdir(exist_ok=True)
            write_text_atomic(self.out / "info" / f"{kind}.txt", format_info(info) + "\n")
            s = info.summary
            assert s is not None  # a complete episode bag
            spans = ", ".join(f"{g.stage.value} {(g.end_ns - g.start_ns) / 1e9:.1f} s"
                              for g in s.segments)
            stages.append(f"{bag.name} ({spans})")
            artefacts += [Artefact(f"sheets/{kind}.png", f"contact sheet of {bag.name} "
                                   f"({KIND_LABEL[EpisodeKind(kind)]}), stage bands",
                                   figure=True),
                          Artefact(f"info/{kind}.txt", f"craft bag info {bag.name}")]
        lines, bad, complete, others = [], [], 0, 0
        for _, _, d, _, _ in self.collections():
            for bag in list_bags(d):
                report = verify_bag(bag)
                status = read_sidecar(bag).status
                lines.append(f"{'ok  ' if report.ok else 'FAIL'} {_rel(bag, self.out)} "
                             f"[{status.value}]"
                             + ("" if report.ok else f": {'; '.join(report.problems)}"))
                if status is BagStatus.COMPLETE:
                    complete += 1
                    bad += [] if report.ok else [bag.name]
                else:
                    others += 1
        write_text_atomic(self.out / "verify.txt", "\n".join(lines) + "\n")
        artefacts.append(Artefact("verify.txt", "craft bag verify of every bag"))
        ok = complete - len(bad)
        kept = f" (and {others} discarded or interrupted attempts, kept as such)" if others else ""
        line = (f"inspect: contact sheets of {stages[0]} and {stages[1]}; {ok} of {complete} "
                f"complete bags verify{kept} -> sheets/full.png, sheets/srp.png")
        full, srp = (self.out / "info" / f"{k}.txt" for k in ("full", "srp"))
        body = "\n".join(["`craft bag info` of the full-stage bag:", "", "```",
                          full.read_text().rstrip(), "```", "",
                          "and of the SRP-only bag:", "", "```", srp.read_text().rstrip(), "```",
                          "", f"`craft bag verify`: {ok} of {complete} complete bags ok "
                          f"(failing: {', '.join(bad) or 'none'}); {others} attempts discarded "
                          "after a failed motion (and retried in another scene) are reported as "
                          "such; every line in [verify.txt](verify.txt)."])
        shown = [f"{self.shown}/{_rel(b, self.out)}" for b in self.shown_bags()]
        commands = (f"craft bag contact-sheet {shown[0]} --out full.png",
                    f"craft bag contact-sheet {shown[1]} --out srp.png",
                    f"craft bag info {shown[0]}", f"craft bag info {shown[1]}",
                    f"craft bag verify {self.shown}/data/full {self.shown}/data/srp")
        if bad:
            raise DemoError(f"complete bags fail verification: {', '.join(bad)} "
                            f"(see {self.out / 'verify.txt'})")
        return StepReport("inspect", "Inspect", line, body, commands, tuple(artefacts))

    def kind_costs(self) -> list[KindCost]:
        """Per kind: wall and sim seconds per episode, from the bags and the summaries."""
        costs = []
        for kind in (EpisodeKind.FULL, EpisodeKind.SRP):
            walls, sims, worker_s, episodes = [], [], 0.0, 0
            for k, _, d, _, _ in self.collections():
                if k is not kind:
                    continue
                s = _summary(d)
                done = [e for e in s["episodes"] if e["status"] == BagStatus.COMPLETE.value]
                walls += [sum(e["timings"]["wall_s"].values()) for e in done  # per phase
                          if e["timings"].get("wall_s")]
                sims += [e["sim_s"] for e in done]
                worker_s += s["totals"]["wall_s"] * s["totals"].get("workers", 1)
                episodes += s["totals"]["episodes"]
            costs.append(KindCost(KIND_LABEL[kind], episodes,
                                  statistics.fmean(walls) if walls else 0.0,
                                  statistics.fmean(sims) if sims else 0.0,
                                  worker_s / episodes if episodes else 0.0))
        return costs

    def cost(self) -> StepReport:
        full, srp = costs = self.kind_costs()
        cost_plot(self.out / "cost.png", costs)
        ratio = full.worker_s / srp.worker_s if srp.worker_s else 0.0
        line = (f"cost: full-stage {full.worker_s:.1f} s/episode, SRP-only {srp.worker_s:.1f} "
                f"s/episode ({ratio:.1f}x cheaper); sim {full.sim_s:.1f} s vs {srp.sim_s:.1f} s"
                f" -> cost.png")
        body = "\n".join([
            "Worker-seconds per complete episode: each collection's wall time times its "
            f"workers ({self.config.workers}), over its complete episodes, graph start-up, "
            "resets, skipped scenes and discarded attempts included (the last run of each "
            "collection: a resumed one counts only what it added).", "",
            "| kind | episodes | wall s / episode, all included | wall s inside an episode | "
            "sim s / episode |", "|---|---|---|---|---|",
            *(f"| {c.label} | {c.episodes} | {c.worker_s:.1f} | {c.episode_wall_s:.1f} | "
              f"{c.sim_s:.2f} |" for c in costs)])
        return StepReport("cost", "Cost", line, body,
                          ("craft bench collect --mode both   # the same, measured in one run",),
                          (Artefact("cost.png", "collection cost per episode, both kinds",
                                    figure=True),))

    # -- policies

    def mixes(self) -> list[tuple[str, Path, Callable[[], dict[str, Any]]]]:
        """(label, directory, writer) of every mixture: the seen-object policy's (every
        full-stage demo), then the comparison's arms (as `craft experiment` draws them)."""
        c = self.config
        seen = self.out / "mix" / "seen"

        def write_seen() -> dict[str, Any]:
            from craft_ros.mixing.mix import plan_mix, write_mix

            plan = plan_mix([self.data / "full" / t for t in c.tasks], [], c.full_episodes, 0,
                            seed=c.seed, per_task=True, report=self._log)
            write_mix(plan, seen)
            return plan.manifest

        out: list[tuple[str, Path, Callable[[], dict[str, Any]]]] = [
            ("seen-object policy", seen, write_seen)]
        for arm in self.experiment.design().arms():
            d = self.out / "srp_study" / "mix" / arm.key
            out.append((arm.label, d, functools.partial(
                mix_arm, self.experiment, arm, self.data, d, self._log)))
        return out

    def _log(self, line: str) -> None:
        print(f"[demo] {line}", file=self.log, flush=True)

    def mix(self) -> StepReport:
        bars, rows = [], []
        for label, d, write in self.mixes():
            manifest = (json.loads((d / "manifest.json").read_text())
                        if (d / "manifest.json").exists() else write())
            n = manifest["counts"]
            bars.append(MixBar(label, n["full"], n["srp"], float(manifest["p_srp"])))
            rows.append(f"| {label} | [{_rel(d, self.out)}]({_rel(d, self.out)}/manifest.json) | "
                        f"{n['full']} | {n['srp']} | {manifest['p_srp']:.2f} | "
                        f"x{manifest['repeat_factor']} |")
        mix_plot(self.out / "mix.png", bars)
        seen, wo, w = bars
        line = (f"mix: seen-object policy {seen.full} full-stage; SRP comparison w/o SRP "
                f"{wo.full} full-stage, w/ SRP {w.full} + {w.srp} SRP-only (p_srp "
                f"{w.p_srp:.2f}) -> mix.png")
        c = self.config
        body = "\n".join(["| mixture | manifest | full-stage | SRP-only | p_srp | PIP repeated |",
                          "|---|---|---|---|---|---|", *rows])
        full = " ".join(f"{self.shown}/data/full/{t}" for t in c.tasks)
        srp = " ".join(f"{self.shown}/data/srp/{t}" for t in c.tasks)
        commands = (f"craft mix --full {full} --n1 {c.full_episodes} --n2 0 --per-task "
                    f"--no-cache --out seen",
                    f"craft mix --full {full} --srp {srp} --n1 {c.srp_n1} --n2 "
                    f"{c.srp_episodes} --per-task --no-cache --seed {c.seed} --out w_srp")
        artefacts = [Artefact("mix.png", "episodes per mixture", figure=True)] + [
            Artefact(f"{_rel(d, self.out)}/manifest.json", f"{label}: the mixture's manifest")
            for label, d, _ in self.mixes()]
        return StepReport("mix", "Mix", line, body, commands, tuple(artefacts))

    def train(self) -> StepReport:
        from craft_ros.mixing.states import StepConfig
        from policies.state_train import StateTrainConfig, train_state

        c = self.config
        run = self.out / "runs" / "seen"
        if not (run / "best.pt").exists():
            train_state(self.out / "mix" / "seen", run,
                        StateTrainConfig(steps=c.train_steps, seed=0, val_fraction=0.0),
                        StepConfig(), resume=run.exists(), progress=self._log,
                        episode_store=self.store)
        summary = json.loads((run / "train.json").read_text())
        loss = summary["history"][-1][1]
        line = (f"train: seen-object policy, {c.train_steps} optimiser steps on "
                f"{len(c.tasks) * c.full_episodes} demos ({summary['train_steps']} policy "
                f"steps) in {summary['wall_seconds']:.0f} s, final loss {loss:.4f} "
                f"-> runs/seen/loss.png")
        body = ("The state + detection policy (README, \"The policy\"): hand pose, last gripper "
                "command, the detected target and the instruction to a chunk of 16 hand poses; "
                "translation and rotation augmentations before the grasp; the final step's "
                "checkpoint.")
        return StepReport("train", "Train", line, body,
                          (f"craft train {self.shown}/mix/seen --out seen --policy state "
                           f"--steps {c.train_steps} --val-fraction 0",),
                          (Artefact("runs/seen/loss.png", "training loss", figure=True),
                           Artefact("runs/seen/train.json", "training summary")))

    def seen_rates(self) -> list[Rate]:
        """Placed per object, then overall, of the seen-object policy."""
        report = json.loads((self.out / "eval" / "seen" / "eval_report.json").read_text())
        return ([Rate.of(o, b) for o, b in report["per_object"].items()]
                + [Rate.of("all", report["overall"])])

    def evaluate(self) -> StepReport:
        c = self.config
        d = self.out / "eval" / "seen"
        if not (d / "eval_report.json").exists():
            report = evaluate(EvalConfig(
                run=self.out / "runs" / "seen", split=c.seen_split, init=c.eval_init,
                trials=c.seen_trials, out=d, seed=c.seed, objects=c.tasks,
                max_trial_s=c.max_trial_s, bags=False, resume=d.exists()), self.pool,
                echo=self.log)
            if not report["complete"]:
                raise DemoError(f"evaluation in {d} stopped after {len(report['trials'])}/"
                                f"{c.seen_trials} trials")
        report = json.loads((d / "eval_report.json").read_text())
        rates = self.seen_rates()
        overall = rates[-1]
        eval_plot(self.out / "eval.png", rates, self.seen_title(), SEEN_GOAL)
        lifted = report["overall"]["successes"]
        goal = "met" if overall.rate >= SEEN_GOAL else "missed"
        line = (f"evaluate: seen-object policy placed {overall.text()} (95% Wilson) on "
                f"{c.seen_split.value}-split scenes from a {c.eval_init.value} arm pose, lifted "
                f"{lifted}; goal >= {SEEN_GOAL:.1f} {goal} -> eval.png")
        outcomes = ", ".join(f"{k} {v}" for k, v in report["outcomes"].items() if v)
        body = "\n".join([
            "| object | trials | placed (score 1) [95% CI] |", "|---|---|---|",
            *(f"| {r.label} | {r.trials} | {r.rate:.2f} [{r.lo:.2f}, {r.hi:.2f}] |"
              for r in rates), "", f"Outcomes: {outcomes}. {report['trials_per_min']} trials per "
            f"wall-minute with {c.workers} worker graphs. For scale: 30 demos per object of 3 "
            "seen objects placed 83/100 (README, \"The policy learns from the collected data\")."])
        return StepReport("evaluate", "Evaluate", line, body,
                          (f"craft eval {self.shown}/runs/seen --split {c.seen_split.value} "
                           f"--init {c.eval_init.value} --trials {c.seen_trials} --objects "
                           f"{','.join(c.tasks)} --max-trial-s {c.max_trial_s:g} --no-bags "
                           f"--workers {c.workers}",),
                          (Artefact("eval.png", "the seen-object policy's placed rate",
                                    figure=True),
                           Artefact("eval/seen/eval_report.json", "every trial")))

    def seen_title(self) -> str:
        c = self.config
        return (f"seen-object policy, {c.full_episodes} demos per task, "
                f"{c.seen_split.value} split")

    # -- the data elsewhere

    def replay(self) -> StepReport:
        from launch_py.graphs import replay_graph
        from launch_py.launcher import ExitReason, Launcher

        bag = self.shown_bags()[0]
        root = self.out / "replay"
        attempt = 0
        while (root / f"run{attempt}").exists():  # an interrupted replay's output is kept
            attempt += 1
        target = root / f"run{attempt}"
        t0 = time.monotonic()
        with Launcher(replay_graph(str(bag.resolve()), str(target.resolve()), 0.0),
                      log_dir=root / "logs" / f"run{attempt}") as graph:
            reason = graph.wait(timeout=300)
        wall = time.monotonic() - t0
        again = target / bag.name
        if reason is not ExitReason.CLEAN or not (again / "metadata.yaml").exists():
            tail = "; ".join(graph.events[-2:])
            raise DemoError(f"the replay of {bag.name} did not finish ({reason}): {tail}")
        first, second = bag_info(bag), bag_info(again)
        counts = {t.name: t.count for t in first.topics}
        recounts = {t.name: t.count for t in second.topics}
        topics = sorted(counts)
        shown = [t for t in topics if counts[t] or recounts.get(t)]  # declared, never sent: out
        replay_plot(root / "replay.png", shown, [counts[t] for t in shown],
                    [recounts.get(t, 0) for t in shown])
        same = sum(1 for t in topics if recounts.get(t) == counts[t])
        ok = verify_bag(again).ok
        total, retotal = sum(counts.values()), sum(recounts.values())
        line = (f"replay: {bag.name} replayed at full speed into a recorder in {wall:.0f} s: "
                f"{retotal} of {total} messages re-recorded, {same} of {len(topics)} topics "
                f"equal, the new bag {'verifies' if ok else 'FAILS verify'} -> replay/replay.png")
        body = "\n".join(["| topic | recorded | re-recorded |", "|---|---|---|",
                          *(f"| `{t}` | {counts[t]} | {recounts.get(t, 0)} |" for t in topics)])
        path = f"{self.shown}/{_rel(bag, self.out)}"
        return StepReport("replay", "Replay", line, body,
                          ("craft launch recorder --params rec.yaml   # out_dir: again/; prints "
                           "its ROS_DOMAIN_ID", f"craft replay {path} --rate 0 --domain-id N",
                           f"craft bag verify again/{bag.name}"),
                          (Artefact("replay/replay.png", "messages per topic, recorded and "
                                    "re-recorded", figure=True),
                           Artefact(f"replay/run{attempt}/{bag.name}", "the re-recorded bag")))

    def export(self) -> StepReport:
        from craft_ros.export.lerobot import ExportConfig, Media, export_lerobot

        c = self.config
        ds = self.out / "lerobot"
        dirs = [d for _, _, d, _, _ in self.collections()]
        # complete episodes only: a resumed collection keeps its interrupted attempts' bags
        sources = tuple(b for d in dirs for b in _complete_bags(d))
        if not (ds / "meta" / "info.json").exists():
            r = export_lerobot(ExportConfig(sources, ds, "craft-ros/demo", c.export_fps,
                                            Media.VIDEO))
            result = {"episodes": r.episodes, "frames": r.frames, "seconds": round(r.seconds, 1),
                      "tasks": r.tasks, "subtask_frames": r.subtask_frames, "kinds": r.kinds,
                      "skipped": len(r.skipped)}
            write_json_atomic(self.out / "export.json", result)
        result = json.loads((self.out / "export.json").read_text())
        export_plot(self.out / "export.png", *exported_frames(ds))
        kinds = ", ".join(f"{v} {k}" for k, v in sorted(result["kinds"].items()))
        subtasks = ", ".join(f"{k} {v}" for k, v in result["subtask_frames"].items())
        line = (f"export: LeRobot v3.0 dataset of {result['episodes']} episodes ({kinds}), "
                f"{result['frames']} frames at {c.export_fps} fps (subtask frames: {subtasks}) "
                f"in {result['seconds']:.0f} s -> lerobot/")
        body = ("Stages are subtasks (`SRP` = 0, `PIP` = 1, per-frame `subtask_index`); "
                "`LeRobotDataset('craft-ros/demo', root='lerobot')` reads it (README, "
                "\"LeRobot export\").")
        src = " ".join(f"{self.shown}/{_rel(d, self.out)}" for d in dirs)
        return StepReport("export", "Export", line, body,
                          (f"craft export lerobot {src} --out ds --fps {c.export_fps}",),
                          (Artefact("export.png", "frames per exported episode by subtask",
                                    figure=True),
                           Artefact("lerobot/meta/info.json", "the dataset's features"),
                           Artefact("export.json", "what was exported")))

    # -- the study

    def study_groups(self, results: dict[str, Any]) -> list[tuple[str, Rate, Rate]]:
        """(label, w/o, w/ SRP) of the demo's pair, then of the shipped study's sweep."""
        c = self.config
        split = c.srp_split.value

        def pair(res: dict[str, Any], n1: int) -> tuple[Rate, Rate]:
            arms = res["arms"]
            return (Rate.of("w/o SRP", arms[f"n1_{n1:02d}/wo_srp"]["splits"][split]["overall"]),
                    Rate.of("w/ SRP", arms[f"n1_{n1:02d}/w_srp"]["splits"][split]["overall"]))

        groups = [(f"this demo\nN1={c.srp_n1}, {len(c.tasks)} tasks", *pair(results, c.srp_n1))]
        shipped = self.shipped()
        if shipped is not None:
            tasks = len(shipped["config"]["tasks"])
            seeds = len(shipped["config"]["train_seeds"])
            for n1 in shipped["config"]["n1"]:
                groups.append((f"shipped study\nN1={n1}, {tasks} tasks, {seeds} seeds",
                               *pair(shipped, int(n1))))
        return groups

    def shipped(self) -> dict[str, Any] | None:
        path = self.repo / self.config.study / "results.json"
        return json.loads(path.read_text()) if path.exists() else None

    def srp(self) -> StepReport:
        c = self.config
        (self.out / "srp_study").mkdir(exist_ok=True)
        write_text_atomic(self.out / "srp_study" / "experiment.yaml",
                          experiment_yaml(self.experiment))
        results = run_experiment(self.experiment, self.out / "srp_study", self.pool,
                                 echo=self.log, data=self.data, episode_store=self.store)
        groups = self.study_groups(results)
        srp_plot(self.out / "srp.png", groups)
        (cmp,) = results["comparisons"]
        demo = groups[0]
        shipped = "; ".join(f"{g[0].split(chr(10))[1].split(',')[0]} {g[1].rate:.2f} vs "
                            f"{g[2].rate:.2f}" for g in groups[1:])
        line = (f"srp: the small version of `craft experiment configs/experiment.yaml` "
                f"(N1={c.srp_n1}, {c.srp_trials} paired {c.srp_split.value} trials per arm): "
                f"placed w/o SRP {demo[1].text()}, w/ SRP {demo[2].text()}, McNemar p = "
                f"{cmp['mcnemar_p']:.2f}; shipped study {shipped or 'not found'} -> srp.png")
        from runs.study import results_table

        body = "\n".join([
            f"The demo's own pair ({len(c.tasks)} tasks, one training seed, "
            f"{c.srp_trials} paired trials per arm, zero-shot scenes from a random arm pose):",
            "", results_table(results), "",
            f"Beside it, for scale, the shipped study (`{c.study}/results.json`: `craft "
            "experiment configs/experiment.yaml`, 3 tasks, 3 training seeds, 201 paired trials "
            "for N1 = 2 and 60 for N1 = 5; README, \"The SRP study, shipped config\"): "
            + "; ".join(f"{x['name']} {x['difference']:+.2f} (McNemar p = {x['mcnemar_p']:.2f})"
                        for x in (self.shipped() or {}).get("comparisons", []))
            + f". The demo's pair: {cmp['difference']:+.2f} (p = {cmp['mcnemar_p']:.2f}, "
            f"intervals {'separate' if cmp['intervals_separate'] else 'overlapping'}); with "
            f"{c.srp_trials} trials per arm its interval is about +-0.2, the study's "
            "is the one to read."])
        return StepReport("srp", "SRP comparison (small version of the study)", line, body,
                          (f"craft experiment {self.shown}/srp_study/experiment.yaml --out srp"
                           "   # the same pair on its own (collects its own data)",
                           "craft experiment configs/experiment.yaml   # the whole study, "
                           "1-2 hours"),
                          (Artefact("srp.png", "w/o and w/ SRP, the demo's and the shipped "
                                    "study's", figure=True),
                           Artefact("srp_study/results.md", "the comparison's tables"),
                           Artefact("srp_study/experiment.yaml", "the comparison as a "
                                    "`craft experiment` config"),
                           Artefact("srp_study/results.json", "the comparison's numbers")))

    # -- the page

    def report(self, steps: Sequence[StepReport]) -> Report:
        """The report of the steps done, with the summary figure."""
        c = self.config
        groups = self.study_groups(
            json.loads((self.out / "srp_study" / "results.json").read_text()))
        summary_plot(self.out / "summary.png", self.kind_costs(), self.seen_rates(),
                     self.seen_title(), SEEN_GOAL, groups)
        intro = (f"`craft demo` (`make demo`) on the embedded PyBullet sim with "
                 f"{c.workers} worker graphs: {', '.join(c.tasks)}; every number below was "
                 "measured by this run. Rerun it to continue an interrupted run; each step is "
                 "skipped once its record (`steps/*.json`) exists.")
        return Report("craft-ros demo", intro, tuple(steps),
                      Artefact("summary.png", "cost per episode, the seen-object policy, the "
                               "SRP comparison", figure=True),
                      round(sum(s.wall_s for s in steps), 1))


def exported_frames(ds: Path) -> tuple[list[str], list[int], list[int]]:
    """Per episode of a LeRobot export: its kind, SRP frames, PIP frames."""
    import pyarrow.parquet as pq

    episodes = pq.read_table(ds / "meta" / "episodes").to_pydict()
    kind = dict(zip(episodes["episode_index"], episodes["craft/kind"], strict=True))
    subtasks = pq.read_table(ds / "meta" / "subtasks.parquet").to_pydict()
    srp_code = dict(zip(subtasks["subtask"], subtasks["subtask_index"], strict=True))["SRP"]
    frames = pq.read_table(ds / "data", columns=["episode_index", "subtask_index"]).to_pydict()
    counts: dict[int, list[int]] = {e: [0, 0] for e in kind}
    for e, sub in zip(frames["episode_index"], frames["subtask_index"], strict=True):
        counts[e][0 if sub == srp_code else 1] += 1
    order = sorted(kind)
    return ([KIND_LABEL[EpisodeKind(kind[e])] for e in order], [counts[e][0] for e in order],
            [counts[e][1] for e in order])


def experiment_yaml(config: ExperimentConfig) -> str:
    """An experiment config as YAML that `craft experiment` loads."""
    data = json.loads(json.dumps(asdict(config), default=str))
    data.pop("extra", None)
    return yaml.safe_dump(data, sort_keys=True)


def run_demo(config: DemoConfig, out: Path, pool: WorkerPool, echo: TextIO | None = None,
             repo: Path = Path(".")) -> Report:
    """Run (or resume) every step; write OUT/report.md and OUT/demo.json; the report.
    repo: where config.study is when relative."""
    import torch

    echo = sys.stdout if echo is None else echo
    torch.set_num_threads(config.train_threads)
    out.mkdir(parents=True, exist_ok=True)
    (out / LOG).parent.mkdir(parents=True, exist_ok=True)
    with open(out / LOG, "a") as log, contextlib.redirect_stderr(log), once_per_bag():
        demo = Demo(config, out, pool, log, repo)
        steps = run_steps(demo.steps(), out / STEPS_DIR, echo)
        report = demo.report(steps)
    write_report(report, out)
    write_json_atomic(out / "demo.json", {"steps": [s.to_dict() for s in steps],
                                          "total_wall_s": report.total_wall_s})
    return report
