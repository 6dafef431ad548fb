"""A run's report as one Markdown page: every step's line, numbers, figures, artefacts and the
commands that redo it, from a typed value; nothing links to a file that is not there."""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import Any

from craft_ros.atomic import write_text_atomic
from craft_ros.errors import CraftError

_LINK = re.compile(r"\]\(([^)\s]+)\)")


class ReportError(CraftError):
    """The report names an artefact that does not exist."""


@dataclass(frozen=True)
class Artefact:
    """A file or directory a step produced, relative to the report's directory."""

    path: str
    what: str
    figure: bool = False  # an image shown in the page

    def __post_init__(self) -> None:
        p = PurePosixPath(self.path)
        if p.is_absolute() or ".." in p.parts or not self.path:
            raise ReportError(f"artefact path {self.path!r} must be relative, inside the report")


@dataclass(frozen=True)
class StepReport:
    """What one step produced."""

    key: str
    title: str
    line: str  # the one line printed when the step is done
    body: str = ""  # Markdown: the step's numbers
    commands: tuple[str, ...] = ()  # the step by hand
    artefacts: tuple[Artefact, ...] = ()
    wall_s: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        """JSON form (the step's record, read back on resume)."""
        return {"key": self.key, "title": self.title, "line": self.line, "body": self.body,
                "commands": list(self.commands), "wall_s": self.wall_s,
                "artefacts": [{"path": a.path, "what": a.what, "figure": a.figure}
                              for a in self.artefacts]}

    @staticmethod
    def from_dict(d: dict[str, Any]) -> StepReport:
        """The inverse of to_dict."""
        return StepReport(str(d["key"]), str(d["title"]), str(d["line"]), str(d["body"]),
                          tuple(str(c) for c in d["commands"]),
                          tuple(Artefact(str(a["path"]), str(a["what"]), bool(a["figure"]))
                                for a in d["artefacts"]), float(d["wall_s"]))


@dataclass(frozen=True)
class Report:
    """The page: a title, an introduction, the main figure, the steps in order."""

    title: str
    intro: str
    steps: tuple[StepReport, ...]
    main_figure: Artefact | None = None
    total_wall_s: float = 0.0

    def artefacts(self) -> tuple[Artefact, ...]:
        """Every artefact the page names, in order, each once."""
        seen: dict[str, Artefact] = {}
        for a in ([self.main_figure] if self.main_figure else []) + [
                a for s in self.steps for a in s.artefacts]:
            seen.setdefault(a.path, a)
        return tuple(seen.values())


def _minutes(seconds: float) -> str:
    return f"{seconds:.0f} s" if seconds < 120 else f"{seconds / 60:.1f} min"


def render(report: Report) -> str:
    """The Markdown page (relative links: it reads the same on GitHub and on disk)."""
    n = len(report.steps)
    out = [f"# {report.title}", "", report.intro, ""]
    if report.main_figure:
        out += [f"![{report.main_figure.what}]({report.main_figure.path})", ""]
    out += ["```", *(f"[demo] {i}/{n} {s.line}" for i, s in enumerate(report.steps, 1)), "```",
            "", "| step | wall time |", "|---|---|"]
    out += [f"| {i}. {s.title} | {_minutes(s.wall_s)} |" for i, s in enumerate(report.steps, 1)]
    out += [f"| **total** | **{_minutes(report.total_wall_s)}** |", ""]
    for i, s in enumerate(report.steps, 1):
        out += [f"## {i}. {s.title}", "", s.line, ""]
        if s.body:
            out += [s.body.rstrip(), ""]
        for a in s.artefacts:
            if a.figure:
                out += [f"![{a.what}]({a.path})", ""]
        if s.commands:
            out += ["By hand:", "", "```sh", *s.commands, "```", ""]
    out += ["## Artefacts", "", "| path | what |", "|---|---|"]
    out += [f"| [{a.path}]({a.path}) | {a.what} |" for a in report.artefacts()]
    return "\n".join(out) + "\n"


def linked_paths(markdown: str) -> list[str]:
    """The relative targets of a page's links and images."""
    return [t for t in _LINK.findall(markdown) if "://" not in t and not t.startswith("#")]


def missing_artefacts(report: Report, root: Path) -> list[str]:
    """The artefacts named that do not exist under root."""
    return [a.path for a in report.artefacts() if not (root / a.path).exists()]


def write_report(report: Report, root: Path, name: str = "report.md") -> Path:
    """Write root/name; ReportError (nothing written) if an artefact it names is missing."""
    missing = missing_artefacts(report, root)
    if missing:
        raise ReportError(f"{root}: the report names missing artefacts: {', '.join(missing)}")
    return write_text_atomic(root / name, render(report))
